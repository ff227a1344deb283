"""Every component type of the library against its closed form, written here from the
equations in its hydraulics_c/components/<type>.toml, through the Python binding of the
same C the FMU runs (cosim.machine.hydraulics.CompiledModel of a small circuit in tests/circuits/).

Port pressures are set through the state vector (every node of a test circuit is lumped
with a given p0), flows and forces read from the component outputs (or, where a flow is
no output, from der(<node>.p) = beta/V sum Q with a constant bulk modulus).

Slopes are checked twice:
  - the closed-form dQ/dp written here against a central finite difference of the flow
    the C computes (perturbing a node's state);
  - the component's ANALYTIC dq/dp in the C (which the runtime never outputs) through the
    algebraic root's rate: a node switched to singular perturbation at run time gets, in
    Model Exchange, der(p_root) = -J^-1 dR/dt with J assembled from the components' dq/dp
    (circuit.h). It must equal the central difference of the root along the trajectory,
    (root(x + tau dx) - root(x - tau dx)) / (2 tau), which uses flows only: a wrong
    analytic slope of the component shows up as a wrong rate.
"""

from __future__ import annotations

import math
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from cosim.machine.hydraulics import CompiledModel

CIRCUITS = Path(__file__).parent / "circuits"
TWO_PI = 2.0 * math.pi
P_TANK = 1e5
DP_LAM = 2e5  # orifice.laminarPressureDrop default
RHO = 870.0  # oil.density default
BETA = 1.6e9  # oil.bulkModulus default (the test circuits use oil.model = constant)


# ---------------------------------------------------------------- closed forms (from the .toml files)
def orifice_law(a: float, dp: float, dp_lam: float = DP_LAM) -> tuple[float, float]:
    """Q = a sign(dp) sqrt|dp| with the odd cubic laminar blend below dp_lam (orifice.h), and dQ/d(dp)."""
    if a <= 0.0:
        return 0.0, 0.0
    if abs(dp) < dp_lam:
        s, q = math.sqrt(dp_lam), (dp / dp_lam) ** 2
        return a * dp / s * (1.25 - 0.25 * q), a * (5.0 - 3.0 * q) / (4.0 * s)
    return math.copysign(a * math.sqrt(abs(dp)), dp), a / (2.0 * math.sqrt(abs(dp)))


def smooth_step(z: float) -> tuple[float, float]:
    """S(z) = 3z^2 - 2z^3 on [0, 1], 0 below, 1 above, and S'(z)."""
    if z <= 0.0:
        return 0.0, 0.0
    if z >= 1.0:
        return 1.0, 0.0
    return z * z * (3.0 - 2.0 * z), 6.0 * z * (1.0 - z)


def turbulent_coefficient(cd: float, area: float, rho: float = RHO) -> float:
    return cd * area * math.sqrt(2.0 / rho)


# ---------------------------------------------------------------- the binding
def _compile(path: str) -> str:
    CompiledModel(path)
    return path


@pytest.fixture(scope="module", autouse=True)
def compiled_in_parallel():
    """Compile the test circuits (and the shipped ones the other circuit tests use) into the
    binding's cache in parallel processes once; later CompiledModel(...) calls only load."""
    paths = sorted(str(p) for p in CIRCUITS.glob("*.toml"))
    paths += [str(p) for p in sorted((CIRCUITS.parent.parent / "models").glob("*_hydraulics.toml"))]
    with ProcessPoolExecutor(max_workers=4) as pool:
        list(pool.map(_compile, paths))


@pytest.fixture(scope="module")
def circuit():
    """circuit(name) -> a fresh, initialized model of tests/circuits/<name>.toml (compiled once)."""

    def make(name: str, **values) -> CompiledModel:
        m = CompiledModel(CIRCUITS / f"{name}.toml")
        m.set_many(values)
        m.initialize()
        return m

    return make


def set_pressures(m: CompiledModel, **p: float) -> None:
    """Set node pressures (their state slots) and evaluate (Model Exchange derivatives)."""
    x = m.state
    for node, value in p.items():
        x[m.state_names.index(f"{node}.p")] = value
    m.state = x
    m.evaluate()


def flow_at(m: CompiledModel, output: str, **p: float) -> float:
    set_pressures(m, **p)
    return m.get(output)


def fd_slope(m: CompiledModel, output: str, node: str, pressures: dict, h: float = 10.0) -> float:
    """Central difference d(output)/d(p_node) at the given pressures."""
    up = dict(pressures, **{node: pressures[node] + h})
    down = dict(pressures, **{node: pressures[node] - h})
    value = (flow_at(m, output, **up) - flow_at(m, output, **down)) / (2.0 * h)
    set_pressures(m, **pressures)
    return value


