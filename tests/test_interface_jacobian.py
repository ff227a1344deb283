"""The interface Jacobian (cosim/stepping/schemes.py; docs/theory.md, "The interface Jacobian"):
the mechanics integrate the FMU's direct feedthrough D = ∂F/∂v (its analytic directional
derivative) as a damper inside each macro step instead of holding the force.

At rest, the excavator's cylinder friction (a tanh of 1 mm/s: a damper of 3e5 N·s/m) held
over a 1 ms step rings at 1/(2H) on the light bucket; with the option nothing moves. The
compiled loop makes the Python step's operations bit for bit; an FMU without directional
derivatives runs as without the option."""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import pytest

from cosim.api import run_cosim
from cosim.fmi.slave import FmuSlave
from cosim.machine.inputs import Commands, Sine, Step
from hydrocosim_models import model_path

EXCAVATOR = model_path("excavator")
REST_RATE = 1e-6  # m/s: "at rest" (the chatter without the option is hundreds of times more)


def at_rest(interface_jacobian: bool | None, macro_step: float = 1e-3, **kw):
    r = run_cosim(
        EXCAVATOR,
        inputs=Commands({}),
        duration=0.6,
        macro_step=macro_step,
        interface_jacobian=interface_jacobian,
        plots=False,
        progress=False,
        log=lambda m: None,
        **kw,
    )
    assert r.error is None
    return r


def stroke_rates(r) -> dict[str, float]:
    """The largest |stroke rate| of each actuator over the run's second half."""
    half = r.data.shape[0] // 2
    return {c: float(np.max(np.abs(r[c][half:]))) for c in r.columns if c.endswith(".strokeRate")}


def test_the_excavator_at_rest_does_not_chatter_with_the_interface_jacobian():
    on = stroke_rates(at_rest(True))
    assert len(on) == 4 and all(v < REST_RATE for v in on.values()), on
    # the shipped file turns it on ([cosim] interface_jacobian): its default run rests, bit for bit the same
    default = at_rest(None)
    assert default.summary["interface_jacobian"] == "on"
    assert stroke_rates(default) == on
    # the case can fail: without the option the friction damper held over the step rings
    off = stroke_rates(at_rest(False))
    assert off["bucket.strokeRate"] > 10 * REST_RATE, off


def test_the_damper_limit_keeps_rk4_stable_at_a_longer_step(monkeypatch):
    """At 2 ms the bucket's |D| H / m is about 4, beyond RK4's real-axis bound 2.785: the
    damper handed to the mechanics is limited to 2.5 m/H (the rest stays explicit) and the
    machine stays at rest; without the limit RK4 itself rings."""
    from cosim.stepping import schemes, stability

    limited = stroke_rates(at_rest(True, macro_step=2e-3))
    assert all(v < REST_RATE for v in limited.values()), limited
    for module in (schemes, stability):
        monkeypatch.setattr(module, "DAMPER_LIMIT", np.inf)
    unlimited = stroke_rates(at_rest(True, macro_step=2e-3))
    assert unlimited["bucket.strokeRate"] > 10 * REST_RATE, unlimited


def test_the_stable_step_map_reads_the_damper_as_integrated():
    from cosim.stepping.stability import stable_step

    k, c, m = 7.6e5, 3e5, 150.0  # the excavator's bucket at rest (docs/reliability.md)
    explicit = stable_step(k, c, m, "gauss-seidel", "hold")
    assert explicit == pytest.approx(min(2 * c / k, 2 * m / c), rel=1e-6)  # the closed form
    # with the damper in the mechanics' RK4 only its excess over 2.5 m/H is explicit: the
    # damper's bound 2m/c moves out, up to the lag bound 2c/k of the pressure part
    with_jacobian = stable_step(k, c, m, "gauss-seidel", "hold", jacobian=True)
    assert 4 * explicit < with_jacobian <= 2 * c / k * (1 + 1e-6)


def test_a_worker_process_fmu_runs_without_it(jib_fmu, monkeypatch):
    monkeypatch.setenv("HYDROCOSIM_ISOLATE", "always")
    kw = dict(fmu=jib_fmu, inputs=Commands({"lift.u": Step(10.0, 0.02)}), duration=0.05, plots=False, progress=False)
    r = run_cosim(**kw, interface_jacobian=True)
    assert (
        r.summary["interface_jacobian"].startswith("no effect:") and "worker process" in r.summary["interface_jacobian"]
    )
    bitwise_equal(run_cosim(**kw), r)


