"""The jib crane (models/jib_crane.toml): statics by hand, the design checks of
the assumed geometry, and actuator kinematics against finite differences.

The hand statics below use only the numbers of the model file's comment
(Table I mapping) and planar moment balances about the two joints; run
``pytest -s tests/test_multibody_crane.py`` to see the derivation of the
static cylinder pressures.
"""

import math

import numpy as np
import pytest

from cosim.multibody import SimulationError, Simulator, load_model
from hydrocosim_models import model_path

G = 9.81
M_LIFT, M_TILT = 270.0, 114.0
J1 = np.array([0.0, 1.52])  # lift joint (l_p)
J2 = np.array([2.32, 1.52])  # tilt joint (l_l)
LIFT_PILLAR = np.array([0.18, 0.22])  # (l_b, l_p - l_a)
LIFT_BOOM = np.array([0.48, 1.20])  # (l_c, l_p - l_d)
TILT_LIFT = np.array([1.44, 1.20])  # (l_j, l_p - l_g)
TILT_TILT = np.array([2.47, 1.22])  # (l_l + l_i, l_p - l_h)
G_LIFT = np.array([1.16, 1.52])  # mid-length of the lift boom
G_TILT = np.array([3.32, 1.52])  # mid-length of the tilt boom
A_A, A_B = 1.963e-3, 1.649e-3  # m^2: 50 mm bore, 50/20 annulus
P_TANK = 1e5  # Pa absolute (rod side vented to tank)
P_SUPPLY = 80e5


def rotate(point, centre, angle):
    c, s = math.cos(angle), math.sin(angle)
    d = point - centre
    return centre + np.array([c * d[0] - s * d[1], s * d[0] + c * d[1]])


def cross2(a, b):
    return a[0] * b[1] - a[1] * b[0]


def hand_pose(lift, tilt):
    """Planar positions of the crane's points at lift angle `lift` and relative tilt angle `tilt`."""
    j2 = rotate(J2, J1, lift)
    pts = {
        "lift_boom": rotate(LIFT_BOOM, J1, lift),
        "tilt_lift": rotate(TILT_LIFT, J1, lift),
        "g_lift": rotate(G_LIFT, J1, lift),
        "j2": j2,
    }
    for name, p in (("tilt_tilt", TILT_TILT), ("g_tilt", G_TILT)):
        pts[name] = rotate(rotate(p, J1, lift), j2, tilt)
    pts["lift_pillar"] = LIFT_PILLAR
    return pts


def hand_statics(lift, tilt):
    """Cylinder forces (N, pushing) holding the crane at rest: moment balances.
    Tilt boom about the tilt joint: r_GT x W_T + r_D x F_t e_t = 0.
    Lift boom + tilt boom about the lift joint (the tilt cylinder is internal):
    r_GL x W_L + r_GT x W_T + r_B x F_l e_l = 0."""
    p = hand_pose(lift, tilt)
    e_tilt = (p["tilt_tilt"] - p["tilt_lift"]) / np.linalg.norm(p["tilt_tilt"] - p["tilt_lift"])
    e_lift = (p["lift_boom"] - p["lift_pillar"]) / np.linalg.norm(p["lift_boom"] - p["lift_pillar"])
    w_lift, w_tilt = np.array([0.0, -M_LIFT * G]), np.array([0.0, -M_TILT * G])
    F_tilt = -cross2(p["g_tilt"] - p["j2"], w_tilt) / cross2(p["tilt_tilt"] - p["j2"], e_tilt)
    F_lift = -(cross2(p["g_lift"] - J1, w_lift) + cross2(p["g_tilt"] - J1, w_tilt)) / cross2(
        p["lift_boom"] - J1, e_lift
    )
    return np.array([F_lift, F_tilt])


def cap_pressure(force):
    """Cap-side pressure (Pa abs) that holds a pushing rod force with the rod side at tank: p_A A_A - p_B A_B = F."""
    return (force + P_TANK * A_B) / A_A


@pytest.fixture(scope="module")
def crane():
    model = load_model(model_path("jib_crane"))
    return model, Simulator(model)


def test_model_data(crane):
    model, sim = crane
    assert model.coordinate_names == ["lift_joint", "tilt_joint"]
    assert model.body_names == ["pillar", "lift_boom", "tilt_boom"]
    assert model.actuator_names == ["lift", "tilt"]
    assert [b.mass for b in model.bodies] == [135.0, 270.0, 114.0]  # seed 001 Table I
    np.testing.assert_array_equal(model.initial_z, [0.0, 0.0])
    # the inertias are the slender-beam values the file states: m l^2/12 + m a^2/12 transverse,
    # m a^2/6 about the long axis (x for the booms, y for the pillar), section sides a
    for body, length, side, long_axis in (
        ("pillar", 1.52, 0.20, 1),
        ("lift_boom", 2.32, 0.15, 0),
        ("tilt_boom", 2.00, 0.12, 0),
    ):
        b = model.bodies[model.body_names.index(body)]
        expected = np.full(3, b.mass * (length**2 + side**2) / 12)
        expected[long_axis] = b.mass * side**2 / 6
        np.testing.assert_allclose(np.diag(b.inertia), expected, rtol=1e-4)
        assert np.count_nonzero(b.inertia - np.diag(np.diag(b.inertia))) == 0
    assert set(model.extra) <= {"cosim"}  # kept raw for the co-simulation master


