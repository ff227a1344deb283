"""Foreign FMUs run in worker processes (cosim/fmi/worker.py): an FMU that segfaults,
aborts, calls exit(0) or hangs ends `cosim run` with one line naming the instance, the FMU
and the FMI call, exit code 4, the rows computed before it in results.csv, and no process
left behind. The FMU is hand-written C (tests/models_faulty/faulty.c), not fmu_build's:
what a supplier's FMU is. The machine is the boom of the FMI status tests held by the stair
spring, with the faulty FMU as an extra instance ``wheel`` (x' = u, u = 1 held: its x
column is t exactly, its steps column counts the steps)."""

from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from faulty_fmu import build_faulty_fmu

from cosim.errors import CosimError, FmuCrashed
from cosim.fmi.slave import FmuSlave
from cosim.fmi.worker import WorkerSlave, built_by_hydrocosim, open_slave

HERE = Path(__file__).parent
BASE = HERE / "models_status" / "boom_stair.toml"
STAIR = HERE / "models_status" / "stair_spring" / "stair_spring.toml"
COSIM = Path(sys.executable).parent / "cosim"
FAULT_TIME = 0.05  # s: the faulty step starts here (50 macro steps of 1 ms done)


@pytest.fixture(scope="module")
def faulty(tmp_path_factory) -> Path:
    return build_faulty_fmu(tmp_path_factory.mktemp("faulty"))


def machine(tmp_path: Path, fmu: Path, fault: int, name: str = "wheel") -> Path:
    text = BASE.read_text().replace('fmu = "stair_spring/stair_spring.toml"', f'fmu = "{STAIR}"')
    text = text.replace("duration = 0.5", "duration = 0.1")
    text += (
        f'\n[[cosim.fmus]]\nname = "{name}"\nfmu = "{fmu}"\n'
        f'parameters = {{ "fault" = {fault}, "faultTime" = {FAULT_TIME} }}\n'
    )
    path = tmp_path / "machine.toml"
    path.write_text(text)
    return path


