"""An SSP 1.0 system flattened into what the master runs (docs/ssp.md, "Running an SSP in
hydrocosim"): FMU components and direct connections between them.

- Nested ``ssd:System`` elements are expanded: a component ``c`` of a subsystem ``sub`` is the
  FMU instance ``sub.c`` (the path of system names, SSP 1.0 §5.2.3's hierarchical names); the
  components of the top-level system keep their own names.
- A connection reaches a component through any chain of system connectors and signal
  dictionary entries (a reference's connector is the entry of its name, the dictionary looked
  up in the enclosing systems); the chain becomes one connection whose transformation is the
  composition of the chain's transformations, in the order of the data flow (the connectors'
  kinds give it, SSP 1.0 §5.3.2.1).
- Parameter bindings of every level apply (SSP 1.0 §5.2.3): a component's to its FMU, a
  system's to the hierarchical names of its connectors and elements' variables; a value bound
  to a system connector flows along the connections to the parameters and inputs it reaches.
  Bindings of a higher level win over lower ones, later bindings over earlier ones of a level.
- ``ssd:ParameterMapping`` (inline or an .ssm entry) renames and transforms the values of its
  binding: only mapped values apply (SSP 1.0 §7).
- Transformations: ``ssc:LinearTransformation`` (Real), ``ssc:BooleanMappingTransformation``
  and ``ssc:IntegerMappingTransformation`` (value tables; a value without an entry passes
  unchanged, as SSP 1.0 §4.5.2 says), ``ssc:EnumerationMappingTransformation`` (a table of item
  names: an Enumeration value travels as the name of its item, an item without an entry keeps
  its name). Enumeration connectors may name an enumeration of the SSD's ``ssd:Enumerations``
  (``enumerations``); an ``ssv:Enumeration`` start value is an item name.
"""

from __future__ import annotations

import math
from pathlib import PurePosixPath

from cosim.errors import CosimError
from cosim.fmi.ssp import NS

TYPES = ("Real", "Integer", "Boolean", "Enumeration")
FLOWS_OUT = ("output", "calculatedParameter")  # a component's or subsystem's connector that is a source
MAPPING_TYPE = "application/x-ssp-parameter-mapping"
SET_TYPE = "application/x-ssp-parameter-set"
MAX_DEPTH = 100  # nested systems, and system connectors or dictionary entries one connection passes
MAX_CONNECTIONS = 100_000  # connections once flattened (paths through connectors can multiply)
SSM = "http://ssp-standard.org/SSP1/SystemStructureParameterMapping"
SSB = "http://ssp-standard.org/SSP1/SystemStructureSignalDictionary"
DICTIONARY_TYPE = "application/x-ssp-signal-dictionary"


def q(prefix: str, tag: str) -> str:
    return f"{{{ {'ssm': SSM, 'ssb': SSB}.get(prefix) or NS[prefix] }}}{tag}"


def number(text, what: str) -> float:
    try:
        x = float(text)
    except (TypeError, ValueError):
        raise CosimError(f"{what}: {text!r} is not a number") from None
    if not math.isfinite(x):
        raise CosimError(f"{what}: {text!r} is not finite")
    return x


class SspComponent:
    """One component of the SSD: name (its path for a nested one), package entry of its FMU,
    connectors (name → (kind, type, unit or None)), start values (name → value) and, once
    unpacked, its FMU file."""

    def __init__(self, name: str, source: str):
        self.name, self.source = name, source
        self.connectors: dict[str, tuple[str, str, str | None]] = {}
        self.parameters: dict[str, float | str] = {}  # an Enumeration's value by its item name
        self.enumerations: dict[str, str] = {}  # Enumeration connector -> the ssd:Enumerations entry it names
        self.fmu = None


# ---- transformations -------------------------------------------------------------------------


def _boolean(text, what: str) -> float:
    if text not in ("true", "false", "1", "0"):
        raise CosimError(f"{what}: {text!r} is not a Boolean (true, false, 1 or 0)")
    return 1.0 if text in ("true", "1") else 0.0


