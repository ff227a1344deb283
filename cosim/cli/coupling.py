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
        choices=("rk4", "trapezoidal", "rosenbrock", "reference"),
        default="rk4",
        help="monolithic integrator: fixed-step RK4 (default), implicit trapezoidal (ALi3), "
        "rosenbrock (the compiled L-stable RODAS3 with error-controlled steps, --rtol, rows every "
        "--macro-step), or the solve_ivp Radau reference",
    )
    add_adaptive_options(run)


def add_adaptive_options(run) -> None:
    """``cosim run --rtol/--atol/--min-step/--max-step``: the error-controlled macro step."""
    run.add_argument(
        "--rtol",
        type=float,
        help="error-controlled macro step: relative tolerance in (0, 1) of the interface forces' step error "
        "(docs/adaptive.md); rows at the accepted steps, Python loop; default: the fixed step. With "
        "--coupling monolithic --method rosenbrock: the integrator's relative tolerance, 1e-10 ... 0.1 "
        "(default 1e-5)",
    )
    run.add_argument(
        "--atol",
        type=float,
        help="with --rtol: absolute force tolerance in N, ≥ 0 (default rtol × the largest start force)",
    )
    run.add_argument(
        "--min-step",
        type=seconds,
        help="with --rtol: shortest macro step in s (default 1/1000 of the first step, the macro step)",
    )
    run.add_argument(
        "--max-step",
        type=seconds,
        help="with --rtol: longest macro step in s (default the estimated stable step, at most the duration)",
    )


def step_control(args):
    """The StepControl of ``cosim run``'s --rtol options, None without --rtol (the fixed step);
    a bound or atol without --rtol is refused (CosimError)."""
    from cosim.errors import CosimError

    if args.rtol is None:
        for option, value in (("--atol", args.atol), ("--min-step", args.min_step), ("--max-step", args.max_step)):
            if value is not None:
                raise CosimError(
                    f"{option} is an option of the adaptive macro step: it needs --rtol (a number in (0, 1))"
                )
        return None
    from cosim.stepping.adaptive import StepControl

    return StepControl(args.rtol, args.atol, args.min_step, args.max_step)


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
