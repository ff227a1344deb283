"""Monolithic trapezoidal rule (ALi3-P, seed 000) on a closed loop driven by hydraulics.

The model, tests/models_cosim/hydraulic_four_bar.toml: a 640 kg crank-rocker four-bar
(one cut joint) whose crank is pushed by the jib hydraulics' lift cylinder, 10 V valve
step at 0.5 s. The constraint violations are measured with the loop-closure equations
of the planar four-bar written here from the model file's points (rotation matrices of
the joint angles), not with the engine's kinematics; the convergence is against the
monolithic Radau reference, an independent formulation (the penalty/augmented-Lagrangian
ODE with Baumgarte stabilization, solve_ivp at rtol 1e-9), and the co-simulation of the
same model (real FMU, default scheme) converges to the same reference.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from cosim import Step, run_cosim
from cosim.stepping.monolithic import _Trapezoidal, monolithic_system, run_monolithic

MODEL = Path(__file__).parent / "models_cosim" / "hydraulic_four_bar.toml"
VALVE_STEP = {"lift.u": Step(10.0, 0.5)}  # V at s: the crank turns ~0.5 rad in 2.5 s
# The ALi3 multipliers contract by ~1/(1 + r) per Newton iteration, r = alpha h^2/4 |Phi_z|^2 / M
# (docs/multibody.md, "Choosing α"); with M ~ 275 kg m^2 and |Phi_z|^2 ~ 1.5 m^2 the engine's default
# alpha = 1e7 gives r ~ 1e-2 at 1 ms (no convergence); alpha = 1e11 gives r ~ 35 at 0.5 ms
# (about 5 iterations per step) and ~140 at 1 ms: the model file sets it in [loop_closure],
# so every run below (no mechanics= override) uses the file's value.


def _rotation(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s], [s, c]])


_J = np.array([[0.0, -1.0], [1.0, 0.0]])  # d/dphi R(phi) = J R(phi)


class PlanarFourBar:
    """Loop closure of the four-bar from the model file's reference-pose points:
    coupler end = P(th1) + R(th1 + th2)(Q0 - P0), rocker tip = O_B + R(th3)(Q0 - O_B),
    Phi = their difference (x, y) and its first and second time derivatives."""

    def __init__(self, path: Path):
        doc = tomllib.loads(path.read_text())
        joints = {j["name"]: np.array(j["point"][:2]) for j in doc["joints"]}
        markers = {m["name"]: np.array(m["point"][:2]) for m in doc["markers"]}
        self.OA, self.P0, self.OB = joints["crank_angle"], joints["coupler_angle"], joints["rocker_angle"]
        self.Q0 = markers["coupler_end"]
        assert np.array_equal(self.Q0, markers["rocker_tip"])

    def _terms(self, z, zd, zdd):
        """(position, velocity, acceleration) of the two ends' difference for (phi, v) pairs."""
        th1, th2, th3 = z
        # each end as a sum of rotated vectors R(phi) v with absolute angle phi
        parts = [
            (th1, self.P0 - self.OA, 1.0, (zd[0], zdd[0])),
            (th1 + th2, self.Q0 - self.P0, 1.0, (zd[0] + zd[1], zdd[0] + zdd[1])),
            (th3, self.Q0 - self.OB, -1.0, (zd[2], zdd[2])),
        ]
        pos = self.OA - self.OB
        vel = np.zeros(2)
        acc = np.zeros(2)
        for phi, v, sign, (rate, accel) in parts:
            Rv = _rotation(phi) @ v
            pos = pos + sign * Rv
            vel = vel + sign * rate * (_J @ Rv)
            acc = acc + sign * (accel * (_J @ Rv) - rate * rate * Rv)
        return pos, vel, acc

    def violations(self, z, zd, zdd=None):
        pos, vel, acc = self._terms(z, zd, np.zeros(3) if zdd is None else zdd)
        return pos, vel, acc


LOOP = PlanarFourBar(MODEL)


def _states(result):
    names = ["crank_angle", "coupler_angle", "rocker_angle"]
    return (np.column_stack([result[n] for n in names]), np.column_stack([result[f"{n}.rate"] for n in names]))


