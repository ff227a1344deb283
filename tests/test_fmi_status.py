"""What FMI 2.0 lets an FMU answer fmi2DoStep, end to end.

The layer (fmu_build/c/fmi2_layer.c): a model_do_step answering MODEL_STEP_ENDED or
MODEL_STEP_REFUSED (model.h) makes fmi2DoStep return fmi2Discard, with fmi2Terminated
and fmi2LastSuccessfulTime, and the instance follows the stepFailed row of FMI 2.0.4
4.2.4. The master (cosim/stepping/master.py): a terminated Discard ends the run as a finished
one; another Discard is redone in shorter steps where the FMU can be rolled back, else
stops naming the FMU, the call and the time; fmi2Pending is refused. The FMU is the
stair spring of tests/models_status/ on the boom of boom_stair.toml.

fmi2Pending cannot come from an FMU of this project's layer (it never steps
asynchronously), so the tests of it stand a ctypes callback in for fmi2DoStep.
"""

from __future__ import annotations

import ctypes
import json
import math
import zipfile
from ctypes import byref, c_double, c_int
from pathlib import Path

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import fmi2LastSuccessfulTime, fmi2Terminated
from fmu_support import Instance

import cosim
from cosim.cli.main import main as cosim_main
from cosim.errors import CosimError, StepDiscarded
from cosim.fmi.slave import FmuSlave
from cosim.output.results import read_results

HERE = Path(__file__).parent / "models_status"
TABLE = HERE / "stair_spring" / "stair_spring.toml"
MODEL = HERE / "boom_stair.toml"
FMI2_OK, FMI2_DISCARD = 0, 2
FMI2_DO_STEP_STATUS = 0


@pytest.fixture(scope="module")
def stair_fmu(build_fmu_factory):
    return build_fmu_factory(TABLE)


def rewritten(fmu: Path, target: Path, edit) -> Path:
    """A copy of ``fmu`` whose modelDescription.xml is edit(text)."""
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(target, "w") as out:
        for name in src.namelist():
            data = src.read(name)
            out.writestr(name, edit(data.decode()) if name == "modelDescription.xml" else data)
    return target


def no_rollback(fmu: Path, tmp_path: Path) -> Path:
    def edit(text):
        assert 'canGetAndSetFMUstate="true"' in text
        return text.replace('canGetAndSetFMUstate="true"', 'canGetAndSetFMUstate="false"')

    return rewritten(fmu, tmp_path / "norollback.fmu", edit)


# ---- the layer -------------------------------------------------------------------


class Raw:
    """The FMI calls fmpy would raise on for fmi2Discard, made as they are."""

    def __init__(self, inst: Instance):
        self.inst, self.dll, self.c = inst, inst.fmu.dll, inst.fmu.component

    def do_step(self, t, h):
        return self.dll.fmi2DoStep(self.c, c_double(t), c_double(h), 0)

    def terminated(self):
        value = c_int(-1)
        return self.dll.fmi2GetBooleanStatus(self.c, fmi2Terminated, byref(value)), value.value

    def last_time(self):
        value = c_double(math.nan)
        return self.dll.fmi2GetRealStatus(self.c, fmi2LastSuccessfulTime, byref(value)), value.value

    def do_step_status(self):
        value = c_int(-1)
        return self.dll.fmi2GetStatus(self.c, FMI2_DO_STEP_STATUS, byref(value)), value.value


def started(fmu, **values) -> tuple[Instance, Raw]:
    inst = Instance(fmu)
    inst.fmu.setupExperiment(startTime=0.0)
    inst.set_values(values)
    inst.fmu.enterInitializationMode()
    inst.fmu.exitInitializationMode()
    return inst, Raw(inst)


def steps_until_discard(raw: Raw, h: float, n: int = 1000) -> float:
    for k in range(n):
        t = k * h
        status = raw.do_step(t, h)
        if status != FMI2_OK:
            assert status == FMI2_DISCARD
            return t
    raise AssertionError("no discard")


def test_a_model_that_ends_the_run_makes_do_step_discard_with_terminated(stair_fmu):
    inst, raw = started(stair_fmu, **{"run.endTime": 0.25})
    assert raw.terminated() == (FMI2_OK, 0)  # before: not terminated
    assert steps_until_discard(raw, 0.01) == pytest.approx(0.25)
    assert raw.terminated() == (FMI2_OK, 1)
    assert raw.last_time() == (FMI2_OK, pytest.approx(0.25, abs=1e-12))
    assert raw.do_step_status() == (FMI2_OK, FMI2_DISCARD)
    assert any("the model ended the simulation: run.endTime = 0.25 s reached" in m for _, _, m in inst.messages)
    # the values are those of the last successful time: 2 treads of 0.1 s at 0.25 s
    assert inst.get(["stair.count"]) == [2.0]
    inst.free()


