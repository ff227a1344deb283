"""Build an FMI 2.0 FMU (Co-Simulation + Model Exchange) from a variable table.

Public API (the co-simulation master calls it)::

    build_fmu(model, output_dir, values=None, preset=None, fmu_name=None) -> Path

``model`` is a registered model name (``model.name`` of a table in
hydraulics_c/, e.g. "jib-hydraulics") or the path of a variable-table TOML
of one's own model. The FMU is staged in a temporary directory and moved into
``output_dir`` in one rename: on any error nothing is left there.
"""

from __future__ import annotations

import difflib
import os
import re
import shutil
import tempfile
import warnings
import zipfile
from pathlib import Path

from .circuit import compile_circuit
from .compile import BuildError, cache_dir, compile_shared, find_compiler  # noqa: F401 (the one compile cache)
from .names import check_text
from .provenance import record_built
from .registry import _declared_name, _model_dirs, registered_models  # noqa: F401  (public here too)
from .sources import (  # noqa: F401  (public here too: the build's constants and warning)
    CFLAGS,
    FMI2_HEADERS,
    GENERATED_HEADERS,
    GENERATED_SOURCES,
    LAYER_DIR,
    LAYER_HEADERS,
    LAYER_SOURCES,
    PLATFORM,
    StepWarning,
    collect_model_files,
)
from .table import ModelTable, TableError, generate_c, load_table
from .xml import documentation_html, model_description_xml


def load_model_file(path: str | os.PathLike) -> ModelTable:
    """A circuit file (``[circuit]``) compiled, or a hand-written variable table (``[model]``)."""
    path = Path(path)
    try:
        head = path.read_text()[:1_000_000]
    except FileNotFoundError:
        raise TableError(f"{path}: no such circuit file or variable table") from None
    except (OSError, UnicodeDecodeError) as e:
        raise TableError(f"{path}: cannot read it: {e}") from None
    if re.search(r"^\s*\[circuit\]", head, re.MULTILINE):
        key = (str(path.resolve()), head)
        if key not in _COMPILED:  # the same text compiles to the same (immutable) table
            _COMPILED[key] = compile_circuit(path).table
        return _COMPILED[key]
    return load_table(path)


_COMPILED: dict = {}


def find_table(model: str | os.PathLike) -> ModelTable:
    """The table of a registered model name, or of a circuit file / variable table by path."""
    text = str(model)
    if text.endswith(".toml") or os.sep in text or Path(text).is_file():
        return load_model_file(text)
    known = registered_models()
    if text in known:
        return load_model_file(known[text])
    close = difflib.get_close_matches(text, list(known), n=3)
    hint = f"; did you mean {', '.join(close)}?" if close else ""
    raise TableError(
        f"unknown model {text!r}{hint}; known models: {', '.join(sorted(known)) or 'none'}, "
        "or give the path of a variable-table .toml"
    )


def check_parameter_name(table: ModelTable, name: str) -> None:
    """TableError naming close matches unless name is a settable variable of table."""
    settable = [v.name for v in table.variables if v.causality in ("parameter", "input")]
    if name in settable:
        return
    if name in {v.name for v in table.variables}:
        raise TableError(
            f"{name} is a {table.variable(name).causality} of model {table.name}; "
            "only parameters and inputs have start values to set"
        )
    close = difflib.get_close_matches(name, settable, n=3, cutoff=0.5)
    hint = f"; did you mean {', '.join(close)}?" if close else ""
    raise TableError(
        f"unknown parameter {name!r} in model {table.name}{hint} (`fmu-build --list {table.name}` lists them)"
    )


def parse_assignment(text: str, table: ModelTable) -> tuple[str, float]:
    """'NAME=VALUE' → (NAME, value); the value must be a number (or true/false for a Boolean)."""
    name, sep, value = text.partition("=")
    name, value = name.strip(), value.strip()
    if not sep or not name or not value:
        raise TableError(f"--set {text!r}: expected NAME=VALUE, e.g. --set pump.p=2e7")
    check_parameter_name(table, name)
    variable = table.variable(name)
    if variable.type == "Boolean" and value.lower() in ("true", "false"):
        return name, float(value.lower() == "true")
    try:
        number = float(value)
    except ValueError:
        raise TableError(f"--set {name}={value}: {value!r} is not a number{variable.range_text()}") from None
    variable.check_value(number)
    return name, number


