"""fmu_build: FMI 2.0 FMUs (Co-Simulation + Model Exchange) from a variable table and C code.

    from fmu_build import build_fmu
    path = build_fmu("jib-hydraulics", "build/", values={"pump.p": 1.8e7}, preset="oil-3.45")

The `fmu-build` command (fmu_build.cli) is a thin layer over build_fmu and
fmu_build.validate.validate_fmu.
"""
from .build import BuildError, build_fmu, registered_models
from .table import TableError
from .validate import validate_fmu

__all__ = ["BuildError", "TableError", "build_fmu", "registered_models", "validate_fmu"]
