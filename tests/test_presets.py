"""`sweep-air` and `freq-response`: presets over the study engine (cosim.study.engine on Dask), from
real short runs; the refinement near the resonance against a closed form."""

import math
from pathlib import Path

import pytest

import cosim
from cosim.study.presets import refine_peak

PRESETS = ("oil-1.9", "oil-3.45", "oil-4.4")
SLIDER = Path(__file__).parent / "models_study" / "slider_force.toml"


@pytest.fixture(scope="module")
def oil_fmus(build_fmu_factory):
    return {p: build_fmu_factory("jib-hydraulics", preset=p) for p in PRESETS}


def test_sweep_air_table_from_real_runs(oil_fmus, tmp_path):
    res = cosim.sweep_air(fmus=oil_fmus, duration=2.5, jobs=2, output_dir=tmp_path, progress=False)
    assert [r["preset"] for r in res.rows] == list(PRESETS) and not res.interrupted
    for r in res.rows:
        assert r["d1"] > 0 and r["d2"] > 0 and r["ratio"] == pytest.approx(r["d1"] / r["d2"])
        assert 40e5 < r["settled"] < 90e5
        assert (tmp_path / r["preset"] / "results.csv").is_file()  # each case kept its own results
    assert "| oil-1.9 |" in res.table and "D1/D2" in res.table
    assert (tmp_path / "step_traces.png").is_file() and (tmp_path / "table.md").read_text().startswith("Step input")


def test_frequency_response_table_from_real_runs(oil_fmus, tmp_path):
    res = cosim.frequency_response(
        fmus={p: oil_fmus[p] for p in PRESETS[:2]},
        frequencies=[1.0, 5.0],
        duration=2.0,
        jobs=2,
        output_dir=tmp_path,
        progress=False,
    )
    assert len(res.rows) == 4
    assert all(math.isfinite(r["amplitude"]) and r["amplitude"] > 0 for r in res.rows)
    assert "| 5 |" in res.table
    for name in ("frequency_response.png", "spectrum.png", "table.json"):
        assert (tmp_path / name).is_file()


def test_a_failing_case_does_not_lose_the_others(oil_fmus, tmp_path):
    """A case whose FMU is not a file (stands for any per-case failure) is reported in its
    row; the other cases' results and the table are still produced."""
    fmus = {"oil-1.9": oil_fmus["oil-1.9"], "oil-4.4": tmp_path / "missing.fmu"}
    res = cosim.sweep_air(fmus=fmus, duration=2.0, jobs=1, output_dir=tmp_path / "s", progress=False)
    good, bad = res.rows
    assert good["stopped"] is None and good["d1"] > 0
    assert "no such file" in bad["stopped"] and math.isnan(bad["d1"])
    assert "| oil-1.9 |" in res.table and (tmp_path / "s" / "oil-1.9" / "results.csv").is_file()


def test_an_interrupted_sweep_keeps_the_finished_cases(oil_fmus, tmp_path, monkeypatch):
    """A Ctrl-C after the first finished case (raised where the engine takes its row, as
    the real one in tests/test_reliability_runs.py arrives): the queued cases are cancelled,
    the finished one is kept with its folder and counted in the table."""
    import cosim.study.engine as engine

    real = engine.execute

    def interrupt_after_first(specs, add_row, **kw):
        def add(row):
            add_row(row)
            raise KeyboardInterrupt

        return real(specs, add, **kw)

    monkeypatch.setattr(engine, "execute", interrupt_after_first)
    res = cosim.sweep_air(fmus=oil_fmus, duration=2.0, jobs=1, output_dir=tmp_path, progress=False)
    # the case running when the Ctrl-C came may finish while the run stops: it is kept too
    finished = sorted(r["preset"] for r in res.rows)
    assert res.interrupted and 1 <= len(finished) < 3
    assert f"interrupted: {len(finished)} of 3 cases finished" in (tmp_path / "table.md").read_text()
    folders = sorted(p.name for p in tmp_path.iterdir() if p.is_dir() and not p.name.startswith("."))
    assert folders == finished  # every complete case folder is in the table, and no other
    for name in folders:
        assert (tmp_path / name / "case.json").is_file() and (tmp_path / name / "results.csv").is_file()


