"""The variable table: one TOML file per model, the single source of truth.

From it come the C value-reference table (``model_table.c``), the model's
configuration header (``model_config.h``), modelDescription.xml and the
documentation page; the Python binding reads parameters by name from it too.

Schema (a hand-written model of its own C, e.g. tests/models/mass_spring_damper/; hydraulic
circuits are circuit files instead, fmu_build/circuit.py)::

    [model]
    identifier  = "jib_hydraulics"   # FMI modelIdentifier = binary name, a C identifier
    name        = "jib-hydraulics"   # name on the fmu-build command line
    description = "..."
    header      = "jib_model.h"      # declares the struct type ModelData
    sources     = ["oil.c", ...]     # C files, relative to the table's folder
    [model.default_experiment]       # optional
    start_time = 0.0; stop_time = 10.0; step_size = 1e-3; tolerance = 1e-6

    [[presets]]                      # optional named sets of start values
    name = "oil-1.9"; description = "..."; values = { "oil.airFraction" = 0.019 }

    [[variables]]
    name = "lift.x"                  # FMI name, unique
    field = "in.lift_x"              # member designator inside ModelData
    type = "Real"                    # Real (default) | Integer | Boolean
    causality = "input"              # parameter | calculatedParameter | input | output | local
    variability = "continuous"       # optional, defaults from causality and type
    unit = "m"                       # optional, one of UNITS
    start = 0.1                      # required for parameters and inputs
    min = 0.0; max = 1.0             # optional bounds, enforced by the FMU at set time
    description = "..."
    derivative_of = "lift.pA"        # only on derivative variables: names the state
    nominal = 1e7                    # optional, on states: magnitude for solver tolerances (default 1)
    derivative_field = "in_der.lift_v" # optional, on continuous Real inputs only: the ModelData
                                     # field where fmi2SetRealInputDerivatives (order 1) stores the
                                     # input's first time-derivative for the coming doStep(s); the
                                     # field starts at 0 and is no FMI variable of its own. An FMU
                                     # with at least one such input declares canInterpolateInputs.
"""

from __future__ import annotations

import hashlib
import math
import re
import uuid
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path

from . import schema
from .dependencies import GivenStructure
from .errors import InputError
from .names import (
    VARIABLE_NAME_MAX,
    UnsafeNameError,
    c_string_literal,
    check_file_name,
    check_identifier,
    check_member_designator,
    check_text,
    check_variable_name,
)
from .table_schema import VariableTable

# SI base-unit exponents (kg, m, s, A) and an optional display unit per unit.
# Every unit a table uses must be here so modelDescription can declare it.
UNITS: dict[str, dict] = {
    "Pa": {"base": {"kg": 1, "m": -1, "s": -2}, "display": ("bar", 1e-5)},
    "Pa/s": {"base": {"kg": 1, "m": -1, "s": -3}, "display": ("bar/s", 1e-5)},
    "m": {"base": {"m": 1}, "display": ("mm", 1e3)},
    "m/s": {"base": {"m": 1, "s": -1}},
    "m2": {"base": {"m": 2}},
    "m3": {"base": {"m": 3}, "display": ("l", 1e3)},
    "m3/s": {"base": {"m": 3, "s": -1}, "display": ("l/min", 6e4)},
    "m3/(s.Pa)": {"base": {"kg": -1, "m": 4, "s": 1}},
    "m3/(s.Pa0.5)": {"base": {"kg": -0.5, "m": 3.5, "s": 0}},
    "N": {"base": {"kg": 1, "m": 1, "s": -2}, "display": ("kN", 1e-3)},
    "N/m": {"base": {"kg": 1, "s": -2}},
    "N.s/m": {"base": {"kg": 1, "s": -1}},
    "kg": {"base": {"kg": 1}},
    "kg/m3": {"base": {"kg": 1, "m": -3}},
    "m/s2": {"base": {"m": 1, "s": -2}},
    "s": {"base": {"s": 1}, "display": ("ms", 1e3)},
    "1/s": {"base": {"s": -1}},
    "Hz": {"base": {"s": -1}},
    "V": {"base": {"kg": 1, "m": 2, "s": -3, "A": -1}},
    "V/s": {"base": {"kg": 1, "m": 2, "s": -4, "A": -1}},
    "m3/rev": {"base": {"m": 3}, "display": ("cm3/rev", 1e6)},
    "rad": {"base": {}, "display": ("deg", 57.29577951308232)},
    "rad/s": {"base": {"s": -1}, "display": ("rpm", 9.549296585513721)},
    "rad/s2": {"base": {"s": -2}},
    "N.m": {"base": {"kg": 1, "m": 2, "s": -2}},
    "J": {"base": {"kg": 1, "m": 2, "s": -2}, "display": ("kJ", 1e-3)},
    "N.m.s/rad": {"base": {"kg": 1, "m": 2, "s": -1}},
    "W": {"base": {"kg": 1, "m": 2, "s": -3}, "display": ("kW", 1e-3)},
    "K": {"base": {"K": 1}},
    "m2/s": {"base": {"m": 2, "s": -1}, "display": ("mm2/s", 1e6)},
    "1": {"base": {}},
}

