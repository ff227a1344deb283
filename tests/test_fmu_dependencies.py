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
  topology (a controller, the mechanics) writes none: "depends on every known".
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
from fmu_build.dependencies import table_dependencies
from fmu_build.validate import check_dependencies
from fmu_build.xml import model_description_xml
from fmu_build.xml3 import model_description_xml3

sys.path.insert(0, str(Path(__file__).parent))
from test_jacobians import EXCAVATOR, EXCAVATOR_LS, JIB, REL_STEP, SERIES_SP, machine_point, scales  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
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
def test_tables_without_topology_declare_every_known(version):
    xml = _descriptions(ROOT / "models" / "controllers" / "lift_pi.toml")[version]
    assert b"dependencies=" not in xml
    assert check_dependencies(xml) == []
