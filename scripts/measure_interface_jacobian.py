"""The interface Jacobian (cosim/stepping/schemes.py; docs/theory.md, "The interface Jacobian")
measured on the shipped machines, with the option off and on:

* at rest: the largest stroke rate of each excavator actuator over the last half of 2 s at
  the default 1 ms macro step (the chatter of the explicit friction damper);
* accuracy: the largest pressure and joint-angle error against the monolithic solve_ivp
  Radau reference (the same C equations, rtol 1e-10) on the crane (0.4 s, lift valve step)
  and the excavator (0.4 s, every valve stepped), per scheme and macro step;
* cost: the FMU's and the mechanics' µs per macro step (the compiled loop's split), at rest.

Writes scripts/results/interface_jacobian.json:
    .venv/bin/python scripts/measure_interface_jacobian.py [OUTPUT.json]
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
OUTPUT = ROOT / "scripts" / "results" / "interface_jacobian.json"
GRID = 2.5e-4  # reference rows; every macro step below is a multiple of it
DURATION = 0.4
STEPS = (2e-3, 1e-3, 5e-4, 2.5e-4)
SCHEMES = (
    "gauss-seidel/extrapolate",
    "gauss-seidel/hold",
    "jacobi/hold",
    "jacobi/extrapolate",
    "gauss-seidel/extrapolate+1",
)


def machines():
    from cosim.machine.inputs import Commands, Step, step_input

    return {
        "jib_crane": (
            step_input("lift.u", 10.0, 0.05),
            ("lift.pA", "lift.pB", "tilt.pA", "tilt.pB"),
            ("lift_joint", "tilt_joint"),
        ),
        "excavator": (
            Commands(
                {
                    "boom_valve.u": Step(10.0, 0.05),
                    "arm_valve.u": Step(-6.0, 0.1),
                    "bucket_valve.u": Step(8.0, 0.1),
                    "slew_valve.u": Step(5.0, 0.05),
                }
            ),
            ("boom_A.p", "boom_B.p", "arm_A.p", "arm_B.p", "bucket_A.p", "bucket_B.p", "slew_A.p", "slew_B.p"),
            ("slew_joint", "boom_joint", "arm_joint", "bucket_joint"),
        ),
    }


def errors(result, reference, pressures, angles) -> tuple[float, float]:
    idx = np.rint(result.time / GRID).astype(int)
    ep = max(float(np.max(np.abs(result[p] - reference[p][idx]))) for p in pressures)
    ea = max(float(np.max(np.abs(result[a] - reference[a][idx]))) for a in angles)
    return ep, ea


def accuracy(name: str, inputs, pressures, angles) -> list[dict]:
    from cosim.api import run_cosim
    from cosim.stepping.monolithic import run_monolithic
    from hydrocosim_models import model_path

    model = model_path(name)
    ref = run_monolithic(
        model, method="reference", step=GRID, duration=DURATION, inputs=inputs, plots=False, progress=False, rtol=1e-10
    )
    rows = []
    for scheme in SCHEMES:
        for jacobian in (False, True):
            for H in STEPS:
                r = run_cosim(
                    model,
                    macro_step=H,
                    duration=DURATION,
                    inputs=inputs,
                    scheme=scheme,
                    interface_jacobian=jacobian,
                    plots=False,
                    progress=False,
                    log=lambda m: None,
                )
                ep, ea = errors(r, ref, pressures, angles) if r.error is None else (float("nan"), float("nan"))
                rows.append(
                    {
                        "machine": name,
                        "scheme": scheme,
                        "interface_jacobian": jacobian,
                        "macro_step_s": H,
                        "pressure_error_Pa": ep,
                        "angle_error_rad": ea,
                        "diverged": r.error is not None,
                    }
                )
                print(f"{name} {scheme} jac={jacobian} H={H:g}: {ep:.4g} Pa, {ea:.3g} rad", file=sys.stderr)
    return rows


def at_rest() -> list[dict]:
    from cosim.api import as_commands, load_machine, resolve_fmu
    from cosim.fmi.slave import FmuSlave
    from cosim.machine.inputs import Commands
    from cosim.stepping.master import CoSimulation, Scheme
    from hydrocosim_models import model_path

    model, binding, _ = load_machine(model_path("excavator"))
    fmu = resolve_fmu(binding, None, None, None)
    rows = []
    for jacobian in (False, True):
        with FmuSlave(fmu) as slave:
            cs = CoSimulation(model, binding, slave, log=lambda m: None)
            cs.start()
            t = time.perf_counter()
            r = cs.run(as_commands(Commands({}), binding), 2.0, 1e-3, Scheme(interface_jacobian=jacobian), timing=True)
            wall = time.perf_counter() - t
            half = r.data.shape[0] // 2
            rates = {a.actuator: float(np.max(np.abs(r[f"{a.actuator}.strokeRate"][half:]))) for a in binding.actuators}
            rows.append(
                {
                    "interface_jacobian": jacobian,
                    "max_stroke_rate_m_per_s": rates,
                    "split_us": r.summary["split_us"],
                    "wall_s": wall,
                }
            )
            print(f"at rest jac={jacobian}: {rates} {r.summary['split_us']}", file=sys.stderr)
    return rows


def main(argv: list[str]) -> int:
    output = Path(argv[0]) if argv else OUTPUT
    record = {"at_rest_excavator_1ms_2s": at_rest(), "accuracy": []}
    for name, (inputs, pressures, angles) in machines().items():
        record["accuracy"] += accuracy(name, inputs, pressures, angles)
    output.parent.mkdir(parents=True, exist_ok=True)
    output.write_text(json.dumps(record, indent=1) + "\n")
    print(f"wrote {output}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