def _integer(text, what: str) -> float:
    try:
        return float(int(str(text).strip()))
    except ValueError:
        raise CosimError(f"{what}: {text!r} is not an integer") from None


def transformation(parent, where: str) -> tuple | None:
    """The transformation of a connection or mapping entry as one step: ("Real", factor,
    offset), ("Boolean", table), ("Integer", table) or ("Enumeration", table of item names),
    the type being what it maps; None without one."""
    found = None
    for child in parent:
        kind = child.tag.rpartition("}")[2]
        what = f"{where}: ssc:{kind}"
        if kind == "LinearTransformation":
            found = (
                "Real",
                number(child.get("factor", "1"), f"{what} factor"),
                number(child.get("offset", "0"), f"{what} offset"),
            )
        elif kind in ("BooleanMappingTransformation", "IntegerMappingTransformation"):
            t = "Boolean" if kind.startswith("Boolean") else "Integer"
            read = _boolean if t == "Boolean" else _integer
            table: dict[float, float] = {}
            for entry in child.iter(q("ssc", "MapEntry")):
                s = read(entry.get("source"), f"{what} MapEntry source")
                if s in table:  # SSP 1.0 §4.5.2: at most one entry per source value
                    raise CosimError(f"{what}: two MapEntry elements for the source value {entry.get('source')}")
                table[s] = read(entry.get("target"), f"{what} MapEntry target")
            found = (t, table)
        elif kind == "EnumerationMappingTransformation":
            names: dict[str, str] = {}
            for entry in child.iter(q("ssc", "MapEntry")):
                s, t = entry.get("source"), entry.get("target")
                if not s or not t:
                    raise CosimError(f"{what}: a MapEntry needs a source and a target item name")
                if s in names:  # SSP 1.0 §4.5.2: at most one entry per source value
                    raise CosimError(f"{what}: two MapEntry elements for the source item {s!r}")
                names[s] = t
            found = ("Enumeration", names)
        elif kind.endswith("MappingTransformation"):
            raise CosimError(
                f"{what} is not an SSP 1.0 transformation (ssc:LinearTransformation and the Boolean, Integer "
                f"and Enumeration mapping transformations)"
            )
    return found


def enumerations(root, where: str) -> dict[str, dict[str, int]]:
    """The SSD's ssd:Enumerations: enumeration name -> {item name: value}."""
    found: dict[str, dict[str, int]] = {}
    block = root.find(q("ssd", "Enumerations"))
    for e in block if block is not None else []:
        name = e.get("name")
        what = f"{where}: ssd:Enumerations: enumeration {name!r}"
        if not name or name in found:
            raise CosimError(f"{what}: an enumeration needs a name of its own")
        items: dict[str, int] = {}
        for item in e.findall(q("ssc", "Item")):
            if not item.get("name") or item.get("name") in items:
                raise CosimError(f"{what}: an item needs a name of its own")
            items[item.get("name")] = int(_integer(item.get("value"), f"{what} item {item.get('name')!r}"))
        found[name] = items
    return found


def enumeration_table(steps: tuple, source: dict[str, int], target: dict[str, int], what: str) -> dict:
    """An Enumeration connection as one value table: each item of the source goes as its name
    through the chain's name tables to the item of that name of the target (SSP 1.0 §4.5.2:
    a name without an entry is unchanged); a value that is no item of the source, or whose
    name the target lacks, passes as it is."""
    name = "ssc:EnumerationMappingTransformation"
    for s in steps[0][1] if steps else ():
        if s not in source:
            raise CosimError(f"{what}: {name}: {s!r} is no item of the source ({', '.join(source)})")
    for t in steps[-1][1].values() if steps else ():
        if t not in target:
            raise CosimError(f"{what}: {name}: {t!r} is no item of the target ({', '.join(target)})")
    table: dict[float, float] = {}
    for item, value in source.items():
        mapped = apply_steps(steps, item)
        if mapped in target:
            table[float(value)] = float(target[mapped])
    return table


