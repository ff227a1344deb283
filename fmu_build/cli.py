"""`fmu-build`: build, list and validate FMUs (a thin layer over build_fmu and validate_fmu)."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

TYPE_CHECKING = False   # typing itself costs a start-up import; checkers read this name
if TYPE_CHECKING:
    from .table import ModelTable

# The builder (.build, .table) is imported by the commands that use it: `cosim` imports this
# module for quiet_on_closed_pipe only.

EPILOG = """\
examples:
  fmu-build jib-hydraulics -o build/
        build build/jib_hydraulics.fmu with the table's default parameters
  fmu-build jib-hydraulics -o build/ --oil 3.45
        the seed's oil with 3.45 % entrained air (preset oil-3.45) -> build/jib_hydraulics_oil-3.45.fmu
  fmu-build jib-hydraulics -o build/ --set pump.p=1.6e7 --set pump.reliefPressure=1.8e7 --set lift.areaA=0.0122
        change parameter start values (SI units: Pa, m2, ...); checked against their ranges
  fmu-build path/to/my_model.toml -o build/
        build your own model from its variable table (see fmu_build/table.py for the schema)
  fmu-build --list [MODEL]
        known models, their presets and parameters with units and ranges
  fmu-build --validate build/jib_hydraulics.fmu
        fmpy's validation plus: GUID of binary = modelDescription, sources complete,
        only fmi2* exported, only libc/libm needed, wrong GUID refused, CS and ME run
  fmu-build --mechanics models/jib_crane.toml -o build/
        the multibody model (its C kernel, RK4 in doStep) as an FMU: docs/mechanics_fmu.md
  fmu-build --reference -o docs/circuits.md
        the circuit-file reference generated from the component library (stdout without -o)

