"""The compiled co-simulation loop (cosim/stepping/cosim_loop.c) makes the same macro steps as the
schemes' Python steps (cosim/stepping/schemes.py), the readable reference: every scheme, every
path through the record loop (blocks, command chunks, record_every, snapshots, a
failing FMU call, Ctrl-C), the crane, a machine with a motor (scattered drives) and an
FMU of another kind. Same operations in the same order on the same machine: the rows
agree to rounding (here: exactly)."""

import numpy as np
import pytest

from cosim.api import as_commands, load_machine, resolve_fmu
from cosim.errors import CosimError, RunInterrupted
from cosim.fmi.slave import FmuSlave
from cosim.machine.inputs import Commands, Sine, Step, step_input
from cosim.stepping import schemes
from cosim.stepping.master import CoSimulation
from hydrocosim_models import model_path

HERE = __import__("pathlib").Path(__file__).parent


def run(machine, loop, scheme="gauss-seidel", inputs=None, duration=0.3, H=1e-3, fmu=None, parameters=None, **kw):
    model, binding, _ = load_machine(machine)
    fmu = fmu or resolve_fmu(binding, None, None, None)
    with FmuSlave(fmu) as slave:
        cs = CoSimulation(model, binding, slave)
        cs.start(parameters=parameters)
        commands = as_commands(inputs if inputs is not None else step_input("lift.u", 10.0, 0.05), binding)
        try:
            r = cs.run(commands, duration, H, scheme, loop=loop, **kw)
        except RunInterrupted as stop:
            r = stop.result
        assert r.summary["loop"] == loop
        return r


def assert_same(a, b):
    assert a.columns == b.columns
    assert a.data.shape == b.data.shape and a.data.shape[0] > 1
    scale = np.maximum(np.nanmax(np.abs(a.data), axis=0), 1e-300)
    np.testing.assert_array_equal(np.isnan(a.data), np.isnan(b.data))
    assert np.all(np.nan_to_num(np.abs(a.data - b.data)) <= 1e-13 * scale)
    assert a.summary["simulated_time_s"] == b.summary["simulated_time_s"]
    assert a.summary["macro_steps"] == b.summary["macro_steps"]
    assert (a.error is None) == (b.error is None)
    if a.error is not None:
        assert str(a.error) == str(b.error)


@pytest.mark.parametrize(
    "scheme",
    ["gauss-seidel", "gauss-seidel/hold", "jacobi", "jacobi/hold", "gauss-seidel/extrapolate+1", "jacobi/hold+2"],
)
def test_every_scheme_steps_the_crane_alike(jib_fmu, scheme):
    # a valve sine makes the cylinders reverse: the reversal rule is exercised
    inputs = Commands({"lift.u": Sine(8.0, 5.0), "tilt.u": Step(-6.0, 0.1)})
    py = run(None, "python", scheme, inputs, fmu=jib_fmu)
    c = run(None, "compiled", scheme, inputs, fmu=jib_fmu)
    assert_same(py, c)
    assert np.ptp(c["lift_joint"]) > 1e-4  # it moved


def test_blocks_chunks_decimation_and_snapshots_alike(jib_fmu, monkeypatch):
    from cosim.stepping import master

    monkeypatch.setattr(master, "CHUNK_STEPS", 37)  # command chunks end inside blocks
    kw = dict(block_steps=11, record_every=3, snapshot_times=(0.0, 0.05, 0.1234, 0.3))
    py = run(None, "python", fmu=jib_fmu, duration=0.301, **kw)
    c = run(None, "compiled", fmu=jib_fmu, duration=0.301, **kw)
    assert_same(py, c)
    assert c.data.shape[0] == 1 + 301 // 3 + 1  # every 3rd step and the last one
    assert [t for t, _, _ in c.snapshots] == [t for t, _, _ in py.snapshots]
    assert len(c.snapshots) == 4
    for (_, m1, b1), (_, m2, b2) in zip(py.snapshots, c.snapshots):
        for name in m1:
            np.testing.assert_array_equal(m1[name], m2[name])
        assert b1.keys() == b2.keys()
        for name, (rot, pos) in b1.items():
            np.testing.assert_array_equal(rot, b2[name][0])
            np.testing.assert_array_equal(pos, b2[name][1])


