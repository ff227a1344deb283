"""Benchmark: the monolithic coupling (RK4, trapezoidal) against the co-simulation
(default scheme) on the jib crane, same input, same steps, same machine, same run:
wall time per step, real-time factor, and the pressure error against the monolithic
reference, so cost and accuracy are read together. Prints a Markdown table and
writes scripts/results/bench_monolithic.json (or the path given as the first argument).

    python scripts/bench_monolithic.py [out.json]
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np
from bench_common import RESULTS, machine  # this folder

from cosim.api import run_cosim
from cosim.machine.inputs import step_input
from cosim.stepping.monolithic import run_monolithic

DURATION = 2.0
INPUT = step_input("lift.u", 10.0, 1.0)
STEPS = (1e-4, 1e-3, 5e-3)
PRESSURES = ("lift.pA", "lift.pB", "tilt.pA", "tilt.pB")
REPEATS = 3


def best_of(fn):
    best, result = np.inf, None
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        result = fn()
        best = min(best, time.perf_counter() - t0)
    return best, result


def main() -> None:
    out = sys.argv[1] if len(sys.argv) > 1 else str(RESULTS / "bench_monolithic.json")
    RESULTS.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    ref = run_monolithic(
        method="reference", step=STEPS[0], duration=DURATION, inputs=INPUT, plots=False, progress=False
    )
    t_ref = time.perf_counter() - t0
    rows = []
    for h in STEPS:
        runs = {
            "cosim gauss-seidel/extrapolate": lambda h=h: run_cosim(
                macro_step=h, duration=DURATION, inputs=INPUT, plots=False, progress=False
            ),
            "monolithic rk4": lambda h=h: run_monolithic(
                method="rk4", step=h, duration=DURATION, inputs=INPUT, plots=False, progress=False
            ),
            "monolithic trapezoidal": lambda h=h: run_monolithic(
                method="trapezoidal", step=h, duration=DURATION, inputs=INPUT, plots=False, progress=False
            ),
        }
        for name, fn in runs.items():
            wall, r = best_of(fn)
            idx = np.rint(r.time / STEPS[0]).astype(int)
            err = max(float(np.max(np.abs(r[p] - ref[p][idx]))) for p in PRESSURES)
            n = int(round(DURATION / h))
            rows.append(
                {
                    "coupling": name,
                    "step_s": h,
                    "wall_s": wall,
                    "us_per_step": 1e6 * wall / n,
                    "real_time_factor": DURATION / wall,
                    "max_pressure_error_Pa": err,
                    "stopped": r.summary.get("stopped"),
                }
            )
    base = {r["step_s"]: r["wall_s"] for r in rows if r["coupling"].startswith("cosim")}
    print(f"jib crane, {INPUT.description}, {DURATION:g} s; best of {REPEATS}; reference Radau {t_ref:.2f} s\n")
    print("| coupling | step [ms] | wall [s] | µs/step | × real time | wall / cosim | max pressure error [bar] |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['coupling']} | {1e3 * r['step_s']:g} | {r['wall_s']:.3f} | {r['us_per_step']:.1f} | "
            f"{r['real_time_factor']:.1f} | {r['wall_s'] / base[r['step_s']]:.2f} | "
            f"{r['max_pressure_error_Pa'] / 1e5:.3g} |"
        )
    with open(out, "w") as f:
        json.dump(
            {
                "machine": machine(),
                "duration_s": DURATION,
                "input": INPUT.description,
                "reference_wall_s": t_ref,
                "rows": rows,
            },
            f,
            indent=2,
        )
    print(f"\nwritten {out}")


if __name__ == "__main__":
    main()
