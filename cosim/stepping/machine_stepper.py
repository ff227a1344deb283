"""A machine's coupling (mechanics and hydraulics FMU, and its further FMUs) as a
stepper of the protocol (cosim/stepping/protocol.py): one macro step per ``step``.

``CoSimulation.run`` makes the same steps a block at a time (cosim/stepping/machine_run.py:
the compiled loop, or these Python steps with its rows); this is the form for a caller that
drives the machine itself, a step at a time, with its own commands:

    cs.start()
    stepper = CouplingStepper(cs, Scheme.parse("jacobi"), H)
    stepper.command[:] = valve_voltages
    status = stepper.step(t, H)
"""

from __future__ import annotations

from typing import Any

import numpy as np

from cosim.errors import CosimError, StepDiscarded
from cosim.stepping.machine_run import StepRedo
from cosim.stepping.protocol import Status, step_status
from cosim.stepping.schemes import LoopState


class CouplingStepper:
    """The scheme's coupling over a started CoSimulation (module text). ``command``: the
    valve commands of the next step (the machine's command names, in order)."""

    def __init__(self, cosim: Any, scheme: Any, H: float) -> None:
        self.cosim = cosim
        self.scheme = scheme
        self.strategy = scheme.strategy()
        self.strategy.check(cosim)
        self.name = scheme.name
        self.H = float(H)
        if cosim.interpolates:  # no derivative left from an earlier run
            cosim.slave.input_derivatives[:] = 0.0
            cosim.slave.set_input_derivatives()
        self.state = LoopState(cosim, scheme, self.H)
        cosim._system_state = self.state  # the mechanics' stroke signals of the connections
        self.command = np.zeros(len(cosim.commands))
        self.discarded: StepDiscarded | None = None  # why the last step was not OK
        self._redo: StepRedo | None = None

    def start(self, t0: float) -> None:
        """The machine is started by ``CoSimulation.start`` (the equilibrium start); a
        stepper begins where it is."""
        if float(self.cosim.sim.t) != float(t0):
            raise CosimError(f"the machine is at t = {float(self.cosim.sim.t):g} s, not at t0 = {t0:g} s")

    def step(self, t: float, H: float) -> Status:
        state = self.state
        if H != state.H:
            state.H, state.inv_H = float(H), 1.0 / float(H)
        status, self.discarded = step_status(lambda: self.strategy.step(state, t, self.command))
        return status

    @property
    def can_rollback(self) -> bool:
        slave = self.cosim.slave
        return (
            bool(getattr(slave, "can_rollback", False))
            and getattr(slave, "state_slots", 1) > 1
            and self.cosim.system is None
        )

    def save(self) -> None:
        if not self.can_rollback:
            raise CosimError(
                f"{self.cosim.slave.path.name}: this machine cannot be rolled back "
                f"(canGetAndSetFMUstate=false, or further FMUs without rollback)"
            )
        if self._redo is None:
            self._redo = StepRedo(self.cosim, self.state)
        self._redo.save(0)

    def restore(self) -> None:
        if self._redo is None:
            raise CosimError("restore before save: no rollback point")
        self._redo.restore()
