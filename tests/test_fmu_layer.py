"""The FMI 2.0 layer's contracts, on the mass-spring-damper test model.

Physics is checked against the closed-form damped oscillator; FMI behaviour
against the standard (state machine, refusals, GUID, state round trips).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.fmi1 import FMICallException
from fmu_support import Instance, run_cs

M, K, D, X0 = 1.0, 100.0, 2.0, 0.1  # the table's start values, restated here


def oscillator(t, m=M, k=K, d=D, x0=X0, v0=0.0):
    """Closed-form free response of m x'' + d x' + k x = 0 (underdamped)."""
    w0 = math.sqrt(k / m)
    zeta = d / (2.0 * m * w0)
    wd = w0 * math.sqrt(1.0 - zeta**2)
    t = np.asarray(t)
    return np.exp(-zeta * w0 * t) * (x0 * np.cos(wd * t) + (v0 + zeta * w0 * x0) / wd * np.sin(wd * t))


def test_cs_matches_closed_form(msd_fmu):
    inst = Instance(msd_fmu).initialize()
    h, n = 1e-3, 2000
    x = np.array(run_cs(inst, 0.0, n, h, ["mass.x"]))[:, 0]
    inst.free()
    t = h * np.arange(1, n + 1)
    # RK4 with 1e-4 s sub-steps: global error ~ (w h)^4 x0 ~ 1e-10 m
    assert np.max(np.abs(x - oscillator(t))) < 1e-9


def test_me_with_cvode_matches_closed_form(msd_fmu):
    result = simulate_fmu(
        msd_fmu,
        fmi_type="ModelExchange",
        stop_time=2.0,
        output_interval=1e-3,
        relative_tolerance=1e-9,
        output=["mass.x"],
    )
    assert np.max(np.abs(result["mass.x"] - oscillator(result["time"]))) < 1e-7 * X0 * 10


def test_boolean_parameter_switches_damper_off(msd_fmu):
    inst = Instance(msd_fmu).initialize(booleans={"damper.enabled": False})
    assert inst.fmu.getBoolean([inst.vr["damper.enabled"]]) == [False]
    h, n = 1e-3, 1000
    x = np.array(run_cs(inst, 0.0, n, h, ["mass.x"]))[:, 0]
    inst.free()
    t = h * np.arange(1, n + 1)
    assert np.max(np.abs(x - X0 * np.cos(10.0 * t))) < 1e-9  # undamped: x0 cos(w0 t)


def test_integer_substeps_give_fourth_order_convergence(msd_fmu):
    """RK4's global error falls 16-fold when its sub-step halves (solver.substeps 1 -> 2)."""
    errors = []
    for substeps in (1, 2):
        inst = Instance(msd_fmu).initialize(integers={"solver.substeps": substeps})
        assert inst.fmu.getInteger([inst.vr["solver.substeps"]]) == [substeps]
        h, n = 0.02, 50
        x = np.array(run_cs(inst, 0.0, n, h, ["mass.x"]))[:, 0]
        inst.free()
        errors.append(np.max(np.abs(x - oscillator(h * np.arange(1, n + 1)))))
    assert 12.0 < errors[0] / errors[1] < 20.0


def test_time_is_t0_plus_n_h(msd_fmu):
    inst = Instance(msd_fmu).initialize(start_time=0.25)
    h, n = 0.1, 37
    for k in range(n):
        inst.fmu.doStep(currentCommunicationPoint=0.25 + k * h, communicationStepSize=h)
    from fmpy.fmi2 import fmi2LastSuccessfulTime

    assert inst.fmu.getRealStatus(fmi2LastSuccessfulTime) == 0.25 + n * h  # not the accumulated sum of h
    # a new step size restarts the count from the current time (variable communication steps)
    t1, h2 = 0.25 + n * h, 0.03
    for k in range(11):
        inst.fmu.doStep(currentCommunicationPoint=t1 + k * h2, communicationStepSize=h2)
    assert inst.fmu.getRealStatus(fmi2LastSuccessfulTime) == t1 + 11 * h2
    inst.free()


def test_input_force_moves_the_equilibrium(msd_fmu):
    """A constant force F settles the mass at x = F/k (static balance); after 25 s the
    transient has decayed by exp(-zeta w0 t) = exp(-25)."""
    inst = Instance(msd_fmu).initialize({"mass.x0": 0.0})
    rows = run_cs(inst, 0.0, 2500, 1e-2, ["mass.x", "support.F"], inputs=lambda t: {"load.F": 50.0})
    inst.free()
    x, support = rows[-1]
    assert x == pytest.approx(50.0 / K, rel=1e-6)
    assert support == pytest.approx(50.0, rel=1e-6)


