"""Circuit files that are nonsense are refused at load, through `fmu-build`, with one line naming
the file and the key path and exit 2: numbers that are not finite, not numbers or out of the
law's range, a default experiment no tool can run, names that cannot reach C, a component from
a node to itself. Each case was accepted (and built) or ended in a traceback before."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from fmu_build.circuit import CircuitError, compile_circuit
from fmu_build.cli import main as fmu_main
from fmu_build.errors import InputError

GOOD = """\
[circuit]
name = "probe"
identifier = "probe"
{circuit}
[[nodes]]
name = "a"
{node}
[[components]]
name = "throttle"
type = "orifice"
ports = {{ A = "a", B = "tank" }}
{component}
"""


def circuit(tmp_path: Path, circuit: str = "", node: str = "V = 1e-4", component: str = "", extra: str = "") -> Path:
    path = tmp_path / "probe.toml"
    path.write_text(GOOD.format(circuit=circuit, node=node, component=component) + extra)
    return path


def refused(path: Path) -> str:
    with pytest.raises(CircuitError) as info:
        compile_circuit(path)
    assert isinstance(info.value, InputError)
    return str(info.value)


def test_the_probe_circuit_itself_is_accepted(tmp_path):
    table = compile_circuit(circuit(tmp_path)).table
    assert table.variable("throttle.area").start == 1e-6 and table.variable("a.V").start == 1e-4


CASES = [  # (circuit, node, component, extra) -> what the message must hold
    (("", "V = 1e400", "", ""), ["nodes[0].V", "finite"]),
    (("", "V = 1e-4", "area = 1e400", ""), ["throttle", "area", "finite"]),
    (("", "V = true", "", ""), ["nodes[0].V", "number", "true"]),
    (("", "V = 1e-4", "area = true", ""), ["throttle", "area", "boolean"]),
    (("", "V = 1e-4\np0 = nan", "", ""), ["nodes[0].p0", "finite"]),
    (("[circuit.default_experiment]\nstop_time = nan", "V = 1e-4", "", ""), ["default_experiment.stop_time", "finite"]),
    (
        ("[circuit.default_experiment]\nstop_time = 1.0\nstep_size = -1", "V = 1e-4", "", ""),
        ["default_experiment.step_size", "allowed: > 0"],
    ),
    (
        ("[circuit.default_experiment]\nstop_time = 1.0\nstep_size = 2.0", "V = 1e-4", "", ""),
        ["default_experiment", "longer than the run"],
    ),
    (
        ("[circuit.default_experiment]\nstart_time = 2.0\nstop_time = 1.0", "V = 1e-4", "", ""),
        ["default_experiment", "after start_time"],
    ),
    (
        ("[circuit.default_experiment]\nstop_time = 1.0\ntolerance = 0", "V = 1e-4", "", ""),
        ["default_experiment.tolerance", "> 0"],
    ),
    (("", "V = 1e-4", "", '[[interface]]\nvariable = "a.V"\nname = ""\n'), ["interface[0].name", "empty"]),
    (("", "V = 1e-4", "area = 0.0", ""), ["throttle.area", "> 0"]),
    (("", "V = 1e-4", "area = -1e-6", ""), ["throttle.area", "allowed: > 0"]),
]


@pytest.mark.parametrize("parts, expected", CASES)
def test_nonsense_in_a_circuit_file_is_refused_naming_the_key(tmp_path, parts, expected):
    path = circuit(tmp_path, *parts)
    message = refused(path)
    assert message.startswith(f"{path}: "), message
    for part in expected:
        assert part in message, (part, message)


def test_a_name_that_is_not_a_text_is_refused(tmp_path):
    path = tmp_path / "probe.toml"
    path.write_text(GOOD.format(circuit="", node="V = 1e-4", component="").replace('name = "throttle"', "name = 5"))
    message = refused(path)
    assert "components[0].name" in message and "must be a text, got 5" in message, message


def test_an_orifice_from_a_node_to_itself_is_refused(tmp_path):
    path = tmp_path / "loop.toml"
    path.write_text(GOOD.format(circuit="", node="V = 1e-4", component="").replace('B = "tank"', 'B = "a"'))
    message = refused(path)
    assert "components[0].ports" in message and "ports A and B both connect node 'a'" in message, message


@pytest.mark.parametrize(
    "identifier, why",
    [
        ("int", "C keyword"),
        ("fmi2DoStep", "FMI"),
        ("x" * 5000, "5000 characters"),
        ("", "empty"),
        ("a b", "not a C identifier"),
    ],
)
def test_a_model_identifier_that_cannot_be_a_c_name_is_refused(tmp_path, identifier, why):
    path = tmp_path / "probe.toml"
    path.write_text(
        GOOD.format(circuit="", node="V = 1e-4", component="").replace(
            'identifier = "probe"', f'identifier = "{identifier}"'
        )
    )
    message = refused(path)
    assert "circuit.identifier" in message and why in message, message
    assert len(message) < 600  # the 5000 characters are not echoed back


@pytest.mark.parametrize("where, name", [("node", "int"), ("component", "fmi2DoStep"), ("node", "n" * 5000)])
def test_node_and_component_names_follow_the_identifier_rule(tmp_path, where, name):
    text = GOOD.format(circuit="", node="V = 1e-4", component="")
    text = (
        text.replace('name = "a"', f'name = "{name}"').replace('A = "a"', f'A = "{name}"')
        if where == "node"
        else text.replace('name = "throttle"', f'name = "{name}"')
    )
    path = tmp_path / "probe.toml"
    path.write_text(text)
    message = refused(path)
    assert ("nodes[0].name" if where == "node" else "components[0].name") in message, message


def test_an_unknown_key_gets_a_did_you_mean(tmp_path):
    message = refused(circuit(tmp_path, node="V = 1e-4\nhoses = false"))
    assert "nodes[0].hoses" in message and "did you mean hose" in message and "allowed:" in message, message
    message = refused(circuit(tmp_path, circuit="identifer = 'x'"))
    assert "circuit.identifer" in message and "did you mean identifier" in message, message


def test_a_toml_syntax_error_is_one_message(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text("[circuit\nname = 1\n")
    assert "not valid TOML" in refused(path)


@pytest.mark.parametrize("node, named", [("V = 1e400", "finite"), ("V = true", "true (a boolean)")])
def test_fmu_build_refuses_in_one_line_with_exit_2(tmp_path, capsys, node, named):
    path = circuit(tmp_path, node=node)
    assert fmu_main([str(path), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("fmu-build: ") and named in err, err
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


def test_fmu_build_process_refuses_a_non_text_name_without_a_traceback(tmp_path):
    path = tmp_path / "probe.toml"
    path.write_text(GOOD.format(circuit="", node="V = 1e-4", component="").replace('name = "throttle"', "name = 5"))
    proc = subprocess.run(
        [sys.executable, "-m", "fmu_build", str(path), "-o", str(tmp_path / "out")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr and proc.stderr.count("\n") == 1, proc.stderr
    assert "components[0].name" in proc.stderr
