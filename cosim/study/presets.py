"""The studies of seed 001 §IV, presets over the study engine (cosim.study.engine, on Dask).

* ``sweep_air``: the oils (FMU presets) under the step input; D1, D2, D1/D2 of the
  observed pressure (Table IV) and the traces in one plot (Fig. 6).
* ``frequency_response``: sine inputs over a range of frequencies for each oil;
  the amplitude of the observed pressure at the input frequency (Figs. 5, 7), with the
  grid refined near each oil's resonance peak.

Each is a study built in code (factors ``preset`` and ``frequency``, responses of the
engine's kinds) whose cases run as Dask tasks (``jobs`` local worker processes, default
all cores). Each finished case writes its own folder (results.csv, summary.json,
case.json) at once, so an interrupted sweep keeps them; the table of the finished cases
is printed and written either way. compare-coupling and small-volume (coupling_studies)
still run their cases through ``run_cases``, a process pool.
"""

from __future__ import annotations

import json
import math
import os
import sys
from contextlib import nullcontext
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cosim.api import load_machine, resolve_fmu
from cosim.errors import CosimError
from cosim.output.analysis import spectrum
from cosim.output.progress import Progress
from cosim.output.results import OutputFolder, deferred_interrupt, late_interrupts, read_columns
from cosim.stepping.master import DEFAULT_SCHEME, Scheme


@dataclass
class StudyResult:
    """What a study command computed: ``rows`` (one dict per case), the Markdown ``table``,
    the ``files`` written, whether it was ``interrupted``; ``cases`` the rows with their
    traces (sweeps), ``extra`` study-wide results (observed orders, the claim check)."""

    rows: list[dict]
    table: str  # Markdown
    files: dict[str, Path] = field(default_factory=dict)
    interrupted: bool = False
    cases: list[dict] = field(default_factory=list)
    extra: dict = field(default_factory=dict)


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
    result = StudyResult(
        [{k: v for k, v in r.items() if k not in ("time", "response")} for r in rows],
        "\n".join(lines),
        interrupted=interrupted,
        cases=rows,
    )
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


def _log(message: str) -> None:
    print(message, file=sys.stderr)


def _committed(result: StudyResult, folder: OutputFolder) -> None:
    """Move a study's working folder into place; its files named by their final paths."""
    work = folder.path
    final = folder.commit()
    result.files = {k: final / Path(p).relative_to(work) for k, p in result.files.items()}


def _label(preset: str) -> str:
    return preset


# Ctrl-C in a sweep (run_cases): a case being computed stops at once (its partial run is
# written, marked interrupted); a case whose computation is over (analysis, case.json)
# finishes; the sweep then starts no other case. In the worker processes and, with one
# job, in this process, SIGINT goes to _sigint, which raises only while a case computes.
_CASE_ACTIVE = False
_STOP_REQUESTED = False
STOP_TIMEOUT_S = 60.0  # how long a stopping sweep waits for its workers to write their partial runs


def _sigint(signum, frame):
    global _CASE_ACTIVE, _STOP_REQUESTED
    _STOP_REQUESTED = True
    if _CASE_ACTIVE:
        _CASE_ACTIVE = False  # once: a second Ctrl-C must not cut the writing of the partial run
        raise KeyboardInterrupt


def _worker_init() -> None:
    import signal

    signal.signal(signal.SIGINT, _sigint)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _case_computed() -> None:
    """Called by a case function once its run is computed: a Ctrl-C from now on lets it finish."""
    global _CASE_ACTIVE
    _CASE_ACTIVE = False


def _guarded(function, case):
    global _CASE_ACTIVE
    _CASE_ACTIVE = True
    try:
        return function(case)
    finally:
        _CASE_ACTIVE = False