def test_a_refused_step_discards_without_terminating_and_a_shorter_one_runs(stair_fmu):
    inst, raw = started(stair_fmu, **{"step.max": 1e-3})
    before = inst.fmu.getFMUstate()
    assert raw.do_step(0.0, 2e-3) == FMI2_DISCARD
    assert raw.terminated() == (FMI2_OK, 0)
    assert raw.last_time() == (FMI2_OK, 0.0)
    assert any("longer than step.max" in m for _, _, m in inst.messages)
    # FMI 2.0.4 4.2.3: redo from the state saved at the step's start with a shorter step
    inst.fmu.setFMUstate(before)
    assert raw.do_step(0.0, 1e-3) == FMI2_OK and raw.do_step(1e-3, 1e-3) == FMI2_OK
    assert raw.last_time() == (FMI2_OK, pytest.approx(2e-3, abs=1e-15))
    inst.fmu.freeFMUstate(before)
    inst.free()


def refusal(inst, call, *args, **kwargs) -> str:
    with pytest.raises(FMICallException):
        call(*args, **kwargs)
    return inst.errors()[-1]


@pytest.mark.parametrize("values", [{"run.endTime": 0.05}, {"step.max": 1e-3}], ids=["ended", "refused"])
def test_after_a_discard_the_instance_follows_the_step_failed_row(stair_fmu, values):
    """FMI 2.0.4 4.2.4, stepFailed: getters, status, fmi2GetFMUstate, fmi2SetFMUstate,
    fmi2Terminate, fmi2Reset, fmi2FreeInstance; no fmi2Set*, no fmi2DoStep."""
    inst, raw = started(stair_fmu, **values)
    t = steps_until_discard(raw, 2e-3)
    x = inst.vr["spring.x"]
    assert "fmi2DoStep is not allowed in state stepFailed" in refusal(inst, inst.fmu.doStep, t, 1e-4)
    assert "fmi2Set* is not allowed in state stepFailed" in refusal(inst, inst.fmu.setReal, [x], [0.1])
    assert "fmi2SetRealInputDerivatives is not allowed in state stepFailed" in refusal(
        inst, inst.fmu.setRealInputDerivatives, [x], [1], [0.0]
    )
    assert all(map(math.isfinite, inst.get(["spring.F", "stair.count", "spring.x"])))
    assert raw.last_time()[0] == FMI2_OK and raw.terminated()[0] == FMI2_OK
    # a state saved after the discard is the state of the last successful step: a redo point
    saved = inst.fmu.getFMUstate()
    blob = inst.fmu.serializeFMUstate(saved)
    inst.fmu.setFMUstate(inst.fmu.deSerializeFMUstate(blob))
    assert raw.terminated() == (FMI2_OK, 0) and raw.last_time() == (FMI2_OK, pytest.approx(t, abs=1e-15))
    assert raw.do_step_status() == (FMI2_OK, FMI2_OK)
    assert raw.do_step(t, 1e-3) == (FMI2_DISCARD if "run.endTime" in values else FMI2_OK)
    # fmi2Terminate from stepFailed; then the final values, no step
    inst.fmu.setFMUstate(saved)
    assert raw.do_step(t, 2e-3) == FMI2_DISCARD
    inst.fmu.terminate()
    assert raw.terminated() == (FMI2_OK, 1 if "run.endTime" in values else 0)
    assert "not allowed in state terminated" in refusal(inst, inst.fmu.doStep, t, 1e-3)
    assert all(map(math.isfinite, inst.get(["spring.F", "stair.count"])))
    # fmi2Reset from stepFailed: instantiated, start values, no status to ask
    inst.fmu.setFMUstate(saved)
    assert raw.do_step(t, 2e-3) == FMI2_DISCARD
    inst.fmu.reset()
    assert "not allowed in state instantiated" in refusal(inst, inst.fmu.getBooleanStatus, fmi2Terminated)
    inst.fmu.freeFMUstate(saved)
    inst.free()


# ---- the master: fmi2Terminated ends the run ---------------------------------------


