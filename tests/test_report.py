"""report.html and the circuit diagram without a browser: the page is written by default and
only then, holds no network address, carries the recorded series with their extremes and
the machine's poses as the kernel gives them; the diagram names every component and node of
the circuit file (read here with tomllib), with dot and with the fallback layout; fmu-build
--diagram writes it; a prismatic joint's point is no body outline point."""

from __future__ import annotations

import json
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest

from cosim.api import load_machine, run_cosim
from cosim.output.results import read_results
from fmu_build import diagram as diagram_mod
from hydrocosim_models import MODELS_DIR

JIB_CIRCUIT = MODELS_DIR / "jib_hydraulics.toml"


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("report") / "run"
    result = run_cosim(None, duration=2.0, output_dir=out, plots=False, report=True, progress=False)
    return result


def page_data(path: Path) -> dict:
    text = path.read_text()
    blob = re.search(r'<script id="report-data" type="application/json">(.*?)</script>', text, re.S).group(1)
    return json.loads(blob)


def circuit_names(path: Path) -> tuple[set[str], set[str]]:
    data = tomllib.loads(path.read_text())
    comps = {c["name"] for c in data["components"]}
    nodes = {n["name"] for n in data["nodes"]}
    if any("tank" in c["ports"].values() for c in data["components"]):
        nodes.add("tank")
    return comps, nodes


def test_the_report_is_written_after_the_results_and_works_offline(run):
    page = run.files["report"]
    assert page == run.output_dir / "report.html" and page.is_file()
    text = page.read_text()
    # one file: no script, style or image from anywhere else
    assert not re.search(r"<(script|link|img)[^>]+(src|href)=", text)
    assert "Plotly" in text  # the library is in the page (the browser test sees no request leave it)
    assert not list(run.output_dir.glob(".report*"))  # no temporary left


def test_the_page_holds_every_signal_with_its_unit_and_its_extremes(run):
    data = page_data(run.files["report"])
    rows = read_results(run.files["results"])
    names = [s["name"] for s in data["series"]["signals"]]
    assert names == [c for c in rows if c != "time"]
    units = json.loads(run.files["summary"].read_text())["units"]
    for s in data["series"]["signals"]:
        assert s["unit"] == units[s["name"]]
        y = np.array([np.nan if v is None else v for v in s["y"]])
        full = np.asarray(rows[s["name"]])
        # decimated for the page, but each signal's extremes are rows of the page (6 digits)
        assert np.nanmax(y) == pytest.approx(full.max(), rel=1e-5, abs=1e-12)
        assert np.nanmin(y) == pytest.approx(full.min(), rel=1e-5, abs=1e-12)
    assert data["series"]["rows_recorded"] == len(rows["time"])


def test_the_machine_frames_are_the_kernels_poses_of_the_recorded_coordinates(run):
    """An actuator's drawn length at each frame equals its recorded pin-to-pin length
    (closed length + stroke): the poses come from the recorded joint coordinates."""
    model, binding, _ = load_machine(None)
    data = page_data(run.files["report"])
    rows = read_results(run.files["results"])
    t = np.asarray(rows["time"])
    for act in data["machine"]["actuators"]:
        spec = next(a for a in model.actuators if a.name == act["name"])
        xyz = np.array(act["xyz"])
        drawn = np.linalg.norm(xyz[:, 1] - xyz[:, 0], axis=1)
        stroke = np.interp(data["machine"]["t"], t, np.asarray(rows[f"{act['name']}.stroke"]))
        np.testing.assert_allclose(drawn, spec.closed_length + stroke, atol=1e-4)
    assert len(data["machine"]["t"]) > 10


def test_no_report_with_report_false_and_none_follows_plots(tmp_path):
    off = run_cosim(None, duration=0.05, output_dir=tmp_path / "off", plots=False, progress=False)
    assert "report" not in off.files and not (tmp_path / "off" / "report.html").exists()


