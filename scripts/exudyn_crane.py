"""The jib crane built in Exudyn: the peer model of the speed benchmark.

Every number comes from the project's data files, read with tomllib: the machine
(models/jib_crane.toml: bodies, joints, markers, the two actuators), the circuit
(models/jib_hydraulics.toml: areas, hose volumes, supply and valves) and, for what
the circuit leaves at its default, the component library it is compiled with
(hydraulics_c/components/<type>.toml, hydraulics_c/circuit_globals.toml, and the
valve's full-scale command in hydraulics_c/components/valve43.h).

Run ``python scripts/exudyn_crane.py`` for the default case (a 10 V lift-valve step at
1 s, tilt valve 0 V, 10 s at 1 ms); ``build_and_run()`` returns the timings, the series
and the peaks as a dict. Needs ``exudyn==1.13.6`` (not a dependency of hydrocosim).

What the Exudyn side models
---------------------------
* Mechanics: the lift and tilt booms as 3-D rigid bodies (Euler-parameter nodes,
  redundant coordinates) with their mass, centre of mass and inertia tensor, joined by
  Exudyn revolute joints at the file's points and axes; gravity from the file. The
  pillar is fixed to the ground, so its markers are ground markers (a fixed body's mass
  does not enter the motion). The start pose is the model's ``initial_z``: the bodies
  are placed with our kinematics (``Simulator.body_poses``), the same pose, at rest.
* Each cylinder: one ``HydraulicActuatorSimple`` between the file's markers,
  offsetLength = closed length, strokeLength = stroke, areas A_A, A_B, and two pressure
  ODEs (Exudyn's doc, pressure build-up equations) with a constant oil bulk modulus
  (cylinder and hose walls rigid) and useChamberVolumeChange, so the chamber volumes
  are V_0 = V_h0 + A_0 s, V_1 = V_h1 + A_1 (L_s - s) with V_h = hose volume + dead
  volume, the same volumes as our cylinder's (cylinder.toml).
* Valve: Exudyn's law Q_k = A_v,k Q_n sqrts(p_s - p_k) (A_v,k >= 0) or
  A_v,k Q_n sqrts(p_k - p_t) (A_v,k < 0). With A_v,0 = U, A_v,1 = -U it is our 4/3
  closed-centre valve's turbulent metering (valve43.toml, seed 001 eq. 18:
  Q = C_v |U| sqrt(dp), U > 0 opens P->A and B->T), so Q_n = C_v, the circuit's
  flowCoefficient in m3/(s Pa^0.5) (Exudyn calls it a flow in m3/s, but multiplies it by
  sqrt(dp) in Pa). The spool U follows the command with our first-order lag
  (seed 001 eq. 17, the circuit's timeConstant), integrated exactly in the pre-step user
  function, and its mean over each step is the opening held in that step.
* Supply: an ideal pressure source p_s = the pump's pressure; tank pressure p_t from
  the circuit. Friction: the viscous part of our cylinder friction as Exudyn's
  actuatorDamping.
* Solver: Exudyn's implicit generalized-alpha with its default settings (spectral
  radius, modified Newton, tolerances), a fixed step (its adaptive step reduction off),
  no solution file, no rendering, quiet. The valve openings are set from Python in
  the pre-step user function, so that call is part of Exudyn's solve time.
* Start: at rest, the piston side (rod side if a cylinder pulls) pressure solved for the
  static cylinder force that holds the start pose, the other side at tank pressure, as
  our co-simulation master does; the static forces come from our mechanics
  (``Simulator.static_actuator_forces``), which hold the same bodies.

Where our run (``cosim.run_cosim``: our multibody kernel + the jib-hydraulics FMU)
differs
-----------------------------------------------------------------------------------
* Oil: ours by default has entrained air (seed 001 eq. 19, oil-1.9): the bulk modulus
  depends on pressure and is far softer near tank pressure; Exudyn's is constant. Our
  FMU with ``oil.model = 0`` and the same ``oil.bulkModulus`` is the like-for-like case.
* Valve: ours blends each orifice into a laminar cubic below
  orifice.laminarPressureDrop (finite slope at dp = 0); Exudyn's sqrts has an infinite
  slope there. Ours has the spool as an FMU state; here it is the same lag, computed in
  Python between steps (held over a step).
* Supply: ours is a pump pressure source behind a throttle into a small supply node
  (singular perturbation) with a relief valve; both valves share it, so an open valve
  drops the supply a little. Exudyn: an ideal source per cylinder, no relief.
* Cylinder: ours has Coulomb and Stribeck friction (tanh-smoothed), end stops and a
  cavitation floor (oil.cavitationPressure); Exudyn has only the viscous damping, no
  end stops, and no floor: a sealed chamber (the closed tilt valve's rod side, when the
  lift boom accelerates) may go below zero absolute, where ours stops at the floor.
* Solver: ours is a co-simulation (macro step h, the FMU sub-steps its RK4); Exudyn is
  one monolithic implicit system (mechanics and pressures solved together).
"""

