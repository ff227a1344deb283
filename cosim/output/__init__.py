"""Run outputs: results files (results.py, formats.py), plots, progress, signal analysis.

``cosim.output.read_results(path)`` reads a run's results.csv, results.mat or results.parquet
(or its folder) back. Loaded on first use: importing this package imports no numpy, so the
plot worker (plot_worker.py) can still fork before anything heavy is imported."""

from __future__ import annotations

from typing import Any


def __getattr__(name: str) -> Any:
    if name == "read_results":
        from cosim.output.results import read_results

        return read_results
    raise AttributeError(f"module 'cosim.output' has no attribute {name!r}")