@pytest.mark.parametrize("loop", ["compiled", "python"])
def test_the_fmu_ending_the_run_is_a_finished_run(stair_fmu, tmp_path, loop):
    r = cosim.run_cosim(
        MODEL,
        fmu=stair_fmu,
        equilibrium=False,
        parameters={"run.endTime": 0.2505},
        output_dir=tmp_path / "run",
        plots=False,
        progress=False,
        loop=loop,
    )
    assert r.error is None
    assert r.summary["stopped"].startswith("the FMU ended the run at t = 0.251 s (fmi2Terminated)")
    assert "run.endTime = 0.2505 s reached" in r.summary["stopped"]
    assert r.summary["fmu_terminated_s"] == pytest.approx(0.251)
    assert r.summary["simulated_time_s"] == pytest.approx(0.251) and r.summary["macro_steps"] == 251
    t = r.time
    assert t[-1] == pytest.approx(0.251) and len(t) == 252 and np.all(np.diff(t) > 0)
    assert np.array_equal(r["stair.count"], np.floor(t / 0.1 + 1e-9))  # the FMU's output, row by row
    assert np.ptp(r["hinge"]) > 1e-3  # the boom moved
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["stopped"] == r.summary["stopped"]
    written = read_results(tmp_path / "run" / "results.csv")
    assert np.allclose(written["time"], t, rtol=0, atol=1e-12)  # every row, written as a finished run


def test_both_loops_end_the_run_alike(stair_fmu):
    runs = [
        cosim.run_cosim(
            MODEL, fmu=stair_fmu, equilibrium=False, parameters={"run.endTime": 0.1234}, progress=False, loop=loop
        )
        for loop in ("compiled", "python")
    ]
    assert np.array_equal(runs[0].data, runs[1].data)
    assert runs[0].summary["stopped"] == runs[1].summary["stopped"]


def test_cli_run_ends_with_exit_0_when_the_fmu_ends_the_run(stair_fmu, tmp_path, capsys):
    code = cosim_main(
        [
            "run",
            "--model",
            str(MODEL),
            "--fmu",
            str(stair_fmu),
            "--set",
            "run.endTime=0.2505",
            "--no-plots",
            "--no-progress",
            "-o",
            str(tmp_path / "out"),
        ]
    )
    out, err = capsys.readouterr()
    assert code == 0, err
    assert "ended: the FMU ended the run at t = 0.251 s (fmi2Terminated)" in out
    assert "STOPPED" not in out and "diverged" not in err


# ---- the master: fmi2Discard is redone shorter ----------------------------------------


@pytest.mark.parametrize("loop", ["compiled", "python"])
def test_discarded_steps_are_redone_shorter_and_equal_a_run_at_the_shorter_step(stair_fmu, loop):
    """Every 2 ms step is refused (step.max = 1 ms): each is redone as two 1 ms steps, so the
    run is the 1 ms run, every second row."""
    redone = cosim.run_cosim(
        MODEL,
        fmu=stair_fmu,
        equilibrium=False,
        parameters={"step.max": 1e-3},
        macro_step=2e-3,
        progress=False,
        loop=loop,
    )
    short = cosim.run_cosim(
        MODEL, fmu=stair_fmu, equilibrium=False, macro_step=1e-3, record_every=2, progress=False, loop=loop
    )
    assert redone.error is None and redone.summary["stopped"] is None
    assert redone.summary["redone_steps"] == 250 and redone.summary["macro_steps"] == 250
    assert redone.data.shape == short.data.shape == (251, len(redone.columns))
    assert np.allclose(redone.time, short.time, rtol=0, atol=1e-15)
    assert np.array_equal(redone.data[:, 1:], short.data[:, 1:])
    assert np.ptp(redone["hinge"]) > 1e-3


def test_a_discard_later_in_the_run_is_redone_from_the_steps_before_it(stair_fmu):
    """Refusals from t = 0.1005 s on: the first refused step (from 0.102 s) lies inside a call
    of the compiled loop, which redoes it from the rollback point it took at that step's start;
    the rows before it are those of the run without refusals, and both loops agree."""
    clean = cosim.run_cosim(MODEL, fmu=stair_fmu, equilibrium=False, macro_step=2e-3, progress=False)
    values = {"step.max": 1e-3, "step.maxFrom": 0.1005}
    runs = [
        cosim.run_cosim(
            MODEL, fmu=stair_fmu, equilibrium=False, parameters=values, macro_step=2e-3, progress=False, loop=loop
        )
        for loop in ("compiled", "python")
    ]
    for r in runs:
        assert r.error is None and r.summary["redone_steps"] == 250 - 51
        assert np.array_equal(r.data[:52], clean.data[:52])  # up to t = 0.102 s
        assert not np.array_equal(r.data[52:], clean.data[52:])  # then 1 ms steps
    assert np.array_equal(runs[0].data, runs[1].data)


