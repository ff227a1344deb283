"""Every shipped machine by the co-simulation and by the monolithic Rosenbrock integrator.

For each machine of models/ that the monolithic coupling can run (its hydraulics a circuit file,
no third-party FMUs), its default commands for DURATION s:

- the co-simulation as `cosim run` runs it (compiled loop, the machine's own scheme and macro
  step, its circuit file's doStep integrator);
- the whole machine as one system by the compiled RODAS3 (`--coupling monolithic --method
  rosenbrock`) at rtol 1e-3 to 1e-6, every 1 ms row written.

Each time is the median wall time per 1 ms simulated of `--repeat` runs, with each run's error
against a reference of the same window: the monolithic Radau solution (rtol 1e-9) where it
completes, else the monolithic RODAS3 at rtol 1e-8 (the table says which). Errors are the
largest differences over the chamber pressures the results record and over the joint
coordinates. Writes scripts/results/bench_machines.json.

    python scripts/bench_machines.py [--repeat 3] [--duration 3]
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
from pathlib import Path

import numpy as np
from bench_common import RESULTS, machine  # noqa: E402  (this folder)

MACHINES = ("jib_crane", "excavator", "excavator_ls", "forestry_crane_ls")
TOLERANCES = (1e-3, 1e-4, 1e-5, 1e-6)


def errors(run, ref, coordinates) -> tuple[float, float]:
    """Largest pressure [bar] and joint-coordinate (rad or m) differences against ref."""
    pressures = [c for c in run.columns if c.endswith((".p", ".pA", ".pB")) and c in ref.columns]
    ep = max(float(np.max(np.abs(run[c] - np.interp(run.time, ref.time, ref[c])))) for c in pressures)
    ez = max(float(np.max(np.abs(run[c] - np.interp(run.time, ref.time, ref[c])))) for c in coordinates)
    return ep / 1e5, ez


def one_machine(name: str, duration: float, repeat: int) -> dict:
    import cosim
    from cosim.machine.bound import load_machine
    from cosim.stepping.monolithic import run_monolithic
    from hydrocosim_models import model_path

    model = model_path(name)
    coordinates = list(load_machine(model)[0].coordinate_names)
    common = dict(duration=duration, plots=False, progress=False)
    cases = {"co-simulation (cosim run)": lambda: cosim.run_cosim(model, loop="compiled", **common)}
    for rtol in TOLERANCES:
        cases[f"monolithic RODAS3, rtol {rtol:g}"] = lambda r=rtol: run_monolithic(
            model, method="rosenbrock", rtol=r, step=1e-3, **common
        )
    reference = run_monolithic(model, method="reference", step=1e-3, **common)
    label = "Radau, rtol 1e-9"
    if reference.error is not None:  # a reference that stalls or stops: the converged RODAS3 instead
        reference = run_monolithic(model, method="rosenbrock", rtol=1e-8, step=1e-3, **common)
        label = "RODAS3, rtol 1e-8"
    out = {"reference": label, "cases": {}}
    for case, solve in cases.items():
        run = solve()  # warm, and the rows for the errors
        walls = [solve().summary["wall_time_s"] for _ in range(repeat)]
        ep, ez = errors(run, reference, coordinates) if run.error is None else (math.nan, math.nan)
        simulated = run.summary["simulated_time_s"]
        out["cases"][case] = {
            "us_per_ms": 1e3 * statistics.median(walls) / simulated,
            "min_us_per_ms": 1e3 * min(walls) / simulated,
            "pressure_error_bar": ep,
            "coordinate_error": ez,
            "stopped": run.summary.get("stopped"),
        }
    return out


def table(results: dict, duration: float) -> str:
    lines = [
        f"Every shipped machine that the monolithic coupling runs, its default commands for {duration:g} s; time per "
        "1 ms simulated (median, min), every 1 ms row written; error against the reference named:",
        "",
        "| machine | run | µs per 1 ms | min | real time | max pressure error [bar] | max joint error | reference |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, r in results.items():
        for case, c in r["cases"].items():
            lines.append(
                f"| {name} | {case} | {c['us_per_ms']:.1f} | {c['min_us_per_ms']:.1f} | {1e3 / c['us_per_ms']:.0f}× "
                f"| {c['pressure_error_bar']:.3g} | {c['coordinate_error']:.2e} | {r['reference']} |"
            )
    lines.append("")
    for name, r in results.items():
        cosim = r["cases"]["co-simulation (cosim run)"]
        as_good = [
            (rtol, c)
            for rtol in TOLERANCES
            for case, c in r["cases"].items()
            if case == f"monolithic RODAS3, rtol {rtol:g}"
            and c["pressure_error_bar"] <= cosim["pressure_error_bar"]
            and c["coordinate_error"] <= cosim["coordinate_error"]
        ]
        if as_good:
            rtol, c = as_good[0]  # the loosest tolerance at least as accurate as the co-simulation
            lines.append(
                f"- {name}: at least the co-simulation's accuracy from rtol {rtol:g} on, there "
                f"**{cosim['us_per_ms'] / c['us_per_ms']:.1f}×** its speed."
            )
        else:
            lines.append(f"- {name}: no tolerance here reaches the co-simulation's accuracy.")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=3, help="timed runs per case (default 3)")
    ap.add_argument("--duration", type=float, default=3.0, help="simulated s per run (default 3)")
    ap.add_argument("--json", default=str(RESULTS / "bench_machines.json"))
    args = ap.parse_args(argv)
    if not (args.repeat >= 1 and args.duration > 0):
        print("bench_machines: --repeat must be ≥ 1 and --duration > 0", file=sys.stderr)
        return 2
    results = {}
    for name in MACHINES:
        print(f"bench_machines: {name}", file=sys.stderr, flush=True)
        results[name] = one_machine(name, args.duration, args.repeat)
    text = table(results, args.duration)
    print(text)
    record = {
        "machine": machine(()),
        "duration_s": args.duration,
        "repeat": args.repeat,
        "machines": results,
        "table": text,
    }
    Path(args.json).write_text(json.dumps(record, indent=2, default=float) + "\n")
    print(f"\nwrote {args.json}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