CAUSALITIES = ("parameter", "calculatedParameter", "input", "output", "local", "independent")
VARIABILITIES = ("constant", "fixed", "tunable", "discrete", "continuous")
TYPES = ("Real", "Integer", "Boolean")
_C_ENUM = {
    "Real": "MODEL_REAL",
    "Integer": "MODEL_INTEGER",
    "Boolean": "MODEL_BOOLEAN",
    "parameter": "MODEL_PARAMETER",
    "calculatedParameter": "MODEL_CALCULATED_PARAMETER",
    "input": "MODEL_INPUT",
    "output": "MODEL_OUTPUT",
    "local": "MODEL_LOCAL",
    "independent": "MODEL_INDEPENDENT",
    "constant": "MODEL_CONSTANT",
    "fixed": "MODEL_FIXED",
    "tunable": "MODEL_TUNABLE",
    "discrete": "MODEL_DISCRETE",
    "continuous": "MODEL_CONTINUOUS",
}


class TableError(InputError, ValueError):
    """A variable table, or a value given for one of its variables, is invalid."""


@dataclass(frozen=True)
class Variable:
    name: str
    field: str
    type: str = "Real"
    causality: str = "local"
    variability: str = "continuous"
    unit: str | None = None
    start: float | None = None
    min: float | None = None
    max: float | None = None
    description: str = ""
    derivative_of: str | None = None
    nominal: float | None = None
    derivative_field: str | None = None

    def check_value(self, value: float) -> None:
        """Raise TableError unless value is allowed for this variable."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise TableError(f"{self.name}: expected a number, got {value!r}")
        if not math.isfinite(value):
            raise TableError(f"{self.name}: {value} is not a finite number{self.range_text()}")
        if self.type in ("Integer", "Boolean") and value != int(value):
            raise TableError(f"{self.name}: must be a whole number{self.range_text()}, got {value}")
        if self.type == "Boolean" and value not in (0, 1):
            raise TableError(f"{self.name} = {value:g} is not a Boolean{self.range_text()}")
        if (self.min is not None and value < self.min) or (self.max is not None and value > self.max):
            raise TableError(f"{self.name} = {value:g} is out of range{self.range_text()}")

    def range_text(self) -> str:
        unit = f" {self.unit}" if self.unit and self.unit != "1" else ""
        if self.type == "Boolean":
            return " (allowed: 0 or 1)"
        if self.min is None and self.max is None:
            return ""
        lo = "-inf" if self.min is None else f"{self.min:g}"
        hi = "+inf" if self.max is None else f"{self.max:g}"
        return f" (allowed: {lo} … {hi}{unit})"


@dataclass(frozen=True)
class ModelTable:
    path: Path
    identifier: str
    name: str
    description: str
    header: str
    sources: tuple[str, ...]
    variables: tuple[Variable, ...]
    default_experiment: dict = field(default_factory=dict)
    presets: dict[str, dict] = field(default_factory=dict)
    version: str = "0.1"
    # A circuit (fmu_build.circuit) keeps its C in the library folder, brings generated
    # C files of its own, and sets values that are no FMI variable (hidden).
    source_dir: Path | None = None
    generated: dict = field(default_factory=dict)  # file name -> text
    hidden: tuple = ()  # (ModelData field, value) set with the start values
    # do_step = "default": fmu_build/c/default_step.c integrates the states by RK4 over
    # model_derivatives; ("substeps" | "internal_step", parameter name) sets its sub-steps.
    default_step: tuple | None = None
    # The model implements model_directional_derivative (model.h): the circuits do.
    directional_derivative: bool = False
    # what the ModelStructure dependencies come from: a circuit's topology (dependencies.CircuitStructure),
    # or the dependencies themselves by unknown name (the mechanics FMU); None: every known
    structure: object | None = None

    def __post_init__(self) -> None:
        check_table(self)

    @property
    def folder(self) -> Path:
        """Where the model's C sources live (the table's folder, or the circuit library)."""
        return self.source_dir or self.path.parent

    @cached_property
    def _index_by_name(self) -> dict[str, int]:
        """Value references by name (the first row of a name, as a scan in order finds it)."""
        by_name: dict[str, int] = {}
        for i, v in enumerate(self.variables):
            by_name.setdefault(v.name, i)
        return by_name

    def index(self, name: str) -> int:
        """Value reference (row index) of a variable, with a helpful error."""
        i = self._index_by_name.get(name)
        if i is not None:
            return i
        close = [v.name for v in self.variables if v.name.split(".")[0] == name.split(".")[0]]
        hint = f"; variables of '{name.split('.')[0]}': {', '.join(close)}" if close else ""
        raise TableError(f"unknown variable {name!r} in model {self.name}{hint}")

    def variable(self, name: str) -> Variable:
        return self.variables[self.index(name)]

    @property
    def interpolable_inputs(self) -> list[Variable]:
        """Inputs whose first time-derivative the FMU accepts (table key derivative_field), table order."""
        return [v for v in self.variables if v.derivative_field]

    @property
    def states(self) -> list[tuple[Variable, Variable]]:
        """(state, derivative) pairs in table order of the derivatives."""
        return [(self.variable(d.derivative_of), d) for d in self.variables if d.derivative_of]

    def with_start_values(self, values: dict[str, float]) -> ModelTable:
        """A copy whose parameters (or inputs) get new start values, checked against their ranges."""
        rows = list(self.variables)
        for name, value in values.items():
            i = self.index(name)
            v = rows[i]
            if v.causality not in ("parameter", "input"):
                raise TableError(f"{name} is a {v.causality}; only parameters and inputs have settable start values")
            v.check_value(value)
            rows[i] = replace(v, start=float(value))
        return replace(self, variables=tuple(rows))

    def guid(self, source_texts: dict[str, str] | None = None) -> str:
        """A GUID that changes whenever the interface, a start value or the C code changes."""
        h = hashlib.sha256()
        for v in self.variables:
            h.update(repr(sorted(vars(v).items())).encode())
        for name in sorted(source_texts or {}):
            h.update(name.encode() + b"\0" + source_texts[name].encode())
        for name in sorted(self.generated):
            h.update(name.encode() + b"\0" + self.generated[name].encode())
        h.update(repr(self.hidden).encode())
        return "{" + str(uuid.UUID(bytes=h.digest()[:16], version=4)) + "}"


def _is_real(x: object) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _check_variable(v: Variable) -> None:
    """One row's strings and numbers, as generate_c and the XML writer use them."""
    check_variable_name(v.name, "variable name")
    label = f"variable {v.name}"
    check_member_designator(v.field, f"{label}: field")
    check_text(v.description, f"{label}: description")
    for key, allowed in (("type", TYPES), ("causality", CAUSALITIES), ("variability", VARIABILITIES)):
        if getattr(v, key) not in allowed:
            raise TableError(f"{label}: {key} {getattr(v, key)!r} is not one of {', '.join(allowed)}")
    if v.unit is not None and v.unit not in UNITS:
        raise TableError(f"{label}: unit {v.unit!r} is not one of fmu_build.table.UNITS")
    for key in ("start", "min", "max", "nominal"):
        if getattr(v, key) is not None and not _is_real(getattr(v, key)):
            raise TableError(f"{label}: {key} must be a number, got {getattr(v, key)!r}")
    if v.derivative_of is not None:
        check_variable_name(v.derivative_of, f"{label}: derivative_of")
    if v.derivative_field is not None:
        check_member_designator(v.derivative_field, f"{label}: derivative_field")


