"""The jib-hydraulics FMU through importers: Co-Simulation against Model Exchange
(CVODE), libcosim (a second, independent FMI importer) against fmpy, and the
run-time refusals of bad values."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.fmi1 import FMICallException
from fmu_support import Instance, run_cs

H = 1e-3
FIXED = {"lift.x": 0.2, "lift.v": 0.0, "tilt.x": 0.1, "tilt.v": 0.0}  # rods held still
PRESSURES = ["lift.pA", "lift.pB", "tilt.pA", "tilt.pB", "supply.p"]
STEP_TIME, STEP_VOLTS = 0.1, 5.0


def test_co_simulation_and_model_exchange_agree_on_a_valve_step(jib_fmu):
    """lift.u steps 0 -> 5 V at 0.1 s with both rods held: the A chamber fills to pump
    pressure. CS (the FMU's RK4 with its default sub-step law: one per 1 ms step) and ME
    (fmpy's CVODE, rtol 1e-8, the step as a time event) must agree within 1e-5 of the pump
    pressure (80 Pa at 80 bar) at every 1 ms sample, spool within 1e-6."""
    outputs = PRESSURES + ["lift.spool"]
    n = 600
    inst = Instance(jib_fmu).initialize(FIXED)
    pump_p = inst.get(["pump.p"])[0]
    cs = np.array(
        run_cs(inst, 0.0, n, H, outputs, inputs=lambda t: {"lift.u": STEP_VOLTS if t >= STEP_TIME - 1e-12 else 0.0})
    )
    inst.free()
    signal = np.array(
        [(0.0, 0.0), (STEP_TIME, 0.0), (STEP_TIME, STEP_VOLTS), (n * H, STEP_VOLTS)],
        dtype=[("time", float), ("lift.u", float)],
    )
    me = simulate_fmu(
        jib_fmu,
        fmi_type="ModelExchange",
        input=signal,
        start_values=FIXED,
        stop_time=n * H,
        output_interval=H,
        relative_tolerance=1e-8,
        output=outputs,
    )
    row_at = {round(t / H): i for i, t in enumerate(me["time"])}  # after-event row at the step time
    rows = [row_at[k + 1] for k in range(n)]  # CS row k is at t = (k + 1) h
    for j, name in enumerate(outputs):
        tolerance = 1e-6 if name == "lift.spool" else 1e-5 * pump_p
        assert np.max(np.abs(cs[:, j] - me[name][rows])) < tolerance, name
    lift_pA = cs[:, 0]
    assert lift_pA[int(STEP_TIME / H) + 3] < 0.9 * pump_p < lift_pA[-1]  # a transient was compared, not just plateaus


def test_libcosim_steps_the_fmu_and_agrees_with_fmpy(jib_fmu):
    """Open Simulation Platform's libcosim (C++) as a second importer: two instances of
    the FMU in one execution (the second with half the pump pressure), the lift valve
    opened by an initial value and then reversed mid-run by libcosim's override
    manipulator; lift.pA of each equals fmpy's run with the same inputs to rounding."""
    libcosim = pytest.importorskip("libcosimpy")
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    assert libcosim
    log_output_level(CosimLogLevel.WARNING)
    variants = {"full": {**FIXED, "lift.u": STEP_VOLTS}, "half": {**FIXED, "lift.u": STEP_VOLTS, "pump.p": 4e6}}
    steps, switch = 60, 12  # the spool (tau 0.1 s) recrosses zero ~11 ms after the reversal
    reversed_u = lambda t: {"lift.u": -STEP_VOLTS} if t >= switch * H - 1e-12 else {}  # noqa: E731
    fmpy_pA = {}
    for name, start in variants.items():
        inst = Instance(jib_fmu).initialize(start)
        fmpy_pA[name] = [row[0] for row in run_cs(inst, 0.0, steps, H, ["lift.pA"], inputs=reversed_u)]
        vr = inst.vr
        inst.free()

    execution = CosimExecution.from_step_size(step_size=int(round(H * 1e9)))  # nanoseconds
    slaves = {
        name: execution.add_local_slave(CosimLocalSlave(fmu_path=str(jib_fmu), instance_name=name)) for name in variants
    }
    for name, start in variants.items():
        for variable, value in start.items():
            execution.real_initial_value(slaves[name], vr[variable], value)
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    manipulator = CosimManipulator.create_override()
    execution.add_manipulator(manipulator)
    cosim_pA = {name: [] for name in variants}
    for k in range(steps):
        if k == switch:
            for slave in slaves.values():
                manipulator.slave_real_values(slave, [vr["lift.u"]], [-STEP_VOLTS])
        assert execution.step()
        for name, slave in slaves.items():
            cosim_pA[name].append(observer.last_real_values(slave, [vr["lift.pA"]])[0])
    for name in variants:
        np.testing.assert_allclose(cosim_pA[name], fmpy_pA[name], rtol=1e-9, err_msg=name)
    full, half = fmpy_pA["full"], fmpy_pA["half"]
    assert full[0] < full[switch] < max(full) and full[-1] < max(full) - 1e4  # rose, then fell after the reversal
    assert half[switch - 1] < full[switch - 1]  # the instances did not share their pump pressure


def test_nan_inf_and_out_of_range_values_are_refused_naming_the_variable(jib_fmu):
    inst = Instance(jib_fmu)
    for name, value, expected in (
        ("oil.airFraction", 1.5, "0 ... 0.99"),
        ("oil.airFraction", math.nan, "oil.airFraction"),
        ("lift.u", math.inf, "not a finite number"),
    ):
        with pytest.raises(FMICallException):
            inst.fmu.setReal([inst.vr[name]], [value])
        assert name in inst.errors()[-1] and expected in inst.errors()[-1]
    inst.initialize(FIXED)
    with pytest.raises(FMICallException):
        inst.fmu.setReal([inst.vr["lift.u"]], [math.nan])
    run_cs(inst, 0.0, 5, H, PRESSURES)  # the refused value changed nothing: the instance steps on
    inst.free()


def test_arbitrary_inputs_give_finite_pressures_above_the_cavitation_floor(jib_fmu):
    """Random valve commands beyond saturation and rod motions past the end stops:
    no NaN, and no pressure below oil.cavitationPressure."""
    rng = random.Random(2)
    inst = Instance(jib_fmu).initialize()
    floor = inst.get(["oil.cavitationPressure"])[0]
    stroke = inst.get(["lift.stroke"])[0]
    for k in range(150):
        inst.set_values(
            {
                "lift.u": rng.uniform(-12, 12),
                "tilt.u": rng.uniform(-12, 12),
                "lift.x": rng.uniform(-0.05, stroke + 0.05),
                "lift.v": rng.uniform(-0.5, 0.5),
                "tilt.v": rng.uniform(-0.5, 0.5),
            }
        )
        inst.fmu.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
        values = inst.get(PRESSURES + ["lift.F", "tilt.F", "lift.spool"])
        assert all(map(math.isfinite, values)), values
        assert min(values[: len(PRESSURES)]) >= floor
    inst.free()


def test_fmpy_simulate_fmu_co_simulation_equals_a_hand_driven_run(jib_fmu):
    """fmpy's own CS driver (simulate_fmu) with constant inputs gives what stepping the
    FMU by hand gives. fmpy computes each step as (t0 + (n+1) dt) - t, so its step sizes
    differ from dt by rounding and so do the results: equal to 1e-12."""
    inputs = {**FIXED, "lift.u": STEP_VOLTS}
    result = simulate_fmu(jib_fmu, start_values=inputs, stop_time=0.05, output_interval=H, output=PRESSURES)
    inst = Instance(jib_fmu).initialize(inputs)
    by_hand = np.array(run_cs(inst, 0.0, 50, H, PRESSURES))
    inst.free()
    for j, name in enumerate(PRESSURES):
        np.testing.assert_allclose(result[name][1:], by_hand[:, j], rtol=1e-12, err_msg=name)


def test_a_failing_model_step_enters_the_error_state_and_reset_recovers(jib_fmu):
    """A step needing more RK4 sub-steps than a doStep may take (h = 10 ms of 1 ns sub-steps:
    1e7 > 100000) makes the model refuse it: fmi2Error with the model's reason, then only
    getters/state restore/reset are allowed."""
    inst = Instance(jib_fmu).initialize({**FIXED, "solver.internalStep": 1e-9})
    with pytest.raises(FMICallException):
        inst.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.01)
    message = inst.errors()[-1]
    assert "h = 0.01 s" in message and "solver.internalStep = 1e-09 s" in message and "100000" in message, message
    with pytest.raises(FMICallException):
        inst.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=H)
    assert "not allowed in state error" in inst.errors()[-1]
    assert all(map(math.isfinite, inst.get(PRESSURES)))  # getters still answer
    inst.fmu.reset()  # back to the table's start values, internal step included
    inst.initialize(FIXED)
    assert all(map(math.isfinite, run_cs(inst, 0.0, 5, H, PRESSURES)[-1]))
    inst.free()


