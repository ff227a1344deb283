"""The multibody Model: constant data read from a TOML model file.

The file describes the machine at its *reference pose* (all joint coordinates
zero) in global coordinates, metres and kilograms: bodies, a tree of joints,
markers (body-fixed points), force elements between markers, loads and cut
joints that close kinematic loops. The key-by-key format is the schema in
``cosim.multibody.model_schema`` (docs/reference/model_file.md is generated from it); keys, types
and ranges are checked there, what needs several tables here, and a bad file is refused with one
ModelFileError naming the file and the key path, in the one message format of fmu_build.schema.

The Model holds the data twice: as Python objects for people (names, lists of
dataclasses) and as flat numpy arrays in topological order for the C kernel
(``Model.arrays``), in the layout of ``mbs_model`` in kernel.h.
"""

from __future__ import annotations

import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fmu_build import schema

from ..errors import CosimError
from .model_schema import ARRAY_TABLES, GROUND, SECTIONS, ZERO, ModelFile, inertia_matrix

JOINT_TYPES = {"fixed": 0, "revolute": 1, "prismatic": 2}
CUT_TYPES = {"point": 0, "distance": 1}
CUT_ROWS = {"point": 3, "distance": 1}
EXTRA_TABLES = ("cosim",)  # top-level tables kept raw for other parts of hydrocosim
__all__ = [
    "ARRAY_TABLES",
    "GROUND",
    "SECTIONS",
    "Actuator",
    "Body",
    "CutJoint",
    "Joint",
    "Load",
    "Marker",
    "Model",
    "ModelFileError",
    "SpringDamper",
    "load_model",
]
# The penalty defaults of the augmented-Lagrangian loop closure (docs/theory.md, "Closed loops"):
# alpha = 1e7, omega = 10 rad/s, xi = 1, 5 iterations.
LOOP_CLOSURE_DEFAULTS = {"alpha": 1e7, "omega": 10.0, "xi": 1.0, "al_iterations": 5}


class ModelFileError(CosimError, ValueError):
    """A model file that cannot describe a machine; the message names the file and the key."""

    def __init__(self, path: Path | str, key: str, message: str, whole: bool = False):
        self.path, self.key = str(path), key
        super().__init__(message if whole else schema.message(path, key, message))


@dataclass(frozen=True)
class Body:
    name: str
    mass: float  # kg
    com: np.ndarray  # m, reference pose, global
    inertia: np.ndarray  # kg m^2, 3x3 about the centre of mass, global axes at the reference pose


@dataclass(frozen=True)
class Joint:
    name: str
    type: str  # fixed | revolute | prismatic
    parent: str  # body name or "ground"
    child: str
    point: np.ndarray  # m, a point of the axis at the reference pose
    axis: np.ndarray  # unit vector, reference pose
    initial: float  # rad or m
    initial_rate: float  # rad/s or m/s


@dataclass(frozen=True)
class Marker:
    name: str
    body: str  # body name or "ground"
    point: np.ndarray  # m, reference pose


@dataclass(frozen=True)
class SpringDamper:
    name: str
    from_marker: str
    to_marker: str
    stiffness: float  # N/m
    damping: float  # N s/m
    free_length: float  # m


@dataclass(frozen=True)
class Actuator:
    """A force element whose scalar force along the line between two markers
    comes from outside (the hydraulic cylinder); positive pushes them apart."""

    name: str
    from_marker: str
    to_marker: str
    closed_length: float  # m, pin-to-pin length at zero stroke
    stroke: float  # m


@dataclass(frozen=True)
class Load:
    name: str
    marker: str
    force: np.ndarray  # N, global, constant
    torque: np.ndarray  # N m, global, constant


@dataclass(frozen=True)
class CutJoint:
    name: str
    type: str  # point | distance
    from_marker: str
    to_marker: str
    length: float  # m (distance constraints)


