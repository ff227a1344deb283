"""Nonsense in any of the TOML files a user writes is refused at load by the one schema mechanism
(fmu_build.schema): through the command that reads the file, exit code 2, one line naming the file,
the key path and what is allowed, no traceback, and no output folder left behind.

The files: circuit files and variable tables (`fmu-build FILE`), multibody model files
(`cosim run --model FILE`) and study files (`cosim study FILE`)."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from cosim.cli.main import main as cosim_main
from fmu_build.cli import main as fmu_main

HERE = Path(__file__).parent

CIRCUIT = """\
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


def circuit(
    tmp_path: Path,
    circuit: str = "",
    node: str = "V = 1e-4",
    component: str = "",
    extra: str = "",
    edit: tuple[str, str] = ("", ""),
) -> Path:
    text = CIRCUIT.format(circuit=circuit, node=node, component=component) + extra
    path = tmp_path / "probe.toml"
    path.write_text(text.replace(*edit) if edit[0] else text)
    return path


def table(tmp_path: Path, old: str, new: str) -> Path:
    """The mass-spring-damper's variable table, next to a copy of its C files, with one edit."""
    folder = tmp_path / "msd"
    shutil.copytree(HERE / "models" / "mass_spring_damper", folder)
    path = folder / "mass_spring_damper.toml"
    text = path.read_text()
    assert old in text, old
    path.write_text(text.replace(old, new, 1))
    return path


def model(tmp_path: Path, old: str = "", new: str = "", cosim: str = "") -> Path:
    """The pendulum model file, bound to an FMU (a run needs [cosim]), with one edit."""
    text = (HERE / "models_mbs" / "pendulum.toml").read_text()
    assert old in text, old
    path = tmp_path / "machine.toml"
    path.write_text(
        text.replace(old, new, 1) + f'\n[cosim]\nfmu = "x.fmu"\n{cosim}\n[[cosim.actuators]]\nactuator = "a"\n'
    )
    return path


STUDY = 'duration = {duration}\n{more}\n[[responses]]\nsignal = "lift.pA"\nkind = "max"\n'


def study(tmp_path: Path, duration: str = "1.0", more: str = "") -> Path:
    path = tmp_path / "study.toml"
    path.write_text(STUDY.format(duration=duration, more=more))
    return path


