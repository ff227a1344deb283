"""Runs and results: a refused run leaves the previous results as they were, a folder
holds one run, a second run into a used folder is refused, memory is bounded, and
Ctrl-C (real SIGINT, to the process or its group) keeps every finished case."""

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import cosim
from cosim.cli.main import main
from cosim.output.results import OutputFolder, RowKeeper, read_results

PRESETS = ("oil-1.9", "oil-3.45", "oil-4.4")


def snapshot(folder: Path) -> dict:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


@pytest.fixture(scope="module")
def used_folder(jib_fmu, tmp_path_factory):
    """A folder holding one good run with plots (made once, copied per test)."""
    out = tmp_path_factory.mktemp("good") / "ox"
    assert main(["run", "--fmu", str(jib_fmu), "--duration", "0.3", "-o", str(out), "--no-progress"]) == 0
    return out


@pytest.fixture
def ox(used_folder, tmp_path):
    target = tmp_path / "ox"
    shutil.copytree(used_folder, target)
    return target


@pytest.mark.parametrize("bad", ["header", "valve", "record-every"])
def test_a_refused_run_leaves_the_previous_results(ox, jib_fmu, tmp_path, capsys, bad):
    before = snapshot(ox)
    assert {"results.csv", "summary.json", "time_series.png", "machine.png"} <= set(before)
    csv = tmp_path / "hdr.csv"
    csv.write_text("time,bogus.u\n0,0\n1,1\n")
    extra = {
        "header": ["--input", str(csv)],
        "valve": ["--input", "bogus.u=step:10"],
        "record-every": ["--record-every", "0"],
    }[bad]
    capsys.readouterr()
    code = main(["run", "--fmu", str(jib_fmu), "--duration", "0.2", "-o", str(ox), "--no-progress"] + extra)
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1, err
    assert snapshot(ox) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["hdr.csv", "ox"]  # no partial folder, no lock left


@pytest.mark.parametrize("bad", ["valve", "record-every"])
def test_a_refused_monolithic_run_leaves_the_previous_results(ox, tmp_path, capsys, bad):
    """The monolithic coupling writes through the same working folder as co-simulation."""
    before = snapshot(ox)
    extra = {"valve": ["--input", "bogus.u=step:10"], "record-every": ["--record-every", "0"]}[bad]
    capsys.readouterr()
    code = main(["run", "--coupling", "monolithic", "--duration", "0.2", "-o", str(ox), "--no-progress"] + extra)
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1, err
    assert snapshot(ox) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ox"]  # no partial folder, no lock left


def test_a_monolithic_run_replaces_the_folder_whole(ox):
    assert (
        main(["run", "--coupling", "monolithic", "--duration", "0.2", "-o", str(ox), "--no-progress", "--no-plots"])
        == 0
    )
    # --no-plots leaves out the PNGs; the report stays (--no-report turns it off)
    assert sorted(p.name for p in ox.iterdir()) == ["report.html", "results.csv", "summary.json"]
    assert json.loads((ox / "summary.json").read_text())["coupling"] == "monolithic"