def run_cases(function, cases: list[dict], jobs: int | None, progress: bool | None, label: str):
    """(rows, interrupted): ``function(case)`` for every case, in ``jobs`` worker processes
    (default all cores; in this process if 1), with a progress bar over the cases. Ctrl-C
    (to this process or its whole process group) stops the running cases — each writes its
    partial run — starts no other, and returns the rows of every case that finished;
    ``interrupted`` is True only if some case did not finish."""
    global _STOP_REQUESTED
    import signal
    import threading

    if jobs is not None and jobs < 1:
        raise CosimError(f"jobs = {jobs} must be ≥ 1")
    jobs = jobs or os.cpu_count() or 1
    show = sys.stderr.isatty() if progress is None else progress
    bar = Progress(len(cases), label=label, unit="cases", enabled=show)
    bar.update(0, force=True)
    rows = []
    if jobs == 1 or len(cases) == 1:
        main = threading.current_thread() is threading.main_thread()
        previous = signal.signal(signal.SIGINT, _sigint) if main else None
        _STOP_REQUESTED = False
        try:
            for c in cases:
                if _STOP_REQUESTED:
                    break
                late = late_interrupts()
                try:
                    rows.append(_guarded(function, c))
                except KeyboardInterrupt:
                    break
                bar.update(len(rows), rows[-1]["label"], force=True)
                if late_interrupts() != late:  # a Ctrl-C held back while the case finished
                    break
        finally:
            if main:
                signal.signal(signal.SIGINT, previous)
            _STOP_REQUESTED = False
        bar.close()
        return rows, len(rows) < len(cases)
    # imported here: concurrent.futures' pool brings multiprocessing, which only studies need
    from concurrent.futures import ProcessPoolExecutor, as_completed, wait

    pool = ProcessPoolExecutor(max_workers=min(jobs, len(cases)), initializer=_worker_init)
    futures = []
    collected = set()

    def collect(fut) -> None:
        collected.add(fut)
        exc = fut.exception()
        if exc is None:
            rows.append(fut.result())
            bar.update(len(rows), rows[-1]["label"], force=True)
        elif not isinstance(exc, KeyboardInterrupt):  # a case's RunInterrupted: not finished
            raise exc

    try:
        futures = [pool.submit(_guarded, function, c) for c in cases]
        for fut in as_completed(futures):
            collect(fut)
    except KeyboardInterrupt:
        with deferred_interrupt(force=False):  # more Ctrl-C while stopping: already stopping
            for fut in futures:
                fut.cancel()
            for pid in list(getattr(pool, "_processes", None) or {}):
                try:
                    os.kill(pid, signal.SIGINT)  # the running cases stop and write their partial runs
                except ProcessLookupError:
                    pass
            wait(futures, timeout=STOP_TIMEOUT_S)
            for fut in futures:
                if fut.done() and not fut.cancelled() and fut not in collected:
                    collect(fut)
            stuck = [f for f in futures if not f.done()]
            if stuck:
                for pid in list(getattr(pool, "_processes", None) or {}):
                    try:
                        os.kill(pid, signal.SIGKILL)
                    except ProcessLookupError:
                        pass
    finally:
        with deferred_interrupt(force=False):
            pool.shutdown(wait=True, cancel_futures=True)
    bar.close()
    return rows, len(rows) < len(cases)


REFINE_ROUNDS = 6  # at most this many halvings of the peak's bracket per oil
REFINE_TOLERANCE = 0.01  # ... until the peak's neighbours lie within this fraction of its frequency


def _engine_rows(study, specs, jobs, progress, label, refine=None):
    """(rows, interrupted, total): the cases on the study engine (cosim.study.engine.execute)."""
    from cosim.study import engine

    rows, planned = [], [len(specs)]

    def more(done_rows):
        new = refine(done_rows) if refine is not None else []
        planned[0] += len(new)
        return new

    _, interrupted, _ = engine.execute(
        specs, rows.append, workers=jobs, progress=progress, label=label, refine=more if refine is not None else None
    )
    return rows, interrupted, planned[0]


def _preset_row(row: dict, preset: str) -> dict:
    """A sweep's row from the engine's: ``stopped`` the reason a case did not finish cleanly."""
    out = {
        "label": _label(preset),
        "preset": preset,
        "stopped": row["message"] or None if row["status"] != "done" else None,
        "undefined": row["message"] or None if row["status"] == "done" else None,  # measures without value
        "wall_time_s": row["wall_time_s"],
    }
    return out


def _bar(value: float, digits: int) -> str:
    """A table cell in bar: 'undefined' for NaN (the reason follows the table)."""
    return "undefined" if math.isnan(value) else f"{value / 1e5:.{digits}f}"


