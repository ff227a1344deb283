"""`fmu-build --mechanics`: the multibody model as an FMU, against the built-in mechanics.

The FMU compiles cosim/multibody/kernel.c, the C the Simulator runs, with the model's
arrays and the Simulator's settings generated as data, so stepping it per doStep with
the forces held must give the Simulator's step_rk4 to rounding (here: bit for bit, the
same operations in the same order). Checked for the jib crane, the excavator (a joint
drive on its slew joint) and the four-bar closed by a cut joint (RK4 with projections);
then the FMU state round trip, the sub-step parameter, the importers (fmpy's
simulate_fmu in CS and ME, libcosim), the validators and the refusals.
"""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmu_support import Instance

from cosim.multibody import ModelFileError, SimulationError, Simulator, load_model
from fmu_build.cli import main
from fmu_build.mechanics import build_mechanics_fmu
from fmu_build.validate import validate_fmu

ROOT = Path(__file__).resolve().parents[1]
MODELS = {
    "jib": ROOT / "models" / "jib_crane.toml",
    "excavator": ROOT / "models" / "excavator.toml",
    "four_bar": ROOT / "tests" / "models_mbs" / "four_bar.toml",
}
H = 1e-3


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    folder = tmp_path_factory.mktemp("mechanics")
    return {key: build_mechanics_fmu(path, folder) for key, path in MODELS.items()}


def drive_names(model) -> list[str]:
    """The FMU inputs in the kernel's drive order: actuator forces, then one per coordinate."""
    joints = [j for j in model.joints if j.type != "fixed"]
    return [f"{a}.force" for a in model.actuator_names] + [
        f"{j.name}.{'torque' if j.type == 'revolute' else 'force'}" for j in joints
    ]


def state_names(model) -> list[str]:
    return list(model.coordinate_names) + [f"{n}.rate" for n in model.coordinate_names]


def assembled_four_bar(sim):
    """Crank at 0.3 rad turning at 20 rad/s, the loop closed (as tests/test_multibody_loops.py)."""
    guess, rates = np.zeros(sim.model.n_dof), np.zeros(sim.model.n_dof)
    guess[0], rates[0] = 0.3, 20.0
    z = sim.solve_loop_closure(guess, fixed=["crank_angle"])
    return z, sim.consistent_velocities(z, rates, fixed=["crank_angle"])


def initial_values(model, z, zd) -> dict[str, float]:
    values = {f"{n}.initial": float(x) for n, x in zip(model.coordinate_names, z)}
    values.update({f"{n}.initialRate": float(x) for n, x in zip(model.coordinate_names, zd)})
    return values


def forces_at(key, sim, held, t):
    """Drive forces at t: the static ones modulated (two frequencies), a slew or crank torque."""
    model = sim.model
    na, nd = len(model.actuators), model.n_dof
    f = np.zeros(na + nd)
    f[:na] = held[:na] * (1.0 + 0.05 * math.sin(7.0 * t) + 0.02 * math.cos(31.0 * t))
    if key == "excavator":
        f[na + model.coordinate_index("slew_joint")] = 800.0 * math.sin(3.0 * t)
    if key == "four_bar":
        f[na + model.coordinate_index("crank_angle")] = 0.2 * math.sin(5.0 * t)
    return f


def start(key):
    """(model, simulator at its start state, FMU start values, static actuator forces)."""
    model = load_model(MODELS[key])
    sim = Simulator(model)
    if key == "four_bar":
        z, zd = assembled_four_bar(sim)
        sim.set_state(z, zd)
        return model, sim, initial_values(model, z, zd), np.zeros(len(model.actuators))
    return model, sim, {}, sim.static_actuator_forces(model.initial_z)


def run_both(fmu, key, n, forces):
    """n steps of the Simulator and of the FMU with the same held forces; the largest
    relative difference of z, zd and the actuator outputs over all steps, and the final z."""
    model, sim, values, held = start(key)
    inst = Instance(fmu).initialize(values)
    inputs, states = drive_names(model), state_names(model)
    acts = model.actuator_names
    elements = [f"{a}.{q}" for a in acts for q in ("length", "stroke", "strokeRate")]
    closed = np.array([a.closed_length for a in model.actuators])
    worst = 0.0
    for k in range(n):
        f = forces(sim, held, k * H)
        sim.drive_forces[:] = f
        inst.set_values(dict(zip(inputs, f)))
        inst.fmu.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
        sim.step_rk4(H)
        ours = np.array(inst.get(states + elements))
        theirs = np.concatenate(
            [
                sim.z,
                sim.zd,
                np.column_stack([sim.actuator_length, sim.actuator_length - closed, sim.actuator_rate]).reshape(-1),
            ]
        )
        scale = np.maximum(np.abs(theirs), 1e-3)
        worst = max(worst, float(np.max(np.abs(ours - theirs) / scale)))
    inst.free()
    return worst, sim


