"""`cosim study` responses against closed forms, on a machine whose dynamics are
linear and known: tests/models_study/slider_force.toml, a 1 kg slider on a spring-damper
(k = 100 N/m, c = 4 N s/m) pushed by a force that follows its command through a lag,
tau F' + F = g u (force_source/, tau = 0.02 s, g = 10 N/V). The expected values are written
out here from the equations of motion, not taken from the code:

    X(jw)/U = g / ((1 + jw tau) (k - m w^2 + jw c))          (frequency response)
    E = 1/2 c w^2 |X|^2 T over whole periods T                 (energy the force puts in)
    the step response from scipy.signal's exact solution of the same transfer function."""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("dask.distributed")

from cosim.study.engine import read_table, run_study  # noqa: E402

MACHINE = Path(__file__).parent / "models_study" / "slider_force.toml"
M, K, C, TAU, GAIN = 1.0, 100.0, 4.0, 0.02, 10.0


def _study(tmp_path, text):
    p = tmp_path / "study.toml"
    p.write_text(f'model = "{MACHINE}"\n' + textwrap.dedent(text))
    return p


def _amplitude(f_hz: float, u: float) -> float:
    w = 2 * math.pi * f_hz
    return GAIN * u / abs((1 + 1j * w * TAU) * (K - M * w * w + 1j * w * C))


def test_amplitude_and_energy_at_the_input_frequency_match_the_closed_forms(tmp_path):
    # 6 s window: 3, 9 and 12 whole periods; the free transient (decay e^{-2 t}) is gone by 6 s
    study = _study(
        tmp_path,
        """
        inputs = ["force.u=sine:0.5:1"]
        duration = 12.0
        [factors]
        frequency = [0.5, 1.5, 2.0]
        [[responses]]
        name = "amp"
        signal = "slide"
        kind = "amplitude"
        window = [6.0, 12.0]
        [[responses]]
        name = "work"
        signal = "ram.strokeRate"
        kind = "energy"
        pressure = "ram.force"
        window = [6.0, 12.0]
        """,
    )
    run = run_study(study, tmp_path / "out", workers=2, progress=False, plots=False)
    assert run.counts["done"] == 3
    for r in read_table(tmp_path / "out"):
        f = r["frequency"]
        x = _amplitude(f, 0.5)
        assert r["amp"] == pytest.approx(x, rel=3e-4), f  # without the lag: 2e-3 off at 0.5 Hz
        w = 2 * math.pi * f
        assert r["work"] == pytest.approx(0.5 * C * w * w * x * x * 6.0, rel=5e-4), f


def _exact_step(t_step: float, u: float, t_end: float):
    from scipy import signal

    # X/U = g / ((tau s + 1)(m s^2 + c s + k))
    den = np.polymul([TAU, 1.0], [M, C, K])
    t = np.linspace(0.0, t_end - t_step, 400_001)
    _, x = signal.step(signal.lti([GAIN * u], den), T=t)
    return t + t_step, x


def test_step_responses_d1_d2_and_settling_time_match_the_exact_step_response(tmp_path):
    study = _study(
        tmp_path,
        """
        inputs = ["force.u=step:1@0.5"]
        duration = 6.0
        [[responses]]
        name = "d1"
        signal = "slide"
        kind = "d1"
        [[responses]]
        name = "d2"
        signal = "slide"
        kind = "d2"
        [[responses]]
        name = "t_p1"
        signal = "slide"
        kind = "t_d1"
        [[responses]]
        name = "settle"
        signal = "slide"
        kind = "settling_time"
        band = 0.05
        """,
    )
    run = run_study(study, tmp_path / "out", workers=1, progress=False, plots=False)
    assert run.counts["done"] == 1
    (row,) = read_table(tmp_path / "out")
    t, x = _exact_step(0.5, 1.0, 6.0)
    # the turning points of the exact response: its first maximum, the minimum after, the next maximum
    dx = np.diff(x)
    turns = np.nonzero(np.sign(dx[1:]) != np.sign(dx[:-1]))[0] + 1
    p1, t1, p2 = turns[:3]
    s1, s2 = x[p1] - x[t1], x[p2] - x[t1]
    # D1, D2: the amplitudes of a decaying oscillation about its level, from the two swings
    assert row["d1"] == pytest.approx(s1 * s1 / (s1 + s2), rel=2e-3)
    assert row["d2"] == pytest.approx(s1 * s2 / (s1 + s2), rel=5e-3)
    assert row["t_p1"] == pytest.approx(t[p1], abs=1.5e-3)
    # settling: the last time the exact response is outside ±5 % of its final value g/k
    final = GAIN / K
    outside = np.nonzero(np.abs(x - final) > 0.05 * final)[0]
    assert row["settle"] == pytest.approx(t[outside[-1]] - 0.5, abs=2e-3)