def assert_root_rate_uses_exact_slopes(m: CompiledModel, node: str, rel: float = 1e-5) -> float:
    """Switch `node` to singular perturbation; its Model Exchange rate (built from the
    components' analytic dq/dp) equals the central difference of the root along the
    rates of every other state. Returns the root."""
    m.set(f"{node}.method", 1)
    m.evaluate()
    rate = m.get(f"der({node}.p)")
    dx = np.array([m.get(f"der({s})") for s in m.state_names])
    dx[m.state_names.index(f"{node}.p")] = 0.0
    x0 = m.state
    scale = np.maximum(np.abs(x0), 1e5)
    tau = 1e-6 / np.max(np.abs(dx) / scale)
    roots = []
    for sign in (1.0, -1.0):
        m.state = x0 + sign * tau * dx
        roots.append(m.node_pressure(f"{node}.p"))
    m.state = x0
    reference = (roots[0] - roots[1]) / (2.0 * tau)
    assert abs(reference) > 1e-3, "the test point must move the root"
    assert rate == pytest.approx(reference, rel=rel), (node, rate, reference)
    return m.node_pressure(f"{node}.p")


# ---------------------------------------------------------------- orifice and pressure source
ORIFICE_A = turbulent_coefficient(0.65, 2e-6)


@pytest.mark.parametrize("dp", [-3e6, -1.5e5, -1e3, 0.0, 5e4, 1.999e5, 2.001e5, 4e6])
def test_orifice_flow_is_eq12_with_the_laminar_blend(circuit, dp):
    m = circuit("orifice")
    Q = flow_at(m, "o.Q", a=40e5 + dp, b=40e5)
    expected, slope = orifice_law(ORIFICE_A, dp)
    assert Q == pytest.approx(expected, rel=1e-12, abs=1e-20)
    if abs(abs(dp) - DP_LAM) > 100.0:  # not on the blend edge (C1 only)
        assert fd_slope(m, "o.Q", "a", {"a": 40e5 + dp, "b": 40e5}) == pytest.approx(slope, rel=1e-6)
        assert fd_slope(m, "o.Q", "b", {"a": 40e5 + dp, "b": 40e5}) == pytest.approx(-slope, rel=1e-6)


def test_orifice_laminar_blend_meets_the_root_law_with_equal_value_and_slope():
    a = ORIFICE_A
    below, above = orifice_law(a, DP_LAM * (1 - 1e-12)), orifice_law(a, DP_LAM * (1 + 1e-12))
    assert below[0] == pytest.approx(above[0], rel=1e-9) and below[1] == pytest.approx(above[1], rel=1e-9)
    assert orifice_law(a, 0.0)[1] == pytest.approx(5 * a / (4 * math.sqrt(DP_LAM)))


@pytest.mark.parametrize("p_node", [20e5, 99.5e5, 100e5, 103e5])
def test_pressure_source_passes_the_throttle_law_both_ways(circuit, p_node):
    m = circuit("orifice")
    Q = flow_at(m, "src.Q", a=p_node, b=10e5)
    assert Q == pytest.approx(orifice_law(1e-7, 100e5 - p_node)[0], rel=1e-12, abs=1e-20)
    assert (Q < 0) == (p_node > 100e5)  # a node above the source pushes oil back into it


def test_orifice_and_source_analytic_slopes_through_the_root_rate(circuit):
    m = circuit("orifice")
    set_pressures(m, a=50e5, b=10e5)
    p_a = assert_root_rate_uses_exact_slopes(m, "a")
    # the root is the balance of the source and the orifice (the closed form, both turbulent)
    a_s = 1e-7
    expected = (a_s**2 * 100e5 + ORIFICE_A**2 * 10e5) / (a_s**2 + ORIFICE_A**2)
    assert p_a == pytest.approx(expected, rel=1e-10)
    m = circuit("orifice")
    set_pressures(m, a=50e5, b=10e5)
    assert_root_rate_uses_exact_slopes(m, "b")


# ---------------------------------------------------------------- check valve
CV = dict(crack=3e5, opening=4e5, K=2e-7)


def check_valve_closed_form(dp, leakage=0.0, crack=CV["crack"], opening=CV["opening"], K=CV["K"]):
    s, ds = smooth_step((dp - crack) / opening)
    f, df = orifice_law(1.0, dp)
    return K * s * f + leakage * dp, K * (s * df + ds / opening * f) + leakage, s


