"""FMI input interpolation (fmi2SetRealInputDerivatives, FMI 2.0.4 4.2.1) of the
jib hydraulics: the first time-derivative a of a stroke-rate input makes the
stroke move as x_k + v_k tau + a tau^2/2 with rate v_k + a tau inside fmi2DoStep,
that of a valve command du makes it u_k + du tau (saturated at +-10 V), and that
of a stroke is accepted for every continuous input but not used (v is the rate).

The reference is independent of the co-simulation integrator: the Model Exchange
right-hand side (model_derivatives through the binding) with the EXACT prescribed
motion x(t), v(t) as inputs at every evaluation, integrated by scipy's DOP853 at
rtol 1e-11. Against it, at communication steps H = 4, 2, 1, 0.5 ms, every run capping
the RK4 sub-step at solver.internalStep = 0.25 ms:
- a constant-acceleration (quadratic) stroke with its acceleration given: the
  step's motion is exact, the error is the RK4 sub-step floor (< 1 Pa), while the
  held rate (no derivative) is first order in H;
- a rate that is not polynomial, v = 0.1 + 0.05 sin(2 pi 5 t) m/s, with the
  derivative a master can form, a = (v_{k+1} - v_k)/H: second order in H in
  the pressure and in the rod force (friction at the rate), first order without;
- the same for the valve command with the rod at a constant rate: a linear ramp
  given its rate is reproduced to the RK4 floor through the +10 V saturation,
  a sinusoidal command with du = (u_{k+1} - u_k)/H (the piecewise-linear ramp
  through the samples) is second order in H in the pressure and the spool, a
  held command first order.
Also the contract: the capability flags, fmpy validation, refusals with a logged
reason that change nothing, the derivative kept across steps, reset by fmi2Reset,
carried by FMU states, and the same C path through the binding.
"""

from __future__ import annotations

import ctypes
import math
import xml.etree.ElementTree as ET
import zipfile

import numpy as np
import pytest
from conftest import MSD_TABLE
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu as fmpy_validate
from fmu_support import Instance
from scipy.integrate import solve_ivp

from cosim.machine.hydraulics import JibHydraulics
from fmu_build.table import TableError, load_table

FMI2_OK, FMI2_ERROR = 0, 3

END_TIME = 0.2  # s
VALVE_COMMAND = 4.0  # V on lift.u: the lift valve open P->A while the rod extends
STEPS = (4e-3, 2e-3, 1e-3, 5e-4)  # all multiples of the RK4 sub-step cap below
# these runs measure the input interpolation, not the sub-step error: a 0.25 ms cap keeps that < 1 Pa
SUB_STEP = {"solver.internalStep": 2.5e-4}
ACCELERATION = 0.5  # m/s2 of the quadratic stroke


def quadratic_stroke(t):
    """x = 0.25 + 0.05 t + a t^2/2: 0.25 -> 0.27 m, rate 0.05 -> 0.15 m/s (clear of the stops, never 0)."""
    return 0.25 + 0.05 * t + 0.5 * ACCELERATION * t * t, 0.05 + ACCELERATION * t


OMEGA = 2.0 * math.pi * 5.0


def wavy_stroke(t):
    """v = 0.1 + 0.05 sin(omega t) in [0.05, 0.15] m/s and its integral from x = 0.25 m."""
    return 0.25 + 0.1 * t - 0.05 / OMEGA * (math.cos(OMEGA * t) - 1.0), 0.1 + 0.05 * math.sin(OMEGA * t)


def reference(motion):
    """(pA(t), F(t)) of the lift cylinder from the ME right-hand side with the exact motion."""
    model = JibHydraulics()
    x0, v0 = motion(0.0)
    model.set_many({"lift.u": VALVE_COMMAND, "lift.x": x0, "lift.v": v0})
    model.initialize()
    inputs = np.array([model.get(n) for n in model.input_names])
    ix, iv = model.input_names.index("lift.x"), model.input_names.index("lift.v")

    def inputs_at(t):
        u = inputs.copy()
        u[ix], u[iv] = motion(t)
        return u

    solution = solve_ivp(
        lambda t, y: model.derivatives(y, inputs_at(t), t),
        (0.0, END_TIME),
        model.state,
        method="DOP853",
        rtol=1e-11,
        atol=1e-4,
        dense_output=True,
    )
    assert solution.success
    ipa = model.state_names.index("lift.pA")

    def at(t):
        model.derivatives(solution.sol(t), inputs_at(t), t)
        return solution.sol(t)[ipa], model.get("lift.F")

    return at


