"""Co-simulation pieces that need no FMU: valve commands, CSV input validation, the
incremental results writer, the step/FFT analysis against closed forms, the binding
parser and the scheme names."""

import math

import numpy as np
import pytest

from cosim.errors import CosimError
from cosim.machine.binding import parse_binding
from cosim.machine.inputs import Commands, Sine, Step, parse_signal, read_commands_csv
from cosim.output.analysis import amplitude_at, spectrum, step_overshoots
from cosim.output.results import ResultsWriter, read_results
from cosim.stepping.master import Scheme


# ---- valve commands ----------------------------------------------------------
def test_step_and_sine_sample_their_definitions():
    t = np.linspace(0, 2, 2001)
    step = Step(7.5, start_time=0.5, end_time=1.5).sample(t)
    assert np.all(step[t < 0.5] == 0) and np.all(step[(t >= 0.5) & (t < 1.5)] == 7.5) and np.all(step[t >= 1.5] == 0)
    sine = Sine(10.0, 2.0, start_time=0.25).sample(t)
    on = t >= 0.25
    assert np.allclose(sine[on], 10 * np.sin(2 * np.pi * 2.0 * (t[on] - 0.25)))
    assert np.all(sine[~on] == 0)


def test_commands_refuse_a_valve_the_binding_does_not_have():
    with pytest.raises(CosimError, match="not valve commands.*lift.u, tilt.u"):
        Commands({"boom.u": Step(1.0)}).sample(["lift.u", "tilt.u"], np.zeros(3))


@pytest.mark.parametrize("amp", [10.5, -11.0, math.nan])
def test_amplitude_outside_the_valve_range_is_refused(amp):
    with pytest.raises(CosimError, match="amplitude .* out of range"):
        Step(amp)


def test_parse_signal_forms():
    assert parse_signal("lift.u=step:5@1-2") == ("lift.u", Step(5.0, 1.0, 2.0))
    assert parse_signal("tilt.u=sine:10:3@0.5") == ("tilt.u", Sine(10.0, 3.0, 0.5))
    with pytest.raises(CosimError, match="expected VALVE=step"):
        parse_signal("lift.u=ramp:3")


def test_csv_commands_interpolate_linearly(tmp_path):
    f = tmp_path / "in.csv"
    f.write_text("time,lift.u,tilt.u\n0,0,0\n1,10,-5\n2,10,0\n")
    cmds = read_commands_csv(f)
    got = cmds.sample(["lift.u", "tilt.u"], np.array([0.0, 0.5, 1.5, 3.0]))
    assert np.allclose(got, [[0, 0], [5, -2.5], [10, -2.5], [10, 0]])


@pytest.mark.parametrize(
    "text, message",
    [
        ("t,lift.u\n0,1\n", "bad header"),
        ("time,lift.u\n0,1\n0.5,2\n0.5,3\n", "line 4: time 0.5 s does not increase"),
        ("time,lift.u\n0,1\n1,x\n", "line 3: not a number"),
        ("time,lift.u\n0,1\n1,12\n", "line 3: lift.u = 12 V is out of range"),
        ("time,lift.u\n0,1,2\n", "line 2: 3 values, the header has 2"),
        ("", "empty"),
    ],
)
def test_bad_csv_inputs_get_one_clear_message(tmp_path, text, message):
    f = tmp_path / "bad.csv"
    f.write_text(text)
    with pytest.raises(CosimError, match=message):
        read_commands_csv(f)


# ---- results writer -----------------------------------------------------------
def test_results_are_on_disk_after_each_block_before_close(tmp_path):
    path = tmp_path / "r.csv"
    w = ResultsWriter(path, ["time", "p"])
    w.write_block(np.array([[0.0, 1e5], [0.1, 2e5]]))
    # a second reader sees the flushed rows while the writer is still open (a killed run keeps them)
    assert np.allclose(read_results(path)["p"], [1e5, 2e5])
    w.write_block(np.array([[0.2, 3.25e5]]))
    w.close()
    got = read_results(path)
    assert list(got) == ["time", "p"] and np.allclose(got["time"], [0, 0.1, 0.2]) and got["p"][-1] == 3.25e5


# ---- analysis against closed forms ---------------------------------------------
def second_order_step(t, zeta, wn, size):
    """Unit step response of a linear second-order system, scaled by size."""
    wd = wn * math.sqrt(1 - zeta**2)
    return size * (1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * t)))


