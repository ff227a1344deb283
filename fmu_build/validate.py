"""Check an FMU: fmpy's validation plus what fmpy does not check.

Any FMU is checked against the standard: fmpy's validation (schema, structure), member
names, the FMI functions its binary for this platform must export, the SourceFiles it
lists present in sources/, binaries or sources at all. The layout rules of fmu-build
(marked "ours" below) apply only to FMUs it built (generationTool "hydrocosim ..."): another
tool's FMU may ship no sources or documentation, link other libraries and export more.

Checks (each problem is one line naming the file or symbol):
- every archive member has a relative path without ``..``: an absolute or
  escaping name would be written outside the importer's folder (fmpy refuses
  to extract such an FMU);
- ours: every modelIdentifier has binaries/linux64/<id>.so;
- an FMI 3.0 FMU gets the FMI 3.0 versions of these checks (fmu_build.validate3:
  binaries/x86_64-linux, fmi3* exports, sources from buildDescription.xml, the model
  structure against the binary, wrong instantiation token refused);
- the binary exports all the FMI 2.0 functions of its interfaces; ours: only fmi2*
  symbols, needing only libc/libm (read from the ELF dynamic section here, no readelf
  needed), carrying the GUID of modelDescription.xml (built together);
- ModelStructure dependencies name variables, an initial unknown's only inputs and
  variables with initial="exact", an output's or a derivative's only inputs,
  continuous states, the independent variable or tunable parameters, with as many
  dependenciesKind of the standard's kinds;
- sources/ holds every listed SourceFile; ours: some are listed, with every header they include;
- ours: documentation/index.html exists;
- ours: loading the binary: a wrong GUID is refused at fmi2Instantiate, the right
  one instantiates, initializes and steps as Co-Simulation and Model Exchange.
"""

from __future__ import annotations

import math
import posixpath
import re
import struct
import tempfile
import zipfile
from pathlib import Path

from .elf import ALLOWED_LIBRARIES, ElfError, elf_dynamic_info  # noqa: F401  (public here too)

FMI2_COMMON = """GetTypesPlatform GetVersion SetDebugLogging Instantiate FreeInstance SetupExperiment
EnterInitializationMode ExitInitializationMode Terminate Reset GetReal GetInteger GetBoolean GetString
SetReal SetInteger SetBoolean SetString GetFMUstate SetFMUstate FreeFMUstate SerializedFMUstateSize
SerializeFMUstate DeSerializeFMUstate GetDirectionalDerivative""".split()
FMI2_ME = """EnterEventMode NewDiscreteStates EnterContinuousTimeMode CompletedIntegratorStep SetTime
SetContinuousStates GetDerivatives GetEventIndicators GetContinuousStates GetNominalsOfContinuousStates""".split()
FMI2_CS = """SetRealInputDerivatives GetRealOutputDerivatives DoStep CancelStep GetStatus GetRealStatus
GetIntegerStatus GetBooleanStatus GetStringStatus""".split()
_INCLUDE = re.compile(rb'^\s*#\s*include\s*"([^"]+)"', re.MULTILINE)


def built_here(model_description) -> bool:
    """The FMU says fmu-build made it (its generationTool): the own layout rules apply."""
    return (model_description.generationTool or "").startswith("hydrocosim")


def made_by_fmu_build(path: str | Path) -> bool:
    """The FMU file at ``path`` says fmu-build made it (False if it cannot be read)."""
    from fmpy import read_model_description

    try:
        return built_here(read_model_description(str(path), validate=False))
    except Exception:
        return False


