"""hydrocosim's co-simulation master: multibody mechanics (cosim.multibody) coupled
with a hydraulics FMU through the [cosim] binding of a model file.

Public API (each `cosim` command is a thin layer over one of these):

    run_cosim(model=None, *, fmu=None, preset=None, inputs=None, duration=None,
              macro_step=None, scheme=..., parameters=None, output_dir=None, ...) -> RunResult
    sweep_air(model=None, *, presets=None, duration=None, jobs=None, output_dir=None, ...) -> StudyResult
    frequency_response(model=None, *, presets=None, frequencies=None, jobs=None, ...) -> StudyResult
"""
from .api import run_cosim
from .errors import CosimError, DivergenceError, RunInterrupted
from .inputs import Commands, Sine, Step, Table, read_commands_csv, sine_input, step_input, zero_input
from .master import DEFAULT_SCHEME, CoSimulation, RunResult, Scheme
from .slave import FmuSlave
from .studies import StudyResult, frequency_response, sweep_air

__all__ = ["run_cosim", "sweep_air", "frequency_response", "Scheme", "DEFAULT_SCHEME", "RunResult",
           "StudyResult", "CoSimulation", "FmuSlave", "Commands", "Step", "Sine", "Table", "step_input",
           "sine_input", "zero_input", "read_commands_csv", "CosimError", "DivergenceError", "RunInterrupted"]
