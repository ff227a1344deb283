"""Stated limits on what the `cosim` commands read, checked cheaply before the real work.

A model file is checked before cosim.multibody parses it (``check_model_file``): its
size, the nesting depth of its arrays and inline tables, the length of its dotted
keys, the number of elements of each kind and the presence of the ``[cosim]`` table.
A file beyond a limit is refused at once with one message naming the file, the limit
and its value, instead of a RecursionError from the TOML parser, minutes of parsing
or gigabytes of memory. A commands CSV is refused above ``INPUT_CSV_MAX_BYTES``
(cosim.machine.inputs reads it row by row, so below the limit memory stays ~8 bytes a value).
"""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

from cosim.errors import CosimError

MODEL_FILE_MAX_BYTES = 1 << 20  # 1 MiB: a model file of thousands of bodies still fits
MODEL_MAX_NESTING = 32  # arrays / inline tables inside each other
MODEL_MAX_KEY_PARTS = 32  # a.b.c… parts of one dotted key or table header
MODEL_MAX_ELEMENTS = 1000  # per kind: bodies, joints, markers, actuators, …
ELEMENT_KINDS = ("bodies", "joints", "markers", "spring_dampers", "actuators", "loads", "cut_joints")
INPUT_CSV_MAX_BYTES = 64 << 20  # 64 MiB, about 3 million rows of time,lift.u,tilt.u
MAX_DURATION = 1e6  # s of simulated time of one run (11.6 days): past it, a typo
MIN_STEP = 1e-9  # s: the shortest macro step a file may ask for

# strings and comments (skipped whole, so their brackets do not count) and the brackets
_TOKENS = re.compile(r'"""[\s\S]*?"""|\'\'\'[\s\S]*?\'\'\'|"(?:[^"\\\n]|\\.)*"|\'[^\'\n]*\'|#[^\n]*|[\[\]{}]')
# a chain of dot-joined key parts: tomllib's time grows with the square of their number
_LONG_KEY = re.compile(rf'(?:(?:"[^"\n]*"|\'[^\'\n]*\'|[A-Za-z0-9_-]+)[ \t]*\.[ \t]*){{{MODEL_MAX_KEY_PARTS},}}')


def _mb(n: int) -> str:
    return f"{n / (1 << 20):.3g} MiB"


def check_model_file(path: str | Path, require_cosim: bool = True) -> None:
    """Refuse a model file beyond the stated limits (module text) with a CosimError naming
    the file, the limit and the value found. Files that pass are left to the model reader,
    which reports its own errors (syntax, keys, values)."""
    path = Path(path)
    try:
        st = path.stat()
    except FileNotFoundError:
        raise CosimError(f"model file {path}: no such file") from None
    except OSError as e:
        raise CosimError(f"model file {path}: cannot read it ({e.strerror})") from None
    if not path.is_file():
        raise CosimError(f"model file {path}: not a regular file")
    if st.st_size > MODEL_FILE_MAX_BYTES:
        raise CosimError(
            f"model file {path}: {_mb(st.st_size)} is larger than the limit of "
            f"{_mb(MODEL_FILE_MAX_BYTES)} for a model file"
        )
    try:
        text = path.read_bytes().decode("utf-8")
    except OSError as e:
        raise CosimError(f"model file {path}: cannot read it ({e.strerror})") from None
    except UnicodeDecodeError as e:
        raise CosimError(f"model file {path}: not UTF-8 text (byte {e.start}); a model file is TOML") from None
    depth = deepest = 0
    for m in _TOKENS.finditer(text):
        c = m.group()
        if c in "[{":
            depth += 1
            if depth > deepest:
                deepest = depth
                if deepest > MODEL_MAX_NESTING:
                    line = text.count("\n", 0, m.start()) + 1
                    raise CosimError(
                        f"model file {path}, line {line}: arrays/tables nested more than "
                        f"{MODEL_MAX_NESTING} deep (the limit)"
                    )
        elif c in "]}":
            depth -= 1
    long_key = _LONG_KEY.search(text)
    if long_key:
        line = text.count("\n", 0, long_key.start()) + 1
        raise CosimError(
            f"model file {path}, line {line}: a dotted key with {MODEL_MAX_KEY_PARTS} or more "
            f"parts (the limit is {MODEL_MAX_KEY_PARTS - 1})"
        )
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError:
        return  # the model reader names the syntax error
    except RecursionError:  # a nesting the scan above missed
        raise CosimError(f"model file {path}: nested too deep to read (limit {MODEL_MAX_NESTING})") from None
    for kind in ELEMENT_KINDS:
        items = doc.get(kind)
        if isinstance(items, list) and len(items) > MODEL_MAX_ELEMENTS:
            raise CosimError(
                f"model file {path}: {len(items)} {kind}; the limit is {MODEL_MAX_ELEMENTS} {kind} per model"
            )
    if require_cosim and "cosim" not in doc:
        raise CosimError(f"{path}: the model file has no [cosim] table binding it to an FMU")


def check_input_file_size(path: Path, size: int) -> None:
    if size > INPUT_CSV_MAX_BYTES:
        raise CosimError(
            f"input file {path}: {_mb(size)} is larger than the limit of "
            f"{_mb(INPUT_CSV_MAX_BYTES)} for a commands CSV (about 3 million rows); "
            f"resample the commands more coarsely (they are linear between rows)"
        )


def check_run_length(duration: float, step: float, step_name: str = "macro step") -> tuple[float, float]:
    """(duration, step) as floats, or one CosimError: both finite and > 0, the step within the run."""
    import math

    duration, step = float(duration), float(step)
    if not (math.isfinite(step) and step > 0):
        raise CosimError(f"{step_name} {step:g} s must be > 0")
    if not (math.isfinite(duration) and duration > 0):
        raise CosimError(f"duration {duration:g} s must be > 0")
    if step > duration:
        raise CosimError(
            f"{step_name} {step:g} s is larger than the run ({duration:g} s); allowed: 0 < {step_name} ≤ duration"
        )
    return duration, step


def step_count(duration: float, step: float) -> int:
    """The steps of ``step`` that make a run of ``duration``: the nearest whole number when it
    makes the duration to rounding, else one more step than fits (the run ends at or after it)."""
    import math

    n = int(round(duration / step))
    if abs(n * step - duration) > 1e-9 * duration:
        n = int(math.ceil(duration / step - 1e-9))
    return n
