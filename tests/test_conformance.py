"""Conformance with FMI 2.0 of what the master asks of an FMU, on FMUs written for it.

tests/models_conform/conform.c is hand-written C (no fmu_build code: it stands for another
tool's FMU) that does what some exporters do: its fmi2SetupExperiment resets the parameter
p to 69; it counts the steps called with noSetFMUStatePriorToCurrentPoint = fmi2False and
its "wheel" stays where it is on those; at endTime it returns fmi2Discard with
fmi2Terminated. Its state is x' = p, x(t0) = 0, so x = p (t − t0) at every step (closed
form). Each behaviour is run through the master (an SSP package of one component: the
worker process, the system's call sequence) and compared with the closed form and with
fmpy.simulate_fmu at the same step.

SSP packages written in the tests around the same FMU (its Real, Integer and Boolean
feedthroughs) check what SSP 1.0 asks of an importer of nested systems, parameter mappings,
value tables, system-level parameter bindings and signal dictionaries, against the values
worked out by hand from the standard's text.

The machine's step loops (compiled and Python) are checked on the stair spring of
tests/models_status/ with a callback standing in for fmi2DoStep that records the flag, and on
flag_spring.c (hand-written), which counts the flags it gets in outputs the run records.

tests/models_conform/conform3.c is a hand-written FMI 3.0 Co-Simulation FMU with one variable of
each FMI 3.0 type the master imports: a Float64 state x' = -k x stepped exactly (x = x0 e^(-k t)),
Int32, Int64 (beyond 32 bits), Boolean and Enumeration feedthroughs with a known change, and a
String parameter whose length is an Int32 output. It runs through the master's FMI 3.0 slave
alone and in a package where FMI 2.0 conform.fmu instances feed its inputs, against the closed
form and fmpy.simulate_fmu; variants with an array and a clock are refused by name.
"""

from __future__ import annotations

import ctypes
import json
import math
from ctypes import c_double, c_int
from pathlib import Path

import fmpy
import numpy as np
import pytest
from conform_fmu import (
    GEAR3,
    I64_OFFSET,
    P_DEFAULT,
    build_bounce_fmu,
    build_conform3_fmu,
    build_conform_fmu,
    build_flag_spring_fmu,
)
from test_ssp_import import write_ssp

import cosim
from cosim.cli.main import main as cosim_main
from cosim.fmi.slave import FmuSlave
from cosim.fmi.ssp_import import run_ssp

P = 2.0  # the value the package binds, not the FMU's default
H = 0.01
STOP = 0.05
STATUS = Path(__file__).parent / "models_status"
COMPONENT = (
    "c",
    "conform",
    [("x", "output", "Real", None), ("falseSteps", "output", "Real", None), ("wheel", "output", "Real", None)],
)


@pytest.fixture(scope="module")
def conform_fmu(tmp_path_factory):
    return build_conform_fmu(tmp_path_factory.mktemp("conform"))


def package(fmu: Path, folder: Path, **parameters) -> Path:
    return write_ssp(
        folder / "conform.ssp",
        {"conform": fmu},
        [COMPONENT],
        [],
        parameters={"c": {"p": P, **parameters}},
        stop=STOP,
        step=H,
    )


def reference(fmu: Path, **parameters):
    """fmpy's run at the same communication step."""
    return fmpy.simulate_fmu(str(fmu), start_values={"p": P, **parameters}, output_interval=H, stop_time=STOP)


# ---- start values after setup experiment, fmi2True on every step --------------------


def test_a_parameter_the_fmu_resets_in_setup_experiment_keeps_the_bound_value(conform_fmu, tmp_path):
    assert P != P_DEFAULT
    r = run_ssp(package(conform_fmu, tmp_path), tmp_path / "out")
    assert r.error is None
    t = r.data["time"]
    assert np.allclose(t, np.arange(6) * H, rtol=0, atol=1e-15)
    assert np.allclose(r.data["c.x"], P * t, rtol=1e-12, atol=0)  # closed form
    ref = reference(conform_fmu)
    assert np.allclose(ref["time"], t, rtol=0, atol=1e-15)
    assert np.allclose(r.data["c.x"], ref["x"], rtol=1e-12, atol=0)  # fmpy


def test_a_run_without_rollback_passes_fmi2true_on_every_step(conform_fmu, tmp_path):
    r = run_ssp(package(conform_fmu, tmp_path), tmp_path / "out")
    assert np.all(r.data["c.falseSteps"] == 0)
    assert np.array_equal(r.data["c.wheel"], r.data["c.x"])  # the wheel did not freeze
    assert np.array_equal(reference(conform_fmu)["falseSteps"], r.data["c.falseSteps"])


def test_the_slave_passes_fmi2false_only_while_a_saved_state_is_kept(conform_fmu):
    with FmuSlave(conform_fmu, instance_name="c") as s:
        s.set_parameters({"p": P})
        s.bind([], ["x", "falseSteps", "wheel"])
        s.initialize(0.0)
        s.do_step(0.0, H)
        s.save_state(1)  # a rollback point: the steps after it may be undone
        s.do_step(H, H)
        s.do_step(2 * H, H)
        s.release_state(1)
        s.do_step(3 * H, H)
        s.get_outputs()
        x, false_steps, wheel = s.outputs
    assert x == pytest.approx(P * 4 * H, rel=1e-12) and false_steps == 2
    assert wheel == pytest.approx(P * 2 * H, rel=1e-12)  # frozen on the two kept steps only


# ---- the FMU ends the run: fmi2Discard with fmi2Terminated -----------------------------


@pytest.mark.parametrize("end", [0.0305, 0.03])  # inside a step, and at a communication point
def test_an_fmu_ending_the_run_keeps_its_last_row_as_fmpy_does(conform_fmu, tmp_path, end):
    r = run_ssp(package(conform_fmu, tmp_path, endTime=end), tmp_path / "out")
    assert r.error is None and r.failure_code is None
    t = r.data["time"]
    assert t[-1] == pytest.approx(end, abs=1e-15) and np.all(np.diff(t) > 0)
    assert r.data["c.x"][-1] == pytest.approx(P * end, rel=1e-12)  # closed form at the end
    assert r.summary["simulated_time_s"] == pytest.approx(end, abs=1e-15)
    assert r.summary["stopped"].startswith(
        f"component 'c' (resources/conform.fmu): the FMU ended the run at t = {end:g} s (fmi2Terminated)"
    )
    ref = reference(conform_fmu, endTime=end)
    assert np.allclose(ref["time"], t, rtol=0, atol=1e-15)
    assert np.allclose(ref["x"], r.data["c.x"], rtol=1e-12, atol=0)


def test_the_cli_ends_with_exit_0_and_a_note_when_the_fmu_ends_the_run(conform_fmu, tmp_path, capsys):
    out = tmp_path / "out"
    code = cosim_main(
        [
            "run",
            "--ssp",
            str(package(conform_fmu, tmp_path, endTime=0.0305)),
            "--no-plots",
            "--no-progress",
            "-o",
            str(out),
        ]
    )
    stdout, err = capsys.readouterr()
    assert code == 0, err
    assert (
        "ended: component 'c' (resources/conform.fmu): the FMU ended the run at t = 0.0305 s (fmi2Terminated)" in stdout
    )
    summary = json.loads((out / "summary.json").read_text())
    assert summary["fmu_terminated_s"] == pytest.approx(0.0305) and "the FMU ended the run" in summary["stopped"]


# ---- the machine's step loops: the flag per fmi2DoStep ----------------------------------

DO_STEP = ctypes.CFUNCTYPE(c_int, ctypes.c_void_p, c_double, c_double, c_int)


