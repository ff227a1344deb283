"""A system of FMUs (docs/system.md): further FMUs in the [cosim] table and
connections between any output and any input.

- models/jib_crane_pi.toml: the crane's lift boom under a PI controller FMU settles at
  the setpoint, its command saturated at +10 V at first;
- Real, Integer and Boolean connections between two test FMUs (tests/models_system/)
  carry each value with one step of delay under jacobi and none under gauss-seidel when
  the source is declared first;
- the refusals, each one message naming the connection;
- the crane without extra FMUs is unchanged (compiled loop, rows equal to the Python loop).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cosim.api import run_cosim
from cosim.errors import CosimError
from cosim.machine.inputs import Commands, step_input

ROOT = Path(__file__).resolve().parents[1]
CRANE = ROOT / "models" / "jib_crane.toml"
CRANE_PI = ROOT / "models" / "jib_crane_pi.toml"
SYSTEM = Path(__file__).parent / "models_system"
SOURCE, SINK = SYSTEM / "source" / "source.toml", SYSTEM / "sink" / "sink.toml"
PI = ROOT / "models" / "controllers" / "lift_pi.toml"

# the PI example (setpoint 0.2 rad, Kp 1000 V/rad, Ki 200 V/(rad s)): the boom rises at
# the valve's full opening until the error is about 0.01 rad, then settles
SETPOINT = 0.2  # rad
SATURATED_UNTIL = 4.0  # s: the command is at its +10 V limit before this
SETTLED_AFTER = 7.0  # s: within SETTLE_TOL of the setpoint from here on
SETTLE_TOL = 1e-3  # rad


@pytest.fixture(scope="module")
def pi_run():
    return run_cosim(CRANE_PI, duration=10.0, plots=False, progress=False)


def test_the_pi_controller_saturates_then_settles_the_lift_boom(pi_run):
    r = pi_run
    assert r.error is None
    assert r.summary["loop"] == "python"
    t, angle, u = r.time, r["lift_joint"], r["controller.u"]
    assert np.all(u[t < SATURATED_UNTIL] == 10.0)
    assert np.all(np.abs(u) <= 10.0)
    late = t >= SETTLED_AFTER
    assert np.max(np.abs(angle[late] - SETPOINT)) < SETTLE_TOL
    assert np.all(np.abs(r["controller.error"] - (SETPOINT - angle)) < 1e-12)
    # lift.u comes from the controller, not from the run's input
    assert "lift.u" not in r.columns and "tilt.u" in r.columns
    assert r.summary["connected_commands"] == {"lift.u": "controller.u"}
    assert "lift.u from controller.u" in r.summary["input"]
    assert "not from the input" in r.summary["input"]


def machine(
    tmp_path, fmus: list[tuple[str, Path, dict]], connections: list[tuple[str, str]], base: Path = CRANE
) -> Path:
    """The crane's model file with [[cosim.fmus]] and [[cosim.connections]] appended."""
    text = base.read_text().split("[cosim.studies]")[0]
    for name, fmu, params in fmus:
        p = ", ".join(f'"{k}" = {v}' for k, v in params.items())
        text += f'\n[[cosim.fmus]]\nname = "{name}"\nfmu = "{fmu}"\nparameters = {{ {p} }}\n'
    for a, b in connections:
        text += f'\n[[cosim.connections]]\nfrom = "{a}"\nto = "{b}"\n'
    path = tmp_path / "machine.toml"
    path.write_text(text)
    return path


TYPED = [("source.value", "sink.x"), ("source.count", "sink.n"), ("source.flag", "sink.b")]


def run_typed(tmp_path, jib_fmu, scheme, order=("source", "sink"), steps=10, H=1e-3):
    files = {"source": SOURCE, "sink": SINK}
    path = machine(tmp_path, [(n, files[n], {}) for n in order], TYPED)
    return run_cosim(
        path,
        fmu=jib_fmu,
        duration=steps * H,
        macro_step=H,
        scheme=scheme,
        inputs=Commands({}),
        plots=False,
        progress=False,
    )


