"""`cosim run --ssp FILE.ssp`: an SSP 1.0 system of FMUs run in hydrocosim's master.

The package's SystemStructure.ssd maps to the master as follows (docs/ssp.md, "Running an
SSP in hydrocosim"):

- the system hierarchy is flattened first (cosim/fmi/ssp_structure.py): each ``ssd:Component``
  (FMI 2.0 or 3.0, its ``source`` an entry of the package) is one FMU instance, named as the
  component at the top level and by its path (``sub.c``) inside nested systems, stepped in
  document order;
- its ``ssd:Connectors`` name the variables the connections may use (type and unit checked
  against the FMU's model description);
- the parameter bindings of components and systems, through their parameter mappings, are
  start values set before initialization;
- each connection, or chain of connections through system connectors, carries one output to
  one input (the same type, the same unit) through the composed transformations of the chain
  (``ssc:LinearTransformation``, Boolean and Integer value tables, Enumeration item-name tables:
  an Enumeration value goes by the name of its item, from the source FMU's type to the item of
  that name of the target's);
- a signal dictionary entry is a node that the connections to its references pass through;
- ``ssd:DefaultExperiment`` gives start and stop; the macro step is libcosim's
  ``osp:FixedStepAlgorithm baseStepSize`` annotation, else ``--macro-step``.

No built-in mechanics and no hydraulics binding: a pure system of FMUs. Per macro step
t_k -> t_k+1, jacobi feeds every connection from t_k before any component steps (what
libcosim's fixed-step algorithm does); gauss-seidel steps the components in document order,
each fed just before its step from the values at hand (earlier components' of t_k+1).

The results are ``time`` and every output of every component as ``COMPONENT.variable``.
Every refusal happens before the output folder is touched.
"""

from __future__ import annotations

from pathlib import Path, PurePosixPath

from cosim.errors import CosimError
from cosim.fmi.ssp import SCENARIO_ENTRY, SSD_ENTRY
from cosim.fmi.ssp_structure import (
    TYPES,
    SspComponent,
    apply_steps,
    check_steps,
    enumeration_table,
    enumerations,
    flatten,
)
from cosim.fmi.ssp_structure import number as _float
from cosim.fmi.ssp_structure import q as _q

SCHEMES = ("jacobi", "gauss-seidel")
BLOCK_ROWS = 1000  # rows per write of results.csv


class SspSystem:
    """What ``read_ssp`` found: components in document order (nested ones by their path),
    connections (start component, connector, end component, connector), start and stop
    time, the annotated step or None."""

    def __init__(self, path, components, connections, start, stop, step):
        self.path, self.components, self.connections = Path(path), components, connections
        self.start, self.stop, self.step = start, stop, step
        self.transforms: dict = {}  # (a, ca, b, cb) → the transformation steps of the connection's chain
        self.passes: dict = {}  # (a, ca, b, cb) → [(name, type, unit)] of the system connectors it passes
        self.scenario: str | None = None  # what an OSP scenario of the package holds (not applied)
        self.ignored: list[str] = []  # DefaultExperiment annotations not applied
        self.enumerations: dict[str, dict[str, int]] = {}  # the SSD's ssd:Enumerations