def test_a_stiff_lumped_supply_node_steps_stably_and_agrees_with_the_singular_perturbation_node(jib_fmu):
    """supply.method = 0 with the default 1 cm3 node is stiff: a 1 ms doStep
    takes as many RK4 sub-steps as the stiffness bound asks for, so the lumped node runs stably
    and follows the algebraic node of supply.method = 1, from which it differs by its O(V/beta)
    lag (seed 000): both agree within the CS/ME tolerance above, 1e-5 of the pump pressure,
    through both valves opening."""

    def run(method):
        inst = Instance(jib_fmu).initialize(FIXED, integers={"supply.method": method})
        pump_p = inst.get(["pump.p"])[0]
        rows = np.array(
            run_cs(
                inst,
                0.0,
                200,
                H,
                PRESSURES,
                inputs=lambda t: {
                    "lift.u": STEP_VOLTS if t >= 0.02 - 1e-12 else 0.0,
                    "tilt.u": -6.0 if t >= 0.05 - 1e-12 else 0.0,
                },
            )
        )
        assert inst.errors() == []
        inst.free()
        return rows, pump_p

    lumped, pump_p = run(0)
    singular, _ = run(1)
    assert np.all(np.isfinite(lumped))
    assert np.max(np.abs(lumped - singular)) < 1e-5 * pump_p, np.max(np.abs(lumped - singular), axis=0)
    assert np.ptp(singular[:, 0]) > 0.3 * pump_p and np.ptp(singular[:, 4]) > 1e4  # a transient, not a rest