@pytest.mark.parametrize("dp", [-50e5, -1e5, 0.0, 2.9e5, 3e5, 3.5e5, 5e5, 6.9e5, 7.1e5, 40e5])
def test_check_valve_cracks_opens_and_blocks_reverse_flow(circuit, dp):
    m = circuit("check_valve")
    Q = flow_at(m, "cv.Q", a=19e5 + dp, b=19e5)
    expected, slope, s = check_valve_closed_form(dp)
    assert m.get("cv.opening") == pytest.approx(s, abs=1e-15)
    if dp <= CV["crack"]:
        assert Q == 0.0 and s == 0.0  # closed below cracking, and one-way
    else:
        assert Q == pytest.approx(expected, rel=1e-12)
        assert Q > 0.0
    if dp >= CV["crack"] + CV["opening"]:
        assert s == 1.0 and Q == pytest.approx(CV["K"] * math.sqrt(dp), rel=1e-12)
    if abs(dp - CV["crack"]) > 100 and abs(dp - CV["crack"] - CV["opening"]) > 100:
        assert fd_slope(m, "cv.Q", "a", {"a": 19e5 + dp, "b": 19e5}) == pytest.approx(slope, rel=1e-6, abs=1e-18)


@pytest.mark.parametrize("dp", [-20e5, -1e4, 1e5, 5e5])
def test_check_valve_leakage_flows_both_ways(circuit, dp):
    m = circuit("check_valve", **{"cv.leakage": 1e-12})
    Q = flow_at(m, "cv.Q", a=25e5 + dp, b=25e5)
    assert Q == pytest.approx(check_valve_closed_form(dp, leakage=1e-12)[0], rel=1e-12)
    assert fd_slope(m, "cv.Q", "b", {"a": 25e5 + dp, "b": 25e5}) == pytest.approx(
        -check_valve_closed_form(dp, leakage=1e-12)[1], rel=1e-6
    )


def test_check_valve_analytic_slope_through_the_root_rate(circuit):
    """b's root balances the check valve against b's drain: inside the opening range."""
    m = circuit("check_valve")
    set_pressures(m, a=20e5, b=15e5)
    p_b = assert_root_rate_uses_exact_slopes(m, "b")
    dp = 20e5 - p_b
    assert CV["crack"] < dp < CV["crack"] + CV["opening"]  # the poppet is partly open there
    drain = turbulent_coefficient(0.7, 1e-6) * math.sqrt(p_b - P_TANK)
    assert check_valve_closed_form(dp)[0] == pytest.approx(drain, rel=1e-9)


# ---------------------------------------------------------------- relief valve
RV = dict(crack=90e5, G=3e-10, w=2e5)


def relief_closed_form(dp, crack=RV["crack"], G=RV["G"], w=RV["w"]):
    e = dp - crack
    if e <= -w / 2:
        return 0.0, 0.0
    if e >= w / 2:
        return G * e, G
    s = e + w / 2
    return G * s * s / (2 * w), G * s / w


@pytest.mark.parametrize("p_b", [5e5, 30e5])
@pytest.mark.parametrize("e", [-40e5, -1.01e5, -0.99e5, -0.5e5, 0.0, 0.7e5, 1.01e5, 5e5, 20e5])
def test_relief_p_q_curve_on_the_pressure_difference(circuit, p_b, e):
    """Q = G (dp - crack) above cracking, 0 below, the corner a C1 quadratic over cornerWidth;
    the cracking pressure is a difference: raising p_B shifts the whole curve."""
    m = circuit("relief_valve")
    dp = RV["crack"] + e
    Q = flow_at(m, "rv.Q", a=p_b + dp, b=p_b)
    expected, slope = relief_closed_form(dp)
    assert Q == pytest.approx(expected, rel=1e-12, abs=1e-22)
    if abs(abs(e) - RV["w"] / 2) > 100:
        assert fd_slope(m, "rv.Q", "a", {"a": p_b + dp, "b": p_b}) == pytest.approx(slope, rel=1e-6, abs=1e-20)
        assert fd_slope(m, "rv.Q", "b", {"a": p_b + dp, "b": p_b}) == pytest.approx(-slope, rel=1e-6, abs=1e-20)


