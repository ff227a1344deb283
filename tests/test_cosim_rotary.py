"""Rotary drives (hydraulic motors on revolute joints): the engine's joint drives, the
[cosim] binding's rotary entries, and the co-simulation and monolithic coupling of a
rotor turned by the torsion-motor test FMU (tests/models_cosim/torsion_motor/), each
against a closed form written here."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

import cosim
from cosim.errors import CosimError
from cosim.machine.binding import parse_binding
from cosim.machine.inputs import zero_input
from cosim.multibody import Simulator, load_model
from cosim.stepping.monolithic import run_monolithic

HERE = Path(__file__).parent / "models_cosim" / "torsion_motor"
ROTOR = HERE / "rotor.toml"
J = 5.0  # kg m², disc about its axis (rotor.toml: m r²/2)
K, C, THETA0 = 50.0, 2.0, 0.5  # torsion_motor.toml defaults: N m/rad, N m s/rad, rad


def damped_oscillator(t, theta_start=0.0):
    """J θ'' + c θ' + k (θ − θ0) = 0 from rest at theta_start (underdamped)."""
    wn = np.sqrt(K / J)
    zeta = C / (2.0 * np.sqrt(K * J))
    wd = wn * np.sqrt(1.0 - zeta**2)
    a = theta_start - THETA0
    return THETA0 + a * np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t))


@pytest.fixture(scope="module")
def motor_fmu(build_fmu_factory):
    return build_fmu_factory(HERE / "torsion_motor.toml")


@pytest.fixture(scope="module")
def held_speed_fmu(build_fmu_factory, tmp_path_factory):
    """The same motor without the speed's derivative_field: canInterpolateInputs = false."""
    folder = tmp_path_factory.mktemp("held_speed")
    for f in HERE.iterdir():
        shutil.copy(f, folder)
    table = folder / "torsion_motor.toml"
    text = table.read_text()
    assert 'derivative_field = "dspeed"\n' in text
    table.write_text(text.replace('derivative_field = "dspeed"\n', ""))
    return build_fmu_factory(table)


# ---- the engine: a joint drive is a generalized force on its own coordinate -------------
CHAIN = """
[model]
gravity = [0.3, -9.81, 0.7]
[[bodies]]
name = "a"
mass = 3.0
com = [0.2, 0.5, 0.1]
inertia = [0.3, 0.2, 0.25, 0.01, -0.02, 0.03]
[[bodies]]
name = "b"
mass = 2.0
com = [0.6, 0.7, -0.2]
inertia = [0.1, 0.15, 0.12, -0.01, 0.0, 0.02]
[[bodies]]
name = "c"
mass = 1.5
com = [0.9, 1.1, 0.3]
inertia = [0.05, 0.04, 0.06, 0.0, 0.01, 0.0]
[[joints]]
name = "q1"
type = "revolute"
parent = "ground"
child = "a"
point = [0.0, 0.0, 0.0]
axis = [0.2, 1.0, 0.1]
[[joints]]
name = "q2"
type = "prismatic"
parent = "a"
child = "b"
point = [0.4, 0.6, 0.0]
axis = [1.0, 0.3, -0.2]
[[joints]]
name = "q3"
type = "revolute"
parent = "b"
child = "c"
point = [0.8, 0.9, 0.1]
axis = [0.1, -0.3, 1.0]
[[markers]]
name = "on_a"
body = "a"
point = [0.4, 0.6, 0.0]
[[markers]]
name = "on_b"
body = "b"
point = [0.8, 0.9, 0.1]
[[markers]]
name = "on_c"
body = "c"
point = [0.8, 0.9, 0.1]
[[loads]]
name = "load_a"
marker = "on_a"
[[loads]]
name = "load_b"
marker = "on_b"
[[loads]]
name = "load_c"
marker = "on_c"
"""