@dataclass
class Model:
    """Constant data of a multibody system (Pinocchio's Model)."""

    name: str
    description: str
    source: str
    gravity: np.ndarray
    bodies: list[Body]  # topological order: a body's parent comes before it
    joints: list[Joint]  # joints[k] is the inboard joint of bodies[k]
    markers: list[Marker]
    spring_dampers: list[SpringDamper]
    actuators: list[Actuator]
    loads: list[Load]
    cut_joints: list[CutJoint]
    extra: dict[str, Any] = field(default_factory=dict)
    arrays: dict[str, np.ndarray] = field(default_factory=dict, repr=False)
    # Penalty / augmented-Lagrangian settings of the cut joints ([loop_closure] in the
    # file): they belong to the machine, since a workable alpha scales with its masses
    # (r = alpha h^2/4 |Phi_z|^2 / M must be large for the trapezoidal rule).
    loop_closure: dict[str, float] = field(default_factory=lambda: dict(LOOP_CLOSURE_DEFAULTS))

    @property
    def body_names(self) -> list[str]:
        return [b.name for b in self.bodies]

    @property
    def coordinate_names(self) -> list[str]:
        return [j.name for j in self.joints if j.type != "fixed"]

    @property
    def n_dof(self) -> int:
        return len(self.coordinate_names)

    @property
    def actuator_names(self) -> list[str]:
        return [a.name for a in self.actuators]

    @property
    def marker_names(self) -> list[str]:
        return [m.name for m in self.markers]

    @property
    def n_cut_rows(self) -> int:
        return sum(CUT_ROWS[c.type] for c in self.cut_joints)

    @property
    def initial_z(self) -> np.ndarray:
        return np.array([j.initial for j in self.joints if j.type != "fixed"], dtype=float)

    @property
    def initial_zd(self) -> np.ndarray:
        return np.array([j.initial_rate for j in self.joints if j.type != "fixed"], dtype=float)

    def coordinate_index(self, name: str) -> int:
        try:
            return self.coordinate_names.index(name)
        except ValueError:
            raise KeyError(f"no joint coordinate {name!r}; coordinates: {', '.join(self.coordinate_names)}") from None

    def drive_index(self, actuator: str | None = None, joint: str | None = None) -> int:
        """Position of a drive in the Simulator's drive arrays (drive_forces, drive_positions,
        drive_rates; kernel.h, Drives): an actuator's index, or n_actuators + the index of a
        joint's coordinate."""
        if (actuator is None) == (joint is None):
            raise ValueError("drive_index takes one of actuator= or joint=")
        if actuator is not None:
            return self.actuator_index(actuator)
        return len(self.actuators) + self.coordinate_index(joint)

    def actuator_index(self, name: str) -> int:
        try:
            return self.actuator_names.index(name)
        except ValueError:
            raise KeyError(f"no actuator {name!r}; actuators: {', '.join(self.actuator_names)}") from None


# ---------------------------------------------------------------- reading


def _fail(path: Path, key: str, what: str, allowed: str | None = None) -> typing.NoReturn:
    schema.fail(path, key, what, allowed, error=lambda text: ModelFileError(path, key, text, whole=True))


class _Names:
    """Unique names per kind, in the one message format."""

    def __init__(self, path: Path):
        self.path, self.seen = path, {}

    def add(self, kind: str, key: str, name: str) -> str:
        if name in self.seen.setdefault(kind, set()):
            _fail(self.path, key, f"duplicate {kind} name {name!r}", f"a name not used by another {kind}")
        self.seen[kind].add(name)
        return name


def _bodies(path: Path, entries, names: _Names) -> dict[str, Body]:
    bodies = {}
    for n, b in enumerate(entries):
        names.add("body", f"bodies[{n}].name", b.name)
        bodies[b.name] = Body(b.name, b.mass, np.array(b.com, dtype=float), inertia_matrix(b.inertia))
    return bodies


