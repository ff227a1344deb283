"""The jib circuit through model_do_step / model_derivatives (cffi binding).

References are computed here: scipy solve_ivp of eq. 11 written in the test, closed
forms of the chamber equation, RK4 convergence order, stability of explicit RK4
from a numerically estimated eigenvalue, and the lumped/singular-perturbation
limit of seed 000.
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from cosim.machine.hydraulics import HydraulicsError, JibHydraulics

H = 1e-3  # co-simulation step


def run(m, t_end, h=H, record=("lift.pA",)):
    n = int(round(t_end / h))
    out = np.empty((n + 1, len(record)))
    out[0] = [m.get(r) for r in record]
    for k in range(n):
        m.do_step(k * h, h)
        out[k + 1] = [m.get(r) for r in record]
    return out


def chamber_A_volume(m, x):
    return x * m.get("lift.areaA") + m.get("lift.deadVolumeA") + m.get("lift.hoseVolumeA")


def test_blocked_chamber_fills_towards_pump_pressure_as_eq11_predicts():
    """Rod held (v = 0), lift valve commanded fully open from a centred spool:
    dp_A/dt = beta/V_A * Q with Q through the pump throttle and the P->A edge in
    series, a_eff = a_thr a_v / sqrt(a_thr^2 + a_v^2), a_v = C_v U(t),
    U(t) = 1 - exp(-t/tau), constant beta (oil.model = 0)."""
    m = JibHydraulics()
    m.set_many(
        {
            "oil.model": 0,
            "lift.u": 10.0,
            "lift.x": 0.2,
            "lift.pA0": 10e5,
            "orifice.laminarPressureDrop": 1e2,  # root law down to 100 Pa ...
            "solver.internalStep": 2.5e-5,
        }
    )  # ... whose steeper laminar slope needs a shorter step
    m.initialize()
    t_end = 0.6
    p = run(m, t_end)[:, 0]
    t = np.arange(len(p)) * H

    beta, V = m.get("oil.bulkModulus"), chamber_A_volume(m, 0.2)
    a_thr, c_v, tau = (
        m.get("supply.throttleCoefficient"),
        m.get("lift.valveCoefficient"),
        m.get("lift.valveTimeConstant"),
    )
    p_pump = m.get("pump.p")

    def rhs(tt, y):
        a_v = c_v * (1 - math.exp(-tt / tau))
        a_eff = a_thr * a_v / math.sqrt(a_thr**2 + a_v**2)
        return [beta / V * a_eff * math.sqrt(max(p_pump - y[0], 0.0))]

    ref = solve_ivp(rhs, (0, t_end), [10e5], t_eval=t, rtol=1e-10, atol=1e-3, method="LSODA").y[0]
    # compare while the drop across the two edges is on the root law (> 0.1 bar)
    mask = p_pump - ref > 1e4
    assert mask.sum() > 100
    np.testing.assert_allclose(p[mask], ref[mask], rtol=0, atol=2e-4 * (p_pump - 10e5))
    assert p.max() <= p_pump + 1.0
    assert p[-1] > p_pump - 1e3  # has arrived


def test_blocked_chamber_with_constant_spool_matches_analytic_solution():
    """U = 1 (tiny tau), constant beta: dDelta/dt = -k sqrt(Delta), Delta = p_pump - p_A,
    so sqrt(Delta(t)) = sqrt(Delta0) - k (t - tau) / 2 with k = beta/V a_eff; the
    spool lag 1 - exp(-t/tau) delays the opening by tau once t >> tau."""
    m = JibHydraulics()
    m.set_many(
        {
            "oil.model": 0,
            "lift.u": 10.0,
            "lift.x": 0.3,
            "lift.pA0": 5e5,
            "lift.valveTimeConstant": 1e-4,
            "orifice.laminarPressureDrop": 1e2,
            "solver.internalStep": 2.5e-5,
        }
    )
    m.initialize()
    p = run(m, 0.25)[:, 0]
    t = np.arange(len(p)) * H
    beta, V = m.get("oil.bulkModulus"), chamber_A_volume(m, 0.3)
    a_thr, c_v = m.get("supply.throttleCoefficient"), m.get("lift.valveCoefficient")
    k = beta / V * a_thr * c_v / math.sqrt(a_thr**2 + c_v**2)
    delta0 = m.get("pump.p") - 5e5
    tau = m.get("lift.valveTimeConstant")
    root = np.maximum(math.sqrt(delta0) - k * (t - tau) / 2, 0.0)
    expected = m.get("pump.p") - root**2
    mask = (t > 0.01) & (root**2 > 1e4)  # after the 0.1 ms spool transient, on the root law
    assert mask.sum() > 50
    np.testing.assert_allclose(p[mask], expected[mask], rtol=0, atol=1e-3 * delta0)


def test_constant_displacement_flow_gives_the_linear_then_logarithmic_rise():
    """Valves closed, piston retracting at constant v: the displaced flow A_A |v| is a
    constant inflow. With constant beta, eq. 11 gives dp/dt = beta A_A|v|/V(t),
    p(t) = p0 + beta ln(V0/V(t)): initially the linear rise beta Q/V0 t."""
    m = JibHydraulics()
    m.set_many({"oil.model": 0, "lift.x": 0.4, "lift.v": 0.0, "lift.pA0": 20e5})
    m.initialize()
    v = -0.01
    beta, A = m.get("oil.bulkModulus"), m.get("lift.areaA")
    x, p = 0.4, [m.get("lift.pA")]
    for k in range(200):  # the master moves the rod: each step sends x_k and v
        m.set("lift.x", x)
        m.set("lift.v", v)
        m.do_step(k * H, H)
        x += v * H
        p.append(m.get("lift.pA"))
    p = np.array(p)
    t = np.arange(len(p)) * H
    V0 = chamber_A_volume(m, 0.4)
    V = V0 + A * v * t
    np.testing.assert_allclose(p, 20e5 + beta * np.log(V0 / V), rtol=1e-9)
    slope = (p[5] - p[0]) / (t[5] - t[0])
    assert slope == pytest.approx(beta * A * abs(v) / V0, rel=2e-3)


def rk4_scene(internal_step, method=1, supply_volume=1e-6):
    """Valve opening while the rod extends at 20 mm/s; all drops stay on the root law."""
    m = JibHydraulics()
    m.set_many(
        {
            "oil.model": 3,
            "lift.u": 10.0,
            "lift.x": 0.25,
            "lift.v": 0.02,
            "lift.valveTimeConstant": 0.01,
            "lift.pA0": 40e5,
            "lift.pB0": 10e5,
            "tilt.u": -6.0,
            "supply.method": method,
            "supply.V": supply_volume,
            "solver.internalStep": internal_step,
        }
    )
    m.initialize()
    return m


def test_rk4_internal_step_converges_at_fourth_order():
    t_end = 0.1
    names = ("lift.pA", "lift.pB", "tilt.pA", "tilt.pB")
    final = {}
    for step in (1e-3, 5e-4, 2.5e-4, 3.125e-5):
        m = rk4_scene(step)
        final[step] = run(m, t_end, record=names)[-1]
    ref = final[3.125e-5]
    e1 = np.abs(final[1e-3] - ref).max()
    e2 = np.abs(final[5e-4] - ref).max()
    e3 = np.abs(final[2.5e-4] - ref).max()
    # far above the rounding of ~1e4 steps on ~5e6 Pa (~1e-7 Pa), so the ratios mean something
    assert e3 > 1e-5
    assert 10 < e1 / e2 < 24, (e1, e2, e3)
    assert 10 < e2 / e3 < 24, (e1, e2, e3)


def numerical_supply_eigenvalue(m, state, inputs):
    """d(der supply.p)/d(supply.p) of the lumped node by central differences."""
    dp = 10.0
    hi, lo = np.array(state, float), np.array(state, float)
    hi[6] += dp
    lo[6] -= dp
    return (m.derivatives(hi, inputs)[6] - m.derivatives(lo, inputs)[6]) / (2 * dp)


def test_lumped_and_singular_perturbation_agree_for_a_small_volume():
    t_end = 0.15
    names = ("lift.pA", "lift.pB", "tilt.pA", "tilt.pB", "supply.p")
    sp = run(rk4_scene(1e-4, method=1), t_end, record=names)

    lumped = rk4_scene(1e-4, method=0, supply_volume=1e-6)
    # the stiffest eigenvalue of the lumped node, from the model's own derivatives
    inputs = [0.25, 0.02, 10.0, 0.25, 0.0, -6.0]
    state = lumped.state
    lam = numerical_supply_eigenvalue(lumped, state, inputs)
    assert lam < 0
    bound = lumped.stiffest_eigenvalue()
    assert abs(lam) <= bound and abs(lam) > 0.1 * bound  # the C bound is an upper bound, not a wild one
    h_stable = 2.78 / bound
    assert h_stable < 1e-4 / 10  # the lumped node needs a >10x smaller sub-step than the 1e-4 s cap
    # the cap is not refused: the sub-step law (circuit.h) splits each step into
    # ceil(H bound / (0.5 x 2.78)) equal sub-steps, so the run at the 1e-4 s cap is stable
    lm = run(rk4_scene(1e-4, method=0, supply_volume=1e-6), t_end, record=names)
    assert np.all(np.isfinite(lm))
    scale = np.ptp(sp[:, :4], axis=0).max()
    assert np.abs(lm[:, :4] - sp[:, :4]).max() < 1e-3 * scale
    assert np.abs(lm[:, 4] - sp[:, 4]).max() < 2e-3 * np.ptp(sp[:, 4]) + 100.0


def test_lumped_converges_to_singular_perturbation_as_the_volume_shrinks():
    """Difference O(eps) with eps = V/beta (seed 000): shrinking V shrinks it."""
    t_end = 0.05
    sp = run(rk4_scene(1e-4, method=1), t_end, record=("lift.pA", "supply.p"))
    errors = []
    for volume in (1e-4, 1e-5):
        m = rk4_scene(1e-4, method=0, supply_volume=volume)
        step = min(1e-4, 1.0 / m.stiffest_eigenvalue())
        m = rk4_scene(step, method=0, supply_volume=volume)
        lm = run(m, t_end, record=("lift.pA", "supply.p"))
        errors.append(np.abs(lm[:, 0] - sp[:, 0]).max())
    assert errors[1] < errors[0] / 3


def test_closed_valve_holds_a_load():
    """Closed centre, no land leakage (the default), rods held: no edge is open, so by eq. 11
    every chamber pressure is exactly constant; even the supply node's balance cannot leak in."""
    m = JibHydraulics()
    m.set_many({"lift.pA0": 63e5, "lift.pB0": 1e5, "tilt.pA0": 20e5, "tilt.pB0": 3e5, "lift.x": 0.25, "tilt.x": 0.2})
    m.initialize()
    p = run(m, 10.0, record=("lift.pA", "lift.pB", "tilt.pA", "tilt.pB"))
    assert np.abs(p - p[0]).max() < 1e-6  # Pa over 10 s; a land leakage of 1e-15 m3/(s Pa) drifts ~1 bar


