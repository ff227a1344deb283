#!/usr/bin/env python3
"""Property-based fuzzing of an FMU built by fmu_build (hypothesis).

Each example instantiates the FMU (Co-Simulation or Model Exchange, drawn)
and makes a random sequence of FMI calls: legal and illegal orders, random
value references (existing or not, of the wrong type), values inside and
outside every range (NaN, inf, huge), doStep with right and wrong times and
step sizes, FMU states saved, restored, serialized and forged (a valid header
and checksum around NaN/inf/huge/random bytes in any 8-byte slot or in the
FMI-state word). After every call the properties are checked:

- no call hangs (each is timed; slower than --max-call-seconds is reported);
- no Python-level exception except the FMI error status;
- a getter that returns fmi2OK/fmi2Warning returns finite values only, and
  fmi2GetRealStatus(fmi2LastSuccessfulTime) a finite time;
- the state machine is FMI 2.0's (its own table below, independent of the
  layer's): a call not allowed in the current state is refused, the state an
  accepted call leads to is the standard's, a failing call leaves the state
  or enters the error state (only calls that run the model may), the error
  state is left only by fmi2Reset or fmi2SetFMUstate of a state saved
  outside it. The current state is observed through the FMU's own
  serialized state (its FMI-state word), so observing changes nothing.

A crash ends the process: run it as a subprocess when it must not take a
caller down (the test suite does). Prints a JSON report of counts.

    python scripts/fuzz_fmu.py --fmu path/to/x.fmu --sequences 2000 [--seed N]
    python scripts/fuzz_fmu.py --model jib-hydraulics --sequences 500
    python scripts/fuzz_fmu.py --fmu x.fmu --library x_asan.so   # another binary of the same FMU

--shrink lets hypothesis minimise the first violating sequence and print it
(otherwise violations are collected and counted, and the campaign goes on).
"""

from __future__ import annotations

import argparse
import ctypes
import json
import math
import shutil
import struct
import sys
import tempfile
import time
import zipfile
from pathlib import Path

HEADER_SIZE = 88  # SerialHeader: magic[8], format, state size, guid[64], checksum (fmi2_layer.c)
CHECKSUM_AT = 80
# SimulationState = ModelData, then 5 doubles (time, start, stop, step origin, step size),
# steps (u64), stopTimeDefined, fmiState, valuesStale (ints), 4 bytes of padding: offsets from the end.
FMI_STATE_FROM_END = 12
TIME_FROM_END = 64

CS_STATES = {"instantiated", "initializationMode", "stepComplete", "terminated", "error"}
ME_STATES = {"instantiated", "initializationMode", "eventMode", "continuousTimeMode", "terminated", "error"}
STATE_BITS = {
    1: "instantiated",
    2: "initializationMode",
    4: "stepComplete",
    8: "stepFailed",
    16: "eventMode",
    32: "continuousTimeMode",
    64: "terminated",
    128: "error",
}
ALL = CS_STATES | ME_STATES
# FMI 2.0.4 state tables (3.2.3 Model Exchange, 4.2.4 Co-Simulation): where each call may be made.
ALLOWED = {
    "setDebugLogging": ALL,
    "reset": ALL,
    "getFMUstate": ALL,
    "setFMUstate": ALL,
    "freeFMUstate": ALL,
    "serializeFMUstate": ALL,
    "deSerializeFMUstate": ALL,
    "setupExperiment": {"instantiated"},
    "enterInitializationMode": {"instantiated"},
    "exitInitializationMode": {"initializationMode"},
    "terminate": {"stepComplete", "stepFailed", "eventMode", "continuousTimeMode"},
    "getReal": ALL - {"instantiated"},
    "getInteger": ALL - {"instantiated"},
    "getBoolean": ALL - {"instantiated"},
    "setReal": {"instantiated", "initializationMode", "stepComplete", "eventMode", "continuousTimeMode"},
    "setInteger": {"instantiated", "initializationMode", "stepComplete", "eventMode", "continuousTimeMode"},
    "setBoolean": {"instantiated", "initializationMode", "stepComplete", "eventMode", "continuousTimeMode"},
    "doStep": {"stepComplete"},
    "getRealStatus": {"stepComplete", "stepFailed", "terminated"},
    "enterEventMode": {"eventMode", "continuousTimeMode"},
    "newDiscreteStates": {"eventMode"},
    "enterContinuousTimeMode": {"eventMode"},
    "completedIntegratorStep": {"continuousTimeMode"},
    "setTime": {"eventMode", "continuousTimeMode"},
    "setContinuousStates": {"continuousTimeMode"},
    "getDerivatives": {"initializationMode", "eventMode", "continuousTimeMode", "terminated", "error"},
    "getContinuousStates": {"initializationMode", "eventMode", "continuousTimeMode", "terminated", "error"},
}
# Calls that run the model, so may fail inside it and enter the error state.
MODEL_CALLS = {
    "exitInitializationMode",
    "doStep",
    "getReal",
    "getInteger",
    "getBoolean",
    "getDerivatives",
    "getContinuousStates",
}
# The state an accepted call leads to (None: unchanged).
TARGET = {
    "enterInitializationMode": "initializationMode",
    "terminate": "terminated",
    "reset": "instantiated",
    "enterEventMode": "eventMode",
    "enterContinuousTimeMode": "continuousTimeMode",
}
SPECIAL = [math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324, -0.0, 1e-300]


