"""The multibody Model: constant data read from a TOML model file.

The file describes the machine at its *reference pose* (all joint coordinates
zero) in global coordinates, metres and kilograms: bodies, a tree of joints,
markers (body-fixed points), force elements between markers, loads and cut
joints that close kinematic loops. The key-by-key format is MODEL_FILE_SCHEMA below
(docs/reference/model_file.md is generated from it); every key is checked here, and a bad file is
refused with one ModelFileError naming the file and the key.

The Model holds the data twice: as Python objects for people (names, lists of
dataclasses) and as flat numpy arrays in topological order for the C kernel
(``Model.arrays``), in the layout of ``mbs_model`` in kernel.h.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import CosimError

GROUND = "ground"
JOINT_TYPES = {"fixed": 0, "revolute": 1, "prismatic": 2}
CUT_TYPES = {"point": 0, "distance": 1}
CUT_ROWS = {"point": 3, "distance": 1}
EXTRA_TABLES = ("cosim",)  # top-level tables kept raw for other parts of hydrocosim
# The penalty defaults of the augmented-Lagrangian loop closure (docs/theory.md, "Closed loops"):
# alpha = 1e7, omega = 10 rad/s, xi = 1, 5 iterations.
LOOP_CLOSURE_DEFAULTS = {"alpha": 1e7, "omega": 10.0, "xi": 1.0, "al_iterations": 5}


@dataclass(frozen=True)
class Key:
    """One key of a model-file table: the validator reads ``required`` from it, the
    documentation (docs/reference/model_file.md, generated) every field."""
    required: bool
    unit: str = ""
    meaning: str = ""
    default: str = ""          # what an absent optional key means, or when it is required


# The accepted keys of every table of a multibody model file: load_model checks each table
# against this (an unknown key or a missing required one is a ModelFileError), and the model-file
# reference is generated from it, so the two cannot differ. [cosim] is cosim.machine.binding.BINDING_SCHEMA.
MODEL_FILE_SCHEMA: dict[str, dict[str, Key]] = {
    "model": {
        "name": Key(False, "", "name of the machine", "the file stem"),
        "description": Key(False, "", "free text", '""'),
        "gravity": Key(False, "m/s²", "gravitational acceleration, global", "[0, 0, −9.81]"),
    },
    "bodies": {
        "name": Key(True, "", "unique; `ground` is reserved for the fixed frame"),
        "mass": Key(True, "kg", "> 0"),
        "com": Key(True, "m", "centre of mass at the reference pose"),
        "inertia": Key(True, "kg m²", "`[Ixx, Iyy, Izz, Ixy, Ixz, Iyz]`: the tensor about the centre of mass in "
                       "global axes at the reference pose (entries of the matrix, products as they appear in it); "
                       "symmetric positive definite with I1 + I2 ≥ I3"),
    },
    "joints": {
        "name": Key(True, "", "unique; a revolute or prismatic joint's name is its coordinate's name"),
        "type": Key(True, "", "`revolute`, `prismatic` or `fixed`"),
        "parent": Key(True, "", "a body name or `ground`"),
        "child": Key(True, "", "the body this joint carries; each body has exactly one inboard joint"),
        "point": Key(False, "m", "a point on the axis at the reference pose", "required for revolute; else [0, 0, 0]"),
        "axis": Key(False, "", "direction (normalized on loading); positive coordinate = right-hand rotation "
                    "about it / translation along it", "required for revolute and prismatic; refused on fixed"),
        "initial": Key(False, "rad or m", "initial coordinate (`model.initial_z`)", "0; refused on fixed"),
        "initial_rate": Key(False, "rad/s or m/s", "initial rate (`model.initial_zd`)", "0; refused on fixed"),
    },
    "markers": {
        "name": Key(True, "", "unique among markers"),
        "body": Key(True, "", "the body it is fixed to (`ground` for a fixed point)"),
        "point": Key(True, "m", "its position at the reference pose"),
    },
    "spring_dampers": {
        "name": Key(True, "", "unique among force elements, loads and cut joints"),
        "from": Key(True, "", "a marker"),
        "to": Key(True, "", "a marker"),
        "stiffness": Key(False, "N/m", "≥ 0; tension = k (L − L0) + c L̇", "0"),
        "damping": Key(False, "N s/m", "≥ 0", "0"),
        "free_length": Key(False, "m", "L0 ≥ 0", "the reference-pose distance"),
    },
    "actuators": {
        "name": Key(True, "", "an external scalar force along the line from → to, positive pushes apart "
                    "(`sim.actuator_forces`); unique among force elements"),
        "from": Key(True, "", "a marker"),
        "to": Key(True, "", "a marker"),
        "closed_length": Key(True, "m", "> 0; pin-to-pin length at zero stroke"),
        "stroke": Key(True, "m", "> 0; the reference-pose length must lie in closed_length … closed_length + stroke"),
    },
    "loads": {
        "name": Key(True, "", "a constant load applied at a marker (writable at run time: `sim.loads`)"),
        "marker": Key(True, "", "the marker it acts at"),
        "force": Key(False, "N", "global", "[0, 0, 0]"),
        "torque": Key(False, "N m", "global", "[0, 0, 0]"),
    },
    "cut_joints": {
        "name": Key(True, "", "unique among force elements, loads and cut joints"),
        "type": Key(True, "", "`point`: the two markers coincide (3 equations); `distance`: their distance is "
                    "`length` (1 equation)"),
        "from": Key(True, "", "a marker"),
        "to": Key(True, "", "a marker on another body"),
        "length": Key(False, "m", "> 0; distance cut joints only (refused on a `point`)", "the reference-pose distance"),
    },
    "loop_closure": {
        "alpha": Key(False, "", "penalty factor of the cut joints (> 0): the Simulator's default for this machine "
                     "(an explicit argument wins); a heavy closed loop on the trapezoidal rule needs a larger one "
                     "(the multibody engine's \"Choosing α\")", "1e7"),
        "omega": Key(False, "rad/s", "Baumgarte frequency (> 0)", "10"),
        "xi": Key(False, "", "Baumgarte damping ratio (≥ 0)", "1"),
        "al_iterations": Key(False, "", "augmented-Lagrangian iterations per evaluation, a whole number ≥ 0", "5"),
    },
}
# Array-of-tables sections ([[bodies]]) and single tables ([model]).
ARRAY_TABLES = ("bodies", "joints", "markers", "spring_dampers", "actuators", "loads", "cut_joints")


def _keys(table: str) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(required, optional) key names of one table of MODEL_FILE_SCHEMA."""
    keys = MODEL_FILE_SCHEMA[table]
    return (tuple(k for k, v in keys.items() if v.required), tuple(k for k, v in keys.items() if not v.required))


