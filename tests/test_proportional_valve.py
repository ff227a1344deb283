"""The proportional directional valve (hydraulics_c/components/proportional_valve.*) against
closed forms written here from its table's equations, through the Python binding of the same C
the FMU runs: each edge's nominal flow at full travel, its overlap (leakage only) and underlap
(centre flow), the opening table at and between its breakpoints, the datasheet's per-valve drop,
the spool's second-order step and frequency response and its hysteresis band, the balance of
oil (sum of port flows 0) and of power (what the ports take in is dissipated, >= 0), the
analytic partials against central differences (tests/test_jacobians.py's check), the check's
refusals, and the FMI 2.0 and 3.0 FMUs of a small circuit through `fmu-build --validate`.

The test circuit (tests/circuits/proportional_valve.toml) gives every edge its own datasheet
values and geometry; they are repeated here as the reference's data.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
import test_jacobians as tj
from binding_support import binding_factory
from fmpy import simulate_fmu

from cosim.machine.hydraulics import CompiledModel, HydraulicsError
from fmu_build.circuit import CircuitError, compile_circuit
from fmu_build.cli import main as fmu_build_main

CIRCUIT = Path(__file__).parent / "circuits" / "proportional_valve.toml"
DP_LAM = 2e5  # orifice.laminarPressureDrop default
DP_N = 10e5  # v.nominalPressureDrop, per edge
BAND, ZETA, HYST = 25.0, 0.7, 0.01  # v.bandwidth [Hz], v.damping, v.hysteresis
OMEGA = 2.0 * math.pi * BAND
LINEAR = ([0.25, 0.5, 0.75, 1.0], [0.25, 0.5, 0.75, 1.0])  # the library's default table
# edge: from, to, sigma (+1 opens with U > 0), nominal flow, overlap, leakage, (strokes, openings)
EDGES = {
    "PA": ("P", "A", 1, 40 / 6e4, 0.1, 1e-13, ([0.1, 0.3, 0.6, 0.9], [0.5, 2.0, 8.0, 12.0])),
    "AT": ("A", "T", -1, 30 / 6e4, 0.05, 2e-13, LINEAR),
    "PB": ("P", "B", -1, 20 / 6e4, 0.15, 3e-13, LINEAR),
    "BT": ("B", "T", 1, 15 / 6e4, -0.05, 4e-13, LINEAR),
}
NODE_OF = dict(P="a", A="b", B="c", T="d")
PORTS = dict(P=100e5, A=40e5, B=30e5, T=2e5)


def orifice_law(a: float, dp: float) -> float:
    """Q = a sign(dp) sqrt|dp| with the odd cubic laminar blend below dp_lam (orifice.h)."""
    if a <= 0.0:
        return 0.0
    if abs(dp) < DP_LAM:
        return a * dp / math.sqrt(DP_LAM) * (1.25 - 0.25 * (dp / DP_LAM) ** 2)
    return math.copysign(a * math.sqrt(abs(dp)), dp)


def shape(s: float, table) -> float:
    """The opening table through (0, 0) and its breakpoints, 0 below, the last value beyond."""
    strokes, openings = table
    return float(np.interp(s, [0.0, *strokes], [0.0, *openings])) if s > 0 else 0.0


def opening(edge: str, U: float, dp_edge: float = DP_N) -> float:
    """a = a_N f(sigma U - overlap) / f(1 - overlap), a_N = Q_N / sqrt(dp_N) on the root law."""
    _, _, sigma, QN, o, _, table = EDGES[edge]
    Uc = min(1.0, max(-1.0, U))
    return QN / math.sqrt(dp_edge) * shape(sigma * Uc - o, table) / shape(1.0 - o, table)


def edge_flows(U: float, p: dict, leak: bool = True, dp_edge: float = DP_N) -> dict:
    out = {}
    for e, (i, j, _, _, _, G, _) in EDGES.items():
        dp = p[i] - p[j]
        out[e] = orifice_law(opening(e, U, dp_edge), dp) + (G * dp if leak else 0.0)
    return out


def port_flows(U: float, p: dict, leak: bool = True, dp_edge: float = DP_N) -> dict:
    """Flows into the nodes of P, A, B, T."""
    q = dict.fromkeys("PABT", 0.0)
    for e, Q in edge_flows(U, p, leak, dp_edge).items():
        q[EDGES[e][0]] -= Q
        q[EDGES[e][1]] += Q
    return q


@pytest.fixture(scope="module")
def valve():
    return binding_factory(CIRCUIT)


NO_LEAK = {f"v.leakage{e}": 0.0 for e in EDGES}


def set_point(m: CompiledModel, U: float, p: dict = PORTS, V: float = 0.0) -> dict:
    """Spool at U (the command holding it there), port pressures p; returns the valve's outputs."""
    x = m.state
    x[m.state_names.index("v.spool")] = U
    x[m.state_names.index("v.spoolVelocity")] = V
    for port, value in p.items():
        x[m.state_names.index(f"{NODE_OF[port]}.p")] = value
    m.state = x
    m.set("v.u", 10.0 * U)
    m.evaluate()
    return {k: m.get(f"v.Q{k}") for k in "PABT"}


