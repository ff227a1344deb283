"""The `cosim` command: a thin layer over cosim.run_cosim, cosim.sweep_air and
cosim.frequency_response. Bad input gives one message on stderr and exit code 2."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .errors import CosimError, RunInterrupted

EPILOG = """schemes: COUPLING[/FORCES][+CORRECTIONS] with COUPLING jacobi | gauss-seidel,
  FORCES hold | extrapolate (default extrapolate), CORRECTIONS 0-5 rollback re-iterations;
  e.g. gauss-seidel/extrapolate (the default), jacobi/hold, gauss-seidel/extrapolate+1.
inputs (--input, repeatable): VALVE=step:AMP[@START[-END]], VALVE=sine:AMP:FREQ[@START]
  or VALVE=0 (V, Hz, s), or a CSV file with header time,lift.u,tilt.u (s, V).
exit codes: 0 done, 2 bad input, 3 the run diverged (rows kept), 130 interrupted."""


def _common(p: argparse.ArgumentParser, default_output: str) -> None:
    p.add_argument("--model", help="model file (TOML with a [cosim] table); default: the shipped jib crane")
    p.add_argument("--macro-step", type=float, help="macro step H in s (default from the model, 1e-3)")
    p.add_argument("--duration", type=float, help="simulated time in s (default from the model: 10 s)")
    p.add_argument("--scheme", default=None, help="coupling scheme (see below; default gauss-seidel/extrapolate)")
    p.add_argument("-o", "--output", help=f"output folder (default {default_output})")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="cosim", description="Co-simulate a hydraulically driven machine "
                                     "(multibody mechanics + hydraulics FMU).", epilog=EPILOG,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command")
    run = sub.add_parser("run", help="one co-simulation run (default: jib crane, step input, 1.9 %% air, 10 s)",
                         epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    _common(run, "results/run")
    run.add_argument("--fmu", help="FMU file to use (default: build the model's FMU into the cache)")
    run.add_argument("--oil", "--preset", dest="preset", help="FMU preset, e.g. oil-1.9, oil-3.45, oil-4.4")
    run.add_argument("--input", action="append", default=[], help="valve command or CSV file (see below)")
    run.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                     help="FMU parameter set at start (repeatable)")
    run.add_argument("--record-every", type=int, default=1, help="write every N-th macro step (default 1)")
    run.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    run.add_argument("--no-progress", action="store_true", help="no progress bar")
    run.add_argument("--ssp", metavar="FILE.ssp", help="run an SSP 1.0 package's system of FMUs instead of a "
                     "machine (--scheme jacobi or gauss-seidel, default jacobi; docs/ssp.md)")
    from .coupling_cli import add_commands, add_run_options  # issue 5 (monolithic coupling, studies)
    add_run_options(run)
    for name, helptext in (("sweep-air", "the oils under the step input: D1, D2, D1/D2 (seed 001 Table IV, Fig. 6)"),
                           ("freq-response", "sine inputs per oil: pressure amplitude at the input frequency (Figs. 5, 7)")):
        s = sub.add_parser(name, help=helptext, epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
        _common(s, f"results/{name}")
        s.add_argument("--oils", "--presets", dest="presets", help="comma-separated FMU presets (default: the model's)")
        s.add_argument("--amplitude", type=float, help="valve command amplitude in V (default from the model, 10)")
        s.add_argument("-j", "--jobs", type=int, help="parallel processes (default: all cores)")
        s.add_argument("--no-progress", action="store_true", help="no progress bar")
        if name == "freq-response":
            s.add_argument("--frequencies", help="comma-separated Hz (default from the model, 0.5 … 10)")
        else:
            s.add_argument("--start", type=float, help="step time in s (default from the model, 1)")
    add_commands(sub)
    from .ssp import add_command as add_export_ssp  # issue 10 (SSP export; argparse only)
    add_export_ssp(sub)
    from .study import add_command as add_study  # issue 11 (parameter studies on Dask)
    add_study(sub)
    return parser


def _parse_set(items: list[str]) -> dict[str, float]:
    values = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep:
            raise CosimError(f"--set {item!r}: expected NAME=VALUE")
        try:
            values[name.strip()] = float(value)
        except ValueError:
            raise CosimError(f"--set {item!r}: {value!r} is not a number") from None
    return values


def _inputs(items: list[str]):
    from .inputs import Commands, parse_signal, read_commands_csv

    if not items:
        return None
    signals, csv_files = {}, [i for i in items if "=" not in i]
    if csv_files:
        if len(items) > 1:
            raise CosimError("--input: a CSV file cannot be combined with other inputs")
        return read_commands_csv(csv_files[0])
    for item in items:
        valve, sig = parse_signal(item)
        signals[valve] = sig
    return Commands(signals)


def _floats(text: str, what: str) -> list[float]:
    try:
        return [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise CosimError(f"{what} {text!r}: expected comma-separated numbers") from None


def report_run(result) -> int:
    """Print a run's summary and files (stdout), its stop reason (stderr); the exit code:
    0, or 3 if it diverged."""
    from .master import format_summary
    print(format_summary(result.summary))
    print("files: " + ", ".join(str(p) for p in result.files.values()))
    if result.error is not None:
        print(f"cosim: {result.error}", file=sys.stderr)
        return 3
    return 0


def main(argv: list[str] | None = None) -> int:
    """`cosim`: the exit code (module text); into a closed pipe it ends quietly with 141."""
    from fmu_build.cli import quiet_on_closed_pipe
    return quiet_on_closed_pipe(lambda: _main(argv))


def _main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(argv)
    command = args.command or "run"
    if args.command is None:
        args = parser.parse_args(["run"] + argv)
    if command == "run" and not args.no_plots and getattr(args, "coupling", "cosim") == "cosim":
        # before anything heavy is imported: matplotlib loads in a second process meanwhile
        from . import plot_worker
        plot_worker.start()
    try:
        return _command(args, command)
    finally:
        from . import plot_worker
        worker = plot_worker.current()
        if worker is not None:   # the run ended without plots (refused, or none to draw)
            worker.stop()


def _command(args, command: str) -> int:
    from .master import DEFAULT_SCHEME
    scheme = args.scheme or DEFAULT_SCHEME
    try:
        if command == "study":
            from .study import run_from_cli as run_study_cli
            return run_study_cli(args)
        if command == "export-ssp":
            from .ssp import export_from_cli
            return export_from_cli(args)
        if command in ("compare-coupling", "small-volume") or getattr(args, "coupling", "cosim") == "monolithic":
            from .coupling_studies import run_command
            return run_command(args)
        if command == "run" and args.ssp is not None:   # issue 10 (SSP import)
            from .ssp_import import run_from_cli
            return run_from_cli(args, args.scheme)
        if command == "run":
            from .api import run_cosim
            out = Path(args.output or "results/run")
            result = run_cosim(args.model, fmu=args.fmu, preset=args.preset, inputs=_inputs(args.input),
                               duration=args.duration, macro_step=args.macro_step, scheme=scheme,
                               parameters=_parse_set(args.set), output_dir=out, plots=not args.no_plots,
                               progress=False if args.no_progress else None, record_every=args.record_every,
                               log=lambda m: print(m, file=sys.stderr))
            return report_run(result)
        from .studies import frequency_response, sweep_air
        presets = [p.strip() for p in args.presets.split(",")] if args.presets else None
        common = dict(presets=presets, duration=args.duration, macro_step=args.macro_step, scheme=scheme,
                      amplitude=args.amplitude, jobs=args.jobs, progress=False if args.no_progress else None)
        if command == "sweep-air":
            out = Path(args.output or "results/sweep-air")
            result = sweep_air(args.model, start=args.start, output_dir=out, **common)
        else:
            out = Path(args.output or "results/freq-response")
            freqs = _floats(args.frequencies, "--frequencies") if args.frequencies else None
            result = frequency_response(args.model, frequencies=freqs, output_dir=out, **common)
        print(result.table)
        print("files: " + ", ".join(str(p) for p in result.files.values()))
        stopped = [r for r in result.rows if r.get("stopped")]
        for r in stopped:
            print(f"cosim: case {r['label']} stopped: {r['stopped']}", file=sys.stderr)
        return 130 if result.interrupted else (3 if stopped else 0)
    except CosimError as e:
        print(f"cosim: error: {e}", file=sys.stderr)
        return 2
    except RunInterrupted as stop:
        report_run(stop.result)
        print("cosim: interrupted; the results computed so far are written", file=sys.stderr)
        return 130
    except KeyboardInterrupt:
        print("cosim: interrupted; results written so far are kept", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
