"""`cosim plot RUN_FOLDER_OR_FILE`: the standard plots of a run drawn again from its results
file (results.csv, results.mat or results.parquet) and its summary.json.

The model comes from the summary's "model" (or ``--model``); the machine's poses at the plot
instants are recomputed from the recorded joint coordinates by the mechanics' own kinematics,
so machine.png is the one the run drew. Each plot is drawn into a hidden file beside its
target and moved into place, so a plot stopped half-way never replaces a good one.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np

from cosim.errors import CosimError
from cosim.output.formats import results_file
from cosim.output.results import read_results
from cosim.run.envelope import SNAPSHOT_FRACTIONS


def _summary(path: Path) -> dict:
    file = path.parent / "summary.json"
    if not file.is_file():
        return {}
    try:
        data = json.loads(file.read_text())
    except ValueError as e:
        raise CosimError(f"{file}: not valid JSON ({e})") from None
    return data if isinstance(data, dict) else {}


def _snapshots(model, columns: list[str], data: np.ndarray) -> list[tuple[float, dict, dict]]:
    """(t, marker positions, body poses) at the run's snapshot fractions, from the recorded z."""
    from cosim.machine.mechanics import make_mechanics

    names = list(model.coordinate_names)
    if data.shape[0] == 0 or any(n not in columns for n in names):
        return []
    idx = [columns.index(n) for n in names]
    sim = make_mechanics(model)
    t = data[:, 0]
    out = []
    for f in SNAPSHOT_FRACTIONS:
        k = int(np.argmin(np.abs(t - (t[0] + f * (t[-1] - t[0])))))
        z = data[k, idx]
        if not np.all(np.isfinite(z)):
            continue
        sim.set_state(z, np.zeros_like(z), float(t[k]))
        out.append((float(t[k]), sim.marker_positions(), sim.body_poses()))
    return out


def replot(source, output=None, model=None) -> dict[str, Path]:
    """Draw time_series.png and machine.png of the run at ``source`` (a run folder or a results
    file) into ``output`` (default: the folder of the results file); returns the files."""
    from cosim.machine.bound import load_machine
    from cosim.output.plots import plot_run
    from cosim.stepping.master import RunResult

    path = results_file(source)
    summary = _summary(path)
    model_ref = model or summary.get("model")
    if model_ref is not None and not Path(model_ref).is_file():
        raise CosimError(f"{path}: its run's model file {model_ref} is not there; give the model file (--model)")
    loaded, binding, _ = load_machine(model_ref)
    columns_by_name = read_results(path)
    columns = list(columns_by_name)
    if "time" not in columns:
        raise CosimError(f"{path}: has no 'time' column")
    data = np.column_stack([columns_by_name[c] for c in columns]) if columns else np.zeros((0, 0))
    if data.shape[0] <= 1:
        raise CosimError(f"{path}: {data.shape[0]} row(s); a plot needs at least two")
    result = RunResult(columns, data, summary, snapshots=_snapshots(loaded, columns, data))
    folder = Path(output) if output is not None else path.parent
    folder.mkdir(parents=True, exist_ok=True)
    scratch = Path(tempfile.mkdtemp(prefix=".plots-", dir=folder))
    try:
        made = plot_run(result, loaded, binding, scratch)
        files = {}
        for key, file in made.items():
            target = folder / Path(file).name
            os.replace(file, target)
            files[key] = target
        return files
    finally:
        for leftover in scratch.glob("*"):
            leftover.unlink()
        scratch.rmdir()
