"""The circuit-file reference (docs/circuits.md), generated from the component library.

``fmu-build --reference`` prints it; ``fmu-build --reference -o docs/circuits.md`` writes
it. Everything per component type (summary, ports, equations, parameters with unit,
default and range, states, inputs, outputs) comes from hydraulics_c/components/<type>.toml
and the circuit-wide parameters from hydraulics_c/circuit_globals.toml, both through
fmu_build.circuit.load_library(); the schema's keys come from fmu_build.circuit's own key
sets, and a key there without a description here is an error, so the reference cannot
silently fall behind the compiler (tests/test_circuit_docs.py regenerates it).
"""

from __future__ import annotations

from pathlib import Path

from . import circuit, circuit_lines, circuit_schema
from .circuit import ComponentType, Quantity, load_library

DOC_PATH = "docs/circuits.md"

# ---------------------------------------------------------------- the schema's words
TOP_TABLES = {
    "circuit": ("table", "yes", "name, identifier and description of the circuit and its FMU"),
    "oil": ("table", "no", "oil parameters (bulk-modulus model, air, density, cavitation floor)"),
    "hose": ("table", "no", "hose-wall compliance"),
    "orifice": ("table", "no", "the laminar blend of every orifice law"),
    "tank": ("table", "no", "the tank pressure"),
    "solver": ("table", "no", "the co-simulation RK4 sub-step: its cap and its stability safety"),
    "nodes": ("array of tables", "yes, at least one", "hydraulic volumes (lines, galleries, chambers)"),
    "components": (
        "array of tables",
        "yes, at least one",
        "components of the library, their ports connected to nodes or `tank`, and their values",
    ),
    "interface": ("array of tables", "no", "public names, descriptions and narrower ranges of variables"),
    "constraints": ("array of tables", "no", "inequalities between parameters checked at initialization"),
    "presets": ("array of tables", "no", "named sets of start values (`fmu-build --preset`)"),
}

CIRCUIT_KEYS = {
    "name": (
        "string",
        "required",
        "the model name: `fmu-build NAME`, `fmu-build --list NAME`, "
        '`[cosim] fmu = "NAME"` (a circuit file in models/ is registered under it); '
        "the FMU's modelName",
    ),
    "identifier": ("string, a C identifier", "required", "the FMI modelIdentifier: binary name, `<identifier>.fmu`"),
    "description": ("string", '`""`', "the FMU's description"),
    "version": ("string", '`"0.1"`', "the FMU's version"),
    "expose": (
        '`"all"` or `"listed"`',
        '`"all"`',
        "`all`: every variable under its default public name (renamed by `[[interface]]` where "
        "listed); `listed`: only the `[[interface]]` entries in their order, then any state they "
        "leave out (states are always variables); the rest are hidden, at their start values",
    ),
    "interpolate_inputs": (
        "boolean",
        "`true`",
        "continuous inputs take a first time-derivative "
        "from `fmi2SetRealInputDerivatives` (the FMU declares canInterpolateInputs); "
        "`false`: inputs are held over a step",
    ),
    "default_experiment": (
        "table",
        "none",
        "the FMU's DefaultExperiment: `start_time`, `stop_time`, `step_size`, `tolerance`",
    ),
}

NODE_KEYS = {
    "name": (
        "identifier",
        "required",
        "the node's name, unique among nodes and components; not `tank` "
        "(a port connected to `tank` sees the constant `tank.p`)",
    ),
    "V": (
        "number [m3], 0 … 1",
        "required",
        "line (hose, gallery) volume; 0 for a chamber whose cylinder "
        "gives the volume. Chamber and accumulator volumes are added by the components",
    ),
    "method": (
        '`"lumped"` or `"singular_perturbation"` (or 0 / 1)',
        '`"lumped"`',
        "how the pressure is found (see [Nodes](#nodes-lumped-and-singular-perturbation)); "
        "a runtime parameter `<node>.method` of the FMU",
    ),
    "p0": (
        "number [Pa abs], 1 … 1e9",
        "omitted",
        "initial pressure; omitted, the node starts at its flow "
        "balance with the others (in either method). At least `oil.cavitationPressure`",
    ),
    "hose": (
        "boolean",
        "`true`",
        "the line volume is a hose: `hose.compliant` adds the wall's compliance "
        "to that share; `false` for a gallery in a valve block or a steel line",
    ),
    "description": ("string", '`""`', "a note for the reader of the file (not written into the FMU)"),
}