from __future__ import annotations

import argparse
import math
import re
import sys
import time
import tomllib
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
MACHINE_FILE = ROOT / "models" / "jib_crane.toml"
CIRCUIT_FILE = ROOT / "models" / "jib_hydraulics.toml"
LIBRARY = ROOT / "hydraulics_c"
EXUDYN_REQUIREMENT = "exudyn==1.13.6"


# ---------------------------------------------------------------- the data files
def _load(path: Path) -> dict:
    with open(path, "rb") as f:
        return tomllib.load(f)


def _value(entry):
    """A circuit value is a number or {value, source}."""
    return entry["value"] if isinstance(entry, dict) else entry


class Circuit:
    """The circuit file's values, with the component library's defaults for the rest."""

    def __init__(self, path: Path = CIRCUIT_FILE, library: Path = LIBRARY):
        self.doc = _load(path)
        self.library = library
        self.nodes = {n["name"]: n for n in self.doc["nodes"]}
        self.components = {c["name"]: c for c in self.doc["components"]}
        self.public = {i["name"]: i["variable"] for i in self.doc.get("interface", [])}
        self._types: dict[str, dict] = {}
        self._globals = {p["name"]: p for p in _load(library / "circuit_globals.toml")["parameters"]}

    def _type(self, type_name: str) -> dict:
        if type_name not in self._types:
            data = _load(self.library / "components" / f"{type_name}.toml")
            self._types[type_name] = {p["name"]: p for p in data.get("parameters", [])}
        return self._types[type_name]

    def component(self, public_name: str) -> str:
        """The component behind a public FMU name ('lift.u' -> 'lift_valve')."""
        return self.public.get(public_name, public_name).split(".")[0]

    def param(self, component: str, name: str) -> float:
        comp = self.components[component]
        if name in comp:
            return float(_value(comp[name]))
        return float(self._type(comp["type"])[name]["default"])

    def global_param(self, name: str) -> float:
        group, key = name.split(".", 1)
        table = self.doc.get(group, {})
        if key in table:
            value = _value(table[key])
            if isinstance(value, str):
                raise ValueError(f"{name} = {value!r} is a choice, not a number")
            return float(value)
        return float(self._globals[name]["default"])

    def node_volume(self, node: str) -> float:
        return float(_value(self.nodes[node]["V"]))

    def source_pressure(self, node: str) -> float:
        """Pressure of the pressure source feeding ``node`` (the pump behind the supply)."""
        for name, comp in self.components.items():
            if comp["type"] == "pressure_source" and node in comp["ports"].values():
                return self.param(name, "p")
        raise KeyError(f"no pressure source feeds node {node!r}")

    def full_scale_command(self) -> float:
        """Command (V) that opens the valve fully: VALVE_FULL_SCALE_COMMAND of valve43.h."""
        text = (self.library / "components" / "valve43.h").read_text()
        m = re.search(r"#define\s+VALVE_FULL_SCALE_COMMAND\s+([0-9.eE+-]+)", text)
        if m is None:
            raise KeyError("VALVE_FULL_SCALE_COMMAND not found in valve43.h")
        return float(m.group(1))