def _max_violations(result):
    z, zd = _states(result)
    pos = max(float(np.max(np.abs(LOOP.violations(a, b)[0]))) for a, b in zip(z, zd))
    vel = max(float(np.max(np.abs(LOOP.violations(a, b)[1]))) for a, b in zip(z, zd))
    return pos, vel


@pytest.fixture(scope="module")
def trapezoidal_runs():
    """3 s at h = 1 ms with the ALi3-P projections; without them, the first second (half a second
    of motion after the valve step is enough to see the velocity violation grow)."""
    runs = {}
    for projections, duration in ((True, 3.0), (False, 1.0)):
        _Trapezoidal.projections = projections
        try:
            runs[projections] = run_monolithic(
                MODEL, method="trapezoidal", step=1e-3, duration=duration, inputs=VALVE_STEP, plots=False
            )
        finally:
            _Trapezoidal.projections = True
    for r in runs.values():
        assert r.error is None
    return runs


def test_model_starts_at_rest_within_the_supply(trapezoidal_runs):
    r = trapezoidal_runs[True]
    pA0, pB0 = r["lift.pA"][0], r["lift.pB"][0]
    # the cylinder holds the 640 kg linkage: tens of bar on the piston side, far below the 80 bar supply
    assert 10e5 < pA0 < 40e5 and pB0 == pytest.approx(1e5)
    # at rest before the valve step (0.5 s): nothing moves, nothing drifts
    before = r.time < 0.5
    assert np.max(np.abs(r["crank_angle"][before])) < 1e-8
    assert np.ptp(r["lift.pA"][before]) < 1.0
    # the step moves the crank by tenths of a radian and stays inside the stroke
    assert 0.3 < abs(r["crank_angle"][-1]) < 1.0
    assert 0.0 < r["cylinder.stroke"][-1] < 0.5


def test_projections_hold_position_and_velocity_constraints(trapezoidal_runs):
    pos, vel = _max_violations(trapezoidal_runs[True])
    pos_free, vel_free = _max_violations(trapezoidal_runs[False])
    # with the projections: positions to the Newton tolerance, velocities to the projection's 1e-12
    assert pos < 1e-10, pos  # m
    assert vel < 1e-11, vel  # m/s
    # without them the Newmark rates 2/h (z_n+1 - z_n) - zd_n leave the velocity constraint:
    # more than 1000x the projected bound; the positions are the same
    assert vel_free > 1e3 * 1e-11, vel_free
    assert pos_free < 1e-10
    # the projection only removes that violation: the motion itself is unchanged to far
    # below the discretization error (2e-6 rad at 1 ms, next test)
    z, _ = _states(trapezoidal_runs[True])
    z_free, _ = _states(trapezoidal_runs[False])
    assert len(z_free) > 900 and np.max(np.abs(z[: len(z_free)] - z_free)) < 1e-9


def test_projection_is_the_exact_mass_orthogonal_one():
    """One projection from a state off the velocity and acceleration constraints: the result
    satisfies both (independent loop equations) and differs from the input by M^-1 Phi_z^T mu,
    i.e. M (zd - zd*) is orthogonal to every admissible velocity (the null space of Phi_z)."""
    system, _ = monolithic_system(MODEL)
    system.start()
    trap = _Trapezoidal(system)
    sim = system.sim
    rng = np.random.default_rng(3)
    z = sim.solve_loop_closure(system.model.initial_z + np.array([0.2, -0.1, 0.05]), fixed=["crank_angle"])
    zd_star, zdd_star = rng.normal(size=3), rng.normal(size=3) * 10
    h = 1e-3
    zd, zdd = trap.project(z, zd_star, zdd_star, h)
    _, vel, acc = LOOP.violations(z, zd, zdd)
    assert np.max(np.abs(LOOP.violations(z, zd_star)[1])) > 0.1  # it started far off
    assert np.max(np.abs(vel)) < 1e-11
    assert np.max(np.abs(acc)) < 1e-9
    M = sim.mass_matrix(z)
    phiz = sim.constraints(z, zd)[1]
    null = np.linalg.svd(phiz)[2][np.linalg.matrix_rank(phiz) :]  # admissible directions
    scale = np.abs(M).max()
    assert np.max(np.abs(null @ M @ (zd - zd_star))) < 1e-9 * scale
    assert np.max(np.abs(null @ M @ (zdd - zdd_star))) < 1e-9 * scale * 10
    # ... and it is a projection: projecting again changes nothing
    zd2, zdd2 = trap.project(z, zd, zdd, h)
    assert np.max(np.abs(zd2 - zd)) < 1e-10 and np.max(np.abs(zdd2 - zdd)) < 1e-9


