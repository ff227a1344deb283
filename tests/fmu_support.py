"""Drive a built FMU through fmpy's low-level classes (one FMI call per method).

Used by the tests/test_fmu_*.py files; independent of fmu_build's own code
except for the recording logger callbacks.
"""

from __future__ import annotations

import atexit
import shutil
import tempfile
import zipfile
from pathlib import Path

from fmpy import read_model_description
from fmpy.fmi2 import FMU2Model, FMU2Slave

from fmu_build.validate import recording_callbacks

_extracted: dict[Path, Path] = {}


def extract(fmu: Path) -> Path:
    """Unzip once per FMU per session; removed at exit."""
    fmu = Path(fmu).resolve()
    if fmu not in _extracted:
        folder = Path(tempfile.mkdtemp(prefix="fmu-test-"))
        atexit.register(shutil.rmtree, folder, True)
        with zipfile.ZipFile(fmu) as archive:
            archive.extractall(folder)
        _extracted[fmu] = folder
    return _extracted[fmu]


class Instance:
    """One FMU instance (CS or ME) with a logger that records every message."""

    def __init__(
        self, fmu: Path, kind: str = "cs", name: str = "test", guid: str | None = None, logging_on: bool = False
    ):
        self.unzipdir = extract(fmu)
        self.md = read_model_description(str(self.unzipdir / "modelDescription.xml"), validate=False)
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.messages: list[tuple[int, str, str]] = []
        self._callbacks = recording_callbacks(self.messages)
        cls = FMU2Slave if kind == "cs" else FMU2Model
        self.fmu = cls(
            guid=guid or self.md.guid,
            unzipDirectory=str(self.unzipdir),
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        try:
            self.fmu.instantiate(callbacks=self._callbacks, loggingOn=logging_on)
        except Exception:
            self.fmu.freeLibrary()
            raise

    def refs(self, names):
        return [self.vr[n] for n in names]

    def set_values(self, values: dict[str, float]):
        if values:
            self.fmu.setReal(self.refs(values), list(values.values()))

    def get(self, names):
        return self.fmu.getReal(self.refs(names))

    def initialize(
        self,
        start_values: dict[str, float] | None = None,
        start_time=0.0,
        stop_time=None,
        integers: dict[str, int] | None = None,
        booleans: dict[str, bool] | None = None,
    ):
        """setupExperiment, the given Real/Integer/Boolean start values, enter and exit initialization."""
        self.fmu.setupExperiment(startTime=start_time, stopTime=stop_time)
        self.set_values(start_values or {})
        if integers:
            self.fmu.setInteger(self.refs(integers), list(integers.values()))
        if booleans:
            self.fmu.setBoolean(self.refs(booleans), list(booleans.values()))
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        return self

    def errors(self):
        return [m for status, category, m in self.messages if category == "logStatusError"]

    def free(self):
        self.fmu.freeInstance()


def run_cs(inst: Instance, t0: float, n: int, h: float, outputs, inputs=None):
    """n co-simulation steps from t0; inputs(t) -> dict set before each step; outputs after each."""
    rows = []
    for k in range(n):
        t = t0 + k * h
        if inputs:
            inst.set_values(inputs(t))
        inst.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
        rows.append(inst.get(outputs))
    return rows


# Input programmes for repeatable trajectories: model key -> (outputs, inputs(t), fmu fixture name).
def _msd_inputs(t):
    import math

    return {"load.F": 10.0 * math.sin(5.0 * t)}


def _jib_inputs(t):
    # lift valve opens half at 20 ms while the rod creeps out; tilt valve opens negative at 50 ms
    return {
        "lift.x": 0.2 + 0.01 * t,
        "lift.v": 0.01,
        "lift.u": 5.0 if t >= 0.02 else 0.0,
        "tilt.x": 0.1,
        "tilt.v": 0.0,
        "tilt.u": -3.0 if t >= 0.05 else 0.0,
    }


DRIVES = {
    "msd": (["mass.x", "mass.v", "support.F"], _msd_inputs),
    "jib": (["lift.pA", "lift.pB", "lift.F", "lift.spool", "tilt.pA", "tilt.pB", "supply.p"], _jib_inputs),
}


def random_call_sequence(fmu: Path, kind: str, seed: int, n: int) -> dict:
    """n random FMI calls on one instance, allowed by the state machine or not.

    Values are drawn inside and outside every range (NaN and inf included),
    doStep with right and wrong times and step sizes, FMU states saved,
    restored and serialized at random, reset and terminate at any time; for
    Model Exchange an explicit Euler integrator that sometimes sets wild
    states. Returns counts of accepted calls per kind and every anomaly: a
    non-finite value returned by an accepted getter, or a Python-level
    exception other than the FMI error status. A crash ends the process, so
    run this in a subprocess.
    """
    import ctypes
    import math
    import random

    from fmpy.fmi1 import FMICallException

    rng = random.Random(seed)
    inst = Instance(fmu, kind=kind)
    f, md = inst.fmu, inst.md
    reals = [v for v in md.modelVariables if v.type == "Real"]
    real_refs = [v.valueReference for v in reals]
    inputs = [v for v in md.modelVariables if v.causality == "input"]
    parameters = [v for v in md.modelVariables if v.causality == "parameter" and v.type == "Real"]
    integers = [v for v in md.modelVariables if v.type == "Integer"]
    nx = md.numberOfContinuousStates
    clock = {"t": 0.0}
    saved, anomalies, accepted = [], [], {}

    def value(v):
        r = rng.random()
        if r < 0.05:
            return rng.choice([math.nan, math.inf, -math.inf])
        lo = float(v.min) if v.min is not None else -1e3
        hi = float(v.max) if v.max is not None else 1e3
        start = float(v.start) if v.start is not None else 1.0
        if r < 0.15:
            return rng.uniform(lo - abs(lo) - 1, hi + abs(hi) + 1)
        if r < 0.6:
            return start * rng.uniform(0.5, 1.5)
        return rng.uniform(lo, min(hi, lo + 10 * (abs(start) + 1)))

    def finite(name, values):
        bad = [x for x in values if not math.isfinite(x)]
        if bad:
            anomalies.append(f"{name} returned {bad[:3]}")

    def step():
        if kind == "cs":
            t = rng.choice([clock["t"]] * 4 + [clock["t"] + 1.0])
            h = rng.choice([1e-3, 1e-3, 5e-3, 1e-4, 0.02, -1e-3, 0.0, math.nan])
            f.doStep(currentCommunicationPoint=t, communicationStepSize=h)
            clock["t"] = t + h
            return "doStep"
        clock["t"] += rng.choice([1e-3, 1e-4])
        f.setTime(clock["t"])
        x, dx = (ctypes.c_double * nx)(), (ctypes.c_double * nx)()
        f.getContinuousStates(x, nx)
        f.getDerivatives(dx, nx)
        finite("fmi2GetDerivatives", dx)
        h = rng.choice([1e-6, 1e-5, 1e-3])
        y = [x[i] + h * dx[i] for i in range(nx)]
        if rng.random() < 0.1:
            y = [rng.uniform(-1e7, 1e8) for _ in range(nx)]
        f.setContinuousStates((ctypes.c_double * nx)(*y), nx)
        return "getDerivatives"

    def get_reals():
        finite("fmi2GetReal", f.getReal(real_refs))
        return "getReal"

    def restore():
        if saved:
            f.setFMUstate(rng.choice(saved))
        return "setFMUstate"

    def serialize():
        if saved:
            saved.append(f.deSerializeFMUstate(f.serializeFMUstate(rng.choice(saved))))
        return "deSerializeFMUstate"

    def initialize():  # the whole sequence, so that runs restart often after a reset
        f.setupExperiment(startTime=0.0, stopTime=rng.choice([None, 1.0]))
        clock["t"] = 0.0
        f.enterInitializationMode()
        f.exitInitializationMode()
        return "exitInitializationMode"

    def integer(v):
        return int(v.start) if rng.random() < 0.7 else rng.randint(-1, 4)

    actions = [
        initialize,
        initialize,
        lambda: (f.enterInitializationMode(), "enterInitializationMode")[1],
        lambda: (f.exitInitializationMode(), "exitInitializationMode")[1],
        *[lambda: (lambda v: (f.setReal([v.valueReference], [value(v)]), "setReal input")[1])(rng.choice(inputs))] * 2,
        lambda: (lambda v: (f.setReal([v.valueReference], [value(v)]), "setReal parameter")[1])(rng.choice(parameters)),
        *(
            [
                lambda: (lambda v: (f.setInteger([v.valueReference], [integer(v)]), "setInteger")[1])(
                    rng.choice(integers)
                )
            ]
            if integers
            else []
        ),
        *[step] * 8,
        get_reals,
        lambda: (saved.append(f.getFMUstate()), "getFMUstate")[1],
        restore,
        serialize,
        lambda: (f.reset(), clock.update(t=0.0), "reset")[2],
        lambda: (f.terminate(), "terminate")[1],
        lambda: (f.setDebugLogging(rng.random() < 0.5, rng.choice([[], ["logAll"], ["logEvents"]])), "setDebugLogging")[
            1
        ],
    ]
    if kind == "me":
        actions += [
            lambda: (f.enterContinuousTimeMode(), "enterContinuousTimeMode")[1],
            lambda: (f.enterEventMode(), "enterEventMode")[1],
            lambda: (f.newDiscreteStates(), "newDiscreteStates")[1],
            lambda: (f.completedIntegratorStep(), "completedIntegratorStep")[1],
        ]
    refused = 0
    for _ in range(n):
        try:
            name = rng.choice(actions)()
            accepted[name] = accepted.get(name, 0) + 1
        except FMICallException:
            refused += 1
        except Exception as e:  # anything but an FMI status is a defect
            anomalies.append(f"{type(e).__name__}: {e}")
    for state in saved:
        f.freeFMUstate(state)
    inst.free()
    return {"accepted": accepted, "refused": refused, "anomalies": anomalies}


def refused_step_in_subprocess(fmu, h: float, start_values: dict | None = None, timeout: float = 8.0):
    """The logged message of a doStep(0, h) that the FMU is expected to refuse, made in a
    child process so that a hang fails the calling test instead of stalling the suite (the
    timeout is that guard, not a speed requirement: speed belongs to the benchmarks)."""
    import subprocess
    import sys

    import pytest

    script = f"""
import sys
sys.path.insert(0, {str(Path(__file__).parent)!r})
from fmpy.fmi1 import FMICallException
from fmu_support import Instance
inst = Instance({str(fmu)!r}).initialize({start_values!r})
try:
    inst.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize={h!r})
    print("ACCEPTED")
except FMICallException:
    print("REFUSED", inst.errors()[-1])
"""
    try:
        result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        pytest.fail(f"a doStep of h = {h} s ran for more than {timeout} s")
    output = result.stdout.strip()
    assert output.startswith("REFUSED"), output + result.stderr[-500:]
    return output.split(" ", 1)[1]
