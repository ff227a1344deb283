"""`fmu-build`: build, list and validate FMUs (a thin layer over build_fmu and validate_fmu)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .clitools import (  # noqa: F401
    add_version_and_debug,
    debug_enabled,
    given_options,
    quiet_on_closed_pipe,
    resolve_preset,
    run_main,
)

TYPE_CHECKING = False  # typing itself costs a start-up import; checkers read this name
if TYPE_CHECKING:
    from .table import ModelTable

# The builder (.build, .table) is imported by the commands that use it.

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
  fmu-build jib-hydraulics -o build3/ --fmi-version 3
        the same FMU as FMI 3.0 (Model Exchange and Co-Simulation; also with --mechanics)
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
An option that does nothing in the chosen mode (--validate, --list, --reference, --mechanics,
or building a MODEL) is refused. --oil and --preset take an oil in either spelling (4.4 or
oil-4.4), as cosim --oil does.
Exit status: 0 success, 1 build or validation failure, 2 bad input, 130 interrupted,
141 output into a closed pipe. --debug (or HYDROCOSIM_DEBUG=1) shows an error's traceback.
"""


def fmi_version(text: str) -> int:
    """--fmi-version: 2 or 3 (2.0 and 3.0 accepted as the same)."""
    versions = {"2": 2, "2.0": 2, "3": 3, "3.0": 3}
    if text.strip() not in versions:
        raise argparse.ArgumentTypeError(f"{text!r} is not an FMI version fmu-build writes (allowed: 2 or 3)")
    return versions[text.strip()]


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="fmu-build",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=EPILOG,
        description="Build an FMI 2.0 (or, with --fmi-version 3, FMI 3.0) FMU (Co-Simulation and Model Exchange "
        "in one) from a model's variable table and C code, with the system C compiler.",
    )
    add_version_and_debug(parser, "fmu-build")
    parser.add_argument(
        "model", nargs="?", help="registered model name (e.g. jib-hydraulics) or path of a variable-table .toml"
    )
    parser.add_argument(
        "-o",
        "--output",
        default=".",
        metavar="DIR",
        help="folder to write the FMU into (created if missing; default: current folder)",
    )
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        dest="assignments",
        help="set a parameter's (or an input's) start value, SI units (repeatable); applied after --oil/--preset",
    )
    parser.add_argument(
        "--oil",
        metavar="AIR_PERCENT",
        help="one of the seed's oils by entrained-air volume percent (1.9, 3.45 or 4.4; "
        "oil-4.4 is the same): shorthand for --preset oil-AIR_PERCENT",
    )
    parser.add_argument(
        "--preset",
        metavar="NAME",
        help="apply a named set of start values from the table (an oil also as its percent, e.g. 4.4)",
    )
    parser.add_argument(
        "--name", metavar="FILE.fmu", help="FMU file name (default: <identifier>.fmu, or <identifier>_<preset>.fmu)"
    )
    parser.add_argument(
        "--list", action="store_true", help="list known models (or MODEL's presets and parameters with ranges) and exit"
    )
    parser.add_argument("--validate", nargs="+", metavar="FMU", help="validate FMU file(s) and exit")
    parser.add_argument(
        "--mechanics",
        metavar="MODEL.toml",
        help="build the FMU of a multibody model file instead (cosim.multibody's kernel, "
        "RK4 in doStep; see docs/mechanics_fmu.md); takes -o, --set and --name",
    )
    parser.add_argument(
        "--fmi-version",
        type=fmi_version,
        default=2,
        metavar="{2,3}",
        help="FMI version of the FMU: 2 (default) or 3 (FMI 3.0, Model Exchange and "
        "Co-Simulation, docs/fmi3.md); for a MODEL and for --mechanics",
    )
    parser.add_argument(
        "--diagram",
        metavar="OUT.svg",
        help="write the circuit diagram of MODEL (a circuit file or a registered name) as an SVG "
        "(ISO 1219-like symbols, laid out by Graphviz dot where installed) and exit",
    )
    parser.add_argument(
        "--reference",
        action="store_true",
        help="print the circuit-file reference (Markdown: schema, node methods, every "
        "component type with ports, parameters, units and ranges) generated from "
        "the component library, or write it to -o FILE, and exit",
    )
    return parser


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
    from .validate import made_by_fmu_build, validate_fmu

    missing = [p for p in paths if not Path(p).is_file()]
    if missing:  # bad input, not an invalid FMU: nothing validated
        what = "a folder, not an FMU file" if Path(missing[0]).is_dir() else "no such file"
        print(f"fmu-build: --validate {missing[0]}: {what}", file=sys.stderr)
        return 2
    failed = 0
    for path in paths:
        problems = validate_fmu(path)
        if problems:
            failed += 1
            print(f"{path}: {len(problems)} problem(s):")
            for problem in problems:
                print(f"  - {problem}")
        else:
            own = (
                "and fmu-build's own layout rules passed"
                if made_by_fmu_build(path)
                else "passed; another tool's FMU: fmu-build's own layout rules not applied"
            )
            print(f"{path}: valid (fmpy validation and the FMI checks {own})")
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
        raise TableError(
            f"--reference -o {output}: is a folder; give the Markdown file to write, e.g. -o docs/circuits.md"
        )
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    except OSError as e:
        raise TableError(f"--reference -o {output}: cannot write it: {e}") from None
    print(f"{path}  (circuit-file reference)")
    return 0


