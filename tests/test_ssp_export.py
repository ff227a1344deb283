"""`cosim export-ssp`: the machine as an SSP 1.0 package, run by libcosim against the master.

The package couples the mechanics FMU (fmu_build.mechanics) and the hydraulics FMU as the
[cosim] binding couples the built-in mechanics and the FMU, and starts both at the master's
equilibrium start. libcosim's fixed-step algorithm is a Jacobi coupling with the exchanged
values held over the step, the master's ``jacobi/hold``, and both FMUs are the C the master
runs (the mechanics FMU steps bit for bit as the Simulator, tests/test_mechanics_fmu.py).
So libcosim must give the master's jacobi/hold run to rounding:

- the steps are bit-identical as long as libcosim's step size is H. libcosim keeps time in
  integer nanoseconds and hands each FMU h = double(t_k+1) − double(t_k), which differs from
  H in the last bits from the 9th step of 1 ms on (0.009 − 0.008 ≠ 0.001 in binary). From
  then on the two runs differ by rounding; ``test_the_difference_is_libcosims_step_size``
  replays the mechanics FMU with libcosim's step sizes and gets libcosim's values bit for bit.
- SAME_SCHEME_RTOL bounds the difference over the whole run, relative to each signal's
  largest magnitude. A perturbation of the step size in its last bit, carried along by the
  stable, damped coupled system, stays at rounding level over 2000 steps (largest on the
  tilt joint, which barely moves: its largest magnitude is small); 1e-10 leaves a margin
  of several orders and is still far below any difference of scheme (jacobi against
  gauss-seidel differ by about 1e-3 relative on the same run).

At rest (valves at 0 V) the crane stays put in libcosim as in `cosim run --input lift.u=0`
(REST_* bounds). The SSD is validated against the SSP 1.0 XSDs that fmpy installs
(fmpy/ssp/schema, the schema files of the SSP 1.0.x release; nothing of them is copied here).
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmu_support import Instance
from lxml import etree

from cosim.api import run_cosim
from cosim.cli.main import main
from cosim.errors import CosimError
from cosim.fmi.slave import FmuSlave
from cosim.fmi.ssp import SCENARIO_ENTRY, SSD_ENTRY, export_ssp
from cosim.machine.binding import binding_of
from cosim.machine.inputs import Sine, Step, Zero
from cosim.multibody import load_model
from cosim.stepping.master import CoSimulation
from fmu_build.mechanics import build_mechanics_fmu

libcosimpy = pytest.importorskip("libcosimpy")
from libcosimpy.CosimExecution import CosimExecution  # noqa: E402
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level  # noqa: E402
from libcosimpy.CosimManipulator import CosimManipulator  # noqa: E402
from libcosimpy.CosimObserver import CosimObserver  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
JIB = ROOT / "models" / "jib_crane.toml"
EXCAVATOR = ROOT / "models" / "excavator.toml"
H = 1e-3
NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
}
SAME_SCHEME_RTOL = 1e-10  # libcosim against jacobi/hold, of each signal's largest magnitude (module text)
REST_ANGLE = 1e-12  # rad: drift of a joint over the run at rest
REST_STROKE = 1e-12  # m
REST_PRESSURE = 1e-3  # Pa (of about 63 bar)
MECHANICS_SIGNALS = [
    "lift_joint",
    "tilt_joint",
    "lift_joint.rate",
    "tilt_joint.rate",
    "lift.stroke",
    "tilt.stroke",
    "lift.strokeRate",
    "tilt.strokeRate",
]
HYDRAULICS_SIGNALS = ["lift.F", "tilt.F", "lift.pA", "lift.pB", "tilt.pA", "tilt.pB"]
MASTER_COLUMN = {"lift.F": "lift.force", "tilt.F": "tilt.force"}  # the results' name of an FMU output


@pytest.fixture(scope="module", autouse=True)
def quiet_libcosim():
    log_output_level(CosimLogLevel.WARNING)


@pytest.fixture(scope="module")
def hydraulics(build_fmu_factory):
    return build_fmu_factory("jib-hydraulics", preset="oil-1.9")  # the binding's default preset


@pytest.fixture(scope="module")
def mechanics(tmp_path_factory):
    return build_mechanics_fmu(JIB, tmp_path_factory.mktemp("mechanics"))


@pytest.fixture(scope="module")
def exported(tmp_path_factory, hydraulics, mechanics):
    """export(name, **kw) → SspExport, once per argument set: the jib crane's package."""
    folder = tmp_path_factory.mktemp("ssp")
    cache = {}

    def export(name, **kw):
        if name not in cache:
            cache[name] = export_ssp(JIB, folder / f"{name}.ssp", fmu=hydraulics, mechanics_fmu=mechanics, **kw)
        return cache[name]

    return export


