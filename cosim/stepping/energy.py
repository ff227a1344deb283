"""The energy the coupling exchanges at each hydraulic–mechanical interface, from the step
loop's rows (per block, vectorised; nothing recorded changes). Per actuator and macro step
k → k+1, with F the FMU's force output and x the stroke in the rows:

* the work the FMU sees: ½ (F_k + F_k+1) · d_k, d_k its own motion over the step (the
  mechanics' Δx_k for gauss-seidel, H ẋ_k for jacobi: ``fmu_displacement`` of the scheme);
* the work the mechanics receive: F_held,k · Δx_k, exact for the force the scheme held over
  the step (``held_forces``); with the interface Jacobian, whose force F_mech + D (v − w)
  changes inside the step, the sum the step loop keeps of F_mech Δx + D (∫v² dt − w Δx)
  (cosim/stepping/schemes.py, ``add_mechanics_work``);
* their difference, the coupling's energy residual (docs/reliability.md), and where the FMU
  has the cylinder's areas and both chamber pressures are recorded, the piston work
  ∫ (p_A A_A − p_B A_B) · v dt, whose excess over the FMU's work is friction and end stops.

It needs a row for every macro step (record_every 1) and a scheme without corrections
(their final forces are not in the rows); otherwise the section says why it is absent.

The residual also stops a run (``check``): at the first step after which an interface's
|residual| exceeds STOP_FRACTION of the work it exchanged, Σ |F d| plus a floor of its largest
force over FLOOR_STROKE (so that the first steps of a machine at rest, which exchange almost no
work, cannot trip it). Half the exchanged work made by the coupling itself means the motion at
that interface is the coupling's, not the machine's: converged runs stay below 1e-2 and an
explicit coupling past its stable step passes 0.5 as its oscillation grows (docs/reliability.md).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from cosim.errors import DivergenceError

STOP_FRACTION = 0.5  # |residual| / exchanged work that stops a run
FLOOR_STROKE = 1e-3  # m (rad for a rotary drive): the floor's displacement at the largest force


def step_rows(R: np.ndarray, j: np.ndarray, jm1: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """R[j], R[j + 1] and R[jm1] for the steps j, a run of consecutive rows: as views of R
    where they are slices (not copies of every column; the columns taken from them are the
    same arrays, bit for bit), R[jm1] copied only where the first step repeats row 0."""
    if j.size == 0:
        return R[j], R[j + 1], R[jm1]
    lo, hi = int(j[0]), int(j[-1]) + 1
    return R[lo:hi], R[lo + 1 : hi + 1], R[lo - 1 : hi - 1] if lo >= 1 else R[jm1]


class BlockSteps(NamedTuple):
    """The macro steps of a block of rows (with the two rows carried from the block before):
    R the rows they run over, j the row each starts at, the forces at its ends, the stroke
    change dx, the force the mechanics held (``held_forces``) and the FMU's own motion d
    (``fmu_displacement``), one column per actuator; ``ends`` the block row each step ends at."""

    R: np.ndarray
    j: np.ndarray
    F_k: np.ndarray
    F_k1: np.ndarray
    F_km1: np.ndarray
    xd_k: np.ndarray
    dx: np.ndarray
    held: np.ndarray
    d: np.ndarray
    ends: np.ndarray


def block_steps(strategy, H: float, c_x, c_v, c_F, carry: np.ndarray | None, rows: np.ndarray) -> BlockSteps:
    """The steps of ``rows`` after ``carry`` (None for the run's first block): what the energy
    books and the step-error trace read from a block, computed once for both."""
    R = rows if carry is None else np.vstack((carry, rows))
    start = 0 if carry is None else carry.shape[0] - 1
    j = np.arange(start, R.shape[0] - 1)
    jm1 = np.maximum(j - 1, 0)  # the first step: F_k−1 = F_k (the loop starts so)
    at_k, at_k1, at_km1 = step_rows(R, j, jm1)
    F_k, F_k1, F_km1 = at_k[:, c_F], at_k1[:, c_F], at_km1[:, c_F]
    xd_k, xd_km1 = at_k[:, c_v], at_km1[:, c_v]
    dx = at_k1[:, c_x] - at_k[:, c_x]
    held = strategy.held_forces(F_k, F_km1, xd_k, xd_km1)
    d = strategy.fmu_displacement(dx, xd_k, H)
    ends = j + 1 - (R.shape[0] - rows.shape[0])
    return BlockSteps(R, j, F_k, F_k1, F_km1, xd_k, dx, held, d, ends)


class InterfaceEnergy:
    """Running sums of the module text over the blocks of rows of one run."""

    def __init__(self, cosim, strategy, cols: list[str], H: float, record_every: int, state=None) -> None:
        self.strategy, self.H = strategy, H
        self.names = [a.actuator for a in cosim.binding.actuators]
        self.reason = (
            "needs every macro step recorded (record_every 1)"
            if record_every != 1
            else "not for a scheme with corrections"
            if strategy.corrections
            else None
        )
        # with the interface Jacobian the force changes inside the step: the loop sums its work
        self.loop_work = state.mech_work if state is not None and getattr(state, "jacobian", False) else None
        col = {c: i for i, c in enumerate(cols)}
        self.c_x = np.array([col[f"{n}.stroke"] for n in self.names], int)
        self.c_v = np.array([col[f"{n}.strokeRate"] for n in self.names], int)
        self.c_F = np.array([col[f"{n}.force"] for n in self.names], int)
        self.pistons = {}  # actuator index → (column A, area A, column B, area B)
        for j, a in enumerate(cosim.binding.actuators):
            comp = a.force.rsplit(".", 1)[0]
            areas = [f"{comp}.areaA", f"{comp}.areaB"]
            if len(a.pressures) == 2 and all(p in col for p in a.pressures) and all(cosim.slave.has(n) for n in areas):
                A = [cosim.parameter_value(n, cosim.initial_parameters) for n in areas]
                self.pistons[j] = (col[a.pressures[0]], A[0], col[a.pressures[1]], A[1])
        na = len(self.names)
        self.fmu, self.mech, self.piston, self.scale, self.f_max = (np.zeros(na) for _ in range(5))
        self.carry = None  # the last two rows of the previous block
        self._memo = None  # (key, _steps of the block last checked)
        self.last_steps: BlockSteps | None = None  # the steps of the block last added

    def _steps(self, rows: np.ndarray):
        """Per step of the block (with the carried rows before it): its BlockSteps, the work
        the FMU sees and the work the mechanics receive. The check of a block and its add
        read the same rows after the same carry: the second takes the first's arrays (the
        memo is keyed by the rows' buffer, their shape and the carry, and ends at the add)."""
        key = (rows.__array_interface__["data"][0], rows.shape, rows.strides, id(self.carry))
        if self._memo is not None and self._memo[0] == key:
            return self._memo[1]
        st = block_steps(self.strategy, self.H, self.c_x, self.c_v, self.c_F, self.carry, rows)
        out = (st, 0.5 * (st.F_k + st.F_k1) * st.d, st.held * st.dx)
        self._memo = (key, out)
        return out

    def check(self, rows: np.ndarray, times: np.ndarray) -> DivergenceError | None:
        """The first row of the block after which an interface's residual passes the stop bound
        (module text), as a divergence at that row; None if none does. Nothing is summed."""
        if self.reason is not None or self.loop_work is not None or rows.shape[0] == 0:
            return None
        st, seen, given = self._steps(rows)
        j, ends = st.j, st.ends
        if j.size == 0:
            return None
        residual = self.fmu - self.mech + np.cumsum(seen - given, axis=0)
        work = self.scale + np.cumsum(np.abs(seen), axis=0)
        f_max = np.maximum.accumulate(np.maximum(np.abs(rows[:, self.c_F]), self.f_max), axis=0)
        bound = STOP_FRACTION * (work + FLOOR_STROKE * f_max[np.maximum(ends, 0)])
        bad = np.abs(residual) > bound
        if not bad.any():
            return None
        k, i = np.unravel_index(np.argmax(bad), bad.shape)  # the first step, then the first interface
        row, name = int(ends[k]), self.names[i]
        msg = (
            f"diverged at t = {times[row]:.6g} s: the energy residual of the coupling at {name} is "
            f"{residual[k, i]:.4g} J, more than {STOP_FRACTION:g} of the {work[k, i]:.4g} J it exchanged"
        )
        e = DivergenceError(msg, float(times[row]), f"{name}.energyResidual", float(residual[k, i]), row)
        e.interface = {"actuator": name, "residual_J": float(residual[k, i]), "work_J": float(work[k, i])}
        return e

    def add(self, rows: np.ndarray) -> None:
        self.last_steps = None
        if self.reason is not None or rows.shape[0] == 0:
            return
        st, seen, given = self._steps(rows)
        self._memo, self.last_steps = None, st
        R, j, d = st.R, st.j, st.d
        self.carry = R[-2:].copy()
        self.f_max = np.maximum(self.f_max, np.abs(rows[:, self.c_F]).max(axis=0))
        if j.size == 0:
            return
        self.fmu += seen.sum(axis=0)
        self.scale += np.abs(seen).sum(axis=0)
        self.mech += given.sum(axis=0)
        for i, (ca, area_a, cb, area_b) in self.pistons.items():
            P = R[:, ca] * area_a - R[:, cb] * area_b
            self.piston[i] += float((0.5 * (P[j] + P[j + 1]) * d[:, i]).sum())

    def summary(self) -> dict:
        """The summary's ``energy`` section."""
        if self.reason is not None:
            return {"available": False, "reason": self.reason}
        if self.loop_work is not None:
            self.mech = np.array(self.loop_work)
        out = {}
        for i, n in enumerate(self.names):
            e = {
                "fmu_work_J": float(self.fmu[i]),
                "mechanics_work_J": float(self.mech[i]),
                "residual_J": float(self.fmu[i] - self.mech[i]),
                "relative_residual": float((self.fmu[i] - self.mech[i]) / self.scale[i]) if self.scale[i] > 0 else 0.0,
            }
            if i in self.pistons:
                e["piston_work_J"] = float(self.piston[i])
                e["friction_and_stops_J"] = float(self.piston[i] - self.fmu[i])
            out[n] = e
        return {"available": True, "actuators": out, "stop_fraction": STOP_FRACTION, "floor_stroke": FLOOR_STROKE}


def format_energy(energy: dict) -> str | None:
    """One line of the printed summary."""
    if not energy:
        return None
    if not energy.get("available"):
        return f"energy: not computed ({energy.get('reason')})"
    return "energy residual (FMU − mechanics work): " + ", ".join(
        f"{n} {e['residual_J']:.3g} J of {e['fmu_work_J']:.4g} J ({100 * e['relative_residual']:.2g} %)"
        for n, e in energy["actuators"].items()
    )
