"""FMI 3.0 modelDescription.xml and sources/buildDescription.xml, generated from the variable table.

The same table as the FMI 2.0 description (fmu_build/xml.py), written the FMI 3.0 way:

- value reference = row index in the table; ModelStructure names variables by
  value reference (not by position);
- types: table Real = Float64 (unit, displayUnit, nominal, min, max, start,
  ``derivative`` = the state's value reference), Integer = Int32, Boolean = Boolean;
- exactly one independent variable: the table's, or ``time`` (unit s) at value
  reference = number of table rows when the table has none (fmi3_layer.c serves it);
- ``initial`` as in FMI 2.0 (xml.initial_of); inputs carry a start and no
  ``initial`` (the default, exact);
- ModelStructure: Output (every output), ContinuousStateDerivative (table order of
  the derivatives = the state vector of fmi3GetContinuousStates), InitialUnknown
  (outputs, calculated parameters, states and derivatives whose initial is approx or
  calculated). Output and ContinuousStateDerivative carry ``dependencies`` (value
  references, ``dependenciesKind`` "dependent") where the table knows them (a
  circuit's topology, fmu_build/dependencies.py; the mechanics' formulation), and
  InitialUnknown on the knowns of Initialization Mode (inputs, parameters);
  elsewhere an absent attribute means "depends on every known", which is always true;
- no event indicators, no clocks, no early return, no event mode in Co-Simulation,
  no intermediate update; FMU state get/set and serialization; directional and
  adjoint derivatives exactly when the model's C provides them.
"""

from __future__ import annotations

import datetime
import xml.etree.ElementTree as ET

from .dependencies import table_dependencies, table_initial_dependencies
from .names import check_text
from .table import UNITS, ModelTable, TableError, Variable
from .xml import LOG_CATEGORIES, initial_of

TIME_NAME = "time"
_TYPES = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}


def capabilities(provides_derivatives: bool) -> tuple[dict[str, str], dict[str, str]]:
    """The (ModelExchange, CoSimulation) attributes besides modelIdentifier."""
    flag = "true" if provides_derivatives else "false"
    common = {
        "needsExecutionTool": "false",
        "canBeInstantiatedOnlyOncePerProcess": "false",
        "canGetAndSetFMUState": "true",
        "canSerializeFMUState": "true",
        "providesDirectionalDerivatives": flag,
        "providesAdjointDerivatives": flag,
        "providesPerElementDependencies": "false",
    }
    me = {**common, "needsCompletedIntegratorStep": "false", "providesEvaluateDiscreteStates": "false"}
    cs = {
        **common,
        "canHandleVariableCommunicationStepSize": "true",
        "maxOutputDerivativeOrder": "0",
        "providesIntermediateUpdate": "false",
        "mightReturnEarlyFromDoStep": "false",
        "canReturnEarlyAfterIntermediateUpdate": "false",
        "hasEventMode": "false",
        "providesEvaluateDiscreteStates": "false",
    }
    return me, cs


def time_reference(table: ModelTable) -> int:
    """The value reference of the independent variable (the table's, else the one added)."""
    for vr, v in enumerate(table.variables):
        if v.causality == "independent":
            return vr
    return len(table.variables)


def _fmt(x: float) -> str:
    return repr(float(x))


def _text(value: str, what: str) -> str:
    return check_text(value, what)


def _units(root: ET.Element, table: ModelTable, needs_time: bool) -> None:
    used = {v.unit for v in table.variables if v.unit} | ({"s"} if needs_time else set())
    if not used:
        return
    units = ET.SubElement(root, "UnitDefinitions")
    for name in sorted(used):
        unit = ET.SubElement(units, "Unit", {"name": _text(name, "unit name")})
        exponents = {k: e for k, e in UNITS[name]["base"].items() if e != 0}
        # BaseUnit exponents are integers; a unit like m3/(s.Pa0.5) is declared by name only
        if all(float(e).is_integer() for e in exponents.values()):
            ET.SubElement(unit, "BaseUnit", {k: str(int(e)) for k, e in exponents.items()})
        if "display" in UNITS[name]:
            display, factor = UNITS[name]["display"]
            ET.SubElement(unit, "DisplayUnit", {"name": _text(display, "display unit"), "factor": _fmt(factor)})


def _typed_attributes(v: Variable, vr_of: dict[str, int]) -> dict[str, str]:
    """unit, displayUnit, nominal, min, max, start, derivative of one table row."""
    typed: dict[str, str] = {}
    if v.type == "Real":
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
    if v.start is not None and initial_of(v) != "calculated" and v.causality != "independent":
        typed["start"] = (
            ("true" if v.start else "false")
            if v.type == "Boolean"
            else str(int(v.start))
            if v.type == "Integer"
            else _fmt(v.start)
        )
    if v.derivative_of:
        typed["derivative"] = str(vr_of[v.derivative_of])
    return typed