# ---------------------------------------------------------------- the datasheet's nominal flow
@pytest.mark.parametrize("dp", [3e5, 10e5, 40e5, 150e5])
def test_each_edge_passes_its_nominal_flow_times_root_of_the_drop_ratio_at_full_travel(valve, dp):
    """Q = Q_N sqrt(dp / dp_N) on each edge at full spool travel, whatever its table and overlap."""
    m = valve(**NO_LEAK)
    QN = {e: EDGES[e][3] for e in EDGES}
    # U = +1: P->A and B->T open, the other two closed
    y = set_point(m, 1.0, dict(P=2e5 + dp, A=2e5, B=1e5 + dp, T=1e5))
    assert y["A"] == pytest.approx(QN["PA"] * math.sqrt(dp / DP_N), rel=1e-12)
    assert y["T"] == pytest.approx(QN["BT"] * math.sqrt(dp / DP_N), rel=1e-12)
    assert y["P"] == pytest.approx(y["A"], rel=1e-14) and y["B"] == pytest.approx(-y["T"], rel=1e-14)
    # U = -1: P->B and A->T
    y = set_point(m, -1.0, dict(P=2e5 + dp, B=2e5, A=1e5 + dp, T=1e5))
    assert y["B"] == pytest.approx(QN["PB"] * math.sqrt(dp / DP_N), rel=1e-12)
    assert y["T"] == pytest.approx(QN["AT"] * math.sqrt(dp / DP_N), rel=1e-12)


def test_a_drop_given_across_the_valve_splits_over_two_edges_in_series(valve):
    """nominalDrop = valve, 35 bar: a symmetric spool's P->A->B->T path at 35 bar passes Q_N,
    each edge at 17.5 bar (two equal openings in series share the drop)."""
    QN = 40 / 6e4
    same = {f"v.nominalFlow{e}": QN for e in EDGES} | {f"v.overlap{e}": 0.0 for e in EDGES}
    same |= {f"v.stroke{e}{i}": 0.25 * i for e in EDGES for i in range(1, 5)}
    same |= {f"v.opening{e}{i}": 0.25 * i for e in EDGES for i in range(1, 5)}
    m = valve(**NO_LEAK, **same, **{"v.nominalDrop": 1, "v.nominalPressureDrop": 35e5})
    y = set_point(m, 1.0, dict(P=37e5, A=19.5e5, B=19.5e5, T=2e5))  # 17.5 bar on each edge
    assert y["A"] == pytest.approx(QN, rel=1e-12)
    assert y["T"] == pytest.approx(QN, rel=1e-12)