def _check_binary(name: str, data: bytes, guid: str, interfaces: set[str], ours: bool = True) -> list[str]:
    problems = []
    try:
        exported, needed = elf_dynamic_info(data)
    except (ElfError, struct.error, IndexError, ValueError) as e:
        return [f"{name}: cannot read ELF dynamic section: {e}"]
    foreign = sorted(s for s in exported if not s.startswith("fmi2")) if ours else []
    if foreign:
        problems.append(f"{name} exports non-FMI symbols: {', '.join(foreign[:10])}")
    required = (
        FMI2_COMMON
        + (FMI2_ME if "ModelExchange" in interfaces else [])
        + (FMI2_CS if "CoSimulation" in interfaces else [])
    )
    missing = sorted(f"fmi2{f}" for f in required if f"fmi2{f}" not in exported)
    if missing:
        problems.append(f"{name} lacks FMI 2.0 functions: {', '.join(missing)}")
    if not ours:
        return problems
    extra = sorted(set(needed) - ALLOWED_LIBRARIES)
    if extra:
        problems.append(f"{name} depends on {', '.join(extra)} (allowed: libc.so.6, libm.so.6 only)")
    if guid.encode() not in data:
        problems.append(
            f"{name} does not contain the GUID {guid} of modelDescription.xml: "
            "binary and modelDescription come from different builds"
        )
    return problems


_DRIVE = re.compile(r"^[A-Za-z]:")


def check_member_names(names: list[str]) -> list[str]:
    """Problems with archive member names: absolute paths and ``..`` components (zip slip)."""
    problems = []
    for name in names:
        parts = name.replace("\\", "/").split("/")
        if name.startswith(("/", "\\")) or _DRIVE.match(name):
            problems.append(
                f"archive member {name!r} has an absolute path: an FMU's members must be relative "
                "to its root (importers refuse to extract it or write outside their folder)"
            )
        elif ".." in parts:
            problems.append(
                f"archive member {name!r} has a '..' component: it would be extracted outside the FMU's folder"
            )
    return problems


def _check_sources(files: dict[str, bytes], source_files: list[str], ours: bool = True) -> list[str]:
    """The listed source files are in sources/ (the standard); ours: some are listed, and
    the headers they include are there too."""
    problems = []
    if not source_files:
        return (
            [
                "modelDescription.xml (FMI 3.0: sources/buildDescription.xml) lists no source files: "
                "the FMU cannot be rebuilt from sources/"
            ]
            if ours
            else []
        )
    if not ours:
        return [
            f"sources/{f} is listed but missing from the FMU"
            for f in source_files
            if posixpath.normpath(f"sources/{f}") not in files
        ]
    pending, seen = [f"sources/{f}" for f in source_files], set()
    while pending:
        path = pending.pop()
        if path in seen:
            continue
        seen.add(path)
        if path not in files:
            problems.append(f"{path} is listed or included but missing from the FMU")
            continue
        for include in _INCLUDE.findall(files[path]):
            include = include.decode()
            near = posixpath.normpath(posixpath.join(posixpath.dirname(path), include))  # "../x.h" from a subfolder
            pending.append(near if near in files else posixpath.normpath(f"sources/{include}"))
    return problems


def recording_callbacks(messages: list) -> object:
    """fmpy FMI 2.0 callbacks whose logger appends (status, category, message) to messages."""
    from fmpy import calloc, free
    from fmpy.fmi2 import (
        fmi2CallbackAllocateMemoryTYPE,
        fmi2CallbackFreeMemoryTYPE,
        fmi2CallbackFunctions,
        fmi2CallbackLoggerTYPE,
    )

    def log(_environment, _instance, status, category, message):
        messages.append((status, category.decode(), message.decode()))

    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(log)
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    return callbacks