def apply_steps(steps: tuple, value: float) -> float:
    """A value through the transformations of a chain, in the order of the data flow; a value
    without an entry in a mapping table passes unchanged (SSP 1.0 §4.5.2). An Enumeration value
    goes as its item name (a str) through the name tables."""
    for step in steps:
        if step[0] == "Real":
            value = step[1] * value + step[2]
        else:
            value = step[1].get(value, value)
    return value


def check_steps(steps: tuple, t: str, what: str) -> None:
    """Each step of a chain maps values of type ``t`` (a linear transformation Real ones, a
    Boolean mapping Boolean ones, an Integer mapping Integer ones, an Enumeration mapping
    Enumeration ones)."""
    names = {
        "Real": "ssc:LinearTransformation",
        "Boolean": "ssc:BooleanMappingTransformation",
        "Enumeration": "ssc:EnumerationMappingTransformation",
    }
    for step in steps:
        if step[0] != t:
            name = names.get(step[0], "ssc:IntegerMappingTransformation")
            raise CosimError(f"{what}: an {name} of {t} values (it maps {step[0]} values)")


# ---- parameter sets, bindings and mappings ------------------------------------------------------


def parameter_set(pset, prefix: str, where: str) -> dict[str, tuple[str, float | str]]:
    """The values of an ssv:ParameterSet: name (with the binding's prefix) → (type, value); an
    Enumeration's value is its item name."""
    values = {}
    params = pset.find(q("ssv", "Parameters"))
    for p in params if params is not None else []:
        name = prefix + (p.get("name") or "")
        for t in TYPES:
            e = p.find(q("ssv", t))
            if e is not None:
                break
        else:
            kinds = [c.tag.rpartition("}")[2] for c in p]
            raise CosimError(
                f"{where}: parameter {name!r}: a {'/'.join(kinds) or 'typeless'} value; "
                f"start values are Real, Integer, Boolean or Enumeration"
            )
        v = e.get("value")
        what = f"{where}: parameter {name!r}"
        if t == "Enumeration":
            if not v:
                raise CosimError(f"{what}: an ssv:Enumeration value needs the name of an item")
            values[name] = (t, v)
            continue
        values[name] = (
            t,
            _boolean(v, what) if t == "Boolean" else _integer(v, what) if t == "Integer" else number(v, what),
        )
    return values


def _xml_entry(z, names: set, src: str, where: str):
    from xml.etree import ElementTree as ET

    from cosim.fmi.package import read_description

    entry = str(PurePosixPath(src))
    if entry not in names:
        raise CosimError(f"{where}: {src!r} is not in the package")
    try:
        return ET.fromstring(read_description(z, entry, where))
    except ET.ParseError as err:
        raise CosimError(f"{where}: {src} is not valid XML ({err})") from None


def binding_values(pb, z, names: set, where: str) -> dict[str, tuple[str, float | str]]:
    """What one ssd:ParameterBinding sets: its parameter source (an .ssv entry or inline
    ssd:ParameterValues, names with its prefix), through its ssd:ParameterMapping if it has one."""
    prefix, src = pb.get("prefix", ""), pb.get("source")
    binding = f"{where}: ParameterBinding" + (f" {src!r}" if src else "")
    if pb.get("type", SET_TYPE) != SET_TYPE:
        raise CosimError(f"{binding}: type {pb.get('type')!r} is not supported ({SET_TYPE} only)")
    if src and pb.get("sourceBase", "SSD") != "SSD":
        raise CosimError(
            f"{binding}: sourceBase {pb.get('sourceBase')!r} is not supported (entries of the package only)"
        )
    values: dict[str, tuple[str, float | str]] = {}
    if src:
        values.update(parameter_set(_xml_entry(z, names, src, f"{where}: parameter source"), prefix, f"{where}: {src}"))
    pv = pb.find(q("ssd", "ParameterValues"))
    if pv is not None:
        for pset in pv.findall(q("ssv", "ParameterSet")):
            values.update(parameter_set(pset, prefix, where))
    pm = pb.find(q("ssd", "ParameterMapping"))
    if pm is None:
        return values
    what = f"{binding}: ssd:ParameterMapping"
    if pm.get("type", MAPPING_TYPE) != MAPPING_TYPE:
        raise CosimError(f"{what}: type {pm.get('type')!r} is not supported ({MAPPING_TYPE} only)")
    if pm.get("sourceBase", "SSD") != "SSD":
        raise CosimError(f"{what}: sourceBase {pm.get('sourceBase')!r} is not supported (entries of the package only)")
    if pm.get("source"):
        mapping = _xml_entry(z, names, pm.get("source"), what)
        what = f"{where}: {pm.get('source')}"
    else:
        mapping = pm.find(q("ssm", "ParameterMapping"))
    if mapping is None or mapping.tag != q("ssm", "ParameterMapping"):
        raise CosimError(f"{what}: no ssm:ParameterMapping")
    return _mapped(values, mapping, what)