@pytest.mark.parametrize("command", ["compare-coupling", "small-volume"])
def test_a_study_into_a_folder_of_other_files_is_refused_before_it_computes(command, tmp_path, capsys):
    """compare-coupling and small-volume write through a working folder too: their output
    folder is checked first, and one holding files no run wrote is never replaced."""
    target = tmp_path / "mine"
    target.mkdir()
    (target / "notes.txt").write_text("mine")
    capsys.readouterr()
    assert main([command, "-o", str(target), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "notes.txt" in err and err.count("\n") == 1, err
    assert sorted(p.name for p in target.iterdir()) == ["notes.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine"]


def test_a_run_without_plots_replaces_the_folder_whole(ox, jib_fmu):
    assert main(["run", "--fmu", str(jib_fmu), "--duration", "0.2", "-o", str(ox), "--no-progress", "--no-plots"]) == 0
    # the report is on by default, --no-plots leaves only the PNGs out
    assert sorted(p.name for p in ox.iterdir()) == ["report.html", "results.csv", "summary.json"]
    summary = json.loads((ox / "summary.json").read_text())
    assert summary["simulated_time_s"] == pytest.approx(0.2)
    assert read_results(ox / "results.csv")["time"][-1] == pytest.approx(0.2)


def test_a_second_run_into_a_folder_in_use_is_refused(ox, jib_fmu, capsys):
    before = snapshot(ox)
    holder = OutputFolder(ox).open()  # another run holding the folder
    try:
        code = main(["run", "--fmu", str(jib_fmu), "--duration", "0.2", "-o", str(ox), "--no-progress"])
        err = capsys.readouterr().err
        assert code == 2 and err.count("\n") == 1 and "is in use by another run" in err, err
        assert f"process {os.getpid()}" in err
    finally:
        holder.discard()
    assert snapshot(ox) == before
    assert (
        main(["run", "--fmu", str(jib_fmu), "--duration", "0.2", "-o", str(ox), "--no-progress", "--no-plots"]) == 0
    )  # free again


def test_row_keeper_is_bounded_and_keeps_exact_extremes():
    rng = np.random.default_rng(1)
    rows = rng.normal(size=(100_003, 3))
    rows[:, 0] = np.arange(rows.shape[0])
    keep = RowKeeper(3, max_rows=1000)
    for k in range(0, rows.shape[0], 137):
        keep.add(rows[k : k + 137])
    data = keep.data()
    assert 500 <= data.shape[0] <= 1001 and keep.rows_seen == rows.shape[0]
    assert np.all(np.diff(data[:, 0]) > 0) and data[0, 0] == 0 and data[-1, 0] == rows.shape[0] - 1
    assert len(set(np.diff(data[:-1, 0]))) == 1  # evenly spaced (every stride-th row)
    assert np.array_equal(keep.maxima, rows.max(axis=0)) and np.array_equal(keep.minima, rows.min(axis=0))


def test_a_long_run_keeps_bounded_rows_in_memory_and_every_row_on_disk(jib_fmu, tmp_path, monkeypatch):
    """Smoke version of scripts/probe_long_run.py: the memory bound made small instead of
    the run made long; the summary stays exact (peaks over every row, final row)."""
    import cosim.api as api

    monkeypatch.setattr(api, "MEMORY_ROWS", 400)
    r = cosim.run_cosim(fmu=jib_fmu, duration=3.0, output_dir=tmp_path / "o", progress=False, plots=True)
    full = read_results(tmp_path / "o" / "results.csv")
    assert full["time"].size == 3001 == r.summary["rows_recorded"]
    assert r.data.shape[0] <= 401 and r.summary["rows_in_memory"] == r.data.shape[0]
    assert r.time[-1] == full["time"][-1]
    assert r["lift_joint"][-1] == pytest.approx(full["lift_joint"][-1], rel=1e-9)  # CSV: 10 digits
    for name, peak in r.summary["peak_pressures_bar"].items():
        assert peak == pytest.approx(np.max(full[name]) / 1e5, rel=1e-9)
    assert (tmp_path / "o" / "time_series.png").is_file()


def test_commands_sampled_per_chunk_give_the_same_run(jib_fmu, monkeypatch):
    import cosim.stepping.master as master

    inputs = {"lift.u": cosim.Sine(8.0, 3.0), "tilt.u": cosim.Step(-5.0, 0.05, 0.2)}
    ref = cosim.run_cosim(fmu=jib_fmu, duration=0.3, inputs=inputs, progress=False)
    monkeypatch.setattr(master, "CHUNK_STEPS", 7)
    got = cosim.run_cosim(fmu=jib_fmu, duration=0.3, inputs=inputs, progress=False)
    assert np.array_equal(ref.data, got.data)


# ----------------------------------------------------------------------------- Ctrl-C
def interrupt_when(argv, ready, group: bool, timeout: float = 120.0):
    """Start `cosim …` in its own session, wait until ready() (polled), send SIGINT to it
    (or its process group), return (exit code, stderr). Bounded by timeout."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "cosim"] + argv,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + timeout
        while not ready():
            assert proc.poll() is None, proc.communicate(timeout=30)
            assert time.monotonic() < deadline, "never ready"
            time.sleep(0.05)
        if group:
            os.killpg(proc.pid, signal.SIGINT)
        else:
            proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=timeout)
        return proc.returncode, err
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def test_ctrl_c_during_a_run_moves_the_partial_run_into_place(jib_fmu, tmp_path):
    out = tmp_path / "ox"

    def rows_written():
        return any(p.stat().st_size > 20_000 for p in tmp_path.glob(".ox.partial-*/results.csv"))

    code, err = interrupt_when(
        ["run", "--fmu", str(jib_fmu), "--duration", "600", "-o", str(out), "--no-progress"], rows_written, group=False
    )
    assert code == 130 and "Traceback" not in err, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["stopped"].startswith("interrupted at t = ")
    rows = read_results(out / "results.csv")
    assert rows["time"][-1] == pytest.approx(summary["simulated_time_s"])
    assert (out / "time_series.png").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ox"]


@pytest.fixture
def fmu_cache(build_fmu_factory, tmp_path_factory, monkeypatch):
    """A cache folder with the oils' FMUs under the names cosim looks for (built once per session)."""
    from cosim.fmi.fmu_cache import fmu_fingerprint

    folder = tmp_path_factory.mktemp("fmu-cache")
    for p in ("oil-1.9", "oil-4.4"):
        digest, table = fmu_fingerprint("jib-hydraulics", p, None)
        shutil.copy(build_fmu_factory("jib-hydraulics", preset=p), folder / f"{table.identifier}_{p}-{digest}.fmu")
    monkeypatch.setenv("HYDROCOSIM_FMU_CACHE", str(folder))
    return folder


@pytest.mark.parametrize(
    "command, group",
    [
        (["sweep-air", "--oils", "oil-1.9,oil-4.4"], False),
        (["freq-response", "--oils", "oil-1.9", "--frequencies", "1,2,3", "--no-refine"], True),
    ],
    ids=["sweep-air-parent", "freq-response-process-group"],
)
def test_ctrl_c_during_a_sweep_keeps_every_finished_case(fmu_cache, tmp_path, command, group):
    out = tmp_path / "sw"

    def one_case_finished():  # the other cases are then running or waiting (two workers)
        return any(tmp_path.glob(".sw.partial-*/*/case.json"))

    code, err = interrupt_when(
        command + ["--duration", "6", "--jobs", "2", "-o", str(out), "--no-progress"], one_case_finished, group=group
    )
    assert "Traceback" not in err, err
    n_cases = 2 if command[0] == "sweep-air" else 3
    finished = sorted(p.parent.name for p in out.glob("*/case.json"))
    table = json.loads((out / "table.json").read_text())
    assert finished and len(table) == len(finished)  # every finished case, no other
    for case in out.iterdir():
        # every case folder is one consistent run (a hidden .partial folder is no case folder:
        # a case stopped in its set-up, before its first row, can leave one; docs/reliability.md)
        if case.is_dir() and not case.name.startswith("."):
            summary = json.loads((case / "summary.json").read_text())
            assert (summary["stopped"] is None) == (case.name in finished)
            assert read_results(case / "results.csv")["time"][-1] == pytest.approx(summary["simulated_time_s"])
    assert code == (0 if len(finished) == n_cases else 130)
    text = (out / "table.md").read_text()
    assert (f"interrupted: {len(finished)} of {n_cases} cases finished" in text) == (len(finished) < n_cases)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sw"]


def test_ctrl_c_while_a_finished_run_writes_its_plots_waits_for_them(jib_fmu, tmp_path, monkeypatch, capsys):
    import cosim.output.plots as plots

    real = plots.plot_run

    def interrupted_plot(*args, **kwargs):
        os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C arrives while plotting
        time.sleep(0.05)
        return real(*args, **kwargs)

    monkeypatch.setattr(plots, "plot_run", interrupted_plot)
    code = main(["run", "--fmu", str(jib_fmu), "--duration", "0.2", "-o", str(tmp_path / "o"), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 0 and "after the run had finished" in err, err
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summary["stopped"] is None and (tmp_path / "o" / "machine.png").is_file()


def test_ctrl_c_after_the_last_case_of_a_sweep_is_not_an_interruption(build_fmu_factory, tmp_path, monkeypatch):
    import cosim.output.plots as plots

    real = plots.plot_step_traces

    def interrupted_plot(*args, **kwargs):
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.05)
        return real(*args, **kwargs)

    monkeypatch.setattr(plots, "plot_step_traces", interrupted_plot)
    fmus = {p: build_fmu_factory("jib-hydraulics", preset=p) for p in PRESETS[:2]}
    res = cosim.sweep_air(fmus=fmus, duration=1.5, jobs=1, output_dir=tmp_path / "s", progress=False)
    assert not res.interrupted and len(res.rows) == 2
    assert (tmp_path / "s" / "step_traces.png").is_file() and "interrupted" not in res.table
