"""`cosim run --ssp`: an SSP 1.0 system of FMUs run by the master (cosim/fmi/ssp_import.py).

The system: a counter (tests/models_ssp/counter: y = slope·k after its k-th step, slope set
by the SSD's ParameterBinding) and a chain of two feedthroughs (y = the u of the last step).
With y of every component 0 at t_0:

- jacobi: each link delays by one step, so after step k feed1.y = slope·(k−1) and
  feed2.y = slope·(k−2) (0 where negative);
- gauss-seidel in document order: each is fed the value of this step, feed1.y = feed2.y =
  slope·k.

libcosim (its fixed-step algorithm is a Jacobi coupling) runs the same file and must give
the master's jacobi values at every step, exactly: the values are multiples of the slope.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np
import pytest

from cosim.cli.main import main
from cosim.errors import CosimError
from cosim.fmi.ssp import NS
from cosim.fmi.ssp_import import run_ssp

MODELS = Path(__file__).parent / "models_ssp"
SLOPE = 0.5
H = 0.01
STEPS = 50


@pytest.fixture(scope="module")
def fmus(build_fmu_factory):
    return {
        "counter": build_fmu_factory(MODELS / "counter" / "counter.toml"),
        "feedthrough": build_fmu_factory(MODELS / "feedthrough" / "feedthrough.toml"),
    }


def q(prefix, tag):
    return f"{{{NS[prefix]}}}{tag}"


def write_ssp(path, fmus, components, connections, *, parameters=None, stop=STEPS * H, step=H, fmu_files=None) -> Path:
    """A package: components [(name, fmu key, [(connector, kind, type, unit)])], connections
    [(a, ca, b, cb)], parameters {component: {name: value}}; the FMU files by key go into
    resources/ (fmu_files overrides them)."""
    for prefix, uri in NS.items():
        ET.register_namespace(prefix, uri)
    files = {**fmus, **(fmu_files or {})}
    root = ET.Element(q("ssd", "SystemStructureDescription"), {"version": "1.0", "name": "chain"})
    system = ET.SubElement(root, q("ssd", "System"), {"name": "chain"})
    elements = ET.SubElement(system, q("ssd", "Elements"))
    for name, key, connectors in components:
        c = ET.SubElement(
            elements,
            q("ssd", "Component"),
            {"name": name, "type": "application/x-fmu-sharedlibrary", "source": f"resources/{key}.fmu"},
        )
        cs = ET.SubElement(c, q("ssd", "Connectors"))
        for cname, kind, t, unit in connectors:
            cn = ET.SubElement(cs, q("ssd", "Connector"), {"name": cname, "kind": kind})
            ET.SubElement(cn, q("ssc", t), {"unit": unit} if unit else {})
        if parameters and name in parameters:
            pb = ET.SubElement(ET.SubElement(c, q("ssd", "ParameterBindings")), q("ssd", "ParameterBinding"))
            pset = ET.SubElement(
                ET.SubElement(pb, q("ssd", "ParameterValues")),
                q("ssv", "ParameterSet"),
                {"version": "1.0", "name": "start"},
            )
            ps = ET.SubElement(pset, q("ssv", "Parameters"))
            for pname, value in parameters[name].items():
                ET.SubElement(
                    ET.SubElement(ps, q("ssv", "Parameter"), {"name": pname}),
                    q("ssv", "Real"),
                    {"value": repr(float(value))},
                )
    conns = ET.SubElement(system, q("ssd", "Connections"))
    for a, ca, b, cb in connections:
        ET.SubElement(
            conns,
            q("ssd", "Connection"),
            {"startElement": a, "startConnector": ca, "endElement": b, "endConnector": cb},
        )
    exp = ET.SubElement(root, q("ssd", "DefaultExperiment"), {"startTime": "0.0", "stopTime": repr(stop)})
    if step is not None:
        a = ET.SubElement(
            ET.SubElement(exp, q("ssd", "Annotations")), q("ssc", "Annotation"), {"type": "com.opensimulationplatform"}
        )
        ET.SubElement(
            ET.SubElement(a, q("osp", "Algorithm")), q("osp", "FixedStepAlgorithm"), {"baseStepSize": repr(step)}
        )
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("SystemStructure.ssd", ET.tostring(root, encoding="UTF-8", xml_declaration=True))
        for key in {key for _, key, _ in components}:
            z.write(files[key], f"resources/{key}.fmu")
    return Path(path)


COUNTER = ("counter", "counter", [("y", "output", "Real", "m"), ("n", "output", "Integer", None)])
FEED1 = (
    "feed1",
    "feedthrough",
    [("u", "input", "Real", "m"), ("y", "output", "Real", "m"), ("w", "input", "Real", "s")],
)
FEED2 = ("feed2", "feedthrough", [("u", "input", "Real", "m"), ("y", "output", "Real", "m")])
CHAIN = [("counter", "y", "feed1", "u"), ("feed1", "y", "feed2", "u")]


@pytest.fixture(scope="module")
def chain(fmus, tmp_path_factory):
    return write_ssp(
        tmp_path_factory.mktemp("ssp") / "chain.ssp",
        fmus,
        [COUNTER, FEED1, FEED2],
        CHAIN,
        parameters={"counter": {"slope": SLOPE}},
    )


def delayed(k, d):
    return SLOPE * np.maximum(k - d, 0)


def test_jacobi_delays_one_step_per_link(chain, tmp_path):
    r = run_ssp(chain, tmp_path / "run", scheme="jacobi")
    assert r.error is None
    k = np.arange(STEPS + 1)
    d = r.data
    np.testing.assert_array_equal(d["time"], k * H)
    np.testing.assert_array_equal(d["counter.y"], delayed(k, 0))
    np.testing.assert_array_equal(d["counter.n"], k)
    np.testing.assert_array_equal(d["feed1.y"], delayed(k, 1))
    np.testing.assert_array_equal(d["feed2.y"], delayed(k, 2))
    header = (tmp_path / "run" / "results.csv").read_text().splitlines()[0]
    assert header == '"time","counter.y","counter.n","feed1.y","feed2.y"'
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["macro_steps"] == STEPS and summary["macro_step_s"] == H
    assert summary["connections"] == ["counter.y -> feed1.u", "feed1.y -> feed2.u"]


def test_gauss_seidel_feeds_this_steps_values_in_document_order(chain, tmp_path):
    d = run_ssp(chain, tmp_path / "gs", scheme="gauss-seidel").data
    k = np.arange(STEPS + 1)
    np.testing.assert_array_equal(d["feed1.y"], delayed(k, 0))
    np.testing.assert_array_equal(d["feed2.y"], delayed(k, 0))


def test_libcosim_gives_the_masters_jacobi_values(chain, tmp_path):
    pytest.importorskip("libcosimpy")
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.WARNING)
    ours = run_ssp(chain, None, scheme="jacobi").data
    ex = CosimExecution.from_ssp_file(str(chain))
    observer = CosimObserver.create_last_value()
    ex.add_observer(observer)
    index = {n: ex.slave_index_from_instance_name(n) for n in ("counter", "feed1", "feed2")}
    vr = {c: {v.name.decode(): v.reference for v in ex.slave_variables(i)} for c, i in index.items()}
    got = {c: [] for c in index}
    for _ in range(STEPS):
        assert ex.step()
        for c, i in index.items():
            got[c].append(observer.last_real_values(i, [vr[c]["y"]])[0])
    for c in index:
        np.testing.assert_array_equal(np.array(got[c]), ours[f"{c}.y"][1:], err_msg=c)


def test_the_cli_runs_a_package(chain, tmp_path, capsys):
    out = tmp_path / "cli"
    assert main(["run", "--ssp", str(chain), "-o", str(out), "--no-plots", "--duration", "0.1"]) == 0
    rows = (out / "results.csv").read_text().splitlines()
    assert len(rows) == 1 + 11
    assert "10 macro steps" in capsys.readouterr().out


def refused(args, capsys) -> str:
    assert main(["run", "--no-plots", *args]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("cosim: error: "), err
    return err


@pytest.mark.parametrize(
    "case, message",
    [
        ("not a zip", "not a zip archive"),
        ("no ssd", "no SystemStructure.ssd"),
        ("unknown component", "no component 'feed9'"),
        ("unknown connector", "has no connector 'v'"),
        ("fmi 3", "FMI 3.0"),
        ("type mismatch", "type mismatch"),
        ("unit mismatch", "unit mismatch"),
        ("no step", "give --macro-step"),
    ],
)
def test_refusals_give_one_message_and_leave_the_output_alone(case, message, fmus, tmp_path, capsys):
    path = tmp_path / "bad.ssp"
    comps, conns, kw = [COUNTER, FEED1, FEED2], list(CHAIN), {}
    if case == "not a zip":
        path.write_text("not a zip")
    elif case == "no ssd":
        with zipfile.ZipFile(path, "w") as z:
            z.writestr("other.xml", "<a/>")
    else:
        if case == "unknown component":
            conns.append(("feed9", "y", "feed2", "u"))
        elif case == "unknown connector":
            conns = [("counter", "v", "feed1", "u")]
        elif case == "fmi 3":
            fmu3 = tmp_path / "fmi3.fmu"
            with zipfile.ZipFile(fmu3, "w") as z:
                z.writestr("modelDescription.xml", '<fmiModelDescription fmiVersion="3.0" modelName="x"/>')
            kw["fmu_files"] = {"feedthrough": fmu3}
        elif case == "type mismatch":
            conns = [("counter", "n", "feed1", "u")]
        elif case == "unit mismatch":
            conns = [("counter", "y", "feed1", "w")]
        elif case == "no step":
            kw["step"] = None
        write_ssp(path, fmus, comps, conns, **kw)
    out = tmp_path / "out"
    out.mkdir()
    (out / "results.csv").write_text("previous\n")
    before = sorted(p.name for p in tmp_path.iterdir())
    err = refused(["--ssp", str(path), "-o", str(out)], capsys)
    assert message in err
    assert (out / "results.csv").read_text() == "previous\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_ssp_does_not_combine_with_machine_options(chain, capsys):
    assert "do not apply" in refused(["--ssp", str(chain), "--model", "x.toml"], capsys)


def test_a_scheme_other_than_jacobi_or_gauss_seidel_is_refused(chain, tmp_path):
    with pytest.raises(CosimError, match="jacobi or gauss-seidel"):
        run_ssp(chain, tmp_path / "x", scheme="jacobi/extrapolate")


# ---- the crane package of `cosim export-ssp` ------------------------------------------------

CRANE_STEPS = 1000
CRANE_SIGNALS = {
    "mechanics": ["lift_joint", "tilt_joint", "lift.stroke", "tilt.strokeRate"],
    "hydraulics": ["lift.F", "tilt.F", "lift.pA", "tilt.pB"],
}


@pytest.fixture(scope="module")
def crane(build_fmu_factory, tmp_path_factory):
    """The jib crane exported with lift.u = 5 V from t = 0 (in the SSD, no scenario) and
    the master's jacobi/hold run of the same machine and command."""
    from cosim.api import run_cosim
    from cosim.fmi.ssp import export_ssp
    from cosim.machine.inputs import Step

    jib = Path(__file__).parents[1] / "models" / "jib_crane.toml"
    hydraulics = build_fmu_factory("jib-hydraulics", preset="oil-1.9")
    folder = tmp_path_factory.mktemp("crane")
    exported = export_ssp(
        jib,
        folder / "crane.ssp",
        fmu=hydraulics,
        inputs={"lift.u": Step(5.0, 0.0)},
        duration=CRANE_STEPS * 1e-3,
        macro_step=1e-3,
    )
    assert exported.scenario is None
    master = run_cosim(
        jib,
        fmu=hydraulics,
        inputs={"lift.u": Step(5.0, 0.0)},
        duration=CRANE_STEPS * 1e-3,
        macro_step=1e-3,
        scheme="jacobi/hold",
        plots=False,
        progress=False,
    )
    return exported.path, master