def _check_presets(presets: object) -> None:
    """Preset names reach the command line, documentation/index.html and the FMU's file name
    (default_fmu_name), their descriptions the documentation."""
    if not isinstance(presets, dict):
        raise TableError(f"presets must be a dict of name -> {{description, values}}, got {type(presets).__name__}")
    for name, preset in presets.items():
        check_text(name, "preset name", max_length=VARIABLE_NAME_MAX)
        if not name:
            raise TableError("a preset name is empty")
        if not (isinstance(preset, dict) and isinstance(preset.get("values"), dict)):
            raise TableError(f"preset {name!r} must have a values table")
        check_text(preset.get("description", ""), f"preset {name!r}: description")
        for key in preset["values"]:
            check_text(key, f"preset {name!r}: variable name", max_length=VARIABLE_NAME_MAX)


def check_table(table: ModelTable) -> None:
    """Every string of a table that reaches generated C, modelDescription.xml or a file name,
    checked by the one rule of fmu_build.names (whichever loader made the table): an
    UnsafeNameError (exit 2) naming the table's file and the entry."""
    try:
        check_identifier(table.identifier, "modelIdentifier")
        check_text(table.name, "model name")
        check_text(table.description, "model description")
        check_text(table.version, "model version")
        for name in (table.header, *table.sources, *table.generated):
            check_file_name(name, "source file")
        for name, text in table.generated.items():
            if not isinstance(text, str):
                raise TableError(f"generated file {name}: its text must be a string")
        for v in table.variables:
            if not isinstance(v, Variable):
                raise TableError(f"a variable must be a fmu_build.table.Variable, got {type(v).__name__}")
            _check_variable(v)
        for row in table.hidden:
            if not (isinstance(row, tuple) and len(row) == 2 and _is_real(row[1])):
                raise TableError(f"a hidden value must be (ModelData field, number), got {row!r}")
            check_member_designator(row[0], "hidden field")
        for key, value in table.default_experiment.items():
            if not _is_real(value):
                raise TableError(f"default_experiment {key} must be a number, got {value!r}")
        _check_presets(table.presets)
    except UnsafeNameError as e:
        raise UnsafeNameError(f"{table.path}: {e}") from None
    except TableError as e:
        raise TableError(f"{table.path}: {e}") from None


