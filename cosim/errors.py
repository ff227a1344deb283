"""Errors of the co-simulation master; the CLI prints their message and exits with 2."""
from __future__ import annotations


class CosimError(Exception):
    """Bad input (model file, binding, input file, option) — the message names the problem."""


class DivergenceError(CosimError):
    """A run left the physically meaningful range; results up to ``time`` are kept."""

    def __init__(self, message: str, time: float, variable: str, value: float):
        super().__init__(message)
        self.time = time
        self.variable = variable
        self.value = value


class RunInterrupted(KeyboardInterrupt):
    """Ctrl-C during a run: the rows computed so far are written and flushed, and
    ``result`` holds them with the summary ("stopped": "interrupted at t = …"). A
    KeyboardInterrupt, so a loop or sweep over runs stops as the user asked."""

    def __init__(self, result):  # a cosim.master.RunResult
        super().__init__(result.summary.get("stopped", "interrupted"))
        self.result = result

    def __reduce__(self):  # crosses process boundaries (sweep workers) with its result
        return type(self), (self.result,)
