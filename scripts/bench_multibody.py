#!/usr/bin/env python3
"""Speed of the multibody engine: the crane step, N-link chains, and Exudyn.

    python scripts/bench_multibody.py [--quick] [--json scripts/results/bench_multibody.json]

Measures (medians of several repetitions, one process, back to back):
- one RK4 step (four evaluations, projections included) of the jib crane called
  from Python, one trapezoidal step, one acceleration evaluation;
- the cost of one evaluation on planar N-link chains, N = 3, 10, 30, 100;
- Exudyn's ObjectKinematicTree (C++ core) on the same 3-link chain with its
  RK4 (RK44), 1 ms, 10 s, if `exudyn` is importable — the same model, checked
  to give the same final state — and the ratio of wall times.
Prints a Markdown table and writes JSON.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from bench_common import RESULTS, machine, median_time  # noqa: E402  (this folder)

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from cosim.multibody import Simulator, load_model  # noqa: E402
from hydrocosim_models import model_path  # noqa: E402

LINK_LENGTH, LINK_MASS, LINK_WIDTH = 0.5, 2.0, 0.05
GRAVITY = 9.81


def link_inertia():
    """Slender link along x, square section: about x m w^2/6, about y, z m l^2/12 + m w^2/12."""
    transverse = LINK_MASS * LINK_LENGTH**2 / 12 + LINK_MASS * LINK_WIDTH**2 / 12
    return [LINK_MASS * LINK_WIDTH**2 / 6, transverse, transverse]


def chain_model_file(n: int, folder: Path) -> Path:
    """A planar chain of n links along +x, revolute z joints, gravity -y."""
    Jx, Jy, Jz = link_inertia()
    lines = ["[model]", f'name = "chain{n}"', f"gravity = [0.0, {-GRAVITY}, 0.0]", ""]
    for k in range(n):
        lines += [
            "[[bodies]]",
            f'name = "link{k}"',
            f"mass = {LINK_MASS}",
            f"com = [{(k + 0.5) * LINK_LENGTH}, 0.0, 0.0]",
            f"inertia = [{Jx}, {Jy}, {Jz}, 0.0, 0.0, 0.0]",
            "",
            "[[joints]]",
            f'name = "joint{k}"',
            'type = "revolute"',
            f'parent = "{"ground" if k == 0 else f"link{k - 1}"}"',
            f'child = "link{k}"',
            f"point = [{k * LINK_LENGTH}, 0.0, 0.0]",
            "axis = [0.0, 0.0, 1.0]",
            "",
        ]
    path = folder / f"chain{n}.toml"
    path.write_text("\n".join(lines))
    return path


def simulate_ours(sim: Simulator, z0, steps: int, h: float):
    sim.set_state(z0)
    step = sim.step_rk4
    for _ in range(steps):
        step(h)
    return sim.z.copy()


def exudyn_chain(n: int, z0, t_end: float, h: float):
    """The same chain as Exudyn's KinematicTree with RK44; returns (wall of SolveDynamics, final z) or None."""
    try:
        import exudyn as exu
        from exudyn.itemInterface import NodeGenericODE2, ObjectKinematicTree
    except ImportError:
        return None
    SC = exu.SystemContainer()
    mbs = SC.AddSystem()
    Jx, Jy, Jz = link_inertia()
    transforms, offsets, coms, inertias = exu.Matrix3DList(), exu.Vector3DList(), exu.Vector3DList(), exu.Matrix3DList()
    for k in range(n):
        transforms.Append(np.eye(3))
        offsets.Append([0.0 if k == 0 else LINK_LENGTH, 0.0, 0.0])
        coms.Append([0.5 * LINK_LENGTH, 0.0, 0.0])
        inertias.Append(np.diag([Jx, Jy, Jz]))
    node = mbs.AddNode(
        NodeGenericODE2(
            referenceCoordinates=[0.0] * n,
            initialCoordinates=list(z0),
            initialCoordinates_t=[0.0] * n,
            numberOfODE2Coordinates=n,
        )
    )
    mbs.AddObject(
        ObjectKinematicTree(
            nodeNumber=node,
            jointTypes=[exu.JointType.RevoluteZ] * n,
            linkParents=list(range(-1, n - 1)),
            jointTransformations=transforms,
            jointOffsets=offsets,
            linkInertiasCOM=inertias,
            linkCOMs=coms,
            linkMasses=[LINK_MASS] * n,
            baseOffset=[0.0, 0.0, 0.0],
            gravity=[0.0, -GRAVITY, 0.0],
        )
    )
    mbs.Assemble()
    settings = exu.SimulationSettings()
    settings.timeIntegration.numberOfSteps = int(round(t_end / h))
    settings.timeIntegration.endTime = t_end
    settings.timeIntegration.verboseMode = 0
    settings.solution.file.write = False
    settings.solution.sensors.writePeriod = t_end
    settings.timeIntegration.explicit.computeEndOfStepAccelerations = False
    t0 = time.perf_counter()
    mbs.SolveDynamic(settings, solverType=exu.DynamicSolverType.RK44)
    wall = time.perf_counter() - t0
    z = np.array(mbs.systemData.GetODE2Coordinates())
    return wall, z, getattr(exu, "__version__", "?")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="fewer repetitions (a smoke run)")
    parser.add_argument("--json", default=str(RESULTS / "bench_multibody.json"))
    args = parser.parse_args(argv)
    repeats = 3 if args.quick else 7
    steps = 2000 if args.quick else 20000
    h = 1e-3
    results = {"machine": machine(), "crane": {}, "chains": [], "exudyn": None}

    # ---- the crane
    crane = load_model(model_path("jib_crane"))
    z_moving, zd_moving = np.array([0.05, -0.1]), np.array([0.2, -0.3])

    def step_us(sim, method, z, zd):
        """Median wall per step (µs) of `steps` steps of sim.<method> from (z, zd)."""

        def run():
            sim.set_state(z, zd)
            step = getattr(sim, method)
            for _ in range(steps):
                step(h)

        return median_time(run, repeats) / steps * 1e6

    paths = {}
    for path in ("articulated", "mass_matrix"):  # Simulator(crane) runs "articulated" (open tree)
        sim = Simulator(crane, forward_dynamics=path)
        sim.actuator_forces[:] = sim.static_actuator_forces(crane.initial_z)
        paths[path] = {
            "rk4_step_us": step_us(sim, "step_rk4", z_moving, zd_moving),
            "trapezoidal_step_us": step_us(sim, "step_trapezoidal", z_moving, zd_moving),
        }
    sim = Simulator(crane)

    def crane_acc():
        acc = sim.accelerations
        for _ in range(steps):
            acc(z_moving, zd_moving)

    acc_us = median_time(crane_acc, repeats) / steps * 1e6
    rk4_us, trap_us = paths[sim.forward_dynamics]["rk4_step_us"], paths[sim.forward_dynamics]["trapezoidal_step_us"]
    # a closed loop: the four-bar of the tests (penalty + AL + projections)
    four_bar = Simulator(load_model(ROOT / "tests" / "models_mbs" / "four_bar.toml"))
    z_fb = four_bar.solve_loop_closure([0.3, 0.0, 0.0], fixed=["crank_angle"])
    zd_fb = four_bar.consistent_velocities(z_fb, [20.0, 0.0, 0.0], fixed=["crank_angle"])
    results["four_bar"] = {
        "rk4_step_us": step_us(four_bar, "step_rk4", z_fb, zd_fb),
        "trapezoidal_step_us": step_us(four_bar, "step_trapezoidal", z_fb, zd_fb),
    }
    results["crane"] = {
        "default_path": sim.forward_dynamics,
        "rk4_step_us": rk4_us,
        "trapezoidal_step_us": trap_us,
        "accelerations_call_us": acc_us,
        "by_path": paths,
        "wall_per_simulated_s_rk4_1ms": rk4_us * 1e-6 * 1000,
        "target_rk4_step_us": 10.0,
    }

    # ---- chains
    with tempfile.TemporaryDirectory() as tmp:
        for n in (3, 10, 30, 100):
            model = load_model(chain_model_file(n, Path(tmp)))
            z0 = np.full(n, 0.3 / n)
            chain_steps = max(200, steps // max(1, n // 3))
            row = {"links": n, "auto_uses": Simulator(model).forward_dynamics}
            for method in ("mass_matrix", "articulated"):
                chain = Simulator(model, forward_dynamics=method)
                wall = median_time(lambda c=chain, z=z0, k=chain_steps: simulate_ours(c, z, k, h), repeats)
                step_us = wall / chain_steps * 1e6
                row[method] = {
                    "rk4_step_us": step_us,
                    "evaluation_us": step_us / 4,
                    "evaluation_us_per_link": step_us / 4 / n,
                }
            results["chains"].append(row)

        # ---- Exudyn on the 3-link chain: same model, RK4, 1 ms, 10 s
        n, t_end = 3, 10.0
        z0 = np.array([-np.pi / 2 + 0.2, -0.1, 0.1])  # swinging about hanging: not chaotic, final states comparable
        chain = Simulator(load_model(chain_model_file(n, Path(tmp))))
        ours = [None]

        def run_ours():
            ours[0] = simulate_ours(chain, z0, int(round(t_end / h)), h)

        ours_wall = median_time(run_ours, repeats)
        ex_runs = [exudyn_chain(n, z0, t_end, h) for _ in range(repeats)]
        if ex_runs[0] is None:
            results["exudyn"] = {
                "run": False,
                "reason": "exudyn not importable",
                "notes_figure_s": 0.19,
                "ours_wall_s": ours_wall,
            }
        else:
            ex_wall = statistics.median(r[0] for r in ex_runs)
            results["exudyn"] = {
                "run": True,
                "version": ex_runs[0][2],
                "links": n,
                "t_end_s": t_end,
                "h_s": h,
                "exudyn_wall_s": ex_wall,
                "ours_wall_s": ours_wall,
                "speedup": ex_wall / ours_wall,
                "final_state_difference_rad": float(np.max(np.abs(ex_runs[0][1] - ours[0]))),
            }

    # ---- report
    c = results["crane"]
    mach = results["machine"]
    print(
        f"Machine: {mach['cpu']}, {mach['cores']} cores, Python {mach['python']}, numpy {mach['numpy']}, "
        f"cffi {mach.get('cffi', '?')}, exudyn {mach.get('exudyn', 'not installed')}, "
        f"commit {mach.get('hydrocosim_commit', '?')}; medians of {repeats} repetitions\n"
    )
    print("| quantity | value |")
    print("|---|---|")
    print(
        f"| crane: one RK4 step from Python (4 evaluations, default `{c['default_path']}`) | "
        f"{c['rk4_step_us']:.2f} µs (target ≤ 10 µs) |"
    )
    print(f"| crane: one trapezoidal step (ALi3-P, Newton) | {c['trapezoidal_step_us']:.2f} µs |")
    print(
        f'| crane: one RK4 step with eq. 9 (`forward_dynamics="mass_matrix"`) | '
        f"{c['by_path']['mass_matrix']['rk4_step_us']:.2f} µs |"
    )
    print(
        f"| crane: one `accelerations()` call (a helper: argument checks, a new array) | "
        f"{c['accelerations_call_us']:.2f} µs |"
    )
    print(f"| crane: wall time per simulated second, RK4 at 1 ms | {c['wall_per_simulated_s_rk4_1ms'] * 1e3:.1f} ms |")
    fb = results["four_bar"]
    print(f"| four-bar, one cut joint: one RK4 step incl. projections | {fb['rk4_step_us']:.2f} µs |")
    print(f"| four-bar: one trapezoidal step (ALi3-P) | {fb['trapezoidal_step_us']:.2f} µs |")
    print()
    print(
        "| chain links N | RK4 step, R^T M R + Cholesky (µs) | per evaluation per link (µs) "
        "| RK4 step, O(N) recursion (µs) | per evaluation per link (µs) | `auto` uses |"
    )
    print("|---|---|---|---|---|---|")
    for row in results["chains"]:
        dense, art = row["mass_matrix"], row["articulated"]
        print(
            f"| {row['links']} | {dense['rk4_step_us']:.2f} | {dense['evaluation_us_per_link']:.3f} | "
            f"{art['rk4_step_us']:.2f} | {art['evaluation_us_per_link']:.3f} | {row['auto_uses']} |"
        )
    print()
    ex = results["exudyn"]
    if ex["run"]:
        print("| 3-link chain, RK4, 1 ms, 10 s | wall (s) |")
        print("|---|---|")
        print(f"| hydrocosim (Python loop over one-call C steps) | {ex['ours_wall_s']:.4f} |")
        print(f"| Exudyn {ex['version']} ObjectKinematicTree, RK44 | {ex['exudyn_wall_s']:.4f} |")
        print(f"| ratio Exudyn / hydrocosim | {ex['speedup']:.1f}× |")
        print(f"\nFinal states agree to {ex['final_state_difference_rad']:.1e} rad.")
    else:
        print(f"Exudyn was not run ({ex['reason']}); ours: {ex['ours_wall_s']:.4f} s.")
    out = Path(args.json)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(results, indent=2))
    print(f"\nJSON: {out}")


if __name__ == "__main__":
    main()