def read_ssp(path, workdir) -> SspSystem:
    """Parse the package and unpack its FMUs into ``workdir`` (one CosimError otherwise)."""
    from xml.etree import ElementTree as ET

    path = Path(path)
    if not path.is_file():
        raise CosimError(f"SSP {path}: " + ("a folder, not an .ssp file" if path.is_dir() else "no such file"))
    from cosim.fmi.package import open_package, read_description

    with open_package(path) as z:  # its members checked against the archive limits
        names = set(z.namelist())
        if SSD_ENTRY not in names:
            raise CosimError(f"SSP {path}: not an SSP package: no {SSD_ENTRY} at the top of the archive")
        try:
            root = ET.fromstring(read_description(z, SSD_ENTRY, f"SSP {path.name}"))
        except ET.ParseError as e:
            raise CosimError(f"SSP {path}: {SSD_ENTRY} is not valid XML ({e})") from None
        where = f"SSP {path.name}"
        if root.tag != _q("ssd", "SystemStructureDescription"):
            raise CosimError(
                f"{where}: {SSD_ENTRY} is not an SSP 1.0 SystemStructureDescription (root element {root.tag})"
            )
        system = root.find(_q("ssd", "System"))
        if system is None:
            raise CosimError(f"{where}: the SSD has no System")
        components, connections, transforms, passes = flatten(system, z, names, where)
        start, stop, step = _experiment(root, where)
        _unpack(components, z, names, Path(workdir), where)
        found = SspSystem(path, components, connections, start, stop, step)
        found.transforms, found.passes = transforms, passes
        found.enumerations = enumerations(root, where)
        found.scenario = _scenario_text(z, where) if SCENARIO_ENTRY in names else None
        found.ignored = _ignored_annotations(root)
    return found


def _scenario_text(z, where: str) -> str:
    """What an OSP scenario of the package holds, said as what the run does not apply."""
    import json

    from cosim.fmi.package import read_description

    try:
        scenario = json.loads(read_description(z, SCENARIO_ENTRY, where))
        events = scenario.get("events", []) if isinstance(scenario, dict) else []
        times = sorted(float(e["time"]) for e in events if isinstance(e, dict) and "time" in e)
        targets = sorted({f"{e.get('model')}.{e.get('variable')}" for e in events if isinstance(e, dict)})
        end = scenario.get("end") if isinstance(scenario, dict) else None
    except (ValueError, TypeError, AttributeError, CosimError) as e:
        return f"not read ({str(e).splitlines()[0][:200]})"
    parts = [
        f"{len(events)} event{'s' if len(events) != 1 else ''}"
        + (
            f" at t = {times[0]:g} … {times[-1]:g} s on {', '.join(targets[:8])}" + (", …" if len(targets) > 8 else "")
            if times
            else ""
        )
    ]
    if end is not None:
        parts.append(f"its end time {end} s")
    return " and ".join(parts)


def _ignored_annotations(root) -> list[str]:
    """The DefaultExperiment's annotations other than libcosim's (not applied: said so)."""
    exp = root.find(_q("ssd", "DefaultExperiment"))
    if exp is None:
        return []
    return [
        a.get("type", "(no type)")
        for a in exp.iterfind(f"{_q('ssd', 'Annotations')}/{_q('ssc', 'Annotation')}")
        if a.get("type") != "com.opensimulationplatform"
    ]


def _experiment(root, where: str) -> tuple[float, float | None, float | None]:
    """(start, stop, macro step) of the DefaultExperiment and libcosim's FixedStepAlgorithm."""
    start, stop, step = 0.0, None, None
    exp = root.find(_q("ssd", "DefaultExperiment"))
    if exp is not None:
        start = _float(exp.get("startTime", "0"), f"{where}: DefaultExperiment startTime")
        if exp.get("stopTime") is not None:
            stop = _float(exp.get("stopTime"), f"{where}: DefaultExperiment stopTime")
        alg = exp.find(
            f"{_q('ssd', 'Annotations')}/{_q('ssc', 'Annotation')}/{_q('osp', 'Algorithm')}/"
            f"{_q('osp', 'FixedStepAlgorithm')}"
        )
        if alg is not None:
            step = _float(alg.get("baseStepSize"), f"{where}: FixedStepAlgorithm baseStepSize")
    return start, stop, step


