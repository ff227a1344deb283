"""`fmu-build --mechanics MODEL.toml`: a multibody model file as an FMI 2.0 FMU.

The FMU is the semi-recursive kernel the Python Simulator compiles
(cosim/multibody/kernel.c, copied verbatim into sources/) driven by a generic
model (fmu_build/c/mechanics_model.c) through the ordinary FMI layer
(fmu_build/c/fmi2_layer.c). Everything model-specific is generated here as C
data, no TOML is read in C:

- ``mechanics_arrays.c``: the flat arrays of ``mbs_model`` (``Model.arrays``, the
  ones the Simulator hands the kernel), the ``mbs_settings`` read back from a
  ``Simulator(model)`` (so the FMU steps with exactly the Simulator's settings),
  the kernel's error texts and the binding of ``mbs_data`` to ModelData;
- ``mechanics_data.h``: ModelData, flat doubles with no pointers. The kernel's
  workspace lives in it too (``MechanicsWork``, sized for this model), so an FMU
  state (a memcpy of ModelData) holds every buffer the kernel keeps between calls;
  the ``mbs_model``/``mbs_data`` structs of pointers are built on the stack in each
  call.

Variables (the names are the columns of a co-simulation's results where those
exist; docs/mechanics_fmu.md): per joint coordinate ``<joint>`` and
``<joint>.rate`` (outputs, the states), ``<joint>.torque`` (revolute, N m) or
``<joint>.force`` (prismatic, N) input: the kernel's joint drive, and parameters
``<joint>.initial``/``<joint>.initialRate``; per actuator ``<actuator>.force``
input, ``<actuator>.length``, ``.stroke`` (length - closed length) and
``.strokeRate`` outputs, ``.closedLength``/``.maxStroke``; per load its force
and torque as inputs; ``mechanics.internalStep``, ``mechanics.gravity.x|y|z``,
``mechanics.constraintViolation``.
"""

from __future__ import annotations

import math
import os
import re
import sys
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from .build import LAYER_DIR, StepWarning, build_table_fmu, parse_assignment
from .compile import BuildError
from .dependencies import GivenStructure
from .names import IDENTIFIER_MAX, VARIABLE_NAME_MAX, UnsafeNameError, c_string_literal, check_variable_name
from .table import ModelTable, TableError, Variable

SOURCE = "mechanics_model.c"  # the generic model, in fmu_build/c/
GENERATED_C = "mechanics_arrays.c"
HEADER = "mechanics_data.h"
KERNEL_FILES = ("kernel.h", "kernel.c")
MAX_SUBSTEPS = 100000  # mechanics_model.c refuses a doStep needing more


@dataclass(frozen=True)
class MechanicsBuild:
    """What the generator produced for one model file."""

    table: ModelTable
    model: object  # cosim.multibody.Model


def fmi_name(kind: str, name: str) -> str:
    """The FMI name prefix of a model element: its name when it is a (dotted) identifier,
    else the name as a structured-convention q-name; names a q-name cannot hold are refused
    (fmu_build.names is the grammar)."""
    for candidate in (name, f"'{name}'"):
        try:
            check_variable_name(candidate)
        except UnsafeNameError:
            continue
        if not candidate.startswith("der("):
            return candidate
    raise TableError(
        f"{kind} {name!r}: the name cannot be an FMI variable name (quotes, backslashes, control and "
        f"non-ASCII characters have no place in a structured name, at most {VARIABLE_NAME_MAX} "
        "characters); rename it in the model file"
    )


def load_mechanics(path: str | os.PathLike):
    """(model, simulator) of a model file, refused as the Simulator refuses it: the same one-line
    message (ModelFileError, or the Simulator's ValueError) as a TableError."""
    from cosim.errors import CosimError
    from cosim.machine.limits import check_model_file
    from cosim.multibody import ModelFileError, Simulator, load_model

    try:
        if os.path.lexists(path):  # a missing file gets load_model's message, as the Simulator's user sees it
            check_model_file(path, require_cosim=False)  # the cosim commands' limits on a model file
        model = load_model(path)
        return model, Simulator(model)
    except (ModelFileError, CosimError, ValueError) as e:
        raise TableError(str(e)) from None


