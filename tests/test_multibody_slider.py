"""A slider on a skew prismatic joint with a spring-damper, against the
analytic damped oscillation m x'' + c x' + k x = m g.u."""

import math
from pathlib import Path

import numpy as np
import pytest

from cosim.multibody import Simulator, load_model

MODEL = Path(__file__).parent / "models_mbs" / "slider.toml"
MASS, K, C = 2.0, 800.0, 4.0
U = np.ones(3) / math.sqrt(3)
GRAVITY = np.array([0.0, 0.0, -9.81])


def analytic(t, x0, v0):
    w = math.sqrt(K / MASS)
    zeta = C / (2 * math.sqrt(K * MASS))
    wd = w * math.sqrt(1 - zeta**2)
    x_eq = MASS * GRAVITY @ U / K
    a = x0 - x_eq
    b = (v0 + zeta * w * a) / wd
    return x_eq + np.exp(-zeta * w * t) * (a * np.cos(wd * t) + b * np.sin(wd * t))


@pytest.mark.parametrize(
    "method, tangent, tolerance",
    [
        ("step_rk4", "analytic", 1e-8),
        # trapezoidal rule: phase error (w h)^2/12 per radian, w = 20 rad/s -> ~1e-4 m here
        ("step_trapezoidal", "analytic", 3e-4),
        ("step_trapezoidal", "finite_difference", 3e-4),
    ],
)
def test_slider_follows_the_damped_oscillation(method, tangent, tolerance):
    sim = Simulator(load_model(MODEL), tangent=tangent)
    x0, v0 = 0.1, -0.5
    sim.set_state([x0], [v0])
    h = 1e-3
    step = getattr(sim, method)
    worst = 0.0
    for k in range(1, 2001):
        step(h)
        worst = max(worst, abs(sim.z[0] - analytic(k * h, x0, v0)))
    assert worst < tolerance, worst
    # the slider stays on its line: its centre moves along U only
    centre = sim.marker_positions()["slider_centre"]
    np.testing.assert_allclose(centre, np.array([0.5, 0.5, 0.5]) + U * sim.z[0], atol=1e-14)


def test_trapezoidal_converges_at_second_order():
    errors = []
    for h in (2e-3, 1e-3):
        sim = Simulator(load_model(MODEL))
        sim.set_state([0.1], [0.0])
        n = int(round(1.0 / h))
        for _ in range(n):
            sim.step_trapezoidal(h)
        errors.append(abs(sim.z[0] - analytic(1.0, 0.1, 0.0)))
    assert 3.5 < errors[0] / errors[1] < 4.5, errors


def test_bad_step_and_settings_are_refused_by_name():
    sim = Simulator(load_model(MODEL))
    for h in (0.0, -1e-3, math.nan):
        for step in (sim.step_rk4, sim.step_trapezoidal):
            with pytest.raises(ValueError, match="step h must be a positive finite number"):
                step(h)
    assert sim.t == 0.0  # nothing was integrated
    for kwargs, name in (
        ({"alpha": 0.0}, "alpha"),
        ({"newton_max_iter": 0}, "newton_max_iter"),
        ({"tangent": "secant"}, "tangent"),
        ({"forward_dynamics": "sparse"}, "forward_dynamics"),
    ):
        with pytest.raises(ValueError, match=name):
            Simulator(sim.model, **kwargs)
