"""The jib crane co-simulated with its hydraulics FMU: bounded
pressures, the sign of motion, the equilibrium start, convergence in the macro
step, the air-content finding of seed 001, divergence handling."""

import math

import numpy as np
import pytest

import cosim
import cosim.output.analysis
from cosim.machine.inputs import sine_input, step_input, zero_input
from cosim.output.results import read_results

CAVITATION_FLOOR = 1e4  # Pa, oil.cavitationPressure default (models/jib_hydraulics.toml)
RELIEF = 90e5  # Pa, pump.reliefPressure default


@pytest.fixture(scope="module")
def oil_fmus(build_fmu_factory):
    return {p: build_fmu_factory("jib-hydraulics", preset=p) for p in ("oil-1.9", "oil-3.45", "oil-4.4")}


def run(fmu, inputs, duration=2.0, **kw):
    return cosim.run_cosim(fmu=fmu, inputs=inputs, duration=duration, progress=False, **kw)


def test_zero_command_stays_put_from_the_equilibrium_start(oil_fmus):
    r = run(oil_fmus["oil-1.9"], zero_input())
    assert r.error is None
    # the FMU's initial forces are the static forces that hold the pose (secant-solved p_A0)
    assert np.allclose(
        r.data[0, [r.columns.index("lift.force"), r.columns.index("tilt.force")]],
        r.summary["static_forces_N"],
        rtol=1e-6,
    )
    for name in ("lift_joint", "tilt_joint"):
        assert np.max(np.abs(r[name] - r[name][0])) < 1e-6  # rad: no drift, no jump
        assert np.max(np.abs(r[f"{name}.rate"])) < 1e-5  # rad/s
    for p in ("lift.pA", "lift.pB", "tilt.pA", "tilt.pB"):
        assert np.ptp(r[p]) < 0.01e5  # Pa: < 0.01 bar


@pytest.mark.parametrize("amplitude, sign", [(10.0, +1), (-10.0, -1)])
def test_lift_command_moves_the_lift_boom_its_way_with_bounded_pressures(oil_fmus, amplitude, sign):
    r = run(oil_fmus["oil-1.9"], step_input("lift.u", amplitude, 0.2))
    assert r.error is None
    assert np.all(np.isfinite(r.data))
    rise = r["lift_joint"][-1] - r["lift_joint"][0]
    assert sign * rise > math.radians(0.5)  # at least half a degree in 1.8 s
    assert sign * (r["lift.stroke"][-1] - r["lift.stroke"][0]) > 0
    for p in ("lift.pA", "lift.pB", "tilt.pA", "tilt.pB"):
        assert np.all(r[p] >= CAVITATION_FLOOR) and np.all(r[p] <= RELIEF + 20e5)
    # the tilt valve is shut: its boom holds its angle relative to the lift boom (within 0.5°)
    assert np.max(np.abs(r["tilt_joint"] - r["tilt_joint"][0])) < math.radians(0.5)


def test_halving_the_macro_step_converges_at_second_order(oil_fmus):
    """Default scheme, the FMU interpolating its rate inputs (the master sends each
    rate's derivative, so the friction the FMU evaluates at the rate is not half a step
    late): halving H quarters the change of p_A (docs/cosim.md table), and the change from 1
    to 0.5 ms is below the stated tolerance. From 1 ms down: at 2 ms the pressure spike
    after the valve step is not yet resolved at that order (docs/cosim.md table)."""
    fmu = oil_fmus["oil-1.9"]
    inputs = step_input("lift.u", 10.0, 0.5)
    runs = {H: run(fmu, inputs, duration=1.5, macro_step=H) for H in (1e-3, 5e-4, 2.5e-4)}
    grid = runs[1e-3].time

    def p(H):
        return np.interp(grid, runs[H].time, runs[H]["lift.pA"])

    d1 = np.max(np.abs(p(1e-3) - p(5e-4)))
    d2 = np.max(np.abs(p(5e-4) - p(2.5e-4)))
    assert d1 < 0.01e5  # stated tolerance: 0.01 bar between 1 and 0.5 ms
    assert 3.2 < d1 / d2 < 4.8  # second order: halving H quarters the change


