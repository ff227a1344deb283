"""Cost of the C hydraulics per co-simulation step, through the cffi binding.

Rows (all on the default jib circuit, lift valve opening, rod moving):
  - doStep(1 ms), singular-perturbation supply node, default internal step;
  - the same with a 1e-4 s internal step;
  - doStep(1 ms), lumped supply node of 1 cm3 at its largest stable RK4 step
    (the seed-000 comparison: what the small volume costs when it is integrated);
  - one doStep(1 s): the C cost per simulated millisecond without Python overhead;
  - derivatives(state, inputs): one ME evaluation, as a monolithic integrator calls it;
  - fmpy FMU2Slave doStep(1 ms) of the built FMU (if fmu_build can build it), the peer
    path a co-simulation master uses;
  - the circuit-file jib against the hand-written jib it replaced (``--previous REV``,
    default b74240e, the last commit with hydraulics_c/jib_*.c): that commit is checked
    out into a temporary git worktree and both run the same scene in alternating child
    processes, each with its own compile cache; medians and min-max of the repeats;
  - the cost per cylinder of generated circuits of 2, 5, 10 and 20 valve-cylinder pairs
    on one algebraic supply node (every valve open, every rod moving).
Prints Markdown tables, writes JSON (default scripts/results/bench_hydraulics.json, next to the other benchmarks).

    python scripts/bench_hydraulics.py [--out FILE] [--repeat N] [--previous REV | --previous none]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from bench_common import RESULTS, machine  # this folder

from cosim.machine.hydraulics import JibHydraulics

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
        slave = FMU2Slave(
            guid=md.guid,
            unzipDirectory=extract(fmu, unzipdir=Path(tmp) / "x"),
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName="bench",
        )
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


REPO = Path(__file__).resolve().parents[1]
# One child process times doStep(1 ms) of the jib scene; IMPORT picks the implementation.
CHILD = """
import sys, time
sys.path.insert(0, {tree!r})
{import_line}
m = JibHydraulics()
m.set_many({scene!r})
m.initialize()
t, n = 0.0, {number}
for k in range(200):
    m.do_step(t, 1e-3); t += 1e-3
t0 = time.perf_counter()
for k in range(n):
    m.do_step(t, 1e-3); t += 1e-3
scene = (time.perf_counter() - t0) / n
# the default crane run's recorded FMU inputs (tests/data/jib_regression.npz): valves shut
# for 1 s, then the lift valve opens, the rods move as the mechanics moved them
import numpy as np
d = np.load({record!r})
m = JibHydraulics()
m.set_many({{str(k): float(v) for k, v in zip(d["default_param_names"], d["default_param_values"])}})
names = [str(x) for x in d["default_input_names"]]
u, du, tt, hh = d["default_inputs"], d["default_derivatives"], d["default_t"], d["default_h"]
m.set_many(dict(zip(names, map(float, u[0]))))
m.initialize()
ders = [str(x) for x in d["default_derivative_names"]]
# the inputs and their derivatives written straight into ModelData (as an FMU's set calls
# would), so the C step dominates what is timed
vals, iu, idu = m._values, m.indices(names), np.array([m._derivative_index[x] for x in ders])
lib, md, msg = m.lib, m._m, m._msg
t0 = time.perf_counter()
for k in range(len(tt)):
    vals[iu] = u[k]
    vals[idu] = du[k]
    lib.model_do_step(md, tt[k], hh[k], msg, 512)
