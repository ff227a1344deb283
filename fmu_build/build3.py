"""Stage an FMI 3.0 FMU (Model Exchange + Co-Simulation) from the same table and C as FMI 2.0.

The model C, the generated model_table.c/model_config.h and default_step.c are the FMI
2.0 build's (fmu_build.build); only the layer differs (fmu_build/c/fmi3_layer.c), and
the description: modelDescription.xml from fmu_build.xml3, sources/buildDescription.xml
in place of FMI 2.0's <SourceFiles>, binaries/x86_64-linux/<identifier>.so.
"""

from __future__ import annotations

import re
import shutil
import warnings
from pathlib import Path

from .compile import BuildError, compile_shared
from .sources import CFLAGS, GENERATED_SOURCES, LAYER_DIR, LAYER_HEADERS, StepWarning, collect_model_files
from .table import ModelTable, TableError, generate_c
from .xml import documentation_html
from .xml3 import build_description_xml, model_description_xml3

LAYER3_SOURCES = ("fmi3_layer.c", "default_step.c")
FMI3_HEADERS = ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h")
PLATFORM3 = "x86_64-linux"  # FMI 3.0 platform tuple (2.5.1.4)
_PROVIDES = re.compile(r"^\s*#\s*define\s+MODEL_PROVIDES_DIRECTIONAL_DERIVATIVE\s+1\b", re.MULTILINE)


def fmi3_header_dir() -> Path:
    import fmpy

    folder = Path(fmpy.__file__).parent / "c-code"
    missing = [h for h in FMI3_HEADERS if not (folder / h).is_file()]
    if missing:
        raise BuildError(f"fmpy's FMI 3.0 headers {missing} not found in {folder}")
    return folder


def provides_derivatives(texts: dict[str, str]) -> bool:
    """Whether the model's C (generated config or its own files) provides model_directional_derivative."""
    return any(_PROVIDES.search(text) for text in texts.values())


def stage_fmu3(table: ModelTable, applied: dict[str, float], preset: str | None, root: Path) -> str:
    """Write the unzipped FMI 3.0 FMU into root (an empty directory); return its instantiation token."""
    configured = table.with_start_values(applied)
    model_files = collect_model_files(table)
    layer = {name: LAYER_DIR / name for name in (*LAYER3_SOURCES, *LAYER_HEADERS)}
    texts = {name: path.read_text() for name, path in {**layer, **model_files}.items()}
    token = configured.guid({**texts, "fmiVersion": "3.0"})  # differs from the FMI 2.0 twin's GUID
    generated = generate_c(configured, token)

    sources = root / "sources"
    sources.mkdir(parents=True)
    for name, text in {**texts, **generated}.items():
        (sources / name).parent.mkdir(parents=True, exist_ok=True)
        (sources / name).write_text(text)
    headers = fmi3_header_dir()
    for name in FMI3_HEADERS:
        shutil.copyfile(headers / name, sources / name)
    c_files = [*LAYER3_SOURCES, *GENERATED_SOURCES, *(str(Path(s).as_posix()) for s in table.sources)]
    (sources / "buildDescription.xml").write_text(build_description_xml(table.identifier, c_files))

    binary = root / "binaries" / PLATFORM3 / f"{table.identifier}.so"
    binary.parent.mkdir(parents=True)
    try:
        compile_shared(sources, c_files, binary, CFLAGS)
    except BuildError as e:
        raise BuildError(f"compiling {table.name} (FMI 3.0) failed: {e}") from None

    derivatives = provides_derivatives({**texts, **generated})
    (root / "modelDescription.xml").write_text(model_description_xml3(configured, token, derivatives))
    (root / "documentation").mkdir()
    html = documentation_html(configured, token, applied, preset)
    html = html.replace(
        "FMI 2.0 FMU for Co-Simulation and Model Exchange",
        "FMI 3.0 FMU for Co-Simulation and Model Exchange (instantiation token below)",
    )
    (root / "documentation" / "index.html").write_text(html)
    return token


def check_initialization3(root: Path, identifier: str, token: str, step: float = 1e-3) -> None:
    """FMI 3.0 twin of build.check_initialization: instantiate the staged binary, initialize it
    with its start values and make one co-simulation step; TableError with the model's reason
    if it cannot initialize, StepWarning if it refuses the step."""
    from fmpy.fmi3 import FMU3Slave

    messages: list[tuple[int, str, str]] = []

    def log(_environment, status, category, message):
        messages.append((status, category.decode(), message.decode()))

    def reason(default: str) -> str:
        reasons = [m for _, category, m in messages if category == "logStatusError"]
        return reasons[-1].split(": ", 1)[-1] if reasons else default

    fmu = FMU3Slave(guid=token, unzipDirectory=str(root), modelIdentifier=identifier, instanceName="fmu-build-check")
    try:
        fmu.instantiate(logMessage=log)
    except Exception as e:
        fmu.freeLibrary()
        raise BuildError(f"the built FMI 3.0 binary does not instantiate: {e} {messages[-1:]}") from None
    try:
        try:
            fmu.enterInitializationMode(startTime=0.0)
            fmu.exitInitializationMode()
        except Exception:
            raise TableError(
                "the start values are inconsistent, the FMU could not initialize: " + reason("model_initialize failed")
            ) from None
        try:
            fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=step)
        except Exception:
            warnings.warn(
                StepWarning(
                    f"with these start values Co-Simulation refuses a step of {step:g} s (the default experiment's; "
                    f"Model Exchange is unaffected): " + reason("model_do_step failed")
                ),
                stacklevel=3,
            )
    finally:
        fmu.freeInstance()