# ---------------------------------------------------------------- geometry: overlap, underlap, table
@pytest.mark.parametrize("U", [0.0, 0.03, 0.06, 0.099, -0.04, -0.14])
def test_inside_the_overlap_only_the_leakage_passes(valve, U):
    """P->A (overlap 0.1) at 0 <= U < 0.1, A->T (0.05) at -0.05 < U, P->B (0.15) at -0.15 < U:
    no metered flow, only the land's leakage G dp."""
    y = set_point(valve(), U)
    G = {e: EDGES[e][5] for e in EDGES}
    d = {e: PORTS[EDGES[e][0]] - PORTS[EDGES[e][1]] for e in EDGES}
    if U < 0.1:  # P->A shut: its share of QP is its leakage
        assert opening("PA", U) == 0.0
    if U > -0.05:
        assert opening("AT", U) == 0.0
    if U > -0.15 and U < 0.1 and U > -0.05:  # A sees only leakage both ways
        assert y["A"] == pytest.approx(G["PA"] * d["PA"] - G["AT"] * d["AT"], rel=1e-12)
    if U > -0.15:  # P sees P->B's leakage (and P->A's, when shut)
        expect = G["PB"] * d["PB"] + (G["PA"] * d["PA"] if U < 0.1 else edge_flows(U, PORTS)["PA"])
        assert y["P"] == pytest.approx(expect, rel=1e-12)


@pytest.mark.parametrize("U", [0.0, -0.03, 0.02, -0.0499])
def test_the_underlapped_edge_passes_its_centre_flow(valve, U):
    """B->T is underlapped by 0.05: open for U > -0.05, at the centre with the opening
    a_N f(0.05) / f(1.05), its flow into T the orifice law's plus the leakages."""
    y = set_point(valve(**NO_LEAK), U)
    a = EDGES["BT"][3] / math.sqrt(DP_N) * (U + 0.05) / 1.0  # linear table, f(1.05) = 1
    assert a > 0.0
    assert y["T"] == pytest.approx(orifice_law(a, PORTS["B"] - PORTS["T"]), rel=1e-12)
    assert y["B"] == pytest.approx(-y["T"], rel=1e-12)  # P->B shut, B drains to T


@pytest.mark.parametrize("s", [0.05, 0.1, 0.2, 0.3, 0.45, 0.6, 0.75, 0.9])
def test_the_opening_table_at_and_between_its_breakpoints(valve, s):
    """P->A's progressive table (0.1, 0.5), (0.3, 2), (0.6, 8), (0.9, 12): at travel s past its
    overlap the flow over the full-travel flow is f(s) / f(0.9), interpolated linearly."""
    m = valve(**NO_LEAK)
    p = dict(PORTS, B=PORTS["T"])  # B->T passes nothing into A either way
    full = set_point(m, 1.0, p)["A"]
    assert set_point(m, 0.1 + s, p)["A"] / full == pytest.approx(shape(s, EDGES["PA"][6]) / 12.0, rel=1e-12)


@pytest.mark.parametrize("U", [-1.0, -0.7, -0.12, 0.0, 0.04, 0.2, 0.55, 1.0, 1.3])
def test_port_flows_against_the_closed_form_with_leakage(valve, U):
    y = set_point(valve(), U)
    q = port_flows(U, PORTS)
    assert y["A"] == pytest.approx(q["A"], rel=1e-12)
    assert y["B"] == pytest.approx(q["B"], rel=1e-12)
    assert y["P"] == pytest.approx(-q["P"], rel=1e-12)
    assert y["T"] == pytest.approx(q["T"], rel=1e-12)


