"""MkDocs hook: the generated parts of the documentation site.

A page asks for a generated block with an HTML comment on a line of its own,
``<!-- generate: NAME -->``; at build time this hook replaces it with Markdown made
from the code itself, so the reference can never fall behind:

- ``cli``: every command and option of ``cosim`` (``cosim.cli.main.build_parser()``) and
  ``fmu-build`` (``fmu_build.cli._parser()``), walked from the argparse parsers;
- ``model-file``: every key of a multibody model file and of its ``[cosim]`` table,
  from the schemas the validators use (the fmu_build.schema classes of
  ``cosim.multibody.model_schema`` and ``cosim.machine.binding_schema``);
- ``study-file``: every key of a study file, from ``cosim.study.schema``;
- ``fmu-variables``: every variable of every registered hydraulics model, of the shipped
  controller tables (``models/controllers/``) and of the crane's mechanics FMU, with unit, range and meaning, from the variable tables the
  FMU builder uses (``fmu_build.build.find_table``, ``fmu_build.mechanics``);
- ``benchmarks [RECORD]``: the tables of the benchmark scripts' JSON records in
  ``scripts/results/*.json`` (written by ``python scripts/bench*.py``), or of one of them.

On GitHub the same pages show the comment's surrounding text, which says where the
generated content comes from. ``python docs/_hooks/reference.py NAME [ARGUMENT]`` prints a block.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
# A generated block: its start line, the text generated last time (committed, so the page reads
# on a code host too) and its end line; expand() writes the block anew between the two.
MARKER = re.compile(
    r"^<!-- generate: ([a-z-]+)(?: ([A-Za-z0-9_.-]+))? -->\n(?:.*?^<!-- end generate -->$)?", re.MULTILINE | re.DOTALL
)
END = "<!-- end generate -->"


def _cell(text) -> str:
    return " ".join(str(text).split()).replace("|", "\\|")


def _table(head: tuple[str, ...], rows: list[tuple]) -> list[str]:
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    out += ["| " + " | ".join(_cell(c) for c in row) + " |" for row in rows]
    return out + [""]


# ---------------------------------------------------------------- CLI
def _help_text(action: argparse.Action, parser: argparse.ArgumentParser) -> str:
    text = action.help or ""
    if text == argparse.SUPPRESS:
        return ""
    params = dict(vars(action), prog=parser.prog)
    for name in list(params):
        if params[name] is argparse.SUPPRESS:
            del params[name]
    if params.get("choices") is not None:
        params["choices"] = ", ".join(map(str, params["choices"]))
    try:
        return text % params
    except (KeyError, TypeError, ValueError):
        return text.replace("%%", "%")


def _argument(action: argparse.Action) -> str:
    if action.nargs == 0:
        return ""
    if action.choices is not None and not isinstance(action, argparse._SubParsersAction):
        return " | ".join(f"`{c}`" for c in action.choices)
    metavar = action.metavar or (action.dest.upper() if action.option_strings else action.dest)
    if isinstance(metavar, tuple):
        metavar = " ".join(metavar)
    text = f"`{metavar}`"
    if action.nargs in ("*", "+"):
        text += " …"
    return text


def _default(action: argparse.Action) -> str:
    if action.nargs == 0 or action.default in (None, argparse.SUPPRESS, [], False):
        return ""
    return f"`{action.default}`"


def _subcommands(parser: argparse.ArgumentParser) -> list[tuple[str, str, argparse.ArgumentParser]]:
    out = []
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            helps = {a.dest: a.help for a in action._choices_actions}
            seen = set()
            for name, sub in action.choices.items():
                if id(sub) in seen:  # an alias
                    continue
                seen.add(id(sub))
                out.append((name, helps.get(name) or "", sub))
    return out


def _parser_section(title: str, parser: argparse.ArgumentParser, level: int, help_text: str = "") -> list[str]:
    out = [f"{'#' * level} `{title}`", ""]
    text = help_text or parser.description or ""
    if text:
        out += [text.replace("%%", "%"), ""]
    out += ["```text", parser.format_usage().strip(), "```", ""]
    rows = []
    for action in parser._actions:
        if isinstance(action, (argparse._HelpAction, argparse._SubParsersAction)):
            continue
        if action.help == argparse.SUPPRESS:
            continue
        names = ", ".join(f"`{s}`" for s in action.option_strings) or f"`{action.dest}` (positional)"
        rows.append((names, _argument(action), _default(action), _help_text(action, parser)))
    if rows:
        out += _table(("option", "argument", "default", "meaning"), rows)
    if parser.epilog:
        out += ["```text", parser.epilog.replace("%%", "%").strip(), "```", ""]
    for name, sub_help, sub in _subcommands(parser):
        out += _parser_section(f"{title} {name}", sub, level + 1, sub_help)
    return out


def cli() -> str:
    from cosim.cli import main as cosim_cli
    from fmu_build import cli as fmu_cli

    out = []
    for title, module in (("cosim", cosim_cli), ("fmu-build", fmu_cli)):
        factory = getattr(module, "build_parser", None) or module._parser
        parser = factory()
        commands = _subcommands(parser)
        if commands:
            out += [f"`{title}` commands: " + ", ".join(f"[`{title} {n}`](#{title}-{n})" for n, _, _ in commands), ""]
        out += _parser_section(title, parser, 2)
    return "\n".join(out)


# ---------------------------------------------------------------- model files
def schema_table(model) -> list[str]:
    """The reference table of one schema class (fmu_build.schema): every key the loader accepts."""
    from fmu_build.schema import reference_rows

    return _table(
        ("key", "type", "unit", "required / default", "meaning"),
        [(f"`{k}`", t, unit, default, meaning) for k, t, unit, default, meaning in reference_rows(model)],
    )


def model_file() -> str:
    from cosim.machine.binding_schema import SECTIONS as BINDING_SECTIONS
    from cosim.multibody.model import ARRAY_TABLES, SECTIONS

    out = [
        "## Mechanics tables",
        "",
        "Accepted top-level tables: "
        + ", ".join(f"`[[{t}]]`" if t in ARRAY_TABLES else f"`[{t}]`" for t in SECTIONS)
        + ", and `[cosim]` (below). Any other key is refused. Numbers must be finite; a TOML "
        "boolean is not a number.",
        "",
    ]
    for name, section in SECTIONS.items():
        title = f"[[{name}]]" if name in ARRAY_TABLES else f"[{name}]"
        out += [f"### `{title}`", ""]
        out += schema_table(section)
    out += [
        "## The binding: `[cosim]`",
        "",
        "Read by the co-simulation master (`cosim.machine.binding.parse_binding`); the mechanics reader keeps "
        "it raw. A `[[cosim.actuators]]` entry is either a cylinder (the cylinder keys) or a rotary drive "
        "(the rotary keys), plus the keys both take.",
        "",
    ]
    for name, section in BINDING_SECTIONS.items():
        out += [f"### `{name}`", ""]
        out += schema_table(section)
    return "\n".join(out)


def study_file() -> str:
    from cosim.study.schema import Design, Range, Response, StudyFile

    out = ["#### Top level", ""] + schema_table(StudyFile)
    for title, section in (
        ("`[design]`", Design),
        ("A range in `[factors]`: `NAME = {start, stop, num}`", Range),
        ("`[[responses]]`", Response),
    ):
        out += [f"#### {title}", ""] + schema_table(section)
    return "\n".join(out)


# ---------------------------------------------------------------- FMU variables
def _number(x) -> str:
    return "" if x is None else f"{x:g}"


def _variables(table) -> list[str]:
    out = [f"`{table.name}` (model identifier `{table.identifier}`): {table.description}", ""]
    if table.presets:
        out += [
            "Presets: "
            + "; ".join(
                f"`{n}` ({', '.join(f'{k} = {v:g}' for k, v in p['values'].items())})" for n, p in table.presets.items()
            ),
            "",
        ]
    for causality in ("input", "output", "parameter", "calculatedParameter", "local", "independent"):
        rows = [v for v in table.variables if v.causality == causality]
        if not rows:
            continue
        out += [f"**{causality}** ({len(rows)})", ""]
        out += _table(
            ("name", "type", "unit", "start", "min", "max", "meaning"),
            [
                (f"`{v.name}`", v.type, v.unit or "", _number(v.start), _number(v.min), _number(v.max), v.description)
                for v in rows
            ],
        )
    return out


def fmu_variables() -> str:
    from fmu_build.build import find_table, registered_models
    from fmu_build.mechanics import mechanics_table

    out = []
    for name in sorted(registered_models()):
        out += [f"## `{name}`", ""] + _variables(find_table(name))
    from fmu_build.build import load_model_file

    for path in sorted((ROOT / "models" / "controllers").glob("*.toml")):
        table = load_model_file(path)
        out += [
            f"## `{table.name}` (`models/controllers/{path.name}`)",
            "",
            "A variable table with hand-written C (`fmu_build/c/model.h`), used by "
            "`models/jib_crane_pi.toml` ([systems of FMUs](../system.md)).",
            "",
        ] + _variables(table)
    mech = ROOT / "models" / "jib_crane.toml"
    out += [
        "## The jib crane's mechanics FMU",
        "",
        "`fmu-build --mechanics models/jib_crane.toml` ([Mechanics FMU](../mechanics_fmu.md)).",
        "",
    ]
    out += _variables(mechanics_table(mech).table)
    return "\n".join(out)


# ---------------------------------------------------------------- benchmarks
def _value(v) -> str:
    if isinstance(v, bool) or v is None:
        return "" if v is None else str(v).lower()
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def _flat(data: dict, prefix: str = "") -> dict:
    """Nested dicts as one level of dotted keys; lists of scalars as text."""
    out = {}
    for k, v in data.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        elif isinstance(v, list) and not any(isinstance(x, (dict, list)) for x in v):
            out[f"{prefix}{k}"] = ", ".join(_value(x) for x in v)
        elif not isinstance(v, list):
            out[f"{prefix}{k}"] = v
    return out


def _rows_table(rows: list[tuple[str, dict]], first: str) -> list[str]:
    cols = list(dict.fromkeys(c for _, r in rows for c in r))
    return _table((first, *cols), [(label, *(_value(r.get(c)) for c in cols)) for label, r in rows])


def _record_table(data) -> list[str]:
    """A generic rendering of one benchmark record: the script's own Markdown table when it
    stores one, else each field — a table of rows (a list of records, or a record of records)
    or a list of quantities — with every number as the script wrote it (4 digits)."""
    if isinstance(data, dict) and isinstance(data.get("table"), str):
        return [data["table"], ""]
    if not isinstance(data, dict):
        return [f"`{_value(data)}`", ""]
    out, scalars = [], {}
    for k, v in data.items():
        if k == "machine":
            continue
        if isinstance(v, list) and v and all(isinstance(r, dict) for r in v):
            out += [f"**{k}**", ""] + _rows_table([(str(n + 1), _flat(r)) for n, r in enumerate(v)], "#")
        elif isinstance(v, dict) and v and all(isinstance(r, dict) for r in v.values()):
            out += [f"**{k}**", ""] + _rows_table([(label, _flat(r)) for label, r in v.items()], k)
        elif isinstance(v, dict):
            scalars.update(_flat(v, f"{k}."))
        elif not isinstance(v, list):
            scalars[k] = v
    if scalars:
        out = _table(("quantity", "value"), [(f"`{k}`", _value(v)) for k, v in scalars.items()]) + out
    return out


def benchmarks(record: str | None = None, folder: Path | None = None) -> str:
    """The tables of scripts/results/RECORD.json (or of every record there)."""
    folder = folder or ROOT / "scripts" / "results"
    paths = sorted(folder.glob("*.json")) if folder.is_dir() else []
    if record is not None:
        paths = [path for path in paths if path.stem == record]
    if not paths:
        which = f"`scripts/results/{record}.json`" if record else "benchmark record in `scripts/results/`"
        script = f"`python scripts/{record}.py`" if record else "the scripts (`python scripts/bench.py`, …)"
        return f"*No {which} on this checkout.* Run {script} and rebuild the site; the script writes its JSON there.\n"
    out = []
    for path in paths:
        try:
            data = json.loads(path.read_text())
        except (OSError, ValueError) as e:
            out += [f"## `{path.name}`", "", f"*unreadable: {e}*", ""]
            continue
        if record is None:
            out += [f"## `scripts/results/{path.name}`", ""]
        machine = data.get("machine") if isinstance(data, dict) else None
        if isinstance(machine, dict):
            out += ["Machine: " + ", ".join(f"{k} {v}" for k, v in machine.items()), ""]
        out += _record_table(data)
    return "\n".join(out)


GENERATORS = {
    "cli": cli,
    "model-file": model_file,
    "study-file": study_file,
    "fmu-variables": fmu_variables,
    "benchmarks": benchmarks,
}


def expand(markdown: str) -> str:
    """The page with every ``<!-- generate: NAME -->`` line replaced by its block."""

    def block(match):
        name, argument = match.group(1), match.group(2)
        if name not in GENERATORS:
            raise ValueError(f"unknown generated block {name!r}; known: {', '.join(GENERATORS)}")
        text = GENERATORS[name](argument) if argument else GENERATORS[name]()
        start = f"<!-- generate: {name}{' ' + argument if argument else ''} -->"
        return f"{start}\n{text.rstrip()}\n{END}"

    return MARKER.sub(block, markdown)


def pages() -> list[Path]:
    """The docs pages with generated blocks."""
    docs = Path(__file__).resolve().parents[1]
    return sorted(p for p in docs.rglob("*.md") if MARKER.search(p.read_text()))


def write() -> list[Path]:
    """Regenerate every page's blocks in place; the pages that changed."""
    changed = []
    for page in pages():
        text = page.read_text()
        new = expand(text)
        if new != text:
            page.write_text(new)
            changed.append(page)
    return changed


def on_page_markdown(markdown, page, config, files):  # the MkDocs hook
    return expand(markdown)


if __name__ == "__main__":
    if sys.argv[1:] == ["--write"]:  # python docs/_hooks/reference.py --write
        for page in write():
            print(f"regenerated {page}")
    else:
        print(GENERATORS[sys.argv[1]](*sys.argv[2:]))
