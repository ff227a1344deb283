"""Signal analysis of seed 001 §IV: overshoot amplitudes D1, D2 of a step
response (Table IV) and the amplitude at the input frequency (Figs. 5 and 7)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Overshoots:
    """Overshoot amplitudes of a step response (Pa): D1 the first overshoot, D2 the
    second, on the other side, half an oscillation period later (seed 001 Table IV;
    the seed does not define the reference level). ``settled`` is the level they are
    measured from, implied by the swings (see step_overshoots). For a linear second-
    order response D1/D2 = exp(ζπ/√(1−ζ²)): log_decrement δ = ln(D1/D2) is per half
    period and damping_ratio = δ/√(π²+δ²)."""

    settled: float
    d1: float
    d2: float
    t1: float
    t2: float

    @property
    def ratio(self) -> float:
        return self.d1 / self.d2 if self.d2 > 0 else math.inf

    @property
    def log_decrement(self) -> float:
        return math.log(self.ratio) if self.d2 > 0 else math.inf

    @property
    def damping_ratio(self) -> float:
        d = self.log_decrement
        return d / math.sqrt(math.pi**2 + d * d) if math.isfinite(d) else 1.0


def _extrema(y: np.ndarray, kind: int) -> np.ndarray:
    """Indices of interior local maxima (kind=+1) or minima (kind=-1); a plateau counts once."""
    s = np.sign(np.diff(kind * y))
    for k in range(1, s.size):  # carry the slope sign over flat stretches
        if s[k] == 0:
            s[k] = s[k - 1]
    return np.nonzero((s[:-1] > 0) & (s[1:] < 0))[0] + 1


def _turning_points(d: np.ndarray, threshold: float) -> list[int]:
    """Indices of the alternating peaks and troughs of d after its start d[0] that
    reverse by at least ``threshold`` (a zigzag filter: smaller wiggles are passed
    over). The last candidate counts if it is ``threshold`` away from the previous
    turning point and the record does not end beyond it (a peak the signal has left)."""
    points: list[int] = []
    cand, rising = None, None
    for i in np.union1d(_extrema(d, +1), _extrema(d, -1)):
        i = int(i)
        if rising is None:  # the first swing away from the start
            if abs(d[i] - d[0]) >= threshold:
                cand, rising = i, bool(d[i] > d[0])
        elif (d[i] > d[cand]) == rising:  # the swing goes on: a new extreme candidate
            cand = i
        elif abs(d[i] - d[cand]) >= threshold:  # reversal by the threshold: cand confirmed
            points.append(cand)
            cand, rising = i, not rising
    if (
        cand is not None
        and (not points or abs(d[cand] - d[points[-1]]) >= threshold)
        and (d[cand] >= d[-1] if rising else d[cand] <= d[-1])
    ):
        points.append(cand)
    return points


def step_overshoots(
    t: np.ndarray, y: np.ndarray, t_step: float, direction: int | None = None, min_swing: float = 0.1
) -> Overshoots:
    """D1, D2 of the response y(t) to a step applied at t_step, from its first two swings.

    The turning points of the deviation from the pre-step value are found by a zigzag
    filter that passes over reversals smaller than ``min_swing`` of the largest
    deviation. P1 is the first turning point on the side ``direction`` (+1 above, −1
    below; default: the side of the first turning point), T1 the next one (the other
    way), P2 the one after. With the swings S1 = |P1 − T1| and S2 = |P2 − T1|:

        D1 = S1² / (S1 + S2),   D2 = S1·S2 / (S1 + S2),   settled = P1 − D1,

    which for y = b + A·(an oscillation decaying by q per half period) are exactly
    D1 = A, D2 = A·q and b. No final value is needed: on a machine whose pressure keeps
    drifting after the transient (the load changes as the boom rises) a "settled" mean
    of the record's end would make D1 and D2 depend on the run length. Without a P2
    (the response does not come back) D2 = 0 and D1 = S1; without a T1 (overdamped)
    D1 = D2 = 0."""
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    after = t >= t_step
    ta, ya = t[after], y[after]
    before = np.nonzero(~after)[0]
    y0 = float(y[before[-1]]) if before.size else float(ya[0])
    dev = ya - y0
    scale = float(np.max(np.abs(dev))) if dev.size else 0.0
    points = _turning_points(dev, min_swing * scale) if scale > 0 else []
    while direction is not None and points and direction * dev[points[0]] <= 0:
        points.pop(0)  # P1 must lie on the requested side
    if not points:
        return Overshoots(y0, 0.0, 0.0, math.nan, math.nan)
    sign = 1.0 if dev[points[0]] > 0 else -1.0
    d = sign * dev
    p1 = points[0]
    if len(points) < 2:
        return Overshoots(float(ya[p1]), 0.0, 0.0, float(ta[p1]), math.nan)
    t1 = points[1]
    s1 = float(d[p1] - d[t1])
    if len(points) < 3:
        return Overshoots(float(ya[t1]), s1, 0.0, float(ta[p1]), math.nan)
    s2 = float(d[points[2]] - d[t1])
    d1, d2 = s1 * s1 / (s1 + s2), s1 * s2 / (s1 + s2)
    return Overshoots(float(ya[p1]) - sign * d1, d1, d2, float(ta[p1]), float(ta[t1]))


def amplitude_at(t: np.ndarray, y: np.ndarray, frequency: float, skip_periods: float = 2.0) -> float:
    """Amplitude of the component of y at ``frequency`` (Hz), from the discrete
    Fourier coefficient over a whole number of periods after ``skip_periods``
    periods of transient: for y = A sin(2πft + φ) + c it returns A exactly
    (up to sampling), since the window holds whole periods."""
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    period = 1.0 / frequency
    t0 = t[0] + skip_periods * period
    n_periods = math.floor((t[-1] - t0) / period + 1e-9)
    if n_periods < 1:
        raise ValueError(
            f"record of {t[-1] - t[0]:g} s is too short for {frequency:g} Hz after {skip_periods:g} transient periods"
        )
    window = (t >= t0) & (t < t0 + n_periods * period - 1e-12)
    tw, yw = t[window], y[window]
    yw = yw - yw.mean()
    c = np.exp(-2j * math.pi * frequency * tw)
    return float(2.0 * abs(np.sum(yw * c)) / tw.size)


def spectrum(t: np.ndarray, y: np.ndarray, t_start: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Single-sided amplitude spectrum (Hz, same unit as y) of y after t_start (Fig. 5)."""
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    sel = t >= t_start
    ys = y[sel] - y[sel].mean()
    dt = float(np.median(np.diff(t[sel])))
    amp = 2.0 * np.abs(np.fft.rfft(ys)) / ys.size
    return np.fft.rfftfreq(ys.size, dt), amp