@pytest.mark.parametrize("key", ["jib", "excavator", "four_bar"])
@pytest.mark.parametrize("kind", ["constant", "time_varying"])
def test_the_fmu_steps_as_the_simulator_under_the_same_held_forces(fmus, key, kind):
    def forces(sim, held, t):
        if kind == "constant":
            f = np.zeros(len(sim.drive_forces))
            f[: len(held)] = 0.97 * held  # the machine sags
            if key == "four_bar":  # a constant crank torque
                f[len(held) + sim.model.coordinate_index("crank_angle")] = 0.1
            return f
        return forces_at(key, sim, held, t)

    worst, sim = run_both(fmus[key], key, 400, forces)
    assert worst <= 1e-12, worst
    moved = np.max(np.abs(sim.z - start(key)[1].z))
    assert moved > 1e-4  # a motion was compared, not a pose at rest
    if key == "four_bar":
        assert sim.constraint_violation() < 1e-10


def test_the_jib_at_rest_with_the_static_forces_stays_put(fmus):
    model, sim, _, held = start("jib")
    inst = Instance(fmus["jib"]).initialize({f"{a}.force": f for a, f in zip(model.actuator_names, held)})
    sim.actuator_forces[:] = held
    states = state_names(model)
    for k in range(1000):
        inst.fmu.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
        sim.step_rk4(H)
    z = np.array(inst.get(states))
    inst.free()
    assert np.array_equal(z, np.concatenate([sim.z, sim.zd]))
    assert np.max(np.abs(z[: model.n_dof] - model.initial_z)) < 1e-9
    assert np.max(np.abs(z[model.n_dof :])) < 1e-9


def test_constraint_violation_and_accelerations_are_the_simulators(fmus):
    model, sim, values, _ = start("four_bar")
    inst = Instance(fmus["four_bar"]).initialize(values)
    n = model.coordinate_names
    for k in range(50):
        inst.fmu.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
        sim.step_rk4(H)
    assert inst.get(["mechanics.constraintViolation"])[0] == sim.constraint_violation()
    assert np.array_equal(inst.get([f"der({c}.rate)" for c in n]), sim.accelerations(sim.z, sim.zd))
    assert np.array_equal(inst.get([f"der({c})" for c in n]), sim.zd)
    inst.free()


def test_fmu_state_get_set_and_serialize_round_trip_the_mechanics_exactly(fmus):
    for key in ("excavator", "four_bar"):
        model, sim, values, held = start(key)
        inst = Instance(fmus[key]).initialize(values)
        inputs, outputs = drive_names(model), state_names(model) + ["mechanics.constraintViolation"]

        def steps(instance, k0, k1, key=key, sim=sim, held=held, inputs=inputs, outputs=outputs):
            rows = []
            for k in range(k0, k1):
                instance.set_values(dict(zip(inputs, forces_at(key, sim, held, k * H))))
                instance.fmu.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
                rows.append(instance.get(outputs))
            return np.array(rows)

        steps(inst, 0, 100)
        saved = inst.fmu.getFMUstate()
        blob = inst.fmu.serializeFMUstate(saved)
        first = steps(inst, 100, 200)
        inst.fmu.setFMUstate(saved)
        assert np.array_equal(steps(inst, 100, 200), first), key
        other = Instance(fmus[key], name="other").initialize()
        other.fmu.setFMUstate(other.fmu.deSerializeFMUstate(blob))
        assert np.array_equal(steps(other, 100, 200), first), key
        assert other.fmu.serializeFMUstate(other.fmu.getFMUstate()) == inst.fmu.serializeFMUstate(
            inst.fmu.getFMUstate()
        )  # every byte, the kernel's workspace included
        inst.fmu.freeFMUstate(saved)
        other.free()
        inst.free()


