"""cosim.output.plots: the drawing decimation keeps what a reader needs (extremes, ends, gaps), and
plotting a run writes PNGs matplotlib can read back."""

from __future__ import annotations

import numpy as np
import pytest

import cosim
from cosim.api import load_machine
from cosim.output import plots
from cosim.stepping.master import RunResult

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _noisy(n, seed=0):
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 10.0, n)
    y = np.sin(3 * t) + 0.05 * rng.standard_normal(n)
    y[n // 3] = 7.5  # one-sample spike
    y[2 * n // 3] = -4.0  # one-sample trough
    return t, y


@pytest.mark.parametrize("n", [5_000, 20_001, 200_000])
def test_decimate_keeps_exact_extremes_ends_order_and_bounds_the_points(n):
    t, y = _noisy(n)
    columns = 800
    td, yd = plots.decimate(t, y, columns)
    assert len(td) == len(yd) <= 4 * columns
    assert yd.max() == y.max() and yd.min() == y.min()
    assert (td[0], yd[0], td[-1], yd[-1]) == (t[0], y[0], t[-1], y[-1])
    assert np.all(np.diff(td) >= 0)
    # every kept point is a sample of the series (no invented values)
    idx = np.searchsorted(t, td)
    assert np.array_equal(t[idx], td) and np.array_equal(y[idx], yd)
    # each pixel column's own extremes survive, not only the global ones
    scale = columns / (t[-1] - t[0])
    col = np.minimum(((t - t[0]) * scale).astype(int), columns - 1)
    cold = np.minimum(((td - t[0]) * scale).astype(int), columns - 1)
    for c in (0, columns // 3, columns // 2, columns - 1):
        assert yd[cold == c].max() == y[col == c].max() and yd[cold == c].min() == y[col == c].min()


def test_decimate_passes_short_series_and_unusual_time_unchanged():
    t, y = _noisy(1000)
    td, yd = plots.decimate(t, y, 800)
    assert np.array_equal(td, t) and np.array_equal(yd, y)
    shuffled = np.r_[t[:600], t[:600]]  # time not non-decreasing: left as it is
    assert np.array_equal(plots.decimate(shuffled, np.r_[y[:600], y[:600]], 100)[0], shuffled)
    flat = np.zeros(5000)  # no time span
    assert plots.decimate(flat, np.ones(5000), 100)[0].size == 5000


def test_decimate_keeps_a_divergence_visible():
    t, y = _noisy(20_001)
    y[15_000:15_010] = [1e3, 5e3, 2e4, np.inf, np.nan, np.nan, -np.inf, np.nan, np.nan, np.nan]
    y[15_010:] = np.nan  # the run stopped: rows after it non-finite
    td, yd = plots.decimate(t, y, 800)
    assert len(td) <= 8 * 800 and np.all(np.diff(td) >= 0)
    finite = np.isfinite(yd)
    assert yd[finite].max() == 2e4  # the blow-up is drawn, to its last finite value
    last = np.flatnonzero(finite)[-1]
    assert td[last] == t[15_002] and not np.isfinite(yd[last + 1])  # the line ends where the data ends
    assert np.isnan(yd[-1]) and td[-1] == t[-1]
    # a gap in the middle stays a gap: the samples around it are kept, a non-finite one between
    t2, y2 = _noisy(20_001, seed=1)
    y2[8_000:8_003] = np.nan
    td2, yd2 = plots.decimate(t2, y2, 800)
    k = np.flatnonzero(np.isnan(yd2))
    assert k.size and td2[k[0] - 1] == t2[7_999] and td2[k[-1] + 1] == t2[8_003]


def test_hull_is_the_convex_outline_and_a_line_for_collinear_points():
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5], [0.2, 0.7], [1, 0.5]])
    hull = plots._hull(square)
    assert {tuple(p) for p in hull} == {(0, 0), (1, 0), (1, 1), (0, 1)}
    x, y = hull[:, 0], hull[:, 1]
    assert 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) == pytest.approx(1.0)  # counter-clockwise
    line = plots._hull(np.array([[0, 0], [2, 2], [1, 1], [3, 3]]))
    assert {tuple(p) for p in line} == {(0, 0), (3, 3)}
    assert len(plots._hull(np.array([[0, 0], [1, 1]]))) == 2