def ssd_of(path) -> etree._Element:
    with zipfile.ZipFile(path) as z:
        return etree.fromstring(z.read(SSD_ENTRY))


class Libcosim:
    """An execution of a package made by libcosim from the .ssp file, with a last-value
    observer; ``run`` steps it and returns each named signal after every step."""

    def __init__(self, path, scenario_dir=None):
        self.execution = CosimExecution.from_ssp_file(str(path))  # step: the SSD's fixed-step annotation
        self.index = {n: self.execution.slave_index_from_instance_name(n) for n in ("mechanics", "hydraulics")}
        self.vr = {
            c: {v.name.decode(): v.reference for v in self.execution.slave_variables(i)} for c, i in self.index.items()
        }
        self.observer = CosimObserver.create_last_value()
        self.execution.add_observer(self.observer)
        if scenario_dir is not None:  # the package's scenario, extracted (libcosim reads a file)
            with zipfile.ZipFile(path) as z:
                file = z.extract(SCENARIO_ENTRY, scenario_dir)
            self.manager = CosimManipulator.create_scenario_manager()
            self.execution.add_manipulator(self.manager)
            assert self.execution.load_scenario(self.manager, file)

    def set_initial(self, component, name, value):
        assert self.execution.real_initial_value(self.index[component], self.vr[component][name], value)

    def run(self, steps, signals) -> dict[str, np.ndarray]:
        """signals: {component: [names]}; the values after each of ``steps`` steps."""
        refs = {c: [self.vr[c][n] for n in names] for c, names in signals.items()}
        rows = {c: [] for c in signals}
        for _ in range(steps):
            assert self.execution.step()
            for c in signals:
                rows[c].append(self.observer.last_real_values(self.index[c], refs[c]))
        out = {}
        for c, names in signals.items():
            values = np.array(rows[c])
            out.update({(c, n): values[:, j] for j, n in enumerate(names)})
        return out


def exact_steps(h: float, steps: int) -> int:
    """How many steps libcosim makes with a step size of exactly h: it hands each FMU
    double(t_k+1) − double(t_k) with t_k = k·h in integer nanoseconds."""
    ns = int(round(h * 1e9))
    for k in range(steps):
        if (k + 1) * ns / 1e9 - k * ns / 1e9 != h:
            return k
    return steps


def compare_with_master(lc: dict, master, n_exact: int, columns=None) -> dict[str, float]:
    """libcosim's values after steps 1 … n against the master's rows 1 … n: bit-identical
    over the first n_exact steps, then within SAME_SCHEME_RTOL of each signal's largest
    magnitude. ``columns``: the results' column of an FMU variable where the names differ.
    Returns the measured relative differences (failure messages name them)."""
    columns = {**MASTER_COLUMN, **(columns or {})}
    measured = {}
    for (component, name), values in lc.items():
        column = columns.get(name, name)
        m = master[column][1 : 1 + values.size]
        assert np.array_equal(values[:n_exact], m[:n_exact]), f"{component} {name}: the first {n_exact} steps differ"
        scale = float(np.max(np.abs(m)))
        measured[name] = float(np.max(np.abs(values - m))) / scale if scale else 0.0
    worst = max(measured, key=measured.get)
    assert measured[worst] <= SAME_SCHEME_RTOL, (
        f"largest difference {worst}: {measured[worst]:.3g} relative; {measured}"
    )
    return measured


