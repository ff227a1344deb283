#!/usr/bin/env python3
"""Property-based fuzzing of fmu_build's code generation with hostile circuit files (hypothesis).

Every string field of a small circuit file (circuit name, identifier, description and
version; a node's and a component's name and description; an interface name and
description; a state's public name; a constraint's reason; a value's source; a preset's
name and description) is drawn from arbitrary text: control characters, quotes,
backslashes, ``??/`` trigraphs, ``*/``, newlines followed by ``#include``, C code,
non-ASCII. Most examples keep every name plausible (identifiers, FMI quoted names full of
C's delimiters) and draw the free text from what XML can carry, so that they reach the
generators; one field in most examples is drawn from any text. Properties:

- generator level (many examples, no compiler): the circuit is either refused with an
  input error (exit code 2) or its generated C is, outside string literals, the same text
  as that of a harmless baseline circuit (so no input adds code, a preprocessor line or a
  comment's text), every name reaches C as a literal that decodes to it, and
  modelDescription.xml parses and gives every string back unchanged;
- compiler level (``--syntax-examples``): ``gcc -std=c99 -fsyntax-only`` accepts the
  generated sources of accepted examples;
- build level (``--build-examples``, one C compile each): ``fmu-build`` exits 2 with one
  line, or builds an FMU whose modelDescription.xml (fmpy) gives the strings back, whose
  binary holds the C strings' bytes, and whose symbols are those of the baseline build
  (``nm``) with only FMI 2.0 functions exported (``nm -D``).

    python scripts/fuzz_codegen.py --examples 2000 --syntax-examples 50 --build-examples 20 [--seed N]

Prints a JSON report of counts; exits 1 on the first falsified property (hypothesis shows
the minimal circuit file).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import re
import shutil
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

from hypothesis import HealthCheck, given, seed, settings
from hypothesis import strategies as st

from fmu_build.circuit import compile_circuit, library_dir
from fmu_build.errors import InputError, exit_code_of
from fmu_build.table import generate_c
from fmu_build.xml import model_description_xml

LAYER_C = Path(__import__("fmu_build").__file__).parent / "c"

BASELINE = {
    "circuit_name": "codegen-probe",
    "identifier": "codegen_probe",
    "description": "a probe",
    "version": "0.1",
    "node": "a",
    "node_description": "the node",
    "component": "o",
    "component_description": "an orifice",
    "interface": "o_area",
    "interface_description": "its area",
    "state": "a_pressure",
    "reason": "a reason",
    "source": "a source",
    "preset": "p1",
    "preset_description": "a preset",
}
NAME_FIELDS = ("identifier", "node", "component", "interface", "state")

# Fragments an attacker would use, mixed with arbitrary text.
FRAGMENTS = (
    '"',
    "\\",
    "'",
    "??/",
    "??=",
    "?",
    "*/",
    "/*",
    "//",
    "\n",
    "\r",
    "\t",
    "\x00",
    "\x1b[31m",
    "\x7f",
    '\n#include "/etc/passwd"\n',
    '"); int injected_symbol(void) { return 1; } //',
    "*/ int injected_symbol(void) { return 1; } /*",
    "%s%n",
    "der(",
    ")",
    ".",
    "[1]",
    "é",
    "\u2028",
    "\U0001f4a5",
    "\ufffe",
    "\ud7ff",
    "int",
    "fmi2DoStep",
    "__x",
    "a" * 70,
    "x" * 5000,
)


_XML_UNSAFE = [chr(c) for c in range(0x20) if c not in (0x9, 0xA, 0xD)] + ["\ufffe", "\uffff"]
XML_SAFE_FRAGMENTS = tuple(f for f in FRAGMENTS if len(f) < 100 and not any(c in f for c in _XML_UNSAFE))


def hostile_text(xml_safe: bool = False) -> st.SearchStrategy[str]:
    """Attack fragments mixed with arbitrary text; ``xml_safe``: only characters XML 1.0 can carry
    (what a description may hold), so that the text gets past check_text and reaches the generators."""
    if xml_safe:
        chars = st.characters(blacklist_categories=("Cs",), blacklist_characters=_XML_UNSAFE)
        piece = st.one_of(st.sampled_from(XML_SAFE_FRAGMENTS), st.text(chars, max_size=6))
    else:
        piece = st.one_of(
            st.sampled_from(FRAGMENTS),
            st.text(max_size=6),
            st.from_regex(r"[A-Za-z_][A-Za-z0-9_]{0,8}", fullmatch=True),
        )
    return st.lists(piece, min_size=1, max_size=6).map("".join)


def plausible_name(field: str) -> st.SearchStrategy[str]:
    """A name that mostly passes the name rule: the baseline's, an identifier, or for a public
    variable name a quoted name of the characters FMI allows in one (C's delimiters among them)."""
    options = [st.just(BASELINE[field]), st.from_regex(r"[A-Za-z_][A-Za-z0-9_]{0,12}", fullmatch=True)]
    if field in ("interface", "state"):
        q_chars = st.sampled_from([*"_!#$%&()*+,-./:;<>=?@[]^{}|~ ", "*/", "/*", "??/", "??=", "//", "ab", "Z9"])
        options.append(st.lists(q_chars, min_size=1, max_size=12).map(lambda parts: f"'{''.join(parts)}'"))
    return st.one_of(options)


def hostile_name() -> st.SearchStrategy[str]:
    return st.one_of(hostile_text().map(lambda s: f"'{s}'"), hostile_text())


@st.composite
def circuits(draw) -> dict[str, str]:
    """The probe circuit with every free-text field drawn from hostile text XML can carry and
    every name plausible, except (in most examples) one field drawn from any text: so that
    most examples get past the name rule and their free text reaches the generators, and
    each field's refusal is exercised on its own."""
    values = {f: draw(hostile_text(xml_safe=True)) for f in BASELINE if f not in NAME_FIELDS}
    values.update({f: draw(plausible_name(f)) for f in NAME_FIELDS})
    attacked = draw(st.sampled_from((None, *BASELINE)))
    if attacked is not None:
        values[attacked] = draw(hostile_name() if attacked in NAME_FIELDS else hostile_text())
    return {f: values[f] for f in BASELINE}


def toml_string(text: str) -> str:
    """A TOML basic string holding exactly ``text`` (every control character as \\uXXXX)."""
    return '"' + "".join(c if c not in '"\\' and 0x20 <= ord(c) != 0x7F else f"\\u{ord(c):04X}" for c in text) + '"'


def circuit_text(v: dict[str, str]) -> str:
    q = {k: toml_string(x) for k, x in v.items()}
    return f"""[circuit]
name = {q["circuit_name"]}
identifier = {q["identifier"]}
description = {q["description"]}
version = {q["version"]}

[oil]
model = "constant"

[[nodes]]
name = {q["node"]}
V = 0.001
p0 = 50e5
description = {q["node_description"]}

[[components]]
name = "src"
type = "pressure_source"
ports = {{ P = {q["node"]} }}
p = {{ value = 100e5, source = {q["source"]} }}
throttleCoefficient = 1e-7

[[components]]
name = {q["component"]}
type = "orifice"
ports = {{ A = {q["node"]}, B = "tank" }}
area = 2e-6
description = {q["component_description"]}

[[interface]]
name = {q["interface"]}
variable = {toml_string(v["component"] + ".area")}
description = {q["interface_description"]}

[[interface]]
name = {q["state"]}
variable = {toml_string(v["node"] + ".p")}

[[constraints]]
left = "src.p"
op = ">"
right = {toml_string(v["node"] + ".p0")}
reason = {q["reason"]}

[[presets]]
name = {q["preset"]}
description = {q["preset_description"]}
values = {{ {q["interface"]} = 3e-6 }}
"""


# ---------------------------------------------------------------- generator level
_TOKENS = re.compile(r'(/\*.*?\*/)|("(?:[^"\\\n]|\\[0-7]{3}|\\.)*")', re.DOTALL)


def literals(c_text: str) -> list[str]:
    """The decoded string literals of generated C (c_string_literal writes only octal escapes)."""
    out = []
    for _comment, literal in _TOKENS.findall(c_text):
        if literal:
            raw = re.sub(rb"\\([0-7]{3})", lambda m: bytes([int(m.group(1), 8)]), literal[1:-1].encode("ascii"))
            out.append(raw.decode("utf-8"))
    return out


_TRIGRAPHS = {"=": "#", "(": "[", "/": "\\", ")": "]", "'": "^", "<": "{", "!": "|", ">": "}", "-": "~"}


def structure(c_text: str) -> str:
    """The C text as the compiler reads it (C99 translation phases 1-2: trigraphs replaced,
    backslash-newlines spliced), every string literal emptied and the modelIdentifier token
    replaced."""
    text = re.sub(r"\?\?([=(/)'<!>-])", lambda m: _TRIGRAPHS[m.group(1)], c_text).replace("\\\n", "")
    text = _TOKENS.sub(lambda m: m.group(1) or '""', text)
    return re.sub(r"(#define MODEL_IDENTIFIER) \w+", r"\1 ID", text)


def compile_probe(values: dict[str, str], folder: Path):
    """The compiled circuit's table, or None when it is refused as bad input (exit 2)."""
    path = folder / "probe.toml"
    path.write_text(circuit_text(values), encoding="utf-8")
    try:
        return compile_circuit(path).table
    except InputError as e:
        assert exit_code_of(e) == 2, e
        assert "\n" not in str(e), f"a refusal of more than one line: {e!r}"
        return None


def expected_in_c(v: dict[str, str]) -> list[str]:
    return [v["interface"], v["state"], f"{v['node']}.p0", v["reason"], v["identifier"]]


def check_generated(values: dict[str, str], folder: Path, baseline: dict[str, str]) -> dict[str, str] | None:
    """The generator-level properties; the generated files of an accepted circuit, else None."""
    table = compile_probe(values, folder)
    if table is None:
        return None
    guid = table.guid()
    files = generate_c(table, guid)
    assert sorted(files) == sorted(baseline), "the generated file set depends on the input"
    for name, text in files.items():
        assert structure(text) == structure(baseline[name]), f"{name}: the input changed the C outside literals"
    found = {s for text in files.values() for s in literals(text)}
    for text in expected_in_c(values):
        assert text in found, f"{text!r} does not reach C as a literal of its own"
    check_xml(model_description_xml(table, guid, ["circuit_data.c"]), values)
    return files


def check_xml(text: str, v: dict[str, str]) -> None:
    root = ET.fromstring(text.encode("utf-8"))
    assert root.get("modelName") == v["circuit_name"] and root.get("description") == v["description"]
    assert root.get("version") == v["version"]
    assert root.find("CoSimulation").get("modelIdentifier") == v["identifier"]
    described = {sv.get("name"): sv.get("description") for sv in root.iter("ScalarVariable")}
    check_descriptions(described, v)
    assert v["state"] in described and f"der({v['state']})" in described


def check_descriptions(described: dict[str, str], v: dict[str, str]) -> None:
    """An empty interface description or source keeps the library's text (the circuit loader's rule)."""
    if v["interface_description"]:
        assert described[v["interface"]] == v["interface_description"]
    if v["source"]:
        assert described["src.p"].endswith("; " + v["source"])


def syntax_check(files: dict[str, str], folder: Path) -> None:
    """gcc -std=c99 -fsyntax-only over the generated sources with the shipped headers."""
    import fmpy

    for name, text in files.items():
        (folder / name).write_text(text, encoding="utf-8")
    sources = [str(folder / n) for n in files if n.endswith(".c")]
    result = subprocess.run(
        [
            "gcc",
            "-std=c99",
            "-fsyntax-only",
            "-Wall",
            "-Werror=trigraphs",
            "-I",
            str(folder),
            "-I",
            str(library_dir()),
            "-I",
            str(LAYER_C),
            "-I",
            str(Path(fmpy.__file__).parent / "c-code"),
            *sources,
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 0, result.stderr


# ---------------------------------------------------------------- build level
FMI2_FUNCTIONS = frozenset(
    re.findall(
        r"\b(fmi2[A-Z]\w+)\b",
        """
fmi2GetTypesPlatform fmi2GetVersion fmi2SetDebugLogging fmi2Instantiate fmi2FreeInstance
fmi2SetupExperiment fmi2EnterInitializationMode fmi2ExitInitializationMode fmi2Terminate fmi2Reset
fmi2GetReal fmi2GetInteger fmi2GetBoolean fmi2GetString fmi2SetReal fmi2SetInteger fmi2SetBoolean
fmi2SetString fmi2GetFMUstate fmi2SetFMUstate fmi2FreeFMUstate fmi2SerializedFMUstateSize
fmi2SerializeFMUstate fmi2DeSerializeFMUstate fmi2GetDirectionalDerivative fmi2EnterEventMode
fmi2NewDiscreteStates fmi2EnterContinuousTimeMode fmi2CompletedIntegratorStep fmi2SetTime
fmi2SetContinuousStates fmi2GetDerivatives fmi2GetEventIndicators fmi2GetContinuousStates
fmi2GetNominalsOfContinuousStates fmi2SetRealInputDerivatives fmi2GetRealOutputDerivatives fmi2DoStep
fmi2CancelStep fmi2GetStatus fmi2GetRealStatus fmi2GetIntegerStatus fmi2GetBooleanStatus
fmi2GetStringStatus""",
    )
)


def symbols(binary: Path, dynamic: bool) -> set[str]:
    args = ["nm", "-D", "--defined-only"] if dynamic else ["nm", "--defined-only"]
    result = subprocess.run([*args, str(binary)], capture_output=True, text=True, check=True)
    return {line.split()[-1] for line in result.stdout.splitlines() if line.strip()}


def build_probe(values: dict[str, str], folder: Path) -> tuple[int, str, Path | None]:
    """(exit code, stderr, FMU) of ``fmu-build probe.toml`` run in this process."""
    from fmu_build.cli import main

    path = folder / "probe.toml"
    path.write_text(circuit_text(values), encoding="utf-8")
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main([str(path), "-o", str(folder / "out")])
    fmus = sorted((folder / "out").glob("*.fmu")) if code == 0 else []
    return code, err.getvalue(), fmus[0] if fmus else None


def binary_of(fmu: Path, folder: Path) -> Path:
    with zipfile.ZipFile(fmu) as archive:
        name = next(n for n in archive.namelist() if n.startswith("binaries/linux64/") and n.endswith(".so"))
        archive.extract(name, folder)
    return folder / name


def check_build(values: dict[str, str], folder: Path, baseline_symbols: set[str] | None) -> bool:
    """The build-level properties; True when the FMU was built (False: refused with exit 2)."""
    from fmpy import read_model_description

    code, err, fmu = build_probe(values, folder)
    assert "Traceback" not in err, err
    if code == 2:
        assert err.count("\n") == 1, f"a refusal of more than one line: {err!r}"
        return False
    assert code == 0 and fmu is not None, f"exit {code}: {err}"
    md = read_model_description(str(fmu), validate=False)
    assert (md.modelName, md.description, md.version) == (
        values["circuit_name"],
        values["description"],
        values["version"],
    )
    assert md.coSimulation.modelIdentifier == values["identifier"]
    described = {v.name: v.description for v in md.modelVariables}
    check_descriptions(described, values)
    binary = binary_of(fmu, folder)
    data = binary.read_bytes()
    for text in expected_in_c(values)[:4]:  # the names and the reason; the identifier is the file's name
        assert text.encode("utf-8") in data, f"{text!r} is not in the binary"
    exported = symbols(binary, dynamic=True)
    assert exported <= FMI2_FUNCTIONS, f"exports besides FMI 2.0's: {sorted(exported - FMI2_FUNCTIONS)}"
    if baseline_symbols is not None:
        extra = symbols(binary, dynamic=False) - baseline_symbols
        assert not extra, f"symbols the baseline build does not have: {sorted(extra)}"
    return True


def baseline_files(folder: Path) -> dict[str, str]:
    table = compile_probe(BASELINE, folder)
    assert table is not None, "the baseline circuit is refused"
    return generate_c(table, table.guid())


def baseline_symbols(folder: Path) -> set[str]:
    built = check_build(BASELINE, folder, None)
    assert built, "the baseline circuit does not build"
    return symbols(binary_of(next((folder / "out").glob("*.fmu")), folder), dynamic=False)


# ---------------------------------------------------------------- campaigns
def run_campaign(
    examples: int, syntax_examples: int, build_examples: int, seed_value: int | None, deadline_ms: int | None = None
) -> dict:
    counts = {"generated": 0, "generator_refused": 0, "syntax_checked": 0, "built": 0, "build_refused": 0}
    fast = settings(
        max_examples=examples,
        deadline=deadline_ms,
        database=None,
        derandomize=seed_value is None,
        suppress_health_check=list(HealthCheck),
    )
    with tempfile.TemporaryDirectory(prefix="fuzz-codegen-") as tmp:
        root = Path(tmp)
        (root / "base").mkdir()
        base = baseline_files(root / "base")

        @given(circuits())
        def generator(values):
            with tempfile.TemporaryDirectory(dir=root) as d:
                files = check_generated(values, Path(d), base)
                counts["generated" if files else "generator_refused"] += 1
                if files and counts["syntax_checked"] < syntax_examples:
                    syntax_check(files, Path(d))
                    counts["syntax_checked"] += 1

        if seed_value is not None:
            generator = seed(seed_value)(generator)
        fast(generator)()

        if build_examples:
            (root / "base_build").mkdir()
            symbols_base = baseline_symbols(root / "base_build")

            @given(circuits())
            def build(values):
                with tempfile.TemporaryDirectory(dir=root) as d:
                    counts["built" if check_build(values, Path(d), symbols_base) else "build_refused"] += 1

            slow = settings(fast, max_examples=build_examples)
            if seed_value is not None:
                build = seed(seed_value)(build)
            slow(build)()
    return counts


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--examples", type=int, default=500, help="generator-level examples (no compiler)")
    parser.add_argument("--syntax-examples", type=int, default=20, help="of those, checked by gcc -fsyntax-only")
    parser.add_argument("--build-examples", type=int, default=5, help="full fmu-build runs (a C compile each)")
    parser.add_argument("--seed", type=int, default=None, help="random seed (default: derandomized)")
    args = parser.parse_args(argv)
    if shutil.which("gcc") is None or shutil.which("nm") is None:
        print("fuzz_codegen: error: gcc and nm are needed", file=sys.stderr)
        return 2
    print(json.dumps(run_campaign(args.examples, args.syntax_examples, args.build_examples, args.seed)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
