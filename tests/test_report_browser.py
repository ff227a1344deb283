"""report.html in a real browser: Debian's headless Chromium driven by playwright (its own
browser download is not used: ``executable_path``). One page, opened once for the module:
no console error and no request leaving the file, every plot drawn, the slider moves the
machine and recolours the circuit (the node's pressure read against results.csv), every
component of the circuit file in the diagram. In CI (CI=true) a missing browser fails the
test; elsewhere it skips with the command that installs it."""

from __future__ import annotations

import json
import os
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest

from cosim.api import run_cosim
from cosim.output.results import read_results
from hydrocosim_models import MODELS_DIR

CHROMIUM = Path("/usr/bin/chromium")
IN_CI = os.environ.get("CI", "").lower() == "true"


def _browser_or_skip():
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        if IN_CI:
            raise
        pytest.skip("playwright is not installed (pip install -e '.[test]')")
    if not CHROMIUM.exists():
        if IN_CI:
            pytest.fail("CI must run the browser tests: /usr/bin/chromium is missing (.ci/run installs it)")
        pytest.skip("no /usr/bin/chromium: apt-get install -y chromium")
    return sync_playwright


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    sync_playwright = _browser_or_skip()
    out = tmp_path_factory.mktemp("browser") / "run"
    result = run_cosim(None, duration=2.0, output_dir=out, plots=False, report=True, progress=False)
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), args=["--no-sandbox"])
        page = browser.new_page(viewport={"width": 1400, "height": 1000})
        problems, requests = [], []
        page.on("console", lambda m: problems.append(m.text) if m.type == "error" else None)
        page.on("pageerror", lambda e: problems.append(str(e)))
        page.on("request", lambda r: None if r.url.startswith(("file:", "data:", "blob:")) else requests.append(r.url))
        page.goto(result.files["report"].as_uri(), timeout=180_000)
        page.wait_for_function("window.reportReady === true", timeout=180_000)
        yield {"page": page, "browser": browser, "result": result, "problems": problems, "requests": requests}
        browser.close()


def test_no_console_error_and_nothing_fetched(report):
    assert report["problems"] == []
    assert report["requests"] == []


def test_every_plot_is_drawn(report):
    page = report["page"]
    # the picked pressures (every Pa signal, in bar) as lines of the series plot
    n_pressures = sum(
        1 for u in json.loads(report["result"].files["summary"].read_text())["units"].values() if u == "Pa"
    )
    assert page.locator("#series .scatterlayer .trace").count() == n_pressures
    assert page.locator("#series .ytitle").first.text_content() == "[bar abs]"
    # the machine: a WebGL scene with one trace per body and actuator
    assert page.locator("#machine canvas").count() >= 1
    assert page.evaluate("document.getElementById('machine').data.length") == page.evaluate(
        "(() => { const m = JSON.parse(document.getElementById('report-data').textContent).machine;"
        " return m.bodies.length + m.actuators.length; })()"
    )
    assert page.locator("#circuit svg g.component").count() > 0
    # picking one more signal of another unit adds its panel with its unit
    page.select_option("#picker", ["lift.pA", "lift.force"])
    assert page.locator("#series .scatterlayer .trace").count() == 2
    titles = page.locator("#series text.ytitle, #series text.y2title").all_text_contents()
    assert sorted(titles) == ["[N]", "[bar abs]"]


def test_the_slider_moves_the_machine_and_recolours_the_circuit(report):
    page, result = report["page"], report["result"]
    frames = page.evaluate("JSON.parse(document.getElementById('report-data').textContent).machine.t")
    rows = read_results(result.files["results"])

    def at(k):
        page.focus("#slider")
        page.keyboard.press("Home")
        for _ in range(k):
            page.keyboard.press("ArrowRight")
        assert page.evaluate("window.reportState.frame") == k
        x = page.evaluate("document.getElementById('machine').data.map(t => Array.from(t.x))")
        node = page.locator('#circuit g.hnode[data-node="lift_B"]')
        label = node.locator(".node-label").text_content()
        return x, node.get_attribute("data-colour"), label

    last = len(frames) - 1
    x0, colour0, label0 = at(0)
    page.focus("#slider")
    page.keyboard.press("End")
    assert page.evaluate("window.reportState.frame") == last
    x1 = page.evaluate("document.getElementById('machine').data.map(t => Array.from(t.x))")
    node = page.locator('#circuit g.hnode[data-node="lift_B"]')
    colour1, label1 = node.get_attribute("data-colour"), node.locator(".node-label").text_content()
    assert x0 != x1  # the lift step moved the boom
    assert colour0 != colour1  # lift_B's pressure rose after the step: another colour
    # the shown pressure is the recorded one at the frame's time (results.csv, in bar)
    t = np.asarray(rows["time"])
    for k, label in ((0, label0), (last, label1)):
        shown = float(re.fullmatch(r"([0-9.]+) bar", label).group(1))
        assert shown == pytest.approx(np.interp(frames[k], t, np.asarray(rows["lift.pB"])) / 1e5, abs=0.06)


def test_every_component_of_the_circuit_is_in_the_diagram(report):
    page = report["page"]
    data = tomllib.loads((MODELS_DIR / "jib_hydraulics.toml").read_text())
    drawn = page.eval_on_selector_all("#circuit g.component", "gs => gs.map(g => g.dataset.comp)")
    assert sorted(drawn) == sorted(c["name"] for c in data["components"])
    nodes = set(page.eval_on_selector_all("#circuit g.hnode", "gs => gs.map(g => g.dataset.node)"))
    assert nodes == {n["name"] for n in data["nodes"]} | {"tank"}
    # each drawn node is visible with a size (not collapsed off the page)
    box = page.locator('#circuit g.hnode[data-node="supply"]').bounding_box()
    assert box is not None and box["width"] > 0


def test_the_study_report_draws_each_response_against_each_factor(report, tmp_path):
    from cosim.study.report import write_study_report

    rows = [
        {"case": f"c{a}{b}", "status": "done", "a": float(a), "b": float(b), "y": 2.0 * a - b, "z": a * b}
        for a in range(3)
        for b in range(3)
    ]
    page = report["browser"].new_page()
    problems = []
    page.on("pageerror", lambda e: problems.append(str(e)))
    page.on("console", lambda m: problems.append(m.text) if m.type == "error" else None)
    page.goto(write_study_report(rows, ["a", "b"], ["y", "z"], tmp_path).as_uri(), timeout=180_000)
    page.wait_for_function("window.reportReady === true", timeout=180_000)
    assert problems == []
    assert page.locator("#responses .js-plotly-plot").count() == 4  # 2 responses × 2 factors
    assert page.locator("#sensitivities .js-plotly-plot").count() == 2
    assert page.locator("#cases tr").count() == len(rows) + 1
    page.close()