def _unpack(components: list, z, names: set, workdir: Path, where: str) -> None:
    """The FMUs into ``workdir``, each checked as an FMI 2.0 or 3.0 archive once unpacked."""
    from cosim.fmi.package import extract_fmus
    from cosim.fmi.slave3 import check_archive

    for c in components:
        entry = str(PurePosixPath(c.source))
        if entry not in names:
            raise CosimError(
                f"{where}: component {c.name!r}: its FMU {c.source!r} is not in the package "
                f"(only FMUs inside the package are run)"
            )
    files = extract_fmus(z, [str(PurePosixPath(c.source)) for c in components], workdir, where)
    for c, fmu in zip(components, files, strict=True):
        c.fmu = fmu
        try:
            check_archive(c.fmu)
        except CosimError as e:
            raise CosimError(f"{where}: component {c.name!r} ({c.source}): {str(e).partition(': ')[2]}") from None


def _unit_of(v) -> str | None:
    from cosim.fmi.system import _unit

    return _unit(v)


class SspRun:
    """A finished run: summary (also summary.json), files written, error (None, or why it
    stopped early; the rows up to then are kept)."""

    def __init__(self, summary, files, error=None):
        self.summary, self.files, self.error = summary, files, error
        self.failure_code = None  # the exit code of a stop that has its own (4: an FMU crashed)


def run_ssp(path, output_dir="results/ssp", *, duration=None, macro_step=None, scheme="jacobi", log=None) -> SspRun:
    """Run the package's system (module text) and write results.csv and summary.json."""
    from cosim.fmi.cleanup import temporary_folder
    from cosim.run.envelope import RunEnvelope

    scheme = scheme or "jacobi"
    if scheme not in SCHEMES:
        raise CosimError(f"--scheme {scheme!r}: an SSP system runs with {' or '.join(SCHEMES)}")
    envelope = RunEnvelope(output_dir, log=log, plots=False)
    with temporary_folder("hydrocosim-ssp-import-") as tmp:  # removed on SIGTERM too
        ssp = read_ssp(path, tmp)
        loaded = _load_system(ssp, duration, macro_step, log)
        try:
            with envelope:
                return _run_system(ssp, loaded, scheme, envelope)
        finally:
            for x in loaded.extras:
                x.slave.close()


class _Loaded:
    """An SSP system bound to its FMUs: the members (cosim.fmi.system.Extra), the connection
    plan, the feeds of each member's inputs, the result columns, macro step and steps."""

    def __init__(self, extras, plan, feeds, columns, H, n_steps):
        self.extras, self.plan, self.feeds, self.columns = extras, plan, feeds, columns
        self.H, self.n_steps = H, n_steps


def _run_length(ssp: SspSystem, duration, macro_step, log) -> tuple[float, int]:
    from cosim.fmi.package import step_count
    from cosim.machine.limits import check_run_length

    where = f"SSP {ssp.path.name}"
    H = ssp.step if macro_step is None else float(macro_step)
    if H is None:
        raise CosimError(
            f"{where}: no macro step: the SSD has no libcosim FixedStepAlgorithm annotation; give --macro-step"
        )
    if duration is None:
        if ssp.stop is None:
            raise CosimError(f"{where}: the DefaultExperiment has no stopTime; give --duration")
        duration = ssp.stop - ssp.start
    duration, H = check_run_length(duration, H)
    if ssp.scenario and log:  # its events would change inputs during the run: say they are not applied
        log(
            f"cosim: {where}: the OSP scenario {SCENARIO_ENTRY} is not applied: its {ssp.scenario} (the SSD's "
            f"start values hold for the whole run)"
        )
    for kind in ssp.ignored if log else ():
        log(f"cosim: {where}: the DefaultExperiment annotation {kind!r} is not applied")
    n_steps = step_count(duration, H, where)
    return H, n_steps