def test_internal_step_makes_equal_rk4_sub_steps_and_bounds_them(fmus):
    model, sim, _, held = start("jib")
    inputs = drive_names(model)
    inst = Instance(fmus["jib"]).initialize({"mechanics.internalStep": 2.5e-4})
    for k in range(100):
        f = forces_at("jib", sim, held, k * H)
        sim.drive_forces[:] = f
        inst.set_values(dict(zip(inputs, f)))
        inst.fmu.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
        for _ in range(4):
            sim.step_rk4(H / 4)
    assert np.array_equal(inst.get(state_names(model)), np.concatenate([sim.z, sim.zd]))
    inst.free()
    inst = Instance(fmus["jib"]).initialize({"mechanics.internalStep": 1e-9})
    with pytest.raises(FMICallException):
        inst.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=H)
    assert "mechanics.internalStep = 1e-09 s" in inst.errors()[-1] and "at most 100000" in inst.errors()[-1]
    inst.free()


def test_a_step_the_kernel_refuses_is_the_error_state_with_the_simulators_reason(fmus):
    """A force that makes the state non-finite: the Simulator raises, the FMU enters the error
    state with the same text, and a state saved before the step restarts it."""
    model = load_model(MODELS["jib"])
    sim = Simulator(model)
    sim.step_rk4(H)
    sim.actuator_forces[0] = 1e306
    with pytest.raises(SimulationError) as refusal:
        sim.step_rk4(H)
    inst = Instance(fmus["jib"]).initialize()
    inst.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=H)
    saved = inst.fmu.getFMUstate()
    inst.set_values({"lift.force": 1e306})
    with pytest.raises(FMICallException):
        inst.fmu.doStep(currentCommunicationPoint=H, communicationStepSize=H)
    assert inst.errors()[-1] == f"fmi2DoStep at t = 0.001: {refusal.value}"
    inst.fmu.setFMUstate(saved)
    inst.set_values({"lift.force": 0.0})
    inst.fmu.doStep(currentCommunicationPoint=H, communicationStepSize=H)
    assert math.isfinite(inst.get(["lift_joint"])[0])
    inst.free()


def test_the_variables_carry_the_result_columns_of_a_co_simulation(fmus):
    md = read_model_description(str(fmus["excavator"]), validate=False)
    v = {x.name: x for x in md.modelVariables}
    model = load_model(MODELS["excavator"])
    for c in model.coordinate_names:
        assert v[c].causality == v[f"{c}.rate"].causality == "output"
        assert v[f"{c}.torque"].causality == "input" and v[f"{c}.torque"].unit == "N.m"
        assert float(v[f"{c}.initial"].start) == 0.0 and v[f"{c}.initial"].causality == "parameter"
    for a in model.actuators:
        for q in ("stroke", "strokeRate", "length"):
            assert v[f"{a.name}.{q}"].causality == "output"
        assert v[f"{a.name}.force"].causality == "input" and v[f"{a.name}.force"].unit == "N"
        assert float(v[f"{a.name}.closedLength"].start) == a.closed_length
        assert float(v[f"{a.name}.maxStroke"].start) == a.stroke
    assert v["mechanics.internalStep"].start == "0.0"
    assert [float(v[f"mechanics.gravity.{x}"].start) for x in "xyz"] == list(model.gravity)
    assert [d.variable.name for d in md.derivatives] == [
        x for c in model.coordinate_names for x in (f"der({c})", f"der({c}.rate)")
    ]  # the ME state order


@pytest.mark.parametrize("key", list(MODELS))
def test_fmpy_and_fmu_build_validators_find_nothing(fmus, key):
    assert validate_fmu(fmus[key]) == []
    tool = shutil.which("fmutool", path=f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}")
    if tool:  # a third checker (fmu-manipulation-toolbox), when installed
        result = subprocess.run([tool, "-input", str(fmus[key]), "-check"], capture_output=True, text=True, timeout=120)
        assert result.returncode == 0 and "No semantic error" in result.stdout + result.stderr