def _c_identifier(text: str) -> str:
    """The model's name made an identifier, short enough for the _mechanics suffix; the
    modelIdentifier it gives is checked by the one rule with the table (fmu_build.names)."""
    ident = re.sub(r"[^A-Za-z0-9_]", "_", text)
    ident = ident if re.match(r"[A-Za-z_]", ident) else f"m_{ident}"
    return ident[: IDENTIFIER_MAX - len("_mechanics")]


def _real(x: float) -> str:
    x = float(x)
    if not math.isfinite(x):
        raise BuildError(f"non-finite value {x!r} in the model data")
    return repr(x)


def _variables(model) -> list[Variable]:
    """The variable table, in a fixed order: FMU-wide settings, then per coordinate, per
    actuator, per load. Adding a kind of variable appends it to its group."""
    rows: list[Variable] = []

    def add(**kw):
        rows.append(Variable(**kw))

    _setting_variables(model, add)
    _coordinate_variables(model, add)
    _actuator_variables(model, add)
    _load_variables(model, add)
    _check_unique_names(model, rows)
    return rows


def _setting_variables(model, add: Callable[..., None]) -> None:
    """The FMU-wide settings: the RK4 sub-step, gravity, and the constraint violation."""
    add(
        name="mechanics.internalStep",
        field="internal_step",
        causality="parameter",
        variability="fixed",
        unit="s",
        start=0.0,
        min=0.0,
        description="RK4 sub-step: 0 = one step of the whole communication step h (the master's built-in "
        "mechanics); > 0 = ceil(h / internalStep) equal RK4 steps per doStep, drive forces held "
        f"(at most {MAX_SUBSTEPS})",
    )
    for k, axis in enumerate("xyz"):
        add(
            name=f"mechanics.gravity.{axis}",
            field=f"gravity[{k}]",
            causality="parameter",
            variability="fixed",
            unit="m/s2",
            start=float(model.gravity[k]),
            description=f"Gravity, global {axis} component",
        )
    add(
        name="mechanics.constraintViolation",
        field="constraint_violation",
        causality="output",
        unit="m",
        description="max |Phi| of the cut-joint constraints at the current state (0 for an open tree)",
    )


def _coordinate_variables(model, add: Callable[..., None]) -> None:
    """Per joint coordinate: initial values, drive input, state outputs and their derivatives."""
    coordinates = [j for j in model.joints if j.type != "fixed"]
    for i, j in enumerate(coordinates):
        n = fmi_name("joint", j.name)
        revolute = j.type == "revolute"
        pos, rate, acc = ("rad", "rad/s", "rad/s2") if revolute else ("m", "m/s", "m/s2")
        what = "angle" if revolute else "position"
        add(
            name=f"{n}.initial",
            field=f"z0[{i}]",
            causality="parameter",
            variability="fixed",
            unit=pos,
            start=float(j.initial),
            description=f"Initial {what} of joint {j.name} (model file 'initial')",
        )
        add(
            name=f"{n}.initialRate",
            field=f"zd0[{i}]",
            causality="parameter",
            variability="fixed",
            unit=rate,
            start=float(j.initial_rate),
            description=f"Initial rate of joint {j.name} (model file 'initial_rate')",
        )
        drive = "torque" if revolute else "force"
        add(
            name=f"{n}.{drive}",
            field=f"drive_force[{len(model.actuators) + i}]",
            causality="input",
            unit="N.m" if revolute else "N",
            start=0.0,
            description=f"Joint drive on {j.name}: generalized {drive} on its coordinate, positive drives it "
            "positive, applied to child and parent as an equal and opposite pair; held over a doStep",
        )
        add(
            name=n,
            field=f"z[{i}]",
            causality="output",
            unit=pos,
            description=f"Joint coordinate of {j.name} ({what} from the reference pose; a state)",
        )
        add(
            name=f"{n}.rate",
            field=f"zd[{i}]",
            causality="output",
            unit=rate,
            description=f"Rate of joint {j.name} (a state)",
        )
        add(name=f"der({n})", field=f"dz[{i}]", unit=rate, derivative_of=n, description=f"d({n})/dt = {n}.rate")
        add(
            name=f"der({n}.rate)",
            field=f"dzd[{i}]",
            unit=acc,
            derivative_of=f"{n}.rate",
            description=f"Acceleration of joint {j.name} with the drive forces of the current step",
        )


