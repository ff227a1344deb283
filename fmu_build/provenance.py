"""Which FMU files this machine's fmu-build wrote.

The co-simulation master runs FMUs that fmu-build wrote in its own process (the fast
compiled loop) and every other FMU in a worker process (cosim.fmi.worker). A
``generationTool`` attribute cannot tell them apart: anyone can write "hydrocosim" into a
modelDescription.xml. The SHA-256 of every FMU file fmu-build writes is therefore recorded
in the user's cache folder (fmu_build.compile.cache_dir), which other users cannot write; an
FMU is one of ours when its bytes hash to a recorded value.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

from .compile import cache_dir

RECORD = "built-fmus.sha256"  # one hex digest per line, appended by every build


def _digest(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def record_built(path: str | os.PathLike) -> None:
    """Record the FMU file fmu-build has just written. Best effort: without a writable cache
    folder the FMU still works, it is only run in a worker process like a foreign one."""
    try:
        digest = _digest(Path(path))
        folder = cache_dir()
        folder.mkdir(parents=True, exist_ok=True)
        fd = os.open(folder / RECORD, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o600)
        try:
            os.write(fd, (digest + "\n").encode())  # one write: lines of concurrent builds stay whole
        finally:
            os.close(fd)
    except OSError:
        pass


def was_built_here(path: str | os.PathLike) -> bool:
    """The FMU file's bytes are those of an FMU this user's fmu-build wrote."""
    try:
        digest = _digest(Path(path))
        with open(cache_dir() / RECORD) as f:
            return any(line.strip() == digest for line in f)
    except OSError:
        return False
