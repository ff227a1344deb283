"""The speed benchmark of the crane co-simulation, side by side with Exudyn.

One command, everything in this process back to back (the whole-process runs as child
processes), each case repeated, medians with min–max:

1. In-process solve of the jib crane, 10 s at a 1 ms macro step, the default valve step
   (10 V on the lift valve at 1 s): the co-simulation with the compiled loop and with
   the Python reference loop, our FMU with a constant-bulk-modulus oil (oil.model = 0,
   the kind of oil Exudyn's actuator models), the monolithic RK4, and the same crane
   in Exudyn (scripts/exudyn_crane.py: its bodies, joints and cylinder pins from
   models/jib_crane.toml, two HydraulicActuatorSimple, generalized-α at 1 ms).
2. The split of our compiled macro step: the FMU's exchange and doStep, and the
   mechanics' RK4 step, clocked inside the compiled loop (CoSimulation.run(timing=True));
   the master's share is the rest of that run's wall time.
3. Whole-process times: `cosim run --no-plots` (with each results format: csv, mat, and
   parquet where pyarrow is installed), `cosim run` (with its plots) and
   `python scripts/exudyn_crane.py`, per macro step and as a ratio to Exudyn's process;
   in process, the compiled-loop run with its results file written, per format, and with
   the CSV formatted by Python's %-format as the writer did before (the record's share).
   Each ratio to Exudyn is also taken per round (every round runs each case once, back to
   back), with its median and spread over the rounds: the two at the same state of the machine.
4. Accuracy, so speed is compared at stated accuracy: each of our runs against the
   monolithic solve_ivp Radau reference of the same equations (rtol 1e-9; the
   constant-β run against a constant-β reference), on the 2 s window of
   `cosim compare-coupling` (the valve step at 1 s, the whole response): the max
   pressure error in bar and the max joint-angle error. Exudyn's hydraulics differ in
   detail, so its difference to our constant-β run is a model difference, reported
   as such, not an error.

5. The excavator (models/excavator.toml: four actuators, two singular-perturbation nodes,
   a counterbalance valve), 1 s of every drive moving at a 1 ms macro step in the compiled
   loop, its hydraulics FMU stepping with explicit RK4 (solver.method = rk4, the sub-steps
   the stiffness bound asks for) and with the linearly implicit RODAS3 (solver.method =
   rosenbrock, the circuit file's choice, at its tolerances and others): µs per macro step, each with its max pressure and
   joint-angle error against the monolithic Radau reference of the same window, and the
   ratio to Exudyn's crane solve per step (the peer of part 1; two actuators, not four).

Writes JSON (default scripts/results/bench.json, with the machine record) and a
Markdown table (stdout and scripts/results/bench.md); the benchmarks page of the
documentation (docs/benchmarks.md) is generated from the JSON. The machine is shared on CI and laptops: read the medians, compare the
ratios within one run, never across runs.

    python scripts/bench.py                 # everything, 5 repeats
    python scripts/bench.py --repeat 3 --no-exudyn
    python scripts/bench.py --only-excavator   # part 5 alone (JSON bench_excavator.json)
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from bench_common import RESULTS, ROOT, machine  # noqa: E402  (this folder)

DURATION, H = 10.0, 1e-3
CONSTANT_BETA = {"oil.model": 0}  # constant oil.bulkModulus: the oil of Exudyn's actuator
ACCURACY_WINDOW = 2.0  # s, compare-coupling's window: the valve step at 1 s


def stats(values: list[float]) -> dict:
    return {"median": statistics.median(values), "min": min(values), "max": max(values), "n": len(values)}


def step_input():
    from cosim.machine.inputs import step_input

    return step_input("lift.u", 10.0, 1.0)


# --------------------------------------------------------------------------- 1. solves
def cosim_solve(loop: str, parameters=None, duration=DURATION):
    import cosim

    r = cosim.run_cosim(
        inputs=step_input(), duration=duration, macro_step=H, progress=False, parameters=parameters, loop=loop
    )
    return r.summary["wall_time_s"], r


def cosim_recorded(fmt: str, python_csv: bool = False, duration=DURATION):
    """The compiled-loop run with its results file written (``fmt``: csv, mat, parquet), as
    `cosim run --no-plots --format FMT` does; the wall time covers the loop and the writing.
    ``python_csv``: the CSV text formatted by Python's %-format (the writer before the
    compiled formatter): the record's share of the run."""
    import cosim
    from cosim.output import results

    saved = results._CSV_C
    if python_csv:
        results._CSV_C = False
    try:
        with tempfile.TemporaryDirectory() as tmp:
            r = cosim.run_cosim(
                inputs=step_input(),
                duration=duration,
                macro_step=H,
                progress=False,
                output_dir=Path(tmp) / "run",
                plots=False,
                formats=fmt,
            )
    finally:
        results._CSV_C = saved
    return r.summary["wall_time_s"], r


