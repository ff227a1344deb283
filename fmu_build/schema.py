"""The one schema mechanism of hydrocosim's TOML files, on pydantic v2.

Every file a user writes (machine files, circuit files, study files, the component library
and variable tables) is read by ``load`` into a pydantic model whose fields say what each
key is: its type, range, unit and meaning. The model refuses, before anything is built or
run, what its fields do not allow: unknown keys (with a did-you-mean), missing keys, a
bool where a number belongs (TOML ``true`` is not 1), numbers that are not finite (TOML
``1e400`` reads as inf) or out of range, names that cannot reach generated code
(``fmu_build.names``). What depends on several keys (a port on an unknown node) is checked
by the loader after the model, with the same message format through ``fail``:

    FILE: key.path[3].sub: what is wrong; allowed: …

raised as a ``SchemaError`` (an ``InputError``: exit 2, one line, no traceback) or the
loader's own subclass of ``InputError``. The documentation's file references are generated
from the same models (``reference_rows``), so the docs and the checks cannot differ.
"""

from __future__ import annotations

import difflib
import math
import tomllib
import types
import typing
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, Literal, TypeVar

from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    PlainValidator,
    ValidationError,
    model_validator,
)
from pydantic.fields import FieldInfo
from pydantic_core import PydanticUndefined

from .errors import InputError
from .names import check_identifier, check_text, check_variable_name

MAX_STEPS = 10**8  # macro steps a duration / step pair may ask for (time grids are built in memory)


class SchemaError(InputError, ValueError):
    """A TOML file refused by its schema: the message names the file and the key path."""


ErrorFactory = Callable[[str], BaseException]


# ---------------------------------------------------------------- the message format
def key_path(loc: tuple | list) -> str:
    """('nodes', 3, 'V') -> 'nodes[3].V'."""
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            text = str(part)
            if not text.replace("_", "a").isalnum():
                text = f'"{text}"'
            out += f".{text}" if out else text
    return out


def message(file: str | Path, loc: tuple | list | str, what: str, allowed: str | None = None) -> str:
    """The one error text: ``FILE: key.path: what is wrong; allowed: …``."""
    where = loc if isinstance(loc, str) else key_path(loc)
    text = f"{file}: {where}: {what}" if where else f"{file}: {what}"
    return f"{text}; allowed: {allowed}" if allowed else text


def fail(
    file: str | Path, loc: tuple | list | str, what: str, allowed: str | None = None, error: ErrorFactory = SchemaError
) -> typing.NoReturn:
    """Raise the loader's error with the one message format (its ``path`` and ``key`` set when it takes them)."""
    exc = error(message(file, loc, what, allowed))
    try:
        exc.path, exc.key = str(file), loc if isinstance(loc, str) else key_path(loc)
    except AttributeError:
        pass
    raise exc


def did_you_mean(name: str, known) -> str:
    """'; did you mean X?' for the closest of ``known``, or ''."""
    close = difflib.get_close_matches(str(name), [str(k) for k in known], n=3)
    return f"; did you mean {', '.join(close)}?" if close else ""


# ---------------------------------------------------------------- reading files
def read_toml(path: str | Path, error: ErrorFactory = SchemaError, kind: str = "file") -> dict:
    """The TOML document of ``path``; a missing, unreadable or malformed file is one error."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        fail(path, "", f"no such {kind}", error=error)
    except (OSError, UnicodeDecodeError) as e:
        fail(path, "", f"cannot read the {kind}: {e}", error=error)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        fail(path, "", f"not valid TOML: {e}", error=error)
    except RecursionError:
        fail(path, "", "nested too deeply to be a hydrocosim file", error=error)


M = TypeVar("M", bound=BaseModel)


def validate(model: type[M], data: Any, file: str | Path, error: ErrorFactory = SchemaError, loc: tuple = ()) -> M:
    """``data`` as ``model``, or the error of its first defect in the one format."""
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        # an unknown key first (a misspelt key also leaves a required one missing); of a union's errors,
        # one per member, the one that got furthest into the value
        errors = [dict(e, loc=_data_loc(data, e)) for e in exc.errors(include_url=False)]
        first = max(errors, key=lambda e: (e["type"] == "extra_forbidden", len(e["loc"])))
        what, allowed = _explain(model, first)
        fail(file, loc + tuple(first["loc"]), what, allowed, error=error)


def _data_loc(data: Any, err: dict) -> tuple:
    """The error's location as keys and indices of the file: without the member tags of unions."""
    out: list[Any] = []
    current = data
    loc = tuple(err["loc"])
    for n, part in enumerate(loc):
        if isinstance(part, int) and isinstance(current, list) and 0 <= part < len(current):
            current = current[part]
        elif isinstance(current, dict) and part in current:
            current = current[part]
        elif not (n == len(loc) - 1 and err["type"] == "missing"):
            continue  # a union member's tag, not a key of the file
        out.append(part)
    return tuple(out)