def test_leakage_drift_matches_eq11():
    """With a land leakage G, a centred valve's chamber A (rod held) obeys eq. 11 with
    Q = G (p_s - p_A) - G (p_A - p_T) (P-A and A-T lands), constant beta and p_s:
    p_A(t) = p_eq + (p_A0 - p_eq) exp(-2 beta G t / V), p_eq = (p_s + p_T)/2."""
    m = JibHydraulics()
    G = 1e-13
    m.set_many({"oil.model": 0, "lift.valveLeakage": G, "lift.pA0": 63e5, "lift.x": 0.25})
    m.initialize()
    p_s, p_T = m.get("supply.p"), m.get("tank.p")
    rate = 2 * m.get("oil.bulkModulus") * G / chamber_A_volume(m, 0.25)
    p = run(m, 1.0)[:, 0]
    t = np.arange(len(p)) * H
    p_eq = 0.5 * (p_s + p_T)
    # p_s sags by a few Pa as the lands draw flow through the pump throttle: 1e-4 of the drift
    np.testing.assert_allclose(p - p_eq, (63e5 - p_eq) * np.exp(-rate * t), rtol=1e-4)
    assert p[0] - p[-1] > 5e5  # a visible drift, unlike the default (no leakage)


@pytest.mark.parametrize(
    "x,v,u",
    [
        (0.0, 0.0, 10.0),
        (0.5, 0.0, -10.0),
        (-0.05, -1.0, 1e3),
        (0.56, 1.0, -1e3),
        (0.25, 100.0, 10.0),
        (0.25, -100.0, -10.0),
        (0.0, -100.0, 1e6),
        (0.5, 100.0, -1e6),
    ],
)
def test_extreme_inputs_stay_finite_and_above_the_floor(x, v, u):
    m = JibHydraulics()
    m.initialize()
    floor = m.get("oil.cavitationPressure")
    names = ("lift.pA", "lift.pB", "lift.F", "lift.spool", "tilt.pA", "tilt.pB", "tilt.F", "tilt.spool", "supply.p")
    m.set_many({"lift.x": x, "lift.v": v, "lift.u": u, "tilt.x": x, "tilt.v": -v, "tilt.u": -u})
    values = run(m, 0.2, record=names)
    assert np.all(np.isfinite(values))
    pressures = values[:, [0, 1, 4, 5, 8]]
    assert np.all(pressures >= floor)
    assert np.all(np.abs(values[:, [3, 7]]) <= 1.0)
    dx = m.derivatives(m.state, [x, v, u, x, -v, -u])
    assert np.all(np.isfinite(dx))