def _mapped(values: dict, mapping, what: str) -> dict[str, tuple[str, float | str]]:
    """SSP 1.0 §7.1: only the values of mapping entries apply, under their target names."""
    mapped: dict[str, tuple[str, float | str]] = {}
    for entry in mapping.findall(q("ssm", "MappingEntry")):
        s, t = entry.get("source"), entry.get("target")
        at = f"{what}: MappingEntry {s!r} -> {t!r}"
        if not s or not t:
            raise CosimError(f"{at}: a mapping entry needs a source and a target")
        if s not in values:
            known = ", ".join(sorted(values)[:10]) or "none"
            raise CosimError(f"{at}: the parameter source has no parameter {s!r} (it has: {known})")
        if t in mapped:
            raise CosimError(f"{at}: two entries map to {t!r}")
        kind, value = values[s]
        step = transformation(entry, at)
        steps = (step,) if step is not None else ()
        check_steps(steps, kind, at)
        mapped[t] = (kind, apply_steps(steps, value))
    return mapped


# ---- the hierarchy flattened -----------------------------------------------------------------


class Flat:
    """What the walk through the systems found: the components by path (document order,
    depth first), each system's connectors and elements by path ("" the top level), the
    connections as edges between nodes ("c", component path, connector) and ("s", system
    path, connector), and the bound values in binding order."""

    def __init__(self) -> None:
        self.components: dict[str, SspComponent] = {}
        self.systems: dict[str, dict] = {}  # path → {connector: (kind, type, unit)}
        self.elements: dict[str, dict] = {}  # path → {element name: ("c" | "s", path)}
        self.edges: list = []  # (source node, target node, transformation step or None)
        self.bound: list = []  # (depth, node, type, value, what bound it)
        self.parents: dict = {}  # system path → the path of its enclosing system
        self.dictionaries: dict = {}  # (system path, dictionary name) → its key in ``systems``
        self.references: dict = {}  # reference path → (dictionary key, {connector: (kind, type, unit)})


def connectors(element, where: str, enumerations: dict | None = None) -> dict[str, tuple[str, str, str | None]]:
    """An element's ssd:Connectors: name → (kind, type or "" if not given, unit or None); the
    enumeration an Enumeration connector names into ``enumerations``."""
    conns = element.find(q("ssd", "Connectors"))
    return connectors_of(conns if conns is not None else [], where, enumerations)


def connectors_of(elements, where: str, enumerations: dict | None = None) -> dict[str, tuple[str, str, str | None]]:
    """Connectors (or dictionary entries): name → (kind, type or "", unit or None)."""
    found = {}
    for cn in elements:
        name, t, unit = cn.get("name"), "", None
        for kind in TYPES + ("String", "Binary"):
            e = cn.find(q("ssc", kind))
            if e is not None:
                if kind not in TYPES:
                    raise CosimError(
                        f"{where}: connector {name}: a {kind} connector; connections carry Real, Integer, "
                        f"Boolean or Enumeration"
                    )
                t, unit = kind, (e.get("unit") or None)
                if kind == "Enumeration" and e.get("name") and enumerations is not None:
                    enumerations[name] = e.get("name")
                break
        found[name] = (cn.get("kind", ""), t, unit)
    return found


