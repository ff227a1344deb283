"""Record the full result arrays of the master's run modes into
tests/data/refactor_baseline.npz, the recording tests/test_refactor_identity.py holds
every later version of the master to, bit for bit.

Each case is one run of the shipped machines, 3 s for the default run, 1 s for the
other schemes and loops, 0.5 s for the slower modes, at the binding's macro step: the default ``cosim run`` (gauss-seidel/extrapolate, compiled
loop), both couplings with both force rules and a corrector pass in the compiled and
the Python loop, a system of FMUs (the PI-controlled crane), the monolithic RK4 and
trapezoidal integrators, the ``--ssp`` run of the exported crane with both schemes,
and the default run through an output folder (its results.csv read back).

Run only on the code the recording is meant to describe:
    .venv/bin/python scripts/record_refactor_baseline.py [OUTPUT.npz]
"""

from __future__ import annotations

import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
OUTPUT = ROOT / "tests" / "data" / "refactor_baseline.npz"
DURATION = 3.0  # s: the default run
VARIANT = 1.0  # s: the other schemes and loops
SHORT = 0.5  # s: the slower modes


def _cosim(scheme: str, loop: str, model: str | None = None, duration: float = VARIANT) -> Callable[[Path], dict]:
    def run(tmp: Path) -> dict:
        from cosim.api import run_cosim
        from hydrocosim_models import model_path

        r = run_cosim(
            None if model is None else model_path(model),
            duration=duration,
            scheme=scheme,
            loop=loop,
            plots=False,
            progress=False,
        )
        return {"columns": r.columns, "data": r.data}

    return run


def _folder(tmp: Path) -> dict:
    """The default run as `cosim run` makes it: through an output folder, its CSV read back."""
    from cosim.api import run_cosim
    from cosim.output.results import read_results

    r = run_cosim(duration=DURATION, output_dir=tmp / "run", plots=False, progress=False)
    table = read_results(r.files["results"])
    return {"columns": list(table), "data": np.column_stack(list(table.values()))}


def _monolithic(method: str, duration: float) -> Callable[[Path], dict]:
    def run(tmp: Path) -> dict:
        from cosim.stepping.monolithic import run_monolithic

        r = run_monolithic(method=method, duration=duration, plots=False, progress=False)
        return {"columns": r.columns, "data": r.data}

    return run


def _ssp(scheme: str) -> Callable[[Path], dict]:
    def run(tmp: Path) -> dict:
        from cosim.fmi.ssp import export_ssp
        from cosim.fmi.ssp_import import run_ssp

        package = tmp / "crane.ssp"
        if not package.is_file():
            export_ssp(None, package, duration=SHORT)
        r = run_ssp(package, None, scheme=scheme)
        columns = list(r.data)
        return {"columns": columns, "data": np.column_stack([r.data[c] for c in columns])}

    return run


CASES: dict[str, Callable[[Path], dict]] = {
    "default": _cosim("gauss-seidel/extrapolate", "auto", duration=DURATION),
    "folder": _folder,
    **{
        f"{scheme.replace('/', '_').replace('+', '_c')}__{loop}": _cosim(scheme, loop)
        for scheme in (
            "jacobi/hold",
            "jacobi/extrapolate",
            "gauss-seidel/hold",
            "gauss-seidel/extrapolate",
            "jacobi/extrapolate+1",
            "gauss-seidel/extrapolate+1",
        )
        for loop in ("compiled", "python")
    },
    "system_pi__jacobi": _cosim("jacobi/extrapolate", "auto", "jib_crane_pi", SHORT),
    "system_pi__gauss-seidel": _cosim("gauss-seidel/extrapolate", "auto", "jib_crane_pi", SHORT),
    "monolithic__rk4": _monolithic("rk4", DURATION),
    "monolithic__trapezoidal": _monolithic("trapezoidal", SHORT),
    "ssp__jacobi": _ssp("jacobi"),
    "ssp__gauss-seidel": _ssp("gauss-seidel"),
}


def record(case: str, tmp: Path) -> dict:
    return CASES[case](tmp)


def main(argv: list[str]) -> int:
    output = Path(argv[0]) if argv else OUTPUT
    arrays: dict[str, np.ndarray] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for case in CASES:
            got = record(case, Path(tmp))
            arrays[f"{case}.data"] = np.asarray(got["data"], float)
            arrays[f"{case}.columns"] = np.array(got["columns"])
            print(f"{case}: {arrays[case + '.data'].shape}", file=sys.stderr)
    output.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(output, **arrays)
    print(f"wrote {output}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