def _actuator_variables(model, add: Callable[..., None]) -> None:
    """Per actuator: the force input, length and stroke outputs, and its fixed lengths."""
    for k, a in enumerate(model.actuators):
        n = fmi_name("actuator", a.name)
        add(
            name=f"{n}.force",
            field=f"drive_force[{k}]",
            causality="input",
            unit="N",
            start=0.0,
            description=f"Force of actuator {a.name} along its pin-to-pin line, positive pushes the pins apart; "
            "held over a doStep",
        )
        add(
            name=f"{n}.length",
            field=f"act_length[{k}]",
            causality="output",
            unit="m",
            description=f"Pin-to-pin length of actuator {a.name}",
        )
        add(
            name=f"{n}.stroke",
            field=f"act_stroke[{k}]",
            causality="output",
            unit="m",
            description=f"Stroke of actuator {a.name}: {n}.length - {n}.closedLength",
        )
        add(
            name=f"{n}.strokeRate",
            field=f"act_rate[{k}]",
            causality="output",
            unit="m/s",
            description=f"Rate of the stroke (and of the length) of actuator {a.name}",
        )
        add(
            name=f"{n}.closedLength",
            field=f"closed_length[{k}]",
            causality="calculatedParameter",
            variability="fixed",
            unit="m",
            start=float(a.closed_length),
            description=f"Pin-to-pin length of actuator {a.name} at zero stroke (model file 'closed_length')",
        )
        add(
            name=f"{n}.maxStroke",
            field=f"max_stroke[{k}]",
            causality="calculatedParameter",
            variability="fixed",
            unit="m",
            start=float(a.stroke),
            description=f"Stroke length of actuator {a.name} (model file 'stroke')",
        )


def _load_variables(model, add: Callable[..., None]) -> None:
    """Per load: the force and torque inputs, global components."""
    for k, load in enumerate(model.loads):
        n = fmi_name("load", load.name)
        for part, unit, values, offset in (("force", "N", load.force, 0), ("torque", "N.m", load.torque, 3)):
            for c, axis in enumerate("xyz"):
                add(
                    name=f"{n}.{part}.{axis}",
                    field=f"load_value[{6 * k + offset + c}]",
                    causality="input",
                    unit=unit,
                    start=float(values[c]),
                    description=f"Load {load.name} on marker {load.marker}: {part}, global {axis}; held over a doStep",
                )


def _check_unique_names(model, rows: list[Variable]) -> None:
    """Two elements of the model may not give the same FMU variable name."""
    seen: dict[str, int] = {}
    for i, v in enumerate(rows):
        if v.name in seen:
            raise TableError(
                f"{model.source}: two elements give the FMU variable {v.name!r} ("
                f"{rows[seen[v.name]].description!r} and {v.description!r}); rename one in the "
                "model file"
            )
        seen[v.name] = i


def _array(ctype: str, name: str, values) -> str:
    items = [str(int(x)) for x in values] if ctype == "int" else [_real(x) for x in values]
    body = ",\n    ".join(", ".join(items[i : i + 6]) for i in range(0, len(items), 6))
    return f"static const {ctype} {name}[{len(items)}] = {{\n    {body}\n}};\n"


def _generate(model, sim) -> dict[str, str]:
    """mechanics_data.h and mechanics_arrays.c for one model (module text)."""
    ints, binds, work = _kernel_buffers(model, sim)
    header = _data_header(model, ints, work)
    parts, fields, settings, errors = _kernel_constants(model, sim)
    unbinds = "\n".join(f"    m->work.{k} = (double)d->{k};" for k in ints)
    rebinds = "\n".join(f"    d->{k} = (int)m->work.{k};" for k in ints)
    arrays = f"""/* Generated by fmu_build.mechanics. Do not edit.
 * The constant data of mbs_model (cosim/multibody Model.arrays) and the settings of
 * Simulator(model). */
#include "model.h"
#include "mechanics_model.h"

{"".join(parts)}
const mbs_model mechanics_kernel_model = {{
{chr(10).join(fields)}
}};

const mbs_settings mechanics_kernel_settings = {{
{chr(10).join(settings)}
}};

/* cosim.multibody.simulator's texts of the kernel's return codes 1 ... */
const char *const mechanics_kernel_errors[] = {{
{chr(10).join(errors)}
}};
const int mechanics_kernel_n_errors = {len(errors)};

void mechanics_bind(ModelData *m, mbs_data *d) {{
{chr(10).join(binds)}
{rebinds}
}}

void mechanics_unbind(ModelData *m, const mbs_data *d) {{
{unbinds}
}}
"""
    return {HEADER: header, GENERATED_C: arrays}