def cosimulate(fmu, motion, step, derivative):
    """Max |pA - ref|, |F - ref| over the communication points of a CS run that sets
    x(t_k), v(t_k) before every step and, unless derivative is None, d(lift.v)/dt =
    derivative(t_k, step)."""
    inst = Instance(fmu)
    x0, v0 = motion(0.0)
    inst.initialize({**SUB_STEP, "lift.u": VALVE_COMMAND, "lift.x": x0, "lift.v": v0})
    stroke_refs, rate_ref = inst.refs(["lift.x", "lift.v"]), inst.vr["lift.v"]
    rows = []
    for k in range(round(END_TIME / step)):
        t = k * step
        inst.fmu.setReal(stroke_refs, list(motion(t)))
        if derivative is not None:
            inst.fmu.setRealInputDerivatives([rate_ref], [1], [derivative(t, step)])
        inst.fmu.doStep(t, step)
        rows.append(((k + 1) * step, *inst.get(["lift.pA", "lift.F"])))
    assert inst.errors() == []
    inst.free()
    return rows


def errors(rows, at):
    reference_values = np.array([at(t) for t, _, _ in rows])
    values = np.array([(p, f) for _, p, f in rows])
    return np.max(np.abs(values - reference_values), axis=0)  # (pA [Pa], F [N])


def observed_orders(errors_by_step):
    """Least-squares slope of log(error) over log(H)."""
    e = np.array(errors_by_step)
    return np.polyfit(np.log(STEPS), np.log(e), 1)[0]


@pytest.fixture(scope="module")
def quadratic_reference():
    return reference(quadratic_stroke)


@pytest.fixture(scope="module")
def wavy_reference():
    return reference(wavy_stroke)


def test_quadratic_stroke_with_its_acceleration_is_exact_and_without_it_first_order(jib_fmu, quadratic_reference):
    held = [errors(cosimulate(jib_fmu, quadratic_stroke, h, None), quadratic_reference) for h in STEPS]
    interpolated = [
        errors(cosimulate(jib_fmu, quadratic_stroke, h, lambda t, h: ACCELERATION), quadratic_reference) for h in STEPS
    ]
    held_pa = [e[0] for e in held]
    assert 0.9 < observed_orders(held_pa) < 1.1, held_pa
    assert 0.9 < observed_orders([e[1] for e in held]) < 1.1, held
    for (p_held, f_held), (p, f) in zip(held, interpolated):
        # the in-step motion is the exact one: only the RK4 sub-step error is left
        assert p < 1.0 and p < 1e-3 * p_held, (p, p_held)
        assert f < 1.0 and f < 1e-3 * f_held, (f, f_held)


def test_rate_derivative_from_the_next_rate_makes_the_step_second_order(jib_fmu, wavy_reference):
    def finite_difference(t, h):  # what a Gauss-Seidel master knows: v_{k+1} from its own step
        return (wavy_stroke(t + h)[1] - wavy_stroke(t)[1]) / h

    held = np.array([errors(cosimulate(jib_fmu, wavy_stroke, h, None), wavy_reference) for h in STEPS])
    interpolated = np.array(
        [errors(cosimulate(jib_fmu, wavy_stroke, h, finite_difference), wavy_reference) for h in STEPS]
    )
    for column, what in ((0, "pA"), (1, "F")):
        assert 0.9 < observed_orders(held[:, column]) < 1.1, (what, held[:, column])
        assert 1.8 < observed_orders(interpolated[:, column]) < 2.2, (what, interpolated[:, column])
        assert np.all(interpolated[:, column] < 0.05 * held[:, column]), what


# ---- valve-command interpolation ---------------------------------------------
# The rod extends at a constant rate (held rate is then the exact motion), so the
# command's in-step path is the only thing that differs from the reference.

STEADY_RATE = 0.1  # m/s, constant


def steady_stroke(t):
    return 0.25 + STEADY_RATE * t, STEADY_RATE


