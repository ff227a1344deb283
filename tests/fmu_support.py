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

    def __init__(self, fmu: Path, kind: str = "cs", name: str = "test", guid: str | None = None,
                 logging_on: bool = False):
        self.unzipdir = extract(fmu)
        self.md = read_model_description(str(self.unzipdir / "modelDescription.xml"), validate=False)
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.messages: list[tuple[int, str, str]] = []
        self._callbacks = recording_callbacks(self.messages)
        cls = FMU2Slave if kind == "cs" else FMU2Model
        self.fmu = cls(guid=guid or self.md.guid, unzipDirectory=str(self.unzipdir),
                       modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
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

    def initialize(self, start_values: dict[str, float] | None = None, start_time=0.0, stop_time=None):
        self.fmu.setupExperiment(startTime=start_time, stopTime=stop_time)
        self.set_values(start_values or {})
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
    return {"lift.x": 0.2 + 0.01 * t, "lift.v": 0.01, "lift.u": 5.0 if t >= 0.02 else 0.0,
            "tilt.x": 0.1, "tilt.v": 0.0, "tilt.u": -3.0 if t >= 0.05 else 0.0}


DRIVES = {
    "msd": (["mass.x", "mass.v", "support.F"], _msd_inputs),
    "jib": (["lift.pA", "lift.pB", "lift.F", "lift.spool", "tilt.pA", "tilt.pB", "supply.p"], _jib_inputs),
}
