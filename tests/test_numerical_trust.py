"""A wrong result never looks like a right one: the divergence stop, the stable-step estimate
and the interface energy in the summary, on a machine of this test's own
(tests/models_trust/: a 20 kg slider on a double-rod cylinder between two closed chambers,
a hydraulic spring with viscous friction only, no gravity). Its interface in closed form:
k = β A² (1/V_A + 1/V_B), c = the viscous friction, m = the slider."""

from __future__ import annotations

import csv
import math
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from cosim.api import run_cosim
from cosim.errors import CosimError
from cosim.stepping.stability import stable_step

HERE = Path(__file__).parent / "models_trust"
MODEL = HERE / "mass_cylinder.toml"
CIRCUIT = tomllib.loads((HERE / "mass_cylinder_circuit.toml").read_text())
MACHINE = tomllib.loads(MODEL.read_text())
ROOT = Path(__file__).resolve().parents[1]


def interface():
    """(k, c, m) of the test machine from its own files."""
    cyl = next(c for c in CIRCUIT["components"] if c["name"] == "cyl")
    beta = CIRCUIT["oil"]["bulkModulus"]
    V_A = cyl["areaA"] * cyl["x"] + cyl["deadVolumeA"]
    V_B = cyl["areaB"] * (cyl["stroke"] - cyl["x"]) + cyl["deadVolumeB"]
    k = beta * (cyl["areaA"] ** 2 / V_A + cyl["areaB"] ** 2 / V_B)
    return k, cyl["viscousFriction"], MACHINE["bodies"][0]["mass"]


def run(H, scheme="gauss-seidel/extrapolate", duration=1.0, **kw):
    return run_cosim(MODEL, macro_step=H, duration=duration, scheme=scheme, plots=False, progress=False, **kw)


# ---- the stable-step estimate ------------------------------------------------------------


@pytest.mark.parametrize("k, c, m", [(1.8e7, 2000.0, 20.0), (3e6, 3e5, 600.0), (1e5, 50.0, 1.0)])
def test_gauss_seidel_hold_bound_is_the_closed_form(k, c, m):
    # docs/reliability.md: the held force lags half a step, a negative damping kH/2 that the
    # real damping must beat (H ≤ 2c/k), and the damper itself is explicit (H ≤ 2m/c)
    assert stable_step(k, c, m, "gauss-seidel", "hold") == pytest.approx(min(2 * c / k, 2 * m / c), rel=1e-6)


def test_undamped_explicit_coupling_has_no_stable_step():
    # without damping the lag pumps energy in at every step length
    assert stable_step(1e6, 0.0, 1.0, "gauss-seidel", "hold") == 0.0


def test_the_probe_reads_the_interface_of_the_circuit():
    k, c, m = interface()
    est = run(1e-4, duration=0.01).summary["stable_step"]["actuators"][0]
    assert est["stiffness_N_per_m"] == pytest.approx(k, rel=1e-3)
    assert est["damping_N_s_per_m"] == pytest.approx(c, rel=1e-3)
    assert est["mass_kg"] == pytest.approx(m, rel=1e-3)


@pytest.mark.parametrize(
    "scheme", ["gauss-seidel/extrapolate", "gauss-seidel/hold", "jacobi/hold", "jacobi/extrapolate"]
)
def test_stable_below_the_estimate_diverges_above(scheme):
    k, c, m = interface()
    limit = run(1e-5, scheme, duration=1e-3).summary["stable_step"]["limit_s"]
    assert limit < 2 * math.sqrt(m / k)  # shorter than the oscillator's own explicit bound
    below = run(0.8 * limit, scheme)
    assert below.error is None
    # the free oscillation decays as exp(−c t / 2m): stable means it did, not just finite
    p = below["a.p"]
    assert np.ptp(p[-len(p) // 10 :]) < 0.1 * np.ptp(p[: len(p) // 10])
    above = run(1.25 * limit, scheme)
    assert above.error is not None
    assert "stable step" in above.summary["divergence"]["cause"]


# ---- the divergence stop -----------------------------------------------------------------


def test_a_diverged_run_keeps_only_its_good_rows(tmp_path):
    out = tmp_path / "run"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "cosim",
            "run",
            "--model",
            str(MODEL),
            "--macro-step",
            "2e-3",
            "--duration",
            "1",
            "--no-plots",
            "--no-progress",
            "-o",
            str(out),
        ],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env=dict(os.environ),
        timeout=600,
    )
    assert r.returncode == 3, r.stderr
    assert "exceeds the estimated stable step" in r.stderr  # the warning before and the cause after
    with open(out / "results.csv") as f:
        rows = list(csv.DictReader(f))
    lim = MACHINE["cosim"]["limits"]
    p = np.array([[float(row["a.p"]), float(row["b.p"])] for row in rows])
    assert np.all(np.isfinite(p)) and p.min() >= lim["min_pressure"] and p.max() <= lim["relief_pressure"]
    import json

    summary = json.loads((out / "summary.json").read_text())
    assert float(rows[-1]["time"]) == pytest.approx(summary["simulated_time_s"])
    # the stop is the first row that left the bounds: one step after the last row kept
    assert summary["divergence"]["time_s"] == pytest.approx(summary["simulated_time_s"] + 2e-3)
    # a pressure out of bounds, or before it the interface's growing energy residual
    assert summary["divergence"]["variable"] in ("a.p", "b.p", "cyl.energyResidual")
    assert "FMU" in summary["divergence"]["in"] or "coupling" in summary["divergence"]["in"]
    assert max(summary["peak_pressures_bar"].values()) <= lim["relief_pressure"] / 1e5