COMPONENT_KEYS = {
    "name": (
        "identifier",
        "required",
        "the component's name, unique among nodes and components; the prefix of its variables' default names",
    ),
    "type": ("string", "required", "a component type of the library ([Component types](#component-types))"),
    "ports": (
        "inline table port -> node",
        "required",
        "every port of the type connected to a node's "
        'name or `tank`, e.g. `ports = { A = "lift_A", B = "tank" }`; no port may be left open',
    ),
    "description": ("string", '`""`', "a note for the reader of the file (not written into the FMU)"),
}

INTERFACE_KEYS = {
    "variable": (
        "string",
        "required",
        "the variable's internal name: `<component>.<variable>`, "
        "`<node>.<variable>`, `<group>.<name>` of a circuit-wide parameter, or `der(<state>)` "
        "to place a derivative's row",
    ),
    "name": ("string", "the internal name", "its public (FMI) name"),
    "description": ("string", "the library's", "replaces the library's description (and the value's source)"),
    "min": ("number", "the library's", "a narrower lower bound (parameters and inputs; within the library's range)"),
    "max": ("number", "the library's", "a narrower upper bound (parameters and inputs; within the library's range)"),
}

CONSTRAINT_KEYS = {
    "left": ("string", "required", "a component or node parameter by internal name (`relief.crackingPressure`)"),
    "op": ('`">="` or `">"`', "required", "the relation left OP right"),
    "right": ("string", "required", "a component or node parameter by internal name (`pump.p`)"),
    "reason": ("string", '`""`', "the reason printed when initialization refuses values that break it"),
}

PRESET_KEYS = {
    "name": (
        "string",
        "required",
        "`fmu-build MODEL --preset NAME` (a preset `oil-X` is also `--oil X`); "
        "`[cosim] presets` / `default_preset`; the FMU file becomes `<identifier>_<name>.fmu`",
    ),
    "description": ("string", '`""`', "shown by `fmu-build --list MODEL`"),
    "values": (
        "inline table",
        "required",
        "start values by **public** name, e.g. "
        '`values = { "oil.airFraction" = 0.0345 }`; each checked against its range',
    ),
}

NODE_VARIABLES = (
    (
        "p",
        "Pa",
        "output (a state)",
        "pressure, absolute; the state of a lumped node, the flow-balance "
        "root of an algebraic one; `der(<node>.p)` is its derivative",
    ),
    ("V", "m3", "parameter", "line volume, from `V`"),
    ("method", "", "parameter (Integer)", "0 lumped, 1 singular perturbation, from `method`"),
    ("p0", "Pa", "parameter", "initial pressure, from `p0` (only when given)"),
)

TRAITS = (
    ("check", "its parameters and start inputs are checked together at initialization (a refusal names the variables)"),
    ("source_pressure", "imposes a pressure: anchors an algebraic node group and bounds its bracket"),
    ("flow_source", "its flow does not fall with pressure (a pump): pair it with a relief valve"),
    ("storage", "stores oil (adds compliance to its node): its node must be lumped"),
    (
        "switches",
        "its law switches over narrow bands of its pressures: the FMU's RK4 sub-steps locate each band's edges as "
        "events and cross the band in short steps (theory: switching laws as events)",
    ),
    (
        "fixed_flow",
        "its flows follow its motion or speed, not the pressures: it does not anchor an algebraic node group",
    ),
)


