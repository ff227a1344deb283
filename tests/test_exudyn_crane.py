"""The Exudyn peer of the jib crane (scripts/exudyn_crane.py): it starts in
static equilibrium, stays put with the valves closed, and lifts under a lift-valve step.
Skipped without exudyn (an optional tool, not a dependency)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("exudyn")

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "exudyn_crane.py"


@pytest.fixture(scope="module")
def crane():
    spec = importlib.util.spec_from_file_location("exudyn_crane", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_hydraulics_come_from_the_circuit(crane):
    """Q_n is the valve's flow coefficient, the volumes at the stroke ends hose + dead
    volume, the supply the pump pressure (values cross-checked against the parsed files)."""
    circuit = crane.Circuit()
    machine = crane._load(crane.MACHINE_FILE)
    hyd = crane.hydraulics(circuit, machine, None)
    lift = hyd["lift"]
    assert lift["nominalFlow"] == circuit.param("lift_valve", "flowCoefficient")
    assert lift["hoseVolume0"] == circuit.node_volume("lift_A") + circuit.param("lift", "deadVolumeA")
    assert lift["systemPressure"] == circuit.param("pump", "p")
    assert lift["tankPressure"] == circuit.global_param("tank.p")
    assert lift["strokeLength"] == machine["actuators"][0]["stroke"]
    assert lift["oilBulkModulus"] == circuit.global_param("oil.bulkModulus")
    assert crane.hydraulics(circuit, machine, 1e9)["tilt"]["oilBulkModulus"] == 1e9


def test_at_rest_it_stays_put(crane):
    """Started in equilibrium with the valves closed: after 0.5 s the joints have moved
    less than 1e-9 rad and the lift piston side less than 10 Pa."""
    from cosim.machine.inputs import zero_input

    r = crane.build_and_run(duration=0.5, step=1e-3, commands=zero_input())
    assert r["steps"] == 500
    assert r["drift_rad"] < 1e-9
    p0 = r["p_start"]["lift"][0]
    assert np.max(np.abs(r["lift.pA"] - p0)) < 10.0
    # the start pressures hold the static force of our mechanics: p_A A_A - p_B A_B = F
    from cosim.multibody import Simulator, load_model

    model = load_model(crane.MACHINE_FILE)
    F = Simulator(model).static_actuator_forces(model.initial_z)[0]
    hyd = crane.hydraulics(crane.Circuit(), crane._load(crane.MACHINE_FILE), None)["lift"]
    pA, pB = r["p_start"]["lift"]
    assert pA * hyd["chamberCrossSection0"] - pB * hyd["chamberCrossSection1"] == pytest.approx(F, rel=1e-12)


def test_a_lift_step_raises_the_boom(crane):
    """A 10 V lift step at 0 s: the spool follows its lag, the piston side pressure rises
    above the holding pressure and the lift angle grows; the closed tilt valve holds."""
    from cosim.machine.inputs import step_input

    r = crane.build_and_run(duration=0.3, step=1e-3, commands=step_input("lift.u", 10.0, 0.0))
    tau = crane.Circuit().param("lift_valve", "timeConstant")
    assert r["lift.spool"][-1] == pytest.approx(1.0 - np.exp(-0.3 / tau), rel=1e-9)
    assert r["peak_lift_pA"] > r["p_start"]["lift"][0] + 5e5
    lift = r["lift_joint"]
    assert lift[-1] > 5e-3
    assert np.all(np.diff(lift[50:]) > 0)
    assert abs(r["final"]["tilt_joint"]) < 1e-3
