"""The public entry point of a single co-simulation run: ``run_cosim``."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from cosim.errors import CosimError, RunInterrupted
from cosim.fmi.fmu_cache import ensure_fmu
from cosim.machine.binding import Binding
from cosim.machine.bound import BoundMachine, as_commands, bind_machine, default_commands, load_machine  # noqa: F401
from cosim.machine.limits import check_run_length
from cosim.output.report import run_report
from cosim.run.envelope import RunEnvelope, run_plots
from cosim.stepping.master import DEFAULT_SCHEME, RunResult, Scheme, format_summary  # noqa: F401  (format_summary: public)

MEMORY_ROWS = 20_000  # rows a run writing results.csv keeps in memory (decimated beyond; module text)


def resolve_fmu(
    binding: Binding, fmu=None, preset: str | None = None, fmu_values: dict | None = None, log=None
) -> Path:
    """The FMU to run: ``fmu`` if given, else the binding's model built (cached) with the preset."""
    if fmu is not None:
        path = Path(fmu)
        if not path.is_file():
            raise CosimError(f"FMU {path}: " + ("a folder, not an FMU file" if path.is_dir() else "no such file"))
        return path
    source = binding.fmu_model()
    if source is None:
        raise CosimError(f"{binding.source}: [cosim] names no 'fmu' to build; pass an FMU file (--fmu)")
    preset = preset if preset is not None else binding.default_preset
    return ensure_fmu(source, preset, fmu_values, log=log)


def run_cosim(
    model=None,
    *,
    fmu=None,
    preset: str | None = None,
    inputs=None,
    duration: float | None = None,
    macro_step: float | None = None,
    scheme: Scheme | str = DEFAULT_SCHEME,
    parameters: dict | None = None,
    output_dir=None,
    plots: bool = True,
    progress: bool | None = None,
    record_every: int = 1,
    z0=None,
    equilibrium: bool = True,
    fmu_values: dict | None = None,
    log=None,
    loop: str = "auto",
    record=(),
    interface_jacobian: bool | None = None,
    formats=("csv",),
    report: bool | None = None,
    adaptive=None,
) -> RunResult:
    """Co-simulate a machine with its hydraulics FMU.

    model: model file path, loaded Model, or None for the shipped jib crane.
    fmu: FMU file; default: the FMU named by the model's [cosim] table, built into
        the cache with ``preset`` (default the binding's default_preset) and ``fmu_values``.
    inputs: Commands, {valve: signal}, a CSV path (time,lift.u,tilt.u), or None for the
        binding's step input. duration, macro_step in s (defaults from the binding).
    scheme: Scheme or text ``COUPLING[/FORCES][+CORRECTIONS]``.
    interface_jacobian: True/False sets the scheme's interface Jacobian (the FMU's dF/dv
        integrated by the mechanics, docs/theory.md); None keeps the scheme's (default off).
    parameters: FMU parameters set at start (after the binding's).
    output_dir: if given, results.csv (written incrementally), summary.json and PNG plots,
        written into a hidden sibling folder and moved into place when the run ends
        (finished, diverged or interrupted), replacing a previous run's folder whole; a
        second run into the same folder meanwhile is refused. Every row goes to the file;
        the RunResult then keeps at most MEMORY_ROWS rows (every n-th, summary peaks exact)
        — read the file (cosim.output.results.read_results) for all of them.
    progress: progress bar on stderr (default: when stderr is a terminal).
    loop: "auto" (the compiled macro-step loop wherever the scheme has one, else the
        Python steps), "compiled" or "python" (the readable reference; the same rows).
    formats: the results files, "csv", "mat" (the Modelica/Dymola MAT v4 result format) and
        "parquet" (with pyarrow), one or several (a sequence or "csv,mat"): results.csv,
        results.mat, results.parquet, each written in blocks as the run goes
        (cosim/output/formats.py); read any back with cosim.output.read_results.
    report: report.html in the output folder (cosim/output/report.py: the series, the machine
        animated, the circuit diagram, the summary; one offline page); None: as ``plots``.
    adaptive: a cosim.stepping.adaptive.StepControl (rtol, atol, step bounds): the
        error-controlled macro step from macro_step on, rows at the accepted steps
        (docs/adaptive.md); None: the fixed macro step.
    record: FMU outputs recorded besides the binding's ``record`` (e.g. ``pump.Q`` for a
        study's energy response); names that are no FMU output (commands, mechanics
        signals: recorded anyway) or that it records already are passed over.
    Returns a RunResult (columns, data, summary; .error holds a DivergenceError if the
    run stopped early — its rows up to then are kept). Ctrl-C raises RunInterrupted (a
    KeyboardInterrupt) after results.csv, summary.json and the plots of the rows so far
    are written; its ``result`` holds them."""
    machine = bind_machine(model, inputs=inputs, parameters=parameters, record=record)
    binding = machine.binding
    duration = binding.duration if duration is None else float(duration)
    macro_step = binding.macro_step if macro_step is None else float(macro_step)
    duration, macro_step = check_run_length(duration, macro_step)
    if isinstance(record_every, bool) or not isinstance(record_every, int) or record_every < 1:
        raise CosimError(f"record every {record_every!r} macro steps (--record-every): must be a whole number ≥ 1")
    if adaptive is not None:
        adaptive.check_run(duration)
    scheme = Scheme.parse(scheme) if isinstance(scheme, str) else scheme
    if interface_jacobian is None and binding.interface_jacobian:
        interface_jacobian = True  # the model file's default ([cosim] interface_jacobian)
    if interface_jacobian is not None:
        scheme = dataclasses.replace(scheme, interface_jacobian=interface_jacobian)
    # everything about the input is checked before the output folder is touched
    report = plots if report is None else report
    envelope = RunEnvelope(output_dir, log=log, plots=plots, gate=True, formats=formats, report=bool(report))
    with envelope:
        return _run(
            machine,
            duration,
            macro_step,
            scheme,
            fmu,
            preset,
            envelope,
            progress,
            record_every,
            z0,
            equilibrium,
            fmu_values,
            log,
            loop,
            adaptive,
        )