def test_the_exported_crane_runs_as_the_masters_jacobi_hold(crane):
    """Both hand the FMUs the same values with the same step sizes: bit for bit."""
    path, master = crane
    d = run_ssp(path, None, scheme="jacobi").data
    assert d["time"].size == CRANE_STEPS + 1
    column = {"lift.F": "lift.force", "tilt.F": "tilt.force"}  # the master's names of FMU outputs
    for component, names in CRANE_SIGNALS.items():
        for n in names:
            np.testing.assert_array_equal(d[f"{component}.{n}"], master[column.get(n, n)], err_msg=n)
    assert d["mechanics.lift_joint"][-1] > 0.001  # the boom rose


def test_the_exported_crane_runs_as_in_libcosim(crane):
    """libcosim's step sizes are double(t_k+1) − double(t_k) of integer nanoseconds, not
    exactly H (tests/test_ssp_export.py): the same to rounding, of each signal's range."""
    pytest.importorskip("libcosimpy")
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.WARNING)
    path, _ = crane
    d = run_ssp(path, None, scheme="jacobi").data
    ex = CosimExecution.from_ssp_file(str(path))
    observer = CosimObserver.create_last_value()
    ex.add_observer(observer)
    index = {n: ex.slave_index_from_instance_name(n) for n in CRANE_SIGNALS}
    vr = {c: {v.name.decode(): v.reference for v in ex.slave_variables(i)} for c, i in index.items()}
    rows = {c: [] for c in index}
    for _ in range(CRANE_STEPS):
        assert ex.step()
        for c, names in CRANE_SIGNALS.items():
            rows[c].append(observer.last_real_values(index[c], [vr[c][n] for n in names]))
    for c, names in CRANE_SIGNALS.items():
        got = np.array(rows[c])
        for j, n in enumerate(names):
            ours = d[f"{c}.{n}"][1:]
            scale = float(np.max(np.abs(ours)))
            assert float(np.max(np.abs(got[:, j] - ours))) <= 1e-10 * scale, n


def test_a_libcosim_scenario_is_not_applied_and_the_run_says_so(fmus, tmp_path):
    path = write_ssp(tmp_path / "scenario.ssp", fmus, [COUNTER, FEED1, FEED2], CHAIN)
    with zipfile.ZipFile(path, "a") as z:
        z.writestr("extra/com.opensimulationplatform/scenario.json", '{"events": []}')
    said = []
    r = run_ssp(path, tmp_path / "out", log=said.append)
    assert r.summary["scenario_ignored"] and any("scenario" in m and "not applied" in m for m in said)
