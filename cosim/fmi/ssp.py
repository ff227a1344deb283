"""`cosim export-ssp`: a machine as a System Structure and Parameterization (SSP 1.0) package.

The package (a zip, docs/ssp.md) holds the two FMUs of the machine and the SSD that couples
them, so that any SSP importer can co-simulate the machine without hydrocosim's master:

- ``resources/<hydraulics>.fmu``: the binding's hydraulics FMU (``resolve_fmu``: the given
  file, else the model's FMU built into the cache with the preset);
- ``resources/<model>_mechanics.fmu``: the multibody model file as an FMU
  (``fmu_build.mechanics``);
- ``SystemStructure.ssd``: the components ``mechanics`` and ``hydraulics``, their
  connectors (with units where the FMUs declare them), the binding's connections, the
  start values of both sides (ParameterBindings with inline ParameterSets) and the default
  experiment (start 0, stop = the run's duration, the macro step as libcosim's fixed-step
  annotation; SSP 1.0 itself has no step size);
- ``extra/com.opensimulationplatform/scenario.json`` (only when the commands change during
  the run): the valve commands as a libcosim scenario.

What maps to what, per bound drive of the ``[cosim]`` table (the master's exchange,
cosim/stepping/schemes.py): mechanics ``<a>.stroke`` → hydraulics stroke input, ``<a>.strokeRate`` →
rate input, hydraulics force output → mechanics ``<a>.force``; for a motor on a revolute
joint, mechanics ``<joint>`` → angle input, ``<joint>.rate`` → speed input, hydraulics
torque output → mechanics ``<joint>.torque``.

The start values are those of the master's equilibrium start (``CoSimulation.start``, run
once here): the hydraulics get the binding's parameters, the stroke parameters and the
solved initial chamber pressures (``initial_parameters``), and their stroke and rate inputs
start at the initial strokes and 0; the mechanics' force inputs start at the static forces
(``static_forces``), so that both sides start at rest whatever the importer does first.

The valve commands are open loop: the master samples each at the macro-step start times
and holds it over the step (cosim/machine/inputs.py). The SSD gives each command its value at
t = 0 as the start value of the hydraulics input (0 V when no input is given); each change
of the sampled command at a later step start becomes an ``override`` event of the scenario
at that time, which libcosim applies to the step starting then (its scenario manager runs
an event at the first step whose start is at or after the event time). With no input the
scenario holds the binding's default step (the input of ``cosim run`` without --input) and
the SSD alone keeps the valves at 0 V: at rest.

``cosim --help`` builds its parser with ``add_command`` from this module, so the module level
imports nothing beyond pathlib (numpy, the master, fmpy, zipfile and ElementTree are
imported where they are used).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

from cosim.errors import CosimError
from cosim.machine.limits import check_run_length, step_count

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
}
SSD_ENTRY = "SystemStructure.ssd"
SCENARIO_ENTRY = "extra/com.opensimulationplatform/scenario.json"
MECHANICS, HYDRAULICS = "mechanics", "hydraulics"  # the SSD's component names (libcosim instance names)
PARAMETER_SET = "start"
MAX_SCENARIO_EVENTS = 200_000  # command changes written as scenario events (one per changed step and valve)
_ZIP_TIME = (1980, 1, 1, 0, 0, 0)  # fixed entry times: the same inputs give the same package bytes
_BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


def _q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


class SspExport:
    """What ``export_ssp`` wrote: the package and, for checks and tests, its content.

    path: the .ssp file; fmus: component → entry name of its FMU in the package;
    connections: (start component, connector, end component, connector); parameters:
    component → variable → start value; commands: valve command → its value at t = 0 (the
    SSD's); scenario: the libcosim scenario (SCENARIO_ENTRY) or None; duration, macro_step:
    the default experiment; static_forces: the forces that hold the start pose (None
    without an equilibrium start); units: unit name → base-unit exponents (the SSD's Units).
    (A plain class: ``cosim --help`` imports this module and should not pay for dataclasses.)"""

    def __init__(
        self,
        path,
        fmus,
        connections,
        parameters,
        commands,
        scenario,
        duration,
        macro_step,
        static_forces=None,
        units=None,
    ):
        self.path, self.fmus, self.connections = Path(path), fmus, connections
        self.parameters, self.commands, self.scenario = parameters, commands, scenario
        self.duration, self.macro_step = duration, macro_step
        self.static_forces, self.units = static_forces, units or {}

    def __repr__(self) -> str:
        return f"SspExport({self.path}, {len(self.connections)} connections, scenario={self.scenario is not None})"


# ---- the FMUs' variables ---------------------------------------------------------------


class _Fmu:
    """The model description of one FMU, by variable name, with its unit definitions."""

    def __init__(self, path: Path, role: str):
        from fmpy import read_model_description

        self.path, self.role = Path(path), role
        try:
            self.md = read_model_description(str(self.path), validate=False)
        except Exception as e:  # fmpy raises plain Exceptions for archives it cannot read
            raise CosimError(f"{role} FMU {self.path}: cannot read modelDescription.xml ({e})") from None
        if self.md.fmiVersion not in ("2.0", "3.0") or self.md.coSimulation is None:
            raise CosimError(f"{role} FMU {self.path}: an SSP needs FMI 2.0 (libcosim) or FMI 3.0 Co-Simulation")
        self.variables = {v.name: v for v in self.md.modelVariables}
        self.units = {u.name: u for u in self.md.unitDefinitions}

    def variable(self, name: str, causality: tuple[str, ...], what: str):
        from cosim.fmi.slave import lookup_variable

        return lookup_variable(self.variables, f"{self.role} FMU {self.path.name}", name, causality, what)

    def unit_of(self, name: str):
        """(unit name, base-unit dict) of a Real variable, or None when it has no unit with SI
        base exponents (SSP units are defined by them)."""
        v = self.variables[name]
        unit = v.unit or (v.declaredType.unit if getattr(v, "declaredType", None) is not None else None)
        if not unit or unit not in self.units or self.units[unit].baseUnit is None:
            return None
        b = self.units[unit].baseUnit
        base = {k: int(getattr(b, k)) for k in _BASE_UNITS if getattr(b, k)}
        if float(b.factor) != 1.0:
            base["factor"] = float(b.factor)
        if float(b.offset) != 0.0:
            base["offset"] = float(b.offset)
        return unit, base


# ---- the export ------------------------------------------------------------------------


def export_ssp(
    model=None,
    output="crane.ssp",
    *,
    fmu=None,
    preset: str | None = None,
    fmu_values: dict | None = None,
    parameters: dict | None = None,
    inputs=None,
    duration: float | None = None,
    macro_step: float | None = None,
    mechanics_fmu=None,
    log=None,
    fmi_version: int = 2,
) -> SspExport:
    """Write the SSP 1.0 package of a machine to ``output`` (a .ssp file) and return what it holds.

    model: model file path (a [cosim] table), a loaded Model with its source file, or None
        for the shipped jib crane. fmu, preset, fmu_values: the hydraulics FMU as for
        ``run_cosim``. parameters: FMU parameters set at start (after the binding's, as
        ``--set``). inputs: the valve commands as for ``run_cosim`` (Commands, {valve:
        signal}, a CSV path); None keeps the valves at 0 V in the SSD and writes the binding's
        default step as the scenario. duration, macro_step: the default experiment (defaults
        from the binding). mechanics_fmu: a mechanics FMU already built from this model file
        (default: built here into a temporary folder). fmi_version: 2 (default) or 3: with 3
        the package holds the FMI 3.0 twins of both FMUs, built here from the model (the
        equilibrium start is still solved with the FMI 2.0 hydraulics: the same variables
        and the same C); fmu and mechanics_fmu are then refused."""
    import tempfile

    import numpy as np

    from cosim.api import as_commands, default_commands, load_machine, resolve_fmu

    model, binding, model_file = load_machine(model)
    _check_no_extra_fmus(binding)
    model_file = Path(model_file)
    duration = binding.duration if duration is None else float(duration)
    H = binding.macro_step if macro_step is None else float(macro_step)
    duration, H = check_run_length(duration, H)
    output = Path(output)
    _check_output(output)
    commands = default_commands(binding) if inputs is None else as_commands(inputs, binding)
    names = list(binding.command_names)
    commands.sample(names, np.zeros(1))  # unknown valve names: one message, before any build
    _check_fmi_version(fmi_version, fmu, mechanics_fmu)

    hydraulics_path = resolve_fmu(binding, fmu, preset, fmu_values, log=log)
    hyd = _Fmu(hydraulics_path, "hydraulics")
    with tempfile.TemporaryDirectory(prefix="hydrocosim-ssp-") as tmp:
        if mechanics_fmu is None:
            mechanics_fmu = _build_mechanics(model_file, tmp, log, fmi_version)
        mech = _Fmu(Path(mechanics_fmu), "mechanics")
        cs, hyd_params, F0, x0, z0, hyd_outputs = _equilibrium_start(model, binding, hydraulics_path, parameters)
        if fmi_version == 3:
            hyd = _Fmu(_fmi3_hydraulics(binding, preset, fmu_values, Path(tmp), log), "hydraulics")
        plan = _plan(model, binding, hyd, mech, hyd_outputs)
        c0 = _start_commands(inputs, commands, names)
        hyd_start, mech_start = _start_values(model, binding, plan, hyd, mech, hyd_params, x0, z0, F0, c0)

        scenario = _scenario(commands, names, c0, duration, H)
        entries = _package_entries(hyd, mech)
        units: dict[str, dict] = {}
        ssd = _ssd(
            model,
            binding,
            plan,
            hyd,
            mech,
            entries,
            {HYDRAULICS: hyd_start, MECHANICS: mech_start},
            duration,
            H,
            units,
            model_file,
            hydraulics_path,
            commands,
            scenario is not None,
        )
        _write_package(
            output,
            ssd,
            {entries[HYDRAULICS]: hyd.path, entries[MECHANICS]: mech.path},
            _scenario_text(scenario) if scenario is not None else None,
        )
    return SspExport(
        path=output,
        fmus=entries,
        connections=plan.connections,
        parameters={HYDRAULICS: hyd_start, MECHANICS: mech_start},
        commands=c0,
        scenario=scenario,
        duration=duration,
        macro_step=H,
        static_forces=[float(f) for f in cs.static_forces] if cs.static_forces is not None else None,
        units=units,
    )


def _check_no_extra_fmus(binding) -> None:
    """Only the mechanics and the hydraulics FMU are exported: a machine with more is refused."""
    if binding.fmus:
        raise CosimError(
            f"{binding.source}: export-ssp writes the mechanics and the hydraulics FMU; this "
            f"machine's [[cosim.fmus]] ({', '.join(f.name for f in binding.fmus)}) and their "
            f"connections are not exported yet"
        )


def _start_commands(inputs, commands, names: list[str]) -> dict[str, float]:
    """The valve commands at t = 0: 0 V without inputs, else the inputs' first sample."""
    import numpy as np

    if inputs is None:
        return dict.fromkeys(names, 0.0)
    return dict(zip(names, (float(v) for v in commands.sample(names, np.zeros(1))[0])))


def _check_output(output: Path) -> None:
    """The package's path: a .ssp file name, not a folder (before anything is built)."""
    if output.suffix != ".ssp":
        raise CosimError(f"output {output}: an SSP package is a .ssp file")
    if output.is_dir():
        raise CosimError(f"output {output}: a folder, not a .ssp file")


def _build_mechanics(model_file: Path, folder, log, fmi_version: int) -> Path:
    """The mechanics FMU of the model file, built into ``folder`` for ``fmi_version``."""
    if not model_file.is_file():
        raise CosimError(f"{model_file}: the mechanics FMU is built from a model file; pass the model as a file path")
    from fmu_build.compile import BuildError
    from fmu_build.mechanics import build_mechanics_fmu
    from fmu_build.table import TableError

    if log:
        log(f"building the mechanics FMU of {model_file.name} …")
    try:
        return build_mechanics_fmu(model_file, folder, fmi_version=fmi_version)
    except (TableError, BuildError) as e:
        raise CosimError(f"mechanics FMU of {model_file}: {e}") from None


def _equilibrium_start(model, binding, hydraulics_path, parameters):
    """The master's equilibrium start, once: (the started CoSimulation, the hydraulics' solved
    parameters, the static drive forces F0, the initial strokes x0, the joint coordinates z0,
    the hydraulics' output names)."""
    import numpy as np

    from cosim.fmi.slave import FmuSlave
    from cosim.stepping.master import CoSimulation

    slave = FmuSlave(hydraulics_path)
    try:
        cs = CoSimulation(model, binding, slave)
        cs.start(parameters=parameters)
        hyd_params = {k: float(v) for k, v in cs.initial_parameters.items()}
        F0 = np.array(cs.static_forces if cs.static_forces is not None else slave.outputs[: cs.n_act], float)
        L, _ = cs.sim.drive_positions_rates()
        x0 = np.asarray(L, float)[cs.actuator_index] - cs.closed_length
        z0 = np.array(cs.sim.z, float)
        hyd_outputs = list(cs.output_names)
    finally:
        slave.close()
    return cs, hyd_params, F0, x0, z0, hyd_outputs


def _start_values(
    model, binding, plan: _Plan, hyd: _Fmu, mech: _Fmu, hyd_params: dict, x0, z0, F0, c0: dict[str, float]
) -> tuple[dict[str, float], dict[str, float]]:
    """(hydraulics, mechanics) start values: the hydraulics' parameters, then its inputs (strokes,
    rates, commands ``c0``); the mechanics' initial state and drive forces. Each is checked to be
    a parameter or input of its FMU."""
    hyd_start = dict(hyd_params)
    na = len(binding.actuators)
    for j, a in enumerate(binding.actuators):
        hyd_start[a.stroke] = float(x0[j])
        hyd_start[a.rate] = 0.0
    hyd_start.update(c0)
    mech_start: dict[str, float] = {}
    coordinates = [j for j in model.joints if j.type != "fixed"]
    for j, q in zip(coordinates, z0):
        mech_start[f"{plan.joint_names[j.name]}.initial"] = float(q)
        mech_start[f"{plan.joint_names[j.name]}.initialRate"] = 0.0
    for j in range(na):
        mech_start[plan.drive_inputs[j]] = float(F0[j])
    for name in list(hyd_start):
        hyd.variable(name, ("parameter", "input"), "start value")
    for name in mech_start:
        mech.variable(name, ("parameter", "input"), "start value")
    return hyd_start, mech_start


def _package_entries(hyd: _Fmu, mech: _Fmu) -> dict[str, str]:
    """The FMUs' paths inside the package, by component (distinct even for equal identifiers)."""
    entries = {HYDRAULICS: f"resources/{_fmu_file(hyd)}", MECHANICS: f"resources/{_fmu_file(mech)}"}
    if entries[HYDRAULICS] == entries[MECHANICS]:
        entries[MECHANICS] = entries[MECHANICS][:-4] + "_mechanics.fmu"
    return entries


def _check_fmi_version(fmi_version, fmu, mechanics_fmu) -> None:
    if fmi_version not in (2, 3):
        raise CosimError(f"FMI version {fmi_version!r}: an SSP package holds FMI 2 or 3 FMUs (allowed: 2 or 3)")
    if fmi_version == 3 and (fmu is not None or mechanics_fmu is not None):
        raise CosimError(
            "--fmi-version 3 builds both FMUs from the model; it takes no --fmu (an FMU given as a "
            "file cannot be rebuilt as FMI 3.0)"
        )


def _fmi3_hydraulics(binding, preset, fmu_values, folder: Path, log) -> Path:
    """The FMI 3.0 twin of the binding's hydraulics FMU (the same model, preset and values), built into folder."""
    from fmu_build.build import build_fmu
    from fmu_build.compile import BuildError
    from fmu_build.table import TableError

    source = binding.fmu_model()
    if source is None:
        raise CosimError(f"{binding.source}: [cosim] names no 'fmu' to build as FMI 3.0")
    preset = preset if preset is not None else binding.default_preset
    if log:
        log(f"building the FMI 3.0 hydraulics FMU of {source} …")
    (folder / "fmi3").mkdir()
    try:
        return build_fmu(source, folder / "fmi3", values=fmu_values, preset=preset, fmi_version=3)
    except (TableError, BuildError) as e:
        raise CosimError(f"FMI 3.0 hydraulics FMU of {source}: {e}") from None


def _fmu_file(f: _Fmu) -> str:
    ident = f.md.coSimulation.modelIdentifier
    return f"{ident}.fmu" if ident.isascii() and ident.replace("_", "").isalnum() else f"{f.role}.fmu"


class _Plan:
    """The connectors of both components (component → [(variable, kind)]), the connections
    between them, the mechanics input of each bound drive and the FMI name prefix of each
    model joint."""

    def __init__(self, connectors, connections, drive_inputs, joint_names):
        self.connectors, self.connections = connectors, connections
        self.drive_inputs, self.joint_names = drive_inputs, joint_names


def _plan(model, binding, hyd: _Fmu, mech: _Fmu, hyd_outputs: list[str]) -> _Plan:
    from fmu_build.mechanics import fmi_name

    joint_names = {j.name: fmi_name("joint", j.name) for j in model.joints if j.type != "fixed"}
    joints = {j.name: j for j in model.joints}
    hyd_conn: list[tuple[str, str]] = []
    mech_conn: list[tuple[str, str]] = []
    connections = []
    drive_inputs = []
    for a in binding.actuators:
        if a.rotary:
            n = joint_names[a.joint]
            if joints[a.joint].type != "revolute":
                raise CosimError(f"{binding.source}: motor on joint {a.joint!r}: a revolute joint is needed")
            position, rate, drive = n, f"{n}.rate", f"{n}.torque"
        else:
            n = fmi_name("actuator", a.actuator)
            position, rate, drive = f"{n}.stroke", f"{n}.strokeRate", f"{n}.force"
        for name, caus in ((position, ("output",)), (rate, ("output",)), (drive, ("input",))):
            mech.variable(name, caus, f"{caus[0]} (drive {a.actuator})")
        for name, caus in ((a.stroke, ("input",)), (a.rate, ("input",)), (a.force, ("output",))):
            hyd.variable(name, caus, f"{caus[0]} (drive {a.actuator})")
        mech_conn += [(position, "output"), (rate, "output"), (drive, "input")]
        hyd_conn += [(a.stroke, "input"), (a.rate, "input")]
        connections += [
            (MECHANICS, position, HYDRAULICS, a.stroke),
            (MECHANICS, rate, HYDRAULICS, a.rate),
            (HYDRAULICS, a.force, MECHANICS, drive),
        ]
        drive_inputs.append(drive)
        for x, y in ((position, a.stroke), (rate, a.rate), (a.force, drive)):
            src, dst = (mech, hyd) if x != a.force else (hyd, mech)
            us, ud = src.unit_of(x), dst.unit_of(y)
            if us is not None and ud is not None and us[1] != ud[1]:
                raise CosimError(
                    f"{binding.source}: {src.role} {x!r} is in {us[0]}, {dst.role} {y!r} in {ud[0]}: "
                    f"different units on one connection (libcosim does not convert units)"
                )
    # the valve commands get start values (ParameterBindings) but no connectors: nothing connects
    # them, SSP asks connectors only of what connections reference, and fmpy 0.3's SSP reader
    # wires an input connector without a connection to the previous connection's source
    hyd_conn += [(o, "output") for o in hyd_outputs]
    # the joints' coordinates and rates not already connected, as outputs to observe
    have = {name for name, _ in mech_conn}
    for n in joint_names.values():
        for name in (n, f"{n}.rate"):
            if name not in have:
                mech_conn.append((name, "output"))
    return _Plan({MECHANICS: mech_conn, HYDRAULICS: _unique(hyd_conn)}, connections, drive_inputs, joint_names)


def _unique(items):
    seen, out = set(), []
    for name, kind in items:
        if name not in seen:
            seen.add(name)
            out.append((name, kind))
    return out


def _scenario(commands, names: list[str], c0: dict[str, float], duration: float, H: float) -> dict | None:
    """The libcosim scenario of the commands' changes at the macro-step starts (module text),
    or None when every command keeps its start value. Times are those of the master's steps,
    t_k = H·k; ``end`` is the run's end, so that libcosim keeps the last overrides to the end
    (without it the scenario manager removes them once the last event has run)."""
    import numpy as np

    if not names:
        return None
    n_steps = step_count(duration, H)
    events = []
    chunk = 65536
    last = np.array([c0[n] for n in names], float)
    for k0 in range(0, n_steps, chunk):
        k = np.arange(k0, min(k0 + chunk, n_steps))
        t = 0.0 + H * k
        values = commands.sample(names, t)
        previous = np.vstack([last, values[:-1]])
        changed = np.argwhere(values != previous)
        for r, c in changed:
            events.append({"time": float(t[r]), "variable": names[c], "value": float(values[r, c])})
            if len(events) > MAX_SCENARIO_EVENTS:
                raise CosimError(
                    f"the valve commands change at more than {MAX_SCENARIO_EVENTS} macro steps; "
                    f"a libcosim scenario of them would be too large (use a shorter run, a larger "
                    f"macro step or a piecewise-constant input)"
                )
        last = values[-1]
    if not events:
        return None
    events.sort(key=lambda e: (e["time"], names.index(e["variable"])))
    return {
        "description": f"hydrocosim valve commands ({commands.description}), each held from a macro-step "
        f"start (H = {H:g} s) as the master holds it",
        "defaults": {"model": HYDRAULICS, "action": "override"},
        "events": events,
        "end": float(duration),
    }


def _scenario_text(scenario: dict) -> str:
    """The scenario as JSON (libcosim reads it with its YAML parser), one event a line."""
    import json

    head = {k: v for k, v in scenario.items() if k != "events"}
    lines = ",\n".join("  " + json.dumps(e) for e in scenario["events"])
    text = json.dumps(head, indent=1)
    return text[:-2] + ',\n "events": [\n' + lines + "\n ]\n}\n"


# ---- the SSD -----------------------------------------------------------------------------


def _num(x: float) -> str:
    x = float(x)
    if not math.isfinite(x):
        raise CosimError(f"non-finite value {x!r} in the SSP")
    return repr(x)


def _unit_element(parent, name: str, base: dict):
    from xml.etree import ElementTree as ET

    u = ET.SubElement(parent, _q("ssc", "Unit"), {"name": name})
    ET.SubElement(u, _q("ssc", "BaseUnit"), {k: (str(v) if k in _BASE_UNITS else _num(v)) for k, v in base.items()})


def _component(elements, comp: str, f: _Fmu, source: str, connectors, start: dict, units: dict) -> None:
    """The Component of one FMU: its connectors (their units collected in ``units``) and its
    start values as a parameter set."""
    from xml.etree import ElementTree as ET

    c = ET.SubElement(
        elements,
        _q("ssd", "Component"),
        {"name": comp, "type": "application/x-fmu-sharedlibrary", "source": source, "implementation": "CoSimulation"},
    )
    conns = ET.SubElement(c, _q("ssd", "Connectors"))
    for name, kind in connectors:
        conn = ET.SubElement(conns, _q("ssd", "Connector"), {"name": name, "kind": kind})
        unit = f.unit_of(name)
        attrs = {}
        if unit is not None:
            attrs["unit"] = unit[0]
            units[unit[0]] = unit[1]
        ET.SubElement(conn, _q("ssc", "Real"), attrs)
    bindings = ET.SubElement(c, _q("ssd", "ParameterBindings"))
    pb = ET.SubElement(bindings, _q("ssd", "ParameterBinding"))
    values = ET.SubElement(pb, _q("ssd", "ParameterValues"))
    _parameter_set(values, f, start)


def _parameter_set(values, f: _Fmu, start: dict) -> None:
    """The inline ParameterSet of one FMU's start values, typed by its variables, with the
    units of its Real values."""
    from xml.etree import ElementTree as ET

    pset = ET.SubElement(values, _q("ssv", "ParameterSet"), {"version": "1.0", "name": PARAMETER_SET})
    params = ET.SubElement(pset, _q("ssv", "Parameters"))
    set_units: dict[str, dict] = {}
    for name, value in start.items():
        p = ET.SubElement(params, _q("ssv", "Parameter"), {"name": name})
        v = f.variables[name]
        if v.type in ("Real", "Float64"):
            attrs = {"value": _num(value)}
            unit = f.unit_of(name)
            if unit is not None:
                attrs["unit"] = unit[0]
                set_units[unit[0]] = unit[1]
            ET.SubElement(p, _q("ssv", "Real"), attrs)
        elif v.type in ("Integer", "Int32", "Enumeration"):
            if float(value) != int(value):
                raise CosimError(f"{f.role} FMU: {name} is an {v.type} variable, got {value!r}")
            ET.SubElement(p, _q("ssv", "Integer"), {"value": str(int(value))})
        elif v.type == "Boolean":
            ET.SubElement(p, _q("ssv", "Boolean"), {"value": "true" if value else "false"})
        else:
            raise CosimError(f"{f.role} FMU: cannot write a start value of the {v.type} variable {name!r}")
    if set_units:
        u = ET.SubElement(pset, _q("ssv", "Units"))
        for name in sorted(set_units):
            _unit_element(u, name, set_units[name])


def _ssd(
    model,
    binding,
    plan: _Plan,
    hyd: _Fmu,
    mech: _Fmu,
    entries: dict,
    start: dict,
    duration: float,
    H: float,
    units: dict,
    model_file: Path,
    hydraulics_path: Path,
    commands,
    has_scenario: bool,
) -> bytes:
    from xml.etree import ElementTree as ET

    from fmu_build.names import check_xml_attributes

    for prefix, uri in NS.items():  # libcosim reads the tags by these literal prefixes
        ET.register_namespace(prefix, uri)
    fmus = {HYDRAULICS: hyd, MECHANICS: mech}
    root = ET.Element(
        _q("ssd", "SystemStructureDescription"),
        {
            "version": "1.0",
            "name": f"{model.name}",
            "description": f"{model.name}: mechanics FMU ({mech.path.name}) and hydraulics FMU "
            f"({hydraulics_path.name}) coupled as the [cosim] table of {model_file.name} binds them",
            "generationTool": "hydrocosim cosim export-ssp",
        },
    )
    system = ET.SubElement(
        root,
        _q("ssd", "System"),
        {
            "name": model.name,
            "description": "Started at rest: the hydraulics' initial chamber pressures solved for the static "
            "forces, the mechanics' drive inputs at those forces. Valve commands held at their "
            "start values"
            + (
                f"; their changes ({commands.description}) are the libcosim scenario {SCENARIO_ENTRY}"
                if has_scenario
                else ""
            ),
        },
    )
    elements = ET.SubElement(system, _q("ssd", "Elements"))
    for comp in (MECHANICS, HYDRAULICS):
        _component(elements, comp, fmus[comp], entries[comp], plan.connectors[comp], start[comp], units)
    connections = ET.SubElement(system, _q("ssd", "Connections"))
    for a, ca, b, cb in plan.connections:
        ET.SubElement(
            connections,
            _q("ssd", "Connection"),
            {"startElement": a, "startConnector": ca, "endElement": b, "endConnector": cb},
        )
    if units:
        u = ET.SubElement(root, _q("ssd", "Units"))
        for name in sorted(units):
            _unit_element(u, name, units[name])
    exp = ET.SubElement(root, _q("ssd", "DefaultExperiment"), {"startTime": "0.0", "stopTime": _num(duration)})
    notes = ET.SubElement(exp, _q("ssd", "Annotations"))
    osp = ET.SubElement(notes, _q("ssc", "Annotation"), {"type": "com.opensimulationplatform"})
    alg = ET.SubElement(osp, _q("osp", "Algorithm"))
    ET.SubElement(alg, _q("osp", "FixedStepAlgorithm"), {"baseStepSize": _num(H)})
    ET.indent(root)
    check_xml_attributes(root, f"{model_file}: {SSD_ENTRY}")  # model names are the user's text
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True) + b"\n"


def _write_package(output: Path, ssd: bytes, fmus: dict[str, Path], scenario: str | None) -> None:
    """The zip (SSP 1.0 §3: deflated or stored entries, no encryption, ASCII names), written
    next to ``output`` and moved into place, so a reader never sees half a package."""
    import zipfile

    output.parent.mkdir(parents=True, exist_ok=True)
    partial = output.with_name(f".{output.name}.partial-{os.getpid()}")
    try:
        with zipfile.ZipFile(partial, "w", compression=zipfile.ZIP_DEFLATED) as z:

            def add(name: str, data: bytes, method=zipfile.ZIP_DEFLATED):
                info = zipfile.ZipInfo(name, date_time=_ZIP_TIME)
                info.compress_type = method
                info.external_attr = 0o644 << 16
                z.writestr(info, data)

            add(SSD_ENTRY, ssd)
            for entry, path in fmus.items():
                add(entry, Path(path).read_bytes(), zipfile.ZIP_STORED)  # an FMU is a zip already
            if scenario is not None:
                add(SCENARIO_ENTRY, scenario.encode())
        os.replace(partial, output)
    except OSError as e:
        raise CosimError(f"cannot write {output}: {e.strerror or e}") from None
    finally:
        partial.unlink(missing_ok=True)


# ---- the command line --------------------------------------------------------------------


def add_command(sub) -> None:
    """Register ``export-ssp`` on the cosim sub-parser set (argparse only: no imports)."""
    p = sub.add_parser(
        "export-ssp",
        help="write the machine as an SSP 1.0 package (both FMUs, the binding's "
        "connections, the equilibrium start) for libcosim and other SSP importers",
        description="Write a System Structure and Parameterization 1.0 package: the mechanics "
        "FMU and the hydraulics FMU, connected as the model's [cosim] table binds them, "
        "started at rest (the solved initial pressures, the static forces). See docs/ssp.md.",
    )
    p.add_argument("--model", help="model file (TOML with a [cosim] table); default: the shipped jib crane")
    p.add_argument("-o", "--output", default="crane.ssp", help="the .ssp file to write (default crane.ssp)")
    p.add_argument("--fmu", help="hydraulics FMU file (default: build the model's FMU into the cache)")
    p.add_argument("--oil", "--preset", dest="preset", help="hydraulics FMU preset, e.g. oil-1.9")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="hydraulics FMU parameter set at start (repeatable)",
    )
    p.add_argument(
        "--input",
        action="append",
        default=[],
        help="valve command as for cosim run (its value at t = 0 goes into the SSD, its changes "
        "into a libcosim scenario); default: valves at 0 V, the model's step as the scenario",
    )
    p.add_argument("--duration", type=float, help="stop time of the default experiment in s (default from the model)")
    p.add_argument("--macro-step", type=float, help="fixed step in s (default from the model, 1e-3)")
    p.add_argument(
        "--fmi-version",
        type=_fmi_version,
        default=2,
        metavar="{2,3}",
        help="FMI version of the two FMUs: 2 (default; libcosim) or 3 (their FMI 3.0 twins, built "
        "from the model; not with --fmu)",
    )