@pytest.fixture(scope="module")
def chain(tmp_path_factory):
    path = tmp_path_factory.mktemp("chain") / "chain.toml"
    path.write_text(CHAIN)
    return load_model(path)


@pytest.mark.parametrize("forward", ["articulated", "mass_matrix"])
def test_joint_drive_does_virtual_work_on_its_own_coordinate_only(chain, forward):
    """Virtual work: a drive tau on z_j contributes tau e_j to the generalized forces, and
    the accelerations change by M^-1 e_j tau."""
    sim = Simulator(chain, forward_dynamics=forward)
    z, zd = np.array([0.4, 0.1, -0.7]), np.array([0.3, -0.2, 0.5])
    base_Q = sim.generalized_forces(z, zd, np.zeros(0))
    base_a = sim.accelerations(z, zd, np.zeros(0))
    M = sim.mass_matrix(z)
    for j, tau in enumerate((7.0, -3.0, 2.5)):
        drives = np.zeros(3)
        drives[j] = tau
        np.testing.assert_allclose(sim.generalized_forces(z, zd, drives) - base_Q, tau * np.eye(3)[j], atol=1e-12)
        np.testing.assert_allclose(
            sim.accelerations(z, zd, drives) - base_a, np.linalg.solve(M, tau * np.eye(3)[j]), rtol=1e-10, atol=1e-12
        )


def test_revolute_drive_equals_an_equal_and_opposite_torque_pair(chain):
    """The same torque applied another way: as external loads, +tau u on the child (c) and
    -tau u on the parent (b), u the joint axis in its current direction (parent's rotation)."""
    sim = Simulator(chain)
    z, zd = np.array([0.4, 0.1, -0.7]), np.zeros(3)
    sim.set_state(z, zd)
    rot_b, _ = sim.body_poses()["b"]
    u = rot_b @ (chain.joints[2].axis / np.linalg.norm(chain.joints[2].axis))
    tau = 4.0
    drive = np.zeros(3)
    drive[2] = tau
    via_drive = sim.generalized_forces(z, zd, drive)
    sim.loads[1, 3:] = -tau * u
    sim.loads[2, 3:] = tau * u
    via_loads = sim.generalized_forces(z, zd, np.zeros(0))
    np.testing.assert_allclose(via_drive, via_loads, atol=1e-12)


def test_drive_positions_and_rates_are_the_coordinates(chain):
    sim = Simulator(chain)
    sim.set_state([0.1, 0.2, 0.3], [1.0, 2.0, 3.0])
    i = chain.drive_index(joint="q2")
    assert sim.drive_positions[i] == 0.2 and sim.drive_rates[i] == 2.0
    sim.step_rk4(1e-3)
    np.testing.assert_array_equal(sim.drive_positions, sim.z)
    np.testing.assert_array_equal(sim.drive_rates, sim.zd)


def test_static_forces_include_the_named_joint_drives(tmp_path):
    """A horizontal arm (COM 0.4 m out) on a motor: holding torque m g r."""
    path = tmp_path / "arm.toml"
    path.write_text(PENDULUM)
    model = load_model(path)
    sim = Simulator(model)
    tau = sim.static_actuator_forces(model.initial_z, joints=["pivot"])
    assert tau.shape == (1,) and tau[0] == pytest.approx(20.0 * 9.81 * 0.4, rel=1e-12)
    with pytest.raises(Exception, match="no joint drives named"):
        sim.static_actuator_forces(model.initial_z)


# ---- the binding -------------------------------------------------------------------------
JOINTS = {"spin": "revolute", "slide": "prismatic", "weld": "fixed"}
ROTARY = {"joint": "spin", "angle": "m.angle", "speed": "m.speed", "torque": "m.T", "command": "m.u"}
LINEAR = {"actuator": "lift", "stroke": "lift.x", "rate": "lift.v", "force": "lift.F"}


def parse(*entries, **top):
    return parse_binding(
        {"fmu": "x", "actuators": list(entries), **top}, "m.toml", actuator_names=["lift"], joints=JOINTS
    )


