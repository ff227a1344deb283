"""cosim.study.plots: the plot kind follows the study's factors, every response gets its PNG,
units label the axes, and diverged, failed and NaN cases neither break a plot nor pass as results.
Synthetic rows shaped like cosim.study.engine.read_table's (no Dask, no FMU)."""

from __future__ import annotations

import itertools
import json
import math

import numpy as np
import pytest

from cosim.output import plots
from cosim.study import plots as study_plots

PNG = b"\x89PNG\r\n\x1a\n"


def _row(i, factors: dict, responses: dict, status="done"):
    return {
        "case": f"{i:012x}",
        **factors,
        **responses,
        "status": status,
        "stopped_at": 3.5 if status == "diverged" else "",
        "message": "" if status == "done" else "boom",
        "wall_time_s": 0.1,
        "worker": "host:1",
    }


def _capture(monkeypatch):
    figures = []
    real = study_plots._save

    def keep(fig, path):
        figures.append(fig)
        real(fig, path)

    monkeypatch.setattr(study_plots, "_save", keep)
    return figures


def _all_labels(fig):
    labels = []
    for ax in fig.axes:
        labels += [ax.get_xlabel(), ax.get_ylabel()]
    return [s for s in labels if s]


def _red_crosses(ax):
    return [ln for ln in ax.get_lines() if ln.get_marker() == "x" and ln.get_color() == "red"]


def test_one_numeric_factor_plots_each_response_against_it(tmp_path, monkeypatch):
    p = [6e6, 7e6, 8e6, 9e6]
    rows = [_row(i, {"pump.p": v}, {"peak": v * 1.1, "rms": v / 2}) for i, v in enumerate(p)]
    figures = _capture(monkeypatch)
    files = study_plots.plot_study(
        rows, ["pump.p"], ["peak", "rms"], tmp_path, units={"pump.p": "Pa", "peak": "Pa", "rms": "Pa"}
    )
    assert files == {"peak": tmp_path / "study_peak.png", "rms": tmp_path / "study_rms.png"}
    assert all(f.read_bytes()[:8] == PNG for f in files.values())
    fig = figures[0]
    assert fig.study_kind == "line" and len(fig.axes) == 1
    ax = fig.axes[0]
    assert ax.get_xlabel() == "pump.p [bar]" and ax.get_ylabel() == "peak [bar]"  # Pa shown in bar
    (line,) = ax.get_lines()
    assert np.allclose(line.get_xdata(), np.array(p) * 1e-5) and np.allclose(line.get_ydata(), np.array(p) * 1.1e-5)
    assert "peak" in fig._suptitle.get_text() and "pump.p" in fig._suptitle.get_text()


def test_a_categorical_factor_is_drawn_as_categories_and_a_diverged_case_is_marked(tmp_path, monkeypatch):
    presets = ["oil-1.9", "oil-3.45", "oil-4.4"]
    rows = [
        _row(0, {"preset": presets[0]}, {"peak": 7e6}),
        _row(1, {"preset": presets[1]}, {"peak": 7.5e6}),
        _row(2, {"preset": presets[2]}, {"peak": math.nan}, status="diverged"),
    ]
    figures = _capture(monkeypatch)
    study_plots.plot_study(rows, ["preset"], ["peak"], tmp_path, units={"peak": "Pa"})
    fig = figures[0]
    assert fig.study_kind == "categories"
    ax = fig.axes[0]
    assert [t.get_text() for t in ax.get_xticklabels()] == presets
    done = next(ln for ln in ax.get_lines() if ln.get_label() == "done")
    assert list(done.get_xdata()) == [0, 1]  # the diverged case is not drawn as a result
    (cross,) = _red_crosses(ax)
    assert list(cross.get_xdata()) == [2]
    assert "1 diverged" in fig._suptitle.get_text()


def test_two_factors_on_a_grid_give_a_heat_map_with_the_failed_cell_named(tmp_path, monkeypatch):
    a, b = [1.0, 2.0, 4.0], [5.0, 10.0]
    rows = []
    for i, (f, amp) in enumerate(itertools.product(a, b)):
        status = "failed" if (f, amp) == (4.0, 10.0) else "done"
        rows.append(
            _row(
                i,
                {"frequency": f, "amplitude": amp},
                {"amp_pA": math.nan if status == "failed" else f * amp * 1e4},
                status,
            )
        )
    figures = _capture(monkeypatch)
    files = study_plots.plot_study(rows, ["frequency", "amplitude"], ["amp_pA"], tmp_path, units={"amp_pA": "Pa"})
    assert files["amp_pA"].is_file()
    fig = figures[0]
    assert fig.study_kind == "heatmap"
    ax = fig.axes[0]
    (image,) = ax.get_images()
    grid = np.ma.filled(image.get_array(), np.nan)
    assert grid.shape == (len(b), len(a))
    assert grid[0, 0] == pytest.approx(1.0 * 5.0 * 1e4 * 1e-5) and np.isnan(grid[1, 2])
    assert "failed" in [t.get_text() for t in ax.texts]
    failed_text = next(t for t in ax.texts if t.get_text() == "failed")
    assert failed_text.get_position() == (2, 1)  # in the cell of its factor values
    assert ax.get_xlabel() == "frequency [Hz]" and ax.get_ylabel() == "amplitude [V]"
    assert fig.axes[1].get_ylabel() == "amp_pA [bar]"  # the colour bar


