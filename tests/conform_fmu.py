"""Build the hand-written conformance FMUs of tests/models_conform/ (no fmu_build code: they
stand for FMUs from another tool) with the system C compiler and fmpy's FMI 2.0 or 3.0 headers."""

from __future__ import annotations

import shutil
import subprocess
import zipfile
from pathlib import Path

HERE = Path(__file__).parent / "models_conform"
P_DEFAULT = 69.0  # what the FMU's fmi2SetupExperiment resets p to

MODEL_DESCRIPTION = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="conform" guid="{5f1c9a0e-2b7d-4e3a-8c61-conform00001}"
  generationTool="a supplier's hand-written C" variableNamingConvention="flat" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="conform" canHandleVariableCommunicationStepSize="true"
    canGetAndSetFMUstate="{rollback}" canSerializeFMUstate="{rollback}"/>
  <DefaultExperiment startTime="0" stopTime="1" stepSize="0.01"/>
  <ModelVariables>
    <ScalarVariable name="p" valueReference="0" causality="parameter" variability="fixed">
      <Real start="69"/></ScalarVariable>
    <ScalarVariable name="endTime" valueReference="1" causality="parameter" variability="fixed">
      <Real start="1e300"/></ScalarVariable>
    <ScalarVariable name="x" valueReference="2" causality="output" variability="continuous" initial="exact">
      <Real start="0"/></ScalarVariable>
    <ScalarVariable name="falseSteps" valueReference="3" causality="output" variability="discrete"
      initial="exact"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="wheel" valueReference="4" causality="output" variability="continuous" initial="exact">
      <Real start="0"/></ScalarVariable>
    <ScalarVariable name="u" valueReference="5" causality="input" variability="continuous">
      <Real start="0"/></ScalarVariable>
    <ScalarVariable name="y" valueReference="6" causality="output" variability="continuous" initial="calculated">
      <Real/></ScalarVariable>
    <ScalarVariable name="k" valueReference="7" causality="input" variability="discrete"><Integer start="0"/>
      </ScalarVariable>
    <ScalarVariable name="kOut" valueReference="8" causality="output" variability="discrete" initial="calculated">
      <Integer/></ScalarVariable>
    <ScalarVariable name="b" valueReference="9" causality="input" variability="discrete"><Boolean start="false"/>
      </ScalarVariable>
    <ScalarVariable name="bOut" valueReference="10" causality="output" variability="discrete" initial="calculated">
      <Boolean/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="3"/><Unknown index="4"/><Unknown index="5"/><Unknown index="7" dependencies="6"/>
      <Unknown index="9" dependencies="8"/><Unknown index="11" dependencies="10"/></Outputs>
    <InitialUnknowns><Unknown index="7" dependencies="6"/><Unknown index="9" dependencies="8"/>
      <Unknown index="11" dependencies="10"/></InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
