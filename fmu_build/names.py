"""The one rule for strings that reach generated code.

Anything a user's file names (a circuit, node, component or interface variable, a
modelIdentifier, a mechanics body) ends up as a C identifier, inside a C string literal,
as an XML attribute and sometimes as a file name. Such files are shared between people,
so they are input from someone else: nothing in them may become code.

- **Names** (anything used as an identifier or part of a variable name) must match one
  grammar, checked here and only here: ASCII identifier segments, optionally joined by
  dots, with a length limit, and not a C keyword, a reserved C identifier or a name of the
  FMI API. ``check_identifier`` is for a single segment (a modelIdentifier, a node or
  component name, a component type); ``check_variable_name`` for a public FMI name: the
  structured convention of FMI 2.0.4 section 2.2.9 (``lift.pA``, ``der(lift.pA)``,
  ``'boom joint'.rate``) without escapes, which reaches C only as a string literal;
  ``check_member_designator`` for the ModelData member an ``offsetof`` names
  (``in.lift_x``, ``par[3]``); ``check_file_name`` for a source or header name (an
  ``#include``, a file of the FMU's sources/ folder).
- **Free text** (descriptions, reasons, units, sources) may hold any Unicode that XML 1.0
  can carry; ``check_text`` refuses the rest, and ``c_string_literal`` turns any text
  into a C string literal that cannot end early, start a preprocessor line or form a
  trigraph: every byte outside printable ASCII, and ``\\``, ``"`` and ``?``, is written as
  a three-digit octal escape.

Generated C never puts file text in comments: a comment cannot be escaped (``*/`` ends it).
"""

from __future__ import annotations

import re
from typing import Any

from .errors import InputError

IDENTIFIER_MAX = 64  # characters of one identifier segment (modelIdentifier, node, component)
VARIABLE_NAME_MAX = 128  # characters of a dotted variable name
TEXT_MAX = 4096  # characters of a description, reason, unit or source text

_SEGMENT = r"[A-Za-z_][A-Za-z0-9_]*"
_IDENTIFIER = re.compile(_SEGMENT)
# FMI 2.0.4 2.2.9: B-name = nondigit {digit|nondigit} | Q-name; Q-char without escapes
_Q_NAME = r"'[A-Za-z0-9_!#$%&()*+,\-./:;<>=?@\[\]^{}|~ ]+'"
_INDICES = r"(?:\[[0-9]+(?:,[0-9]+)*\])?"
_B_NAME = rf"(?:{_SEGMENT}|{_Q_NAME}){_INDICES}"
_STRUCTURED = rf"{_B_NAME}(?:\.{_B_NAME})*"
_VARIABLE_NAME = re.compile(rf"{_STRUCTURED}|der\({_STRUCTURED}(?:,[0-9]+)?\)")
_MEMBER = re.compile(rf"{_SEGMENT}(?:\[[0-9]+\])*(?:\.{_SEGMENT}(?:\[[0-9]+\])*)*")
_FILE_SEGMENT = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.+-]*")
FILE_NAME_MAX = 255  # characters of a source or header name (its relative path)

# C11 keywords and the C99/C11 spellings compilers also reserve; a modelIdentifier or any name
# pasted into C must not be one of these.
C_KEYWORDS = frozenset(
    """
auto break case char const continue default do double else enum extern float for goto if
inline int long register restrict return short signed sizeof static struct switch typedef
union unsigned void volatile while _Alignas _Alignof _Atomic _Bool _Complex _Generic
_Imaginary _Noreturn _Static_assert _Thread_local asm typeof bool true false
""".split()
)

# Names of the standard C library and of the runtime the FMU links: as a modelIdentifier
# (a macro token and the binary's name) they would collide with a function of the FMU.
_RESERVED_NAMES = frozenset(
    """
main exit abort malloc calloc realloc free memcpy memset strlen printf fprintf sprintf
snprintf system errno stdin stdout stderr NULL
""".split()
)