class ModelFileError(CosimError, ValueError):
    """A model file that cannot describe a machine; the message names the file and the key."""

    def __init__(self, path: Path | str, key: str, message: str):
        self.path, self.key = str(path), key
        super().__init__(f"{path}: {key}: {message}")


@dataclass(frozen=True)
class Body:
    name: str
    mass: float                 # kg
    com: np.ndarray             # m, reference pose, global
    inertia: np.ndarray         # kg m^2, 3x3 about the centre of mass, global axes at the reference pose


@dataclass(frozen=True)
class Joint:
    name: str
    type: str                   # fixed | revolute | prismatic
    parent: str                 # body name or "ground"
    child: str
    point: np.ndarray           # m, a point of the axis at the reference pose
    axis: np.ndarray            # unit vector, reference pose
    initial: float              # rad or m
    initial_rate: float         # rad/s or m/s


@dataclass(frozen=True)
class Marker:
    name: str
    body: str                   # body name or "ground"
    point: np.ndarray           # m, reference pose


@dataclass(frozen=True)
class SpringDamper:
    name: str
    from_marker: str
    to_marker: str
    stiffness: float            # N/m
    damping: float              # N s/m
    free_length: float          # m


@dataclass(frozen=True)
class Actuator:
    """A force element whose scalar force along the line between two markers
    comes from outside (the hydraulic cylinder); positive pushes them apart."""
    name: str
    from_marker: str
    to_marker: str
    closed_length: float        # m, pin-to-pin length at zero stroke
    stroke: float               # m


