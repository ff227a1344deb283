"""What every benchmark script reports with its numbers: the machine, the versions, the commit.

Imported by the scripts in this folder (run as `python scripts/bench_X.py`, so this
folder is on sys.path).
"""

from __future__ import annotations

import os
import platform
import statistics
import subprocess
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def machine(modules: tuple[str, ...] = ("numpy", "cffi", "fmpy", "exudyn")) -> dict:
    """CPU model, cores, Python, the versions of the given modules that import, and the git commit."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    info = {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version()}
    for module in modules:
        try:
            info[module] = __import__(module).__version__
        except (ImportError, AttributeError):
            pass
    try:
        info["hydrocosim_commit"] = subprocess.run(
            ["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True, text=True, timeout=10
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        pass
    return info


def median_time(fn, repeats: int) -> float:
    """Median wall time of `repeats` calls of fn (s): robust to the other jobs of a shared machine."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


RESULTS = ROOT / "scripts" / "results"  # every script's JSON lands here; docs/benchmarks.md is generated from it