def load(path: str | Path, model: type[M], error: ErrorFactory = SchemaError, kind: str = "file") -> M:
    """Read ``path`` and validate it as ``model``."""
    return validate(model, read_toml(path, error, kind), path, error)


def _short(value: Any) -> str:
    text = repr(value)
    return text[:60] + "…" if len(text) > 60 else text


def _got(value: Any) -> str:
    if isinstance(value, bool):
        return f"got {str(value).lower()} (a boolean)"
    if isinstance(value, (dict, list)):
        return f"got a {'table' if isinstance(value, dict) else 'list'}"
    return f"got {_short(value)}"


_RELATIONS = {
    "greater_than": (">", "gt"),
    "greater_than_equal": (">=", "ge"),
    "less_than": ("<", "lt"),
    "less_than_equal": ("<=", "le"),
}


def _explain(model: type[BaseModel], err: dict) -> tuple[str, str | None]:
    """(what is wrong, what is allowed) of one pydantic error."""
    kind, value, ctx = err["type"], err.get("input"), err.get("ctx") or {}
    loc = tuple(err["loc"])
    if kind == "extra_forbidden":
        known = allowed_keys(model, loc[:-1])
        close = did_you_mean(str(loc[-1]), known)
        hint = f" ({close[2:]})" if close else ""
        return f"unknown key {loc[-1]!r}{hint}", ", ".join(known) or None
    if kind == "missing":
        return "missing (required)", None
    if kind in _RELATIONS:
        sign, key = _RELATIONS[kind]
        return f"must be {sign} {ctx[key]:g}, got {value!r}", f"{sign} {ctx[key]:g}"
    not_finite = kind == "value_error" and str(ctx.get("error")).startswith("must be a finite number")
    if kind == "finite_number" or not_finite:
        return f"must be a finite number, {_got(value)}", _number_allowed(model, loc)
    if kind in ("float_type", "float_parsing"):
        return f"must be a number, {_got(value)}", _number_allowed(model, loc)
    if kind in ("int_type", "int_from_float", "int_parsing"):
        return f"must be a whole number, {_got(value)}", f"a whole number {_number_bounds(model, loc)}".strip()
    if kind == "bool_type":
        return f"must be true or false, {_got(value)}", "true, false"
    if kind == "string_type":
        return f"must be a text, {_got(value)}", "a text in quotes"
    if kind in ("list_type", "tuple_type"):
        return f"must be a list, {_got(value)}", "a list [ … ]"
    if kind in ("dict_type", "model_type", "model_attributes_type"):
        return f"must be a table, {_got(value)}", "a table (a [section] or { key = value, … })"
    if kind == "literal_error":
        return f"{_short(value)} is not allowed", str(ctx.get("expected", "")).replace(" or ", ", ")
    if kind in ("too_short", "too_long"):
        bound = ctx.get("min_length") if kind == "too_short" else ctx.get("max_length")
        more = "at least" if kind == "too_short" else "at most"
        return f"has {ctx.get('actual_length')} entries", f"{more} {bound}"
    if kind == "string_pattern_mismatch":
        text = _PATTERNS.get(str(ctx.get("pattern")), "a text of the allowed characters")
        return f"{_short(value)} must be {text}", text
    if kind == "string_too_short":
        return "is empty", "a non-empty text"
    if kind == "value_error":
        return str(ctx.get("error", err["msg"])), None
    return err["msg"], None


def _number_allowed(model: type[BaseModel], loc: tuple) -> str:
    """'a finite number > 0': what the field at ``loc`` takes."""
    return f"a finite number {_number_bounds(model, loc)}".strip()


def _number_bounds(model: type[BaseModel], loc: tuple) -> str:
    """'> 0, ≤ 1e+06': the bounds of the field at ``loc``."""
    bounds = ""
    current: list[Any] = [model]
    for part in loc[:-1]:
        current = [a for t in current for a in _step(t, part)]
    for t in current:
        for m in _unwrap(t):
            f = _field_by_key(m, loc[-1]) if isinstance(m, type) and issubclass(m, BaseModel) else None
            if f is not None:
                bounds = bounds or _bounds(f.annotation, f.metadata)
        for a in _step(t, loc[-1]) if isinstance(loc[-1], int) else []:
            bounds = bounds or _bounds(a, [])
    return bounds


