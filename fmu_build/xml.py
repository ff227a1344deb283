"""modelDescription.xml and documentation/index.html, generated from the variable table.

Nothing here is kept by hand: every attribute comes from fmu_build.table. The
rules followed (FMI 2.0.4 section 2.2, and what `fmpy validate` checks):

- value reference = row index in the table; ModelStructure indices are 1-based
  positions in ModelVariables (= row index + 1);
- ``initial``: parameters ``exact``; inputs and the independent variable none;
  calculated parameters, outputs and locals ``calculated`` without a start, or
  ``approx`` when the table gives them a start (then it is an initial guess);
- Outputs lists every output; Derivatives every derivative in table order (that
  order is the Model Exchange state vector, the same as model_state_offsets[]);
  InitialUnknowns the outputs, calculated parameters, states and derivatives
  whose ``initial`` is approx or calculated. Outputs and Derivatives carry
  ``dependencies`` (with ``dependenciesKind`` "dependent") where the table knows
  them: a circuit's, from its topology (fmu_build/dependencies.py), the mechanics
  FMU's from its formulation (fmu_build/mechanics.py); so do the InitialUnknowns,
  on the knowns of Initialization Mode (inputs, parameters: initial="exact";
  table_initial_dependencies); elsewhere none is written: "depends on all knowns"
  is what an absent attribute means and is always true;
- ``canInterpolateInputs`` is true exactly when some input has a
  ``derivative_field`` (fmi2SetRealInputDerivatives, order 1, accepted for those
  inputs); ``maxOutputDerivativeOrder`` is 0: no output derivatives are provided.
"""

from __future__ import annotations

import datetime
import html
import xml.etree.ElementTree as ET

from .dependencies import table_dependencies, table_initial_dependencies
from .names import check_file_name, check_text, check_xml_attributes
from .table import UNITS, ModelTable, Variable, check_table

LOG_CATEGORIES = (
    ("logEvents", "Mode changes: initialization, termination, reset, FMU state restore"),
    (
        "logStatusWarning",
        "Warnings (on from instantiation; the layer issues none at present, "
        "declared so importers may switch the standard category)",
    ),
    ("logStatusError", "Every refused call and model failure with its reason (on from instantiation)"),
    ("logStatusFatal", "Out of memory in the importer's allocateMemory (on from instantiation)"),
    ("logAll", "Every FMI function call with the instance's state"),
)

CAPABILITIES = {
    "needsExecutionTool": "false",
    "canBeInstantiatedOnlyOncePerProcess": "false",
    "canNotUseMemoryManagementFunctions": "false",
    "canGetAndSetFMUstate": "true",
    "canSerializeFMUstate": "true",
    "providesDirectionalDerivative": "false",
}
CS_CAPABILITIES = {
    "canHandleVariableCommunicationStepSize": "true",
    "canInterpolateInputs": "false",  # true when the table has interpolable inputs (cs_capabilities)
    "maxOutputDerivativeOrder": "0",
    "canRunAsynchronuously": "false",
}
ME_CAPABILITIES = {"completedIntegratorStepNotNeeded": "true"}


def cs_capabilities(table: ModelTable) -> dict[str, str]:
    """The CoSimulation attributes of a table's FMU."""
    return {**CS_CAPABILITIES, "canInterpolateInputs": "true" if table.interpolable_inputs else "false"}


def initial_of(v: Variable) -> str | None:
    """The FMI ``initial`` attribute for a table row (FMI 2.0.4 table 3)."""
    if v.causality in ("input", "independent"):
        return None
    if v.causality == "parameter" or v.variability == "constant":
        return "exact"
    return "approx" if v.start is not None else "calculated"


def _fmt(x: float) -> str:
    return repr(float(x))


def _start_text(v: Variable) -> str | None:
    if v.start is None or initial_of(v) == "calculated" or v.causality == "independent":
        return None
    if v.type == "Boolean":
        return "true" if v.start else "false"
    if v.type == "Integer":
        return str(int(v.start))
    return _fmt(v.start)