class UnsafeNameError(InputError, ValueError):
    """A name or text from a user's file that cannot reach generated code."""


def _where(what: str) -> str:
    return f"{what}: " if what else ""


def _check_str(value: object, what: str) -> str:
    if not isinstance(value, str):
        raise UnsafeNameError(f"{_where(what)}must be a string, got {type(value).__name__} {value!r}")
    return value


def _is_reserved_segment(segment: str) -> str | None:
    """Why ``segment`` may not be used as a C name, or None."""
    if segment in C_KEYWORDS:
        return "a C keyword"
    if segment in _RESERVED_NAMES:
        return "a name of the C library"
    if segment.startswith("__") or re.match(r"_[A-Z]", segment):
        return "reserved by the C standard (starts with __ or _ and a capital)"
    if re.match(r"fmi[23]?[A-Z_]", segment) or segment.lower() in ("fmi", "fmi2", "fmi3"):
        return "in the FMI API's namespace (fmi, fmi2…, fmi3…)"
    return None


def check_identifier(value: object, what: str = "", max_length: int = IDENTIFIER_MAX) -> str:
    """``value`` as a C identifier segment, or UnsafeNameError naming ``what`` and the rule."""
    text = _check_str(value, what)
    rule = (
        f"a C identifier: a letter or _, then letters, digits or _, at most {max_length} characters, "
        "not a C keyword or an FMI name"
    )
    if not text:
        raise UnsafeNameError(f"{_where(what)}is empty; it must be {rule}")
    if len(text) > max_length:
        raise UnsafeNameError(f"{_where(what)}has {len(text)} characters; it must be {rule}")
    if not _IDENTIFIER.fullmatch(text):
        raise UnsafeNameError(f"{_where(what)}{text!r} is not {rule}")
    why = _is_reserved_segment(text)
    if why:
        raise UnsafeNameError(f"{_where(what)}{text!r} is {why}; it must be {rule}")
    return text


def check_variable_name(value: object, what: str = "", max_length: int = VARIABLE_NAME_MAX) -> str:
    """``value`` as a public FMI variable name (structured convention): identifier segments
    joined by dots (``lift.pA``), a segment optionally quoted (``'boom joint'``: letters,
    digits, space and ``_!#$%&()*+,-./:;<>=?@[]^{}|~``) or indexed (``x[2]``), the whole
    optionally ``der(name)`` or ``der(name,order)``."""
    text = _check_str(value, what)
    rule = (
        f"an FMI variable name: identifiers (letters, digits, _; not starting with a digit) or "
        f"'quoted names' (no quote, backslash, control or non-ASCII character) joined by dots, "
        f"optionally der(...), at most {max_length} characters"
    )
    if not text:
        raise UnsafeNameError(f"{_where(what)}is empty; it must be {rule}")
    if len(text) > max_length:
        raise UnsafeNameError(f"{_where(what)}has {len(text)} characters; it must be {rule}")
    if not _VARIABLE_NAME.fullmatch(text):
        raise UnsafeNameError(f"{_where(what)}{text!r} is not {rule}")
    return text


def check_member_designator(value: object, what: str = "", max_length: int = VARIABLE_NAME_MAX) -> str:
    """``value`` as the ModelData member an ``offsetof`` or ``m->`` names: identifiers joined by
    dots, each optionally indexed by constants (``in.lift_x``, ``par[3]``); no C keyword."""
    text = _check_str(value, what)
    rule = (
        f"a ModelData member designator: identifiers joined by dots, each optionally indexed "
        f"([3]), at most {max_length} characters"
    )
    if len(text) > max_length:
        raise UnsafeNameError(f"{_where(what)}has {len(text)} characters; it must be {rule}")
    if not _MEMBER.fullmatch(text):
        raise UnsafeNameError(f"{_where(what)}{text!r} is not {rule}")
    keywords = [seg for seg in re.findall(_SEGMENT, text) if seg in C_KEYWORDS]
    if keywords:
        raise UnsafeNameError(f"{_where(what)}{text!r} holds the C keyword {keywords[0]!r}; it must be {rule}")
    return text


