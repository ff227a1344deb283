"""The error estimate of cosim/stepping/adaptive.py (docs/adaptive.md, A1 and A2) read from a
fixed-step run's rows, for its summary (``macro_step_error``): the largest force error of a
macro step, relative to the force, with its time and actuator."""

from __future__ import annotations

import math

import numpy as np

from cosim.stepping.energy import BlockSteps, block_steps

ATOL_FLOOR = 1.0  # N: the force scale's floor (a drive whose forces are all near zero)


def interface_stiffness(cosim) -> np.ndarray:
    """k_j, the actuators' hydraulic stiffness from the stable-step estimate (cosim/stepping/stability.py);
    0 where there is none (the motion-mismatch term (A2) is then absent)."""
    n = cosim.n_act
    rows = (getattr(cosim, "stable_step", None) or {}).get("actuators") or []
    k = np.array([r["stiffness_N_per_m"] for r in rows], float) if len(rows) == n else np.zeros(n)
    return np.where(np.isfinite(k) & (k > 0), k, 0.0)


class StepErrorTrace:
    """The fixed step's largest error estimate (A1, and A2 where the stiffness is known) over the
    rows of a run, for its summary: per block, vectorised, as cosim/stepping/energy.py reads the
    rows (it needs a row per macro step, a scheme without corrections and no interface Jacobian,
    whose damper force is not in the rows)."""

    def __init__(self, energy, strategy, H: float, stiffness) -> None:
        self.strategy, self.H = strategy, H
        self.c_x, self.c_v, self.c_F = energy.c_x, energy.c_v, energy.c_F
        self.names = energy.names
        self.reason = energy.reason or ("not with the interface Jacobian" if energy.loop_work is not None else None)
        self.k = np.asarray(stiffness, float)
        self.carry = None
        self.worst = (0.0, 0.0, math.nan, "")  # relative, N, time, actuator

    def add(self, rows: np.ndarray, steps: BlockSteps | None = None) -> None:
        """The block's steps: ``steps``, those the energy books have just read from the same
        rows after the same carry (InterfaceEnergy.last_steps), or computed here."""
        if self.reason is not None or rows.shape[0] == 0:
            return
        st = (
            steps
            if steps is not None
            else block_steps(self.strategy, self.H, self.c_x, self.c_v, self.c_F, self.carry, rows)
        )
        R, j = st.R, st.j
        self.carry = R[-2:].copy()
        if j.size == 0:
            return
        F_k, F_k1, held, d, dx = st.F_k, st.F_k1, st.held, st.d, st.dx
        e = np.abs(held - 0.5 * (F_k + F_k1)) + self.k * np.abs(d - dx)  # (A1) + (A2), N
        rel = e / np.maximum(np.maximum(np.abs(F_k), np.abs(F_k1)), ATOL_FLOOR)
        r, a = np.unravel_index(int(np.argmax(rel)), rel.shape)
        if rel[r, a] > self.worst[0]:
            self.worst = (float(rel[r, a]), float(e[r, a]), float(R[j[r], 0]), self.names[a])

    def summary(self) -> dict:
        if self.reason is not None:
            return {"available": False, "reason": self.reason}
        rel, e, t, name = self.worst
        return {"available": True, "largest_relative": rel, "largest_N": e, "at_s": t, "actuator": name}


def format_step_error(e: dict | None) -> str | None:
    """The printed summary's line (None when the section is absent or not computed)."""
    if not e or not e.get("available"):
        return None
    return (
        f"largest macro-step force error (estimate, docs/adaptive.md): {e['largest_N']:.3g} N, "
        f"{100 * e['largest_relative']:.2g} % of the force, at t = {e['at_s']:.4g} s ({e['actuator']})"
    )