def test_a_tiny_lumped_supply_node_is_refused_naming_its_bound_from_the_component_laws(jib_fmu):
    """supply.V = 1e-10 m3 lumped: |lambda| <= beta_l/V * (dQ/dp of every edge into the node at
    its steepest: the laminar-blend slope 5a/(4 sqrt(dp_lam)) of the pump throttle and both
    valves fully open, plus the relief conductance), written here from the component laws. A
    1 ms doStep would need h |lambda| / (0.5 x 2.78) > 100000 sub-steps: refused with fmi2Error
    naming h, that |lambda|, the safety and the way out (supply.method = 1)."""
    inst = Instance(jib_fmu).initialize({**FIXED, "supply.V": 1e-10}, integers={"supply.method": 0})
    beta, volume, dp_lam = inst.get(["oil.bulkModulus", "supply.V", "orifice.laminarPressureDrop"])
    a_thr, c_lift, c_tilt, g_relief = inst.get(
        ["supply.throttleCoefficient", "lift.valveCoefficient", "tilt.valveCoefficient", "pump.reliefConductance"]
    )
    bound = beta / volume * (1.25 / math.sqrt(dp_lam) * (a_thr + c_lift + c_tilt) + g_relief)
    assert H * bound / (0.5 * 2.78) > 100000
    with pytest.raises(FMICallException):
        inst.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=H)
    message = inst.errors()[-1]
    for part in ("h = 0.001 s", "solver.stabilitySafety 0.5", "at most 100000", "supply.p", "supply.method = 1"):
        assert part in message, (part, message)
    lam = float(message.split("|lambda| <= ")[1].split(" 1/s")[0])
    assert lam == pytest.approx(bound, rel=2e-3)  # printed to 3 digits
    inst.free()
