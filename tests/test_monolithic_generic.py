"""The monolithic coupling is as generic as the co-simulation: the air-spring boom of
tests/models_cosim (a machine and a hydraulics-like model this project's crane does
not share: one chamber, its own variable table) runs monolithically from the same
[cosim] binding, and agrees with its own co-simulation as the macro step shrinks."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cosim.api import run_cosim
from cosim.stepping.monolithic import run_monolithic

MODEL = Path(__file__).parent / "models_cosim" / "boom_air_spring.toml"


def test_air_spring_boom_monolithic_matches_its_cosimulation():
    mono = run_monolithic(MODEL, method="rk4", step=1e-3, duration=1.0, plots=False, progress=False)
    assert mono.error is None
    d_angle, d_pressure = [], []
    for H in (2e-3, 1e-3, 5e-4):
        co = run_cosim(MODEL, macro_step=H, duration=1.0, plots=False, progress=False)
        assert co.error is None
        # rows of the co-simulation at the monolithic run's times
        idx = np.rint(mono.time / H).astype(int)
        d_angle.append(np.max(np.abs(co["hinge"][idx] - mono["hinge"])))
        d_pressure.append(np.max(np.abs(co["chamber.p"][idx] - mono["chamber.p"])))
    # the valve step moves the boom; both couplings see the same motion ...
    assert np.ptp(mono["hinge"]) > 1e-3
    # ... and their difference is the co-simulation's O(H) coupling error: it shrinks with H
    for d, signal in ((d_angle, mono["hinge"]), (d_pressure, mono["chamber.p"])):
        assert d[0] > d[1] > d[2]
        assert d[2] < 0.002 * np.ptp(signal)