def test_relief_linear_branch_extrapolates_to_the_cracking_pressure_and_never_flows_back(circuit):
    m = circuit("relief_valve")
    dps = np.linspace(RV["crack"] + 2e5, RV["crack"] + 30e5, 7)
    Q = [flow_at(m, "rv.Q", a=5e5 + dp, b=5e5) for dp in dps]
    slope, intercept = np.polyfit(dps, Q, 1)
    assert slope == pytest.approx(RV["G"], rel=1e-9)
    assert -intercept / slope == pytest.approx(RV["crack"], rel=1e-9)
    # the corner: continuous value and slope at both ends, half the linear flow's offset at cracking
    assert relief_closed_form(RV["crack"])[0] == pytest.approx(RV["G"] * RV["w"] / 8)
    assert flow_at(m, "rv.Q", a=5e5 + RV["crack"], b=5e5) == pytest.approx(RV["G"] * RV["w"] / 8, rel=1e-12)
    for p_a, p_b in ((5e5, 95e5), (1e5, 99e5)):
        assert flow_at(m, "rv.Q", a=p_a, b=p_b) == 0.0


def test_relief_analytic_slope_through_the_root_rate(circuit):
    """a's root: the source against the open relief (on its linear branch)."""
    m = circuit("relief_valve")
    set_pressures(m, a=95e5, b=5e5)
    p_a = assert_root_rate_uses_exact_slopes(m, "a")
    e = p_a - 5e5 - RV["crack"]
    assert e > RV["w"] / 2
    assert orifice_law(1e-7, 100e5 - p_a)[0] == pytest.approx(RV["G"] * e, rel=1e-9)


# ---------------------------------------------------------------- valve43
CV43, TAU, C_OPEN, C_WIDTH = 4e-8, 0.05, 0.4, 0.2
PORTS = dict(P=100e5, A=40e5, B=30e5, T=2e5)
NODE_OF = dict(P="a", A="b", B="c", T="d")


def valve43_closed_form(U, p, centre, leakage=0.0):
    """Flows into the nodes of P, A, B, T and their Jacobian d q_i / d p_j (valve43.toml)."""
    Uc = max(-1.0, min(1.0, U))
    a_pos = CV43 * Uc if Uc > 0 else 0.0
    a_neg = -CV43 * Uc if Uc < 0 else 0.0
    edges = [
        ("P", "A", a_pos, leakage),
        ("B", "T", a_pos, leakage),
        ("P", "B", a_neg, leakage),
        ("A", "T", a_neg, leakage),
    ]
    closing = 1.0 - abs(Uc) / C_WIDTH
    a_c = CV43 * C_OPEN * closing if closing > 0 else 0.0
    if centre == 1:
        edges.append(("P", "T", a_c, 0.0))
    elif centre == 2:
        edges += [("A", "T", a_c, 0.0), ("B", "T", a_c, 0.0)]
    names = "PABT"
    q = dict.fromkeys(names, 0.0)
    J = {(i, j): 0.0 for i in names for j in names}
    for i, j, a, G in edges:
        Q, g = orifice_law(a, p[i] - p[j])
        Q, g = Q + G * (p[i] - p[j]), g + G
        q[i] -= Q
        q[j] += Q
        J[i, i] -= g
        J[i, j] += g
        J[j, j] -= g
        J[j, i] += g
    return q, J


def set_valve(m, U, p=PORTS):
    x = m.state
    x[m.state_names.index("v.spool")] = U
    m.state = x
    m.set("v.u", 10.0 * U)  # the command holds the spool where it is
    set_pressures(m, **{NODE_OF[k]: v for k, v in p.items()})


@pytest.mark.parametrize("leakage", [0.0, 1e-12])
@pytest.mark.parametrize("centre", [0, 1, 2])
@pytest.mark.parametrize("U", [-1.0, -0.6, -0.1, 0.0, 0.05, 0.15, 0.5, 1.0])
def test_valve43_flows_for_every_centre_and_both_spool_signs(circuit, U, centre, leakage):
    m = circuit("valve43", **{"v.centre": centre, "v.leakage": leakage})
    set_valve(m, U)
    q, J = valve43_closed_form(U, PORTS, centre, leakage)
    assert m.get("v.QA") == pytest.approx(q["A"], rel=1e-12, abs=1e-20)
    assert m.get("v.QB") == pytest.approx(q["B"], rel=1e-12, abs=1e-20)
    assert m.get("v.QP") == pytest.approx(-q["P"], rel=1e-12, abs=1e-20)
    # the tank port's flow (no output) from node d's rate: beta/V (q_T - drain_d.Q)
    q_T = m.get("der(d.p)") * 1e-3 / BETA + m.get("drain_d.Q")
    assert q_T == pytest.approx(q["T"], rel=1e-9, abs=1e-15)
    assert sum(q.values()) == pytest.approx(0.0, abs=1e-18)  # what goes in comes out
    if U >= 0.5:  # well past the centre path and the leakage
        assert m.get("v.QA") > 0 and m.get("v.QB") < 0  # P->A, B->T
    if U <= -0.5:
        assert m.get("v.QB") > 0 and m.get("v.QA") < 0  # P->B, A->T
    if U == 0 and centre == 0 and leakage == 0:
        assert m.get("v.QA") == m.get("v.QB") == m.get("v.QP") == 0.0
    # the closed-form slopes against central differences of the C flows
    pressures = {NODE_OF[k]: v for k, v in PORTS.items()}
    for port, out, sign in (("A", "v.QA", 1), ("B", "v.QB", 1), ("P", "v.QP", -1)):
        for wrt in "PAB":
            fd = fd_slope(m, out, NODE_OF[wrt], pressures)
            assert sign * fd == pytest.approx(J[port, wrt], rel=1e-6, abs=1e-19), (port, wrt)