def test_a_step_discarded_in_every_redo_stops_naming_the_fmu_call_and_time(stair_fmu):
    r = cosim.run_cosim(
        MODEL,
        fmu=stair_fmu,
        equilibrium=False,
        parameters={"step.max": 1e-6, "step.maxFrom": 0.05},
        macro_step=2e-3,
        progress=False,
    )
    message = str(r.error)
    assert r.error is not None and r.error.time == pytest.approx(0.05)
    assert "stair_spring.fmu" in message and "fmi2DoStep from t = 0.05 s returned Discard" in message
    assert "redone as 2, 4, … 32 steps" in message and "longer than step.max" in message
    assert r.time[-1] == pytest.approx(0.05)


def test_a_discard_the_fmu_cannot_roll_back_from_stops_the_run(stair_fmu, tmp_path, capsys):
    fmu = no_rollback(stair_fmu, tmp_path)
    code = cosim_main(
        [
            "run",
            "--model",
            str(MODEL),
            "--fmu",
            str(fmu),
            "--set",
            "step.max=1e-3",
            "--set",
            "step.maxFrom=0.1005",
            "--macro-step",
            "2e-3",
            "--no-plots",
            "--no-progress",
            "-o",
            str(tmp_path / "out"),
        ]
    )
    out, err = capsys.readouterr()
    assert code == 3
    assert "stopped at t = 0.102 s: FMU norollback.fmu: fmi2DoStep(t=0.102 s, h=0.002 s) returned Discard" in err
    assert "cannot be rolled back to redo the step shorter (canGetAndSetFMUstate=false)" in err
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["simulated_time_s"] == pytest.approx(0.102) and "Traceback" not in err


# ---- fmi2Pending, fmi2Fatal: a callback stands in for fmi2DoStep ---------------------

DO_STEP = ctypes.CFUNCTYPE(c_int, ctypes.c_void_p, c_double, c_double, c_int)
CANCEL = ctypes.CFUNCTYPE(c_int, ctypes.c_void_p)


def answering(slave: FmuSlave, status: int, from_time: float):
    """Make the slave's fmi2DoStep answer ``status`` from ``from_time`` on (the real call
    before); fmi2CancelStep is counted."""
    real = slave._do_step
    calls = {"cancel": 0}

    def do_step(component, t, h, flag):
        return status if t >= from_time - 1e-12 else real(component, t, h, flag)

    def cancel(component):
        calls["cancel"] += 1
        return FMI2_OK

    slave._do_step, slave._cancel_step = DO_STEP(do_step), CANCEL(cancel)
    return calls


@pytest.mark.parametrize("loop", ["compiled", "python"])
def test_pending_is_cancelled_and_refused(stair_fmu, monkeypatch, loop):
    made = []
    original = FmuSlave.__init__

    def init(self, *args, **kwargs):
        original(self, *args, **kwargs)
        made.append((self, answering(self, 5, 0.05)))

    monkeypatch.setattr(FmuSlave, "__init__", init)
    r = cosim.run_cosim(MODEL, fmu=stair_fmu, equilibrium=False, progress=False, loop=loop)
    slave, calls = made[0]
    assert r.error is not None and r.error.time == pytest.approx(0.05)
    message = str(r.error)
    assert "fmi2DoStep(t=0.05 s, h=0.001 s) returned Pending" in message
    assert "does not wait for asynchronous steps" in message and "cancelled (fmi2CancelStep)" in message
    assert calls["cancel"] == 1 and slave.fmi_state == "stepCanceled"
    assert r.time[-1] == pytest.approx(0.05)


def test_after_fatal_the_slave_makes_no_further_call(stair_fmu, monkeypatch):
    """FMI 2.0.4 4.2.4: in the fatal state no function may be called, not fmi2FreeInstance."""
    slave = FmuSlave(stair_fmu)
    slave.bind(["spring.x", "spring.v"], ["spring.F"])
    slave.initialize(0.0)
    answering(slave, 4, 0.0)
    with pytest.raises(CosimError, match="fmi2DoStep.*returned Fatal"):
        slave.do_step(0.0, 1e-3)
    assert slave.fmi_state == "fatal"
    called = []
    fmu = slave.fmu
    monkeypatch.setattr(fmu, "freeInstance", lambda: called.append("fmi2FreeInstance"))
    monkeypatch.setattr(fmu, "terminate", lambda: called.append("fmi2Terminate"))
    slave.close()
    assert called == []


