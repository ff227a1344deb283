"""Orifice law with its laminar blend, and the singular-perturbation node solve.

Expected values come from the square-root law and the series-orifice closed form
(docs/theory.md, "Singular perturbation"), written here; the flow balance of the jib supply node is
re-summed here from the component laws of seed 001 eqs. 12 and 18.
"""

import math

import numpy as np
import pytest

from cosim.machine.hydraulics import JibHydraulics, orifice_flow, orifice_node_pressure

DP_LAM = 2e5


def test_root_law_outside_the_laminar_region():
    a = 3.984e-8
    for dp in (DP_LAM, 3e5, 35e5, 1e7):
        q, dq = orifice_flow(a, dp, DP_LAM)
        assert q == pytest.approx(a * math.sqrt(dp), rel=1e-14)
        assert dq == pytest.approx(a / (2 * math.sqrt(dp)), rel=1e-14)
        q_neg, _ = orifice_flow(a, -dp, DP_LAM)
        assert q_neg == -q


def test_laminar_blend_is_c1_monotone_with_finite_slope():
    a = 2e-7
    q0, dq0 = orifice_flow(a, 0.0, DP_LAM)
    assert q0 == 0.0 and math.isfinite(dq0) and dq0 > 0
    assert dq0 == pytest.approx(1.25 * a / math.sqrt(DP_LAM), rel=1e-14)
    eps = 1e-3
    q_in, d_in = orifice_flow(a, DP_LAM - eps, DP_LAM)
    q_out, d_out = orifice_flow(a, DP_LAM + eps, DP_LAM)
    assert q_in == pytest.approx(q_out, rel=1e-8)  # value continuous at dp_lam
    assert d_in == pytest.approx(d_out, rel=1e-6)  # slope continuous at dp_lam
    grid = np.linspace(-2 * DP_LAM, 2 * DP_LAM, 4001)
    q = np.array([orifice_flow(a, x, DP_LAM)[0] for x in grid])
    assert np.all(np.diff(q) > 0)  # monotone
    np.testing.assert_allclose(q, -q[::-1], rtol=0, atol=1e-20)  # odd
    for x in (-1.5e5, -3e4, 1e3, 9e4, 1.99e5, 2.5e5):  # analytic slope = finite difference
        h = 1.0
        fd = (orifice_flow(a, x + h, DP_LAM)[0] - orifice_flow(a, x - h, DP_LAM)[0]) / (2 * h)
        assert orifice_flow(a, x, DP_LAM)[1] == pytest.approx(fd, rel=1e-6)


def test_closed_orifice_passes_nothing():
    assert orifice_flow(0.0, 1e7, DP_LAM) == (0.0, 0.0)
    assert orifice_flow(-1.0, 1e7, DP_LAM) == (0.0, 0.0)


@pytest.mark.parametrize(
    "a1,a2,p1,p2",
    [(1e-7, 1e-7, 80e5, 1e5), (2e-7, 3.984e-8, 80e5, 1e5), (3.984e-8, 2e-7, 150e5, 20e5), (5e-8, 1e-8, 9e6, 3e6)],
)
def test_two_orifices_in_series_closed_form(a1, a2, p1, p2):
    """Series node: p = (a1^2 p1 + a2^2 p2)/(a1^2 + a2^2), Q = a1 a2 sqrt(p1-p2)/sqrt(a1^2+a2^2).
    The laminar band is made negligible (1 kPa) so the pure root law applies."""
    dp_lam = 1e3
    p, iterations = orifice_node_pressure([a1, a2], [p1, p2], dp_lam)
    expected = (a1**2 * p1 + a2**2 * p2) / (a1**2 + a2**2)
    assert p == pytest.approx(expected, rel=1e-10)
    q = orifice_flow(a1, p1 - p, dp_lam)[0]
    assert q == pytest.approx(a1 * a2 * math.sqrt(p1 - p2) / math.sqrt(a1**2 + a2**2), rel=1e-9)
    assert 0 < iterations < 60