def _default_variability(causality: str, vtype: str) -> str:
    if causality in ("parameter", "calculatedParameter"):
        return "fixed"
    return "continuous" if vtype == "Real" else "discrete"


def load_table(path: str | Path) -> ModelTable:
    """Read and validate a variable table; every error names the file and the entry."""
    path = Path(path).resolve()
    where = str(path)
    # keys, types, finite numbers and names by the schema; below what needs several rows
    data = schema.load(path, VariableTable, TableError, "variable table").model_dump(exclude_unset=True)
    model = data["model"]
    variables = _table_variables(data, where)
    _check_derivatives(variables, where)
    presets = {}
    for p in data.get("presets", []):
        presets[p["name"]] = {"description": p.get("description", ""), "values": dict(p["values"])}
    default_step = _default_step(model, where)
    table = ModelTable(
        path=path,
        identifier=model["identifier"],
        name=model["name"],
        description=model.get("description", ""),
        header=model["header"],
        sources=tuple(model["sources"]),
        variables=tuple(variables),
        default_experiment=dict(model.get("default_experiment", {})),
        presets=presets,
        version=str(model.get("version", "0.1")),
        default_step=default_step,
        structure=_initial_dependencies(data, variables, where),
    )
    _check_references(table, where)
    return table


def _initial_dependencies(data: dict, variables: list[Variable], where: str) -> GivenStructure | None:
    """The rows' initial_dependencies: on an output, calculated parameter or local (a state or a
    derivative), naming inputs, parameters or the independent variable (Initialization Mode's knowns)."""
    by_name = {v.name: v for v in variables}
    initial: dict[str, frozenset[str]] = {}
    for k, row in enumerate(data.get("variables", [])):
        if row.get("initial_dependencies") is None:
            continue
        v = by_name[row["name"]]
        if v.causality not in ("output", "calculatedParameter", "local"):
            schema.fail(
                where,
                f"variables[{k}].initial_dependencies",
                f"a {v.causality} is known at initialization, not an initial unknown",
                "on outputs, calculated parameters and locals",
                error=TableError,
            )
        for name in row["initial_dependencies"]:
            known = by_name.get(name)
            if known is None or known.causality not in ("input", "parameter", "independent"):
                schema.fail(
                    where,
                    f"variables[{k}].initial_dependencies",
                    f"{name!r} is no input, parameter or independent variable of the table",
                    ", ".join(x.name for x in variables if x.causality in ("input", "parameter", "independent")),
                    error=TableError,
                )
        initial[v.name] = frozenset(row["initial_dependencies"])
    return GivenStructure(runtime=None, initial=initial) if initial else None


