"""The evidence a run's summary carries about itself: the oil balance of its circuit (the FMU's
own books, integrated in doStep) and the stop on a growing interface energy residual.

- On the jib crane the books close: the stored oil (held change plus compression) is what the
  supply delivered minus what returned to the tank, and the held change is the cylinders'
  chamber volume change computed here from the recorded strokes and the circuit file's areas.
- A slider on a closed-chamber cylinder (the circuit of tests/models_trust, limits opened wide
  so that no pressure bound can stop it) at 1.2 x its stable macro step rings up; without the
  energy stop it runs on with a residual of megajoules. The run stops at the first step whose
  residual passes half the exchanged work: exit 3, rows up to the last good step, the summary
  naming the interface, the time and the stable step as the cause. Below the estimate the same
  slider runs to its end, and so do the crane and the excavator at their defaults.
"""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from cosim import run_cosim

TESTS = Path(__file__).parent
ROOT = TESTS.parent
SLIDER = TESTS / "models_trust" / "mass_cylinder.toml"


@pytest.fixture(scope="module")
def crane():
    return run_cosim(None, duration=2.0, plots=False, progress=False)


def test_the_crane_oil_books_close(crane):
    oil = crane.summary["oil"]
    assert oil["available"] and oil["unit"] == "m3"
    assert oil["in_m3"] > 1e-5 and oil["out_m3"] > 1e-5  # the supply delivered, the valves returned
    net = oil["in_m3"] - oil["out_m3"] - oil["leak_m3"] + oil["cavitation_m3"]
    assert oil["stored_change_m3"] == pytest.approx(net, rel=1e-9, abs=1e-15)
    assert abs(oil["residual_m3"]) < 1e-9 * oil["in_m3"]


def test_the_crane_held_volume_is_its_chambers(crane):
    """held change = sum over cylinders of (A_A - A_B) x stroke change, from the circuit file's areas."""
    circuit = tomllib.loads((ROOT / "models" / "jib_hydraulics.toml").read_text())
    cyls = {c["name"]: c for c in circuit["components"] if c["type"] == "cylinder"}
    r = crane
    change = 0.0
    for a in ("lift", "tilt"):
        c = cyls[a]
        x = r[f"{a}.stroke"]
        area_a, area_b = (c[k]["value"] if isinstance(c[k], dict) else c[k] for k in ("areaA", "areaB"))
        change += (area_a - area_b) * (x[-1] - x[0])
    assert abs(change) > 1e-6
    assert r.summary["oil"]["held_change_m3"] == pytest.approx(change, rel=1e-6)


def test_the_printed_summary_gives_the_books(crane):
    from cosim.stepping.master import format_summary

    text = format_summary(crane.summary)
    assert "oil balance [cm³]: stored" in text and "residual" in text


@pytest.mark.parametrize("ratio, shown", [(0.2234, "0.22×"), (3.456, "3.5×"), (119.4, "119×")])
def test_the_real_time_ratio_keeps_two_digits_below_ten(crane, ratio, shown):
    """A machine slower than real time reads 0.22×, not 0× (whole numbers from 10 on)."""
    from cosim.stepping.master import format_summary

    first = format_summary(dict(crane.summary, real_time_factor=ratio)).splitlines()[0]
    assert f"({shown} real time," in first


@pytest.fixture(scope="module")
def open_slider(tmp_path_factory):
    """The slider with pressure bounds no ringing reaches: only the energy can stop it."""
    folder = tmp_path_factory.mktemp("slider")
    text = SLIDER.read_text().replace("relief_pressure = 200e5", "relief_pressure = 1e10")
    text = text.replace("min_pressure = 1e5", "min_pressure = 1e4")
    (folder / "slider.toml").write_text(text)
    (folder / "mass_cylinder_circuit.toml").write_text((SLIDER.parent / "mass_cylinder_circuit.toml").read_text())
    return folder / "slider.toml"