def test_many_orifice_node_balances_and_converges_from_any_guess():
    a = [1e-7, 3e-8, 7e-8, 2e-8, 5e-9]
    p = [80e5, 1e5, 30e5, 55e5, 100e5]
    dp_lam = 1e3
    for guess in (1e5, 20e5, 99.9e5, 1e9, -5.0):
        root, iterations = orifice_node_pressure(a, p, dp_lam, p_guess=guess)
        flows = [ak * math.copysign(math.sqrt(abs(pk - root)), pk - root) for ak, pk in zip(a, p)]
        assert abs(sum(flows)) < 1e-10 * sum(abs(f) for f in flows)
        assert iterations < 60


def set_supply_scene(m):
    """Both valves partly open, chambers loaded; laminar band narrowed to 1 kPa so every
    drop (the pump throttle's is ~2 bar) is on the root law."""
    m.reset()
    m.set("orifice.laminarPressureDrop", 1e3)
    m.set("lift.x", 0.2)
    m.set("tilt.x", 0.3)
    m.initialize()
    m.state = [50e5, 12e5, 0.7, 20e5, 30e5, -0.4, 80e5]


def test_supply_node_root_balances_the_component_flows():
    m = JibHydraulics()
    set_supply_scene(m)
    p_s, iterations = m.supply_node_root()
    assert 0 <= iterations < 60
    a_thr = m.get("supply.throttleCoefficient")
    cv_lift, cv_tilt = m.get("lift.valveCoefficient"), m.get("tilt.valveCoefficient")
    p_pump = m.get("pump.p")
    # flows written from seed 001 eq. 18 and the 4/3 valve port map: lift U > 0 P->A, tilt U < 0 P->B
    q_pump = a_thr * math.sqrt(p_pump - p_s)
    q_lift = cv_lift * 0.7 * math.sqrt(p_s - 50e5)
    q_tilt = cv_tilt * 0.4 * math.sqrt(p_s - 30e5)
    assert p_pump - p_s > 1e4 and p_s - 50e5 > 1e4
    assert q_pump - q_lift - q_tilt == pytest.approx(0.0, abs=1e-9 * q_pump)


def test_supply_node_in_the_model_is_the_root():
    """model_derivatives in singular-perturbation mode computes every flow at the root
    (the pump delivers what the valves draw) but leaves the state slot, which belongs to
    a Model Exchange importer, as it was; a doStep (the FMU's own state) holds the root;
    the lumped node's rate at that pressure is ~0 too."""
    m = JibHydraulics()
    set_supply_scene(m)
    p_s, _ = m.supply_node_root()
    inputs = [0.2, 0.0, 7.0, 0.3, 0.0, -4.0]
    dx = m.derivatives([50e5, 12e5, 0.7, 20e5, 30e5, -0.4, 1e6], inputs)
    assert m.get("supply.p") == 1e6  # the importer's slot, untouched
    q_thr = m.get("supply.throttleCoefficient") * math.sqrt(m.get("pump.p") - p_s)
    assert m.get("pump.Q") == pytest.approx(q_thr, rel=1e-9)  # the pump flow at the root, not at 10 bar
    assert math.isfinite(dx[6])
    m.set("supply.method", 0)
    dx_lumped = m.derivatives([50e5, 12e5, 0.7, 20e5, 30e5, -0.4, p_s], inputs)
    # rate relative to what a 1 bar offset from the root would give
    dx_off = m.derivatives([50e5, 12e5, 0.7, 20e5, 30e5, -0.4, p_s - 1e5], inputs)
    assert abs(dx_lumped[6]) < 1e-6 * abs(dx_off[6])
    np.testing.assert_allclose(dx_lumped[:6], dx[:6], rtol=1e-9)


def test_warm_started_supply_solve_takes_few_newton_iterations():
    """Along a trajectory the previous root is the guess: Newton converges
    quadratically in a few iterations and never falls back to long bisection."""
    m = JibHydraulics()
    m.set_many({"lift.u": 10.0, "lift.x": 0.25, "lift.v": 0.02, "tilt.u": -6.0, "tilt.x": 0.2})
    m.initialize()
    iterations = []
    for k in range(300):
        m.do_step(k * 1e-3, 1e-3)
        iterations.append(m.get("supply.iterations"))
    assert min(iterations) >= 1 and max(iterations) <= 6
