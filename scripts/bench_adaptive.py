"""The error-controlled adaptive macro step (``cosim run --rtol``, docs/adaptive.md) against fixed
macro steps, on the jib crane and the excavator, each against the monolithic solve_ivp Radau
reference of the same equations (rtol 1e-9) that scripts/bench.py uses:

* the crane: the 2 s window of scripts/bench.py's accuracy part (the lift valve's 10 V step at 1 s);
* the excavator: scripts/bench.py's 1 s window of every drive moving (its four valve steps).

Per run: the max pressure error [bar] and joint-angle error [deg] at the run's own rows (the
reference on a 0.1 ms grid, interpolated to them), the macro steps taken (and rejected) and the
wall time (median of the repeats). The fixed steps run in the compiled loop (the default) and in
the Python loop, whose steps the adaptive step takes; both are peers. Then, read off the fixed
runs' error–cost curve (log–log interpolation between the two neighbouring runs):

* accuracy at equal cost: the fixed-step error at the adaptive run's wall time;
* cost at equal accuracy: the fixed-step wall time at the adaptive run's error.

Writes scripts/results/bench_adaptive.json (with the machine record and the Markdown table that
docs/adaptive.md shows) and prints the table. The machine is shared: compare ratios within one run.

    python scripts/bench_adaptive.py              # 3 repeats
    python scripts/bench_adaptive.py --repeat 1 --only crane
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
from pathlib import Path

import numpy as np
from bench_common import RESULTS, machine  # noqa: E402  (this folder)

REF_GRID = 1e-4  # s: the reference's output spacing (interpolated to each run's rows)
CASES = {
    "crane": {
        "window": 2.0,
        "fixed": (1e-3, 5e-4, 2.5e-4, 1.25e-4),
        "rtol": (1e-3, 1e-4, 1e-5, 1e-6),
        "first_step": 1e-3,
    },
    "excavator": {
        "window": 1.0,
        "fixed": (1e-3, 5e-4, 2.5e-4, 1.25e-4),
        "rtol": (1e-3, 1e-4, 1e-5),
        "first_step": 5e-4,  # below its estimated stable step (0.5 ms): no warning
    },
}


def setup(case: str):
    """(model, commands, pressure columns, joint columns) of a case."""
    from cosim.machine.inputs import step_input

    if case == "crane":
        return None, step_input(), ["lift.pA", "lift.pB", "tilt.pA", "tilt.pB"], ["lift_joint", "tilt_joint"]
    from bench import excavator_commands  # the same commands as scripts/bench.py's part 5

    from hydrocosim_models import model_path

    return (
        model_path("excavator"),
        excavator_commands(),
        None,
        ["slew_joint", "boom_joint", "arm_joint", "bucket_joint"],
    )


def errors(r, ref, pressures, joints) -> dict:
    if pressures is None:
        pressures = [c for c in ref.columns if c.endswith(".p") and c in r.columns and not c.startswith("supply")]
    ep = max(float(np.max(np.abs(r[p] - np.interp(r.time, ref.time, ref[p])))) for p in pressures)
    ea = max(float(np.max(np.abs(r[j] - np.interp(r.time, ref.time, ref[j])))) for j in joints if j in r.columns)
    return {"pressure_bar": ep / 1e5, "angle_deg": math.degrees(ea)}


def measure(case: str, repeat: int) -> dict:
    import cosim
    from cosim.stepping.adaptive import StepControl
    from cosim.stepping.monolithic import run_monolithic

    cfg = CASES[case]
    model, commands, pressures, joints = setup(case)
    common = dict(inputs=commands, duration=cfg["window"], progress=False, plots=False)
    print(f"bench_adaptive: {case}: the Radau reference", file=sys.stderr, flush=True)
    ref = run_monolithic(model, method="reference", step=REF_GRID, **common)
    runs = {}
    labels = {
        f"fixed {1e3 * H:g} ms, {loop} loop": dict(macro_step=H, loop=loop)
        for H in cfg["fixed"]
        for loop in ("compiled", "python")
    }
    labels.update(
        {
            f"adaptive rtol {rtol:g}": dict(macro_step=cfg["first_step"], adaptive=StepControl(rtol))
            for rtol in cfg["rtol"]
        }
    )
    for label, kw in labels.items():
        print(f"bench_adaptive: {case}: {label}", file=sys.stderr, flush=True)
        walls = []
        for _ in range(repeat):
            r = cosim.run_cosim(model, **common, **kw)
            walls.append(r.summary["wall_time_s"])
        row = {"wall_s": statistics.median(walls), "steps": int(r.summary["macro_steps"])}
        a = r.summary.get("adaptive")
        if a:
            row.update(
                rejected=a["rejected_steps"],
                smallest_step_ms=1e3 * a["smallest_step_s"],
                largest_step_ms=1e3 * a["largest_step_s"],
                largest_error_estimate=a["largest_error_estimate"],
            )
        row.update(errors(r, ref, pressures, joints))
        if r.error is not None:
            row["stopped"] = str(r.error)
        runs[label] = row
    return {"window_s": cfg["window"], "runs": runs, "comparison": compare(runs)}


def power_law(costs: list[float], errs: list[float]) -> tuple[float, float]:
    """(a, b) of the least-squares line log e = a + b log c through the fixed runs."""
    b, a = np.polyfit(np.log(costs), np.log(errs), 1)
    return float(a), float(b)


def compare(runs: dict) -> dict:
    """Per adaptive run, against the fixed runs' error–cost power law (``power_law``): with cost the
    macro steps tried (machine-independent; accepted + rejected for the adaptive run) and the wall
    time of each fixed-step loop, the fixed error at the adaptive run's cost and the fixed cost at its
    error, as a ratio to the adaptive run's."""
    out = {}
    fixed = {
        loop: [r for k, r in runs.items() if k.startswith("fixed") and k.endswith(f"{loop} loop")]
        for loop in ("compiled", "python")
    }
    for label, r in runs.items():
        if not label.startswith("adaptive"):
            continue
        row = {"error_bar": r["pressure_bar"], "steps": r["steps"] + r.get("rejected", 0), "wall_s": r["wall_s"]}
        for key, loop, cost in (
            ("steps", "compiled", "steps"),
            ("compiled_wall", "compiled", "wall_s"),
            ("python_wall", "python", "wall_s"),
        ):
            a, b = power_law([f[cost] for f in fixed[loop]], [f["pressure_bar"] for f in fixed[loop]])
            c = row["steps"] if cost == "steps" else r["wall_s"]
            row[f"fixed_error_at_equal_{key}_bar"] = math.exp(a + b * math.log(c))
            row[f"fixed_over_adaptive_{key}_at_equal_error"] = math.exp((math.log(r["pressure_bar"]) - a) / b) / c
        out[label] = row
    return out


