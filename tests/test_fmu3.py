"""FMI 3.0 FMUs (`fmu-build --fmi-version 3`) against their FMI 2.0 twins, the schema and the validators.

The two versions share the table and the model C; only the layer differs. So in fmpy the
twins must give the same trajectories (Co-Simulation; Model Exchange with CVode and with
Euler) for a circuit, the multibody mechanics and a controller; the FMI 3.0 FMU must pass
the FMI 3.0 schema, fmpy's validation and `fmu-build --validate`, restore its FMU state
(directly and serialized) and reset to a fresh start; its directional and adjoint
derivatives must match central finite differences taken through the FMU itself.
"""

from __future__ import annotations

import ctypes
import re
import shutil
import subprocess
import warnings
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi3 import FMU3Model, FMU3Slave
from fmpy.validation import validate_fmu as fmpy_validate
from fmu_support import extract

from fmu_build.build import StepWarning, build_fmu
from fmu_build.cli import main
from fmu_build.mechanics import build_mechanics_fmu
from fmu_build.validate import validate_fmu

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "models"
STOP = 0.2


def _jib_inputs(t):
    return {
        "lift.u": np.where(t >= 0.02, 5.0, 0.0),
        "tilt.u": np.where(t >= 0.05, -3.0, 0.0),
        "lift.v": np.full_like(t, 0.01),
        "lift.x": 0.25 + 0.01 * t,
    }


def _excavator_inputs(t):
    return {
        "boom_valve.u": np.where(t >= 0.02, 5.0, 0.0),
        "arm_valve.u": np.where(t >= 0.05, -3.0, 0.0),
        "slew_valve.u": np.where(t >= 0.03, 4.0, 0.0),
        "boom.v": np.full_like(t, 0.01),
        "boom.x": 0.275 + 0.01 * t,
        "slew.speed": np.full_like(t, 0.1),
    }


def _mechanics_inputs(t):
    return {"lift.force": 2e5 * (1.0 + np.sin(20.0 * t)), "tilt.force": np.where(t >= 0.05, 5e4, 0.0)}


def _pi_inputs(t):
    return {"angle": 0.1 * np.sin(10.0 * t)}


# key -> (builder(folder, version), input signals(t))
CASES = {
    "circuit": (lambda d, v: build_fmu("jib-hydraulics", d, fmi_version=v), _jib_inputs),
    "excavator": (lambda d, v: build_fmu("excavator-hydraulics", d, fmi_version=v), _excavator_inputs),
    "mechanics": (lambda d, v: build_mechanics_fmu(MODELS / "jib_crane.toml", d, fmi_version=v), _mechanics_inputs),
    "controller": (lambda d, v: build_fmu(MODELS / "controllers" / "lift_pi.toml", d, fmi_version=v), _pi_inputs),
}


@pytest.fixture(scope="module")
def twins(tmp_path_factory):
    """key -> {2: FMI 2.0 FMU, 3: FMI 3.0 FMU}, built from the same table."""
    built = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", StepWarning)
        for key, (build, _) in CASES.items():
            built[key] = {v: build(tmp_path_factory.mktemp(f"{key}{v}"), v) for v in (2, 3)}
    return built


def _signals(key, md):
    """fmpy input table: every input at its start value, those of the case's programme moving."""
    t = np.linspace(0.0, STOP, 401)
    inputs = [v for v in md.modelVariables if v.causality == "input"]
    table = np.zeros(len(t), dtype=[("time", float)] + [(v.name, float) for v in inputs])
    table["time"] = t
    for v in inputs:
        table[v.name] = float(v.start or 0.0)
    for name, values in CASES[key][1](t).items():
        table[name] = values
    return table


def _outputs(md):
    return [v.name for v in md.modelVariables if v.causality == "output"]


# ---- the description --------------------------------------------------------------------------


