"""The option values the `cosim` commands share, parsed into what the API takes: --set,
--input, comma-separated numbers, --oil/--oils; and a run's report. Used by cosim/cli/main.py
and the modules whose commands it dispatches to (coupling_studies, ssp), so none of them
imports cli.py. Bad values raise CosimError (exit 2)."""

from __future__ import annotations

import argparse
import difflib
import sys

from cosim.errors import CosimError

EXAMPLE_PREFIX = "example:"  # --input example:NAME: models/example_NAME.csv, shipped with the package


def seconds(text: str) -> float:
    """An option's value in seconds: a plain number (argparse type: a unit is refused with the hint)."""
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a number of seconds: give seconds as a plain number, e.g. 2, 0.5 or 1e-3"
        ) from None


def unknown_options(extras: list[str], parser: argparse.ArgumentParser) -> str:
    """The message for arguments the command does not take, with the closest options it has."""
    options = [o for a in parser._actions for o in a.option_strings if o.startswith("--")]
    hints = []
    for extra in extras:
        name = extra.split("=", 1)[0]
        close = difflib.get_close_matches(name, options, n=1, cutoff=0.6) if name.startswith("-") else []
        if close:
            hints.append(f"{name}: did you mean {close[0]}?")
    return f"unrecognized arguments: {' '.join(extras)}" + (f" ({'; '.join(hints)})" if hints else "")


def parse_set(items: list[str]) -> dict[str, float]:
    """``--set NAME=VALUE`` (repeatable) → {NAME: value}."""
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


def example_inputs() -> dict[str, object]:
    """The shipped example command files: {NAME: path} for ``--input example:NAME``."""
    from hydrocosim_models import MODELS_DIR

    return {p.stem[len("example_") :]: p for p in sorted(MODELS_DIR.glob("example_*.csv"))}


def input_file(item: str):
    """The CSV file an --input names: a path, or ``example:NAME`` for a shipped example."""
    if not item.startswith(EXAMPLE_PREFIX):
        return item
    name = item[len(EXAMPLE_PREFIX) :]
    known = example_inputs()
    if name not in known:
        allowed = ", ".join(EXAMPLE_PREFIX + k for k in known) or "none"
        raise CosimError(f"--input {item}: no such shipped example; allowed: {allowed}")
    return known[name]


def parse_inputs(items: list[str]):
    """``--input`` items → Commands (None: the model's default input). Each item is
    VALVE=SIGNAL, or one CSV file (a path or example:NAME) on its own."""
    from cosim.machine.inputs import Commands, parse_signal, read_commands_csv

    if not items:
        return None
    signals, csv_files = {}, [i for i in items if "=" not in i]
    if csv_files:
        if len(items) > 1:
            raise CosimError("--input: a CSV file cannot be combined with other inputs")
        return read_commands_csv(input_file(csv_files[0]))
    for item in items:
        valve, sig = parse_signal(item)
        signals[valve] = sig
    return Commands(signals)


def parse_floats(text: str, what: str) -> list[float]:
    """``1e-4,2e-4`` → [1e-4, 2e-4]; ``what`` names the option in the message."""
    try:
        return [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise CosimError(f"{what} {text!r}: expected comma-separated numbers") from None


def model_presets(model) -> tuple[list[str], str]:
    """(preset names, model name) of the hydraulics FMU the model file's [cosim] table builds;
    ([], "") when it names none (a run then needs --fmu, which says so itself)."""
    from cosim.api import load_machine
    from fmu_build.build import find_table

    _, binding, _ = load_machine(model)
    source = binding.fmu_model()
    if source is None:
        return [], ""
    table = find_table(source)
    return list(table.presets), table.name


def resolve_oils(texts: list[str], model, option: str) -> list[str]:
    """--oil/--oils values, either spelling (4.4 or oil-4.4), as the model's preset names;
    one message listing the allowed ones otherwise (the same rule as fmu-build --oil)."""
    from fmu_build.clitools import resolve_preset

    presets, name = model_presets(model)
    if not presets and not name:
        return list(texts)
    return [resolve_preset(t, presets, name, option) for t in texts]


def report_run(result) -> int:
    """Print a run's summary and files (stdout), its stop reason (stderr); the exit code:
    0, or the stop's exit code: 3 if it diverged, 4 if an FMU crashed (fmu_build.errors)."""
    from cosim.run.envelope import exit_code
    from cosim.stepping.master import format_summary

    print(format_summary(result.summary))
    print("files: " + ", ".join(str(p) for p in result.files.values()))
    if result.error is not None:
        print(f"cosim: {result.error}", file=sys.stderr)
    return exit_code(result)


__all__ = [
    "parse_set",
    "parse_inputs",
    "parse_floats",
    "input_file",
    "example_inputs",
    "model_presets",
    "resolve_oils",
    "report_run",
    "EXAMPLE_PREFIX",
]