def fmt(v, spec: str = ".3g") -> str:
    return "–" if v is None else format(v, spec)


def table(record: dict) -> str:
    lines = []
    for case, res in record["cases"].items():
        lines += [
            f"**{case}**, {res['window_s']:g} s window, error against the monolithic Radau reference (rtol 1e-9):",
            "",
            "| run | wall [s] | steps | rejected | steps [ms] | max pressure error [bar] | max angle error [deg] |",
            "|---|---|---|---|---|---|---|",
        ]
        for label, r in res["runs"].items():
            span = f"{r['smallest_step_ms']:.3g} – {r['largest_step_ms']:.3g}" if "smallest_step_ms" in r else ""
            lines.append(
                f"| {label} | {r['wall_s']:.3g} | {r['steps']} | {r.get('rejected', '')} | {span} "
                f"| {r['pressure_bar']:.3g} | {r['angle_deg']:.2e} |" + (" stopped" if "stopped" in r else "")
            )
        lines += [
            "",
            "Against the fixed steps' error–cost power law (least squares over the four fixed runs): the fixed "
            "error at the adaptive run's cost, and the fixed cost at its error as a multiple of its cost "
            "(above 1: the adaptive step is cheaper at that accuracy):",
            "",
            "| adaptive run | its error [bar] | steps tried | fixed error at equal steps [bar] | fixed steps / its steps "
            "at equal error | fixed error at equal wall, compiled / Python loop [bar] "
            "| fixed wall / its wall at equal error, compiled / Python loop |",
            "|---|---|---|---|---|---|---|",
        ]
        for label, c in res["comparison"].items():
            lines.append(
                f"| {label} | {c['error_bar']:.3g} | {c['steps']} | {c['fixed_error_at_equal_steps_bar']:.3g} "
                f"| {c['fixed_over_adaptive_steps_at_equal_error']:.2f} "
                f"| {c['fixed_error_at_equal_compiled_wall_bar']:.3g} / {c['fixed_error_at_equal_python_wall_bar']:.3g} "
                f"| {c['fixed_over_adaptive_compiled_wall_at_equal_error']:.2f} / "
                f"{c['fixed_over_adaptive_python_wall_at_equal_error']:.2f} |"
            )
        lines.append("")
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--only", choices=tuple(CASES))
    ap.add_argument("-o", "--output", default=str(RESULTS / "bench_adaptive.json"))
    ap.add_argument(
        "--tables-only", action="store_true", help="recompute the comparison and table of the record (no runs)"
    )
    args = ap.parse_args()
    if args.tables_only:
        record = json.loads(Path(args.output).read_text())
        for res in record["cases"].values():
            res["comparison"] = compare(res["runs"])
        record["table"] = table(record)
        Path(args.output).write_text(json.dumps(record, indent=2) + "\n")
        print(record["table"])
        return 0
    cases = [args.only] if args.only else list(CASES)
    record = {"machine": machine(), "repeat": args.repeat, "cases": {c: measure(c, args.repeat) for c in cases}}
    record["table"] = table(record)
    Path(args.output).write_text(json.dumps(record, indent=2) + "\n")
    print(record["table"])
    return 0


if __name__ == "__main__":
    sys.exit(main())