def _trace(folder, response):
    """(time, response) of a case folder's results.csv, at most MEMORY_ROWS rows (for the plots)."""
    from cosim.api import MEMORY_ROWS

    try:
        cols = read_columns(Path(folder) / "results.csv", ["time", response])
    except (OSError, CosimError, KeyError, ValueError):
        return np.zeros(0), np.zeros(0)
    t, y = cols["time"], cols[response]
    step = max(1, -(-t.size // MEMORY_ROWS))
    return t[::step], y[::step]


def _preset_study(model_file, inputs, duration, macro_step, scheme, fmus, factors, responses, folder_name, out):
    from cosim.study.engine import Study, _design

    study = Study(
        Path(model_file),
        str(model_file),
        None,
        None,
        inputs,
        duration,
        macro_step,
        scheme,
        factors,
        {"sample": "grid"},
        responses,
        case_folders=out is not None,
        fmus={p: str(f) for p, f in fmus.items()},
        folder_name=folder_name,
    )
    study.cases = _design(study)
    return study


def sweep_air(
    model=None,
    *,
    presets=None,
    fmus: dict | None = None,
    duration: float | None = None,
    macro_step: float | None = None,
    scheme=DEFAULT_SCHEME,
    amplitude: float | None = None,
    start: float | None = None,
    jobs: int | None = None,
    output_dir=None,
    progress: bool | None = None,
) -> StudyResult:
    """Seed 001 Table IV / Fig. 6: each oil preset under the binding's step input.
    Returns the rows (D1, D2 in Pa, D1/D2, settled value) and a Markdown table."""
    from cosim.study.engine import case_specs

    if jobs is not None and jobs < 1:  # before anything is built or written
        raise CosimError(f"--jobs {jobs}: must be ≥ 1")
    model_file, binding, presets, fmus, valve, response = _resolve(model, presets, fmus)
    st = binding.studies
    duration = st.step_duration if duration is None else float(duration)
    start = st.step_start if start is None else float(start)
    if not 0 <= start < duration:
        raise CosimError(f"step start {start:g} s must lie inside the run (0 … {duration:g} s)")
    amp = st.step_amplitude if amplitude is None else amplitude
    end = st.step_end
    text = f"{valve}=step:{amp!r}@{start!r}" + (f"-{end!r}" if end is not None else "")
    scheme = Scheme.parse(scheme) if isinstance(scheme, str) else scheme
    kinds = {
        "settled": "step_level",
        "d1": "d1",
        "d2": "d2",
        "ratio": "d1_d2",
        "t1": "t_d1",
        "t2": "t_d2",
        "damping_ratio": "damping_ratio",
    }
    responses = [
        {"name": k, "signal": response, "kind": v, "window": None, "frequency": None, "step_time": start}
        for k, v in kinds.items()
    ]
    folder = OutputFolder.checked(output_dir, log=_log)  # before any case runs
    with folder if folder is not None else nullcontext():
        out = folder.path if folder is not None else None  # the working folder (OutputFolder)
        if folder is not None:
            folder.started = True
        study = _preset_study(
            model_file,
            [text],
            duration,
            macro_step or binding.macro_step,
            scheme,
            fmus,
            {"preset": presets},
            responses,
            lambda f: f["preset"],
            out,
        )
        specs = case_specs(study, study.cases, out)
        raw, interrupted, total = _engine_rows(study, specs, jobs, progress, "sweep-air ")
        with deferred_interrupt(force=False):  # the cases are done: a Ctrl-C now waits for the tables
            rows = []
            for r in raw:
                row = _preset_row(r, r["preset"])
                row.update({k: r[k] for k in kinds})
                if out is not None:
                    row["time"], row["response"] = _trace(out / r["preset"], response)
                rows.append(row)
            order = {p: i for i, p in enumerate(presets)}
            rows.sort(key=lambda r: order[r["preset"]])
            lines = _sweep_air_lines(rows, amp, valve, start, response)
            result = _sweep_result(lines, rows, total, interrupted, out)
            if out is not None:
                if rows:
                    from cosim.output.plots import plot_step_traces

                    plot_step_traces(
                        rows,
                        response,
                        out / "step_traces.png",
                        start,
                        input_text=f"the {amp:g} V step on {valve} at {start:g} s",
                    )
                    result.files["plot"] = out / "step_traces.png"
            if folder is not None:
                _committed(result, folder)
    return result


def _sweep_air_lines(rows: list[dict], amp: float, valve: str, start: float, response: str) -> list[str]:
    """The lines of sweep-air's Markdown table: the step, one row per oil, then why a value is undefined."""
    lines = [
        f"Step input {amp:g} V on {valve} at {start:g} s; {response} "
        f"(D1, D2: first and second overshoot, from the first two swings about the level they imply, "
        f"cosim.output.analysis.step_overshoots; damping ratio from ln(D1/D2) as for a linear response)",
        "",
        "| oil | implied level [bar] | D1 [bar] | D2 [bar] | D1/D2 | damping ratio |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        ratio, zeta = (
            ("undefined" if math.isnan(r[k]) else f"{r[k]:.{d}f}") for k, d in (("ratio", 4), ("damping_ratio", 3))
        )
        lines.append(
            f"| {r['label']} | {_bar(r['settled'], 3)} | {_bar(r['d1'], 3)} | {_bar(r['d2'], 3)} | {ratio} | {zeta} |"
        )
    lines += [f"{r['label']}: {r['undefined']}" for r in rows if r.get("undefined")]
    return lines


def refine_peak(points: dict, tolerance: float = REFINE_TOLERANCE) -> list[float]:
    """New frequencies that narrow the bracket of the largest amplitude of ``points``
    ({frequency: amplitude}): the midpoints between the peak and its two neighbours, where
    they lie farther apart than ``tolerance`` × the peak's frequency. None when the peak is at
    an end of the grid (no bracket: the resonance lies outside it) or the bracket is narrow."""
    finite = sorted((f, a) for f, a in points.items() if math.isfinite(a))
    if len(finite) < 3:
        return []
    i = max(range(len(finite)), key=lambda k: finite[k][1])
    if i in (0, len(finite) - 1):
        return []
    f0 = finite[i][0]
    new = []
    for j in (i - 1, i + 1):
        f = finite[j][0]
        if abs(f - f0) > tolerance * f0:
            new.append(0.5 * (f + f0))
    return new


def _check_frequencies(frequencies, duration: float, macro_step: float) -> None:
    """Each frequency resolved by the macro step and at least one period in the analysed half."""
    for f in frequencies:
        if f * 2 * macro_step > 0.1:
            raise CosimError(f"frequency {f:g} Hz needs a macro step below {0.05 / f:g} s (has {macro_step:g} s)")
        if 0.5 * duration * f < 1:
            raise CosimError(
                f"frequency {f:g} Hz: the analysed second half of the {duration:g} s run "
                f"holds less than one period; use a duration ≥ {2 / f:g} s"
            )


def _peak_refiner(study, presets, out):
    """The engine's ``refine`` callback: more cases near each oil's peak, from every row so far,
    up to REFINE_ROUNDS rounds per oil."""
    from cosim.study.engine import case_specs

    rounds = {p: 0 for p in presets}

    def refined(done_rows):
        new = []
        for p in presets:
            pts = {r["frequency"]: r["amplitude"] for r in done_rows if r["preset"] == p}
            if rounds[p] >= REFINE_ROUNDS:
                continue
            fs = [f for f in refine_peak(pts) if f not in pts]
            if fs:
                rounds[p] += 1
                new += [{"preset": p, "frequency": f} for f in fs]
        return case_specs(study, new, out)

    return refined


def _frequency_rows(raw, presets, out, response) -> list[dict]:
    """The sweep's rows from the engine's, by oil then frequency (with the traces when kept)."""
    rows = []
    for r in raw:
        row = _preset_row(r, r["preset"])
        row.update(frequency=r["frequency"], amplitude=r["amplitude"])
        if out is not None:
            row["time"], row["response"] = _trace(out / f"{r['preset']}_{r['frequency']:g}Hz", response)
        rows.append(row)
    order = {p: i for i, p in enumerate(presets)}
    rows.sort(key=lambda r: (order[r["preset"]], r["frequency"]))
    return rows


def _amplitude_peaks(rows, presets) -> dict:
    """Each oil's largest finite amplitude: its frequency, amplitude, and whether it sits at an end
    of the frequencies run."""
    peaks = {}
    for p in presets:
        pts = [(r["frequency"], r["amplitude"]) for r in rows if r["preset"] == p and math.isfinite(r["amplitude"])]
        if pts:
            f_pk, a_pk = max(pts, key=lambda x: x[1])
            peaks[p] = {
                "frequency": f_pk,
                "amplitude": a_pk,
                "at_grid_end": f_pk in (min(x[0] for x in pts), max(x[0] for x in pts)),
            }
    return peaks


def _frequency_table(rows, presets, frequencies, peaks, amp, valve, response, refine: bool) -> list[str]:
    """The Markdown table (frequency × oil, refined frequencies starred) and the peak lines."""
    done = {(r["preset"], r["frequency"]): r for r in rows}
    grid = sorted({r["frequency"] for r in rows} | {float(f) for f in frequencies})
    lines = [
        f"Sine input {amp:g} V on {valve}; amplitude of {response} at the input frequency [bar]"
        + (" (frequencies refined near each oil's peak marked *)" if refine else ""),
        "",
        "| f [Hz] | " + " | ".join(presets) + " |",
        "|---|" + "---|" * len(presets),
    ]
    base = {float(f) for f in frequencies}
    for f in grid:
        cells = []
        for p in presets:
            r = done.get((p, f))
            cells.append(f"{r['amplitude'] / 1e5:.4f}" if r and math.isfinite(r["amplitude"]) else "–")
        lines.append(f"| {f:g}{'' if f in base else '*'} | " + " | ".join(cells) + " |")
    if peaks:
        lines.append("")
        for p, pk in peaks.items():
            where = " (at the end of the grid: the resonance may lie outside it)" if pk["at_grid_end"] else ""
            lines.append(f"peak {p}: {pk['amplitude'] / 1e5:.4f} bar at {pk['frequency']:.4g} Hz{where}")
    return lines


def _frequency_plots(result: StudyResult, rows, out: Path, response, amp, valve) -> None:
    """frequency_response.png and, Fig. 5, the spectrum of one run (the first oil, the frequency
    nearest 5 Hz), added to ``result.files``."""
    from cosim.output.plots import plot_frequency_response, plot_spectrum

    plot_frequency_response(result.rows, response, out / "frequency_response.png", amplitude=amp, valve=valve)
    result.files["plot"] = out / "frequency_response.png"
    first = [r for r in rows if r["preset"] == rows[0]["preset"] and len(r["time"]) > 4]
    if first:
        r5 = min(first, key=lambda r: abs(r["frequency"] - 5.0))
        t, y = np.asarray(r5["time"]), np.asarray(r5["response"])
        fr, am = spectrum(t, y, t_start=0.5 * (t[-1] + t[0]))
        plot_spectrum(fr, am, r5["frequency"], response, out / "spectrum.png", case=r5["preset"])
        result.files["spectrum"] = out / "spectrum.png"


def frequency_response(
    model=None,
    *,
    presets=None,
    fmus: dict | None = None,
    frequencies=None,
    duration: float | None = None,
    macro_step: float | None = None,
    scheme=DEFAULT_SCHEME,
    amplitude: float | None = None,
    jobs: int | None = None,
    output_dir=None,
    progress: bool | None = None,
    refine: bool = True,
) -> StudyResult:
    """Seed 001 Figs. 5 and 7: sine inputs at each frequency for each oil; the amplitude
    (Pa) of the observed pressure at the input frequency, from the Fourier coefficient over
    whole periods of the second half of each run. ``refine``: after the grid, each oil's
    peak is bracketed more closely (``refine_peak``, up to REFINE_ROUNDS rounds), so that the
    peak's height and position do not come from the grid's spacing."""
    from cosim.study.engine import case_specs

    if jobs is not None and jobs < 1:  # before anything is built or written
        raise CosimError(f"--jobs {jobs}: must be ≥ 1")
    model_file, binding, presets, fmus, valve, response = _resolve(model, presets, fmus)
    st = binding.studies
    frequencies = list(st.frequencies if frequencies is None else frequencies)
    if not frequencies or not all(f > 0 for f in frequencies):
        raise CosimError(f"frequencies {frequencies} must be a non-empty list of values > 0 Hz")
    duration = st.sine_duration if duration is None else float(duration)
    H = macro_step or binding.macro_step
    _check_frequencies(frequencies, duration, H)
    amp = st.sine_amplitude if amplitude is None else amplitude
    scheme = Scheme.parse(scheme) if isinstance(scheme, str) else scheme
    responses = [{"name": "amplitude", "signal": response, "kind": "amplitude", "window": None, "frequency": None}]
    folder = OutputFolder.checked(output_dir, log=_log)  # before any case runs
    with folder if folder is not None else nullcontext():
        out = folder.path if folder is not None else None  # the working folder (OutputFolder)
        if folder is not None:
            folder.started = True
        study = _preset_study(
            model_file,
            [f"{valve}=sine:{amp!r}:{frequencies[0]!r}"],
            duration,
            H,
            scheme,
            fmus,
            {"preset": presets, "frequency": [float(f) for f in frequencies]},
            responses,
            lambda c: f"{c['preset']}_{c['frequency']:g}Hz",
            out,
        )
        specs = case_specs(study, study.cases, out)
        raw, interrupted, total = _engine_rows(
            study, specs, jobs, progress, "freq-response ", _peak_refiner(study, presets, out) if refine else None
        )
        with deferred_interrupt(force=False):  # the cases are done: a Ctrl-C now waits for the tables
            rows = _frequency_rows(raw, presets, out, response)
            peaks = _amplitude_peaks(rows, presets)
            lines = _frequency_table(rows, presets, frequencies, peaks, amp, valve, response, refine)
            result = _sweep_result(lines, rows, total, interrupted, out)
            result.extra["peaks"] = peaks
            if out is not None and rows:
                _frequency_plots(result, rows, out, response, amp, valve)
            if folder is not None:
                _committed(result, folder)
    return result