def _diagram(model: str | None, out: str) -> int:
    """The circuit diagram of MODEL as an SVG file (fmu_build/diagram.py)."""
    from .build import find_table
    from .diagram import write_diagram
    from .table import TableError

    if not model:
        raise TableError(
            "--diagram: give the circuit to draw, e.g. fmu-build models/jib_hydraulics.toml --diagram jib.svg"
        )
    path = Path(find_table(model).path)  # a registered name or a path, checked (compiled) as a build would
    if "[[components]]" not in path.read_text():
        raise TableError(f"--diagram: {path} is a variable table, not a circuit file: it has no components to draw")
    target = Path(out)
    if target.is_dir() or not target.parent.is_dir():
        raise TableError(f"--diagram {out}: give an SVG file to write in an existing folder")
    written = write_diagram(path, target)
    print(f"{written}  (circuit diagram of {path.name})")
    return 0


# modes of fmu-build (the first flag given chooses) and the options that do something in each
MODES = ("validate", "list", "reference", "mechanics", "diagram", "build")
MODE_OPTIONS = {
    "validate": {"validate"},
    "list": {"list", "model"},
    "reference": {"reference", "output"},
    "mechanics": {"mechanics", "output", "assignments", "name", "fmi_version"},
    "diagram": {"diagram", "model"},
    "build": {"model", "output", "assignments", "oil", "preset", "name", "fmi_version"},
}
_MODE_FLAGS = {
    "validate": "--validate",
    "list": "--list",
    "reference": "--reference",
    "mechanics": "--mechanics",
    "diagram": "--diagram",
}
_MODE_TAKES = {
    "validate": "--validate takes only FMU files",
    "list": "--list takes only an optional MODEL",
    "reference": "--reference takes only -o FILE",
    "mechanics": "--mechanics takes only -o, --set, --name and --fmi-version",
    "diagram": "--diagram takes only the circuit MODEL",
    "build": "building a MODEL takes -o, --set, --oil or --preset, --name and --fmi-version",
}


def check_mode(parser: argparse.ArgumentParser, argv: list[str]) -> str:
    """The mode argv asks for; an option that does nothing in it is refused (TableError)."""
    from .table import TableError

    given = given_options(parser, argv)
    modes = [m for m in MODES[:-1] if m in given]
    if len(modes) > 1:
        raise TableError(f"{' and '.join(_MODE_FLAGS[m] for m in modes)}: give one of them")
    mode = modes[0] if modes else "build"
    names = {a.dest: (a.option_strings[-1] if a.option_strings else a.dest.upper()) for a in parser._actions}
    extra = sorted(given - MODE_OPTIONS[mode])
    if extra:
        verb, it = ("does", "it") if len(extra) == 1 else ("do", "them")
        raise TableError(
            f"{', '.join(names.get(d, d) for d in extra)} {verb} nothing with "
            f"{_MODE_FLAGS.get(mode, 'a MODEL to build')} ({_MODE_TAKES[mode]}); drop {it}"
        )
    return mode


def main(argv: list[str] | None = None) -> int:
    """`fmu-build`: its exit code (EPILOG); into a closed pipe it ends quietly with 141."""
    return run_main("fmu-build", lambda session: _main(argv, session), interrupted="interrupted; nothing written")


def _main(argv: list[str] | None, session) -> int:
    parser = _parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(argv)
    session.debug = debug_enabled(args)
    mode = check_mode(parser, argv)
    if mode == "validate":
        return _validate(args.validate)
    if mode == "list":
        return _list(args.model)
    if mode == "reference":
        return _reference(args.output)
    if mode == "diagram":
        return _diagram(args.model, args.diagram)
    if mode == "mechanics":
        from .mechanics import build_from_cli

        return build_from_cli(args)
    if not args.model:
        parser.error("give a MODEL to build (or --list, --validate); see --help")
    import warnings

    from .build import StepWarning, build_fmu, find_table, parse_assignment
    from .table import TableError

    table = find_table(args.model)
    if args.oil and args.preset:
        raise TableError("--oil and --preset both choose a preset: give one of them")
    preset = None
    if args.oil or args.preset:  # either spelling of an oil, as cosim --oil takes it
        option, text = ("--oil", args.oil) if args.oil else ("--preset", args.preset)
        preset = resolve_preset(text, table.presets, table.name, option)
    values = dict(parse_assignment(text, table) for text in args.assignments)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", StepWarning)
        path = build_fmu(
            table.path, args.output, values=values, preset=preset, fmu_name=args.name, fmi_version=args.fmi_version
        )
    for warning in caught:
        print(f"fmu-build: warning: {warning.message}", file=sys.stderr)
    from fmpy import read_model_description

    print(f"{path}  (GUID {read_model_description(str(path), validate=False).guid})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