# ---------------------------------------------------------------- formatting
def number(value) -> str:
    """Shortest %g text that reads back as the same float, exponent without '+' and zeros."""
    if value is None:
        return ""
    v = float(value)
    if v == int(v) and abs(v) < 1e4:
        return str(int(v))
    style = "e" if abs(v) >= 1e4 or abs(v) < 1e-3 else "g"
    for digits in range(0 if style == "e" else 1, 18):
        text = f"{v:.{digits}{style}}"
        if float(text) == v:
            break
    if "e" in text:
        mantissa, exponent = text.split("e")
        text = f"{mantissa}e{int(exponent)}"
    return text


def cell(text) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def code(text) -> str:
    return f"`{text}`" if text else ""


def unit_of(q: Quantity) -> str:
    if q.type == "Boolean":
        return "boolean"
    if q.type == "Integer":
        return "integer"
    return code(q.unit) if q.unit else ""


def range_of(q: Quantity) -> str:
    if q.type == "Boolean":
        return "0 or 1"
    if q.min is not None and q.max is not None:
        return f"{number(q.min)} … {number(q.max)}"
    if q.min is not None:
        return f"≥ {number(q.min)}"
    if q.max is not None:
        return f"≤ {number(q.max)}"
    return "any finite"


def default_of(q: Quantity) -> str:
    text = number(q.default)
    if q.choices and q.default is not None:
        text += f' (`"{q.choices[int(q.default)]}"`)'
    return text


def description_of(q: Quantity) -> str:
    text = q.description
    if q.choices:
        names = ", ".join(f'{i} `"{c}"`' for i, c in enumerate(q.choices))
        text += f". Given by number or name: {names}"
    return cell(text)


def table(head: tuple[str, ...], rows: list[tuple]) -> list[str]:
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(cell(c) if not isinstance(c, str) else c for c in row) + " |" for row in rows]
    return lines + [""]


def key_table(keys: dict[str, tuple[str, str, str]], known: set[str] | None, where: str) -> list[str]:
    if known is not None and set(keys) != set(known):
        missing, extra = sorted(set(known) - set(keys)), sorted(set(keys) - set(known))
        raise RuntimeError(
            f"fmu_build.circuit_docs: {where} keys out of step with fmu_build.circuit "
            f"(undocumented: {missing}, no longer accepted: {extra})"
        )
    return table(
        ("key", "type", "default", "meaning"), [(f"`{k}`", cell(t), cell(d), cell(m)) for k, (t, d, m) in keys.items()]
    )


# ---------------------------------------------------------------- the document
def _schema_intro() -> list[str]:
    """What a circuit file is, and its top-level tables."""
    out = [
        "## The circuit file",
        "",
        "A circuit file is one TOML file: a netlist of nodes (hydraulic volumes) and components "
        "of the library whose ports connect to the nodes or to `tank`, with the values of their "
        "parameters and the start values of their inputs. It is the single source of truth of a "
        "hydraulic model: `fmu-build CIRCUIT.toml -o DIR` (or `fmu-build NAME` for a file in "
        "`models/`) compiles it into static C tables that one runtime (`hydraulics_c/circuit.c`) "
        "walks; no equation is generated. Every key is checked: an unknown or misspelt key, "
        "port, node, type or parameter is refused with a message naming the file, the node or "
        'component and the key (with "did you mean"), and every value is checked against its '
        "range. Examples: `models/jib_hydraulics.toml` (keeps a fixed public interface with "
        "`[[interface]]`), `models/excavator_hydraulics.toml` (every variable under its default "
        "name; a walk-through in [tutorial_own_circuit.md](tutorial_own_circuit.md)).",
        "",
        "### Top-level tables",
        "",
    ]
    if set(TOP_TABLES) != set(circuit.TOP_KEYS):
        raise RuntimeError("fmu_build.circuit_docs: top-level tables out of step with fmu_build.circuit.TOP_KEYS")
    out += table(
        ("table", "kind", "required", "what"),
        [
            (f"`[{k}]`" if kind == "table" else f"`[[{k}]]`", kind, req, what)
            for k, (kind, req, what) in TOP_TABLES.items()
        ],
    )
    return out