@pytest.mark.parametrize("key", CASES)
def test_fmi3_description_passes_the_schema_and_both_validators(twins, key):
    fmu = twins[key][3]
    md = read_model_description(str(fmu), validate=True)  # the FMI 3.0 XSD, then fmpy's own checks
    assert md.fmiVersion == "3.0"
    assert fmpy_validate(str(fmu)) == []
    assert validate_fmu(fmu) == []


@pytest.mark.parametrize("key", CASES)
def test_fmi3_structure_and_capabilities_are_the_twins(twins, key):
    md2 = read_model_description(str(twins[key][2]), validate=False)
    md3 = read_model_description(str(twins[key][3]), validate=False)
    with zipfile.ZipFile(twins[key][3]) as archive:
        root = ET.fromstring(archive.read("modelDescription.xml"))
        names = set(archive.namelist())
    # every output, every state derivative (state vector order), by value reference
    assert [u.variable.name for u in md3.outputs] == [u.variable.name for u in md2.outputs] == _outputs(md2)
    assert [u.variable.name for u in md3.derivatives] == [u.variable.name for u in md2.derivatives]
    assert [u.variable.derivative.name for u in md3.derivatives] == [
        u.variable.derivative.name for u in md2.derivatives
    ]
    assert {u.variable.name for u in md3.initialUnknowns} >= {u.variable.name for u in md2.initialUnknowns}

    # the same dependencies (by name), where declared: the circuits' and the mechanics'
    def deps(md):
        return [
            None if u.dependencies is None else {v.name for v in u.dependencies} for u in md.outputs + md.derivatives
        ]

    assert deps(md3) == deps(md2)
    assert (None in deps(md2)) == (key == "controller")
    # same variables with the same units and starts; FMI 3.0's one independent variable
    real3 = {v.name: v for v in md3.modelVariables if v.type == "Float64"}
    for v in md2.modelVariables:
        if v.type == "Real":
            assert (real3[v.name].unit, real3[v.name].causality) == (v.unit, v.causality)
            assert real3[v.name].start == v.start or v.start is None
    assert [v.name for v in md3.modelVariables if v.causality == "independent"] == ["time"]
    # no early return, no clocks, no CS event mode; FMU state and serialization
    cs, me = root.find("CoSimulation"), root.find("ModelExchange")
    assert (
        cs.get("mightReturnEarlyFromDoStep") == "false"
        and cs.get("canReturnEarlyAfterIntermediateUpdate") == "false"
        and cs.get("hasEventMode") == "false"
        and cs.get("providesIntermediateUpdate") == "false"
    )
    assert not root.findall("ModelVariables/Clock")
    for element in (cs, me):
        assert element.get("canGetAndSetFMUState") == element.get("canSerializeFMUState") == "true"
    # binaries and the sources to rebuild them
    assert f"binaries/x86_64-linux/{md3.coSimulation.modelIdentifier}.so" in names
    sources = md3.buildConfigurations[0].sourceFileSets[0].sourceFiles
    assert sources and all(f"sources/{s}" in names for s in sources)


def test_the_derivative_flags_follow_the_model_c(twins):
    def flags(fmu):
        with zipfile.ZipFile(fmu) as archive:
            root = ET.fromstring(archive.read("modelDescription.xml"))
        return {
            (e.get("providesDirectionalDerivatives"), e.get("providesAdjointDerivatives"))
            for e in (root.find("CoSimulation"), root.find("ModelExchange"))
        }

    assert flags(twins["circuit"][3]) == {("true", "true")}  # the circuits' model_directional_derivative
    assert flags(twins["mechanics"][3]) == {("false", "false")}
    inst = FMU3Model(
        guid=read_model_description(str(twins["mechanics"][3])).guid,
        unzipDirectory=str(extract(twins["mechanics"][3])),
        modelIdentifier="jib_crane_mechanics",
        instanceName="dd",
    )
    inst.instantiate()
    try:
        inst.enterInitializationMode()
        inst.exitInitializationMode()
        with pytest.raises(FMICallException, match=r"status 3 \(error\)"):
            inst.getDirectionalDerivative([0], [0], [1.0])
    finally:
        inst.freeInstance()


