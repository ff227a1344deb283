"""A four-bar closed by one cut joint: constraint violation, the output angle
against the closed-form crank-rocker kinematics, and RK4 against the implicit
trapezoidal rule (ALi3-P).

Independent reference: the rocker angle from the intersection of the circle
about the crank pin (radius = coupler) with the circle about the rocker pivot
(radius = rocker), for the simulated crank angle. Three-dimensional loops: the
same four-bar turned skew (same closed form), and a spatial RSSR against the
conservation of energy.
"""

import math
from pathlib import Path

import numpy as np
import pytest

from cosim.multibody import SimulationError, Simulator, load_model

MODEL = Path(__file__).parent / "models_mbs" / "four_bar.toml"
# the same mechanism with a massless coupler: a distance cut joint crank pin - rocker tip
DISTANCE_MODEL = Path(__file__).parent / "models_mbs" / "four_bar_distance.toml"
CRANK, COUPLER, ROCKER, GROUND_LINK = 0.1, 0.35, 0.3, 0.4
Q_REFERENCE = np.array([0.298721895053173, 0.282387580212692])
CRANK_REFERENCE = math.pi / 2  # the crank is vertical at the reference pose
ROCKER_REFERENCE = math.atan2(Q_REFERENCE[1], Q_REFERENCE[0] - GROUND_LINK)


def rocker_angle_closed_form(crank_angle):
    """Absolute rocker angle of the open (upper) assembly for an absolute crank angle."""
    P = CRANK * np.array([math.cos(crank_angle), math.sin(crank_angle)])
    O_B = np.array([GROUND_LINK, 0.0])
    D = np.linalg.norm(O_B - P)
    ex = (O_B - P) / D
    ey = np.array([-ex[1], ex[0]])
    x = (COUPLER**2 - ROCKER**2 + D**2) / (2 * D)
    Q = P + x * ex + math.sqrt(COUPLER**2 - x**2) * ey
    return math.atan2(Q[1], Q[0] - GROUND_LINK)