# ---------------------------------------------------------------- oil and power balance
def test_port_flows_sum_to_zero_and_the_valve_only_dissipates(valve):
    """At random spools and pressures: what enters the valve leaves it (sum of the flows into
    the nodes is 0), and the hydraulic power it takes, -sum p_k q_k, is the edges' throttling
    sum Q_k dp_k >= 0."""
    m = valve()
    rng = np.random.default_rng(5)
    for _ in range(200):
        U = rng.uniform(-1.2, 1.2)
        p = dict(zip("PABT", rng.uniform(1e5, 300e5, 4)))
        y = set_point(m, U, p)
        into = {"P": -y["P"], "A": y["A"], "B": y["B"], "T": y["T"]}
        scale = sum(abs(v) for v in into.values())
        assert abs(sum(into.values())) <= 1e-14 * scale + 1e-22
        dissipated = -sum(p[k] * into[k] for k in "PABT")
        throttled = sum(Q * (p[EDGES[e][0]] - p[EDGES[e][1]]) for e, Q in edge_flows(U, p).items())
        assert dissipated >= -1e-12 * scale * 300e5
        assert dissipated == pytest.approx(throttled, rel=1e-9, abs=1e-12 * scale * 300e5)


# ---------------------------------------------------------------- the spool
def run(m: CompiledModel, t_end: float, h: float, command) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """do_step with the command u(t) [V] given at each step's start and its slope as the input
    derivative (the command moves linearly inside a step); (t, command, spool)."""
    t, cmd, U = [0.0], [command(0.0)], [m.get("v.spool")]
    for k in range(int(round(t_end / h))):
        t0 = k * h
        m.set("v.u", command(t0))
        m.do_step(t0, h, {"v.u": (command(t0 + h) - command(t0)) / h})
        t.append(t0 + h)
        cmd.append(command(t0 + h))
        U.append(m.get("v.spool"))
    return np.array(t), np.array(cmd) / 10.0, np.array(U)


def test_spool_step_response_is_the_second_order_closed_form(valve):
    """A 5 V step (U_cmd = 0.5) from rest, no hysteresis: U(t) = c (1 - e^(-zeta w t)
    (cos w_d t + zeta / sqrt(1 - zeta^2) sin w_d t)), w = 2 pi bandwidth."""
    m = valve(**{"v.hysteresis": 0.0})
    t, _, U = run(m, 0.1, 1e-4, lambda t: 5.0)
    wd = OMEGA * math.sqrt(1 - ZETA**2)
    ref = 0.5 * (1 - np.exp(-ZETA * OMEGA * t) * (np.cos(wd * t) + ZETA / math.sqrt(1 - ZETA**2) * np.sin(wd * t)))
    np.testing.assert_allclose(U, ref, rtol=0, atol=1e-7)
    assert U.max() > 0.5 * (1 + 0.9 * math.exp(-math.pi * ZETA / math.sqrt(1 - ZETA**2)))  # it overshoots


def test_rosenbrock_steps_the_valve_as_fine_rk4(valve):
    """solver.method = rosenbrock (the analytic Jacobian in a linearly implicit doStep) through a
    command step and a reversal, against RK4 on a fine sub-step: spool and port flows agree to
    the tolerance asked."""
    command = lambda t: 8.0 if t < 0.03 else -4.0  # noqa: E731
    records = {}
    for label, values in (
        ("rk4", {"solver.internalStep": 1e-5}),
        ("ros", {"solver.method": 1, "solver.rtol": 1e-8, "solver.atol": 1e-8}),
    ):
        m = valve(**values)
        rows = []
        for k in range(60):
            m.set("v.u", command(k * 1e-3))
            m.do_step(k * 1e-3, 1e-3)
            rows.append([m.get("v.spool"), m.get("v.QA"), m.get("v.QB")])
        records[label] = np.array(rows)
    assert np.ptp(records["rk4"][:, 0]) > 1.0  # the spool crosses the centre
    error = np.max(np.abs(records["ros"] - records["rk4"]), axis=0) / np.max(np.abs(records["rk4"]), axis=0)
    assert np.all(error < 1e-5), error


