"""Open-tree dynamics of the semi-recursive kernel against an independent formulation.

The reference is written here, from scratch: absolute body poses as sympy
expressions of the joint coordinates (rotation matrices from the matrix
exponential of the axis, translations by composition), the Lagrangian
T - V of the bodies in absolute coordinates, and Lagrange's equations
M(q) q'' = dL/dq - d/dq(dL/dq') q', integrated by scipy's DOP853 to 1e-12.
Nothing of the recursive formulation (composite velocities, R columns,
accumulated inertias) is used by the reference.
"""

import math
from pathlib import Path

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp

from cosim.multibody import Simulator, load_model

G = 9.81


# ------------------------------------------------------------ test machines
def rod_inertia(mass, length, axis, thickness=0.05):
    """Uniform rod of square section along a unit axis: long-axis m a^2/6, transverse m l^2/12 + m a^2/12."""
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    long_axis = mass * thickness**2 / 6
    transverse = mass * length**2 / 12 + mass * thickness**2 / 12
    return transverse * np.eye(3) + (long_axis - transverse) * np.outer(axis, axis)


def skewed_inertia(mass, seed):
    """A full (non-diagonal) physical inertia tensor: principal moments rotated arbitrarily."""
    rng = np.random.default_rng(seed)
    principal = mass * np.array([0.02, 0.03, 0.04])
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return Q @ np.diag(principal) @ Q.T


def double_pendulum():
    return {
        "gravity": [0.0, -G, 0.0],
        "bodies": [
            dict(name="upper", mass=1.3, com=[0.5, 0.0, 0.0], inertia=rod_inertia(1.3, 1.0, [1, 0, 0])),
            dict(name="lower", mass=0.8, com=[1.35, 0.0, 0.0], inertia=rod_inertia(0.8, 0.7, [1, 0, 0])),
        ],
        "joints": [
            dict(name="shoulder", type="revolute", parent="ground", child="upper", point=[0, 0, 0], axis=[0, 0, 1]),
            dict(name="elbow", type="revolute", parent="upper", child="lower", point=[1.0, 0, 0], axis=[0, 0, 1]),
        ],
    }


def spatial_chain():
    """Revolute - prismatic - revolute with three non-parallel axes and full inertia tensors."""
    return {
        "gravity": [0.0, 0.0, -G],
        "bodies": [
            dict(name="base", mass=2.0, com=[0.3, 0.1, 0.05], inertia=skewed_inertia(2.0, 1)),
            dict(name="slider", mass=1.2, com=[0.6, 0.2, 0.3], inertia=skewed_inertia(1.2, 2)),
            dict(name="arm", mass=0.7, com=[0.9, 0.5, 0.2], inertia=skewed_inertia(0.7, 3)),
        ],
        "joints": [
            dict(name="yaw", type="revolute", parent="ground", child="base", point=[0, 0, 0], axis=[0.1, 0.2, 1.0]),
            dict(
                name="slide", type="prismatic", parent="base", child="slider", point=[0.3, 0, 0], axis=[1.0, 0.3, -0.4]
            ),
            dict(
                name="roll", type="revolute", parent="slider", child="arm", point=[0.7, 0.2, 0.3], axis=[1.0, -0.5, 0.3]
            ),
        ],
        # a spring keeps the slider near its reference position
        "markers": [
            dict(name="anchor", body="base", point=[0.3, 0.0, 0.0]),
            dict(name="slider_pin", body="slider", point=[0.6, 0.2, 0.3]),
        ],
        "spring_dampers": [dict(name="slide_spring", **{"from": "anchor", "to": "slider_pin"}, stiffness=150.0)],
    }


