"""Benchmark of the co-simulation master on the jib crane.

Speed: µs per 1 ms macro step and real-time factor of a 10 s crane run (no file
output), against peers run in this same script on the same FMU:
  * fmpy.simulate_fmu stepping the hydraulics FMU alone at the same step (no
    mechanics at all);
  * a naive master: the same loop through fmpy's FMU2Slave.setReal/getReal with
    Python lists (fmpy's convenience methods);
the parts of our macro step measured alone (FMU exchange + doStep at rest, one
RK4 step of the mechanics), and the master's own overhead: the same loop on a
one-boom machine with a trivial FMU (tests/models_cosim/, an air spring).

Accuracy is not measured here: `cosim compare-coupling` measures every scheme
against the monolithic Radau reference (an independent formulation of the same
machine); docs/cosim.md has its table.

Prints Markdown tables and writes JSON (default scripts/results/bench_cosim.json).
Medians of --repeat repetitions.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

import numpy as np
from bench_common import RESULTS, machine, median_time  # noqa: E402  (this folder)


def bench_speed(fmu: Path, repeat: int, duration: float = 10.0, H: float = 1e-3) -> dict:
    import cosim
    from cosim.fmi.slave import FmuSlave
    from cosim.machine.inputs import step_input
    from cosim.multibody import Simulator, load_model
    from hydrocosim_models import model_path

    n = int(round(duration / H))
    rows = {}
    inputs = step_input("lift.u", 10.0, 1.0)

    walls = []
    for _ in range(repeat):
        r = cosim.run_cosim(fmu=fmu, inputs=inputs, duration=duration, macro_step=H, progress=False)
        walls.append(r.summary["wall_time_s"])
    w = statistics.median(walls)
    rows["hydrocosim master (default scheme, in memory)"] = w

    walls = []
    for _ in range(repeat):
        r = cosim.run_cosim(
            fmu=fmu, inputs=inputs, duration=duration, macro_step=H, progress=False, scheme="jacobi/hold"
        )
        walls.append(r.summary["wall_time_s"])
    rows["hydrocosim master (jacobi/hold)"] = statistics.median(walls)

    # the parts alone
    model = load_model(model_path("jib_crane"))
    sim = Simulator(model)
    s = FmuSlave(fmu)
    s.bind(
        ["lift.x", "tilt.x", "lift.v", "tilt.v", "lift.u", "tilt.u"],
        ["lift.F", "tilt.F", "lift.pA", "lift.pB", "tilt.pA", "tilt.pB", "lift.spool", "tilt.spool", "supply.p"],
    )
    L, _ = sim.actuator_lengths_rates()
    s.inputs[:2] = L - np.array([a.closed_length for a in model.actuators])
    s.initialize(0.0)

    def fmu_loop():
        s.fmu.reset()
        s.initialize(0.0)
        for k in range(n):
            s.set_inputs()
            s.do_step(k * H, H)
            s.get_outputs()

    rows["part: FMU set + doStep + get (preallocated)"] = median_time(fmu_loop, repeat)

    def naive_loop():
        s.fmu.reset()
        s.initialize(0.0)
        vin = [v.valueReference for v in (s.variable(nm) for nm in s.input_names)]
        vout = [v.valueReference for v in (s.variable(nm) for nm in s.output_names)]
        forces = sim.actuator_forces
        for k in range(n):
            L, Ld = sim.actuator_lengths_rates()
            s.fmu.setReal(vin, [L[0] - 0.78, L[1] - 0.75, Ld[0], Ld[1], 0.0, 0.0])
            s.fmu.doStep(k * H, H)
            out = s.fmu.getReal(vout)
            forces[0], forces[1] = out[0], out[1]
            sim.step_rk4(H)

    sim.set_state(model.initial_z)
    sim.actuator_forces[:] = sim.static_actuator_forces(model.initial_z)
    rows["peer: naive master (fmpy setReal/getReal lists + same RK4)"] = median_time(naive_loop, repeat)

    def rk4_loop():
        sim.set_state(model.initial_z)
        sim.actuator_forces[:] = sim.static_actuator_forces(model.initial_z)
        for _ in range(n):
            sim.step_rk4(H)

    rows["part: mechanics RK4 step"] = median_time(rk4_loop, repeat)

    # the master's own cost: the same loop on a boom with a trivial FMU (an air spring: a doStep costs next to nothing)
    from cosim.fmi.fmu_cache import ensure_fmu

    root = Path(__file__).resolve().parent.parent / "tests" / "models_cosim"
    air = ensure_fmu(root / "air_spring" / "air_spring.toml")
    for scheme in ("gauss-seidel/extrapolate", "jacobi/hold"):
        walls = []
        for _ in range(repeat):
            r = cosim.run_cosim(
                root / "boom_air_spring.toml", fmu=air, duration=duration, macro_step=H, scheme=scheme, progress=False
            )
            walls.append(r.summary["wall_time_s"])
        rows[f"master overhead: 1-DOF boom + trivial FMU ({scheme})"] = statistics.median(walls)
    s.close()

    from fmpy import simulate_fmu

    def fmpy_peer():
        simulate_fmu(
            str(fmu),
            stop_time=duration,
            step_size=H,
            output_interval=H,
            fmi_type="CoSimulation",
            validate=False,
            output=["lift.pA"],
        )

    rows["peer: fmpy simulate_fmu, FMU alone (no mechanics)"] = median_time(fmpy_peer, repeat)
    return {
        name: {"wall_s": w, "us_per_macro_step": 1e6 * w / n, "real_time_factor": duration / w}
        for name, w in rows.items()
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fmu", help="jib hydraulics FMU (default: build/cached oil-1.9)")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--json", default=str(RESULTS / "bench_cosim.json"))
    args = ap.parse_args(argv)
    from cosim.api import load_machine, resolve_fmu

    _, binding, _ = load_machine(None)
    fmu = Path(args.fmu) if args.fmu else resolve_fmu(binding, None, "oil-1.9")
    info = machine()
    print(
        f"machine: {info['cpu']}, {info['cores']} cores; Python {info['python']}, numpy {info['numpy']}, "
        f"fmpy {info['fmpy']}\n"
    )
    speed = bench_speed(fmu, args.repeat)
    base = speed["hydrocosim master (default scheme, in memory)"]["wall_s"]
    print("| 10 s of jib crane at H = 1 ms | wall [s] | µs / macro step | real-time factor | ratio to ours |")
    print("|---|---|---|---|---|")
    for name, r in speed.items():
        print(
            f"| {name} | {r['wall_s']:.3f} | {r['us_per_macro_step']:.1f} | {r['real_time_factor']:.0f}× | "
            f"{r['wall_s'] / base:.2f} |"
        )
    result = {"machine": info, "speed": speed}
    path = Path(args.json)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(result, indent=2) + "\n")
    print(f"\nwrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