def _smoke_test(unzipdir: Path, model_description) -> list[str]:
    """Load the binary: wrong GUID refused; CS and ME instantiate, initialize and run one step."""
    from fmpy.fmi2 import FMU2Model, FMU2Slave

    problems, messages = [], []
    callbacks = recording_callbacks(messages)
    common = dict(unzipDirectory=str(unzipdir), modelIdentifier=model_description.coSimulation.modelIdentifier)
    wrong = FMU2Slave(instanceName="validate", guid="{00000000-0000-4000-8000-000000000000}", **common)
    try:
        wrong.instantiate(callbacks=callbacks)
        problems.append("fmi2Instantiate accepted a wrong GUID")
        wrong.freeInstance()
    except Exception:
        wrong.freeLibrary()  # refused, as it must be
    experiment = model_description.defaultExperiment
    step = float(experiment.stepSize) if experiment and experiment.stepSize else 1e-3
    outputs = [
        v.valueReference for v in model_description.modelVariables if v.causality == "output" and v.type == "Real"
    ]
    for kind, cls in (("Co-Simulation", FMU2Slave), ("Model Exchange", FMU2Model)):
        fmu = cls(instanceName="validate", guid=model_description.guid, **common)
        try:
            fmu.instantiate(callbacks=callbacks)
        except Exception as e:
            problems.append(f"{kind}: fmi2Instantiate failed: {e} {messages[-1:]}")
            fmu.freeLibrary()
            continue
        try:
            fmu.setupExperiment(startTime=0.0)
            fmu.enterInitializationMode()
            fmu.exitInitializationMode()
            if cls is FMU2Slave:
                fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=step)
            else:
                fmu.enterContinuousTimeMode()
                fmu.setTime(step)
            values = fmu.getReal(outputs)
            if not all(map(math.isfinite, values)):
                problems.append(f"{kind}: outputs not finite after one step: {values}")
            fmu.terminate()
        except Exception as e:
            problems.append(f"{kind}: initialize/step failed: {e} {messages[-1:]}")
        fmu.freeInstance()
    return problems


DEPENDENCY_KINDS = {"dependent", "constant", "fixed", "tunable", "discrete"}


def _known(v, is_state: bool) -> bool:
    """A known an output or a derivative may depend on (FMI 2.0.4 2.2.8, FMI 3.0 2.4.8)."""
    causality = v.get("causality", "local")
    return (
        is_state
        or causality in ("input", "independent")
        or (causality == "parameter" and v.get("variability") == "tunable")
    )


def _known_initially(v) -> bool:
    """A known an initial unknown may depend on: inputs, the independent variable and variables
    with initial="exact" (FMI 2.0.4 2.2.8, FMI 3.0 2.4.8), the default of parameters and constants."""
    causality, initial = v.get("causality", "local"), v.get("initial")
    if causality in ("input", "independent") or initial == "exact":
        return True
    return initial is None and (causality == "parameter" or v.get("variability") == "constant")


def check_dependencies(xml: bytes) -> list[str]:
    """ModelStructure dependencies (FMI 2.0 by 1-based index, FMI 3.0 by value reference): each
    names a variable; an Output's or a derivative's only knowns (_known); no
    repeats; dependenciesKind only beside dependencies, as long, with the standard's kinds."""
    import xml.etree.ElementTree as ET

    root = ET.fromstring(xml)
    fmi3 = root.get("fmiVersion", "").startswith("3.")
    if fmi3:
        variables = {v.get("valueReference"): v for v in root.find("ModelVariables") or []}
        states = {v.get("derivative") for v in variables.values() if v.get("derivative") is not None}
        entries = [(e.tag, e) for e in root.find("ModelStructure") or []]
        key = "valueReference"
    else:
        rows = list(root.find("ModelVariables") or [])
        variables = {str(i + 1): v for i, v in enumerate(rows)}
        states = {r.get("derivative") for v in rows for r in v if r.get("derivative") is not None}
        entries = [(group.tag, e) for group in root.find("ModelStructure") or [] for e in group]
        key = "index"
    problems = []
    for kind, e in entries:
        where = f"ModelStructure/{kind} {key}={e.get(key)}"
        deps, kinds = e.get("dependencies"), e.get("dependenciesKind")
        if deps is None:
            if kinds is not None:
                problems.append(f"{where}: dependenciesKind without dependencies")
            continue
        refs = deps.split()
        if len(set(refs)) != len(refs):
            problems.append(f"{where}: a dependency is listed twice")
        if kinds is not None and len(kinds.split()) != len(refs):
            problems.append(f"{where}: {len(kinds.split())} dependenciesKind for {len(refs)} dependencies")
        if kinds is not None and set(kinds.split()) - DEPENDENCY_KINDS:
            problems.append(f"{where}: dependenciesKind {sorted(set(kinds.split()) - DEPENDENCY_KINDS)} unknown")
        for ref in refs:
            v = variables.get(ref)
            if v is None:
                problems.append(f"{where}: dependency {ref} names no variable")
            elif kind in ("InitialUnknowns", "InitialUnknown"):
                if not _known_initially(v):
                    problems.append(
                        f"{where}: dependency {v.get('name')} is no input, independent variable or "
                        'variable with initial="exact"'
                    )
            elif not _known(v, ref in states):
                problems.append(
                    f"{where}: dependency {v.get('name')} is no input, continuous state, independent "
                    "variable or tunable parameter"
                )
    return problems