def test_two_sampled_factors_give_a_scatter_coloured_by_the_response(tmp_path, monkeypatch):
    rng = np.random.default_rng(3)
    pts = rng.uniform([6e6, 3e-8], [9e6, 5e-8], size=(30, 2))
    rows = [_row(i, {"pump.p": x, "lift.Cv": y}, {"peak": x + 1e14 * y}) for i, (x, y) in enumerate(pts)]
    rows[4]["status"], rows[4]["peak"] = "diverged", 2e7
    rows[5]["status"], rows[5]["peak"] = "failed", math.nan
    figures = _capture(monkeypatch)
    study_plots.plot_study(rows, ["pump.p", "lift.Cv"], ["peak"], tmp_path, units={"peak": "Pa"})
    fig = figures[0]
    assert fig.study_kind == "scatter"
    ax = fig.axes[0]
    (points,) = ax.collections
    assert len(points.get_offsets()) == 28 and np.isfinite(points.get_array()).all()
    assert len(_red_crosses(ax)) == 1
    assert "1 failed" in fig._suptitle.get_text()


def test_more_factors_give_one_main_effects_panel_per_factor(tmp_path, monkeypatch):
    rng = np.random.default_rng(1)
    rows = []
    for i in range(60):
        f = {
            "pump.p": rng.uniform(6e6, 9e6),
            "amplitude": float(rng.choice([5.0, 10.0])),
            "preset": str(rng.choice(["oil-1.9", "oil-4.4"])),
            "macro_step": rng.uniform(1e-4, 1e-3),
        }
        rows.append(_row(i, f, {"peak": f["pump.p"] + 1e5 * f["amplitude"]}))
    rows[0]["peak"] = math.nan  # a done case without a value
    rows[1]["status"] = "failed"
    figures = _capture(monkeypatch)
    study_plots.plot_study(
        rows, ["pump.p", "amplitude", "preset", "macro_step"], ["peak"], tmp_path, units={"peak": "Pa", "pump.p": "Pa"}
    )
    fig = figures[0]
    assert fig.study_kind == "main-effects"
    panels = [ax for ax in fig.axes if ax.get_visible()]
    assert len(panels) == 4
    # the amplitude panel: two levels, the means of the done cases with a value
    amp = next(ax for ax in panels if ax.get_xlabel() == "amplitude [V]")
    means = amp.get_lines()[0].get_ydata()
    for level, mean in zip((5.0, 10.0), means):
        sel = [r["peak"] for r in rows[2:] if r["amplitude"] == level]
        assert mean == pytest.approx(1e-5 * np.mean(sel))
    # the sampled pump.p is binned (at most BINS points), the preset shown as categories
    pump = next(ax for ax in panels if ax.get_xlabel().startswith("pump.p"))
    assert len(pump.get_lines()[0].get_xdata()) == study_plots.BINS
    assert next(ax for ax in panels if ax.get_xlabel() == "preset (category)")
    assert "1 failed" in fig._suptitle.get_text() and "1 without a value" in fig._suptitle.get_text()


def test_units_come_from_the_study_folder_and_the_machine(tmp_path, monkeypatch):
    """The response's signal and the FMU parameter factor get their units from the shipped
    crane's variable table (study.json names no model: the default machine)."""
    (tmp_path / "study.json").write_text(
        json.dumps(
            {
                "model": None,
                "responses": [
                    {"name": "peak_pA", "signal": "lift.pA", "kind": "max"},
                    {"name": "final_angle", "signal": "lift_joint", "kind": "final"},
                ],
            }
        )
    )
    rows = [_row(i, {"pump.p": v}, {"peak_pA": v, "final_angle": 0.3}) for i, v in enumerate([7e6, 8e6])]
    figures = _capture(monkeypatch)
    study_plots.plot_study(rows, ["pump.p"], ["peak_pA", "final_angle"], tmp_path)
    assert figures[0].axes[0].get_xlabel() == "pump.p [bar]"
    assert figures[0].axes[0].get_ylabel() == "peak_pA [bar]"
    assert figures[1].axes[0].get_ylabel() == "final_angle [rad]"
    title = figures[0]._suptitle.get_text()  # which study and what the response is
    assert tmp_path.name in title and "max of lift.pA" in title


def test_categories_are_in_natural_order_whatever_order_the_cases_finished(tmp_path, monkeypatch):
    presets = ["oil-10", "oil-4.4", "oil-1.9", "oil-3.45"]
    rows = [_row(i, {"preset": p}, {"peak": 7e6 + i}) for i, p in enumerate(presets)]
    figures = _capture(monkeypatch)
    study_plots.plot_study(rows, ["preset"], ["peak"], tmp_path)
    ax = figures[0].axes[0]
    assert [t.get_text() for t in ax.get_xticklabels()] == ["oil-1.9", "oil-3.45", "oil-4.4", "oil-10"]
    done = ax.get_lines()[0]
    by_tick = dict(zip(done.get_xdata(), done.get_ydata()))
    assert by_tick[0] == 7e6 + 2 and by_tick[3] == 7e6 + 0  # each value stays with its preset