def monolithic_solve(duration=DURATION, step=H):
    from cosim.stepping.monolithic import run_monolithic

    r = run_monolithic(inputs=step_input(), duration=duration, step=step, method="rk4", plots=False, progress=False)
    return r.summary["wall_time_s"], r


def exudyn_solve(duration=DURATION, bulk_modulus=None):
    import exudyn_crane

    r = exudyn_crane.build_and_run(duration=duration, step=H, bulk_modulus=bulk_modulus, record=True)
    return r["solve_s"], r


# --------------------------------------------------------------------------- 2. the split
def split(repeat: int) -> dict:
    """The FMU's and the mechanics' share of the compiled macro step, clocked inside the
    compiled loop itself (CoSimulation.run(timing=True): around every FMI call and every
    mechanics step); the master's share is the rest of that run's wall time."""
    from cosim.api import as_commands, load_machine, resolve_fmu
    from cosim.fmi.slave import FmuSlave
    from cosim.stepping.master import CoSimulation

    model, binding, _ = load_machine(None)
    commands = as_commands(step_input(), binding)
    out = {"fmu_us": [], "mechanics_us": [], "master_us": [], "total_us": []}
    with FmuSlave(resolve_fmu(binding, None, None, None)) as slave:
        cs = CoSimulation(model, binding, slave)
        for i in range(repeat):
            if i:
                slave.reset()
            cs.start()
            r = cs.run(commands, DURATION, H, loop="compiled", timing=True)
            total, parts = r.summary["us_per_macro_step"], r.summary["split_us"]
            out["fmu_us"].append(parts["fmu"])
            out["mechanics_us"].append(parts["mechanics"])
            out["master_us"].append(total - parts["fmu"] - parts["mechanics"])
            out["total_us"].append(total)
    return {k: stats(v) for k, v in out.items()}


# --------------------------------------------------------------------------- 3. whole processes
def whole_process(cmd: list[str], repeat: int, cwd: Path) -> dict:
    walls = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)
        walls.append(time.perf_counter() - t0)
        if proc.returncode != 0:
            return {"error": (proc.stderr or proc.stdout).strip()[-400:]}
    return stats(walls)


