"""The report's screenshots in docs/images/ (docs/report.md shows them): a default run of the jib
crane (step input, 10 s), its report.html opened in Debian's headless Chromium (playwright,
``executable_path``), the slider moved to just after the command step; the whole page, and the
circuit and machine views on their own.

    python scripts/report_screenshots.py [--out docs/images]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from cosim.api import run_cosim

CHROMIUM = "/usr/bin/chromium"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "docs" / "images"))
    args = parser.parse_args()
    out = Path(args.out)
    from playwright.sync_api import sync_playwright

    with tempfile.TemporaryDirectory() as tmp:
        run = run_cosim(None, output_dir=Path(tmp) / "run", plots=False, report=True, progress=False)
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
            page = browser.new_page(viewport={"width": 1280, "height": 900})
            page.goto(run.files["report"].as_uri(), timeout=180_000)
            page.wait_for_function("window.reportReady === true", timeout=180_000)
            times = page.evaluate("JSON.parse(document.getElementById('report-data').textContent).machine.t")
            frame = next(k for k, t in enumerate(times) if t >= 1.6)  # the lift moving after the step at 1 s
            page.evaluate(
                f"(() => {{ const s = document.getElementById('slider'); s.value = {frame};"
                " s.dispatchEvent(new Event('input')); })()"
            )
            page.wait_for_timeout(500)
            page.screenshot(path=str(out / "report.png"), full_page=True)
            page.locator("#circuit").screenshot(path=str(out / "report_circuit.png"))
            page.locator("#machine").screenshot(path=str(out / "report_machine.png"))
            browser.close()
    for name in ("report.png", "report_circuit.png", "report_machine.png"):
        print(out / name)


if __name__ == "__main__":
    main()