def hydraulics(circuit: Circuit, machine: dict, bulk_modulus: float | None) -> dict:
    """Per actuator, the HydraulicActuatorSimple parameters and the valve lag, from the
    binding ([[cosim.actuators]]: force and command names) and the circuit."""
    strokes = {a["name"]: float(a["stroke"]) for a in machine["actuators"]}
    closed = {a["name"]: float(a["closed_length"]) for a in machine["actuators"]}
    beta = circuit.global_param("oil.bulkModulus") if bulk_modulus is None else float(bulk_modulus)
    p_tank = circuit.global_param("tank.p")
    full_scale = circuit.full_scale_command()
    out = {}
    for b in machine["cosim"]["actuators"]:
        cyl = circuit.component(b["force"])
        valve = circuit.component(b["command"])
        ports = circuit.components[cyl]["ports"]
        vports = circuit.components[valve]["ports"]
        name = b["actuator"]
        out[name] = dict(
            command=b["command"],
            pressures=tuple(b["pressures"]),
            offsetLength=closed[name],
            strokeLength=strokes[name],
            chamberCrossSection0=circuit.param(cyl, "areaA"),
            chamberCrossSection1=circuit.param(cyl, "areaB"),
            # chamber volume at s = 0 (side 0) or s = L_s (side 1): hose + dead volume
            hoseVolume0=circuit.node_volume(ports["A"]) + circuit.param(cyl, "deadVolumeA"),
            hoseVolume1=circuit.node_volume(ports["B"]) + circuit.param(cyl, "deadVolumeB"),
            actuatorDamping=circuit.param(cyl, "viscousFriction"),
            oilBulkModulus=beta,
            nominalFlow=circuit.param(valve, "flowCoefficient"),
            systemPressure=circuit.source_pressure(vports["P"]),
            tankPressure=p_tank,
            timeConstant=circuit.param(valve, "timeConstant"),
            fullScale=full_scale,
        )
    return out


# ---------------------------------------------------------------- the model
def _joint_angle(R_parent: np.ndarray, R_child: np.ndarray, axis: np.ndarray) -> float:
    """Rotation angle of the child relative to the parent about ``axis`` (reference-pose
    axes): sin = n . vee(R - R^T)/2, cos = (tr R - 1)/2 for a rotation about n."""
    R = R_parent.T @ R_child
    vee = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / 2.0
    return math.atan2(float(axis @ vee), (np.trace(R) - 1.0) / 2.0)