def _load_system(ssp: SspSystem, duration, macro_step, log) -> _Loaded:
    """Every FMU loaded and every connector and connection checked (before any folder is
    touched); the FMUs are closed again if a check refuses."""
    from cosim.fmi.system import Extra
    from cosim.fmi.worker import open_slave
    from cosim.stepping.fmu_group import source_getter

    H, n_steps = _run_length(ssp, duration, macro_step, log)
    extras: list = []
    try:
        for c in ssp.components:
            try:
                slave = open_slave(c.fmu, instance_name=c.name)
                extras.append(Extra(c.name, slave, {}))
                _check_component(ssp, c, slave)
            except CosimError as e:
                raise _in_package(e, ssp, c) from None
            extras[-1].parameters = c.parameters
        by_name = {x.name: x for x in extras}
        plan = _connection_plan(ssp, by_name)
        wants = [(by_name[b].add_input(cb, t), by_name[b], t) for a, ca, b, cb, t in plan]
        for x in extras:
            x.bind()
        feeds = {x.name: [] for x in extras}  # target component → [(source value, array, index)]
        for (a, ca, b, cb, _t), (j, x, kind) in zip(plan, wants):
            arr = x.slave.inputs if kind == "Real" else x.bool_in if kind == "Boolean" else x.int_in
            get = source_getter(by_name[a], by_name[a].output_index(ca))
            if (a, ca, b, cb) in ssp.transforms:
                get = _transformed(get, ssp.transforms[(a, ca, b, cb)])
            feeds[b].append((get, arr, j))
        columns = ["time"] + [f"{x.name}.{n}" for x in extras for n in x.record_names]
    except BaseException:
        for x in extras:
            x.slave.close()
        raise
    loaded = _Loaded(extras, plan, feeds, columns, H, n_steps)
    loaded.duration_given, loaded.step_given = duration is not None, macro_step is not None
    return loaded


def _transformed(get, steps: tuple):
    """The getter of the source through the transformations of the connection's chain
    (factor · value + offset, or a value table), tagged with the source as ``source_getter`` is."""

    def value() -> float:
        return apply_steps(steps, get())

    value.source = get.source  # type: ignore[attr-defined]
    return value


def _in_package(e: CosimError, ssp: SspSystem, c: SspComponent) -> CosimError:
    """A refusal about a component's FMU, naming the package, the component and its member
    of the package instead of the file it was extracted to."""
    text, joint = str(e), ": "
    for prefix, then in ((f"FMU {c.fmu}: ", ": "), (f"FMU {c.fmu.name}: ", ": "), (f"FMU {c.fmu.name} ", " ")):
        if text.startswith(prefix):
            text, joint = text[len(prefix) :], then
            break
    text = text.replace(str(c.fmu), c.source).replace(str(c.fmu.parent), "the package")
    if text.startswith(f"SSP {ssp.path.name}: "):
        return CosimError(text)
    return CosimError(f"SSP {ssp.path.name}: component {c.name!r} ({c.source}){joint}{text}")


def _name_members(text: str, ssp: SspSystem) -> str:
    """A message of a run: each FMU named by its component and member of the package where
    that is unambiguous (one component of that file name), never by its extracted file."""
    for c in ssp.components:
        text = text.replace(str(c.fmu), c.source)
        if sum(o.fmu.name == c.fmu.name for o in ssp.components) == 1:
            text = text.replace(f"FMU {c.fmu.name}", f"component {c.name!r} ({c.source})")
    return text


def _check_component(ssp: SspSystem, c: SspComponent, slave) -> None:
    where = f"SSP {ssp.path.name}"
    for name, value in list(c.parameters.items()):
        v = slave.variable(name, ("parameter", "input"), f"start value ({c.name} ParameterBindings)")
        if isinstance(value, str):  # an Enumeration's item name: the FMU takes its value
            if v.type != "Enumeration":
                raise CosimError(
                    f"{where}: component {c.name!r}: start value {name!r}: an ssv:Enumeration value for a {v.type} "
                    f"variable"
                )
            items = items_of(ssp, c, name, v, f"{where}: component {c.name!r}: start value {name!r}")
            if value not in items:
                raise CosimError(
                    f"{where}: component {c.name!r}: start value {name!r}: {value!r} is no item of its "
                    f"enumeration ({', '.join(items)})"
                )
            c.parameters[name] = items[value]
    for cname, (_kind, t, unit) in c.connectors.items():
        v = slave.variables.get(cname)
        if v is None:
            raise CosimError(f"{where}: connector {c.name}.{cname}: the FMU {c.source} has no variable {cname!r}")
        if t and v.type != t:
            raise CosimError(f"{where}: connector {c.name}.{cname} is {t}, the FMU's variable is {v.type}")
        if t == "Enumeration":
            items_of(ssp, c, cname, v, f"{where}: connector {c.name}.{cname}")
        if unit and _unit_of(v) and unit != _unit_of(v):
            raise CosimError(
                f"{where}: connector {c.name}.{cname} is in {unit!r}, the FMU's "
                f"variable in {_unit_of(v)!r} (units are not converted)"
            )


