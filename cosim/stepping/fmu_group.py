"""A group of FMU instances stepped together, and the two couplings of such a group.

The members are in their declared order; ``feeds`` gives, per member, how each of its
connected inputs is filled: a getter of the source's current value, the input array
and the position in it. Per macro step t_k -> t_k+1:

* jacobi: every connection carries its source's value at t_k (all are read before any
  member steps), then the members step (what libcosim's fixed-step algorithm does);
* gauss-seidel: the members step in order, each fed just before its step from the
  values at hand (an earlier member's of t_k+1, a later one's of t_k).

The group is the extra FMUs of a machine (cosim/fmi/system.py: the mechanics and the
hydraulics step around it) and, alone, the system of an imported SSP package
(cosim/fmi/ssp_import.py: ``GroupStepper``).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any, Protocol

import numpy as np

from cosim.errors import StepDiscarded
from cosim.stepping.protocol import Status, register, step_status

Feed = tuple[Callable[[], float], np.ndarray, int]  # (source value, input array, index)


class Member(Protocol):
    """An FMU instance of a group: its name, its slave and its batched input/output calls."""

    name: str
    slave: Any

    def write(self) -> None: ...

    def read(self) -> None: ...


class FmuGroup:
    """Members in order and the feeds of their connected inputs (module text)."""

    def __init__(
        self, members: Sequence[Member], feeds: Mapping[str, list[Feed]], fed_with: Sequence[str] = ()
    ) -> None:
        """``fed_with``: further targets of ``feeds`` that jacobi feeds with the members
        (from t_k, before any step) and that step outside the group."""
        self.members = list(members)
        self.feeds = feeds
        self.all_feeds = [f for name in [m.name for m in self.members] + list(fed_with) for f in feeds.get(name, [])]

    def feed(self, name: str) -> None:
        """The connected inputs of ``name`` from the current source values."""
        for get, arr, j in self.feeds.get(name, ()):
            arr[j] = get()

    def jacobi(self, t: float, H: float) -> None:
        """Every source at t_k first, then each member steps."""
        values = [get() for get, _, _ in self.all_feeds]
        for (_, arr, j), v in zip(self.all_feeds, values, strict=True):
            arr[j] = v
        for m in self.members:
            self._step(m, t, H)

    def gauss_seidel(self, t: float, H: float) -> None:
        """Each member fed from the values at hand just before its step, in order."""
        for m in self.members:
            self.feed(m.name)
            self._step(m, t, H)

    @staticmethod
    def _step(m: Member, t: float, H: float) -> None:
        m.write()
        m.slave.do_step(t, H)
        m.read()

    # ---- rollback of every member ---------------------------------------------
    @property
    def can_rollback(self) -> bool:
        return all(bool(getattr(m.slave, "can_rollback", False)) for m in self.members)

    def save(self) -> None:
        for m in self.members:
            m.slave.save_state()

    def restore(self) -> None:
        for m in self.members:
            m.slave.restore_state()
            m.read()


class GroupStepper:
    """A group of FMUs alone as a stepper (the system of an imported SSP): its coupling
    ``name``, ``start`` initializing each member in order."""

    name = ""

    def __init__(
        self, group: FmuGroup, parameters: Mapping[str, Mapping[str, float]], stop: float | None = None
    ) -> None:
        self.group = group
        self.parameters = parameters
        self.stop = stop
        self.discarded: StepDiscarded | None = None  # why the last step was not OK

    def start(self, t0: float) -> None:
        """Each member in order: its inputs whose source is started from that source (the
        others keep their start values), its parameters, initialization, its outputs."""
        ready: set[str] = set()
        for m in self.group.members:
            for get, arr, j in self.group.feeds.get(m.name, ()):
                source = getattr(get, "source", None)
                if source in ready:
                    arr[j] = get()
            m.slave.set_parameters(self.parameters.get(m.name, {}))
            m.write()
            m.slave.initialize(t0, self.stop)
            m.read()
            ready.add(m.name)

    def advance(self, t: float, H: float) -> None:
        raise NotImplementedError

    def step(self, t: float, H: float) -> Status:
        status, self.discarded = step_status(lambda: self.advance(t, H))
        return status

    @property
    def can_rollback(self) -> bool:
        return self.group.can_rollback

    def save(self) -> None:
        self.group.save()

    def restore(self) -> None:
        self.group.restore()


@register("fmus", "jacobi")
class JacobiGroup(GroupStepper):
    name = "jacobi"

    def advance(self, t: float, H: float) -> None:
        self.group.jacobi(t, H)


@register("fmus", "gauss-seidel")
class GaussSeidelGroup(GroupStepper):
    name = "gauss-seidel"

    def advance(self, t: float, H: float) -> None:
        self.group.gauss_seidel(t, H)


def source_getter(member: Any, index: int) -> Callable[[], float]:
    """The getter of a member's output ``index`` (its ``values``), tagged with the
    member's name (``GroupStepper.start`` feeds only from started members)."""

    def get() -> float:
        return float(member.values[index])

    get.source = member.name  # type: ignore[attr-defined]
    return get