def _variables(root: ET.Element, table: ModelTable) -> None:
    variables = ET.SubElement(root, "ModelVariables")
    vr_of = {v.name: vr for vr, v in enumerate(table.variables)}
    if time_reference(table) == len(table.variables):
        if TIME_NAME in vr_of:
            raise TableError(
                f"model {table.name}: a variable named {TIME_NAME!r} that is not the independent "
                "variable leaves FMI 3.0 no name for time"
            )
        ET.SubElement(
            variables,
            "Float64",
            {
                "name": TIME_NAME,
                "valueReference": str(len(table.variables)),
                "causality": "independent",
                "variability": "continuous",
                "description": "Simulation time",
                "unit": "s",
            },
        )
    for vr, v in enumerate(table.variables):
        attributes = {
            "name": _text(v.name, "variable name"),
            "valueReference": str(vr),
            "description": _text(v.description, f"description of {v.name}"),
            "causality": v.causality,
            "variability": v.variability,
        }
        if v.causality != "input" and initial_of(v):
            attributes["initial"] = initial_of(v)
        if v.causality == "independent":
            attributes.pop("initial", None)
        ET.SubElement(variables, _TYPES[v.type], {**attributes, **_typed_attributes(v, vr_of)})


def _structure(root: ET.Element, table: ModelTable) -> None:
    structure = ET.SubElement(root, "ModelStructure")
    vr_of = {v.name: vr for vr, v in enumerate(table.variables)}
    runtime, initial = table_dependencies(table), table_initial_dependencies(table)

    def unknown(name: str, deps: dict[str, set[str]] | None) -> dict[str, str]:
        # dependencies: the value references of the knowns it may depend on
        attributes = {"valueReference": str(vr_of[name])}
        if deps is not None and name in deps:
            knowns = sorted(vr_of[k] for k in deps[name] if k in vr_of)
            attributes["dependencies"] = " ".join(map(str, knowns))
            attributes["dependenciesKind"] = " ".join("dependent" for _ in knowns)
        return attributes

    for v in table.variables:
        if v.causality == "output":
            ET.SubElement(structure, "Output", unknown(v.name, runtime))
    for _, derivative in table.states:
        ET.SubElement(structure, "ContinuousStateDerivative", unknown(derivative.name, runtime))
    unknowns = {
        v.name
        for v in table.variables
        if (v.causality == "output" and initial_of(v) in ("approx", "calculated"))
        or v.causality == "calculatedParameter"
    }
    for state, derivative in table.states:
        unknowns |= {v.name for v in (state, derivative) if initial_of(v) in ("approx", "calculated")}
    for v in table.variables:
        if v.name in unknowns:
            ET.SubElement(structure, "InitialUnknown", unknown(v.name, initial))


def model_description_xml3(
    table: ModelTable, token: str, provides_derivatives: bool, generation_tool: str = "hydrocosim fmu-build"
) -> str:
    """modelDescription.xml of the FMI 3.0 FMU of table (Model Exchange and Co-Simulation)."""
    root = ET.Element(
        "fmiModelDescription",
        {
            "fmiVersion": "3.0",
            "modelName": _text(table.name, "model name"),
            "instantiationToken": token,
            "description": _text(table.description, "model description"),
            "version": _text(table.version, "model version"),
            "generationTool": generation_tool,
            "generationDateAndTime": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
            "variableNamingConvention": "structured",
        },
    )
    me, cs = capabilities(provides_derivatives)
    ET.SubElement(root, "ModelExchange", {"modelIdentifier": table.identifier, **me})
    ET.SubElement(root, "CoSimulation", {"modelIdentifier": table.identifier, **cs})
    _units(root, table, time_reference(table) == len(table.variables))
    categories = ET.SubElement(root, "LogCategories")
    for name, description in LOG_CATEGORIES:
        ET.SubElement(categories, "Category", {"name": name, "description": description})
    experiment = table.default_experiment
    if experiment:
        keys = {"start_time": "startTime", "stop_time": "stopTime", "tolerance": "tolerance", "step_size": "stepSize"}
        ET.SubElement(root, "DefaultExperiment", {keys[k]: _fmt(experiment[k]) for k in keys if k in experiment})
    _variables(root, table)
    _structure(root, table)
    ET.indent(root, space="  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def build_description_xml(identifier: str, source_files: list[str]) -> str:
    """sources/buildDescription.xml (FMI 3.0 2.4.10): the C files to compile, C99, sources/ included."""
    root = ET.Element("fmiBuildDescription", {"fmiVersion": "3.0"})
    config = ET.SubElement(
        root,
        "BuildConfiguration",
        {
            "modelIdentifier": identifier,
            "description": "Every file below compiled together into one shared library; it needs only libm",
        },
    )
    files = ET.SubElement(config, "SourceFileSet", {"language": "C99"})
    for name in source_files:
        ET.SubElement(files, "SourceFile", {"name": _text(name, "source file name")})
    ET.SubElement(files, "IncludeDirectory", {"name": "."})
    ET.indent(root, space="  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"