def fnv1a(data: bytes) -> int:
    h = 14695981039346656037
    for b in data:
        h = ((h ^ b) * 1099511628211) & 0xFFFFFFFFFFFFFFFF
    return h


def with_checksum(blob: bytearray) -> bytes:
    struct.pack_into("<Q", blob, CHECKSUM_AT, fnv1a(bytes(blob[HEADER_SIZE:])))
    return bytes(blob)


def blob_state(blob: bytes) -> tuple[str, float]:
    (word,) = struct.unpack_from("<I", blob, len(blob) - FMI_STATE_FROM_END)
    (t,) = struct.unpack_from("<d", blob, len(blob) - TIME_FROM_END)
    return STATE_BITS.get(word, f"invalid(0x{word:x})"), t


class Report:
    def __init__(self):
        self.sequences = 0
        self.calls = 0
        self.accepted: dict[str, int] = {}
        self.refused: dict[str, int] = {}
        self.forged = {"accepted": 0, "refused": 0}
        self.model_failures = 0
        self.slow_calls: list[str] = []
        self.anomalies: list[str] = []
        self.max_call_seconds = 0.0

    def as_dict(self):
        return {
            "sequences": self.sequences,
            "calls": self.calls,
            "accepted": self.accepted,
            "refused": self.refused,
            "forged_states": self.forged,
            "model_failures": self.model_failures,
            "slowest_call_s": round(self.max_call_seconds, 3),
            "slow_calls": self.slow_calls[:50],
            "n_slow_calls": len(self.slow_calls),
            "anomalies": self.anomalies[:200],
            "n_anomalies": len(self.anomalies),
        }


