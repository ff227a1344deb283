"""The circuit runtime (hydraulics_c/circuit.c) and compiler (fmu_build/circuit.py), checked
from outside: the flow balance at every algebraic node, two adjacent singular-perturbation
nodes against the closed form of restrictions in series and against the lumped solution as
their volumes shrink, the FMI validators on every shipped circuit, and the compiler's
refusals of broken circuit files (tests/circuits/invalid/), each naming what is wrong.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from binding_support import binding_factory
from scipy.integrate import solve_ivp

from cosim.machine.hydraulics import CompiledModel, JibHydraulics
from fmu_build.build import registered_models
from fmu_build.circuit import CircuitError, compile_circuit
from fmu_build.validate import validate_fmu

CIRCUITS = Path(__file__).parent / "circuits"
MODELS = Path(__file__).parent.parent / "models"
BETA = 1.6e9
RHO = 870.0
BALANCE = 1e-9  # |sum Q| at an algebraic node, relative to the flow scale


def set_state(m: CompiledModel, **values: float) -> None:
    """Set states by public name (node pressures '<node>.p' as 'node', others verbatim)."""
    x = m.state
    for name, value in values.items():
        key = name if name in m.state_names else f"{name}.p"
        x[m.state_names.index(key)] = value
    m.state = x


def assert_balanced(flows: dict[str, float], scale: float, where: str) -> None:
    total = sum(flows.values())
    assert abs(total) <= BALANCE * scale, f"{where}: sum Q = {total:.3e} m3/s, flows {flows}, scale {scale:.3e}"


# ---------------------------------------------------------------- node balance: the jib's supply
@pytest.fixture(scope="module")
def jib():
    JibHydraulics()  # compile once
    return JibHydraulics


def jib_supply_flows(m) -> dict[str, float]:
    """Flows INTO the supply node. The jib exposes QA/QB of its valves, not QP: with no
    leakage and the closed centre, the P edge carries QA when the spool is > 0 (P->A) and
    QB when < 0 (P->B), nothing at 0."""
    flows = {"pump.Q": m.get("pump.Q"), "relief.Q": -m.get("relief.Q")}
    for valve in ("lift", "tilt"):
        U = m.get(f"{valve}.spool")
        qp = m.get(f"{valve}.QA") if U > 0 else (m.get(f"{valve}.QB") if U < 0 else 0.0)
        flows[f"{valve} P"] = -qp
    return flows


@pytest.mark.parametrize(
    "lift_U, tilt_U, pA, pB, values",
    [
        (0.6, -0.4, 30e5, 10e5, {}),  # both valves draw from the supply
        (1.0, 1.0, 1e5, 1e5, {}),  # both fully open into empty chambers: the supply sags
        (0.3, 0.0, 150e5, 150e5, {}),  # a loaded chamber drives oil back, the throttle returns it
        (1.0, 0.0, 250e5, 150e5, {"supply.throttleCoefficient": 1e-8}),  # ... more than it returns: relief
        (-0.05, 0.02, 60e5, 75e5, {}),  # nearly centred spools
        (0.0, 0.0, 40e5, 1e5, {}),  # all closed
    ],
)
def test_jib_supply_flow_balance(jib, lift_U, tilt_U, pA, pB, values):
    m = jib()
    m.set_many(values)
    m.initialize()
    set_state(
        m, **{"lift.spool": lift_U, "tilt.spool": tilt_U, "lift.pA": pA, "lift.pB": pB, "tilt.pA": pB, "tilt.pB": pA}
    )
    m.set("lift.u", 10 * lift_U)
    m.set("tilt.u", 10 * tilt_U)
    m.evaluate()
    flows = jib_supply_flows(m)
    scale = max(max(abs(q) for q in flows.values()), m.get("supply.throttleCoefficient") * math.sqrt(m.get("pump.p")))
    assert_balanced(flows, scale, "jib supply")
    if values:  # the supply rises past the relief's cracking pressure
        assert m.get("relief.Q") > 1e-3 * scale


def test_jib_supply_flow_balance_along_a_run(jib):
    m = jib()
    m.initialize()
    h = 1e-3
    for k in range(300):
        t = k * h
        m.set("lift.u", 10 * math.sin(8 * t))
        m.set("tilt.u", -7 * math.sin(5 * t))
        m.set("lift.v", 0.05 * math.cos(8 * t))
        m.set("lift.x", 0.25 + 0.05 / 8 * math.sin(8 * t))
        m.do_step(t, h)
        if k % 10 == 9:
            m.evaluate()  # outputs at the stored states (the step's end)
            flows = jib_supply_flows(m)
            scale = m.get("supply.throttleCoefficient") * math.sqrt(m.get("pump.p"))
            assert_balanced(flows, scale, f"jib supply at t = {t + h:.3f} s")


# ---------------------------------------------------------------- node balance: the excavator's algebraic group
def excavator_balances(m) -> tuple[dict, dict]:
    supply = {"pump.Q": m.get("pump.Q"), "relief.Q": -m.get("relief.Q"), "acc_orifice.Q": -m.get("acc_orifice.Q")}
    for valve in ("boom_valve", "arm_valve", "bucket_valve", "slew_valve"):
        supply[f"{valve}.QP"] = -m.get(f"{valve}.QP")
    boom_line = {"boom_valve.QA": m.get("boom_valve.QA"), "boom_cbv.Q": -m.get("boom_cbv.Q")}
    return supply, boom_line


@pytest.fixture(scope="module")
def excavator():
    CompiledModel(MODELS / "excavator_hydraulics.toml")
    return lambda: CompiledModel(MODELS / "excavator_hydraulics.toml")


@pytest.mark.parametrize(
    "spools, pressures",
    [
        ({}, {}),  # everything centred
        ({"boom_valve": 0.7, "arm_valve": -0.5}, {"boom_A": 60e5, "arm_A": 80e5}),  # lifting the boom
        ({"boom_valve": -0.6, "bucket_valve": 1.0}, {"boom_A": 90e5, "boom_B": 40e5}),  # lowering on the pilot
        ({"slew_valve": 0.4, "boom_valve": 0.03}, {"slew_A": 120e5, "acc": 170e5}),
    ],
)
def test_excavator_two_node_group_flow_balance(excavator, spools, pressures):
    m = excavator()
    m.initialize()
    set_state(m, **{f"{v}.spool": U for v, U in spools.items()}, **pressures)
    for v, U in spools.items():
        m.set(f"{v}.u", 10 * U)
    m.evaluate()
    supply, boom_line = excavator_balances(m)
    scale = max(
        [abs(q) for q in (*supply.values(), *boom_line.values())]
        + [m.get("pump.throttleCoefficient") * math.sqrt(m.get("pump.p"))]
    )
    assert_balanced(supply, scale, "excavator supply")
    assert_balanced(boom_line, scale, "excavator boom_VA")


def test_excavator_group_newton_stops_within_its_tolerance_of_the_next_iterate(excavator):
    """The group's Newton stops where the contraction of its last two whole steps bounds the error
    left (hydraulics_c/circuit.c solve_group): the next Newton iterate from the root taken moves it
    by no more than the solver's tolerance (1e-12 of the bracket top), and a warm start a millibar off
    the root is done in two iterations (quadratic convergence, no third residual to confirm it).
    Its algebraic slots hold the values the test sets (evaluate leaves the state as it is): each
    evaluation warm-starts from them."""
    m = excavator()
    m.initialize()
    spools = {"boom_valve": 0.7, "arm_valve": -0.5}
    set_state(m, **{f"{v}.spool": U for v, U in spools.items()}, boom_A=60e5, arm_A=80e5)
    for v, U in spools.items():
        m.set(f"{v}.u", 10 * U)
    nodes = ("supply", "boom_VA")
    tolerance = 1e-12 * 400e5 + 1e-9  # Pa: the bracket's top is at most the relief's 400 bar here
    m.evaluate()  # from the bracket's middle
    root = {n: m.node_pressure(f"{n}.p") for n in nodes}
    set_state(m, **{n: root[n] + 100.0 for n in nodes})  # a warm start a millibar off
    m.evaluate()
    assert max(m.get(f"{n}.iterations") for n in nodes) <= 2
    again = {n: m.node_pressure(f"{n}.p") for n in nodes}
    for n in nodes:
        assert again[n] == pytest.approx(root[n], abs=tolerance)
    set_state(m, **again)
    m.evaluate()  # the next iterate from the root taken
    assert m.get("supply.iterations") == 1
    for n in nodes:
        assert abs(m.node_pressure(f"{n}.p") - again[n]) <= tolerance


# ---------------------------------------------------------------- two adjacent singular-perturbation nodes
@pytest.fixture(scope="module")
def series():
    return binding_factory(CIRCUITS / "series_sp.toml")


A_S = 1e-7
A_1 = 0.7 * 1e-6 * math.sqrt(2 / RHO)
A_2 = 0.6 * 1.5e-6 * math.sqrt(2 / RHO)
A_EFF = (A_S**-2 + A_1**-2 + A_2**-2) ** -0.5
P_S, V_C = 100e5, 1e-2


def series_closed_form(p_c: float) -> tuple[float, float, float]:
    """(Q, p1, p2) of three turbulent restrictions in series from the source to c."""
    Q = A_EFF * math.sqrt(P_S - p_c)
    return Q, P_S - (Q / A_S) ** 2, p_c + (Q / A_2) ** 2


def c_closed_form(t):
    """dDelta/dt = -k sqrt(Delta), Delta = p_s - p_c, k = beta/V_c a_eff."""
    k = BETA / V_C * A_EFF
    return P_S - (math.sqrt(P_S - 1e5) - k * np.asarray(t) / 2) ** 2


@pytest.mark.parametrize("p_c", [1e5, 30e5, 80e5, 99e5])
def test_two_adjacent_algebraic_nodes_have_the_series_closed_form(series, p_c):
    m = series()
    set_state(m, c=p_c)
    m.evaluate()
    Q, p1, p2 = series_closed_form(p_c)
    assert m.node_pressure("n1.p") == pytest.approx(p1, rel=1e-10)
    assert m.node_pressure("n2.p") == pytest.approx(p2, rel=1e-10)
    assert m.get("o2.Q") == pytest.approx(Q, rel=1e-10)
    assert_balanced({"src": m.get("src.Q"), "o1": -m.get("o1.Q")}, Q, "n1")
    assert_balanced({"o1": m.get("o1.Q"), "o2": -m.get("o2.Q")}, Q, "n2")
    assert m.get("der(c.p)") == pytest.approx(BETA / V_C * Q, rel=1e-10)


def test_two_adjacent_algebraic_nodes_co_simulated_follow_the_closed_form(series):
    m = series()
    h, n = 0.01, 100
    t = np.arange(n + 1) * h
    p_c, p_1 = [m.get("c.p")], [m.get("n1.p")]
    for k in range(n):
        m.do_step(k * h, h)
        p_c.append(m.get("c.p"))
        p_1.append(m.get("n1.p"))  # Co-Simulation: the slot holds the root at the step's end
    np.testing.assert_allclose(p_c, c_closed_form(t), rtol=1e-9)
    np.testing.assert_allclose(p_1[1:], [series_closed_form(p)[1] for p in p_c[1:]], rtol=1e-10)


def lumped_run(m: CompiledModel, t_eval: np.ndarray) -> np.ndarray:
    """The circuit with n1, n2 lumped, integrated by an implicit solver (their modes are
    stiff) through the binding's derivatives, from the algebraic solution at t = 0."""
    _, p1, p2 = series_closed_form(1e5)
    x0 = m.state
    x0[m.state_names.index("n1.p")], x0[m.state_names.index("n2.p")] = p1, p2
    sol = solve_ivp(
        lambda _, x: m.derivatives(x, []), (0, t_eval[-1]), x0, t_eval=t_eval, method="Radau", rtol=1e-10, atol=1e-2
    )
    assert sol.success
    return sol.y


