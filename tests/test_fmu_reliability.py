"""Reliability rules of the FMI 2.0 layer, one test per finding of the fuzzing
campaign (scripts/fuzz_fmu.py), on the jib hydraulics and on the
mass-spring-damper test model:

- no value ever leaves the FMU with fmi2OK unless it is finite: a NaN or inf
  computed by the model is a model failure (logged, error state, fmi2Error);
- a restored or deserialized FMU state is checked like start values and
  refused, with the function, the variable and the allowed range logged;
- FMI 2.0's state machine around the error state (fmi2SetFMUstate of a state
  saved in it, fmi2Terminate, fmi2GetRealStatus) and a time that cannot
  overflow;
- no call runs unbounded;
- `fmu-build --validate` refuses archive members with absolute paths or `..`.
"""

from __future__ import annotations

import ctypes
import math
import struct
import sys
import zipfile
from pathlib import Path

import pytest
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import fmi2LastSuccessfulTime
from fmu_support import Instance, refused_step_in_subprocess

from fmu_build.validate import validate_fmu

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
from fuzz_fmu import FMI_STATE_FROM_END, HEADER_SIZE, blob_state, with_checksum  # noqa: E402

TESTS = Path(__file__).parent
ERROR_BIT, STEP_COMPLETE_BIT = 0x80, 0x04


@pytest.fixture(params=["jib", "msd"])
def fmu(request):
    return request.getfixturevalue(f"{request.param}_fmu")


def refused(inst, call, *args, **kwargs) -> str:
    with pytest.raises(FMICallException):
        call(*args, **kwargs)
    return inst.errors()[-1]


def all_reals(inst):
    return [v.valueReference for v in inst.md.modelVariables if v.type == "Real"]


def blob_of(inst) -> bytes:
    state = inst.fmu.getFMUstate()
    blob = inst.fmu.serializeFMUstate(state)
    inst.fmu.freeFMUstate(state)
    return blob


# ---- non-finite values -------------------------------------------------------


def test_a_non_finite_model_result_is_a_model_failure_never_fmi2ok(msd_fmu):
    """The test model computes support.F = k x and dv/dt = (F - k x - d v)/m without any
    check of its own: x = 1e307 makes them inf. The layer, not the model, must catch that."""
    inst = Instance(msd_fmu, kind="me").initialize()
    inst.fmu.enterContinuousTimeMode()
    inst.fmu.setContinuousStates((ctypes.c_double * 2)(1e307, 0.0), 2)
    dx = (ctypes.c_double * 2)()
    message = refused(inst, inst.fmu.getDerivatives, dx, 2)
    assert message.startswith("fmi2GetDerivatives at t = 0: the model computed ") and "not a finite number" in message
    assert "support.F = inf" in message or "der(mass.v) = -inf" in message  # the first non-finite variable
    # now in the error state: getters are allowed, but never hand out the -inf with fmi2OK
    assert "not a finite number" in refused(inst, inst.fmu.getDerivatives, dx, 2)
    message = refused(inst, inst.fmu.getReal, all_reals(inst))
    assert "fmi2GetReal" in message and ("support.F" in message or "der(mass.v)" in message)
    assert inst.get(["mass.x"]) == [1e307]  # a finite value is still readable (debugging in the error state)
    assert "not allowed in state error" in refused(inst, inst.fmu.terminate)
    inst.fmu.reset()
    inst.initialize()
    inst.free()


def test_huge_inputs_give_finite_values_or_an_error(fmu):
    inst = Instance(fmu)
    inputs = [v.name for v in inst.md.modelVariables if v.causality == "input" and v.type == "Real"]
    inst.free()
    for magnitude in (1e150, 1e300, 1.7e308):
        inst = Instance(fmu).initialize()
        try:
            inst.set_values({name: magnitude * (-1) ** k for k, name in enumerate(inputs)})
        except FMICallException:
            inst.free()
            continue  # out of the table's range: refused, fine
        try:
            inst.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e-3)
        except FMICallException:
            assert inst.errors()[-1].startswith("fmi2DoStep")
        try:
            values = inst.fmu.getReal(all_reals(inst))
        except FMICallException:
            values = []
        assert all(map(math.isfinite, values)), (magnitude, values)
        inst.free()


