"""hydrocosim's co-simulation master: multibody mechanics (cosim.multibody) coupled
with a hydraulics FMU through the [cosim] binding of a model file.

Public API (each `cosim` command is a thin layer over one of these):

    run_cosim(model=None, *, fmu=None, preset=None, inputs=None, duration=None,
              macro_step=None, scheme=..., parameters=None, output_dir=None, ...) -> RunResult
    sweep_air(model=None, *, presets=None, duration=None, jobs=None, output_dir=None, ...) -> StudyResult
    frequency_response(model=None, *, presets=None, frequencies=None, jobs=None, ...) -> StudyResult
    run_study(study_file, output_dir, *, workers=None, scheduler=None, ...) -> StudyRun
    load_study(path) -> Study;  read_table(folder) -> list of rows

Every error derives from HydrocosimError (fmu_build.errors), which carries its CLI exit code.
"""

from __future__ import annotations

from fmu_build.lazy import lazy_attributes

# Public names and the submodule each comes from. They are imported on first use (PEP 562):
# `cosim --help` then loads no numpy, and each command only the modules it runs.
_EXPORTS = {
    "run_cosim": "api",
    "CosimError": "errors",
    "DivergenceError": "errors",
    "RunInterrupted": "errors",
    "HydrocosimError": "errors",
    "Commands": "machine.inputs",
    "Sine": "machine.inputs",
    "Step": "machine.inputs",
    "Table": "machine.inputs",
    "read_commands_csv": "machine.inputs",
    "sine_input": "machine.inputs",
    "step_input": "machine.inputs",
    "zero_input": "machine.inputs",
    "DEFAULT_SCHEME": "stepping.master",
    "CoSimulation": "stepping.master",
    "RunResult": "stepping.master",
    "Scheme": "stepping.master",
    "FmuSlave": "fmi.slave",
    "StudyResult": "study.presets",
    "frequency_response": "study.presets",
    "sweep_air": "study.presets",
    "run_study": "study.engine",
    "load_study": "study.engine",
    "read_table": "study.engine",
}

__all__ = [
    "run_cosim",
    "sweep_air",
    "frequency_response",
    "Scheme",
    "DEFAULT_SCHEME",
    "RunResult",
    "StudyResult",
    "CoSimulation",
    "FmuSlave",
    "Commands",
    "Step",
    "Sine",
    "Table",
    "step_input",
    "sine_input",
    "zero_input",
    "read_commands_csv",
    "CosimError",
    "DivergenceError",
    "RunInterrupted",
    "HydrocosimError",
    "run_study",
    "load_study",
    "read_table",
]


__getattr__, __dir__ = lazy_attributes(__name__, _EXPORTS, __all__, globals())
