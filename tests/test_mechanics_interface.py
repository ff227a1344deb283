"""The mechanics interface (cosim/machine/mechanics.py): the master asks of the mechanics
only what the interface lists. An engine registered under its own name, here a class
that exposes nothing but the interface's members (and the optional ones: the static
forces of the equilibrium start) around the built-in engine, runs the crane through the
same couplings to the same rows, bit for bit, as the built-in engine."""

from __future__ import annotations

import numpy as np
import pytest

from cosim.api import as_commands, load_machine, resolve_fmu
from cosim.errors import CosimError
from cosim.fmi.slave import FmuSlave
from cosim.machine.inputs import step_input
from cosim.machine.mechanics import Mechanics, engines, make_mechanics, register_mechanics
from cosim.multibody import Simulator
from cosim.stepping.master import CoSimulation


class InterfaceOnly:
    """A mechanics engine with the interface's members only (no C handles, no live drive buffers)."""

    def __init__(self, model):
        self._engine = Simulator(model)
        self.z, self.zd = self._engine.z, self._engine.zd
        self.drive_forces = self._engine.drive_forces

    @property
    def t(self):
        return self._engine.t

    def set_state(self, z, zd=None, t=0.0):
        self._engine.set_state(z, zd, t)

    def step_rk4(self, h):
        self._engine.step_rk4(h)

    def drive_positions_rates(self):
        return self._engine.drive_positions_rates()

    def constraint_violation(self):
        return self._engine.constraint_violation()

    def static_actuator_forces(self, z, joints=()):
        return self._engine.static_actuator_forces(z, joints=joints)


register_mechanics("interface-only")(InterfaceOnly)


def test_the_built_in_engine_is_a_mechanics_of_the_interface():
    model, _, _ = load_machine(None)
    assert "semi-recursive" in engines()
    assert isinstance(make_mechanics(model), Simulator)
    assert isinstance(Simulator(model), Mechanics)


def test_an_unknown_or_incomplete_engine_is_refused_with_the_names():
    model, _, _ = load_machine(None)
    with pytest.raises(CosimError, match="unknown; allowed: semi-recursive"):
        make_mechanics(model, "exudyn")
    register_mechanics("half")(lambda m: object())
    with pytest.raises(CosimError, match="lacks members of the mechanics interface"):
        make_mechanics(model, "half")


@pytest.mark.parametrize("scheme", ["jacobi/extrapolate", "gauss-seidel/extrapolate+1"])
def test_another_engine_plugs_in_and_gives_the_same_rows(scheme):
    model, binding, _ = load_machine(None)
    fmu = resolve_fmu(binding, None, None, None)
    commands = as_commands(step_input("lift.u", 10.0, 0.05), binding)
    runs = []
    for engine in ("semi-recursive", "interface-only"):
        with FmuSlave(fmu) as slave:
            cs = CoSimulation(model, binding, slave, simulator=make_mechanics(model, engine))
            cs.start()
            runs.append(cs.run(commands, 0.3, 1e-3, scheme, loop="python"))
    built_in, other = runs
    assert other.columns == built_in.columns and other.data.shape == built_in.data.shape
    assert np.array_equal(other.data.view(np.uint64), built_in.data.view(np.uint64))
    assert np.ptp(other["lift_joint"]) > 1e-4  # it moved


@pytest.fixture(scope="module")
def mechanics_fmu(tmp_path_factory):
    from fmu_build.mechanics import build_mechanics_fmu
    from hydrocosim_models import model_path

    return build_mechanics_fmu(model_path("jib_crane"), tmp_path_factory.mktemp("mechanics"))


def _run_with(engine_of, scheme="jacobi/extrapolate", duration=0.3):
    model, binding, _ = load_machine(None)
    fmu = resolve_fmu(binding, None, None, None)
    commands = as_commands(step_input("lift.u", 10.0, 0.05), binding)
    mechanics = engine_of(model)
    try:
        with FmuSlave(fmu) as slave:
            cs = CoSimulation(model, binding, slave, simulator=mechanics)
            cs.start()
            return cs.run(commands, duration, 1e-3, scheme, loop="auto")
    finally:
        getattr(mechanics, "close", lambda: None)()


@pytest.mark.parametrize("names", ["ours", "spelled out"])
def test_the_mechanics_fmu_plugs_in_as_the_engine_it_was_built_from(mechanics_fmu, names):
    """Our mechanics FMU makes the kernel's RK4 step per doStep (docs/mechanics_fmu.md), so
    the crane coupled through it runs as with the built-in engine, to rounding; 'spelled
    out' names every variable, as a third-party mechanics FMU is given (its table in
    docs/mechanics_fmu.md)."""
    from cosim.machine.fmu_mechanics import MechanicsNames

    spelled = MechanicsNames(
        coordinates=("lift_joint", "tilt_joint"),
        rates=("lift_joint.rate", "tilt_joint.rate"),
        drive_forces=("lift.force", "tilt.force", "lift_joint.torque", "tilt_joint.torque"),
        drive_positions=("lift.length", "tilt.length", "lift_joint", "tilt_joint"),
        drive_rates=("lift.strokeRate", "tilt.strokeRate", "lift_joint.rate", "tilt_joint.rate"),
        initial=("lift_joint.initial", "tilt_joint.initial"),
        initial_rates=("lift_joint.initialRate", "tilt_joint.initialRate"),
    )

    def fmu_engine(model):
        return make_mechanics(
            model,
            "fmu",
            fmu=mechanics_fmu,
            names=spelled if names == "spelled out" else None,
            simulator=Simulator(model),
        )

    built_in = _run_with(make_mechanics)
    other = _run_with(fmu_engine)
    assert other.summary["loop"] == "python" and other.columns == built_in.columns
    assert other.data.shape == built_in.data.shape
    scale = np.maximum(np.max(np.abs(built_in.data), axis=0), 1e-9)
    assert np.max(np.abs(other.data - built_in.data) / scale) < 1e-9
    assert np.ptp(other["lift_joint"]) > 1e-4


def test_a_mechanics_fmu_without_an_engine_says_what_it_lacks(mechanics_fmu):
    with pytest.raises(CosimError, match="gives no static forces.*equilibrium=False"):
        _run_with(lambda model: make_mechanics(model, "fmu", fmu=mechanics_fmu))