# ---- restored and deserialized states ----------------------------------------


def slot_of(blob: bytes, value: float) -> int:
    """Byte offset of the one double equal to value in the state part of a blob."""
    packed = struct.pack("<d", value)
    hits = [k for k in range(HEADER_SIZE, len(blob) - 7, 8) if blob[k : k + 8] == packed]
    assert len(hits) == 1, hits
    return hits[0]


def forge(blob: bytes, offset: int, value: float) -> bytes:
    forged = bytearray(blob)
    struct.pack_into("<d", forged, offset, value)
    return with_checksum(forged)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, "below", "above"])
def test_a_forged_parameter_in_a_serialized_state_is_refused_with_name_and_range(fmu, bad):
    inst = Instance(fmu)
    parameter = next(
        v
        for v in inst.md.modelVariables
        if v.causality == "parameter"
        and v.type == "Real"
        and v.min is not None
        and v.max is not None
        and float(v.min) > 0
    )
    lo, hi = float(parameter.min), float(parameter.max)
    marker = lo + (hi - lo) * 0.123456789012345  # a value no other slot holds
    inst.initialize({parameter.name: marker})
    blob = blob_of(inst)
    value = {"below": lo * 0.5, "above": hi * 2.0}.get(bad, bad)
    message = refused(inst, inst.fmu.deSerializeFMUstate, forge(blob, slot_of(blob, marker), value))
    assert "fmi2DeSerializeFMUstate" in message and parameter.name in message
    assert f"{lo:g}" in message and f"{hi:g}" in message  # the allowed range
    inst.free()


def test_nan_in_any_slot_of_a_state_is_refused_or_harmless(fmu):
    """Every 8-byte slot of a serialized running state, in turn, set to NaN: the blob is
    refused, or (a slot of no consequence) restoring it gives finite values or errors."""
    inst = Instance(fmu).initialize()
    inst.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e-3)
    blob = blob_of(inst)
    n_refused = n_slots = 0
    for offset in range(HEADER_SIZE, len(blob) - 16, 8):
        n_slots += 1
        try:
            state = inst.fmu.deSerializeFMUstate(forge(blob, offset, math.nan))
        except FMICallException:
            n_refused += 1
            assert inst.errors()[-1].startswith("fmi2DeSerializeFMUstate: ")
            continue
        inst.fmu.setFMUstate(state)
        inst.fmu.freeFMUstate(state)
        try:
            assert all(map(math.isfinite, inst.fmu.getReal(all_reals(inst))))
        except FMICallException:
            pass
    # every table variable and the time fields are checked
    assert n_refused >= len(inst.md.modelVariables) + 4, (n_refused, n_slots)
    inst.free()


@pytest.mark.parametrize("word", [0, 0x3, ERROR_BIT | STEP_COMPLETE_BIT, 0x08, 0x10, 0x100])
def test_a_forged_fmi_state_word_is_refused(jib_fmu, word):
    """Only one FMI state, one a Co-Simulation instance can be in (stepFailed, eventMode: no)."""
    inst = Instance(jib_fmu).initialize()
    forged = bytearray(blob_of(inst))
    struct.pack_into("<I", forged, len(forged) - FMI_STATE_FROM_END, word)
    message = refused(inst, inst.fmu.deSerializeFMUstate, with_checksum(forged))
    assert "fmi2DeSerializeFMUstate" in message and "Co-Simulation instance cannot be in" in message
    inst.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e-3)  # the instance is unharmed
    inst.free()