# ---------------------------------------------------------------- walking models
def _unwrap(annotation: Any) -> list[Any]:
    """The model classes, element types or value types an annotation may hold."""
    origin = typing.get_origin(annotation)
    if origin is Annotated:
        return _unwrap(typing.get_args(annotation)[0])
    if origin in (typing.Union, types.UnionType):
        return [t for a in typing.get_args(annotation) for t in _unwrap(a)]
    return [annotation]


def _step(annotation: Any, part: Any) -> list[Any]:
    out = []
    for t in _unwrap(annotation):
        origin = typing.get_origin(t)
        if isinstance(t, type) and issubclass(t, BaseModel) and isinstance(part, str):
            f = _field_by_key(t, part)
            if f is not None:
                out.append(f.annotation)
        elif origin in (list, tuple) and isinstance(part, int):
            out += list(typing.get_args(t)[:1])
        elif origin is dict and isinstance(part, str):
            out += list(typing.get_args(t)[1:2])
    return out


def _field_by_key(model: type[BaseModel], key: str) -> FieldInfo | None:
    for name, f in model.model_fields.items():
        if (f.alias or name) == key:
            return f
    return None


def allowed_keys(model: type[BaseModel], loc: tuple) -> list[str]:
    """The keys the table at ``loc`` of ``model`` accepts (for 'unknown key' messages)."""
    current: list[Any] = [model]
    for part in loc:
        current = [a for t in current for a in _step(t, part)]
    keys: list[str] = []
    for t in current:
        for m in _unwrap(t):
            if isinstance(m, type) and issubclass(m, BaseModel):
                keys += [f.alias or n for n, f in m.model_fields.items() if f.alias or n not in keys]
    return list(dict.fromkeys(keys))


# ---------------------------------------------------------------- the shared building blocks
class Table(BaseModel):
    """A TOML table: unknown keys refused, no type coercion (a bool is not a number), finite floats."""

    # defer_build: each schema is built when first used, not at import (a run reads two of them)
    model_config = ConfigDict(
        extra="forbid", strict=True, allow_inf_nan=False, populate_by_name=True, frozen=True, defer_build=True
    )


def _as_float(value: Any) -> Any:
    # TOML integers are numbers too; bools stay bools (and are refused by strict float)
    return float(value) if isinstance(value, int) and not isinstance(value, bool) else value


def _finite(value: float) -> float:
    if not math.isfinite(value):
        raise ValueError(f"must be a finite number, got {value!r}")
    return value


_PATTERNS: dict[str, str] = {}


def pattern(regex: str, text: str) -> Any:
    """A text matching ``regex``; ``text`` says in words what it is (for messages and the docs)."""
    _PATTERNS[regex] = text
    return Annotated[str, Field(pattern=regex)]


Number = Annotated[float, BeforeValidator(_as_float), AfterValidator(_finite)]


def _scalar(value: Any) -> Any:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"must be a number, {_got(value)}; allowed: a finite number")
    return _finite(value) if isinstance(value, float) else value


# a number kept as the file wrote it (a TOML integer stays an int: an Integer variable's start)
Scalar = Annotated[int | float, PlainValidator(_scalar)]
Positive = Annotated[Number, Field(gt=0)]
NonNegative = Annotated[Number, Field(ge=0)]
Count = Annotated[int, Field(ge=1)]


def _name_check(check: Callable[..., str]) -> Callable[[Any], str]:
    def run(value: Any) -> str:
        try:
            return check(value)
        except InputError as e:  # the rule's own words, without a second location
            raise ValueError(str(e).replace("; it must be ", "; allowed: ", 1)) from None

    return run


Identifier = Annotated[str, AfterValidator(_name_check(check_identifier))]
VariableName = Annotated[str, AfterValidator(_name_check(check_variable_name))]


def _public_name(value: Any) -> str:
    """A variable name, or the derivative of one: ``der(lift.pA)``."""
    if isinstance(value, str) and value.startswith("der(") and value.endswith(")"):
        check_variable_name(value[4:-1])
        return value
    return check_variable_name(value)


PublicName = Annotated[str, AfterValidator(_name_check(_public_name))]
Text = Annotated[str, AfterValidator(_name_check(check_text))]
Name = Annotated[str, Field(min_length=1), AfterValidator(_name_check(check_text))]


def doc(meaning: str, unit: str = "", default_text: str = "", **kw: Any) -> Any:
    """A field with its documentation: meaning, unit, and what an absent key means."""
    extra = {k: v for k, v in (("unit", unit), ("default_text", default_text)) if v}
    return Field(description=meaning, json_schema_extra=extra or None, **kw)