RAMP_START, RAMP_RATE = 5.0, 37.0  # V, V/s: 5 -> 12.4 V, crossing the +10 V saturation at t = 0.135 s


def command_ramp(t):
    """A linear command ramp; the valve saturates it at +10 V (seed 001 eq. 17 sees min(u, 10 V))."""
    return RAMP_START + RAMP_RATE * t


def command_wave(t):
    """u = 4 + 3 sin(omega t) V: a command that is no polynomial."""
    return 4.0 + 3.0 * math.sin(OMEGA * t)


def command_reference(command):
    """(lift.pA(t), lift.spool(t)) from the ME right-hand side with the exact command u(t)."""
    model = JibHydraulics()
    x0, v0 = steady_stroke(0.0)
    model.set_many({"lift.u": command(0.0), "lift.x": x0, "lift.v": v0})
    model.initialize()
    inputs = np.array([model.get(n) for n in model.input_names])
    ix, iu = model.input_names.index("lift.x"), model.input_names.index("lift.u")

    def inputs_at(t):
        u = inputs.copy()
        u[ix], u[iu] = steady_stroke(t)[0], command(t)
        return u

    ipa, ispool = model.state_names.index("lift.pA"), model.state_names.index("lift.spool")
    absolute = np.full(len(model.state_names), 1e-4)  # Pa on the pressures
    absolute[[model.state_names.index("lift.spool"), model.state_names.index("tilt.spool")]] = 1e-12  # spool in [-1, 1]
    solution = solve_ivp(
        lambda t, y: model.derivatives(y, inputs_at(t), t),
        (0.0, END_TIME),
        model.state,
        method="DOP853",
        rtol=1e-11,
        atol=absolute,
        dense_output=True,
    )
    assert solution.success
    return lambda t: (solution.sol(t)[ipa], solution.sol(t)[ispool])


def cosimulate_command(fmu, command, step, derivative):
    """(t, pA, spool) after every step of a CS run that sets u(t_k) (and x(t_k), v)
    before every step and, unless derivative is None, d(lift.u)/dt = derivative(t_k, step)."""
    inst = Instance(fmu)
    x0, v0 = steady_stroke(0.0)
    inst.initialize({**SUB_STEP, "lift.u": command(0.0), "lift.x": x0, "lift.v": v0})
    refs, command_ref = inst.refs(["lift.x", "lift.u"]), inst.vr["lift.u"]
    rows = []
    for k in range(round(END_TIME / step)):
        t = k * step
        inst.fmu.setReal(refs, [steady_stroke(t)[0], command(t)])
        if derivative is not None:
            inst.fmu.setRealInputDerivatives([command_ref], [1], [derivative(t, step)])
        inst.fmu.doStep(t, step)
        rows.append(((k + 1) * step, *inst.get(["lift.pA", "lift.spool"])))
    assert inst.errors() == []
    inst.free()
    return rows


@pytest.fixture(scope="module")
def ramp_reference():
    return command_reference(command_ramp)


@pytest.fixture(scope="module")
def wave_reference():
    return command_reference(command_wave)


def test_command_ramp_with_its_rate_is_exact_through_the_saturation_and_held_is_first_order(jib_fmu, ramp_reference):
    held = [errors(cosimulate_command(jib_fmu, command_ramp, h, None), ramp_reference) for h in STEPS]
    ramped = [
        errors(cosimulate_command(jib_fmu, command_ramp, h, lambda t, h: RAMP_RATE), ramp_reference) for h in STEPS
    ]
    for column, what in ((0, "pA"), (1, "spool")):
        assert 0.9 < observed_orders([e[column] for e in held]) < 1.1, (what, held)
    for (p_held, s_held), (p, s) in zip(held, ramped):
        # u_k + du tau is the exact command, saturation included: the RK4 sub-step error is left
        assert p < 1.0 and p < 1e-3 * p_held, (p, p_held)
        assert s < 1e-6 and s < 1e-3 * s_held, (s, s_held)


