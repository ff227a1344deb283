"""The studies of seed 001 §IV, each case a full co-simulation run in its own process.

* ``sweep_air``: the oils (FMU presets) under the step input; D1, D2, D1/D2 of the
  observed pressure (Table IV) and the traces in one plot (Fig. 6).
* ``frequency_response``: sine inputs over a range of frequencies for each oil;
  the amplitude of the observed pressure at the input frequency (Figs. 5, 7).

Cases run in parallel processes (``jobs``, default all cores). Each finished case
writes its own results.csv and case.json at once, so an interrupted sweep keeps
them; the table of the finished cases is printed and written either way.
"""
from __future__ import annotations

import json
import math
import os
import sys
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .analysis import amplitude_at, spectrum, step_overshoots
from .api import load_machine, resolve_fmu
from .errors import CosimError
from .inputs import sine_input, step_input
from .master import DEFAULT_SCHEME, Scheme
from .progress import Progress


@dataclass
class StudyResult:
    """What a study command computed: ``rows`` (one dict per case), the Markdown ``table``,
    the ``files`` written, whether it was ``interrupted``; ``cases`` the rows with their
    traces (sweeps), ``extra`` study-wide results (observed orders, the claim check)."""
    rows: list[dict]
    table: str                      # Markdown
    files: dict[str, Path] = field(default_factory=dict)
    interrupted: bool = False
    cases: list[dict] = field(default_factory=list)
    extra: dict = field(default_factory=dict)


def _run_case(case: dict) -> dict:
    """One case in a worker process: run, analyse, write case.json; returns the row (+ trace)."""
    from .api import run_cosim

    out = Path(case["output_dir"]) if case.get("output_dir") else None
    if case["kind"] == "step":
        inputs = step_input(case["valve"], case["amplitude"], case["start"], case.get("end"))
    else:
        inputs = sine_input(case["frequency"], case["valve"], case["amplitude"])
    try:
        result = run_cosim(case["model"], fmu=case["fmu"], inputs=inputs, duration=case["duration"],
                           macro_step=case["macro_step"], scheme=case["scheme"], output_dir=out,
                           plots=False, progress=False)
    except CosimError as e:  # one failed case must not take the sweep's other results with it
        nan = math.nan
        row = {"label": case["label"], "preset": case["preset"], "stopped": str(e), "wall_time_s": nan,
               "settled": nan, "d1": nan, "d2": nan, "ratio": nan, "t1": nan, "t2": nan, "damping_ratio": nan,
               "frequency": case.get("frequency", nan), "amplitude": nan}
        return {**row, "time": np.zeros(0), "response": np.zeros(0)}
    t, y = result.time, result[case["response"]]
    row = {"label": case["label"], "preset": case["preset"], "stopped": result.summary.get("stopped"),
           "wall_time_s": result.summary["wall_time_s"]}
    if case["kind"] == "step":
        o = step_overshoots(t, y, case["start"])
        row.update(settled=o.settled, d1=o.d1, d2=o.d2, ratio=o.ratio, t1=o.t1, t2=o.t2,
                   damping_ratio=o.damping_ratio)
    else:
        f = case["frequency"]
        # the first half of the run is transient (the crane starts from rest)
        skip = 0.5 * (t[-1] - t[0]) * f
        try:
            amp = amplitude_at(t, y, f, skip_periods=skip)
        except ValueError:
            amp = math.nan
        row.update(frequency=f, amplitude=amp)
    if out is not None:
        (out / "case.json").write_text(json.dumps(row, indent=2, default=float) + "\n")
    row["time"] = t
    row["response"] = y
    return row