def test_end_stop_pushes_back_and_friction_opposes_motion():
    m = JibHydraulics()
    m.set_many({"lift.pA0": 1e5, "lift.pB0": 1e5})
    m.initialize()
    zone, k = m.get("lift.endstopZone"), m.get("lift.endstopStiffness")
    for x, sign in ((0.002, 1), (m.get("lift.stroke") - 0.002, -1)):
        m.set("lift.x", x)
        m.set("lift.v", 0.0)
        m.evaluate()
        stop = m.get("lift.endstopForce")
        assert stop == pytest.approx(sign * k * (zone - 0.002), rel=1e-12)
    m.set("lift.x", 0.25)
    for v in (-0.1, -1e-3, 1e-3, 0.1):
        m.set("lift.v", v)
        m.evaluate()
        assert m.get("lift.friction") * v > 0
        assert m.get("lift.F") == pytest.approx(
            1e5 * (m.get("lift.areaA") - m.get("lift.areaB")) - m.get("lift.friction")
        )


def test_initialize_rejects_inconsistent_parameters_by_name():
    m = JibHydraulics()
    m.set("lift.x", 0.6)
    with pytest.raises(HydraulicsError, match=r"lift\.x .*lift\.stroke"):
        m.initialize()
    m.reset()
    m.set("pump.reliefPressure", 70e5)
    with pytest.raises(HydraulicsError, match=r"pump\.reliefPressure"):
        m.initialize()
    m.reset()
    m.set("tilt.pA0", 10.0)
    with pytest.raises(HydraulicsError, match=r"tilt\.pA0.*oil\.cavitationPressure"):
        m.initialize()


