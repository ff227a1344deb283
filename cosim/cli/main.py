"""The `cosim` command: a thin layer over cosim.run_cosim, cosim.sweep_air and
cosim.frequency_response (and the commands other modules register). Each sub-command
runs through its own ``func`` (set_defaults); an error ends it with one message on stderr
and its class's exit code (fmu_build.errors: 2 for bad input), an option that does nothing
in the chosen mode is refused."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from cosim.cli.args import parse_floats, parse_inputs, parse_set, report_run, resolve_oils, seconds, unknown_options
from cosim.errors import CosimError, RunInterrupted
from fmu_build.clitools import add_version_and_debug, debug_enabled, given_options, run_main
from fmu_build.errors import EXIT_INTERRUPTED, EXIT_OK, EXIT_RUN_FAILED

SCHEMES_TEXT = """schemes: COUPLING[/FORCES][+CORRECTIONS] with COUPLING jacobi | gauss-seidel,
  FORCES hold | extrapolate (default extrapolate), CORRECTIONS 0-5 rollback re-iterations;
  e.g. gauss-seidel/extrapolate (the default), jacobi/hold, gauss-seidel/extrapolate+1."""
INPUTS_TEXT = """inputs (--input, repeatable): VALVE=step:AMP[@START[-END]], VALVE=sine:AMP:FREQ[@START]
  or VALVE=0 (V, Hz, s), or a CSV file with header time,lift.u,tilt.u (s, V); the shipped
  example file is --input example:commands (lift up, then tilt)."""
OILS_TEXT = """oils ({option}): by entrained-air percent, 1.9, 3.45 or 4.4, also spelled
  oil-1.9, oil-3.45, oil-4.4 (as fmu-build takes them), or any preset of the model's FMU."""
EXIT_TEXT = """exit codes: 0 done, 1 a build failed (e.g. no C compiler), 2 bad input, 3 the run diverged
  or stopped (rows kept), 4 an FMU crashed, exited or hung in its worker process (rows kept),
  130 interrupted, 141 output into a closed pipe. An option that does nothing in the chosen
  mode is refused; --debug shows an error's traceback. FMUs not built by hydrocosim run in
  worker processes ($HYDROCOSIM_ISOLATE=foreign|always|never, $HYDROCOSIM_FMU_TIMEOUT s
  per FMI call, default 60)."""
RUN_EPILOG = "\n".join((SCHEMES_TEXT, INPUTS_TEXT, OILS_TEXT.format(option="--oil"), EXIT_TEXT))
SWEEP_EPILOG = "\n".join((SCHEMES_TEXT, OILS_TEXT.format(option="--oils"), EXIT_TEXT))
EPILOG = "\n".join((SCHEMES_TEXT, EXIT_TEXT, "`cosim COMMAND --help` lists each command's options."))

# cosim run's modes and the options that do something in each (the others are refused)
MODES = {
    "cosim": "a co-simulation run (--coupling cosim, the default)",
    "monolithic": "--coupling monolithic",
    "ssp": "--ssp (the package's own system)",
}
RUN_OPTION_MODES = {
    "model": {"cosim", "monolithic"},
    "fmu": {"cosim"},
    "preset": {"cosim", "monolithic"},
    "input": {"cosim", "monolithic"},
    "set": {"cosim", "monolithic"},
    "record_every": {"cosim", "monolithic"},
    "format": {"cosim", "monolithic"},
    "scheme": {"cosim", "ssp"},
    "interface_jacobian": {"cosim"},
    "method": {"monolithic"},
    # an SSP run writes no plots and shows no bar: asking for none of them is what it does
    "no_plots": set(MODES),
    "no_report": {"cosim", "monolithic"},
    "no_progress": set(MODES),
    "macro_step": set(MODES),
    "duration": set(MODES),
    "output": set(MODES),
    "ssp": {"ssp"},
    "coupling": {"cosim", "monolithic"},
    "fmu_timeout": {"cosim", "ssp"},
    "rtol": {"cosim", "monolithic"},
    **dict.fromkeys(("atol", "min_step", "max_step"), {"cosim"}),
}
RUN_OPTION_HINTS = {
    "fmu": "the monolithic coupling compiles the model's C sources and uses no FMU; drop --fmu or use --coupling cosim",
    "scheme": "--scheme is a co-simulation option; with --coupling monolithic choose --method",
    "method": "it chooses the monolithic integrator: add --coupling monolithic or drop --method",
    "interface_jacobian": "it is an option of the machine's co-simulation coupling: drop it",
    "record_every": "an SSP run writes every macro step; drop it",
    "format": "an SSP run writes results.csv; drop it",
    "fmu_timeout": "the monolithic coupling runs no FMU; drop --fmu-timeout",
    "no_report": "an SSP run writes no report.html; drop --no-report",
    **dict.fromkeys(
        ("rtol", "atol", "min_step", "max_step"),
        "the adaptive macro step is a co-simulation option (rolled back through the FMU's state); drop it",
    ),
}
_SSP_OWN = "the package's own system runs: --model, --fmu, --oil, --input and --set do not apply to it"
RUN_OPTION_HINTS.update({(dest, "ssp"): _SSP_OWN for dest in ("model", "fmu", "preset", "input", "set")})