# ---- the package ---------------------------------------------------------------------------


def test_the_package_is_an_ssp_1_0_archive_with_both_fmus(exported, hydraulics, mechanics):
    """SSP 1.0 §3: a zip with SystemStructure.ssd at the root, resources/ and extra/, deflated
    or stored entries, no encryption, version needed ≤ 2.0, ASCII names; the FMUs byte for
    byte those it was made of; the same inputs give the same bytes."""
    e = exported("rest")
    with zipfile.ZipFile(e.path) as z:
        infos = z.infolist()
        names = [i.filename for i in infos]
        assert names[0] == SSD_ENTRY
        assert sorted(names) == sorted([SSD_ENTRY, *e.fmus.values(), SCENARIO_ENTRY])
        for i in infos:
            assert i.compress_type in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED), i.filename
            assert i.extract_version <= 20 and not i.flag_bits & 0x1 and i.filename.isascii(), i.filename
        assert z.read(e.fmus["hydraulics"]) == Path(hydraulics).read_bytes()
        assert z.read(e.fmus["mechanics"]) == Path(mechanics).read_bytes()
    again = export_ssp(JIB, e.path.with_name("again.ssp"), fmu=hydraulics, mechanics_fmu=mechanics)
    assert again.path.read_bytes() == e.path.read_bytes()


def test_the_ssd_validates_against_the_ssp_1_0_schemas(exported):
    """The SSD against SystemStructureDescription.xsd, each inline ParameterSet against
    SystemStructureParameterValues.xsd (the SSD schema admits any content there)."""
    import fmpy

    schema = Path(fmpy.__file__).parent / "ssp" / "schema"
    ssd_schema = etree.XMLSchema(file=str(schema / "SystemStructureDescription.xsd"))
    ssv_schema = etree.XMLSchema(file=str(schema / "SystemStructureParameterValues.xsd"))
    for name, kw in (("rest", {}), ("lift5", {"inputs": {"lift.u": Step(5.0, 0.0)}, "duration": 2.0})):
        root = ssd_of(exported(name, **kw).path)
        assert ssd_schema.validate(root), ssd_schema.error_log
        sets = root.findall(".//ssv:ParameterSet", NS)
        assert len(sets) == 2
        for s in sets:
            alone = etree.fromstring(etree.tostring(s))
            assert ssv_schema.validate(alone), ssv_schema.error_log


