"""Errors of the co-simulation master, in hydrocosim's one hierarchy (fmu_build.errors):
the CLI prints their message and exits with their class's exit code."""

from __future__ import annotations

from fmu_build.errors import FmuCrashed, HydrocosimError, InputError, RunFailure


class CosimError(InputError):
    """Bad input (model file, binding, input file, option) — the message names the problem."""


class DivergenceError(CosimError):
    """A run left the physically meaningful range; results up to ``time`` are kept."""

    exit_code = RunFailure.exit_code  # a CosimError for its callers, but no bad input

    def __init__(self, message: str, time: float, variable: str, value: float, row: int | None = None):
        super().__init__(message)
        self.time = time
        self.variable = variable
        self.value = value
        self.row = row  # the first bad row of the checked block of rows, when known
        self.details: dict = {}  # where (FMU or mechanics) and the likely cause, for the summary


class StepDiscarded(CosimError):
    """fmi2DoStep(time, step) answered fmi2Discard (FMI 2.0.4 4.2.3): the FMU computed only
    part of the step. ``terminated``: it asks to end the run (fmi2Terminated), which ends
    the run cleanly at the last step both sides completed; otherwise a master that can
    roll the FMU back redoes the step shorter. ``last_time``: fmi2LastSuccessfulTime, or
    None where the FMU does not give it; ``log``: the FMU's last messages."""

    exit_code = RunFailure.exit_code

    def __init__(
        self, message: str, fmu: str, time: float, step: float, terminated: bool, last_time: float | None, log: str = ""
    ):
        super().__init__(message)
        self.fmu, self.time, self.step = fmu, time, step
        self.terminated, self.last_time, self.log = terminated, last_time, log

    def __reduce__(self):
        return type(self), (str(self), self.fmu, self.time, self.step, self.terminated, self.last_time, self.log)


class RunInterrupted(KeyboardInterrupt):
    """Ctrl-C during a run: the rows computed so far are written and flushed, and
    ``result`` holds them with the summary ("stopped": "interrupted at t = …"). A
    KeyboardInterrupt, so a loop or sweep over runs stops as the user asked."""

    def __init__(self, result):  # a cosim.stepping.master.RunResult
        super().__init__(result.summary.get("stopped", "interrupted"))
        self.result = result

    def __reduce__(self):  # crosses process boundaries (sweep workers) with its result
        return type(self), (self.result,)


__all__ = ["HydrocosimError", "CosimError", "FmuCrashed", "DivergenceError", "StepDiscarded", "RunInterrupted"]