def check_file_name(value: object, what: str = "", max_length: int = FILE_NAME_MAX) -> str:
    """``value`` as a relative source or header name: segments of letters, digits and ``_.+-``
    (not starting with ``.`` or ``-``) joined by ``/``; nothing that leaves its folder."""
    text = _check_str(value, what)
    rule = (
        f"a relative file name: letters, digits and _ . + - (not starting with . or -), folders "
        f"joined by /, at most {max_length} characters"
    )
    if not text:
        raise UnsafeNameError(f"{_where(what)}is empty; it must be {rule}")
    if len(text) > max_length:
        raise UnsafeNameError(f"{_where(what)}has {len(text)} characters; it must be {rule}")
    if not all(_FILE_SEGMENT.fullmatch(seg) for seg in text.split("/")):
        raise UnsafeNameError(f"{_where(what)}{text!r} is not {rule}")
    return text


# a character outside XML 1.0's Char production (control characters other than tab, newline
# and carriage return; surrogates; U+FFFE, U+FFFF)
_NOT_XML_CHAR = re.compile("[^\t\n\r\x20-\ud7ff\ue000-\ufffd\U00010000-\U0010ffff]")


def check_text(value: object, what: str = "", max_length: int = TEXT_MAX) -> str:
    """Free text (a description, reason, unit, source): any character XML 1.0 allows."""
    text = _check_str(value, what)
    if len(text) > max_length:
        raise UnsafeNameError(f"{_where(what)}has {len(text)} characters; at most {max_length} are allowed")
    bad = _NOT_XML_CHAR.search(text)
    if bad:
        raise UnsafeNameError(
            f"{_where(what)}holds the character U+{ord(bad.group()):04X} at position {bad.start()}, "
            "which XML cannot carry (control characters other than tab and newline)"
        )
    return text


# ModelStructure's generated lists (value references or indices, and their kinds): they grow with
# the product of a circuit's outputs and knowns, far past a free text's length, and hold no text
INDEX_LISTS = frozenset({"dependencies", "dependenciesKind"})
INDEX_LIST_MAX = 16_000_000


def check_xml_attributes(root: Any, what: str) -> None:
    """Every attribute value and text of an ElementTree ``root`` (and its children) as free
    text: the last guard before a generated XML file is written, whatever field a generator
    adds (ElementTree escapes markup characters but writes control characters as they are,
    which makes the file unreadable)."""
    for element in root.iter():
        for key, value in element.attrib.items():
            limit = INDEX_LIST_MAX if key in INDEX_LISTS else TEXT_MAX
            check_text(value, f"{what}: {element.tag} {key}", max_length=limit)
        for text in (element.text, element.tail):
            if text is not None:
                check_text(text, f"{what}: text of {element.tag}")


_SAFE_BYTES = frozenset(range(0x20, 0x7F)) - {ord("\\"), ord('"'), ord("?")}


def c_string_literal(text: str) -> str:
    """A C string literal whose bytes at run time are ``text`` encoded as UTF-8.

    Every byte that is not printable ASCII, and ``\\``, ``"`` and ``?`` (trigraphs), becomes a
    three-digit octal escape, which never takes a following digit into it; so no input can
    end the literal, continue a line, or reach the preprocessor."""
    _check_str(text, "text for a C string literal")
    out = ['"']
    for b in text.encode("utf-8", "surrogatepass"):
        out.append(chr(b) if b in _SAFE_BYTES else f"\\{b:03o}")
    out.append('"')
    return "".join(out)


__all__ = [
    "IDENTIFIER_MAX",
    "VARIABLE_NAME_MAX",
    "TEXT_MAX",
    "FILE_NAME_MAX",
    "C_KEYWORDS",
    "UnsafeNameError",
    "check_identifier",
    "check_variable_name",
    "check_member_designator",
    "check_file_name",
    "check_text",
    "check_xml_attributes",
    "c_string_literal",
]
