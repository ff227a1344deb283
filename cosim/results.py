"""Results CSV written incrementally: a run that stops (divergence, Ctrl-C, a kill)
keeps every row it has flushed.

Format (like fmpy's): one quoted header row of column names, then one row per
recorded macro step, SI units (Pa, m, rad, N, V, s); `read_results` gives a dict
of numpy columns back.
"""
from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np


class ResultsWriter:
    """Appends blocks of rows to a CSV file and flushes after each block."""

    def __init__(self, path: str | Path, columns: list[str]):
        self.path = Path(path)
        self.columns = list(columns)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "w", newline="")
        self._file.write(",".join(f'"{c}"' for c in self.columns) + "\n")
        self._file.flush()
        self.rows_written = 0

    def write_block(self, block: np.ndarray) -> None:
        if block.size == 0:
            return
        if block.ndim != 2 or block.shape[1] != len(self.columns):
            raise ValueError(f"block has shape {block.shape}, expected (n, {len(self.columns)})")
        buf = io.StringIO()
        np.savetxt(buf, block, delimiter=",", fmt="%.10g")
        self._file.write(buf.getvalue())
        self._file.flush()
        self.rows_written += block.shape[0]

    def close(self) -> None:
        if not self._file.closed:
            self._file.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def read_results(path: str | Path) -> dict[str, np.ndarray]:
    """Columns of a results CSV by name."""
    path = Path(path)
    with open(path, newline="") as f:
        header = next(csv.reader(f))
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    if data.size == 0:
        data = np.zeros((0, len(header)))
    return {name: data[:, j] for j, name in enumerate(header)}