@pytest.fixture(scope="module")
def crane():
    """The shipped jib crane, its binding and machine snapshots (no FMU needed)."""
    from cosim.multibody import Simulator

    model, binding, _ = load_machine()
    sim = Simulator(model)
    snaps = [(t, sim.marker_positions(), sim.body_poses()) for t in (0.0, 5.0, 10.0)]
    return model, binding, snaps


def _synthetic_run(model, binding, snaps, n=20_001):
    """A RunResult shaped like the crane's: every column the plot reads, long enough to be
    decimated, with one-sample peaks the picture must keep."""
    t = np.linspace(0.0, 10.0, n)
    cols = ["time"] + list(model.coordinate_names)
    for a in binding.actuators:
        cols += [f"{a.actuator}.stroke"] + [p for p in a.pressures if p not in cols]
    data = np.empty((n, len(cols)))
    data[:, 0] = t
    for j in range(1, len(cols)):
        data[:, j] = (1 + 0.1 * j) * (1 + np.sin((0.5 + j) * t))
    data[:, 1:] *= np.where([c.endswith(("pA", "pB")) for c in cols[1:]], 1e7, 0.2)
    p = cols.index(binding.actuators[0].pressures[0])
    data[n // 4, p] = 3.3e7
    data[3 * n // 4, p] = 1e4
    return RunResult(cols, data, {"input": "synthetic"}, snapshots=snaps)


def _capture(monkeypatch):
    """plots._save keeps each figure (before it is written) for inspection."""
    figures = []
    real = plots._save

    def keep(fig, path):
        figures.append(fig)
        real(fig, path)

    monkeypatch.setattr(plots, "_save", keep)
    return figures


def _read_png(path):
    import matplotlib.image as mpimg

    assert path.read_bytes()[:8] == PNG_SIGNATURE
    return mpimg.imread(path)


def test_plot_run_draws_decimated_lines_with_the_data_extremes(crane, tmp_path, monkeypatch):
    model, binding, snaps = crane
    r = _synthetic_run(model, binding, snaps)
    figures = _capture(monkeypatch)
    files = plots.plot_run(r, model, binding, tmp_path)
    assert set(files) == {"time_series", "machine"}
    assert files["time_series"] == tmp_path / "time_series.png" and files["machine"] == tmp_path / "machine.png"
    image = _read_png(files["time_series"])
    assert image.shape[1] == 8 * plots.DPI
    assert _read_png(files["machine"]).shape[:2] == (6 * plots.DPI, 8 * plots.DPI)
    axes = figures[0].axes
    assert [ax.get_ylabel() for ax in axes] == ["pressure [bar abs]", "stroke [mm]", "joint angle [deg]"]
    assert axes[-1].get_xlabel() == "time [s]"
    lines = {ln.get_label(): ln for ax in axes for ln in ax.get_lines()}
    pressures = [p for a in binding.actuators for p in a.pressures]
    assert set(pressures) <= set(lines)
    for name in pressures:  # in bar, every peak and trough of the full series, fewer points
        x, y = lines[name].get_xdata(), lines[name].get_ydata()
        full = r[name] / 1e5
        assert y.max() == full.max() and y.min() == full.min()
        assert len(x) <= 4 * plots._columns(figures[0]) < len(full)
        assert (x[0], x[-1]) == (r.time[0], r.time[-1])
    a = binding.actuators[0]
    stroke = lines[f"{a.actuator} stroke"].get_ydata()
    assert stroke.max() == (1e3 * r[f"{a.actuator}.stroke"]).max()


def test_plot_run_of_a_diverged_run_shows_it_up_to_the_blow_up(crane, tmp_path, monkeypatch):
    model, binding, snaps = crane
    r = _synthetic_run(model, binding, snaps)
    name = binding.actuators[0].pressures[0]
    j = r.columns.index(name)
    stop = 12_000
    r.data[stop - 3 : stop, j] = [5e7, 2e8, 9e8]
    r.data[stop:, j] = np.nan
    figures = _capture(monkeypatch)
    plots.plot_run(r, model, binding, tmp_path)
    _read_png(tmp_path / "time_series.png")
    line = next(ln for ln in figures[0].axes[0].get_lines() if ln.get_label() == name)
    x, y = line.get_xdata(), line.get_ydata()
    finite = np.isfinite(y)
    assert y[finite].max() == 9e8 / 1e5  # the blow-up itself is in the picture
    assert x[np.flatnonzero(finite)[-1]] == r.time[stop - 1] and np.isnan(y[-1])


def _with_commands(r, binding, step_at=2.0, amplitude=10.0):
    """The run with its valve commands recorded: the first steps at ``step_at``, the others stay 0."""
    names = binding.command_names
    u = np.zeros((r.data.shape[0], len(names)))
    u[r.time >= step_at, 0] = amplitude
    return RunResult(
        r.columns + names,
        np.hstack([r.data, u]),
        dict(r.summary, input="lift.u: step"),
        snapshots=r.snapshots,
        error=r.error,
    )


def _units_in(label: str) -> bool:
    return label.endswith("]") and "[" in label and "|" not in label


def test_the_time_series_zooms_on_the_command_step_and_draws_the_commands(crane, tmp_path, monkeypatch):
    model, binding, snaps = crane
    r = _with_commands(_synthetic_run(model, binding, snaps), binding, step_at=2.0)
    fig = plots.time_series_figure(r, model, binding)
    labels = [ax.get_ylabel() for ax in fig.axes]
    assert labels == [
        "pressure [bar abs]",
        "pressure [bar abs]",
        "stroke [mm]",
        "joint angle [deg]",
        "valve command [V]",
    ]
    assert all(_units_in(ax.get_xlabel()) for ax in fig.axes if ax.get_xlabel())
    assert fig._suptitle.get_text().startswith(model.name) and "lift.u" in fig._suptitle.get_text()
    p, zoom, *_, cmd = fig.axes
    a, b = zoom.get_xlim()
    assert a < 2.0 < b and b - a < 0.25 * (r.time[-1] - r.time[0])  # the zoom is on the step, not the run
    assert "2" in zoom.get_title()
    # the zoom draws the same pressures, in the same colours, at full detail inside its window
    name = binding.actuators[0].pressures[0]
    full = next(ln for ln in p.get_lines() if ln.get_label() == name)
    z = zoom.get_lines()[0]
    assert z.get_color() == full.get_color()
    inside = (r.time >= a) & (r.time <= b)
    assert np.max(z.get_ydata()) == pytest.approx(np.max(r[name][inside]) / 1e5)
    drawn = {ln.get_label(): ln for ln in cmd.get_lines()}
    assert set(binding.command_names) <= set(drawn)
    assert np.max(drawn[binding.command_names[0]].get_ydata()) == 10.0
    # no step in the commands: no zoom panel
    flat = _with_commands(_synthetic_run(model, binding, snaps), binding, amplitude=0.0)
    assert [ax.get_ylabel() for ax in plots.time_series_figure(flat, model, binding).axes].count(
        "pressure [bar abs]"
    ) == 1


def test_a_diverged_run_is_marked_and_its_axes_keep_the_valid_part(crane, tmp_path):
    from cosim.errors import DivergenceError

    model, binding, snaps = crane
    r = _with_commands(_synthetic_run(model, binding, snaps), binding, step_at=2.0)
    name = binding.actuators[0].pressures[0]
    j = r.columns.index(name)
    stop = 12_000
    t_stop = r.time[stop - 3]  # the earliest row out of range
    r.data[stop - 3 : stop, j] = [5e7, 2e8, 9e8]
    r.data[stop:, 1:] = np.nan  # the rows after the stop hold no values
    r.error = DivergenceError("pressure out of range", float(t_stop), name, 9e8)
    fig = plots.time_series_figure(r, model, binding)
    p = fig.axes[0]
    texts = [t.get_text() for t in p.texts]
    assert any("diverged" in t and f"{t_stop:.4g}" in t for t in texts)
    marks = [ln for ln in p.get_lines() if ln.get_color() == "red" and np.all(np.asarray(ln.get_xdata()) == t_stop)]
    assert marks  # the red line where it diverged
    lo, hi = p.get_ylim()
    valid = r.time < t_stop
    assert hi < 9e8 / 1e5 and hi >= np.nanmax(r[name][valid]) / 1e5  # the axis on the valid part
    assert p.get_xlim()[1] < r.time[-1]
    # a run stopped by Ctrl-C says so from its summary
    r.error = None
    r.summary["stopped"] = f"interrupted at t = {t_stop:.6g} s"
    fig = plots.time_series_figure(r, model, binding)
    assert any("interrupted" in t.get_text() for t in fig.axes[0].texts)


def test_the_machine_names_its_bodies_and_actuators_and_the_legend_matches_the_poses(crane):
    model, binding, snaps = crane
    fig = plots.machine_figure(model, snaps)
    (ax,) = fig.axes
    texts = " ".join(t.get_text() for t in ax.texts)
    assert all(b.name in texts for b in model.bodies) and all(a.name in texts for a in model.actuators)
    assert _units_in(ax.get_xlabel()) and _units_in(ax.get_ylabel()) and model.name in ax.get_title()
    from matplotlib.colors import to_rgba

    legend = ax.get_legend()
    drawn = {to_rgba(ln.get_color(), ln.get_alpha()) for ln in ax.get_lines() if len(ln.get_xdata())}
    for handle, text in zip(legend.legend_handles, legend.get_texts()):
        assert text.get_text().startswith("t = ")
        assert to_rgba(handle.get_color(), handle.get_alpha()) in drawn  # the colour a pose is drawn in


def test_a_short_run_writes_readable_pngs(jib_fmu, tmp_path):
    r = cosim.run_cosim(fmu=jib_fmu, duration=0.3, output_dir=tmp_path / "run", progress=False)
    assert r.error is None
    for name in ("time_series", "machine"):
        assert r.files[name] == tmp_path / "run" / f"{name}.png"
        image = _read_png(r.files[name])
        assert image.ndim == 3 and image.shape[1] == 8 * plots.DPI
        assert image[..., :3].min() < 0.5  # something is drawn on the white figure


# --------------------------------------------------------------------------- the CLI's plot worker
def _cli(args, cwd):
    import subprocess
    import sys

    return subprocess.run([sys.executable, "-m", "cosim", *args], capture_output=True, text=True, cwd=cwd, timeout=300)


def test_the_cli_plot_worker_draws_the_same_pngs_as_the_run_itself(jib_fmu, tmp_path):
    """`cosim run` draws in a second process (cosim/output/plot_worker.py); the PNGs are byte for
    byte those the API draws in-process, and no scratch folder of the worker is left."""
    common = ["--fmu", str(jib_fmu), "--duration", "0.5", "--no-progress"]
    done = _cli(["run", *common, "-o", str(tmp_path / "cli")], tmp_path)
    assert done.returncode == 0, done.stderr
    r = cosim.run_cosim(fmu=jib_fmu, duration=0.5, output_dir=tmp_path / "api", progress=False)
    for name in ("time_series.png", "machine.png"):
        assert (tmp_path / "cli" / name).read_bytes() == (tmp_path / "api" / name).read_bytes()
    assert r.files["machine"].is_file()
    assert not list(tmp_path.glob(".plots-*"))


def test_a_refused_run_ends_its_plot_worker(tmp_path):
    done = _cli(["run", "--input", "bogus.u=step:10", "-o", str(tmp_path / "x")], tmp_path)
    assert done.returncode == 2 and "bogus.u" in done.stderr
    assert not (tmp_path / "x").exists() and not list(tmp_path.glob(".plots-*"))
    # the worker (a fork: the same command line) was killed, not left running after the CLI
    assert [p for p in _processes() if str(tmp_path / "x") in p] == []


def _processes() -> list[str]:
    import os

    lines = []
    for pid in os.listdir("/proc") if os.path.isdir("/proc") else []:
        try:
            with open(f"/proc/{pid}/cmdline", "rb") as f:
                lines.append(f.read().replace(b"\0", b" ").decode(errors="replace"))
        except OSError:
            pass
    return lines


def test_the_plot_worker_falls_back_when_it_cannot_draw(jib_fmu, tmp_path, monkeypatch):
    """A worker that fails (here: the data cannot be pickled) leaves the drawing to the run."""
    import sys

    from cosim.output import plot_worker

    if not hasattr(plot_worker.os, "fork"):
        pytest.skip("no fork on this platform")
    # (this test process has numpy: start() would refuse; fork the worker as the CLI would)
    with monkeypatch.context() as m:
        m.delitem(sys.modules, "numpy")
        worker = plot_worker.start()
    assert worker is not None
    monkeypatch.setattr(plot_worker.pickle, "dumps", lambda *a, **k: (_ for _ in ()).throw(TypeError("no")))
    r = cosim.run_cosim(fmu=jib_fmu, duration=0.3, output_dir=tmp_path / "run", progress=False)
    assert r.files["time_series"].is_file() and plot_worker.current() is None
    assert not list(tmp_path.glob(".plots-*"))


# --------------------------------------------------------------------------- the study plots of cosim.study.presets
def _step_cases():
    """Three synthetic step responses: a decaying oscillation about a level, per 'oil'."""
    from cosim.output.analysis import step_overshoots

    t = np.linspace(0.0, 4.0, 8001)
    cases = []
    for i, (amp, q) in enumerate(((4e5, 0.7), (4.2e5, 0.72), (4.4e5, 0.75))):
        w = 2 * np.pi * (8 - i)
        s = np.clip(t - 1.0, 0, None)
        y = 63e5 + np.where(t >= 1.0, 4e5 + amp * np.exp(np.log(q) * w * s / np.pi) * np.sin(w * s), 0.0)
        o = step_overshoots(t, y, 1.0)
        cases.append(
            dict(
                label=f"oil-{i}",
                preset=f"oil-{i}",
                time=t,
                response=y,
                settled=o.settled,
                d1=o.d1,
                d2=o.d2,
                t1=o.t1,
                t2=o.t2,
            )
        )
    return cases


def test_step_traces_mark_the_turning_points_and_level_behind_d1_and_d2(tmp_path):
    cases = _step_cases()
    fig = plots.step_traces_figure(cases, "lift.pA", 1.0)
    full, zoom = fig.axes
    assert all(_units_in(ax.get_xlabel()) and _units_in(ax.get_ylabel()) for ax in (full, zoom))
    assert "lift.pA" in full.get_title() and "D1" in zoom.get_title()
    traces = [ln for ln in full.get_lines() if ln.get_label() in {c["label"] for c in cases}]
    assert len({ln.get_linestyle() for ln in traces}) == len(cases)  # told apart where they overlap
    a, b = zoom.get_xlim()
    assert a < 1.0 and all(a < c["t2"] < b for c in cases) and b < 4.0
    points = [
        (float(ln.get_xdata()[0]), float(ln.get_ydata()[0])) for ln in zoom.get_lines() if len(ln.get_xdata()) == 1
    ]

    def marked(t, y):
        return any(x == t and v == pytest.approx(y) for x, v in points)

    for c in cases:  # P1 = level + D1 at t1, T1 = level − D2 at t2, in bar
        assert marked(c["t1"], (c["settled"] + c["d1"]) / 1e5) and marked(c["t2"], (c["settled"] - c["d2"]) / 1e5)
    levels = [seg for coll in zoom.collections for seg in coll.get_segments()]
    assert sorted(round(s[0][1], 9) for s in levels) == sorted(round(c["settled"] / 1e5, 9) for c in cases)
    texts = " ".join(t.get_text() for t in zoom.texts)
    assert all(f"{c['d1'] / 1e5:.3g}" in texts and f"{c['d2'] / 1e5:.3g}" in texts for c in cases)
    plots.plot_step_traces(cases, "lift.pA", tmp_path / "s.png", 1.0)
    _read_png(tmp_path / "s.png")
    # a failed case (no trace, NaN results) is left out, the others still drawn
    broken = cases + [
        dict(
            label="oil-x",
            preset="oil-x",
            time=np.zeros(0),
            response=np.zeros(0),
            settled=np.nan,
            d1=np.nan,
            d2=np.nan,
            t1=np.nan,
            t2=np.nan,
        )
    ]
    assert len(plots.step_traces_figure(broken, "lift.pA", 1.0).axes) == 2


def test_frequency_response_uses_a_log_axis_and_marks_every_point_sorted(tmp_path):
    rng = np.random.default_rng(0)
    rows = []
    for label in ("oil-1.9", "oil-4.4"):
        for f in rng.permutation([0.5, 1.0, 2.0, 2.6, 2.9, 3.1, 3.4, 5.0, 10.0]):  # refined near 3 Hz
            rows.append(dict(label=label, preset=label, frequency=float(f), amplitude=1e5 / (1 + (f - 3) ** 2)))
    rows.append(dict(label="oil-1.9", preset="oil-1.9", frequency=7.0, amplitude=float("nan")))
    fig = plots.frequency_response_figure(rows, "lift.pA", amplitude=10.0, valve="lift.u")
    (ax,) = fig.axes
    assert ax.get_xscale() == "log"
    assert _units_in(ax.get_ylabel()) and "[Hz]" in ax.get_xlabel()
    assert "10 V" in ax.get_title() and "lift.u" in ax.get_title() and "left out" in ax.get_title()
    lines = [ln for ln in ax.get_lines() if ln.get_label().startswith("oil")]
    assert len(lines) == 2 and len({ln.get_marker() for ln in lines}) == 2
    for ln in lines:
        x = np.asarray(ln.get_xdata())
        assert ln.get_marker() not in ("", "None") and len(x) == 9 and np.all(np.diff(x) > 0)
    plots.plot_frequency_response(rows, "lift.pA", tmp_path / "f.png")  # the old call still works
    _read_png(tmp_path / "f.png")


# --------------------------------------------------------------------------- the coupling studies' plots
def _compare_rows():
    rows = []
    groups = [
        ("cosim", "jacobi/hold", 1.0),
        ("cosim", "gauss-seidel/extrapolate", 2.0),
        ("cosim", "gauss-seidel/extrapolate+1", 2.0),
        ("monolithic", "rk4", 4.0),
        ("monolithic", "trapezoidal", 2.0),
    ]
    for kind, scheme, order in groups:
        for h in (1e-4, 2e-4, 5e-4, 1e-3, 2e-3, 5e-3):
            stable = not (scheme == "jacobi/hold" and h == 5e-3)
            err = 1e2 * (h / 1e-3) ** order
            rows.append(
                dict(
                    kind=kind,
                    scheme=scheme,
                    step_s=h,
                    stable=stable,
                    stopped=None if stable else "diverged",
                    max_pressure_error_Pa=err if stable else 1650e5,
                    max_angle_error_rad=err * 1e-9,
                )
            )
    # gauss-seidel/extrapolate+1 and trapezoidal: the same errors (curves on top of each other)
    return rows


def test_error_vs_step_keeps_every_curve_visible_and_shows_a_diverged_case_as_such(tmp_path):
    from cosim.study.coupling import _plot_compare, compare_figure

    rows = _compare_rows()
    fig = compare_figure(rows)
    pressure, angle = fig.axes
    assert pressure.get_xscale() == angle.get_xscale() == "log"
    assert all(
        _units_in(ax.get_xlabel().replace(" (log scale)", "")) and _units_in(ax.get_ylabel())
        for ax in (pressure, angle)
    )
    assert "reference" in fig._suptitle.get_text()
    curves = [ln for ln in pressure.get_lines() if not ln.get_label().endswith("diverged") and len(ln.get_xdata()) > 1]
    assert len(curves) == 5
    styles = {(ln.get_marker(), ln.get_linestyle()) for ln in curves}
    assert len(styles) == 5 and len({ln.get_marker() for ln in curves}) == 5  # no two curves look alike
    # the curves that coincide are both drawn, hollow markers of different sizes
    same = [ln for ln in curves if ln.get_label() in ("cosim gauss-seidel/extrapolate+1", "monolithic trapezoidal")]
    assert len(same) == 2 and same[0].get_markersize() != same[1].get_markersize()
    assert all(ln.get_markerfacecolor() == "none" for ln in curves)
    # the diverged case: not an error value (no 1650 bar), a mark in the band labelled "diverged"
    assert pressure.get_ylim()[1] < 1650
    assert all(1650 not in np.asarray(ln.get_ydata()) for ln in curves)
    (mark,) = [ln for ln in pressure.get_lines() if ln.get_label().endswith("diverged")]
    assert list(mark.get_xdata()) == [5.0] and mark.get_marker() == curves[0].get_marker()
    assert any("diverged" in t.get_text() for t in pressure.texts)
    # the legend is the figure's, below the panels: off the data
    assert not pressure.get_legend() and fig.legends
    fig.canvas.draw()
    box = fig.legends[0].get_window_extent()
    assert all(not box.overlaps(ax.get_window_extent()) for ax in fig.axes)
    assert _plot_compare(rows, tmp_path / "e.png") == tmp_path / "e.png"
    _read_png(tmp_path / "e.png")


def _small_volume_raw():
    t = np.linspace(0, 0.1, 101)
    base = 80e5 - 4e4 * np.clip(t - 0.01, 0, None) / 0.09
    raw = []
    for v in (1e-5, 1e-6, 1e-7):
        for m in (0, 1):
            lumped = m == 0
            raw.append(
                dict(
                    volume_m3=v,
                    method=m,
                    method_name=["lumped", "singular perturbation"][m],
                    largest_stable_step_s=10 * v if lumped else 5e-3,
                    largest_accurate_step_s=5 * v if lumped else 5e-3,
                    stable_step_capped=not lumped,
                    accurate_step_capped=not lumped,
                    system="hydraulics",
                    trace_time=t,
                    trace_supply=base + (3e3 if v == 1e-5 and lumped else 0.0),
                )
            )
    return raw


def test_small_volume_draws_no_duplicate_curves_and_keeps_the_legends_off_the_data(tmp_path):
    from cosim.study.coupling import _plot_small_volume, small_volume_figure

    raw = _small_volume_raw()
    fig = small_volume_figure(raw)
    steps, traces = fig.axes
    for ax in (steps, traces):
        assert _units_in(ax.get_xlabel()) and _units_in(ax.get_ylabel()) and ax.get_title()
        labels = [ln.get_label() for ln in ax.get_lines() if not ln.get_label().startswith("_")]
        assert len(labels) == len(set(labels))
        drawn = [tuple(np.round(np.asarray(ln.get_ydata(), float), 12)) for ln in ax.get_lines()]
        assert len(drawn) == len(set(drawn))  # no curve drawn twice
    # SP's stable and accurate steps coincide: one curve saying so; the lumped ones differ: two
    step_labels = [ln.get_label() for ln in steps.get_lines()]
    assert any("singular perturbation" in s and "=" in s for s in step_labels)
    assert sum(s.startswith("lumped") and "≥" not in s for s in step_labels) == 2
    # five coinciding reference traces drawn once, naming all five; the one that differs on its own
    trace_labels = [ln.get_label() for ln in traces.get_lines()]
    assert len(trace_labels) == 2 and any(s.startswith("5 cases coincide") for s in trace_labels)
    fig.canvas.draw()
    for ax in (steps, traces):
        assert not ax.get_legend().get_window_extent().overlaps(ax.get_window_extent())
    assert "small-volume" in fig._suptitle.get_text()
    assert _plot_small_volume(raw, tmp_path / "s.png") == tmp_path / "s.png"
    _read_png(tmp_path / "s.png")


def test_a_rotary_drive_is_drawn_with_the_joints_not_as_a_stroke():
    from hydrocosim_models import model_path

    model, binding, _ = load_machine(model_path("excavator"))
    assert any(a.rotary for a in binding.actuators)
    r = _with_commands(_synthetic_run(model, binding, []), binding)
    fig = plots.time_series_figure(r, model, binding)
    strokes = next(ax for ax in fig.axes if ax.get_ylabel() == "stroke [mm]")
    drawn = {ln.get_label() for ln in strokes.get_lines()}
    assert drawn == {f"{a.actuator} stroke" for a in binding.actuators if not a.rotary}
    angles = next(ax for ax in fig.axes if ax.get_ylabel() == "joint angle [deg]")
    assert {a.joint for a in binding.actuators if a.rotary} <= {ln.get_label() for ln in angles.get_lines()}


def test_the_time_series_title_names_the_case(crane):
    model, binding, snaps = crane
    r = _synthetic_run(model, binding, snaps)
    preset = binding.presets[1]
    r.summary.update(
        input="lift.u: step 10 V at 1 s",
        scheme="jacobi/hold",
        macro_step_s=5e-4,
        fmu=f"/cache/fmus/jib_hydraulics_{preset}-0123456789ab.fmu",
    )
    title = plots.time_series_figure(r, model, binding)._suptitle.get_text()
    assert all(s in title for s in (model.name, "lift.u: step 10 V at 1 s", preset, "jacobi/hold", "0.5 ms"))
    assert all(p not in title for p in binding.presets if p != preset)


def _every_figure(crane):
    from cosim.study.coupling import compare_figure, small_volume_figure

    model, binding, snaps = crane
    run = _with_commands(_synthetic_run(model, binding, snaps), binding, step_at=2.0)
    freq = np.linspace(0, 50, 101)
    rows = [dict(label="oil-1.9", preset="oil-1.9", frequency=f, amplitude=1e5 * f) for f in (1.0, 2.0, 5.0)]
    return {
        "time_series": plots.time_series_figure(run, model, binding),
        "machine": plots.machine_figure(model, snaps),
        "step_traces": plots.step_traces_figure(_step_cases(), "lift.pA", 1.0),
        "frequency_response": plots.frequency_response_figure(rows, "lift.pA", 10.0, "lift.u"),
        "spectrum": plots.spectrum_figure(freq, np.exp(-freq), 5.0, "lift.pA", "oil-1.9"),
        "error_vs_step": compare_figure(_compare_rows(), "jib_crane, lift.u step, 2 s"),
        "small_volume": small_volume_figure(_small_volume_raw(), "lift.u step"),
    }


def test_every_plot_has_a_title_and_a_unit_on_every_labelled_axis(crane):
    for name, fig in _every_figure(crane).items():
        titles = [fig._suptitle.get_text()] if fig._suptitle else []
        titles += [ax.get_title() for ax in fig.axes]
        assert any(len(t) > 10 for t in titles), name
        for ax in fig.axes:
            if not ax.get_visible() or ax.get_label() == "<colorbar>":
                continue
            ticks_x = any(t.get_visible() and t.label1.get_visible() for t in ax.xaxis.get_major_ticks())
            for label, shown in ((ax.get_xlabel(), ticks_x), (ax.get_ylabel(), True)):
                if shown:
                    assert _units_in(label.replace(" (log scale)", "")), (name, label)
        # readable at 100 %: no text below 7 pt
        fig.canvas.draw()
        sizes = [
            t.get_fontsize()
            for t in fig.findobj(lambda a: hasattr(a, "get_fontsize") and hasattr(a, "get_text"))
            if t.get_text() and t.get_visible()
        ]
        assert min(sizes) >= 7, name


def test_a_pulse_gets_a_zoom_on_each_of_its_steps_and_a_dead_column_is_no_divergence(crane):
    model, binding, snaps = crane
    r = _with_commands(_synthetic_run(model, binding, snaps), binding, step_at=2.0)
    r.data[r.time >= 6.0, r.columns.index(binding.command_names[0])] = 0.0  # the pulse ends at 6 s
    fig = plots.time_series_figure(r, model, binding)
    zooms = [ax for ax in fig.axes if ax.get_title().startswith("zoom")]
    assert len(zooms) == 2
    for ax, t_step in zip(zooms, (2.0, 6.0)):
        a, b = ax.get_xlim()
        assert a < t_step < b and f"{t_step:g}" in ax.get_title()
    # a column that is NaN from the first row (nothing recorded there) does not mark the run as diverged
    r.data[:, r.columns.index(binding.actuators[0].pressures[1])] = np.nan
    fig = plots.time_series_figure(r, model, binding)
    assert not fig.axes[0].texts and fig.axes[0].get_xlim()[1] >= r.time[-1]


def test_the_supply_and_every_other_recorded_pressure_are_plotted(crane, tmp_path, monkeypatch):
    """Pressures the binding does not name (the supply node, any other node the FMU outputs)
    are drawn with the chamber pressures: by their unit (Pa) where the run has units."""
    model, binding, snaps = crane
    r = _synthetic_run(model, binding, snaps, n=2000)
    extra = 8e6 + 1e5 * np.sin(r.time)
    r.columns.append("supply.p")
    r.data = np.column_stack([r.data, extra])
    r.summary["units"] = {c: ("Pa" if c.endswith((".pA", ".pB")) or c == "supply.p" else "m") for c in r.columns}
    figures = _capture(monkeypatch)
    plots.plot_run(r, model, binding, tmp_path)
    pressure_axes = figures[0].axes[0]
    lines = {ln.get_label(): ln for ln in pressure_axes.get_lines()}
    assert "supply.p" in lines
    assert lines["supply.p"].get_ydata().max() == (extra / 1e5).max()
