"""The schema of a variable table (a hand-written model's TOML, e.g. models/controllers/lift_pi.toml).

Keys, types, finite numbers and names are checked here (fmu_build.schema); what depends on
several rows (a derivative of an unknown variable, a start value out of its row's range) by
``fmu_build.table.load_table`` after the model, in the same message format.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from .schema import DefaultExperiment, Identifier, Name, Number, Positive, PublicName, Scalar, Table, Text, doc, pattern

# a ModelData member designator: the generated C reads and writes the variable there
DESIGNATOR = r"^[A-Za-z_][A-Za-z0-9_]{0,63}(\[[0-9]{1,6}\])?(\.[A-Za-z_][A-Za-z0-9_]{0,63}(\[[0-9]{1,6}\])?){0,7}$"
Designator = pattern(DESIGNATOR, "a ModelData member designator such as 'in_der.lift_v'")


class TableHead(Table):
    identifier: Identifier = doc("the FMI modelIdentifier: the binary's name, a C identifier")
    name: Text = doc("the model's name (modelName): free text")
    description: Text = doc("free text", default="")
    # file names are checked by fmu_build.table.check_table, the one rule of every table that is built
    header: str = doc("the C header declaring the struct type ModelData, next to the table")
    sources: list[str] = doc("the C files, next to the table")
    default_experiment: DefaultExperiment = doc(
        "the FMU's default experiment", default_text="none", default_factory=DefaultExperiment
    )
    version: Text | Number = doc("the FMU's version", default_text='"0.1"', default="0.1")
    author: Text = doc("free text", default="")
    do_step: Literal["own", "default"] = doc(
        "`own`: the model's model_do_step; `default`: RK4 over model_derivatives", default="own"
    )
    substeps: PublicName | None = doc(
        "with do_step = default: an Integer parameter, RK4 sub-steps per doStep", default=None
    )
    internal_step: PublicName | None = doc(
        "with do_step = default: a Real parameter, the sub-steps' length in s", default=None
    )


class TableVariable(Table):
    name: PublicName = doc("the FMI name, unique")
    field: Designator = doc("member designator inside ModelData (`in.lift_x`)")
    type: Literal["Real", "Integer", "Boolean"] = doc("FMI type", default="Real")
    causality: Literal["parameter", "calculatedParameter", "input", "output", "local", "independent"] = doc(
        "FMI causality", default="local"
    )
    variability: Literal["constant", "fixed", "tunable", "discrete", "continuous"] | None = doc(
        "FMI variability", default_text="from causality and type", default=None
    )
    unit: str | None = doc("one of fmu_build.table.UNITS", default=None)
    start: Scalar | None = doc("required for parameters and inputs", default=None)
    min: Scalar | None = doc("lower bound, enforced by the FMU at set time", default=None)
    max: Scalar | None = doc("upper bound, enforced by the FMU at set time", default=None)
    description: Text = doc("free text", default="")
    derivative_of: PublicName | None = doc("on derivative variables: the state", default=None)
    nominal: Positive | None = doc("on states: magnitude for solver tolerances", default=None)
    derivative_field: Designator | None = doc(
        "continuous Real inputs: where fmi2SetRealInputDerivatives stores the input's time-derivative", default=None
    )
    initial_dependencies: list[PublicName] | None = doc(
        "on initial unknowns (outputs, calculated parameters, states, derivatives): the inputs and "
        "parameters their value after initialization reads (ModelStructure InitialUnknowns)",
        default_text="every known",
        default=None,
    )


class TablePreset(Table):
    name: Name = doc("the preset's name (`fmu-build --preset NAME`)")
    description: Text = doc("free text", default="")
    values: dict[str, Scalar] = doc("start values by variable name")


class VariableTable(Table):
    """A variable table: the model, its variables and presets."""

    model: TableHead
    variables: list[TableVariable] = Field(default_factory=list, max_length=100000)
    presets: list[TablePreset] = Field(default_factory=list)


__all__ = ["VariableTable", "TableHead", "TableVariable", "TablePreset", "DESIGNATOR"]