@pytest.mark.parametrize(
    "scheme,order,delay",
    [
        ("jacobi", ("source", "sink"), 1),
        ("jacobi", ("sink", "source"), 1),
        ("gauss-seidel", ("source", "sink"), 0),
        ("gauss-seidel", ("sink", "source"), 1),
    ],
)
def test_real_integer_boolean_connections_carry_values_with_the_stated_delay(tmp_path, jib_fmu, scheme, order, delay):
    r = run_typed(tmp_path, jib_fmu, scheme, order)
    assert r.error is None
    k = np.arange(r.data.shape[0])  # row k: after macro step k
    H = 1e-3
    assert np.array_equal(r["source.count"], k)
    assert np.array_equal(r["source.flag"], k % 2)
    np.testing.assert_allclose(r["source.value"], k * H, rtol=0, atol=1e-15)
    seen = np.maximum(k - delay, 0)  # row 0: the sink initialized from the source's start
    assert np.array_equal(r["sink.n_seen"], seen)
    assert np.array_equal(r["sink.b_seen"], seen % 2)
    np.testing.assert_allclose(r["sink.x_seen"], seen * H, rtol=0, atol=1e-15)


def refusal(tmp_path, jib_fmu, fmus, connections, **kw) -> str:
    with pytest.raises(CosimError) as e:
        run_cosim(
            machine(tmp_path, fmus, connections),
            fmu=jib_fmu,
            duration=0.01,
            inputs=Commands({}),
            plots=False,
            progress=False,
            **kw,
        )
    return str(e.value)


TWO = [("source", SOURCE, {}), ("sink", SINK, {})]
CONTROLLER = [("controller", PI, {})]


def test_an_unknown_instance_is_refused_with_a_close_match(tmp_path, jib_fmu):
    msg = refusal(tmp_path, jib_fmu, CONTROLLER, [("mechanics.lift_joint", "controler.angle")])
    assert "no instance 'controler'" in msg and "did you mean 'controller'" in msg


def test_an_unknown_variable_is_refused_with_close_matches(tmp_path, jib_fmu):
    msg = refusal(tmp_path, jib_fmu, CONTROLLER, [("mechanics.lift_joint", "controller.angel")])
    assert "has no variable 'angel'" in msg and "close matches: angle" in msg
    msg = refusal(tmp_path, jib_fmu, CONTROLLER, [("mechanics.lift_jiont", "controller.angle")])
    assert "mechanics have no signal 'lift_jiont'" in msg and "lift_joint" in msg


def test_an_input_connected_twice_is_refused(tmp_path, jib_fmu):
    msg = refusal(tmp_path, jib_fmu, TWO, [("source.count", "sink.n"), ("source.count", "sink.n")])
    assert "input sink.n is connected twice" in msg


def test_a_type_mismatch_is_refused_naming_both_ends(tmp_path, jib_fmu):
    msg = refusal(tmp_path, jib_fmu, TWO, [("source.count", "sink.x")])
    assert "type mismatch" in msg and "source.count is Integer" in msg and "sink.x is Real" in msg


def test_a_unit_mismatch_is_refused_naming_both_ends(tmp_path, jib_fmu):
    msg = refusal(tmp_path, jib_fmu, CONTROLLER, [("mechanics.lift.stroke", "controller.angle")])
    assert "unit mismatch" in msg and "mechanics.lift.stroke in 'm'" in msg and "controller.angle in 'rad'" in msg
    msg = refusal(tmp_path, jib_fmu, TWO, [("source.value", "sink.y")])
    assert "unit mismatch" in msg and "source.value in 's'" in msg and "sink.y declares no unit" in msg


def test_an_input_the_binding_drives_is_refused(tmp_path, jib_fmu):
    msg = refusal(tmp_path, jib_fmu, CONTROLLER, [("controller.u", "hydraulics.lift.x")])
    assert "hydraulics input 'lift.x' is already driven by the binding (actuator 'lift' stroke)" in msg


def test_corrections_and_the_compiled_loop_are_refused_with_extra_fmus(tmp_path, jib_fmu):
    msg = refusal(tmp_path, jib_fmu, TWO, TYPED, scheme="gauss-seidel+1")
    assert "no rollback" in msg
    msg = refusal(tmp_path, jib_fmu, TWO, TYPED, loop="compiled")
    assert "runs in the Python loop" in msg


