"""Hostile and broken input to `cosim` / `fmu-build`: one message naming the thing and the
limit or cause, exit code 2 (141 for a closed pipe), no traceback, and quickly."""

import subprocess
import sys
import zipfile

import pytest

from cosim.cli.main import main
from cosim.machine import limits
from hydrocosim_models import model_path


def run_cli(capsys, *args):
    code = main(list(args))
    out = capsys.readouterr()
    return code, out.out, out.err


def one_message(err: str) -> bool:
    return err.count("\n") == 1 and "Traceback" not in err and err.startswith("cosim: error: ")


@pytest.fixture
def jib_text():
    return model_path("jib_crane").read_text()


@pytest.mark.parametrize("kind", ["array", "inline-table"])
def test_model_nested_100000_deep_is_refused_at_once(tmp_path, capsys, jib_text, kind):
    f = tmp_path / "deep.toml"
    deep = "[" * 100_000 + "]" * 100_000 if kind == "array" else "{a = " * 100_000 + "1" + "}" * 100_000
    f.write_text(jib_text + f"\n[cosim.deep]\nx = {deep}\n")  # 200 kB, under the size limit
    code, _, err = run_cli(capsys, "run", "--model", str(f), "--no-progress")
    assert code == 2 and one_message(err), err
    assert str(f) in err and f"nested more than {limits.MODEL_MAX_NESTING} deep" in err


def test_model_with_a_100000_part_dotted_key_is_refused_at_once(tmp_path, capsys, jib_text):
    f = tmp_path / "dotted.toml"
    f.write_text("[" + ".".join(f"k{i}" for i in range(100_000)) + "]\nx = 1\n" + jib_text)
    code, _, err = run_cli(
        capsys, "run", "--model", str(f), "--no-progress"
    )  # refused before tomllib's slow parse of it
    assert code == 2 and one_message(err) and "dotted key" in err and "line 1" in err, err


