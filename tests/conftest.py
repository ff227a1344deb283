"""Shared fixtures: FMUs built once per test session.

- ``build_fmu_factory(model, values=None, preset=None, fmu_name=None)`` builds
  (and caches per argument set) an FMU in a session temp folder and returns its path;
  ``model`` is a registered name ("jib-hydraulics") or a table path.
- ``jib_fmu``: the jib hydraulics with its default parameters.
- ``msd_fmu``: the mass-spring-damper test model (tests/models/), an FMU this
  project's hydraulics did not produce.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import pytest

MODELS = Path(__file__).parent / "models"
MSD_TABLE = MODELS / "mass_spring_damper" / "mass_spring_damper.toml"
SLOW_PROBE_TIMEOUT = 3600  # s: a sanitizer build or a long fuzz campaign (pyproject's is per test)


def pytest_collection_modifyitems(config, items):
    """The slow probes (-m slow) get an hour where they set no timeout of their own."""
    for item in items:
        if item.get_closest_marker("slow") and not item.get_closest_marker("timeout"):
            item.add_marker(pytest.mark.timeout(SLOW_PROBE_TIMEOUT))


@pytest.fixture(scope="session")
def build_fmu_factory(tmp_path_factory):
    from fmu_build.build import StepWarning, build_fmu

    cache: dict = {}

    def factory(model="jib-hydraulics", values=None, preset=None, fmu_name=None) -> Path:
        key = (str(model), tuple(sorted((values or {}).items())), preset, fmu_name)
        if key not in cache:
            with warnings.catch_warnings():  # e.g. a lumped-node FMU built for Model Exchange only
                warnings.simplefilter("ignore", StepWarning)
                cache[key] = build_fmu(
                    model, tmp_path_factory.mktemp("fmu"), values=values, preset=preset, fmu_name=fmu_name
                )
        return cache[key]

    return factory


@pytest.fixture(scope="session")
def jib_fmu(build_fmu_factory) -> Path:
    return build_fmu_factory("jib-hydraulics")


@pytest.fixture(scope="session")
def msd_fmu(build_fmu_factory) -> Path:
    return build_fmu_factory(MSD_TABLE)