def _common(p: argparse.ArgumentParser, default_output: str) -> None:
    p.add_argument("--model", help="model file (TOML with a [cosim] table); default: the shipped jib crane")
    p.add_argument("--macro-step", type=seconds, help="macro step H in s (default from the model, 1e-3)")
    p.add_argument("--duration", type=seconds, help="simulated time in s (default from the model: 10 s)")
    p.add_argument("--scheme", default=None, help="coupling scheme (see below; default gauss-seidel/extrapolate)")
    p.add_argument("-o", "--output", help=f"output folder (default {default_output})")


def _sub(sub, name: str, helptext: str, epilog: str | None = None, **kw) -> argparse.ArgumentParser:
    description = (helptext[:1].upper() + helptext[1:] + ".").replace("%%", "%")
    return sub.add_parser(
        name,
        help=helptext,
        description=description,
        epilog=epilog,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        **kw,
    )


def _record_options(run: argparse.ArgumentParser) -> None:
    """cosim run's options of what it writes: rows, their files, the plots (and, before them, the
    interface Jacobian of the coupling)."""
    run.add_argument(
        "--interface-jacobian",
        choices=("on", "off"),
        default=None,
        help="on: the mechanics integrate the FMU's dF/dv (its directional derivative) as a damper "
        "inside each macro step, against friction chatter at rest (docs/theory.md); default off",
    )
    run.add_argument("--record-every", type=int, default=1, help="write every N-th macro step (default 1)")
    run.add_argument(
        "--format",
        default="csv",
        metavar="FORMATS",
        help="results files: csv (default), mat (Modelica/Dymola MAT v4 result file), parquet (needs "
        "pyarrow: the [parquet] extra), or several comma-separated, e.g. csv,mat (docs/results.md)",
    )
    run.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    run.add_argument(
        "--no-report",
        action="store_true",
        help="skip report.html (the run's interactive page: series, machine, circuit, summary; docs/report.md)",
    )