# --------------------------------------------------------------------------- 4. accuracy
def accuracy() -> dict:
    """Max pressure (bar) and angle (deg) errors against the Radau reference on the 2 s window."""
    import cosim
    from cosim.api import load_machine
    from cosim.stepping.monolithic import run_monolithic

    _, binding, _ = load_machine(None)
    pressures = [p for a in binding.actuators for p in a.pressures]
    angles = ["lift_joint", "tilt_joint"]

    def errors(r, ref):
        # over the rows both have (a reference that stopped early bounds the window, said so)
        rows = np.nonzero(r.time <= ref.time[-1] + 1e-12)[0]
        idx = np.rint((r.time[rows] - ref.time[0]) / H).astype(int)
        ep = max(float(np.max(np.abs(r[p][rows] - ref[p][idx]))) for p in pressures)
        ea = max(float(np.max(np.abs(r[a][rows] - ref[a][idx]))) for a in angles)
        out = {"pressure_bar": ep / 1e5, "angle_deg": math.degrees(ea), "window_s": float(ref.time[-1])}
        if ref.error is not None:
            out["reference_stopped"] = str(ref.error)
        return out

    common = dict(inputs=step_input(), duration=ACCURACY_WINDOW, progress=False)
    ref = run_monolithic(method="reference", step=H, plots=False, **common)
    ref_beta = run_monolithic(method="reference", step=H, plots=False, hydraulics_values=CONSTANT_BETA, **common)
    out = {}
    for loop in ("compiled", "python"):
        out[f"cosim ({loop} loop)"] = errors(cosim.run_cosim(macro_step=H, loop=loop, **common), ref)
    out["cosim, constant-β oil"] = errors(cosim.run_cosim(macro_step=H, parameters=CONSTANT_BETA, **common), ref_beta)
    out["monolithic RK4"] = errors(run_monolithic(step=H, method="rk4", plots=False, **common), ref)
    return out


# --------------------------------------------------------------------------- 5. excavator
EXCAVATOR_WINDOW = 1.0  # s of every drive moving
EXCAVATOR_METHODS = {
    "RK4 (solver.method = rk4)": {"solver.method": 0},
    "RODAS3 (solver.method = rosenbrock), rtol = atol = 1e-4": {
        "solver.method": 1,
        "solver.rtol": 1e-4,
        "solver.atol": 1e-4,
    },
    "RODAS3, rtol = atol = 1e-6 (the circuit file's)": {"solver.method": 1, "solver.rtol": 1e-6, "solver.atol": 1e-6},
    "RODAS3, rtol = atol = 1e-8": {"solver.method": 1, "solver.rtol": 1e-8, "solver.atol": 1e-8},
}
# the whole machine as one system by the compiled RODAS3 (run_monolithic method "rosenbrock"): no
# coupling step; rows every 1 ms (one evaluation each) or every 10 ms (--record-every 10). 8e-4: the
# loosest of 1e-3, 8e-4, 5e-4 whose pressure and angle errors are both within the co-simulation's
EXCAVATOR_MONOLITHIC = {
    "monolithic RODAS3, rtol 1e-3, rows every 1 ms": (1e-3, 1),
    "monolithic RODAS3, rtol 8e-4, rows every 1 ms": (8e-4, 1),
    "monolithic RODAS3, rtol 1e-4, rows every 1 ms": (1e-4, 1),
    "monolithic RODAS3, rtol 1e-3, rows every 10 ms": (1e-3, 10),
    "monolithic RODAS3, rtol 8e-4, rows every 10 ms": (8e-4, 10),
}


def excavator_commands():
    from cosim.machine.inputs import Commands, Step

    return Commands(
        {
            "boom_valve.u": Step(10.0, 0.05),
            "arm_valve.u": Step(-6.0, 0.1),
            "bucket_valve.u": Step(8.0, 0.1),
            "slew_valve.u": Step(5.0, 0.05),
        }
    )


def excavator_errors(r, ref) -> dict:
    """Max pressure (bar) over the chambers and max joint-angle (deg) error against ref."""
    pressures = [c for c in ref.columns if c.endswith(".p") and c in r.columns and not c.startswith("supply")]
    joints = [c for c in ("slew_joint", "boom_joint", "arm_joint", "bucket_joint") if c in r.columns]
    ep = max(float(np.max(np.abs(r[p] - np.interp(r.time, ref.time, ref[p])))) for p in pressures)
    ea = max(float(np.max(np.abs(r[j] - np.interp(r.time, ref.time, ref[j])))) for j in joints)
    return {"pressure_bar": ep / 1e5, "angle_deg": math.degrees(ea), "window_s": EXCAVATOR_WINDOW}