def _run(
    machine: BoundMachine,
    duration,
    macro_step,
    scheme,
    fmu,
    preset,
    envelope: RunEnvelope,
    progress,
    record_every,
    z0,
    equilibrium,
    fmu_values,
    log,
    loop="auto",
    adaptive=None,
) -> RunResult:
    """run_cosim after its checks, inside its open envelope (cosim/run/envelope.py): the
    folder is moved into place at the end (also when the run diverged or was interrupted).
    Ctrl-C stops the set-up or the step loop; from the loop's last step on it waits for the
    files (the master holds the envelope's gate when its loop ends)."""
    fmu_path = resolve_fmu(machine.binding, fmu, preset, fmu_values, log=log)
    from cosim.fmi.worker import open_slave

    slave = open_slave(fmu_path)
    closers = []  # the extra FMUs of a system ([[cosim.fmus]])
    interrupted = None
    try:
        cs = machine.cosimulation(slave, log=log)
        closers.append(cs.close_system)
        cs.start(z0=z0, parameters=machine.parameters, equilibrium=equilibrium)
        writer = envelope.results_writer(cs.columns(), cs.column_info())
        bar = envelope.progress_bar(duration, "cosim ", progress)
        try:
            result = cs.run(
                machine.commands,
                duration,
                macro_step,
                scheme,
                writer=writer,
                progress=bar,
                record_every=record_every,
                snapshot_times=envelope.snapshot_times(duration),
                memory_rows=MEMORY_ROWS if writer is not None else None,
                on_loop_end=envelope.hold,
                loop=loop,
                adaptive=adaptive,
            )
        except RunInterrupted as stop:  # Ctrl-C: write what was computed, then stop the caller
            result, interrupted = stop.result, stop
        finally:
            bar.close()
    finally:
        envelope.close_writer()
        for close in closers:
            close()
        slave.close()
    result.summary["model"] = str(machine.source)
    # summary and plots complete the folder (a Ctrl-C now waits for them: the gate is held;
    # a second one skips the plots), then it moves into place as one consistent run
    interrupted = envelope.complete(
        result,
        run_plots(result, machine.model, cs.binding),
        interrupted,
        on_interrupt=lambda: RunInterrupted(result),
        report=run_report(result, machine.model, cs.binding),
    )
    if interrupted is not None:
        raise interrupted
    return result