def test_spool_lags_90_degrees_at_the_datasheet_bandwidth(valve):
    """A small sine command at f = bandwidth: after the transient the spool lags by 90 deg with
    the amplitude ratio 1 / (2 zeta) (|H(j w)| of w^2 / (s^2 + 2 zeta w s + w^2) at s = j w)."""
    m = valve(**{"v.hysteresis": 0.0})
    amp = 0.1
    t, _, U = run(m, 8.0 / BAND, 5e-5, lambda t: 10.0 * amp * math.sin(OMEGA * t))
    late = t >= 4.0 / BAND  # four whole periods after e^(-zeta w t) has decayed to 2e-8
    c = 2.0 * np.mean(U[late][:-1] * np.cos(OMEGA * t[late][:-1]))
    s = 2.0 * np.mean(U[late][:-1] * np.sin(OMEGA * t[late][:-1]))
    assert math.degrees(math.atan2(c, s)) == pytest.approx(-90.0, abs=0.05)
    assert math.hypot(c, s) / amp == pytest.approx(1.0 / (2.0 * ZETA), rel=2e-4)


def test_hysteresis_band_between_the_up_and_the_down_sweep(valve):
    """A slow command ramp up then down (rate r = 1/s): outside the dead band the spool follows
    U_cmd -/+ h/2 with the second order's ramp lag 2 zeta r / w, so the up and down branches lie
    h + 4 zeta r / w apart at the same command; at the reversal the spool waits until the command
    has crossed the band; held, it rests within h/2 of the command."""
    m = valve()
    r = 1.0

    def command(t):  # [V]: up 0 -> 0.6 over 0.6 s, then down to 0.2, then held
        return 10.0 * (r * t if t < 0.6 else max(0.2, 0.6 - r * (t - 0.6)))

    t, cmd, U = run(m, 1.3, 1e-4, command)
    lag = 2.0 * ZETA * r / OMEGA
    up = (t > 0.15) & (t < 0.6)
    down = (t > 0.75) & (t < 1.0)
    np.testing.assert_allclose(U[up], cmd[up] - HYST / 2 - lag, atol=2e-5)
    np.testing.assert_allclose(U[down], cmd[down] + HYST / 2 + lag, atol=2e-5)
    top = U[(t > 0.6) & (t < 0.6 + 0.5 * HYST / r)]  # the command retraces half the band: no motion back
    assert np.all(np.diff(top) >= -1e-9)
    rest = t > 1.25
    assert np.all(np.abs(U[rest] - 0.2) <= HYST / 2 + 1e-9)
    assert np.ptp(U[rest]) < 1e-9


def test_datasheet_bandwidth_sets_the_linearisation(valve):
    """The spool's eigenvalues from the analytic Jacobian: w (-zeta +- j sqrt(1 - zeta^2))."""
    m = valve(**{"v.hysteresis": 0.0})
    set_point(m, 0.3)
    m.set("v.u", 5.0)
    J = m.jacobian(
        ["der(v.spool)", "der(v.spoolVelocity)"], ["v.spool", "v.spoolVelocity"], state=m.state, inputs=np.array([5.0])
    )
    lam = np.linalg.eigvals(J)
    np.testing.assert_allclose(
        sorted(lam.imag), [-OMEGA * math.sqrt(1 - ZETA**2), OMEGA * math.sqrt(1 - ZETA**2)], rtol=1e-12
    )
    np.testing.assert_allclose(lam.real, [-ZETA * OMEGA] * 2, rtol=1e-12)
    assert m.stiffest_eigenvalue() >= OMEGA * max(1.0, 2.0 * ZETA)


def test_the_stiffness_bound_holds_and_is_tight_over_the_travel(valve):
    """The sub-step law's bound (circuit.h) is at least every node's own rate slope |d(dp/dt)/dp|
    along the whole travel at equal port pressures, where the laminar blend is steepest, and the
    valve's bound (the port's edges at their widest together over the travel) is not loose: the
    slope it bounds is reached to within 30 %."""
    m = valve(**{"v.hysteresis": 0.0})
    bound = m.stiffest_eigenvalue()
    steepest = 0.0
    for U in np.linspace(-1.0, 1.0, 201):
        x = m.state
        x[m.state_names.index("v.spool")] = U
        for n in "abcd":
            x[m.state_names.index(f"{n}.p")] = 50e5
        J = m.jacobian([f"der({n}.p)" for n in "abcd"], [f"{n}.p" for n in "abcd"], state=x, inputs=np.array([10 * U]))
        steepest = max(steepest, np.max(np.abs(np.diag(J))))
    assert steepest <= bound
    assert steepest >= 0.7 * bound