def resolve_start_values(table: ModelTable, values: dict[str, float] | None, preset: str | None) -> dict[str, float]:
    """The start values to apply: the preset's, then ``values`` on top; names and ranges checked."""
    applied: dict[str, float] = {}
    if preset is not None:
        if preset not in table.presets:
            known = ", ".join(table.presets) or "none"
            raise TableError(f"unknown preset {preset!r} for model {table.name}; known presets: {known}")
        applied.update(table.presets[preset]["values"])
    for name, value in (values or {}).items():
        check_parameter_name(table, name)
        applied[name] = value
    table.with_start_values(applied)  # checks every value against its range
    return applied


def fmi2_header_dir() -> Path:
    import fmpy

    folder = Path(fmpy.__file__).parent / "c-code"
    missing = [h for h in FMI2_HEADERS if not (folder / h).is_file()]
    if missing:
        raise BuildError(f"fmpy's FMI 2.0 headers {missing} not found in {folder}")
    return folder


def default_fmu_name(table: ModelTable, preset: str | None) -> str:
    """<identifier>.fmu, or <identifier>_<preset>.fmu for a preset (one file per variant)."""
    if preset is None:
        return f"{table.identifier}.fmu"
    return f"{table.identifier}_{re.sub(r'[^A-Za-z0-9._-]', '_', preset)}.fmu"


def stage_fmu(table: ModelTable, applied: dict[str, float], preset: str | None, root: Path) -> str:
    """Write the unzipped FMU into root (an empty directory); return its GUID."""
    configured = table.with_start_values(applied)
    model_files = collect_model_files(table)
    layer = {name: LAYER_DIR / name for name in (*LAYER_SOURCES, *LAYER_HEADERS)}
    texts = {name: path.read_text() for name, path in {**layer, **model_files}.items()}
    guid = configured.guid(texts)  # start values, interface and every line of C
    generated = generate_c(configured, guid)

    sources = root / "sources"
    sources.mkdir(parents=True)
    for name, text in {**texts, **generated}.items():
        (sources / name).parent.mkdir(parents=True, exist_ok=True)
        (sources / name).write_text(text)
    headers = fmi2_header_dir()
    for name in FMI2_HEADERS:
        shutil.copyfile(headers / name, sources / name)
    c_files = [*LAYER_SOURCES, *GENERATED_SOURCES, *(str(Path(s).as_posix()) for s in table.sources)]

    binary = root / "binaries" / PLATFORM / f"{table.identifier}.so"
    binary.parent.mkdir(parents=True)
    try:
        compile_shared(sources, c_files, binary, CFLAGS)
    except BuildError as e:
        raise BuildError(f"compiling {table.name} failed: {e}") from None

    (root / "modelDescription.xml").write_text(model_description_xml(configured, guid, c_files))
    (root / "documentation").mkdir()
    (root / "documentation" / "index.html").write_text(documentation_html(configured, guid, applied, preset))
    return guid


def check_initialization(root: Path, identifier: str, guid: str, step: float = 1e-3) -> None:
    """Instantiate the staged binary, initialize it with its start values and make one
    co-simulation step of ``step`` (the default experiment's).

    The per-variable ranges are checked from the table before compiling; the
    cross-checks (lift.x within lift.stroke, pump.reliefPressure >= pump.p, ...) live
    once, in the model's C code. Running it here turns an FMU that could never
    initialize into a TableError with the model's own reason. One that initializes but
    refuses the step (e.g. a lumped node so small that one step would need more than
    the bounded number of RK4 sub-steps) is still a valid Model Exchange FMU: that
    gives a StepWarning with the reason.
    """
    from fmpy.fmi2 import FMU2Slave

    from .validate import recording_callbacks

    messages: list = []
    fmu = FMU2Slave(guid=guid, unzipDirectory=str(root), modelIdentifier=identifier, instanceName="fmu-build-check")
    try:
        fmu.instantiate(callbacks=recording_callbacks(messages))
    except Exception as e:
        fmu.freeLibrary()
        raise BuildError(f"the built binary does not instantiate: {e} {messages[-1:]}") from None

    def reason(default: str) -> str:
        reasons = [m for _, category, m in messages if category == "logStatusError"]
        return reasons[-1].split(": ", 1)[-1] if reasons else default

    try:
        try:
            fmu.setupExperiment(startTime=0.0)
            fmu.enterInitializationMode()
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