def _schema_circuit() -> list[str]:
    """The `[circuit]` table's keys and an example."""
    out = ["### `[circuit]`", ""]
    out += key_table(CIRCUIT_KEYS, circuit.CIRCUIT_KEYS, "[circuit]")
    out += [
        "```toml",
        "[circuit]",
        'name = "my-circuit"',
        'identifier = "my_circuit"',
        'description = "..."',
        'version = "0.1"',
        "",
        "[circuit.default_experiment]",
        "start_time = 0.0",
        "stop_time = 10.0",
        "step_size = 1e-3",
        "tolerance = 1e-6",
        "```",
        "",
    ]
    return out


def _schema_globals(globals_: tuple[Quantity, ...]) -> list[str]:
    """The circuit-wide parameters, one table per group."""
    out = [
        "### Circuit-wide parameters: " + ", ".join(f"`[{g}]`" for g in circuit.GLOBAL_GROUPS),
        "",
        "Tables of these names set the circuit-wide parameters (`hydraulics_c/circuit_globals.toml`), "
        "e.g. `[oil] airFraction = 0.019`, `[tank] p = 1e5`. Each is an FMU parameter named "
        "`<table>.<key>` (`oil.airFraction`); a key left out keeps its default. A value may be "
        "given with its source (below).",
        "",
    ]
    by_group: dict[str, list[Quantity]] = {}
    for q in globals_:
        by_group.setdefault(q.name.split(".", 1)[0], []).append(q)
    for group in circuit.GLOBAL_GROUPS:
        out += [f"`[{group}]`", ""]
        out += table(
            ("key", "FMU name", "unit", "default", "range", "description"),
            [
                (
                    f"`{q.name.split('.', 1)[1]}`",
                    f"`{q.name}`",
                    unit_of(q),
                    default_of(q),
                    range_of(q),
                    description_of(q),
                )
                for q in by_group.get(group, [])
            ],
        )
    return out


def _schema_nodes() -> list[str]:
    """The `[[nodes]]` keys and an example."""
    out = [
        "### `[[nodes]]`",
        "",
        "One entry per hydraulic volume: a line (hose), a valve-block gallery, or the line to a "
        "cylinder chamber (the cylinder adds the chamber's volume). "
        f"At most {circuit_schema.MAX_NODES} nodes.",
        "",
    ]
    out += key_table(NODE_KEYS, circuit.NODE_KEYS, "[[nodes]]")
    out += [
        "```toml",
        "[[nodes]]",
        'name = "supply"',
        "V = 1e-6",
        'method = "singular_perturbation"   # a small gallery: its flow balance, no ODE',
        "hose = false",
        "",
        "[[nodes]]",
        'name = "lift_A"',
        'V = { value = 1.2e-4, source = "assumption: 1.5 m of 10 mm bore hose" }',
        "p0 = 40e5",
        "```",
        "",
    ]
    return out


def _schema_components() -> list[str]:
    """The `[[components]]` keys (and the values they take by name) and an example."""
    out = [
        "### `[[components]]`",
        "",
        "One entry per component: its `name`, its `type`, its `ports` and, by name, the values of "
        "its parameters and the start values of its inputs (anything left out keeps the "
        "library's default). States and outputs take no value. "
        f"At most {circuit_schema.MAX_COMPONENTS} components.",
        "",
    ]
    out += key_table(COMPONENT_KEYS, circuit.COMPONENT_KEYS, "[[components]]")[:-1]
    out += [
        "| `<parameter>` | number | the library's | the value of a parameter of the type "
        "(its table under [Component types](#component-types)) |",
        "| `<input>` | number | the library's start | the start value of an input of the type |",
        "| `<name>` | list | the library's | the values of the type's numbered parameters `<name>1` … "
        "`<name>n`, all n of them in order (a table's breakpoints: `strokePA = [0.1, 0.3, 0.6, 0.9]`); "
        "the variables stay the numbered ones |",
        "",
        "```toml",
        "[[components]]",
        'name = "lift_valve"',
        'type = "valve43"',
        'ports = { P = "supply", A = "lift_A", B = "lift_B", T = "tank" }',
        "flowCoefficient = 3.984e-8",
        'timeConstant = { value = 0.1, source = "seed 001 Table II" }',
        "```",
        "",
    ]
    return out