# ---------------------------------------------------------------- partials
KINKS = sorted({EDGES[e][2] * (EDGES[e][4] + s) for e in EDGES for s in (0.0, *EDGES[e][6][0])} | {-1.0, 1.0})


def random_point(m: CompiledModel, rng) -> tuple[np.ndarray, np.ndarray]:
    """A point away (> 1e-3, a thousand steps) from every kink: the tables' breakpoints, the edges'
    metering points, the travel's end, the play's band edges cmd - U = +-h/2; every other point
    inside the band (the spool's spring idle)."""
    inside = rng.random() < 0.5
    while True:
        U = rng.uniform(-1.1, 1.1)
        u = 10.0 * (U + rng.uniform(-0.4, 0.4) * HYST) if inside else rng.uniform(-9.5, 9.5)
        if min(abs(U - k) for k in KINKS) > 1e-3 and abs(abs(u / 10 - U) - HYST / 2) > 1e-3 and abs(u) < 9.9:
            break
    x = m.state
    for n in "abcd":
        x[m.state_names.index(f"{n}.p")] = rng.uniform(3e5, 200e5)
    x[m.state_names.index("v.spool")] = U
    x[m.state_names.index("v.spoolVelocity")] = rng.uniform(-5, 5)
    return x, np.array([u])


def test_partials_against_central_differences(valve, monkeypatch):
    """tests/test_jacobians.py's check (Richardson-bounded central differences) at random points,
    all nodes lumped, then A's and B's nodes as one algebraic group (the flows' curvature
    reaches the roots' rates)."""
    monkeypatch.setitem(tj.SCALE_BY_UNIT, "1/s", 1.0)  # the spool velocity's scale
    m = valve()
    rng = np.random.default_rng(11)
    for i in range(20):
        x, u = random_point(m, rng)
        tj.check_point(m, x, u, what=f"lumped point {i}")
    m.set("oil.temperature", 353.15)  # the lands' leakage scaled by the viscosity law, partials too
    x, u = random_point(m, rng)
    y_warm = set_point(m, 0.0)
    tj.check_point(m, x, u, what="warm oil")
    m.set("oil.temperature", 313.15)
    assert abs(y_warm["P"]) > abs(set_point(m, 0.0)["P"])  # thinner oil leaks more at the centre
    tj.set_methods(m, ("b", "c"), 1)
    for i in range(10):
        x, u = random_point(m, rng)
        tj.check_point(m, x, u, root_slopes=tj.root_slopes(m, x, u, ("b", "c")), what=f"algebraic point {i}")


# ---------------------------------------------------------------- refusals
@pytest.mark.parametrize(
    "values, named",
    [
        ({"v.strokePA2": 0.1}, "v.strokePA2 = 0.1 must exceed v.strokePA1 = 0.1"),
        ({"v.strokeBT1": 0.0}, "v.strokeBT1 = 0 must be > 0"),
        ({f"v.openingAT{i}": 0.0 for i in range(1, 5)}, "v.openingAT1 ... v.openingAT4 is 0 at full travel"),
        # a notch that starts (opening > 0) only past full travel 1 - 0.45
        (
            {"v.overlapPB": 0.45, "v.openingPB1": 0.0, "v.strokePB1": 0.6, "v.strokePB2": 0.7, "v.strokePB3": 0.8},
            "v.openingPB1 ... v.openingPB4 is 0 at full travel 1 - v.overlapPB = 0.55",
        ),
    ],
)
def test_a_table_that_cannot_open_or_does_not_rise_is_refused_naming_it(values, named):
    m = CompiledModel(CIRCUIT)
    m.set_many(values)
    with pytest.raises(HydraulicsError, match=re.escape(named)):
        m.initialize()