def test_without_rate_dependent_forces_the_default_scheme_is_second_order(oil_fmus):
    """With the cylinders' friction zeroed the rod force depends on the rate only
    through the chamber volumes (kept exact at the step ends by the secant-consistent
    stroke), and the default gauss-seidel/extrapolate is second order here too."""
    fmu = oil_fmus["oil-1.9"]
    no_friction = {
        f"{a}.{k}": 0.0 for a in ("lift", "tilt") for k in ("coulombFriction", "staticFriction", "viscousFriction")
    }
    inputs = step_input("lift.u", 10.0, 0.5)
    runs = {H: run(fmu, inputs, duration=1.5, macro_step=H, parameters=no_friction) for H in (2e-3, 1e-3, 5e-4)}
    grid = runs[2e-3].time

    def p(H):
        return np.interp(grid, runs[H].time, runs[H]["lift.pA"])

    d1 = np.max(np.abs(p(2e-3) - p(1e-3)))
    d2 = np.max(np.abs(p(1e-3) - p(5e-4)))
    assert d2 < 0.02e5
    assert 3.2 < d1 / d2 < 4.8


def test_more_air_gives_a_lower_pressure_amplitude_at_the_input_frequency(oil_fmus):
    """Seed 001 Fig. 7, below the hydraulic resonance (about 3 Hz for this crane):
    same 1 Hz sine on the lift valve, amplitude of p_A falls as the air fraction rises."""
    f = 1.0
    amps = []
    for preset in ("oil-1.9", "oil-3.45", "oil-4.4"):
        r = run(oil_fmus[preset], sine_input(f, "lift.u", 10.0), duration=4.0)
        assert r.error is None
        t, p = r.time, r["lift.pA"]
        amps.append(cosim.output.analysis.amplitude_at(t, p, f, skip_periods=2.0))
        freq, amp = cosim.output.analysis.spectrum(t, p, t_start=2.0)
        assert freq[np.argmax(amp)] == pytest.approx(f, abs=0.5 / 2.0)  # peak in the input's bin
    assert amps[0] > amps[1] > amps[2] > 0


def test_results_csv_is_complete_and_summary_reports(oil_fmus, tmp_path):
    r = run(oil_fmus["oil-1.9"], step_input("lift.u", 10.0, 0.2), duration=0.6, output_dir=tmp_path)
    got = read_results(tmp_path / "results.csv")
    assert len(got["time"]) == 601 and got["time"][-1] == pytest.approx(0.6)
    for col in (
        "lift_joint",
        "lift_joint.rate",
        "lift.stroke",
        "lift.strokeRate",
        "lift.pA",
        "lift.pB",
        "lift.force",
        "lift.spool",
        "tilt.pA",
        "lift.u",
    ):
        assert col in got
    assert np.allclose(got["lift.pA"], r["lift.pA"], rtol=1e-9)
    assert (tmp_path / "time_series.png").stat().st_size > 0 and (tmp_path / "machine.png").stat().st_size > 0
    sparse = run(oil_fmus["oil-1.9"], step_input("lift.u", 10.0, 0.2), duration=0.6, record_every=50)
    assert np.allclose(sparse.time, np.arange(0, 0.61, 0.05)) and np.allclose(sparse["lift.pA"], r["lift.pA"][::50])
    s = r.summary
    assert s["peak_pressures_bar"]["lift.pA"] == pytest.approx(np.max(got["lift.pA"]) / 1e5)
    assert s["real_time_factor"] > 0 and "final_pose" in s


def test_divergence_stops_with_time_and_variable_and_keeps_rows(oil_fmus, tmp_path):
    """A pressure above relief + margin stops the run: lower the margin so the lift
    step's first pressure peak (~71 bar) crosses it."""
    from cosim.multibody import load_model
    from hydrocosim_models import model_path

    model = load_model(model_path("jib_crane"))
    model.extra["cosim"]["limits"]["pressure_margin"] = 68e5 - RELIEF  # limit 68 bar
    r = cosim.run_cosim(
        model,
        fmu=oil_fmus["oil-1.9"],
        inputs=step_input("lift.u", 10.0, 0.2),
        duration=2.0,
        progress=False,
        output_dir=tmp_path,
        plots=False,
    )
    assert isinstance(r.error, cosim.DivergenceError)
    assert r.error.variable == "lift.pA" and 0.2 < r.error.time < 1.0 and r.error.value > 68e5
    assert "lift.pA" in str(r.error) and "bar" in str(r.error)
    kept = read_results(tmp_path / "results.csv")
    # the rows end at the last good step: the first bad one and everything after it are not written
    assert kept["time"][-1] == pytest.approx(r.error.time - 1e-3)
    assert kept["lift.pA"].max() <= 68e5 and r.summary["simulated_time_s"] == pytest.approx(kept["time"][-1])


