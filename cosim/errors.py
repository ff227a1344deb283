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