def _fmi_version(text: str) -> int:
    import argparse

    versions = {"2": 2, "2.0": 2, "3": 3, "3.0": 3}
    if text.strip() not in versions:
        raise argparse.ArgumentTypeError(f"{text!r} is not an FMI version of the package (allowed: 2 or 3)")
    return versions[text.strip()]


def export_from_cli(args) -> int:
    """`cosim export-ssp`: the package and a short account of it on stdout."""
    import sys

    from cosim.cli.args import parse_inputs, parse_set

    result = export_ssp(
        args.model,
        args.output,
        fmu=args.fmu,
        preset=args.preset,
        parameters=parse_set(args.set),
        inputs=parse_inputs(args.input),
        duration=args.duration,
        macro_step=args.macro_step,
        log=lambda m: print(m, file=sys.stderr),
        fmi_version=args.fmi_version,
    )
    print(
        f"{result.path}: {SSD_ENTRY}, "
        + ", ".join(result.fmus.values())
        + (f", {SCENARIO_ENTRY} ({_plural(len(result.scenario['events']), 'event')})" if result.scenario else "")
    )
    print(
        f"  {len(result.connections)} connections, start {0.0:g} s, stop {result.duration:g} s, "
        f"step {result.macro_step:g} s; valves at start: "
        + (", ".join(f"{k} {v:g} V" for k, v in result.commands.items()) or "none")
    )
    return 0


def _plural(n: int, word: str) -> str:
    return f"{n} {word}" + ("" if n == 1 else "s")