@dataclass(frozen=True)
class Load:
    name: str
    marker: str
    force: np.ndarray           # N, global, constant
    torque: np.ndarray          # N m, global, constant


@dataclass(frozen=True)
class CutJoint:
    name: str
    type: str                   # point | distance
    from_marker: str
    to_marker: str
    length: float               # m (distance constraints)


@dataclass
class Model:
    """Constant data of a multibody system (Pinocchio's Model)."""
    name: str
    description: str
    source: str
    gravity: np.ndarray
    bodies: list[Body]          # topological order: a body's parent comes before it
    joints: list[Joint]         # joints[k] is the inboard joint of bodies[k]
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

class _Reader:
    """Typed access to one table of the file with errors that name the key."""

    def __init__(self, path: Path):
        self.path = path

    def fail(self, key: str, message: str):
        raise ModelFileError(self.path, key, message)

    def table(self, data: Any, key: str) -> dict:
        if not isinstance(data, dict):
            self.fail(key, f"must be a table, got {type(data).__name__}")
        return data

    def check_keys(self, data: dict, key: str, required: tuple[str, ...], optional: tuple[str, ...]):
        for k in data:
            if k not in required and k not in optional:
                allowed = ", ".join(required + optional)
                self.fail(f"{key}.{k}", f"unknown key; allowed keys here: {allowed}")
        for k in required:
            if k not in data:
                self.fail(f"{key}.{k}", "missing (required)")

    def number(self, data: dict, key: str, name: str, default: float | None = None,
               minimum: float | None = None, strictly: bool = False) -> float:
        if name not in data:
            if default is None:
                self.fail(f"{key}.{name}", "missing (required)")
            return float(default)
        value = data[name]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            self.fail(f"{key}.{name}", f"must be a finite number, got {value!r}")
        if minimum is not None and (value < minimum or (strictly and value == minimum)):
            relation = ">" if strictly else ">="
            self.fail(f"{key}.{name}", f"must be {relation} {minimum:g}, got {value!r}")
        return float(value)

    def vector(self, data: dict, key: str, name: str, default=None, unit: bool = False) -> np.ndarray:
        if name not in data:
            if default is None:
                self.fail(f"{key}.{name}", "missing (required): a list of 3 numbers")
            return np.array(default, dtype=float)
        value = data[name]
        if (not isinstance(value, list) or len(value) != 3
                or any(isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) for v in value)):
            self.fail(f"{key}.{name}", f"must be a list of 3 finite numbers, got {value!r}")
        vec = np.array(value, dtype=float)
        if unit:
            norm = np.linalg.norm(vec)
            if norm < 1e-12:
                self.fail(f"{key}.{name}", "must be a non-zero direction")
            vec = vec / norm
        return vec

    def string(self, data: dict, key: str, name: str, default: str | None = None) -> str:
        if name not in data:
            if default is None:
                self.fail(f"{key}.{name}", "missing (required): a string")
            return default
        value = data[name]
        if not isinstance(value, str) or not value:
            self.fail(f"{key}.{name}", f"must be a non-empty string, got {value!r}")
        return value

    def array_of_tables(self, doc: dict, name: str) -> list[dict]:
        value = doc.get(name, [])
        if not isinstance(value, list) or any(not isinstance(v, dict) for v in value):
            self.fail(name, f"must be an array of tables ([[{name}]])")
        return value


def _label(section: str, n: int, data: Any) -> str:
    """'bodies[2] (lift_boom)': the position of an entry and its name when it has one."""
    name = data.get("name") if isinstance(data, dict) else None
    return f"{section}[{n}] ({name})" if isinstance(name, str) and name else f"{section}[{n}]"