def test_command_derivative_from_the_next_command_makes_the_step_second_order(jib_fmu, wave_reference):
    def secant(t, h):  # the piecewise-linear command through the samples u_k, u_k+1
        return (command_wave(t + h) - command_wave(t)) / h

    held = np.array([errors(cosimulate_command(jib_fmu, command_wave, h, None), wave_reference) for h in STEPS])
    ramped = np.array([errors(cosimulate_command(jib_fmu, command_wave, h, secant), wave_reference) for h in STEPS])
    for column, what in ((0, "pA"), (1, "spool")):
        assert 0.9 < observed_orders(held[:, column]) < 1.1, (what, held[:, column])
        assert 1.8 < observed_orders(ramped[:, column]) < 2.2, (what, ramped[:, column])
        assert np.all(ramped[:, column] < 0.05 * held[:, column]), what


# ---- the contract ------------------------------------------------------------


def _cs_attributes(fmu):
    with zipfile.ZipFile(fmu) as archive:
        root = ET.fromstring(archive.read("modelDescription.xml"))
    return root.find("CoSimulation").attrib


def test_capabilities_declared_and_fmpy_validates(jib_fmu, msd_fmu):
    jib = _cs_attributes(jib_fmu)
    assert jib["canInterpolateInputs"] == "true" and jib["maxOutputDerivativeOrder"] == "0"
    assert _cs_attributes(msd_fmu)["canInterpolateInputs"] == "false"  # no derivative_field in its table
    assert fmpy_validate(str(jib_fmu)) == []


def _step_pa(inst, t, h=1e-2):
    inst.fmu.doStep(t, h)
    return inst.get(["lift.pA"])[0]


def _fresh(fmu, derivative=None):
    inst = Instance(fmu).initialize({"lift.u": VALVE_COMMAND, "lift.v": 0.1})
    if derivative is not None:
        inst.fmu.setRealInputDerivatives([inst.vr["lift.v"]], [1], [derivative])
    return inst


ALL_INPUTS = ["lift.x", "lift.v", "lift.u", "tilt.x", "tilt.v", "tilt.u"]  # table order


@pytest.mark.parametrize(
    "case, vr_name, order, value, words",
    [
        ("order 2", "lift.v", 2, 1.0, ["order 2", "lift.v", "order 1"]),
        ("order 0", "lift.v", 0, 1.0, ["order 0", "lift.v"]),
        ("order 2 of a command", "lift.u", 2, 1.0, ["order 2", "lift.u", "order 1"]),
        ("order 2 of a stroke", "tilt.x", 2, 1.0, ["order 2", "tilt.x", "order 1"]),
        ("output", "lift.pA", 1, 1.0, ["lift.pA", "not an input this FMU interpolates", ", ".join(ALL_INPUTS)]),
        ("NaN", "tilt.v", 1, math.nan, ["tilt.v", "not a finite number"]),
        ("infinity", "lift.v", 1, math.inf, ["lift.v", "not a finite number"]),
        ("NaN command rate", "tilt.u", 1, math.nan, ["tilt.u", "not a finite number"]),
        ("infinite stroke derivative", "lift.x", 1, -math.inf, ["lift.x", "not a finite number"]),
    ],
)
def test_refusals_return_error_with_a_reason_and_change_nothing(jib_fmu, case, vr_name, order, value, words):
    plain = _fresh(jib_fmu)
    expected = _step_pa(plain, 0.0)
    plain.free()
    inst = _fresh(jib_fmu)
    # a valid element first: the refused vector must not write it either
    with pytest.raises(FMICallException):
        inst.fmu.setRealInputDerivatives([inst.vr["lift.v"], inst.vr[vr_name]], [1, order], [5.0, value])
    message = inst.errors()[-1]
    assert "fmi2SetRealInputDerivatives" in message and all(w in message for w in words), (case, message)
    assert _step_pa(inst, 0.0) == expected  # the instance is usable and its rate was held
    inst.free()


def _raw_set_input_derivatives(inst, names, orders, values) -> int:
    """The binary's fmi2SetRealInputDerivatives, returning its fmi2Status (fmpy's
    wrapper raises instead, and FMU2Model has none for this CS function)."""
    from fmpy.fmi2 import fmi2Integer, fmi2Real, fmi2ValueReference

    function = inst.fmu.dll.fmi2SetRealInputDerivatives
    function.argtypes = [
        ctypes.c_void_p,
        ctypes.POINTER(fmi2ValueReference),
        ctypes.c_size_t,
        ctypes.POINTER(fmi2Integer),
        ctypes.POINTER(fmi2Real),
    ]
    function.restype = ctypes.c_int
    n = len(names)
    return function(
        inst.fmu.component,
        (fmi2ValueReference * n)(*inst.refs(names)),
        n,
        (fmi2Integer * n)(*orders),
        (fmi2Real * n)(*values),
    )


