"""The registry of shipped circuit files by their declared name, read without compiling
anything (a run's report asks it which file its FMU came from)."""

from __future__ import annotations

import importlib.util
import tomllib
from pathlib import Path


def _model_dirs() -> list[Path]:
    """The shipped registry: the circuit files in models/ (installed as hydrocosim_models),
    found without importing anything."""
    spec = importlib.util.find_spec("hydrocosim_models")
    if spec is None or not spec.submodule_search_locations:
        return []
    return [Path(p) for p in spec.submodule_search_locations]


_NAMES: dict = {}


def _declared_name(path: Path) -> str | None:
    """``[circuit] name`` (or a variable table's ``[model] name``) of a TOML file, or None
    (remembered per file version: the registry is asked for on every model lookup)."""
    try:
        stat = path.stat()
    except OSError:
        return None
    key = (str(path), stat.st_mtime_ns, stat.st_size)
    if key not in _NAMES:
        _NAMES[key] = _read_declared_name(path)
    return _NAMES[key]


def _read_declared_name(path: Path) -> str | None:
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError, RecursionError):
        return None  # reported when someone asks for that file by path
    head = data.get("circuit", data.get("model")) if ("circuit" in data or "variables" in data) else None
    name = head.get("name") if isinstance(head, dict) else None
    return name if isinstance(name, str) else None


def registered_models() -> dict[str, Path]:
    """Known model names (``[circuit] name`` of each circuit file in models/) → file path."""
    models = {}
    for folder in _model_dirs():
        for path in sorted(folder.glob("*.toml")):
            name = _declared_name(path)
            if name:
                models[name] = path
    return models
