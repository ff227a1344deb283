"""Circuit files never become code: every name that reaches generated C, modelDescription.xml
or a file name passes one grammar (fmu_build.names) or ``fmu-build`` refuses it with one line
and exit 2; every other string reaches C as a literal that decodes to it and XML as an
attribute that parses back to it; no input adds a symbol to the FMU's binary.

The regression cases are the attacks found against circuit files (C code in an interface name,
``*/`` in a state's name, a newline and ``#include`` in free text, the trigraph ``??/`` in a
constraint's reason, a modelIdentifier that is a C keyword, an FMI function or 5000
characters). The property tests run scripts/fuzz_codegen.py's properties on a short,
derandomized profile: arbitrary text in every string field of a circuit file, checked at the
generators (no compiler), by ``gcc -fsyntax-only`` for a few and by a full build for one.
The long campaign is the script itself (--examples N --build-examples M)."""

from __future__ import annotations

import importlib.util
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from hypothesis import given, settings
from hypothesis import strategies as st

from fmu_build.cli import main

SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"
_spec = importlib.util.spec_from_file_location("fuzz_codegen", SCRIPTS / "fuzz_codegen.py")
fuzz = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(fuzz)

needs_tools = pytest.mark.skipif(shutil.which("gcc") is None or shutil.which("nm") is None, reason="needs gcc and nm")
INJECTED = '"); int injected_symbol(void) { return 1; } //'


def probe(tmp_path: Path, **fields: str) -> Path:
    """The probe circuit of scripts/fuzz_codegen.py with the given string fields."""
    path = tmp_path / "probe.toml"
    path.write_text(fuzz.circuit_text({**fuzz.BASELINE, **fields}), encoding="utf-8")
    return path


def refusal(tmp_path: Path, capsys, path: Path) -> str:
    """fmu-build's one-line refusal of ``path`` (exit 2, nothing written)."""
    out = tmp_path / "out"
    code = main([str(path), "-o", str(out)])
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.count("\n") == 1 and err.startswith("fmu-build: "), err
    assert "Traceback" not in err and path.name in err, err
    assert not out.exists() or not any(out.iterdir())
    return err


@pytest.mark.parametrize(
    "fields, expected",
    [
        # C code in an [[interface]] name (it went into model_table.c unescaped)
        ({"interface": INJECTED}, "is not an FMI variable name"),
        ({"interface": 'o_area\n#include "/etc/passwd"\n'}, "is not an FMI variable name"),
        # a state's public name went into a C comment, where */ ended it; as a plain name it is refused
        ({"state": "p */ int injected_symbol(void) { return 1; } /*"}, "is not an FMI variable name"),
        ({"state": "der(x)\\"}, "is not an FMI variable name"),
        # the modelIdentifier is a macro token and the binary's name
        ({"identifier": "int"}, "is a C keyword"),
        ({"identifier": "fmi2DoStep"}, "FMI API's namespace"),
        ({"identifier": "a" * 5000}, "has 5000 characters"),
        ({"identifier": "x;system"}, "C identifier"),
        # free text XML cannot carry is refused, not silently dropped
        ({"description": "a\x00b"}, "U+0000"),
        ({"interface_description": "\x1b[31mred"}, "U+001B"),
        # a preset's name reaches the command line, the documentation and the FMU's file name
        ({"preset": "p" * 300}, "has 300 characters"),
        ({"preset_description": "bell\x07"}, "U+0007"),
    ],
)
def test_a_name_that_would_become_code_is_refused_in_one_line(tmp_path, capsys, fields, expected):
    err = refusal(tmp_path, capsys, probe(tmp_path, **fields))
    assert expected in err, err