# ---- same results as the FMI 2.0 twin ----------------------------------------------------------


@pytest.mark.parametrize("mode", ["CoSimulation", "CVode", "Euler"])
@pytest.mark.parametrize("key", CASES)
def test_fmi3_and_fmi2_twins_give_the_same_trajectories(twins, key, mode):
    md = read_model_description(str(twins[key][2]), validate=False)
    outputs, signals = _outputs(md), _signals(key, md)
    options = (
        {"fmi_type": "CoSimulation"}
        if mode == "CoSimulation"
        else {"fmi_type": "ModelExchange", "solver": mode, **({"step_size": 1e-4} if mode == "Euler" else {})}
    )
    runs = [
        simulate_fmu(str(twins[key][v]), stop_time=STOP, output_interval=1e-3, input=signals, output=outputs, **options)
        for v in (2, 3)
    ]
    assert len(runs[0]) == len(runs[1]) and runs[0]["time"][-1] == pytest.approx(STOP)
    moving = 0
    for name in outputs:
        a, b = runs[0][name], runs[1][name]
        scale = np.max(np.abs(a)) or 1.0
        np.testing.assert_allclose(b, a, rtol=1e-9, atol=1e-12 * scale, err_msg=f"{key} {mode} {name}")
        moving += np.ptp(a) > 1e-6 * scale
    assert moving >= 1, f"{key}: no output moves, the comparison would show nothing"


# ---- FMU state, serialization, reset ----------------------------------------------------------


def _slave(fmu):
    md = read_model_description(str(fmu), validate=False)
    inst = FMU3Slave(
        guid=md.guid,
        unzipDirectory=str(extract(fmu)),
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="state",
    )
    inst.instantiate()
    vr = {v.name: v.valueReference for v in md.modelVariables}
    return inst, md, vr


def _steps(inst, key, vr, outputs, t0, n, h=1e-3):
    rows = []
    for k in range(n):
        t = t0 + k * h
        for name, value in CASES[key][1](np.array([t])).items():
            inst.setFloat64([vr[name]], [float(value[0])])
        inst.doStep(currentCommunicationPoint=t, communicationStepSize=h)
        rows.append(inst.getFloat64([vr[o] for o in outputs]))
    return np.array(rows)


@pytest.mark.parametrize("key", CASES)
def test_fmu_state_get_set_and_serialized_round_trip_exactly(twins, key):
    inst, md, vr = _slave(twins[key][3])
    outputs = _outputs(md)
    try:
        inst.enterInitializationMode(startTime=0.0)
        inst.exitInitializationMode()
        _steps(inst, key, vr, outputs, 0.0, 40)
        state = inst.getFMUState()
        data = inst.serializeFMUState(state)
        ahead = _steps(inst, key, vr, outputs, 0.04, 40)
        inst.setFMUState(state)
        np.testing.assert_array_equal(_steps(inst, key, vr, outputs, 0.04, 40), ahead)
        restored = inst.deserializeFMUState(data)
        inst.setFMUState(restored)
        np.testing.assert_array_equal(_steps(inst, key, vr, outputs, 0.04, 40), ahead)
        inst.freeFMUState(restored)
        inst.freeFMUState(state)
        assert np.ptp(ahead, axis=0).max() > 0
    finally:
        inst.freeInstance()
    other, _, _ = _slave(twins[key][3])  # a serialized state restores in another instance too
    try:
        other.enterInitializationMode(startTime=0.0)
        other.exitInitializationMode()
        restored = other.deserializeFMUState(data)
        other.setFMUState(restored)
        np.testing.assert_array_equal(_steps(other, key, vr, outputs, 0.04, 40), ahead)
    finally:
        other.freeInstance()


