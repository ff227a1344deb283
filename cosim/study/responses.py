"""The kinds of response a study measures on each case, and their units: shared by the study
engine (which computes them) and the study plots (which label them)."""

from __future__ import annotations

STEP_KINDS = ("d1", "d2", "d1_d2", "damping_ratio", "step_level", "t_d1", "t_d2", "settling_time")
RESPONSE_KINDS = ("max", "min", "rms", "final", "amplitude", *STEP_KINDS, "energy")


def response_unit(kind: str, signal_unit: str | None) -> str | None:
    """The SI unit of a response of ``kind`` on a signal of ``signal_unit`` (None: not known)."""
    if kind == "energy":
        return "J"
    if kind in ("t_d1", "t_d2", "settling_time"):
        return "s"
    if kind in ("d1_d2", "damping_ratio"):
        return "1"
    return signal_unit