def _kernel_buffers(model, sim) -> tuple[list[str], list[str], dict[str, int]]:
    """The kernel data's int fields, its pointer bindings into ModelData, and the workspace
    buffers with their sizes (as the Simulator sizes them: its own allocation is the reference)."""
    ffi = sim._ffi
    nd1 = max(model.n_dof, 1)
    # workspace buffers, sized as the Simulator sizes them (its own allocation is the reference)
    work = {"t": 1, "zdd": nd1, "lambda": int(sim._lambda.size), **{k: int(v.size) for k, v in sim._ws.items()}}
    in_model = {"z": "z", "zd": "zd", "actuator_force": "drive_force"}  # kernel pointer -> ModelData field
    # the co-simulation master's drive dampers (kernel.h): none in a mechanics FMU, whose drives take forces only
    unused = {"drive_damping", "drive_rate_ref"}
    ints = []
    binds = []
    for name, f in ffi.typeof("mbs_data").fields:
        if f.type.cname == "int":
            ints.append(name)
        elif name in unused:
            binds.append(f"    d->{name} = (double *)0;")
        elif name in in_model:
            binds.append(f"    d->{name} = m->{in_model[name]};")
        elif name in work:
            binds.append(f"    d->{name} = m->work.{name};")
        else:
            raise BuildError(
                f"kernel.h: mbs_data.{name} has no buffer in the mechanics FMU generator "
                "(fmu_build/mechanics.py); teach it the buffer's size"
            )
    return ints, binds, work


def _data_header(model, ints: list[str], work: dict[str, int]) -> str:
    """mechanics_data.h: the sizes and the ModelData struct of one instance."""
    nd, na, nl = model.n_dof, len(model.actuators), len(model.loads)
    nd1, nf1, na1, nl1 = max(nd, 1), max(na + nd, 1), max(na, 1), max(nl, 1)
    work_fields = "\n".join(f"    double {k}[{n}];" for k, n in work.items())
    int_fields = "\n".join(f"    double {k};   /* the kernel's int, kept as a double */" for k in ints)
    return f"""/* Generated by fmu_build.mechanics. Do not edit. */
#ifndef MECHANICS_DATA_H
#define MECHANICS_DATA_H

#define MECH_N_DOF {nd}
#define MECH_N_ACTUATORS {na}
#define MECH_N_CUT_ROWS {model.n_cut_rows}
#define MECH_MAX_SUBSTEPS {MAX_SUBSTEPS}

/* The kernel's workspace (mbs_data's buffers, kernel.h): scratch and what the kernel keeps
 * between calls, inside ModelData so that an FMU state holds all of it. No FMI variable. */
typedef struct {{
{work_fields}
{int_fields}
}} MechanicsWork;

/* One instance (model.h): flat doubles, no pointers. Arrays hold at least one entry. */
typedef struct {{
    double internal_step;                 /* parameter, s: 0 = one RK4 step per doStep */
    double gravity[3];                    /* parameter, m/s2 */
    double z0[{nd1}], zd0[{nd1}];               /* parameters: initial coordinates and rates */
    double closed_length[{na1}], max_stroke[{na1}]; /* calculated parameters, m */
    double drive_force[{nf1}];             /* inputs: the kernel's drives (actuators, then joints) */
    double load_value[{6 * nl1}];            /* inputs: [force, torque] per load, the kernel's layout */
    double z[{nd1}], zd[{nd1}];                 /* states */
    double dz[{nd1}], dzd[{nd1}];               /* their derivatives */
    double act_length[{na1}], act_stroke[{na1}], act_rate[{na1}]; /* outputs */
    double constraint_violation;          /* output, m */
    MechanicsWork work;
}} ModelData;

#endif
"""