def _schema_lines() -> list[str]:
    """A component of type `line`: the segments and nodes it stands for."""
    keys = circuit_lines.LINE_KEYS
    out = [
        '### Lines: `type = "line"`',
        "",
        "A `[[components]]` entry of type `line` is a hydraulic line of N lumped segments: the "
        f"compiler replaces it by N [`{circuit_lines.SEGMENT_TYPE}`](#{circuit_lines.SEGMENT_TYPE}) "
        "components `<name>_1` … `<name>_N` in series from port `A` to port `B` (each of length "
        "`length`/N, with the line's "
        + ", ".join(f"`{k}`" for k in circuit_lines.SEGMENT_KEYS)
        + ") and the N − 1 nodes `<name>_n1` … `<name>_n<N-1>` between them, of volume 0 (each "
        "segment adds half its oil to both of its nodes), so their variables are `<name>_<k>.Q`, "
        "`<name>_n<k>.p` and so on. Its end nodes need no volume of their own for the line.",
        "",
        "| key | kind | default | meaning |",
        "| --- | --- | --- | --- |",
    ]
    out += [f"| `{k}` | {kind} | {default} | {text} |" for k, (kind, default, text) in keys.items()]
    out += [
        f"| `<key>` | number | the segment's | {', '.join(f'`{k}`' for k in circuit_lines.SEGMENT_KEYS)}: "
        "passed on to every segment |",
        "",
        "```toml",
        "[[components]]",
        'name = "boom_hose"',
        'type = "line"',
        'ports = { A = "boom_valve_A", B = "boom_A" }',
        "segments = 6",
        "length = 3.0",
        "diameter = 0.0127",
        "```",
        "",
    ]
    return out


def _schema_values() -> list[str]:
    """A value given with its source; booleans and choices."""
    return [
        "### Values and their sources",
        "",
        "Wherever a number is expected (a node's `V` and `p0`, a circuit-wide or component "
        "parameter, an input's start value) it may be given as a table "
        '`{ value = 3.984e-8, source = "seed 001 Table II" }`: the source is appended to the '
        "variable's description in modelDescription.xml and `fmu-build --list`. Booleans read as "
        "0 / 1 (`hose.compliant = true`); an Integer parameter with choices takes its name "
        '(`model = "air_dissolution"`). Every value must be finite and inside its range.',
        "",
    ]


def _schema_interface() -> list[str]:
    """The `[[interface]]` keys and an example."""
    out = [
        "### `[[interface]]`",
        "",
        "Optional renames and descriptions: which variable the FMU shows under which public "
        'name. With `expose = "listed"` the entries are the FMU\'s variables, in their order '
        "(and the states). Each variable may be listed once; public names must be unique.",
        "",
    ]
    out += key_table(INTERFACE_KEYS, None, "[[interface]]")
    out += [
        "```toml",
        "[[interface]]",
        'name = "lift.pA"',
        'variable = "lift_A.p"',
        'description = "lift piston-side chamber pressure, absolute"',
        "```",
        "",
    ]
    return out


def _schema_constraints() -> list[str]:
    """The `[[constraints]]` keys and an example."""
    out = [
        "### `[[constraints]]`",
        "",
        "Inequalities between two parameters (of components or nodes, not circuit-wide ones) "
        "that hold one by one in range but must also hold together; the FMU checks them at "
        "initialization and refuses values that break them with the reason (so does `fmu-build "
        "--set`, which initializes the FMU once before writing it).",
        "",
    ]
    out += key_table(CONSTRAINT_KEYS, None, "[[constraints]]")
    out += [
        "```toml",
        "[[constraints]]",
        'left = "relief.crackingPressure"',
        'op = ">="',
        'right = "pump.p"',
        'reason = "the relief must not open below the pump setting"',
        "```",
        "",
    ]
    return out