def flatten(system, z, names: set, where: str) -> tuple[list[SspComponent], list, dict, dict]:
    """The components (parameters applied), the direct connections (source component,
    connector, target component, connector), their transformations ((a, ca, b, cb) → steps,
    in the order of the data flow) and the system connectors each passes ((a, ca, b, cb) →
    [(hierarchical name, type, unit)]) of the top-level system and all it holds."""
    flat = Flat()
    _walk(system, "", 0, z, names, where, flat)
    if not flat.components:
        raise CosimError(f"{where}: the system has no components")
    connections, transforms, passes = [], {}, {}
    outgoing: dict = {}
    for a, b, step in flat.edges:
        outgoing.setdefault(a, []).append((b, step))
    for a, b, step in flat.edges:  # document order of the connections that start at a component
        if a[0] == "c":
            for end, steps, via in _reached(outgoing, b, (step,) if step else (), where):
                key = (a[1], a[2], end[1], end[2])
                connections.append(key)
                if len(connections) > MAX_CONNECTIONS:
                    raise CosimError(f"{where}: more than {MAX_CONNECTIONS} connections once the systems are flattened")
                if steps:
                    transforms[key] = steps
                passes[key] = [(".".join(filter(None, v[1:])), *flat.systems[v[1]][v[2]][1:]) for v in via]
    _apply_bindings(flat, outgoing, where)
    return list(flat.components.values()), connections, transforms, passes


def _reached(outgoing: dict, node, steps: tuple, where: str, via: tuple = ()):
    """(component node, steps, system connectors passed) of every component connector that
    ``node`` feeds, through system connectors (a loop of them is followed once)."""
    if node[0] == "c":
        yield node, steps, via
        return
    if len(via) >= MAX_DEPTH:
        raise CosimError(f"{where}: a connection passes more than {MAX_DEPTH} system connectors or dictionary entries")
    for b, step in outgoing.get(node, ()):
        if b not in via and b != node:
            yield from _reached(outgoing, b, steps + ((step,) if step else ()), where, via + (node,))


def _walk(system, path: str, depth: int, z, names: set, where: str, flat: Flat) -> None:
    """One system: its connectors, elements (subsystems walked in turn), bindings, connections."""
    from cosim.fmi.package import check_component_count

    label = f"system {path or system.get('name')!r}"
    if depth > MAX_DEPTH:
        raise CosimError(f"{where}: {label}: systems nested more than {MAX_DEPTH} deep")
    flat.systems[path] = connectors(system, f"{where}: {label}")
    dictionaries = system.find(q("ssd", "SignalDictionaries"))
    for sd in dictionaries if dictionaries is not None else []:
        _dictionary(sd, path, z, names, f"{where}: {label}", flat)
    local: dict[str, tuple[str, str]] = {}
    flat.elements[path] = local
    elements = system.find(q("ssd", "Elements"))
    for e in elements if elements is not None else []:
        kind, name = e.tag.rpartition("}")[2], e.get("name")
        if not name:
            raise CosimError(f"{where}: {label}: an element without a name")
        if name in local:
            raise CosimError(f"{where}: {label}: two elements named {name!r}")
        full = f"{path}.{name}" if path else name
        if kind == "System":
            if full in flat.systems:
                raise CosimError(f"{where}: {label}: system {name!r} has the name of a signal dictionary")
            local[name], flat.parents[full] = ("s", full), path
            _walk(e, full, depth + 1, z, names, where, flat)
        elif kind == "Component":
            check_component_count(len(flat.components) + 1, where)
            if full in flat.components:
                raise CosimError(f"{where}: two components named {full!r} (a dotted name and a nested system)")
            c, values = _component(e, full, z, names, where)
            local[name], flat.components[full] = ("c", full), c
            flat.bound += [(depth + 1, ("c", full, n), t, v, f"component {full!r}") for n, (t, v) in values.items()]
        elif kind == "SignalDictionaryReference":
            at = f"{where}: {label}: signal dictionary reference {name!r}"
            key = _lookup(flat, path, e.get("dictionary"), at)
            flat.references[full] = (key, _reference(e, flat.systems[key], at))
            local[name] = ("r", full)
        else:
            raise CosimError(
                f"{where}: {label}: element {name!r} is a {kind}; components, systems and signal dictionary "
                f"references only"
            )
    bindings = system.find(q("ssd", "ParameterBindings"))
    for pb in bindings if bindings is not None else []:
        for n, (t, v) in binding_values(pb, z, names, f"{where}: {label}").items():
            targets = _targets(flat, path, n)
            if not targets:
                raise CosimError(
                    f"{where}: {label}: ParameterBindings: {n!r} names no connector of the system and no "
                    f"variable of its elements (hierarchical names: connector, element.variable)"
                )
            flat.bound += [(depth, node, t, v, f"{label} ParameterBindings") for node in targets]
    conns = system.find(q("ssd", "Connections"))
    for cn in conns if conns is not None else []:
        _edge(cn, path, flat, f"{where}: " + (f"{label}: " if path else ""))