@pytest.fixture(scope="module")
def stair_fmu(build_fmu_factory):
    return build_fmu_factory(STATUS / "stair_spring" / "stair_spring.toml")


def flags_of_runs(monkeypatch, **run):
    """The noSetFMUStatePriorToCurrentPoint of every fmi2DoStep of a machine run."""
    flags: list[int] = []
    original = FmuSlave.__init__

    def init(self, *args, **kwargs):
        original(self, *args, **kwargs)
        real = self._do_step

        def do_step(component, t, h, flag):
            flags.append(flag)
            return real(component, t, h, flag)

        self._do_step = DO_STEP(do_step)
        self._keep_do_step = self._do_step  # the callback lives as long as the slave

    monkeypatch.setattr(FmuSlave, "__init__", init)
    # the patched slave runs in this process (a modified copy of an FMU is foreign: a worker's otherwise)
    monkeypatch.setenv("HYDROCOSIM_ISOLATE", "never")
    r = cosim.run_cosim(STATUS / "boom_stair.toml", equilibrium=False, progress=False, duration=0.02, **run)
    assert r.error is None
    return r, flags


@pytest.mark.parametrize("loop", ["compiled", "python"])
def test_the_machine_passes_fmi2false_only_on_steps_it_may_roll_back(stair_fmu, tmp_path, monkeypatch, loop):
    from test_fmi_status import no_rollback

    # an FMU that cannot be rolled back: every step fmi2True
    r, flags = flags_of_runs(monkeypatch, fmu=no_rollback(stair_fmu, tmp_path), loop=loop)
    assert len(flags) == r.summary["macro_steps"] and set(flags) == {1}
    # the corrections roll each step back and redo it: the last redo is kept (fmi2True); the
    # redo's rollback point at each step's start is restored to that start only: not "prior"
    r, flags = flags_of_runs(monkeypatch, fmu=stair_fmu, loop=loop, scheme="gauss-seidel/extrapolate+2")
    steps = 3 * r.summary["macro_steps"]
    assert flags[-steps:] == [0, 0, 1] * r.summary["macro_steps"]
    # before the run, the stable-step probe's steps are rolled back to the start: fmi2False
    assert len(flags) > steps and set(flags[:-steps]) == {0}


@pytest.fixture(scope="module")
def flag_machine(tmp_path_factory):
    """The stair spring's boom around flag_spring.fmu (hand-written: it counts the fmi2DoStep
    calls with fmi2True and with fmi2False), its counters recorded."""
    folder = tmp_path_factory.mktemp("flag")
    text = (STATUS / "boom_stair.toml").read_text()
    text = text.replace('fmu = "stair_spring/stair_spring.toml"\n', "")
    text = text.replace('record = ["stair.count"]', 'record = ["flag.trueSteps", "flag.falseSteps"]')
    (folder / "boom_flag.toml").write_text(text)
    return folder / "boom_flag.toml", build_flag_spring_fmu(folder)


FLAG_RUNS = {
    # every macro step: one fmi2DoStep, fmi2True, also with the redo's rollback point taken
    "no rollback": ({}, 1e-3, (1, 0)),
    # from t = 10.5 ms on each 2 ms step is refused (one fmi2True call) and redone from its
    # start as two 1 ms steps: the first fmi2True, the second fmi2False (it may be rolled back
    # to the macro step's start, before its own)
    "discarded steps redone": ({"parameters": {"step.max": 1e-3, "step.maxFrom": 0.0105}}, 2e-3, (2, 1)),
    # two corrections: the first call and the first redo are rolled back (fmi2False), the last is not
    "corrections": ({"scheme": "gauss-seidel/extrapolate+2"}, 1e-3, (1, 2)),
}


@pytest.mark.parametrize("case", FLAG_RUNS)
def test_both_loops_take_a_rollback_point_per_step_and_pass_fmi2true_on_it(flag_machine, monkeypatch, case):
    machine, fmu = flag_machine
    run, H, (true_redone, false_per_step) = FLAG_RUNS[case]
    monkeypatch.setenv("HYDROCOSIM_ISOLATE", "never")  # in process: the compiled loop applies
    runs = {}
    for loop in ("compiled", "python"):
        r = cosim.run_cosim(
            machine,
            fmu=fmu,
            equilibrium=False,
            progress=False,
            plots=False,
            duration=0.02,
            macro_step=H,
            loop=loop,
            **run,
        )
        assert r.error is None and r.summary["loop"] == loop
        runs[loop] = r
    r = runs["compiled"]
    t = r.time[1:]
    trues, falses = np.diff(r["flag.trueSteps"]), np.diff(r["flag.falseSteps"])
    refused = t - H > 0.0105 if case == "discarded steps redone" else np.zeros(t.size, bool)
    assert r.summary.get("redone_steps", 0) == refused.sum() and (case != "discarded steps redone" or refused.any())
    assert np.array_equal(trues, np.where(refused, true_redone, 1))
    # the first row also counts the stable-step probe's steps before the run (rolled back: fmi2False)
    expected_false = np.where(refused, 1, 0) if case != "corrections" else np.full(t.size, false_per_step)
    assert np.array_equal(falses[1:], expected_false[1:]) and falses[0] >= expected_false[0]
    assert np.array_equal(runs["python"].data, r.data)  # the same steps, bit for bit


# ---- refusals inside a package name its members --------------------------------------


def without_binaries(fmu: Path, target: Path) -> Path:
    import zipfile

    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(target, "w") as out:
        for name in src.namelist():
            if not name.startswith("binaries/"):
                out.writestr(name, src.read(name))
    return target


