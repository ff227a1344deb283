"""study_report.html: one offline page of a parameter study, from its table (cases.csv).

It holds the case table (every factor, response and status; a link to a case's own
report.html where its folder has one), each response against each factor (hover names the
case), and the sensitivities: the standardized regression coefficients of each response on
the numeric factors, β_j = b_j σ_j / σ_y from the least-squares fit y ≈ b_0 + Σ b_j x_j over
the done cases with finite values (for a linear response with independent factors, β_j² is
the share of the response's variance that factor j explains).

Disk: the page embeds plotly.js once for the whole study. A study's cases write no
report.html of their own (they run without plots); a study with ``case_folders`` whose
cases have one links them."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np

from cosim.output.report import plotly_js

STATUS_DONE = "done"


def _finite(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def sensitivities(rows: list[dict], factors: list[str], response: str) -> dict[str, float]:
    """Standardized regression coefficients of ``response`` on the numeric, varying factors
    (module text); {} with fewer usable cases than coefficients."""
    use = [r for r in rows if r.get("status") == STATUS_DONE and _finite(r.get(response))]
    numeric = [f for f in factors if use and all(_finite(r.get(f)) for r in use)]
    numeric = [f for f in numeric if np.ptp([r[f] for r in use]) > 0]
    if not numeric or len(use) <= len(numeric) + 1:
        return {}
    X = np.array([[r[f] for f in numeric] for r in use], float)
    y = np.array([r[response] for r in use], float)
    sy = float(np.std(y))
    if sy == 0:
        return {f: 0.0 for f in numeric}
    A = np.column_stack([np.ones(len(y)), X])
    b = np.linalg.lstsq(A, y, rcond=None)[0][1:]
    return {f: float(bj * np.std(X[:, j]) / sy) for j, (f, bj) in enumerate(zip(numeric, b))}


def _case_reports(folder: Path) -> dict[str, str]:
    """Case key → the relative path of its report.html, for case folders that have one."""
    out = {}
    for page in folder.glob("**/report.html"):
        try:
            key = json.loads((page.parent / "case.json").read_text()).get("case")
        except (OSError, ValueError, AttributeError):
            continue
        if key:
            out[str(key)] = page.relative_to(folder).as_posix()
    return out


def study_report_data(rows: list[dict], factors: list[str], responses: list[str], folder: Path) -> dict:
    columns = ["case", "status", *factors, *responses, "message"]
    return {
        "title": f"study {folder.name}: {len(rows)} cases",
        "columns": [c for c in columns if any(c in r for r in rows)],
        "rows": [
            {k: (v if not isinstance(v, float) or math.isfinite(v) else None) for k, v in r.items()} for r in rows
        ],
        "factors": factors,
        "responses": responses,
        "sensitivities": {resp: sensitivities(rows, factors, resp) for resp in responses},
        "links": _case_reports(folder),
    }


def write_study_report(rows: list[dict], factors: list[str], responses: list[str], folder: Path) -> Path:
    """study_report.html in the study folder (written to a temporary name, then renamed)."""
    folder = Path(folder)
    data = study_report_data(rows, factors, responses, folder)
    page = (Path(__file__).parent / "study_report.html").read_text()
    blob = json.dumps(data, separators=(",", ":"), default=str).replace("</", "<\\/")
    parts = {"@TITLE@": data["title"], "@PLOTLY@": plotly_js().replace("</script", "<\\/script"), "@DATA@": blob}
    text = re.sub("@(TITLE|PLOTLY|DATA)@", lambda m: parts[m.group(0)], page)
    path = folder / "study_report.html"
    tmp = folder / ".study_report.html.tmp"
    tmp.write_text(text)
    tmp.replace(path)
    return path