def _component(e, full: str, z, names: set, where: str) -> tuple[SspComponent, dict]:
    """A Component element: its connectors, and the values of its own parameter bindings."""
    source = e.get("source")
    if not source:
        raise CosimError(f"{where}: component {full!r} has no source")
    ctype = e.get("type") or "application/x-fmu-sharedlibrary"
    if ctype != "application/x-fmu-sharedlibrary":
        raise CosimError(f"{where}: component {full!r} is {ctype}; FMUs only")
    if e.get("implementation", "any") not in ("any", "CoSimulation"):
        raise CosimError(
            f"{where}: component {full!r}: implementation {e.get('implementation')}; "
            f"this master runs Co-Simulation FMUs"
        )
    c = SspComponent(full, source)
    c.connectors = connectors(e, f"{where}: component {full!r}", c.enumerations)
    values: dict = {}
    bindings = e.find(q("ssd", "ParameterBindings"))
    for pb in bindings if bindings is not None else []:
        values.update(binding_values(pb, z, names, f"{where}: component {full!r}"))
    return c, values


def _dictionary(sd, path: str, z, names: set, where: str, flat: Flat) -> None:
    """An ssd:SignalDictionary of the system at ``path`` (inline or an .ssb entry): its
    entries as the connectors of a node that its references' connections pass through."""
    name = sd.get("name")
    at = f"{where}: signal dictionary {name!r}"
    if sd.get("type", DICTIONARY_TYPE) != DICTIONARY_TYPE:
        raise CosimError(f"{at}: type {sd.get('type')!r} is not supported ({DICTIONARY_TYPE} only)")
    key = f"{path}.{name}" if path else str(name)
    if not name or (path, name) in flat.dictionaries or key in flat.systems:
        raise CosimError(f"{at}: a signal dictionary needs a name of its own in its system")
    body = _xml_entry(z, names, sd.get("source"), at) if sd.get("source") else sd.find(q("ssb", "SignalDictionary"))
    if body is None or body.tag != q("ssb", "SignalDictionary"):
        raise CosimError(f"{at}: no ssb:SignalDictionary")
    entries = {}
    for entry in body.findall(q("ssb", "DictionaryEntry")):  # of any type: only connected ones must be carried
        typed = [
            (c.tag.rpartition("}")[2], c.get("unit") or None) for c in entry if c.tag.startswith(f"{{{NS['ssc']}}}")
        ]
        entries[entry.get("name")] = ("", *(typed[0] if typed else ("", None)))
    flat.dictionaries[(path, name)], flat.systems[key] = key, entries