@pytest.fixture(scope="module")
def reference():
    r = run_monolithic(MODEL, method="reference", step=2e-3, duration=1.5, inputs=VALVE_STEP, plots=False)
    assert r.error is None
    return r


def _errors(result, reference):
    every = int(round(2e-3 / (result.time[1] - result.time[0])))
    n = len(reference.time)
    assert np.allclose(result.time[::every][:n], reference.time, atol=1e-12)
    dp = np.max(np.abs(result["lift.pA"][::every][:n] - reference["lift.pA"]))
    dth = np.max(np.abs(result["crank_angle"][::every][:n] - reference["crank_angle"]))
    return dp, dth


def _orders(errors):
    return [math.log2(a / b) for a, b in zip(errors[:-1], errors[1:])]


# slow (a Radau reference and six 1.5 s runs of the four-bar): `pytest -m slow`; the suite keeps
# the convergence of co-simulation and trapezoidal to the reference on the crane
# (tests/test_monolithic_convergence.py)
@pytest.mark.slow
def test_trapezoidal_second_order_to_reference_and_cosimulation_agrees(reference):
    steps = (2e-3, 1e-3, 5e-4)
    trap = {
        h: run_monolithic(MODEL, method="trapezoidal", step=h, duration=1.5, inputs=VALVE_STEP, plots=False)
        for h in steps
    }
    errors = [_errors(trap[h], reference) for h in steps]
    for order in _orders([e[0] for e in errors]) + _orders([e[1] for e in errors]):
        assert order == pytest.approx(2.0, abs=0.3)
    assert errors[-1][0] < 0.01e5
    for r in trap.values():
        pos, vel = _max_violations(r)
        assert pos < 1e-10 and vel < 1e-11
    # the co-simulation of the same model (FMU, gauss-seidel/extrapolate, the mechanics' RK4 with
    # its own projections) converges to the same reference at second order, and agrees with the monolithic trapezoidal run to < 0.01 bar at 0.5 ms
    cosim = {h: run_cosim(MODEL, macro_step=h, duration=1.5, inputs=VALVE_STEP, plots=False) for h in steps}
    cosim_errors = [_errors(cosim[h], reference) for h in steps]
    for order in _orders([e[0] for e in cosim_errors]):
        assert order == pytest.approx(2.0, abs=0.3)
    a, b = cosim[5e-4], trap[5e-4]
    assert np.max(np.abs(a["lift.pA"] - b["lift.pA"])) < 0.01e5
    assert np.max(np.abs(a["crank_angle"] - b["crank_angle"])) < 2e-6
    pos, vel = _max_violations(a)
    assert pos < 1e-9 and vel < 1e-9


def test_default_alpha_names_the_penalty_that_converges():
    """The engine's default alpha = 1e7 (overriding the file's [loop_closure]) is far too small here."""
    r = run_monolithic(
        MODEL, method="trapezoidal", step=1e-3, duration=0.01, inputs=VALVE_STEP, plots=False, mechanics={"alpha": 1e7}
    )
    assert r.error is not None
    assert "r = alpha h^2/4" in str(r.error) and "alpha" in str(r.error)


def test_open_tree_ignores_the_projections():
    """The crane has no cut joints: its trapezoidal run is bit for bit the same with the
    projection switch off (as before the projections existed)."""
    runs = []
    for projections in (True, False):
        _Trapezoidal.projections = projections
        try:
            runs.append(
                run_monolithic(
                    method="trapezoidal", step=1e-3, duration=0.3, inputs={"lift.u": Step(10.0, 0.1)}, plots=False
                )
            )
        finally:
            _Trapezoidal.projections = True
    assert np.array_equal(runs[0].data, runs[1].data)


def test_bad_mechanics_settings_are_refused_by_name():
    from cosim.errors import CosimError

    with pytest.raises(CosimError, match="alpha"):
        monolithic_system(MODEL, mechanics={"alpha": -1.0})
    with pytest.raises(CosimError, match="mechanics settings"):
        monolithic_system(MODEL, mechanics={"alhpa": 1e11})