def _kernel_constants(model, sim) -> tuple[list[str], list[str], list[str], list[str]]:
    """C text of the kernel model's constant arrays and fields, its settings and its error texts."""
    from cosim.multibody.simulator import KERNEL_ERRORS

    ffi = sim._ffi
    c_model = sim._c_model
    parts = []
    fields = []
    for name, f in ffi.typeof("mbs_model").fields:
        cname = f.type.cname
        if cname == "int":
            fields.append(f"    .{name} = {int(getattr(c_model, name))},")
        elif cname in ("int *", "double *"):
            if name not in model.arrays:
                raise BuildError(
                    f"kernel.h: mbs_model.{name} is not among the model file's arrays "
                    "(cosim/multibody/model.py _flatten)"
                )
            parts.append(_array(cname[:-2], f"mech_{name}", model.arrays[name]))
            fields.append(f"    .{name} = mech_{name},")
        elif cname == "double[3]":
            fields.append(f"    .{name} = {{{', '.join(_real(x) for x in getattr(c_model, name))}}},")
        else:
            raise BuildError(f"kernel.h: mbs_model.{name} has type {cname}, unknown to fmu_build/mechanics.py")
    settings = []
    c_settings = sim._c_settings
    for name, f in ffi.typeof("mbs_settings").fields:
        value = getattr(c_settings, name)
        settings.append(f"    .{name} = {int(value) if f.type.cname == 'int' else _real(value)},")
    texts = [KERNEL_ERRORS.get(code, f"kernel error {code}") for code in range(1, max(KERNEL_ERRORS) + 1)]
    errors = [f"    {c_string_literal(t)}," for t in texts]
    return parts, fields, settings, errors


def mechanics_table(path: str | os.PathLike, identifier: str | None = None) -> MechanicsBuild:
    """The variable table (with its generated C) of the FMU of a multibody model file."""
    from cosim.multibody import KERNEL_DIR

    path = Path(path)
    model, sim = load_mechanics(path)
    identifier = identifier or f"{_c_identifier(model.name)}_mechanics"
    generated = _generate(model, sim)
    for name in KERNEL_FILES:  # the Simulator's own kernel source, verbatim
        generated[name] = (KERNEL_DIR / name).read_text()
    closure = (
        f" and {model.n_cut_rows} cut-joint constraint rows (penalty, augmented Lagrangian, "
        "projections after each RK4 step)"
        if model.n_cut_rows
        else ""
    )
    experiment = {"start_time": 0.0, "stop_time": 10.0, "step_size": 1e-3}
    macro = model.extra.get("cosim", {}).get("macro_step") if isinstance(model.extra.get("cosim"), dict) else None
    if isinstance(macro, (int, float)) and not isinstance(macro, bool) and math.isfinite(macro) and macro > 0:
        experiment["step_size"] = float(macro)
    table = ModelTable(
        path=path.resolve(),
        identifier=identifier,
        name=f"{model.name}-mechanics",
        description=(
            f"Multibody mechanics of {model.name} ({model.description or 'model file ' + path.name}): "
            f"{len(model.bodies)} bodies, {model.n_dof} joint coordinates{closure}; "
            "classical RK4 of cosim/multibody/kernel.c in doStep"
        ),
        header=HEADER,
        sources=(SOURCE, "kernel.c", GENERATED_C),
        variables=tuple(_variables(model)),
        default_experiment=experiment,
        source_dir=LAYER_DIR,
        generated=generated,
        structure=_dependencies(model),
    )
    return MechanicsBuild(table=table, model=model)