def _table_variables(data: dict, where: str) -> list[Variable]:
    """The rows of a table as Variables: defaults filled in, each row checked on its own."""
    variables: list[Variable] = []
    seen: set[str] = set()
    for k, row in enumerate(data.get("variables", [])):
        label = f"{where}: variables[{k}]"
        if row["name"] in seen:
            raise TableError(f"{label}.name: {row['name']!r} is a duplicate name; allowed: a name of its own")
        seen.add(row["name"])
        vtype = row.get("type", "Real")
        causality = row.get("causality", "local")
        variability = row.get("variability", _default_variability(causality, vtype))
        if variability == "continuous" and vtype != "Real":
            raise TableError(
                f"{label}.variability: only Real variables may be continuous; allowed: constant, fixed, "
                "tunable, discrete"
            )
        unit = row.get("unit")
        if unit is not None and unit not in UNITS:
            schema.fail(
                where,
                f"variables[{k}].unit",
                f"unit {unit!r} unknown (add it to fmu_build/table.py)",
                ", ".join(sorted(UNITS)),
                error=TableError,
            )
        if causality in ("parameter", "input") and "start" not in row:
            raise TableError(f"{label}.start: a {causality} needs a start value; allowed: a finite number")
        v = Variable(
            name=row["name"],
            field=row["field"],
            type=vtype,
            causality=causality,
            variability=variability,
            unit=unit,
            start=row.get("start"),
            min=row.get("min"),
            max=row.get("max"),
            description=row.get("description", ""),
            derivative_of=row.get("derivative_of"),
            nominal=row.get("nominal"),
            derivative_field=row.get("derivative_field"),
        )
        if v.derivative_field is not None and not (
            v.causality == "input" and v.type == "Real" and v.variability == "continuous"
        ):
            raise TableError(
                f"{label}.derivative_field: derivative_field is only for continuous Real inputs "
                f"(this is a {v.variability} {v.type} {v.causality})"
            )
        if v.start is not None:
            try:
                v.check_value(v.start)
            except TableError as e:
                raise TableError(f"{label}.start: {e}") from None
        variables.append(v)
    return variables


def _check_derivatives(variables: list[Variable], where: str) -> None:
    """derivative_of names a variable of the table; a derivative_field is storage of its own."""
    names = {v.name for v in variables}
    for v in variables:
        if v.derivative_of and v.derivative_of not in names:
            raise TableError(f"{where}: {v.name} is the derivative of unknown variable {v.derivative_of!r}")
    fields = {v.field: v.name for v in variables}
    derivative_owner: dict[str, str] = {}
    for v in variables:
        if not v.derivative_field:
            continue
        # Its own storage: aliasing a variable or another input's derivative would corrupt both.
        if v.derivative_field in fields:
            raise TableError(
                f"{where}: {v.name}: derivative_field {v.derivative_field!r} is the field of "
                f"variable {fields[v.derivative_field]}; it needs a ModelData field of its own"
            )
        if v.derivative_field in derivative_owner:
            raise TableError(
                f"{where}: {v.name}: derivative_field {v.derivative_field!r} is already the "
                f"derivative field of {derivative_owner[v.derivative_field]}"
            )
        derivative_owner[v.derivative_field] = v.name


def _default_step(model: dict, where: str) -> tuple[str, str] | None:
    """do_step = "default": which of substeps / internal_step names the step parameter."""
    default_step = None
    if model.get("do_step", "own") == "default":
        keys = [k for k in ("substeps", "internal_step") if k in model]
        if len(keys) != 1:
            schema.fail(
                where,
                "model.do_step",
                "do_step = \"default\" needs one of 'substeps' or 'internal_step'",
                "substeps = an Integer parameter (RK4 sub-steps per doStep) or "
                "internal_step = a Real parameter (their length in s)",
                error=TableError,
            )
        default_step = (keys[0], model[keys[0]])
    return default_step


def _check_references(table: ModelTable, where: str) -> None:
    """What the table names exists: the default step's parameter, the presets' variables and
    values, the source files next to it."""
    if table.default_step:
        kind, name = table.default_step
        want = "Integer" if kind == "substeps" else "Real"
        v = table.variable(name) if name in {x.name for x in table.variables} else None
        if v is None or v.causality != "parameter" or v.type != want:
            schema.fail(where, f"model.{kind}", f"{name!r} must name a {want} parameter of the table", error=TableError)
    for name, p in table.presets.items():
        try:
            table.with_start_values(p["values"])
        except TableError as e:
            raise TableError(f"{where}: preset {name!r}: {e}") from None
    for src in (table.header, *table.sources):
        if not (table.folder / src).is_file():
            raise TableError(f"{where}: source file {src!r} not found next to the table")


