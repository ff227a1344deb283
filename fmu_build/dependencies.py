"""ModelStructure dependencies of a circuit FMU, from its topology.

Which knowns (continuous states and inputs, by public name) each output and each
state derivative can depend on, read off the nodes, the components' ports and their
states, inputs and outputs (the same tables the C runtime walks), so no list is kept
by hand. With K(c) the knowns component c reads, P(n) those a node pressure is:

- a lumped node's pressure is its state, P(n) = {n.p};
- a node on singular perturbation is the root of its group's flow balance (groups:
  neighbouring algebraic nodes, joined by a component): P(n) = the states and inputs of
  the group's components, the lumped pressures on their ports, and the group's own
  slots (a node built on singular perturbation may be switched to lumped at run time:
  then its slot is its pressure);
- K(c) = c's states and inputs and P of every port node (pilot ports included);
- a component's outputs and state derivatives depend on K(c);
- a lumped node's rate on its own pressure and on K(c) of every component on it (flows,
  volumes, compliances);
- an algebraic slot's rate, the root's time derivative S f (hydraulics_c/circuit.h), on
  K(c) of its group's components and on what the rates f of the states they read depend
  on (the lumped neighbours' rates, the components' state derivatives).

The methods are those the FMU is built with (the start values of ``<node>.method``): a
node built on singular perturbation may be switched to lumped before initialization and
the dependencies still hold; a node built lumped and switched to singular perturbation
couples its neighbours beyond them (build it with that method instead: declaring both
methods for every node would join every group through the supply and make the pattern
nearly dense).

Initial unknowns (circuit_initial_dependencies): after initialization every state has its
start value, so an initial unknown depends on the knowns of Initialization Mode (inputs,
parameters, all initial="exact") through what it depends on at run time, with each state
replaced by what its start reads: a component state nothing (its type's constant start);
a node with an initial pressure that parameter ``p0``; a node without one the knowns of
its starting flow balance (hydraulics_c/circuit_model.c, model_initialize: the nodes
without ``p0`` joined by a component are solved together, with the other states at their
starts): the inputs and parameters of the components on them and the ``p0`` of their
other port nodes. Parameters enter where the run-time knowns of a component do, as if
they were its inputs: its own, the circuit-wide ones (oil, hose, orifice laws, tank:
every flow law, bulk modulus and the cavitation floor reads them) and the volume and
method of its port nodes. That is a superset (a spool's rate reads no oil property) kept
on the component's level so it follows the topology; the solver's parameters move no
value at initialization and are left out.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class CircuitStructure:
    """The topology, by public name (None: not exposed). nodes: (pressure, method parameter,
    the method's default); components: (port node indices, -1 the tank; states; inputs; outputs)."""

    nodes: tuple[tuple[str | None, str | None, float], ...]
    components: tuple[
        tuple[tuple[int, ...], tuple[str | None, ...], tuple[str | None, ...], tuple[str | None, ...]], ...
    ]
    # for the initial unknowns: per node its volume and method parameters and whether it has an
    # initial pressure with that parameter's name (False: it starts at its flow balance); per
    # component its parameters; the circuit-wide parameters every component reads
    node_parameters: tuple[tuple[str | None, ...], ...] = ()
    node_starts: tuple[tuple[bool, str | None], ...] = ()
    component_parameters: tuple[tuple[str | None, ...], ...] = ()
    circuit_parameters: tuple[str | None, ...] = ()


@dataclass(frozen=True)
class GivenStructure:
    """Dependencies given whole by a table's builder (the mechanics FMU, a variable table's
    initial_dependencies), by public name: of the outputs and derivatives, and of the initial
    unknowns (None: not known, every known)."""

    runtime: dict[str, frozenset[str]] | None
    initial: dict[str, frozenset[str]] | None = None


def _named(names) -> set[str]:
    return {x for x in names if x is not None}


def _groups(structure: CircuitStructure, algebraic: set[int]) -> dict[int, int]:
    """Group id of every algebraic node (neighbours joined by a component share one)."""
    group: dict[int, int] = {}
    for seed in sorted(algebraic):
        if seed in group:
            continue
        group[seed] = seed
        todo = [seed]
        while todo:
            n = todo.pop()
            for ports, *_ in structure.components:
                if n in ports:
                    for j in ports:
                        if j in algebraic and j not in group:
                            group[j] = seed
                            todo.append(j)
    return group


def circuit_dependencies(structure: CircuitStructure, methods: dict[str, float]) -> dict[str, set[str]]:
    """Known names by unknown name (outputs and der(state)), for the node methods given by
    public method-parameter name (defaults for the ones not given)."""

    def named(names) -> set[str]:
        return {x for x in names if x is not None}

    nodes, comps = structure.nodes, structure.components
    algebraic = {n for n, (_, method, default) in enumerate(nodes) if methods.get(method or "", default) > 0.5}
    group = _groups(structure, algebraic)
    members: dict[int, list[int]] = {}
    for n, g in group.items():
        members.setdefault(g, []).append(n)
    group_comps = {g: [c for c, (ports, *_) in enumerate(comps) if set(ports) & set(ns)] for g, ns in members.items()}
    # P(n): what each node pressure is
    P: dict[int, set[str]] = {n: named([nodes[n][0]]) for n in range(len(nodes)) if n not in algebraic}
    for g, ns in members.items():
        known = named(nodes[n][0] for n in ns)
        for c in group_comps[g]:
            ports, states, inputs, _ = comps[c]
            known |= named(states) | named(inputs)
            known |= set().union(*(P[j] for j in ports if j >= 0 and j not in algebraic))
        for n in ns:
            P[n] = known
    K = [
        named(states) | named(inputs) | set().union(*(P[j] for j in ports if j >= 0))
        for ports, states, inputs, _ in comps
    ]
    deps: dict[str, set[str]] = {}
    rate: dict[int, set[str]] = {}  # the node rates' knowns
    for n in range(len(nodes)):
        if n not in algebraic:
            rate[n] = P[n] | set().union(*(K[c] for c, (ports, *_) in enumerate(comps) if n in ports))
    for g, ns in members.items():
        known: set[str] = set()
        for c in group_comps[g]:
            known |= K[c]
            known |= set().union(*(rate[j] for j in comps[c][0] if j >= 0 and j not in algebraic))
        for n in ns:
            rate[n] = known | P[n]
    for n, (pressure, _, _) in enumerate(nodes):
        if pressure is not None:
            deps[pressure] = P[n]
            deps[f"der({pressure})"] = rate[n]
    for c, (_, states, _, outputs) in enumerate(comps):
        for name in named(outputs):
            deps[name] = K[c]
        for name in named(states):
            deps[name] = {name}  # a state as output is itself
            deps[f"der({name})"] = K[c]
    return deps


def _start_knowns(structure: CircuitStructure, parameters: list[set[str]]) -> dict[str, set[str]]:
    """What each node pressure's start value reads (component states start at constants)."""
    nodes, comps = structure.nodes, structure.components
    starts: dict[str, set[str]] = {}
    balanced = {n for n, (given, _) in enumerate(structure.node_starts) if not given}
    group = _groups(structure, balanced)
    for n, (pressure, _, _) in enumerate(nodes):
        if pressure is None:
            continue
        given, p0 = structure.node_starts[n]
        if given:
            starts[pressure] = _named([p0])
            continue
        known: set[str] = set()
        for c, (ports, _, inputs, _) in enumerate(comps):
            if any(j >= 0 and group.get(j) == group[n] for j in ports):
                known |= _named(inputs) | parameters[c]
                known |= set().union(*(_named([structure.node_starts[j][1]]) for j in ports if j >= 0))
        starts[pressure] = known
    return starts


def circuit_initial_dependencies(structure: CircuitStructure, methods: dict[str, float]) -> dict[str, set[str]]:
    """Known names of Initialization Mode (inputs, parameters) by initial unknown name (outputs,
    states, der(state)): the run-time dependencies, for the methods given and with the
    singular-perturbation nodes switched to lumped, with parameters entering as inputs of the
    components that read them and every state replaced by what its start value reads."""
    comps = structure.components
    parameters = [
        _named(structure.component_parameters[c])
        | _named(structure.circuit_parameters)
        | set().union(*(_named(structure.node_parameters[j]) for j in ports if j >= 0))
        for c, (ports, *_) in enumerate(comps)
    ]
    widened = CircuitStructure(
        nodes=structure.nodes,
        components=tuple(
            (ports, states, inputs + tuple(sorted(parameters[c])), outputs)
            for c, (ports, states, inputs, outputs) in enumerate(comps)
        ),
    )
    lumped = {**methods, **{m: 0.0 for _, m, _ in structure.nodes if m is not None}}
    built, switched = circuit_dependencies(widened, methods), circuit_dependencies(widened, lumped)
    starts = _start_knowns(structure, parameters)
    for states in (states for _, states, _, _ in comps):
        starts.update({name: set() for name in _named(states)})
    return {name: set().union(*(starts.get(k, {k}) for k in built[name] | switched.get(name, set()))) for name in built}


def _methods(table) -> dict[str, float]:
    return {v.name: v.start for v in table.variables if v.start is not None and v.type == "Integer"}


def table_dependencies(table) -> dict[str, set[str]] | None:
    """The dependencies of a table's outputs and derivatives (None: not known, every known)."""
    structure = table.structure
    if isinstance(structure, GivenStructure):
        return None if structure.runtime is None else {n: set(k) for n, k in structure.runtime.items()}
    if not isinstance(structure, CircuitStructure):
        return None
    return circuit_dependencies(structure, _methods(table))


def table_initial_dependencies(table) -> dict[str, set[str]] | None:
    """The dependencies of a table's initial unknowns (None: not known, every known)."""
    structure = table.structure
    if isinstance(structure, GivenStructure):
        return None if structure.initial is None else {n: set(k) for n, k in structure.initial.items()}
    if not isinstance(structure, CircuitStructure) or not structure.node_starts:
        return None
    return circuit_initial_dependencies(structure, _methods(table))