@pytest.mark.parametrize("H, duration", [(0.0, 1.0), (-1e-3, 1.0), (2.0, 1.0)])
def test_macro_steps_outside_the_run_are_refused(H, duration):
    with pytest.raises(CosimError, match="macro step"):
        run(H, duration=duration)


# ---- the interface energy ----------------------------------------------------------------


def test_mechanics_work_is_the_kinetic_energy_gained():
    # no gravity, no other force: the work of the held forces is the slider's kinetic energy
    k, c, m = interface()
    r = run(1e-4, duration=0.05)
    e = r.summary["energy"]["actuators"]["cyl"]
    v = r["cyl.strokeRate"]
    assert e["mechanics_work_J"] == pytest.approx(0.5 * m * (v[-1] ** 2 - v[0] ** 2), rel=1e-6, abs=1e-9)


def test_piston_work_beyond_the_fmu_work_is_the_friction():
    k, c, m = interface()
    r = run(1e-5, duration=0.05)
    e = r.summary["energy"]["actuators"]["cyl"]
    v, t = r["cyl.strokeRate"], r.time
    dissipated = c * float(np.sum(0.5 * (v[1:] ** 2 + v[:-1] ** 2) * np.diff(t)))
    assert e["friction_and_stops_J"] == pytest.approx(dissipated, rel=2e-2)


@pytest.mark.parametrize(
    "scheme, order", [("gauss-seidel/hold", 1), ("gauss-seidel/extrapolate", 1), ("jacobi/hold", 1)]
)
def test_energy_residual_vanishes_with_the_macro_step(scheme, order):
    steps = [4e-5, 2e-5, 1e-5]
    res = [abs(run(H, scheme, duration=0.05).summary["energy"]["actuators"]["cyl"]["residual_J"]) for H in steps]
    for coarse, fine in zip(res, res[1:]):
        assert fine <= coarse * 2.0**-order * 1.2  # halving H at least halves it (first order or better)


# ---- studies -----------------------------------------------------------------------------


def _step_response(zeta: float, t):
    """The unit step response of a second-order system with damping ratio zeta (ω = 2π rad/s), from t = 0.1 s."""
    w = 2 * math.pi
    tau = np.clip(t - 0.1, 0.0, None)
    if zeta >= 1.0:  # critically damped: no overshoot at all
        return 1.0 - (1.0 + w * tau) * np.exp(-w * tau)
    wd = w * math.sqrt(1 - zeta**2)
    return 1.0 - np.exp(-zeta * w * tau) * (np.cos(wd * tau) + zeta * w / wd * np.sin(wd * tau))


def _measure(kind, y, t):
    from cosim.study.engine import _response

    r = {"name": kind, "signal": "p", "kind": kind, "window": None, "frequency": None, "step_time": 0.1}
    return _response(None, {"time": t, "p": y}, r, {"factors": {}}, None)


def test_undefined_step_measures_say_why():
    from cosim.study.engine import UndefinedMeasure

    t = np.linspace(0.0, 3.0, 30001)
    y = _step_response(1.0, t)
    for kind in ("d1_d2", "damping_ratio", "d2"):
        with pytest.raises(UndefinedMeasure, match="D2 = 0|no overshoot"):
            _measure(kind, y, t)
    # an underdamped response keeps its number: D1/D2 of a linear system is exp(ζπ/√(1−ζ²))
    zeta = 0.2
    y = _step_response(zeta, t)
    assert _measure("d1_d2", y, t) == pytest.approx(math.exp(zeta * math.pi / math.sqrt(1 - zeta**2)), rel=1e-2)


def test_a_study_with_an_unknown_factor_is_refused_before_any_case(tmp_path):
    from cosim.study.engine import run_study

    study = tmp_path / "study.toml"
    study.write_text(
        f'model = "{(ROOT / "tests" / "models_study" / "slider_force.toml").as_posix()}"\n'
        'duration = 0.1\n[factors]\n"no.such.parameter" = [1.0, 2.0]\n'
        '[[responses]]\nsignal = "time"\nkind = "max"\n'
    )
    with pytest.raises(CosimError, match="no.such.parameter"):
        run_study(study, tmp_path / "out", workers=1, progress=False, plots=False)
    assert not (tmp_path / "out").exists()


