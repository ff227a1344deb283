"""The schema of a multibody model file's mechanics tables (fmu_build.schema).

Keys, types, finite numbers, vectors, ranges and what each joint or cut-joint type takes are
checked here; what needs several tables (a joint's parent body, a marker a force element names,
the joint tree, an actuator's stroke at the reference pose) by ``cosim.multibody.model.load_model``
after the model, in the same message format. ``[cosim]`` is kept raw here and checked by
``cosim.binding.parse_binding``. The model-file reference (docs/reference/model_file.md) is
generated from these classes.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

import numpy as np
from pydantic import AfterValidator, Field, field_validator, model_validator

from fmu_build.schema import Name, NonNegative, Number, Positive, Table, Text, doc

GROUND = "ground"
MAX_ENTRIES = 1000  # entries of one array of tables (cosim.limits.MODEL_MAX_ELEMENTS): the kernel's arrays


def _vector(n: int, text: str) -> Any:
    def check(value: list[float]) -> list[float]:
        if len(value) != n:
            raise ValueError(f"has {len(value)} entries; allowed: {text}")
        return value

    return Annotated[list[Number], AfterValidator(check)]


Vector3 = _vector(3, "a list of 3 finite numbers")
Inertia6 = _vector(6, "a list of 6 finite numbers [Ixx, Iyy, Izz, Ixy, Ixz, Iyz] in kg m^2")


def _direction(value: list[float] | None) -> list[float] | None:
    if value is not None and float(np.linalg.norm(value)) < 1e-12:
        raise ValueError("must be a non-zero direction")
    return value


Direction = Annotated[Vector3, AfterValidator(_direction)]
ZERO = (0.0, 0.0, 0.0)


def _not_ground(value: str) -> str:
    if value == GROUND:
        raise ValueError(f"the name {GROUND!r} is reserved for the fixed frame")
    return value


EntryName = Annotated[Name, AfterValidator(_not_ground)]


class ModelHead(Table):
    name: Name | None = doc("name of the machine", default_text="the file stem", default=None)
    description: Text = doc("free text", default_text='""', default="")
    gravity: Vector3 = doc(
        "gravitational acceleration, global", "m/s²", "[0, 0, −9.81]", default_factory=lambda: [0.0, 0.0, -9.81]
    )


class BodyEntry(Table):
    name: EntryName = doc("unique; `ground` is reserved for the fixed frame")
    mass: Positive = doc("its mass", "kg")
    com: Vector3 = doc("centre of mass at the reference pose", "m")
    inertia: Inertia6 = doc(
        "`[Ixx, Iyy, Izz, Ixy, Ixz, Iyz]`: the tensor about the centre of mass in global axes "
        "at the reference pose (entries of the matrix, products as they appear in it); "
        "symmetric positive definite with I1 + I2 ≥ I3",
        "kg m²",
    )

    @field_validator("inertia")
    @classmethod
    def _physical(cls, value: list[float]) -> list[float]:
        eig = np.linalg.eigvalsh(inertia_matrix(value))
        if eig[0] <= 0.0:
            raise ValueError(f"inertia tensor must be symmetric positive definite; its eigenvalues are {eig.tolist()}")
        # a physical inertia satisfies the triangle inequality of its principal moments
        if eig[0] + eig[1] < eig[2] * (1 - 1e-9):
            raise ValueError(f"principal moments {eig.tolist()} violate I1 + I2 >= I3: no mass distribution has them")
        return value


def inertia_matrix(value: list[float]) -> np.ndarray:
    xx, yy, zz, xy, xz, yz = (float(v) for v in value)
    return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])


class JointEntry(Table):
    name: EntryName = doc("unique; a revolute or prismatic joint's name is its coordinate's name")
    type: Literal["revolute", "prismatic", "fixed"] = doc("the joint type")
    parent: Name = doc("a body name or `ground`")
    child: Name = doc("the body this joint carries; each body has exactly one inboard joint")
    point: Vector3 | None = doc(
        "a point on the axis at the reference pose", "m", "required for revolute; else [0, 0, 0]", default=None
    )
    axis: Direction | None = doc(
        "direction (normalized on loading); positive coordinate = right-hand rotation about it / translation along it",
        "",
        "required for revolute and prismatic; refused on fixed",
        default=None,
    )
    initial: Number | None = doc(
        "initial coordinate (`model.initial_z`)", "rad or m", "0; refused on fixed", default=None
    )
    initial_rate: Number | None = doc(
        "initial rate (`model.initial_zd`)", "rad/s or m/s", "0; refused on fixed", default=None
    )

    @model_validator(mode="after")
    def _keys_of_its_type(self) -> JointEntry:
        if self.child == self.parent:
            raise ValueError("a joint cannot connect a body to itself (child = parent)")
        if self.type == "fixed":
            given = [k for k in ("axis", "initial", "initial_rate") if getattr(self, k) is not None]
            if given:
                raise ValueError(f"a fixed joint has no axis and no coordinate ({', '.join(given)} given)")
        elif self.axis is None:
            raise ValueError(f"a {self.type} joint needs 'axis'")
        if self.type == "revolute" and self.point is None:
            raise ValueError("a revolute joint needs 'point'")
        return self


class MarkerEntry(Table):
    name: Name = doc("unique among markers")
    body: Name = doc("the body it is fixed to (`ground` for a fixed point)")
    point: Vector3 = doc("its position at the reference pose", "m")


class SpringDamperEntry(Table):
    name: Name = doc("unique among force elements, loads and cut joints")
    from_: Name = doc("a marker", alias="from")
    to: Name = doc("a marker")
    stiffness: NonNegative = doc("tension = k (L − L0) + c L̇", "N/m", "0", default=0.0)
    damping: NonNegative = doc("c", "N s/m", "0", default=0.0)
    free_length: NonNegative | None = doc("L0", "m", "the reference-pose distance", default=None)


class ActuatorEntry(Table):
    name: Name = doc(
        "an external scalar force along the line from → to, positive pushes apart "
        "(`sim.actuator_forces`); unique among force elements"
    )
    from_: Name = doc("a marker", alias="from")
    to: Name = doc("a marker")
    closed_length: Positive = doc("pin-to-pin length at zero stroke", "m")
    stroke: Positive = doc("the reference-pose length must lie in closed_length … closed_length + stroke", "m")


class LoadEntry(Table):
    name: Name = doc("a constant load applied at a marker (writable at run time: `sim.loads`)")
    marker: Name = doc("the marker it acts at")
    force: Vector3 = doc("global", "N", "[0, 0, 0]", default_factory=lambda: list(ZERO))
    torque: Vector3 = doc("global", "N m", "[0, 0, 0]", default_factory=lambda: list(ZERO))


class CutJointEntry(Table):
    name: Name = doc("unique among force elements, loads and cut joints")
    type: Literal["point", "distance"] = doc(
        "`point`: the two markers coincide (3 equations); `distance`: their distance is `length` (1 equation)"
    )
    from_: Name = doc("a marker", alias="from")
    to: Name = doc("a marker on another body")
    length: Positive | None = doc(
        "distance cut joints only (refused on a `point`)", "m", "the reference-pose distance", default=None
    )

    @model_validator(mode="after")
    def _length_of_distance_only(self) -> CutJointEntry:
        if self.type == "point" and self.length is not None:
            raise ValueError("only distance cut joints have a length")
        return self


class LoopClosure(Table):
    alpha: Positive = doc(
        "penalty factor of the cut joints: the Simulator's default for this machine (an "
        "explicit argument wins); a heavy closed loop on the trapezoidal rule needs a larger "
        'one (the multibody engine\'s "Choosing α")',
        "",
        "1e7",
        default=1e7,
    )
    omega: Positive = doc("Baumgarte frequency", "rad/s", "10", default=10.0)
    xi: NonNegative = doc("Baumgarte damping ratio", "", "1", default=1.0)
    al_iterations: Annotated[int, Field(ge=0, le=1000)] = doc(
        "augmented-Lagrangian iterations per evaluation", "", "5", default=5
    )


def _entries(meaning: str) -> Any:
    return doc(meaning, default_factory=list, max_length=MAX_ENTRIES)


class ModelFile(Table):
    """A multibody model file: the machine at its reference pose, and its binding [cosim]."""

    model: ModelHead = doc("the machine's name and gravity", default_factory=ModelHead)
    bodies: list[BodyEntry] = doc("the rigid bodies", min_length=1, max_length=MAX_ENTRIES)
    joints: list[JointEntry] = _entries("the tree of joints, one inboard joint per body")
    markers: list[MarkerEntry] = _entries("body-fixed points")
    spring_dampers: list[SpringDamperEntry] = _entries("springs and dampers between markers")
    actuators: list[ActuatorEntry] = _entries("drives whose force comes from outside (cylinders)")
    loads: list[LoadEntry] = _entries("constant loads at markers")
    cut_joints: list[CutJointEntry] = _entries("joints that close kinematic loops")
    loop_closure: LoopClosure = doc("the cut joints' penalty settings", default_factory=LoopClosure)
    cosim: dict[str, Any] | None = doc("the binding to the FMUs (cosim.binding, below)", default=None)


# the tables in file order; the arrays of tables ([[bodies]]) rather than single tables ([model])
ARRAY_TABLES = ("bodies", "joints", "markers", "spring_dampers", "actuators", "loads", "cut_joints")
SECTIONS: dict[str, type[Table]] = {
    "model": ModelHead,
    "bodies": BodyEntry,
    "joints": JointEntry,
    "markers": MarkerEntry,
    "spring_dampers": SpringDamperEntry,
    "actuators": ActuatorEntry,
    "loads": LoadEntry,
    "cut_joints": CutJointEntry,
    "loop_closure": LoopClosure,
}

__all__ = ["ARRAY_TABLES", "GROUND", "MAX_ENTRIES", "SECTIONS", "ModelFile", "inertia_matrix"]