def model_description_xml(
    table: ModelTable, guid: str, source_files: list[str], generation_tool: str = "hydrocosim fmu-build"
) -> str:
    """The modelDescription.xml text. Every attribute from the table passed the one rule of
    fmu_build.names (check_table: names by their grammar, free text as XML can carry it), and
    ElementTree escapes the markup characters of each attribute."""
    check_table(table)
    for name in (guid, generation_tool):
        check_text(name, "modelDescription attribute")
    for name in source_files:
        check_file_name(name, "source file")
    root = ET.Element(
        "fmiModelDescription",
        {
            "fmiVersion": "2.0",
            "modelName": table.name,
            "guid": guid,
            "description": table.description,
            "version": table.version,
            "generationTool": generation_tool,
            "generationDateAndTime": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
            "variableNamingConvention": "structured",
            "numberOfEventIndicators": "0",
        },
    )
    for tag, extra in (("ModelExchange", ME_CAPABILITIES), ("CoSimulation", cs_capabilities(table))):
        provides = {"providesDirectionalDerivative": "true"} if table.directional_derivative else {}
        element = ET.SubElement(root, tag, {"modelIdentifier": table.identifier, **CAPABILITIES, **provides, **extra})
        files = ET.SubElement(element, "SourceFiles")
        for name in source_files:
            ET.SubElement(files, "File", {"name": name})

    _unit_definitions(root, table)

    categories = ET.SubElement(root, "LogCategories")
    for name, description in LOG_CATEGORIES:
        ET.SubElement(categories, "Category", {"name": name, "description": description})

    experiment = table.default_experiment
    if experiment:
        keys = {"start_time": "startTime", "stop_time": "stopTime", "step_size": "stepSize", "tolerance": "tolerance"}
        ET.SubElement(root, "DefaultExperiment", {keys[k]: _fmt(x) for k, x in experiment.items() if k in keys})

    index = {v.name: i + 1 for i, v in enumerate(table.variables)}
    _model_variables(root, table, index)

    _model_structure(root, table, index)

    ET.indent(root, space="  ")
    check_xml_attributes(root, f"{table.path}: modelDescription.xml")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def _unit_definitions(root: ET.Element, table: ModelTable) -> None:
    """UnitDefinitions: every unit the variables use, with its SI base units and display unit."""
    used_units = sorted({v.unit for v in table.variables if v.unit})
    if used_units:
        units = ET.SubElement(root, "UnitDefinitions")
        for name in used_units:
            unit = ET.SubElement(units, "Unit", {"name": name})
            exponents = {k: e for k, e in UNITS[name]["base"].items() if e != 0}
            # FMI BaseUnit exponents are integers; a unit like m3/(s.Pa0.5)
            # is then declared by name only (allowed: BaseUnit is optional).
            if all(float(e).is_integer() for e in exponents.values()):
                ET.SubElement(unit, "BaseUnit", {k: str(int(e)) for k, e in exponents.items()})
            if "display" in UNITS[name]:
                display, factor = UNITS[name]["display"]
                ET.SubElement(unit, "DisplayUnit", {"name": display, "factor": _fmt(factor)})


def _model_variables(root: ET.Element, table: ModelTable, index: dict[str, int]) -> None:
    """ModelVariables: one ScalarVariable per table row, value reference = row number."""
    variables = ET.SubElement(root, "ModelVariables")
    for vr, v in enumerate(table.variables):
        attributes = {
            "name": v.name,
            "valueReference": str(vr),
            "description": v.description,
            "causality": v.causality,
            "variability": v.variability,
        }
        if initial_of(v):
            attributes["initial"] = initial_of(v)
        scalar = ET.SubElement(variables, "ScalarVariable", attributes)
        typed = {}
        if v.type == "Real":
            if v.derivative_of:
                typed["derivative"] = str(index[v.derivative_of])
            if v.unit:
                typed["unit"] = v.unit
                if "display" in UNITS[v.unit]:
                    typed["displayUnit"] = UNITS[v.unit]["display"][0]
            if v.nominal is not None:
                typed["nominal"] = _fmt(v.nominal)
        if v.type in ("Real", "Integer"):
            convert = _fmt if v.type == "Real" else (lambda x: str(int(x)))
            if v.min is not None:
                typed["min"] = convert(v.min)
            if v.max is not None:
                typed["max"] = convert(v.max)
        start = _start_text(v)
        if start is not None:
            typed["start"] = start
        ET.SubElement(scalar, v.type, typed)


def _unknown(table: ModelTable, index: dict[str, int], name: str, deps: dict[str, set[str]] | None) -> dict[str, str]:
    """An Unknown's attributes: its index and, when the table knows them, its dependencies
    (1-based indices of the states and inputs it may depend on, ascending) and their kinds."""
    attributes = {"index": str(index[name])}
    if deps is not None and name in deps:
        knowns = sorted(index[k] for k in deps[name] if k in index)
        attributes["dependencies"] = " ".join(map(str, knowns))
        attributes["dependenciesKind"] = " ".join("dependent" for _ in knowns)
    return attributes