# ---- the equilibrium start ---------------------------------------------------------------


def test_unloaded_actuator_starts_at_its_force_balance(tmp_path):
    # no load: p_A A_A = p_B A_B with p_B at tank (1 bar) and A_B = A_A / 2, so p_A = 0.5 bar —
    # below the 1 bar start value, where a probe 10 bar down would leave the physical range
    text = (HERE / "mass_cylinder_circuit.toml").read_text()
    text = (
        text.replace("areaB = 1e-3", "areaB = 0.5e-3").replace("p0 = 60e5", "p0 = 1e5").replace("p0 = 50e5", "p0 = 1e5")
    )
    (tmp_path / "mass_cylinder_circuit.toml").write_text(text)
    model = MODEL.read_text().replace(
        'pressures = ["a.p", "b.p"]',
        'pressures = ["a.p", "b.p"]\nequilibrium = { push = "a.p0", pull = "b.p0", other = "tank.p" }',
    )
    model = model.replace("min_pressure = 1e5", "min_pressure = 1e3")
    (tmp_path / "m.toml").write_text(model)
    r = run_cosim(tmp_path / "m.toml", macro_step=1e-4, duration=0.02, plots=False, progress=False)
    assert r.error is None
    p0 = r.summary["initial_parameters"]
    tank = p0.get("tank.p", 1e5)
    assert p0["b.p0"] == pytest.approx(tank)
    assert p0["a.p0"] == pytest.approx(tank * 0.5e-3 / 1e-3, rel=1e-6)
    assert np.max(np.abs(r["cyl.strokeRate"])) < 1e-9  # held at rest


def test_the_monolithic_path_stops_at_its_first_bad_step_too():
    # RK4 on the undamped oscillator is stable for ωh ≤ 2.785 (its stability region on the
    # imaginary axis); well above it the run must stop with only good rows kept
    from cosim.stepping.monolithic import run_monolithic

    k, c, m = interface()
    h = 1.5 * 2.785 / math.sqrt(k / m)
    r = run_monolithic(MODEL, method="rk4", step=h, duration=0.5, plots=False, progress=False)
    assert r.error is not None and r.summary["divergence"]["in"] == "the monolithic system"
    lim = MACHINE["cosim"]["limits"]
    p = np.column_stack([r["a.p"], r["b.p"]])
    assert np.all(np.isfinite(r.data)) and p.min() >= lim["min_pressure"] and p.max() <= lim["relief_pressure"]
    assert r.time[-1] < r.error.time
    fine = run_monolithic(
        MODEL, method="rk4", step=0.5 * 2.785 / math.sqrt(k / m), duration=0.5, plots=False, progress=False
    )
    assert fine.error is None


def _checker(pressure_names, record, commands=()):
    """The row checks of the co-simulation master (CoSimulation.check_rows) on a stand-in that
    holds only what they read: the names, the live outputs and the mechanics' constraint."""
    from types import SimpleNamespace

    return SimpleNamespace(
        pressure_names=list(pressure_names),
        pressure_index=list(range(len(pressure_names))),
        record=list(record),
        commands=list(commands),
        slave=SimpleNamespace(outputs=np.full(len(pressure_names), 50e5)),
        sim=SimpleNamespace(constraint_violation=lambda: 0.0),
        binding=SimpleNamespace(limits=SimpleNamespace(constraint_tolerance=1e-6)),
    )


def test_the_row_checks_name_the_earliest_row_and_in_it_the_first_pressure():
    from cosim.stepping.master import CoSimulation

    cols = ["time", "x", "b.p", "u", "a.p", "c.p"]
    names = ["a.p", "b.p", "c.p"]  # the checks' order, not the columns'
    checker = _checker(names, ["b.p", "a.p", "c.p"], commands=["u"])
    b = np.tile([0.0, 0.1, 60e5, 1.0, 70e5, 80e5], (6, 1))
    b[:, 0] = np.arange(6) * 1e-3
    p_min, p_max = 0.5e5, 300e5
    assert CoSimulation.check_rows(checker, b, cols, p_min, p_max) is None
    b[4, 5] = 301e5  # c.p above the relief margin at row 4
    b[3, 2] = 0.1e5  # b.p below the floor at row 3, and a.p at row 3 too
    b[3, 4] = 400e5
    err = CoSimulation.check_rows(checker, b, cols, p_min, p_max)
    assert (err.row, err.variable) == (3, "a.p") and err.time == pytest.approx(3e-3)
    assert "a.p = 400 bar is outside [0.5, 300] bar" in str(err)
    b[2, 1] = math.nan  # a non-finite value earlier still wins
    err = CoSimulation.check_rows(checker, b, cols, p_min, p_max)
    assert (err.row, err.variable) == (2, "x")
    b[2, 1] = 0.1
    b[3, 3] = math.inf  # a bad command in the same row: the row's state is kept
    err = CoSimulation.check_rows(checker, b, cols, p_min, p_max)
    assert (err.row, err.variable) == (4, "u")