def test_wrong_guid_is_refused(msd_fmu):
    with pytest.raises(Exception, match="instantiate"):
        Instance(msd_fmu, guid="{12345678-1234-4123-8123-123456789abc}")


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, 2e6])
def test_bad_parameter_value_is_refused_with_name_and_range(msd_fmu, value):
    inst = Instance(msd_fmu)
    with pytest.raises(FMICallException):
        inst.fmu.setReal([inst.vr["mass.m"]], [value])
    message = inst.errors()[-1]
    assert "mass.m" in message and "1e-06" in message and "1e+06" in message
    inst.initialize()
    assert inst.get(["mass.m"]) == [M]  # nothing was written
    inst.free()


def test_a_refused_vector_set_changes_nothing(msd_fmu):
    inst = Instance(msd_fmu)
    with pytest.raises(FMICallException):
        inst.fmu.setReal(inst.refs(["spring.k", "damper.d"]), [5.0, -1.0])  # second is below min 0
    inst.initialize()
    assert inst.get(["spring.k", "damper.d"]) == [K, D]
    inst.free()


def test_fixed_parameter_cannot_change_after_initialization(msd_fmu):
    inst = Instance(msd_fmu).initialize()
    with pytest.raises(FMICallException):
        inst.fmu.setReal([inst.vr["spring.k"]], [50.0])
    assert "spring.k" in inst.errors()[-1] and "fixed" in inst.errors()[-1]
    inst.fmu.setReal([inst.vr["load.F"]], [1.0])  # an input may change between steps
    inst.free()


FMI2_ERROR = 3


def raw_call(inst, function: str, *args) -> int:
    """Call an FMI function fmpy does not bind for this interface; returns the fmi2Status."""
    from ctypes import c_int, c_void_p

    f = getattr(inst.fmu.dll, function)
    f.restype = c_int
    return f(c_void_p(inst.fmu.component), *args)


def call_refused(inst, call, *args, **kwargs) -> str:
    with pytest.raises(FMICallException):
        call(*args, **kwargs)
    return inst.errors()[-1]


def test_forbidden_call_sequences_are_refused_with_a_reason(msd_fmu):
    inst = Instance(msd_fmu)
    assert "not allowed in state instantiated" in call_refused(
        inst, inst.fmu.doStep, currentCommunicationPoint=0.0, communicationStepSize=1e-3
    )
    assert "not allowed" in call_refused(inst, inst.fmu.exitInitializationMode)
    assert "not allowed" in call_refused(inst, inst.fmu.getReal, [0])
    inst.fmu.setupExperiment(startTime=0.0, stopTime=0.01)
    inst.fmu.enterInitializationMode()
    assert "not allowed" in call_refused(inst, inst.fmu.setupExperiment, startTime=0.0)
    inst.fmu.exitInitializationMode()
    assert "currentCommunicationPoint" in call_refused(
        inst, inst.fmu.doStep, currentCommunicationPoint=0.5, communicationStepSize=1e-3
    )
    assert "must be a finite number > 0" in call_refused(
        inst, inst.fmu.doStep, currentCommunicationPoint=0.0, communicationStepSize=-1e-3
    )
    assert "stopTime" in call_refused(inst, inst.fmu.doStep, currentCommunicationPoint=0.0, communicationStepSize=0.02)
    assert "does not exist" in call_refused(inst, inst.fmu.getReal, [999])
    assert "is a Integer variable, not Real" in call_refused(inst, inst.fmu.getReal, [inst.vr["solver.substeps"]])
    assert "not a parameter or an input" in call_refused(inst, inst.fmu.setReal, [inst.vr["mass.x"]], [1.0])
    assert raw_call(inst, "fmi2EnterEventMode") == FMI2_ERROR
    assert "fmi2EnterEventMode is a Model Exchange function" in inst.errors()[-1]
    assert "unknown log category 'logNonsense'" in call_refused(inst, inst.fmu.setDebugLogging, True, ["logNonsense"])
    inst.fmu.setDebugLogging(True, ["logEvents", "logAll"])
    inst.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e-3)  # still works
    assert any(c == "logAll" and "fmi2DoStep" in m for _, c, m in inst.messages)
    inst.fmu.terminate()
    assert "not allowed in state terminated" in call_refused(
        inst, inst.fmu.doStep, currentCommunicationPoint=1e-3, communicationStepSize=1e-3
    )
    inst.free()


