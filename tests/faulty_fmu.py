"""Build the hand-written faulty FMU of tests/models_faulty/ (no fmu_build code: it stands
for a supplier's FMU) with the system C compiler and fmpy's FMI 2.0 headers."""

from __future__ import annotations

from pathlib import Path

from conform_fmu import build_hand_written_fmu

HERE = Path(__file__).parent / "models_faulty"

MODEL_DESCRIPTION = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="faulty" guid="{0d5b3f2e-7a1c-4c8e-9b6f-faulty000001}"
  generationTool="a supplier's hand-written C" variableNamingConvention="structured" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="faulty" canHandleVariableCommunicationStepSize="true"
    canGetAndSetFMUstate="true" canSerializeFMUstate="true"/>
  <DefaultExperiment startTime="0" stopTime="1" stepSize="0.01"/>
  <ModelVariables>
    <ScalarVariable name="fault" valueReference="0" causality="parameter" variability="fixed">
      <Real start="0"/></ScalarVariable>
    <ScalarVariable name="faultTime" valueReference="1" causality="parameter" variability="fixed">
      <Real start="0.05" unit="s"/></ScalarVariable>
    <ScalarVariable name="u" valueReference="2" causality="input" variability="continuous">
      <Real start="1"/></ScalarVariable>
    <ScalarVariable name="x" valueReference="3" causality="output" variability="continuous" initial="exact">
      <Real start="0"/></ScalarVariable>
    <ScalarVariable name="steps" valueReference="4" causality="output" variability="discrete" initial="exact">
      <Integer start="0"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="4"/><Unknown index="5"/></Outputs>
    <InitialUnknowns/>
  </ModelStructure>
</fmiModelDescription>
"""


def build_faulty_fmu(folder: Path, name: str = "faulty.fmu") -> Path:
    """faulty.fmu in ``folder``: faulty.c compiled for this platform, with its modelDescription."""
    return build_hand_written_fmu(folder, HERE / "faulty.c", MODEL_DESCRIPTION, name)