def _schema_presets() -> list[str]:
    """The `[[presets]]` keys and an example."""
    out = ["### `[[presets]]`", ""]
    out += key_table(PRESET_KEYS, None, "[[presets]]")
    out += [
        "```toml",
        "[[presets]]",
        'name = "oil-3.45"',
        'description = "oil with 3.45 % entrained air"',
        'values = { "oil.airFraction" = 0.0345 }',
        "```",
        "",
    ]
    return out


def _schema_names() -> list[str]:
    """The default public names, the causalities and the compiler's topology checks."""
    return [
        "### Default public names",
        "",
        "Without an `[[interface]]` entry a variable is public under its internal name:",
        "",
        "- `<component>.<variable>` for every parameter, input, state and output of a component "
        "(`boom_valve.u`, `boom.F`, `boom_valve.spool`);",
        "- `<table>.<key>` for the circuit-wide parameters (`oil.airFraction`, `tank.p`);",
        "- per node `<node>.p` (its pressure, a state and an output), the parameters `<node>.V`, "
        "`<node>.method`, `<node>.p0` (when `p0` is given) and the locals "
        + ", ".join(f"`<node>.{n}`" for n, _, _ in circuit.NODE_LOCALS)
        + " ([the node's variables](#nodes-lumped-and-singular-perturbation));",
        "- `der(<state>)` for every state, following its state's public name (`der(boom_A.p)`).",
        "",
        "Causalities: parameters are FMI parameters (fixed), inputs inputs, outputs marked "
        "`output` below FMI outputs, the others locals (readable, for diagnosis); states are "
        "outputs unless their component type says `local`.",
        "",
        "### What the compiler checks about the topology",
        "",
        "- every node has at least one component's flow port on it (pilot ports only sense);",
        "- a lumped node has a volume: `V > 0`, or a cylinder chamber or an accumulator on it;",
        "- a component that stores oil (`storage`, the accumulator) sits on a lumped node;",
        "- every group of neighbouring singular-perturbation nodes is joined to a lumped node, "
        "the tank or a pressure source by at least one pressure-dependent component (orifice, "
        "valve, relief, check valve, counterbalance valve, pressure source; not a cylinder, motor "
        "or pump, whose flows do not depend on the pressures), so its flow balance can be bracketed.",
        "",
    ]


def _schema(globals_: tuple[Quantity, ...]) -> list[str]:
    """The circuit file's schema: what it is, then every table with its keys, section by section."""
    return (
        _schema_intro()
        + _schema_circuit()
        + _schema_globals(globals_)
        + _schema_nodes()
        + _schema_components()
        + _schema_lines()
        + _schema_values()
        + _schema_interface()
        + _schema_constraints()
        + _schema_presets()
        + _schema_names()
    )