def test_valve43_spool_follows_eq17_saturated(circuit):
    m = circuit("valve43")
    for u, U in ((15.0, 0.2), (-3.0, 0.5), (-30.0, -0.9)):
        x = m.state
        x[m.state_names.index("v.spool")] = U
        m.state = x
        m.set("v.u", u)
        m.evaluate()
        assert m.get("der(v.spool)") == pytest.approx((max(-1, min(1, u / 10)) - U) / TAU, rel=1e-14)


@pytest.mark.parametrize("centre", [0, 1, 2])
@pytest.mark.parametrize("U, node", [(0.6, "b"), (-0.6, "c"), (0.05, "b"), (-0.05, "c")])
def test_valve43_analytic_slopes_through_the_root_rate(circuit, U, node, centre):
    m = circuit("valve43", **{"v.centre": centre, "v.leakage": 1e-12})
    set_valve(m, U)
    assert_root_rate_uses_exact_slopes(m, node)


# ---------------------------------------------------------------- cylinder
CYL = dict(
    AA=2e-3,
    AB=1.2e-3,
    stroke=0.4,
    dA=3e-5,
    dB=4e-5,
    VA=1e-4,
    VB=2e-4,
    FC=210.0,
    FS=300.0,
    vs=0.005,
    vt=0.001,
    sigma=330.0,
    k=1e7,
    c=5e3,
    zone=0.008,
)


def cylinder_friction(v):
    level = CYL["FC"] + (CYL["FS"] - CYL["FC"]) * math.exp(-((v / CYL["vs"]) ** 2))
    return level * math.tanh(v / CYL["vt"]) + CYL["sigma"] * v


def cylinder_endstop(x, v):
    zone, stroke = CYL["zone"], CYL["stroke"]
    pen_bottom, pen_top = zone - x, x - (stroke - zone)
    if pen_bottom > 0:
        f = CYL["k"] * pen_bottom - CYL["c"] * min(pen_bottom / zone, 1.0) * v
        return max(f, 0.0)
    if pen_top > 0:
        f = CYL["k"] * pen_top + CYL["c"] * min(pen_top / zone, 1.0) * v
        return -max(f, 0.0)
    return 0.0


@pytest.mark.parametrize(
    "x, v",
    [
        (0.1, 0.05),
        (0.3, -0.08),
        (0.2, 0.0),
        (0.2, 0.003),
        (0.004, -0.02),
        (0.004, 0.02),
        (0.397, 0.01),
        (0.0, -0.05),
        (-0.002, -0.05),
        (0.4, 0.05),
        (0.41, 0.02),
        (0.4, -0.03),
    ],
)
def test_cylinder_volumes_flows_and_rod_force(circuit, x, v):
    m = circuit("cylinder")
    m.set("cyl.x", x)
    m.set("cyl.v", v)
    pA, pB = 50e5, 20e5
    set_pressures(m, a=pA, b=pB)
    xc = min(max(x, 0.0), CYL["stroke"])
    vc = 0.0 if (x <= 0 and v < 0) or (x >= CYL["stroke"] and v > 0) else v  # the stops drop the rate
    VA = CYL["VA"] + xc * CYL["AA"] + CYL["dA"]
    VB = CYL["VB"] + (CYL["stroke"] - xc) * CYL["AB"] + CYL["dB"]
    assert m.get("a.volume") == pytest.approx(VA, rel=1e-14)
    assert m.get("b.volume") == pytest.approx(VB, rel=1e-14)
    # eq. 11 with the chamber flows -dV/dt: Q_A = -A_A v, Q_B = +A_B v
    assert m.get("der(a.p)") == pytest.approx(BETA / VA * (-CYL["AA"] * vc), rel=1e-12, abs=1e-9)
    assert m.get("der(b.p)") == pytest.approx(BETA / VB * (CYL["AB"] * vc), rel=1e-12, abs=1e-9)
    friction, endstop = cylinder_friction(v), cylinder_endstop(x, v)
    assert m.get("cyl.friction") == pytest.approx(friction, rel=1e-12, abs=1e-12)
    assert m.get("cyl.endstopForce") == pytest.approx(endstop, rel=1e-12, abs=1e-12)
    assert m.get("cyl.F") == pytest.approx(pA * CYL["AA"] - pB * CYL["AB"] - friction + endstop, rel=1e-12)