def test_static_forces_match_hand_statics_and_hold_the_crane(crane):
    model, sim = crane
    for lift, tilt in ((0.0, 0.0), (0.3, -0.4), (-0.2, 0.5)):
        forces = sim.static_actuator_forces([lift, tilt])
        np.testing.assert_allclose(forces, hand_statics(lift, tilt), rtol=1e-10)
        # and the crane stays put under them: zero acceleration, no drift over 1 s
        sim.set_state([lift, tilt])
        sim.actuator_forces[:] = forces
        assert np.max(np.abs(sim.accelerations(sim.z, sim.zd))) < 1e-10
        for _ in range(1000):
            sim.step_rk4(1e-3)
        assert np.max(np.abs(sim.z - [lift, tilt])) < 1e-9


def test_static_equilibrium_under_given_cylinder_forces_is_the_hand_statics_pose(crane):
    """The inverse problem: given cylinder forces, the pose where the crane rests. The forces
    come from the hand statics at a pose; Newton from a guess 0.1 rad off must find that pose."""
    model, sim = crane
    for lift, tilt in ((0.25, -0.3), (-0.15, 0.4)):
        forces = hand_statics(lift, tilt)
        z = sim.static_equilibrium([lift + 0.1, tilt - 0.1], forces=forces)
        np.testing.assert_allclose(z, [lift, tilt], atol=1e-8)


def test_static_pressures_at_the_reference_pose_are_as_designed(crane):
    model, sim = crane
    forces = sim.static_actuator_forces(model.initial_z)
    p_lift, p_tilt = (cap_pressure(f) for f in forces)
    print("\nJib crane at rest in the reference pose (booms horizontal), seed 001 areas:")
    print(f"  lift cylinder: F = {forces[0] / 1e3:.2f} kN -> p_A = (F + p_T A_B)/A_A = {p_lift / 1e5:.1f} bar abs")
    print(f"  tilt cylinder: F = {forces[1] / 1e3:.2f} kN -> p_A = {p_tilt / 1e5:.1f} bar abs")
    assert forces[0] > 0 and forces[1] > 0  # both push (extending lifts)
    assert 40e5 < p_lift < 66e5  # seed 001 Table III: ~65 bar
    assert 10e5 < p_tilt < P_SUPPLY
    assert cap_pressure(hand_statics(-0.4, 0.0)[0]) > P_SUPPLY
    # over the working range (model file comment) the 80 bar supply still holds the load;
    # with the boom drooping below -0.35 rad it no longer can (an honest limit of the geometry)
    # and, at rest, both cap sides stay in the tens of bar (file comment: lift 53 .. 75, tilt 11 .. 28 bar)
    for lift in np.linspace(-0.3, 0.4, 8):
        for tilt in np.linspace(-0.6, 0.6, 9):
            pressures = [cap_pressure(f) for f in hand_statics(lift, tilt)]
            assert max(pressures) < P_SUPPLY and min(pressures) > 10e5, (lift, tilt, pressures)


def test_cylinders_stay_within_their_strokes(crane):
    model, sim = crane
    sim.set_state(model.initial_z)
    lengths, _ = sim.actuator_lengths_rates()
    for actuator, length in zip(model.actuators, lengths):
        x = length - actuator.closed_length
        # margin from both end stops at the reference pose: at least 20 % of the stroke
        assert 0.2 * actuator.stroke < x < 0.8 * actuator.stroke, (actuator.name, x)
    # the working range, lift -0.3..0.4 rad and tilt -0.6..0.6 rad, fits the strokes
    for lift in np.linspace(-0.3, 0.4, 8):
        for tilt in np.linspace(-0.6, 0.6, 9):
            sim.set_state([lift, tilt])
            lengths, _ = sim.actuator_lengths_rates()
            for actuator, length in zip(model.actuators, lengths):
                assert actuator.closed_length <= length <= actuator.closed_length + actuator.stroke


