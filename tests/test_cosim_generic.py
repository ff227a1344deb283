"""The master runs a machine and an FMU that were not written for the crane: a boom
held by an isothermal air spring (tests/models_cosim/), bound only by its model
file's [cosim] table, with other variable names and a single chamber."""

import numpy as np
import pytest

import cosim
from cosim.machine.inputs import step_input, zero_input

HERE = __import__("pathlib").Path(__file__).parent / "models_cosim"
MODEL = HERE / "boom_air_spring.toml"
DEAD_LENGTH = 0.2  # m, ram.deadLength default (air_spring.toml)
P_AMBIENT = 1e5  # Pa, ambient.p default


@pytest.fixture(scope="module")
def air_spring_fmu(build_fmu_factory):
    return build_fmu_factory(HERE / "air_spring" / "air_spring.toml")


def test_equilibrium_start_holds_the_boom(air_spring_fmu):
    r = cosim.run_cosim(MODEL, fmu=air_spring_fmu, inputs=zero_input(), progress=False)
    assert r.error is None
    # equilibrium: (p0 − p_amb)·A equals the static force the mechanics need
    p0 = r.summary["initial_parameters"]["chamber.p0"]
    assert (p0 - P_AMBIENT) * 2e-3 == pytest.approx(r.summary["static_forces_N"][0], rel=1e-9)
    assert np.max(np.abs(r["hinge"] - r["hinge"][0])) < 1e-7


def test_feeding_air_raises_the_boom(air_spring_fmu):
    r = cosim.run_cosim(MODEL, fmu=air_spring_fmu, inputs=step_input("valve.signal", 2.0, 0.5), progress=False)
    assert r.error is None and r["hinge"][-1] - r["hinge"][0] > np.radians(0.3)


def test_gas_law_holds_along_the_cosimulated_motion(air_spring_fmu):
    """Shut valve, start off equilibrium (default p0): the boom drops and bounces on the
    air column; isothermal gas ⇒ p·(x + l_dead) is constant along the trajectory the
    master fed to the FMU (closed form, independent of both integrators' step)."""
    r = cosim.run_cosim(MODEL, fmu=air_spring_fmu, inputs=zero_input(), equilibrium=False, progress=False)
    x, p = r["air_spring.stroke"], r["chamber.p"]
    assert np.ptp(x) > 0.05  # it really moved (m)
    pv = p * (x + DEAD_LENGTH)
    assert np.ptp(pv) / pv[0] < 1e-9


def test_the_crane_binding_does_not_fit_this_fmu(air_spring_fmu):
    with pytest.raises(cosim.CosimError, match="no variable 'lift.x'"):
        cosim.run_cosim(None, fmu=air_spring_fmu, duration=0.1, progress=False)