@pytest.mark.parametrize("key", CASES)
def test_reset_starts_over_as_a_fresh_instance(twins, key):
    inst, md, vr = _slave(twins[key][3])
    outputs = _outputs(md)

    def moved(v):
        return float(v.start) * 1.01 + 1e-3

    changed = next(
        v
        for v in md.modelVariables
        if v.causality == "parameter" and v.type == "Float64" and (v.max is None or moved(v) <= float(v.max))
    )
    try:
        inst.enterInitializationMode(startTime=0.0)
        inst.exitInitializationMode()
        fresh = _steps(inst, key, vr, outputs, 0.0, 50)
        inst.reset()
        inst.setFloat64([changed.valueReference], [moved(changed)])
        inst.reset()  # undoes the set too: back to the start values
        inst.enterInitializationMode(startTime=0.0)
        assert inst.getFloat64([changed.valueReference]) == [float(changed.start)]
        inst.exitInitializationMode()
        np.testing.assert_array_equal(_steps(inst, key, vr, outputs, 0.0, 50), fresh)
    finally:
        inst.freeInstance()


# ---- rebuilt from its sources -----------------------------------------------------------------


def test_the_sources_rebuild_a_binary_that_runs_the_same(twins, tmp_path):
    fmu = twins["controller"][3]
    md = read_model_description(str(fmu), validate=False)
    folder = tmp_path / "unzipped"
    shutil.copytree(extract(fmu), folder)
    config = md.buildConfigurations[0]
    files = config.sourceFileSets[0].sourceFiles
    binary = folder / "binaries" / "x86_64-linux" / f"{md.coSimulation.modelIdentifier}.so"
    binary.unlink()
    subprocess.run(
        [
            "cc",
            "-std=c99",
            "-O2",
            "-fPIC",
            "-shared",
            "-I",
            str(folder / "sources"),
            *(str(folder / "sources" / f) for f in files),
            "-o",
            str(binary),
            "-lm",
        ],
        check=True,
    )
    rebuilt = tmp_path / "rebuilt.fmu"
    with zipfile.ZipFile(rebuilt, "w") as archive:
        for path in folder.rglob("*"):
            archive.write(path, path.relative_to(folder).as_posix())
    signals, outputs = _signals("controller", md), _outputs(md)
    shipped, ours = (
        simulate_fmu(str(f), stop_time=STOP, output_interval=1e-3, input=signals, output=outputs)
        for f in (fmu, rebuilt)
    )
    for name in outputs:
        np.testing.assert_allclose(ours[name], shipped[name], rtol=1e-12, atol=1e-15)


# ---- validator ---------------------------------------------------------------------------------


def _tampered(fmu, tmp_path, member, edit):
    target = tmp_path / fmu.name
    with zipfile.ZipFile(fmu) as source, zipfile.ZipFile(target, "w") as out:
        for info in source.infolist():
            data = source.read(info)
            out.writestr(info, edit(data) if info.filename == member else data)
    return target


def test_validate_refuses_broken_fmi3_fmus(twins, tmp_path):
    fmu = twins["circuit"][3]
    md = read_model_description(str(fmu), validate=False)
    first_derivative = md.derivatives[0].variable.valueReference

    # a state derivative dropped from ModelStructure: the binary still has all its states
    def drop(data):
        for tag in ("ContinuousStateDerivative", "InitialUnknown"):  # with its dependencies, if any
            data = re.sub(rf'<{tag} valueReference="{first_derivative}"[^>]*/>'.encode(), b"", data, count=1)
        return data

    problems = validate_fmu(_tampered(fmu, tmp_path, "modelDescription.xml", drop))
    assert any("fmi3GetNumberOfContinuousStates" in p for p in problems), problems
    # a source file the build description names but the FMU lacks
    (tmp_path / "b").mkdir()
    missing = _tampered(
        fmu,
        tmp_path / "b",
        "sources/buildDescription.xml",
        lambda d: d.replace(b'name="fmi3_layer.c"', b'name="fmi3_layer_gone.c"'),
    )
    assert any("fmi3_layer_gone.c" in p for p in validate_fmu(missing))
    # a description from another build (another instantiation token)
    (tmp_path / "c").mkdir()
    other = _tampered(
        fmu,
        tmp_path / "c",
        "modelDescription.xml",
        lambda d: d.replace(md.guid.encode(), b"{11111111-2222-4333-8444-555555555555}"),
    )
    assert any("instantiation token" in p for p in validate_fmu(other))
    # not the FMI 3.0 schema
    (tmp_path / "d").mkdir()
    schema = _tampered(
        fmu,
        tmp_path / "d",
        "modelDescription.xml",
        lambda d: d.replace(b'causality="output"', b'causality="outlet"', 1),
    )
    assert validate_fmu(schema)


