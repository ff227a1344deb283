"""The object cache of fmu_build.compile: an FMU rebuilt with other start values recompiles only
its generated table, an edited header recompiles every unit that includes it, and an FMU built
from cached objects behaves exactly as one built from nothing."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from fmpy import simulate_fmu

from fmu_build.build import build_fmu

MSD = Path(__file__).parent / "models" / "mass_spring_damper"


@pytest.fixture
def cache(tmp_path, monkeypatch) -> Path:
    folder = tmp_path / "cache"
    monkeypatch.setenv("HYDROCOSIM_CACHE", str(folder))
    return folder


def objects(cache: Path) -> set[str]:
    return {p.name for p in (cache / "objects").glob("*.o")}


def msd_copy(tmp_path: Path) -> Path:
    copy = tmp_path / "msd"
    shutil.copytree(MSD, copy)
    return copy / "mass_spring_damper.toml"


def run(fmu: Path) -> np.ndarray:
    r = simulate_fmu(str(fmu), stop_time=0.5, output_interval=1e-3, output=["mass.x"], start_values={"mass.x0": 0.1})
    return np.asarray(r["mass.x"])


def test_other_start_values_recompile_only_the_generated_table(cache, tmp_path):
    table = msd_copy(tmp_path)
    first = build_fmu(table, tmp_path / "a")
    after_first = objects(cache)
    assert len(after_first) >= 3  # the layer, the model and the generated table
    second = build_fmu(table, tmp_path / "b", values={"spring.k": 400.0})
    new = objects(cache) - after_first
    assert len(new) == 1  # model_table.c: the start values and the GUID live there alone
    x1, x2 = run(first), run(second)
    # the stiffer spring's period is half: the rebuilt FMU has its own start values
    crossings = [np.flatnonzero(np.diff(np.sign(x)) != 0).size for x in (x1, x2)]
    assert crossings[1] > crossings[0]


def test_an_edited_header_recompiles_the_units_that_include_it(cache, tmp_path):
    table = msd_copy(tmp_path)
    build_fmu(table, tmp_path / "a")
    before = objects(cache)
    header = table.parent / "msd_model.h"
    header.write_text(header.read_text() + "\n/* an edit */\n")
    build_fmu(table, tmp_path / "b")
    assert len(objects(cache) - before) >= 2  # the model's own unit and the layer that includes it


def test_a_build_from_cached_objects_behaves_as_one_from_nothing(cache, tmp_path, monkeypatch):
    table = msd_copy(tmp_path)
    build_fmu(table, tmp_path / "warm")
    cached = build_fmu(table, tmp_path / "again")  # every object from the cache
    monkeypatch.setenv("HYDROCOSIM_CACHE", str(tmp_path / "empty"))
    cold = build_fmu(table, tmp_path / "cold")
    np.testing.assert_array_equal(run(cached), run(cold))


def test_without_a_writable_cache_the_build_still_works(tmp_path, monkeypatch):
    blocked = tmp_path / "file"
    blocked.write_text("not a folder")
    monkeypatch.setenv("HYDROCOSIM_CACHE", str(blocked))
    fmu = build_fmu(msd_copy(tmp_path), tmp_path / "out")
    assert run(fmu).size > 0
