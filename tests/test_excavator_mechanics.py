"""The excavator's mechanics (models/excavator.toml), checked without its hydraulics
(the excavator-hydraulics FMU is the hydraulics team's): the engine's static cylinder
forces against moment balances about each joint written here from the file's masses
and points, the slew axis free of gravity torque, the strokes over the working range,
the pressures the assumed bores need, and the [cosim] binding's names."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

from cosim.machine.binding import binding_of
from cosim.multibody import Simulator, load_model
from hydrocosim_models import model_path

PATH = model_path("excavator")
DATA = tomllib.loads(PATH.read_text())
G = 9.81
# the bores the file's comments assume for the hydraulics (bore, rod diameter), m
BORES = {"boom": (0.080, 0.045), "arm": (0.070, 0.040), "bucket": (0.060, 0.035)}
P_TANK = 1e5  # Pa abs
P_SUPPLY = 200e5  # Pa abs
# downstream bodies of each joint, and the cylinder that crosses it (its other pin upstream)
SUBTREE = {"boom_joint": ["boom", "arm", "bucket"], "arm_joint": ["arm", "bucket"], "bucket_joint": ["bucket"]}
CROSSING = {"boom_joint": "boom", "arm_joint": "arm", "bucket_joint": "bucket"}


def by_name(section):
    return {e["name"]: e for e in DATA[section]}


BODIES, JOINTS, MARKERS, ACTUATORS = by_name("bodies"), by_name("joints"), by_name("markers"), by_name("actuators")


def cross_z(r, f):
    return r[0] * f[1] - r[1] * f[0]


def hand_static_forces():
    """Planar statics at the reference pose (slew angle 0: every point in the x-y plane).
    About joint j: sum of the weights' moments of the bodies beyond j plus the moment of the
    one cylinder crossing j (force F along its unit vector e from barrel to rod pin, acting
    on the rod pin) is zero: F (r_rod − r_j) × e = −Σ m g (r_G − r_j) × (0, −1)."""
    forces = {}
    for joint, bodies in SUBTREE.items():
        pivot = np.array(JOINTS[joint]["point"][:2])
        weight = sum(
            cross_z(np.array(BODIES[b]["com"][:2]) - pivot, np.array([0.0, -BODIES[b]["mass"] * G])) for b in bodies
        )
        act = ACTUATORS[CROSSING[joint]]
        p = np.array(MARKERS[act["from"]]["point"][:2])
        q = np.array(MARKERS[act["to"]]["point"][:2])
        e = (q - p) / np.linalg.norm(q - p)
        forces[CROSSING[joint]] = -weight / cross_z(q - pivot, e)
    return forces


@pytest.fixture(scope="module")
def model():
    return load_model(PATH)


def test_the_arm_is_planar_at_slew_zero_and_the_slew_axis_vertical(model):
    for section in ("bodies",):
        for b in DATA[section]:
            assert b["com"][2] == 0.0
    for m in DATA["markers"]:
        assert m["point"][2] == 0.0
    assert JOINTS["slew_joint"]["axis"] == [0.0, 1.0, 0.0] and DATA["model"]["gravity"] == [0.0, -G, 0.0]
    for j in ("boom_joint", "arm_joint", "bucket_joint"):
        assert JOINTS[j]["axis"] == [0.0, 0.0, 1.0]


def test_static_cylinder_forces_match_moment_balances_by_hand(model):
    sim = Simulator(model)
    engine = sim.static_actuator_forces(model.initial_z)
    hand = hand_static_forces()
    for name, force in hand.items():
        assert engine[model.actuator_index(name)] == pytest.approx(force, rel=1e-10)
    # every cylinder holds its load pushing (compression, on the piston side)
    assert all(f > 0 for f in hand.values())
    # and the pose stays put under those forces
    sim.actuator_forces[:] = engine
    assert np.max(np.abs(sim.accelerations(sim.z, sim.zd))) < 1e-10


@pytest.mark.parametrize("slew", [0.0, 0.7, -2.0])
def test_the_slew_axis_carries_no_gravity_torque(model, slew):
    """Gravity is parallel to the slew axis: its moment about it vanishes at every slew
    angle, and turning the arm about the vertical leaves the cylinder forces unchanged."""
    sim = Simulator(model)
    z = model.initial_z.copy()
    z[model.coordinate_index("slew_joint")] = slew
    held = sim.static_actuator_forces(z, joints=["slew_joint"])
    cylinders, slew_torque = held[:3], held[3]
    assert abs(slew_torque) < 1e-9 * np.max(np.abs(cylinders))  # N m against kN
    hand = hand_static_forces()
    for name, force in hand.items():
        assert cylinders[model.actuator_index(name)] == pytest.approx(force, rel=1e-10)
    # the slew coordinate's generalized gravity force itself, without any drive
    Q = sim.generalized_forces(z, np.zeros(model.n_dof), np.zeros(3))
    assert abs(Q[model.coordinate_index("slew_joint")]) < 1e-9 * np.max(np.abs(Q))


def test_piston_pressures_at_rest_are_far_below_the_supply():
    """p_A A_A − p_B A_B = F with the rod side at tank pressure, for the assumed bores."""
    for name, force in hand_static_forces().items():
        bore, rod = BORES[name]
        area_a = np.pi * bore**2 / 4
        area_b = area_a - np.pi * rod**2 / 4
        p_a = (force + P_TANK * area_b) / area_a
        assert P_TANK < p_a < 0.25 * P_SUPPLY, (name, p_a)


WORKING_RANGE = {
    "boom_joint": (-0.5, 0.6),
    "arm_joint": (-0.6, 0.9),
    "bucket_joint": (-1.2, 0.9),
}  # rad, models/excavator.toml


@pytest.mark.parametrize("joint", list(WORKING_RANGE))
def test_each_stroke_covers_its_joint_working_range(model, joint):
    """Over the stated working range of each joint (the others at the reference pose) the
    cylinder crossing it stays within closed_length … closed_length + stroke, and reaches
    both ends of the range (its length is monotonic there: one pose per stroke)."""
    sim = Simulator(model)
    k = model.coordinate_index(joint)
    a = model.actuator_index(CROSSING[joint])
    act = model.actuators[a]
    lengths = []
    for angle in np.linspace(*WORKING_RANGE[joint], 41):
        z = model.initial_z.copy()
        z[k] = angle
        sim.set_state(z)
        lengths.append(sim.actuator_length[a])
    lengths = np.array(lengths)
    assert np.all(lengths >= act.closed_length) and np.all(lengths <= act.closed_length + act.stroke)
    steps = np.diff(lengths)
    assert np.all(steps > 0) or np.all(steps < 0)


def test_cylinder_lengths_at_rest_are_the_planar_pin_distances(model):
    sim = Simulator(model)
    for act in DATA["actuators"]:
        p = np.array(MARKERS[act["from"]]["point"])
        q = np.array(MARKERS[act["to"]]["point"])
        assert sim.actuator_length[model.actuator_index(act["name"])] == pytest.approx(np.linalg.norm(q - p), rel=1e-12)


def test_the_binding_names_the_excavator_hydraulics(model):
    b = binding_of(model, PATH)
    assert b.fmu == "excavator-hydraulics" and b.macro_step == 1e-3 and b.duration == 10.0
    linear = {a.actuator: a for a in b.actuators if not a.rotary}
    for name in ("boom", "arm", "bucket"):
        a = linear[name]
        assert (a.stroke, a.rate, a.force, a.command, a.stroke_parameter) == (
            f"{name}.x",
            f"{name}.v",
            f"{name}.F",
            f"{name}_valve.u",
            f"{name}.stroke",
        )
        assert a.pressures == (f"{name}_A.p", f"{name}_B.p")
        assert (a.equilibrium.push, a.equilibrium.pull, a.equilibrium.other) == (
            f"{name}_A.p0",
            f"{name}_B.p0",
            "tank.p",
        )
    (slew,) = [a for a in b.actuators if a.rotary]
    assert (slew.joint, slew.stroke, slew.rate, slew.force, slew.command) == (
        "slew_joint",
        "slew.angle",
        "slew.speed",
        "slew.T",
        "slew_valve.u",
    )
    assert slew.pressures == ("slew_A.p", "slew_B.p")
    assert set(b.record) == {p for a in b.actuators for p in a.pressures} | {"supply.p"}
    assert (b.limits.min_pressure, b.limits.relief_pressure) == ("oil.cavitationPressure", "relief.crackingPressure")


def test_the_coupling_layout_of_the_excavator(model):
    """What the master will exchange once the FMU exists: the drive positions of the three
    cylinders and the slew joint are one contiguous block (the master's no-copy path)."""
    b = binding_of(model, PATH)
    index = [
        model.drive_index(joint=a.joint) if a.rotary else model.drive_index(actuator=a.actuator) for a in b.actuators
    ]
    assert index == [0, 1, 2, 3]  # boom, arm, bucket, then slew_joint = coordinate 0
    sim = Simulator(model)
    assert sim.drive_positions[3] == sim.z[model.coordinate_index("slew_joint")]


class HeldPressures:
    """A stand-in for the excavator-hydraulics FMU with its variable names (the binding's):
    every chamber holds its initial pressure, so each cylinder pushes p_A0 A_A − p_B0 A_B
    (areas from the assumed bores) and the slew motor gives no torque. Enough to run the
    master's start (the equilibrium solve) and loop on the excavator before the FMU exists."""

    def __init__(self):
        from pathlib import Path
        from types import SimpleNamespace

        self.path = Path("held-pressures-stand-in")
        self.start = {"tank.p": P_TANK, "oil.cavitationPressure": 1e3, "relief.crackingPressure": 210e5}
        kinds = {}
        for name in BORES:
            kinds.update(
                {
                    f"{name}.x": "input",
                    f"{name}.v": "input",
                    f"{name}_valve.u": "input",
                    f"{name}.F": "output",
                    f"{name}_A.p": "output",
                    f"{name}_B.p": "output",
                    f"{name}.stroke": "parameter",
                    f"{name}_A.p0": "parameter",
                    f"{name}_B.p0": "parameter",
                }
            )
            self.start.update({f"{name}_A.p0": 50e5, f"{name}_B.p0": P_TANK, f"{name}.stroke": 0.5})
        kinds.update(
            {
                "slew.angle": "input",
                "slew.speed": "input",
                "slew_valve.u": "input",
                "slew.T": "output",
                "slew_A.p": "output",
                "slew_B.p": "output",
                "supply.p": "output",
                "tank.p": "parameter",
                "oil.cavitationPressure": "parameter",
                "relief.crackingPressure": "parameter",
            }
        )
        self.variables = {n: SimpleNamespace(name=n, causality=c, type="Real") for n, c in kinds.items()}
        self.model_description = SimpleNamespace(modelVariables=list(self.variables.values()))
        self.can_interpolate_inputs, self.can_rollback = False, True
        self.reset()

    def has(self, name):
        return name in self.variables

    def variable(self, name, causality=None, role="variable"):
        from cosim.fmi.slave import lookup_variable

        return lookup_variable(self.variables, "stand-in", name, causality, role)

    def start_value(self, name):
        return float(self.values[name])

    def reset(self):
        self.values = dict(self.start)

    def set_parameters(self, values):
        self.values.update({k: float(v) for k, v in values.items()})

    def bind(self, inputs, outputs):
        self.input_names, self.output_names = list(inputs), list(outputs)
        self.inputs, self.outputs = np.zeros(len(inputs)), np.zeros(len(outputs))

    def set_inputs(self):
        pass

    def get_outputs(self):
        v = self.values
        for name, (bore, rod) in BORES.items():
            area_a = np.pi * bore**2 / 4
            v[f"{name}_A.p"], v[f"{name}_B.p"] = v[f"{name}_A.p0"], v[f"{name}_B.p0"]
            v[f"{name}.F"] = v[f"{name}_A.p0"] * area_a - v[f"{name}_B.p0"] * (area_a - np.pi * rod**2 / 4)
        v["slew.T"], v["supply.p"] = 0.0, P_SUPPLY
        v["slew_A.p"] = v["slew_B.p"] = P_TANK
        self.outputs[:] = [v[n] for n in self.output_names]

    def initialize(self, start_time=0.0):
        self.get_outputs()

    def do_step(self, t, h):
        self.get_outputs()

    def save_state(self, slot=0):  # the FMU slave's signature (one held state here)
        pass

    def restore_state(self, slot=0):
        pass


@pytest.mark.parametrize("scheme", ["gauss-seidel/extrapolate", "jacobi/hold", "gauss-seidel/extrapolate+1"])
def test_the_master_starts_and_holds_the_excavator_with_a_stand_in(model, scheme):
    """The master's whole path on this machine (three cylinders and the slew motor): the
    equilibrium start solves each piston pressure for the hand statics' force, and at rest
    under those forces and a torque-free slew motor nothing moves."""
    from cosim.machine.inputs import zero_input
    from cosim.stepping.master import CoSimulation

    cs = CoSimulation(model, binding_of(model, PATH), HeldPressures())
    cs.start()
    for name, force in hand_static_forces().items():
        bore, rod = BORES[name]
        area_a = np.pi * bore**2 / 4
        expected = (force + P_TANK * (area_a - np.pi * rod**2 / 4)) / area_a
        assert cs.initial_parameters[f"{name}_A.p0"] == pytest.approx(expected, rel=1e-8)
    r = cs.run(zero_input(), duration=0.2, macro_step=1e-3, scheme=scheme)
    assert r.error is None
    for name in model.coordinate_names:
        assert np.max(np.abs(r[name])) < 1e-8
    assert np.max(np.abs(r["slew_joint.force"])) == 0.0