class Session:
    """One instance and the oracle's view of it."""

    def __init__(self, unzipdir: Path, md, kind: str, report: Report, max_call_seconds: float):
        from fmpy.fmi2 import FMU2Model, FMU2Slave

        from fmu_build.validate import recording_callbacks

        self.md, self.kind, self.report = md, kind, report
        self.max_call_seconds = max_call_seconds
        self.messages: list = []
        self._callbacks = recording_callbacks(self.messages)
        cls = FMU2Slave if kind == "cs" else FMU2Model
        self.fmu = cls(
            guid=md.guid,
            unzipDirectory=str(unzipdir),
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName="fuzz",
        )
        self.fmu.instantiate(callbacks=self._callbacks)
        self.variables = list(md.modelVariables)
        self.nx = md.numberOfContinuousStates
        self.saved: list = []  # FMU state handles
        self.blobs: list[bytes] = []
        self.log: list[str] = []
        self.errors_logged = True  # until fmi2SetDebugLogging switches logStatusError off
        self.state, self.time = self.observe()

    # -- observation through the FMU's own state ----------------------------
    def observe(self) -> tuple[str, float]:
        f = self.fmu
        handle = f.getFMUstate()
        try:
            blob = f.serializeFMUstate(handle)
        finally:
            f.freeFMUstate(handle)
        return blob_state(blob)

    def anomaly(self, text: str):
        self.report.anomalies.append(f"[{self.kind}] {text} | last calls: {'; '.join(self.log[-6:])}")

    def finite(self, call: str, values):
        bad = [x for x in values if not math.isfinite(x)]
        if bad:
            self.anomaly(f"{call} returned fmi2OK with non-finite values {bad[:3]}")

    # -- one call ------------------------------------------------------------
    def call(self, name: str, function, *args, describe: str = "", new_state: str | None = None):
        """Make the call, time it, check the state machine; returns (ok, result)."""
        from fmpy.fmi1 import FMICallException

        before, _ = self.state, self.time
        self.log.append(f"{name}({describe})")
        self.report.calls += 1
        n_messages = len(self.messages)
        start = time.perf_counter()
        ok, result = True, None
        try:
            result = function(*args)
        except FMICallException:
            ok = False
        except Exception as e:  # anything but an FMI status is a defect
            self.anomaly(f"{name}: {type(e).__name__}: {e}")
            ok = False
        elapsed = time.perf_counter() - start
        self.report.max_call_seconds = max(self.report.max_call_seconds, elapsed)
        if elapsed > self.max_call_seconds:
            self.report.slow_calls.append(f"[{self.kind}] {name}({describe}) took {elapsed:.1f} s")
        counts = self.report.accepted if ok else self.report.refused
        counts[name] = counts.get(name, 0) + 1
        if not ok and len(self.messages) == n_messages and self.errors_logged:
            self.anomaly(f"{name} returned fmi2Error without logging a reason")
        after, self.time = self.observe()
        allowed = ALLOWED.get(name)
        if allowed is not None and before not in allowed and ok:
            self.anomaly(f"{name} accepted in state {before} (FMI 2.0 allows it in {sorted(allowed)})")
        if ok:
            expected = new_state or TARGET.get(name) or before
            if name == "exitInitializationMode":
                expected = "stepComplete" if self.kind == "cs" else "eventMode"
            if after != expected:
                self.anomaly(f"{name} accepted: state {before} -> {after}, expected {expected}")
        elif after != before:
            if not (after == "error" and name in MODEL_CALLS):
                self.anomaly(f"{name} refused but changed the state {before} -> {after}")
            else:
                self.report.model_failures += 1
        if after not in (CS_STATES if self.kind == "cs" else ME_STATES):
            self.anomaly(f"after {name} the FMU is in state {after}")
        if not math.isfinite(self.time):
            self.anomaly(f"after {name} the FMU's time is {self.time}")
        self.state = after
        return ok, result

    def raw(self, function: str, argtypes: list, *args):
        """Call an FMI function by name, also one of the other interface (fmpy binds only its own)."""
        from fmpy.fmi1 import FMICallException

        fn = self.fmu.dll[function]  # a fresh function object: fmpy's own bindings stay untouched
        fn.argtypes = [ctypes.c_void_p, *argtypes]
        fn.restype = ctypes.c_int
        status = fn(self.fmu.component, *args)
        if status > 1:
            raise FMICallException(function, status)
        return status

    def free(self):
        for handle in self.saved:
            try:
                self.fmu.freeFMUstate(handle)
            except Exception:
                pass
        self.fmu.freeInstance()


def build_strategies():
    from hypothesis import strategies as st

    any_float = st.one_of(st.sampled_from(SPECIAL), st.floats(allow_nan=True, allow_infinity=True))
    return st, any_float