def _inertia_matrix(reader: _Reader, key: str, value: Any) -> np.ndarray:
    if (not isinstance(value, list) or len(value) != 6
            or any(isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) for v in value)):
        reader.fail(key, f"must be a list of 6 numbers [Ixx, Iyy, Izz, Ixy, Ixz, Iyz] in kg m^2, got {value!r}")
    xx, yy, zz, xy, xz, yz = (float(v) for v in value)
    J = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
    eig = np.linalg.eigvalsh(J)
    if eig[0] <= 0.0:
        reader.fail(key, f"inertia tensor must be symmetric positive definite; its eigenvalues are {eig.tolist()}")
    # a physical inertia satisfies the triangle inequality of its principal moments
    if eig[0] + eig[1] < eig[2] * (1 - 1e-9):
        reader.fail(key, f"principal moments {eig.tolist()} violate I1 + I2 >= I3: no mass distribution has them")
    return J


def load_model(path: str | Path) -> Model:
    """Read a multibody model file (TOML); raise ModelFileError naming the key on any defect."""
    path = Path(path)
    reader = _Reader(path)
    try:
        with open(path, "rb") as fh:
            doc = tomllib.load(fh)
    except FileNotFoundError:
        raise ModelFileError(path, "(file)", "no such file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ModelFileError(path, "(syntax)", f"not valid TOML: {exc}") from None

    top_keys = tuple(MODEL_FILE_SCHEMA)
    for k in doc:
        if k not in top_keys and k not in EXTRA_TABLES:
            reader.fail(k, f"unknown top-level key; allowed: {', '.join(top_keys + EXTRA_TABLES)}")
    head = reader.table(doc.get("model", {}), "model")
    reader.check_keys(head, "model", *_keys("model"))
    name = reader.string(head, "model", "name", default=path.stem)
    description = head.get("description", "")
    if not isinstance(description, str):
        reader.fail("model.description", "must be a string")
    gravity = reader.vector(head, "model", "gravity", default=[0.0, 0.0, -9.81])

    closure = reader.table(doc.get("loop_closure", {}), "loop_closure")
    reader.check_keys(closure, "loop_closure", *_keys("loop_closure"))
    loop_closure = {
        "alpha": reader.number(closure, "loop_closure", "alpha", LOOP_CLOSURE_DEFAULTS["alpha"], 0.0, strictly=True),
        "omega": reader.number(closure, "loop_closure", "omega", LOOP_CLOSURE_DEFAULTS["omega"], 0.0, strictly=True),
        "xi": reader.number(closure, "loop_closure", "xi", LOOP_CLOSURE_DEFAULTS["xi"], 0.0),
    }
    iterations = closure.get("al_iterations", LOOP_CLOSURE_DEFAULTS["al_iterations"])
    if isinstance(iterations, bool) or not isinstance(iterations, int) or iterations < 0:
        reader.fail("loop_closure.al_iterations", f"must be a whole number >= 0, got {iterations!r}")
    loop_closure["al_iterations"] = iterations

    names_seen: dict[str, set[str]] = {}

    def unique(kind: str, key: str, value: str):
        if value == GROUND:
            reader.fail(key, f"the name {GROUND!r} is reserved for the fixed frame")
        if value in names_seen.get(kind, set()):
            reader.fail(key, f"duplicate {kind} name {value!r}")
        names_seen.setdefault(kind, set()).add(value)

    bodies: dict[str, Body] = {}
    for n, data in enumerate(reader.array_of_tables(doc, "bodies")):
        key = _label("bodies", n, data)
        reader.check_keys(data, key, *_keys("bodies"))
        bname = reader.string(data, key, "name")
        unique("body", f"{key}.name", bname)
        mass = reader.number(data, key, "mass", minimum=0.0, strictly=True)
        com = reader.vector(data, key, "com")
        inertia = _inertia_matrix(reader, f"{key}.inertia", data["inertia"])
        bodies[bname] = Body(bname, mass, com, inertia)
    if not bodies:
        reader.fail("bodies", "the model needs at least one body ([[bodies]])")

    joints_by_child: dict[str, Joint] = {}
    for n, data in enumerate(reader.array_of_tables(doc, "joints")):
        key = _label("joints", n, data)
        reader.check_keys(data, key, *_keys("joints"))
        jname = reader.string(data, key, "name")
        unique("joint", f"{key}.name", jname)
        jtype = reader.string(data, key, "type")
        if jtype not in JOINT_TYPES:
            reader.fail(f"{key}.type", f"unknown joint type {jtype!r}; allowed: {', '.join(JOINT_TYPES)}")
        parent = reader.string(data, key, "parent")
        child = reader.string(data, key, "child")
        if parent != GROUND and parent not in bodies:
            reader.fail(f"{key}.parent", f"no body named {parent!r} (bodies: {', '.join(bodies)}, or {GROUND!r})")
        if child not in bodies:
            reader.fail(f"{key}.child", f"no body named {child!r} (bodies: {', '.join(bodies)})")
        if child == parent:
            reader.fail(f"{key}.child", "a joint cannot connect a body to itself")
        if child in joints_by_child:
            reader.fail(f"{key}.child", f"body {child!r} already has an inboard joint "
                        f"({joints_by_child[child].name!r}); close loops with [[cut_joints]]")
        if jtype == "revolute":
            point = reader.vector(data, key, "point")
            axis = reader.vector(data, key, "axis", unit=True)
        elif jtype == "prismatic":
            point = reader.vector(data, key, "point", default=[0.0, 0.0, 0.0])
            axis = reader.vector(data, key, "axis", unit=True)
        else:
            for k in ("axis", "initial", "initial_rate"):
                if k in data:
                    reader.fail(f"{key}.{k}", "a fixed joint has no axis and no coordinate")
            point = reader.vector(data, key, "point", default=[0.0, 0.0, 0.0])
            axis = np.array([0.0, 0.0, 1.0])
        initial = reader.number(data, key, "initial", default=0.0)
        initial_rate = reader.number(data, key, "initial_rate", default=0.0)
        joints_by_child[child] = Joint(jname, jtype, parent, child, point, axis, initial, initial_rate)

    for bname in bodies:
        if bname not in joints_by_child:
            reader.fail(f"bodies ({bname})", "the body has no inboard joint; connect it with a [[joints]] entry "
                        f"(child = {bname!r}; a 'fixed' joint to {GROUND!r} for a frame)")

    # topological order from the ground outwards; a cycle never reaches ground
    order: list[str] = []
    placed = {GROUND}
    remaining = list(bodies)
    while remaining:
        progressed = False
        for bname in list(remaining):
            if joints_by_child[bname].parent in placed:
                order.append(bname)
                placed.add(bname)
                remaining.remove(bname)
                progressed = True
        if not progressed:
            cycle = " -> ".join(f"{b} (joint {joints_by_child[b].name})" for b in remaining)
            reader.fail("joints", f"the joints form a cycle that does not reach {GROUND!r}: {cycle}. "
                        "The joint tree must be a tree rooted at ground; close loops with [[cut_joints]]")
    body_list = [bodies[b] for b in order]
    joint_list = [joints_by_child[b] for b in order]

    markers: dict[str, Marker] = {}
    for n, data in enumerate(reader.array_of_tables(doc, "markers")):
        key = _label("markers", n, data)
        reader.check_keys(data, key, *_keys("markers"))
        mname = reader.string(data, key, "name")
        unique("marker", f"{key}.name", mname)
        body = reader.string(data, key, "body")
        if body != GROUND and body not in bodies:
            reader.fail(f"{key}.body", f"no body named {body!r} (bodies: {', '.join(bodies)}, or {GROUND!r})")
        markers[mname] = Marker(mname, body, reader.vector(data, key, "point"))

    def marker_ref(data: dict, key: str, name: str) -> str:
        mname = reader.string(data, key, name)
        if mname not in markers:
            reader.fail(f"{key}.{name}", f"no marker named {mname!r} (markers: {', '.join(markers) or 'none'})")
        return mname

    def reference_distance(a: str, b: str) -> float:
        return float(np.linalg.norm(markers[b].point - markers[a].point))

    element_names: set[str] = set()

    def element_name(data: dict, key: str) -> str:
        ename = reader.string(data, key, "name")
        if ename in element_names:
            reader.fail(f"{key}.name", f"duplicate element name {ename!r}")
        element_names.add(ename)
        return ename

    springs = []
    for n, data in enumerate(reader.array_of_tables(doc, "spring_dampers")):
        key = _label("spring_dampers", n, data)
        reader.check_keys(data, key, *_keys("spring_dampers"))
        sname = element_name(data, key)
        a, b = marker_ref(data, key, "from"), marker_ref(data, key, "to")
        springs.append(SpringDamper(sname, a, b,
                                    reader.number(data, key, "stiffness", default=0.0, minimum=0.0),
                                    reader.number(data, key, "damping", default=0.0, minimum=0.0),
                                    reader.number(data, key, "free_length", default=reference_distance(a, b), minimum=0.0)))

    actuators = []
    for n, data in enumerate(reader.array_of_tables(doc, "actuators")):
        key = _label("actuators", n, data)
        reader.check_keys(data, key, *_keys("actuators"))
        aname = element_name(data, key)
        a, b = marker_ref(data, key, "from"), marker_ref(data, key, "to")
        closed = reader.number(data, key, "closed_length", minimum=0.0, strictly=True)
        stroke = reader.number(data, key, "stroke", minimum=0.0, strictly=True)
        length = reference_distance(a, b)
        if not closed <= length <= closed + stroke:
            reader.fail(key, f"pin-to-pin length at the reference pose {length:.4f} m is outside "
                        f"closed_length .. closed_length + stroke = {closed:.4f} .. {closed + stroke:.4f} m")
        actuators.append(Actuator(aname, a, b, closed, stroke))

    loads = []
    for n, data in enumerate(reader.array_of_tables(doc, "loads")):
        key = _label("loads", n, data)
        reader.check_keys(data, key, *_keys("loads"))
        lname = element_name(data, key)
        loads.append(Load(lname, marker_ref(data, key, "marker"),
                          reader.vector(data, key, "force", default=[0.0, 0.0, 0.0]),
                          reader.vector(data, key, "torque", default=[0.0, 0.0, 0.0])))

    cuts = []
    for n, data in enumerate(reader.array_of_tables(doc, "cut_joints")):
        key = _label("cut_joints", n, data)
        reader.check_keys(data, key, *_keys("cut_joints"))
        cname = element_name(data, key)
        ctype = reader.string(data, key, "type")
        if ctype not in CUT_TYPES:
            reader.fail(f"{key}.type", f"unknown cut-joint type {ctype!r}; allowed: {', '.join(CUT_TYPES)}")
        a, b = marker_ref(data, key, "from"), marker_ref(data, key, "to")
        if markers[a].body == markers[b].body:
            reader.fail(key, f"both markers are on {markers[a].body!r}: a cut joint must join two different bodies")
        if ctype == "distance":
            length = reader.number(data, key, "length", default=reference_distance(a, b), minimum=0.0, strictly=True)
        else:
            if "length" in data:
                reader.fail(f"{key}.length", "only distance cut joints have a length")
            length = 0.0
        cuts.append(CutJoint(cname, ctype, a, b, length))

    extra = {k: doc[k] for k in EXTRA_TABLES if k in doc}
    model = Model(name, description, str(path), gravity, body_list, joint_list, list(markers.values()),
                  springs, actuators, loads, cuts, extra, loop_closure=loop_closure)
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
        return np.ascontiguousarray(np.array(values, dtype=np.intc).reshape(-1) if len(values) else np.zeros(1, np.intc))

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