def _lookup(flat: Flat, path: str, name, where: str) -> str:
    """The key of the dictionary a reference in ``path`` names: looked up in its system, then
    in each enclosing one (SSP 1.0 §5.3.4)."""
    scope: str | None = path
    while scope is not None:
        if (scope, name) in flat.dictionaries:
            return flat.dictionaries[(scope, name)]
        scope = flat.parents.get(scope)
    raise CosimError(f"{where}: no signal dictionary {name!r} in its system or an enclosing one")


def _reference(e, entries: dict, where: str) -> dict:
    """A signal dictionary reference's connectors, each naming an entry of its dictionary."""
    found = connectors(e, where)
    for name, (_kind, t, unit) in found.items():
        if name not in entries:
            raise CosimError(f"{where}: connector {name!r} names no entry of the dictionary ({', '.join(entries)})")
        if (t and entries[name][1] and t != entries[name][1]) or (
            unit and entries[name][2] and unit != entries[name][2]
        ):
            raise CosimError(f"{where}: connector {name!r} is not of its entry's type and unit")
    return found


def _targets(flat: Flat, path: str, name: str) -> list:
    """The nodes a system's binding of ``name`` applies to (SSP 1.0 §5.2.3: a connector of the
    system by its name, an element's variable as element.variable; every one that matches)."""
    found = [("s", path, name)] if name in flat.systems[path] else []
    for local, (kind, full) in flat.elements[path].items():
        if kind != "r" and name.startswith(local + "."):
            rest = name[len(local) + 1 :]
            found += [("c", full, rest)] if kind == "c" else _targets(flat, full, rest)
    return found


def _edge(cn, path: str, flat: Flat, where: str) -> None:
    """One ssd:Connection as an edge in the direction of its data flow (SSP 1.0 §5.3.2.1:
    start and end do not give it; the kinds of the connectors do)."""
    ends = [(cn.get("startElement"), cn.get("startConnector")), (cn.get("endElement"), cn.get("endConnector"))]
    text = " -> ".join(f"{e}.{c}" if e else f"{c}" for e, c in ends)
    nodes, kinds = [], []
    for element, connector in ends:
        if element is None:
            conns, node, out = flat.systems[path], ("s", path), ("input", "parameter")
        else:
            if element not in flat.elements[path]:
                raise CosimError(
                    f"{where}connection {text}: no component {element!r}; "
                    f"components and systems: {', '.join(flat.elements[path])}"
                )
            kind, full = flat.elements[path][element]
            if kind == "r":  # the connector is the dictionary's entry of its name
                key, conns = flat.references[full]
                node, out = ("s", key), FLOWS_OUT
            else:
                conns = flat.components[full].connectors if kind == "c" else flat.systems[full]
                node, out = (kind, full), FLOWS_OUT
        if connector not in conns:
            what = "the system" if element is None else f"element {element!r}"
            raise CosimError(f"{where}connection {text}: {what} has no connector {connector!r}")
        nodes.append((*node, connector))
        kinds.append(conns[connector][0] in out)
    step = transformation(cn, f"{where}connection {text}")
    a, b = nodes if kinds[0] or not kinds[1] else nodes[::-1]
    flat.edges.append((a, b, step))


def _apply_bindings(flat: Flat, outgoing: dict, where: str) -> None:
    """The bound values into the components' start values: deeper levels first so that higher
    ones win, in binding order within a level; a value bound to a system connector through the
    connections (and their transformations) to every parameter and input it reaches."""
    final: dict = {}
    order = sorted(range(len(flat.bound)), key=lambda i: (-flat.bound[i][0], i))
    for i in order:
        _depth, node, t, v, what = flat.bound[i]
        for end, steps, _via in _reached(outgoing, node, (), where):
            check_steps(steps, t, f"{where}: {what}: the {t} value of {'.'.join(filter(None, node[1:]))}")
            final[(end[1], end[2])] = apply_steps(steps, v)
    for (full, name), value in final.items():
        flat.components[full].parameters[name] = value