def test_a_list_sets_the_numbered_parameters_as_the_scalars_would(tmp_path):
    """strokePA = [...] in the circuit file is strokePA1 ... strokePA4, each range-checked, a
    sourced value among them keeping its source; the FMU variables stay the numbered scalars."""
    listed = compile_circuit(CIRCUIT).table
    scalars = CIRCUIT.read_text()
    scalars = scalars.replace(
        "strokePA = [0.1, 0.3, 0.6, 0.9]", "strokePA1 = 0.1\nstrokePA2 = 0.3\nstrokePA3 = 0.6\nstrokePA4 = 0.9"
    )
    scalars = scalars.replace(
        'openingPA = [0.5, 2.0, 8.0, { value = 12.0, source = "notch drawing, mm2" }]',
        'openingPA1 = 0.5\nopeningPA2 = 2.0\nopeningPA3 = 8.0\nopeningPA4 = { value = 12.0, source = "notch drawing, mm2" }',
    )
    assert "strokePA = " not in scalars and "openingPA = " not in scalars
    (tmp_path / "scalars.toml").write_text(scalars)
    written = compile_circuit(tmp_path / "scalars.toml").table
    for name in [f"v.{k}PA{i}" for k in ("stroke", "opening") for i in range(1, 5)]:
        a, b = listed.variable(name), written.variable(name)
        assert (a.start, a.description) == (b.start, b.description), name
    assert "notch drawing" in listed.variable("v.openingPA4").description
    assert [listed.variable(f"v.strokePA{i}").start for i in range(1, 5)] == [0.1, 0.3, 0.6, 0.9]


@pytest.mark.parametrize(
    "old, new, message",
    [
        ("strokePA = [0.1, 0.3, 0.6, 0.9]", "strokePA = [-0.1, 0.3, 0.6, 0.9]", r"v\.strokePA1 = -0\.1"),
        (
            "strokePA = [0.1, 0.3, 0.6, 0.9]",
            "strokePA = [0.1, 0.3]",
            r"strokePA: .*a list of 2 values; allowed: exactly 4",
        ),
        (
            "strokePA = [0.1, 0.3, 0.6, 0.9]",
            "strokePA = [0.1, 0.3, 0.6, 0.9]\nstrokePA2 = 0.3",
            r"strokePA2: .*given twice",
        ),
        ("hysteresis = 0.01", "hysteresis = [0.01]", r"hysteresis: .*allowed: a number"),
        ("area = 1e-6", "area = [1e-6]", r"area: component 'drain_b': a list of 1 values; allowed: a number"),
    ],
)
def test_a_bad_list_or_table_value_in_the_circuit_file_is_refused_at_build(tmp_path, capsys, old, new, message):
    text = CIRCUIT.read_text()
    assert old in text
    (tmp_path / "bad.toml").write_text(text.replace(old, new, 1))
    with pytest.raises(CircuitError, match=message):
        compile_circuit(tmp_path / "bad.toml")
    assert fmu_build_main([str(tmp_path / "bad.toml"), "-o", str(tmp_path / "out")]) == 2
    assert re.search(message, capsys.readouterr().err)
    assert not (tmp_path / "out").exists()


# ---------------------------------------------------------------- the FMUs
@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    """The test circuit's FMI 2.0 and 3.0 FMUs, built once."""
    out = {}
    for version in ("2", "3"):
        folder = tmp_path_factory.mktemp(f"fmi{version}")
        assert fmu_build_main([str(CIRCUIT), "-o", str(folder), "--fmi-version", version]) == 0
        (out[version],) = folder.glob("*.fmu")
    return out