BIG = "x" * 5000
# (id, file maker, command, key path, what the message says, what it allows)
CASES = [
    ("circuit V=1e400", lambda t: circuit(t, node="V = 1e400"), "fmu", "nodes[0].V", "finite", "a finite number"),
    (
        "circuit name=5",
        lambda t: circuit(t, edit=('name = "throttle"', "name = 5")),
        "fmu",
        "components[0].name",
        "must be a text, got 5",
        "a text",
    ),
    (
        "circuit V=true",
        lambda t: circuit(t, node="V = true"),
        "fmu",
        "nodes[0].V",
        "true (a boolean)",
        "a finite number",
    ),
    (
        "circuit stopTime=nan",
        lambda t: circuit(t, circuit="[circuit.default_experiment]\nstop_time = nan"),
        "fmu",
        "circuit.default_experiment.stop_time",
        "finite",
        "a finite number",
    ),
    (
        "circuit stepSize=-1",
        lambda t: circuit(t, circuit="[circuit.default_experiment]\nstop_time = 1.0\nstep_size = -1"),
        "fmu",
        "circuit.default_experiment.step_size",
        "-1",
        "> 0",
    ),
    (
        "circuit empty variable name",
        lambda t: circuit(t, extra='[[interface]]\nvariable = "a.V"\nname = ""\n'),
        "fmu",
        "interface[0].name",
        "empty",
        "variable name",
    ),
    (
        "circuit orifice to itself",
        lambda t: circuit(t, edit=('B = "tank"', 'B = "a"')),
        "fmu",
        "components[0].ports",
        "both connect node 'a'",
        "two different nodes",
    ),
    ("circuit orifice area 0", lambda t: circuit(t, component="area = 0.0"), "fmu", "throttle.area", "> 0", "> 0"),
    (
        "circuit identifier int",
        lambda t: circuit(t, edit=('identifier = "probe"', 'identifier = "int"')),
        "fmu",
        "circuit.identifier",
        "C keyword",
        "a C identifier",
    ),
    (
        "circuit identifier fmi2DoStep",
        lambda t: circuit(t, edit=('identifier = "probe"', 'identifier = "fmi2DoStep"')),
        "fmu",
        "circuit.identifier",
        "FMI",
        "a C identifier",
    ),
    (
        "circuit identifier 5000 chars",
        lambda t: circuit(t, edit=('identifier = "probe"', f'identifier = "{BIG}"')),
        "fmu",
        "circuit.identifier",
        "5000 characters",
        "at most 64 characters",
    ),
    (
        "table identifier int",
        lambda t: table(t, 'identifier = "mass_spring_damper"', 'identifier = "int"'),
        "fmu",
        "model.identifier",
        "C keyword",
        "a C identifier",
    ),
    (
        "table start=1e400",
        lambda t: table(t, "start = 1.0", "start = 1e400"),
        "fmu",
        ".start",
        "finite",
        "a finite number",
    ),
    (
        "table name=5",
        lambda t: table(t, 'name = "mass-spring-damper"', "name = 5"),
        "fmu",
        "model.name",
        "must be a text",
        "a text",
    ),
    (
        "table variable name 5000 chars",
        lambda t: table(t, 'name = "mass.m"', f'name = "{BIG}"'),
        "fmu",
        "variables[0].name",
        "5000 characters",
        "variable name",
    ),
    (
        "model mass=true",
        lambda t: model(t, "mass = 1.0", "mass = true"),
        "run",
        "bodies[0].mass",
        "boolean",
        "a finite number > 0",
    ),
    (
        "model mass=1e400",
        lambda t: model(t, "mass = 1.0", "mass = 1e400"),
        "run",
        "bodies[0].mass",
        "finite",
        "a finite number > 0",
    ),
    ("model mass=0", lambda t: model(t, "mass = 1.0", "mass = 0.0"), "run", "bodies[0].mass", "must be > 0", "> 0"),
    (
        "model name=5",
        lambda t: model(t, 'name = "bob"', "name = 5"),
        "run",
        "bodies[0].name",
        "must be a text",
        "a text",
    ),
    (
        "model com nan",
        lambda t: model(t, "com = [0.0, -1.0, 0.0]", "com = [0.0, -1.0, nan]"),
        "run",
        "bodies[0].com[2]",
        "finite",
        "a finite number",
    ),
    (
        "model misspelt key",
        lambda t: model(t, "mass = 1.0", "mas = 1.0"),
        "run",
        "bodies[0].mas",
        "did you mean mass",
        "name, mass, com, inertia",
    ),
    (
        "binding macro_step=1e400",
        lambda t: model(t, cosim="macro_step = 1e400"),
        "run",
        "cosim.macro_step",
        "finite",
        "a finite number",
    ),
    ("binding duration=true", lambda t: model(t, cosim="duration = true"), "run", "cosim.duration", "boolean", "> 0"),
    (
        "binding parameter nan",
        lambda t: model(t, cosim='parameters = { "pump.p" = nan }'),
        "run",
        'cosim.parameters."pump.p"',
        "finite",
        "a finite number",
    ),
    (
        "binding empty record name",
        lambda t: model(t, cosim='record = [""]'),
        "run",
        "cosim.record[0]",
        "empty",
        "a non-empty text",
    ),
    ("study huge duration", lambda t: study(t, duration="1e300"), "study", "duration", "1e+300", "<= 1e+06"),
    ("study duration=true", lambda t: study(t, duration="true"), "study", "duration", "boolean", "> 0"),
    ("study step 1e-300", lambda t: study(t, more="macro_step = 1e-300"), "study", "macro_step", "1e-300", ">= 1e-09"),
    (
        "study too many steps",
        lambda t: study(t, duration="1e6", more="macro_step = 1e-6"),
        "study",
        "macro_step",
        "1e+12 steps",
        "at most 1e+08 steps",
    ),
    (
        "study factor step 1e-300",
        lambda t: study(t, more="[factors]\nmacro_step = [1e-3, 1e-300]"),
        "study",
        "factors.macro_step[1]",
        "steps",
        "at most 1e+08 steps",
    ),
    (
        "study sample of 1e12",
        lambda t: study(t, more="[design]\nsample = 'sobol'\nn = 1000000000000\n[factors]\nx = {start = 1, stop = 2}"),
        "study",
        "design.n",
        "1000000000000",
        "<= 1e+06",
    ),
]


def run(command: str, path: Path, out: Path) -> int:
    if command == "fmu":
        return fmu_main([str(path), "-o", str(out)])
    if command == "run":
        return cosim_main(["run", "--model", str(path), "-o", str(out), "--no-plots", "--no-progress"])
    return cosim_main(["study", str(path), "-o", str(out), "--no-progress"])


@pytest.mark.parametrize("make, command, key, what, allowed", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_nonsense_is_refused_at_load_in_one_line_naming_the_key_and_what_is_allowed(
    tmp_path, capsys, make, command, key, what, allowed
):
    path = make(tmp_path)
    out = tmp_path / "out"
    assert run(command, path, out) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    message = err.split("error: ", 1)[1]
    assert message.startswith(f"{path}: "), err
    where = message[len(f"{path}: ") :]
    assert key in where.split(": ", 1)[0], (key, err)
    assert what in where, (what, err)
    assert "; allowed: " in where and allowed in where.split("; allowed: ", 1)[1], (allowed, err)
    assert len(err) < 800, err  # a 5000-character name is not echoed back
    assert not out.exists() or not any(out.iterdir())


@pytest.mark.parametrize("case", ["circuit name=5", "table start=1e400", "model mass=true", "study step 1e-300"])
def test_a_refusal_in_a_fresh_process_has_no_traceback(tmp_path, case):
    make, command = next((c[1], c[2]) for c in CASES if c[0] == case)
    path = make(tmp_path)
    argv = {
        "fmu": [sys.executable, "-m", "fmu_build", str(path)],
        "run": [sys.executable, "-m", "cosim", "run", "--model", str(path), "--no-plots", "--no-progress"],
        "study": [sys.executable, "-m", "cosim", "study", str(path), "--no-progress"],
    }[command]
    proc = subprocess.run([*argv, "-o", str(tmp_path / "out")], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr and proc.stderr.count("\n") == 1, proc.stderr
    assert "; allowed: " in proc.stderr