def _c_double(x: float | None, default: str) -> str:
    if x is None:
        return default
    return repr(float(x)) if math.isfinite(x) else default


def _default_step_config(table: ModelTable) -> str:
    if not table.default_step:
        return ""
    kind, name = table.default_step
    macro = "MODEL_SUBSTEPS_VR" if kind == "substeps" else "MODEL_INTERNAL_STEP_VR"
    return f"\n#define MODEL_DEFAULT_DO_STEP 1 /* fmu_build/c/default_step.c */\n#define {macro} {table.index(name)}"


_GUID = re.compile(r"\{[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}\}")


def generate_c(table: ModelTable, guid: str) -> dict[str, str]:
    """The generated C files: model_config.h and model_table.c.

    Identifiers and member designators are checked (check_table), every other string is a
    c_string_literal, and comments hold no text from the table (a comment cannot be escaped)."""
    check_table(table)
    if not (isinstance(guid, str) and _GUID.fullmatch(guid)):
        raise TableError(f"{table.path}: GUID {guid!r} is not of the form ModelTable.guid() gives")
    n_states = len(table.states)
    config = f"""/* Generated by fmu_build. Do not edit. */
#ifndef MODEL_CONFIG_H
#define MODEL_CONFIG_H
#define MODEL_IDENTIFIER {table.identifier}
#define MODEL_IDENTIFIER_STRING {c_string_literal(table.identifier)}
#define MODEL_N_VARIABLES {len(table.variables)}
#define MODEL_N_STATES {n_states}
#define MODEL_N_INPUT_DERIVATIVES {len(table.interpolable_inputs)}{_default_step_config(table)}
#define MODEL_PROVIDES_DIRECTIONAL_DERIVATIVE {int(table.directional_derivative)}
#include {c_string_literal(table.header)}
#endif
"""
    rows = []
    for i, v in enumerate(table.variables):
        start = _c_double(v.start, "0.0")
        rows.append(
            f"    /* vr {i} */ {{{c_string_literal(v.name)}, {_C_ENUM[v.type]}, {_C_ENUM[v.causality]}, "
            f"{_C_ENUM[v.variability]}, offsetof(ModelData, {v.field}), {start}, "
            f"{_c_double(v.min, '-HUGE_VAL')}, {_c_double(v.max, 'HUGE_VAL')}}},"
        )
    vr = {v.name: i for i, v in enumerate(table.variables)}
    states = "\n".join(f"    offsetof(ModelData, {s.field}), /* vr {vr[s.name]} */" for s, _ in table.states)
    derivs = "\n".join(f"    offsetof(ModelData, {d.field}), /* vr {vr[d.name]} */" for _, d in table.states)
    nominals = "\n".join(f"    {_c_double(s.nominal, '1.0')}, /* vr {vr[s.name]} */" for s, _ in table.states)
    state_block = ""
    interpolable = table.interpolable_inputs
    if interpolable:
        entries = "\n".join(
            f"    {{{vr[v.name]}, offsetof(ModelData, {v.derivative_field})}}, /* d(vr {vr[v.name]})/dt */"
            for v in interpolable
        )
        state_block += (
            f"const ModelInputDerivative model_input_derivatives[MODEL_N_INPUT_DERIVATIVES] = {{\n{entries}\n}};\n"
        )
    if n_states:
        state_block += (
            f"const size_t model_state_offsets[MODEL_N_STATES] = {{\n{states}\n}};\n"
            f"const size_t model_derivative_offsets[MODEL_N_STATES] = {{\n{derivs}\n}};\n"
            f"const double model_state_nominals[MODEL_N_STATES] = {{\n{nominals}\n}};\n"
        )
    hidden = "".join(
        f"    m->{fld} = {_c_double(value, '0.0')}; /* fixed by the circuit file, no FMI variable */\n"
        for fld, value in table.hidden
    )
    table_c = f"""/* Generated by fmu_build. Do not edit. */
#include <math.h>
#include <string.h>
#include "model.h"

const char model_guid[] = {c_string_literal(guid)};

const ModelVariable model_variables[MODEL_N_VARIABLES] = {{
{chr(10).join(rows)}
}};

{state_block}
void model_set_start_values(ModelData *m) {{
    memset(m, 0, sizeof *m);
{hidden}    for (unsigned int vr = 0; vr < MODEL_N_VARIABLES; vr++) {{
        *model_value_ptr(m, vr) = model_variables[vr].start;
    }}
}}
"""
    return {"model_config.h": config, "model_table.c": table_c, **table.generated}