def test_the_refusal_is_one_line_from_the_console_script_too(tmp_path):
    """The same refusal from a real process: exit 2 and one line, no traceback on stderr."""
    path = probe(tmp_path, interface=INJECTED)
    result = subprocess.run(
        [sys.executable, "-m", "fmu_build", str(path), "-o", str(tmp_path / "out")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2, result.stderr
    assert result.stderr.count("\n") == 1 and "Traceback" not in result.stderr, result.stderr
    assert not (tmp_path / "out").exists()


@needs_tools
def test_text_from_the_file_cannot_forge_output_lines_or_drive_the_terminal(tmp_path, capsys):
    """A constraint's reason is printed when the build's initialization check refuses the start
    values: its newline and terminal escapes come out as escapes, in the one line of the refusal."""
    reason = "line1\nfmu-build: ok, \x1b[32mbuilt\x1b[0m\r\x9b2J"
    path = probe(tmp_path, reason=reason)
    path.write_text(path.read_text().replace("p0 = 50e5", "p0 = 150e5"), encoding="utf-8")  # src.p > a.p0 broken
    code = main([str(path), "-o", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and not (tmp_path / "out").exists(), err
    assert "must be > a.p0" in err and "line1\\nfmu-build: ok, \\x1b[32mbuilt\\x1b[0m\\r\\x9b2J" in err, err
    assert not any(c in err[:-1] for c in "\x1b\r\x9b\n"), err


# ---------------------------------------------------------------- one build with every attack at once
HOSTILE = {
    "circuit_name": 'probe"\n#include "/etc/passwd"\n',
    "description": '*/ int injected_description(void) { return 1; } /* ??/ \\ " \u00e9 \U0001f4a5',
    "version": '1.0??/" ); int injected_version; //',
    # quoted names of FMI's structured convention may hold C's delimiters: they reach C only as literals
    "interface": "'area*/ int injected_name(void) { return 1; } /*'",
    "state": "'p */ int injected_state; /* ??/'",
    "interface_description": "??=define injected_macro 1\n#include <stdio.h>\r\n\t%s%n",
    "reason": 'reason??/"); int injected_reason(void) { return 1; } // %s%n\n#include "/etc/passwd"',
    "source": "seed\n#include </etc/passwd>",
}


@pytest.fixture(scope="module")
def hostile_fmu(tmp_path_factory) -> Path:
    if shutil.which("gcc") is None or shutil.which("nm") is None:
        pytest.skip("needs gcc and nm")
    folder = tmp_path_factory.mktemp("hostile")
    code = main([str(probe(folder, **HOSTILE)), "-o", str(folder / "out")])
    assert code == 0
    return folder / "out" / f"{fuzz.BASELINE['identifier']}.fmu"


def test_free_text_reads_back_unchanged_from_model_description(hostile_fmu):
    md = read_model_description(str(hostile_fmu), validate=False)
    assert (md.modelName, md.description, md.version) == (
        HOSTILE["circuit_name"],
        HOSTILE["description"],
        HOSTILE["version"],
    )
    described = {v.name: v.description for v in md.modelVariables}
    assert described[HOSTILE["interface"]] == HOSTILE["interface_description"]
    assert described["src.p"].endswith("; " + HOSTILE["source"])
    assert HOSTILE["state"] in described and f"der({HOSTILE['state']})" in described


def test_the_binary_holds_the_strings_and_no_injected_symbol(hostile_fmu, tmp_path):
    binary = fuzz.binary_of(hostile_fmu, tmp_path)
    data = binary.read_bytes()
    for text in (HOSTILE["interface"], HOSTILE["state"], HOSTILE["reason"]):
        assert text.encode() in data, text
    every = fuzz.symbols(binary, dynamic=False)
    assert not [s for s in every if "injected" in s]
    exported = fuzz.symbols(binary, dynamic=True)
    assert exported <= fuzz.FMI2_FUNCTIONS, sorted(exported - fuzz.FMI2_FUNCTIONS)
    assert {"fmi2DoStep", "fmi2Instantiate"} <= exported


def test_the_reason_and_names_reach_the_log_unchanged(hostile_fmu):
    """The constraint src.p > a.p0 broken at initialization: the FMU's message holds both
    public names and the reason as the circuit file spelled them (through the C literal the
    generator wrote; the logger's message is a printf format, FMI 2.0.4 2.1.5, so a % is doubled)."""
    from fmu_support import Instance

    inst = Instance(hostile_fmu)
    try:
        with pytest.raises(FMICallException):
            inst.initialize({"a.p0": 2e7})
        errors = " ".join(inst.errors())
    finally:
        inst.free()
    reason = HOSTILE["reason"].replace("%", "%%")
    assert f"src.p = 1e+07 must be > a.p0 = 2e+07 ({reason})" in errors, errors


# ---------------------------------------------------------------- the other generators
PENDULUM = Path(__file__).parent / "models_mbs" / "pendulum.toml"


def pendulum(tmp_path: Path, joint: str, name: str = "pendulum") -> Path:
    text = PENDULUM.read_text().replace('name = "swing"', f"name = {fuzz.toml_string(joint)}")
    path = tmp_path / "pendulum.toml"
    path.write_text(text.replace('name = "pendulum"', f"name = {fuzz.toml_string(name)}", 1), encoding="utf-8")
    return path


def test_mechanics_names_reach_c_only_as_literals(tmp_path):
    """A multibody model's joint name with C's delimiters becomes a quoted FMI name; the
    generated C is the plain model's outside its string literals, the name a literal of its
    own; the model's name reads back from modelDescription.xml."""
    import xml.etree.ElementTree as ET

    from fmu_build.mechanics import mechanics_table
    from fmu_build.table import generate_c
    from fmu_build.xml import model_description_xml

    def generated(joint, name="pendulum"):
        table = mechanics_table(pendulum(tmp_path, joint, name)).table
        return table, generate_c(table, table.guid())

    _, plain = generated("swing")
    joint = "swing*/ int injected_symbol(void) { return 1; } /* ??/"
    table, hostile = generated(joint, 'pendulum"\n#include "/etc/passwd"')
    for name, text in hostile.items():
        assert fuzz.structure(text) == fuzz.structure(plain[name]), name
    assert f"'{joint}'" in fuzz.literals(hostile["model_table.c"])
    root = ET.fromstring(model_description_xml(table, table.guid(), []))
    assert root.get("modelName") == 'pendulum"\n#include "/etc/passwd"-mechanics'
    assert f"'{joint}'" in {v.get("name") for v in root.iter("ScalarVariable")}


@pytest.mark.parametrize(
    "joint, expected",
    [
        ('swing"); int injected_symbol(void) { return 1; } //', "cannot be an FMI variable name"),
        ("swing\n#include <stdio.h>", "cannot be an FMI variable name"),
        ("s" * 200, "cannot be an FMI variable name"),
    ],
)
def test_a_mechanics_name_no_fmi_name_can_hold_is_refused_in_one_line(tmp_path, capsys, joint, expected):
    path = pendulum(tmp_path, joint)
    code = main(["--mechanics", str(path), "-o", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and expected in err and "Traceback" not in err, err
    assert not (tmp_path / "out").exists()


CONTROLLER = Path(__file__).resolve().parents[1] / "models" / "controllers"


def controller(tmp_path: Path, old: str, new: str) -> Path:
    """The shipped PI controller's variable table (a hand-written model) with one line replaced."""
    folder = tmp_path / "controller"
    shutil.copytree(CONTROLLER, folder)
    path = folder / "lift_pi.toml"
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new, 1), encoding="utf-8")
    return path


@pytest.mark.parametrize(
    "old, new, expected",
    [
        ('field = "u"', 'field = "u, 0); int injected_symbol(void) { return 1; } //"', "ModelData member designator"),
        ('header = "lift_pi.h"', 'header = "lift_pi.h\\"\\n#include \\"/etc/passwd"', "relative file name"),
        ('sources = ["lift_pi.c"]', 'sources = ["lift_pi.c", "../../../etc/passwd"]', "relative file name"),
        ('sources = ["lift_pi.c"]', 'sources = ["lift_pi.c", "-fplugin=evil.so"]', "relative file name"),
        ('identifier = "lift_pi"', 'identifier = "fmi2DoStep"', "FMI API's namespace"),
        ('name = "u"', 'name = "u\\"); int injected_symbol; //"', "is not an FMI variable name"),
    ],
)
def test_a_variable_table_name_that_would_become_code_is_refused_in_one_line(tmp_path, capsys, old, new, expected):
    """Hand-written models (the controllers) are variable tables: the same rule, whichever loader."""
    path = controller(tmp_path, old, new)
    err = refusal(tmp_path, capsys, path)
    assert expected in err, err


def test_variable_table_free_text_reaches_xml_unchanged_and_c_not_at_all(tmp_path):
    import xml.etree.ElementTree as ET

    from fmu_build.table import generate_c, load_table
    from fmu_build.xml import model_description_xml

    plain = load_table(CONTROLLER / "lift_pi.toml")
    text = '*/ int injected_symbol(void) { return 1; } /* ??/\n#include "/etc/passwd"'
    table = load_table(
        controller(
            tmp_path, 'description = "Command, clamped to [uMin, uMax]"', f"description = {fuzz.toml_string(text)}"
        )
    )
    hostile, reference = generate_c(table, plain.guid()), generate_c(plain, plain.guid())
    assert hostile == reference  # a description never reaches the C
    root = ET.fromstring(model_description_xml(table, table.guid(), []))
    assert {v.get("name"): v.get("description") for v in root.iter("ScalarVariable")}["u"] == text


def test_generated_xml_refuses_text_xml_cannot_carry():
    """The last guard of modelDescription.xml and the SSP's SystemStructure.ssd: ElementTree
    escapes markup but would write a control character as it is, and the file would not parse."""
    import xml.etree.ElementTree as ET

    from fmu_build.errors import exit_code_of
    from fmu_build.names import UnsafeNameError, check_xml_attributes

    root = ET.Element("a", {"name": 'x"<&>\n\t'})
    ET.SubElement(root, "b").text = "fine ]]> too"
    check_xml_attributes(root, "probe.xml")
    assert ET.fromstring(ET.tostring(root)).get("name") == 'x"<&>\n\t'
    ET.SubElement(root, "c", {"description": "escape \x1b[2J"})
    with pytest.raises(UnsafeNameError, match="probe.xml: c description: holds the character U\\+001B") as e:
        check_xml_attributes(root, "probe.xml")
    assert exit_code_of(e.value) == 2


def test_the_structure_lists_of_a_large_circuit_pass_the_guard_and_free_text_does_not():
    """A 16-drive circuit's ModelStructure lists run to thousands of characters (they grow with
    outputs x knowns): the guard lets its index lists through, still refusing a description as long."""
    import xml.etree.ElementTree as ET

    from fmu_build.names import TEXT_MAX, UnsafeNameError, check_xml_attributes

    refs = " ".join(str(k) for k in range(1500))
    root = ET.Element("ModelStructure")
    ET.SubElement(root, "Output", {"valueReference": "1", "dependencies": refs, "dependenciesKind": refs})
    assert len(refs) > TEXT_MAX
    check_xml_attributes(root, "probe.xml")
    ET.SubElement(root, "ModelVariable", {"description": "x" * (TEXT_MAX + 1)})
    with pytest.raises(UnsafeNameError, match="ModelVariable description: has 4097 characters"):
        check_xml_attributes(root, "probe.xml")


# ---------------------------------------------------------------- property tests, short profile
@needs_tools
@settings(max_examples=4, deadline=None, derandomize=True, database=None)
@given(
    st.lists(
        st.one_of(
            fuzz.hostile_text(),
            st.text(),
            st.binary(max_size=8).map(lambda b: b.decode("latin-1")),
            st.sampled_from(["??/", "??=", "???/", "\\\n", "\0" + "1", "\x00" + "7"]),
        ),
        min_size=1,
        max_size=40,
    )
)
def test_c_string_literal_is_the_text_for_a_c99_compiler(tmp_path_factory, texts):
    """The C compiler is the independent decoder: a program of c_string_literal(text) for many
    texts, compiled with -std=c99 (trigraphs on), writes each literal's bytes (sizeof - 1: an
    embedded NUL counts); they are the text's UTF-8, and the program declares nothing else."""
    from fmu_build.names import c_string_literal

    folder = tmp_path_factory.mktemp("literal")
    rows = ",\n".join(f"    {{{c_string_literal(t)}, sizeof {c_string_literal(t)} - 1}}" for t in texts)
    (folder / "p.c").write_text(
        "#include <stdio.h>\nstruct row { const char *s; size_t n; };\n"
        f"static const struct row rows[] = {{\n{rows}\n}};\n"
        "int main(void) {\n    for (size_t i = 0; i < sizeof rows / sizeof rows[0]; i++) {\n"
        "        fwrite(rows[i].s, 1, rows[i].n, stdout);\n        fputc(0xff, stdout);\n    }\n    return 0;\n}\n"
    )
    subprocess.run(
        ["gcc", "-std=c99", "-Wall", "-Werror", "-o", str(folder / "p"), str(folder / "p.c")],
        check=True,
        capture_output=True,
        timeout=60,
    )
    out = subprocess.run([str(folder / "p")], check=True, capture_output=True, timeout=10).stdout
    assert out.split(b"\xff")[:-1] == [t.encode("utf-8", "surrogatepass") for t in texts]
    assert fuzz.symbols(folder / "p", dynamic=False) & {"injected_symbol"} == set()


def test_arbitrary_strings_are_refused_or_reach_c_and_xml_unchanged():
    """Generator level, derandomized: refused with one line and exit 2, or C that outside its
    string literals is the baseline's text, every string a literal of its own, the XML gives
    every string back. Both outcomes occur (the strategy is not all-refused or all-accepted)."""
    counts = fuzz.run_campaign(examples=120, syntax_examples=0, build_examples=0, seed_value=None)
    assert counts["generated"] >= 30 and counts["generator_refused"] >= 10, counts


@needs_tools
def test_generated_sources_of_arbitrary_strings_compile():
    """gcc -std=c99 -fsyntax-only -Werror=trigraphs over the generated sources of accepted examples."""
    counts = fuzz.run_campaign(examples=12, syntax_examples=4, build_examples=0, seed_value=None)
    assert counts["syntax_checked"] == 4, counts


@needs_tools
@pytest.mark.slow
def test_arbitrary_strings_build_or_are_refused_with_no_foreign_symbol():
    """The full build for two examples (and the baseline): fmu-build exits 2 in one line, or the
    FMU gives the strings back (fmpy), holds them in its binary, has the baseline's symbols only
    and exports only FMI 2.0 functions."""
    counts = fuzz.run_campaign(examples=1, syntax_examples=0, build_examples=2, seed_value=None)
    assert counts["built"] + counts["build_refused"] == 2, counts