def test_model_exchange_instance_refuses(jib_fmu):
    inst = Instance(jib_fmu, kind="me").initialize()
    status = _raw_set_input_derivatives(inst, ["lift.v"], [1], [1.0])
    assert status == FMI2_ERROR
    assert "is a Co-Simulation function" in inst.errors()[-1]
    inst.free()


OUTPUTS = ["lift.pA", "lift.pB", "lift.F", "lift.spool", "tilt.pA", "tilt.pB", "tilt.F", "tilt.spool", "supply.p"]


def _run(inst, derivatives: dict[str, float], steps=20, h=2e-3):
    """Set the derivatives once, then steps doSteps of h; all outputs after each."""
    if derivatives:
        assert (
            _raw_set_input_derivatives(inst, list(derivatives), [1] * len(derivatives), list(derivatives.values()))
            == FMI2_OK
        )
    rows = []
    for k in range(steps):
        inst.fmu.doStep(k * h, h)
        rows.append(inst.get(OUTPUTS))
    assert inst.errors() == []
    return np.array(rows)


def test_derivatives_of_all_inputs_in_one_call_are_accepted_and_the_stroke_derivative_changes_nothing(jib_fmu):
    """An importer may send der(u) for every continuous Real input (canInterpolateInputs):
    one call with all six is fmi2OK; der(x) is stored and unused (v is the stroke rate),
    so a run with der(x) set, even inconsistent with v, equals one without it bit for bit,
    while der(v) and der(u) do move the result."""
    start = {"lift.u": VALVE_COMMAND, "lift.v": 0.1, "tilt.u": -3.0, "tilt.v": -0.05}
    moving = {"lift.v": 0.5, "lift.u": 20.0, "tilt.v": -0.3, "tilt.u": 15.0}
    runs = {}
    for case, derivatives in (
        ("all", {"lift.x": 1.7, "tilt.x": -0.4, **moving}),
        ("consistent x", {"lift.x": 0.1, "tilt.x": -0.05, **moving}),
        ("no x", moving),
        ("only x", {"lift.x": 1.7, "tilt.x": -0.4}),
        ("none", {}),
    ):
        inst = Instance(jib_fmu).initialize(start)
        runs[case] = _run(inst, derivatives)
        inst.free()
    assert np.array_equal(runs["all"], runs["no x"]) and np.array_equal(runs["consistent x"], runs["no x"])
    assert np.array_equal(runs["only x"], runs["none"])
    assert not np.any(runs["all"][-1] == runs["none"][-1]), "der(v), der(u) move every output"


def test_command_derivative_is_carried_by_the_fmu_state_and_reset(jib_fmu):
    inst = Instance(jib_fmu).initialize({"lift.u": VALVE_COMMAND})
    held_state = inst.fmu.getFMUstate()  # du = 0
    inst.fmu.setRealInputDerivatives([inst.vr["lift.u"]], [1], [50.0])
    ramp_state = inst.fmu.getFMUstate()  # du = 50 V/s
    ramped = _run(inst, {}, steps=2)  # set once, kept over both steps
    inst.fmu.setFMUstate(held_state)
    held = _run(inst, {}, steps=2)
    spool = OUTPUTS.index("lift.spool")
    assert ramped[-1][spool] > held[-1][spool]  # a rising command opens the spool further
    inst.fmu.setFMUstate(ramp_state)
    assert np.array_equal(_run(inst, {}, steps=2), ramped)
    inst.fmu.reset()
    inst.initialize({"lift.u": VALVE_COMMAND})
    assert np.array_equal(_run(inst, {}, steps=2), held)  # reset: du back to 0
    inst.fmu.freeFMUstate(held_state)
    inst.fmu.freeFMUstate(ramp_state)
    inst.free()


