"""The command-line options of the coupling studies (``cosim run --coupling``,
``compare-coupling``, ``small-volume``): argparse only, so that building the CLI's parser
imports nothing heavy; cosim/study/coupling.py runs them (run_command)."""

from __future__ import annotations

from cosim.cli.args import seconds


def add_run_options(run) -> None:
    """``cosim run --coupling monolithic|cosim`` and the monolithic integrator choice."""
    run.add_argument(
        "--coupling",
        choices=("cosim", "monolithic"),
        default="cosim",
        help="cosim: the hydraulics FMU co-simulated (default); monolithic: mechanics and the "
        "compiled hydraulics as one system of equations (seed 000); --macro-step is then the "
        "integrator step",
    )
    run.add_argument(
        "--method",
        choices=("rk4", "trapezoidal", "reference"),
        default="rk4",
        help="monolithic integrator: fixed-step RK4 (default), implicit trapezoidal (ALi3), or "
        "the solve_ivp Radau reference",
    )


def add_commands(sub) -> None:
    """Register ``compare-coupling`` and ``small-volume`` on the cosim sub-parser set."""
    c = sub.add_parser(
        "compare-coupling",
        help="co-simulation schemes vs monolithic RK4 / trapezoidal vs the reference: error vs step (seed 000)",
    )
    c.add_argument("--model", help="model file (default: the shipped jib crane)")
    c.add_argument("--steps", help="comma-separated steps in s (default 1e-4,2e-4,5e-4,1e-3,2e-3,5e-3)")
    c.add_argument("--schemes", help="comma-separated co-simulation schemes (default: all five)")
    c.add_argument("--duration", type=seconds, default=2.0, help="simulated time in s (default 2)")
    c.add_argument("--fmu", help="FMU file for the co-simulation (default: built into the cache)")
    c.add_argument("-j", "--jobs", type=int, help="parallel processes (default: all cores)")
    c.add_argument("-o", "--output", help="output folder (default results/compare-coupling)")
    c.add_argument("--no-progress", action="store_true", help="no progress bar")
    s = sub.add_parser(
        "small-volume",
        help="supply.V 1e-5 … 1e-8 m³, lumped vs singular perturbation: largest "
        "stable RK4 step and its error (seed 000)",
    )
    s.add_argument("--model", help="model file (default: the shipped jib crane)")
    s.add_argument("--volumes", help="comma-separated m³ (default 1e-5,1e-6,1e-7,1e-8)")
    s.add_argument("--window", type=float, default=0.1, help="simulated window in s (default 0.1)")
    s.add_argument("--step-time", type=float, default=0.01, help="valve step time in s (default 0.01)")
    s.add_argument(
        "--system",
        choices=("hydraulics", "monolithic"),
        default="hydraulics",
        help="hydraulics alone with the crane's motion prescribed (default), or the whole "
        "monolithic crane (both RK4 in compiled loops)",
    )
    s.add_argument("-j", "--jobs", type=int, help="parallel processes (default: all cores)")
    s.add_argument("-o", "--output", help="output folder (default results/small-volume)")
    s.add_argument("--no-progress", action="store_true", help="no progress bar")