def test_the_slave_tells_a_terminated_discard_from_a_refused_step(stair_fmu):
    with FmuSlave(stair_fmu) as slave:
        slave.set_parameters({"step.max": 1e-3})
        slave.bind(["spring.x", "spring.v"], ["spring.F"])
        slave.initialize(0.0)
        with pytest.raises(StepDiscarded) as refused:
            slave.do_step(0.0, 2e-3)
        assert not refused.value.terminated and refused.value.last_time == 0.0
        assert slave.fmi_state == "stepFailed"


# ---- an FMU that does not load: one message, exit 2 -----------------------------------


def _broken_fmus(fmu: Path, folder: Path) -> dict[str, tuple[Path, str]]:
    with zipfile.ZipFile(fmu) as src:
        names = src.namelist()
        md = src.read("modelDescription.xml").decode()

        def write(name, keep=lambda n: True, change=None):
            path = folder / name
            with zipfile.ZipFile(path, "w") as out:
                for n in names:
                    if keep(n):
                        out.writestr(n, (change or {}).get(n, src.read(n)))
            return path

        fmi3 = md.replace('fmiVersion="2.0"', 'fmiVersion="3.0"')
        assert fmi3 != md
        (folder / "notzip.fmu").write_text("not an archive")
        (folder / "folder.fmu").mkdir()
        return {
            "no binary": (
                write("nobin.fmu", keep=lambda n: not n.startswith("binaries/")),
                "no binary for this platform",
            ),
            "not a zip": (folder / "notzip.fmu", "not an FMU: the file is not a zip archive"),
            "FMI 3.0": (
                write("fmi3.fmu", change={"modelDescription.xml": fmi3}),  # an FMI 2.0 description
                "cannot read modelDescription.xml as FMI 3.0",
            ),
            "no modelDescription": (
                write("nomd.fmu", keep=lambda n: n != "modelDescription.xml"),
                "not an FMU: the archive has no modelDescription.xml",
            ),
            "bad XML": (
                write("badxml.fmu", change={"modelDescription.xml": md[:200]}),
                "modelDescription.xml is not valid XML",
            ),
            "bad binary": (
                write(
                    "badso.fmu",
                    change={n: b"not a library" for n in names if n.startswith("binaries/") and not n.endswith("/")},
                ),
                "cannot load its binary for this platform",
            ),
            "a folder": (folder / "folder.fmu", "a folder, not an FMU file"),
        }


def test_an_fmu_that_does_not_load_gives_one_message_and_exit_2(stair_fmu, tmp_path, capsys):
    cwd = Path.cwd()
    for case, (path, cause) in _broken_fmus(stair_fmu, tmp_path).items():
        code = cosim_main(
            [
                "run",
                "--model",
                str(MODEL),
                "--fmu",
                str(path),
                "--duration",
                "0.01",
                "--no-plots",
                "--no-progress",
                "-o",
                str(tmp_path / "out"),
            ]
        )
        out, err = capsys.readouterr()
        assert code == 2, (case, err)
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith(f"cosim: error: FMU {path}: ") and cause in lines[0], (case, err)
        assert "Traceback" not in err
        assert Path.cwd() == cwd, case  # a binary that did not load leaves the process where it was


def test_an_fmu_that_cannot_vary_its_step_is_not_redone_shorter(stair_fmu, tmp_path):
    """canHandleVariableCommunicationStepSize = false: a discarded step is not redone with
    half the step; the run stops at it and says why."""
    fixed = rewritten(
        stair_fmu,
        tmp_path / "fixed_step.fmu",
        lambda text: text.replace(
            'canHandleVariableCommunicationStepSize="true"', 'canHandleVariableCommunicationStepSize="false"'
        ),
    )
    r = cosim.run_cosim(
        MODEL,
        fmu=fixed,
        equilibrium=False,
        parameters={"step.max": 1e-3, "step.maxFrom": 0.05},
        macro_step=2e-3,
        progress=False,
    )
    assert r.error is not None and r.error.time == pytest.approx(0.05)
    assert "canHandleVariableCommunicationStepSize=false" in str(r.error)
    assert r.summary.get("redone_steps") is None