Every FMU gets its own GUID (it changes with any start value, the interface or the C code).
Start values are checked against their ranges before compiling and, after compiling, by
initializing the FMU once, so values that are in range one by one but inconsistent together
(lift.x beyond lift.stroke, pump.reliefPressure below pump.p, ...) are refused with the
model's own reason. One co-simulation step of the default experiment is tried too: if the
FMU refuses it (a step needing more than 100000 RK4 sub-steps: supply.method=0 with a
tiny supply.V), it is still built, for Model Exchange, with a warning giving the reason. The FMU is written atomically: on any error nothing is left in the
output folder.
Exit status: 0 success, 1 build or validation failure, 2 bad input.
"""


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="fmu-build", formatter_class=argparse.RawDescriptionHelpFormatter, epilog=EPILOG,
        description="Build an FMI 2.0 FMU (Co-Simulation and Model Exchange in one) from a model's "
                    "variable table and C code, with the system C compiler.")
    parser.add_argument("model", nargs="?",
                        help="registered model name (e.g. jib-hydraulics) or path of a variable-table .toml")
    parser.add_argument("-o", "--output", default=".", metavar="DIR",
                        help="folder to write the FMU into (created if missing; default: current folder)")
    parser.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", dest="assignments",
                        help="set a parameter's (or an input's) start value, SI units (repeatable); "
                             "applied after --oil/--preset")
    parser.add_argument("--oil", metavar="AIR_PERCENT",
                        help="one of the seed's oils by entrained-air volume percent (1.9, 3.45 or 4.4): "
                             "shorthand for --preset oil-AIR_PERCENT")
    parser.add_argument("--preset", metavar="NAME", help="apply a named set of start values from the table")
    parser.add_argument("--name", metavar="FILE.fmu",
                        help="FMU file name (default: <identifier>.fmu, or <identifier>_<preset>.fmu)")
    parser.add_argument("--list", action="store_true",
                        help="list known models (or MODEL's presets and parameters with ranges) and exit")
    parser.add_argument("--validate", nargs="+", metavar="FMU", help="validate FMU file(s) and exit")
    parser.add_argument("--mechanics", metavar="MODEL.toml",
                        help="build the FMU of a multibody model file instead (cosim.multibody's kernel, "
                             "RK4 in doStep; see docs/mechanics_fmu.md); takes -o, --set and --name")
    parser.add_argument("--reference", action="store_true",
                        help="print the circuit-file reference (Markdown: schema, node methods, every "
                             "component type with ports, parameters, units and ranges) generated from "
                             "the component library, or write it to -o FILE, and exit")
    return parser


def parse_assignment(text: str, table: ModelTable) -> tuple[str, float]:
    """'NAME=VALUE' → (NAME, value); the value must be a number (or true/false for a Boolean)."""
    from .build import check_parameter_name
    from .table import TableError

    name, sep, value = text.partition("=")
    name, value = name.strip(), value.strip()
    if not sep or not name or not value:
        raise TableError(f"--set {text!r}: expected NAME=VALUE, e.g. --set pump.p=2e7")
    check_parameter_name(table, name)
    variable = table.variable(name)
    if variable.type == "Boolean" and value.lower() in ("true", "false"):
        return name, float(value.lower() == "true")
    try:
        number = float(value)
    except ValueError:
        raise TableError(f"--set {name}={value}: {value!r} is not a number{variable.range_text()}") from None
    variable.check_value(number)
    return name, number


def _describe(table: ModelTable) -> str:
    lines = [f"{table.name}  (identifier {table.identifier}, table {table.path})", f"  {table.description}"]
    if table.presets:
        lines.append("  presets:")
        for name, preset in table.presets.items():
            values = ", ".join(f"{k}={v:g}" for k, v in preset["values"].items())
            lines.append(f"    {name:<14} {preset['description']} ({values})")
    lines.append("  parameters (set with --set NAME=VALUE, SI units):")
    for v in table.variables:
        if v.causality == "parameter":
            unit = v.unit if v.unit and v.unit != "1" else ""
            allowed = v.range_text().strip() or "(any finite value)"
            lines.append(f"    {v.name:<28} {v.start:<12g} {unit:<12} {allowed}  {v.description}")
    inputs = [v.name for v in table.variables if v.causality == "input"]
    outputs = [v.name for v in table.variables if v.causality == "output"]
    lines.append(f"  inputs:  {', '.join(inputs)}")
    lines.append(f"  outputs: {', '.join(outputs)}")
    return "\n".join(lines)


def _list(model: str | None) -> int:
    from .build import find_table, registered_models

    if model:
        print(_describe(find_table(model)))
        return 0
    known = registered_models()
    if not known:
        print("no registered models (tables hydraulics_c/*.toml)")
    for name in sorted(known):
        print(_describe(find_table(name)))
        print()
    return 0


def _validate(paths: list[str]) -> int:
    from .validate import validate_fmu
    failed = 0
    for path in paths:
        problems = validate_fmu(path)
        if problems:
            failed += 1
            print(f"{path}: {len(problems)} problem(s):")
            for problem in problems:
                print(f"  - {problem}")
        else:
            print(f"{path}: valid (fmpy validation and fmu-build checks passed)")
    return 1 if failed else 0


def _reference(output: str) -> int:
    """The circuit-file reference to stdout (-o left at its default) or to the file -o names."""
    from .circuit_docs import reference
    from .table import TableError

    text = reference()
    if output == ".":
        sys.stdout.write(text)
        return 0
    path = Path(output)
    if path.is_dir():
        raise TableError(f"--reference -o {output}: is a folder; give the Markdown file to write, "
                         "e.g. -o docs/circuits.md")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    except OSError as e:
        raise TableError(f"--reference -o {output}: cannot write it: {e}") from None
    print(f"{path}  (circuit-file reference)")
    return 0


def quiet_on_closed_pipe(run) -> int:
    """run()'s exit code; output piped into a reader that stops early (``| head``) ends
    quietly with 141 (128 + SIGPIPE), as a C tool killed by SIGPIPE would. Both CLIs use it."""
    import os
    try:
        try:
            return run()
        finally:
            sys.stdout.flush()   # a closed pipe shows here (also after --help), not at interpreter exit
    except BrokenPipeError:
        try:  # stdout to /dev/null: the interpreter's final flush then raises nothing
            devnull = os.open(os.devnull, os.O_WRONLY)
            for stream in (sys.stdout, sys.stderr):
                os.dup2(devnull, stream.fileno())
            os.close(devnull)
        except (OSError, ValueError):
            pass
        return 141


def main(argv: list[str] | None = None) -> int:
    return quiet_on_closed_pipe(lambda: _main(argv))


def _main(argv: list[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    import warnings

    from .build import BuildError, StepWarning, build_fmu, find_table
    from .table import TableError

    try:
        if args.validate:
            return _validate(args.validate)
        if args.list:
            return _list(args.model)
        if args.reference:
            return _reference(args.output)
        if args.mechanics:
            from .mechanics import build_from_cli
            return build_from_cli(args)
        if not args.model:
            parser.error("give a MODEL to build (or --list, --validate); see --help")
        table = find_table(args.model)
        if args.oil and args.preset:
            raise TableError("--oil and --preset both choose a preset: give one of them")
        preset = args.preset
        if args.oil:
            preset = f"oil-{args.oil}"
            if preset not in table.presets:
                oils = [p[4:] for p in table.presets if p.startswith("oil-")]
                raise TableError(f"--oil {args.oil}: model {table.name} has no preset {preset}; "
                                 f"allowed: {', '.join(oils) or 'none'} (percent entrained air)")
        values = dict(parse_assignment(text, table) for text in args.assignments)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", StepWarning)
            path = build_fmu(table.path, args.output, values=values, preset=preset, fmu_name=args.name)
        for warning in caught:
            print(f"fmu-build: warning: {warning.message}", file=sys.stderr)
    except TableError as e:
        print(f"fmu-build: error: {e}", file=sys.stderr)
        return 2
    except BuildError as e:
        print(f"fmu-build: build failed: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:  # the FMU is staged in a temporary folder: nothing was written
        print("fmu-build: interrupted; nothing written", file=sys.stderr)
        return 130
    from fmpy import read_model_description
    print(f"{path}  (GUID {read_model_description(str(path), validate=False).guid})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