def _model_structure(root: ET.Element, table: ModelTable, index: dict[str, int]) -> None:
    """ModelStructure: outputs, state derivatives and initial unknowns (by 1-based index)."""
    structure = ET.SubElement(root, "ModelStructure")
    deps = table_dependencies(table)
    outputs = [v for v in table.variables if v.causality == "output"]
    if outputs:
        element = ET.SubElement(structure, "Outputs")
        for v in outputs:
            ET.SubElement(element, "Unknown", _unknown(table, index, v.name, deps))
    if table.states:
        element = ET.SubElement(structure, "Derivatives")
        for _, derivative in table.states:
            ET.SubElement(element, "Unknown", _unknown(table, index, derivative.name, deps))
    unknowns = set()
    for v in table.variables:
        if v.causality == "output" and initial_of(v) in ("approx", "calculated"):
            unknowns.add(v.name)
        if v.causality == "calculatedParameter":
            unknowns.add(v.name)
    for state, derivative in table.states:
        for v in (state, derivative):
            if initial_of(v) in ("approx", "calculated"):
                unknowns.add(v.name)
    if unknowns:
        element = ET.SubElement(structure, "InitialUnknowns")
        initial = table_initial_dependencies(table)
        for v in table.variables:  # in ModelVariables order, as the standard requires
            if v.name in unknowns:
                ET.SubElement(element, "Unknown", _unknown(table, index, v.name, initial))


def _value_text(x: float | None, v: Variable) -> str:
    if x is None:
        return ""
    if v.type == "Boolean":
        return "true" if x else "false"
    if v.type == "Integer":
        return str(int(x))
    return f"{x:g}"


def documentation_html(table: ModelTable, guid: str, applied: dict[str, float], preset: str | None) -> str:
    """documentation/index.html: what the FMU is, how it was built, and every variable."""
    e = html.escape
    rows = []
    for vr, v in enumerate(table.variables):
        display = ""
        if v.unit and "display" in UNITS[v.unit]:
            display = f" (shown in {UNITS[v.unit]['display'][0]})"
        rows.append(
            "<tr>"
            + "".join(
                f"<td>{c}</td>"
                for c in (
                    vr,
                    f"<code>{e(v.name)}</code>",
                    e(v.causality),
                    e(v.variability),
                    e(v.type),
                    e((v.unit or "") + display),
                    e(_value_text(v.start, v)),
                    e(_value_text(v.min, v)),
                    e(_value_text(v.max, v)),
                    e(v.description),
                )
            )
            + "</tr>"
        )
    built = (
        "".join(f"<li><code>{e(k)}</code> = {x:g}</li>" for k, x in applied.items()) or "<li>none (table defaults)</li>"
    )
    presets = (
        "".join(
            f"<li><code>{e(name)}</code>: {e(p['description'])} "
            f"({', '.join(f'{e(k)} = {x:g}' for k, x in p['values'].items())})</li>"
            for name, p in table.presets.items()
        )
        or "<li>none</li>"
    )
    states = ", ".join(f"<code>{e(s.name)}</code>" for s, _ in table.states) or "none"
    experiment = ", ".join(f"{e(k)} = {x:g}" for k, x in table.default_experiment.items()) or "none"
    interpolable = ", ".join(f"<code>{e(v.name)}</code>" for v in table.interpolable_inputs)
    interpolation = (
        f"; <code>fmi2SetRealInputDerivatives</code> (order 1) gives {interpolable} a first "
        f"time-derivative, kept until set again, with which it moves over the step"
        if interpolable
        else ""
    )
    return f"""<!DOCTYPE html>
<html lang="en">
<head><meta charset="utf-8"><title>{e(table.name)}</title>
<style>body{{font-family:sans-serif;max-width:80em;margin:2em}} table{{border-collapse:collapse}}
td,th{{border:1px solid #bbb;padding:0.2em 0.5em;text-align:left;vertical-align:top}}</style></head>
<body>
<h1>{e(table.name)} <small>(<code>{e(table.identifier)}</code>)</small></h1>
<p>{e(table.description)}</p>
<p>FMI 2.0 FMU for Co-Simulation and Model Exchange, built by hydrocosim <code>fmu-build</code>.
GUID <code>{e(guid)}</code>. All values are in SI units, pressures absolute; display units are for display only.</p>
<h2>Build</h2>
<p>Preset: {e(preset) if preset else "none"}. Start values changed from the table:</p><ul>{built}</ul>
<p>Presets the table defines:</p><ul>{presets}</ul>
<p>Continuous states (Model Exchange state vector order): {states}. Default experiment: {experiment}.</p>
<p>Co-Simulation: each <code>fmi2DoStep</code> advances the model's own fixed-step integrator with the inputs
given at the start of the step, held over it as each input's description says{interpolation}. Model Exchange: no event indicators. FMU state get/set and serialization are supported;
directional derivatives {"are provided (analytic, <code>fmi2GetDirectionalDerivative</code>)" if table.directional_derivative else "are not"}.</p>
<h2>Variables</h2>
<table>
<tr><th>vr</th><th>name</th><th>causality</th><th>variability</th><th>type</th><th>unit</th><th>start</th>
<th>min</th><th>max</th><th>meaning</th></tr>
{chr(10).join(rows)}
</table>
<h2>Logging</h2>
<ul>{"".join(f"<li><code>{n}</code>: {e(d)}</li>" for n, d in LOG_CATEGORIES)}</ul>
</body>
</html>
"""