def run_sequence(data, unzipdir: Path, md, report: Report, n_calls: int, max_call_seconds: float):
    """One example: draws from hypothesis' `data`, calls the FMU, checks the properties."""
    st, any_float = build_strategies()
    from fmpy.fmi2 import fmi2LastSuccessfulTime

    kind = data.draw(st.sampled_from(["cs", "me"]), label="kind")
    s = Session(unzipdir, md, kind, report, max_call_seconds)
    f = s.fmu
    variables = s.variables
    n_vars = len(variables)
    by_type = {t: [v for v in variables if v.type == t] for t in ("Real", "Integer", "Boolean")}
    settable = [v for v in variables if v.causality in ("parameter", "input")]

    def value_for(v):
        lo = float(v.min) if v.min is not None else -1e3
        hi = float(v.max) if v.max is not None else 1e3
        start = float(v.start) if v.start not in (None, "") and v.type == "Real" else 1.0
        return data.draw(
            st.one_of(
                st.just(start),
                st.floats(0.5, 1.5).map(lambda r: start * r),
                st.floats(lo, hi),
                st.sampled_from([lo, hi]),
                any_float,
            ),
            label=f"value {v.name}",
        )

    def vr_for(type_: str):
        pool = by_type[type_] or variables
        return data.draw(
            st.one_of(
                st.sampled_from(pool).map(lambda v: v.valueReference),
                st.integers(0, n_vars - 1),
                st.integers(n_vars, 2**32 - 1),
            ),
            label="vr",
        )

    def do_set():
        type_ = data.draw(st.sampled_from(["Real", "Real", "Real", "Integer", "Boolean"]), label="set type")
        candidates = [v for v in settable if v.type == type_] or settable
        n = data.draw(st.integers(1, 3), label="n set")
        chosen = [data.draw(st.sampled_from(candidates)) for _ in range(n)]
        refs = [v.valueReference if data.draw(st.integers(0, 9)) else vr_for(type_) for v in chosen]
        if type_ == "Real":
            values = [value_for(v) for v in chosen]
            s.call("setReal", f.setReal, refs, values, describe=f"{refs}, {values}")
        elif type_ == "Integer":
            values = [data.draw(st.one_of(st.integers(-2, 5), st.integers(-(2**31), 2**31 - 1))) for _ in chosen]
            s.call("setInteger", f.setInteger, refs, values, describe=f"{refs}, {values}")
        else:
            values = [data.draw(st.booleans()) for _ in chosen]
            s.call("setBoolean", f.setBoolean, refs, values, describe=f"{refs}, {values}")

    def do_get():
        type_ = data.draw(st.sampled_from(["Real", "Real", "Integer", "Boolean"]), label="get type")
        if data.draw(st.booleans(), label="all"):
            refs = [v.valueReference for v in by_type[type_]]
        else:
            refs = [vr_for(type_) for _ in range(data.draw(st.integers(1, 3)))]
        getter = {"Real": f.getReal, "Integer": f.getInteger, "Boolean": f.getBoolean}[type_]
        ok, values = s.call(f"get{type_}", getter, refs, describe=f"{len(refs)} refs")
        if ok and type_ == "Real":
            s.finite("fmi2GetReal", values)

    def pick(label, *weighted):
        """One of the strategies, drawn with the given weights: [(weight, strategy), ...]."""
        pool = [strategy for weight, strategy in weighted for _ in range(weight)]
        return data.draw(pool[data.draw(st.integers(0, len(pool) - 1), label=label)], label=label)

    def do_init():
        start = pick("start", (6, st.just(0.0)), (1, st.floats(-10, 10)), (1, any_float))
        stop = pick("stop", (4, st.none()), (3, st.just(10.0)), (1, any_float))
        s.call(
            "setupExperiment", lambda: f.setupExperiment(startTime=start, stopTime=stop), describe=f"{start}, {stop}"
        )
        s.call("enterInitializationMode", f.enterInitializationMode)
        s.call("exitInitializationMode", f.exitInitializationMode)

    def do_step():
        t = pick("t", (8, st.just(s.time)), (1, st.just(s.time + 1.0)), (1, any_float))
        h = pick(
            "h",
            (8, st.sampled_from([1e-3, 1e-4, 5e-3, 0.02])),
            (2, st.sampled_from([0.0, -1e-3, math.nan, math.inf, 1e300, 1e-300, 1e12])),
        )
        t0 = s.time
        step = (
            (lambda: f.doStep(currentCommunicationPoint=t, communicationStepSize=h))
            if kind == "cs"
            else (lambda: s.raw("fmi2DoStep", [ctypes.c_double, ctypes.c_double, ctypes.c_int], t, h, 0))
        )
        ok, _ = s.call("doStep", step, describe=f"{t}, {h}")
        if ok and not (s.time > t0 and abs(s.time - (t0 + h)) <= 1e-9 * max(1.0, abs(t0) + h)):
            s.anomaly(f"doStep({t}, {h}) accepted from t = {t0}: time is now {s.time}")

    def do_run():  # a few legal steps in a row, to get deep into the running states
        for _ in range(data.draw(st.integers(1, 5), label="run length")):
            if kind == "cs":
                t0 = s.time
                s.call(
                    "doStep",
                    lambda t0=t0: f.doStep(currentCommunicationPoint=t0, communicationStepSize=1e-3),
                    describe=f"{t0}, 0.001",
                )
            else:
                do_me()

    def do_status():
        if kind == "cs":
            ok, value = s.call("getRealStatus", f.getRealStatus, fmi2LastSuccessfulTime)
        else:
            out = ctypes.c_double(0.0)
            ok, _ = s.call(
                "getRealStatus",
                s.raw,
                "fmi2GetRealStatus",
                [ctypes.c_int, ctypes.POINTER(ctypes.c_double)],
                fmi2LastSuccessfulTime,
                ctypes.byref(out),
            )
            value = out.value
        if ok and not math.isfinite(value):
            s.anomaly(f"fmi2GetRealStatus(fmi2LastSuccessfulTime) returned {value} with fmi2OK")

    def do_me():
        nx = s.nx
        choice = data.draw(
            st.sampled_from(
                ["ct", "event", "newDiscrete", "completed", "setTime", "states", "derivatives", "derivatives"]
            ),
            label="me call",
        )
        if choice == "ct":
            s.call("enterContinuousTimeMode", f.enterContinuousTimeMode)
        elif choice == "event":
            s.call("enterEventMode", f.enterEventMode)
        elif choice == "newDiscrete":
            s.call("newDiscreteStates", f.newDiscreteStates)
        elif choice == "completed":
            s.call("completedIntegratorStep", f.completedIntegratorStep)
        elif choice == "setTime":
            t = data.draw(st.one_of(st.just(s.time + 1e-3), any_float), label="me t")
            s.call("setTime", f.setTime, t, describe=f"{t}")
        elif choice == "states":
            x = [data.draw(st.one_of(st.floats(-1e7, 1e8), any_float), label="x") for _ in range(nx)]
            s.call("setContinuousStates", f.setContinuousStates, (ctypes.c_double * nx)(*x), nx, describe=f"{x[:3]}")
        else:
            x, dx = (ctypes.c_double * nx)(), (ctypes.c_double * nx)()
            ok, _ = s.call("getContinuousStates", f.getContinuousStates, x, nx)
            if ok:
                s.finite("fmi2GetContinuousStates", x)
            ok, _ = s.call("getDerivatives", f.getDerivatives, dx, nx)
            if ok:
                s.finite("fmi2GetDerivatives", dx)

    def do_save():
        ok, handle = s.call("getFMUstate", f.getFMUstate)
        if ok:
            s.saved.append(handle)

    def do_restore():
        if s.saved:
            k = data.draw(st.integers(0, len(s.saved) - 1), label="which state")
            handle = s.saved[k]
            blob = f.serializeFMUstate(handle)  # what it holds, to know where it leads
            s.call("setFMUstate", f.setFMUstate, handle, describe=f"#{k}", new_state=blob_state(blob)[0])

    def do_serialize():
        if s.saved:
            handle = s.saved[data.draw(st.integers(0, len(s.saved) - 1), label="which state")]
            ok, blob = s.call("serializeFMUstate", f.serializeFMUstate, handle)
            if ok:
                s.blobs.append(blob)
                ok, restored = s.call("deSerializeFMUstate", f.deSerializeFMUstate, blob)
                if ok:
                    s.saved.append(restored)
                elif blob_state(blob)[0] != "error":  # one saved in the error state may hold the NaN that failed
                    s.anomaly(f"an unmodified serialized state was refused: {s.messages[-1][2] if s.messages else ''}")

    def do_forge():
        if not s.blobs or data.draw(st.booleans(), label="forge the current state"):
            handle = f.getFMUstate()  # not counted: the material for the forgery
            s.blobs.append(f.serializeFMUstate(handle))
            f.freeFMUstate(handle)
        blob = bytearray(data.draw(st.sampled_from(s.blobs), label="blob"))
        where = data.draw(st.sampled_from(["slot", "slot", "slot", "state word", "time"]), label="forge where")
        if where == "slot":
            n_slots = (len(blob) - HEADER_SIZE - TIME_FROM_END) // 8
            slot = data.draw(st.integers(0, n_slots - 1), label="slot")
            if data.draw(st.booleans(), label="raw bytes"):
                struct.pack_into("<Q", blob, HEADER_SIZE + 8 * slot, data.draw(st.integers(0, 2**64 - 1)))
            else:
                struct.pack_into("<d", blob, HEADER_SIZE + 8 * slot, data.draw(any_float, label="forged value"))
            what = f"slot {slot}"
        elif where == "state word":
            word = data.draw(
                st.one_of(st.sampled_from([0, 3, 8, 0x84, 0x81, 256, 2**32 - 1]), st.sampled_from(list(STATE_BITS))),
                label="word",
            )
            struct.pack_into("<I", blob, len(blob) - FMI_STATE_FROM_END, word)
            what = f"state word 0x{word:x}"
        else:
            struct.pack_into("<d", blob, len(blob) - TIME_FROM_END, data.draw(any_float, label="forged time"))
            what = "time"
        forged = with_checksum(blob)
        target, _ = blob_state(forged)
        ok, handle = s.call("deSerializeFMUstate", f.deSerializeFMUstate, forged, describe=f"forged {what}")
        if not ok:
            s.report.forged["refused"] += 1
            return
        s.saved.append(handle)
        ok, _ = s.call("setFMUstate", f.setFMUstate, handle, describe=f"forged {what}", new_state=target)
        s.report.forged["accepted" if ok else "refused"] += 1
        if ok:  # whatever it holds, nothing non-finite may come out with fmi2OK
            reals = [v.valueReference for v in by_type["Real"]]
            ok, values = s.call("getReal", f.getReal, reals, describe="all, after forged state")
            if ok:
                s.finite("fmi2GetReal after a forged state", values)

    def do_logging():
        on = data.draw(st.booleans(), label="logging on")
        categories = data.draw(st.sampled_from([[], ["logAll"], ["logEvents"], ["logStatusError"], ["nonsense"]]))
        ok, _ = s.call("setDebugLogging", f.setDebugLogging, on, categories, describe=f"{on}, {categories}")
        if ok and (categories == [] or categories == ["logStatusError"]):
            s.errors_logged = on

    actions = [
        do_init,
        do_init,
        do_run,
        do_run,
        do_set,
        do_set,
        do_set,
        do_get,
        do_get,
        do_step,
        do_step,
        do_step,
        do_step,
        do_status,
        do_save,
        do_restore,
        do_serialize,
        do_forge,
        do_forge,
        lambda: s.call("enterInitializationMode", f.enterInitializationMode),
        lambda: s.call("exitInitializationMode", f.exitInitializationMode),
        lambda: s.call("terminate", f.terminate),
        lambda: s.call("reset", f.reset),
        do_logging,
    ]

    def do_other_interface():  # Model Exchange calls on a Co-Simulation instance: always refused
        nx = s.nx
        which = data.draw(st.sampled_from(["enterEventMode", "getDerivatives", "setTime"]), label="ME call on CS")
        if which == "enterEventMode":
            s.call(which, s.raw, "fmi2EnterEventMode", [])
        elif which == "setTime":
            s.call(which, s.raw, "fmi2SetTime", [ctypes.c_double], 0.0)
        else:
            s.call(
                which,
                s.raw,
                "fmi2GetDerivatives",
                [ctypes.POINTER(ctypes.c_double), ctypes.c_size_t],
                (ctypes.c_double * max(nx, 1))(),
                nx,
            )

    if kind == "me":
        actions += [do_me] * 6
    else:
        actions.append(do_other_interface)
    try:
        for _ in range(data.draw(st.integers(max(1, n_calls // 2), n_calls), label="length")):
            data.draw(st.sampled_from(actions), label="action")()
    finally:
        s.free()
    report.sequences += 1


def campaign(
    fmu: Path,
    sequences: int,
    calls: int,
    seed: int | None,
    library: Path | None = None,
    max_call_seconds: float = 5.0,
    shrink: bool = False,
) -> dict:
    """Run `sequences` hypothesis examples of up to `calls` actions each; the report as a dict."""
    from fmpy import read_model_description
    from hypothesis import HealthCheck, Phase, given, settings
    from hypothesis import seed as hypothesis_seed
    from hypothesis import strategies as st

    workdir = Path(tempfile.mkdtemp(prefix="fmu-fuzz-"))
    try:
        with zipfile.ZipFile(fmu) as archive:
            archive.extractall(workdir)
        md = read_model_description(str(workdir / "modelDescription.xml"), validate=False)
        if library is not None:  # e.g. the sanitizer build of the same sources
            binary = workdir / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so"
            shutil.copyfile(library, binary)
        report = Report()
        started = time.perf_counter()

        options = dict(
            max_examples=sequences,
            deadline=None,
            database=None,
            derandomize=seed is None,
            suppress_health_check=list(HealthCheck),
            print_blob=shrink,
        )
        if not shrink:  # a campaign: generate and count, no shrinking
            options["phases"] = [Phase.generate]

        @settings(**options)
        @given(st.data())
        def example(data):
            before = len(report.anomalies)
            run_sequence(data, workdir, md, report, calls, max_call_seconds)
            if shrink and len(report.anomalies) > before:
                raise AssertionError(report.anomalies[before])

        if seed is not None:
            example = hypothesis_seed(seed)(example)
        example()
        result = report.as_dict()
        result["seconds"] = round(time.perf_counter() - started, 1)
        result["fmu"] = str(fmu)
        result["library"] = str(library) if library else None
        result["seed"] = seed
        return result
    finally:
        shutil.rmtree(workdir, ignore_errors=True)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--fmu", type=Path, help="the FMU to fuzz")
    source.add_argument("--model", help="build this registered model (or table path) first, then fuzz it")
    parser.add_argument("--sequences", type=int, default=200, help="number of call sequences (default 200)")
    parser.add_argument("--calls", type=int, default=60, help="at most this many actions per sequence (default 60)")
    parser.add_argument(
        "--seed",
        type=int,
        default=None,
        help="random seed; without it hypothesis is derandomized (the same run every time)",
    )
    parser.add_argument("--library", type=Path, help="use this shared object instead of the FMU's binary")
    parser.add_argument(
        "--max-call-seconds", type=float, default=5.0, help="a call slower than this is reported as slow (default 5)"
    )
    parser.add_argument("--shrink", action="store_true", help="stop at the first violation and minimise it")
    parser.add_argument("--json", type=Path, help="also write the report to this file")
    args = parser.parse_args(argv)
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    fmu = args.fmu
    tmp = None
    if args.model:
        from fmu_build.build import build_fmu

        tmp = tempfile.mkdtemp(prefix="fmu-fuzz-build-")
        fmu = build_fmu(args.model, tmp)
    try:
        report = campaign(fmu, args.sequences, args.calls, args.seed, args.library, args.max_call_seconds, args.shrink)
    finally:
        if tmp:
            shutil.rmtree(tmp, ignore_errors=True)
    text = json.dumps(report, indent=1)
    if args.json:
        args.json.write_text(text)
    print(text)
    return 1 if report["n_anomalies"] else 0


if __name__ == "__main__":
    sys.exit(main())