def test_the_stable_step_warning_names_the_option():
    """At 1 ms the excavator's bucket exceeds the explicit coupling's estimate (its damper's
    bound); the warning says the option's estimate, and with the option there is none."""
    said: list[str] = []
    kw = dict(inputs=Commands({}), duration=0.01, plots=False, progress=False, log=said.append)
    off = run_cosim(EXCAVATOR, **kw, interface_jacobian=False)
    est = off.summary["stable_step"]
    assert est["limit_s"] < 1e-3 < est["limit_with_interface_jacobian_s"]
    assert any("exceeds the estimated stable step" in m and "--interface-jacobian on" in m for m in said), said
    said.clear()
    on = run_cosim(EXCAVATOR, **kw)  # the file's default: on
    assert (
        on.summary["stable_step"]["limit_s"] > 1e-3
        and "limit_with_interface_jacobian_s" not in on.summary["stable_step"]
    )
    assert not any("exceeds the estimated stable step" in m for m in said), said


def bitwise_equal(a, b) -> None:
    assert a.columns == b.columns and a.data.shape == b.data.shape and a.data.shape[0] > 1
    assert np.array_equal(a.data.view(np.uint64), b.data.view(np.uint64))


@pytest.mark.parametrize(
    "scheme", ["gauss-seidel", "gauss-seidel/hold", "jacobi", "gauss-seidel/extrapolate+1", "jacobi/hold+2"]
)
def test_the_compiled_loop_makes_the_python_steps_bit_for_bit(jib_fmu, scheme):
    # a valve sine makes the cylinders reverse through the friction's tanh band
    inputs = Commands({"lift.u": Sine(8.0, 5.0), "tilt.u": Step(-6.0, 0.1)})
    kw = dict(fmu=jib_fmu, inputs=inputs, duration=0.3, scheme=scheme, interface_jacobian=True)
    py = run_cosim(**kw, loop="python", plots=False, progress=False)
    c = run_cosim(**kw, loop="auto", plots=False, progress=False)
    assert py.summary["loop"] == "python" and c.summary["loop"] == "compiled"
    assert c.summary["interface_jacobian"] == "on"
    bitwise_equal(py, c)
    off = run_cosim(**{**kw, "interface_jacobian": False}, plots=False, progress=False)
    assert not np.array_equal(off.data, c.data)  # the option changes the steps


def test_scattered_drives_and_a_motor_alike():
    # the excavator's slew motor is a joint drive: its damper acts on the joint coordinate
    moves = Commands({"boom_valve.u": Step(10.0, 0.02), "slew_valve.u": Step(5.0, 0.02)})
    kw = dict(inputs=moves, duration=0.1, interface_jacobian=True, plots=False, progress=False, log=lambda m: None)
    bitwise_equal(run_cosim(EXCAVATOR, loop="python", **kw), run_cosim(EXCAVATOR, loop="compiled", **kw))


def test_an_fmu_without_directional_derivatives_runs_as_before(build_fmu_factory):
    # the air spring's FMU (tests/models_cosim) has a viscous damper in its force and no
    # directional derivatives: D stays 0, the rows are those of the explicit coupling
    here = Path(__file__).parent / "models_cosim"
    fmu = build_fmu_factory(here / "air_spring" / "air_spring.toml")
    with zipfile.ZipFile(fmu) as archive:
        assert 'providesDirectionalDerivative="true"' not in archive.read("modelDescription.xml").decode()
    kw = dict(fmu=fmu, inputs={"valve.signal": Step(2.0, 0.05)}, duration=0.2, plots=False, progress=False)
    before = run_cosim(here / "boom_air_spring.toml", **kw)
    for loop in ("python", "compiled"):
        r = run_cosim(here / "boom_air_spring.toml", **kw, interface_jacobian=True, loop=loop)
        bitwise_equal(before, r)
        assert r.summary["interface_jacobian"].startswith("no effect: FMU ")
        assert r.summary["energy"]["available"]  # the explicit coupling's energy section stays
    assert np.ptp(before["air_spring.strokeRate"]) > 1e-3  # the valve moves the boom: the damper acts


