"""One FMU variable, one role: the binding refuses a variable used twice —
one input bound as two things, two actuators on one input, an input connected twice
through two names of one FMU variable — naming the variable and both roles; in the
[cosim] table (cosim.machine.binding.parse_binding), in CoSimulation for a Binding made in code
and for aliases (only the FMU knows them), and through `cosim run`."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from cosim.cli.main import main as cosim_main
from cosim.errors import CosimError
from cosim.fmi.slave import FmuSlave
from cosim.machine.binding import ActuatorBinding, Binding, parse_binding
from cosim.multibody import load_model
from cosim.stepping.master import CoSimulation

HERE = Path(__file__).parent / "models_status"
TABLE = HERE / "stair_spring" / "stair_spring.toml"
MODEL = HERE / "boom_stair.toml"
LIFT = {"actuator": "lift", "stroke": "lift.x", "rate": "lift.v", "force": "lift.F", "command": "lift.u"}
TILT = {"actuator": "tilt", "stroke": "tilt.x", "rate": "tilt.v", "force": "tilt.F", "command": "tilt.u"}


@pytest.fixture(scope="module")
def stair_fmu(build_fmu_factory):
    return build_fmu_factory(TABLE)


def parse(*actuators, **extra):
    return parse_binding({"actuators": list(actuators), **extra}, "m.toml")


@pytest.mark.parametrize(
    "actuators, variable, first, second",
    [
        ([{**LIFT, "rate": "lift.x"}], "lift.x", "actuator 'lift' stroke", "actuator 'lift' rate"),
        ([LIFT, {**TILT, "stroke": "lift.x"}], "lift.x", "actuator 'lift' stroke", "actuator 'tilt' stroke"),
        ([LIFT, {**TILT, "command": "lift.u"}], "lift.u", "actuator 'lift' command", "actuator 'tilt' command"),
        ([{**LIFT, "command": "lift.v"}], "lift.v", "actuator 'lift' rate", "actuator 'lift' command"),
        ([LIFT, {**TILT, "force": "lift.F"}], "lift.F", "actuator 'lift' force", "actuator 'tilt' force"),
    ],
    ids=["stroke and rate", "two actuators on one input", "one valve for two", "rate and command", "one force for two"],
)
def test_the_table_refuses_a_variable_bound_twice_naming_both_roles(actuators, variable, first, second):
    with pytest.raises(
        CosimError, match=re.escape(f"FMU variable {variable!r} is bound twice: as {first} and as {second}")
    ):
        parse(*actuators)


def test_the_table_refuses_a_stroke_parameter_also_in_parameters():
    with pytest.raises(
        CosimError, match="'lift.stroke' is bound twice: as actuator 'lift' stroke_parameter and as parameters"
    ):
        parse({**LIFT, "stroke_parameter": "lift.stroke"}, parameters={"lift.stroke": 1.0})


def test_the_table_refuses_a_column_recorded_twice():
    with pytest.raises(CosimError, match="'record' lists 'lift.pA' more than once"):
        parse(LIFT, record=["lift.pA", "lift.pB", "lift.pA"])


def test_distinct_names_are_accepted():
    b = parse(LIFT, TILT, record=["lift.pA"])
    assert [a.actuator for a in b.actuators] == ["lift", "tilt"]


def slave_and_model(fmu):
    return FmuSlave(fmu), load_model(MODEL)


def test_cosimulation_refuses_a_binding_made_in_code_with_one_input_twice(stair_fmu):
    slave, model = slave_and_model(stair_fmu)
    binding = Binding(
        source="made in code",
        fmu=None,
        actuators=(ActuatorBinding("spring", stroke="spring.x", rate="spring.x", force="spring.F"),),
    )
    with (
        slave,
        pytest.raises(
            CosimError,
            match=re.escape(
                "FMU variable 'spring.x' is bound twice: as actuator 'spring' stroke and as actuator 'spring' rate"
            ),
        ),
    ):
        CoSimulation(model, binding, slave)


def test_cosimulation_refuses_two_names_of_one_fmu_variable(stair_fmu, tmp_path):
    """An alias (same type and value reference) bound as the rate of the stroke's variable:
    the one input would be written twice per step, the last write winning."""
    import zipfile

    aliased = tmp_path / "aliased.fmu"
    with zipfile.ZipFile(stair_fmu) as src, zipfile.ZipFile(aliased, "w") as out:
        for name in src.namelist():
            data = src.read(name)
            if name == "modelDescription.xml":
                text = data.decode()
                found = re.search(r'<ScalarVariable\s+name="spring\.x".*?</ScalarVariable>', text, re.S)
                alias = found.group(0).replace('name="spring.x"', 'name="spring.position"')
                data = text.replace("</ModelVariables>", alias + "\n</ModelVariables>").encode()
            out.writestr(name, data)
    slave, model = slave_and_model(aliased)
    assert slave.variable("spring.position").valueReference == slave.variable("spring.x").valueReference
    binding = Binding(
        source="m.toml",
        fmu=None,
        actuators=(ActuatorBinding("spring", stroke="spring.x", rate="spring.position", force="spring.F"),),
    )
    with (
        slave,
        pytest.raises(
            CosimError,
            match=re.escape(
                "FMU variable 'spring.position' (an alias of 'spring.x': one FMU variable) is bound twice: "
                "as actuator 'spring' stroke and as actuator 'spring' rate"
            ),
        ),
    ):
        CoSimulation(model, binding, slave)


def test_cosimulation_accepts_the_machine_as_shipped(stair_fmu):
    slave, model = slave_and_model(stair_fmu)
    from cosim.machine.binding import binding_of

    with slave:
        cs = CoSimulation(model, binding_of(model, MODEL), slave)
        assert cs.input_names == ["spring.x", "spring.v"]


def test_cli_run_refuses_the_machine_file_with_exit_2(stair_fmu, tmp_path, capsys):
    text = MODEL.read_text()
    assert 'rate = "spring.v"' in text
    bad = tmp_path / "boom_twice.toml"
    bad.write_text(
        text.replace('rate = "spring.v"', 'rate = "spring.x"').replace(
            'fmu = "stair_spring/stair_spring.toml"', f'fmu = "{TABLE.as_posix()}"'
        )
    )
    code = cosim_main(
        [
            "run",
            "--model",
            str(bad),
            "--fmu",
            str(stair_fmu),
            "--duration",
            "0.01",
            "--no-plots",
            "--no-progress",
            "-o",
            str(tmp_path / "out"),
        ]
    )
    out, err = capsys.readouterr()
    assert code == 2
    assert "FMU variable 'spring.x' is bound twice: as actuator 'spring' stroke and as actuator 'spring' rate" in err
    assert "Traceback" not in err and not (tmp_path / "out").exists()