def test_cylinder_end_stop_never_pulls_and_friction_opposes_motion(circuit):
    m = circuit("cylinder")
    for x, v in (
        (0.002, 20.0),
        (0.398, -20.0),
    ):  # leaving a stop faster than k zone / c = 16 m/s: the damper would pull
        m.set("cyl.x", x)
        m.set("cyl.v", v)
        m.evaluate()
        assert m.get("cyl.endstopForce") == 0.0
    for v in (-0.1, -1e-4, 1e-4, 0.1):
        m.set("cyl.x", 0.2)
        m.set("cyl.v", v)
        m.evaluate()
        assert np.sign(m.get("cyl.friction")) == np.sign(v)


# ---------------------------------------------------------------- pump
@pytest.mark.parametrize("p_a", [1e5, 50e5, 200e5])
def test_pump_flow_and_torque(circuit, p_a):
    m = circuit("pump")
    D, w, leak = 2e-5, 150.0, 1e-11
    Q = flow_at(m, "pmp.Q", a=p_a)
    assert Q == pytest.approx(D * w / TWO_PI - leak * (p_a - P_TANK), rel=1e-13)
    assert m.get("pmp.T") == pytest.approx(D * (p_a - P_TANK) / TWO_PI, rel=1e-13, abs=1e-12)
    assert fd_slope(m, "pmp.Q", "a", {"a": p_a}) == pytest.approx(-leak, rel=1e-6)
    # into node a: the pump minus the drain (eq. 11, constant beta)
    assert m.get("der(a.p)") == pytest.approx(BETA / 1e-3 * (Q - m.get("drain_a.Q")), rel=1e-12)


def test_pump_against_a_drain_as_an_algebraic_node_has_the_closed_form_root(circuit):
    """D w / 2 pi - leak (p - p_t) = a_d sqrt(p - p_t): a quadratic in sqrt(p - p_t)."""
    m = circuit("pump", **{"a.method": 1})
    m.evaluate()
    D, w, leak, a_d = 2e-5, 150.0, 1e-11, turbulent_coefficient(0.7, 1e-6)
    q0 = D * w / TWO_PI
    r = (-a_d + math.sqrt(a_d**2 + 4 * leak * q0)) / (2 * leak)  # leak r^2 + a_d r - q0 = 0
    assert m.node_pressure("a.p") == pytest.approx(P_TANK + r * r, rel=1e-10)
    assert m.get("pmp.Q") == pytest.approx(m.get("drain_a.Q"), rel=1e-10)


# ---------------------------------------------------------------- motor
MOT = dict(D=1e-4, leak=2e-12, eta=0.92, Tc=15.0, ws=0.05, cv=0.8)


@pytest.mark.parametrize("w", [-3.0, 0.0, 0.02, 5.0])
@pytest.mark.parametrize("pa, pb", [(80e5, 10e5), (10e5, 60e5)])
def test_motor_torque_and_flow(circuit, w, pa, pb):
    m = circuit("motor", **{"mot.speed": w})
    Q = flow_at(m, "mot.Q", a=pa, b=pb)
    dp = pa - pb
    assert Q == pytest.approx(MOT["D"] * w / TWO_PI + MOT["leak"] * dp, rel=1e-13)
    T = MOT["eta"] * MOT["D"] * dp / TWO_PI - MOT["Tc"] * math.tanh(w / MOT["ws"]) - MOT["cv"] * w
    assert m.get("mot.T") == pytest.approx(T, rel=1e-13)
    # the motor draws Q from A's node and returns it to B's (constant beta, V = 1e-3)
    assert m.get("der(a.p)") == pytest.approx(BETA / 1e-3 * (m.get("src.Q") - Q), rel=1e-12)
    assert m.get("der(b.p)") == pytest.approx(BETA / 1e-3 * (Q - m.get("drain_b.Q")), rel=1e-12)
    assert fd_slope(m, "mot.Q", "a", {"a": pa, "b": pb}) == pytest.approx(MOT["leak"], rel=1e-6)