def _connection_plan(ssp: SspSystem, by_name: dict) -> list:
    """(source, connector, target, connector, type) of each connection, checked."""
    where = f"SSP {ssp.path.name}"
    comps = {c.name: c for c in ssp.components}
    plan, fed = [], set()
    for a, ca, b, cb in ssp.connections:
        text = f"{a}.{ca} -> {b}.{cb}"
        va, vb = by_name[a].slave.variables[ca], by_name[b].slave.variables[cb]
        if va.causality != "output":
            raise CosimError(f"{where}: connection {text}: {a}.{ca} is a {va.causality}, not an output")
        if vb.causality != "input":
            raise CosimError(f"{where}: connection {text}: {b}.{cb} is a {vb.causality}, not an input")
        for comp, conn, v in ((a, ca, va), (b, cb, vb)):
            if v.type not in TYPES:
                raise CosimError(
                    f"{where}: connection {text}: {comp}.{conn} is {v.type}; connections carry Real, Integer, Boolean "
                    f"or Enumeration"
                )
        if va.type != vb.type:
            raise CosimError(f"{where}: connection {text}: type mismatch: {a}.{ca} is {va.type}, {b}.{cb} is {vb.type}")
        ua = comps[a].connectors[ca][2] or _unit_of(va)
        ub = comps[b].connectors[cb][2] or _unit_of(vb)
        if (ua or ub) and ua != ub:
            say = lambda end, u: f"{end} in {u!r}" if u else f"{end} declares no unit"  # noqa: E731
            raise CosimError(
                f"{where}: connection {text}: unit mismatch: {say(f'{a}.{ca}', ua)}, "
                f"{say(f'{b}.{cb}', ub)} (units are not converted)"
            )
        _check_passes(ssp.passes.get((a, ca, b, cb), ()), va.type, ua, f"{where}: connection {text}")
        check_steps(ssp.transforms.get((a, ca, b, cb), ()), va.type, f"{where}: connection {text}")
        if va.type == "Enumeration":  # by item name: one value table from the source's values to the target's
            at = f"{where}: connection {text}"
            table = enumeration_table(
                ssp.transforms.get((a, ca, b, cb), ()),
                items_of(ssp, comps[a], ca, va, at),
                items_of(ssp, comps[b], cb, vb, at),
                at,
            )
            ssp.transforms[(a, ca, b, cb)] = (("Integer", table),)
        if (b, cb) in fed:
            raise CosimError(
                f"{where}: connection {text}: {b}.{cb} is already connected (an input takes one connection)"
            )
        fed.add((b, cb))
        plan.append((a, ca, b, cb, vb.type))
    return plan


def items_of(ssp: SspSystem, c: SspComponent, connector: str, v, where: str) -> dict[str, int]:
    """The items (name -> value) of an Enumeration variable: its FMU's declared type; the
    ssd:Enumerations entry its connector names must exist and give its items the same values."""
    declared = getattr(v, "declaredType", None)
    items = {i.name: int(i.value) for i in getattr(declared, "items", None) or () if i.name is not None}
    named = c.enumerations.get(connector)
    if named is None:
        return items
    if named not in ssp.enumerations:
        raise CosimError(
            f"{where}: the enumeration {named!r} of its connector is not in the SSD's ssd:Enumerations "
            f"({', '.join(ssp.enumerations) or 'none'})"
        )
    ssd = ssp.enumerations[named]
    differ = [n for n, value in items.items() if ssd.get(n, value) != value]
    if differ:
        raise CosimError(
            f"{where}: the enumeration {named!r} gives {', '.join(differ)} other values than the FMU's type does"
        )
    return items or ssd