def test_the_crane_without_extra_fmus_is_unchanged(jib_fmu):
    kw = dict(fmu=jib_fmu, duration=0.3, inputs=step_input("lift.u", 10.0, 0.1), plots=False, progress=False)
    auto = run_cosim(CRANE, **kw)
    python = run_cosim(CRANE, loop="python", **kw)
    assert auto.summary["loop"] == "compiled" and python.summary["loop"] == "python"
    assert auto.columns == python.columns
    assert "fmus" not in auto.summary
    np.testing.assert_array_equal(auto.data, python.data)


def test_cosim_run_runs_the_pi_example(tmp_path, capsys):
    import json

    from cosim.cli.main import main

    out = tmp_path / "run"
    assert (
        main(
            [
                "run",
                "--model",
                str(CRANE_PI),
                "--duration",
                "0.5",
                "-o",
                str(out),
                "--no-progress",
                "--no-plots",
                "--input",
                "lift.u=step:5@0.1",
            ]
        )
        == 0
    )
    summary = json.loads((out / "summary.json").read_text())
    assert summary["connected_commands"] == {"lift.u": "controller.u"}
    assert "its lift.u unused" in summary["input"]
    header = (out / "results.csv").read_text().splitlines()[0]
    assert '"controller.u"' in header and '"lift.u"' not in header


def test_the_pi_example_settles_under_jacobi_too():
    r = run_cosim(CRANE_PI, duration=10.0, scheme="jacobi", plots=False, progress=False)
    assert r.error is None
    late = r.time >= SETTLED_AFTER
    assert np.max(np.abs(r["lift_joint"][late] - SETPOINT)) < SETTLE_TOL


@pytest.mark.parametrize("scheme", ["jacobi", "gauss-seidel"])
def test_a_hydraulics_output_feeds_an_extra_fmu_one_step_late(tmp_path, jib_fmu, scheme):
    # the sink steps before the hydraulics under either coupling: it gets p_A of t_k
    path = machine(tmp_path, [("sink", SINK, {})], [("hydraulics.lift.pA", "sink.p")])
    r = run_cosim(
        path,
        fmu=jib_fmu,
        duration=0.05,
        scheme=scheme,
        inputs=step_input("lift.u", 10.0, 0.01),
        plots=False,
        progress=False,
    )
    assert r.error is None
    p, seen = r["lift.pA"], r["sink.p_seen"]
    assert seen[0] == p[0]
    np.testing.assert_array_equal(seen[1:], p[:-1])
    assert np.ptp(p) > 1e5  # the step moved it


def test_the_monolithic_coupling_and_the_ssp_export_refuse_a_system_of_fmus(tmp_path):
    """Neither knows the extra FMUs yet: each says so instead of dropping the controller."""
    from cosim.errors import CosimError
    from cosim.fmi.ssp import export_ssp
    from cosim.stepping.monolithic import run_monolithic
    from hydrocosim_models import model_path

    machine = model_path("jib_crane_pi")
    with pytest.raises(CosimError, match=r"\[\[cosim.fmus\]\] \(controller\) need the co-simulation"):
        run_monolithic(machine, duration=0.1, plots=False, progress=False)
    with pytest.raises(CosimError, match=r"\[\[cosim.fmus\]\] \(controller\) and their connections are not exported"):
        export_ssp(machine, tmp_path / "x.ssp")
    assert not (tmp_path / "x.ssp").exists()


def test_the_shipped_controller_fmu_passes_the_validators(build_fmu_factory):
    """The PI controller is an FMU we ship: fmpy's validation, fmu_build's own checks and,
    if installed, fmutool -check (XSD conformity and FMI 2.0 semantics) find nothing."""
    import os
    import shutil
    import subprocess
    import sys

    from fmpy.validation import validate_fmu as fmpy_validate

    from fmu_build.validate import validate_fmu

    fmu = build_fmu_factory(PI)
    assert fmpy_validate(str(fmu)) == []
    assert validate_fmu(fmu) == []
    tool = shutil.which("fmutool", path=f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}")
    if tool:
        result = subprocess.run([tool, "-input", str(fmu), "-check"], capture_output=True, text=True, timeout=120)
        report = result.stdout + result.stderr
        assert result.returncode == 0 and "No semantic error" in report, report