def test_derivative_stays_until_set_again_and_is_reset(jib_fmu):
    """Two steps with the derivative set once equal two steps with it set before each;
    setting 0 holds the rate again; fmi2Reset clears it; an FMU state carries it."""
    once = _fresh(jib_fmu, 2.0)
    each = _fresh(jib_fmu, 2.0)
    held = _fresh(jib_fmu)
    assert _step_pa(once, 0.0) == _step_pa(each, 0.0) != _step_pa(held, 0.0)
    each.fmu.setRealInputDerivatives([each.vr["lift.v"]], [1], [2.0])
    assert _step_pa(once, 1e-2) == _step_pa(each, 1e-2)

    inst = _fresh(jib_fmu, 2.0)
    state = inst.fmu.getFMUstate()
    inst.fmu.setRealInputDerivatives([inst.vr["lift.v"]], [1], [0.0])
    fresh_held = _fresh(jib_fmu)
    assert _step_pa(inst, 0.0) == _step_pa(fresh_held, 0.0)  # 0 = rate held
    inst.fmu.setFMUstate(state)
    fresh_accelerating = _fresh(jib_fmu, 2.0)
    assert _step_pa(inst, 0.0) == _step_pa(fresh_accelerating, 0.0)  # restored with the state
    inst.fmu.freeFMUstate(state)

    inst.fmu.reset()
    inst.initialize({"lift.u": VALVE_COMMAND, "lift.v": 0.1})
    again_held = _fresh(jib_fmu)
    assert _step_pa(inst, 0.0) == _step_pa(again_held, 0.0)  # reset: back to 0
    for i in (once, each, held, inst, fresh_held, fresh_accelerating, again_held):
        i.free()


def test_fmu_without_interpolable_inputs_refuses_with_reason(msd_fmu):
    inst = Instance(msd_fmu).initialize()
    with pytest.raises(FMICallException):
        inst.fmu.setRealInputDerivatives([inst.vr["load.F"]], [1], [1.0])
    assert "canInterpolateInputs = false" in inst.errors()[-1]
    inst.free()


def test_binding_takes_the_same_derivative_as_the_fmu(jib_fmu):
    fmu = _fresh(jib_fmu, 3.0)
    fmu.fmu.setRealInputDerivatives([fmu.vr["lift.u"]], [1], [40.0])
    fmu_pa = _step_pa(fmu, 0.0)
    fmu.free()
    model = JibHydraulics()
    model.set_many({"lift.u": VALVE_COMMAND, "lift.v": 0.1})
    model.initialize()
    assert model.interpolable_input_names == ALL_INPUTS
    model.do_step(0.0, 1e-2, input_derivatives={"lift.v": 3.0, "lift.u": 40.0})
    assert model.get("lift.pA") == fmu_pa and model.get_input_derivative("lift.v") == 3.0
    assert model.get_input_derivative("lift.u") == 40.0
    with pytest.raises(
        TableError, match="lift.pA takes no input derivative; interpolable inputs: " + ", ".join(ALL_INPUTS)
    ):
        model.set_input_derivative("lift.pA", 1.0)
    with pytest.raises(TableError, match=r"d\(tilt.v\)/dt must be a finite number"):
        model.set_input_derivative("tilt.v", math.nan)
    model.reset()
    assert model.get_input_derivative("lift.v") == 0.0


def _table_with(tmp_path, row_extra: str, field="in.load"):
    """A one-input table whose sources are the mass-spring-damper's, with extra keys on the input row."""
    msd = load_table(MSD_TABLE)
    sources = ", ".join(f'"{(msd.folder / s).as_posix()}"' for s in msd.sources)
    text = f'''[model]
identifier = "probe"
name = "probe"
header = "{(msd.folder / msd.header).as_posix()}"
sources = [{sources}]

[[variables]]
name = "load.F"
field = "{field}"
causality = "input"
start = 0.0
{row_extra}

[[variables]]
name = "k"
field = "par.k"
causality = "parameter"
start = 1.0
'''
    path = tmp_path / "probe.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    "extra, message",
    [
        ('derivative_field = "par.k"', "is the field of variable k"),
        ('derivative_field = "not a field"', "must be a ModelData member designator"),
        ('derivative_field = "der.x"\nvariability = "discrete"', "only for continuous Real inputs"),
    ],
)
def test_table_refuses_bad_derivative_fields(tmp_path, extra, message):
    with pytest.raises(TableError, match=message):
        load_table(_table_with(tmp_path, extra))