def build_and_run(
    duration: float = 10.0,
    step: float = 1e-3,
    bulk_modulus: float | None = None,
    record: bool = True,
    commands=None,
    z0=None,
    newton: dict | None = None,
) -> dict:
    """Build the crane in Exudyn, solve ``duration`` s at the fixed ``step`` and return a dict:

    solve_s (wall time of Exudyn's SolveDynamic alone, perf_counter), build_s (everything
    before it: files, static forces, Exudyn items, Assemble), steps (taken), step,
    duration, newton_iterations, jacobians, bulk_modulus (Pa), p_start and final_p
    {actuator: (pA, pB)} Pa, final {joint: rad}, drift_rad (largest |joint angle - start|
    at the end), peak_lift_pA (Pa) and t_peak_lift_pA (s) over the recorded series (None
    with record=False), exudyn_version, models (text), and with record=True (sensors
    stored in memory at every step, inside solve_s) the series: time, <actuator>.pA /
    .pB (Pa), <joint> (rad), <actuator>.spool.
    commands: cosim.machine.inputs.Commands (default: our run's, the [cosim.studies] step: 10 V
    on the lift valve at 1 s); z0: start pose (default the model's initial_z); newton:
    Exudyn Newton settings to change (default: Exudyn's own)."""
    try:
        import exudyn as exu
    except ModuleNotFoundError:
        raise ModuleNotFoundError(f"the Exudyn peer needs Exudyn: pip install {EXUDYN_REQUIREMENT}") from None
    from exudyn.itemInterface import (
        HydraulicActuatorSimple,
        MarkerBodyPosition,
        NodeGenericODE1,
        ObjectGround,
        SensorNode,
        VHydraulicActuatorSimple,
    )
    from exudyn.rigidBodyUtilities import RigidBodyInertia

    from cosim.api import default_commands, load_machine
    from cosim.multibody import Simulator

    t_build = time.perf_counter()
    machine = _load(MACHINE_FILE)
    circuit = Circuit()
    hyd = hydraulics(circuit, machine, bulk_modulus)
    model, binding, _ = load_machine(MACHINE_FILE)
    z0 = np.array(model.initial_z if z0 is None else z0, float)
    if commands is None:
        commands = default_commands(binding)  # our run's input: [cosim.studies] step
    n_steps = int(round(duration / step))
    if n_steps < 1 or abs(n_steps * step - duration) > 1e-9 * max(1.0, duration):
        raise ValueError(f"duration {duration:g} s is not a whole number of steps of {step:g} s")

    # our mechanics at the start pose: body placements and the forces that hold it
    sim = Simulator(model)
    sim.set_state(z0, np.zeros_like(z0), 0.0)
    poses = sim.body_poses()
    static_force = dict(zip(model.actuator_names, sim.static_actuator_forces(z0)))

    SC = exu.SystemContainer()
    mbs = SC.AddSystem()
    ground = mbs.AddObject(ObjectGround())
    gravity = [float(g) for g in machine["model"]["gravity"]]
    parent_of = {j["child"]: j for j in machine["joints"]}
    item = {"ground": ground}  # body -> Exudyn object (ground for fixed-to-ground bodies)
    frame = {"ground": (np.eye(3), np.zeros(3), np.zeros(3))}  # body -> (R, t, com ref)
    for body in machine["bodies"]:
        name, joint = body["name"], parent_of[body["name"]]
        R, t = poses[name]
        com = np.array(body["com"], float)
        if joint["type"] == "fixed" and item[joint["parent"]] == ground:
            item[name] = ground  # welded to the ground: a ground marker holds its points
            frame[name] = (R, t, None)
            continue
        xx, yy, zz, xy, xz, yz = (float(v) for v in body["inertia"])
        J = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
        # body frame: the global axes of the reference pose, origin at the centre of mass
        inertia = RigidBodyInertia(mass=float(body["mass"]), inertiaTensor=J, inertiaTensorAtCOM=True)
        item[name] = mbs.CreateRigidBody(
            name=name,
            referencePosition=(R @ com + t).tolist(),
            referenceRotationMatrix=R,
            inertia=inertia,
            gravity=gravity,
            show=False,
        )
        frame[name] = (R, t, com)
        parent = item[joint["parent"]]
        if joint["type"] == "revolute":
            mbs.CreateRevoluteJoint(
                itemNumbers=[parent, item[name]],
                position=(R @ np.array(joint["point"], float) + t).tolist(),
                axis=(R @ np.array(joint["axis"], float)).tolist(),
                useGlobalFrame=True,
                show=False,
            )
        elif joint["type"] == "fixed":
            mbs.CreateGenericJoint(
                itemNumbers=[parent, item[name]],
                position=(R @ com + t).tolist(),
                constrainedAxes=[1] * 6,
                useGlobalFrame=True,
                show=False,
            )
        else:
            raise NotImplementedError(f"joint type {joint['type']!r} is not built here")

    markers = {m["name"]: m for m in machine["markers"]}

    def position_marker(marker_name: str):
        m = markers[marker_name]
        R, t, com = frame[m["body"]]
        p = np.array(m["point"], float)
        if com is None:  # a ground marker: the point's global position
            local = R @ p + t
        else:  # body frame = reference-pose axes at the com
            local = p - com
        return mbs.AddMarker(MarkerBodyPosition(bodyNumber=item[m["body"]], localPosition=local.tolist()))

    actuators, p_start = {}, {}
    for a in machine["actuators"]:
        h = hyd[a["name"]]
        F = float(static_force[a["name"]])  # push positive: F = p0 A0 - p1 A1 at rest
        A0, A1, pt = h["chamberCrossSection0"], h["chamberCrossSection1"], h["tankPressure"]
        p0, p1 = ((F + pt * A1) / A0, pt) if F >= 0 else (pt, (pt * A0 - F) / A1)
        p_start[a["name"]] = (p0, p1)
        node = mbs.AddNode(
            NodeGenericODE1(referenceCoordinates=[0.0, 0.0], initialCoordinates=[p0, p1], numberOfODE1Coordinates=2)
        )
        keys = (
            "offsetLength",
            "strokeLength",
            "chamberCrossSection0",
            "chamberCrossSection1",
            "hoseVolume0",
            "hoseVolume1",
            "actuatorDamping",
            "oilBulkModulus",
            "nominalFlow",
            "systemPressure",
            "tankPressure",
        )
        obj = mbs.AddObject(
            HydraulicActuatorSimple(
                name=a["name"],
                markerNumbers=[position_marker(a["from"]), position_marker(a["to"])],
                nodeNumbers=[node],
                valveOpening0=0.0,
                valveOpening1=0.0,
                cylinderBulkModulus=0.0,
                hoseBulkModulus=0.0,
                useChamberVolumeChange=True,
                visualization=VHydraulicActuatorSimple(show=False),
                **{k: h[k] for k in keys},
            )
        )
        actuators[a["name"]] = dict(obj=obj, node=node, **h)

    # valve commands sampled at each step start and held over the step, as our master does
    names = [h["command"] for h in actuators.values()]
    u = commands.sample(names, np.arange(n_steps + 1) * step)
    u_cmd = np.clip(u / np.array([h["fullScale"] for h in actuators.values()]), -1.0, 1.0)
    # spool, seed 001 eq. 17: dU/dt = (U_cmd - U)/tau, solved exactly for the held command;
    # it is open loop, so the whole series is known before the run
    tau = np.array([h["timeConstant"] for h in actuators.values()])
    decay = np.exp(-step / tau)
    mean_gain = tau / step * (1.0 - decay)  # mean of exp(-s/tau) over s in [0, h]
    spool = np.zeros_like(u_cmd)  # U at the step starts, centred at t = 0
    for k in range(n_steps):
        spool[k + 1] = u_cmd[k] + (spool[k] - u_cmd[k]) * decay
    opening = (u_cmd + (spool - u_cmd) * mean_gain).tolist()  # mean U over each step
    objs = [h["obj"] for h in actuators.values()]
    calls = [0]

    def pre_step(mbs, t):
        k = min(max(int(round(t / step)) - 1, 0), n_steps)  # Exudyn passes the step's end time
        calls[0] += 1
        for obj, U in zip(objs, opening[k]):
            # valve43, closed centre: U > 0 opens P->A and B->T
            mbs.SetObjectParameter(obj, "valveOpening0", U)
            mbs.SetObjectParameter(obj, "valveOpening1", -U)
        return True

    mbs.SetPreStepUserFunction(pre_step)

    joints = [j for j in machine["joints"] if j["type"] != "fixed"]
    rot_sensor, p_sensor = {}, {}
    if record:
        for name, it in item.items():
            if it != ground:
                node = mbs.GetObject(it)["nodeNumber"]
                rot_sensor[name] = mbs.AddSensor(
                    SensorNode(
                        nodeNumber=node,
                        storeInternal=True,
                        writeToFile=False,
                        outputVariableType=exu.OutputVariableType.RotationMatrix,
                    )
                )
        for name, h in actuators.items():
            p_sensor[name] = mbs.AddSensor(
                SensorNode(
                    nodeNumber=h["node"],
                    storeInternal=True,
                    writeToFile=False,
                    outputVariableType=exu.OutputVariableType.Coordinates,
                )
            )
    mbs.Assemble()

    settings = exu.SimulationSettings()
    ti = settings.timeIntegration
    ti.numberOfSteps = n_steps
    ti.endTime = n_steps * step
    ti.verboseMode = 0
    ti.verboseModeFile = 0
    ti.adaptiveStep = False  # a fixed step: a failed Newton solve stops the run
    settings.solution.file.write = False
    settings.solution.sensors.writePeriod = step
    settings.show.statistics = False
    settings.show.computationTime = False
    for key, value in (newton or {}).items():
        setattr(ti.newton, key, value)
    build_s = time.perf_counter() - t_build

    t_solve = time.perf_counter()
    ok = mbs.SolveDynamic(settings, solverType=exu.DynamicSolverType.GeneralizedAlpha)
    solve_s = time.perf_counter() - t_solve
    if not ok:
        raise RuntimeError("Exudyn's solver did not finish")
    it = mbs.sys["dynamicSolver"].it

    def rotation(name):
        if item[name] == ground:
            return frame[name][0]
        node = mbs.GetObject(item[name])["nodeNumber"]
        return np.array(mbs.GetNodeOutput(node, exu.OutputVariableType.RotationMatrix)).reshape(3, 3)

    def angle(j, R_parent, R_child):
        return _joint_angle(R_parent, R_child, np.array(j["axis"], float))

    final = {j["name"]: angle(j, rotation(j["parent"]), rotation(j["child"])) for j in joints}
    final_p = {
        n: tuple(float(p) for p in mbs.GetNodeOutput(h["node"], exu.OutputVariableType.Coordinates))
        for n, h in actuators.items()
    }
    result = dict(
        solve_s=solve_s,
        build_s=build_s,
        steps=calls[0],
        step=step,
        duration=n_steps * step,
        newton_iterations=int(it.newtonStepsCount),
        jacobians=int(it.newtonJacobiCount),
        bulk_modulus=actuators[next(iter(actuators))]["oilBulkModulus"],
        p_start=p_start,
        final=final,
        final_p=final_p,
        drift_rad=max(abs(final[j["name"]] - z0[k]) for k, j in enumerate(joints)),
        exudyn_version=exu.__version__,
        models=MODELS_TEXT,
    )
    # the studied response (seed 001: the lift piston-side pressure) names the lift actuator
    response = machine["cosim"]["studies"]["response"]
    lift = next(n for n, h in actuators.items() if h["pressures"][0] == response)
    result["peak_lift_pA"] = result["t_peak_lift_pA"] = None
    if record:
        rot = {n: mbs.GetSensorStoredData(s)[:, 1:].reshape(-1, 3, 3) for n, s in rot_sensor.items()}
        first = next(iter(p_sensor.values()))
        result["time"] = mbs.GetSensorStoredData(first)[:, 0]
        for name, s in p_sensor.items():
            data = mbs.GetSensorStoredData(s)
            result[f"{name}.pA"], result[f"{name}.pB"] = data[:, 1], data[:, 2]
        for j in joints:
            ground_R = [frame[n][0] for n in (j["parent"], j["child"])]
            Rp = rot.get(j["parent"], np.broadcast_to(ground_R[0], (len(result["time"]), 3, 3)))
            Rc = rot.get(j["child"], np.broadcast_to(ground_R[1], (len(result["time"]), 3, 3)))
            result[j["name"]] = np.array([angle(j, a, b) for a, b in zip(Rp, Rc)])
        for c, name in enumerate(actuators):
            result[f"{name}.spool"] = spool[: len(result["time"]), c]
        result["peak_lift_pA"] = float(np.max(result[f"{lift}.pA"]))
        result["t_peak_lift_pA"] = float(result["time"][int(np.argmax(result[f"{lift}.pA"]))])
    return result


