"""Package attributes imported on first use (PEP 562), shared by fmu_build and cosim: a
command reaches the one module it needs without loading the others."""

from __future__ import annotations

import importlib
import importlib.util


def lazy_attributes(package: str, exports: dict[str, str], public: list[str], namespace: dict):
    """(__getattr__, __dir__) for ``package``: a name of ``exports`` comes from its module
    (name → submodule), any other public name from the submodule of that name; each is
    stored in ``namespace`` (the package's globals) once loaded."""

    def __getattr__(name: str):
        if name in exports:
            value = getattr(importlib.import_module(f".{exports[name]}", package), name)
        elif not name.startswith("_") and importlib.util.find_spec(f"{package}.{name}") is not None:
            value = importlib.import_module(f".{name}", package)
        else:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        namespace[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted(set(namespace) | set(public))

    return __getattr__, __dir__