@pytest.mark.parametrize("zeta", [0.05, 0.15, 0.3])
def test_overshoots_of_a_second_order_step(zeta):
    wn, size, t_step = 2 * math.pi * 3.0, 20e5, 1.0
    t = np.arange(0, 12, 1e-4)
    y = 63e5 + np.where(t >= t_step, second_order_step(np.maximum(t - t_step, 0), zeta, wn, size), 0.0)
    o = step_overshoots(t, y, t_step)
    e = math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2))  # overshoot fraction per half period
    assert o.settled == pytest.approx(63e5 + size, rel=1e-5)
    assert o.d1 == pytest.approx(size * e, rel=1e-3)
    assert o.d2 == pytest.approx(size * e**2, rel=1e-3)
    assert o.damping_ratio == pytest.approx(zeta, rel=1e-3)
    wd = wn * math.sqrt(1 - zeta**2)
    assert o.t1 - t_step == pytest.approx(math.pi / wd, abs=2e-4)
    assert o.t2 - t_step == pytest.approx(2 * math.pi / wd, abs=2e-4)


def test_overshoots_do_not_depend_on_the_record_length_or_a_drift():
    """A pressure that keeps drifting after its transient (the crane's load changes as
    the boom rises): D1, D2 must not change with where the record ends, and must equal
    the drift-free values to the drift's first order. A small fast wiggle on top is
    passed over."""
    zeta, wn, size, t_step = 0.2, 2 * math.pi * 4.0, 8e5, 1.0
    t = np.arange(0, 20, 1e-4)
    tt = np.maximum(t - t_step, 0)
    clean = 63e5 + np.where(t >= t_step, second_order_step(tt, zeta, wn, size), 0.0)
    drift = np.where(t >= t_step, -0.3e5 * tt, 0.0)  # -0.3 bar/s
    wiggle = 0.02 * size * np.sin(2 * np.pi * 60 * t) * np.exp(-tt)
    ref = step_overshoots(t, clean, t_step)
    got = [step_overshoots(t[t < end], (clean + drift + wiggle)[t < end], t_step) for end in (3.0, 10.0, 20.0)]
    for o in got:
        assert (o.d1, o.d2) == (got[0].d1, got[0].d2)
        # the wiggle (±0.16 bar at P1) and the drift over half a period move the extremes a little
        assert o.d1 == pytest.approx(ref.d1, rel=0.05) and o.d2 == pytest.approx(ref.d2, rel=0.08)
    assert got[0].ratio == pytest.approx(ref.ratio, rel=0.1)


def test_overdamped_step_has_no_second_overshoot():
    t = np.arange(0, 5, 1e-3)
    y = np.where(t >= 1, 1 - np.exp(-(t - 1) * 5), 0.0)
    assert step_overshoots(t, y, 1.0).d2 == 0.0


def test_amplitude_at_the_input_frequency():
    t = np.arange(0, 10, 1e-3)
    rng = np.random.default_rng(1)
    y = (
        65e5
        + 3e5 * np.sin(2 * np.pi * 5 * t + 0.4)
        + 1e5 * np.sin(2 * np.pi * 13.7 * t)
        + 2e5 * np.exp(-t)
        + 1e3 * rng.standard_normal(t.size)
    )
    assert amplitude_at(t, y, 5.0, skip_periods=25) == pytest.approx(3e5, rel=2e-3)
    f, a = spectrum(t, y, t_start=5.0)
    assert f[np.argmax(a)] == pytest.approx(5.0, abs=0.2)


# ---- binding parser ----------------------------------------------------------
GOOD = {"fmu": "x", "actuators": [{"actuator": "lift", "stroke": "lift.x", "rate": "lift.v", "force": "lift.F"}]}


def test_binding_refuses_unknown_keys_with_a_suggestion():
    bad = {**GOOD, "actuators": [{**GOOD["actuators"][0], "forse": "lift.F"}]}
    with pytest.raises(CosimError, match=r"cosim.actuators\[0\].forse: unknown key 'forse' \(did you mean force\?\)"):
        parse_binding(bad, "m.toml", actuator_names=["lift"])


def test_binding_refuses_an_actuator_the_model_lacks():
    with pytest.raises(CosimError, match="no actuator 'lift'.*actuators: boom"):
        parse_binding(GOOD, "m.toml", actuator_names=["boom"])


def test_binding_needs_the_exchanged_names():
    bad = {"actuators": [{"actuator": "lift", "stroke": "lift.x", "rate": "lift.v"}]}
    with pytest.raises(CosimError, match="needs 'force'"):
        parse_binding(bad, "m.toml", actuator_names=["lift"])


def test_scheme_names():
    assert Scheme.parse("jacobi") == Scheme("jacobi", "extrapolate", 0)
    assert Scheme.parse("gauss-seidel/hold+1") == Scheme("gauss-seidel", "hold", 1)
    with pytest.raises(CosimError, match="coupling 'seidel' unknown"):
        Scheme.parse("seidel")