def test_actuator_lengths_and_rates(crane):
    model, sim = crane
    rng = np.random.default_rng(11)
    for _ in range(5):
        z, zd = rng.uniform(-0.5, 0.5, 2), rng.normal(size=2)
        sim.set_state(z, zd)
        lengths, rates = sim.actuator_lengths_rates()
        p = hand_pose(*z)
        np.testing.assert_allclose(
            lengths,
            [np.linalg.norm(p["lift_boom"] - p["lift_pillar"]), np.linalg.norm(p["tilt_tilt"] - p["tilt_lift"])],
            rtol=1e-13,
        )
        eps = 1e-6
        sim.set_state(z + eps * zd)
        plus, _ = sim.actuator_lengths_rates()
        sim.set_state(z - eps * zd)
        minus, _ = sim.actuator_lengths_rates()
        np.testing.assert_allclose(rates, (plus - minus) / (2 * eps), rtol=1e-7, atol=1e-10)
        # the force mapping uses the same kinematics: L_z zd = Ldot
        np.testing.assert_allclose(sim.actuator_jacobian(z) @ zd, rates, rtol=1e-12, atol=1e-14)
        # the live views are refreshed by every step: after one RK4 step they equal a fresh evaluation
        sim.set_state(z, zd)
        sim.step_rk4(1e-3)
        after_step = (sim.actuator_length.copy(), sim.actuator_rate.copy())
        fresh = sim.actuator_lengths_rates()
        np.testing.assert_array_equal(after_step[0], fresh[0])
        np.testing.assert_array_equal(after_step[1], fresh[1])


def test_helpers_at_other_states_leave_the_live_actuator_views_at_the_simulator_state(crane):
    """sim.actuator_length / actuator_rate are read by the coupling after every step; evaluating
    the model elsewhere (accelerations, mass matrix, forces, Jacobians, statics) must not move them."""
    model, sim = crane
    z, zd = np.array([0.1, 0.2]), np.array([0.3, -0.1])
    sim.set_state(z, zd)
    p = hand_pose(*z)
    expected = [np.linalg.norm(p["lift_boom"] - p["lift_pillar"]), np.linalg.norm(p["tilt_tilt"] - p["tilt_lift"])]
    rates = sim.actuator_jacobian(z) @ zd
    other, other_rate = np.array([0.5, -0.5]), np.zeros(2)
    sim.accelerations(other, other_rate)
    sim.mass_matrix(other)
    sim.generalized_forces(other, other_rate, np.zeros(2))
    sim.constraints(other, other_rate)
    sim.actuator_jacobian(other)
    sim.marker_jacobian("tip", other)
    sim.static_actuator_forces(other)
    sim.static_equilibrium(other, forces=hand_statics(*other))
    sim.solve_pose({"tip": [3.5, 2.5, 0.0]}, z_guess=[0.4, -0.3])
    np.testing.assert_allclose(sim.actuator_length, expected, rtol=1e-13)
    np.testing.assert_allclose(sim.actuator_rate, rates, rtol=1e-12)
    np.testing.assert_array_equal(sim.z, z)


def test_generalized_force_of_a_cylinder_is_its_virtual_work(crane):
    """Q = L_z^T F: a unit push on the lift cylinder does work L_z . dz."""
    model, sim = crane
    z = np.array([0.2, -0.3])
    base = sim.generalized_forces(z, np.zeros(2), np.zeros(2))
    pushed = sim.generalized_forces(z, np.zeros(2), np.array([1000.0, 0.0]))
    np.testing.assert_allclose(pushed - base, 1000.0 * sim.actuator_jacobian(z)[0], rtol=1e-12)


def test_static_forces_refuse_a_pose_that_no_actuator_can_hold(tmp_path):
    text = model_path("jib_crane").read_text()
    start = text.index('[[actuators]]\nname = "tilt"')
    broken = tmp_path / "crane_without_tilt_cylinder.toml"
    broken.write_text(text[:start])
    sim = Simulator(load_model(broken))
    with pytest.raises(SimulationError, match="tilt_joint"):
        sim.static_actuator_forces([0.0, 0.0])


def test_solve_pose_puts_the_tip_where_planar_inverse_kinematics_says(crane):
    """Tip target -> joint angles against the closed-form inverse kinematics of a 2R arm
    (l1 = 2.32 m from the lift joint to the tilt joint, l2 = 2 m to the tip)."""
    model, sim = crane
    l1, l2 = 2.32, 2.0
    target = np.array([3.5, 2.5, 0.0])
    dx, dy = target[0] - J1[0], target[1] - J1[1]
    for branch, guess in ((-1, [0.4, -0.3]), (+1, [-0.1, 0.5])):
        tilt = branch * math.acos((dx * dx + dy * dy - l1 * l1 - l2 * l2) / (2 * l1 * l2))
        lift = math.atan2(dy, dx) - math.atan2(l2 * math.sin(tilt), l1 + l2 * math.cos(tilt))
        z = sim.solve_pose({"tip": target}, z_guess=guess)
        np.testing.assert_allclose(z, [lift, tilt], atol=1e-10)
    with pytest.raises(SimulationError, match="out of reach"):
        sim.solve_pose({"tip": [6.0, 1.52, 0.0]}, z_guess=[0.0, 0.0])