def _output_folder(output_dir: Path) -> Path:
    """The output folder, refused early if it is a file or cannot be written."""
    existing = output_dir
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir():
        raise BuildError(f"output folder {output_dir}: {existing} is a file, not a folder")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise BuildError(f"output folder {output_dir}: {existing} is not writable")
    return existing


def _zip_folder(folder: Path, target: Path) -> None:
    with zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as archive:
        for path in sorted(folder.rglob("*")):
            if path.is_file():
                archive.write(path, path.relative_to(folder).as_posix())


def build_fmu(
    model: str | os.PathLike,
    output_dir: str | os.PathLike,
    values: dict[str, float] | None = None,
    preset: str | None = None,
    fmu_name: str | None = None,
    fmi_version: int = 2,
) -> Path:
    """Build the FMU of ``model`` into ``output_dir`` and return its path.

    values: start values by variable name (parameters or inputs), applied after
    the preset's; every name and range is checked (TableError). Different start
    values give a different GUID. fmu_name: file name, default
    ``<identifier>.fmu`` or ``<identifier>_<preset>.fmu``. Raises TableError for
    bad model/parameter input and BuildError when compiling fails; in either
    case nothing is written to output_dir. fmi_version: 2 (default) or 3, the FMI version
    of the FMU (the same table and C either way; fmu_build.build3 for 3).
    """
    return build_table_fmu(find_table(model), output_dir, values, preset, fmu_name, fmi_version)


def build_table_fmu(
    table,
    output_dir: str | os.PathLike,
    values: dict[str, float] | None = None,
    preset: str | None = None,
    fmu_name: str | None = None,
    fmi_version: int = 2,
) -> Path:
    """build_fmu for a table already made (a circuit, a variable table, or a generated one
    such as fmu_build.mechanics'): stage, check the initialization, write atomically."""
    if fmi_version not in (2, 3):
        raise TableError(f"FMI version {fmi_version!r} is not one fmu-build writes (allowed: 2 or 3)")
    stage, check = stage_fmu, check_initialization
    if fmi_version == 3:
        from .build3 import check_initialization3, stage_fmu3

        stage, check = stage_fmu3, check_initialization3
    applied = resolve_start_values(table, values, preset)
    name = fmu_name or default_fmu_name(table, preset)
    if not isinstance(name, str) or not name.endswith(".fmu") or "/" in name or name == ".fmu":
        raise TableError(f"FMU name {name!r} must be a file name ending in .fmu")
    check_text(name, "FMU name")  # no control character (a NUL is no file name)
    find_compiler()  # fail before any work
    output_dir = Path(output_dir)
    existing = _output_folder(output_dir)
    with tempfile.TemporaryDirectory(prefix="fmu-build-") as tmp:
        staged = Path(tmp) / "fmu"
        guid = stage(table, applied, preset, staged)
        check(staged, table.identifier, guid, float(table.default_experiment.get("step_size", 1e-3)))
        archive = Path(tmp) / name
        _zip_folder(staged, archive)
        partial = output_dir / f".{name}.partial-{os.getpid()}"
        try:
            output_dir.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(archive, partial)
            os.replace(partial, output_dir / name)  # atomic within one folder
            record_built(output_dir / name)  # one of ours: run in process (fmu_build.provenance)
        except OSError as e:
            _remove_created_folders(output_dir, existing)
            raise BuildError(f"cannot write {output_dir / name}: {e.strerror or e}") from None
        finally:
            partial.unlink(missing_ok=True)
    return output_dir / name


def _remove_created_folders(folder: Path, existing: Path) -> None:
    """Remove the (empty) folders between existing and folder that this build created."""
    while folder != existing and folder.is_dir():
        try:
            folder.rmdir()
        except OSError:
            return
        folder = folder.parent
