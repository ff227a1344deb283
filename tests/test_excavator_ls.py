"""The load-sensing excavator (models/excavator_ls.toml on models/excavator_ls_hydraulics.toml)
end to end, a short smoke run: its circuit builds into an FMU with fmu-build and the machine
runs through cosim run on that FMU with the boom raised and the arm moved at once. The physics the run
must show: at rest the pump idles destroked and the held boom does not sink; in motion the
pump holds the supply near the LS signal (the highest load) plus its margin less its band's
droop, p_P = p_LS + margin - band eps (the closed form's steady state is tests/test_ls_pump.py's;
here the loads move), and both cylinders move on the shared flow.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "models" / "excavator_ls.toml"
CIRCUIT = ROOT / "models" / "excavator_ls_hydraulics.toml"


def pump_value(key: str) -> float:
    data = tomllib.loads(CIRCUIT.read_text())
    (pump,) = [c for c in data["components"] if c["name"] == "pump"]
    value = pump[key]
    return float(value["value"] if isinstance(value, dict) else value)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("excavator_ls")
    build = subprocess.run(
        [sys.executable, "-m", "fmu_build", str(CIRCUIT), "-o", str(out / "build")],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert build.returncode == 0, build.stderr[-2000:]
    args = ["--duration", "0.3", "--input", "boom_valve.u=step:10@0.1", "--input", "arm_valve.u=step:-6@0.1"]
    proc = subprocess.run(
        [sys.executable, "-m", "cosim", "run", "--model", str(MODEL), "-o", str(out / "run"), *args]
        + ["--fmu", str(out / "build" / "excavator_ls_hydraulics.fmu"), "--no-plots", "--no-progress"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    return out, build, proc


def test_the_circuit_builds_into_an_fmu(run):
    out, _, _ = run
    assert (out / "build" / "excavator_ls_hydraulics.fmu").stat().st_size > 0


def test_the_ls_excavator_runs_with_load_sensing(run):
    out, _, proc = run
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert json.loads((out / "run" / "summary.json").read_text())["stopped"] is None
    d = np.genfromtxt(out / "run" / "results.csv", delimiter=",", names=True)
    t = d["time"]
    rest, moving = t < 0.1, t > 0.2
    margin, band = pump_value("lsMargin"), pump_value("compensatorBand")
    assert np.max(d["pumpswash"][rest]) < 0.05  # idling destroked
    assert np.max(np.abs(d["boomstrokeRate"][rest])) < 1e-3  # m/s: the held boom stays
    droop = d["supplyp"] - d["lsp"] - (margin - band * d["pumpswash"])
    # the LS regulation: on average within 5 % of the margin, and no worse than 15 % while the
    # loads (and with them the LS signal) move
    assert abs(np.mean(droop[moving])) < 0.05 * margin and np.max(np.abs(droop[moving])) < 0.15 * margin
    assert np.min(d["pumpswash"][moving]) > 0.3  # the pump strokes up to feed both
    assert np.min(d["boomstrokeRate"][moving]) > 0.02 and np.max(d["armstrokeRate"][moving]) < -0.02
