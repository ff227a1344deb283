"""A mechanics FMU (FMI 2.0 Co-Simulation) as an engine of the mechanics interface
(cosim/machine/mechanics.py), its engine 'fmu': the drive forces are its inputs, its
joint coordinates and rates and its drives' lengths and rates are its outputs, and one
``step_rk4(h)`` is one fmi2DoStep(t, h).

``MechanicsNames`` says which FMU variable is which. ``our_names(model)`` are the names of
the FMU ``fmu-build --mechanics`` makes of the model file (docs/mechanics_fmu.md); a
third-party mechanics FMU gives its own. ``set_state`` puts the FMU at a state through its
initial-value parameters (fmi2Reset, the parameters, initialization at t): at the start,
and for a rollback (corrections, a redone step), which therefore re-initializes it.
``simulator``: a semi-recursive Simulator of the same model, for what an FMU does not
compute — the static forces of the equilibrium start and the poses of the plots (the
FMU's state copied into it); without it, start with ``equilibrium=False`` and no plots.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from cosim.errors import CosimError


@dataclass(frozen=True)
class MechanicsNames:
    """The FMU variables of a mechanics, in the master's orders: coordinates (and their
    rates), drives (bound actuators, then one per joint coordinate, as Model.drive_index)."""

    coordinates: tuple[str, ...]
    rates: tuple[str, ...]
    drive_forces: tuple[str, ...]  # inputs
    drive_positions: tuple[str, ...]  # outputs: actuator lengths, then joint coordinates
    drive_rates: tuple[str, ...]
    initial: tuple[str, ...] = ()  # parameters: initial coordinates and rates (set_state)
    initial_rates: tuple[str, ...] = ()
    constraint_violation: str | None = None


def our_names(model: Any) -> MechanicsNames:
    """The variable names of the FMU that ``fmu-build --mechanics`` builds of ``model``."""
    joints = [j for j in model.joints if j.type != "fixed"]
    coords = tuple(model.coordinate_names)
    acts = tuple(model.actuator_names)
    return MechanicsNames(
        coordinates=coords,
        rates=tuple(f"{n}.rate" for n in coords),
        drive_forces=tuple(f"{a}.force" for a in acts)
        + tuple(f"{j.name}.{'torque' if j.type == 'revolute' else 'force'}" for j in joints),
        drive_positions=tuple(f"{a}.length" for a in acts) + coords,
        drive_rates=tuple(f"{a}.strokeRate" for a in acts) + tuple(f"{n}.rate" for n in coords),
        initial=tuple(f"{n}.initial" for n in coords),
        initial_rates=tuple(f"{n}.initialRate" for n in coords),
        constraint_violation="mechanics.constraintViolation",
    )


class FmuMechanics:
    """A mechanics FMU behind the mechanics interface (module text)."""

    def __init__(
        self,
        model: Any,
        fmu: Any,
        *,
        names: MechanicsNames | None = None,
        simulator: Any = None,
        instance_name: str = "mechanics",
    ) -> None:
        from cosim.fmi.slaves import make_slave

        self.model = model
        self.names = n = names if names is not None else our_names(model)
        nd = len(n.coordinates)
        if len(n.rates) != nd or len({len(n.drive_positions), len(n.drive_forces), len(n.drive_rates)}) != 1:
            raise CosimError("mechanics FMU names: one rate per coordinate, one position and rate per drive")
        self.slave = make_slave(fmu, instance_name=instance_name)
        extra = [n.constraint_violation] if n.constraint_violation else []
        self.slave.bind(list(n.drive_forces), [*n.coordinates, *n.rates, *n.drive_positions, *n.drive_rates, *extra])
        out = self.slave.outputs
        nq = len(n.drive_positions)
        self._z_out, self._zd_out = out[:nd], out[nd : 2 * nd]
        self._L_out, self._Ld_out = out[2 * nd : 2 * nd + nq], out[2 * nd + nq : 2 * nd + 2 * nq]
        self._violation = out[2 * nd + 2 * nq :]
        self.drive_forces = self.slave.inputs  # written by the couplings, sent by each step
        self.z, self.zd = np.zeros(nd), np.zeros(nd)
        self.simulator = simulator
        self._t = 0.0

    @property
    def t(self) -> float:
        return self._t

    def set_state(self, z: Any, zd: Any = None, t: float = 0.0) -> None:
        n = self.names
        z = np.asarray(z, float).reshape(-1)
        zd = np.zeros_like(z) if zd is None else np.asarray(zd, float).reshape(-1)
        if z.shape != self.z.shape or zd.shape != self.z.shape:
            raise ValueError(f"z and zd must have {self.z.size} entries, got {z.shape} and {zd.shape}")
        if not n.initial:
            raise CosimError(
                f"FMU {self.slave.path.name}: no initial-value parameters named for the "
                f"mechanics' coordinates (MechanicsNames.initial): it cannot be put at a state"
            )
        if self.slave.initialized:
            self.slave.reset()
        values = dict(zip(n.initial, z.tolist(), strict=True))
        values.update(zip(n.initial_rates, zd.tolist(), strict=True))
        self.slave.set_parameters(values)
        self.slave.initialize(float(t))
        self._t = float(t)
        self._read()

    def step_rk4(self, h: float) -> None:
        self.slave.set_inputs()
        self.slave.do_step(self._t, h)
        self.slave.get_outputs()
        self._t += h
        self._read()

    def _read(self) -> None:
        self.z[:] = self._z_out
        self.zd[:] = self._zd_out

    def drive_positions_rates(self) -> tuple[np.ndarray, np.ndarray]:
        return np.array(self._L_out), np.array(self._Ld_out)

    def constraint_violation(self) -> float:
        return float(self._violation[0]) if self._violation.size else 0.0

    # ---- what the FMU does not compute: from the simulator, when given -----------------
    def _engine(self, what: str) -> Any:
        if self.simulator is None:
            raise CosimError(
                f"FMU {self.slave.path.name}: a mechanics FMU gives no {what}; pass the "
                f"model's Simulator (simulator=), or start with equilibrium=False"
            )
        self.simulator.set_state(self.z, self.zd, self._t)
        return self.simulator

    def static_actuator_forces(self, z: Any, joints: Any = ()) -> np.ndarray:
        return self._engine("static forces").static_actuator_forces(z, joints=joints)

    def marker_positions(self) -> dict:
        return self._engine("poses").marker_positions()

    def body_poses(self) -> dict:
        return self._engine("poses").body_poses()

    def close(self) -> None:
        self.slave.close()