print(scene, (time.perf_counter() - t0) / len(tt))
"""


def _child_cost(tree: Path, import_line: str, cache: Path, number: int) -> tuple[float, float]:
    """(s per doStep in the opening-valve scene, s per doStep replaying the default crane run)."""
    code = CHILD.format(
        tree=str(tree),
        import_line=import_line,
        scene=SCENE,
        number=number,
        record=str(REPO / "tests" / "data" / "jib_regression.npz"),
    )
    env = {**os.environ, "HYDROCOSIM_CACHE": str(cache)}
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=str(tree), check=True
    )
    scene, replay = out.stdout.strip().splitlines()[-1].split()
    return float(scene), float(replay)


def previous_implementation(rev: str, number: int, repeat: int):
    """(circuit-file costs, hand-written costs) [s] of one jib doStep, alternating."""
    with tempfile.TemporaryDirectory(prefix="bench-previous-") as tmp:
        tree = Path(tmp) / "tree"
        subprocess.run(
            ["git", "-C", str(REPO), "worktree", "add", "--detach", str(tree), rev], check=True, capture_output=True
        )
        try:
            new, old = [], []
            for _ in range(repeat):
                new.append(
                    _child_cost(REPO, "from cosim.machine.hydraulics import JibHydraulics", Path(tmp) / "c1", number)
                )
                old.append(
                    _child_cost(tree, "from hydraulics_c.binding import JibHydraulics", Path(tmp) / "c0", number)
                )
            return new, old
        finally:
            subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force", str(tree)], capture_output=True)


def scaling_circuit(n: int) -> str:
    """A circuit file of n valve-cylinder pairs on one algebraic supply node."""
    parts = [
        f'[circuit]\nname = "bench-{n}"\nidentifier = "bench_{n}"\n',
        '[[nodes]]\nname = "supply"\nV = 1e-6\nmethod = "singular_perturbation"\nhose = false\n',
        '[[components]]\nname = "pump"\ntype = "pressure_source"\nports = { P = "supply" }\n'
        f"throttleCoefficient = {2e-7 * n / 2:.6g}\n",
        '[[components]]\nname = "relief"\ntype = "relief_valve"\nports = { A = "supply", B = "tank" }\n',
    ]
    for k in range(n):
        parts.append(
            f'[[nodes]]\nname = "c{k}_A"\nV = 1.2e-4\np0 = 40e5\n[[nodes]]\nname = "c{k}_B"\nV = 1.2e-4\n'
            f'p0 = 10e5\n[[components]]\nname = "v{k}"\ntype = "valve43"\n'
            f'ports = {{ P = "supply", A = "c{k}_A", B = "c{k}_B", T = "tank" }}\nu = 8.0\n'
            f'[[components]]\nname = "c{k}"\ntype = "cylinder"\nports = {{ A = "c{k}_A", B = "c{k}_B" }}\n'
            f"x = 0.25\nv = 0.01\n"
        )
    return "\n".join(parts)


def scaling(sizes, number: int, repeat: int):
    from cosim.machine.hydraulics import CompiledModel

    rows = []
    with tempfile.TemporaryDirectory(prefix="bench-scaling-") as tmp:
        for n in sizes:
            path = Path(tmp) / f"bench_{n}.toml"
            path.write_text(scaling_circuit(n))
            m = CompiledModel(path)
            m.initialize()
            for _ in range(100):  # the spools open first
                m.do_step(0.0, 1e-3)
            cost = best_of(stepper(m), number, repeat)
            rows.append({"cylinders": n, "seconds_per_doStep": cost, "seconds_per_cylinder": cost / n})
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(RESULTS / "bench_hydraulics.json"))
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument(
        "--previous",
        default="b74240e",
        help="git revision of the hand-written jib to compare with, or 'none' (default b74240e)",
    )
    args = ap.parse_args(argv)
    n = 2000
    rows = []

    m = model()
    sp_default = best_of(stepper(m), n, args.repeat)
    rows.append(
        (f"doStep 1 ms, singular perturbation, internal step {m.get('solver.internalStep'):g} s (default)", sp_default)
    )
    m = model(**{"solver.internalStep": 1e-4})
    rows.append(("doStep 1 ms, singular perturbation, internal step 1e-4 s", best_of(stepper(m), n, args.repeat)))
    probe = model(**{"supply.method": 0})
    h_lumped = 2.78 / probe.stiffest_eigenvalue()
    h_lumped = 1e-3 / np.ceil(1e-3 / h_lumped)  # whole sub-steps per macro step
    m = model(**{"supply.method": 0, "solver.internalStep": h_lumped})
    rows.append(
        (
            f"doStep 1 ms, lumped 1 cm3 supply node, internal step {h_lumped:.3g} s (stability limit)",
            best_of(stepper(m), max(20, n // 100), args.repeat),
        )
    )
    m = model()
    per_ms = best_of(stepper(m, 1.0), 3, args.repeat) / 1000.0
    rows.append(("C only: doStep(1 s) / 1000, singular perturbation, default step", per_ms))
    m = model()
    x, u = m.state, np.array([SCENE["lift.x"], 0.02, 10.0, 0.2, 0.0, -6.0])
    out = np.empty_like(x)
    rows.append(
        (
            "derivatives(state, inputs), one ME evaluation",
            best_of(lambda: m.derivatives(x, u, out=out), 20 * n, args.repeat),
        )
    )
    fmu_cost, note = fmu_step_cost(n, args.repeat)
    if fmu_cost is not None:
        rows.append((f"FMU doStep 1 ms ({note})", fmu_cost))

    print("| case | µs per call | ratio to default doStep |\n|---|---|---|")
    for name, cost in rows:
        print(f"| {name} | {cost * 1e6:.2f} | {cost / sp_default:.3g} |")
    if fmu_cost is None:
        print(f"\nFMU row {note}")
    result = {
        "machine": machine(),
        "rows": [
            {"case": name, "seconds_per_call": cost, "ratio_to_default": cost / sp_default} for name, cost in rows
        ],
    }

    if args.previous != "none":
        new, old = previous_implementation(args.previous, n, args.repeat)
        print(
            f"\n| jib doStep 1 ms, binding (child processes, {args.repeat} repeats) | circuit file, median µs "
            f"(min-max) | hand-written at {args.previous}, median µs (min-max) | ratio |\n|---|---|---|---|"
        )
        result["previous"] = {"revision": args.previous}
        for j, label in enumerate(("opening lift valve, moving rod", "default crane run replayed (10 s)")):
            a, b = [x[j] for x in new], [x[j] for x in old]
            ratio = statistics.median(a) / statistics.median(b)
            print(
                f"| {label} | {statistics.median(a) * 1e6:.2f} ({min(a) * 1e6:.2f}-{max(a) * 1e6:.2f}) | "
                f"{statistics.median(b) * 1e6:.2f} ({min(b) * 1e6:.2f}-{max(b) * 1e6:.2f}) | {ratio:.2f} |"
            )
            result["previous"][label] = {"circuit_seconds": a, "hand_written_seconds": b, "ratio_of_medians": ratio}

    sizes = scaling([2, 5, 10, 20], max(200, n // 4), args.repeat)
    print("\n| cylinders | µs per doStep 1 ms | µs per cylinder |\n|---|---|---|")
    for row in sizes:
        print(
            f"| {row['cylinders']} | {row['seconds_per_doStep'] * 1e6:.1f} | {row['seconds_per_cylinder'] * 1e6:.2f} |"
        )
    result["scaling"] = sizes
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=2))
    print(f"\nwritten {args.out}")


if __name__ == "__main__":
    main()