# ---- the command line --------------------------------------------------------------------------


@pytest.mark.parametrize("given", ["4", "1", "x", "3.1", ""])
def test_fmi_version_other_than_2_or_3_is_exit_2_naming_them(tmp_path, capsys, given):
    with pytest.raises(SystemExit) as e:
        main(["jib-hydraulics", "-o", str(tmp_path / "out"), "--fmi-version", given])
    assert e.value.code == 2
    assert "allowed: 2 or 3" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_cli_writes_fmi3_and_validates_it(tmp_path, capsys):
    assert main([str(MODELS / "controllers" / "lift_pi.toml"), "-o", str(tmp_path), "--fmi-version", "3"]) == 0
    fmu = tmp_path / "lift_pi.fmu"
    assert read_model_description(str(fmu)).fmiVersion == "3.0"
    assert main(["--validate", str(fmu)]) == 0
    assert main([str(MODELS / "controllers" / "lift_pi.toml"), "-o", str(tmp_path / "two"), "--fmi-version", "2"]) == 0
    assert read_model_description(str(tmp_path / "two" / "lift_pi.fmu")).fmiVersion == "2.0"


# ---- directional and adjoint derivatives --------------------------------------------------------


def _me_instance(fmu):
    md = read_model_description(str(fmu), validate=False)
    inst = FMU3Model(
        guid=md.guid,
        unzipDirectory=str(extract(fmu)),
        modelIdentifier=md.modelExchange.modelIdentifier,
        instanceName="jacobian",
    )
    inst.instantiate()
    return inst, md


def _moving_state(inst, md, vr, key):
    """Initialize, set the case's inputs of t = 0.1 s (valves open, actuators moving) and integrate
    30 ms by explicit Euler: a state mid-motion."""
    inst.enterInitializationMode(startTime=0.0)
    inst.exitInitializationMode()
    inst.updateDiscreteStates()
    inst.enterContinuousTimeMode()
    for name, value in CASES[key][1](np.array([0.1])).items():
        inst.setFloat64([vr[name]], [float(value[0])])
    nx = len(md.derivatives)
    x, dx = (ctypes.c_double * nx)(), (ctypes.c_double * nx)()
    h = 1e-5
    for k in range(3000):
        inst.getContinuousStates(x, nx)
        inst.getContinuousStateDerivatives(dx, nx)
        inst.setTime((k + 1) * h)
        inst.setContinuousStates((ctypes.c_double * nx)(*(x[i] + h * dx[i] for i in range(nx))), nx)
    return nx


def _evaluate(inst, unknowns, nx):
    """[state derivatives, outputs] at the instance's current states and inputs."""
    dx = (ctypes.c_double * nx)()
    inst.getContinuousStateDerivatives(dx, nx)
    return np.array(list(dx) + inst.getFloat64(unknowns[nx:]))