def test_the_ssd_holds_the_binding_and_the_equilibrium_start(exported, hydraulics):
    """Connections as the master exchanges (stroke, rate → hydraulics; force → mechanics),
    units on both ends, the hydraulics' start values those CoSimulation.start solves and the
    mechanics' force inputs at the static forces; commands 0 V; the default experiment."""
    e = exported("rest")
    root = ssd_of(e.path)
    connections = [
        (c.get("startElement"), c.get("startConnector"), c.get("endElement"), c.get("endConnector"))
        for c in root.findall(".//ssd:Connection", NS)
    ]
    assert (
        connections
        == e.connections
        == [
            ("mechanics", "lift.stroke", "hydraulics", "lift.x"),
            ("mechanics", "lift.strokeRate", "hydraulics", "lift.v"),
            ("hydraulics", "lift.F", "mechanics", "lift.force"),
            ("mechanics", "tilt.stroke", "hydraulics", "tilt.x"),
            ("mechanics", "tilt.strokeRate", "hydraulics", "tilt.v"),
            ("hydraulics", "tilt.F", "mechanics", "tilt.force"),
        ]
    )
    units = {}
    for comp in root.findall(".//ssd:Component", NS):
        for c in comp.findall("ssd:Connectors/ssd:Connector", NS):
            units[(comp.get("name"), c.get("name"))] = c.find("ssc:Real", NS).get("unit")
    for a, ca, b, cb in connections:
        assert units[(a, ca)] == units[(b, cb)] and units[(a, ca)] in ("m", "m/s", "N"), (ca, cb)
    assert units[("hydraulics", "lift.pA")] == "Pa" and units[("mechanics", "lift_joint")] == "rad"
    declared = {u.get("name"): dict(u.find("ssc:BaseUnit", NS).attrib) for u in root.findall("ssd:Units/ssc:Unit", NS)}
    assert declared["N"] == {"kg": "1", "m": "1", "s": "-2"} and declared["m/s"] == {"m": "1", "s": "-1"}
    # no connector for the valve commands (nothing connects them), but their start values
    assert ("hydraulics", "lift.u") not in units

    start = {}
    for comp in root.findall(".//ssd:Component", NS):
        for p in comp.findall(".//ssv:Parameter", NS):
            value = p.find("ssv:Real", NS)
            start[(comp.get("name"), p.get("name"))] = float(value.get("value"))
    model = load_model(JIB)
    slave = FmuSlave(hydraulics)
    try:
        cs = CoSimulation(model, binding_of(model, JIB), slave)
        cs.start()
        for name, value in cs.initial_parameters.items():
            assert start[("hydraulics", name)] == value, name
        for name, force in zip(("lift.force", "tilt.force"), cs.static_forces):
            assert start[("mechanics", name)] == force, name
        L, _ = cs.sim.drive_positions_rates()
        for name, a, closed in zip(("lift.x", "tilt.x"), cs.actuator_index, cs.closed_length):
            assert start[("hydraulics", name)] == L[a] - closed
    finally:
        slave.close()
    assert start[("hydraulics", "lift.u")] == start[("hydraulics", "tilt.u")] == 0.0
    assert start[("hydraulics", "lift.v")] == 0.0 and start[("mechanics", "lift_joint.initial")] == 0.0
    assert start[("hydraulics", "lift.pA0")] != 40e5  # solved, not the FMU's start value
    exp = root.find("ssd:DefaultExperiment", NS)
    assert (float(exp.get("startTime")), float(exp.get("stopTime"))) == (0.0, 10.0)
    assert float(exp.find(".//osp:FixedStepAlgorithm", NS).get("baseStepSize")) == H


def test_the_scenario_holds_the_default_step_and_any_input_per_macro_step(exported):
    """No input: valves 0 V in the SSD, the binding's step (10 V on lift.u at 1 s) as the
    scenario, kept to the run's end. A sine: one event per macro step, the values the master
    samples at t_k; a constant: its value in the SSD, no scenario."""
    e = exported("rest")
    assert e.commands == {"lift.u": 0.0, "tilt.u": 0.0}
    assert e.scenario["events"] == [{"time": 1.0, "variable": "lift.u", "value": 10.0}]
    assert e.scenario["defaults"] == {"model": "hydraulics", "action": "override"} and e.scenario["end"] == 10.0
    with zipfile.ZipFile(e.path) as z:
        assert json.loads(z.read(SCENARIO_ENTRY)) == e.scenario
    sine = Sine(2.0, 3.0)
    s = exported("sine", inputs={"lift.u": sine}, duration=0.5)
    t = H * np.arange(500)
    u = sine.sample(t)
    assert s.commands["lift.u"] == u[0] == 0.0
    assert [ev["time"] for ev in s.scenario["events"]] == [float(x) for x in t[1:]]
    assert [ev["value"] for ev in s.scenario["events"]] == [float(x) for x in u[1:]]
    c = exported("lift5", inputs={"lift.u": Step(5.0, 0.0)}, duration=2.0)
    assert c.commands == {"lift.u": 5.0, "tilt.u": 0.0} and c.scenario is None
    with zipfile.ZipFile(c.path) as z:
        assert SCENARIO_ENTRY not in z.namelist()


# ---- libcosim --------------------------------------------------------------------------------


