"""SSP packages from others opened within stated limits (cosim/fmi/ssp_import.py reads them).

The archive is checked as a whole before anything is inflated (``archive.check_members``:
member count, sizes, compression ratio, member names that stay inside the package); the
description files are read within a size limit; the FMUs are inflated to disk in chunks,
one file per distinct source (components that share an FMU share the file). The system is
bounded too: its component count, and its step count (duration / macro step), which bounds
the rows a run keeps and its time (a baseStepSize of 1e-300 would never end).
"""

from __future__ import annotations

import math
import zipfile
from pathlib import Path

from cosim.errors import CosimError

from .archive import Limits, check_members, extract_member, read_text_member

SSP_LIMITS = Limits(xml_bytes=16 << 20)  # an SSD or SSV: tens of thousands of elements still fit
MAX_COMPONENTS = 1000
MAX_STEPS = 10_000_000  # macro steps of one run: its rows are kept in memory


def open_package(path: Path) -> zipfile.ZipFile:
    """The package's zip archive, its members checked; one CosimError naming the file otherwise."""
    try:
        z = zipfile.ZipFile(path)
    except zipfile.BadZipFile:
        raise CosimError(f"SSP {path}: not an SSP package: the file is not a zip archive") from None
    except OSError as e:
        raise CosimError(f"SSP {path}: cannot read it ({e.strerror or e})") from None
    try:
        check_members(z, f"SSP {path.name}", SSP_LIMITS)
    except BaseException:
        z.close()
        raise
    return z


def read_description(z: zipfile.ZipFile, name: str, where: str) -> bytes:
    """An SSD or SSV member, read within the description size limit."""
    return read_text_member(z, name, where, SSP_LIMITS)


def check_component_count(n: int, where: str) -> None:
    if n > MAX_COMPONENTS:
        raise CosimError(f"{where}: more than {MAX_COMPONENTS} components (the limit of one system)")


def extract_fmus(z: zipfile.ZipFile, entries: list[str], workdir: Path, where: str) -> list[Path]:
    """Each FMU entry inflated (streamed) into ``workdir``, once per distinct entry; the
    files in the order of ``entries``."""
    files: dict[str, Path] = {}
    for entry in entries:
        if entry not in files:
            target = workdir / str(len(files)) / Path(entry).name  # messages name the FMU by its file name
            target.parent.mkdir()
            files[entry] = extract_member(z, entry, target, where, SSP_LIMITS)
    return [files[e] for e in entries]


def step_count(duration: float, step: float, where: str) -> int:
    """The macro steps of a run of ``duration`` in steps of ``step`` (the last one may be
    shorter than a whole step), refused above ``MAX_STEPS``."""
    ratio = duration / step
    if not math.isfinite(ratio) or ratio > MAX_STEPS:
        raise CosimError(
            f"{where}: duration {duration:g} s in macro steps of {step:g} s is {ratio:.3g} steps, "
            f"more than the limit of {MAX_STEPS:.0e}; allowed: duration / macro step ≤ {MAX_STEPS:.0e}"
        )
    from cosim.machine.limits import step_count as whole_steps

    return whole_steps(duration, step)


__all__ = [
    "SSP_LIMITS",
    "MAX_COMPONENTS",
    "MAX_STEPS",
    "open_package",
    "read_description",
    "check_component_count",
    "extract_fmus",
    "step_count",
]
