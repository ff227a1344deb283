"""A simple pendulum against its closed-form period, and the energy drift of RK4.

Independent references: the small-angle period 2 pi sqrt(L/g) and the energy
invariant of the conservative system; nothing here is taken from the engine.
"""

import math
from pathlib import Path

import numpy as np

from cosim.multibody import Simulator, load_model

MODEL = Path(__file__).parent / "models_mbs" / "pendulum.toml"
L, G = 1.0, 9.81


def crossing_times(times, values):
    """Times of upward zero crossings, linearly interpolated."""
    idx = np.nonzero((values[:-1] < 0) & (values[1:] >= 0))[0]
    return times[idx] - values[idx] * (times[idx + 1] - times[idx]) / (values[idx + 1] - values[idx])


def test_small_angle_period_matches_mathematical_pendulum():
    model = load_model(MODEL)
    assert model.coordinate_names == ["swing"] and model.n_dof == 1
    sim = Simulator(model)
    assert np.allclose(sim.z, [0.01])  # initial angle from the file
    h, n = 1e-3, 12000
    times, angles = np.empty(n + 1), np.empty(n + 1)
    times[0], angles[0] = sim.t, sim.z[0]
    for k in range(n):
        sim.step_rk4(h)
        times[k + 1], angles[k + 1] = sim.t, sim.z[0]
    period = np.mean(np.diff(crossing_times(times, angles)))
    expected = 2 * math.pi * math.sqrt(L / G)
    # amplitude 0.01 rad shifts the period by theta0^2/16 = 6e-6, the bob's
    # own inertia by 5e-7, the interpolation of crossings by < 1e-6 at 1 ms
    assert abs(period / expected - 1) < 2e-5, (period, expected)
    # amplitude preserved (conservative system)
    assert abs(np.max(angles) - 0.01) < 1e-6


def test_rk4_energy_drift_over_100_periods_is_below_the_rk4_bound():
    sim = Simulator(load_model(MODEL))
    sim.set_state([1.0], [0.0])  # a large swing: 57 degrees
    kinetic, potential = sim.energy()
    # at rest at 1 rad the energy is m g L (1 - cos 1) above the bottom; check the engine's potential
    assert abs(kinetic) < 1e-15
    e0 = kinetic + potential
    assert abs((potential + G * L) - G * L * (1 - math.cos(1.0))) < 1e-9  # potential = -m g.r_G, r_G = -L cos(theta) y
    h = 1e-3
    period = 2 * math.pi * math.sqrt(L / G)
    n = int(round(100 * period / h))
    for _ in range(n):
        sim.step_rk4(h)
    drift = abs(sum(sim.energy()) - e0)
    # RK4 on an oscillator of frequency w loses energy by (w h)^6/72 per step;
    # over n steps n (w h)^6 / 72 = 2.5e-12 relative here. Bound with margin 400.
    w = math.sqrt(G / L)
    bound = 400 * n * (w * h) ** 6 / 72
    assert bound < 1.1e-9
    assert drift / (G * L * (1 - math.cos(1.0))) < bound, drift


def test_static_equilibrium_under_external_force_and_torque(tmp_path):
    """Loads from the model file: a horizontal force F at the bob tilts the pendulum
    to tan(theta) = F/(m g); a torque T about the axis to sin(theta) = T/(m g L)."""
    force, torque = 3.0, 2.0
    text = (
        MODEL.read_text()
        + f"""
[[loads]]
name = "push"
marker = "bob_centre"
force = [{force}, 0.0, 0.0]

[[loads]]
name = "twist"
marker = "bob_centre"
torque = [0.0, 0.0, {torque}]
"""
    )
    for keep in ("push", "twist"):
        drop = "twist" if keep == "push" else "push"
        start = text.index(f'[[loads]]\nname = "{drop}"')
        end = text.find("[[loads]]", start + 1)
        path = tmp_path / f"{keep}.toml"
        path.write_text(text[:start] + (text[end:] if end > 0 else ""))
        sim = Simulator(load_model(path))
        theta = sim.static_equilibrium([0.0])[0]
        expected = math.atan2(force, G) if keep == "push" else math.asin(torque / (G * L))
        assert abs(theta - expected) < 1e-9, (keep, theta, expected)
    # loads can be changed at run time: doubling the push
    sim = Simulator(load_model(tmp_path / "push.toml"))
    sim.loads[0, 0] = 2 * force
    assert abs(sim.static_equilibrium([0.0])[0] - math.atan2(2 * force, G)) < 1e-9
