"""`fmu-build`: start values and GUIDs of built FMUs, and bad input refused cleanly."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from conftest import MSD_TABLE
from fmpy import read_model_description

from fmu_build.cli import main


def start_of(fmu: Path, name: str) -> str:
    md = read_model_description(str(fmu), validate=False)
    return next(v.start for v in md.modelVariables if v.name == name)


def guid_of(fmu: Path) -> str:
    return read_model_description(str(fmu), validate=False).guid


def test_set_changes_the_start_value_and_the_guid(jib_fmu, tmp_path, capsys):
    assert main(["jib-hydraulics", "-o", str(tmp_path), "--set", "pump.p=6e6", "--set", "lift.areaA=0.002"]) == 0
    fmu = tmp_path / "jib_hydraulics.fmu"
    assert str(fmu) in capsys.readouterr().out
    assert float(start_of(fmu, "pump.p")) == 6e6 and float(start_of(fmu, "lift.areaA")) == 0.002
    assert float(start_of(jib_fmu, "pump.p")) != 6e6
    assert guid_of(fmu) != guid_of(jib_fmu)


def test_oil_presets_give_one_fmu_and_one_guid_per_oil(tmp_path):
    guids = {}
    for oil, fraction in (("3.45", 0.0345), ("4.4", 0.044)):
        assert main(["jib-hydraulics", "-o", str(tmp_path), "--oil", oil]) == 0
        fmu = tmp_path / f"jib_hydraulics_oil-{oil}.fmu"
        assert float(start_of(fmu, "oil.airFraction")) == fraction
        guids[oil] = guid_of(fmu)
    assert len(set(guids.values())) == 2


def assert_refused(tmp_path, capsys, argv, *expected):
    out = tmp_path / "out"
    code = main([*argv, "-o", str(out)])
    err = capsys.readouterr().err
    assert code != 0
    for text in expected:
        assert text in err, err
    assert not out.exists() or not any(out.iterdir())  # nothing half-written
    return err


@pytest.mark.parametrize(
    "argv, expected",
    [
        (["jib-hydraulics", "--set", "pump.pp=1e7"], ("unknown parameter 'pump.pp'", "did you mean pump.p")),
        (["jib-hydraulics", "--set", "oil.airFraction=1.5"], ("oil.airFraction", "out of range", "0 … 0.99")),
        (["jib-hydraulics", "--set", "lift.deadVolumeA=-1e-5"], ("lift.deadVolumeA", "out of range", "m3")),
        (["jib-hydraulics", "--set", "pump.p=nan"], ("pump.p", "not a finite number")),
        (["jib-hydraulics", "--set", "pump.p"], ("expected NAME=VALUE",)),
        (["jib-hydraulics", "--set", "pump.p=high"], ("'high' is not a number", "pump.p")),
        (["jib-hydraulics", "--set", "lift.pA=1e6"], ("lift.pA is a output",)),
        (["jib-hydraulics", "--oil", "2.5"], ("--oil 2.5", "allowed: 1.9, 3.45, 4.4")),
        (["jib-hydraulics", "--preset", "oil-9"], ("unknown preset 'oil-9'", "oil-1.9")),
        (["jib-hydrolics"], ("unknown model 'jib-hydrolics'", "did you mean jib-hydraulics")),
        (["jib-hydraulics", "--set", "hose.compliant=2"], ("hose.compliant = 2 is not a Boolean", "0 or 1")),
        (["jib-hydraulics", "--set", "oil.model=2.5"], ("oil.model", "whole number", "0 … 3")),
        # in range one by one, inconsistent together: the model's own initialization check, run at build time
        (
            ["jib-hydraulics", "--set", "lift.x=0.7"],
            ("could not initialize", "lift.x = 0.7", "[0, 0.5] m (lift.stroke)"),
        ),
        (
            ["jib-hydraulics", "--set", "pump.reliefPressure=5e6"],
            ("could not initialize", "pump.reliefPressure", "must be >= pump.p"),
        ),
    ],
)
def test_bad_input_is_one_clear_message_and_nothing_written(tmp_path, capsys, argv, expected):
    assert_refused(tmp_path, capsys, argv, *expected)


def test_an_fmu_that_initializes_but_cannot_step_is_built_with_a_warning(tmp_path, capsys):
    """A lumped supply node of 1e-10 m3 is so stiff that a 1 ms doStep would need more than
    the 100000 RK4 sub-steps a step may take: Co-Simulation refuses to step, Model Exchange
    is fine, so the FMU is written and the warning gives the model's reason (the bounded-work
    refusal: the sub-step count, the limit and the way out). The default 1 cm3 lumped node
    steps under the sub-step law: no warning."""
    assert main(["jib-hydraulics", "-o", str(tmp_path), "--set", "supply.method=0", "--set", "supply.V=1e-10"]) == 0
    err = capsys.readouterr().err
    assert "warning" in err and "refuses a step of 0.001 s" in err and "Model Exchange is unaffected" in err
    for part in (
        "h = 0.001 s would take 1.28e+07 RK4 sub-steps",
        "solver.stabilitySafety 0.5",
        "at most 100000 allowed per doStep",
        "lumped node supply.p",
        "supply.method = 1",
    ):
        assert part in err, (part, err)
    assert (tmp_path / "jib_hydraulics.fmu").is_file()
    assert main(["jib-hydraulics", "-o", str(tmp_path), "--name", "lumped.fmu", "--set", "supply.method=0"]) == 0
    assert "warning" not in capsys.readouterr().err
    assert (tmp_path / "lumped.fmu").is_file()


def test_output_folder_that_is_a_file_is_one_clear_error(tmp_path, capsys):
    blocker = tmp_path / "blocker"
    blocker.write_text("not a folder")
    for target in (blocker, blocker / "sub"):
        assert main(["jib-hydraulics", "-o", str(target)]) == 1
        assert f"{blocker} is a file, not a folder" in capsys.readouterr().err
    assert blocker.read_text() == "not a folder"


def test_write_failure_removes_the_folders_it_created(tmp_path, capsys, monkeypatch):
    """A write error after the build (disk full, permissions) leaves no new empty folders."""
    import fmu_build.build as build

    real_copy = build.shutil.copyfile

    def failing_copy(source, target, **kwargs):
        if ".partial-" in str(target):  # the copy into the output folder
            raise OSError(28, "No space left on device")
        return real_copy(source, target, **kwargs)

    monkeypatch.setattr(build.shutil, "copyfile", failing_copy)
    target = tmp_path / "new" / "deeper"
    assert main(["jib-hydraulics", "-o", str(target)]) == 1
    assert "No space left on device" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_failing_compile_leaves_nothing(tmp_path, capsys):
    broken = tmp_path / "broken"
    shutil.copytree(MSD_TABLE.parent, broken)
    source = broken / "msd_model.c"
    source.write_text(source.read_text().replace("return 0;", "return 0", 1))
    err = assert_refused(tmp_path, capsys, [str(broken / MSD_TABLE.name)], "compiling", "msd_model.c")
    assert "error" in err


def test_missing_compiler_is_reported(tmp_path):
    env = {**os.environ, "PATH": str(tmp_path / "empty")}  # no cc, gcc or clang
    env.pop("CC", None)
    out = tmp_path / "out"
    result = subprocess.run(
        [sys.executable, "-m", "fmu_build", str(MSD_TABLE), "-o", str(out)],
        capture_output=True,
        text=True,
        env=env,
        timeout=60,
    )
    assert result.returncode != 0
    assert "no C compiler found" in result.stderr
    assert not out.exists()


def test_validate_accepts_a_good_fmu_and_catches_a_foreign_model_description(jib_fmu, tmp_path, capsys):
    assert main(["--validate", str(jib_fmu)]) == 0
    assert "valid" in capsys.readouterr().out
    forged = tmp_path / "forged.fmu"
    old, new = guid_of(jib_fmu), "{00000000-1111-4222-8333-444444444444}"
    with zipfile.ZipFile(jib_fmu) as source, zipfile.ZipFile(forged, "w") as target:
        for item in source.infolist():
            data = source.read(item)
            if item.filename == "modelDescription.xml":
                data = data.replace(old.encode(), new.encode())
            if item.filename.startswith("sources/") and item.filename.endswith("valve.c"):
                continue  # and a source file goes missing
            target.writestr(item, data)
    assert main(["--validate", str(forged)]) == 1
    out = capsys.readouterr().out
    assert "does not contain the GUID" in out and "valve.c" in out


def test_list_and_help_document_models_parameters_and_options(capsys):
    assert main(["--list", "jib-hydraulics"]) == 0
    listing = capsys.readouterr().out
    assert "oil-3.45" in listing and "oil.airFraction" in listing and "0 … 0.99" in listing
    with pytest.raises(SystemExit) as exit_info:
        main(["--help"])
    assert exit_info.value.code == 0
    text = capsys.readouterr().out
    for option in ("--set NAME=VALUE", "--oil", "--preset", "--list", "--validate", "-o DIR"):
        assert option in text


def test_console_script_and_module_entry_point():
    script = shutil.which("fmu-build", path=f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}")
    assert script, "console script fmu-build not installed"
    for command in ([script, "--help"], [sys.executable, "-m", "fmu_build", "--help"]):
        result = subprocess.run(command, capture_output=True, text=True, timeout=60)
        assert result.returncode == 0 and "fmu-build" in result.stdout