def test_a_row_missing_a_factor_value_is_left_out_not_an_error(tmp_path, monkeypatch):
    rows = [_row(i, {"a": float(i % 2), "b": float(i // 2)}, {"r": float(i)}) for i in range(4)]
    rows.append(_row(9, {"a": "", "b": 1.0}, {"r": 5.0}, status="failed"))
    rows.append(_row(10, {"a": math.nan, "b": 1.0}, {"r": 6.0}))
    figures = _capture(monkeypatch)
    files = study_plots.plot_study(rows, ["a", "b"], ["r"], tmp_path)
    assert files["r"].is_file()
    assert figures[0].study_kind == "heatmap"  # still numbers, not categories
    assert [t.get_text() for t in figures[0].axes[0].get_xticklabels()] == ["0", "1"]
    rows.append(_row(11, {"a": "", "b": 2.0}, {"r": 1.0}, status="diverged"))
    for factors in (["a"], ["a", "b"]):  # one factor, and a sample's scatter
        rng = np.random.default_rng(2)
        sample = rows + [_row(20 + i, {"a": x, "b": y}, {"r": x}) for i, (x, y) in enumerate(rng.uniform(size=(9, 2)))]
        assert study_plots.plot_study(sample, factors, ["r"], tmp_path)["r"].is_file()


@pytest.mark.parametrize("factors", [["x"], ["x", "y"], ["x", "y", "z"]])
def test_every_case_failed_or_nan_still_writes_a_labelled_plot(tmp_path, monkeypatch, factors):
    rows = [
        _row(
            i,
            {f: float(i % 3 + j) for j, f in enumerate(factors)},
            {"r": math.nan},
            status=("failed" if i % 2 else "done"),
        )
        for i in range(9)
    ]
    figures = _capture(monkeypatch)
    files = study_plots.plot_study(rows, factors, [{"name": "r", "signal": "nothing", "kind": "max"}], tmp_path)
    assert files["r"].read_bytes()[:8] == PNG
    fig = figures[0]
    assert all("[" in s or "(category)" in s for s in _all_labels(fig))  # a unit (or "unit not known") on every axis
    assert "failed" in fig._suptitle.get_text()


def test_main_effects_keep_a_level_whose_cases_all_failed_and_survive_an_all_failed_sample(tmp_path, monkeypatch):
    rng = np.random.default_rng(4)
    rows = [
        _row(
            i,
            {"preset": p, "x": float(rng.uniform()), "y": float(rng.uniform())},
            {"r": float(i)},
            status="failed" if p == "oil-4.4" else "done",
        )
        for i, p in enumerate(["oil-1.9", "oil-4.4", "oil-3.45"] * 5)
    ]
    figures = _capture(monkeypatch)
    study_plots.plot_study(rows, ["preset", "x", "y"], ["r"], tmp_path)
    preset = next(ax for ax in figures[0].axes if ax.get_xlabel() == "preset (category)")
    assert [t.get_text() for t in preset.get_xticklabels()] == ["oil-1.9", "oil-3.45", "oil-4.4"]
    assert np.isnan(preset.get_lines()[0].get_ydata()[2])  # no mean for the failed level
    for r in rows:
        r["status"] = "failed"
    assert study_plots.plot_study(rows, ["preset", "x", "y"], ["r"], tmp_path)["r"].is_file()


def test_no_factors_or_no_rows_draw_nothing(tmp_path):
    assert study_plots.plot_study([], ["x"], ["r"], tmp_path) == {}
    assert study_plots.plot_study([_row(0, {}, {"r": 1.0})], [], ["r"], tmp_path) == {}
    assert not list(tmp_path.iterdir())


def test_choose_kind_tells_a_partly_run_grid_from_a_sample():
    grid = [{"a": float(i), "b": float(j)} for i in range(4) for j in range(5)][:13]  # interrupted grid
    assert study_plots.choose_kind(grid, ["a", "b"]) == "heatmap"
    rng = np.random.default_rng(0)
    sample = [{"a": x, "b": y} for x, y in rng.uniform(size=(20, 2))]
    assert study_plots.choose_kind(sample, ["a", "b"]) == "scatter"
    assert study_plots.choose_kind(sample, ["a"]) == "line"
    assert plots.DPI > 0


def test_a_response_unit_follows_its_kind_not_its_signal():
    from cosim.study.plots import study_units

    responses = [
        {"name": "e", "signal": "pump.Q", "kind": "energy"},
        {"name": "ts", "signal": "lift.pA", "kind": "settling_time"},
        {"name": "r", "signal": "lift.pA", "kind": "d1_d2"},
        {"name": "d1", "signal": "lift.pA", "kind": "d1"},
    ]
    units = study_units(None, [], responses)
    assert (units["e"], units["ts"], units["r"], units["d1"]) == ("J", "s", "1", "Pa")
