"""The mechanics interface: what the master asks of the mechanics of a machine, so that
any engine that answers it plugs in the same way (``CoSimulation(..., simulator=...)``,
the couplings of cosim/stepping/schemes.py, the step loop of cosim/stepping/machine_run.py).

The semi-recursive multibody engine (cosim/multibody ``Simulator``) is the built-in
one, registered as 'semi-recursive'; a mechanics FMU — the one built from the same model
file (docs/mechanics_fmu.md), or a third-party one given its variable names — is the
engine 'fmu' (cosim/machine/fmu_mechanics.py). Any other engine is an object with the
members of ``Mechanics`` registered under its own name (``register_mechanics``); all are
made by ``make_mechanics``. A drive is a bound actuator (index i < n_actuators) or a
joint driven by a motor (n_actuators + its coordinate index), as ``Model.drive_index``
numbers them; every array is SI and updated in place (the couplings hold views).

Optional members: ``static_actuator_forces`` (without it, start with ``equilibrium=False``),
``marker_positions`` and ``body_poses`` (the plots' snapshots), and ``drive_positions``/``drive_rates`` as live
buffers refreshed by every step (else ``drive_positions_rates()`` is called).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Mechanics(Protocol):
    """The mechanics of a machine, stepped by a coupling (module text)."""

    @property
    def t(self) -> float:
        """s, the time of the state."""

    z: np.ndarray  # joint coordinates (rad or m), updated in place by every step
    zd: np.ndarray  # their rates
    drive_forces: np.ndarray  # the drives' forces (N) or torques (N m), held over a step

    def set_state(self, z: Any, zd: Any = None, t: float = 0.0) -> None:
        """Put the mechanics at z, zd (default at rest) and time t (a start, or a rollback)."""

    def step_rk4(self, h: float) -> None:
        """One step of h with the drive forces held (RK4 in the semi-recursive engine)."""

    def drive_positions_rates(self) -> tuple[np.ndarray, np.ndarray]:
        """(positions, rates) of every drive: actuator lengths and rates, then joint coordinates and rates."""

    def constraint_violation(self) -> float:
        """max |Phi| (m) of the closed loops at the current state (0 for an open tree): a divergence check."""


MechanicsFactory = Callable[..., Any]
_ENGINES: dict[str, MechanicsFactory] = {}


def register_mechanics(name: str) -> Callable[[MechanicsFactory], MechanicsFactory]:
    """Decorator: ``factory(model, **settings)`` makes the mechanics engine ``name``."""

    def add(factory: MechanicsFactory) -> MechanicsFactory:
        _ENGINES[name] = factory
        return factory

    return add


def engines() -> tuple[str, ...]:
    return tuple(_ENGINES)


def make_mechanics(model: Any, engine: str = "semi-recursive", **settings: Any) -> Mechanics:
    """The mechanics ``engine`` of ``model``; a CosimError names the engines there are."""
    from cosim.errors import CosimError

    try:
        factory = _ENGINES[engine]
    except KeyError:
        raise CosimError(f"mechanics engine {engine!r} unknown; allowed: {', '.join(_ENGINES)}") from None
    mechanics = factory(model, **settings)
    if not isinstance(mechanics, Mechanics):
        raise CosimError(
            f"mechanics engine {engine!r}: {type(mechanics).__name__} lacks members of the "
            f"mechanics interface (cosim/machine/mechanics.py)"
        )
    return mechanics


@register_mechanics("semi-recursive")
def semi_recursive(model: Any, **settings: Any) -> Mechanics:
    """The built-in engine: the semi-recursive multibody Simulator (its C kernel)."""
    from cosim.multibody import Simulator

    return Simulator(model, **settings)


@register_mechanics("fmu")
def mechanics_fmu(model: Any, fmu: Any = None, **settings: Any) -> Mechanics:
    """A mechanics FMU (cosim/machine/fmu_mechanics.py): ours (``fmu-build --mechanics``) or,
    with ``names``, a third-party one."""
    from cosim.errors import CosimError
    from cosim.machine.fmu_mechanics import FmuMechanics

    if fmu is None:
        raise CosimError("mechanics engine 'fmu': give the mechanics FMU (fmu=PATH)")
    return FmuMechanics(model, fmu, **settings)
