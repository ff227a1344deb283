"""What goes into an FMU's sources/ and how it is compiled: the generic layer's files, the
generated files, the compiler flags, and the model's own C files with every header they include.
Shared by the FMI 2.0 build (fmu_build.build) and the FMI 3.0 build (fmu_build.build3)."""

from __future__ import annotations

import re
from pathlib import Path

from .compile import BuildError
from .table import ModelTable

LAYER_DIR = Path(__file__).parent / "c"
LAYER_SOURCES = ("fmi2_layer.c", "default_step.c")  # default_step.c is empty unless the table asks for it
LAYER_HEADERS = ("model.h",)
FMI2_HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")
GENERATED_SOURCES = ("model_table.c",)
GENERATED_HEADERS = ("model_config.h",)
PLATFORM = "linux64"  # FMI 2.0 binary folder for x86-64 Linux
CFLAGS = (
    "-std=c99",
    "-O3",
    "-fno-math-errno",
    "-fPIC",
    "-shared",
    "-fvisibility=hidden",
    "-static-libgcc",
    "-Wall",
    "-Wextra",
    "-Wl,-z,defs",
)
_INCLUDE = re.compile(r'^\s*#\s*include\s*"([^"]+)"', re.MULTILINE)


class StepWarning(UserWarning):
    """The FMU initializes but refuses a co-simulation step of its default experiment."""


def collect_model_files(table: ModelTable) -> dict[str, Path]:
    """The model's C files and every header they include from its folder: sources/ path → file."""
    files: dict[str, Path] = {}
    pending = [table.folder / f for f in (table.header, *table.sources) if f not in table.generated]
    provided = set(LAYER_HEADERS) | set(GENERATED_HEADERS) | set(FMI2_HEADERS) | set(table.generated)
    while pending:
        path = pending.pop().resolve()
        try:
            relative = path.relative_to(table.folder).as_posix()
        except ValueError:
            raise BuildError(
                f"{path} is outside the model folder {table.folder}; an FMU's sources/ must be self-contained"
            ) from None
        if relative in files:
            continue
        if relative in provided:
            raise BuildError(f"{path}: the model may not provide its own {relative} (fmu_build does)")
        files[relative] = path
        for name in _INCLUDE.findall(path.read_text()):
            if name in provided:
                continue
            for base in (path.parent, table.folder):
                if (base / name).is_file():
                    pending.append(base / name)
                    break
            else:
                raise BuildError(f'{path}: #include "{name}" not found next to it or in {table.folder}')
    return files
