"""Compare the master's FMU slaves with fmpy on FMUs from other tools (outside the suite).

    python scripts/compare_with_fmpy.py FMU [FMU ...] [--stop S] [--step H] [--model-exchange]

Each FMU runs twice on the same communication grid: through the slave the master would use
(cosim.fmi.slaves.make_slave: FMI 2.0 or 3.0, Co-Simulation, or Model Exchange integrated by
the master) and through fmpy.simulate_fmu. With --model-exchange, an FMU that offers both
interfaces is run as Model Exchange on both sides: a copy without its CoSimulation element goes
to the master, fmpy is asked for its ME solver (CVode). The table gives, per FMU, the largest
difference of every Real output over the run relative to the output's range, and whether the
runs ended at the same time. Nothing is written but the table (and temporary copies).
"""

from __future__ import annotations

import argparse
import math
import re
import sys
import tempfile
import zipfile
from pathlib import Path

import numpy as np


def model_exchange_copy(fmu: Path, folder: Path) -> Path:
    out = folder / f"{fmu.stem}_me.fmu"
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "modelDescription.xml":
                data = re.sub(r"<CoSimulation\b[^>]*?(/>|>.*?</CoSimulation>)", "", data.decode(), flags=re.S).encode()
            dst.writestr(item, data)
    return out


def master_run(fmu: Path, outputs: list[str], start: float, stop: float, h: float) -> tuple[np.ndarray, np.ndarray]:
    from cosim.errors import StepDiscarded
    from cosim.fmi.slaves import make_slave

    with make_slave(fmu, "x") as s:
        s.bind([], outputs)
        s.initialize(start, stop)
        rows, times = [s.outputs.copy()], [start]
        n = int(math.ceil((stop - start) / h - 1e-9))
        for k in range(n):
            step = min(h, stop - (start + k * h))  # the last step ends at stop, as fmpy's does
            try:
                s.do_step(start + k * h, step)
            except StepDiscarded as d:
                if not d.terminated:
                    raise
                s.get_outputs()
                rows.append(s.outputs.copy())
                times.append(d.last_time if d.last_time is not None else start + (k + 1) * h)
                break
            s.get_outputs()
            rows.append(s.outputs.copy())
            times.append(start + k * h + step)
    return np.array(times), np.array(rows)


def compare(fmu: Path, stop: float | None, step: float | None, model_exchange: bool, tmp: Path) -> str:
    import fmpy

    md = fmpy.read_model_description(str(fmu))
    # the FMU's own start time on both sides (fmpy starts there too: Roberts starts at 1e-5 s)
    start = float(getattr(md.defaultExperiment, "startTime", None) or 0.0)
    stop = stop or float(getattr(md.defaultExperiment, "stopTime", None) or 1.0)
    h = step or float(getattr(md.defaultExperiment, "stepSize", None) or (stop - start) / 500)
    outputs = [v.name for v in md.modelVariables if v.causality == "output" and v.type in ("Real", "Float64")]
    kind = "ME" if model_exchange or md.coSimulation is None else "CS"
    ours = model_exchange_copy(fmu, tmp) if model_exchange and md.coSimulation is not None else fmu
    t, y = master_run(ours, outputs, start, stop, h)
    ref = fmpy.simulate_fmu(
        str(fmu),
        start_time=start,
        stop_time=stop,
        output_interval=h,
        output=outputs,
        fmi_type="ModelExchange" if kind == "ME" else "CoSimulation",
        relative_tolerance=1e-8 if kind == "ME" else None,
    )
    # fmpy records events as extra rows: compare on our grid, the last fmpy row at each time
    last = {round(float(tt), 9): i for i, tt in enumerate(ref["time"])}
    common = [(i, last[round(float(tt), 9)]) for i, tt in enumerate(t) if round(float(tt), 9) in last]
    worst = []
    for j, name in enumerate(outputs):
        a = y[[i for i, _ in common], j]
        b = np.asarray(ref[name])[[r for _, r in common]]
        scale = max(float(np.ptp(b)), 1e-12)
        worst.append((float(np.max(np.abs(a - b))) / scale, name))
    same_end = abs(t[-1] - float(ref["time"][-1])) <= 1e-9 * max(1.0, stop)
    rel, name = max(worst) if worst else (0.0, "-")
    return f"| {fmu.name} | FMI {md.fmiVersion} {kind} | {len(common)} | {rel:.2e} ({name}) | {same_end} |"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("fmus", nargs="+", type=Path)
    parser.add_argument("--stop", type=float, help="stop time (default: the FMU's default experiment)")
    parser.add_argument("--step", type=float, help="communication step (default: the FMU's, else stop/500)")
    parser.add_argument("--model-exchange", action="store_true", help="run FMUs with both interfaces as ME")
    args = parser.parse_args(argv)
    print("| FMU | interface | rows compared | largest difference / range (output) | same end |")
    print("|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for fmu in args.fmus:
            try:
                print(compare(fmu, args.stop, args.step, args.model_exchange, Path(tmp)))
            except Exception as e:  # noqa: BLE001 — one FMU's failure is its row
                print(f"| {fmu.name} | — | — | failed: {type(e).__name__}: {e} | — |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