def _check_layout(model_description, files: dict[str, bytes], interfaces: dict, ours: bool) -> list[str]:
    """Structure, binaries and sources: the standard's rules, and ours for FMUs fmu-build made."""
    problems = check_dependencies(files["modelDescription.xml"]) if "modelDescription.xml" in files else []
    fmi3 = model_description.fmiVersion.startswith("3.")
    if fmi3:
        from .validate3 import PLATFORM3, check_binary3, check_structure3

        problems += check_structure3(model_description)
    for identifier, kinds in interfaces.items():
        name = f"binaries/{PLATFORM3 if fmi3 else 'linux64'}/{identifier}.so"
        if name not in files:
            if ours:  # another tool's FMU may be made for other platforms only
                problems.append(f"{name} missing")
        elif fmi3:
            problems += check_binary3(name, files[name], model_description.guid, kinds, ours)
        else:
            problems += _check_binary(name, files[name], model_description.guid, kinds, ours)
    configs = model_description.buildConfigurations
    sources = configs[0].sourceFileSets[0].sourceFiles if configs and configs[0].sourceFileSets else []
    problems += _check_sources(files, sources, ours)
    if not any(n.startswith(("binaries/", "sources/")) and not n.endswith("/") for n in files):
        problems.append("neither binaries/ nor sources/: the FMU has no implementation")
    if ours and "documentation/index.html" not in files:
        problems.append("documentation/index.html missing")
    return problems


def validate_fmu(path: str | Path, smoke_test: bool = True) -> list[str]:
    """All problems found in the FMU at path (empty list: valid)."""
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu as fmpy_validate

    path = Path(path)
    if not path.is_file():
        return [f"{path}: no such file"]
    try:
        archive = zipfile.ZipFile(path)
    except zipfile.BadZipFile:
        return [f"{path}: not a ZIP archive, so not an FMU"]
    with archive:
        problems = check_member_names([info.filename for info in archive.infolist()])
    if problems:  # before anything extracts it
        return problems
    archive = zipfile.ZipFile(path)
    problems = [f"fmpy: {p}" for p in fmpy_validate(str(path))]
    if problems:
        return problems
    model_description = read_model_description(str(path), validate=False)
    with archive:
        files = {info.filename: archive.read(info) for info in archive.infolist() if not info.is_dir()}
    interfaces = {}
    for kind in ("coSimulation", "modelExchange"):
        element = getattr(model_description, kind)
        if element is not None:
            interfaces.setdefault(element.modelIdentifier, set()).add(kind[0].upper() + kind[1:])
    problems += _check_layout(model_description, files, interfaces, built_here(model_description))
    fmi3 = model_description.fmiVersion.startswith("3.")
    if (
        smoke_test
        and not problems
        and built_here(model_description)
        and model_description.coSimulation
        and model_description.modelExchange
    ):
        from .validate3 import smoke_test3

        with tempfile.TemporaryDirectory(prefix="fmu-validate-") as tmp:
            with zipfile.ZipFile(path) as archive:
                archive.extractall(tmp)
            problems += (smoke_test3 if fmi3 else _smoke_test)(Path(tmp), model_description)
    return problems