def test_lumped_solution_tends_to_the_algebraic_one_as_the_volumes_shrink(series):
    t = np.linspace(0, 1.0, 41)
    p_c_ref = c_closed_form(t)
    p_1_ref = np.array([series_closed_form(p)[1] for p in p_c_ref])
    errors = []
    for V in (1e-5, 1e-6, 1e-7):
        m = series(**{"n1.method": 0, "n2.method": 0, "n1.V": V, "n2.V": V})
        y = lumped_run(m, t)
        c, n1 = y[m.state_names.index("c.p")], y[m.state_names.index("n1.p")]
        errors.append(max(np.max(np.abs(c - p_c_ref)), np.max(np.abs(n1 - p_1_ref))))
    # the outer correction is O(V/beta): each decade of volume takes a decade off the error
    assert errors[0] > 8 * errors[1] > 64 * errors[2], errors
    assert errors[-1] < 5e-6 * P_S, errors


# ---------------------------------------------------------------- FMI validators on every shipped circuit
SHIPPED = sorted(registered_models())


def test_every_circuit_in_models_is_registered():
    circuit_files = sorted(p.resolve() for p in MODELS.glob("*.toml") if "[circuit]" in p.read_text())
    assert sorted(p.resolve() for p in registered_models().values()) == circuit_files


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_circuit_fmu_passes_the_validators(build_fmu_factory, name):
    fmu = build_fmu_factory(name)
    assert validate_fmu(fmu) == []