@pytest.mark.parametrize("use_dot", [True, False])
@pytest.mark.parametrize("circuit", ["jib_hydraulics.toml", "excavator_ls_hydraulics.toml"])
def test_the_diagram_names_every_component_and_node(circuit, use_dot):
    if use_dot and diagram_mod.shutil.which("dot") is None:
        pytest.skip("Graphviz dot is not installed (apt-get install graphviz)")
    path = MODELS_DIR / circuit
    d = diagram_mod.circuit_diagram(path, use_dot=use_dot)
    comps, nodes = circuit_names(path)
    assert set(re.findall(r'class="component" data-comp="([^"]+)"', d.svg)) == comps
    assert set(re.findall(r'class="hnode" data-node="([^"]+)"', d.svg)) == nodes
    ports = sum(len(c["ports"]) for c in tomllib.loads(path.read_text())["components"])
    assert d.svg.count('class="port"') == ports == len(d.flows)
    assert ("layered layout" in d.note) == (not use_dot)


def test_fmu_build_diagram_writes_the_svg_and_refuses_a_bad_target(tmp_path, capsys):
    from fmu_build.cli import main

    out = tmp_path / "jib.svg"
    assert main(["jib-hydraulics", "--diagram", str(out)]) == 0
    comps, _ = circuit_names(JIB_CIRCUIT)
    assert set(re.findall(r'data-comp="([^"]+)" data-type', out.read_text())) == comps
    assert main(["jib-hydraulics", "--diagram", str(tmp_path / "missing" / "x.svg")]) == 2
    assert "existing folder" in capsys.readouterr().err


def test_a_prismatic_joints_point_is_no_outline_point():
    """tests/models_mbs/slider.toml: the slider's prismatic joint has the default point (the
    origin); the body's outline is its marker only, not a wedge to the origin."""
    from cosim.multibody.model import load_model
    from cosim.output.plots import body_points

    model = load_model(Path(__file__).parent / "models_mbs" / "slider.toml")
    pts = body_points(model, "slider")
    np.testing.assert_array_equal(pts, [[0.5, 0.5, 0.5]])


def _study_rows(folder: Path) -> list[dict]:
    """A 4 × 3 grid of two factors with the response y = 2 a − 5 b + 1 (exactly linear)."""
    rows = []
    for a in (1.0, 2.0, 3.0, 4.0):
        for b in (0.0, 0.5, 1.0):
            rows.append({"case": f"c{a:g}-{b:g}", "status": "done", "a": a, "b": b, "y": 2 * a - 5 * b + 1})
    rows.append({"case": "bad", "status": "failed", "a": 9.0, "b": 9.0, "y": "", "message": "no such oil"})
    return rows


def test_study_sensitivities_are_the_standardized_coefficients_of_a_linear_response(tmp_path):
    from cosim.study.report import sensitivities

    rows = _study_rows(tmp_path)
    done = [r for r in rows if r["status"] == "done"]
    sa, sb = np.std([r["a"] for r in done]), np.std([r["b"] for r in done])
    sy = np.std([r["y"] for r in done])
    beta = sensitivities(rows, ["a", "b"], "y")
    assert beta["a"] == pytest.approx(2 * sa / sy) and beta["b"] == pytest.approx(-5 * sb / sy)
    # independent factors (a full grid) and an exactly linear response: the shares add up to 1
    assert beta["a"] ** 2 + beta["b"] ** 2 == pytest.approx(1.0)


def test_the_study_report_links_the_cases_that_have_a_report(tmp_path):
    from cosim.study.report import write_study_report

    rows = _study_rows(tmp_path)
    case = tmp_path / "cases" / "k1"
    case.mkdir(parents=True)
    (case / "case.json").write_text(json.dumps({"case": "c1-0"}))
    (case / "report.html").write_text("<html></html>")
    page = write_study_report(rows, ["a", "b"], ["y"], tmp_path)
    data = page_data(page)
    assert data["links"] == {"c1-0": "cases/k1/report.html"}
    assert [r["case"] for r in data["rows"]] == [r["case"] for r in rows]
    assert set(data["sensitivities"]["y"]) == {"a", "b"}


@pytest.mark.parametrize("H, warned", [(1e-3, False), (5e-3, True)])
def test_the_evidence_weighs_the_macro_step_against_the_stable_steps_estimate(run, H, warned):
    from cosim.output.report import evidence

    summary = dict(run.summary, macro_step_s=H)
    limit = summary["stable_step"]["limit_s"]
    assert (H > limit) == warned  # the run's own estimate sits between the two steps
    lines = [e for e in evidence(summary) if e["text"].startswith("macro step")]
    assert len(lines) == 1 and lines[0]["warn"] == warned
    assert lines[0]["text"].startswith(f"macro step {H:g} s is {'above' if warned else 'below'}")
