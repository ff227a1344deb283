"""The interface Jacobian's read of D = dF/dv after a macro step: one directional-derivative call
per actuator against one call per run of actuators the ModelStructure dependencies keep apart
(cosim/fmi/feedthrough.py), on the excavator and jib hydraulics FMUs, FMI 2.0 and 3.0.

Both ways read the same numbers (checked bit for bit here at every step); the record is the
time of one read each way (median over repeats, of many reads each, in the same process,
interleaved; CPU time of this process, so the other jobs of a shared machine count less) and
their ratio.

    python scripts/bench_feedthrough.py        # writes scripts/results/bench_feedthrough.json
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from bench_common import RESULTS, machine

from cosim.fmi.slaves import make_slave
from fmu_build.build import build_fmu

CIRCUITS = {
    "excavator": (
        "excavator-hydraulics",
        ["boom", "arm", "bucket"],
        {"boom_valve.u": 5.0, "arm_valve.u": -3.0, "bucket_valve.u": 2.0},
    ),
    "jib": ("jib-hydraulics", ["lift", "tilt"], {"lift.u": 5.0, "tilt.u": -3.0}),
}
READS, REPEATS = 300, 9


def measure(fmu: Path, actuators: list[str], commands: dict[str, float]) -> dict:
    slaves = {}
    for batched in (False, True):
        s = make_slave(fmu, instance_name=f"bench{int(batched)}")
        inputs = [f"{a}.{q}" for a in actuators for q in ("x", "v")] + list(commands)
        s.bind(inputs=inputs, outputs=[f"{a}.F" for a in actuators])
        s.bind_feedthrough([f"{a}.F" for a in actuators], [f"{a}.v" for a in actuators], batched=batched)
        s.initialize(0.0)
        slaves[batched] = s
    calls = {b: len(s._args_ft) for b, s in slaves.items()}
    h = 1e-3
    for k in range(20):  # a state mid-motion, the same in both instances; D equal bit for bit at every step
        for s in slaves.values():
            for j, name in enumerate(s.input_names):
                s.inputs[j] = 0.1 + 0.01 * k * h if name.endswith(".x") else (0.01 if name.endswith(".v") else 0.0)
                s.inputs[j] = commands.get(name, s.inputs[j])
            s.set_inputs()
            s.do_step(k * h, h)
            s.get_feedthrough()
        assert np.array_equal(slaves[False].feedthrough, slaves[True].feedthrough), (fmu.name, k)
        assert np.all(slaves[False].feedthrough != 0.0)

    times: dict[bool, list[float]] = {False: [], True: []}
    for _ in range(REPEATS):  # interleaved against the other jobs of the machine
        for b, s in slaves.items():
            t0 = time.process_time()
            for _ in range(READS):
                s.get_feedthrough()
            times[b].append((time.process_time() - t0) / READS)
    per_pair, batched = (float(np.median(times[b])) for b in (False, True))
    for s in slaves.values():
        s.close()
    return {
        "actuators": len(actuators),
        "calls_per_pair": calls[False],
        "calls_batched": calls[True],
        "per_pair_us": per_pair * 1e6,
        "batched_us": batched * 1e6,
        "ratio": per_pair / batched,
    }


def main() -> int:
    rows = {}
    with tempfile.TemporaryDirectory() as tmp:
        for key, (model, actuators, commands) in CIRCUITS.items():
            for version in (2, 3):
                fmu = build_fmu(model, Path(tmp) / f"{key}{version}", fmi_version=version)
                rows[f"{key} FMI {version}.0"] = measure(fmu, actuators, commands)
    table = [
        "| FMU | actuators | calls (per pair / batched) | per pair [us CPU] | batched [us CPU] | ratio |",
        "|---|---|---|---|---|---|",
    ] + [
        f"| {k} | {r['actuators']} | {r['calls_per_pair']} / {r['calls_batched']} | {r['per_pair_us']:.2f} | "
        f"{r['batched_us']:.2f} | {r['ratio']:.2f} |"
        for k, r in rows.items()
    ]
    record = {"machine": machine(), "when": time.strftime("%Y-%m-%d"), "table": "\n".join(table), "fmus": rows}
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "bench_feedthrough.json").write_text(json.dumps(record, indent=1) + "\n")
    print("\n".join(table))
    return 0


if __name__ == "__main__":
    sys.exit(main())