def _joints(path: Path, entries, bodies: dict[str, Body], names: _Names) -> dict[str, Joint]:
    """The inboard joint of every body, by the body's name."""
    known = f"{', '.join(bodies)}, or {GROUND!r}"
    by_child: dict[str, Joint] = {}
    for n, j in enumerate(entries):
        key = f"joints[{n}]"
        names.add("joint", f"{key}.name", j.name)
        if j.parent != GROUND and j.parent not in bodies:
            _fail(path, f"{key}.parent", f"no body named {j.parent!r}", known)
        if j.child not in bodies:
            _fail(path, f"{key}.child", f"no body named {j.child!r}", ", ".join(bodies))
        if j.child in by_child:
            _fail(
                path,
                f"{key}.child",
                f"body {j.child!r} already has an inboard joint ({by_child[j.child].name!r})",
                "one inboard joint per body; close loops with [[cut_joints]]",
            )
        axis = np.array(j.axis if j.axis is not None else [0.0, 0.0, 1.0], dtype=float)
        by_child[j.child] = Joint(
            j.name,
            j.type,
            j.parent,
            j.child,
            np.array(j.point or ZERO, dtype=float),
            axis / np.linalg.norm(axis),
            j.initial or 0.0,
            j.initial_rate or 0.0,
        )
    for n, name in enumerate(bodies):
        if name not in by_child:
            _fail(
                path,
                f"bodies[{n}]",
                f"the body {name!r} has no inboard joint",
                f"a [[joints]] entry with child = {name!r} (a 'fixed' joint to {GROUND!r} for a frame)",
            )
    return by_child


def _topological(path: Path, bodies: dict[str, Body], by_child: dict[str, Joint]) -> list[str]:
    """The bodies from the ground outwards; a cycle never reaches ground."""
    order: list[str] = []
    placed = {GROUND}
    remaining = list(bodies)
    while remaining:
        progressed = False
        for b in list(remaining):  # a body placed in this pass can carry the next one (the kernel's order)
            if by_child[b].parent in placed:
                order.append(b)
                placed.add(b)
                remaining.remove(b)
                progressed = True
        if not progressed:
            cycle = " -> ".join(f"{b} (joint {by_child[b].name})" for b in remaining)
            _fail(
                path,
                "joints",
                f"the joints form a cycle that does not reach {GROUND!r}: {cycle}",
                "a tree rooted at ground; close loops with [[cut_joints]]",
            )
    return order


def _elements(path: Path, doc: ModelFile, markers: dict[str, Marker], names: _Names) -> tuple[list, ...]:
    """The spring-dampers, actuators, loads and cut joints, their markers checked."""

    def marker(key: str, name: str) -> str:
        if name not in markers:
            _fail(path, key, f"no marker named {name!r}", ", ".join(markers) or "none defined")
        return name

    def distance(a: str, b: str) -> float:
        return float(np.linalg.norm(markers[b].point - markers[a].point))

    springs, actuators, loads, cuts = [], [], [], []
    for n, s in enumerate(doc.spring_dampers):
        key = f"spring_dampers[{n}]"
        names.add("element", f"{key}.name", s.name)
        a, b = marker(f"{key}.from", s.from_), marker(f"{key}.to", s.to)
        length = distance(a, b) if s.free_length is None else s.free_length
        springs.append(SpringDamper(s.name, a, b, s.stiffness, s.damping, length))
    for n, s in enumerate(doc.actuators):
        key = f"actuators[{n}]"
        names.add("element", f"{key}.name", s.name)
        a, b = marker(f"{key}.from", s.from_), marker(f"{key}.to", s.to)
        length = distance(a, b)
        if not s.closed_length <= length <= s.closed_length + s.stroke:
            _fail(
                path,
                key,
                f"pin-to-pin length at the reference pose {length:.4f} m is outside its stroke",
                f"closed_length .. closed_length + stroke = {s.closed_length:.4f} .. "
                f"{s.closed_length + s.stroke:.4f} m",
            )
        actuators.append(Actuator(s.name, a, b, s.closed_length, s.stroke))
    for n, s in enumerate(doc.loads):
        names.add("element", f"loads[{n}].name", s.name)
        loads.append(
            Load(
                s.name,
                marker(f"loads[{n}].marker", s.marker),
                np.array(s.force, dtype=float),
                np.array(s.torque, dtype=float),
            )
        )
    for n, s in enumerate(doc.cut_joints):
        key = f"cut_joints[{n}]"
        names.add("element", f"{key}.name", s.name)
        a, b = marker(f"{key}.from", s.from_), marker(f"{key}.to", s.to)
        if markers[a].body == markers[b].body:
            _fail(path, key, f"both markers are on {markers[a].body!r}", "markers on two different bodies")
        length = 0.0 if s.type == "point" else distance(a, b) if s.length is None else s.length
        if s.type == "distance" and length <= 0.0:
            _fail(path, f"{key}.length", "the markers coincide at the reference pose", "a length > 0")
        cuts.append(CutJoint(s.name, s.type, a, b, length))
    return springs, actuators, loads, cuts