def branched_tree():
    """Branches, a fixed joint in the middle, and a second root: every case of the ancestor walk."""
    return {
        "gravity": [0.0, 0.0, -G],
        "bodies": [
            dict(
                name=f"b{k}",
                mass=1.0 + 0.3 * k,
                com=list(np.array([0.2, 0.1, 0.0]) * (k + 1)),
                inertia=skewed_inertia(1.0 + 0.3 * k, 10 + k),
            )
            for k in (0, 1, 2, 4, 5, 6)
        ],
        "joints": [
            dict(name="j0", type="revolute", parent="ground", child="b0", point=[0, 0, 0], axis=[0, 0, 1]),
            dict(name="j1", type="revolute", parent="b0", child="b1", point=[0.3, 0, 0], axis=[1, 0, 0]),
            dict(name="j2", type="prismatic", parent="b0", child="b2", point=[0, 0, 0], axis=[0, 1, 1]),
            dict(name="j4", type="fixed", parent="b1", child="b4"),
            dict(name="j5", type="revolute", parent="b4", child="b5", point=[1.0, 0.5, 0.2], axis=[1, 1, 1]),
            dict(name="j6", type="revolute", parent="ground", child="b6", point=[-1, 0, 0], axis=[0, 1, 0]),
        ],
    }


def write_model(spec, path):
    """The test machine as a model file (the documented format)."""

    def vec(v):
        return "[" + ", ".join(repr(float(x)) for x in v) + "]"

    lines = ["[model]", f'name = "{path.stem}"', f"gravity = {vec(spec['gravity'])}", ""]
    for b in spec["bodies"]:
        J = np.asarray(b["inertia"])
        lines += [
            "[[bodies]]",
            f'name = "{b["name"]}"',
            f"mass = {b['mass']!r}",
            f"com = {vec(b['com'])}",
            f"inertia = {vec([J[0, 0], J[1, 1], J[2, 2], J[0, 1], J[0, 2], J[1, 2]])}",
            "",
        ]
    for j in spec["joints"]:
        lines += [
            "[[joints]]",
            f'name = "{j["name"]}"',
            f'type = "{j["type"]}"',
            f'parent = "{j["parent"]}"',
            f'child = "{j["child"]}"',
        ]
        for key in ("point", "axis"):
            if key in j:
                lines.append(f"{key} = {vec(j[key])}")
        lines.append("")
    for mk in spec.get("markers", []):
        lines += ["[[markers]]", f'name = "{mk["name"]}"', f'body = "{mk["body"]}"', f"point = {vec(mk['point'])}", ""]
    for s in spec.get("spring_dampers", []):
        lines += [
            "[[spring_dampers]]",
            f'name = "{s["name"]}"',
            f'from = "{s["from"]}"',
            f'to = "{s["to"]}"',
            f"stiffness = {s['stiffness']!r}",
            "",
        ]
    path.write_text("\n".join(lines))
    return path