def test_the_dampers_end_with_the_run(jib_fmu):
    """A run with the option leaves the mechanics as it found them: a later run without it
    gives the rows of a fresh one."""
    from cosim.api import as_commands, load_machine
    from cosim.stepping.master import CoSimulation, Scheme

    model, binding, _ = load_machine(None)
    commands = as_commands(Commands({"lift.u": Step(10.0, 0.02)}), binding)
    with FmuSlave(jib_fmu) as slave:
        cs = CoSimulation(model, binding, slave, log=lambda m: None)
        cs.start()
        cs.run(commands, 0.05, 1e-3, Scheme(interface_jacobian=True))
        assert np.all(cs.sim.drive_damping == 0.0)


def test_the_command_line_option(jib_fmu, tmp_path, capsys):
    import json

    from cosim.cli.main import main

    common = ["run", "--duration", "0.05", "--no-progress", "--no-plots"]
    assert main([*common, "--fmu", str(jib_fmu), "--interface-jacobian", "on", "-o", str(tmp_path / "on")]) == 0
    summary = json.loads((tmp_path / "on" / "summary.json").read_text())
    assert summary["interface_jacobian"] == "on" and summary["scheme"].endswith("with interface Jacobian")
    assert main([*common, "--fmu", str(jib_fmu), "--interface-jacobian", "off", "-o", str(tmp_path / "off")]) == 0
    assert "interface_jacobian" not in json.loads((tmp_path / "off" / "summary.json").read_text())
    capsys.readouterr()
    # an option of the co-simulation coupling: refused where it would do nothing, one message, exit 2
    code = main([*common, "--coupling", "monolithic", "--interface-jacobian", "on", "-o", str(tmp_path / "m")])
    err = capsys.readouterr().err
    assert code == 2 and "--interface-jacobian does nothing" in err and err.count("\n") == 1
    assert not (tmp_path / "m").exists()


def test_an_fmi3_fmu_gives_its_directional_derivatives_too(jib_fmu, tmp_path):
    """fmi3GetDirectionalDerivative, also through the compiled loop's FMI 3.0 shim: the FMI 3.0
    twin of the crane's hydraulics runs with the option as the FMI 2.0 one does, bit for bit."""
    from fmu_build.build import build_fmu

    fmu3 = build_fmu("jib-hydraulics", tmp_path, preset="oil-1.9", fmi_version=3)
    inputs = Commands({"lift.u": Sine(8.0, 5.0), "tilt.u": Step(-6.0, 0.1)})
    kw = dict(inputs=inputs, duration=0.2, scheme="jacobi", interface_jacobian=True, plots=False, progress=False)
    runs = [run_cosim(fmu=f, loop=loop, **kw) for f in (jib_fmu, fmu3) for loop in ("python", "compiled")]
    assert all(r.summary["interface_jacobian"] == "on" for r in runs)
    for r in runs[1:]:
        bitwise_equal(runs[0], r)


def test_the_mechanics_work_is_the_kinetic_energy_gained():
    """With the option the force changes inside the step (F_mech + D (v − w)); the energy
    section sums its work: on the trust machine (a slider on a cylinder, viscous friction, no
    gravity: tests/models_trust) that is the slider's kinetic energy gained."""
    import tomllib

    here = Path(__file__).parent / "models_trust"
    m = tomllib.loads((here / "mass_cylinder.toml").read_text())["bodies"][0]["mass"]
    kw = dict(macro_step=1e-4, duration=0.05, plots=False, progress=False, log=lambda s: None)
    r = run_cosim(here / "mass_cylinder.toml", interface_jacobian=True, **kw)
    assert r.summary["interface_jacobian"] == "on"
    e = r.summary["energy"]["actuators"]["cyl"]
    v = r["cyl.strokeRate"]
    gained = 0.5 * m * (v[-1] ** 2 - v[0] ** 2)
    assert abs(gained) > 1e-5  # it moved
    assert e["mechanics_work_J"] == pytest.approx(gained, rel=1e-4)
    assert abs(e["relative_residual"]) < 1e-2  # the FMU's and the mechanics' work agree