def excavator(repeat: int) -> dict:
    """µs per 1 ms macro step of the excavator's co-simulation with each doStep method,
    medians of `repeat` interleaved runs, and each one's error against Radau."""
    import cosim
    from cosim.stepping.monolithic import run_monolithic
    from hydrocosim_models import model_path

    model = model_path("excavator")
    n = int(round(EXCAVATOR_WINDOW / H))

    def solve(parameters):
        return cosim.run_cosim(
            model,
            inputs=excavator_commands(),
            duration=EXCAVATOR_WINDOW,
            macro_step=H,
            progress=False,
            plots=False,
            parameters=parameters,
            loop="compiled",
        )

    walls: dict[str, list[float]] = {k: [] for k in EXCAVATOR_METHODS}
    runs = {k: solve(p) for k, p in EXCAVATOR_METHODS.items()}  # warm, and the rows for the errors
    for _ in range(repeat):
        for label, parameters in EXCAVATOR_METHODS.items():
            walls[label].append(solve(parameters).summary["wall_time_s"])
    ref = run_monolithic(
        model,
        inputs=excavator_commands(),
        duration=EXCAVATOR_WINDOW,
        step=H,
        method="reference",
        plots=False,
        progress=False,
    )
    out = {}
    for label in EXCAVATOR_METHODS:
        s = stats([1e6 * w / n for w in walls[label]])
        out[label] = {"us_per_step": s, "error": excavator_errors(runs[label], ref)}
    return {**out, **excavator_monolithic(model, ref, repeat, n)}


def excavator_monolithic(model, ref, repeat: int, n: int) -> dict:
    """µs per 1 ms of the excavator as one system by the compiled RODAS3, medians of `repeat`
    runs, with each one's error against the same Radau reference and its step counts."""
    from cosim.stepping.monolithic import run_monolithic

    def solve(rtol, every):
        return run_monolithic(
            model,
            inputs=excavator_commands(),
            duration=EXCAVATOR_WINDOW,
            step=H,
            method="rosenbrock",
            rtol=rtol,
            record_every=every,
            plots=False,
            progress=False,
        )

    out = {}
    for label, (rtol, every) in EXCAVATOR_MONOLITHIC.items():
        run = solve(rtol, every)  # warm, and the rows for the error
        walls = [solve(rtol, every).summary["wall_time_s"] for _ in range(repeat)]
        out[label] = {
            "us_per_step": stats([1e6 * w / n for w in walls]),
            "error": excavator_errors(run, ref),
            "rosenbrock_stats": run.summary["rosenbrock_stats"],
        }
    return out


def excavator_lines(exc: dict, exudyn_us: float | None) -> list[str]:
    lines = [
        "",
        f"Excavator (models/excavator.toml, four actuators), {EXCAVATOR_WINDOW:g} s of every drive moving at a "
        f"{H * 1e3:g} ms macro step, compiled loop; error against the monolithic Radau reference (rtol 1e-9) of the "
        "same window:",
        "",
        "| hydraulics doStep (co-simulation) or the monolithic integrator | µs / macro step (per 1 ms) | min – max "
        "| real time | ratio to Exudyn's crane step "
        "| max pressure error [bar] | max angle error [deg] |",
        "|---|---|---|---|---|---|---|",
    ]
    for label, e in exc.items():
        s, err = e["us_per_step"], e["error"]
        ratio = f"{s['median'] / exudyn_us:.2f}×" if exudyn_us else "–"
        lines.append(
            f"| {label} | {s['median']:.1f} | {s['min']:.1f} – {s['max']:.1f} | {1e3 * H / s['median'] * 1e3:.2f}× "
            f"| {ratio} | {err['pressure_bar']:.4f} | {err['angle_deg']:.2e} |"
        )
    rk4, *implicit = list(exc)
    for label in (k for k in implicit if k not in EXCAVATOR_MONOLITHIC):
        speedup = exc[rk4]["us_per_step"]["median"] / exc[label]["us_per_step"]["median"]
        lines += ["", f"{label} against RK4 on the excavator: **{speedup:.2f}×** faster per macro step."]
    for label in (k for k in exc if k in EXCAVATOR_MONOLITHIC):
        st = exc[label]["rosenbrock_stats"]
        lines += [
            "",
            f"{label}: {st['accepted_steps']} steps ({st['rejected_steps']} rejected), {st['jacobians']} Jacobians "
            f"and {st['evaluations']} evaluations in {EXCAVATOR_WINDOW:g} s.",
        ]
    return lines


