"""The error-controlled adaptive macro step (cosim/stepping/adaptive.py, docs/adaptive.md) on the
jib crane: the achieved error against a converged fixed-step reference falls with rtol, about in
proportion; rejected steps are rolled back without a trace (the rows are those of a replay of
the accepted steps, bit for bit); equal steps are the fixed-step Python loop's; bad options and
machines that cannot be rolled back are refused with one message (exit 2, nothing written)."""

from __future__ import annotations

import numpy as np
import pytest

from cosim.api import as_commands, load_machine, resolve_fmu
from cosim.cli.main import main
from cosim.errors import CosimError
from cosim.fmi.slave import FmuSlave
from cosim.machine.inputs import Commands, Step, step_input
from cosim.stepping import adaptive
from cosim.stepping.adaptive import StepControl
from cosim.stepping.master import CoSimulation

WINDOW = 0.3  # s: the lift valve steps at 0.1 s, the pressures settle after it
PRESSURES = ("lift.pA", "lift.pB", "tilt.pA", "tilt.pB")


@pytest.fixture(scope="module")
def crane():
    model, binding, _ = load_machine(None)
    return model, binding, resolve_fmu(binding, None, None, None)


def run(crane, H, control=None, scheme="gauss-seidel", commands=None, duration=WINDOW, loop="python"):
    model, binding, fmu = crane
    commands = commands or as_commands(step_input("lift.u", 10.0, 0.1), binding)
    with FmuSlave(fmu) as slave:
        cs = CoSimulation(model, binding, slave)
        cs.start()
        return cs.run(commands, duration, H, scheme, loop=loop, adaptive=control)


def pressure_error(r, ref) -> float:
    """Max pressure error (Pa) at the run's rows, the reference interpolated from its fine grid."""
    return max(float(np.max(np.abs(r[p] - np.interp(r.time, ref.time, ref[p])))) for p in PRESSURES)


@pytest.fixture(scope="module")
def reference(crane):
    """Gauss–Seidel at 20 µs (compiled loop): second order, so its error is (20 µs / 1 ms)² of the
    1 ms run's; the test checks it against the run at 40 µs."""
    return run(crane, 2e-5, loop="auto"), run(crane, 4e-5, loop="auto")


def test_the_error_falls_with_rtol_in_proportion(crane, reference):
    ref, ref_coarse = reference
    errors, runs = [], []
    for rtol in (1e-4, 1e-5, 1e-6):
        r = run(crane, 1e-3, StepControl(rtol))
        errors.append(pressure_error(r, ref))
        runs.append(r.summary["adaptive"])
    # the reference is converged far below the smallest error measured against it
    assert pressure_error(ref_coarse, ref) < 0.1 * errors[-1]
    for tighter, looser in zip(errors[1:], errors[:-1], strict=False):
        assert 3.0 < looser / tighter < 30.0, errors  # a decade of rtol: about a decade of error
    steps = [a["accepted_steps"] for a in runs]
    assert steps == sorted(steps) and steps[0] < steps[-1]
    for a in runs:
        assert a["smallest_step_s"] <= a["largest_step_s"] <= a["max_step_s"]
        assert a["largest_error_estimate"] <= 1.0 or a["accepted_at_min_step"]


def test_rows_are_at_the_accepted_steps_and_meet_the_valve_step(crane):
    r = run(crane, 1e-3, StepControl(1e-5))
    t = r.time
    assert np.all(np.diff(t) > 0) and t[0] == 0.0 and t[-1] == WINDOW
    assert 0.1 in t  # the command's jump is a step boundary
    assert len(t) == r.summary["adaptive"]["accepted_steps"] + 1
    assert r.summary["loop"] == "python" and r.summary["energy"]["available"]
    for e in r.summary["energy"]["actuators"].values():  # the coupling's energy books close
        assert abs(e["relative_residual"]) < 1e-3


def test_rejected_steps_leave_no_trace(crane):
    """The rows of a run with rejections are those of the accepted steps replayed without any."""
    r = run(crane, 1e-3, StepControl(1e-5))
    assert r.summary["adaptive"]["rejected_steps"] > 0
    replay = run(crane, 1e-3, StepControl(1e-5, steps=tuple(r.step_lengths)), duration=WINDOW + 0.01)
    assert replay.summary["adaptive"]["rejected_steps"] == 0
    assert replay.data.shape == r.data.shape and np.array_equal(replay.data, r.data)


def test_equal_steps_are_the_fixed_step_loop(crane):
    """200 adaptive-loop steps of 1 ms (a replay) are the fixed-step Python loop's 200 steps, bit for
    bit; only the times differ, in the last bits (a sum of steps against t0 + k H)."""
    commands = Commands({"lift.u": Step(10.0, 0.0)})  # held from the start: no jump inside
    fixed = run(crane, 1e-3, commands=commands, duration=0.2)
    same = run(crane, 1e-3, StepControl(1e-5, steps=(1e-3,) * 200), commands=commands, duration=0.25)
    assert same.data.shape == fixed.data.shape
    assert np.array_equal(same.data[:, 1:], fixed.data[:, 1:])
    assert np.allclose(same.time, fixed.time, rtol=0, atol=1e-12)


def test_jacobi_error_falls_with_rtol(crane, reference):
    """Jacobi's estimate adds the motion mismatch of the FMU (h ẋ_k against the mechanics' Δx)."""
    ref, _ = reference
    e = [
        pressure_error(run(crane, 1e-3, StepControl(rtol), scheme="jacobi", duration=0.15), ref)
        for rtol in (1e-3, 1e-4)
    ]
    assert 3.0 < e[0] / e[1] < 30.0, e