def wrapped(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


def start(sim, crank=0.3, crank_rate=20.0):
    """Assembled initial state: loop closure with the crank held, consistent rates."""
    guess, rates = np.zeros(sim.model.n_dof), np.zeros(sim.model.n_dof)
    guess[0], rates[0] = crank, crank_rate
    z = sim.solve_loop_closure(guess, fixed=["crank_angle"])
    zd = sim.consistent_velocities(z, rates, fixed=["crank_angle"])
    sim.set_state(z, zd)
    assert sim.constraint_violation() < 1e-12
    phi, phiz, phid = sim.constraints()
    assert np.max(np.abs(phid)) < 1e-12


def test_reference_pose_file_is_assembled():
    sim = Simulator(load_model(MODEL))
    assert sim.constraint_violation() < 1e-14
    assert abs(wrapped(rocker_angle_closed_form(CRANK_REFERENCE) - ROCKER_REFERENCE)) < 1e-12


@pytest.mark.parametrize("model_file", [MODEL, DISTANCE_MODEL], ids=["point_cut", "distance_cut"])
@pytest.mark.parametrize("method", ["step_rk4", "step_trapezoidal"])
def test_four_bar_violation_and_output_angle_over_10_s(method, model_file):
    sim = Simulator(load_model(model_file))
    rocker_index = sim.model.coordinate_index("rocker_angle")
    start(sim)
    step = getattr(sim, method)
    worst_violation = worst_rate_violation = worst_angle = 0.0
    for k in range(10000):  # 10 s at 1 ms
        step(1e-3)
        if k % 20 == 0:
            phi, _, phi_dot = sim.constraints()
            worst_violation = max(worst_violation, np.max(np.abs(phi)))
            worst_rate_violation = max(worst_rate_violation, np.max(np.abs(phi_dot)))
            rocker = ROCKER_REFERENCE + sim.z[rocker_index]
            expected = rocker_angle_closed_form(CRANK_REFERENCE + sim.z[0])
            worst_angle = max(worst_angle, abs(wrapped(rocker - expected)))
    revolutions = sim.z[0] / (2 * math.pi)
    assert revolutions > 20  # the crank turned fully, many times
    # the issue asks for 1e-6 m; the position projection (RK4, to 1e-12 m) and the converged
    # ALi3 multipliers (trapezoidal) hold it below 1e-10 m
    assert worst_violation < 1e-10, worst_violation
    # the velocity projections hold Phi_z zd = 0 (at a crank-pin speed of ~2 m/s;
    # a single ALi3-P projection with alpha h^2/4 = 2.5 would leave 2e-4 m/s on this light mechanism)
    assert worst_rate_violation < 1e-9, worst_rate_violation
    # the rocker angle is the closed-form one to the same order
    assert worst_angle < 1e-9, worst_angle


def test_rk4_and_trapezoidal_agree_and_trapezoidal_converges_at_second_order():
    def crank_after(method, h, duration=2.0):
        sim = Simulator(load_model(MODEL))
        start(sim)
        for _ in range(int(round(duration / h))):
            getattr(sim, method)(h)
        return sim.z[0]

    reference = crank_after("step_rk4", 5e-4)
    assert abs(crank_after("step_rk4", 1e-3) - reference) < 1e-3
    err_1ms = abs(crank_after("step_trapezoidal", 1e-3) - reference)
    err_05ms = abs(crank_after("step_trapezoidal", 5e-4) - reference)
    # after 2 s (about 9 crank revolutions) the two integrators agree to 0.02 rad at 1 ms ...
    assert err_1ms < 0.02, err_1ms
    # ... and the difference is the trapezoidal rule's O(h^2) error
    assert 3.0 < err_1ms / err_05ms < 5.5, (err_1ms, err_05ms)


def test_trapezoidal_finite_difference_tangent_matches_analytic():
    results = []
    for tangent in ("analytic", "finite_difference"):
        sim = Simulator(load_model(MODEL), tangent=tangent)
        start(sim)
        for _ in range(500):
            sim.step_trapezoidal(1e-3)
            assert sim.newton_iterations <= 10  # either tangent
        rocker = ROCKER_REFERENCE + sim.z[sim.model.coordinate_index("rocker_angle")]
        assert abs(wrapped(rocker - rocker_angle_closed_form(CRANK_REFERENCE + sim.z[0]))) < 1e-9
        results.append(sim.z.copy())
    # both converge the same Newton problem to 1e-10; they differ only by that
    np.testing.assert_allclose(results[0], results[1], atol=1e-7)


def test_static_equilibrium_with_a_cut_joint_minimizes_the_closed_form_potential():
    """Under gravity alone the four-bar rests where the potential of its three links,
    written with the closed-form kinematics, is least."""
    from scipy.optimize import minimize_scalar

    masses = (0.5, 1.0, 0.8)  # crank, coupler, rocker (four_bar.toml), centres at mid-length

    def potential(crank_angle):
        P = CRANK * np.array([math.cos(crank_angle), math.sin(crank_angle)])
        rocker = rocker_angle_closed_form(crank_angle)
        Q = np.array([GROUND_LINK, 0.0]) + ROCKER * np.array([math.cos(rocker), math.sin(rocker)])
        heights = (P[1] / 2, (P[1] + Q[1]) / 2, Q[1] / 2)
        return 9.81 * sum(m * y for m, y in zip(masses, heights))

    best = minimize_scalar(potential, bounds=(-math.pi, math.pi), method="bounded", options={"xatol": 1e-12})
    sim = Simulator(load_model(MODEL))
    # an assembled guess 0.2 rad off the minimum, reached by continuation from the reference pose
    guess = np.zeros(3)
    for crank in np.linspace(0.0, wrapped(best.x - CRANK_REFERENCE) + 0.2, 20):
        guess[0] = crank
        guess = sim.solve_loop_closure(guess, fixed=["crank_angle"])
    z = sim.static_equilibrium(guess)
    assert sim.constraint_violation() < 1e-12
    assert abs(wrapped(CRANK_REFERENCE + z[0] - best.x)) < 1e-6
    # and it is at rest there: accelerations vanish
    assert np.max(np.abs(sim.accelerations(z, np.zeros(3)))) < 1e-6


def test_target_pose_with_a_closed_loop_matches_the_closed_form_rocker(tmp_path):
    """solve_pose: put the crank pin at a target point; the loop is closed by the same Newton
    iteration, and the rocker lands where the circle intersection says."""
    path = tmp_path / "four_bar_pin.toml"  # the four-bar plus a marker at the crank pin (0, 0.1)
    path.write_text(MODEL.read_text() + '\n[[markers]]\nname = "crank_pin"\nbody = "crank"\npoint = [0.0, 0.1, 0.0]\n')
    sim = Simulator(load_model(path))
    crank = 2.0  # absolute crank angle, rad
    target = [CRANK * math.cos(crank), CRANK * math.sin(crank), 0.0]
    z = sim.solve_pose({"crank_pin": target}, z_guess=np.zeros(sim.model.n_dof))
    sim.set_state(z)
    assert sim.constraint_violation() < 1e-12
    assert abs(wrapped(CRANK_REFERENCE + z[0] - crank)) < 1e-10
    rocker = ROCKER_REFERENCE + z[sim.model.coordinate_index("rocker_angle")]
    assert abs(wrapped(rocker - rocker_angle_closed_form(crank))) < 1e-10


def test_a_heavier_loop_at_the_default_alpha_is_refused_with_the_alpha_it_needs(tmp_path):
    """The four-bar 100 times heavier: at alpha = 1e7 and 1 ms the ALi3 multipliers cannot
    converge (alpha h^2/4 |Phi_z|^2 is 0.07 of the mass); the error says so and names an alpha,
    and with that alpha the step converges and keeps the loop closed."""
    import re

    text = MODEL.read_text()
    text = re.sub(r"mass = ([0-9.e-]+)", lambda mo: f"mass = {100 * float(mo.group(1))!r}", text)
    text = re.sub(
        r"inertia = \[([^\]]*)\]",
        lambda mo: "inertia = [" + ", ".join(repr(100 * float(x)) for x in mo.group(1).split(",")) + "]",
        text,
    )
    path = tmp_path / "heavy_four_bar.toml"
    path.write_text(text)
    sim = Simulator(load_model(path))
    start(sim)
    with pytest.raises(SimulationError, match="try alpha >=") as info:
        for _ in range(100):
            sim.step_trapezoidal(1e-3)
    suggested = float(re.search(r"try alpha >= ([0-9.e+]+)", str(info.value)).group(1))
    assert 1e8 < suggested < 1e10
    sim = Simulator(load_model(path), alpha=suggested)
    start(sim)
    for _ in range(1000):
        sim.step_trapezoidal(1e-3)
        assert sim.newton_iterations <= 10
    assert sim.constraint_violation() < 1e-10


# ------------------------------------------------------------ three-dimensional loops
def _toml_value(x):
    if isinstance(x, str):
        return f'"{x}"'
    if isinstance(x, (list, tuple, np.ndarray)):
        return "[" + ", ".join(repr(float(v)) for v in x) + "]"
    return repr(x)


def _write_model(doc, path):
    """A model dict (as tomllib reads it) back to a file."""
    lines = ["[model]"] + [f"{k} = {_toml_value(v)}" for k, v in doc["model"].items()] + [""]
    for table in ("bodies", "joints", "markers", "cut_joints"):
        for entry in doc.get(table, []):
            lines += [f"[[{table}]]"] + [f"{k} = {_toml_value(v)}" for k, v in entry.items()] + [""]
    path.write_text("\n".join(lines))
    return path


def test_four_bar_turned_out_of_every_coordinate_plane_keeps_the_closed_form(tmp_path):
    """The same four-bar, rigidly rotated so that its plane is skew to all axes (gravity turned
    with it): all three rows of the point cut joint are non-zero and one is redundant. The
    physics is unchanged, so the closed-form rocker angle and the violation bounds must hold."""
    import tomllib

    doc = tomllib.loads(MODEL.read_text())
    u = np.array([1.0, 2.0, 3.0]) / math.sqrt(14.0)
    K = np.array([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
    R = np.eye(3) + math.sin(0.7) * K + (1 - math.cos(0.7)) * K @ K
    doc["model"]["gravity"] = R @ np.array(doc["model"]["gravity"])
    for b in doc["bodies"]:
        b["com"] = R @ np.array(b["com"], float)
        xx, yy, zz, xy, xz, yz = b["inertia"]
        J = R @ np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]]) @ R.T
        b["inertia"] = [J[0, 0], J[1, 1], J[2, 2], J[0, 1], J[0, 2], J[1, 2]]
    for j in doc["joints"]:
        j["point"], j["axis"] = R @ np.array(j["point"], float), R @ np.array(j["axis"], float)
    for mk in doc["markers"]:
        mk["point"] = R @ np.array(mk["point"], float)
    sim = Simulator(load_model(_write_model(doc, tmp_path / "skew_four_bar.toml")))
    assert np.min(np.max(np.abs(sim.constraints()[1]), axis=1)) > 0.01  # no zero row
    start(sim)
    rocker_index = sim.model.coordinate_index("rocker_angle")
    worst_angle = worst_violation = 0.0
    for k in range(2000):
        sim.step_rk4(1e-3)
        if k % 20 == 0:
            phi, _, phi_dot = sim.constraints()
            worst_violation = max(worst_violation, np.max(np.abs(phi)), np.max(np.abs(phi_dot)))
            rocker = ROCKER_REFERENCE + sim.z[rocker_index]
            worst_angle = max(worst_angle, abs(wrapped(rocker - rocker_angle_closed_form(CRANK_REFERENCE + sim.z[0]))))
    assert sim.z[0] > 4 * math.pi
    assert worst_violation < 1e-10 and worst_angle < 1e-9, (worst_violation, worst_angle)