# ---------------------------------------------------------------- the compiler's refusals
INVALID = CIRCUITS / "invalid"
REFUSALS = {  # file -> what the message must name
    "unknown_type": ("component 'dcv'", "'valve44'", "valve43"),
    "unknown_parameter": ("component 'throttle'", "'aera'", "did you mean area"),
    "unconnected_port": ("component 'throttle'", "port B", "unconnected"),
    "unknown_node": ("component 'throttle'", "port B", "'nowhere'"),
    "pilot_only_node": ("node 'sensed'", "nothing can fill or drain it", "pilot ports of cbv"),
    "lumped_no_volume": ("node 'gallery'", "needs a volume", "singular_perturbation"),
    "no_pressure_path": ("node(s) line", "no pressure-dependent path"),
    "duplicate_name": ("component 'a'", "duplicate name"),
    "duplicate_node": ("node 'a'", "duplicate node name"),
    "accumulator_on_sp": ("node 'supply'", "acc stores oil", "singular_perturbation"),
}


@pytest.mark.parametrize("case", sorted(REFUSALS))
def test_compiler_refuses_a_broken_circuit_naming_what_is_wrong(case):
    path = INVALID / f"{case}.toml"
    with pytest.raises(CircuitError) as refused:
        compile_circuit(path)
    message = str(refused.value)
    assert str(path) in message
    for part in REFUSALS[case]:
        assert part in message, f"{case}: {part!r} not in {message!r}"


def test_every_invalid_circuit_has_a_refusal_test():
    assert {p.stem for p in INVALID.glob("*.toml")} == set(REFUSALS)