def _nodes() -> list[str]:
    out = [
        "## Nodes: lumped and singular perturbation",
        "",
        "A node is a hydraulic volume with one pressure `<node>.p` (absolute). Its `method` (a "
        "runtime parameter: `--set supply.method=0`) says how that pressure is found:",
        "",
        '- **lumped** (`method = "lumped"`, 0; seed 001 eq. 11 with the volumes and compliances '
        "the components add): `(V/beta + C) dp/dt = sum_k Q_k`, with V the line volume plus the "
        "component volumes (cylinder chambers `A x + V_dead`), C the compliances `dV/dp` the "
        "components add (accumulators), Q_k the flows into the node (a cylinder adds `-A dx/dt`), "
        "and beta the oil's effective bulk modulus `beta_e(p)` in series with the hose wall on the "
        "line share when `hose.compliant`. A small lumped volume is a fast mode: its share of the "
        "stiffness bound, `oil.bulkModulus` / V x the steepest flow slopes into the node, makes a "
        "co-simulation doStep take more (shorter) RK4 sub-steps, at most `solver.stabilitySafety` x "
        "2.78/|lambda| each, and a doStep needing more than 100000 is refused, naming the node and "
        "the way out.",
        '- **singular perturbation** (`method = "singular_perturbation"`, 1; seed 000): the volume '
        "is taken to zero and the pressure is the root of `0 = sum_k Q_k(p)`. Neighbouring "
        "algebraic nodes (joined by a component) form one group solved together by Newton with "
        "the components' analytic `dQ/dp`, safeguarded by a bracket and, for groups of more than "
        "one node, a nonlinear Gauss-Seidel fallback of bracketed scalar solves. It stops when the "
        "next correction is within 1e-12 of the bracket's top: the last step's size for one node, "
        "for a group also the error bound theta/(1 - theta) |d| from the contraction theta of its "
        "last two whole steps, so a good warm start costs two residuals. The right choice "
        "for small volumes (valve-block galleries, the short line between a valve and a "
        "counterbalance valve): no stiff mode, no small internal step. `<node>.iterations` reports "
        "the Newton iterations of the last solve. It cannot hold a storing component (an "
        "accumulator).",
        "",
        "Every node has one slot in the state vector whatever its method, so the number of states "
        "does not depend on the methods. For an algebraic node that slot holds the root, and what "
        "it means depends on the importer (`hydraulics_c/circuit.h`):",
        "",
        "- **Co-Simulation**: the FMU owns its states; every RK4 stage solves the group "
        "(warm-started from the slot) and writes the root into the slot, so the output `<node>.p` "
        "is the exact root at the end of each step.",
        "- **Model Exchange** (and the Python binding's derivatives): the FMU never overwrites a "
        "state the importer owns. The physics always uses the root; the slot is only the solver's "
        "warm start, and its derivative is the root's time derivative along the trajectory, "
        "`dp_root/dt = -J^-1 dR/dt` (implicit function theorem), so the importer's integrated slot "
        "follows the root to its own integration accuracy and its error control sees a smooth "
        "state.",
        "",
        "Initial pressures: a node with `p0` starts at it; the others start at their flow balance "
        "with those (in either method), so a lumped gallery begins without an artificial fast "
        "transient. Every pressure is floored at `oil.cavitationPressure` before use, and a lumped "
        "pressure on the floor does not fall further. The port target `tank` is no node: it is the "
        "constant `tank.p`.",
        "",
        "Variables of every node:",
        "",
    ]
    rows = [(f"`<node>.{n}`", code(u), c, t) for n, u, c, t in NODE_VARIABLES]
    rows += [(f"`<node>.{n}`", code(u), "local", t) for n, u, t in circuit.NODE_LOCALS]
    out += table(("variable", "unit", "causality", "meaning"), rows)
    return out