def test_libcosim_keeps_the_crane_at_rest_like_cosim_run(exported, hydraulics):
    """The package's own experiment (10 s at its fixed step, from the SSD), no scenario:
    the valves stay at 0 V and the crane stays put, as `cosim run --input lift.u=0` keeps it
    (the default gauss-seidel/extrapolate scheme)."""
    e = exported("rest")
    root = ssd_of(e.path)
    exp = root.find("ssd:DefaultExperiment", NS)
    steps = int(
        round(float(exp.get("stopTime")) / float(exp.find(".//osp:FixedStepAlgorithm", NS).get("baseStepSize")))
    )
    lc = Libcosim(e.path).run(
        steps,
        {"mechanics": ["lift_joint", "tilt_joint", "lift.stroke"], "hydraulics": ["lift.pA", "tilt.pA", "lift.u"]},
    )
    master = run_cosim(JIB, fmu=hydraulics, inputs={"lift.u": Zero()}, plots=False, progress=False)
    assert master.error is None and master["time"][-1] == pytest.approx(10.0)
    for (_component, name), values in lc.items():
        m = master[name]
        bound = {
            "lift_joint": REST_ANGLE,
            "tilt_joint": REST_ANGLE,
            "lift.stroke": REST_STROKE,
            "lift.pA": REST_PRESSURE,
            "tilt.pA": REST_PRESSURE,
            "lift.u": 0.0,
        }[name]
        assert np.max(np.abs(values - m[0])) <= bound, (name, np.max(np.abs(values - m[0])))
        assert np.max(np.abs(m - m[0])) <= bound, ("cosim run", name, np.max(np.abs(m - m[0])))


def test_libcosim_with_a_constant_command_is_the_masters_jacobi_hold(exported, hydraulics):
    """lift.u = 5 V from t = 0 set through libcosim (an initial value on the package at rest)
    and from the SSD (a package exported with the constant): both the master's
    jacobi/hold run with the same command, to rounding (module text); the boom rises."""
    master = run_cosim(
        JIB,
        fmu=hydraulics,
        inputs={"lift.u": Step(5.0, 0.0)},
        duration=2.0,
        scheme="jacobi/hold",
        plots=False,
        progress=False,
    )
    signals = {"mechanics": MECHANICS_SIGNALS, "hydraulics": HYDRAULICS_SIGNALS}
    n_exact = exact_steps(H, 2000)
    assert n_exact == 8
    by_libcosim = Libcosim(exported("rest").path)
    by_libcosim.set_initial("hydraulics", "lift.u", 5.0)
    a = by_libcosim.run(2000, signals)
    measured = compare_with_master(a, master, n_exact)
    b = Libcosim(exported("lift5", inputs={"lift.u": Step(5.0, 0.0)}, duration=2.0).path).run(2000, signals)
    for key in a:
        assert np.array_equal(a[key], b[key]), key
    assert master["lift_joint"][-1] > 0.01  # the boom rose visibly
    print("libcosim vs jacobi/hold, constant 5 V:", {k: f"{v:.2g}" for k, v in measured.items()})


def test_libcosim_with_the_scenario_is_the_masters_jacobi_hold(exported, hydraulics, tmp_path):
    """The package's scenario (the binding's step, 10 V on lift.u at 1 s) loaded into
    libcosim's scenario manager: the master's jacobi/hold run with its default input, to
    rounding, the valve opening at the same step."""
    lc = Libcosim(exported("rest").path, scenario_dir=tmp_path)
    signals = {"mechanics": MECHANICS_SIGNALS, "hydraulics": HYDRAULICS_SIGNALS + ["lift.u"]}
    values = lc.run(2000, signals)
    u = values.pop(("hydraulics", "lift.u"))
    master = run_cosim(JIB, fmu=hydraulics, duration=2.0, scheme="jacobi/hold", plots=False, progress=False)
    # the input libcosim held over step k (observed after it) is the master's command at t_k
    assert np.array_equal(u, master["lift.u"][:-1]) and u[999] == 0.0 and u[1000] == 10.0
    measured = compare_with_master(values, master, exact_steps(H, 2000))
    assert master["lift.pA"][-1] > master["lift.pA"][0] + 1e5
    print("libcosim vs jacobi/hold, scenario step:", {k: f"{v:.2g}" for k, v in measured.items()})


