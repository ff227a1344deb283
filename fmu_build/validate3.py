"""The FMI 3.0 part of `fmu-build --validate` (fmu_build.validate runs it for fmiVersion 3.0).

Besides fmpy's validation (schema, names, start values, causality/variability/initial,
units, model structure, one independent variable, unique value references):

- every modelIdentifier has binaries/x86_64-linux/<id>.so, carrying the instantiation token,
  exporting only fmi3* symbols and every FMI 3.0 function of its interfaces, needing only
  libc/libm;
- structure: every ModelStructure entry names an existing variable; every
  ContinuousStateDerivative is a Float64 whose ``derivative`` names a continuous Float64;
  the number of them is the binary's fmi3GetNumberOfContinuousStates; no event indicators
  are declared that the binary does not report;
- sources/buildDescription.xml lists files that exist (the include check of validate.py);
- loading the binary: a wrong token is refused; Co-Simulation and Model Exchange
  instantiate, initialize and step; the directional derivative answers exactly when
  providesDirectionalDerivatives says so.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

PLATFORM3 = "x86_64-linux"
FMI3_COMMON = """GetVersion SetDebugLogging InstantiateModelExchange InstantiateCoSimulation
InstantiateScheduledExecution FreeInstance EnterInitializationMode ExitInitializationMode EnterEventMode
Terminate Reset GetFloat32 GetFloat64 GetInt8 GetUInt8 GetInt16 GetUInt16 GetInt32 GetUInt32 GetInt64
GetUInt64 GetBoolean GetString GetBinary GetClock SetFloat32 SetFloat64 SetInt8 SetUInt8 SetInt16 SetUInt16
SetInt32 SetUInt32 SetInt64 SetUInt64 SetBoolean SetString SetBinary SetClock GetNumberOfVariableDependencies
GetVariableDependencies GetFMUState SetFMUState FreeFMUState SerializedFMUStateSize SerializeFMUState
DeserializeFMUState GetDirectionalDerivative GetAdjointDerivative EnterConfigurationMode
ExitConfigurationMode GetIntervalDecimal GetIntervalFraction GetShiftDecimal GetShiftFraction
SetIntervalDecimal SetIntervalFraction SetShiftDecimal SetShiftFraction EvaluateDiscreteStates
UpdateDiscreteStates""".split()
FMI3_ME = """EnterContinuousTimeMode CompletedIntegratorStep SetTime SetContinuousStates
GetContinuousStateDerivatives GetEventIndicators GetContinuousStates GetNominalsOfContinuousStates
GetNumberOfEventIndicators GetNumberOfContinuousStates""".split()
FMI3_CS = "EnterStepMode GetOutputDerivatives DoStep".split()


def check_binary3(name: str, data: bytes, token: str, interfaces: set[str], ours: bool = True) -> list[str]:
    """Problems of one FMI 3.0 shared library: the FMI 3.0 functions of its interfaces;
    ours (fmu-build's FMUs): only fmi3* exports, libc/libm only, the token."""
    from .elf import ALLOWED_LIBRARIES, ElfError, elf_dynamic_info

    try:
        exported, needed = elf_dynamic_info(data)
    except (ElfError, ValueError, IndexError) as e:
        return [f"{name}: cannot read ELF dynamic section: {e}"]
    except Exception as e:  # struct.error
        return [f"{name}: cannot read ELF dynamic section: {e}"]
    problems = []
    foreign = sorted(s for s in exported if not s.startswith("fmi3")) if ours else []
    if foreign:
        problems.append(f"{name} exports non-FMI 3.0 symbols: {', '.join(foreign[:10])}")
    required = (
        FMI3_COMMON
        + (FMI3_ME if "ModelExchange" in interfaces else [])
        + (FMI3_CS if "CoSimulation" in interfaces else [])
    )
    missing = sorted(f"fmi3{f}" for f in required if f"fmi3{f}" not in exported)
    if missing:
        problems.append(f"{name} lacks FMI 3.0 functions: {', '.join(missing)}")
    if not ours:
        return problems
    extra = sorted(set(needed) - ALLOWED_LIBRARIES)
    if extra:
        problems.append(f"{name} depends on {', '.join(extra)} (allowed: libc.so.6, libm.so.6 only)")
    if token.encode() not in data:
        problems.append(
            f"{name} does not contain the instantiation token {token} of modelDescription.xml: "
            "binary and modelDescription come from different builds"
        )
    return problems


def check_structure3(model_description) -> list[str]:
    """ModelStructure against ModelVariables: references resolved, derivatives well-formed."""
    problems = []
    variables = {id(v) for v in model_description.modelVariables}
    for kind, unknowns in (
        ("Output", model_description.outputs),
        ("ContinuousStateDerivative", model_description.derivatives),
        ("InitialUnknown", model_description.initialUnknowns),
        ("EventIndicator", model_description.eventIndicators),
    ):
        for unknown in unknowns:
            if unknown.variable is None or id(unknown.variable) not in variables:
                problems.append(
                    f"ModelStructure/{kind} (line {unknown.sourceline}) names no variable of ModelVariables"
                )
    for unknown in model_description.derivatives:
        derivative = unknown.variable
        state = getattr(derivative, "derivative", None)
        if derivative is None:
            continue
        if derivative.type != "Float64" or state is None:
            problems.append(
                f"ContinuousStateDerivative {derivative.name}: must be a Float64 with a 'derivative' "
                "attribute naming its state"
            )
        elif state.type != "Float64" or state.variability != "continuous":
            problems.append(f"the state {state.name} of {derivative.name} must be a continuous Float64")
    return problems


def _smoke(cls, common: dict, token: str, step: float, outputs: list[int], log) -> None:
    fmu = cls(instanceName="validate", guid=token, **common)
    fmu.instantiate(logMessage=log)
    try:
        fmu.enterInitializationMode(startTime=0.0)
        fmu.exitInitializationMode()
        if hasattr(fmu, "doStep"):
            fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=step)
        else:
            fmu.updateDiscreteStates()
            fmu.enterContinuousTimeMode()
            fmu.setTime(step)
        values = fmu.getFloat64(outputs)
        if not all(map(math.isfinite, values)):
            raise ValueError(f"outputs not finite after one step: {values}")
        fmu.terminate()
    finally:
        fmu.freeInstance()


