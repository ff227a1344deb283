"""The one run envelope (cosim/run/envelope.py) around every kind of run: the co-simulation
(run_cosim), the monolithic coupling and an imported SSP system refuse an unusable output
folder with the same message before any work, and a refused run leaves a previous run's
folder as it was; the exit code of an ended run is 0 or 3 by its stop reason."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from cosim.api import run_cosim
from cosim.errors import CosimError
from cosim.fmi.ssp_import import run_ssp
from cosim.run.envelope import RunEnvelope, exit_code
from cosim.stepping.monolithic import run_monolithic
from fmu_build.errors import EXIT_OK, EXIT_RUN_FAILED

RUNS = {
    "cosim": lambda out: run_cosim(duration=0.01, output_dir=out, plots=False, progress=False),
    "monolithic": lambda out: run_monolithic(duration=0.01, output_dir=out, plots=False, progress=False),
    "ssp": lambda out: run_ssp("no-such-package.ssp", out),
}


@pytest.mark.parametrize("kind", RUNS)
def test_every_run_refuses_a_file_as_its_output_folder_before_any_work(kind, tmp_path):
    target = tmp_path / "results"
    target.write_text("not a folder\n")
    with pytest.raises(CosimError, match=r"output folder .*results: exists and is not a folder"):
        RUNS[kind](target)
    assert target.read_text() == "not a folder\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results"]  # no working folder, no lock left


def test_a_refused_run_leaves_the_previous_results_as_they_were(tmp_path):
    out = tmp_path / "run"
    first = run_cosim(duration=0.01, output_dir=out, plots=False, progress=False)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert set(first.files) == {"results", "summary"} and before
    with pytest.raises(CosimError, match="record every"):
        run_cosim(duration=0.01, output_dir=out, plots=False, progress=False, record_every=0)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_a_failure_inside_the_envelope_keeps_the_previous_folder(tmp_path):
    out = tmp_path / "run"
    run_cosim(duration=0.01, output_dir=out, plots=False, progress=False)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    with pytest.raises(RuntimeError, match="the FMU went away"), RunEnvelope(out) as envelope:
        envelope.results_writer(["time"])
        raise RuntimeError("the FMU went away")
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_the_exit_code_of_an_ended_run():
    assert exit_code(SimpleNamespace(error=None)) == EXIT_OK == 0
    assert exit_code(SimpleNamespace(error="stopped at t = 1 s")) == EXIT_RUN_FAILED == 3