def test_hydraulic_spring_frequency_of_a_mass_on_the_closed_cylinder():
    """A mass m on the lift rod, valve closed, no friction, constant beta: small
    oscillations about the static equilibrium have omega^2 = k_h/m with the hydraulic
    stiffness k_h = beta (A_A^2/V_A + A_B^2/V_B) (both chambers act as springs).
    Mechanics and hydraulics integrated together (solve_ivp) through derivatives()."""
    m = JibHydraulics()
    mass, g, x0, pB0 = 1000.0, 9.81, 0.25, 5e5
    m.set_many(
        {
            "oil.model": 0,
            "lift.coulombFriction": 0.0,
            "lift.staticFriction": 0.0,
            "lift.viscousFriction": 0.0,
            "lift.x": x0,
        }
    )
    A_A, A_B = m.get("lift.areaA"), m.get("lift.areaB")
    pA0 = (mass * g + pB0 * A_B) / A_A
    m.set_many({"lift.pA0": pA0, "lift.pB0": pB0})
    m.initialize()
    hydraulic0 = m.state

    def rhs(t, y):
        x, v = y[0], y[1]
        dh = m.derivatives(y[2:], [x, v, 0.0, 0.25, 0.0, 0.0], t)
        force = m.get("lift.F")
        return np.concatenate(([v, force / mass - g], dh))

    y0 = np.concatenate(([x0, 1e-3], hydraulic0))
    sol = solve_ivp(rhs, (0, 0.3), y0, rtol=1e-10, atol=1e-12, max_step=1e-4, dense_output=True)
    t = np.linspace(0, 0.3, 30001)
    v = sol.sol(t)[1]
    ups = t[1:][(v[:-1] < 0) & (v[1:] >= 0)]  # upward zero crossings of the velocity
    period = np.diff(ups).mean()
    beta = m.get("oil.bulkModulus")
    V_A = x0 * A_A + m.get("lift.deadVolumeA") + m.get("lift.hoseVolumeA")
    V_B = (m.get("lift.stroke") - x0) * A_B + m.get("lift.deadVolumeB") + m.get("lift.hoseVolumeB")
    k_h = beta * (A_A**2 / V_A + A_B**2 / V_B)
    assert len(ups) >= 4
    assert 2 * np.pi / period == pytest.approx(math.sqrt(k_h / mass), rel=2e-3)


