"""Cost of the C hydraulics per co-simulation step, through the cffi binding.

Rows (all on the default jib circuit, lift valve opening, rod moving):
  - doStep(1 ms), singular-perturbation supply node, default internal step;
  - the same with a 1e-4 s internal step;
  - doStep(1 ms), lumped supply node of 1 cm3 at its largest stable RK4 step
    (the seed-000 comparison: what the small volume costs when it is integrated);
  - one doStep(1 s): the C cost per simulated millisecond without Python overhead;
  - derivatives(state, inputs): one ME evaluation, as a monolithic integrator calls it;
  - fmpy FMU2Slave doStep(1 ms) of the built FMU (if fmu_build can build it), the peer
    path a co-simulation master uses.
Prints a Markdown table, writes JSON (default scripts/results/bench_hydraulics.json, next to the other benchmarks).

    python scripts/bench_hydraulics.py [--out FILE] [--repeat N]
"""
from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from bench_common import RESULTS, machine  # this folder
from cosim.hydraulics import JibHydraulics

SCENE = {"lift.u": 10.0, "lift.x": 0.25, "lift.v": 0.02, "tilt.u": -6.0, "tilt.x": 0.2}


def best_of(fn, number, repeat):
    """Best mean time per call [s] over `repeat` batches of `number` calls."""
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - t0) / number)
    return best


def model(**values):
    m = JibHydraulics()
    m.set_many({**SCENE, **values})
    m.initialize()
    return m


def stepper(m, h=1e-3):
    t = [0.0]

    def step():
        m.do_step(t[0], h)
        t[0] += h
    return step


def fmu_step_cost(number, repeat):
    try:
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave
        from fmu_build.build import build_fmu
    except Exception as e:  # the FMU builder is another part of the project
        return None, f"not measured: {e}"
    with tempfile.TemporaryDirectory() as tmp:
        fmu = build_fmu("jib-hydraulics", Path(tmp))
        md = read_model_description(fmu)
        vr = {v.name: v.valueReference for v in md.modelVariables}
        slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmu, unzipdir=Path(tmp) / "x"),
                          modelIdentifier=md.coSimulation.modelIdentifier, instanceName="bench")
        slave.instantiate()
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.setReal([vr[k] for k in SCENE], list(SCENE.values()))
        slave.exitInitializationMode()
        t = [0.0]

        def step():
            slave.doStep(t[0], 1e-3)
            t[0] += 1e-3
        cost = best_of(step, number, repeat)
        slave.terminate()
        slave.freeInstance()
    return cost, "fmpy FMU2Slave.doStep, no get/set"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(RESULTS / "bench_hydraulics.json"))
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)
    n = 2000
    rows = []

    m = model()
    sp_default = best_of(stepper(m), n, args.repeat)
    rows.append(("doStep 1 ms, singular perturbation, internal step "
                 f"{m.get('solver.internalStep'):g} s (default)", sp_default))
    m = model(**{"solver.internalStep": 1e-4})
    rows.append(("doStep 1 ms, singular perturbation, internal step 1e-4 s", best_of(stepper(m), n, args.repeat)))
    probe = model(**{"supply.method": 0})
    h_lumped = 2.78 / probe.stiffest_eigenvalue()
    h_lumped = 1e-3 / np.ceil(1e-3 / h_lumped)  # whole sub-steps per macro step
    m = model(**{"supply.method": 0, "solver.internalStep": h_lumped})
    rows.append((f"doStep 1 ms, lumped 1 cm3 supply node, internal step {h_lumped:.3g} s (stability limit)",
                 best_of(stepper(m), max(20, n // 100), args.repeat)))
    m = model()
    per_ms = best_of(stepper(m, 1.0), 3, args.repeat) / 1000.0
    rows.append(("C only: doStep(1 s) / 1000, singular perturbation, default step", per_ms))
    m = model()
    x, u = m.state, np.array([SCENE["lift.x"], 0.02, 10.0, 0.2, 0.0, -6.0])
    out = np.empty_like(x)
    rows.append(("derivatives(state, inputs), one ME evaluation", best_of(lambda: m.derivatives(x, u, out=out), 20 * n, args.repeat)))
    fmu_cost, note = fmu_step_cost(n, args.repeat)
    if fmu_cost is not None:
        rows.append((f"FMU doStep 1 ms ({note})", fmu_cost))

    print(f"| case | µs per call | ratio to default doStep |\n|---|---|---|")
    for name, cost in rows:
        print(f"| {name} | {cost * 1e6:.2f} | {cost / sp_default:.3g} |")
    if fmu_cost is None:
        print(f"\nFMU row {note}")
    result = {"machine": machine(),
              "rows": [{"case": name, "seconds_per_call": cost, "ratio_to_default": cost / sp_default}
                       for name, cost in rows]}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=2))
    print(f"\nwritten {args.out}")


if __name__ == "__main__":
    main()