def test_motor_analytic_leakage_slope_through_the_root_rate(circuit):
    m = circuit("motor", **{"mot.speed": 2.0})
    set_pressures(m, a=80e5, b=10e5)
    assert_root_rate_uses_exact_slopes(m, "b")


# ---------------------------------------------------------------- accumulator
ACC = dict(p0=50e5, V0=2e-3, n=1.3, V=2e-4, Q=1e-4, p_start=60e5)


def test_accumulator_charge_follows_the_polytropic_law_from_the_integrated_volume(circuit):
    """A constant flow Q charges node acc (line volume V, constant beta) with the accumulator
    on it. The oil stored is Q t minus what the line's oil compression takes, V/beta (p - p_start),
    plus what was in at the start; with it the gas law p (V0 - V_oil)^n = p0 V0^n must hold.
    And p(t) equals solve_ivp of dp/dt = Q / (V/beta + V_g/(n p)), V_g = V0 (p0/p)^(1/n)."""
    m = circuit("accumulator")
    assert m.get("pmp.Q") == pytest.approx(ACC["Q"], rel=1e-12)
    p0, V0, n = ACC["p0"], ACC["V0"], ACC["n"]
    gas_law = p0 * V0**n
    oil_start = m.get("accumulator.oilVolume")
    assert oil_start == pytest.approx(V0 * (1 - (p0 / ACC["p_start"]) ** (1 / n)), rel=1e-12)
    h, steps = 0.05, 100
    t, p, oil = [0.0], [m.get("acc.p")], [oil_start]
    for k in range(steps):
        m.do_step(k * h, h)
        t.append((k + 1) * h)
        p.append(m.get("acc.p"))
        oil.append(m.get("accumulator.oilVolume"))
    t, p, oil = map(np.array, (t, p, oil))
    assert p[-1] > 1.5 * ACC["p_start"]  # charged well above the start (93 bar)
    # the accumulator's own outputs obey the gas law ...
    np.testing.assert_allclose(p * (V0 - oil) ** n, gas_law, rtol=1e-12)
    # ... and so does the volume integrated independently from the flow
    oil_integrated = oil_start + ACC["Q"] * t - ACC["V"] / BETA * (p - ACC["p_start"])
    np.testing.assert_allclose(p * (V0 - oil_integrated) ** n, gas_law, rtol=1e-7)

    def rhs(_, y):
        gas = V0 * (p0 / y[0]) ** (1 / n)
        return [ACC["Q"] / (ACC["V"] / BETA + gas / (n * y[0]))]

    ref = solve_ivp(rhs, (0, t[-1]), [ACC["p_start"]], t_eval=t, rtol=1e-12, atol=1e-6, method="DOP853").y[0]
    np.testing.assert_allclose(p, ref, rtol=1e-8)


def test_accumulator_below_its_precharge_stores_nothing(circuit):
    m = circuit("accumulator")
    set_pressures(m, acc=40e5)
    assert m.get("accumulator.oilVolume") == 0.0
    assert m.get("accumulator.gasPressure") == ACC["p0"]
    assert m.get("der(acc.p)") == pytest.approx(BETA / ACC["V"] * ACC["Q"], rel=1e-12)  # the line alone
    # above the corner the compliance V_g/(n p) adds to V/beta
    set_pressures(m, acc=80e5)
    gas = ACC["V0"] * (ACC["p0"] / 80e5) ** (1 / ACC["n"])
    assert m.get("der(acc.p)") == pytest.approx(ACC["Q"] / (ACC["V"] / BETA + gas / (ACC["n"] * 80e5)), rel=1e-12)


# ---------------------------------------------------------------- counterbalance valve
CBV = dict(setting=60e5, psi=4.0, opening=5e6, K=2e-7, crack=1e5, copen=3e5, Kc=1.5e-7)


def cbv_closed_form(p_load, p_valve, p_pilot, leakage=0.0):
    """Q (valve -> load), s_m and dQ/d(p_load, p_valve, p_pilot) of counterbalance_valve.toml."""
    dp = p_valve - p_load
    sc, dsc = smooth_step((dp - CBV["crack"]) / CBV["copen"])
    drive = (p_load - p_valve) + CBV["psi"] * (p_pilot - p_valve) - CBV["setting"]
    sm, dsm = smooth_step(drive / CBV["opening"])
    a = CBV["Kc"] * sc + CBV["K"] * sm
    f, df = orifice_law(1.0, dp)
    ka, km = CBV["Kc"] * dsc / CBV["copen"], CBV["K"] * dsm / CBV["opening"]
    dQ_dload = -a * df + f * (-ka + km) - leakage
    dQ_dvalve = a * df + f * (ka - km * (1 + CBV["psi"])) + leakage
    dQ_dpilot = f * km * CBV["psi"]
    return a * f + leakage * dp, sm, (dQ_dload, dQ_dvalve, dQ_dpilot)