@pytest.mark.parametrize("key", ["circuit", "excavator"])
def test_directional_and_adjoint_derivatives_match_central_differences(twins, key):
    inst, md = _me_instance(twins[key][3])
    vr = {v.name: v.valueReference for v in md.modelVariables}
    try:
        nx = _moving_state(inst, md, vr, key)
        states = [u.variable.derivative for u in md.derivatives]
        inputs = [v for v in md.modelVariables if v.causality == "input"]
        unknowns = [u.variable.valueReference for u in md.derivatives] + [u.variable.valueReference for u in md.outputs]
        knowns = [v.valueReference for v in states + inputs]
        x = (ctypes.c_double * nx)()
        inst.getContinuousStates(x, nx)
        base = list(x) + inst.getFloat64([v.valueReference for v in inputs])
        analytic = np.column_stack(
            [inst.getDirectionalDerivative(unknowns, knowns, list(np.eye(len(knowns))[j])) for j in range(len(knowns))]
        )
        seed = np.random.default_rng(7).normal(size=len(knowns))
        np.testing.assert_allclose(
            inst.getDirectionalDerivative(unknowns, knowns, list(seed)),
            analytic @ seed,
            rtol=1e-12,
            atol=1e-12 * np.abs(analytic).max(),
        )

        def at(values):
            inst.setContinuousStates((ctypes.c_double * nx)(*values[:nx]), nx)
            inst.setFloat64([v.valueReference for v in inputs], list(values[nx:]))
            return _evaluate(inst, unknowns, nx)

        nominal = [float(v.nominal) if v.nominal else 1.0 for v in states] + [1.0] * len(inputs)
        numeric = np.empty_like(analytic)
        for j in range(len(knowns)):
            step = 1e-6 * max(abs(base[j]), nominal[j])
            plus, minus = list(base), list(base)
            plus[j] += step
            minus[j] -= step
            numeric[:, j] = (at(plus) - at(minus)) / (2 * step)
        at(base)
        # compare in units of each unknown's and known's own scale
        row = np.maximum(np.abs(numeric).max(axis=1), 1e-300)[:, None]
        col = np.array([max(abs(b), n) for b, n in zip(base, nominal, strict=True)])[None, :]
        scaled_a, scaled_n = analytic * col / row, numeric * col / row
        assert np.abs(numeric).max() > 0
        np.testing.assert_allclose(scaled_a, scaled_n, rtol=1e-5, atol=1e-6 * np.abs(scaled_n).max())
        # adjoint: seed^T J from the same partials, for unit and random seeds
        weights = np.random.default_rng(11).normal(size=len(unknowns))
        # (fmpy's nSensitivity defaults to len(unknowns); the adjoint gives one per known)
        n = len(knowns)
        np.testing.assert_allclose(
            inst.getAdjointDerivative(unknowns, knowns, list(weights), n),
            weights @ analytic,
            rtol=1e-12,
            atol=1e-12 * np.abs(weights @ analytic).max(),
        )
        for i in (0, nx, len(unknowns) - 1):
            np.testing.assert_allclose(
                inst.getAdjointDerivative(unknowns, knowns, list(np.eye(len(unknowns))[i]), n),
                analytic[i],
                rtol=1e-12,
                atol=0,
            )
        with pytest.raises(FMICallException, match=r"status 3 \(error\)"):  # a parameter is no known
            parameter = next(v for v in md.modelVariables if v.causality == "parameter" and v.type == "Float64")
            inst.getDirectionalDerivative(unknowns[:1], [parameter.valueReference], [1.0])
    finally:
        inst.freeInstance()
    np.testing.assert_array_equal(_fmi2_jacobian(twins[key][2], base, unknowns, knowns, nx), analytic)