def test_loads_springs_and_a_prismatic_joint_step_as_the_simulator(tmp_path):
    """tests/models_mbs/slider.toml (a spring-damper on a prismatic joint) with a load: the
    load's inputs start at the file's values and a change between steps acts as sim.loads."""
    path = tmp_path / "slider_load.toml"
    path.write_text(
        (ROOT / "tests" / "models_mbs" / "slider.toml").read_text()
        + """
[[loads]]
name = "push"
marker = "slider_centre"
force = [1.0, 2.0, 3.0]
torque = [0.0, 0.0, 0.5]
"""
    )
    fmu = build_mechanics_fmu(path, tmp_path)
    sim = Simulator(load_model(path))
    sim.set_state([0.1])
    inst = Instance(fmu).initialize({"slide.initial": 0.1})
    assert inst.get([f"push.{q}.{x}" for q in ("force", "torque") for x in "xyz"]) == [1.0, 2.0, 3.0, 0.0, 0.0, 0.5]
    for k in range(300):
        if k == 100:
            inst.set_values({"push.force.x": -20.0, "slide.force": 3.0})
            sim.loads[0, 0], sim.joint_forces[0] = -20.0, 3.0
        inst.fmu.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
        sim.step_rk4(H)
        assert inst.get(["slide", "slide.rate"]) == [sim.z[0], sim.zd[0]]
    inst.free()
    assert validate_fmu(fmu) == []


def test_a_model_without_joint_coordinates_builds_a_valid_fmu(tmp_path):
    path = tmp_path / "frame.toml"
    path.write_text("""[model]
name = "frame"
[[bodies]]
name = "frame"
mass = 1.0
com = [0.0, 0.0, 0.0]
inertia = [1.0, 1.0, 1.0, 0.0, 0.0, 0.0]
[[joints]]
name = "mount"
type = "fixed"
parent = "ground"
child = "frame"
""")
    assert validate_fmu(build_mechanics_fmu(path, tmp_path)) == []


def test_fmpy_simulate_fmu_co_simulation_and_model_exchange(fmus):
    """fmpy's CS driver with constant forces gives the Simulator's run (fmpy's step sizes
    differ from H by rounding); its ME run (CVODE on the FMU's derivatives) agrees with
    RK4 to the integrators' error."""
    model, sim, _, held = start("jib")
    start_values = {f"{a}.force": 0.9 * f for a, f in zip(model.actuator_names, held)}
    names = list(model.coordinate_names)
    cs = simulate_fmu(fmus["jib"], start_values=start_values, stop_time=0.5, output_interval=H, output=names)
    sim.actuator_forces[:] = 0.9 * held
    expected = []
    for _ in range(500):
        sim.step_rk4(H)
        expected.append(sim.z.copy())
    for j, name in enumerate(names):
        np.testing.assert_allclose(cs[name][1:], np.array(expected)[:, j], rtol=1e-12, atol=1e-15, err_msg=name)
    me = simulate_fmu(
        fmus["jib"],
        fmi_type="ModelExchange",
        start_values=start_values,
        stop_time=0.5,
        output_interval=H,
        relative_tolerance=1e-10,
        output=names,
    )
    for j, name in enumerate(names):
        assert np.max(np.abs(me[name][1:] - np.array(expected)[:, j])) < 1e-8, name
    assert abs(expected[-1][0] - model.initial_z[0]) > 1e-2  # the crane fell a visible angle


def test_libcosim_runs_the_fmu_and_agrees_with_fmpy(fmus):
    """libcosim (C++) as a second importer: the static forces as initial values, the lift
    force raised mid-run by the override manipulator; the lift angle equals an fmpy run
    with the same inputs to rounding."""
    libcosim = pytest.importorskip("libcosimpy")
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    assert libcosim
    log_output_level(CosimLogLevel.WARNING)
    model, _, _, held = start("jib")
    forces = {f"{a}.force": float(f) for a, f in zip(model.actuator_names, held)}
    steps, switch, raised = 200, 50, 1.1 * forces["lift.force"]
    inst = Instance(fmus["jib"]).initialize(forces)
    by_fmpy = []
    for k in range(steps):
        if k == switch:
            inst.set_values({"lift.force": raised})
        inst.fmu.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
        by_fmpy.append(inst.get(["lift_joint", "tilt_joint"]))
    vr = inst.vr
    inst.free()

    execution = CosimExecution.from_step_size(step_size=int(round(H * 1e9)))
    slave = execution.add_local_slave(CosimLocalSlave(fmu_path=str(fmus["jib"]), instance_name="jib"))
    for name, value in forces.items():
        execution.real_initial_value(slave, vr[name], value)
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    manipulator = CosimManipulator.create_override()
    execution.add_manipulator(manipulator)
    by_libcosim = []
    for k in range(steps):
        if k == switch:
            manipulator.slave_real_values(slave, [vr["lift.force"]], [raised])
        assert execution.step()
        by_libcosim.append(observer.last_real_values(slave, [vr["lift_joint"], vr["tilt_joint"]]))
    np.testing.assert_allclose(by_libcosim, by_fmpy, rtol=1e-12, atol=1e-15)
    by_fmpy = np.array(by_fmpy)
    assert by_fmpy[-1, 0] - by_fmpy[switch, 0] > 1e-3  # the raised force lifted the boom