def test_a_state_saved_in_the_error_state_restores_the_error_state(jib_fmu):
    """FMI 2.0.4 2.1.3: after fmi2Error the simulation restarts only from a state saved
    in a non-erroneous state. A state saved in the error state puts the instance back
    into it: getters yes; fmi2DoStep, fmi2Terminate, fmi2GetRealStatus no."""
    inst = Instance(jib_fmu).initialize({"solver.internalStep": 1e-9})  # h = 0.01: 1e7 > 100000 sub-steps
    good = inst.fmu.getFMUstate()
    message = refused(inst, inst.fmu.doStep, currentCommunicationPoint=0.0, communicationStepSize=0.01)
    assert "solver.internalStep = 1e-09 s" in message and "100000" in message, message
    in_error = inst.fmu.getFMUstate()
    assert blob_state(inst.fmu.serializeFMUstate(in_error))[0] == "error"
    other = Instance(jib_fmu).initialize()
    other.fmu.setFMUstate(in_error)  # accepted: the call is allowed; the state it restores is the error state
    assert any("saved in the error state" in m for _, _, m in other.messages)
    assert "not allowed in state error" in refused(
        other, other.fmu.doStep, currentCommunicationPoint=0.0, communicationStepSize=1e-3
    )
    assert "not allowed in state error" in refused(other, other.fmu.terminate)
    assert "not allowed in state error" in refused(other, other.fmu.getRealStatus, fmi2LastSuccessfulTime)
    assert all(map(math.isfinite, other.fmu.getReal(all_reals(other))))  # values are finite and readable
    other.fmu.setFMUstate(good)  # a state saved before the failure: a restart point
    other.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e-6)  # 1000 sub-steps of 1 ns: runs
    # the same through bytes
    blob = inst.fmu.serializeFMUstate(in_error)
    restored = other.fmu.deSerializeFMUstate(blob)
    other.fmu.setFMUstate(restored)
    assert "not allowed in state error" in refused(
        other, other.fmu.doStep, currentCommunicationPoint=0.0, communicationStepSize=1e-3
    )
    other.fmu.reset()  # and reset leaves it
    other.initialize()
    other.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e-3)
    for state in (good, in_error, restored):
        inst.fmu.freeFMUstate(state)
    inst.free()
    other.free()


# ---- time ------------------------------------------------------------------------


def test_time_never_overflows_and_last_successful_time_is_finite(msd_fmu):
    inst = Instance(msd_fmu).initialize(start_time=1e308)
    assert "not a finite time" in refused(
        inst, inst.fmu.doStep, currentCommunicationPoint=1e308, communicationStepSize=1e308
    )
    assert inst.fmu.getRealStatus(fmi2LastSuccessfulTime) == 1e308
    inst.free()
    inst = Instance(msd_fmu).initialize(start_time=1e20)  # 1e20 + 1e-3 == 1e20: the step would not advance
    assert "not a finite time after the current one" in refused(
        inst, inst.fmu.doStep, currentCommunicationPoint=1e20, communicationStepSize=1e-3
    )
    inst.free()
    inst = Instance(msd_fmu)
    assert "stopTime" in refused(inst, inst.fmu.setupExperiment, startTime=0.0, stopTime=math.inf)
    inst.free()


# ---- bounded work ------------------------------------------------------------------


def test_a_step_needing_too_many_sub_steps_is_refused_not_run(jib_fmu):
    """solver.internalStep = 1e-9 s and h = 0.01 s: 1e7 RK4 sub-steps. The model refuses any
    doStep needing more than 100000 with fmi2Error naming solver.internalStep and the bound,
    at once. Run in a subprocess, so that a hang is a failed test, not a stuck suite."""
    message = refused_step_in_subprocess(jib_fmu, 0.01, {"solver.internalStep": 1e-9})
    assert "solver.internalStep" in message and ("100000" in message or "1e+05" in message), message


# ---- validation of the archive -------------------------------------------------------


@pytest.mark.parametrize(
    "member", ["/tmp/hydrocosim-evil.txt", "../evil.txt", "documentation/../../evil.txt", "C:/evil.txt"]
)
def test_validate_refuses_absolute_and_escaping_member_names(jib_fmu, tmp_path, member):
    bad = tmp_path / "bad.fmu"
    with zipfile.ZipFile(jib_fmu) as source, zipfile.ZipFile(bad, "w") as target:
        for item in source.infolist():
            target.writestr(item, source.read(item))
        target.writestr(zipfile.ZipInfo(member), b"outside")
    problems = validate_fmu(bad)
    assert len(problems) == 1 and repr(member) in problems[0], problems
    assert ("absolute path" in problems[0]) == (member.startswith("/") or member.startswith("C:"))
    assert not Path("/tmp/hydrocosim-evil.txt").exists()  # nothing was extracted