def workers_of(marker: str) -> list[int]:
    """Processes whose command line holds ``marker`` (the test's temporary folder)."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit() and int(entry.name) != os.getpid():
            try:
                if marker in (entry / "cmdline").read_bytes().decode(errors="replace"):
                    found.append(int(entry.name))
            except OSError:
                pass
    return found


def run_cli(tmp_path: Path, model: Path, timeout_s: float = 2.0, extra_env: dict | None = None, option=False):
    """`cosim run` of ``model``, the FMU timeout by $HYDROCOSIM_FMU_TIMEOUT or (``option``) --fmu-timeout."""
    tmp = tmp_path / "tmp"
    tmp.mkdir(exist_ok=True)
    env = {**os.environ, "TMPDIR": str(tmp)}
    env.pop("HYDROCOSIM_ISOLATE", None)
    env.update(extra_env or {})
    env["HYDROCOSIM_FMU_TIMEOUT"] = "600" if option else str(timeout_s)
    extra = ["--fmu-timeout", str(timeout_s)] if option else []
    r = subprocess.run(
        [str(COSIM), "run", "--model", str(model), "-o", str(tmp_path / "out"), "--no-plots", *extra],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )
    return r, tmp


def results(tmp_path: Path) -> dict[str, np.ndarray]:
    with open(tmp_path / "out" / "results.csv") as f:
        rows = list(csv.reader(f))
    data = np.array(rows[1:], dtype=float)
    return {name: data[:, j] for j, name in enumerate(rows[0])}


@pytest.mark.parametrize(
    "fault, how, option",
    [
        (1, r"crashed in fmi2DoStep at t=0\.05 s \(signal SIGSEGV\)", False),
        (2, r"crashed in fmi2DoStep at t=0\.05 s \(signal SIGABRT\)", False),
        (3, r"ended its process in fmi2DoStep at t=0\.05 s \(exit status 0\)", False),
        (4, r"hung in fmi2DoStep at t=0\.05 s: no answer within 1 s", False),
        (4, r"hung in fmi2DoStep at t=0\.05 s: no answer within 1 s", True),
    ],
)
def test_a_faulty_step_ends_the_run_with_one_line_exit_4_and_the_rows_before_it(tmp_path, faulty, fault, how, option):
    r, tmp = run_cli(tmp_path, machine(tmp_path, faulty, fault), timeout_s=1.0, option=option)
    assert r.returncode == 4, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if not ln.startswith("building FMU")]
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith("cosim: FMU 'wheel' (faulty.fmu) ")
    import re

    assert re.search(how, lines[0]), lines[0]
    assert "Traceback" not in r.stderr + r.stdout
    # every step before the faulty one is in results.csv: x' = u = 1 from x = 0
    data = results(tmp_path)
    t = data["time"]
    assert t[-1] == pytest.approx(FAULT_TIME, abs=1e-12)
    assert len(t) == round(FAULT_TIME / 1e-3) + 1
    np.testing.assert_allclose(data["wheel.x"], t, atol=1e-12)
    np.testing.assert_array_equal(data["wheel.steps"], np.arange(len(t)))
    assert workers_of(str(tmp)) == []
    assert list(tmp.iterdir()) == []  # the unpacked FMUs removed


def test_an_fmu_hanging_in_instantiate_is_stopped_and_named(tmp_path, faulty):
    r, tmp = run_cli(tmp_path, machine(tmp_path, faulty, 0, name="hangar"), timeout_s=1.0)
    assert r.returncode == 4, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if not ln.startswith("building FMU")]
    assert lines == [
        "cosim: error: FMU 'hangar' (faulty.fmu) hung in fmi2Instantiate: no answer within 1 s "
        "(HYDROCOSIM_FMU_TIMEOUT); its process was stopped"
    ], r.stderr
    assert not (tmp_path / "out").exists()  # nothing computed: no output folder
    assert workers_of(str(tmp)) == []
    assert list(tmp.iterdir()) == []


def test_a_foreign_fmu_runs_in_a_worker_and_gives_what_it_gives_in_process(tmp_path, faulty):
    """The same run in process and in a worker: the same rows, bit for bit."""
    model = machine(tmp_path, faulty, 0)
    r1, _ = run_cli(tmp_path, model)
    assert r1.returncode == 0, r1.stderr
    worker = results(tmp_path)
    r2, _ = run_cli(tmp_path, model, extra_env={"HYDROCOSIM_ISOLATE": "never"})
    assert r2.returncode == 0, r2.stderr
    inproc = results(tmp_path)
    assert worker.keys() == inproc.keys()
    for k in worker:
        np.testing.assert_array_equal(worker[k], inproc[k], err_msg=k)
    np.testing.assert_allclose(worker["wheel.x"], worker["time"], atol=1e-12)


def test_ours_stay_in_process_foreign_ones_go_to_a_worker(faulty, build_fmu_factory, monkeypatch):
    ours = build_fmu_factory(STAIR)
    assert built_by_hydrocosim(ours) and not built_by_hydrocosim(faulty)
    monkeypatch.delenv("HYDROCOSIM_ISOLATE", raising=False)
    for path, kind in ((ours, FmuSlave), (faulty, WorkerSlave)):
        s = open_slave(path, "x")
        try:
            assert type(s) is kind
        finally:
            s.close()
    monkeypatch.setenv("HYDROCOSIM_ISOLATE", "always")
    s = open_slave(ours, "x")
    assert type(s) is WorkerSlave
    s.close()
    monkeypatch.setenv("HYDROCOSIM_ISOLATE", "never")
    s = open_slave(faulty, "x")
    assert type(s) is FmuSlave
    s.close()
    monkeypatch.setenv("HYDROCOSIM_ISOLATE", "sometimes")
    with pytest.raises(CosimError, match="HYDROCOSIM_ISOLATE='sometimes': must be one of foreign, always, never"):
        open_slave(faulty, "x")
    monkeypatch.setenv("HYDROCOSIM_ISOLATE", "always")
    monkeypatch.setenv("HYDROCOSIM_FMU_TIMEOUT", "-1")
    with pytest.raises(CosimError, match="HYDROCOSIM_FMU_TIMEOUT='-1': must be a number of seconds > 0"):
        open_slave(faulty, "x")


def test_rollback_goes_through_the_worker(faulty):
    """fmi2GetFMUstate / fmi2SetFMUstate in the child: a restored state steps again to the
    same values, and a step after the restore starts from the saved x (x' = u)."""
    s = WorkerSlave(faulty, "wheel", timeout=10)
    try:
        assert s.can_rollback
        s.bind(["u"], ["x"])
        s.initialize(0.0)
        s.inputs[:] = 2.0
        s.set_inputs()
        for k in range(5):
            s.do_step(0.01 * k, 0.01)
        s.get_outputs()
        assert s.outputs[0] == pytest.approx(0.1, abs=1e-15)
        s.save_state(1)
        s.inputs[:] = -3.0
        s.set_inputs()
        s.do_step(0.05, 0.01)
        s.get_outputs()
        assert s.outputs[0] == pytest.approx(0.07, abs=1e-15)
        s.restore_state(1)
        s.get_outputs()
        assert s.outputs[0] == pytest.approx(0.1, abs=1e-15)
        assert s.fmu.getInteger([4]) == [5]  # the step counter rolled back too
        s.do_step(0.05, 0.02)  # u = 2 again: the saved state held the input
        assert s.outputs[0] == pytest.approx(0.14, abs=1e-15)
    finally:
        s.close()
    assert s.dead


def test_a_crash_in_process_api_keeps_the_slave_interface(faulty):
    """Called directly (the Python API), a crash is an FmuCrashed with its fields, exit code 4,
    and a closed worker afterwards refuses calls with a message instead of hanging."""
    s = WorkerSlave(faulty, "wheel", timeout=5)
    s.set_parameters({"fault": 2.0, "faultTime": 0.0})
    s.bind(["u"], ["x"])
    s.initialize(0.0)
    with pytest.raises(FmuCrashed) as err:
        s.do_step(0.0, 0.01)
    e = err.value
    assert (e.instance, e.fmu, e.call, e.time, e.exit_code) == ("wheel", "faulty.fmu", "fmi2DoStep", 0.0, 4)
    with pytest.raises(CosimError, match="its worker process has ended"):
        s.do_step(0.0, 0.01)
    s.close()


@pytest.mark.parametrize(
    "fault, how",
    [
        (1, "crashed in fmi2DoStep at t=0.05 s (signal SIGSEGV)"),
        (3, "ended its process in fmi2DoStep at t=0.05 s (exit status 0)"),
    ],
)
def test_a_faulty_component_of_an_ssp_package_exits_4_with_the_rows_before_it(tmp_path, faulty, fault, how):
    from test_ssp_import import write_ssp

    wheel = ("wheel", "faulty", [("u", "input", "Real", None), ("x", "output", "Real", None)])
    ssp = write_ssp(
        tmp_path / "wheel.ssp",
        {"faulty": faulty},
        [wheel],
        [],
        parameters={"wheel": {"fault": float(fault), "faultTime": FAULT_TIME}},
        stop=1.0,
        step=1e-3,
    )
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    env = {**os.environ, "HYDROCOSIM_FMU_TIMEOUT": "5", "TMPDIR": str(tmp)}
    env.pop("HYDROCOSIM_ISOLATE", None)
    r = subprocess.run(
        [str(COSIM), "run", "--ssp", str(ssp), "-o", str(tmp_path / "out"), "--no-plots"],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )
    assert r.returncode == 4, r.stderr
    assert r.stderr.splitlines() == [f"cosim: FMU 'wheel' (faulty.fmu) {how}"], r.stderr
    data = results(tmp_path)
    t = data["time"]
    assert len(t) == round(FAULT_TIME / 1e-3) + 1 and t[-1] == pytest.approx(FAULT_TIME, abs=1e-12)
    np.testing.assert_allclose(data["wheel.x"], t, atol=1e-12)  # x' = u = 1 (its start value) from 0
    assert workers_of(str(tmp)) == []
    assert list(tmp.iterdir()) == []


@pytest.mark.parametrize(
    "args, message",
    [
        (["--fmu-timeout", "0"], "--fmu-timeout '0': must be a number of seconds > 0"),
        (["--fmu-timeout", "nan"], "--fmu-timeout 'nan': must be a number of seconds > 0"),
        (["--coupling", "monolithic", "--fmu-timeout", "5"], "drop --fmu-timeout"),
    ],
)
def test_a_bad_fmu_timeout_option_is_refused(args, message, tmp_path, capsys, monkeypatch):
    from cosim.cli.main import main

    monkeypatch.delenv("HYDROCOSIM_FMU_TIMEOUT", raising=False)
    assert main(["run", "--no-plots", "-o", str(tmp_path / "out"), *args]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err, err
    assert not (tmp_path / "out").exists()
    assert "HYDROCOSIM_FMU_TIMEOUT" not in os.environ