class DefaultExperiment(Table):
    """[... .default_experiment] of an FMU: the run a tool offers by default."""

    start_time: Number = doc("start of the run", "s", "0", default=0.0)
    stop_time: Number | None = doc("end of the run, after start_time", "s", "the tool's choice", default=None)
    step_size: Positive | None = doc(
        "communication step, at most the run's length", "s", "the tool's choice", default=None
    )
    tolerance: Positive | None = doc("relative tolerance of the integration", "", "the tool's choice", default=None)

    @model_validator(mode="after")
    def _sensible(self) -> DefaultExperiment:
        if self.stop_time is not None and self.stop_time <= self.start_time:
            raise ValueError(f"stop_time = {self.stop_time:g} must be after start_time = {self.start_time:g}")
        if (
            self.stop_time is not None
            and self.step_size is not None
            and self.step_size > self.stop_time - self.start_time
        ):
            raise ValueError(
                f"step_size = {self.step_size:g} s is longer than the run ({self.stop_time - self.start_time:g} s)"
            )
        return self


def check_steps(duration: float, step: float, file: str | Path, loc: str, error: ErrorFactory = SchemaError) -> None:
    """A run of ``duration`` in steps of ``step`` must have at most MAX_STEPS steps."""
    if duration / step > MAX_STEPS:
        fail(
            file,
            loc,
            f"a duration of {duration:g} s in steps of {step:g} s is {duration / step:.3g} steps",
            f"at most {MAX_STEPS:.0e} steps (a longer step or a shorter duration)",
            error=error,
        )


# ---------------------------------------------------------------- documentation
def _type_text(annotation: Any) -> str:
    parts = []
    for t in _unwrap(annotation):
        origin = typing.get_origin(t)
        if t is type(None):
            continue
        if origin is Literal:
            parts.append(" | ".join(f"`{a!r}`".replace("'", '"') for a in typing.get_args(t)))
        elif origin in (list, tuple):
            inner = typing.get_args(t)
            parts.append(f"list of {_type_text(inner[0]) if inner else 'values'}")
        elif origin is dict:
            parts.append("table")
        elif isinstance(t, type) and issubclass(t, BaseModel):
            parts.append("table")
        elif t is float:
            parts.append("number")
        elif t is int:
            parts.append("whole number")
        elif t is bool:
            parts.append("true/false")
        elif t is str:
            parts.append("text")
        else:
            parts.append(getattr(t, "__name__", str(t)))
    return " or ".join(dict.fromkeys(parts))


def _bounds(annotation: Any, metadata: list) -> str:
    """'> 0', '≥ 0 ≤ 1': the numeric bounds a field's annotation or metadata carries."""
    found: list[Any] = list(metadata)
    stack = [annotation]
    while stack:
        t = stack.pop()
        origin = typing.get_origin(t)
        if origin is Annotated:
            args = typing.get_args(t)
            stack.append(args[0])
            for m in args[1:]:
                found += list(m.metadata) if isinstance(m, FieldInfo) else [m]
        elif origin in (typing.Union, types.UnionType):
            stack += list(typing.get_args(t))
    out = []
    for m in found:
        for attr, sign in (("gt", ">"), ("ge", "≥"), ("lt", "<"), ("le", "≤")):
            if getattr(m, attr, None) is not None:
                out.append(f"{sign} {getattr(m, attr):g}")
    return ", ".join(dict.fromkeys(out))


def _toml(value: Any) -> str:
    """A default as it would be written in the file."""
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, float):
        return f"{value:g}"
    return repr(value)


def reference_rows(model: type[BaseModel]) -> list[tuple[str, str, str, str, str]]:
    """(key, type, unit, required or default, meaning) of every field of ``model``, for the docs."""
    rows = []
    for name, f in model.model_fields.items():
        extra = f.json_schema_extra if isinstance(f.json_schema_extra, dict) else {}
        required = f.is_required()
        default = (
            "required"
            if required
            else str(
                extra.get("default_text")
                or ("" if f.default is None or f.default is PydanticUndefined else _toml(f.default))
            )
        )
        meaning = f.description or ""
        bounds = _bounds(f.annotation, f.metadata)
        if bounds and bounds not in meaning:
            meaning = f"{meaning} ({bounds})" if meaning else bounds
        rows.append((f.alias or name, _type_text(f.annotation), str(extra.get("unit", "")), default, meaning))
    return rows


__all__ = [
    "SchemaError",
    "MAX_STEPS",
    "key_path",
    "message",
    "fail",
    "did_you_mean",
    "read_toml",
    "validate",
    "load",
    "allowed_keys",
    "Table",
    "pattern",
    "Number",
    "Scalar",
    "Positive",
    "NonNegative",
    "Count",
    "Identifier",
    "VariableName",
    "PublicName",
    "Text",
    "Name",
    "doc",
    "DefaultExperiment",
    "check_steps",
    "reference_rows",
]
