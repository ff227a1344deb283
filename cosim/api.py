"""The public entry point of a single co-simulation run: ``run_cosim``."""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from .binding import Binding, binding_of
from .errors import CosimError, RunInterrupted
from .limits import check_run_length
from .fmu_cache import ensure_fmu
from .inputs import Commands, read_commands_csv, step_input
from .master import DEFAULT_SCHEME, CoSimulation, RunResult, Scheme, format_summary
from .run.envelope import RunEnvelope, run_plots

MEMORY_ROWS = 20_000   # rows a run writing results.csv keeps in memory (decimated beyond; module text)


def load_machine(model=None):
    """(model, binding, path) from a model file path, a loaded Model, or None (the shipped jib crane)."""
    from .multibody import load_model

    if model is None:
        from hydrocosim_models import model_path
        model = model_path("jib_crane")
    if isinstance(model, (str, Path)):
        path = Path(model)
        from .limits import check_model_file
        check_model_file(path)   # size, nesting, element counts, [cosim]: cheap, before the parse
        loaded = load_model(path)   # a ModelFileError is a CosimError (bad input, exit 2)
        return loaded, binding_of(loaded, path), path
    path = Path(getattr(model, "source", "model"))
    return model, binding_of(model, path), path


def resolve_fmu(binding: Binding, fmu=None, preset: str | None = None, fmu_values: dict | None = None,
                log=None) -> Path:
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


def default_commands(binding: Binding) -> Commands:
    """The binding's step input (seed 001 Fig. 4a), or all valves at 0 V if it names none."""
    st = binding.studies
    valve = st.valve or (binding.command_names[0] if binding.command_names else None)
    if valve is None:
        return Commands({})
    return step_input(valve, st.step_amplitude, st.step_start, st.step_end)


def as_commands(inputs, binding: Binding) -> Commands:
    if inputs is None:
        return default_commands(binding)
    if isinstance(inputs, Commands):
        return inputs
    if isinstance(inputs, (str, Path)):
        return read_commands_csv(inputs)
    if isinstance(inputs, dict):
        return Commands(inputs)
    raise CosimError(f"inputs must be Commands, a dict valve → signal or a CSV path, got {type(inputs).__name__}")


def run_cosim(model=None, *, fmu=None, preset: str | None = None, inputs=None, duration: float | None = None,
              macro_step: float | None = None, scheme: Scheme | str = DEFAULT_SCHEME,
              parameters: dict | None = None, output_dir=None, plots: bool = True,
              progress: bool | None = None, record_every: int = 1, z0=None,
              equilibrium: bool = True, fmu_values: dict | None = None, log=None,
              loop: str = "auto", record=()) -> RunResult:
    """Co-simulate a machine with its hydraulics FMU.

    model: model file path, loaded Model, or None for the shipped jib crane.
    fmu: FMU file; default: the FMU named by the model's [cosim] table, built into
        the cache with ``preset`` (default the binding's default_preset) and ``fmu_values``.
    inputs: Commands, {valve: signal}, a CSV path (time,lift.u,tilt.u), or None for the
        binding's step input. duration, macro_step in s (defaults from the binding).
    scheme: Scheme or text ``COUPLING[/FORCES][+CORRECTIONS]``.
    parameters: FMU parameters set at start (after the binding's).
    output_dir: if given, results.csv (written incrementally), summary.json and PNG plots,
        written into a hidden sibling folder and moved into place when the run ends
        (finished, diverged or interrupted), replacing a previous run's folder whole; a
        second run into the same folder meanwhile is refused. Every row goes to the file;
        the RunResult then keeps at most MEMORY_ROWS rows (every n-th, summary peaks exact)
        — read the file (cosim.results.read_results) for all of them.
    progress: progress bar on stderr (default: when stderr is a terminal).
    loop: "auto" (the compiled macro-step loop wherever the scheme has one, else the
        Python steps), "compiled" or "python" (the readable reference; the same rows).
    record: FMU outputs recorded besides the binding's ``record`` (e.g. ``pump.Q`` for a
        study's energy response); names that are no FMU output (commands, mechanics
        signals: recorded anyway) or that it records already are passed over.
    Returns a RunResult (columns, data, summary; .error holds a DivergenceError if the
    run stopped early — its rows up to then are kept). Ctrl-C raises RunInterrupted (a
    KeyboardInterrupt) after results.csv, summary.json and the plots of the rows so far
    are written; its ``result`` holds them."""
    model, binding, model_file = load_machine(model)
    commands = as_commands(inputs, binding)
    duration = binding.duration if duration is None else float(duration)
    macro_step = binding.macro_step if macro_step is None else float(macro_step)
    duration, macro_step = check_run_length(duration, macro_step)
    if isinstance(record_every, bool) or not isinstance(record_every, int) or record_every < 1:
        raise CosimError(f"record every {record_every!r} macro steps (--record-every): must be a whole number ≥ 1")
    scheme = Scheme.parse(scheme) if isinstance(scheme, str) else scheme
    # everything about the input is checked before the output folder is touched
    commands.sample(list(binding.command_names), np.zeros(1))   # valve names (one message)
    envelope = RunEnvelope(output_dir, log=log, plots=plots, gate=True)
    with envelope:
        return _run(model, binding, model_file, commands, duration, macro_step, scheme, fmu, preset,
                    parameters, envelope, progress, record_every, z0, equilibrium, fmu_values, log, loop, record)