def test_friction_is_the_stribeck_law_and_the_end_stop_damps_closing_only():
    """F_fr = [F_C + (F_S - F_C) exp(-(v/v_s)^2)] tanh(v/v_t) + sigma v (docs/theory.md, "Cylinder"),
    evaluated here from the table's parameters; F = p_A A_A - p_B A_B - F_fr (eq. 16).
    In the bottom end zone the stop adds k pen + c (pen/zone) (-v) while closing, never pulls."""
    m = JibHydraulics()
    m.set_many({"lift.pA0": 30e5, "lift.pB0": 5e5})
    m.initialize()
    F_C, F_S = m.get("lift.coulombFriction"), m.get("lift.staticFriction")
    v_s, v_t, sigma = m.get("lift.stribeckVelocity"), m.get("lift.frictionTanhVelocity"), m.get("lift.viscousFriction")
    m.set("lift.x", 0.25)
    for v in (-0.3, -0.02, -0.004, -5e-4, 0.0, 2e-4, 0.001, 0.005, 0.05, 0.5):
        m.set("lift.v", v)
        m.evaluate()
        expected = (F_C + (F_S - F_C) * math.exp(-((v / v_s) ** 2))) * math.tanh(v / v_t) + sigma * v
        assert m.get("lift.friction") == pytest.approx(expected, rel=1e-12, abs=1e-12)
        assert m.get("lift.F") == pytest.approx(
            30e5 * m.get("lift.areaA") - 5e5 * m.get("lift.areaB") - expected, rel=1e-12
        )
    # breakaway: just above v_t (<< v_s) the Stribeck term lifts friction over F_C towards F_S
    m.set("lift.v", 3 * v_t)
    m.evaluate()
    assert F_C < m.get("lift.friction") < F_S + sigma * 3 * v_t
    zone, k, c = m.get("lift.endstopZone"), m.get("lift.endstopStiffness"), m.get("lift.endstopDamping")
    pen = 0.003
    m.set("lift.x", zone - pen)
    for v, expected in (
        (-0.05, k * pen + c * pen / zone * 0.05),
        (0.0, k * pen),
        (0.05, max(k * pen - c * pen / zone * 0.05, 0.0)),
        (50.0, 0.0),
    ):
        m.set("lift.v", v)
        m.evaluate()
        assert m.get("lift.endstopForce") == pytest.approx(expected, rel=1e-12, abs=1e-9), v