def load_model(path: str | Path) -> Model:
    """Read a multibody model file (TOML); raise ModelFileError naming the key on any defect."""
    path = Path(path)
    doc = schema.load(path, ModelFile, lambda text: ModelFileError(path, "", text, whole=True), "model file")
    names = _Names(path)
    bodies = _bodies(path, doc.bodies, names)
    by_child = _joints(path, doc.joints, bodies, names)
    order = _topological(path, bodies, by_child)
    markers: dict[str, Marker] = {}
    for n, m in enumerate(doc.markers):
        names.add("marker", f"markers[{n}].name", m.name)
        if m.body != GROUND and m.body not in bodies:
            _fail(path, f"markers[{n}].body", f"no body named {m.body!r}", f"{', '.join(bodies)}, or {GROUND!r}")
        markers[m.name] = Marker(m.name, m.body, np.array(m.point, dtype=float))
    springs, actuators, loads, cuts = _elements(path, doc, markers, names)
    extra = {"cosim": doc.cosim} if doc.cosim is not None else {}
    model = Model(
        doc.model.name or path.stem,
        doc.model.description,
        str(path),
        np.array(doc.model.gravity, float),
        [bodies[b] for b in order],
        [by_child[b] for b in order],
        list(markers.values()),
        springs,
        actuators,
        loads,
        cuts,
        extra,
        loop_closure=doc.loop_closure.model_dump(),
    )
    model.arrays = _flatten(model)
    return model


def _flatten(model: Model) -> dict[str, np.ndarray]:
    """The flat arrays of mbs_model (kernel.h), bodies in topological order."""
    body_index = {b.name: k for k, b in enumerate(model.bodies)}
    body_index[GROUND] = -1
    marker_index = {m.name: k for k, m in enumerate(model.markers)}
    dof = []
    n = 0
    for j in model.joints:
        if j.type == "fixed":
            dof.append(-1)
        else:
            dof.append(n)
            n += 1
    rows = []
    r = 0
    for c in model.cut_joints:
        rows.append(r)
        r += CUT_ROWS[c.type]

    def ints(values):
        return np.ascontiguousarray(
            np.array(values, dtype=np.intc).reshape(-1) if len(values) else np.zeros(1, np.intc)
        )

    def reals(values, width):
        arr = np.array(values, dtype=float).reshape(-1)
        return np.ascontiguousarray(arr if arr.size else np.zeros(max(width, 1)))

    return {
        "parent": ints([body_index[j.parent] for j in model.joints]),
        "joint_type": ints([JOINT_TYPES[j.type] for j in model.joints]),
        "dof_of_body": ints(dof),
        "joint_point": reals([j.point for j in model.joints], 3),
        "joint_axis": reals([j.axis for j in model.joints], 3),
        "mass": reals([b.mass for b in model.bodies], 1),
        "com": reals([b.com for b in model.bodies], 3),
        "inertia": reals([b.inertia for b in model.bodies], 9),
        "marker_body": ints([body_index[m.body] for m in model.markers]),
        "marker_point": reals([m.point for m in model.markers], 3),
        "spring_marker": ints([[marker_index[s.from_marker], marker_index[s.to_marker]] for s in model.spring_dampers]),
        "spring_param": reals([[s.stiffness, s.damping, s.free_length] for s in model.spring_dampers], 3),
        "actuator_marker": ints([[marker_index[a.from_marker], marker_index[a.to_marker]] for a in model.actuators]),
        "load_marker": ints([marker_index[lo.marker] for lo in model.loads]),
        "load_value": reals([np.concatenate([lo.force, lo.torque]) for lo in model.loads], 6),
        "cut_type": ints([CUT_TYPES[c.type] for c in model.cut_joints]),
        "cut_marker": ints([[marker_index[c.from_marker], marker_index[c.to_marker]] for c in model.cut_joints]),
        "cut_length": reals([c.length for c in model.cut_joints], 1),
        "cut_row": ints(rows),
    }