"""


def build_hand_written_fmu(folder: Path, source: Path, description: str, name: str, fmi3: bool = False) -> Path:
    """An FMU of one hand-written C file: compiled for this platform with fmpy's FMI 2.0 headers
    and tests/models_common (the shared boilerplate), zipped with its modelDescription and source.
    With ``fmi3`` the source is FMI 3.0 C (fmpy's FMI 3.0 headers, the same folder) and the binary
    goes in the folder of the FMI 3.0 platform tuple (x86_64-linux)."""
    import fmpy

    cc = shutil.which("cc") or shutil.which("gcc")
    assert cc, "a C compiler is needed for the hand-written test FMUs"
    folder.mkdir(parents=True, exist_ok=True)
    identifier = source.stem
    library = folder / f"{identifier}{fmpy.sharedLibraryExtension}"
    headers = Path(fmpy.__file__).parent / "c-code"
    common = Path(__file__).parent / "models_common"
    command = [cc, "-shared", "-fPIC", "-O1", "-std=c99", "-I", str(headers), "-I", str(common), str(source)]
    subprocess.run([*command, "-o", str(library), "-lm"], check=True, capture_output=True)
    fmu = folder / name
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", description)
        platform = fmpy.platform_tuple if fmi3 else fmpy.platform
        z.write(library, f"binaries/{platform}/{identifier}{fmpy.sharedLibraryExtension}")
        z.write(source, f"sources/{source.name}")
        header = "test_fmu3_common.h" if fmi3 else "test_fmu_common.h"
        z.write(common / header, f"sources/{header}")
    library.unlink()
    return fmu


def build_conform_fmu(
    folder: Path, name: str = "conform.fmu", rollback: bool = True, enumeration: dict[str, int] | None = None
) -> Path:
    """conform.fmu in ``folder``: conform.c with its modelDescription (canGetAndSetFMUstate as
    ``rollback``). With ``enumeration`` (item name -> value) its Integer feedthrough k -> kOut
    is an FMI 2.0 Enumeration of that declared type "Gear" (the same fmi2Get/SetInteger calls)."""
    description = MODEL_DESCRIPTION.replace("{rollback}", str(rollback).lower())
    if enumeration is not None:
        items = "".join(f'<Item name="{n}" value="{v}"/>' for n, v in enumeration.items())
        first = next(iter(enumeration.values()))
        description = (
            description.replace(
                "  <DefaultExperiment",
                f'  <TypeDefinitions><SimpleType name="Gear"><Enumeration>{items}</Enumeration></SimpleType>'
                "</TypeDefinitions>\n  <DefaultExperiment",
            )
            .replace('<Integer start="0"/>', f'<Enumeration declaredType="Gear" start="{first}"/>')
            .replace("<Integer/>", '<Enumeration declaredType="Gear"/>')
            .replace("conform00001}", "conformenum1}" if first == 1 else "conformenum2}")
        )
    return build_hand_written_fmu(folder, HERE / "conform.c", description, name)


BOUNCE_DESCRIPTION = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="bounce" guid="{9a3e7c21-5d4b-4f60-8e1a-bounce000001}"
  generationTool="a supplier's hand-written C" variableNamingConvention="flat" numberOfEventIndicators="1">
  <ModelExchange modelIdentifier="bounce" canGetAndSetFMUstate="true" canSerializeFMUstate="true"/>
  <DefaultExperiment startTime="0" stopTime="1.5"/>
  <ModelVariables>
    <ScalarVariable name="h" valueReference="0" causality="output" variability="continuous" initial="calculated">
      <Real/></ScalarVariable>
    <ScalarVariable name="v" valueReference="1" causality="output" variability="continuous" initial="calculated">
      <Real/></ScalarVariable>
    <ScalarVariable name="der(h)" valueReference="2" causality="local" variability="continuous"
      initial="calculated"><Real derivative="1"/></ScalarVariable>
    <ScalarVariable name="der(v)" valueReference="3" causality="local" variability="continuous"
      initial="calculated"><Real derivative="2"/></ScalarVariable>
    <ScalarVariable name="g" valueReference="4" causality="parameter" variability="fixed">
      <Real start="9.81"/></ScalarVariable>
    <ScalarVariable name="e" valueReference="5" causality="parameter" variability="tunable">
      <Real start="0.8"/></ScalarVariable>
    <ScalarVariable name="u" valueReference="6" causality="input" variability="continuous">
      <Real start="0"/></ScalarVariable>
    <ScalarVariable name="tKick" valueReference="7" causality="parameter" variability="fixed">
      <Real start="0.3"/></ScalarVariable>
    <ScalarVariable name="kick" valueReference="8" causality="parameter" variability="fixed">
      <Real start="2"/></ScalarVariable>
    <ScalarVariable name="bounces" valueReference="9" causality="output" variability="discrete"
      initial="calculated"><Real/></ScalarVariable>
    <ScalarVariable name="h0" valueReference="10" causality="parameter" variability="fixed">
      <Real start="1"/></ScalarVariable>
    <ScalarVariable name="stepEvents" valueReference="11" causality="parameter" variability="fixed">
      <Real start="0"/></ScalarVariable>
    <ScalarVariable name="stepEventCount" valueReference="12" causality="output" variability="discrete"
      initial="calculated"><Real/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="1"/><Unknown index="2"/><Unknown index="10"/><Unknown index="13"/></Outputs>
    <Derivatives><Unknown index="3"/><Unknown index="4"/></Derivatives>
    <InitialUnknowns><Unknown index="1"/><Unknown index="2"/><Unknown index="3"/><Unknown index="4"/>
      <Unknown index="10"/><Unknown index="13"/></InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
"""


def build_bounce_fmu(folder: Path, name: str = "bounce.fmu") -> Path:
    """bounce.fmu in ``folder``: the Model Exchange-only ball of bounce.c."""
    return build_hand_written_fmu(folder, HERE / "bounce.c", BOUNCE_DESCRIPTION, name)


def _real(name: str, vr: int, causality: str, start: str | None, variability: str = "continuous") -> str:
    extra = ' variability="fixed"' if causality == "parameter" else f' variability="{variability}"'
    if causality == "output":
        extra += ' initial="calculated"'
    value = f'<Real start="{start}"/>' if start is not None else "<Real/>"
    return f'    <ScalarVariable name="{name}" valueReference="{vr}" causality="{causality}"{extra}>{value}</ScalarVariable>'


FLAG_SPRING_VARIABLES = [
    ("spring.k", "parameter", "2e4"),
    ("spring.c", "parameter", "500"),
    ("spring.preload", "parameter", "1000"),
    ("spring.xRef", "parameter", "0.26"),
    ("step.max", "parameter", "1e300"),
    ("step.maxFrom", "parameter", "0"),
    ("spring.x", "input", "0.26"),
    ("spring.v", "input", "0"),
    ("spring.F", "output", None),
    ("flag.trueSteps", "output", None),
    ("flag.falseSteps", "output", None),
]
FLAG_SPRING_DESCRIPTION = (
    """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="flag_spring" guid="{3b8d2f4a-7c1e-4d5b-9a20-flagspring01}"
  generationTool="a supplier's hand-written C" variableNamingConvention="structured" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="flag_spring" canHandleVariableCommunicationStepSize="true"
    canGetAndSetFMUstate="true" canSerializeFMUstate="true"/>
  <ModelVariables>
"""
    + "\n".join(
        _real(n, vr, c, s, "discrete" if n.startswith("flag.") else "continuous")
        for vr, (n, c, s) in enumerate(FLAG_SPRING_VARIABLES)
    )
    + """
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="9" dependencies="7 8"/><Unknown index="10" dependencies=""/>
      <Unknown index="11" dependencies=""/></Outputs>
    <InitialUnknowns><Unknown index="9"/><Unknown index="10"/><Unknown index="11"/></InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
"""
)


def build_flag_spring_fmu(folder: Path, name: str = "flag_spring.fmu") -> Path:
    """flag_spring.fmu in ``folder``: the spring of flag_spring.c that counts the fmi2DoStep calls
    with noSetFMUStatePriorToCurrentPoint = fmi2True and fmi2False."""
    return build_hand_written_fmu(folder, HERE / "flag_spring.c", FLAG_SPRING_DESCRIPTION, name)


GEAR3 = {"P": 1, "R": 2, "N": 3, "D": 4}  # conform3's declared type Gear (its fmi3SetInt64 takes these)
I64_OFFSET = 2**32  # i64Out = i64 + I64_OFFSET

CONFORM3_DESCRIPTION = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="conform3" instantiationToken="{7d2e4b19-3c5a-4f81-9e06-conform30001}"
  generationTool="a supplier's hand-written C" variableNamingConvention="flat">
  <CoSimulation modelIdentifier="conform3" canHandleVariableCommunicationStepSize="true"
    canGetAndSetFMUState="true" canSerializeFMUState="true"/>
  <TypeDefinitions><EnumerationType name="Gear">{items}</EnumerationType></TypeDefinitions>
  <DefaultExperiment startTime="0" stopTime="1" stepSize="0.01"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <Float64 name="k" valueReference="1" causality="parameter" variability="fixed" start="2"/>
    <Float64 name="x" valueReference="2" causality="output" variability="continuous" initial="calculated"/>
    <Float64 name="x0" valueReference="3" causality="parameter" variability="fixed" start="1"/>
    <Int32 name="i32" valueReference="4" causality="input" variability="discrete" start="0"/>
    <Int32 name="i32Out" valueReference="5" causality="output" variability="discrete" initial="calculated"/>
    <Int64 name="i64" valueReference="6" causality="input" variability="discrete" start="0"/>
    <Int64 name="i64Out" valueReference="7" causality="output" variability="discrete" initial="calculated"/>
    <Boolean name="b" valueReference="8" causality="input" variability="discrete" start="false"/>
    <Boolean name="bOut" valueReference="9" causality="output" variability="discrete" initial="calculated"/>
    <String name="label" valueReference="10" causality="parameter" variability="fixed"><Start value="none"/></String>
    <Int32 name="labelLength" valueReference="11" causality="output" variability="discrete" initial="calculated"/>
    <Enumeration name="gear" valueReference="12" declaredType="Gear" causality="input" variability="discrete"
      start="1"/>
    <Enumeration name="gearOut" valueReference="13" declaredType="Gear" causality="output" variability="discrete"
      initial="calculated"/>
    <Int32 name="steps" valueReference="14" causality="output" variability="discrete" initial="calculated"/>{extra}
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="2"/><Output valueReference="5" dependencies="4"/>
    <Output valueReference="7" dependencies="6"/><Output valueReference="9" dependencies="8"/>
    <Output valueReference="11" dependencies=""/><Output valueReference="13" dependencies="12"/>
    <Output valueReference="14" dependencies=""/>
    <InitialUnknown valueReference="2" dependencies="3"/><InitialUnknown valueReference="5" dependencies="4"/>
    <InitialUnknown valueReference="7" dependencies="6"/><InitialUnknown valueReference="9" dependencies="8"/>
    <InitialUnknown valueReference="11" dependencies="10"/><InitialUnknown valueReference="13" dependencies="12"/>
    <InitialUnknown valueReference="14" dependencies=""/>
  </ModelStructure>
</fmiModelDescription>
"""


def build_conform3_fmu(folder: Path, name: str = "conform3.fmu", extra: str = "") -> Path:
    """conform3.fmu in ``folder``: the FMI 3.0 Co-Simulation FMU of conform3.c; ``extra``
    (variable elements) is added to its ModelVariables as it is (the variants the master refuses)."""
    items = "".join(f'<Item name="{n}" value="{v}"/>' for n, v in GEAR3.items())
    description = CONFORM3_DESCRIPTION.replace("{items}", items).replace("{extra}", extra)
    return build_hand_written_fmu(folder, HERE / "conform3.c", description, name, fmi3=True)