@pytest.mark.parametrize(
    "case, message",
    [
        ("no binary", "component 'c' (resources/conform.fmu): no binary for this platform"),
        ("unknown parameter", "component 'c' (resources/conform.fmu) has no variable 'q'"),
        ("not a parameter", "component 'c' (resources/conform.fmu): 'x' is a output"),
    ],
)
def test_a_refusal_inside_a_package_names_the_member_not_the_extracted_file(
    conform_fmu, tmp_path, capsys, case, message
):
    fmu = without_binaries(conform_fmu, tmp_path / "nobin.fmu") if case == "no binary" else conform_fmu
    parameters = {"unknown parameter": {"q": 1.0}, "not a parameter": {"x": 1.0}}.get(case, {})
    path = package(fmu, tmp_path, **parameters)
    code = cosim_main(["run", "--ssp", str(path), "--no-plots", "--no-progress", "-o", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1
    assert err.startswith(f"cosim: error: SSP {path.name}: {message}"), err
    assert "hydrocosim-ssp-import" not in err and "/tmp" not in err and str(tmp_path) not in err


# ---- fmu-build --validate: the standard for any FMU, our layout rules for ours -----------


def rewritten_description(fmu: Path, target: Path, edit) -> Path:
    import zipfile

    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(target, "w") as out:
        for name in src.namelist():
            data = src.read(name)
            out.writestr(name, edit(data.decode()).encode() if name == "modelDescription.xml" else data)
    return target


def test_validate_holds_another_tools_fmu_to_the_standard_only(conform_fmu, tmp_path, capsys):
    from fmu_build.cli import main as fmu_build_main
    from fmu_build.validate import validate_fmu

    # no documentation/, sources/ without the fmi2 headers it includes, no SourceFiles listed
    assert validate_fmu(conform_fmu) == []
    assert fmu_build_main(["--validate", str(conform_fmu)]) == 0
    assert "another tool's FMU: fmu-build's own layout rules not applied" in capsys.readouterr().out
    # the same files said to come from fmu-build: its layout rules apply
    ours = rewritten_description(
        conform_fmu,
        tmp_path / "ours.fmu",
        lambda t: t.replace('generationTool="a supplier\'s hand-written C"', 'generationTool="hydrocosim fmu-build"'),
    )
    problems = validate_fmu(ours)
    assert any("documentation/index.html missing" in p for p in problems)
    assert any("lists no source files" in p for p in problems)
    # a SourceFile it lists but does not ship breaks the standard, whoever made it
    listed = rewritten_description(
        conform_fmu,
        tmp_path / "listed.fmu",
        lambda t: t.replace(
            'canSerializeFMUstate="true"/>',
            'canSerializeFMUstate="true">'
            '<SourceFiles><File name="conform.c"/><File name="gone.c"/></SourceFiles></CoSimulation>',
        ),
    )
    assert validate_fmu(listed) == ["sources/gone.c is listed but missing from the FMU"]


# ---- the package's own experiment, and what of an OSP scenario is not applied --------------


def test_the_ssd_default_experiment_sets_start_and_stop_and_a_scenario_is_named_as_not_applied(conform_fmu, tmp_path):
    import zipfile

    (tmp_path / "a").mkdir()
    path = package(conform_fmu, tmp_path / "a")
    moved = tmp_path / "moved.ssp"
    with zipfile.ZipFile(path) as src, zipfile.ZipFile(moved, "w") as out:
        for name in src.namelist():
            data = src.read(name)
            if name == "SystemStructure.ssd":  # start at 1 s, stop at 1.03 s
                data = data.replace(b'startTime="0.0" stopTime="0.05"', b'startTime="1.0" stopTime="1.03"')
            out.writestr(name, data)
        out.writestr(
            "extra/com.opensimulationplatform/scenario.json",
            json.dumps(
                {
                    "events": [{"time": 0.01, "model": "c", "variable": "p", "action": "override", "value": 3}],
                    "end": 0.02,
                }
            ),
        )
    said: list[str] = []
    r = run_ssp(moved, tmp_path / "out", log=said.append)
    t = r.data["time"]
    assert np.allclose(t, 1.0 + np.arange(4) * H, rtol=0, atol=1e-12)
    assert np.allclose(r.data["c.x"], P * (t - 1.0), rtol=0, atol=1e-12)  # x(t0) = 0 at the SSD's start
    ref = fmpy.simulate_fmu(str(conform_fmu), start_values={"p": P}, start_time=1.0, stop_time=1.03, output_interval=H)
    assert np.allclose(ref["x"], r.data["c.x"], rtol=0, atol=1e-12)
    assert r.summary["experiment"]["length_from"] == "SSD DefaultExperiment stopTime"
    assert "1 event at t = 0.01 … 0.01 s on c.p and its end time 0.02 s" in r.summary["scenario_not_applied"]
    assert any("is not applied: its 1 event" in m for m in said)
    # the command line wins
    r = run_ssp(moved, tmp_path / "out2", duration=0.01)
    assert r.summary["experiment"] == {
        "start_time_s": 1.0,
        "stop_time_s": pytest.approx(1.01),
        "length_from": "--duration",
        "macro_step_from": "osp:FixedStepAlgorithm baseStepSize",
    }


# ---- SSP connection transformations and what is refused by name ------------------------------

FEED = ("f", "conform", [("u", "input", "Real", None), ("y", "output", "Real", None)])


def edited_package(fmu: Path, folder: Path, edit) -> Path:
    """Source component c (x = P t) connected to f.u, the SSD passed through edit(root)."""
    import zipfile
    from xml.etree import ElementTree as ET

    from cosim.fmi.ssp import NS

    plain = write_ssp(
        folder / "plain.ssp",
        {"conform": fmu},
        [COMPONENT, FEED],
        [("c", "x", "f", "u")],
        parameters={"c": {"p": P}},
        stop=STOP,
        step=H,
    )
    path = folder / "edited.ssp"
    with zipfile.ZipFile(plain) as src, zipfile.ZipFile(path, "w") as out:
        for name in src.namelist():
            data = src.read(name)
            if name == "SystemStructure.ssd":
                root = ET.fromstring(data)
                edit(root, lambda prefix, tag: f"{{{NS[prefix]}}}{tag}")
                data = ET.tostring(root, encoding="UTF-8", xml_declaration=True)
            out.writestr(name, data)
    return path


def test_a_linear_transformation_on_a_connection_is_applied(conform_fmu, tmp_path):
    from xml.etree import ElementTree as ET

    def transform(root, q):
        ET.SubElement(
            root.find(f".//{q('ssd', 'Connection')}"), q("ssc", "LinearTransformation"), {"factor": "3", "offset": "1"}
        )

    r = run_ssp(edited_package(conform_fmu, tmp_path, transform), tmp_path / "out")
    t = r.data["time"]
    # jacobi: f.u is set from c.x at t_k, f.y is that u after the step; 3·0 + 1 at the start
    expected = np.concatenate([[1.0], 3.0 * P * t[:-1] + 1.0])
    assert np.allclose(r.data["f.y"], expected, rtol=1e-12, atol=1e-15)


def ssd_package(
    folder: Path, fmu: Path, system: str, members: dict | None = None, fmus: dict | None = None, after: str = ""
) -> Path:
    """A package of conform.fmu whose SSD holds ``system`` (an ssd:System written out, the
    prefixes ssd, ssc, ssv, ssm bound), then ``after`` (e.g. ssd:Enumerations) and a
    DefaultExperiment of STOP with the step H; ``members`` are further entries (name → text),
    ``fmus`` further FMUs (entry → file)."""
    import zipfile

    from cosim.fmi.ssp import NS
    from cosim.fmi.ssp_structure import SSB, SSM

    xmlns = " ".join(f'xmlns:{k}="{v}"' for k, v in {**NS, "ssm": SSM, "ssb": SSB}.items())
    ssd = f"""<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription {xmlns} version="1.0" name="conformance">
{system}
{after}
<ssd:DefaultExperiment startTime="0" stopTime="{STOP!r}"><ssd:Annotations>
<ssc:Annotation type="com.opensimulationplatform"><osp:Algorithm>
<osp:FixedStepAlgorithm baseStepSize="{H!r}"/></osp:Algorithm></ssc:Annotation></ssd:Annotations>
</ssd:DefaultExperiment></ssd:SystemStructureDescription>"""
    path = folder / "package.ssp"
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("SystemStructure.ssd", ssd)
        z.write(fmu, "resources/conform.fmu")
        for entry, file in (fmus or {}).items():
            z.write(file, entry)
        for name, text in (members or {}).items():
            z.writestr(name, f'<?xml version="1.0" encoding="UTF-8"?>\n{text}'.replace("XMLNS", xmlns))
    return path


def conform(name: str, connectors: str = "", bindings: str = "") -> str:
    """An ssd:Component of conform.fmu with connectors (name, kind, type) written as
    ``"u input Real; y output Real"`` and ssd:ParameterBinding elements."""
    rows = [c.split() for c in connectors.split(";") if c.strip()]
    conns = "".join(f'<ssd:Connector name="{n}" kind="{k}"><ssc:{t}/></ssd:Connector>' for n, k, t in rows)
    return (
        f'<ssd:Component name="{name}" type="application/x-fmu-sharedlibrary" source="resources/conform.fmu">'
        f"<ssd:Connectors>{conns}</ssd:Connectors>"
        + (f"<ssd:ParameterBindings>{bindings}</ssd:ParameterBindings>" if bindings else "")
        + "</ssd:Component>"
    )


def values(*parameters, prefix: str = "", mapping: str = "") -> str:
    """An ssd:ParameterBinding with inline values: (name, type, value) each."""
    ps = "".join(f'<ssv:Parameter name="{n}"><ssv:{t} value="{v}"/></ssv:Parameter>' for n, t, v in parameters)
    return (
        f'<ssd:ParameterBinding prefix="{prefix}"><ssd:ParameterValues><ssv:ParameterSet version="1.0" name="s">'
        f"<ssv:Parameters>{ps}</ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues>{mapping}"
        "</ssd:ParameterBinding>"
    )


def connection(a: str, b: str, transformation: str = "") -> str:
    """An ssd:Connection from a to b ("element.connector", or "connector" of the system itself)."""
    ends = []
    for which, end in (("start", a), ("end", b)):
        element, _, connector = end.rpartition(".")
        ends.append((f'{which}Element="{element}" ' if element else "") + f'{which}Connector="{connector}"')
    return f"<ssd:Connection {' '.join(ends)}>{transformation}</ssd:Connection>"


def linear(factor: float, offset: float = 0.0) -> str:
    return f'<ssc:LinearTransformation factor="{factor!r}" offset="{offset!r}"/>'


def value_map(kind: str, table: dict) -> str:
    entries = "".join(f'<ssc:MapEntry source="{s}" target="{t}"/>' for s, t in table.items())
    return f"<ssc:{kind}MappingTransformation>{entries}</ssc:{kind}MappingTransformation>"


def jacobi_feed(t: np.ndarray, u0: float, u) -> np.ndarray:
    """y of a feedthrough fed u(t) under jacobi: u at the start, then u of the step before."""
    return np.concatenate([[u0], u(t[:-1])])


def test_a_nested_system_is_flattened_with_its_chain_of_transformations_composed(conform_fmu, tmp_path):
    # c.x = P t -> [3 x + 1] -> sub.in -> [2 v] -> sub.f.u; sub.f.y -> sub.out -> g.u
    sub = (
        '<ssd:System name="sub"><ssd:Connectors><ssd:Connector name="in" kind="input"><ssc:Real/></ssd:Connector>'
        '<ssd:Connector name="out" kind="output"><ssc:Real/></ssd:Connector></ssd:Connectors><ssd:Elements>'
        + conform("f", "u input Real; y output Real", values(("p", "Real", 5.0)))
        + "</ssd:Elements><ssd:Connections>"
        + connection("in", "f.u", linear(2.0))
        + connection("f.y", "out")
        + "</ssd:Connections></ssd:System>"
    )
    system = (
        '<ssd:System name="top"><ssd:Elements>'
        + conform("c", "x output Real", values(("p", "Real", P)))
        + sub
        + conform("g", "u input Real; y output Real")
        + "</ssd:Elements><ssd:Connections>"
        + connection("c.x", "sub.in", linear(3.0, 1.0))
        + connection("g.u", "sub.out")  # start and end do not give the direction (SSP 1.0 5.3.2.1)
        + "</ssd:Connections></ssd:System>"
    )
    r = run_ssp(ssd_package(tmp_path, conform_fmu, system), tmp_path / "out")
    assert r.error is None
    t = r.data["time"]
    assert r.summary["components"] == ["c", "sub.f", "g"]
    assert sorted(r.summary["connections"]) == ["c.x -> sub.f.u", "sub.f.y -> g.u"]
    assert np.allclose(r.data["sub.f.x"], 5.0 * t, rtol=1e-12, atol=0)  # the nested component's binding
    # the chain's transformations composed in the order of the flow: 2 (3 x + 1) = 6 x + 2
    f_y = jacobi_feed(t, 2.0, lambda s: 6.0 * P * s + 2.0)
    assert np.allclose(r.data["sub.f.y"], f_y, rtol=1e-12, atol=1e-15)
    assert np.allclose(r.data["g.y"], np.concatenate([[f_y[0]], f_y[:-1]]), rtol=1e-12, atol=1e-15)


def test_a_parameter_mapping_renames_and_transforms_the_bound_values(conform_fmu, tmp_path):
    # inline: gain -> p through 2 v + 1, flag -> b through not, level -> k through 3 -> 7;
    # "unused" is not mapped, so it is not applied (c has no variable named so: it would be refused)
    inline = (
        '<ssd:ParameterMapping><ssm:ParameterMapping version="1.0">'
        f'<ssm:MappingEntry source="gain" target="p">{linear(2.0, 1.0)}</ssm:MappingEntry>'
        f'<ssm:MappingEntry source="flag" target="b">{value_map("Boolean", {"true": "false", "false": "true"})}'
        "</ssm:MappingEntry>"
        f'<ssm:MappingEntry source="level" target="k">{value_map("Integer", {3: 7, 4: 8})}</ssm:MappingEntry>'
        "</ssm:ParameterMapping></ssd:ParameterMapping>"
    )
    c = conform(
        "c",
        "x output Real; kOut output Integer; bOut output Boolean",
        values(
            ("gain", "Real", 2.5),
            ("flag", "Boolean", "false"),
            ("level", "Integer", 3),
            ("unused", "Real", 7),
            mapping=inline,
        ),
    )
    # an .ssv source with a prefix, mapped by an .ssm entry of the package
    d = conform(
        "d",
        "x output Real",
        '<ssd:ParameterBinding source="resources/d.ssv" prefix="pump.">'
        '<ssd:ParameterMapping source="resources/d.ssm"/></ssd:ParameterBinding>',
    )
    members = {
        "resources/d.ssv": '<ssv:ParameterSet XMLNS version="1.0" name="d"><ssv:Parameters>'
        '<ssv:Parameter name="gain"><ssv:Real value="4"/></ssv:Parameter></ssv:Parameters></ssv:ParameterSet>',
        "resources/d.ssm": '<ssm:ParameterMapping XMLNS version="1.0">'
        '<ssm:MappingEntry source="pump.gain" target="p"/></ssm:ParameterMapping>',
    }
    system = f'<ssd:System name="top"><ssd:Elements>{c}{d}</ssd:Elements></ssd:System>'
    r = run_ssp(ssd_package(tmp_path, conform_fmu, system, members), tmp_path / "out")
    assert r.error is None
    t = r.data["time"]
    assert np.allclose(r.data["c.x"], (2.0 * 2.5 + 1.0) * t, rtol=1e-12, atol=0)
    assert np.all(r.data["c.bOut"] == 1.0) and np.all(r.data["c.kOut"] == 7)
    assert np.allclose(r.data["d.x"], 4.0 * t, rtol=1e-12, atol=0)


def test_boolean_and_integer_mappings_on_connections_map_their_values(conform_fmu, tmp_path):
    # c.kOut = 1 -> {0: 5, 1: 9} -> f.k; c.kOut -> {0: 5} -> g.k (1 has no entry: unchanged);
    # c.bOut = true -> {true: false} -> f.b; c.bOut -> g.b unmapped
    system = (
        '<ssd:System name="top"><ssd:Elements>'
        + conform(
            "c", "kOut output Integer; bOut output Boolean", values(("k", "Integer", 1), ("b", "Boolean", "true"))
        )
        + conform("f", "k input Integer; b input Boolean; kOut output Integer; bOut output Boolean")
        + conform("g", "k input Integer; b input Boolean; kOut output Integer; bOut output Boolean")
        + "</ssd:Elements><ssd:Connections>"
        + connection("c.kOut", "f.k", value_map("Integer", {0: 5, 1: 9}))
        + connection("c.kOut", "g.k", value_map("Integer", {0: 5}))
        + connection("c.bOut", "f.b", value_map("Boolean", {"true": "false"}))
        + connection("c.bOut", "g.b")
        + "</ssd:Connections></ssd:System>"
    )
    r = run_ssp(ssd_package(tmp_path, conform_fmu, system), tmp_path / "out")
    assert r.error is None
    assert np.all(r.data["c.kOut"] == 1) and np.all(r.data["c.bOut"] == 1.0)
    assert np.all(r.data["f.kOut"] == 9) and np.all(r.data["f.bOut"] == 0.0)
    assert np.all(r.data["g.kOut"] == 1) and np.all(r.data["g.bOut"] == 1.0)


GEAR_A = {"P": 1, "R": 2, "N": 3, "D": 4}  # the two FMUs' declared types: the same names, other values
GEAR_B = {"D": 1, "N": 2, "R": 3, "P": 4, "L": 5}


@pytest.fixture(scope="module")
def gear_fmus(tmp_path_factory):
    """conform.c with its k -> kOut feedthrough an FMI 2.0 Enumeration of type GEAR_A, and of GEAR_B."""
    folder = tmp_path_factory.mktemp("gears")
    return {
        "resources/a.fmu": build_conform_fmu(folder, "a.fmu", enumeration=GEAR_A),
        "resources/b.fmu": build_conform_fmu(folder, "b.fmu", enumeration=GEAR_B),
    }


def gear(name: str, fmu: str, connectors: str, bindings: str = "") -> str:
    """A component of resources/{fmu}.fmu; a connector type Enumeration:NAME names an SSD enumeration."""
    text = conform(name, connectors, bindings).replace("resources/conform.fmu", f"resources/{fmu}.fmu")
    for named in ("GearA", "Missing"):
        text = text.replace(f"<ssc:Enumeration:{named}/>", f'<ssc:Enumeration name="{named}"/>')
    return text


def test_enumerations_go_by_item_name_through_connections_mappings_and_bindings(conform_fmu, gear_fmus, tmp_path):
    # by hand, from SSP 1.0 §4.5.2 (an Enumeration value is the name of its item):
    # c.k bound to item "R": c.kOut = R, A's value 2 (its connector names GearA of ssd:Enumerations)
    # c.kOut -> f.k (B), no transformation: item R of B, 3
    # c.kOut -> g.k (B) through {R -> L}: L of B, 5
    # c.kOut -> h.k (A) through {P -> D}: R has no entry and keeps its name: R of A, 2
    # d.k (B) bound through a parameter mapping gear -> k with {N -> P}: "N" becomes P of B, 4
    # e.k (A) bound by the system (hierarchical name e.k) to "D": D of A, 4
    mapping = (
        '<ssd:ParameterMapping><ssm:ParameterMapping version="1.0"><ssm:MappingEntry source="gear" target="k">'
        f"{enum_map({'N': 'P'})}</ssm:MappingEntry></ssm:ParameterMapping></ssd:ParameterMapping>"
    )
    system = (
        '<ssd:System name="top"><ssd:Elements>'
        + gear("c", "a", "kOut output Enumeration:GearA", values(("k", "Enumeration", "R")))
        + gear("f", "b", "k input Enumeration; kOut output Enumeration")
        + gear("g", "b", "k input Enumeration")
        + gear("h", "a", "k input Enumeration")
        + gear("d", "b", "kOut output Enumeration", values(("gear", "Enumeration", "N"), mapping=mapping))
        + gear("e", "a", "kOut output Enumeration")
        + "</ssd:Elements><ssd:Connections>"
        + connection("c.kOut", "f.k")
        + connection("c.kOut", "g.k", enum_map({"R": "L"}))
        + connection("c.kOut", "h.k", enum_map({"P": "D"}))
        + f"</ssd:Connections><ssd:ParameterBindings>{values(('e.k', 'Enumeration', 'D'))}</ssd:ParameterBindings>"
        + "</ssd:System>"
    )
    path = ssd_package(tmp_path, conform_fmu, system, fmus=gear_fmus, after=GEAR_A_SSD)
    r = run_ssp(path, tmp_path / "out")
    assert r.error is None
    for column, value in (("c.kOut", 2), ("f.kOut", 3), ("g.kOut", 5), ("h.kOut", 2), ("d.kOut", 4), ("e.kOut", 4)):
        assert np.all(r.data[column] == value), column


GEAR_A_SSD = (
    '<ssd:Enumerations><ssc:Enumeration name="GearA">'
    + "".join(f'<ssc:Item name="{n}" value="{v}"/>' for n, v in GEAR_A.items())
    + "</ssc:Enumeration></ssd:Enumerations>"
)


def enum_map(table: dict) -> str:
    return value_map("Enumeration", table)


@pytest.mark.parametrize(
    "case, message",
    [
        (
            "mapped to no item",
            "connection c.kOut -> f.k: ssc:EnumerationMappingTransformation: 'X' is no item of the target "
            "(D, N, R, P, L)",
        ),
        (
            "mapped from no item",
            "connection c.kOut -> f.k: ssc:EnumerationMappingTransformation: 'L' is no item of the source (P, R, N, D)",
        ),
        ("bound to no item", "component 'c': start value 'k': 'X' is no item of its enumeration (P, R, N, D)"),
        ("an enumeration the SSD lacks", "the enumeration 'Missing' of its connector is not in the SSD's"),
    ],
)
def test_an_enumeration_the_package_gets_wrong_is_refused_naming_it(
    conform_fmu, gear_fmus, tmp_path, capsys, case, message
):
    item = "X" if case == "bound to no item" else "R"
    kind = "Enumeration:Missing" if case == "an enumeration the SSD lacks" else "Enumeration"
    table = {"mapped to no item": {"R": "X"}, "mapped from no item": {"L": "D"}}.get(case)
    system = (
        '<ssd:System name="top"><ssd:Elements>'
        + gear("c", "a", f"kOut output {kind}", values(("k", "Enumeration", item)))
        + gear("f", "b", "k input Enumeration")
        + "</ssd:Elements><ssd:Connections>"
        + connection("c.kOut", "f.k", enum_map(table) if table else "")
        + "</ssd:Connections></ssd:System>"
    )
    path = ssd_package(tmp_path, conform_fmu, system, fmus=gear_fmus, after=GEAR_A_SSD)
    code = cosim_main(["run", "--ssp", str(path), "--no-plots", "--no-progress", "-o", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1
    assert message in err and err.startswith("cosim: error: SSP package.ssp: "), err
    assert not (tmp_path / "out").exists()


def test_system_parameter_bindings_flow_through_connections_and_win_over_lower_levels(conform_fmu, tmp_path):
    # top binds its parameter connector gain = 1.5 and sub.f.p = 4 (by hierarchical name);
    # gain -> [2 v] -> c.p (over c's own p = P); gain -> [v + 10] -> sub.q -> e.p;
    # sub.f's own p = 5 loses to the higher level's 4
    sub = (
        '<ssd:System name="sub"><ssd:Connectors><ssd:Connector name="q" kind="parameter"><ssc:Real/></ssd:Connector>'
        "</ssd:Connectors><ssd:Elements>"
        + conform("f", "x output Real", values(("p", "Real", 5.0)))
        + conform("e", "p parameter Real; x output Real")
        + "</ssd:Elements><ssd:Connections>"
        + connection("q", "e.p")
        + "</ssd:Connections></ssd:System>"
    )
    system = (
        '<ssd:System name="top"><ssd:Connectors><ssd:Connector name="gain" kind="parameter"><ssc:Real/>'
        "</ssd:Connector></ssd:Connectors>"
        + f"<ssd:Elements>{conform('c', 'p parameter Real; x output Real', values(('p', 'Real', P)))}{sub}"
        + "</ssd:Elements><ssd:Connections>"
        + connection("gain", "c.p", linear(2.0))
        + connection("gain", "sub.q", linear(1.0, 10.0))
        + "</ssd:Connections>"
        + f"<ssd:ParameterBindings>{values(('gain', 'Real', 1.5), ('sub.f.p', 'Real', 4.0))}</ssd:ParameterBindings>"
        + "</ssd:System>"
    )
    r = run_ssp(ssd_package(tmp_path, conform_fmu, system), tmp_path / "out")
    assert r.error is None
    t = r.data["time"]
    assert r.summary["connections"] == []  # parameters only: nothing exchanged during the run
    assert np.allclose(r.data["c.x"], 3.0 * t, rtol=1e-12, atol=0)
    assert np.allclose(r.data["sub.e.x"], 11.5 * t, rtol=1e-12, atol=0)
    assert np.allclose(r.data["sub.f.x"], 4.0 * t, rtol=1e-12, atol=0)


def test_a_signal_dictionary_carries_a_signal_between_its_references(conform_fmu, tmp_path):
    # c.x -> [2 v] -> top's reference busRef.speed = bus entry speed; inside sub, the reference
    # r (bus looked up in the enclosing system) gives speed -> [v + 1] -> f.u
    dictionary = (
        '<ssd:SignalDictionaries><ssd:SignalDictionary name="bus"><ssb:SignalDictionary version="1.0">'
        '<ssb:DictionaryEntry name="speed"><ssc:Real/></ssb:DictionaryEntry>'
        '<ssb:DictionaryEntry name="label"><ssc:String/></ssb:DictionaryEntry>'
        "</ssb:SignalDictionary></ssd:SignalDictionary></ssd:SignalDictionaries>"
    )
    reference = (
        '<ssd:SignalDictionaryReference name="{}" dictionary="bus"><ssd:Connectors>'
        '<ssd:Connector name="speed" kind="{}"><ssc:Real/></ssd:Connector></ssd:Connectors>'
        "</ssd:SignalDictionaryReference>"
    )
    sub = (
        '<ssd:System name="sub"><ssd:Elements>'
        + reference.format("r", "output")
        + conform("f", "u input Real; y output Real")
        + f"</ssd:Elements><ssd:Connections>{connection('r.speed', 'f.u', linear(1.0, 1.0))}</ssd:Connections>"
        "</ssd:System>"
    )
    system = (
        '<ssd:System name="top"><ssd:Elements>'
        + conform("c", "x output Real", values(("p", "Real", P)))
        + reference.format("busRef", "input")
        + sub
        + f"</ssd:Elements><ssd:Connections>{connection('c.x', 'busRef.speed', linear(2.0))}</ssd:Connections>"
        + dictionary
        + "</ssd:System>"
    )
    r = run_ssp(ssd_package(tmp_path, conform_fmu, system), tmp_path / "out")
    assert r.error is None
    assert r.summary["connections"] == ["c.x -> sub.f.u"]
    t = r.data["time"]
    assert np.allclose(r.data["sub.f.y"], jacobi_feed(t, 1.0, lambda s: 2.0 * P * s + 1.0), rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize(
    "case, message",
    [
        (
            "enumeration mapping of reals",
            "connection c.x -> f.u: an ssc:EnumerationMappingTransformation of Real values",
        ),
        ("signal dictionary of another type", "system 'top': signal dictionary 'd': type 'text/csv' is not supported"),
        (
            "signal dictionary reference",
            "system 'top': signal dictionary reference 'bus': no signal dictionary 'd' in its system or an enclosing",
        ),
        ("boolean mapping of reals", "connection c.x -> f.u: an ssc:BooleanMappingTransformation of Real values"),
        (
            "unmapped source",
            "component 'c': ParameterBinding: ssd:ParameterMapping: MappingEntry 'gain' -> 'p': the parameter "
            "source has no parameter 'gain'",
        ),
        ("unknown system parameter", "system 'top': ParameterBindings: 'nothing.p' names no connector"),
        (
            "system connector of another type",
            "connection c.x -> sub.g.u: type mismatch: it passes sub.in of type Integer, carries Real",
        ),
    ],
)
def test_an_ssp_element_the_master_does_not_apply_is_refused_naming_it(conform_fmu, tmp_path, capsys, case, message):
    mapping = {
        "unmapped source": '<ssd:ParameterMapping><ssm:ParameterMapping version="1.0">'
        '<ssm:MappingEntry source="gain" target="p"/></ssm:ParameterMapping></ssd:ParameterMapping>'
    }.get(case, "")
    transformation = {
        "enumeration mapping of reals": '<ssc:EnumerationMappingTransformation><ssc:MapEntry source="a" '
        'target="b"/></ssc:EnumerationMappingTransformation>',
        "boolean mapping of reals": value_map("Boolean", {"true": "false"}),
    }.get(case, "")
    extra = {
        "signal dictionary of another type": '<ssd:SignalDictionaries><ssd:SignalDictionary name="d" type="text/csv"/>'
        "</ssd:SignalDictionaries>",
        "unknown system parameter": f"<ssd:ParameterBindings>{values(('nothing.p', 'Real', 1))}</ssd:ParameterBindings>",
    }.get(case, "")
    reference = '<ssd:SignalDictionaryReference name="bus" dictionary="d"/>' if "reference" in case else ""
    more = ""
    if case == "system connector of another type":
        reference = (
            '<ssd:System name="sub"><ssd:Connectors><ssd:Connector name="in" kind="input"><ssc:Integer/>'
            "</ssd:Connector></ssd:Connectors><ssd:Elements>"
            + conform("g", "u input Real")
            + f"</ssd:Elements><ssd:Connections>{connection('in', 'g.u')}</ssd:Connections></ssd:System>"
        )
        more = connection("c.x", "sub.in")
    system = (
        '<ssd:System name="top"><ssd:Elements>'
        + conform("c", "x output Real", values(("p", "Real", P), mapping=mapping))
        + conform("f", "u input Real")
        + reference
        + "</ssd:Elements><ssd:Connections>"
        + connection("c.x", "f.u", transformation)
        + more
        + f"</ssd:Connections>{extra}</ssd:System>"
    )
    path = ssd_package(tmp_path, conform_fmu, system)
    code = cosim_main(["run", "--ssp", str(path), "--no-plots", "--no-progress", "-o", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1
    assert err.startswith(f"cosim: error: SSP package.ssp: {message}"), err
    assert not (tmp_path / "out").exists()


# ---- a Model Exchange-only FMU: the master integrates it --------------------------------

G, E, T_KICK, KICK, H0 = 9.81, 0.8, 0.3, 2.0, 1.0  # bounce.c's defaults
BOUNCE = ("b", "bounce", [("h", "output", "Real", None), ("bounces", "output", "Real", None)])


def ball(times: np.ndarray, e: float = E) -> tuple[np.ndarray, np.ndarray]:
    """The ball's height and bounce count at ``times``, event by event in closed form: free
    fall h + v tau - g tau^2 / 2 between the impacts (the root tau = (v + sqrt(v^2 + 2 g h)) / g)
    and the kick at T_KICK, written here from the model's statement, not from bounce.c."""
    t, h, v, n, kicked = 0.0, H0, 0.0, 0, False
    heights, counts = [], []
    for target in times:
        while True:
            impact = t + (v + math.sqrt(v * v + 2 * G * h)) / G
            kick = T_KICK if not kicked else math.inf
            nxt = min(impact, kick)
            if nxt > target:
                break
            tau = nxt - t
            h, v, t = h + v * tau - G * tau * tau / 2, v - G * tau, nxt
            if nxt == kick:
                v, kicked = v + KICK, True
            else:
                h, v, n = 0.0, -e * v, n + 1
        tau = target - t
        heights.append(h + v * tau - G * tau * tau / 2)
        counts.append(n)
    return np.array(heights), np.array(counts)


@pytest.fixture(scope="module")
def bounce_fmu(tmp_path_factory):
    return build_bounce_fmu(tmp_path_factory.mktemp("bounce"))


def test_a_model_exchange_fmu_runs_with_its_state_time_and_step_events_located(bounce_fmu, tmp_path):
    h = 0.01
    package = write_ssp(tmp_path / "ball.ssp", {"bounce": bounce_fmu}, [BOUNCE], [], stop=1.5, step=h)
    r = run_ssp(package, tmp_path / "out")
    assert r.error is None
    t = r.data["time"]
    exact_h, exact_n = ball(t)
    assert np.array_equal(r.data["b.bounces"], exact_n) and exact_n[-1] >= 2  # every bounce, none extra
    assert np.max(np.abs(r.data["b.h"] - exact_h)) < 1e-5  # the events located, not stepped over
    # fmpy's own Model Exchange run (CVode) at the same tolerance, on the same grid
    ref = fmpy.simulate_fmu(str(bounce_fmu), stop_time=1.5, output_interval=h, relative_tolerance=1e-6)
    last = {round(float(tt), 9): i for i, tt in enumerate(ref["time"])}  # after an event: its last row
    rows = [last[round(float(tt), 9)] for tt in t]
    assert np.max(np.abs(r.data["b.h"] - ref["h"][rows])) < 1e-4
    # step events (fmi2CompletedIntegratorStep asking for event mode) change nothing here
    package = write_ssp(
        tmp_path / "steps.ssp",
        {"bounce": bounce_fmu},
        [BOUNCE],
        [],
        parameters={"b": {"stepEvents": 1.0}},
        stop=1.5,
        step=h,
    )
    r_steps = run_ssp(package, tmp_path / "out_steps")
    assert r_steps.error is None and np.array_equal(r_steps.data["b.bounces"], exact_n)
    assert np.max(np.abs(r_steps.data["b.h"] - exact_h)) < 1e-5


def test_a_model_exchange_fmu_rolls_back_through_its_fmu_state(bounce_fmu):
    from cosim.fmi.slaves import make_slave

    with make_slave(bounce_fmu, "b") as s:
        assert type(s).__name__ == "MeSlave" and s.can_rollback
        s.bind(["u"], ["h", "bounces"])
        s.initialize(0.0)
        for k in range(40):
            s.do_step(k * 0.01, 0.01)
        s.save_state(1)
        for k in range(40, 60):  # over the first bounce
            s.do_step(k * 0.01, 0.01)
        s.get_outputs()
        first = s.outputs.copy()
        s.restore_state(1)
        s.release_state(1)
        for k in range(40, 60):
            s.do_step(k * 0.01, 0.01)
        s.get_outputs()
        assert np.array_equal(s.outputs, first) and first[1] == 1
        # the held input is the FMU's: an upward acceleration of 2 g turns the fall around
        s.inputs[:] = 2 * G
        s.set_inputs()
        h_before = s.get_real(["h"])[0]
        for k in range(60, 80):
            s.do_step(k * 0.01, 0.01)
        assert s.get_real(["v"])[0] > 0 and s.get_real(["h"])[0] > h_before


# ---- FMI 3.0 Co-Simulation: every imported type, on a hand-written FMU --------------------

K3, X03 = 3.0, 2.0  # the bound rate and initial value, not the FMU's defaults (2 and 1)


@pytest.fixture(scope="module")
def conform3_fmu(tmp_path_factory):
    return build_conform3_fmu(tmp_path_factory.mktemp("conform3"))


def test_the_fmi3_fmu_passes_the_fmi3_schema_and_the_validators(conform3_fmu, tmp_path):
    from fmpy.validation import validate_fmu as fmpy_validate

    from fmu_build.validate import validate_fmu

    md = fmpy.read_model_description(str(conform3_fmu), validate=True)  # the FMI 3.0 XSD, then fmpy's checks
    assert md.fmiVersion == "3.0" and {v.type for v in md.modelVariables} == {
        "Float64",
        "Int32",
        "Int64",
        "Boolean",
        "String",
        "Enumeration",
    }
    assert fmpy_validate(str(conform3_fmu)) == []
    assert validate_fmu(conform3_fmu) == []  # with its smoke test: the binary instantiates and steps
    # the checks can fail: an Enumeration without its declared type is no FMI 3.0
    bad = build_conform3_fmu(
        tmp_path,
        extra='\n    <Enumeration name="loose" valueReference="30" causality="parameter" '
        'variability="fixed" start="1"/>',
    )
    with pytest.raises(Exception, match="declaredType"):
        fmpy.read_model_description(str(bad), validate=True)


def test_an_fmi3_fmu_takes_and_gives_every_imported_type_through_the_slave(conform3_fmu):
    """The master's FMI 3.0 slave alone: parameters and inputs of each type set by name, the typed
    outputs read back through the FMI 2.0 named calls the rest of the master makes, the state
    against the closed form x0 e^(-k t), and an FMU-state rollback repeating the steps exactly."""
    from cosim.fmi.slave3 import Fmu3Slave

    big = 2**40 + 5  # an Int64 no Int32 holds
    with Fmu3Slave(conform3_fmu, "t") as s:
        assert s.fmi3_types["i64"] == "Int64" and s.fmi3_types["gear"] == "Enumeration"
        s.set_parameters(
            {"k": K3, "x0": X03, "label": "pressure", "i32": -7, "i64": big, "b": True, "gear": GEAR3["D"]}
        )
        s.bind([], ["x"])
        s.initialize(0.0, 1.0)
        vr = {n: s.variable(n).valueReference for n in ("i32Out", "i64Out", "labelLength", "gearOut", "bOut")}
        assert s.fmu.getInteger([vr["i32Out"], vr["labelLength"]]) == [-7 + 1, len("pressure")]
        assert s.fmu.getInteger([vr["i64Out"]]) == [big + I64_OFFSET]  # 64 bits through
        assert s.fmu.getInteger([vr["gearOut"]]) == [GEAR3["D"]] and s.fmu.getBoolean([vr["bOut"]]) == [False]
        s.fmu.setInteger([s.variable("i64").valueReference], [-big])
        s.fmu.setBoolean([s.variable("b").valueReference], [False])
        assert s.fmu.getInteger([vr["i64Out"]]) == [I64_OFFSET - big] and s.fmu.getBoolean([vr["bOut"]]) == [True]
        h, rows = 0.01, []
        for n in range(10):
            s.do_step(n * h, h)
            s.get_outputs()
            rows.append(s.outputs[0])
            if n == 4:
                s.save_state(0)
        t = h * np.arange(1, 11)
        np.testing.assert_allclose(rows, X03 * np.exp(-K3 * t), rtol=1e-13, atol=0)
        s.restore_state(0)
        s.release_state(0)
        redo = []
        for n in range(5, 10):
            s.do_step(n * h, h)
            s.get_outputs()
            redo.append(s.outputs[0])
        assert redo == rows[5:]  # bit for bit
        assert s.fmu.getInteger([s.variable("steps").valueReference]) == [10]  # restored with the state
    with Fmu3Slave(conform3_fmu, "t") as s, pytest.raises(cosim.CosimError, match=r"refused gear = 9"):
        s.set_parameters({"gear": 9})  # no item of Gear: the FMU's fmi3SetInt64 refuses it


def mixed_system() -> str:
    """conform3 (FMI 3.0) fed by FMI 2.0 conform instances: c.kOut = 7 into the Int32 and Int64
    inputs, c.bOut = true into the Boolean, and g's Enumeration output (item R of GEAR_B, value 3)
    into the Enumeration gear (R of conform3's Gear, value 2)."""
    three = (
        "i32 input Integer; i64 input Integer; b input Boolean; gear input Enumeration; x output Real; "
        "i32Out output Integer; i64Out output Integer; bOut output Boolean; labelLength output Integer; "
        "gearOut output Enumeration; steps output Integer"
    )
    return (
        '<ssd:System name="top"><ssd:Elements>'
        + conform(
            "c", "kOut output Integer; bOut output Boolean", values(("k", "Integer", 7), ("b", "Boolean", "true"))
        )
        + conform("g", "kOut output Enumeration", values(("k", "Enumeration", "R"))).replace(
            "resources/conform.fmu", "resources/b.fmu"
        )
        + conform("t", three, values(("k", "Real", K3), ("x0", "Real", X03))).replace(
            "resources/conform.fmu", "resources/conform3.fmu"
        )
        + "</ssd:Elements><ssd:Connections>"
        + connection("c.kOut", "t.i32")
        + connection("c.kOut", "t.i64")
        + connection("c.bOut", "t.b")
        + connection("g.kOut", "t.gear")
        + "</ssd:Connections></ssd:System>"
    )


@pytest.mark.parametrize("isolate", ["never", "always"])
def test_fmi2_integer_boolean_and_enumeration_outputs_feed_an_fmi3_fmu_as_fmpy_runs_it(
    conform_fmu, conform3_fmu, gear_fmus, tmp_path, monkeypatch, isolate
):
    monkeypatch.setenv("HYDROCOSIM_ISOLATE", isolate)
    fmus = {"resources/b.fmu": gear_fmus["resources/b.fmu"], "resources/conform3.fmu": conform3_fmu}
    r = run_ssp(ssd_package(tmp_path, conform_fmu, mixed_system(), fmus=fmus), tmp_path / "out")
    assert r.error is None
    t = r.data["time"]
    assert t[0] == 0.0 and math.isclose(t[-1], STOP)
    np.testing.assert_allclose(r.data["t.x"], X03 * np.exp(-K3 * t), rtol=1e-13, atol=0)
    # by hand: i32 = i64 = 7, b = true, gear = R (2 in Gear, where GEAR_B's R is 3)
    expected = {"t.i32Out": 8, "t.i64Out": 7 + I64_OFFSET, "t.bOut": 0.0, "t.gearOut": GEAR3["R"], "t.labelLength": 4}
    for column, value in expected.items():
        assert np.all(r.data[column] == value), column
    assert GEAR_B["R"] != GEAR3["R"] and np.all(r.data["g.kOut"] == GEAR_B["R"])  # by name, not by value
    ref = fmpy.simulate_fmu(
        str(conform3_fmu),
        start_values={"k": K3, "x0": X03, "i32": 7, "i64": 7, "b": True, "gear": GEAR3["R"]},
        output_interval=H,
        stop_time=STOP,
    )
    np.testing.assert_allclose(ref["time"], t, rtol=0, atol=1e-15)
    np.testing.assert_allclose(r.data["t.x"], ref["x"], rtol=1e-14, atol=0)
    for name in ("i32Out", "i64Out", "bOut", "gearOut", "labelLength", "steps"):
        np.testing.assert_array_equal(r.data[f"t.{name}"], ref[name].astype(float), err_msg=name)


@pytest.mark.parametrize("scheme", ["jacobi", "gauss-seidel"])
def test_an_fmi3_counter_goes_to_fmi2_and_back_with_the_schemes_delays(conform_fmu, conform3_fmu, tmp_path, scheme):
    # t.steps (FMI 3.0 Int32) = n at t_n -> c.k (FMI 2.0 Integer) -> c.kOut -> u.i64 (FMI 3.0 Int64),
    # in document order t, c, u. By hand from docs/ssp.md: jacobi carries the sources' values at
    # t_k into the step to t_k+1, one step per link (c.kOut = n - 1, u.i64 = n - 2, both from 0 up);
    # gauss-seidel feeds each just before its step from the sources already at t_k+1 (both n).
    three = "conform3.fmu"
    system = (
        '<ssd:System name="top"><ssd:Elements>'
        + conform("t", "steps output Integer").replace("conform.fmu", three)
        + conform("c", "k input Integer; kOut output Integer")
        + conform("u", "i64 input Integer; i64Out output Integer").replace("conform.fmu", three)
        + "</ssd:Elements><ssd:Connections>"
        + connection("t.steps", "c.k")
        + connection("c.kOut", "u.i64")
        + "</ssd:Connections></ssd:System>"
    )
    path = ssd_package(tmp_path, conform_fmu, system, fmus={f"resources/{three}": conform3_fmu})
    r = run_ssp(path, tmp_path / "out", scheme=scheme)
    assert r.error is None
    n = np.arange(len(r.data["time"]))
    assert len(n) == round(STOP / H) + 1 and np.array_equal(r.data["t.steps"], n)
    lag = 1 if scheme == "jacobi" else 0
    assert np.array_equal(r.data["c.kOut"], np.maximum(n - lag, 0))
    assert np.array_equal(r.data["u.i64Out"], np.maximum(n - 2 * lag, 0) + float(I64_OFFSET))


REFUSED3 = {
    "array": (
        '\n    <Float64 name="gains" valueReference="20" causality="parameter" variability="fixed" start="1 2 3">'
        '<Dimension start="3"/></Float64>',
        "'gains' is an array variable",
    ),
    "clock": (
        '\n    <Clock name="tick" valueReference="21" causality="input" intervalVariability="triggered"/>',
        "'tick' is a clock",
    ),
    "clocked variable": (
        '\n    <Int32 name="count" valueReference="22" causality="output" variability="discrete" clocks="21"/>'
        '\n    <Clock name="tick" valueReference="21" causality="input" intervalVariability="triggered"/>',
        "'count' is a clocked variable",
    ),
}


@pytest.mark.parametrize("case", REFUSED3)
def test_an_fmi3_array_or_clock_is_refused_naming_the_variable(conform_fmu, tmp_path, capsys, case):
    from cosim.fmi.worker import open_slave

    extra, message = REFUSED3[case]
    bad = build_conform3_fmu(tmp_path, extra=extra)
    with pytest.raises(cosim.CosimError, match=message):
        open_slave(bad)
    system = (
        '<ssd:System name="top"><ssd:Elements>'
        + conform("t", "x output Real").replace("resources/conform.fmu", "resources/conform3.fmu")
        + "</ssd:Elements></ssd:System>"
    )
    path = ssd_package(tmp_path, conform_fmu, system, fmus={"resources/conform3.fmu": bad})
    code = cosim_main(["run", "--ssp", str(path), "--no-plots", "--no-progress", "-o", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and message in err and "Traceback" not in err, err
    assert not (tmp_path / "out").exists()


def test_the_conformance_table_lists_every_case():
    import re

    table = (Path(__file__).parent.parent / "docs" / "conformance.md").read_text()
    listed = set(re.findall(r"`(test_\w+)`", table)) - {"test_the_conformance_table_lists_every_case"}
    here = {name for name in globals() if name.startswith("test_")} - {"test_the_conformance_table_lists_every_case"}
    assert listed == here, (sorted(here - listed), sorted(listed - here))