def test_binding_reads_a_rotary_entry_beside_a_linear_one():
    b = parse(LINEAR, ROTARY)
    lin, rot = b.actuators
    assert not lin.rotary and rot.rotary
    assert (rot.actuator, rot.joint, rot.stroke, rot.rate, rot.force, rot.command) == (
        "spin",
        "spin",
        "m.angle",
        "m.speed",
        "m.T",
        "m.u",
    )
    assert b.command_names == ["m.u"]


def test_binding_refuses_mixed_entries_naming_the_keys():
    with pytest.raises(CosimError, match=r"actuators\[0\]: mixes .*\(stroke\).*\(angle, joint, speed, torque\)"):
        parse({**ROTARY, "stroke": "m.x"})
    with pytest.raises(CosimError, match=r"actuators\[0\]: mixes .*\(actuator, force, rate, stroke\).*\(torque\)"):
        parse({**LINEAR, "torque": "lift.T"})


@pytest.mark.parametrize(
    "joint, message",
    [
        ("slide", "joint 'slide' is prismatic; a rotary drive needs a revolute joint \\(revolute joints: spin\\)"),
        ("weld", "joint 'weld' is fixed"),
        ("spinn", "no joint 'spinn' \\(did you mean 'spin'\\?\\)"),
    ],
)
def test_binding_refuses_a_joint_that_is_not_a_revolute_joint_of_the_model(joint, message):
    with pytest.raises(CosimError, match=message):
        parse({**ROTARY, "joint": joint})


def test_binding_rotary_entry_needs_its_names_and_knows_its_keys():
    with pytest.raises(CosimError, match="needs 'torque'"):
        parse({k: v for k, v in ROTARY.items() if k != "torque"})
    with pytest.raises(CosimError, match=r"cosim.actuators\[0\].sped: unknown key 'sped' \(did you mean speed\?\)"):
        parse({**ROTARY, "sped": "m.speed"})
    with pytest.raises(CosimError, match="needs 'joint'"):
        parse({k: v for k, v in ROTARY.items() if k != "joint"})


@pytest.mark.parametrize(
    "entries, first, second",
    [
        ([LINEAR, {**ROTARY, "speed": "lift.v"}], "actuator 'lift' rate", "joint 'spin' speed"),
        ([LINEAR, {**ROTARY, "command": "lift.x"}], "actuator 'lift' stroke", "joint 'spin' command"),
        ([{**ROTARY, "pressures": ["m.T"]}], "joint 'spin' torque", "joint 'spin' pressures"),
    ],
)
def test_binding_refuses_a_variable_bound_twice_naming_both_roles(entries, first, second):
    with pytest.raises(CosimError, match=f"FMU variable .* is bound twice: as {first} and as {second}"):
        parse(*entries)


def test_binding_refuses_a_parameter_that_is_also_solved():
    with pytest.raises(CosimError, match="'m.bias' is bound twice: as joint 'spin' equilibrium.push and as parameters"):
        parse({**ROTARY, "equilibrium": {"push": "m.bias"}}, parameters={"m.bias": 1.0})


def test_binding_of_the_rotor_file():
    from cosim.machine.binding import binding_of

    b = binding_of(load_model(ROTOR), ROTOR)
    assert b.actuators[0].joint == "spin" and b.actuators[0].force == "motor.T"