def _check_passes(passes, t: str, unit: str | None, where: str) -> None:
    """The system connectors and signal dictionary entries a connection passes declare its
    type and unit, if any (units are not converted)."""
    for name, ct, cu in passes:
        if ct and ct != t:
            raise CosimError(f"{where}: type mismatch: it passes {name} of type {ct}, carries {t}")
        if cu and cu != unit:
            raise CosimError(
                f"{where}: unit mismatch: it passes {name} in {cu!r}, carries "
                + (f"{unit!r}" if unit else "no unit")
                + " (units are not converted)"
            )


def _run_system(ssp: SspSystem, loaded: _Loaded, scheme: str, envelope) -> SspRun:
    """The steps of the system's registered stepper (cosim/stepping/fmu_group.py), one row
    per step, inside the run's open envelope."""
    import time

    import numpy as np

    from cosim.errors import FmuCrashed
    from cosim.stepping.fmu_group import FmuGroup
    from cosim.stepping.protocol import Status, make_stepper

    extras, H, n_steps = loaded.extras, loaded.H, loaded.n_steps
    t0 = ssp.start
    stepper = make_stepper(
        "fmus", scheme, FmuGroup(extras, loaded.feeds), {x.name: x.parameters for x in extras}, t0 + n_steps * H
    )
    try:
        stepper.start(t0)
    except CosimError as e:
        raise CosimError(f"SSP {ssp.path.name}: {_name_members(str(e), ssp)}") from None
    parts = [x.values for x in extras]
    rows = _Rows(len(loaded.columns), envelope.results_writer(loaded.columns))
    error = None
    failure_code = None
    t_wall = time.perf_counter()
    done = 0
    rows.add(t0, parts)
    bar = envelope.progress_bar(n_steps * H, "ssp ", None)
    ended = None
    try:
        for k in range(n_steps):
            if stepper.step(t0 + k * H, H) is not Status.OK:
                if not stepper.discarded.terminated:
                    raise stepper.discarded
                ended = _ended(stepper.discarded, extras, rows, parts, t0 + done * H)
                break
            bad = _first_non_finite(parts, loaded.columns)
            if bad is not None:  # a diverged step: the rows before it are kept, nothing after
                error = (
                    f"diverged at t = {t0 + (k + 1) * H:g} s: {bad}; likely cause: a macro step too long "
                    f"for the explicit coupling of the connected FMUs (try a shorter one)"
                )
                break
            done = k + 1
            rows.add(t0 + done * H, parts)
            bar.update(done * H)
    except CosimError as e:  # a step refused or discarded: the rows so far are kept
        error = f"stopped at t = {t0 + done * H:g} s: {_name_members(str(e), ssp)}"
    except FmuCrashed as e:  # a worker's FMU died or hung: the rows so far are kept, exit 4
        error, failure_code = str(e), e.exit_code
    finally:
        bar.close()
    rows.flush()
    wall = time.perf_counter() - t_wall
    data = np.vstack(rows.kept)
    columns = loaded.columns
    summary = {
        "ssp": str(ssp.path),
        "scheme": scheme,
        "components": [x.name for x in extras],
        "connections": [f"{a}.{ca} -> {b}.{cb}" for a, ca, b, cb, _ in loaded.plan],
        "start_time_s": t0,
        "simulated_time_s": (ended - t0) if ended is not None else done * H,
        "macro_step_s": H,
        "macro_steps": done,
        "wall_time_s": wall,
        "columns": columns,
        "final": {c: float(v) for c, v in zip(columns[1:], data[-1, 1:])},
        "stopped": error,
        "scenario_ignored": bool(ssp.scenario),
        # where the run's start, length and step came from (the command line wins)
        "experiment": {
            "start_time_s": t0,
            "stop_time_s": t0 + n_steps * H,
            "length_from": "--duration" if loaded.duration_given else "SSD DefaultExperiment stopTime",
            "macro_step_from": "--macro-step" if loaded.step_given else "osp:FixedStepAlgorithm baseStepSize",
        },
    }
    if ssp.scenario:
        summary["scenario_not_applied"] = f"{SCENARIO_ENTRY}: its {ssp.scenario}"
    if ended is not None and error is None:  # a finished run that an FMU ended: said as such
        by = _name_members(f"FMU {stepper.discarded.fmu}", ssp)
        summary["stopped"], summary["fmu_terminated_s"] = f"{by}: {stepper.discarded}", ended
    result = SspRun(summary, {}, error)
    result.failure_code = failure_code
    envelope.complete(result)
    result.data = {c: data[:, j] for j, c in enumerate(columns)}
    return result