# ------------------------------------------------------------ the independent reference
class LagrangeReference:
    """Absolute-coordinate kinematics and Lagrange's equations of a joint tree, in sympy."""

    def __init__(self, spec):
        joints = spec["joints"]
        dof_joints = [j for j in joints if j["type"] != "fixed"]
        n = len(dof_joints)
        q = sp.symbols(f"q0:{n}")
        qd = sp.symbols(f"qd0:{n}")
        index = {j["name"]: k for k, j in enumerate(dof_joints)}
        poses = {"ground": (sp.eye(3), sp.zeros(3, 1))}
        remaining = list(joints)
        while remaining:  # place bodies whose parent is placed
            for j in list(remaining):
                if j["parent"] not in poses:
                    continue
                A_p, p_p = poses[j["parent"]]
                if j["type"] == "fixed":
                    poses[j["child"]] = (A_p, p_p)
                else:
                    u = sp.Matrix(j["axis"]) / sp.sqrt(sum(sp.nsimplify(x) ** 2 for x in j["axis"]))
                    u = sp.Matrix([sp.Float(float(x)) for x in u])
                    angle = q[index[j["name"]]]
                    if j["type"] == "revolute":
                        K = sp.Matrix([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
                        R = sp.eye(3) + sp.sin(angle) * K + (1 - sp.cos(angle)) * K * K
                        r0 = sp.Matrix([sp.Float(float(x)) for x in j["point"]])
                        poses[j["child"]] = (A_p * R, A_p * (r0 - R * r0) + p_p)
                    else:
                        poses[j["child"]] = (A_p, p_p + A_p * u * angle)
                remaining.remove(j)
        grav = sp.Matrix(spec["gravity"])
        T = sp.Integer(0)
        V = sp.Integer(0)
        qv, qdv = sp.Matrix(q), sp.Matrix(qd)
        self.jacobians = []
        for b in spec["bodies"]:
            A, p = poses[b["name"]]
            g = A * sp.Matrix([sp.Float(float(x)) for x in b["com"]]) + p
            Jv = g.jacobian(qv)
            # angular-velocity Jacobian: w~ = sum_k dA/dq_k A^T qd_k
            Jw = sp.zeros(3, n)
            for k in range(n):
                W = A.diff(q[k]) * A.T
                Jw[:, k] = sp.Matrix([W[2, 1], W[0, 2], W[1, 0]])
            J0 = sp.Matrix(np.asarray(b["inertia"], float).tolist())
            JG = A * J0 * A.T
            v = Jv * qdv
            w = Jw * qdv
            T += sp.Rational(1, 2) * b["mass"] * (v.T * v)[0] + sp.Rational(1, 2) * (w.T * JG * w)[0]
            V += -b["mass"] * (grav.T * g)[0]
            self.jacobians.append(
                (
                    b["mass"],
                    sp.lambdify([q], Jv, "numpy", cse=True),
                    sp.lambdify([q], Jw, "numpy", cse=True),
                    sp.lambdify([q], JG, "numpy", cse=True),
                )
            )
        for s in spec.get("spring_dampers", []):
            mk = {m["name"]: m for m in spec["markers"]}
            ends = []
            for key in ("from", "to"):
                m = mk[s[key]]
                A, p = poses[m["body"]]
                ends.append(A * sp.Matrix([sp.Float(float(x)) for x in m["point"]]) + p)
            free = float(np.linalg.norm(np.subtract(mk[s["to"]]["point"], mk[s["from"]]["point"])))
            length = sp.sqrt(((ends[1] - ends[0]).T * (ends[1] - ends[0]))[0])
            V += sp.Rational(1, 2) * s["stiffness"] * (length - free) ** 2
        self.n, self._symbols, self._T, self._V = n, (q, qd), T, V
        self._gravity = np.asarray(spec["gravity"], float)
        self._has_springs = bool(spec.get("spring_dampers"))
        self._equations = None

    def _derive_equations(self):
        """Lagrange's equations, derived on first use (the slow part of the reference)."""
        (q, qd), T, V = self._symbols, self._T, self._V
        qv, qdv = sp.Matrix(q), sp.Matrix(qd)
        L = T - V
        dL_dqd = sp.Matrix([L.diff(x) for x in qd])
        M = dL_dqd.jacobian(qdv)
        rhs = sp.Matrix([L.diff(x) for x in q]) - dL_dqd.jacobian(qv) * qdv
        self.mass_matrix = sp.lambdify([q], M, "numpy", cse=True)
        self.rhs = sp.lambdify([q, qd], rhs, "numpy", cse=True)
        self._energy = sp.lambdify([q, qd], T + V, "numpy", cse=True)
        self._equations = True

    def energy(self, z, zd):
        if self._equations is None:
            self._derive_equations()
        return self._energy(z, zd)

    def accelerations(self, z, zd):
        if self._equations is None:
            self._derive_equations()
        return np.linalg.solve(np.asarray(self.mass_matrix(z), float), np.asarray(self.rhs(z, zd), float).ravel())

    def trajectory(self, z0, zd0, times):
        n = self.n

        def f(t, y):
            return np.concatenate([y[n:], self.accelerations(y[:n], y[n:])])

        sol = solve_ivp(
            f, (times[0], times[-1]), np.concatenate([z0, zd0]), method="DOP853", t_eval=times, rtol=1e-12, atol=1e-12
        )
        assert sol.success
        return sol.y[:n].T, sol.y[n:].T

    def numeric_accelerations(self, z, zd, step=1e-5):
        """Lagrange's equations evaluated numerically from J^T M J (no symbolic derivation):
        M qdd = 1/2 [qd^T dM/dq_k qd]_k - (sum_k dM/dq_k qd_k) qd + sum_b m_b Jv_b^T g,
        dM/dq_k by central differences of slow_mass_matrix (gravity only, no springs)."""
        if self._has_springs:
            raise NotImplementedError("numeric_accelerations covers gravity only")
        z, zd = np.asarray(z, float), np.asarray(zd, float)
        dM = []
        for k in range(self.n):
            e = np.zeros(self.n)
            e[k] = step
            dM.append((self.slow_mass_matrix(z + e) - self.slow_mass_matrix(z - e)) / (2 * step))
        rhs = np.array([0.5 * zd @ dMk @ zd for dMk in dM]) - sum(dMk * zd[k] for k, dMk in enumerate(dM)) @ zd
        for mass, Jv, _, _ in self.jacobians:
            rhs += mass * np.asarray(Jv(z), float).reshape(3, self.n).T @ self._gravity
        return np.linalg.solve(self.slow_mass_matrix(z), rhs)

    def slow_mass_matrix(self, z):
        """J^T M J assembled body by body from the absolute Jacobians."""
        M = np.zeros((self.n, self.n))
        for mass, Jv, Jw, JG in self.jacobians:
            jv = np.asarray(Jv(z), float).reshape(3, self.n)
            jw = np.asarray(Jw(z), float).reshape(3, self.n)
            M += mass * jv.T @ jv + jw.T @ np.asarray(JG(z), float) @ jw
        return M


_REFERENCES = {}


def reference_for(builder):
    """One sympy reference per test machine for the whole module (building it is the slow part)."""
    if builder not in _REFERENCES:
        _REFERENCES[builder] = LagrangeReference(builder())
    return _REFERENCES[builder]


def simulate_rk4(sim, z0, zd0, h, times):
    sim.set_state(z0, zd0)
    out_z, out_zd = [sim.z.copy()], [sim.zd.copy()]
    steps = np.rint(np.diff(times) / h).astype(int)
    for count in steps:
        for _ in range(count):
            sim.step_rk4(h)
        out_z.append(sim.z.copy())
        out_zd.append(sim.zd.copy())
    return np.array(out_z), np.array(out_zd)


# ------------------------------------------------------------ tests
@pytest.mark.parametrize("forward_dynamics", ["mass_matrix", "articulated"])
@pytest.mark.parametrize(
    "builder, z0, zd0",
    [
        (double_pendulum, [0.6, -0.9], [0.0, 1.5]),
        # the spatial chain's symbolic reference takes a minute to derive: a slow probe (-m slow)
        pytest.param(spatial_chain, [0.4, 0.05, -0.7], [1.0, -0.2, 2.0], marks=pytest.mark.slow),
    ],
)
def test_trajectory_matches_lagrange_equations(tmp_path, builder, z0, zd0, forward_dynamics):
    """Both forward-dynamics paths of the kernel: R^T M R + Cholesky and the O(N) recursion."""
    spec = builder()
    sim = Simulator(
        load_model(write_model(spec, tmp_path / f"{builder.__name__}.toml")), forward_dynamics=forward_dynamics
    )
    reference = reference_for(builder)
    # one evaluation first: the equations themselves
    for k in range(3):
        rng = np.random.default_rng(k)
        z, zd = rng.normal(size=sim.model.n_dof), rng.normal(size=sim.model.n_dof)
        np.testing.assert_allclose(sim.accelerations(z, zd), reference.accelerations(z, zd), rtol=1e-10, atol=1e-10)
    times = np.linspace(0.0, 3.0, 31)
    z_ref, zd_ref = reference.trajectory(np.array(z0), np.array(zd0), times)
    z_sim, zd_sim = simulate_rk4(sim, z0, zd0, 1e-3, times)
    # RK4 global error at h = 1 ms over 3 s is ~1e-10 here; 1e-7 leaves margin for the
    # exponential divergence of the double pendulum
    np.testing.assert_allclose(z_sim, z_ref, atol=1e-7)
    np.testing.assert_allclose(zd_sim, zd_ref, atol=1e-6)
    # and the engine's energy equals the reference's T + V along the motion
    for z, zd in zip(z_sim[::10], zd_sim[::10]):
        sim.set_state(z, zd)
        assert abs(sum(sim.energy()) - reference.energy(z, zd)) < 1e-9


def test_rk4_converges_at_fourth_order(tmp_path):
    spec = double_pendulum()
    sim = Simulator(load_model(write_model(spec, tmp_path / "dp.toml")))
    reference = reference_for(double_pendulum)
    times = np.linspace(0.0, 2.0, 21)
    z_ref, _ = reference.trajectory(np.array([0.3, 0.2]), np.array([0.0, 0.0]), times)
    errors = []
    for h in (0.005, 0.0025):
        z_sim, _ = simulate_rk4(sim, [0.3, 0.2], [0.0, 0.0], h, times)
        errors.append(np.max(np.abs(z_sim - z_ref)))
    order = math.log2(errors[0] / errors[1])
    assert 3.5 < order < 4.5, (errors, order)


@pytest.mark.parametrize("builder", [spatial_chain, branched_tree])
def test_mass_matrix_is_spd_and_equals_jacobian_assembly(tmp_path, builder):
    spec = builder()
    sim = Simulator(load_model(write_model(spec, tmp_path / f"{builder.__name__}.toml")))
    reference = reference_for(builder)
    # the engine orders coordinates topologically; the reference in file order of dof joints
    dof_names = [j["name"] for j in spec["joints"] if j["type"] != "fixed"]
    perm = [dof_names.index(n) for n in sim.model.coordinate_names]
    rng = np.random.default_rng(7)
    for _ in range(4):
        z_ref = rng.uniform(-1.5, 1.5, size=len(dof_names))
        z = z_ref[perm]
        M = sim.mass_matrix(z)
        np.testing.assert_allclose(M, M.T, rtol=0, atol=1e-13)
        assert np.min(np.linalg.eigvalsh(M)) > 0
        M_slow = reference.slow_mass_matrix(z_ref)[np.ix_(perm, perm)]
        np.testing.assert_allclose(M, M_slow, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("forward_dynamics", ["mass_matrix", "articulated"])
def test_branched_tree_conserves_energy(tmp_path, forward_dynamics):
    """The bias forces accumulated across branches, fixed joints and two roots:
    a conservative tree keeps T + V (a wrong velocity term would pump energy)."""
    sim = Simulator(load_model(write_model(branched_tree(), tmp_path / "tree.toml")), forward_dynamics=forward_dynamics)
    rng = np.random.default_rng(3)
    sim.set_state(rng.normal(size=sim.model.n_dof), 2 * rng.normal(size=sim.model.n_dof))
    e0 = sum(sim.energy())
    scale = sim.energy()[0]
    for _ in range(2000):
        sim.step_rk4(2e-4)
    assert abs(sum(sim.energy()) - e0) < 1e-9 * scale


@pytest.mark.parametrize("forward_dynamics", ["mass_matrix", "articulated"])
def test_branched_tree_accelerations_match_lagrange_from_the_slow_mass_matrix(tmp_path, forward_dynamics):
    """Both paths on the tree with branches, a fixed joint and two roots, against Lagrange's
    equations evaluated numerically from J^T M J of the absolute body Jacobians."""
    spec = branched_tree()
    sim = Simulator(load_model(write_model(spec, tmp_path / "tree.toml")), forward_dynamics=forward_dynamics)
    reference = reference_for(branched_tree)
    dof_names = [j["name"] for j in spec["joints"] if j["type"] != "fixed"]
    perm = [dof_names.index(n) for n in sim.model.coordinate_names]
    rng = np.random.default_rng(5)
    for _ in range(4):
        z_ref, zd_ref = rng.normal(size=len(dof_names)), 3 * rng.normal(size=len(dof_names))
        expected = reference.numeric_accelerations(z_ref, zd_ref)[perm]
        # central differences of M at 1e-5 leave ~1e-9 of the velocity terms (|zd| ~ 3)
        np.testing.assert_allclose(sim.accelerations(z_ref[perm], zd_ref[perm]), expected, rtol=1e-7, atol=1e-7)


@pytest.mark.parametrize("tangent", ["analytic", "finite_difference"])
@pytest.mark.parametrize(
    "builder, z0, zd0",
    [
        (double_pendulum, [0.6, -0.9], [0.0, 1.5]),
        # the spatial chain needs its symbolic reference (a minute to derive): a slow probe
        pytest.param(spatial_chain, [0.4, 0.05, -0.7], [1.0, -0.2, 2.0], marks=pytest.mark.slow),
    ],
)
def test_trapezoidal_rule_converges_to_lagrange_at_second_order(tmp_path, builder, z0, zd0, tangent):
    """The implicit trapezoidal rule on nonlinear trees, both Newton tangents. The analytic one
    leaves out the stiffness of gravity and the velocity (Coriolis, gyroscopic) terms, so its
    Newton iteration contracts by about h/2 |C| / |M| per iteration instead of quadratically:
    at 1-2 ms that still converges to 1e-10 in at most 3 iterations (finite differences: 2, measured)."""
    sim = Simulator(load_model(write_model(builder(), tmp_path / f"{builder.__name__}.toml")), tangent=tangent)
    z_ref = reference_for(builder).trajectory(np.array(z0), np.array(zd0), np.array([0.0, 1.0]))[0][-1]
    errors = []
    for h in (2e-3, 1e-3):
        sim.set_state(z0, zd0)
        most = 0
        for _ in range(int(round(1.0 / h))):
            sim.step_trapezoidal(h)
            most = max(most, sim.newton_iterations)
        assert most <= (4 if tangent == "analytic" else 3), most  # the stated 3 and 2, one of margin
        errors.append(np.max(np.abs(sim.z - z_ref)))
    assert errors[1] < 1e-4, errors
    assert 3.6 < errors[0] / errors[1] < 4.4, errors


def test_drive_response_is_the_accelerations_slope_in_every_drive_force():
    """mbs_drive_response (M^-1 of each drive's generalized force of a unit push) against central
    differences of the accelerations in each drive force, on the excavator's arm (three cylinders
    between markers, a slew motor on its coordinate) at moving states, with drive damping set
    (its term moves with the rate, not the force); refused with cut joints."""
    from hydrocosim_models import model_path

    sim = Simulator(load_model(model_path("excavator")))
    nd, na = sim.model.n_dof, len(sim.model.actuators)
    assert na >= 3 and nd >= 4
    rng = np.random.default_rng(11)
    sim.drive_damping[:] = rng.uniform(1e3, 1e4, na + nd)
    for _ in range(3):
        z, zd = rng.uniform(-0.3, 0.3, nd), rng.uniform(-0.5, 0.5, nd)
        forces = rng.uniform(-5e4, 5e4, na + nd)
        response = sim.drive_response(z, zd)
        for k in range(na + nd):
            d = 10.0 + 1e-3 * abs(forces[k])
            up, down = forces.copy(), forces.copy()
            up[k] += d
            down[k] -= d
            column = (sim.accelerations(z, zd, up) - sim.accelerations(z, zd, down)) / (2 * d)
            np.testing.assert_allclose(response[:, k], column, rtol=1e-6, atol=1e-9 * np.abs(column).max())
        assert np.abs(response[:, na:]).max() > 0 and np.abs(response[:, :na]).max() > 0
    four_bar = Simulator(load_model(Path(__file__).parent / "models_mbs" / "four_bar.toml"))
    with pytest.raises(ValueError, match="cut joints"):
        four_bar.drive_response()


@pytest.mark.parametrize("forward_dynamics", ["mass_matrix", "articulated"])
def test_accelerations_after_an_update_are_the_accelerations_bit_for_bit(forward_dynamics):
    """mbs_accelerations_updated (the monolithic loops' right-hand side: the kinematics of the
    mbs_update_elements just made) gives exactly mbs_accelerations at that state."""
    from hydrocosim_models import model_path

    sim = Simulator(load_model(model_path("excavator")), forward_dynamics=forward_dynamics)
    nd, na = sim.model.n_dof, len(sim.model.actuators)
    lib = sim._lib
    rng = np.random.default_rng(12)
    for _ in range(4):
        z, zd, forces = rng.uniform(-0.3, 0.3, nd), rng.uniform(-0.5, 0.5, nd), rng.uniform(-5e4, 5e4, na + nd)
        expected = sim.accelerations(z, zd, forces)
        sim.set_state(z, zd)
        lib.mbs_update_elements(sim._c_model, sim._c_data)
        out = np.zeros(nd)
        code = lib.mbs_accelerations_updated(
            sim._c_model, sim._c_settings, sim._c_data, sim._pointer(forces), sim._pointer(out)
        )
        assert code == 0
        np.testing.assert_array_equal(out, expected)
