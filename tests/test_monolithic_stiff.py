"""The implicit trapezoidal rule (monolithic, seed 000) stays stable at a step where
explicit RK4 on the lumped small volume is not.

With the supply node lumped (supply.method = 0) and supply.V = 1e-6 m³, its
eigenvalue is ~ -1e6 1/s (hydraulics_c/circuit.c, circuit_stiffest_eigenvalue): RK4 needs h < ~1e-5 s. At
h = 2e-4 s RK4 must blow up, while the A-stable trapezoidal rule runs through and
stays close to the reference (solve_ivp Radau) of the same stiff system."""

from __future__ import annotations

import numpy as np

from cosim.machine.inputs import step_input
from cosim.stepping.monolithic import run_monolithic

LUMPED_SMALL = {"supply.method": 0, "supply.V": 1e-6}
STEP = 2e-4
DURATION = 0.1
INPUT = step_input("lift.u", 10.0, 0.02)


def run(method, step=STEP):
    return run_monolithic(
        method=method,
        step=step,
        duration=DURATION,
        inputs=INPUT,
        plots=False,
        progress=False,
        hydraulics_values=LUMPED_SMALL,
    )


def test_rk4_is_unstable_on_the_lumped_small_volume():
    r = run("rk4")
    assert r.error is not None  # diverged (non-finite or outside the pressure limits)
    assert r.time[-1] < DURATION - STEP


def test_trapezoidal_is_stable_there_and_accurate():
    trap = run("trapezoidal")
    assert trap.error is None
    assert abs(trap.time[-1] - DURATION) < 1e-12
    ref = run("reference")
    assert ref.error is None
    assert np.allclose(ref.time, trap.time)
    for p in ("lift.pA", "lift.pB", "tilt.pA", "tilt.pB", "supply.p"):
        assert np.all(np.isfinite(trap[p]))
        # within 1 % of the pump pressure of the reference over the whole run
        assert np.max(np.abs(trap[p] - ref[p])) < 0.01 * 80e5, p
    # the valve step did something: the supply pressure left its rest value
    assert np.ptp(ref["supply.p"]) > 1e4