def _first_non_finite(parts: list, columns: list[str]) -> str | None:
    """'column is value' for the first NaN or inf among the members' outputs, else None."""
    import numpy as np

    for j, part in enumerate(parts):
        if not np.all(np.isfinite(part)):
            offset = 1 + sum(len(p) for p in parts[:j])
            i = int(np.argmin(np.isfinite(part)))
            return f"{columns[offset + i]} is {part[i]}"
    return None


def _ended(discarded, extras, rows, parts, t_done: float) -> float:
    """An FMU ended the run (fmi2Discard with fmi2Terminated): the row at the time it reached
    (fmi2LastSuccessfulTime, read after the Discard as fmpy records it) when later than
    the last row; that time, where the run ends."""
    at = discarded.last_time if discarded.last_time is not None else t_done
    if at > t_done:
        for x in extras:
            x.read()
        rows.add(at, parts)
    return max(at, t_done)


class _Rows:
    """Rows of a system of FMUs: time and every member's outputs, written per block."""

    def __init__(self, width: int, writer):
        import numpy as np

        self.block = np.empty((BLOCK_ROWS, width))
        self.writer = writer
        self.kept: list = []
        self.n = 0

    def add(self, t: float, parts: list) -> None:
        import numpy as np

        self.block[self.n, 0] = t
        self.block[self.n, 1:] = np.concatenate(parts) if parts else ()
        self.n += 1
        if self.n == BLOCK_ROWS:
            self.flush()

    def flush(self) -> None:
        if self.writer is not None:
            self.writer.write_block(self.block[: self.n])
        self.kept.append(self.block[: self.n].copy())
        self.n = 0


# ---- the command line ---------------------------------------------------------------------


def run_from_cli(args, scheme) -> int:
    """`cosim run --ssp FILE`: the run and a short account on stdout; 3 if it stopped early."""
    import sys

    from cosim.run.envelope import exit_code

    others = [
        opt
        for opt, value in (
            ("--model", args.model),
            ("--fmu", args.fmu),
            ("--oil", args.preset),
            ("--input", args.input),
            ("--set", args.set),
        )
        if value
    ]
    if others:
        raise CosimError(f"--ssp runs the package's own system; {', '.join(others)} do not apply to it")
    result = run_ssp(
        args.ssp,
        args.output or "results/ssp",
        duration=args.duration,
        macro_step=args.macro_step,
        scheme=scheme,
        log=lambda m: print(m, file=sys.stderr),
    )
    s = result.summary
    print(
        f"simulated {s['simulated_time_s']:.4g} s in {s['wall_time_s']:.3g} s wall ({s['macro_steps']} macro "
        f"steps of {s['macro_step_s']:g} s, scheme {s['scheme']}): {len(s['components'])} components, "
        f"{len(s['connections'])} connections"
    )
    print("files: " + ", ".join(str(p) for p in result.files.values()))
    if result.error is not None:
        print(f"cosim: {result.error}", file=sys.stderr)
    elif s.get("stopped"):
        print(f"ended: {s['stopped']}")
    return exit_code(result)