def test_a_growing_energy_residual_stops_the_run(open_slider, tmp_path):
    limit = run_cosim(open_slider, macro_step=1e-5, duration=1e-3, plots=False, progress=False).summary["stable_step"][
        "limit_s"
    ]
    H = round(1.2 * limit, 6)
    out = tmp_path / "run"
    r = subprocess.run(
        [sys.executable, "-m", "cosim", "run", "--model", str(open_slider), "--macro-step", str(H)]
        + ["--duration", "1", "--no-plots", "--no-progress", "-o", str(out)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env=dict(os.environ),
        timeout=300,
    )
    assert r.returncode == 3, r.stderr
    summary = json.loads((out / "summary.json").read_text())
    d = summary["divergence"]
    assert d["variable"] == "cyl.energyResidual" and "coupling" in d["in"]
    assert "stable step" in d["cause"]
    assert abs(d["interface"]["residual_J"]) > 0.5 * d["interface"]["work_J"]
    with open(out / "results.csv") as f:
        rows = list(csv.DictReader(f))
    # rows up to the last good step: the stop is one step after it, long before the run's end
    assert float(rows[-1]["time"]) == pytest.approx(summary["simulated_time_s"])
    assert d["time_s"] == pytest.approx(summary["simulated_time_s"] + H)
    assert summary["simulated_time_s"] < 0.5
    p = np.array([[float(row["a.p"]), float(row["b.p"])] for row in rows])
    assert np.all(np.isfinite(p))


def test_below_the_estimate_the_slider_runs_to_its_end(open_slider):
    limit = run_cosim(open_slider, macro_step=1e-5, duration=1e-3, plots=False, progress=False).summary["stable_step"][
        "limit_s"
    ]
    r = run_cosim(open_slider, macro_step=0.6 * limit, duration=0.3, plots=False, progress=False)
    assert r.error is None and r.summary["energy"]["available"]


def test_the_machines_at_their_defaults_do_not_trip_it(crane):
    assert crane.error is None and crane.summary["energy"]["available"]
    excavator = run_cosim(ROOT / "models" / "excavator.toml", duration=1.5, plots=False, progress=False)
    assert excavator.error is None and excavator.summary["energy"]["available"]
    for r in (crane, excavator):
        for e in r.summary["energy"]["actuators"].values():
            assert abs(e["relative_residual"]) < 0.05  # ten times inside the stop's bound


def test_the_step_error_estimate_falls_with_the_macro_step(crane):
    """The largest force error of a step, |F_held - (F_k + F_k+1)/2|, is O(H^2) for the extrapolated
    force: halving H divides it by about four (more than 2.5 here), and the summary prints it."""
    from cosim.stepping.master import format_summary

    half = run_cosim(None, duration=2.0, macro_step=5e-4, plots=False, progress=False)
    coarse, fine = crane.summary["macro_step_error"], half.summary["macro_step_error"]
    assert coarse["available"] and fine["available"]
    assert coarse["actuator"] == fine["actuator"]
    assert coarse["largest_N"] / fine["largest_N"] > 2.5
    assert 0.0 < coarse["largest_relative"] < 1e-2
    assert "largest macro-step force error" in format_summary(crane.summary)


@pytest.mark.parametrize("loop", ["compiled", "python"])
def test_the_energy_books_and_the_step_error_share_a_blocks_steps_bit_for_bit(monkeypatch, loop):
    """A block's steps are computed once for its energy check, its energy books and its
    step-error trace (cosim/stepping/energy.py, block_steps). With the sharing turned off
    (each computes its own) the rows and both summary sections are the same, bit for bit;
    the run spans several blocks, so the carried rows are shared too."""
    import cosim
    from cosim.stepping import energy

    def run():
        inputs = {"lift.u": cosim.Sine(8.0, 3.0), "tilt.u": cosim.Step(-5.0, 0.05, 0.2)}
        return run_cosim(None, inputs=inputs, duration=2.5, plots=False, progress=False, loop=loop)

    shared = run()
    real_steps, real_add = energy.InterfaceEnergy._steps, energy.InterfaceEnergy.add

    def own_steps(self, rows):
        self._memo = None  # the check's arrays are not kept for the add
        return real_steps(self, rows)

    def add_alone(self, rows):
        real_add(self, rows)
        self.last_steps = None  # the trace computes its own

    monkeypatch.setattr(energy.InterfaceEnergy, "_steps", own_steps)
    monkeypatch.setattr(energy.InterfaceEnergy, "add", add_alone)
    alone = run()
    assert shared.summary["energy"]["available"] and shared.summary["macro_step_error"]["available"]
    assert shared.summary["energy"] == alone.summary["energy"]
    assert shared.summary["macro_step_error"] == alone.summary["macro_step_error"]
    assert np.array_equal(shared.data, alone.data)