def _dependencies(model) -> GivenStructure:
    """The ModelStructure dependencies of the variables _variables makes, from the formulation:
    a coordinate's derivative is its rate; the accelerations depend on every coordinate, rate and
    force (the mass matrix couples them); the actuators' lengths and strokes and the constraint
    violation are kinematics of the coordinates, the stroke rates of the coordinates and rates."""
    coordinates = [fmi_name("joint", j.name) for j in model.joints if j.type != "fixed"]
    positions = frozenset(coordinates)
    rates = frozenset(f"{n}.rate" for n in coordinates)
    inputs = {
        f"{fmi_name('joint', j.name)}.{'torque' if j.type == 'revolute' else 'force'}"
        for j in model.joints
        if j.type != "fixed"
    }
    inputs |= {f"{fmi_name('actuator', a.name)}.force" for a in model.actuators}
    inputs |= {
        f"{fmi_name('load', load.name)}.{part}.{axis}"
        for load in model.loads
        for part in ("force", "torque")
        for axis in "xyz"
    }
    deps: dict[str, frozenset[str]] = {"mechanics.constraintViolation": positions}
    for n in coordinates:
        deps[n] = frozenset({n})
        deps[f"{n}.rate"] = frozenset({f"{n}.rate"})
        deps[f"der({n})"] = frozenset({f"{n}.rate"})
        deps[f"der({n}.rate)"] = positions | rates | inputs
    for a in model.actuators:
        n = fmi_name("actuator", a.name)
        deps[f"{n}.length"] = deps[f"{n}.stroke"] = positions
        deps[f"{n}.strokeRate"] = positions | rates
    return GivenStructure(runtime=deps, initial=_initial_dependencies(model, deps, coordinates))


def _initial_dependencies(model, deps: dict[str, frozenset[str]], coordinates: list[str]) -> dict[str, frozenset[str]]:
    """The initial unknowns' knowns: model_initialize starts each coordinate at ``.initial`` and
    its rate at ``.initialRate`` (fmu_build/c/mechanics_model.c, no projection there), so each
    run-time dependency on a state becomes one on that parameter; the accelerations read gravity
    too; the calculated parameters (closed length, maximum stroke) are the model file's numbers."""
    start = {n: f"{n}.initial" for n in coordinates} | {f"{n}.rate": f"{n}.initialRate" for n in coordinates}
    gravity = frozenset(f"mechanics.gravity.{axis}" for axis in "xyz")
    initial = {name: frozenset(start.get(k, k) for k in knowns) for name, knowns in deps.items()}
    for n in coordinates:
        initial[f"der({n}.rate)"] |= gravity
    for a in model.actuators:
        n = fmi_name("actuator", a.name)
        initial[f"{n}.closedLength"] = initial[f"{n}.maxStroke"] = frozenset()
    return initial


def build_mechanics_fmu(
    path: str | os.PathLike,
    output_dir: str | os.PathLike,
    values: dict[str, float] | None = None,
    fmu_name: str | None = None,
    fmi_version: int = 2,
) -> Path:
    """Build the FMU of a multibody model file into output_dir and return its path.

    values: start values by variable name (e.g. ``{"lift_joint.initial": 0.1}``), checked
    against their ranges. TableError for a model file the Simulator refuses (its message)
    or a bad value, BuildError when compiling fails; either way nothing is written.
    fmi_version: 2 (default) or 3."""
    return build_table_fmu(mechanics_table(path).table, output_dir, values, None, fmu_name, fmi_version)


def build_from_cli(args) -> int:
    """`fmu-build --mechanics MODEL.toml [-o DIR] [--set NAME=VALUE] [--name FILE.fmu]`
    (fmu_build.cli hands its parsed arguments here; it maps TableError to exit 2 and
    BuildError to exit 1)."""

    if args.model:
        raise TableError(
            f"--mechanics {args.mechanics}: give either a MODEL to build or --mechanics, not both "
            f"(got MODEL {args.model!r})"
        )
    if args.oil or args.preset:
        raise TableError("--mechanics: a mechanics FMU has no presets (--oil, --preset); use --set")
    table = mechanics_table(args.mechanics).table
    values = dict(parse_assignment(text, table) for text in args.assignments)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", StepWarning)
        path = build_table_fmu(table, args.output, values, None, args.name, getattr(args, "fmi_version", 2))
    for warning in caught:
        print(f"fmu-build: warning: {warning.message}", file=sys.stderr)
    from fmpy import read_model_description

    print(f"{path}  (GUID {read_model_description(str(path), validate=False).guid})")
    return 0