def only_excavator(args) -> int:
    import importlib.util

    info = machine()
    exudyn_us = None
    if not args.no_exudyn and importlib.util.find_spec("exudyn") is not None:  # the peer, in this run
        exudyn_solve()  # warm
        exudyn_us = 1e6 * statistics.median(exudyn_solve()[0] for _ in range(args.repeat)) / round(DURATION / H)
    exc = excavator(args.repeat)
    table = "\n".join(excavator_lines(exc, exudyn_us)).strip()
    print(table)
    result = {
        "machine": info,
        "step_s": H,
        "repeat": args.repeat,
        "exudyn_crane_us_per_step": exudyn_us,
        "excavator": exc,
        "table": table,
    }
    path = Path(args.json).with_name("bench_excavator.json")
    path.write_text(json.dumps(result, indent=2, default=float) + "\n")
    print(f"\nwrote {path}", file=sys.stderr)
    return 0


# --------------------------------------------------------------------------- report
def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=5, help="repetitions of every case (default 5)")
    ap.add_argument("--no-exudyn", action="store_true", help="leave out the Exudyn peer")
    ap.add_argument(
        "--no-accuracy",
        action="store_true",
        help="leave out the accuracy against the Radau reference (its solve_ivp takes minutes on a loaded machine)",
    )
    ap.add_argument("--json", default=str(RESULTS / "bench.json"))
    ap.add_argument("--markdown", default=str(RESULTS / "bench.md"))
    ap.add_argument("--no-excavator", action="store_true", help="leave out the excavator (part 5)")
    ap.add_argument("--only-excavator", action="store_true", help="run part 5 alone")
    args = ap.parse_args(argv)
    if args.repeat < 1:
        print("bench: --repeat must be ≥ 1", file=sys.stderr)
        return 2
    if args.only_excavator:
        return only_excavator(args)
    import importlib.util

    exudyn = not args.no_exudyn
    if exudyn:
        if importlib.util.find_spec("exudyn") is None:
            print("bench: exudyn is not installed (pip install exudyn); running without it", file=sys.stderr)
            exudyn = False
    n = int(round(DURATION / H))
    info = machine()
    solves, runs = {}, {}
    cases = [
        ("cosim, compiled loop", lambda: cosim_solve("compiled")),
        ("cosim, Python loop", lambda: cosim_solve("python")),
        ("cosim, compiled loop, constant-β oil", lambda: cosim_solve("compiled", CONSTANT_BETA)),
        ("monolithic RK4 (h = 1 ms)", monolithic_solve),
    ]
    formats = ["csv", "mat"] + (["parquet"] if importlib.util.find_spec("pyarrow") is not None else [])
    for fmt in formats:
        cases.append((f"cosim, compiled loop, recorded: --format {fmt}", lambda fmt=fmt: cosim_recorded(fmt)))
    cases.append(
        ("cosim, compiled loop, recorded: CSV formatted in Python (before)", lambda: cosim_recorded("csv", True))
    )
    if exudyn:
        cases.append(("Exudyn (2 × HydraulicActuatorSimple, generalized-α)", exudyn_solve))
    for label, fn in cases:
        print(f"bench: warming {label}", file=sys.stderr, flush=True)
        fn()  # warm: compiled caches, imports, the FMU build
    for _ in range(args.repeat):  # interleaved: a slow phase of the machine hits every case alike
        for label, fn in cases:
            wall, r = fn()
            solves.setdefault(label, []).append(wall)
            runs[label] = r
    # each round runs every case once, back to back: a case's ratio to Exudyn within one round
    # compares the two at the same state of a shared machine (its spread is the run's noise)
    peer_label = next((k for k in solves if k.startswith("Exudyn")), None)
    round_ratios = (
        {
            label: stats([ours / peer for ours, peer in zip(walls, solves[peer_label])])
            for label, walls in solves.items()
            if label == "cosim, compiled loop" or "recorded" in label
        }
        if peer_label
        else {}
    )
    solves = {k: stats(v) for k, v in solves.items()}
    print("bench: the split of the compiled step", file=sys.stderr, flush=True)
    parts = split(args.repeat)

    # as an installed tool runs: with Python's bytecode cache (an environment that sets
    # PYTHONDONTWRITEBYTECODE compiles every module of the package again in each process)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    subprocess.run([sys.executable, "-m", "compileall", "-q", str(ROOT / "cosim"), str(ROOT / "fmu_build")], env=env)
    with tempfile.TemporaryDirectory() as tmp:
        procs = {
            "cosim run --no-plots": [
                sys.executable,
                "-m",
                "cosim",
                "run",
                "--no-plots",
                "--no-progress",
                "-o",
                str(Path(tmp) / "a"),
            ],
            **{
                f"cosim run --no-plots --format {fmt}": [
                    sys.executable,
                    "-m",
                    "cosim",
                    "run",
                    "--no-plots",
                    "--no-progress",
                    "--format",
                    fmt,
                    "-o",
                    str(Path(tmp) / fmt),
                ]
                for fmt in formats[1:]
            },
            "cosim run (with plots)": [
                sys.executable,
                "-m",
                "cosim",
                "run",
                "--no-progress",
                "-o",
                str(Path(tmp) / "b"),
            ],
        }
        if exudyn:
            procs["python scripts/exudyn_crane.py"] = [sys.executable, str(ROOT / "scripts" / "exudyn_crane.py")]
        whole = {}
        for label, cmd in procs.items():
            print(f"bench: whole process {label}", file=sys.stderr, flush=True)
            if label.startswith("cosim"):
                # each run needs a new output folder: the first one refuses a used folder
                walls = []
                for i in range(args.repeat):
                    out = Path(tmp) / f"{label.replace(' ', '_')}-{i}"
                    t0 = time.perf_counter()
                    proc = subprocess.run(cmd[:-1] + [str(out)], capture_output=True, text=True, env=env)
                    walls.append(time.perf_counter() - t0)
                    if proc.returncode != 0:
                        walls = None
                        whole[label] = {"error": proc.stderr.strip()[-400:]}
                        break
                if walls:
                    whole[label] = stats(walls)
            else:
                whole[label] = whole_process(cmd, args.repeat, ROOT)
    acc = {}
    if not args.no_accuracy:
        print("bench: accuracy against the Radau reference", file=sys.stderr, flush=True)
        acc = accuracy()
    exc = None if args.no_excavator else excavator(args.repeat)

    def row(label, s):
        return (
            f"| {label} | {s['median']:.3f} | {s['min']:.3f} – {s['max']:.3f} | "
            f"{1e6 * s['median'] / n:.2f} | {DURATION / s['median']:.0f}× |"
        )

    lines = [
        f"Jib crane, {DURATION:g} s at a {H * 1e3:g} ms step, 10 V lift-valve step at 1 s; "
        f"{args.repeat} repeats, medians (min – max). Machine: {info['cpu']}, {info['cores']} cores, "
        f"Python {info['python']}" + (f", Exudyn {info['exudyn']}" if "exudyn" in info else "") + ".",
        "",
        "| solve (in process) | wall [s] | min – max [s] | µs / step | real time |",
        "|---|---|---|---|---|",
    ]
    for label, s in solves.items():
        lines.append(row(label, s))
    exu = next((k for k in solves if k.startswith("Exudyn")), None)
    if exu:
        ratio = solves["cosim, compiled loop"]["median"] / solves[exu]["median"]
        lines += ["", f"Ratio of our compiled co-simulation to Exudyn's solve: **{ratio:.3f}×**."]
    lines += ["", "| compiled macro step, split (clocked inside the loop) | µs | min – max |", "|---|---|---|"]
    for key, label in (
        ("fmu_us", "FMU: fmi2SetReal (+ input derivatives) + fmi2DoStep + fmi2GetReal"),
        ("mechanics_us", "mechanics: one RK4 step of the kernel"),
        ("master_us", "master: the rest (force rule, rows, checks, CSV-free record)"),
        ("total_us", "total (this run, with the clock calls)"),
    ):
        p = parts[key]
        lines.append(f"| {label} | {p['median']:.2f} | {p['min']:.2f} – {p['max']:.2f} |")
    if exu:
        lines += [
            "",
            "| run in process: the loop, and the loop with its results file | µs / step | × Exudyn's solve "
            "| × Exudyn's, per round: median (min – max) |",
            "|---|---|---|---|",
        ]
        for label, s in solves.items():
            if label in round_ratios:
                r = round_ratios[label]
                lines.append(
                    f"| {label} | {1e6 * s['median'] / n:.2f} | {s['median'] / solves[exu]['median']:.3f}× "
                    f"| {r['median']:.3f}× ({r['min']:.3f} – {r['max']:.3f}) |"
                )
    peer = whole.get("python scripts/exudyn_crane.py", {}).get("median")
    lines += [
        "",
        "| whole process | wall [s] | min – max [s] | µs / step | × Exudyn's process |",
        "|---|---|---|---|---|",
    ]
    for label, s in whole.items():
        lines.append(
            f"| `{label}` | {s['median']:.3f} | {s['min']:.3f} – {s['max']:.3f} | {1e6 * s['median'] / n:.1f} | "
            + (f"{s['median'] / peer:.3f}× |" if peer else "– |")
            if "median" in s
            else f"| `{label}` | failed: {s['error'][:80]} | | | |"
        )
    lines += (
        [
            "",
            f"| accuracy against the Radau reference ({ACCURACY_WINDOW:g} s window) | max pressure error [bar] "
            "| max angle error [deg] |",
            "|---|---|---|",
        ]
        if acc
        else ["", "Accuracy against the Radau reference: not measured in this run (--no-accuracy)."]
    )
    notes = []
    for label, e in acc.items():
        mark = ""
        if "reference_stopped" in e:
            notes.append(f"¹ over 0 – {e['window_s']:.3g} s: the reference stopped there ({e['reference_stopped']}).")
            mark = " ¹"
        lines.append(f"| {label}{mark} | {e['pressure_bar']:.4f} | {e['angle_deg']:.2e} |")
    lines += [""] + notes if notes else []
    if exu:
        ours = runs["cosim, compiled loop, constant-β oil"]
        theirs = runs[exu]
        peak_ours = float(np.max(ours["lift.pA"]))
        lines += [
            "",
            f"Model difference to Exudyn (not an error): peak lift p_A {peak_ours / 1e5:.2f} bar (ours, "
            f"constant β) vs {theirs['peak_lift_pA'] / 1e5:.2f} bar (Exudyn); final lift angle "
            f"{math.degrees(float(ours['lift_joint'][-1])):.3f}° vs "
            f"{math.degrees(theirs['final']['lift_joint']):.3f}°. {theirs.get('models', '')}",
        ]
    if exc:
        lines += excavator_lines(exc, 1e6 * solves[exu]["median"] / n if exu else None)
    table = "\n".join(lines)
    print(table)
    result = {
        "machine": info,
        "duration_s": DURATION,
        "step_s": H,
        "repeat": args.repeat,
        "solves": solves,
        "ratios_per_round": round_ratios,
        "split_us": parts,
        "whole_process": whole,
        "accuracy": acc,
        "excavator": exc,
        "table": table,
    }
    for path, text in (
        (Path(args.json), json.dumps(result, indent=2, default=float) + "\n"),
        (Path(args.markdown), table + "\n"),
    ):
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    print(f"\nwrote {args.json} and {args.markdown}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