def test_a_machine_with_a_motor_and_scattered_drives_alike():
    # the excavator's slew motor drives a joint coordinate: drives are not contiguous
    moves = Commands(
        {
            "boom_valve.u": Step(10.0, 0.02),
            "arm_valve.u": Step(-6.0, 0.03),
            "bucket_valve.u": Step(8.0, 0.03),
            "slew_valve.u": Step(5.0, 0.02),
        }
    )
    py = run(model_path("excavator"), "python", inputs=moves, duration=0.1)
    c = run(model_path("excavator"), "compiled", inputs=moves, duration=0.1)
    assert_same(py, c)


def test_an_fmu_of_another_kind_alike(build_fmu_factory):
    machine = HERE / "models_cosim" / "boom_air_spring.toml"
    fmu = build_fmu_factory(HERE / "models_cosim" / "air_spring" / "air_spring.toml")
    inputs = step_input("valve.signal", 2.0, 0.05)
    for scheme in ("gauss-seidel", "jacobi"):
        assert_same(run(machine, "python", scheme, inputs, fmu=fmu), run(machine, "compiled", scheme, inputs, fmu=fmu))


class FailsAt:
    """A valve command that becomes NaN at t_fail: the FMU refuses the fmi2SetReal."""

    def __init__(self, t_fail):
        self.t_fail = t_fail

    def sample(self, t):
        t = np.asarray(t, float)
        return np.where(t < self.t_fail, 2.0, np.nan)

    def describe(self):
        return f"NaN from {self.t_fail} s"


@pytest.mark.parametrize("scheme", ["gauss-seidel", "jacobi/hold+1"])
def test_a_failing_fmu_call_stops_both_loops_alike(jib_fmu, scheme):
    a, b = (
        run(None, loop, scheme, Commands({"lift.u": FailsAt(0.1234)}), fmu=jib_fmu, block_steps=50)
        for loop in ("python", "compiled")
    )
    assert_same(a, b)
    # the rows name the cause (the NaN command) before the FMU's refusal of it
    assert "lift.u is nan" in str(a.error)
    assert a.summary["macro_steps"] == 124 and a.data.shape[0] == 125  # every good step kept


def test_ctrl_c_keeps_the_same_rows(jib_fmu):
    class Interrupt:
        def __init__(self):
            self.calls = 0

        def update(self, done, text=""):
            self.calls += 1
            if self.calls == 3:
                raise KeyboardInterrupt

    a = run(None, "python", fmu=jib_fmu, progress=Interrupt(), block_steps=20)
    b = run(None, "compiled", fmu=jib_fmu, progress=Interrupt(), block_steps=20)
    assert_same(a, b)
    assert a.summary["stopped"].startswith("interrupted")
    assert a.data.shape[0] == 60  # three blocks of 20 rows, flushed before the progress call


def test_a_new_scheme_is_one_class_and_runs_in_the_python_loop(jib_fmu, monkeypatch):
    class HalfStepJacobi(schemes.Jacobi):
        """A scheme of this test: Jacobi without a compiled form."""

        name = "test-jacobi"
        compiled = None

    monkeypatch.setitem(schemes.COUPLINGS, "test-jacobi", HalfStepJacobi)
    auto = run(None, "python", "test-jacobi", fmu=jib_fmu)
    assert_same(auto, run(None, "compiled", "jacobi", fmu=jib_fmu))
    with pytest.raises(CosimError, match="no compiled loop"):
        run(None, "compiled", "test-jacobi", fmu=jib_fmu)


def test_auto_takes_the_compiled_loop_where_it_applies(jib_fmu):
    model, binding, _ = load_machine(None)
    with FmuSlave(jib_fmu) as slave:
        cs = CoSimulation(model, binding, slave)
        cs.start()
        r = cs.run(as_commands(step_input("lift.u", 10.0, 0.0), binding), 0.01, 1e-3)
    assert r.summary["loop"] == "compiled"
