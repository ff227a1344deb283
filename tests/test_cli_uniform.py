"""One CLI: fmu-build and cosim behave the same way — --oil spellings, refused
options that would do nothing, --version, bare `cosim`, closed pipes, dispatch, one
exception hierarchy with one exit-code mapping, --debug, and the shipped example input."""

from __future__ import annotations

import ast
import importlib.metadata
import inspect
import json
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from cosim.cli.main import build_parser
from cosim.cli.main import main as cosim_main
from fmu_build.cli import _parser as fmu_parser
from fmu_build.cli import main as fmu_main
from fmu_build.errors import BuildFailure, HydrocosimError, InputError, RunFailure, exit_code_of

OILS = ("oil-1.9", "oil-3.45", "oil-4.4")


def one_message(err: str, prog: str = "cosim") -> bool:
    return err.count("\n") == 1 and err.startswith(f"{prog}: ") and "Traceback" not in err


@pytest.fixture(scope="module")
def fmu_cache(build_fmu_factory, tmp_path_factory):
    """The FMU cache holding the jib's oil FMUs under the names cosim would build them to."""
    from cosim.fmi.fmu_cache import fmu_fingerprint

    folder = tmp_path_factory.mktemp("fmu-cache")
    for p in ("oil-1.9", "oil-4.4"):
        digest, table = fmu_fingerprint("jib-hydraulics", p, None)
        shutil.copy(build_fmu_factory("jib-hydraulics", preset=p), folder / f"{table.identifier}_{p}-{digest}.fmu")
    return folder


# ------------------------------------------------------------------ 1. --oil in both tools
@pytest.mark.parametrize("text", ["4.4", "oil-4.4", "4.40", " 4.4 "])
def test_one_helper_reads_both_spellings_of_an_oil(text):
    from fmu_build.clitools import resolve_preset

    assert resolve_preset(text, OILS, "jib") == "oil-4.4"
    assert resolve_preset("other", OILS + ("other",), "jib") == "other"  # a preset's own name


def test_an_unknown_oil_names_the_allowed_ones():
    from fmu_build.clitools import resolve_preset
    from fmu_build.table import TableError

    with pytest.raises(TableError) as refusal:
        resolve_preset("5", OILS, "jib", "--oil")
    assert "--oil 5" in str(refusal.value) and "allowed: 1.9, 3.45, 4.4" in str(refusal.value)
    assert refusal.value.exit_code == 2


def test_fmu_build_oil_takes_both_spellings_to_the_same_fmu(tmp_path, capsys):
    guids = []
    for oil in ("oil-3.45", "3.45"):
        out = tmp_path / oil
        assert fmu_main(["jib-hydraulics", "-o", str(out), "--oil", oil]) == 0, capsys.readouterr().err
        printed = capsys.readouterr().out
        assert (out / "jib_hydraulics_oil-3.45.fmu").is_file()
        guids.append(re.search(r"GUID (\S+)\)", printed).group(1))
    assert guids[0] == guids[1]


