"""The `cosim` command, from real short runs (the sweep presets: tests/test_presets.py)."""

import numpy as np
import pytest

import cosim
from cosim.cli.main import main

PRESETS = ("oil-1.9", "oil-3.45", "oil-4.4")


@pytest.fixture(scope="module")
def oil_fmus(build_fmu_factory):
    return {p: build_fmu_factory("jib-hydraulics", preset=p) for p in PRESETS}


def test_cosim_run_builds_its_fmu_when_missing(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("HYDROCOSIM_FMU_CACHE", str(tmp_path / "cache"))
    code = main(["run", "--duration", "0.3", "-o", str(tmp_path / "out"), "--no-progress", "--no-plots"])
    out = capsys.readouterr()
    assert code == 0, out.err
    assert "building FMU" in out.err and list((tmp_path / "cache").glob("jib_hydraulics_oil-1.9-*.fmu"))
    assert "real time" in out.out and (tmp_path / "out" / "results.csv").is_file()
    # `cosim run` with no options is the full default run (10 s, plots) and reuses the cached FMU
    monkeypatch.chdir(tmp_path)
    assert main(["run"]) == 0
    out = capsys.readouterr()
    assert "building FMU" not in out.err and "simulated 10 s" in out.out
    for name in ("results.csv", "summary.json", "time_series.png", "machine.png"):
        assert (tmp_path / "results" / "run" / name).stat().st_size > 0


@pytest.mark.parametrize(
    "args, message",
    [
        (["--macro-step", "0"], "macro step 0 s must be > 0"),
        (["--macro-step", "1", "--duration", "0.5"], "larger than the run"),
        (["--scheme", "zigzag"], "coupling 'zigzag' unknown"),
        (["--input", "lift.u=ramp:1"], "expected VALVE=step"),
        (["--input", "boom.u=step:1"], "not valve commands"),
        (["--model", "/nonexistent/model.toml"], "no such file"),
    ],
)
def test_cli_bad_input_one_message_exit_2(oil_fmus, tmp_path, capsys, args, message):
    code = main(
        [
            "run",
            "--fmu",
            str(oil_fmus["oil-1.9"]),
            "--duration",
            "0.2",
            "-o",
            str(tmp_path),
            "--no-progress",
            "--no-plots",
        ]
        + args
    )
    err = capsys.readouterr().err
    assert code == 2 and message in err and err.count("\n") == 1


def test_cli_bad_input_file(oil_fmus, tmp_path, capsys):
    f = tmp_path / "in.csv"
    f.write_text("time,lift.u\n0,0\n1,5\n0.5,5\n")
    code = main(
        ["run", "--fmu", str(oil_fmus["oil-1.9"]), "--input", str(f), "-o", str(tmp_path / "o"), "--no-progress"]
    )
    assert code == 2 and "does not increase" in capsys.readouterr().err


def test_cli_csv_input_drives_the_run(oil_fmus, tmp_path, capsys):
    f = tmp_path / "in.csv"
    f.write_text("time,lift.u,tilt.u\n0,0,0\n0.1,0,0\n0.2,-10,10\n1,-10,10\n")
    code = main(
        [
            "run",
            "--fmu",
            str(oil_fmus["oil-1.9"]),
            "--input",
            str(f),
            "--duration",
            "1",
            "-o",
            str(tmp_path / "o"),
            "--no-progress",
            "--no-plots",
        ]
    )
    assert code == 0, capsys.readouterr().err
    got = cosim.output.results.read_results(tmp_path / "o" / "results.csv")
    assert got["lift_joint"][-1] < got["lift_joint"][0] and got["tilt_joint"][-1] > got["tilt_joint"][0]
    assert np.interp(0.15, got["time"], got["lift.u"]) == pytest.approx(-5.0)


def test_progress_bar_reaches_the_end():
    import io

    from cosim.output.progress import Progress

    buf = io.StringIO()
    bar = Progress(2.0, label="cosim ", stream=buf)
    bar.update(1.0, force=True)
    bar.update(2.0, "50× real time", force=True)
    bar.close()
    text = buf.getvalue()
    assert " 50.0% " in text and "100.0% 2/2 s  50× real time" in text and text.endswith("\n")
