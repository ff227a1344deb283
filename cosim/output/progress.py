"""A one-line progress bar on stderr (no dependency), redrawn at most 5 times a second."""

from __future__ import annotations

import sys
import time


class Progress:
    def __init__(
        self, total: float, label: str = "", unit: str = "s", enabled: bool = True, stream=None, eta: bool = False
    ):
        self.total = float(total)
        self.eta = eta  # show the time left, from the rate since the first update
        self._base: tuple[float, float] | None = None
        self.label = label
        self.unit = unit
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.start = time.perf_counter()
        self._last = -1.0
        self.done = 0.0

    def update(self, done: float, extra: str = "", force: bool = False) -> None:
        self.done = done
        if not self.enabled:
            return
        now = time.perf_counter()
        if self._base is None:  # work done before the first update (e.g. resumed) sets no rate
            self._base = (done, now)
        if not force and now - self._last < 0.2:
            return
        self._last = now
        frac = min(1.0, done / self.total) if self.total > 0 else 1.0
        width = 30
        bar = "#" * int(frac * width) + "." * (width - int(frac * width))
        text = f"\r{self.label}[{bar}] {100 * frac:5.1f}% {done:.4g}/{self.total:.4g} {self.unit}"
        if self.eta and done > self._base[0] and done < self.total:
            left = (now - self._base[1]) / (done - self._base[0]) * (self.total - done)
            text += f"  ETA {left:.0f} s" if left < 120 else f"  ETA {left / 60:.0f} min"
        if extra:
            text += f"  {extra}"
        self._write(text + "   ")

    def _write(self, text: str) -> None:
        try:
            self.stream.write(text)
            self.stream.flush()
        except (BrokenPipeError, ValueError):  # the reader went away, or the stream closed:
            self.enabled = False  # a progress bar must not stop the run

    def close(self, extra: str = "") -> None:
        if self.enabled:
            self.update(self.done, extra, force=True)
            self._write("\n")