@pytest.mark.parametrize("argv", [["jib-hydraulics", "--oil", "oil-5"], ["jib-hydraulics", "--preset", "5"]])
def test_fmu_build_unknown_oil_is_one_message(argv, tmp_path, capsys):
    assert fmu_main(argv + ["-o", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert one_message(err, "fmu-build") and "allowed: 1.9, 3.45, 4.4" in err, err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("spelling", ["4.4", "oil-4.4"])
def test_cosim_run_oil_takes_both_spellings(spelling, fmu_cache, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("HYDROCOSIM_FMU_CACHE", str(fmu_cache))
    out = tmp_path / "o"
    code = cosim_main(["run", "--oil", spelling, "--duration", "0.05", "-o", str(out), "--no-plots", "--no-progress"])
    assert code == 0, capsys.readouterr().err
    fmu = json.loads((out / "summary.json").read_text())["fmu"]
    assert Path(fmu).parent == fmu_cache and "_oil-4.4-" in Path(fmu).name


@pytest.mark.parametrize(
    "argv",
    [
        ["run", "--oil", "5"],
        ["run", "--preset", "oil-2"],
        ["sweep-air", "--oils", "1.9,5"],
        ["freq-response", "--oils", "oil-7"],
        ["export-ssp", "--oil", "9"],
    ],
)
def test_cosim_unknown_oil_is_one_message_before_any_run(argv, tmp_path, capsys):
    assert cosim_main(argv + ["-o", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert one_message(err) and "allowed: 1.9, 3.45, 4.4" in err, err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("command, function", [("sweep-air", "sweep_air"), ("freq-response", "frequency_response")])
def test_study_oils_reach_the_study_as_preset_names(command, function, monkeypatch, tmp_path, capsys):
    import cosim.study.presets

    seen = {}

    class Result:
        table, files, rows, interrupted = "table", {}, [], False

    def fake(model=None, **kw):
        seen.update(kw)
        return Result()

    monkeypatch.setattr(cosim.study.presets, function, fake)
    assert cosim_main([command, "--oils", "1.9, oil-4.4", "-o", str(tmp_path / "o")]) == 0
    assert seen["presets"] == ["oil-1.9", "oil-4.4"]


# ------------------------------------------------------------------ 2. options that would do nothing
@pytest.mark.parametrize(
    "extra, named",
    [
        (["--method", "trapezoidal"], "--method"),  # co-simulation
        (["--coupling", "cosim", "--method", "rk4"], "--method"),  # even its default value
        (["--coupling", "monolithic", "--scheme", "jacobi"], "--scheme"),
        (["--coupling", "monolithic", "--fmu", "x.fmu"], "--fmu"),
        (["--ssp", "x.ssp", "--method", "rk4"], "--method"),
        (["--ssp", "x.ssp", "--record-every", "2"], "--record-every"),
        (["--ssp", "x.ssp", "--oil", "4.4"], "--oil"),
        (["--ssp", "x.ssp", "--coupling", "monolithic"], "--coupling"),
        (["--fmu", "x.fmu", "--oil", "4.4"], "--oil"),
    ],
)
def test_run_refuses_an_option_that_does_nothing_in_its_mode(extra, named, tmp_path, capsys):
    assert cosim_main(["run", "--duration", "0.05", "-o", str(tmp_path / "o"), "--no-plots"] + extra) == 2
    err = capsys.readouterr().err
    assert one_message(err) and named in err, err
    assert not (tmp_path / "o").exists()


def test_export_ssp_refuses_an_oil_with_a_given_fmu(tmp_path, capsys):
    assert cosim_main(["export-ssp", "--fmu", "x.fmu", "--oil", "4.4", "-o", str(tmp_path / "c.ssp")]) == 2
    assert one_message(capsys.readouterr().err)


@pytest.mark.parametrize(
    "argv, named",
    [
        (["--validate", "x.fmu", "--oil", "4.4"], "--oil"),
        (["--list", "-o", "build"], "--output"),
        (["--reference", "--set", "pump.p=1e7"], "--set"),
        (["--mechanics", "m.toml", "--preset", "oil-1.9"], "--preset"),
        (["--list", "--validate", "x.fmu"], "--validate"),
    ],
)
def test_fmu_build_refuses_an_option_that_does_nothing_in_its_mode(argv, named, capsys):
    assert fmu_main(argv) == 2
    err = capsys.readouterr().err
    assert one_message(err, "fmu-build") and named in err, err


def _commands():
    return build_parser().commands


@pytest.mark.parametrize("name", sorted(_commands()))
def test_a_command_help_mentions_only_options_it_accepts(name):
    parser = _commands()[name]
    accepted = {s for a in parser._actions for s in a.option_strings}
    mentioned = set(re.findall(r"(?<![\w-])--[a-z][a-z-]*[a-z]", parser.format_help()))
    assert mentioned <= accepted, f"cosim {name} --help mentions {sorted(mentioned - accepted)}"


def test_fmu_build_help_mentions_only_options_it_accepts():
    parser = fmu_parser()
    accepted = {s for a in parser._actions for s in a.option_strings}
    assert set(re.findall(r"(?<![\w-])--[a-z][a-z-]*[a-z]", parser.format_help())) <= accepted


def test_every_option_has_help_text():  # the docs site generates the CLI reference from these parsers
    parsers = [fmu_parser(), build_parser(), *_commands().values()]
    for parser in parsers:
        for action in parser._actions:
            if action.option_strings:
                assert action.help, f"{parser.prog} {action.option_strings} has no help"


# ------------------------------------------------------------------ 3. --version, bare cosim, pipes
@pytest.mark.parametrize("main", [cosim_main, fmu_main], ids=["cosim", "fmu-build"])
def test_version_is_the_installed_package_version(main, capsys):
    with pytest.raises(SystemExit) as done:
        main(["--version"])
    assert done.value.code == 0
    assert capsys.readouterr().out.split()[-1] == importlib.metadata.version("hydrocosim")


def test_bare_cosim_prints_its_help_and_succeeds(capsys):
    assert cosim_main([]) == 0
    out = capsys.readouterr()
    assert out.out.startswith("usage: cosim") and out.err == ""
    for name in _commands():
        assert name in out.out


def _tool(name: str) -> list[str]:
    module = "cosim.cli.main" if name == "cosim" else "fmu_build.cli"
    return [sys.executable, "-c", f"import sys; from {module} import main; sys.exit(main())"]


@pytest.mark.parametrize(
    "argv", [["fmu-build", "--list"], ["fmu-build", "--help"], ["cosim", "--help"], ["cosim", "run", "--help"]]
)
def test_piped_into_head_ends_quietly(argv, tmp_path):
    """`TOOL … | head -1` through a real shell pipe: the first line, no traceback."""
    cmd = shlex.join(_tool(argv[0]) + argv[1:])
    err_file = tmp_path / "err.txt"
    proc = subprocess.run(
        ["bash", "-c", f'{cmd} 2>{shlex.quote(str(err_file))} | head -1; echo "${{PIPESTATUS[0]}}"'],
        capture_output=True,
        text=True,
        timeout=120,
    )
    lines = proc.stdout.splitlines()
    assert len(lines) == 2 and lines[0].strip(), proc.stdout
    assert lines[1] in ("0", "141") and err_file.read_text() == "", (lines, err_file.read_text())


@pytest.mark.parametrize("stage", ["before", "after-first-line"])
def test_cosim_run_into_a_reader_that_stops_ends_quietly(stage, jib_fmu, tmp_path):
    """The reader goes before the run prints (its summary comes after the run) or after the
    first line: 141 or 0, nothing on stderr, either way."""
    argv = _tool("cosim") + [
        "run",
        "--fmu",
        str(jib_fmu),
        "--duration",
        "0.05",
        "--no-plots",
        "--no-progress",
        "-o",
        str(tmp_path / "o"),
    ]
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    if stage == "after-first-line":
        assert proc.stdout.readline()
    proc.stdout.close()
    err = proc.stderr.read().decode()
    code = proc.wait(timeout=120)
    assert code in ((141,) if stage == "before" else (0, 141)) and err == "", (code, err)


# ------------------------------------------------------------------ 4. dispatch, helpers with the CLI
def test_every_command_runs_its_own_function():
    funcs = {name: p.get_default("func") for name, p in _commands().items()}
    assert all(callable(f) for f in funcs.values())
    assert len({funcs[n] for n in ("run", "sweep-air", "export-ssp", "study", "compare-coupling")}) == 5


def test_a_command_added_without_a_runner_runs_no_other_command(monkeypatch, capsys):
    import cosim.cli.study_args

    register = cosim.cli.study_args.add_command

    def add_two(sub):
        register(sub)
        sub.add_parser("brand-new", help="a command someone added")

    monkeypatch.setattr(cosim.cli.study_args, "add_command", add_two)
    assert cosim_main(["brand-new"]) == 1
    err = capsys.readouterr().err
    assert one_message(err) and "brand-new" in err and "runner" in err


def test_an_unknown_command_is_refused_not_run(capsys):
    with pytest.raises(SystemExit) as refused:
        cosim_main(["frobnicate"])
    assert refused.value.code == 2 and "invalid choice" in capsys.readouterr().err


@pytest.mark.parametrize("module", ["cosim.study.coupling", "cosim.fmi.ssp", "cosim.cli.args"])
def test_command_modules_do_not_import_the_cli(module):
    tree = ast.parse(inspect.getsource(importlib.import_module(module)))
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            assert not (node.level == 1 and node.module == "cli") and node.module != "cosim.cli.main", module


def test_argument_helpers_parse_and_refuse():
    from cosim.cli.args import parse_floats, parse_inputs, parse_set
    from cosim.errors import CosimError

    assert parse_set(["pump.p=2e7"]) == {"pump.p": 2e7}
    assert parse_floats("1e-4, 2e-4", "--steps") == [1e-4, 2e-4]
    assert set(parse_inputs(["lift.u=step:5@1"]).signals) == {"lift.u"}
    for call in (
        lambda: parse_set(["pump.p"]),
        lambda: parse_floats("1,x", "--steps"),
        lambda: parse_inputs(["example:nothing"]),
    ):
        with pytest.raises(CosimError):
            call()


# ------------------------------------------------------------------ 5. one exception hierarchy
def _error_classes():
    from cosim.errors import CosimError, DivergenceError, StepDiscarded
    from cosim.machine.hydraulics import CompilerNotFoundError, HydraulicsError
    from cosim.multibody import KernelBuildError, ModelFileError, SimulationError
    from fmu_build.circuit import CircuitError
    from fmu_build.compile import BuildError
    from fmu_build.table import TableError
    from fmu_build.validate import ElfError

    return {
        CosimError: (InputError, Exception),
        DivergenceError: (CosimError, Exception),
        StepDiscarded: (CosimError, Exception),
        ModelFileError: (InputError, ValueError),
        SimulationError: (RunFailure, RuntimeError),
        KernelBuildError: (BuildFailure, RuntimeError),
        HydraulicsError: (RunFailure, RuntimeError),
        CompilerNotFoundError: (BuildFailure, RuntimeError),
        ElfError: (BuildFailure, ValueError),
        TableError: (InputError, ValueError),
        CircuitError: (TableError, ValueError),
        BuildError: (BuildFailure, RuntimeError),
    }


def test_every_error_class_is_a_hydrocosim_error_keeping_its_builtin_base():
    for cls, bases in _error_classes().items():
        assert issubclass(cls, HydrocosimError) and all(issubclass(cls, b) for b in bases), cls


def test_the_exit_code_follows_the_kind_of_error():
    from cosim.errors import CosimError, DivergenceError
    from fmu_build.compile import BuildError
    from fmu_build.table import TableError

    assert exit_code_of(TableError("x")) == exit_code_of(CosimError("x")) == 2
    assert exit_code_of(BuildError("x")) == 1
    assert exit_code_of(DivergenceError("x", 1.0, "p", 1e9)) == 3
    assert exit_code_of(KeyboardInterrupt()) == 130


def test_fmu_errors_module_imports_without_numpy_or_cosim():
    code = (
        "import sys, fmu_build.errors, fmu_build.clitools; sys.exit(any(m in sys.modules for m in ('numpy', 'cosim')))"
    )
    assert subprocess.run([sys.executable, "-c", code], timeout=60).returncode == 0


@pytest.mark.parametrize("how", ["flag", "env"])
def test_debug_shows_the_traceback_then_the_message(how, tmp_path, monkeypatch, capsys):
    argv = ["run", "--model", str(tmp_path / "none.toml"), "-o", str(tmp_path / "o"), "--no-plots"]
    assert cosim_main(argv) == 2
    plain = capsys.readouterr().err
    assert one_message(plain)
    if how == "flag":
        argv.insert(1, "--debug")
    else:
        monkeypatch.setenv("HYDROCOSIM_DEBUG", "1")
    assert cosim_main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("Traceback") and err.endswith(plain)


def test_fmu_build_debug_flag(capsys):
    assert fmu_main(["--debug", "no-such-model"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" in err and err.splitlines()[-1].startswith("fmu-build: error: unknown model")


# ------------------------------------------------------------------ 6. the shipped example input
def test_example_commands_file_is_shipped_as_package_data():
    from hydrocosim_models import MODELS_DIR

    path = MODELS_DIR / "example_commands.csv"
    assert path.read_text().splitlines()[0] == "time,lift.u,tilt.u"


def test_example_commands_drive_a_run(jib_fmu, tmp_path, capsys):
    from cosim.machine.inputs import read_commands_csv
    from cosim.output.results import read_results
    from hydrocosim_models import MODELS_DIR

    out = tmp_path / "o"
    code = cosim_main(
        [
            "run",
            "--fmu",
            str(jib_fmu),
            "--input",
            "example:commands",
            "--duration",
            "0.5",
            "-o",
            str(out),
            "--no-plots",
            "--no-progress",
        ]
    )
    assert code == 0, capsys.readouterr().err
    got = read_results(out / "results.csv")
    assert got["time"][-1] == pytest.approx(0.5)
    import numpy as np

    want = read_commands_csv(MODELS_DIR / "example_commands.csv").sample(["lift.u", "tilt.u"], got["time"])
    np.testing.assert_allclose(np.column_stack([got["lift.u"], got["tilt.u"]]), want, atol=1e-9)
    assert got["lift_joint"][-1] > got["lift_joint"][0]  # a positive lift command raises the boom


def test_an_unknown_example_names_the_shipped_ones(tmp_path, capsys):
    assert cosim_main(["run", "--input", "example:nothing", "-o", str(tmp_path / "o"), "--no-plots"]) == 2
    err = capsys.readouterr().err
    assert one_message(err) and "example:commands" in err


def test_cosim_run_without_a_c_compiler_is_a_build_failure_exit_1(jib_fmu, tmp_path):
    """First use on a machine without a compiler (a fresh compile cache): one line saying so,
    exit 1 (a build failed), not exit 2 (bad input), and no output folder."""
    import os

    env = {**os.environ, "PATH": str(tmp_path / "empty"), "HYDROCOSIM_CACHE": str(tmp_path / "cache")}
    env.pop("CC", None)
    out = tmp_path / "out"
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "cosim",
            "run",
            "--fmu",
            str(jib_fmu),
            "--duration",
            "0.1",
            "--no-plots",
            "--no-progress",
            "-o",
            str(out),
        ],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )
    assert result.returncode == 1, result.stderr
    assert "C compiler" in result.stderr and result.stderr.count("\n") == 1, result.stderr
    assert "Traceback" not in result.stderr and not out.exists()


# ---- bad input that names what was meant ---------------------------------------------------


def test_a_misspelled_option_gets_the_option_it_was_meant_to_be(tmp_path, capsys):
    assert cosim_main(["run", "--durration", "2", "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "unrecognized arguments: --durration 2" in err and "did you mean --duration?" in err
    assert not (tmp_path / "out").exists()


def test_a_time_with_a_unit_is_refused_with_the_hint_that_times_are_seconds(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        cosim_main(["run", "--duration", "2s", "-o", str(tmp_path / "out")])
    assert e.value.code == 2
    assert "'2s' is not a number of seconds: give seconds as a plain number" in capsys.readouterr().err


def test_a_parameter_out_of_range_names_its_unit_and_the_range_in_bar(jib_fmu, tmp_path, capsys):
    code = cosim_main(
        ["run", "--fmu", str(jib_fmu), "--set", "pump.p=100", "--duration", "0.01", "-o", str(tmp_path / "out")]
    )
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err
    assert "pump.p = 100 Pa is out of range: allowed" in err and "bar)" in err
    assert not (tmp_path / "out").exists()


def test_validating_a_file_that_does_not_exist_is_bad_input(tmp_path, capsys):
    assert fmu_main(["--validate", str(tmp_path / "missing.fmu")]) == 2
    assert "missing.fmu: no such file" in capsys.readouterr().err