@pytest.mark.parametrize(
    "kw, message",
    [
        ({"macro_step": 0.0}, "macro step 0 s must be > 0"),
        ({"macro_step": 3.0, "duration": 2.0}, "larger than the run"),
    ],
)
def test_bad_macro_step_is_refused(oil_fmus, kw, message):
    with pytest.raises(cosim.CosimError, match=message):
        cosim.run_cosim(fmu=oil_fmus["oil-1.9"], progress=False, **{"duration": 1.0, **kw})


def test_unknown_fmu_variable_in_the_binding_is_named(oil_fmus):
    from cosim.multibody import load_model
    from hydrocosim_models import model_path

    model = load_model(model_path("jib_crane"))
    model.extra["cosim"]["actuators"][0]["force"] = "lift.Force"
    with pytest.raises(cosim.CosimError, match="no variable 'lift.Force'.*close matches: lift.F"):
        cosim.run_cosim(model, fmu=oil_fmus["oil-1.9"], duration=0.1, progress=False)


def test_a_run_that_blows_up_names_the_pressure_that_left_its_range_first(oil_fmus, tmp_path):
    """jacobi/hold at a 70 ms macro step is violently unstable: the pressures leave
    [cavitation floor, relief + margin] before the mechanics' state becomes non-finite.
    The stop must name that first offending pressure and its time, and keep the rows."""
    r = cosim.run_cosim(
        fmu=oil_fmus["oil-1.9"],
        macro_step=0.07,
        duration=2.0,
        scheme="jacobi/hold",
        progress=False,
        output_dir=tmp_path,
        plots=False,
    )
    assert isinstance(r.error, cosim.DivergenceError)
    kept = read_results(tmp_path / "results.csv")
    assert r.error.variable in ("lift.pA", "lift.pB", "tilt.pA", "tilt.pB")
    assert not (CAVITATION_FLOOR <= r.error.value <= RELIEF + 100e5)
    # the rows kept are the good ones, up to the step before the one named: every pressure in range
    p = np.column_stack([kept[n] for n in ("lift.pA", "lift.pB", "tilt.pA", "tilt.pB")])
    assert np.all(np.isfinite(p)) and np.all((p >= CAVITATION_FLOOR * (1 - 1e-9)) & (p <= RELIEF + 100e5))
    assert kept["time"][-1] == pytest.approx(r.error.time - 0.07)


def test_ctrl_c_keeps_the_rows_and_writes_the_summary(oil_fmus, tmp_path, monkeypatch):
    """A KeyboardInterrupt mid-run (here raised by the progress bar's 3rd update, i.e.
    after 3 blocks of 1000 rows (cosim.stepping.master.BLOCK_TIME = 1 s at 1 ms), t = 0 … 2.999 s) stops the run as RunInterrupted: results.csv holds
    every row up to then, summary.json says where it stopped."""
    import json

    import cosim.run.envelope
    from cosim.output.progress import Progress

    class Interrupting(Progress):
        calls = 0

        def update(self, *a, **k):
            type(self).calls += 1
            if type(self).calls == 3:
                raise KeyboardInterrupt
            return super().update(*a, **k)

    monkeypatch.setattr(cosim.run.envelope, "Progress", Interrupting)  # the run envelope's bar
    with pytest.raises(cosim.RunInterrupted) as stop:
        cosim.run_cosim(fmu=oil_fmus["oil-1.9"], duration=5.0, output_dir=tmp_path, plots=False, progress=True)
    kept = read_results(tmp_path / "results.csv")
    assert np.allclose(kept["time"], 1e-3 * np.arange(3000))
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["stopped"] == "interrupted at t = 2.999 s" and summary["simulated_time_s"] == pytest.approx(2.999)
    assert stop.value.result.data.shape[0] == 3000