# ---- co-simulation of the rotor ----------------------------------------------------------
def test_constant_torque_spins_the_rotor_up_as_t_squared_in_every_scheme(motor_fmu):
    """k = c = 0, T = T0: θ = T0 t²/(2J) exactly (RK4 is exact on a quadratic; a constant
    torque is the same extrapolated, held or averaged). Gauss-Seidel sends the speed and its
    derivative, so the FMU's ∫T ω dt is ½ J ω² exactly too; Jacobi holds ω_k over the step."""
    T0 = 30.0
    params = {"motor.stiffness": 0.0, "motor.damping": 0.0, "motor.bias": T0}
    for scheme in (
        "jacobi/hold",
        "jacobi/extrapolate",
        "gauss-seidel/hold",
        "gauss-seidel/extrapolate",
        "gauss-seidel/extrapolate+1",
    ):
        r = cosim.run_cosim(
            ROTOR,
            fmu=motor_fmu,
            inputs=zero_input(),
            duration=1.0,
            scheme=scheme,
            parameters=params,
            progress=False,
            plots=False,
        )
        assert r.error is None
        t = r.time
        np.testing.assert_allclose(r["spin"], T0 * t**2 / (2 * J), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(r["spin.force"], T0, rtol=1e-15)
        if scheme.startswith("gauss-seidel"):
            np.testing.assert_allclose(r["motor.work"], 0.5 * J * (T0 * t / J) ** 2, rtol=1e-9, atol=1e-12)


def _errors(fmu, scheme, steps=(4e-3, 2e-3, 1e-3)):
    errors = []
    for H in steps:
        r = cosim.run_cosim(
            ROTOR, fmu=fmu, inputs=zero_input(), macro_step=H, scheme=scheme, progress=False, plots=False
        )
        assert r.error is None
        errors.append(np.max(np.abs(r["spin"] - damped_oscillator(r.time))))
    return np.array(errors)


@pytest.mark.parametrize(
    "scheme, order",
    [
        ("gauss-seidel/extrapolate", 2.0),
        ("gauss-seidel/extrapolate+1", 2.0),
        ("gauss-seidel/hold", 1.0),
        ("jacobi/hold", 1.0),
        ("jacobi/extrapolate", 1.0),
    ],
)
def test_torsion_motor_converges_to_the_damped_oscillator(motor_fmu, scheme, order):
    """The motor's torque depends on the angle and speed it is sent: the coupling error
    shrinks at the scheme's order (2 for Gauss-Seidel with extrapolated torques and the
    speed's derivative sent, 1 otherwise), to the closed form of J θ'' + c θ' + k(θ − θ0) = 0."""
    e = _errors(motor_fmu, scheme)
    observed = np.log2(e[:-1] / e[1:])
    assert np.all(np.abs(observed - order) < 0.3), (e, observed)
    if order == 2.0:
        assert e[-1] < 1e-5  # rad, at H = 1 ms on a 0.5 rad swing


def test_speed_derivative_is_what_makes_gauss_seidel_second_order(held_speed_fmu):
    """Without canInterpolateInputs the motor holds the secant speed, half a step late in
    its damping torque: first order (the crane's cylinders show the same)."""
    e = _errors(held_speed_fmu, "gauss-seidel/extrapolate")
    observed = np.log2(e[:-1] / e[1:])
    assert np.all(np.abs(observed - 1.0) < 0.3), (e, observed)


def test_work_delivered_equals_kinetic_energy_gained(motor_fmu):
    """The FMU's ∫T ω dt along the inputs it was sent equals ½ J ω² of the mechanics (the
    vertical axis: gravity does no work), to the coupling's O(H²)."""
    r = cosim.run_cosim(ROTOR, fmu=motor_fmu, inputs=zero_input(), macro_step=1e-3, progress=False, plots=False)
    kinetic = 0.5 * J * r["spin.rate"] ** 2
    assert np.max(kinetic) > 0.1  # J: it really spun
    assert np.max(np.abs(r["motor.work"] - kinetic)) < 1e-4 * np.max(kinetic)


def test_command_drives_the_motor(motor_fmu):
    """Spring and damper off, the command alone: T = G u, θ = G u (t − t_on)²/(2J) after the step."""
    params = {"motor.stiffness": 0.0, "motor.damping": 0.0, "motor.gain": 4.0}
    r = cosim.run_cosim(
        ROTOR,
        fmu=motor_fmu,
        inputs={"motor.u": cosim.Step(5.0, 0.5)},
        duration=1.0,
        parameters=params,
        scheme="gauss-seidel/hold",
        progress=False,
        plots=False,
    )
    t = r.time
    expected = np.where(t > 0.5, 20.0 * (t - 0.5) ** 2 / (2 * J), 0.0)
    # the held torque lags the command by one macro step (H = 1 ms): O(H) in the angle
    assert np.max(np.abs(r["spin"] - expected)) < 20.0 * 1e-3 / J


# ---- monolithic coupling of the same rotor -----------------------------------------------
@pytest.mark.parametrize("method, tolerance", [("rk4", 1e-10), ("trapezoidal", 1e-5), ("reference", 1e-8)])
def test_monolithic_rotor_matches_the_closed_form(method, tolerance):
    r = run_monolithic(ROTOR, method=method, inputs=zero_input(), step=1e-3, progress=False, plots=False)
    assert r.error is None
    assert np.max(np.abs(r["spin"] - damped_oscillator(r.time))) < tolerance
    assert r["spin.force"][0] == pytest.approx(K * THETA0)  # N m: the spring's pull at the start


def test_cosimulation_approaches_the_monolithic_run():
    mono = run_monolithic(ROTOR, method="rk4", inputs=zero_input(), step=1e-3, progress=False, plots=False)
    diffs = []
    for H in (2e-3, 1e-3, 5e-4):
        co = cosim.run_cosim(ROTOR, inputs=zero_input(), macro_step=H, progress=False, plots=False)
        idx = np.rint(mono.time / H).astype(int)
        diffs.append(np.max(np.abs(co["spin"][idx] - mono["spin"])))
    assert diffs[0] > diffs[1] > diffs[2]
    assert diffs[2] < 1e-6  # rad


# ---- equilibrium start of a motor holding a load ------------------------------------------
PENDULUM = """
# an arm of 20 kg, centre of mass 0.4 m from a horizontal pivot, held level by the motor
[model]
gravity = [0.0, -9.81, 0.0]
[[bodies]]
name = "arm"
mass = 20.0
com = [0.4, 0.0, 0.0]
inertia = [0.05, 1.1, 1.1, 0.0, 0.0, 0.0]
[[joints]]
name = "pivot"
type = "revolute"
parent = "ground"
child = "arm"
point = [0.0, 0.0, 0.0]
axis = [0.0, 0.0, 1.0]
[[markers]]
name = "tip"
body = "arm"
point = [0.8, 0.0, 0.0]
[cosim]
fmu = "FOLDER/torsion_motor.toml"
duration = 1.0
[[cosim.actuators]]
joint = "pivot"
angle = "motor.angle"
speed = "motor.speed"
torque = "motor.T"
equilibrium = { push = "motor.bias" }
"""


def test_equilibrium_start_solves_the_motor_bias_that_holds_the_arm(motor_fmu, tmp_path):
    """At rest the motor must give m g r (the weight's moment about the pivot); its torque
    at rest is T0 − k (θ − θ0), so the bias solved is T0 = m g r − k θ0 at θ = 0, and the
    arm then stays level."""
    path = tmp_path / "arm.toml"
    path.write_text(PENDULUM.replace("FOLDER", str(HERE)))
    r = cosim.run_cosim(path, fmu=motor_fmu, inputs=zero_input(), progress=False, plots=False)
    assert r.error is None
    mgr = 20.0 * 9.81 * 0.4
    assert r.summary["static_forces_N"] == [pytest.approx(mgr, rel=1e-12)]
    # T = T0 − k (0 − θ0) at rest = m g r  ⇒  T0 = m g r − k θ0
    assert r.summary["initial_parameters"]["motor.bias"] == pytest.approx(mgr - K * THETA0, rel=1e-9)
    assert np.max(np.abs(r["pivot"])) < 1e-9
