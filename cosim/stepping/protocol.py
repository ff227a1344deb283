"""The stepping protocol: what every way to advance a bound machine implements, and
the registry it is chosen from.

A stepper is started once at the start time, then advanced one macro step at a time:
``step(t, H)`` moves every part of the machine from t to t + H and says how that went
(``Status``). A stepper that can roll back saves its state at a step's start
(``save``) and goes back to it (``restore``), so that a step its FMUs discarded is
redone shorter. Steppers are registered by name (``register``) and made by
``make_stepper``. The implementations: the couplings of a machine's mechanics and
hydraulics (cosim/stepping/schemes.py, kind 'machine'), made one macro step at a time by
``CouplingStepper`` (cosim/stepping/machine_stepper.py) and a block at a time by the
step loop (cosim/stepping/machine_run.py: the compiled loop or the Python steps); a
system of FMUs such as an imported SSP (cosim/stepping/fmu_group.py, kind 'fmus');
the monolithic integrators (cosim/stepping/monolithic.py, kind 'monolithic').
"""

from __future__ import annotations

import enum
from collections.abc import Callable
from typing import Any, Protocol, runtime_checkable

from cosim.errors import StepDiscarded


class Status(enum.IntEnum):
    """How a macro step ended (the FMI 2.0 statuses a master acts on, FMI 2.0.4 4.2.3)."""

    OK = 0  # every part is at t + H
    DISCARD = 1  # a part refused the step: restore and redo it shorter, or stop
    TERMINATED = 2  # a part ended the simulation: the run ends at the last step completed


@runtime_checkable
class Stepper(Protocol):
    """One way to advance a machine over macro steps (module text)."""

    name: str

    def start(self, t0: float) -> None:
        """Initialize the parts at t0 (after their parameters are set)."""

    def step(self, t: float, H: float) -> Status:
        """Advance every part from t to t + H."""

    @property
    def can_rollback(self) -> bool:
        """Whether ``save`` and ``restore`` work for every part."""

    def save(self) -> None:
        """Record the state at the start of the next step (the rollback point)."""

    def restore(self) -> None:
        """Go back to the state ``save`` recorded."""


def step_status(advance: Callable[[], None]) -> tuple[Status, StepDiscarded | None]:
    """The Status of a step ``advance()`` makes, and the discard that ended it (or None)."""
    try:
        advance()
    except StepDiscarded as d:
        return (Status.TERMINATED if d.terminated else Status.DISCARD), d
    return Status.OK, None


StepperFactory = Callable[..., Any]
_REGISTRY: dict[tuple[str, str], StepperFactory] = {}


def register(kind: str, name: str) -> Callable[[StepperFactory], StepperFactory]:
    """Decorator: make ``factory`` the stepper ``name`` of machines of ``kind`` ('machine':
    mechanics and hydraulics; 'fmus': a system of FMUs; 'monolithic': one system of
    equations)."""

    def add(factory: StepperFactory) -> StepperFactory:
        _REGISTRY[(kind, name)] = factory
        return factory

    return add


def names(kind: str) -> tuple[str, ...]:
    """The registered steppers of machines of ``kind``, in registration order."""
    return tuple(n for k, n in _REGISTRY if k == kind)


def registered(kind: str) -> dict[str, StepperFactory]:
    """The factories of the steppers of ``kind`` by name, in registration order."""
    return {n: f for (k, n), f in _REGISTRY.items() if k == kind}


def make_stepper(kind: str, name: str, *args: Any, **kwargs: Any) -> Any:
    """The stepper ``name`` of ``kind`` made with the factory's arguments; a KeyError names
    the ones there are."""
    try:
        factory = _REGISTRY[(kind, name)]
    except KeyError:
        raise KeyError(f"no {kind} stepper {name!r}; there are: {', '.join(names(kind))}") from None
    return factory(*args, **kwargs)
