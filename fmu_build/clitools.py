"""What the two command-line tools (``fmu-build`` and ``cosim``) share: how a command ends
(one message and the exit code of its error, a closed pipe quietly, ``--debug`` for the
traceback), ``--version``, and what ``--oil`` means. Imports nothing heavy (``cosim --help``
loads this module)."""

from __future__ import annotations

import argparse
import os
import re
import sys

from .errors import EXIT_CLOSED_PIPE, HydrocosimError, InputError, exit_code_of

DEBUG_ENV = "HYDROCOSIM_DEBUG"
DEBUG_HELP = f"on an error, show the Python traceback too (also: environment {DEBUG_ENV}=1)"


def package_version() -> str:
    """The installed hydrocosim distribution's version (its package metadata)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("hydrocosim")
    except PackageNotFoundError:  # run from a source tree that was never installed
        return "unknown (not installed)"


class _VersionAction(argparse.Action):
    """``--version``: the package metadata is read only when asked for (reading it costs more
    than building the whole parser, and every command starts by building it)."""

    def __init__(self, *args, prog_name: str = "", **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.prog_name = prog_name

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        print(f"{self.prog_name} (hydrocosim) {package_version()}")
        parser.exit()


def add_version_and_debug(parser, prog: str, debug: bool = True) -> None:
    """``--version`` and ``--debug`` on a parser. ``--debug`` defaults to SUPPRESS so a
    sub-command's parser does not reset the value the top-level one parsed."""
    if prog:
        parser.add_argument(
            "--version",
            action=_VersionAction,
            nargs=0,
            default=argparse.SUPPRESS,
            prog_name=prog,
            help="print the installed hydrocosim version and exit",
        )
    if debug:
        parser.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help=DEBUG_HELP)


def debug_enabled(args=None) -> bool:
    env = os.environ.get(DEBUG_ENV, "").strip().lower()
    return bool(getattr(args, "debug", False)) or env not in ("", "0", "false", "no")


def given_options(parser, argv: list[str]) -> set[str]:
    """The dests of the options argv gives explicitly, a default value too (what a mode
    check needs: ``--method rk4`` without the monolithic coupling is refused all the same).
    Parses argv once more with every default suppressed; set_defaults values are no options."""
    saved = [(a, a.default) for a in parser._actions]
    try:
        for a, _ in saved:
            a.default = argparse.SUPPRESS
        ns, _ = parser.parse_known_args(argv)
    finally:
        for a, default in saved:
            a.default = default
    return set(vars(ns)) - set(parser._defaults) - {"debug", "help", "version"}


class Session:
    """What run_main needs to know from the command it runs: ``debug`` (set once the
    options are parsed)."""

    debug = False


# C0 and C1 control characters, DEL: terminal escapes and line breaks a message may carry
# from a user's file (a constraint's reason, an FMU's log)
_CONTROL = re.compile("[\x00-\x08\x0b-\x1f\x7f-\x9f]")
_CONTROL_OR_BREAK = re.compile("[\x00-\x1f\x7f-\x9f]")


def printable(message: str, one_line: bool) -> str:
    """``message`` with every control character written as its Python escape (``\\x1b``,
    ``\\n``), so text from someone else's file can neither drive the terminal nor forge a line
    of output; ``one_line=False`` keeps line breaks and tabs (a compiler's output)."""
    pattern = _CONTROL_OR_BREAK if one_line else _CONTROL
    return pattern.sub(lambda m: m.group().encode("unicode_escape").decode("ascii"), message)


def run_main(prog: str, body, interrupted: str = "interrupted") -> int:
    """``body(session)``'s exit code. A hydrocosim error ends it with one line on stderr,
    ``PROG: LABEL: message``, and the exit code of its class (fmu_build.errors); Ctrl-C
    with ``PROG: <interrupted>`` and 130; a closed stdout quietly with 141. With --debug
    (or HYDROCOSIM_DEBUG=1) the traceback is printed before the message."""
    session = Session()
    session.debug = debug_enabled()

    def guarded() -> int:
        try:
            return body(session)
        except HydrocosimError as e:
            if session.debug:
                import traceback

                traceback.print_exc()
            print(f"{prog}: {e.label}: {printable(str(e), one_line=isinstance(e, InputError))}", file=sys.stderr)
            return exit_code_of(e)
        except KeyboardInterrupt:
            if session.debug:
                import traceback

                traceback.print_exc()
            print(f"{prog}: {interrupted}", file=sys.stderr)
            return exit_code_of(KeyboardInterrupt())

    return quiet_on_closed_pipe(guarded)


def quiet_on_closed_pipe(run) -> int:
    """run()'s exit code; output piped into a reader that stops early (``| head``) ends
    quietly with 141 (128 + SIGPIPE), as a C tool killed by SIGPIPE would: whether the
    pipe breaks while the command prints, in its last flush, or after --help/--version.
    stdout and stderr then point to /dev/null, so the interpreter's own flush at exit
    (of text still buffered) raises nothing either. Both CLIs use it."""
    try:
        try:
            return run()
        finally:
            sys.stdout.flush()  # a closed pipe shows here (also after --help), not at interpreter exit
            sys.stderr.flush()
    except BrokenPipeError:
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            for stream in (sys.stdout, sys.stderr):
                os.dup2(devnull, stream.fileno())
            os.close(devnull)
        except (OSError, ValueError):
            pass
        return EXIT_CLOSED_PIPE


def _percent(text: str) -> float | None:
    try:
        return float(text)
    except ValueError:
        return None


def resolve_preset(text: str, presets, model: str = "", option: str = "--oil") -> str:
    """The preset of ``presets`` (a model table's preset names) that ``text`` names: a
    preset's own name, or one of its oils by entrained-air percent in either spelling
    (``4.4``, ``oil-4.4``, ``4.40``). Otherwise one InputError naming the allowed oils
    (and any other presets), so ``--oil`` means the same in fmu-build and cosim."""
    from .table import TableError

    presets = list(presets)
    text = str(text).strip()
    if text in presets:
        return text
    air = _percent(text[4:] if text.startswith("oil-") else text)
    oils = {p: _percent(p[4:]) for p in presets if p.startswith("oil-")}
    if air is not None:
        for name, value in oils.items():
            if value is not None and value == air:
                return name
    shown = f"oil-{air:g}" if air is not None else text
    allowed = ", ".join(p[4:] for p in oils) or "none"
    others = [p for p in presets if p not in oils]
    where = f" for model {model}" if model else ""
    message = (
        f"{option} {text}: unknown preset {shown!r}{where}; allowed: {allowed} (percent entrained air; "
        f"also spelled {', '.join(oils) or 'oil-N'})"
    )
    if others:
        message += f"; other presets: {', '.join(others)}"
    raise TableError(message)


__all__ = [
    "run_main",
    "given_options",
    "quiet_on_closed_pipe",
    "resolve_preset",
    "package_version",
    "add_version_and_debug",
    "debug_enabled",
    "DEBUG_ENV",
]
