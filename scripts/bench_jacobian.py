"""Cost of one full analytic Jacobian of a circuit against one derivative evaluation.

For each circuit (the jib, the excavator, tests/circuits/jacobian_all.toml with every
component type) at a state of motion (valves open, rods moving): the time of one
model_derivatives call and of one circuit_jacobian_matrix call for the full
d(derivatives, outputs)/d(states, inputs), both straight through the cffi binding (one
foreign call each, the same ~0.2 us call overhead on both), and their ratio. For
scale: a central-difference Jacobian costs 2 n_known derivative evaluations, a
forward one n_known + 1. Then the same Jacobian without the algebraic slots' rates (the
singular-perturbation roots' rates need second derivatives, one pass per known) by both
ways: circuit_jacobian_matrix (one pass over the circuit per known) and
circuit_jacobian_assembled (one pass per block of 16 knowns, the monolithic Rosenbrock's).

Best of repeated batches, the two timings interleaved (a shared machine: compare the ratios
within one run).
Prints a Markdown table, writes JSON (default scripts/results/bench_jacobian.json).

    python scripts/bench_jacobian.py [--out FILE] [--repeat N] [--number N]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from bench_common import RESULTS, ROOT, machine  # this folder

from cosim.machine.hydraulics import CompiledModel

CIRCUITS = {
    "jib": (ROOT / "models" / "jib_hydraulics.toml", {"lift.u": 10.0, "lift.v": 0.02, "tilt.u": -6.0, "tilt.v": -0.01}),
    "excavator": (
        ROOT / "models" / "excavator_hydraulics.toml",
        {
            "boom_valve.u": 8.0,
            "boom.v": 0.03,
            "arm_valve.u": -5.0,
            "arm.v": -0.02,
            "bucket_valve.u": 4.0,
            "bucket.v": 0.02,
            "slew_valve.u": 3.0,
            "slew.speed": 0.2,
        },
    ),
    "every component": (
        ROOT / "tests" / "circuits" / "jacobian_all.toml",
        {"v1.u": 6.0, "cyl.v": 0.05, "v2.u": -4.0, "mot.speed": 5.0, "v3.u": 2.0},
    ),
}


def best_per_call(fns, number: int, repeat: int) -> list[float]:
    """For each function, the best over `repeat` rounds of the mean CPU time of `number`
    calls [s] (this thread's: time the other jobs of a shared machine hold the core is not
    counted); the functions take turns in every round, so a busy spell hits them alike."""
    best = [float("inf")] * len(fns)
    for _ in range(repeat):
        for i, fn in enumerate(fns):
            t0 = time.thread_time()
            for _ in range(number):
                fn()
            best[i] = min(best[i], (time.thread_time() - t0) / number)
    return best


def bench(path: Path, inputs: dict, number: int, repeat: int) -> dict:
    m = CompiledModel(path)
    m.initialize()
    m.set_many(inputs)
    m.do_step(0.0, 0.05)  # a state of motion: pressures built up, spools moved
    lib, ffi = m.lib, m.ffi
    msg = ffi.new("char[256]")
    unknowns, knowns = m.default_jacobian_names()
    J = np.empty((len(unknowns), len(knowns)))
    m.jacobian(unknowns, knowns, out=J)  # refs cached, checks passed
    u_refs, k_refs, nu, nk = m._jacobian_refs(unknowns, knowns)
    out = ffi.from_buffer("double[]", J)
    model = m._m

    slots = {d.name for s, d in m.table.states if s.name.endswith(".p") and m.get(s.name[:-2] + ".method") > 0.5}
    rates = [u for u in unknowns if u not in slots]  # every rate but the algebraic slots', the outputs
    J2 = np.empty((len(rates), len(knowns)))
    m.jacobian(rates, knowns, out=J2)
    r_refs, _, nr, _ = m._jacobian_refs(rates, knowns)
    out2 = ffi.from_buffer("double[]", J2)

    def derivatives():
        lib.model_derivatives(model, 0.0, msg, 256)

    def jacobian():
        lib.circuit_jacobian_matrix(model, u_refs, nu, k_refs, nk, out)

    def per_known():
        lib.circuit_jacobian_matrix(model, r_refs, nr, k_refs, nk, out2)

    def assembled():
        lib.circuit_jacobian_assembled(model, r_refs, nr, k_refs, nk, out2)

    t_der, t_jac, t_per, t_asm = best_per_call([derivatives, jacobian, per_known, assembled], number, repeat)
    return {
        "states": len(m.state_names),
        "inputs": len(m.input_names),
        "unknowns": nu,
        "knowns": nk,
        "nonzeros": int(np.count_nonzero(J)),
        "derivatives_us": t_der * 1e6,
        "jacobian_us": t_jac * 1e6,
        "ratio": t_jac / t_der,
        "central_difference_ratio": 2 * nk,
        "without_slots_unknowns": nr,
        "per_known_us": t_per * 1e6,
        "assembled_us": t_asm * 1e6,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=RESULTS / "bench_jacobian.json")
    parser.add_argument("--repeat", type=int, default=20)
    parser.add_argument("--number", type=int, default=500)
    args = parser.parse_args()
    rows = {name: bench(path, inputs, args.number, args.repeat) for name, (path, inputs) in CIRCUITS.items()}
    head = (
        "| circuit | states + inputs | unknowns | nonzeros | derivatives [us] | full Jacobian [us] | ratio "
        "| central differences (ratio) | without the slots' rates: unknowns | one pass per known [us] "
        "| assembled in blocks [us] |"
    )
    lines = [head, "|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, r in rows.items():
        lines.append(
            f"| {name} | {r['states']} + {r['inputs']} | {r['unknowns']} | {r['nonzeros']} "
            f"| {r['derivatives_us']:.2f} | {r['jacobian_us']:.2f} | {r['ratio']:.1f} "
            f"| {r['central_difference_ratio']} | {r['without_slots_unknowns']} | {r['per_known_us']:.2f} "
            f"| {r['assembled_us']:.2f} |"
        )
    print("\n".join(lines))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    record = {"machine": machine(("numpy", "cffi")), "table": "\n".join(lines), "circuits": rows}
    args.out.write_text(json.dumps(record, indent=2) + "\n")


if __name__ == "__main__":
    main()
