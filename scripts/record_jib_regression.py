"""Record the jib-hydraulics FMU's doStep stream for the regression test.

Runs two crane co-simulations (the default `cosim run`: the lift valve stepped to
10 V at 1 s; and a lift/tilt reversal: both valves +10 V, then -10 V, then +5 V)
and records, for every fmi2DoStep the master makes, the inputs and input
derivatives it sent and every Real output and local variable after the step, plus
the parameters set before initialization. tests/test_circuit_jib_regression.py
replays these inputs into the FMU built from the circuit file and compares.

This file was run once on the hand-written jib circuit (hydraulics_c/jib_*.c, at
commit b74240e,
removed after): tests/data/jib_regression.npz is therefore a regression record
of the previous implementation, not an independent reference.

    python scripts/record_jib_regression.py [OUT.npz]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from cosim.api import run_cosim
from cosim.fmi.slave import FmuSlave
from cosim.machine.inputs import Commands, Table


def record(inputs, duration: float):
    log = {"params": {}, "steps": []}
    orig_set_parameters, orig_do_step = FmuSlave.set_parameters, FmuSlave.do_step

    def set_parameters(self, values):
        log["params"].update({k: float(v) for k, v in values.items()})
        return orig_set_parameters(self, values)

    def do_step(self, t, h):
        if "names" not in log:
            md = self.model_description
            log["names"] = [
                v.name for v in md.modelVariables if v.type == "Real" and v.causality in ("output", "local")
            ]
            log["vrs"] = [self.variable(n).valueReference for n in log["names"]]
            log["inputs"] = list(self.input_names)
            log["derivatives"] = list(getattr(self, "input_derivative_names", []))
        der = np.array(self.input_derivatives, dtype=float) if log["derivatives"] else np.zeros(0)
        sent = (t, h, np.array(self.inputs, dtype=float), der)
        orig_do_step(self, t, h)
        log["steps"].append((*sent, np.array(self.fmu.getReal(log["vrs"]))))

    FmuSlave.set_parameters, FmuSlave.do_step = set_parameters, do_step
    try:
        run_cosim(inputs=inputs, duration=duration, plots=False, progress=False)
    finally:
        FmuSlave.set_parameters, FmuSlave.do_step = orig_set_parameters, orig_do_step
    return log


OUTPUT_EVERY = 10  # outputs kept after every 10th step: a 1 ms run compared every 10 ms


def pack(prefix: str, log: dict) -> dict:
    steps = log["steps"]
    return {
        f"{prefix}_param_names": np.array(list(log["params"])),
        f"{prefix}_param_values": np.array(list(log["params"].values())),
        f"{prefix}_input_names": np.array(log["inputs"]),
        f"{prefix}_derivative_names": np.array(log["derivatives"]),
        f"{prefix}_output_names": np.array(log["names"]),
        f"{prefix}_t": np.array([s[0] for s in steps]),
        f"{prefix}_h": np.array([s[1] for s in steps]),
        f"{prefix}_inputs": np.array([s[2] for s in steps]),
        f"{prefix}_derivatives": np.array([s[3] for s in steps]),
        # every OUTPUT_EVERY-th step's outputs (the inputs of every step are kept, to replay)
        f"{prefix}_outputs": np.array([s[4] for s in steps[OUTPUT_EVERY - 1 :: OUTPUT_EVERY]]),
        f"{prefix}_output_every": np.array(OUTPUT_EVERY),
    }


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    out = Path(argv[0]) if argv else Path(__file__).resolve().parents[1] / "tests" / "data" / "jib_regression.npz"
    reversal = Commands(
        {
            "lift.u": Table(
                tuple([0.0, 0.5, 0.5001, 2.0, 2.0001, 3.5, 3.5001, 5.0]),
                tuple([0.0, 0.0, 10.0, 10.0, -10.0, -10.0, 5.0, 5.0]),
            ),
            "tilt.u": Table(tuple([0.0, 1.0, 1.0001, 2.5, 2.5001, 5.0]), tuple([0.0, 0.0, -10.0, -10.0, 10.0, 10.0])),
        }
    )
    data = {**pack("default", record(None, 10.0)), **pack("reversal", record(reversal, 5.0))}
    np.savez_compressed(out, **data)
    print(f"{out}: {out.stat().st_size} bytes, {len(data['default_t'])} + {len(data['reversal_t'])} steps")
    return 0


if __name__ == "__main__":
    sys.exit(main())