def test_model_file_above_the_size_limit_is_refused_before_parsing(tmp_path, capsys, jib_text):
    f = tmp_path / "big.toml"
    f.write_text(jib_text + "\n" + "# padding\n" * (limits.MODEL_FILE_MAX_BYTES // 10 + 1))
    code, _, err = run_cli(capsys, "run", "--model", str(f), "--no-progress")
    assert code == 2 and one_message(err) and "larger than the limit of 1 MiB" in err, err


def test_model_with_too_many_bodies_is_refused_naming_the_count(tmp_path, capsys):
    n = limits.MODEL_MAX_ELEMENTS + 1
    f = tmp_path / "many.toml"
    f.write_text("".join(f'[[bodies]]\nname = "b{i}"\nmass = 1.0\n' for i in range(n)))  # and no [cosim]
    code, _, err = run_cli(capsys, "run", "--model", str(f), "--no-progress")
    assert code == 2 and one_message(err), err
    assert f"{n} bodies; the limit is {limits.MODEL_MAX_ELEMENTS} bodies" in err


def test_model_without_cosim_table_refused_before_the_model_is_built(tmp_path, capsys, monkeypatch):
    import cosim.multibody as mb

    f = tmp_path / "plain.toml"
    f.write_text('[[bodies]]\nname = "b"\nmass = 1.0\n')
    monkeypatch.setattr(mb, "load_model", lambda *a, **k: pytest.fail("the model was parsed"))
    code, _, err = run_cli(capsys, "run", "--model", str(f), "--no-progress")
    assert code == 2 and one_message(err) and "no [cosim] table" in err, err


def test_commands_csv_above_the_size_limit_refused_without_reading(tmp_path, capsys, jib_fmu):
    f = tmp_path / "huge.csv"
    with open(f, "wb") as fh:  # sparse: 1 GiB long, no disk used
        fh.write(b"time,lift.u\n")
        fh.truncate(1 << 30)
    code, _, err = run_cli(
        capsys, "run", "--fmu", str(jib_fmu), "--input", str(f), "-o", str(tmp_path / "o"), "--no-progress"
    )
    assert code == 2 and one_message(err) and "1.02e+03 MiB is larger than the limit of 64 MiB" in err, err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    "content, message",
    [
        (b"time,lift.u\n0," + b"1" * 200_000 + b"\n", "line 2: not a readable CSV row"),
        (b"time,lift.u\n0,0\n\xff\xfe,1\n", "not UTF-8 text"),
    ],
)
def test_broken_commands_csv_one_message(tmp_path, capsys, jib_fmu, content, message):
    f = tmp_path / "bad.csv"
    f.write_bytes(content)
    code, _, err = run_cli(
        capsys, "run", "--fmu", str(jib_fmu), "--input", str(f), "-o", str(tmp_path / "o"), "--no-progress"
    )
    assert code == 2 and one_message(err) and message in err and str(f) in err, err


def test_commands_csv_rows_read_into_arrays(tmp_path):
    from cosim.machine.inputs import read_commands_csv

    f = tmp_path / "c.csv"
    f.write_text("time,lift.u\n" + "".join(f"{0.001 * k},{(k % 7) - 3}\n" for k in range(5000)))
    table = read_commands_csv(f).signals["lift.u"]
    assert table.times.dtype == float and table.times.shape == (5000,) and not table.times.flags.writeable


def test_fmu_without_a_binary_for_this_platform(tmp_path, capsys, jib_fmu):
    bad = tmp_path / "no_linux.fmu"
    with zipfile.ZipFile(jib_fmu) as src, zipfile.ZipFile(bad, "w") as dst:
        for item in src.infolist():
            if not item.filename.startswith("binaries/linux64/"):
                dst.writestr(item, src.read(item))
    code, _, err = run_cli(
        capsys, "run", "--fmu", str(bad), "--duration", "0.1", "-o", str(tmp_path / "o"), "--no-progress"
    )
    assert code == 2 and one_message(err), err
    assert str(bad) in err and "no binary for this platform (linux64" in err
    assert not (tmp_path / "o").exists()


def test_output_path_that_is_a_file(tmp_path, capsys, jib_fmu):
    f = tmp_path / "taken"
    f.write_text("mine\n")
    for target, message in ((f, "exists and is not a folder"), (f / "sub", "is a file, not a folder")):
        code, _, err = run_cli(
            capsys, "run", "--fmu", str(jib_fmu), "--duration", "0.1", "-o", str(target), "--no-progress"
        )
        assert code == 2 and one_message(err) and str(target) in err and message in err, err
    assert f.read_text() == "mine\n"


def test_output_folder_that_cannot_be_written(tmp_path, capsys, jib_fmu, monkeypatch):
    import os

    ro = tmp_path / "ro"
    ro.mkdir()
    real = os.access
    # root may write anywhere; stand in for a read-only folder the way the check sees it
    monkeypatch.setattr(os, "access", lambda p, mode: False if str(p) == str(ro) else real(p, mode))
    code, _, err = run_cli(
        capsys, "run", "--fmu", str(jib_fmu), "--duration", "0.1", "-o", str(ro / "out"), "--no-progress"
    )
    assert code == 2 and one_message(err) and f"cannot write into {ro}" in err, err


def test_output_folder_holding_other_files_is_not_replaced(tmp_path, capsys, jib_fmu):
    (tmp_path / "notes.txt").write_text("keep me\n")
    code, _, err = run_cli(
        capsys, "run", "--fmu", str(jib_fmu), "--duration", "0.1", "-o", str(tmp_path), "--no-progress", "--no-plots"
    )
    assert code == 2 and one_message(err) and "'notes.txt', which no run wrote" in err, err
    assert (tmp_path / "notes.txt").read_text() == "keep me\n"


@pytest.mark.parametrize("tool", ["cosim", "fmu-build"])
def test_output_into_a_closed_pipe_ends_quietly(tool, jib_fmu, tmp_path):
    argv = (
        [
            sys.executable,
            "-m",
            "cosim",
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
        if tool == "cosim"
        else [sys.executable, "-c", "import sys; from fmu_build.cli import main; sys.exit(main())", "--list"]
    )
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()  # the reader (`| head`) has gone before the first write
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=60) == 141 and err == "", err