def test_relief_valve_caps_the_supply_node_when_a_load_drives_oil_back():
    """Lift chamber A at 150 bar with its valve open P->A pushes oil back into the supply
    node. The node balance, written here from the component laws (throttle and valve on the
    root law, laminar band 1 kPa; relief linear above cracking + half its 1 bar corner),
    Q_thr(p_pump - p) + C_v U sqrt(p_A - p) = G (p - p_crack), has its root above p_pump;
    with the relief cracking at p_pump it lies lower than with the relief shut. (With the
    default throttle, 5x the valve, the reverse flow into the source keeps the node within
    a fraction of a bar of p_pump: components/pressure_source.toml.)"""
    from scipy.optimize import brentq

    def node(relief_pressure, conductance):
        m = JibHydraulics()
        m.set_many(
            {
                "orifice.laminarPressureDrop": 1e3,
                "pump.reliefPressure": relief_pressure,
                "pump.reliefConductance": conductance,
                "lift.x": 0.25,
                "supply.throttleCoefficient": 1e-8,
            }
        )  # a throttle that passes little back
        m.initialize()
        m.state = [150e5, 1e5, 1.0, 40e5, 1e5, 0.0, 80e5]
        return m, m.supply_node_root()[0]

    m, p_open = node(80e5, 3.3e-10)
    a_thr, c_v, p_pump = m.get("supply.throttleCoefficient"), m.get("lift.valveCoefficient"), m.get("pump.p")

    def balance(p, p_crack, g):
        throttle = a_thr * math.copysign(math.sqrt(abs(p_pump - p)), p_pump - p)
        # the relief cracks on its pressure difference, node - tank (tank.p = 1 bar)
        return throttle + c_v * math.sqrt(150e5 - p) - g * max(p - 1e5 - p_crack, 0.0)

    expected_open = brentq(lambda p: balance(p, 80e5, 3.3e-10), p_pump, 150e5, xtol=1e-6)
    assert expected_open - 81e5 > 0.5e5  # beyond the relief's smoothed corner: the linear law holds
    assert p_open == pytest.approx(expected_open, rel=1e-9)
    _, p_shut = node(100e5, 0.0)
    assert p_shut == pytest.approx(brentq(lambda p: balance(p, 100e5, 0.0), p_pump, 150e5, xtol=1e-6), rel=1e-9)
    assert p_pump < p_open < p_shut < 150e5
    m.evaluate()
    assert m.get("relief.Q") == pytest.approx(3.3e-10 * (p_open - 1e5 - 80e5), rel=1e-9)


def test_a_step_of_more_than_1e5_sub_steps_is_refused_not_left_running():
    m = JibHydraulics()
    m.set("solver.internalStep", 1e-9)
    m.initialize()
    with pytest.raises(
        HydraulicsError, match=r"1e\+09 RK4 sub-steps of solver\.internalStep = 1e-09 s.*at most 100000"
    ):
        m.do_step(0.0, 1.0)
    m.do_step(0.0, 1e-6)  # 1000 sub-steps: fine
    assert np.all(np.isfinite(m.state))


def test_a_fast_spool_limits_the_internal_step_too():
    """Eq. 17, dU/dt = (U_cmd - U)/tau_v, is a mode with eigenvalue -1/tau_v: with
    tau_v = 0.1 ms one 1 ms RK4 sub-step (h/tau = 10) would be unstable, so the sub-step
    law takes n = ceil(h / (tau_v 0.5 x 2.78)) = 8 equal sub-steps although the cap is 1 ms.
    The spool law is linear, so RK4's result is exactly U_cmd (1 - R(-h/(n tau_v))^n) with
    R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24: it tells n = 8 from 7 or 9, and it is close to
    the closed form U(t) = U_cmd (1 - exp(-t/tau_v)); within 2.78 tau_v sub-steps of a finer
    cap follow that closed form (RK4 per-step error ~ (h/tau)^5/120)."""
    tau, h, u_cmd = 1e-4, 1e-3, 0.5
    m = JibHydraulics()
    m.set_many({"lift.valveTimeConstant": tau, "solver.internalStep": 1e-3, "lift.u": 5.0})
    m.initialize()
    assert m.stiffest_eigenvalue() == pytest.approx(1.0 / tau, rel=1e-12)  # the spool is the stiffest mode
    n = math.ceil(h / (tau * 0.5 * 2.78))
    assert n == 8

    def rk4_spool(sub_steps):
        z = -h / (sub_steps * tau)
        return u_cmd * (1.0 - (1.0 + z + z * z / 2 + z**3 / 6 + z**4 / 24) ** sub_steps)

    m.do_step(0.0, h)
    spool = m.get("lift.spool")
    assert spool == pytest.approx(rk4_spool(n), rel=1e-12)
    assert abs(spool - rk4_spool(n - 1)) > 1e-6 and abs(spool - rk4_spool(n + 1)) > 1e-6
    assert spool == pytest.approx(u_cmd * (1 - math.exp(-h / tau)), abs=1e-4 * u_cmd)
    m.set("solver.internalStep", 1e-5)
    m.initialize()
    for k, t in enumerate((1e-4, 2e-4, 3e-4)):
        m.do_step(k * 1e-4, 1e-4)
        assert m.get("lift.spool") == pytest.approx(0.5 * (1 - math.exp(-t / tau)), rel=1e-6)
