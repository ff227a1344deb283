"""Compiled helpers shared by the master and the monolithic coupling: plain C files of
this package built once per content hash with the system compiler, and the raw C
handles of a multibody Simulator that those loops call into.

The Simulator (cosim/multibody) does not expose its C pointers publicly; every use of
its private attributes by this package is in ``multibody_handles`` and
``mechanics_error`` below, nowhere else.
"""

from __future__ import annotations

from pathlib import Path

HERE = Path(__file__).resolve().parent
# the C headers a loop may include: its own (rk4_loop.h) and the kernel's (multibody/kernel.h),
# and the hydraulics runtime's shared tables (hydraulics_c/rodas3.h, on the include path)
C_HEADERS_ROOT = HERE.parent
HYDRAULICS_HEADERS = HERE.parent.parent / "hydraulics_c"

_LIBRARIES: dict = {}


def compiled_library(source: Path):
    """ctypes handle of a plain C file of this package (an integrator loop, no physics),
    compiled once per content hash into the cache folder with the system compiler."""
    import ctypes

    source = Path(source)
    if source not in _LIBRARIES:
        _LIBRARIES[source] = ctypes.CDLL(str(library_path(source)))
    return _LIBRARIES[source]


def library_path(source: Path) -> Path:
    """The shared library of ``source`` in the cache folder, compiled if missing."""
    import hashlib
    import os
    import subprocess
    import tempfile

    from fmu_build.compile import BuildError, cache_dir, find_compiler

    source = Path(source)
    flags = ["-O2", "-std=c99", "-shared", "-fPIC", f"-I{HYDRAULICS_HEADERS}"]
    # the key covers the file, the headers it may include (rk4_loop.h, the kernel's
    # multibody/kernel.h, hydraulics_c's) and the flags
    found = sorted(C_HEADERS_ROOT.rglob("*.h")) + sorted(HYDRAULICS_HEADERS.glob("*.h"))
    headers = b"".join(h.read_bytes() for h in found)
    key = hashlib.sha256(source.read_bytes() + headers + " ".join(flags).encode()).hexdigest()[:16]
    folder = cache_dir()
    folder.mkdir(parents=True, exist_ok=True)
    library = folder / f"{source.stem}-{key}.so"
    if not library.is_file():
        try:
            cc = find_compiler()
        except BuildError as e:  # a build failure (exit 1), not bad input
            raise BuildError(f"compiling {source.name}: {e}") from None
        fd, tmp = tempfile.mkstemp(suffix=".so", dir=folder)
        os.close(fd)
        proc = subprocess.run([cc, *flags, "-o", tmp, str(source), "-lm"], capture_output=True, text=True)
        if proc.returncode != 0:
            os.unlink(tmp)
            raise BuildError(f"compiling {source} failed: {proc.stderr.strip()}")
        os.replace(tmp, library)  # atomic: a half-written library is never loaded
    return library


def coupling_arrays(system, offset) -> dict:
    """What both monolithic C loops (monolithic_rk4.c, monolithic_rosenbrock.c) take of a
    MonolithicSystem's coupling: the bound actuators' drive indices and closed lengths, the byte
    offsets in the hydraulics' ModelData of their strokes, rates and forces and of the commands
    (``offset``: a variable name to its offset), and the bounds of every entry of y (the pressure
    states in [0, relief + margin] Pa abs, the others unbounded)."""
    import numpy as np

    acts = system.binding.actuators
    lower, upper = np.full(system.n, -np.inf), np.full(system.n, np.inf)
    lower[system.pressure_states] = 0.0
    upper[system.pressure_states] = system.p_state_max
    return {
        "act_index": np.array(system.act, np.int64),
        "closed": np.ascontiguousarray(system.closed, float),
        "stroke_offsets": np.array([offset(a.stroke) for a in acts], np.uintp),
        "rate_offsets": np.array([offset(a.rate) for a in acts], np.uintp),
        "force_offsets": np.array([offset(a.force) for a in acts], np.uintp),
        "command_offsets": np.array([offset(c) for c in system.command_names] or [0], np.uintp),
        "lower": lower,
        "upper": upper,
    }


def multibody_handles(sim) -> dict:
    """Addresses of the Simulator's C model, settings and data, its kernel functions
    mbs_update_elements / mbs_accelerations (and _updated) / mbs_drive_response / mbs_step_rk4, and its augmented-Lagrangian penalty alpha."""
    ffi, lib = sim._ffi, sim._lib
    addr = lambda x: int(ffi.cast("uintptr_t", x))  # noqa: E731
    return {
        "model": addr(sim._c_model),
        "settings": addr(sim._c_settings),
        "data": addr(sim._c_data),
        "update_elements": addr(ffi.addressof(lib, "mbs_update_elements")),
        "accelerations": addr(ffi.addressof(lib, "mbs_accelerations")),
        "accelerations_updated": addr(ffi.addressof(lib, "mbs_accelerations_updated")),
        "drive_response": addr(ffi.addressof(lib, "mbs_drive_response")),
        "step_rk4": addr(ffi.addressof(lib, "mbs_step_rk4")),
        "alpha": float(sim._c_settings.alpha),
        "projection_tol": float(sim._c_settings.proj_tol),
        "projection_max_iter": int(sim._c_settings.proj_max_iter),
    }


def mechanics_error(sim, code: int, what: str, h: float) -> Exception:
    """The exception the Simulator raises for kernel return code ``code`` (its own message)."""
    try:
        sim._check(code, what, h)
    except Exception as e:  # SimulationError or ValueError, as the Python step would raise
        return e
    return RuntimeError(f"{what}: kernel code {code}")