def test_libcosim_with_a_per_step_scenario_is_the_masters_jacobi_hold(exported, hydraulics, tmp_path):
    """A sine written as one event per macro step reproduces the master's zero-order hold."""
    sine = Sine(2.0, 3.0)
    lc = Libcosim(exported("sine", inputs={"lift.u": sine}, duration=0.5).path, scenario_dir=tmp_path)
    signals = {"mechanics": MECHANICS_SIGNALS, "hydraulics": HYDRAULICS_SIGNALS}
    master = run_cosim(
        JIB, fmu=hydraulics, inputs={"lift.u": sine}, duration=0.5, scheme="jacobi/hold", plots=False, progress=False
    )
    compare_with_master(lc.run(500, signals), master, exact_steps(H, 500))


def test_the_difference_is_libcosims_step_size(exported, mechanics):
    """Replaying the mechanics FMU (fmpy) with the force inputs libcosim gave it and libcosim's
    step sizes double(t_k+1) − double(t_k) gives libcosim's mechanics bit for bit; with the
    step H it does not from the first step whose libcosim size differs from H."""
    lc = Libcosim(exported("lift5", inputs={"lift.u": Step(5.0, 0.0)}, duration=2.0).path)
    steps = 40
    names = ["lift_joint", "tilt_joint"]
    out = lc.run(steps, {"mechanics": names + ["lift.force", "tilt.force"]})
    forces = np.c_[out[("mechanics", "lift.force")], out[("mechanics", "tilt.force")]]  # held over each step
    z = np.c_[out[("mechanics", "lift_joint")], out[("mechanics", "tilt_joint")]]
    ns = int(round(H * 1e9))

    def replay(step_size):
        inst = Instance(mechanics).initialize({"lift.force": forces[0, 0], "tilt.force": forces[0, 1]})
        rows = []
        for k in range(steps):
            inst.set_values({"lift.force": forces[k, 0], "tilt.force": forces[k, 1]})
            t = k * ns / 1e9
            inst.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=step_size(k, t))
            rows.append(inst.get(names))
        inst.free()
        return np.array(rows)

    assert np.array_equal(replay(lambda k, t: (k + 1) * ns / 1e9 - t), z)
    fixed = replay(lambda k, t: H)
    differ = np.nonzero(np.any(fixed != z, axis=1))[0]
    assert differ.size and differ[0] >= exact_steps(H, steps)


def test_a_motor_on_a_joint_maps_angle_speed_and_torque(build_fmu_factory, tmp_path):
    """The excavator's slew motor: mechanics <joint> → angle, <joint>.rate → speed, hydraulics
    torque → <joint>.torque; with its valve open libcosim is the master's jacobi/hold."""
    hyd = build_fmu_factory("excavator-hydraulics")
    cmd = {"slew_valve.u": Step(3.0, 0.0)}
    e = export_ssp(EXCAVATOR, tmp_path / "excavator.ssp", fmu=hyd, inputs=cmd, duration=0.3)
    assert ("mechanics", "slew_joint", "hydraulics", "slew.angle") in e.connections
    assert ("mechanics", "slew_joint.rate", "hydraulics", "slew.speed") in e.connections
    assert ("hydraulics", "slew.T", "mechanics", "slew_joint.torque") in e.connections
    assert len(e.connections) == 12 and e.commands["slew_valve.u"] == 3.0
    names = ["slew_joint", "boom_joint", "arm_joint", "bucket_joint", "boom.stroke"]
    lc = Libcosim(e.path).run(300, {"mechanics": names, "hydraulics": ["slew.T", "boom.F"]})
    master = run_cosim(  # libcosim's plain Jacobi: without the excavator file's interface Jacobian
        EXCAVATOR,
        fmu=hyd,
        inputs=cmd,
        duration=0.3,
        scheme="jacobi/hold",
        interface_jacobian=False,
        plots=False,
        progress=False,
    )
    # a motor's results columns: <joint> the angle, <joint>.force the torque (cosim/machine/binding.py)
    compare_with_master(lc, master, exact_steps(H, 300), {"slew.T": "slew_joint.force", "boom.F": "boom.force"})
    assert master["slew_joint"][-1] > 1e-3