def build_parser() -> argparse.ArgumentParser:
    """The complete `cosim` parser (every sub-command, every option with its help)."""
    parser = argparse.ArgumentParser(
        prog="cosim",
        description="Co-simulate a hydraulically driven machine "
        "(multibody mechanics + hydraulics FMU). Start with `cosim run`.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_version_and_debug(parser, "cosim")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    parser.commands = sub.choices  # name → sub-command parser (the run's option check reads it)
    run = _sub(sub, "run", "one co-simulation run (default: jib crane, step input, 1.9 %% air, 10 s)", RUN_EPILOG)
    _common(run, "results/run")
    run.add_argument("--fmu", help="FMU file to use (default: build the model's FMU into the cache)")
    run.add_argument(
        "--oil",
        "--preset",
        dest="preset",
        metavar="OIL",
        help="oil of the FMU built from the model: 1.9, 3.45 or 4.4 (or oil-4.4, …; see below)",
    )
    run.add_argument(
        "--input",
        action="append",
        default=[],
        help="valve command or CSV file, e.g. --input example:commands (see below)",
    )
    run.add_argument(
        "--set", action="append", default=[], metavar="NAME=VALUE", help="FMU parameter set at start (repeatable)"
    )
    _record_options(run)
    run.add_argument("--no-progress", action="store_true", help="no progress bar")
    run.add_argument(
        "--fmu-timeout",
        metavar="S",
        help="seconds each FMI call of an FMU in a worker process "
        "may take (default $HYDROCOSIM_FMU_TIMEOUT, else 60; docs/system.md)",
    )
    run.add_argument(
        "--ssp",
        metavar="FILE.ssp",
        help="run an SSP 1.0 package's system of FMUs instead of a "
        "machine (--scheme jacobi or gauss-seidel, default jacobi; docs/ssp.md)",
    )
    from cosim.cli.coupling import add_commands, add_run_options  # monolithic coupling, coupling studies

    add_run_options(run)
    run.set_defaults(func=_run)
    for name, helptext in (
        ("sweep-air", "the oils under the step input: D1, D2, D1/D2 (seed 001 Table IV, Fig. 6)"),
        ("freq-response", "sine inputs per oil: pressure amplitude at the input frequency (Figs. 5, 7)"),
    ):
        s = _sub(sub, name, helptext, SWEEP_EPILOG)
        _common(s, f"results/{name}")
        s.add_argument(
            "--oils",
            "--presets",
            dest="presets",
            metavar="OILS",
            help="comma-separated oils, e.g. 1.9,4.4 or oil-1.9,oil-4.4 (default: the model's)",
        )
        s.add_argument("--amplitude", type=float, help="valve command amplitude in V (default from the model, 10)")
        s.add_argument("-j", "--jobs", type=int, help="local Dask worker processes (default: all cores)")
        s.add_argument("--no-progress", action="store_true", help="no progress bar")
        if name == "freq-response":
            s.add_argument("--frequencies", help="comma-separated Hz (default from the model, 0.5 … 10)")
            s.add_argument(
                "--no-refine",
                action="store_true",
                help="only the given frequencies (default: after them, more cases near each "
                "oil's peak until it is bracketed to 1 %% of its frequency)",
            )
        else:
            s.add_argument("--start", type=float, help="step time in s (default from the model, 1)")
        s.set_defaults(func=_sweep)
    add_commands(sub)
    for name in ("compare-coupling", "small-volume"):
        _runs(sub.choices[name], _coupling_study)
    from cosim.fmi.ssp import add_command as add_export_ssp  # SSP export (argparse only)

    add_export_ssp(sub)
    _runs(sub.choices["export-ssp"], _export_ssp)
    from cosim.cli.study_args import add_command as add_study  # parameter studies on Dask (options only)

    add_study(sub)
    _runs(sub.choices["study"], _study)
    from cosim.cli.plot_args import add_command as add_plot  # a run's plots again from its results

    add_plot(sub)
    for p in sub.choices.values():
        add_version_and_debug(p, "")  # --debug after the command too
        _runs(p, _no_runner)  # registered without its own runner: it says so, it runs no other command
    return parser


def _runs(parser: argparse.ArgumentParser, func) -> None:
    """Give a sub-command its runner unless its module gave it one already."""
    if parser.get_default("func") is None:
        parser.set_defaults(func=func)


def _no_runner(args, parser, argv) -> int:
    from fmu_build.errors import HydrocosimError

    raise HydrocosimError(f"cosim {args.command}: registered without a runner (set_defaults(func=...)): a bug")


def _option_name(parser: argparse.ArgumentParser, dest: str) -> str:
    for a in parser._actions:
        if a.dest == dest and a.option_strings:
            return "/".join(s for s in a.option_strings if s.startswith("--")) or a.option_strings[0]
    return dest


def run_mode(args) -> str:
    """cosim run's mode: 'ssp', 'monolithic' or 'cosim'."""
    return "ssp" if args.ssp is not None else args.coupling


def check_run_options(parser: argparse.ArgumentParser, argv: list[str], args) -> str:
    """cosim run's mode; every option given must do something in it (else one CosimError)."""
    mode = run_mode(args)
    given = given_options(parser, argv)
    if args.ssp is not None and args.coupling == "monolithic":
        raise CosimError("--coupling monolithic does not apply to --ssp: an SSP package's FMUs are co-simulated")
    for dest in sorted(given):
        modes = RUN_OPTION_MODES.get(dest)
        if modes is not None and mode not in modes:
            applies = " or ".join(MODES[m] for m in sorted(modes))
            hint = (
                RUN_OPTION_HINTS.get((dest, mode))
                or RUN_OPTION_HINTS.get(dest)
                or f"it applies to {applies} only; drop it"
            )
            raise CosimError(f"{_option_name(parser, dest)} does nothing in {MODES[mode]}: {hint}")
    if mode == "cosim" and args.fmu and args.preset:
        raise CosimError(
            "--oil/--preset chooses the oil of the FMU built from the model; --fmu runs the given "
            "FMU as it is: give one of them"
        )
    return mode


def _run(args, parser, argv) -> int:
    mode = check_run_options(parser.commands["run"], argv[argv.index("run") + 1 :], args)
    if args.fmu_timeout is not None:
        from cosim.fmi.worker import set_fmu_timeout

        set_fmu_timeout(args.fmu_timeout, "--fmu-timeout")
    if mode == "cosim" and not args.no_plots:
        # before anything heavy is imported: matplotlib loads in a second process meanwhile
        from cosim.output import plot_worker

        plot_worker.start()
    if mode == "ssp":  # an SSP package's own system
        from cosim.fmi.ssp_import import run_from_cli

        return run_from_cli(args, args.scheme)
    if args.preset:
        args.preset = resolve_oils([args.preset], args.model, "--oil")[0]
    if mode == "monolithic":
        from cosim.study.coupling import run_command

        return run_command(args)
    from cosim.api import run_cosim
    from cosim.cli.coupling import step_control
    from cosim.stepping.master import DEFAULT_SCHEME

    adaptive = step_control(args)  # checked before anything is written
    result = run_cosim(
        args.model,
        fmu=args.fmu,
        preset=args.preset,
        inputs=parse_inputs(args.input),
        duration=args.duration,
        macro_step=args.macro_step,
        scheme=args.scheme or DEFAULT_SCHEME,
        interface_jacobian=None if args.interface_jacobian is None else args.interface_jacobian == "on",
        parameters=parse_set(args.set),
        output_dir=Path(args.output or "results/run"),
        plots=not args.no_plots,
        progress=False if args.no_progress else None,
        record_every=args.record_every,
        log=lambda m: print(m, file=sys.stderr),
        formats=args.format,
        report=not args.no_report,
        adaptive=adaptive,
    )
    return report_run(result)


def _sweep(args, parser, argv) -> int:
    from cosim.stepping.master import DEFAULT_SCHEME
    from cosim.study.presets import frequency_response, sweep_air

    presets = None
    if args.presets:
        presets = resolve_oils([p.strip() for p in args.presets.split(",") if p.strip()], args.model, "--oils")
    common = dict(
        presets=presets,
        duration=args.duration,
        macro_step=args.macro_step,
        scheme=args.scheme or DEFAULT_SCHEME,
        amplitude=args.amplitude,
        jobs=args.jobs,
        progress=False if args.no_progress else None,
    )
    if args.command == "sweep-air":
        out = Path(args.output or "results/sweep-air")
        result = sweep_air(args.model, start=args.start, output_dir=out, **common)
    else:
        out = Path(args.output or "results/freq-response")
        freqs = parse_floats(args.frequencies, "--frequencies") if args.frequencies else None
        result = frequency_response(args.model, frequencies=freqs, output_dir=out, refine=not args.no_refine, **common)
    print(result.table)
    print("files: " + ", ".join(str(p) for p in result.files.values()))
    stopped = [r for r in result.rows if r.get("stopped")]
    for r in stopped:
        print(f"cosim: case {r['label']} stopped: {r['stopped']}", file=sys.stderr)
    return EXIT_INTERRUPTED if result.interrupted else (EXIT_RUN_FAILED if stopped else EXIT_OK)


def _coupling_study(args, parser, argv) -> int:
    from cosim.study.coupling import run_command

    return run_command(args)


def _export_ssp(args, parser, argv) -> int:
    if args.fmu and args.preset:
        raise CosimError(
            "--oil/--preset chooses the oil of the FMU built from the model; --fmu packs the given "
            "FMU as it is: give one of them"
        )
    if args.preset:
        args.preset = resolve_oils([args.preset], args.model, "--oil")[0]
    from cosim.fmi.ssp import export_from_cli

    return export_from_cli(args)


def _study(args, parser, argv) -> int:
    from cosim.study.engine import run_from_cli

    return run_from_cli(args)


def main(argv: list[str] | None = None) -> int:
    """`cosim`: the exit code (module text); into a closed pipe it ends quietly with 141."""
    return run_main(
        "cosim", lambda session: _main(argv, session), interrupted="interrupted; results written so far are kept"
    )


def _main(argv: list[str] | None, session) -> int:
    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    args, extras = parser.parse_known_args(argv)
    if extras:  # as argparse would refuse them, with the options meant where a name is close
        command = parser.commands.get(getattr(args, "command", None) or "", parser)
        command.print_usage(sys.stderr)
        print(f"{command.prog}: error: {unknown_options(extras, command)}", file=sys.stderr)
        return 2
    session.debug = debug_enabled(args)
    if args.command is None:  # like git: the overview, and success
        parser.print_help()
        return EXIT_OK
    try:
        return args.func(args, parser, argv)
    except RunInterrupted as stop:
        report_run(stop.result)
        print("cosim: interrupted; the results computed so far are written", file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        from cosim.output import plot_worker

        worker = plot_worker.current()
        if worker is not None:  # the run ended without plots (refused, or none to draw)
            worker.stop()


if __name__ == "__main__":
    sys.exit(main())
