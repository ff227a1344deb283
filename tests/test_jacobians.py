"""The analytic Jacobians of the circuits (circuit_linearize in hydraulics_c/circuit.c,
each component's <type>_jacobian beside its law) against central finite differences of
the same C laws through the binding: d(state derivatives, outputs)/d(states, inputs).

Finite differences. Each known k gets a step h_k = 1e-6 s_k, s_k the scale on which its
laws change (1 MPa for a pressure: the narrowest pressure feature of the laws is a 1 bar
opening window; 10 mm for a stroke: the end-stop zone; 5 mm/s for a stroke rate: the
Stribeck velocity; ...). The central difference D(h) has truncation error c h^2, so
D(h) - D(h/2) = 3/4 c h^2 and the error of D(h/2) is a third of that difference:
4 |D(h) - D(h/2)| bounds it with margin (Richardson). Rounding adds ~eps |f| / h. On top,
a relative 1e-6 where the law is smooth (what the analytic partials must meet) and a
floor of 1e-8 of the row's largest entry on the known's scale (an entry of that size
changes the unknown by less than 1e-8 of its typical change). The points stay away from
every kink of a law by far more than the step (the test checks that the two differences
agree, so a point too near a kink fails loudly instead of passing by a wide tolerance).

A node on singular perturbation has its pressure from a Newton solve, converged to
SOLVE_RELATIVE_TOLERANCE p_high (circuit.c): the difference of a rate through that root
carries a noise |d rate / d p_root| * ROOT_NOISE / h, which the tolerance adds, with
d rate / d p_root read off the same circuit with the node lumped. The rate slot of an
algebraic node (the root's time derivative S f) is checked too, with its curvature
(dS) f from the laws' second derivatives (circuit.c, root_curvature), and without that
noise allowance: the lumped rate's slope by its own pressure (beta/V times the flows'
slope) is no bound for the slot's, and a noisy root would show as unsettled differences
(the check fails loudly then); the roots' last Newton step is within the tolerance, and
the error after it far below.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cosim.machine.hydraulics import CompiledModel

ROOT = Path(__file__).resolve().parents[1]
ALL = ROOT / "tests" / "circuits" / "jacobian_all.toml"
JIB = ROOT / "models" / "jib_hydraulics.toml"
EXCAVATOR = ROOT / "models" / "excavator_hydraulics.toml"
EXCAVATOR_LS = ROOT / "models" / "excavator_ls_hydraulics.toml"
SERIES_SP = ROOT / "tests" / "circuits" / "series_sp.toml"  # the minimal one: two adjacent algebraic nodes

SCALE_BY_UNIT = {"Pa": 1e6, "m": 0.01, "m/s": 0.005, "rad": 1.0, "rad/s": 0.01, "V": 1.0, "1": 0.1, "m3/s": 1e-4}
REL_STEP = 1e-6
RTOL = 1e-6
ROW_FLOOR = 1e-8
ROOT_NOISE = 1e-4  # [Pa] 1e-12 p_high + 1e-9 with p_high <= 1e8 Pa
EPS = np.finfo(float).eps


def scales(m: CompiledModel, names) -> np.ndarray:
    return np.array([SCALE_BY_UNIT[m.table.variable(n).unit] for n in names])


def evaluate(m: CompiledModel, x: np.ndarray, u: np.ndarray, extra=()) -> np.ndarray:
    d = m.derivatives(x, u)
    return np.concatenate([d, m.get_many(m.output_names + list(extra))])


def central(m, z, nx, h, extra=()):
    cols = []
    for k in range(len(z)):
        zp, zm = z.copy(), z.copy()
        zp[k] += h[k]
        zm[k] -= h[k]
        cols.append((evaluate(m, zp[:nx], zp[nx:], extra) - evaluate(m, zm[:nx], zm[nx:], extra)) / (2.0 * h[k]))
    return np.array(cols).T


def check_point(m: CompiledModel, x, u, *, root_slopes=None, what="", extra=()):
    """Analytic Jacobian at (x, u) against the central differences; root_slopes: the
    partials of every unknown by the algebraic nodes' pressures (for the root noise);
    extra: further unknowns (components' local outputs) after the default ones."""
    unknowns, knowns = m.default_jacobian_names()
    unknowns = unknowns + list(extra)
    x, u = np.asarray(x, float), np.asarray(u, float)
    J = m.jacobian(unknowns, knowns, state=x, inputs=u).copy()
    s = scales(m, knowns)
    h = REL_STEP * s
    z = np.concatenate([x, u])
    f0 = evaluate(m, x, u, extra)
    D1 = central(m, z, len(x), h, extra)
    D2 = central(m, z, len(x), h / 2.0, extra)
    richardson = np.abs(D1 - D2)
    row_max = np.max(np.abs(J) * s, axis=1, keepdims=True)
    noise = 100.0 * EPS * np.abs(f0)[:, None] / (h / 2.0)
    if root_slopes is not None:
        noise = noise + np.abs(root_slopes).sum(axis=1, keepdims=True) * ROOT_NOISE / (h / 2.0)
    allowed = RTOL * np.abs(D2) + ROW_FLOOR * row_max / s + 4.0 * richardson + noise
    rows = list(range(len(unknowns)))
    bad = [
        (unknowns[i], knowns[k], J[i, k], D2[i, k], richardson[i, k])
        for i in rows
        for k in range(len(knowns))
        if not abs(J[i, k] - D2[i, k]) <= allowed[i, k]
    ]
    assert not bad, (
        f"{what}: analytic vs central difference (unknown, known, analytic, FD, |D(h)-D(h/2)|): "
        + "; ".join(f"{a} by {b}: {c:.6g} vs {d:.6g} ({e:.2g})" for a, b, c, d, e in bad[:8])
    )
    # the differences themselves must have converged: the point is not at a kink
    unsettled = richardson[rows] > 1e-3 * (np.abs(D2[rows]) + row_max[rows] / s) + noise[rows]
    assert not unsettled.any(), f"{what}: the point is too near a kink for central differences"
    return J


# ------------------------------------------------------------------ every component type (jacobian_all.toml)
ALL_NODES = ["s", "h", "a1", "b1", "a2", "b2", "a3", "b3", "l", "c"]
ALGEBRAIC = ("s", "a3", "b3")
TANK = 1e5


def all_point(rng, regime: str):
    """A point of jacobian_all.toml in one regime of the component laws: pressures (node
    order), spools and the LS pump's swash plate, inputs (pmp.speed, v1.u, cyl.x, cyl.v, v2.u,
    mot.angle, mot.speed, v3.u, lsp.speed, lsp.on)."""
    p = dict(zip(ALL_NODES, rng.uniform(5e5, 250e5, len(ALL_NODES))))
    spools = rng.uniform(-0.95, 0.95, 3)
    swash = rng.uniform(0.05, 0.95)
    u = {
        "pmp.speed": rng.uniform(50, 200),
        "v1.u": rng.uniform(-9.5, 9.5),
        "cyl.x": rng.uniform(0.02, 0.38),
        "cyl.v": rng.uniform(-0.2, 0.2),
        "v2.u": rng.uniform(-9.5, 9.5),
        "mot.angle": rng.uniform(-3, 3),
        "mot.speed": rng.uniform(-20, 20),
        "v3.u": rng.uniform(-9.5, 9.5),
        "lsp.speed": rng.uniform(50, 200),
        "lsp.on": rng.uniform(0.1, 0.9),
    }
    if regime == "check_valve":  # chk (s -> h): cracking 3 bar, open 4 bar above; shut just below
        p["h"] = rng.uniform(20e5, 200e5)
        p["s"] = p["h"] + rng.choice([rng.uniform(3.05e5, 6.95e5), rng.uniform(1e4, 2.9e5)])
    elif regime == "relief":  # rlf at h: cracking 150 bar, corner 2 bar
        p["h"] = 150e5 + rng.uniform(-6e5, 6e5)
    elif regime == "accumulator":  # acc at h: precharge 80 bar, corner 2 bar
        p["h"] = 80e5 + rng.uniform(-6e5, 6e5)
    elif regime == "end_stops":  # cyl within its 8 mm end-stop zones, rod moving either way
        pen = rng.uniform(2e-4, 7.5e-3)
        u["cyl.x"] = pen if rng.random() < 0.5 else 0.4 - pen
        u["cyl.v"] = rng.uniform(-0.05, 0.05)
    elif regime == "counterbalance":  # cbv metering: (p_l - p_v) + 4 (p_pilot - p_v) - 100 bar in (0, 50 bar)
        p["b1"] = rng.uniform(10e5, 40e5)
        p["a1"] = p["b1"] + rng.uniform(5e5, 20e5)
        p["l"] = p["b1"] + 100e5 + 50e5 * rng.uniform(0.05, 0.95) - 4.0 * (p["a1"] - p["b1"])
    elif regime == "counterbalance_check":  # cbv check path: p_v - p_l inside 1 bar + (0, 3 bar)
        p["a1"] = p["b1"] = rng.uniform(60e5, 120e5)
        p["l"] = p["b1"] - rng.uniform(1.1e5, 3.9e5)
    elif regime == "low_pressure":  # the entrained-air region of the oil (air + dissolution model)
        p = dict(zip(ALL_NODES, rng.uniform(0.3e5, 8e5, len(ALL_NODES))))
    elif regime == "ls_pump":  # lsp's LS command (p_ref + 20 bar - p_h) / 5 bar in (0.05, 0.2), p_ref its LS signal
        p["a1"] = rng.uniform(5e5, 150e5)  # its torque/power command stays above 0.2
        p_ref = u["lsp.on"] * p["a1"] + (1.0 - u["lsp.on"]) * TANK
        p["h"] = p_ref + 20e5 - 5e5 * rng.uniform(0.05, 0.2)
    elif regime == "ls_cutoff":  # lsp's cut-off (300 bar - p_h) / 5 bar in (0.05, 0.2), the LS signal above
        p["h"] = 300e5 - 5e5 * rng.uniform(0.05, 0.2)  # its torque command 2 pi 20 N m / (D p_h) > 0.2
        u["lsp.speed"] = rng.uniform(50, 100)
        p["a1"] = p["h"]
        u["lsp.on"] = 1.0
    elif regime == "shuttle":  # sh's ball inside its 5 bar window: p_a2 - p_l in (-2.5, 2.5) bar
        p["a2"] = p["l"] + rng.uniform(-2.4e5, 2.4e5)
    elif regime == "compensator":  # pc opening: (p_a3 - p_c - 2 bar) / 2 bar in (0.05, 0.95)
        p["a3"] = p["c"] + 2e5 + 2e5 * rng.uniform(0.05, 0.95)
    elif regime == "centre_and_stiction":  # spools about the centre, motor inside its friction tanh
        spools = rng.uniform(-0.4, 0.4, 3)
        u["mot.speed"] = rng.uniform(-0.04, 0.04)
        u["cyl.v"] = rng.uniform(-0.004, 0.004)
    x = np.array([p[n] for n in ALL_NODES] + list(spools) + [swash])
    return x, np.array(list(u.values()))


REGIMES = [
    "generic",
    "check_valve",
    "relief",
    "accumulator",
    "end_stops",
    "counterbalance",
    "counterbalance_check",
    "low_pressure",
    "centre_and_stiction",
    "ls_pump",
    "ls_cutoff",
    "shuttle",
    "compensator",
]


@pytest.fixture(scope="module")
def all_model():
    m = CompiledModel(ALL)
    m.initialize()
    assert m.input_names == [
        "pmp.speed",
        "v1.u",
        "cyl.x",
        "cyl.v",
        "v2.u",
        "mot.angle",
        "mot.speed",
        "v3.u",
        "lsp.speed",
        "lsp.on",
    ]
    assert m.state_names[: len(ALL_NODES)] == [f"{n}.p" for n in ALL_NODES]
    return m


def set_methods(m, nodes, method: int):
    for n in nodes:
        m.set(f"{n}.method", method)


@pytest.mark.parametrize("regime", REGIMES)
def test_every_component_lumped(all_model, regime):
    """All nodes lumped: each node's rate sees each of its components' partials directly."""
    rng = np.random.default_rng(REGIMES.index(regime))
    set_methods(all_model, ALGEBRAIC, 0)
    for i in range(12):
        x, u = all_point(rng, regime)
        check_point(all_model, x, u, what=f"{regime} point {i}")


def test_every_component_lumped_in_warm_oil(all_model):
    """At 80 C every leakage conductance is scaled by the viscosity law (oil.temperature): the
    partials carry the same factor."""
    rng = np.random.default_rng(77)
    set_methods(all_model, ALGEBRAIC, 0)
    all_model.set("oil.temperature", 353.15)
    try:
        for i in range(4):
            x, u = all_point(rng, "generic")
            check_point(all_model, x, u, what=f"warm oil point {i}")
    finally:
        all_model.set("oil.temperature", 313.15)


def root_slopes(m, x, u, nodes, extra=()):
    """d(unknown)/d(p_node) for the given nodes with them lumped, at their roots; 0 in the
    rows of their own rate slots (the module's docstring)."""
    _, knowns = m.default_jacobian_names()
    m.derivatives(x, u)
    roots = {n: m.node_pressure(f"{n}.p") for n in nodes}
    set_methods(m, nodes, 0)
    try:
        xl = x.copy()
        for n, r in roots.items():
            xl[m.state_names.index(f"{n}.p")] = r
        J = m.jacobian(m.default_jacobian_names()[0] + list(extra), knowns, state=xl, inputs=u)
        slopes = J[:, [knowns.index(f"{n}.p") for n in nodes]].copy()
        unknowns = m.default_jacobian_names()[0]
        slopes[[unknowns.index(f"der({n}.p)") for n in nodes]] = 0.0
        return slopes
    finally:
        set_methods(m, nodes, 1)


@pytest.mark.parametrize(
    "regime", ["generic", "check_valve", "relief", "low_pressure", "centre_and_stiction", "compensator"]
)
def test_every_component_algebraic_roots(all_model, regime):
    """s alone and (a3, b3) as one group on singular perturbation: the roots' sensitivities
    (implicit function theorem) reach the lumped rates, the outputs and the roots."""
    rng = np.random.default_rng(100 + REGIMES.index(regime))
    set_methods(all_model, ALGEBRAIC, 1)
    try:
        for i in range(8):
            x, u = all_point(rng, regime)
            slopes = root_slopes(all_model, x, u, ALGEBRAIC)
            check_point(all_model, x, u, root_slopes=slopes, what=f"{regime} point {i}")
    finally:
        set_methods(all_model, ALGEBRAIC, 0)


@pytest.mark.parametrize("regime", ["generic", "counterbalance", "counterbalance_check", "shuttle", "compensator"])
def test_algebraic_group_through_valves(all_model, regime):
    """l and c as one algebraic group (joined by the shuttle valve): the counterbalance valve,
    the shuttle valve and the compensator's pilot on the roots, their curvatures in the slots."""
    rng = np.random.default_rng(300 + REGIMES.index(regime))
    set_methods(all_model, ("l", "c"), 1)
    try:
        for i in range(6):
            x, u = all_point(rng, regime)
            slopes = root_slopes(all_model, x, u, ("l", "c"))
            check_point(all_model, x, u, root_slopes=slopes, what=f"l, c algebraic, {regime} point {i}")
    finally:
        set_methods(all_model, ("l", "c"), 0)


def test_jacobian_has_every_component_partial(all_model):
    """The test circuit exercises every law: each component's inputs and outputs have
    nonzero partials (a component whose jacobian wrote nothing would pass the FD check
    only where its law is flat)."""
    set_methods(all_model, ALGEBRAIC, 0)
    unknowns, knowns = all_model.default_jacobian_names()
    for unknown, known, regime in [
        ("cyl.F", "a1.p", "generic"),
        ("cyl.F", "cyl.v", "generic"),
        ("der(a1.p)", "cyl.x", "generic"),
        ("cyl.F", "cyl.x", "end_stops"),
        ("mot.T", "mot.speed", "centre_and_stiction"),
        ("der(a2.p)", "mot.speed", "generic"),
        ("der(s.p)", "pmp.speed", "generic"),
        ("der(v1.spool)", "v1.u", "generic"),
        ("der(a1.p)", "v1.spool", "generic"),
        ("der(l.p)", "a1.p", "counterbalance"),
        ("der(l.p)", "b1.p", "counterbalance_check"),
        ("der(h.p)", "s.p", "check_valve"),
        ("der(a3.p)", "b3.p", "generic"),
        ("h.beta", "h.p", "low_pressure"),
        ("der(lsp.swash)", "a1.p", "ls_pump"),
        ("der(lsp.swash)", "lsp.on", "ls_pump"),
        ("der(lsp.swash)", "h.p", "ls_cutoff"),
        ("der(h.p)", "lsp.swash", "generic"),
        ("der(h.p)", "lsp.speed", "generic"),
        ("der(c.p)", "l.p", "shuttle"),
        ("der(a2.p)", "l.p", "shuttle"),
        ("der(b2.p)", "c.p", "compensator"),
        ("der(b2.p)", "a3.p", "compensator"),
    ]:
        x, u = all_point(np.random.default_rng(7), regime)
        J = all_model.jacobian(unknowns + ["h.beta"], knowns, state=x, inputs=u)
        assert J[(unknowns + ["h.beta"]).index(unknown), knowns.index(known)] != 0.0, (unknown, known, regime)


# ------------------------------------------------------------------ the machines' circuits
def machine_point(m, rng):
    x = m.state.copy()
    for i, name in enumerate(m.state_names):
        if name.endswith(".spool"):
            x[i] = rng.uniform(-0.95, 0.95)
        elif name.endswith(".swash"):
            x[i] = rng.uniform(0.05, 0.95)
        else:
            x[i] = rng.uniform(3e5, 200e5)
    u = np.empty(len(m.input_names))
    for k, name in enumerate(m.input_names):
        unit = m.table.variable(name).unit
        stroke = m.get(name.replace(".x", ".stroke")) if unit == "m" else None
        if unit == "1":  # the LS pump's on/unloaded blend
            u[k] = rng.uniform(0.1, 0.9)
            continue
        u[k] = {
            "V": rng.uniform(-9.5, 9.5),
            "m": rng.uniform(0.01, 0.99) * (stroke or 1.0),
            "m/s": rng.uniform(-0.2, 0.2),
            "rad": rng.uniform(-3, 3),
            "rad/s": rng.uniform(-1, 1),
        }[unit]
    return x, u


@pytest.mark.parametrize(
    "path", [JIB, EXCAVATOR, EXCAVATOR_LS, SERIES_SP], ids=["jib", "excavator", "excavator_ls", "series_sp"]
)
def test_machine_circuits(path):
    m = CompiledModel(path)
    m.initialize()
    algebraic = [n[:-2] for n in m.state_names if n.endswith(".p") and m.get(f"{n[:-2]}.method") == 1]
    assert algebraic, "the machines' circuits have a node on singular perturbation"
    rng = np.random.default_rng(3)
    for i in range(10):
        x, u = machine_point(m, rng)
        slopes = root_slopes(m, x, u, algebraic)
        check_point(m, x, u, root_slopes=slopes, what=f"{path.stem} point {i}")
    # and all lumped: every rate row, the algebraic nodes' too
    for n in algebraic:
        m.set(f"{n}.method", 0)
    for i in range(6):
        x, u = machine_point(m, rng)
        check_point(m, x, u, what=f"{path.stem} lumped point {i}")


def test_singular_perturbation_root_from_any_warm_start(all_model):
    """The pump-fed node s with the check valve opening above it (a kink of its balance
    inside the bracket): from every warm start its root is the one where the node,
    lumped, has no net inflow (the Newton solve must not cycle across the kink)."""
    rng = np.random.default_rng(23)
    i_s = all_model.state_names.index("s.p")
    try:
        for _ in range(6):
            x, u = all_point(rng, "relief")
            roots = []
            for guess in np.linspace(2e5, 250e5, 9):
                set_methods(all_model, ["s"], 1)
                x[i_s] = guess
                all_model.derivatives(x, u)
                roots.append(all_model.node_pressure("s.p"))
            assert max(roots) - min(roots) <= 1e-9 * max(roots), roots
            set_methods(all_model, ["s"], 0)
            x[i_s] = roots[0]
            rate = all_model.derivatives(x, u)[i_s]
            x[i_s] = roots[0] + 10.0  # the rate's change over 10 Pa bounds what a root error gives
            assert abs(rate) <= abs(all_model.derivatives(x, u)[i_s] - rate), rate
    finally:
        set_methods(all_model, ALGEBRAIC, 0)


def test_matrix_columns_equal_dense_directional_derivatives(all_model):
    """circuit_jacobian_matrix (unit seeds, skipping what a seed does not reach) against
    model_directional_derivative along random dense seeds (every component seeded):
    J s for each s, with singular-perturbation groups."""
    rng = np.random.default_rng(31)
    unknowns, knowns = all_model.default_jacobian_names()
    set_methods(all_model, ALGEBRAIC, 1)
    try:
        for regime in ("generic", "check_valve", "low_pressure"):
            x, u = all_point(rng, regime)
            J = all_model.jacobian(state=x, inputs=u).copy()
            for _ in range(3):
                seed = rng.normal(size=len(knowns)) * scales(all_model, knowns)
                along = all_model.directional_derivative(unknowns, knowns, seed)
                bound = np.abs(J) @ np.abs(seed)
                assert np.all(np.abs(along - J @ seed) <= 1e-12 * bound + 1e-300), regime
    finally:
        set_methods(all_model, ALGEBRAIC, 0)


def held_slots(m) -> set[str]:
    """The derivative names of m's algebraic (singular-perturbation) slots."""
    return {d.name for (s, d) in m.table.states if s.name.endswith(".p") and m.get(s.name[:-2] + ".method") > 0.5}


@pytest.mark.parametrize("algebraic", [False, True], ids=["lumped", "singular_perturbation"])
def test_assembled_jacobian_equals_one_pass_per_known(all_model, algebraic):
    """circuit_jacobian_assembled (every seed of a block through each component's partials at
    once) against circuit_jacobian_matrix (one circuit_linearization_apply per known): the same
    Jacobian to rounding over every rate but the algebraic slots' and every output, locals
    included, in every regime; more knowns than one block holds. With an algebraic slot's rate
    among the unknowns it takes the per-known way, bit for bit."""
    rng = np.random.default_rng(57)
    unknowns, knowns = all_model.default_jacobian_names()
    set_methods(all_model, ALGEBRAIC, 1 if algebraic else 0)
    try:
        rows = [u for u in unknowns if u not in held_slots(all_model)]
        assert len(rows) < len(unknowns) if algebraic else len(rows) == len(unknowns)
        knowns_shuffled = list(rng.permutation(knowns))  # columns in any order, states and inputs mixed
        for regime in REGIMES:
            x, u = all_point(rng, regime)
            one = all_model.jacobian(rows, knowns_shuffled, state=x, inputs=u).copy()
            block = all_model.jacobian(rows, knowns_shuffled, state=x, inputs=u, assembled=True).copy()
            scale = np.abs(one).max(axis=1, keepdims=True) + 1e-300
            assert np.all(np.abs(block - one) <= 1e-12 * scale), (
                regime,
                np.argwhere(np.abs(block - one) > 1e-12 * scale),
            )
            assert np.count_nonzero(one) > 2 * len(rows)  # not a comparison of zeros
        if algebraic:
            x, u = all_point(rng, "generic")
            one = all_model.jacobian(unknowns, knowns, state=x, inputs=u).copy()
            np.testing.assert_array_equal(all_model.jacobian(unknowns, knowns, state=x, inputs=u, assembled=True), one)
        # a books' local (accounting, no law of its own) takes the per-known way too: the same, defined 0s
        books = [v.name for v in all_model.table.variables if v.name.startswith(("oil.inVolume", "energy.work"))]
        assert len(books) == 2
        x, u = all_point(rng, "generic")
        one = all_model.jacobian(rows[:3] + books, knowns, state=x, inputs=u).copy()
        np.testing.assert_array_equal(
            all_model.jacobian(rows[:3] + books, knowns, state=x, inputs=u, assembled=True), one
        )
        np.testing.assert_array_equal(one[3:], 0.0)
    finally:
        set_methods(all_model, ALGEBRAIC, 0)


def bank_circuit(n: int) -> str:
    """A pump and relief on a singular-perturbation gallery feeding n valve-cylinder drives."""
    text = [
        '[circuit]\nname = "bank"\nidentifier = "bank"\ndescription = "n drives on one gallery"\n',
        '[[nodes]]\nname = "supply"\nV = 1e-6\nmethod = "singular_perturbation"\nhose = false\n',
        '[[components]]\nname = "pump"\ntype = "pressure_source"\nports = { P = "supply" }\np = 2e7\n'
        "throttleCoefficient = 1e-5\n",
        '[[components]]\nname = "relief"\ntype = "relief_valve"\nports = { A = "supply", B = "tank" }\n'
        "crackingPressure = 2.1e7\nconductance = 3.3e-10\n",
    ]
    for k in range(n):
        text.append(f'[[nodes]]\nname = "a{k}"\nV = 1e-4\n\n[[nodes]]\nname = "b{k}"\nV = 1e-4\n')
        text.append(
            f'[[components]]\nname = "v{k}"\ntype = "valve43"\nports = {{ P = "supply", A = "a{k}", B = "b{k}", '
            f'T = "tank" }}\nflowCoefficient = 2.5e-7\ntimeConstant = 0.05\n'
        )
        text.append(
            f'[[components]]\nname = "c{k}"\ntype = "cylinder"\nports = {{ A = "a{k}", B = "b{k}" }}\n'
            "areaA = 0.0123\nareaB = 0.0084\nstroke = 0.5\nx = 0.25\n"
        )
    return "\n".join(text)


def test_assembled_jacobian_over_several_blocks_of_knowns(tmp_path):
    """More knowns than one block of circuit_linearization_block (circuit.h CIRCUIT_BLOCK_COLUMNS):
    a gallery (singular perturbation) feeding twelve drives, every later block seeing the
    gallery's root through its own seeds; against one pass per known at moving states."""
    n = 12
    path = tmp_path / "bank.toml"
    path.write_text(bank_circuit(n))
    m = CompiledModel(path)
    m.initialize()
    unknowns, knowns = m.default_jacobian_names()
    assert len(knowns) > 2 * 32  # three blocks
    rows = [u for u in unknowns if u not in held_slots(m)]
    assert len(rows) == len(unknowns) - 1
    rng = np.random.default_rng(8)
    for _ in range(4):
        x = np.concatenate([[rng.uniform(150e5, 190e5)], rng.uniform(5e5, 150e5, 2 * n), rng.uniform(-0.9, 0.9, n)])
        ranges = {"u": (-9.0, 9.0), "x": (0.05, 0.45), "v": (-0.1, 0.1)}  # spool command, stroke, rate
        u = np.array([rng.uniform(*ranges[name.split(".")[1]]) for name in m.input_names])
        assert m.state_names[0] == "supply.p" and len(x) == len(m.state_names)
        one = m.jacobian(rows, knowns, state=x, inputs=u).copy()
        block = m.jacobian(rows, knowns, state=x, inputs=u, assembled=True).copy()
        scale = np.abs(one).max(axis=1, keepdims=True) + 1e-300
        assert np.all(np.abs(block - one) <= 1e-12 * scale)
        assert np.count_nonzero(one[:, 64:]) > 0  # the last block is not all zeros


@pytest.mark.parametrize("oil_model", [0, 1, 2, 3], ids=["constant", "merritt", "polytropic_air", "air_dissolution"])
def test_every_oil_model(all_model, oil_model):
    """d beta / dp of each oil model (and the hose share) in the node rates: across the
    pressure range and in the entrained-air region at low pressure."""
    rng = np.random.default_rng(200 + oil_model)
    set_methods(all_model, ALGEBRAIC, 0)
    before = all_model.get("oil.model")
    all_model.set("oil.model", oil_model)
    try:
        for regime in ("generic", "low_pressure", "low_pressure"):
            x, u = all_point(rng, regime)
            check_point(all_model, x, u, what=f"oil model {oil_model}, {regime}")
    finally:
        all_model.set("oil.model", before)


# ------------------------------------------------------------------ pressure and flow control valves (valves.toml)
VALVES = ROOT / "tests" / "circuits" / "valves.toml"
VALVE_NODES = ["rP", "rA", "rT", "fA", "fB", "gP", "gA", "gT", "sP", "sA", "sX", "sY", "cA", "cB", "cX"]
VALVE_OUTPUTS = [
    "prv.Q",
    "prv.reliefFlow",
    "prv.opening",
    "fcv.Q",
    "fcv.meteringDrop",
    "fc3.Q",
    "fc3.bypassFlow",
    "fc3.opening",
    "seq.Q",
    "seq.opening",
    "poc.Q",
    "poc.opening",
    "poc.pilotOpening",
]
# the 2-way flow-control valve's metering share r = K_c^2 / (a_m^2 + K_c^2) (its table), valves.toml's values
FCV_AM = 0.7 * 7e-6 * np.sqrt(2.0 / 870.0)
FCV_SHARE = 4e-7**2 / (FCV_AM**2 + 4e-7**2)


def valves_point(rng, regime: str) -> np.ndarray:
    """Node pressures of valves.toml (node order) in one regime of the valve laws: inside a band
    at 5-95 % of its width (so its edges, kinks of the curvature, are far from the step)."""
    p = dict(zip(VALVE_NODES, rng.uniform(5e5, 250e5, len(VALVE_NODES))))
    inside = rng.uniform(0.05, 0.95)
    if regime == "reducing":  # prv reducing edge: (50 bar - (p_A - p_T)) / 5 bar in (0, 1)
        p["rA"] = p["rT"] + 50e5 - 5e5 * inside
    elif regime == "relieving":  # prv relieving edge: (p_A - p_T - 52 bar) / 5 bar in (0, 1)
        p["rA"] = p["rT"] + 52e5 + 5e5 * inside
    elif regime == "flow_corner":  # fcv's compensator corner: r dp - 5 bar within +/- 0.5 bar
        p["fA"] = p["fB"] + (5e5 + 1e5 * (inside - 0.5)) / FCV_SHARE
    elif regime == "flow_laminar":  # fcv metering drop below the laminar blend's 2 bar, both ways
        p["fA"] = p["fB"] + rng.choice([-1.0, 1.0]) * 1.9e5 * inside / FCV_SHARE
    elif regime == "bypass":  # fc3 bypass: (p_P - p_A - 5 bar) / 2 bar in (0, 1)
        p["gP"] = p["gA"] + 5e5 + 2e5 * inside
    elif regime == "sequence":  # seq spool: (p_X - p_Y - 60 bar) / 5 bar in (0, 1)
        p["sX"] = p["sY"] + 60e5 + 5e5 * inside
        p["sP"] = p["sA"] + rng.uniform(-30e5, 30e5)
    elif regime == "sequence_check":  # seq reverse check: (p_A - p_P - 0.5 bar) / 2 bar in (0, 1)
        p["sA"] = p["sP"] + 0.5e5 + 2e5 * inside
        p["sX"] = p["sY"] + 60e5 + 5e5 * rng.uniform(0.05, 0.95)  # with the spool moving too
    elif regime == "pilot_check":  # poc check: (p_A - p_B - 1.5 bar) / 3 bar in (0, 1)
        p["cA"] = p["cB"] + 1.5e5 + 3e5 * inside
    elif regime == "pilot":  # poc pilot: (3 (p_X - p_A) + p_A - p_B - 1.5 bar) / 3 bar in (0, 1), load on B
        p["cB"] = p["cA"] + rng.uniform(10e5, 150e5)
        p["cX"] = p["cA"] + (p["cB"] - p["cA"] + 1.5e5 + 3e5 * inside) / 3.0
    return np.array([p[n] for n in VALVE_NODES])


VALVE_REGIMES = [
    "generic",
    "reducing",
    "relieving",
    "flow_corner",
    "flow_laminar",
    "bypass",
    "sequence",
    "sequence_check",
    "pilot_check",
    "pilot",
]


@pytest.fixture(scope="module")
def valves_model():
    m = CompiledModel(VALVES)
    m.initialize()
    assert m.state_names == [f"{n}.p" for n in VALVE_NODES] and m.input_names == []
    return m


@pytest.mark.parametrize("regime", VALVE_REGIMES)
def test_control_valves_lumped(valves_model, regime):
    """Every node lumped: the node rates and the valves' outputs (flows, openings) by every port
    pressure, in each band of their laws."""
    rng = np.random.default_rng(400 + VALVE_REGIMES.index(regime))
    set_methods(valves_model, ["rA", "gP"], 0)
    for i in range(8):
        x = valves_point(rng, regime)
        check_point(valves_model, x, [], what=f"valves {regime} point {i}", extra=VALVE_OUTPUTS)


@pytest.mark.parametrize("regime", ["reducing", "relieving", "bypass"])
def test_control_valves_algebraic_roots(valves_model, regime):
    """The reducing valve's outlet (between its two edges) and the 3-way flow-control valve's
    inlet (between metering orifice and bypass) on singular perturbation: the roots'
    sensitivities and, in their rate slots, the curvature of the valve laws."""
    rng = np.random.default_rng(500 + VALVE_REGIMES.index(regime))
    nodes = ["rA", "gP"]
    set_methods(valves_model, nodes, 1)
    try:
        for i in range(6):
            x = valves_point(rng, regime)
            x[VALVE_NODES.index("rP")] = x[VALVE_NODES.index("rT")] + rng.uniform(60e5, 200e5)
            x[VALVE_NODES.index("gA")] = x[VALVE_NODES.index("gT")] + rng.uniform(10e5, 100e5)
            slopes = root_slopes(valves_model, x, [], nodes, extra=VALVE_OUTPUTS)
            check_point(
                valves_model,
                x,
                [],
                root_slopes=slopes,
                what=f"valves algebraic {regime} point {i}",
                extra=VALVE_OUTPUTS,
            )
    finally:
        set_methods(valves_model, nodes, 0)


def test_control_valves_have_every_partial(valves_model):
    """Each valve law reaches the Jacobian through every port it reads (a jacobian that wrote
    nothing would pass the differences only where the law is flat)."""
    unknowns = valves_model.default_jacobian_names()[0] + VALVE_OUTPUTS
    knowns = valves_model.default_jacobian_names()[1]
    for unknown, known, regime in [
        ("der(rA.p)", "rP.p", "reducing"),
        ("prv.opening", "rT.p", "reducing"),
        ("prv.reliefFlow", "rA.p", "relieving"),
        ("fcv.Q", "fB.p", "flow_corner"),
        ("fc3.bypassFlow", "gA.p", "bypass"),
        ("der(gT.p)", "gP.p", "bypass"),
        ("seq.Q", "sX.p", "sequence"),
        ("der(sA.p)", "sY.p", "sequence"),
        ("seq.Q", "sP.p", "sequence_check"),
        ("poc.Q", "cA.p", "pilot_check"),
        ("der(cA.p)", "cX.p", "pilot"),
    ]:
        x = valves_point(np.random.default_rng(9), regime)
        J = valves_model.jacobian(unknowns, knowns, state=x, inputs=[])
        assert J[unknowns.index(unknown), knowns.index(known)] != 0.0, (unknown, known, regime)
