"""The stepping protocol (cosim/stepping): every way to advance a machine answers start,
step(t, H) -> Status, save/restore; the couplings are chosen from one registry.

The machine's coupling stepped one macro step at a time through the protocol makes the
same steps as the run's own loop (bit for bit, both couplings); a save/restore goes back
to the saved state exactly; the FMU group's two couplings keep their definitions (Jacobi:
every connection from t_k before any member steps; Gauss-Seidel: each member fed from the
values at hand just before its step), checked on members that record what they were fed."""

from __future__ import annotations

import numpy as np
import pytest

from cosim.api import as_commands, load_machine, resolve_fmu
from cosim.fmi.slave import FmuSlave
from cosim.machine.inputs import step_input
from cosim.stepping import protocol
from cosim.stepping.fmu_group import FmuGroup, GaussSeidelGroup, JacobiGroup, source_getter
from cosim.stepping.machine_stepper import CouplingStepper
from cosim.stepping.master import CoSimulation
from cosim.stepping.protocol import Status, Stepper, make_stepper
from cosim.stepping.schemes import COUPLINGS, Scheme

H = 1e-3


def _machine():
    model, binding, _ = load_machine(None)
    return model, binding, resolve_fmu(binding, None, None, None)


@pytest.mark.parametrize("scheme", ["jacobi/extrapolate", "gauss-seidel/extrapolate"])
def test_the_coupling_stepped_one_step_at_a_time_is_the_run(scheme):
    model, binding, fmu = _machine()
    n = 200
    commands = as_commands(step_input("lift.u", 10.0, 0.05), binding)
    with FmuSlave(fmu) as slave:
        cs = CoSimulation(model, binding, slave)
        cs.start()
        run = cs.run(commands, n * H, H, scheme, loop="python")
    with FmuSlave(fmu) as slave:
        cs = CoSimulation(model, binding, slave)
        cs.start()
        stepper = CouplingStepper(cs, Scheme.parse(scheme), H)
        assert isinstance(stepper, Stepper)
        stepper.start(0.0)
        t = H * np.arange(n + 1)
        cmd = commands.sample(list(cs.commands), t)
        z = [np.array(cs.sim.z)]
        for k in range(n):
            stepper.command[:] = cmd[k]
            assert stepper.step(float(t[k]), H) is Status.OK
            z.append(np.array(cs.sim.z))
    cols = [run.columns.index(c) for c in model.coordinate_names]
    got = np.array(z)
    assert got.shape == run.data[:, cols].shape
    assert np.array_equal(got.view(np.uint64), run.data[:, cols].view(np.uint64))
    assert np.ptp(got[:, 0]) > 0  # it moved


def test_restore_goes_back_to_the_saved_state_exactly():
    model, binding, fmu = _machine()
    with FmuSlave(fmu) as slave:
        cs = CoSimulation(model, binding, slave)
        cs.start()
        stepper = CouplingStepper(cs, Scheme.parse("gauss-seidel"), H)
        stepper.command[:] = 10.0
        for k in range(20):
            stepper.step(k * H, H)
        assert stepper.can_rollback
        stepper.save()
        first = []
        for k in range(20, 40):
            stepper.step(k * H, H)
            first.append((np.array(cs.sim.z), np.array(slave.outputs)))
        stepper.restore()
        for k in range(20, 40):
            stepper.step(k * H, H)
            z, out = first[k - 20]
            assert np.array_equal(z, cs.sim.z) and np.array_equal(out, slave.outputs)


def test_the_couplings_come_from_the_registry():
    assert set(COUPLINGS) == set(protocol.names("machine")) == {"jacobi", "gauss-seidel"}
    assert set(protocol.names("fmus")) >= {"jacobi", "gauss-seidel"}
    with pytest.raises(KeyError, match="there are: jacobi, gauss-seidel"):
        make_stepper("fmus", "newton")


class _Slave:
    can_rollback = True

    def __init__(self, member):
        self.member, self.saved = member, None

    def do_step(self, t, H):
        m = self.member
        m.fed.append(float(m.inputs[0]))
        m.state += H * (1.0 + m.inputs[0])  # an output that moves with what it was fed
        m.log.append(m.name)

    def save_state(self):
        self.saved = self.member.state

    def restore_state(self):
        self.member.state = self.saved

    def set_parameters(self, p):
        pass

    def initialize(self, t0, stop):
        pass


class _Member:
    def __init__(self, name, log):
        self.name, self.log = name, log
        self.inputs = np.zeros(1)
        self.values = np.zeros(1)
        self.state = {"a": 1.0, "b": 2.0}[name]
        self.fed: list[float] = []
        self.slave = _Slave(self)

    def write(self):
        pass

    def read(self):
        self.values[0] = self.state


def _pair():
    """a → b and b → a: each member's input is the other's output."""
    log: list[str] = []
    a, b = _Member("a", log), _Member("b", log)
    feeds = {"a": [(source_getter(b, 0), a.inputs, 0)], "b": [(source_getter(a, 0), b.inputs, 0)]}
    return a, b, log, FmuGroup([a, b], feeds)


@pytest.mark.parametrize("stepper", [JacobiGroup, GaussSeidelGroup])
def test_the_group_couplings_feed_as_defined(stepper):
    a, b, log, group = _pair()
    s = stepper(group, {})
    s.start(0.0)
    a_0, b_0 = float(a.values[0]), float(b.values[0])
    assert s.step(0.0, 0.1) is Status.OK
    assert log == ["a", "b"]
    assert a.fed == [b_0]  # a steps first: b's value at t_k either way
    a_1 = a_0 + 0.1 * (1.0 + b_0)
    # jacobi: b gets a's value of t_k; gauss-seidel: a's value after its step (t_k+1)
    assert b.fed == [a_0 if stepper is JacobiGroup else a_1]


def test_the_group_rolls_every_member_back():
    a, b, _, group = _pair()
    s = JacobiGroup(group, {})
    s.start(0.0)
    s.step(0.0, 0.1)
    s.save()
    saved = (float(a.values[0]), float(b.values[0]))
    s.step(0.1, 0.1)
    assert (float(a.values[0]), float(b.values[0])) != saved
    s.restore()
    assert (float(a.values[0]), float(b.values[0])) == saved