def _component(t: ComponentType) -> list[str]:
    out = [f"### {t.type}", "", cell(t.summary[0].upper() + t.summary[1:]) + ".", ""]
    ports = ", ".join(
        f"`{p}`" + (" (pilot: senses pressure, passes no flow)" if p in t.pilot_ports else "") for p in t.ports
    )
    out += [f"**Ports**: {ports}.", ""]
    traits = [f"`{name}`: {text}" for name, text in TRAITS if getattr(t, name)]
    if traits:
        out += ["**Traits**: " + "; ".join(traits) + ".", ""]
    if t.equations.strip():
        out += ["**Equations**:", "", "```text", t.equations.strip("\n"), "```", ""]
    if t.parameters:
        out += ["**Parameters** (`<component>.<name>`, FMI parameters):", ""]
        out += table(
            ("name", "unit", "default", "range", "description"),
            [(f"`{q.name}`", unit_of(q), default_of(q), range_of(q), description_of(q)) for q in t.parameters],
        )
    else:
        out += ["**Parameters**: none.", ""]
    if t.states:
        out += [
            "**States** (each with `der(<component>.<name>)`; set to its start at initialization, "
            "clamped to its range after each RK4 sub-step; the rate bound, a bound on its eigenvalue, "
            "enters the stiffness bound that sets doStep's RK4 sub-steps, `solver.stabilitySafety`):",
            "",
        ]
        out += table(
            ("name", "unit", "start", "range", "rate bound", "causality", "description"),
            [
                (
                    f"`{q.name}`",
                    unit_of(q),
                    number(q.default or 0.0),
                    range_of(q),
                    code(q.rate_bound),
                    q.causality,
                    description_of(q),
                )
                for q in t.states
            ],
        )
    if t.inputs:
        out += ["**Inputs** (FMI inputs; a start value may be set in the circuit file):", ""]
        out += table(
            ("name", "unit", "start", "range", "integral of", "description"),
            [
                (f"`{q.name}`", unit_of(q), number(q.default), range_of(q), code(q.integral_of), description_of(q))
                for q in t.inputs
            ],
        )
        integrals = [q for q in t.inputs if q.integral_of]
        for q in integrals:
            out += [
                f"`{q.name}` is the integral of `{q.integral_of}`: inside a co-simulation step it moves "
                f"as `{q.name}_k + {q.integral_of}_k tau + a tau^2/2` (a the input derivative of "
                f"`{q.integral_of}`), so it stays consistent with its rate.",
                "",
            ]
    if t.outputs:
        out += ["**Outputs** (`output`: FMI outputs; `local`: readable locals):", ""]
        out += table(
            ("name", "unit", "causality", "description"),
            [(f"`{q.name}`", unit_of(q), q.causality, description_of(q)) for q in t.outputs],
        )
    example = ", ".join(f'{p} = "..."' for p in t.ports)
    out += [
        "```toml",
        "[[components]]",
        f'name = "my_{t.type}"',
        f'type = "{t.type}"',
        f"ports = {{ {example} }}",
        "```",
        "",
    ]
    if t.path is not None:
        out += [f"Source: `hydraulics_c/components/{t.type}.toml`, `{t.type}.c`, `{t.type}.h`.", ""]
    return out


def reference(library: Path | None = None) -> str:
    """The whole reference as Markdown."""
    types, globals_ = load_library(library)
    out = [
        "# Circuit-file reference",
        "",
        "<!-- Generated by `fmu-build --reference -o docs/circuits.md` (fmu_build/circuit_docs.py) from "
        "hydraulics_c/components/*.toml and hydraulics_c/circuit_globals.toml. Do not edit: change the "
        "library and regenerate; tests/test_circuit_docs.py fails when this file is out of date. -->",
        "",
        "The schema of a hydraulic circuit file, the semantics of its nodes, and every component "
        "type of the library with its ports, equations, parameters (unit, default, range), states, "
        "inputs and outputs. SI units throughout; pressures are absolute. A short walk-through on "
        "the excavator is [tutorial_own_circuit.md](tutorial_own_circuit.md).",
        "",
        "- [The circuit file](#the-circuit-file)",
        "- [Nodes: lumped and singular perturbation](#nodes-lumped-and-singular-perturbation)",
        "- [Component types](#component-types): " + ", ".join(f"[{name}](#{name})" for name in sorted(types)),
        "",
    ]
    out += _schema(globals_)
    out += _nodes()
    out += [
        "## Component types",
        "",
        "One C file per physical idea (`hydraulics_c/components/<type>.c/.h`), described by the "
        "table beside it (`<type>.toml`) from which this section is generated. Each flow output's "
        "description says its direction.",
        "",
    ]
    out += table(
        ("type", "ports", "summary"),
        [
            (
                f"[`{name}`](#{name})",
                ", ".join(f"`{p}`" + ("*" if p in t.pilot_ports else "") for p in t.ports),
                cell(t.summary),
            )
            for name, t in sorted(types.items())
        ],
    )
    out += ["`*` a pilot port: it senses its node's pressure and passes no flow.", ""]
    for name in sorted(types):
        out += _component(types[name])
    while out and out[-1] == "":
        out.pop()
    return "\n".join(out) + "\n"