def _lorentzian(f, f0=2.3, width=0.15):
    return 1.0 / ((f * f - f0 * f0) ** 2 + (width * f) ** 2)


def test_refine_peak_brackets_the_maximum_and_stops_at_the_grid_ends_or_the_tolerance():
    pts = {f: _lorentzian(f) for f in (1.0, 2.0, 3.0, 4.0)}
    for _ in range(12):
        new = refine_peak(pts, tolerance=1e-3)
        if not new:
            break
        pts.update({f: _lorentzian(f) for f in new})
    best = max(pts, key=pts.get)
    f_true = math.sqrt(2.3**2 - 0.15**2 / 2)  # d/df of the denominator = 0
    assert abs(best - f_true) < 2.5e-3 and len(pts) < 4 + 2 * 12
    assert refine_peak({1.0: 3.0, 2.0: 2.0, 3.0: 1.0}) == []  # peak at an end: no bracket
    assert refine_peak({1.0: 1.0, 1.001: 2.0, 1.002: 1.0}) == []  # bracket inside the tolerance
    assert refine_peak({1.0: 1.0, 2.0: float("nan"), 3.0: 2.0}) == []  # non-finite points are left out


def test_freq_response_finds_the_resonance_of_a_linear_machine(build_fmu_factory, tmp_path):
    """On the slider of tests/models_study (m = 1 kg, k = 100 N/m, c = 4 N s/m, a force lag
    tau = 0.02 s, gain 10 N/V) the displacement amplitude is written out here from the
    equations of motion; the grid 0.5, 1, 2, 3 Hz misses its peak near 1.5 Hz by far, the
    refined cases find it."""
    from scipy.optimize import minimize_scalar

    fmu = build_fmu_factory(SLIDER.parent / "force_source" / "force_source.toml")

    def amplitude(f):
        w = 2 * math.pi * f
        return 10.0 * 0.5 / abs((1 + 0.02j * w) * (100.0 - w * w + 4.0j * w))

    peak = minimize_scalar(lambda f: -amplitude(f), bounds=(1.0, 2.0), method="bounded", options={"xatol": 1e-9})
    res = cosim.frequency_response(SLIDER, fmus={"lag": fmu}, jobs=2, output_dir=tmp_path / "fr", progress=False)
    grid_best = max(amplitude(f) for f in (0.5, 1.0, 2.0, 3.0))
    assert grid_best < 0.65 * amplitude(peak.x)  # the grid alone misses the peak by a third
    for r in res.rows:  # every case, refined ones too
        assert r["amplitude"] == pytest.approx(amplitude(r["frequency"]), rel=1e-3)
    found = res.extra["peaks"]["lag"]
    assert found["frequency"] == pytest.approx(peak.x, abs=0.02)
    assert found["amplitude"] == pytest.approx(amplitude(peak.x), rel=3e-3)
    assert len(res.rows) > 4 and "*" in res.table and "peak lag:" in res.table
    assert (tmp_path / "fr" / "frequency_response.png").is_file()


def test_freq_response_no_refine_runs_exactly_the_given_frequencies(tmp_path, capsys):
    from cosim.cli.main import main

    code = main(
        [
            "freq-response",
            "--oils",
            "1.9",
            "--frequencies",
            "3,4,5",
            "--duration",
            "2",
            "--no-refine",
            "-o",
            str(tmp_path / "fr"),
            "--no-progress",
            "--jobs",
            "1",
        ]
    )
    out = capsys.readouterr().out
    assert code == 0, out
    cases = sorted(p.name for p in (tmp_path / "fr").iterdir() if p.is_dir())
    assert cases == ["oil-1.9_3Hz", "oil-1.9_4Hz", "oil-1.9_5Hz"] and "*" not in out.split("peak")[0]


def test_a_bad_jobs_count_is_refused_before_anything_is_written(tmp_path, capsys):
    from cosim.cli.main import main

    for command in ("sweep-air", "freq-response"):
        assert main([command, "--jobs", "0", "-o", str(tmp_path / command), "--no-progress"]) == 2
        err = capsys.readouterr().err
        assert "--jobs 0: must be ≥ 1" in err and err.count("\n") == 1, err
    assert list(tmp_path.iterdir()) == []  # no output folder, no hidden partial one
