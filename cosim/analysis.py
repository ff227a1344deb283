"""Signal analysis of seed 001 §IV: overshoot amplitudes D1, D2 of a step
response (Table IV) and the amplitude at the input frequency (Figs. 5 and 7)."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Overshoots:
    """Overshoot amplitudes of a step response about its settled value (Pa):
    D1 the first overshoot (the first substantial excursion after the step), D2
    the next excursion on the other side of the settled value, half an
    oscillation period later. Seed 001 leaves the reading of D2 open; with this
    one D1/D2 = exp(ζπ/√(1−ζ²)) for a linear second-order response, so
    log_decrement δ = ln(D1/D2) is per half period and damping_ratio = δ/√(π²+δ²)."""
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
        return d / math.sqrt(math.pi ** 2 + d * d) if math.isfinite(d) else 1.0


def _extrema(y: np.ndarray, kind: int) -> np.ndarray:
    """Indices of interior local maxima (kind=+1) or minima (kind=-1); a plateau counts once."""
    s = np.sign(np.diff(kind * y))
    for k in range(1, s.size):  # carry the slope sign over flat stretches
        if s[k] == 0:
            s[k] = s[k - 1]
    return np.nonzero((s[:-1] > 0) & (s[1:] < 0))[0] + 1


def step_overshoots(t: np.ndarray, y: np.ndarray, t_step: float, settle_fraction: float = 0.2,
                    direction: int | None = None) -> Overshoots:
    """D1, D2 of the response y(t) to a step applied at t_step.

    The settled value is the mean of y over the last ``settle_fraction`` of the
    record after the step; the first overshoot's side is that of the first
    extremum reaching half the largest one, unless given (+1 above, −1 below). The first
    overshoot is the first extremum on that side reaching half the largest one;
    D2 is the first extremum after it on the other side (0 if the response does
    not cross back: an overdamped step)."""
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    after = t >= t_step
    ta, ya = t[after], y[after]
    n_settle = max(2, int(settle_fraction * ta.size))
    settled = float(np.mean(ya[-n_settle:]))
    dev = ya - settled
    if direction is None:
        # the side of the first substantial interior extremum (the step's start is not one)
        ext = np.union1d(_extrema(dev, +1), _extrema(dev, -1))
        if ext.size == 0:
            return Overshoots(settled, 0.0, 0.0, math.nan, math.nan)
        big = ext[np.abs(dev[ext]) >= 0.5 * np.abs(dev[ext]).max()]
        direction = 1 if dev[big[0]] >= 0 else -1
    d = direction * dev
    peaks = _extrema(d, +1)
    peaks = peaks[d[peaks] > 0]
    if peaks.size == 0:
        return Overshoots(settled, 0.0, 0.0, math.nan, math.nan)
    first = peaks[np.argmax(d[peaks] >= 0.5 * d[peaks].max())]
    troughs = _extrema(d, -1)
    troughs = troughs[(troughs > first) & (d[troughs] < 0)]
    if troughs.size == 0:
        return Overshoots(settled, float(d[first]), 0.0, float(ta[first]), math.nan)
    second = troughs[0]
    return Overshoots(settled, float(d[first]), float(-d[second]), float(ta[first]), float(ta[second]))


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
        raise ValueError(f"record of {t[-1] - t[0]:g} s is too short for {frequency:g} Hz "
                         f"after {skip_periods:g} transient periods")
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