def _binary_facts(common: dict, token: str, log, probe: tuple[int, int] | None) -> tuple[int, int, bool]:
    """(continuous states, event indicators, directional derivative answered) from the binary;
    probe: (unknown, known) value references to ask one partial derivative for."""
    from ctypes import byref, c_double, c_size_t, c_uint

    from fmpy.fmi3 import FMU3Model

    fmu = FMU3Model(instanceName="validate", guid=token, **common)
    fmu.instantiate(logMessage=log)
    try:
        fmu.enterInitializationMode(startTime=0.0)
        fmu.exitInitializationMode()
        nx, nz = c_size_t(), c_size_t()
        fmu.fmi3GetNumberOfContinuousStates(fmu.component, byref(nx))
        fmu.fmi3GetNumberOfEventIndicators(fmu.component, byref(nz))
        answered = False
        if probe is not None:
            unknown, known, seed, out = c_uint(probe[0]), c_uint(probe[1]), c_double(1.0), c_double()
            try:
                fmu.fmi3GetDirectionalDerivative(
                    fmu.component, byref(unknown), 1, byref(known), 1, byref(seed), 1, byref(out), 1
                )
                answered = math.isfinite(out.value)
            except Exception:
                answered = False
        return nx.value, nz.value, answered
    finally:
        fmu.freeInstance()


def smoke_test3(unzipdir: Path, model_description) -> list[str]:
    """Load the binary: wrong token refused; CS and ME run one step; counts and flags agree."""
    from fmpy.fmi3 import FMU3Model, FMU3Slave

    messages: list = []

    def log(_environment, status, category, message):
        messages.append((status, category.decode(), message.decode()))

    problems = []
    token = model_description.guid
    common = dict(unzipDirectory=str(unzipdir), modelIdentifier=model_description.coSimulation.modelIdentifier)
    wrong = FMU3Slave(instanceName="validate", guid="{00000000-0000-4000-8000-000000000000}", **common)
    try:
        wrong.instantiate(logMessage=log)
        problems.append("fmi3InstantiateCoSimulation accepted a wrong instantiation token")
        wrong.freeInstance()
    except Exception:
        wrong.freeLibrary()  # refused, as it must be
    experiment = model_description.defaultExperiment
    step = float(experiment.stepSize) if experiment and experiment.stepSize else 1e-3
    outputs = [
        v.valueReference for v in model_description.modelVariables if v.causality == "output" and v.type == "Float64"
    ]
    for kind, cls in (("Co-Simulation", FMU3Slave), ("Model Exchange", FMU3Model)):
        try:
            _smoke(cls, common, token, step, outputs, log)
        except Exception as e:
            problems.append(f"{kind}: instantiate/initialize/step failed: {e} {messages[-1:]}")
    if problems:
        return problems
    unknowns = [u.variable.valueReference for u in (*model_description.outputs, *model_description.derivatives)]
    knowns = [
        v.valueReference
        for v in model_description.modelVariables
        if v.type == "Float64"
        and (v.causality == "input" or any(u.variable.derivative is v for u in model_description.derivatives))
    ]
    probe = (unknowns[0], knowns[0]) if unknowns and knowns else None
    nx, nz, answered = _binary_facts(common, token, log, probe)
    if nx != len(model_description.derivatives):
        problems.append(
            f"fmi3GetNumberOfContinuousStates = {nx}, but ModelStructure lists "
            f"{len(model_description.derivatives)} ContinuousStateDerivative"
        )
    if nz != len(model_description.eventIndicators):
        problems.append(
            f"fmi3GetNumberOfEventIndicators = {nz}, but ModelStructure lists "
            f"{len(model_description.eventIndicators)} EventIndicator"
        )
    root = ET.parse(unzipdir / "modelDescription.xml").getroot()
    claimed = any(
        e.get("providesDirectionalDerivatives") in ("true", "1")
        for e in (root.find("ModelExchange"), root.find("CoSimulation"))
        if e is not None
    )
    if probe is not None and claimed != answered:
        problems.append(
            f"providesDirectionalDerivatives = {str(claimed).lower()}, but fmi3GetDirectionalDerivative "
            f"{'refuses' if claimed else 'answers'}"
        )
    return problems
