"""The C hydraulics of hydrocosim (physics only; the FMI layer lives in fmu_build).

C99 sources, one header per physical concern (oil, orifice, valve, cylinder,
supply, small_volume, the jib circuit, its integrator, the model.h glue), and
the jib crane's variable table jib_hydraulics.toml. ``hydraulics_c.binding``
compiles the same sources with cffi for use from Python::

    from hydraulics_c import JibHydraulics
"""
from pathlib import Path

SOURCE_DIR = Path(__file__).resolve().parent
JIB_TABLE = SOURCE_DIR / "jib_hydraulics.toml"


def __getattr__(name):  # lazy, so importing the package needs neither cffi nor a compiler
    if name in ("JibHydraulics", "CompiledModel", "HydraulicsError", "CompilerNotFoundError"):
        from . import binding
        return getattr(binding, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