def _refused(tmp_path, capsys, text):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ModelFileError) as refusal:
        Simulator(load_model(path))
    out = tmp_path / "out"
    assert main(["--mechanics", str(path), "-o", str(out)]) == 2
    assert capsys.readouterr().err == f"fmu-build: error: {refusal.value}\n"
    assert not out.exists()


@pytest.mark.parametrize(
    "edit",
    [
        ("closed_length = 0.78", "closed_length = 1.5"),  # the pins outside the stroke range
        ('type = "revolute"', 'type = "hinge"'),  # an unknown joint type
        ("mass = 270.0", "mass = -270.0"),
        ("[[markers]]", "[[markerz]]"),
    ],
)
def test_a_model_file_the_simulator_refuses_is_refused_with_its_message(tmp_path, capsys, edit):
    text = MODELS["jib"].read_text()
    assert edit[0] in text
    _refused(tmp_path, capsys, text.replace(edit[0], edit[1], 1))


def test_the_cli_builds_with_set_and_name_and_the_module_entry_point_runs(tmp_path, capsys):
    assert (
        main(
            [
                "--mechanics",
                str(MODELS["jib"]),
                "-o",
                str(tmp_path),
                "--set",
                "lift_joint.initial=0.1",
                "--name",
                "crane.fmu",
            ]
        )
        == 0
    )
    fmu = tmp_path / "crane.fmu"
    assert str(fmu) in capsys.readouterr().out
    md = read_model_description(str(fmu), validate=False)
    assert next(float(v.start) for v in md.modelVariables if v.name == "lift_joint.initial") == 0.1
    inst = Instance(fmu).initialize()
    assert inst.get(["lift_joint"]) == [0.1]
    inst.free()
    assert main(["--mechanics", str(MODELS["jib"]), "-o", str(tmp_path / "x"), "--set", "lift_joint.intial=1"]) == 2
    assert "did you mean lift_joint.initial" in capsys.readouterr().err
    result = subprocess.run(
        [sys.executable, "-m", "fmu_build", "--mechanics", str(tmp_path / "none.toml"), "-o", str(tmp_path / "y")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2 and "none.toml: no such model file" in result.stderr


def test_names_that_are_no_identifiers_are_quoted_and_clashes_refused(tmp_path, capsys):
    text = """
[model]
name = "slider crane"
[[bodies]]
name = "carriage"
mass = 10.0
com = [0.0, 0.0, 0.0]
inertia = [1.0, 1.0, 1.0, 0.0, 0.0, 0.0]
[[joints]]
name = "rail 1"
type = "prismatic"
parent = "ground"
child = "carriage"
axis = [1.0, 0.0, 0.0]
[[markers]]
name = "a"
body = "ground"
point = [-1.0, 0.0, 0.0]
[[markers]]
name = "b"
body = "carriage"
point = [0.0, 0.0, 0.0]
[[actuators]]
name = "ACTUATOR"
from = "a"
to = "b"
closed_length = 0.5
stroke = 1.0
"""
    path = tmp_path / "slider.toml"
    path.write_text(text.replace("ACTUATOR", "push"))
    fmu = build_mechanics_fmu(path, tmp_path)
    assert fmu.name == "slider_crane_mechanics.fmu"
    names = {v.name for v in read_model_description(str(fmu), validate=False).modelVariables}
    assert {"'rail 1'", "'rail 1'.rate", "'rail 1'.force", "der('rail 1'.rate)", "push.stroke"} <= names
    assert validate_fmu(fmu) == []
    path.write_text(text.replace('"rail 1"', '"push"').replace("ACTUATOR", "push"))
    assert main(["--mechanics", str(path), "-o", str(tmp_path / "out")]) == 2
    assert "two elements give the FMU variable 'push.force'" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_the_documentation_lists_the_jibs_variables(fmus):
    text = (ROOT / "docs" / "mechanics_fmu.md").read_text()
    for v in read_model_description(str(fmus["jib"]), validate=False).modelVariables:
        assert f"`{v.name}`" in text, v.name