def test_spatial_rssr_with_a_distance_cut_conserves_energy(tmp_path):
    """A spatial crank-rocker (RSSR): crank about z, rocker about x (skew axes), the massless
    coupler a distance cut joint. With ideal constraints the energy T + V is conserved: RK4 keeps it
    to its rounding floor, the trapezoidal rule to its O(h^2), and the two agree to that order."""

    def rod(mass, a, b, side=0.03):
        a, b = np.array(a, float), np.array(b, float)
        length, axis = np.linalg.norm(b - a), (b - a) / np.linalg.norm(b - a)
        transverse = mass * (length**2 + side**2) / 12
        J = transverse * np.eye(3) + (mass * side**2 / 6 - transverse) * np.outer(axis, axis)
        return {"com": (a + b) / 2, "inertia": [J[0, 0], J[1, 1], J[2, 2], J[0, 1], J[0, 2], J[1, 2]]}

    G, P, B, Q = [0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.4, 0.1, 0.0], [0.4, 0.1, 0.3]
    doc = {
        "model": {"name": "rssr", "gravity": [0.0, -9.81, 0.0]},
        "bodies": [{"name": "crank", "mass": 1.0, **rod(1.0, G, P)}, {"name": "rocker", "mass": 2.0, **rod(2.0, B, Q)}],
        "joints": [
            {
                "name": "crank_angle",
                "type": "revolute",
                "parent": "ground",
                "child": "crank",
                "point": G,
                "axis": [0.0, 0.0, 1.0],
            },
            {
                "name": "rocker_angle",
                "type": "revolute",
                "parent": "ground",
                "child": "rocker",
                "point": B,
                "axis": [1.0, 0.0, 0.0],
            },
        ],
        "markers": [
            {"name": "crank_pin", "body": "crank", "point": P},
            {"name": "rocker_tip", "body": "rocker", "point": Q},
        ],
        "cut_joints": [{"name": "coupler", "type": "distance", "from": "crank_pin", "to": "rocker_tip"}],
    }
    model = load_model(_write_model(doc, tmp_path / "rssr.toml"))

    def run(method, h, alpha):
        sim = Simulator(model, alpha=alpha)
        sim.set_state(np.zeros(2), sim.consistent_velocities(np.zeros(2), [8.0, 0.0], fixed=["crank_angle"]))
        e0, drift = sum(sim.energy()), 0.0
        for k in range(int(round(2.0 / h))):
            getattr(sim, method)(h)
            if k % 10 == 0:
                drift = max(drift, abs(sum(sim.energy()) - e0))
                assert sim.constraint_violation() < 1e-10
        return sim.z.copy(), drift / e0

    z_rk4, drift_rk4 = run("step_rk4", 1e-3, 1e7)
    assert drift_rk4 < 1e-7, drift_rk4  # the rounding floor of alpha = 1e7
    # ALi3 at 1 ms needs alpha h^2/4 |Phi_z|^2 >~ 10 M here: alpha = 1e9 (docs/multibody.md, "Choosing α")
    (z_1, drift_1), (z_05, drift_05) = run("step_trapezoidal", 1e-3, 1e9), run("step_trapezoidal", 5e-4, 1e9)
    assert drift_1 < 2e-5 and 3.5 < drift_1 / drift_05 < 4.5, (drift_1, drift_05)
    d_1, d_05 = np.max(np.abs(z_1 - z_rk4)), np.max(np.abs(z_05 - z_rk4))
    assert d_1 < 1e-2 and 3.5 < d_1 / d_05 < 4.5, (d_1, d_05)
