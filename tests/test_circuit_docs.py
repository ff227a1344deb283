"""docs/circuits.md is the circuit-file reference generated from the component library:
it must be up to date, and name every component type, port, parameter, state, input,
output and circuit-wide parameter, and every key the circuit compiler accepts."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from fmu_build import circuit
from fmu_build.circuit import load_library
from fmu_build.circuit_docs import reference
from fmu_build.cli import main

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "circuits.md"


@pytest.fixture(scope="module")
def text() -> str:
    return reference()


def sections(text: str) -> dict[str, str]:
    """Component sections of the reference: '### <type>' up to the next heading of that level."""
    parts = re.split(r"^### (\S+)\n", text, flags=re.MULTILINE)
    return dict(zip(parts[1::2], parts[2::2]))


def test_docs_circuits_md_is_up_to_date(text):
    assert DOC.is_file(), "docs/circuits.md is missing: fmu-build --reference -o docs/circuits.md"
    assert DOC.read_text() == text, (
        "docs/circuits.md is out of date with the component library; "
        "regenerate it: fmu-build --reference -o docs/circuits.md"
    )


def test_every_component_type_and_every_variable_is_documented(text):
    types, _ = load_library()
    assert types
    found = sections(text)
    for name, t in types.items():
        assert name in found, f"component type {name} has no section"
        body = found[name]
        for port in t.ports:
            assert f"`{port}`" in body.split("**Ports**", 1)[1].split("\n", 2)[0], f"{name}: port {port}"
        for pilot in t.pilot_ports:
            assert f"`{pilot}` (pilot" in body, f"{name}: pilot port {pilot} not marked"
        assert t.summary[1:] in body and t.equations.strip() in body, name
        for kind in ("parameters", "states", "inputs", "outputs"):
            for q in getattr(t, kind):
                row = re.search(rf"^\| `{re.escape(q.name)}` \|(.*)$", body, flags=re.MULTILINE)
                assert row, f"{name}: {kind[:-1]} {q.name} has no table row"
                if q.unit:
                    assert f"`{q.unit}`" in row.group(1), f"{name}.{q.name}: unit"
                if kind == "inputs" and q.integral_of:
                    assert f"`{q.integral_of}`" in row.group(1), f"{name}.{q.name}: integral_of"
                if kind == "outputs":
                    assert q.causality in row.group(1), f"{name}.{q.name}: causality"


def test_parameter_rows_give_default_and_range(text):
    types, globals_ = load_library()
    found = sections(text)
    t = types["valve43"]
    q = next(q for q in t.parameters if q.name == "flowCoefficient")
    row = re.search(r"^\| `flowCoefficient` \|(.*)$", found["valve43"], flags=re.MULTILINE).group(1)
    assert "`m3/(s.Pa0.5)`" in row and "3.984e-8" in row and "0 … 0.001" in row
    assert float("3.984e-8") == q.default
    for g in globals_:
        assert f"`{g.name}`" in text, f"circuit-wide parameter {g.name}"
    assert '3 (`"air_dissolution"`)' in text  # an Integer parameter given by name


def test_every_schema_key_is_documented(text):
    for table in circuit.TOP_KEYS:
        assert f"`[{table}]`" in text or f"`[[{table}]]`" in text, table
    for keys in (circuit.CIRCUIT_KEYS, circuit.NODE_KEYS, circuit.COMPONENT_KEYS):
        for key in keys:
            assert f"| `{key}` |" in text, key
    for key in ("variable", "left", "op", "right", "reason", "values"):
        assert f"| `{key}` |" in text, key
    for local, _, _ in circuit.NODE_LOCALS:
        assert f"`<node>.{local}`" in text
    assert "Model Exchange" in text and "Co-Simulation" in text  # what an algebraic node's slot means


def test_cli_prints_and_writes_the_reference(text, tmp_path, capsys):
    assert main(["--reference"]) == 0
    assert capsys.readouterr().out == text
    out = tmp_path / "sub" / "circuits.md"
    assert main(["--reference", "-o", str(out)]) == 0
    assert out.read_text() == text
    assert main(["--reference", "-o", str(tmp_path)]) == 2
    assert "is a folder" in capsys.readouterr().err


def test_cli_reference_into_a_closed_pipe_ends_quietly():
    """A reader gone before the text is written (| head -0): exit 141, no traceback."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "fmu_build", "--reference"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=ROOT
    )
    proc.stdout.close()  # long before the interpreter has started and generated the text
    err = proc.stderr.read()
    assert proc.wait(timeout=60) == 141
    assert err == b"", err.decode()
