"""Compile the C kernel with cffi (API mode) on first use.

The extension is built once per user into a cache folder keyed by a hash of the
C sources and the Python version, so an edited kernel is rebuilt and an
unchanged one is imported straight away. The cache folder is
``$HYDROCOSIM_CACHE`` if set, else ``$XDG_CACHE_HOME/hydrocosim`` or
``~/.cache/hydrocosim``.
"""

from __future__ import annotations

import hashlib
import importlib.machinery
import importlib.util
import os
import shutil
import sys
import sysconfig
import tempfile
from pathlib import Path

from fmu_build.compile import cache_dir
from fmu_build.errors import BuildFailure

HERE = Path(__file__).resolve().parent
SOURCES = ("kernel.h", "kernel.c")
EXTRA_COMPILE_ARGS = ["-O3", "-std=c99", "-fno-math-errno"]


class KernelBuildError(BuildFailure, RuntimeError):
    """The C kernel could not be compiled (usually: no C compiler)."""


def _cdef_text() -> str:
    """kernel.h without the include guard: cffi's cdef takes declarations and
    integer #defines only."""
    lines = []
    for line in (HERE / "kernel.h").read_text().splitlines():
        stripped = line.strip()
        if stripped.startswith(("#ifndef", "#endif", "#include")) or stripped == "#define HYDROCOSIM_MBS_KERNEL_H":
            continue
        lines.append(line)
    return "\n".join(lines)


def _module_name() -> str:
    digest = hashlib.sha256()
    for name in SOURCES:
        digest.update((HERE / name).read_bytes())
    digest.update(" ".join(EXTRA_COMPILE_ARGS).encode())
    digest.update(sys.version.encode())
    return "_hydrocosim_mbs_" + digest.hexdigest()[:16]


def _import_from(path: Path, name: str):
    loader = importlib.machinery.ExtensionFileLoader(name, str(path))
    spec = importlib.util.spec_from_file_location(name, str(path), loader=loader)
    module = importlib.util.module_from_spec(spec)
    loader.exec_module(module)
    return module


_loaded = None


def load_kernel():
    """Return the compiled cffi module (with ``.ffi`` and ``.lib``), building it if needed."""
    global _loaded
    if _loaded is not None:
        return _loaded
    name = _module_name()
    suffix = sysconfig.get_config_var("EXT_SUFFIX") or ".so"
    target_dir = cache_dir()
    target = target_dir / (name + suffix)
    if not target.is_file():
        try:
            import cffi
        except ImportError as exc:  # pragma: no cover - cffi is a dependency
            raise KernelBuildError("the multibody kernel needs the 'cffi' package: pip install cffi") from exc
        ffi = cffi.FFI()
        ffi.cdef(_cdef_text())
        ffi.set_source(
            name,
            '#include "kernel.h"\n' + (HERE / "kernel.c").read_text().replace('#include "kernel.h"', ""),
            include_dirs=[str(HERE)],
            extra_compile_args=EXTRA_COMPILE_ARGS,
            libraries=["m"],
        )
        try:
            target_dir.mkdir(parents=True, exist_ok=True)
            probe = target_dir / f".write-test-{os.getpid()}"
            probe.touch()
            probe.unlink()
        except OSError:
            # a read-only home: build into the temporary folder instead
            target_dir = Path(tempfile.gettempdir()) / f"hydrocosim-{os.getuid() if hasattr(os, 'getuid') else 'user'}"
            target_dir.mkdir(parents=True, exist_ok=True)
            target = target_dir / (name + suffix)
        with tempfile.TemporaryDirectory(prefix="hydrocosim-build-") as tmp:
            try:
                built = ffi.compile(tmpdir=tmp, verbose=False)
            except Exception as exc:
                raise KernelBuildError(
                    "could not compile the multibody kernel cosim/multibody/kernel.c with cffi: "
                    f"{exc}. A C compiler (gcc or clang) and the Python headers are required "
                    "(Debian/Ubuntu: apt-get install build-essential python3-dev)."
                ) from exc
            # atomic publish: concurrent first uses must not see a half-written file
            partial = target.with_suffix(target.suffix + f".{os.getpid()}.tmp")
            shutil.copyfile(built, partial)
            os.replace(partial, target)
    _loaded = _import_from(target, name)
    return _loaded