def write_tables(result: StudyResult, out: Path, data) -> None:
    """table.md (the Markdown table) and table.json (``data``) of a study into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "table.md").write_text(result.table + "\n")
    (out / "table.json").write_text(json.dumps(data, indent=2, default=float) + "\n")
    result.files.update(table=out / "table.md", json=out / "table.json")


def _sweep_result(lines: list[str], rows: list[dict], n_cases: int, interrupted: bool, out) -> StudyResult:
    """The StudyResult of a sweep from its table lines and case rows (traces kept in
    ``cases``, dropped from ``rows``); tables written to ``out`` if given."""
    if interrupted:
        lines.append(f"\n(interrupted: {len(rows)} of {n_cases} cases finished)")
    result = StudyResult([{k: v for k, v in r.items() if k not in ("time", "response")} for r in rows],
                         "\n".join(lines), interrupted=interrupted, cases=rows)
    if out is not None:
        write_tables(result, out, result.rows)
    return result


def _resolve(model, presets, fmus):
    model_obj, binding, model_file = load_machine(model)
    presets = list(presets) if presets is not None else list(binding.presets)
    if fmus is not None:
        fmus = {p: Path(f) for p, f in fmus.items()}
        presets = list(fmus)
    if not presets:
        raise CosimError(f"{model_file}: [cosim] lists no 'presets' to sweep; pass presets=[...]")
    st = binding.studies
    valve = st.valve or (binding.command_names[0] if binding.command_names else None)
    response = st.response or (binding.actuators[0].pressures[0] if binding.actuators[0].pressures else None)
    if valve is None or response is None:
        raise CosimError(f"{model_file}: [cosim.studies] needs 'valve' and 'response'")
    if fmus is None:
        fmus = {}
        for p in presets:  # built here, once, before the workers start
            fmus[p] = resolve_fmu(binding, None, p, log=lambda m: print(m, file=sys.stderr))
    return model_file, binding, presets, fmus, valve, response


def _label(preset: str) -> str:
    return preset


def run_cases(function, cases: list[dict], jobs: int | None, progress: bool | None, label: str):
    """(rows, interrupted): ``function(case)`` for every case, in ``jobs`` worker processes
    (default all cores; in this process if 1), with a progress bar over the cases. Ctrl-C
    stops the sweep and returns the rows of the cases finished so far."""
    if jobs is not None and jobs < 1:
        raise CosimError(f"jobs = {jobs} must be ≥ 1")
    jobs = jobs or os.cpu_count() or 1
    show = sys.stderr.isatty() if progress is None else progress
    bar = Progress(len(cases), label=label, unit="cases", enabled=show)
    bar.update(0, force=True)
    rows, interrupted = [], False
    if jobs == 1 or len(cases) == 1:
        try:
            for c in cases:
                rows.append(function(c))
                bar.update(len(rows), rows[-1]["label"], force=True)
        except KeyboardInterrupt:
            interrupted = True
        bar.close()
        return rows, interrupted
    pool = ProcessPoolExecutor(max_workers=min(jobs, len(cases)))
    try:
        futures = [pool.submit(function, c) for c in cases]
        for fut in as_completed(futures):
            rows.append(fut.result())
            bar.update(len(rows), rows[-1]["label"], force=True)
    except KeyboardInterrupt:
        interrupted = True
        pool.shutdown(wait=False, cancel_futures=True)
    else:
        pool.shutdown()
    bar.close()
    return rows, interrupted


def sweep_air(model=None, *, presets=None, fmus: dict | None = None, duration: float | None = None,
              macro_step: float | None = None, scheme=DEFAULT_SCHEME, amplitude: float | None = None,
              start: float | None = None, jobs: int | None = None, output_dir=None,
              progress: bool | None = None) -> StudyResult:
    """Seed 001 Table IV / Fig. 6: each oil preset under the binding's step input.
    Returns the rows (D1, D2 in Pa, D1/D2, settled value) and a Markdown table."""
    model_file, binding, presets, fmus, valve, response = _resolve(model, presets, fmus)
    st = binding.studies
    duration = st.step_duration if duration is None else float(duration)
    start = st.step_start if start is None else float(start)
    if not 0 <= start < duration:
        raise CosimError(f"step start {start:g} s must lie inside the run (0 … {duration:g} s)")
    out = Path(output_dir) if output_dir is not None else None
    scheme = Scheme.parse(scheme) if isinstance(scheme, str) else scheme
    cases = [dict(kind="step", model=str(model_file), fmu=str(fmus[p]), preset=p, label=_label(p), valve=valve,
                  amplitude=st.step_amplitude if amplitude is None else amplitude, start=start, end=st.step_end,
                  duration=duration, macro_step=macro_step or binding.macro_step, scheme=scheme,
                  response=response, output_dir=str(out / p) if out else None) for p in presets]
    rows, interrupted = run_cases(_run_case, cases, jobs, progress, "sweep-air ")
    order = {p: i for i, p in enumerate(presets)}
    rows.sort(key=lambda r: order[r["preset"]])
    lines = [f"Step input {cases[0]['amplitude']:g} V on {valve} at {start:g} s; {response} "
             f"(D1, D2: first and second overshoot, from the first two swings about the level they imply, "
             f"cosim.analysis.step_overshoots; damping ratio from ln(D1/D2) as for a linear response)", "",
             "| oil | implied level [bar] | D1 [bar] | D2 [bar] | D1/D2 | damping ratio |",
             "|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['label']} | {r['settled'] / 1e5:.3f} | {r['d1'] / 1e5:.3f} | {r['d2'] / 1e5:.3f} | "
                     f"{r['ratio']:.4f} | {r['damping_ratio']:.3f} |")
    result = _sweep_result(lines, rows, len(cases), interrupted, out)
    if out is not None:
        if rows:
            from .plots import plot_step_traces
            plot_step_traces(rows, response, out / "step_traces.png", start)
            result.files["plot"] = out / "step_traces.png"
    return result


def frequency_response(model=None, *, presets=None, fmus: dict | None = None, frequencies=None,
                       duration: float | None = None, macro_step: float | None = None,
                       scheme=DEFAULT_SCHEME, amplitude: float | None = None, jobs: int | None = None,
                       output_dir=None, progress: bool | None = None) -> StudyResult:
    """Seed 001 Figs. 5 and 7: sine inputs at each frequency for each oil; the amplitude
    (Pa) of the observed pressure at the input frequency, from the Fourier coefficient over
    whole periods of the second half of each run."""
    model_file, binding, presets, fmus, valve, response = _resolve(model, presets, fmus)
    st = binding.studies
    frequencies = list(st.frequencies if frequencies is None else frequencies)
    if not frequencies or not all(f > 0 for f in frequencies):
        raise CosimError(f"frequencies {frequencies} must be a non-empty list of values > 0 Hz")
    duration = st.sine_duration if duration is None else float(duration)
    H = macro_step or binding.macro_step
    for f in frequencies:
        if f * 2 * H > 0.1:
            raise CosimError(f"frequency {f:g} Hz needs a macro step below {0.05 / f:g} s (has {H:g} s)")
        if 0.5 * duration * f < 1:
            raise CosimError(f"frequency {f:g} Hz: the analysed second half of the {duration:g} s run "
                             f"holds less than one period; use a duration ≥ {2 / f:g} s")
    out = Path(output_dir) if output_dir is not None else None
    scheme = Scheme.parse(scheme) if isinstance(scheme, str) else scheme
    amp = st.sine_amplitude if amplitude is None else amplitude
    cases = [dict(kind="sine", model=str(model_file), fmu=str(fmus[p]), preset=p, label=_label(p), valve=valve,
                  amplitude=amp, frequency=float(f), duration=duration, macro_step=H, scheme=scheme,
                  response=response, output_dir=str(out / f"{p}_{f:g}Hz") if out else None)
             for p in presets for f in frequencies]
    rows, interrupted = run_cases(_run_case, cases, jobs, progress, "freq-response ")
    order = {p: i for i, p in enumerate(presets)}
    rows.sort(key=lambda r: (order[r["preset"]], r["frequency"]))
    done = {(r["preset"], r["frequency"]): r for r in rows}
    lines = [f"Sine input {amp:g} V on {valve}; amplitude of {response} at the input frequency [bar]", "",
             "| f [Hz] | " + " | ".join(presets) + " |", "|---|" + "---|" * len(presets)]
    for f in frequencies:
        cells = []
        for p in presets:
            r = done.get((p, float(f)))
            cells.append(f"{r['amplitude'] / 1e5:.4f}" if r and math.isfinite(r["amplitude"]) else "–")
        lines.append(f"| {f:g} | " + " | ".join(cells) + " |")
    result = _sweep_result(lines, rows, len(cases), interrupted, out)
    if out is not None:
        if rows:
            from .plots import plot_frequency_response, plot_spectrum
            plot_frequency_response(result.rows, response, out / "frequency_response.png")
            result.files["plot"] = out / "frequency_response.png"
            # Fig. 5: the spectrum of one run (the first oil, the frequency nearest 5 Hz)
            first = [r for r in rows if r["preset"] == rows[0]["preset"] and len(r["time"]) > 4]
            if first:
                r5 = min(first, key=lambda r: abs(r["frequency"] - 5.0))
                t, y = np.asarray(r5["time"]), np.asarray(r5["response"])
                fr, am = spectrum(t, y, t_start=0.5 * (t[-1] + t[0]))
                plot_spectrum(fr, am, r5["frequency"], response, out / "spectrum.png", case=r5["preset"])
                result.files["spectrum"] = out / "spectrum.png"
    return result