def settling_time(t: np.ndarray, y: np.ndarray, t_step: float, band: float = 0.05, level: float | None = None) -> float:
    """The time after ``t_step`` from which y stays within ``band`` of its step's change
    about the final level: |y − y_f| ≤ band·|y_f − y_0| for good, with y_0 the value
    before the step and y_f ``level`` (default the last sample). The entry into the band
    is interpolated linearly between samples. 0 if y never leaves the band after the
    step; nan if it is outside at the last sample or the step changes nothing."""
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    before = np.nonzero(t < t_step)[0]
    after = t >= t_step
    if not after.any():
        return math.nan
    ta, ya = t[after], y[after]
    y0 = float(y[before[-1]]) if before.size else float(ya[0])
    yf = float(ya[-1]) if level is None else float(level)
    tol = band * abs(yf - y0)
    if not tol > 0:
        return math.nan
    e = np.abs(ya - yf) - tol
    outside = np.nonzero(e > 0)[0]
    if outside.size == 0:
        return 0.0
    i = int(outside[-1])
    if i == ya.size - 1:
        return math.nan
    # e crosses zero between samples i (outside) and i + 1 (inside)
    s = e[i] / (e[i] - e[i + 1]) if e[i] != e[i + 1] else 1.0
    return float(ta[i] + s * (ta[i + 1] - ta[i]) - t_step)


def energy(t: np.ndarray, power: np.ndarray) -> float:
    """∫ power dt by the trapezoidal rule (J for a power in W)."""
    t = np.asarray(t, float)
    p = np.asarray(power, float)
    if t.size < 2:
        return 0.0
    return float(np.sum(0.5 * (p[1:] + p[:-1]) * np.diff(t)))
