"""The master's results are bit-identical to the recording made before its core was
restructured (tests/data/refactor_baseline.npz, written by
scripts/record_refactor_baseline.py on that code): every run mode — both couplings with
both force rules and a corrector pass, in the compiled and the Python loop, a system of
FMUs, the monolithic integrators, an imported SSP package and the default run through
its output folder — gives the same columns and the same numbers, bit for bit."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
BASELINE = ROOT / "tests" / "data" / "refactor_baseline.npz"
SLOW = {"monolithic__trapezoidal", "ssp__jacobi", "ssp__gauss-seidel", "folder"}


def _recorder():
    spec = importlib.util.spec_from_file_location(
        "record_refactor_baseline", ROOT / "scripts" / "record_refactor_baseline.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


RECORDER = _recorder()


@pytest.fixture(scope="module")
def baseline():
    with np.load(BASELINE) as z:
        return {k: z[k] for k in z.files}


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    return tmp_path_factory.mktemp("identity")  # one per module: the SSP package is exported once


def test_the_recording_holds_every_case(baseline):
    assert {k.rsplit(".", 1)[0] for k in baseline} == set(RECORDER.CASES)


@pytest.mark.parametrize("case", [pytest.param(c, marks=pytest.mark.slow) if c in SLOW else c for c in RECORDER.CASES])
def test_results_are_bit_identical_to_the_recording(case, baseline, workdir):
    got = RECORDER.record(case, workdir)
    assert list(got["columns"]) == baseline[f"{case}.columns"].tolist()
    data = np.asarray(got["data"], float)
    want = baseline[f"{case}.data"]
    assert data.shape == want.shape
    # bitwise: the same float64 values in every row and column (NaN would fail, as it should)
    assert np.array_equal(data.view(np.uint64), want.view(np.uint64))