@pytest.mark.parametrize("p_load", [10e5, 40e5, 59e5, 64.9e5])
def test_counterbalance_holds_with_the_pilot_at_tank(circuit, p_load):
    """Directional valve centred, pilot at tank: no flow while p_load - p_valve < setting."""
    m = circuit("counterbalance_valve")
    Q = flow_at(m, "cbv.Q", a=p_load, b=5e5, c=P_TANK)
    drive = (p_load - 5e5) + CBV["psi"] * (P_TANK - 5e5) - CBV["setting"]
    assert drive < 0
    assert Q == 0.0 and m.get("cbv.opening") == 0.0


@pytest.mark.parametrize("p_pilot", [1e5, 10e5, 18e5, 25e5, 30e5, 40e5])
def test_counterbalance_opening_follows_the_pilot_pressure(circuit, p_pilot):
    m = circuit("counterbalance_valve")
    p_load, p_valve = 50e5, 5e5
    Q = flow_at(m, "cbv.Q", a=p_load, b=p_valve, c=p_pilot)
    expected, sm, slopes = cbv_closed_form(p_load, p_valve, p_pilot)
    assert m.get("cbv.opening") == pytest.approx(sm, abs=1e-15)
    assert Q == pytest.approx(expected, rel=1e-12, abs=1e-20)
    assert Q <= 0.0  # lowering: from the load to the valve
    # opening starts where 45 bar + 4 (p_pilot - 5 bar) = 60 bar, i.e. 8.75 bar of pilot
    assert (sm > 0) == (p_pilot > 8.75e5)
    pressures = {"a": p_load, "b": p_valve, "c": p_pilot}
    for node, slope in zip("abc", slopes):
        assert fd_slope(m, "cbv.Q", node, pressures) == pytest.approx(slope, rel=1e-6, abs=1e-19), node


@pytest.mark.parametrize("p_load", [59.9e5, 62e5, 66e5, 70e5, 90e5])
def test_counterbalance_opens_on_load_pressure_above_the_setting(circuit, p_load):
    m = circuit("counterbalance_valve")
    Q = flow_at(m, "cbv.Q", a=p_load, b=1.5e5, c=1.5e5)
    expected, sm, _ = cbv_closed_form(p_load, 1.5e5, 1.5e5)
    assert Q == pytest.approx(expected, rel=1e-12, abs=1e-20)
    assert (sm > 0) == (p_load - 1.5e5 > CBV["setting"])


@pytest.mark.parametrize("p_valve", [50.5e5, 51.5e5, 52.5e5, 60e5])
def test_counterbalance_free_flow_through_its_check(circuit, p_valve):
    m = circuit("counterbalance_valve")
    Q = flow_at(m, "cbv.Q", a=50e5, b=p_valve, c=P_TANK)
    expected, _, slopes = cbv_closed_form(50e5, p_valve, P_TANK)
    assert Q == pytest.approx(expected, rel=1e-12, abs=1e-20)
    assert Q >= 0.0 and (Q > 0) == (p_valve - 50e5 > CBV["crack"])
    if abs(p_valve - 50e5 - CBV["crack"]) > 100:
        assert fd_slope(m, "cbv.Q", "b", {"a": 50e5, "b": p_valve, "c": P_TANK}) == pytest.approx(
            slopes[1], rel=1e-6, abs=1e-19
        )


def test_counterbalance_analytic_slopes_through_the_root_rate(circuit):
    """Lowering: the valve line b between the metering path (pilot 10 bar) and b's drain."""
    m = circuit("counterbalance_valve")
    set_pressures(m, a=50e5, b=3e5, c=10e5)
    p_b = assert_root_rate_uses_exact_slopes(m, "b")
    _, sm, _ = cbv_closed_form(50e5, p_b, 10e5)
    assert 0 < sm < 1  # metering on its smooth opening
    m = circuit("counterbalance_valve")  # lifting: the load side a fed through the check
    m.set("src.p", 20e5)  # draws a down; the check from b (60 bar) feeds it
    set_pressures(m, a=50e5, b=60e5, c=P_TANK)
    assert_root_rate_uses_exact_slopes(m, "a")
