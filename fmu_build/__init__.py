"""fmu_build: FMI 2.0 FMUs (Co-Simulation + Model Exchange) from a variable table and C code.

    from fmu_build import build_fmu
    path = build_fmu("jib-hydraulics", "build/", values={"pump.p": 1.8e7}, preset="oil-3.45")

The `fmu-build` command (fmu_build.cli) is a thin layer over build_fmu and
fmu_build.validate.validate_fmu.
"""

from __future__ import annotations

from .lazy import lazy_attributes

# Imported on first use (PEP 562): `cosim` reaches fmu_build.compile (the cache folder)
# and fmu_build.cli (the closed-pipe handler) without loading the builder and validator.
_EXPORTS = {
    "BuildError": "build",
    "build_fmu": "build",
    "registered_models": "build",
    "TableError": "table",
    "validate_fmu": "validate",
}

__all__ = ["BuildError", "TableError", "build_fmu", "registered_models", "validate_fmu"]


__getattr__, __dir__ = lazy_attributes(__name__, _EXPORTS, __all__, globals())