# ---- fmpy, the command line, refusals ----------------------------------------------------------


def test_fmpy_reads_the_package_with_the_same_structure(exported):
    """fmpy's SSP reader (validating against its SSP 1.0 schema) finds both components, the
    binding's connections and the start values. (Its simulate_ssp is no master for this
    system: docs/ssp.md.)"""
    from fmpy.ssp.simulation import add_path
    from fmpy.ssp.ssd import get_connections, read_ssd

    e = exported("rest")
    ssd = read_ssd(str(e.path), validate=True)
    components = {c.name: c for c in ssd.system.elements}
    assert {n: c.source for n, c in components.items()} == e.fmus
    add_path(ssd.system)
    wired = sorted((a.path, b.path) for a, b in get_connections(ssd.system))
    assert wired == sorted((f"{a}.{ca}", f"{b}.{cb}") for a, ca, b, cb in e.connections)
    for name, c in components.items():
        values = {p.name: float(p.value) for b in c.parameterBindings for s in b.parameterValues for p in s.parameters}
        assert values == e.parameters[name]


def test_the_command_line_writes_the_package(tmp_path, hydraulics, capsys):
    out = tmp_path / "crane.ssp"
    assert (
        main(
            [
                "export-ssp",
                "--model",
                str(JIB),
                "-o",
                str(out),
                "--fmu",
                str(hydraulics),
                "--input",
                "lift.u=step:5",
                "--duration",
                "1",
                "--set",
                "pump.p=75e5",
            ]
        )
        == 0
    )
    captured = capsys.readouterr()
    assert str(out) in captured.out and "lift.u 5 V" in captured.out
    root = ssd_of(out)
    values = {p.get("name"): float(p.find("ssv:Real", NS).get("value")) for p in root.findall(".//ssv:Parameter", NS)}
    assert values["lift.u"] == 5.0 and values["pump.p"] == 75e5
    assert float(root.find("ssd:DefaultExperiment", NS).get("stopTime")) == 1.0
    with zipfile.ZipFile(out) as z:
        assert SCENARIO_ENTRY not in z.namelist()
    assert main(["export-ssp", "--model", str(JIB), "-o", str(tmp_path / "x.zip"), "--fmu", str(hydraulics)]) == 2
    assert "an SSP package is a .ssp file" in capsys.readouterr().err
    assert (
        main(
            [
                "export-ssp",
                "--model",
                str(JIB),
                "-o",
                str(tmp_path / "y.ssp"),
                "--fmu",
                str(hydraulics),
                "--input",
                "lift.w=0",
            ]
        )
        == 2
    )
    assert "not valve commands" in capsys.readouterr().err
    assert not (tmp_path / "y.ssp").exists() and not (tmp_path / "x.zip").exists()


@pytest.mark.parametrize(
    "kw, message",
    [
        ({"macro_step": 2.0, "duration": 1.0}, "larger than the run"),
        ({"macro_step": 0.0}, "must be > 0"),
        ({"inputs": {"tilt.x": Zero()}}, "not valve commands"),
    ],
)
def test_refusals_come_before_anything_is_written(tmp_path, hydraulics, mechanics, kw, message):
    with pytest.raises(CosimError, match=message):
        export_ssp(JIB, tmp_path / "c.ssp", fmu=hydraulics, mechanics_fmu=mechanics, **kw)
    assert not any(tmp_path.iterdir())