@pytest.mark.parametrize(
    "kw, message",
    [
        ({"rtol": 0.0}, "--rtol 0.0: the relative tolerance must be a number in \\(0, 1\\)"),
        ({"rtol": 1.5}, "--rtol 1.5"),
        ({"rtol": float("nan")}, "--rtol nan"),
        ({"rtol": 1e-3, "atol": -1.0}, "--atol -1.0: the absolute force tolerance must be a number ≥ 0"),
        ({"rtol": 1e-3, "min_step": 0.0}, "--min-step 0.0: a macro step bound must be"),
        ({"rtol": 1e-3, "min_step": 1e-3, "max_step": 1e-4}, "--min-step 0.001 s is above --max-step"),
    ],
)
def test_bad_step_control_is_refused(kw, message):
    with pytest.raises(CosimError, match=message):
        StepControl(**kw)


@pytest.mark.parametrize(
    "args, message",
    [
        (["--rtol", "0"], "--rtol 0.0: the relative tolerance must be a number in (0, 1)"),
        (["--rtol", "1e-3", "--atol", "-2"], "--atol -2.0"),
        (["--rtol", "1e-3", "--min-step", "1e-3", "--max-step", "1e-4"], "must be ≤ --max-step"),
        (["--rtol", "1e-3", "--max-step", "1"], "--max-step 1 s: must be ≤ the run's duration 0.1 s"),
        (["--atol", "5"], "--atol is an option of the adaptive macro step: it needs --rtol"),
        (["--coupling", "monolithic", "--rtol", "1e-3"], "--rtol does nothing in --coupling monolithic"),
    ],
)
def test_cli_refuses_bad_options_before_writing(tmp_path, capsys, args, message):
    out = tmp_path / "out"
    code = main(["run", *args, "--duration", "0.1", "-o", str(out), "--no-progress", "--no-plots"])
    err = capsys.readouterr().err
    assert code == 2 and message in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_machines_that_cannot_roll_back_are_refused(crane, monkeypatch):
    monkeypatch.setattr(FmuSlave, "can_rollback", property(lambda self: False))
    with pytest.raises(CosimError, match="canGetAndSetFMUstate=false"):
        run(crane, 1e-3, StepControl(1e-4))
    monkeypatch.undo()
    monkeypatch.setattr(adaptive, "takes_shorter_steps", lambda slave: False)
    with pytest.raises(CosimError, match="canHandleVariableCommunicationStepSize=false"):
        run(crane, 1e-3, StepControl(1e-4))
    monkeypatch.undo()
    with pytest.raises(CosimError, match="use a scheme without"):
        run(crane, 1e-3, StepControl(1e-4), scheme="gauss-seidel/extrapolate+1")
    with pytest.raises(CosimError, match="runs in the Python loop"):
        run(crane, 1e-3, StepControl(1e-4), loop="compiled")


def test_with_the_interface_jacobian_the_error_falls_with_rtol(crane, reference):
    """The damper the mechanics integrate is in the estimate (its step mean, and the FMU's forces
    taken at the mechanics' rates through the same Jacobian)."""
    from cosim.stepping.schemes import Scheme

    ref, _ = reference
    model, binding, fmu = crane
    errors = []
    for rtol in (1e-4, 1e-5):
        with FmuSlave(fmu) as slave:
            cs = CoSimulation(model, binding, slave)
            cs.start()
            assert cs.prepare_interface_jacobian() is None
            r = cs.run(
                as_commands(step_input("lift.u", 10.0, 0.1), binding),
                WINDOW,
                1e-3,
                Scheme(interface_jacobian=True),
                loop="python",
                adaptive=StepControl(rtol),
            )
        assert r.summary["adaptive"]["accepted_at_min_step"] == 0
        errors.append(pressure_error(r, ref))
    assert 3.0 < errors[0] / errors[1] < 30.0, errors


def test_cli_run_with_rtol_reports_its_steps(tmp_path, capsys):
    import json

    out = tmp_path / "out"
    code = main(["run", "--rtol", "1e-4", "--duration", "0.2", "-o", str(out), "--no-progress", "--no-plots"])
    printed = capsys.readouterr().out
    assert code == 0 and "adaptive macro step (rtol 0.0001" in printed and "Python loop" in printed
    a = json.loads((out / "summary.json").read_text())["adaptive"]
    assert a["accepted_steps"] >= 1 and a["smallest_step_s"] <= a["largest_step_s"] <= a["max_step_s"]
    rows = np.loadtxt(out / "results.csv", delimiter=",", skiprows=1, usecols=0, ndmin=1)
    assert rows.size == a["accepted_steps"] + 1 and rows[-1] == pytest.approx(0.2, abs=1e-12)


def test_a_fixed_step_run_reports_its_largest_step_error_at_the_scheme_order(crane):
    """The same estimate read from a fixed-step run's rows: halving H divides it by about 4 for the
    extrapolating rule (second order) and by about 2 for hold (first order)."""
    ratios = {}
    for scheme in ("gauss-seidel", "gauss-seidel/hold"):
        e = [run(crane, H, scheme=scheme, loop="auto").summary["macro_step_error"] for H in (1e-3, 5e-4)]
        assert all(x["available"] and x["actuator"] in ("lift", "tilt") for x in e)
        ratios[scheme] = e[0]["largest_relative"] / e[1]["largest_relative"]
    assert 2.8 < ratios["gauss-seidel"] < 6.0 and 1.5 < ratios["gauss-seidel/hold"] < 2.8, ratios
    model, binding, fmu = crane
    with FmuSlave(fmu) as slave:
        cs = CoSimulation(model, binding, slave)
        cs.start()
        r = cs.run(as_commands(step_input("lift.u", 10.0, 0.1), binding), 0.05, 1e-3, record_every=2)
    assert r.summary["macro_step_error"] == {
        "available": False,
        "reason": "needs every macro step recorded (record_every 1)",
    }