def _run(model, binding, model_file, commands, duration, macro_step, scheme, fmu, preset, parameters,
         envelope: RunEnvelope, progress, record_every, z0, equilibrium, fmu_values, log, loop="auto",
         record=()) -> RunResult:
    """run_cosim after its checks, inside its open envelope (cosim/run/envelope.py): the
    folder is moved into place at the end (also when the run diverged or was interrupted).
    Ctrl-C stops the set-up or the step loop; from the loop's last step on it waits for the
    files (the master holds the envelope's gate when its loop ends)."""
    fmu_path = resolve_fmu(binding, fmu, preset, fmu_values, log=log)
    from .slave import FmuSlave

    slave = FmuSlave(fmu_path)
    if record and binding.record is not None:   # None records every output already
        outputs = {v.name for v in slave.model_description.modelVariables if v.causality in ("output", "local")}
        binding = replace(binding, record=tuple(dict.fromkeys(
            (*binding.record, *(r for r in record if r in outputs)))))
    closers = []   # the extra FMUs of a system ([[cosim.fmus]])
    interrupted = None
    try:
        cs = CoSimulation(model, binding, slave, log=log)
        closers.append(cs.close_system)
        cs.start(z0=z0, parameters=parameters, equilibrium=equilibrium)
        writer = envelope.results_writer(cs.columns())
        bar = envelope.progress_bar(duration, "cosim ", progress)
        try:
            result = cs.run(commands, duration, macro_step, scheme, writer=writer, progress=bar,
                            record_every=record_every, snapshot_times=envelope.snapshot_times(duration),
                            memory_rows=MEMORY_ROWS if writer is not None else None,
                            on_loop_end=envelope.hold, loop=loop)
        except RunInterrupted as stop:   # Ctrl-C: write what was computed, then stop the caller
            result, interrupted = stop.result, stop
        finally:
            bar.close()
    finally:
        envelope.close_writer()
        for close in closers:
            close()
        slave.close()
    result.summary["model"] = str(model_file)
    # summary and plots complete the folder (a Ctrl-C now waits for them: the gate is held;
    # a second one skips the plots), then it moves into place as one consistent run
    interrupted = envelope.complete(result, run_plots(result, model, binding), interrupted,
                                    on_interrupt=lambda: RunInterrupted(result))
    if interrupted is not None:
        raise interrupted
    return result


__all__ = ["run_cosim", "load_machine", "resolve_fmu", "default_commands", "format_summary"]