MODELS_TEXT = (
    "Exudyn peer of the jib crane: lift and tilt booms as 3-D rigid bodies (Euler parameters, "
    "redundant coordinates, revolute joints; pillar fixed = ground); both cylinders as "
    "HydraulicActuatorSimple with a constant oil bulk modulus, chamber volumes = hose + dead + "
    "area x stroke, Exudyn's turbulent valve law with Q_n = our flow coefficient, ideal supply at the "
    "pump pressure, tank pressure, viscous cylinder damping; spool lag (first order) in the pre-step "
    "user function; generalized-alpha, fixed step. Not modelled: entrained air (pressure-dependent "
    "bulk modulus), laminar valve blend, supply throttle/node and relief, Coulomb/Stribeck friction, "
    "end stops, cavitation floor."
)


def compare_with_ours(duration: float = 10.0, step: float = 1e-3, log=print) -> dict:
    """The sanity checks: the Exudyn crane at rest (0 V, 2 s: drift) and under the default
    step against our run (cosim.run_cosim at macro step ``step``) with (a) the default oil
    (entrained air), (b) oil.model = 0 with Exudyn's bulk modulus, (c) as (b) with our
    Coulomb/Stribeck friction off and the supply throttle opened 1000-fold (what Exudyn
    leaves out). Returns {case: {peak_pA, t_peak, lift, tilt, pB_end, rms_dpA, max_dlift}}."""
    from cosim import run_cosim
    from cosim.machine.inputs import zero_input

    rest = build_and_run(2.0, step, commands=zero_input())
    log(
        f"at rest (0 V, 2 s): drift {rest['drift_rad']:.3g} rad, lift pA {rest['p_start']['lift'][0] / 1e5:.3f} "
        f"-> {rest['final_p']['lift'][0] / 1e5:.3f} bar"
    )
    ex = build_and_run(duration, step)
    beta = ex["bulk_modulus"]
    circuit = Circuit()
    machine = _load(MACHINE_FILE)
    acts = [b["actuator"] for b in machine["cosim"]["actuators"]]
    no_friction = {f"{a}.{k}": 0.0 for a in acts for k in ("coulombFriction", "staticFriction")}
    throttle = "supply.throttleCoefficient"
    stiff = {throttle: 1e3 * circuit.param(circuit.component(throttle), "throttleCoefficient")}
    cases = {
        "ours, default oil (air)": None,
        "ours, oil.model=0": {"oil.model": 0, "oil.bulkModulus": beta},
        "ours, oil.model=0, no Coulomb, stiff supply": {
            "oil.model": 0,
            "oil.bulkModulus": beta,
            **no_friction,
            **stiff,
        },
    }
    rows = {
        "exudyn": dict(
            peak_pA=ex["peak_lift_pA"],
            t_peak=ex["t_peak_lift_pA"],
            lift=ex["final"]["lift_joint"],
            tilt=ex["final"]["tilt_joint"],
            pB_end=ex["lift.pB"][-1],
            rms_dpA=0.0,
            max_dlift=0.0,
        )
    }
    for label, params in cases.items():
        r = run_cosim(duration=duration, macro_step=step, progress=False, parameters=params)  # default input
        t = np.asarray(r.time)
        pA, q = np.asarray(r["lift.pA"]), np.asarray(r["lift_joint"])
        d_pA = np.interp(ex["time"], t, pA) - ex["lift.pA"]
        d_q = np.interp(ex["time"], t, q) - ex["lift_joint"]
        rows[label] = dict(
            peak_pA=float(pA.max()),
            t_peak=float(t[pA.argmax()]),
            lift=float(q[-1]),
            tilt=float(np.asarray(r["tilt_joint"])[-1]),
            pB_end=float(np.asarray(r["lift.pB"])[-1]),
            rms_dpA=float(np.sqrt(np.mean(d_pA**2))),
            max_dlift=float(np.max(np.abs(d_q))),
        )
    log(f"default input (lift-valve step), {duration:g} s at {step:g} s; Exudyn bulk modulus {beta:.3g} Pa")
    log(
        f"{'run':46s} {'peak pA':>8s} {'at':>6s} {'lift end':>9s} {'tilt end':>10s} {'pB end':>7s} "
        f"{'rms dpA':>8s} {'max dlift':>9s}"
    )
    for label, v in rows.items():
        log(
            f"{label:46s} {v['peak_pA'] / 1e5:7.2f}b {v['t_peak']:6.3f} {v['lift']:9.5f} {v['tilt']:+10.6f} "
            f"{v['pB_end'] / 1e5:6.2f}b {v['rms_dpA'] / 1e5:7.3f}b {v['max_dlift']:9.5f}"
        )
    rows["rest"] = dict(drift_rad=rest["drift_rad"], final_p=rest["final_p"])
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        description="The jib crane in Exudyn (speed benchmark peer) under "
        "our run's default input (the [cosim.studies] lift-valve step)"
    )
    run = _load(MACHINE_FILE)["cosim"]  # our run's duration and macro step
    ap.add_argument(
        "--duration",
        type=float,
        default=float(run["duration"]),
        help="simulated time, s (default: [cosim] duration, %(default)g)",
    )
    ap.add_argument(
        "--step",
        type=float,
        default=float(run["macro_step"]),
        help="fixed step, s (default: [cosim] macro_step, %(default)g)",
    )
    ap.add_argument(
        "--bulk-modulus", type=float, default=None, help="oil bulk modulus, Pa (default: the circuit's oil.bulkModulus)"
    )
    ap.add_argument("--no-record", action="store_true", help="no sensors (final values only)")
    ap.add_argument("--rest", action="store_true", help="all valves 0 V (the crane must stay put)")
    ap.add_argument(
        "--compare", action="store_true", help="run the sanity checks against our co-simulation instead (slower)"
    )
    args = ap.parse_args(argv)
    if args.compare:
        compare_with_ours(args.duration, args.step)
        return 0
    commands = None
    if args.rest:
        from cosim.machine.inputs import zero_input

        commands = zero_input()
    r = build_and_run(args.duration, args.step, args.bulk_modulus, record=not args.no_record, commands=commands)
    angles = " ".join(f"{k} {v:+.4f} rad" for k, v in r["final"].items())
    peak = "" if r["peak_lift_pA"] is None else f"peak lift pA {r['peak_lift_pA'] / 1e5:.2f} bar; "
    drift = f" (drift {r['drift_rad']:.2g} rad)" if args.rest else ""
    print(
        f"exudyn {r['exudyn_version']} jib crane: {r['duration']:g} s in {r['steps']} steps of "
        f"{r['step']:g} s: solve {r['solve_s']:.3f} s, build {r['build_s']:.3f} s; {peak}"
        f"final {angles}{drift}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