def test_model_exchange_interface(msd_fmu):
    from ctypes import c_double

    inst = Instance(msd_fmu, kind="me")
    assert raw_call(inst, "fmi2DoStep", c_double(0.0), c_double(1e-3), 0) == FMI2_ERROR
    assert "fmi2DoStep is a Co-Simulation function" in inst.errors()[-1]
    inst.initialize()
    inst.fmu.enterContinuousTimeMode()
    x = (c_double * 2)()
    dx = (c_double * 2)()
    nominal = (c_double * 2)()
    inst.fmu.getContinuousStates(x, 2)
    assert list(x) == [X0, 0.0]
    inst.fmu.setContinuousStates((c_double * 2)(0.05, 1.0), 2)
    inst.fmu.setReal([inst.vr["load.F"]], [3.0])
    inst.fmu.getDerivatives(dx, 2)
    assert list(dx) == [1.0, (3.0 - K * 0.05 - D * 1.0) / M]  # dx/dt = v, m dv/dt = F - k x - d v
    inst.fmu.fmi2GetNominalsOfContinuousStates(inst.fmu.component, nominal, 2)
    assert list(nominal) == [0.1, 1.0]  # the table's nominal for mass.x, default 1
    assert "got 3 states, this model has 2" in call_refused(inst, inst.fmu.getDerivatives, dx, 3)
    assert "not a finite number" in call_refused(inst, inst.fmu.setContinuousStates, (c_double * 2)(math.nan, 0.0), 2)
    inst.free()


def test_null_component_and_null_arguments_are_errors_not_crashes(msd_fmu):
    from ctypes import POINTER, c_double, c_int, c_size_t, c_uint, c_void_p

    inst = Instance(msd_fmu).initialize()
    dll = inst.fmu.dll
    for name, args in (
        ("fmi2DoStep", (c_double(0.0), c_double(1e-3), 0)),
        ("fmi2Terminate", ()),
        ("fmi2Reset", ()),
        ("fmi2EnterInitializationMode", ()),
    ):
        f = getattr(dll, name)
        f.restype = c_int
        assert f(c_void_p(None), *args) == FMI2_ERROR, name
    get_real = dll.fmi2GetReal
    get_real.restype = c_int
    get_real.argtypes = [c_void_p, POINTER(c_uint), c_size_t, POINTER(c_double)]
    assert get_real(c_void_p(inst.fmu.component), None, 1, None) == FMI2_ERROR
    assert "argument vr is NULL" in inst.errors()[-1]
    assert get_real(c_void_p(inst.fmu.component), None, 0, None) == 0  # nothing asked: fmi2OK
    inst.free()


def test_out_of_memory_is_a_logged_fatal_message_not_a_crash(msd_fmu):
    """The importer's allocateMemory failing: fmi2Instantiate returns NULL, and
    fmi2GetFMUstate fails with fmi2Error; both say why in category logStatusFatal."""
    from fmpy import calloc
    from fmpy.fmi2 import FMU2Slave, fmi2CallbackAllocateMemoryTYPE
    from fmu_support import extract

    from fmu_build.validate import recording_callbacks

    budget = {"left": 0}

    def allocate(count, size):
        if budget["left"] <= 0:
            return None
        budget["left"] -= 1
        return calloc(count, size)

    messages = []
    callbacks = recording_callbacks(messages)
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(allocate)
    probe = Instance(msd_fmu)  # for the model description
    probe.free()
    fmu = FMU2Slave(
        guid=probe.md.guid,
        unzipDirectory=str(extract(msd_fmu)),
        modelIdentifier=probe.md.coSimulation.modelIdentifier,
        instanceName="oom",
    )
    with pytest.raises(Exception, match="Failed to instantiate"):  # fmpy's own, for a NULL instance
        fmu.instantiate(callbacks=callbacks)
    assert messages[-1][1] == "logStatusFatal" and "out of memory" in messages[-1][2]
    budget["left"] = 2  # the instance and its name, nothing more
    fmu.instantiate(callbacks=callbacks)
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    with pytest.raises(FMICallException):
        fmu.getFMUstate()
    assert messages[-1][1] == "logStatusFatal" and "fmi2GetFMUstate: out of memory" in messages[-1][2]
    fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e-3)  # the instance is unharmed
    fmu.terminate()
    fmu.freeInstance()
