"""ModelStructure dependencies of the circuit FMUs (fmu_build/dependencies.py): generated from the
circuit topology, checked here against what the C computes.

- At random states, every nonzero of the analytic Jacobian (the binding's
  circuit_jacobian_matrix, the same C as fmi2GetDirectionalDerivative) and every nonzero
  central difference of the derivatives and outputs lies inside the declared dependencies, for
  the node methods the circuit is built with and with its singular-perturbation nodes switched
  to lumped (what the dependencies promise to cover). A known an unknown does not depend on
  changes nothing of it, bit for bit, so a difference that is not exactly 0 is a dependency.
- The excavator's declared pattern is sparse: a cylinder's chamber rate does not depend on
  another cylinder's stroke or rate.
- The modelDescription.xml of FMI 2.0 and 3.0 carries them (indices, value references), passes
  fmpy's schema validation and our check (check_dependencies), which refuses a dependency that
  names no variable or a parameter, and a dependenciesKind of another length. A table without a
  topology (a controller) writes none: "depends on every known".
- Initial unknowns: at a random point (every Real input and parameter moved inside its range),
  a central difference of a known that an initial unknown does not declare leaves it unchanged
  after initialization, bit for bit; the excavator's initial pattern is sparse (a chamber's
  starting rate reads no other cylinder's stroke, rate or areas; a chamber's pressure only its
  p0); the mechanics FMU's start at its initial coordinates and rates.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description

from cosim.machine.hydraulics import CompiledModel
from fmu_build.build import load_model_file
from fmu_build.dependencies import table_dependencies, table_initial_dependencies
from fmu_build.validate import check_dependencies, validate_fmu
from fmu_build.xml import model_description_xml
from fmu_build.xml3 import model_description_xml3

sys.path.insert(0, str(Path(__file__).parent))
from test_jacobians import EXCAVATOR, EXCAVATOR_LS, JIB, REL_STEP, SERIES_SP, machine_point, scales  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
PI = ROOT / "models" / "controllers" / "lift_pi.toml"
CIRCUITS = {"jib": JIB, "excavator": EXCAVATOR, "excavator_ls": EXCAVATOR_LS, "series_sp": SERIES_SP}


@pytest.fixture(scope="module")
def models():
    built = {}
    for key, path in CIRCUITS.items():
        m = CompiledModel(path)
        m.initialize()
        built[key] = m
    return built


def declared_matrix(m: CompiledModel) -> tuple[np.ndarray, list[str], list[str]]:
    unknowns, knowns = m.default_jacobian_names()
    deps = table_dependencies(m.table)
    assert deps is not None and set(unknowns) <= set(deps), set(unknowns) - set(deps or {})
    return np.array([[k in deps[u] for k in knowns] for u in unknowns]), unknowns, knowns


def observed(m: CompiledModel, x, u) -> tuple[np.ndarray, np.ndarray]:
    """The analytic Jacobian and the central differences at (x, u)."""
    J = m.jacobian(state=x, inputs=u).copy()
    _, knowns = m.default_jacobian_names()
    h = REL_STEP * scales(m, knowns)
    z = np.concatenate([x, u])
    cols = []
    for k in range(len(z)):
        zp, zm = z.copy(), z.copy()
        zp[k] += h[k]
        zm[k] -= h[k]
        fp = np.concatenate([m.derivatives(zp[: len(x)], zp[len(x) :]), m.get_many(m.output_names)])
        fm = np.concatenate([m.derivatives(zm[: len(x)], zm[len(x) :]), m.get_many(m.output_names)])
        cols.append(fp - fm)
    return J, np.array(cols).T


def algebraic_nodes(m: CompiledModel) -> list[str]:
    return [n[:-2] for n in m.state_names if n.endswith(".p") and m.get(f"{n[:-2]}.method") == 1]


@pytest.mark.parametrize("key", CIRCUITS)
def test_jacobian_and_differences_inside_the_declared_pattern(models, key):
    m = models[key]
    declared, unknowns, knowns = declared_matrix(m)
    rng = np.random.default_rng(41)
    algebraic = algebraic_nodes(m)
    assert algebraic, "the circuit has a node on singular perturbation"
    try:
        for lumped in (False, True):  # as built, then its algebraic nodes switched to lumped
            for n in algebraic:
                m.set(f"{n}.method", 0 if lumped else 1)
            for i in range(4):
                x, u = machine_point(m, rng)
                J, D = observed(m, x, u)
                for name, M in (("analytic", J), ("central difference", D)):
                    outside = np.argwhere((M != 0.0) & ~declared)
                    assert not len(outside), (
                        f"{key} (lumped: {lumped}) point {i}: {name} nonzero outside: "
                        + ", ".join(f"d {unknowns[a]} / d {knowns[b]}" for a, b in outside[:6])
                    )
    finally:
        for n in algebraic:
            m.set(f"{n}.method", 1)


def test_excavator_pattern_is_sparse(models):
    declared, unknowns, knowns = declared_matrix(models["excavator"])
    assert declared.mean() < 0.5, declared.mean()
    row = {u: set(k for k, d in zip(knowns, r) if d) for u, r in zip(unknowns, declared)}
    for chamber in ("arm_A.p", "bucket_B.p"):
        own = chamber.split("_")[0]
        others = {f"{c}.{q}" for c in ("boom", "arm", "bucket") if c != own for q in ("x", "v")}
        assert not row[f"der({chamber})"] & others, row[f"der({chamber})"] & others
        assert {f"{own}.x", f"{own}.v"} <= row[f"der({chamber})"]
    assert row["der(arm_valve.spool)"].isdisjoint({"boom.v", "slew.speed"})


def _descriptions(path) -> dict[int, bytes]:
    table = load_model_file(path)
    return {
        2: model_description_xml(table, "{00000000-0000-4000-8000-000000000000}", ["x.c"]).encode(),
        3: model_description_xml3(table, "{00000000-0000-4000-8000-000000000000}", True).encode(),
    }


@pytest.mark.parametrize("key", ["jib", "excavator"])
@pytest.mark.parametrize("version", [2, 3])
def test_descriptions_carry_them_and_validate(models, key, version, tmp_path):
    xml = _descriptions(CIRCUITS[key])[version]
    path = tmp_path / "modelDescription.xml"
    path.write_bytes(xml)
    md = read_model_description(str(path), validate=True)  # the schema and fmpy's checks
    assert check_dependencies(xml) == []
    m = models[key]
    deps = table_dependencies(m.table)
    unknowns = md.outputs + md.derivatives
    assert unknowns and all(u.dependencies is not None for u in unknowns)
    for u in unknowns:
        assert {v.name for v in u.dependencies} == deps[u.variable.name], u.variable.name
        assert u.dependenciesKind == ["dependent"] * len(u.dependencies)
    initial = table_initial_dependencies(m.table)
    assert md.initialUnknowns and all(u.dependencies is not None for u in md.initialUnknowns)
    for u in md.initialUnknowns:
        assert {v.name for v in u.dependencies} == initial[u.variable.name], u.variable.name


@pytest.mark.parametrize("version", [2, 3])
def test_validate_refuses_wrong_dependencies(version):
    xml = _descriptions(JIB)[version].decode()
    first = re.search(r'dependencies="(\d+)', xml)
    assert first
    rows = re.findall(r"<(?:ScalarVariable|Float64|Int32|Boolean)\b[^>]*>", xml)
    ref = next(  # the first parameter, by index (FMI 2.0) or value reference (FMI 3.0)
        str(i + 1) if version == 2 else re.search(r'valueReference="(\d+)"', r).group(1)
        for i, r in enumerate(rows)
        if 'causality="parameter"' in r
    )
    problems = check_dependencies(xml.replace(first.group(0), f'dependencies="{ref}', 1).encode())
    assert any("is no input, continuous state" in p for p in problems), problems
    problems = check_dependencies(xml.replace('dependenciesKind="dependent ', 'dependenciesKind="', 1).encode())
    assert any("dependenciesKind for" in p for p in problems), problems


@pytest.mark.parametrize("version", [2, 3])
def test_tables_without_topology_declare_every_known(version, tmp_path):
    """The PI controller's outputs declare none (every known); its initial unknowns the ones its
    table gives (initial_dependencies)."""
    xml = _descriptions(PI)[version]
    path = tmp_path / "modelDescription.xml"
    path.write_bytes(xml)
    md = read_model_description(str(path), validate=True)
    assert all(u.dependencies is None for u in md.outputs)
    assert {u.variable.name: {v.name for v in u.dependencies} for u in md.initialUnknowns} == {
        "u": {"pi.setpoint", "pi.Kp", "pi.uMin", "pi.uMax", "angle"},
        "error": {"pi.setpoint", "angle"},
    }
    assert check_dependencies(xml) == []
    text = xml.decode()  # an initial unknown's dependency on a calculated variable is refused
    first = re.search(r'(<(?:InitialUnknowns>\s*<Unknown|InitialUnknown) [^>]*dependencies=")(\d+)', text)
    assert first
    other = re.search(r'(?:<Unknown index|<Output valueReference)="(\d+)"', text).group(1)
    bad = text.replace(first.group(0), first.group(1) + other, 1).encode()
    assert any("variable with initial=" in p for p in check_dependencies(bad)), check_dependencies(bad)


# ---- initial unknowns: after initialization, on the knowns of Initialization Mode


def real_knowns(m: CompiledModel) -> list[str]:
    """The knowns of Initialization Mode a central difference can move: Real inputs and parameters."""
    return [v.name for v in m.table.variables if v.type == "Real" and v.causality in ("input", "parameter")]


def jitter(m: CompiledModel, rng, names: list[str]) -> None:
    """A random point: every Real known moved by up to 5 % inside its range (the start values
    where the circuit's consistency checks refuse the point)."""
    for name in names:
        v = m.table.variable(name)
        x = v.start * (1.0 + 0.05 * rng.uniform(-1.0, 1.0))
        x = min(max(x, v.min if v.min is not None else -np.inf), v.max if v.max is not None else np.inf)
        m.set(name, x)
    try:
        m.initialize()
    except Exception:
        m.reset()


@pytest.mark.parametrize("key", CIRCUITS)
def test_initial_unknowns_move_only_with_their_declared_knowns(models, key):
    m = models[key]
    declared = table_initial_dependencies(m.table)
    assert declared is not None
    m.reset()
    jitter(m, np.random.default_rng(7), real_knowns(m))
    try:
        assert check_initial_differences(m, declared) >= 5, "the differences move the initial unknowns at all"
    finally:
        m.reset()
        m.initialize()


def test_excavator_initial_pattern_is_sparse(models):
    declared = table_initial_dependencies(models["excavator"].table)
    assert declared is not None
    assert declared["arm_A.p"] <= {"arm_A.p0", "arm.pA0"} and len(declared["arm_A.p"]) == 1, declared["arm_A.p"]
    assert declared["arm_valve.spool"] == set()  # a state starts at its type's constant
    for chamber in ("arm_A.p", "bucket_B.p"):
        own = chamber.split("_")[0]
        others = {f"{c}.{q}" for c in ("boom", "arm", "bucket") if c != own for q in ("x", "v", "areaA", "stroke")}
        assert not declared[f"der({chamber})"] & others, declared[f"der({chamber})"] & others
        assert {f"{own}.x", f"{own}.v"} <= declared[f"der({chamber})"]
    assert not any(k.startswith("solver.") for d in declared.values() for k in d)


def check_initial_differences(m: CompiledModel, declared: dict[str, set[str]], evaluate: bool = False) -> int:
    """Central differences of every Real known of Initialization Mode at m's point: a known an
    initial unknown does not declare leaves it unchanged, bit for bit. The number that moved."""
    unknowns = sorted(declared)
    moved_somewhere = 0

    def values() -> np.ndarray:
        m.initialize()
        if evaluate:
            m.evaluate()
        return m.get_many(unknowns)

    for k in real_knowns(m):
        v = m.table.variable(k)
        x = m.get(k)
        h = 1e-6 * abs(x) if x else 1e-9
        lo, hi = x - h, x + h  # inside the range: one-sided at its ends
        if v.max is not None and hi > v.max:
            lo, hi = x - 2 * h, x
        if v.min is not None and lo < v.min:
            lo, hi = x, x + 2 * h
        m.set(k, hi)
        up = values()
        m.set(k, lo)
        down = values()
        m.set(k, x)
        moved = [u for u, d in zip(unknowns, up - down) if d != 0.0]
        moved_somewhere += bool(moved)
        outside = [u for u in moved if k not in declared[u]]
        assert not outside, f"{k} moves {outside} at initialization, not declared"
    return moved_somewhere


def test_pi_initial_unknowns_by_differences():
    m = CompiledModel(PI)
    declared = table_initial_dependencies(m.table)
    assert declared is not None
    m.set("angle", m.get("pi.setpoint") - 0.03)  # u inside its limits: Kp moves it
    assert check_initial_differences(m, declared) == 3  # setpoint, Kp, angle (uMin, uMax: not reached)


def test_mechanics_initial_unknowns():
    from fmu_build.mechanics import mechanics_table

    table = mechanics_table(ROOT / "models" / "jib_crane.toml").table
    m = CompiledModel(table)
    rng = np.random.default_rng(3)
    for name in real_knowns(m):
        if name.endswith((".initial", ".initialRate", ".torque", ".force")):
            m.set(name, m.get(name) + 0.1 * rng.uniform(-1.0, 1.0))
    assert check_initial_differences(m, table_initial_dependencies(table), evaluate=True) >= 6
    declared = table_initial_dependencies(table)
    assert declared is not None
    assert declared["lift_joint"] == {"lift_joint.initial"}
    assert declared["lift_joint.rate"] == {"lift_joint.initialRate"}
    assert declared["lift.closedLength"] == set()
    accelerations = declared["der(lift_joint.rate)"]
    assert {"mechanics.gravity.z", "tilt_joint.initial", "lift_joint.torque"} <= accelerations
    assert "mechanics.internalStep" not in accelerations
    for version, xml in (
        (2, model_description_xml(table, "{00000000-0000-4000-8000-000000000000}", ["x.c"])),
        (3, model_description_xml3(table, "{00000000-0000-4000-8000-000000000000}", True)),
    ):
        assert check_dependencies(xml.encode()) == [], version


def test_a_lumped_node_made_algebraic_is_a_rebuild(models):
    """A node built lumped and made algebraic couples more than its FMU declares: the jib's
    supply switched to singular perturbation has Jacobian entries outside the pattern of the
    FMU built with it lumped, inside the one built with it algebraic (fmu-build --set
    supply.method=1); so the stiffness refusal of a lumped node advises that rebuild."""
    m = models["jib"]
    unknowns, knowns = m.default_jacobian_names()
    pattern = {}
    for method in (0, 1):
        deps = table_dependencies(m.table.with_start_values({"supply.method": method}))
        pattern[method] = np.array([[k in deps[u] for k in knowns] for u in unknowns])
    assert (pattern[0] <= pattern[1]).all() and (pattern[1] & ~pattern[0]).any()
    x, u = machine_point(m, np.random.default_rng(5))
    J = m.jacobian(state=x, inputs=u)  # supply.method = 1, as built
    assert not ((J != 0.0) & ~pattern[1]).any()
    assert ((J != 0.0) & ~pattern[0]).any()
    stiff = CompiledModel(JIB)
    stiff.set("supply.method", 0)
    stiff.set("supply.V", 1e-10)
    stiff.initialize()
    with pytest.raises(Exception, match="rebuild the FMU with supply.method = 1, singular perturbation"):
        stiff.do_step(0.0, 1e-3)


def test_the_built_fmu_initializes_as_declared(jib_fmu):
    """The jib FMU through fmpy: our validation (fmpy's schema and checks, check_dependencies)
    passes, and after fmi2ExitInitializationMode at a random point a central difference of each
    Real input and parameter leaves every initial unknown that does not declare it unchanged."""
    from fmu_support import Instance, extract

    assert validate_fmu(jib_fmu) == []
    md = read_model_description(str(extract(jib_fmu) / "modelDescription.xml"), validate=True)
    declared = {u.variable.name: {v.name for v in u.dependencies} for u in md.initialUnknowns}
    unknowns = sorted(declared)
    rows = [v for v in md.modelVariables if v.type == "Real" and v.causality in ("input", "parameter")]
    rng = np.random.default_rng(11)
    inst = Instance(jib_fmu)

    def values(point: dict[str, float]) -> np.ndarray:
        inst.fmu.reset()
        inst.initialize(point)
        return np.array(inst.get(unknowns))

    point = {v.name: float(v.start) * (1.0 + 0.05 * rng.uniform(-1.0, 1.0)) for v in rows}
    low = {v.name: -np.inf if v.min is None else float(v.min) for v in rows}
    high = {v.name: np.inf if v.max is None else float(v.max) for v in rows}
    point = {name: min(max(x, low[name]), high[name]) for name, x in point.items()}
    try:
        values(point)
    except Exception:  # a consistency check refuses the point: the start values
        point = {v.name: float(v.start) for v in rows}
    moved_somewhere = 0
    for v in rows:
        x = point[v.name]
        h = 1e-6 * abs(x) if x else 1e-9
        lo, hi = (x - 2 * h, x) if x + h > high[v.name] else (x, x + 2 * h) if x - h < low[v.name] else (x - h, x + h)
        moved = [u for u, d in zip(unknowns, values({**point, v.name: hi}) - values({**point, v.name: lo})) if d]
        moved_somewhere += bool(moved)
        assert all(v.name in declared[u] for u in moved), (v.name, moved)
    inst.free()
    assert moved_somewhere >= 5
