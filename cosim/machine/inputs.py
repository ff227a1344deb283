"""Valve command signals: steps, sines and CSV tables (seed 001 Fig. 4).

A command is a function of time in volts (the valve's ±10 V range). The master
samples every command once, before the run, at every macro-step start time
(``sample``): the commands are open-loop, so the inner loop only indexes a
precomputed array. The FMU holds each input constant over a macro step, so a
command is seen as a zero-order hold of its value at the step start.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cosim.errors import CosimError

VALVE_COMMAND_LIMIT_V = 10.0  # seed 001 §IV: "a real number between 10 and -10"


def _check_amplitude(name: str, amplitude: float) -> None:
    if not math.isfinite(amplitude) or abs(amplitude) > VALVE_COMMAND_LIMIT_V:
        raise CosimError(
            f"{name}: amplitude {amplitude:g} V is out of range "
            f"(allowed: -{VALVE_COMMAND_LIMIT_V:g} … {VALVE_COMMAND_LIMIT_V:g} V)"
        )


@dataclass(frozen=True)
class Step:
    """0 V before ``start_time``, ``amplitude`` V from then on (until ``end_time`` if given)."""

    amplitude: float
    start_time: float = 0.0
    end_time: float | None = None

    def __post_init__(self):
        _check_amplitude("step", self.amplitude)
        if self.start_time < 0 or not math.isfinite(self.start_time):
            raise CosimError(f"step: start time {self.start_time:g} s must be ≥ 0")
        if self.end_time is not None and not self.end_time > self.start_time:
            raise CosimError(f"step: end time {self.end_time:g} s must be after the start time {self.start_time:g} s")

    def sample(self, t: np.ndarray) -> np.ndarray:
        on = t >= self.start_time
        if self.end_time is not None:
            on &= t < self.end_time
        return np.where(on, self.amplitude, 0.0)

    def describe(self) -> str:
        end = f" to {self.end_time:g} s" if self.end_time is not None else ""
        return f"step {self.amplitude:g} V at {self.start_time:g} s{end}"


@dataclass(frozen=True)
class Sine:
    """``amplitude``·sin(2π f (t − start_time)) for t ≥ ``start_time``, 0 V before."""

    amplitude: float
    frequency: float
    start_time: float = 0.0

    def __post_init__(self):
        _check_amplitude("sine", self.amplitude)
        if not (math.isfinite(self.frequency) and self.frequency > 0):
            raise CosimError(f"sine: frequency {self.frequency:g} Hz must be > 0")
        if self.start_time < 0 or not math.isfinite(self.start_time):
            raise CosimError(f"sine: start time {self.start_time:g} s must be ≥ 0")

    def sample(self, t: np.ndarray) -> np.ndarray:
        phase = 2.0 * math.pi * self.frequency * (t - self.start_time)
        return np.where(t >= self.start_time, self.amplitude * np.sin(phase), 0.0)

    def describe(self) -> str:
        return f"sine {self.amplitude:g} V, {self.frequency:g} Hz from {self.start_time:g} s"


@dataclass(frozen=True)
class Zero:
    def sample(self, t: np.ndarray) -> np.ndarray:
        return np.zeros_like(t, dtype=float)

    def describe(self) -> str:
        return "0 V"


@dataclass(frozen=True, eq=False)
class Table:
    """Piecewise-linear command from (time, value) samples; held at the end values outside.
    The samples are kept as read-only float arrays (a long table is sampled per chunk of
    macro steps without conversion)."""

    times: np.ndarray
    values: np.ndarray
    source: str = "table"

    def __post_init__(self):
        for name in ("times", "values"):
            a = np.array(getattr(self, name), dtype=float)
            a.flags.writeable = False
            object.__setattr__(self, name, a)

    def sample(self, t: np.ndarray) -> np.ndarray:
        return np.interp(t, self.times, self.values)

    def describe(self) -> str:
        return f"{self.source} ({len(self.times)} samples)"


class Commands:
    """The valve commands of one run: FMU input name (e.g. ``lift.u``) → signal."""

    def __init__(self, signals: dict[str, object] | None = None, description: str = ""):
        self.signals = dict(signals or {})
        self.description = (
            description
            or ", ".join(f"{name}: {sig.describe()}" for name, sig in self.signals.items())
            or "all valves 0 V"
        )

    def sample(self, names: list[str], times: np.ndarray) -> np.ndarray:
        """Array (len(times), len(names)) of the commands; a valve with no signal gets 0 V."""
        unknown = sorted(set(self.signals) - set(names))
        if unknown:
            raise CosimError(
                f"input names {unknown} are not valve commands of this binding; valve commands: {', '.join(names)}"
            )
        out = np.zeros((len(times), len(names)))
        for j, name in enumerate(names):
            if name in self.signals:
                out[:, j] = self.signals[name].sample(times)
        return out

    def __repr__(self) -> str:
        return f"Commands({self.description})"


def step_input(
    valve: str = "lift.u", amplitude: float = 10.0, start_time: float = 1.0, end_time: float | None = None
) -> Commands:
    """One valve stepped (seed 001 Fig. 4a), the others at 0 V."""
    return Commands({valve: Step(amplitude, start_time, end_time)})


def sine_input(frequency: float, valve: str = "lift.u", amplitude: float = 10.0, start_time: float = 0.0) -> Commands:
    """One valve driven by a sine (seed 001 Fig. 4b), the others at 0 V."""
    return Commands({valve: Sine(amplitude, frequency, start_time)})


def zero_input() -> Commands:
    return Commands({})


def read_commands_csv(path: str | Path) -> Commands:
    """Commands from a CSV file: a header ``time,<valve>,<valve>…`` (e.g. time,lift.u,tilt.u),
    then rows of numbers with strictly increasing time in s and commands in V. Read row by
    row into float arrays (8 bytes a value); a file above cosim.machine.limits.INPUT_CSV_MAX_BYTES
    is refused before reading."""
    from array import array

    from cosim.machine.limits import check_input_file_size

    path = Path(path)
    try:
        size = path.stat().st_size
    except OSError as e:
        raise CosimError(f"input file {path}: cannot read it ({e.strerror})") from None
    if not path.is_file():
        raise CosimError(f"input file {path}: not a regular file")
    check_input_file_size(path, size)
    header = None
    columns: list = []
    k = 0
    try:
        with open(path, newline="", encoding="utf-8") as f:
            reader = csv.reader(f)
            for row in reader:
                k = reader.line_num
                if not row or not any(c.strip() for c in row):
                    continue
                if header is None:
                    header = [c.strip().strip('"') for c in row]
                    if not header or header[0] != "time" or len(header) < 2:
                        raise CosimError(
                            f"input file {path}: bad header {','.join(header)[:200]!r}; "
                            f"expected 'time' then one column per valve command, "
                            f"e.g. 'time,lift.u,tilt.u'"
                        )
                    if len(set(header)) != len(header):
                        raise CosimError(f"input file {path}: duplicate column in header {','.join(header)!r}")
                    columns = [array("d") for _ in header]
                    continue
                if len(row) != len(header):
                    raise CosimError(f"input file {path}, line {k}: {len(row)} values, the header has {len(header)}")
                try:
                    values = [float(c) for c in row]
                except ValueError:
                    raise CosimError(f"input file {path}, line {k}: not a number in {','.join(row)[:200]!r}") from None
                if not all(math.isfinite(v) for v in values):
                    raise CosimError(f"input file {path}, line {k}: values must be finite")
                for col, v in zip(columns, values):
                    col.append(v)
    except UnicodeDecodeError:
        raise CosimError(f"input file {path}, line {k + 1}: not UTF-8 text; expected a CSV of numbers") from None
    except csv.Error as e:  # e.g. a field longer than csv.field_size_limit()
        raise CosimError(f"input file {path}, line {k + 1}: not a readable CSV row ({e})") from None
    except OSError as e:
        raise CosimError(f"input file {path}: cannot read it ({e.strerror})") from None
    if header is None:
        raise CosimError(f"input file {path}: empty; expected a header such as 'time,lift.u,tilt.u'")
    if len(columns[0]) < 1:
        raise CosimError(f"input file {path}: no data rows after the header")
    t = np.frombuffer(columns[0], dtype=float)
    bad = np.nonzero(np.diff(t) <= 0)[0]
    if bad.size:
        k = int(bad[0])
        raise CosimError(
            f"input file {path}, line {k + 3}: time {t[k + 1]:g} s does not increase "
            f"(previous {t[k]:g} s); time must be strictly increasing"
        )
    signals = {}
    for j, name in enumerate(header[1:], start=1):
        column = np.frombuffer(columns[j], dtype=float)
        over = np.nonzero(np.abs(column) > VALVE_COMMAND_LIMIT_V)[0]
        if over.size:
            raise CosimError(
                f"input file {path}, line {int(over[0]) + 2}: {name} = {column[over[0]]:g} V "
                f"is out of range (allowed: -{VALVE_COMMAND_LIMIT_V:g} … {VALVE_COMMAND_LIMIT_V:g} V)"
            )
        signals[name] = Table(t, column, source=path.name)
    return Commands(signals, description=f"CSV {path.name}")


def parse_signal(spec: str) -> tuple[str, object]:
    """Parse a command-line signal ``VALVE=step:AMP[@START[-END]]`` or ``VALVE=sine:AMP:FREQ[@START]``
    or ``VALVE=0``; returns (valve, signal)."""
    if "=" not in spec:
        raise CosimError(f"input {spec!r}: expected VALVE=step:AMP[@START[-END]] or VALVE=sine:AMP:FREQ[@START]")
    valve, rhs = (s.strip() for s in spec.split("=", 1))
    try:
        if rhs in ("0", "zero"):
            return valve, Zero()
        body, _, when = rhs.partition("@")
        kind, *args = body.split(":")
        if kind == "step" and len(args) == 1:
            start, _, end = when.partition("-") if when else ("0", "", "")
            return valve, Step(float(args[0]), float(start), float(end) if end else None)
        if kind == "sine" and len(args) == 2:
            return valve, Sine(float(args[0]), float(args[1]), float(when) if when else 0.0)
    except ValueError:
        pass
    raise CosimError(
        f"input {spec!r}: expected VALVE=step:AMP[@START[-END]] or VALVE=sine:AMP:FREQ[@START] "
        f"(amplitude in V, frequency in Hz, times in s)"
    )