@pytest.mark.parametrize("key", ["circuit", "excavator", "mechanics"])
def test_declared_dependencies_hold_in_model_exchange(twins, key):
    """A known outside an unknown's declared dependencies changes nothing of it, bit for bit:
    central steps of every state and input at a state mid-motion (the analytic derivatives'
    pattern is held to the same by tests/test_fmu_dependencies.py)."""
    inst, md = _me_instance(twins[key][3])
    vr = {v.name: v.valueReference for v in md.modelVariables}
    try:
        nx = _moving_state(inst, md, vr, key)
        states = [u.variable.derivative for u in md.derivatives]
        inputs = [v for v in md.modelVariables if v.causality == "input"]
        entries = md.derivatives + md.outputs
        unknowns = [u.variable.valueReference for u in entries]
        knowns = states + inputs
        x = (ctypes.c_double * nx)()
        inst.getContinuousStates(x, nx)
        base = list(x) + inst.getFloat64([v.valueReference for v in inputs])
        declared = np.array([[k in u.dependencies for k in knowns] for u in entries])
        assert not declared.all(), "the declared pattern is not sparse"

        def at(values):
            inst.setContinuousStates((ctypes.c_double * nx)(*values[:nx]), nx)
            inst.setFloat64([v.valueReference for v in inputs], list(values[nx:]))
            return _evaluate(inst, unknowns, nx)

        for j, known in enumerate(knowns):
            plus, minus = list(base), list(base)
            step = 1e-6 * max(abs(base[j]), float(known.nominal or 1.0))
            plus[j] += step
            minus[j] -= step
            changed = at(plus) != at(minus)
            outside = [entries[i].variable.name for i in np.nonzero(changed & ~declared[:, j])[0]]
            assert not outside, f"{key}: {outside} change with {known.name}, which they do not declare"
    finally:
        inst.freeInstance()


def _fmi2_jacobian(fmu, values, unknowns, knowns, nx):
    """The FMI 2.0 twin's fmi2GetDirectionalDerivative columns at the same states and inputs."""
    from fmpy.fmi2 import FMU2Model

    md = read_model_description(str(fmu), validate=False)
    inst = FMU2Model(
        guid=md.guid,
        unzipDirectory=str(extract(fmu)),
        modelIdentifier=md.modelExchange.modelIdentifier,
        instanceName="jacobian2",
    )
    inst.instantiate()
    try:
        inst.setupExperiment(startTime=0.0)
        inst.enterInitializationMode()
        inst.exitInitializationMode()
        inst.newDiscreteStates()
        inst.enterContinuousTimeMode()
        inst.setContinuousStates((ctypes.c_double * nx)(*values[:nx]), nx)
        inst.setReal(knowns[nx:], list(values[nx:]))
        return np.column_stack(
            [inst.getDirectionalDerivative(unknowns, knowns, list(np.eye(len(knowns))[j])) for j in range(len(knowns))]
        )
    finally:
        inst.freeInstance()


# ---- SSP packages of FMI 3.0 FMUs ---------------------------------------------------------------


def test_export_ssp_fmi3_holds_the_fmi3_twins_with_the_same_system_structure(twins, tmp_path):
    from cosim.fmi.ssp import SSD_ENTRY, export_ssp

    two = export_ssp(None, tmp_path / "two.ssp", mechanics_fmu=twins["mechanics"][2])
    three = export_ssp(None, tmp_path / "three.ssp", fmi_version=3)
    assert three.fmus == two.fmus and three.connections == two.connections
    assert three.parameters == two.parameters  # the same equilibrium start
    with zipfile.ZipFile(two.path) as a, zipfile.ZipFile(three.path) as b:
        assert b.read(SSD_ENTRY) == a.read(SSD_ENTRY)
        for entry in three.fmus.values():
            fmu = tmp_path / Path(entry).name
            fmu.write_bytes(b.read(entry))
            assert read_model_description(str(fmu), validate=True).fmiVersion == "3.0"
            assert validate_fmu(fmu, smoke_test=False) == []
            fmu.unlink()
    with pytest.raises(Exception, match="no --fmu"):
        export_ssp(None, tmp_path / "refused.ssp", fmu=twins["circuit"][2], fmi_version=3)
    assert not (tmp_path / "refused.ssp").exists()