@pytest.mark.parametrize("version", ["2", "3"])
def test_fmu_validates_and_steps_as_the_binding(fmus, valve, version, capsys):
    """`fmu-build --validate` passes (the FMI schema, fmpy's checks, our layout rules), and the FMU
    in fmpy steps the spool and the flows as the binding does (the same C)."""
    assert fmu_build_main(["--validate", str(fmus[version])]) == 0
    assert "valid" in capsys.readouterr().out
    names = ["v.spool", "v.QA", "v.QT"]
    result = simulate_fmu(
        str(fmus[version]),
        fmi_type="CoSimulation",
        stop_time=0.04,
        output_interval=1e-3,
        start_values={"v.u": 6.0},
        output=names,
    )
    m = valve(**{"v.u": 6.0})
    for k in range(40):
        m.do_step(k * 1e-3, 1e-3)
    for n in names:
        assert result[n][-1] == pytest.approx(m.get(n), rel=1e-12, abs=1e-15), n
    assert result["v.spool"][-1] == pytest.approx(0.6 - HYST / 2, abs=0.02)  # near its commanded travel


def test_fmu_directional_derivatives_against_central_differences(fmus, valve, monkeypatch):
    """fmi2GetDirectionalDerivative of the FMI 2.0 FMU in Model Exchange (fmpy), against central
    differences of its own derivatives and outputs, with tests/test_fmu_directional_derivative.py's
    tolerance."""
    from test_fmu_directional_derivative import MEPoint, compare

    monkeypatch.setitem(tj.SCALE_BY_UNIT, "1/s", 1.0)
    me = MEPoint(fmus["2"])
    try:
        m, rng = valve(), np.random.default_rng(12)
        assert me.known_names == m.state_names + m.input_names  # the binding's order: its points apply
        for i in range(6):
            x, u = random_point(m, rng)
            compare(me, np.concatenate([x, u]), what=f"point {i}")
        assert not me.inst.errors()
    finally:
        me.inst.free()


def test_the_circuit_diagram_draws_it_as_a_directional_valve():
    """fmu-build --diagram: the valve43 symbol, its arrows' signs from v.spool (U > 0: oil in at P,
    out at A), the layout's A, B and T downstream."""
    from fmu_build.diagram import circuit_diagram

    valve43 = circuit_diagram(CIRCUIT.parent / "valve43.toml", use_dot=False)
    ours = circuit_diagram(CIRCUIT, use_dot=False)
    rules = {f["port"]: f for f in ours.flows if f["comp"] == "v"}
    reference = {f["port"]: f for f in valve43.flows if f["comp"] == "v"}
    for port in "PABT":
        assert rules[port]["kind"] == "spool" and rules[port]["var"] == "v.spool"
        assert rules[port]["sign"] == reference[port]["sign"]
    symbol = re.search(r'<rect x="-27" y="-9" width="18" height="18"', ours.svg)
    assert symbol, "the directional valve's three boxes"


def test_the_energy_books_keep_each_edge_apart(valve):
    """<valve>.energyDissipated<edge>: each edge's (p_i - p_j) Q from its own law, integrated by the
    doStep; at a held point their rates are the closed-form edges' dp Q, they sum to the valve's
    dissipation by its port flows, and each edge only dissipates."""
    m = valve()
    set_point(m, 0.6)
    p = {port: m.get(f"{NODE_OF[port]}.p") for port in "PABT"}
    h = 1e-6  # one short step: the pressures barely move, the rates are the point's
    m.do_step(0.0, h)
    edges = {e: m.get(f"v.energyDissipated{e}") for e in ("PA", "AT", "PB", "BT")}
    flows = edge_flows(0.6, p)
    for e, energy in edges.items():
        i, j = e
        assert energy >= 0.0
        assert energy == pytest.approx((p[i] - p[j]) * flows[e] * h, rel=1e-3, abs=1e-15), e
    assert sum(edges.values()) == pytest.approx(m.get("v.energyDissipated"), rel=1e-9)
    assert edges["PA"] > 0.0 and edges["BT"] > 0.0  # the open paths at U = 0.6
