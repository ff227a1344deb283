"""The one compile cache of hydrocosim and the C compiler it uses.

Everything hydrocosim compiles on first use — the cffi binding of a circuit or
variable table (cosim.machine.hydraulics), the multibody kernel (cosim.multibody), the
compiled loops (cosim.stepping.monolithic) and the FMUs built on demand (cosim.fmi.fmu_cache,
under fmus/) — lives under ``cache_dir()``, keyed by a hash of its inputs, so an
edit of any source rebuilds it and an unchanged one is reused.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from .errors import BuildFailure


class BuildError(BuildFailure, RuntimeError):
    """The FMU could not be built (compiler missing or failing, bad model files)."""


def cache_dir() -> Path:
    """$HYDROCOSIM_CACHE if set, else $XDG_CACHE_HOME/hydrocosim, else ~/.cache/hydrocosim."""
    root = os.environ.get("HYDROCOSIM_CACHE")
    if root:
        return Path(root)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "hydrocosim"


def find_compiler() -> str:
    """The C compiler: $CC if set, else the first of cc, gcc, clang on PATH."""
    chosen = os.environ.get("CC")
    if chosen:
        if shutil.which(chosen):
            return shutil.which(chosen)
        raise BuildError(f"CC={chosen!r} is not an executable on PATH: install it or unset CC")
    for candidate in ("cc", "gcc", "clang"):
        if shutil.which(candidate):
            return shutil.which(candidate)
    raise BuildError(
        "no C compiler found (looked for $CC, cc, gcc, clang): install one, e.g. `apt-get install gcc`, or set CC"
    )
