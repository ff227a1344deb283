"""PNG plots of runs and studies. SI inside; pressures shown in bar, strokes in mm, angles
in degrees.

Figures are drawn off-screen on matplotlib's Agg canvas without pyplot (no display, no
global figure registry; matplotlib is imported on the first plot only). Long time series
are drawn through ``decimate``: per pixel column the first, lowest, highest and last
sample, so the picture keeps every peak and trough of the full series at a bounded
number of points."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

DPI = 110
# zlib level 1: the plots are flat colours and lines, so the files grow a little while
# the encoding gets several times cheaper than the default level 6
PNG_OPTIONS = {"compress_level": 1}


def decimate(t, y, columns: int) -> tuple[np.ndarray, np.ndarray]:
    """(t, y) reduced for drawing across ``columns`` pixel columns.

    The time span is cut into ``columns`` equal buckets; each keeps its first and last
    sample and its lowest and highest finite sample, in time order: at most 4 points per
    bucket, so the drawn line has exactly the series' extremes, first and last sample.
    Non-finite samples (a diverged run's last rows) are gaps as matplotlib draws them: a
    bucket holding some also keeps its first and last non-finite sample and the samples
    just outside them (at most 8 points then), so the line ends where the data ends.
    A series of at most 4 × columns samples, or whose time is not finite and
    non-decreasing, is returned unchanged."""
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    n = t.shape[0]
    columns = max(1, int(columns))
    if n <= 4 * columns or y.shape != t.shape:
        return t, y
    t0, t1 = t[0], t[-1]
    span = t1 - t0
    if not (math.isfinite(span) and span > 0) or not np.isfinite(t).all() or (np.diff(t) < 0).any():
        return t, y
    col = np.minimum(((t - t0) * (columns / span)).astype(np.intp), columns - 1)
    first = np.flatnonzero(np.r_[True, col[1:] != col[:-1]])  # each bucket's first sample
    last = np.r_[first[1:] - 1, n - 1]
    bucket = np.repeat(np.arange(first.size), np.diff(np.r_[first, n]))
    bad = ~np.isfinite(y)
    keep = [first, last]
    for pick, fill in ((np.minimum, math.inf), (np.maximum, -math.inf)):
        v = np.where(bad, fill, y) if bad.any() else y
        hit = np.flatnonzero(v == pick.reduceat(v, first)[bucket])  # an all-gap bucket hits its first sample
        keep.append(hit[np.r_[True, bucket[hit][1:] != bucket[hit][:-1]]])
    if bad.any():
        gaps = np.flatnonzero(bad)
        starts = np.r_[True, bucket[gaps][1:] != bucket[gaps][:-1]]
        ends = np.r_[starts[1:], True]
        # outside neighbours: the last finite sample before a gap, the first after it
        keep += [gaps[starts], gaps[ends], np.maximum(gaps[starts] - 1, 0), np.minimum(gaps[ends] + 1, n - 1)]
    idx = np.unique(np.concatenate(keep))
    return t[idx], y[idx]


def _figure(figsize):
    """An off-screen figure at the PNGs' resolution (text is laid out once, at that dpi)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, dpi=DPI)
    FigureCanvasAgg(fig)
    return fig


def warm_up() -> None:
    """Import what drawing needs and lay out one text (font cache, mathtext, Agg): the
    cost a plot worker pays before the run hands it the data (cosim/output/plot_worker.py)."""
    fig = _figure((1, 1))
    ax = fig.subplots()
    ax.set_xlabel("t [s]")
    fig.canvas.draw()


def _save(fig, path: Path) -> None:
    if not getattr(fig, "layout_done", False):  # a figure laid out by hand keeps its places
        fig.tight_layout()
        # tight_layout leaves a placeholder layout engine, which makes savefig draw the whole
        # figure once more before the real draw; the layout is done, so drop the engine
        fig.set_layout_engine(None)
    fig.savefig(path, dpi=DPI, pil_kwargs=dict(PNG_OPTIONS))


def _columns(fig) -> int:
    """Pixel columns of the figure: buckets for ``decimate`` (an axes is narrower)."""
    return int(math.ceil(fig.get_figwidth() * DPI))


# the zoom on a command step: from a little before the step to when the crane's valve and
# pressure transient has passed (a window in s; clipped to the run)
ZOOM_BEFORE, ZOOM_AFTER = 0.1, 0.6
# a command change of at least this fraction of its range between two recorded rows is a step
STEP_FRACTION = 0.2
# no zoom when the window would cover this much of the run already
ZOOM_MAX_SHARE = 0.6


def command_steps(result, names) -> list[float]:
    """Times at which a recorded command jumps (a step of the input), in order."""
    t = result.time
    times = []
    for name in names:
        if name not in result.columns or len(t) < 2:
            continue
        u = result[name]
        finite = u[np.isfinite(u)]
        if finite.size < 2:
            continue
        span = float(finite.max() - finite.min())
        if span <= 0:
            continue
        jump = np.abs(np.diff(u)) >= STEP_FRACTION * span
        times += [float(x) for x in t[1:][jump]]
    return sorted(set(times))


def zoom_windows(result, names) -> list[tuple[float, float, list[float]]]:
    """Up to two windows (start, end, step times) around the commands' steps; steps closer
    than one window share it."""
    t = result.time
    if len(t) < 2:
        return []
    t0, t1 = float(t[0]), float(t[-1])
    windows: list[list] = []
    for ts in command_steps(result, names):
        a, b = max(t0, ts - ZOOM_BEFORE), min(t1, ts + ZOOM_AFTER)
        if windows and a <= windows[-1][1]:
            windows[-1][1] = max(windows[-1][1], b)
            windows[-1][2].append(ts)
        else:
            windows.append([a, b, [ts]])
    return [(a, b, steps) for a, b, steps in windows[:2] if b > a and (b - a) < ZOOM_MAX_SHARE * (t1 - t0)]


def stop_time(result) -> tuple[float, str] | None:
    """(time, text) where a run diverged or stopped, or where its data stop being finite; None
    for a run that went to its end."""
    import re

    err = result.error
    if err is not None and getattr(err, "time", None) is not None and math.isfinite(err.time):
        var = getattr(err, "variable", "")
        return float(err.time), f"diverged at t = {err.time:.4g} s" + (f" ({var})" if var else "")
    stopped = result.summary.get("stopped") if isinstance(result.summary, dict) else None
    if stopped:
        m = re.search(r"t = ([-+0-9.eE]+) s", str(stopped))
        if m:
            try:
                ts = float(m.group(1))
                word = "interrupted" if "interrupted" in str(stopped) else "stopped"
                return ts, f"{word} at t = {ts:.4g} s"
            except ValueError:
                pass
    data = result.data[:, 1:] if result.data.ndim == 2 else result.data
    if not data.size:
        return None
    watched = np.isfinite(data[0])  # a column non-finite from the start says nothing about a blow-up
    bad = ~np.isfinite(data[:, watched]).all(axis=1)
    if bad.any():
        ts = float(result.time[np.argmax(bad)])
        return ts, f"not finite from t = {ts:.4g} s"
    return None


def _valid_limits(ax, t_end: float) -> None:
    """y-limits from the lines' samples before ``t_end`` (a blow-up after it runs off the axes)."""
    lo, hi = math.inf, -math.inf
    for ln in ax.get_lines():
        x, y = np.asarray(ln.get_xdata(), float), np.asarray(ln.get_ydata(), float)
        if x.shape != y.shape:
            continue
        ok = (x < t_end) & np.isfinite(y)
        if ok.any():
            lo, hi = min(lo, float(y[ok].min())), max(hi, float(y[ok].max()))
    if lo <= hi:
        pad = 0.05 * (hi - lo) if hi > lo else max(1.0, abs(hi)) * 0.05
        ax.set_ylim(lo - pad, hi + pad)


def _outside_legend(ax, **kw) -> None:
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, borderaxespad=0.0, **kw)


def run_title(model, result, binding=None) -> str:
    """The run's case in words: machine, input, oil preset, scheme, step."""
    import re

    s = result.summary if isinstance(result.summary, dict) else {}
    bits = [str(s["input"])] if s.get("input") else []
    # the FMU cache names a preset's FMU <identifier>_<preset>-<hash>.fmu (fmu_build.build.default_fmu_name)
    fmu = Path(str(s.get("fmu") or "")).name
    for p in getattr(binding, "presets", None) or ():
        if f"_{re.sub(r'[^A-Za-z0-9._-]', '_', p)}-" in fmu or fmu.endswith(f"_{p}.fmu"):
            bits.append(p)
            break
    if s.get("scheme"):
        bits.append(str(s["scheme"]))
    if s.get("macro_step_s"):
        h = "h" if s.get("coupling") == "monolithic" else "H"
        bits.append(f"{h} = {1e3 * s['macro_step_s']:g} ms")
    return f"{model.name}: " + ("; ".join(bits) if bits else "run")


def _text_width(fig, texts, size: float) -> float:
    """Width in inches of the widest of ``texts`` at ``size`` pt (for a fixed layout)."""
    from matplotlib.font_manager import FontProperties

    renderer = fig.canvas.get_renderer()
    prop = FontProperties(size=size)
    return max((renderer.get_text_width_height_descent(s, prop, ismath=False)[0] for s in texts), default=0.0) / fig.dpi


# the time series' fixed layout, in inches (tight_layout would lay the figure out by drawing
# it once more: the panels are known, so their places are computed)
TS_WIDTH, TS_LEFT, TS_TOP, TS_BOTTOM = 8.0, 0.8, 0.55, 0.5
# below a panel, in inches: shared-time panels; the pressures above the zoom (ticks, label, the
# zoom's title); the zoom (ticks, label)
TS_GAP, TS_GAP_ABOVE_ZOOM, TS_GAP_BELOW_ZOOM = 0.12, 0.75, 0.6
TS_HEIGHTS = {"p": 2.0, "zoom": 1.8, "x": 1.4, "deg": 1.4, "mm": 1.4, "u": 1.2}
LEGEND_PT = 8


def _ts_series(result, model, binding) -> dict[str, list[str]]:
    """The recorded names time_series.png draws, by panel key (``coords``: every joint coordinate)."""
    pressures = [p for a in binding.actuators for p in a.pressures if p in result.columns]
    # and every other recorded pressure (the supply, nodes the binding does not name): by its
    # unit where the run knows its units, else by the FMU's naming of a node pressure (NODE.p)
    units = (getattr(result, "summary", None) or {}).get("units") or {}
    pressures += [
        c
        for c in result.columns
        if c not in pressures and (units.get(c) == "Pa" if units else c.endswith(".p") and c != "time")
    ]
    # a rotary drive's "stroke" is its joint's angle, drawn with the joints
    strokes = [
        a.actuator
        for a in binding.actuators
        if a.actuator and not getattr(a, "rotary", False) and f"{a.actuator}.stroke" in result.columns
    ]
    joints = {j.name: j for j in model.joints}
    coords = [n for n in model.coordinate_names if n in result.columns]
    return {
        "p": pressures,
        "x": strokes,
        "coords": coords,
        "deg": [n for n in coords if joints[n].type == "revolute"],
        "mm": [n for n in coords if joints[n].type != "revolute"],
        "u": [c for c in binding.command_names if c in result.columns],
    }


def _ts_axes(fig, keys, windows, gaps, right: float, height: float) -> dict:
    """The panels at their fixed places, top to bottom: one axes per key (a list for the zooms);
    the full-time panels share their time axis."""
    W, H = TS_WIDTH, height
    axes, main, top = {}, None, H - TS_TOP
    for i, key in enumerate(keys):
        h = TS_HEIGHTS[key]
        bottom = top - h
        rect = [TS_LEFT / W, bottom / H, (W - TS_LEFT - right) / W, h / H]
        if key == "zoom":
            n = len(windows)
            w = (rect[2] - (n - 1) * 0.9 / W) / n
            axes[key] = [fig.add_axes([rect[0] + j * (w + 0.9 / W), rect[1], w, rect[3]]) for j in range(n)]
        else:
            axes[key] = fig.add_axes(rect, sharex=main)
            main = main or axes[key]
        top = bottom - (gaps[i] if i < len(gaps) else 0.0)
    return axes


def _ts_pressures(axes, result, pressures, windows, cols: int, line) -> None:
    """The pressures panel, its zoomed spans, and each zoom drawn in the same colours."""
    t = result.time
    colours = {}
    ax = axes["p"]
    for name in pressures:
        colours[name] = line(ax, result[name] / 1e5, name, lw=1.2).get_color()
    ax.set_ylabel("pressure [bar abs]")
    for k, (a, b, _) in enumerate(windows):
        ax.axvspan(a, b, color="0.85", lw=0, zorder=0, label="zoomed below" if k == 0 else None)
    _outside_legend(ax)
    for zax, (a, b, steps) in zip(axes.get("zoom", []), windows):
        i0, i1 = np.searchsorted(t, a, "left"), np.searchsorted(t, b, "right")
        zcols = max(1, cols // len(windows))
        for name in pressures:
            zax.plot(*decimate(t[i0:i1], (result[name] / 1e5)[i0:i1], zcols), color=colours[name], lw=1.2)
        zax.set_xlim(a, b)
        zax.set_ylabel("pressure [bar abs]")
        zax.set_xlabel("time [s]")
        at = ", ".join(f"{x:.3g}" for x in steps[:3]) + ("…" if len(steps) > 3 else "")
        zax.set_title(
            f"pressures zoomed on {a:.3g}–{b:.3g} s (command step at {at} s)"
            if len(windows) == 1
            else f"zoom {a:.3g}–{b:.3g} s (step at {at} s)",
            fontsize=9,
        )


def _ts_lower_panels(axes, result, series, line) -> None:
    """The strokes, joint angles, joint positions and valve commands panels (those with data)."""
    panels = (
        ("x", "stroke [mm]", lambda n: (1e3 * result[f"{n}.stroke"], f"{n} stroke"), {}),
        ("deg", "joint angle [deg]", lambda n: (np.degrees(result[n]), n), {}),
        ("mm", "joint position [mm]", lambda n: (1e3 * result[n], n), {}),
        ("u", "valve command [V]", lambda n: (result[n], n), {"drawstyle": "steps-post"}),
    )
    for key, ylabel, curve, kw in panels:
        if not series[key]:
            continue
        ax = axes[key]
        for name in series[key]:
            y, label = curve(name)
            line(ax, y, label, **kw)
        ax.set_ylabel(ylabel)
        _outside_legend(ax)


def _ts_style(axes, keys, windows, full) -> None:
    """Time labels and ticks where a reader needs them, grids, y labels in one column."""
    full[-1].set_xlabel("time [s]")
    if windows:  # the pressures show their time ticks above the zoom: label them too
        axes["p"].set_xlabel("time [s]")
    for k in keys:
        if k not in ("zoom", keys[-1]) and not (k == "p" and windows):
            axes[k].tick_params(labelbottom=False)
    for ax in full + axes.get("zoom", []):
        ax.grid(True, alpha=0.3)
        # the y labels in one column (set by hand: fig.align_ylabels would need a draw)
        ax.yaxis.set_label_coords(-0.62 / (ax.get_position().width * TS_WIDTH), 0.5)
        ax.yaxis.label.set_fontsize(9)


def _ts_mark_stop(result, axes, windows, full) -> None:
    """Where a run diverged or stopped: a red line, the text, and axes limited to the valid part."""
    t = result.time
    stop = stop_time(result)
    if stop is None or not len(t):
        return
    ts, text = stop
    t0 = float(t[0])
    span = max(ts - t0, 1e-12)
    for ax in full + [z for z, (a, b, _) in zip(axes.get("zoom", []), windows) if a <= ts <= b]:
        _valid_limits(ax, ts)
        ax.axvline(ts, color="red", lw=1.2, ls="--")
    full[0].set_xlim(t0, ts + 0.03 * span)
    axes["p"].text(
        ts,
        1.0,
        text + " ",
        transform=axes["p"].get_xaxis_transform(),
        color="red",
        fontsize=9,
        ha="right",
        va="bottom",
        fontweight="bold",
    )


def time_series_figure(result, model, binding):
    """The figure of time_series.png (not saved): pressures, a zoom on each command step's
    transient, strokes, joint coordinates (one panel per unit), valve commands."""
    t = result.time
    series = _ts_series(result, model, binding)
    windows = zoom_windows(result, series["u"])
    keys = ["p"] + (["zoom"] if windows else []) + [k for k in ("x", "deg", "mm", "u") if series[k]]
    gaps = [
        {"p": TS_GAP_ABOVE_ZOOM if windows else TS_GAP, "zoom": TS_GAP_BELOW_ZOOM}.get(k, TS_GAP) for k in keys[:-1]
    ]
    height = TS_TOP + TS_BOTTOM + sum(TS_HEIGHTS[k] for k in keys) + sum(gaps)
    fig = _figure((TS_WIDTH, height))
    labels = series["p"] + ["zoomed below"] + [f"{n} stroke" for n in series["x"]] + series["coords"] + series["u"]
    right = 0.25 + _text_width(fig, labels, LEGEND_PT) + 2.8 * LEGEND_PT / 72
    cols = _columns(fig)
    axes = _ts_axes(fig, keys, windows, gaps, right, height)
    full = [axes[k] for k in keys if k != "zoom"]

    def line(ax, y, label, **kw):
        return ax.plot(*decimate(t, y, cols), label=label, **kw)[0]

    _ts_pressures(axes, result, series["p"], windows, cols, line)
    _ts_lower_panels(axes, result, series, line)
    _ts_style(axes, keys, windows, full)
    _ts_mark_stop(result, axes, windows, full)
    fig.suptitle(run_title(model, result, binding), fontsize=10, y=1 - 0.12 / height, va="top")
    fig.layout_done = True
    return fig


def plot_run(result, model, binding, folder: Path) -> dict[str, Path]:
    """time_series.png (``time_series_figure``) and machine.png (the machine drawn at a few
    instants from its body poses)."""
    folder = Path(folder)
    files = {"time_series": folder / "time_series.png"}
    _save(time_series_figure(result, model, binding), files["time_series"])
    if result.snapshots:
        files["machine"] = folder / "machine.png"
        draw_machine(model, result.snapshots, files["machine"])
    return files


def _plane_axes(model) -> tuple[int, int]:
    """The two global axes the machine spreads over most (a planar machine's plane)."""
    pts = np.array([m.point for m in model.markers] + [j.point for j in model.joints])
    spread = pts.max(axis=0) - pts.min(axis=0)
    a, b = sorted(np.argsort(spread)[-2:])
    return int(a), int(b)


def _hull(points: np.ndarray) -> np.ndarray:
    """The convex hull of 2-D points, counter-clockwise (monotone chain); collinear points
    give their two ends (a line), fewer than 3 points are returned as they are."""
    points = np.asarray(points, dtype=float)
    if len(points) < 3:
        return points
    pts = sorted(set(map(tuple, points.tolist())))
    if len(pts) < 3:
        return np.array(pts)

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    def chain(seq):
        out = []
        for p in seq:
            while len(out) >= 2 and cross(out[-2], out[-1], p) <= 0:
                out.pop()
            out.append(p)
        return out

    lower, upper = chain(pts), chain(reversed(pts))
    return np.array(lower[:-1] + upper[:-1])


def body_points(model, body: str) -> np.ndarray:
    """The points that outline a body at the reference pose: its markers and the pins of its
    revolute and fixed joints. A prismatic joint's point is any point of its axis line (by
    default the origin), not a place on the body: drawn, it would stretch the outline into a
    wedge towards it, so it is left out."""
    ref = [m.point for m in model.markers if m.body == body]
    ref += [j.point for j in model.joints if body in (j.child, j.parent) and j.type != "prismatic"]
    return np.array(ref, dtype=float).reshape(-1, 3)


def machine_figure(model, snapshots):
    """The figure of machine.png (not saved): each body as the hull of its markers and joint
    points, each actuator as a thick line, at each snapshot (t, markers, body poses), one
    colour per instant (the legend's); bodies and actuators named at the last instant."""
    from matplotlib import colormaps

    viridis = colormaps["viridis"]
    ia, ib = _plane_axes(model)
    labels = "xyz"
    fig = _figure((8, 6))
    ax = fig.subplots()
    n = len(snapshots)
    names = []
    for k, (t, markers, poses) in enumerate(snapshots):
        color = viridis(0.9 * k / max(1, n - 1))  # the top of viridis is too pale on white
        last = k == n - 1
        for body in model.bodies:
            rot, pos = poses[body.name]
            ref = body_points(model, body.name)
            if not len(ref):
                continue
            pts = np.array([rot @ p + pos for p in ref])[:, [ia, ib]]
            hull = _hull(pts)
            closed = np.vstack([hull, hull[:1]]) if len(hull) > 2 else hull
            ax.fill(closed[:, 0], closed[:, 1], color=color, alpha=0.12, lw=0)
            ax.plot(closed[:, 0], closed[:, 1], color=color, lw=1.5)
            if last:
                names.append((body.name, hull.mean(axis=0), "body"))
        for act in model.actuators:
            p, q = markers[act.from_marker], markers[act.to_marker]
            ax.plot([p[ia], q[ia]], [p[ib], q[ib]], color=color, lw=4, solid_capstyle="round")
            if last:
                names.append((act.name, 0.5 * (np.asarray(p)[[ia, ib]] + np.asarray(q)[[ia, ib]]), "actuator"))
        ax.plot([], [], color=color, lw=3, label=f"t = {t:.3g} s")
    for name, (x, y), kind in names:
        ax.annotate(
            name if kind == "body" else f"{name} (cylinder)",
            (x, y),
            fontsize=8,
            ha="center",
            va="center",
            color="black" if kind == "body" else "0.25",
            style="normal" if kind == "body" else "italic",
            bbox=dict(boxstyle="round,pad=0.2", fc="white", ec="0.6", lw=0.5, alpha=0.85),
        )
    ax.set_aspect("equal")
    ax.set_xlabel(f"{labels[ia]} [m]")
    ax.set_ylabel(f"{labels[ib]} [m]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="upper left", title="instant", title_fontsize=8)
    ax.set_title(
        f"{model.name}: bodies (outlines) and actuators (thick lines) at {n} instants; names at the last", fontsize=10
    )
    # one axes of equal aspect: fixed margins hold its labels (no tight_layout pass)
    fig.subplots_adjust(left=0.085, right=0.98, bottom=0.085, top=0.935)
    fig.layout_done = True
    return fig


def draw_machine(model, snapshots, path: Path) -> None:
    """machine.png: ``machine_figure`` saved."""
    _save(machine_figure(model, snapshots), path)


# one line style and marker per case, so cases stay apart where their lines overlap
STYLES = ("-", "--", "-.", ":")
MARKERS = ("o", "s", "D", "^", "v", "P", "X")


def step_traces_figure(cases: list[dict], response: str, t_step: float | None = None, input_text: str | None = None):
    """The figure of step_traces.png (not saved): each case's trace (its own line style), and,
    zoomed on the first swings, the turning points P1 and T1 and the level that define D1 and
    D2 (cosim.output.analysis.step_overshoots: D1 = P1 − level, D2 = level − T1 for a rising step)."""
    fig = _figure((8, 8))
    full, zoom = fig.subplots(2, 1, height_ratios=[1, 1.15])
    cols = _columns(fig)
    t_end = max((float(c["time"][-1]) for c in cases if len(c["time"])), default=1.0)
    z0 = z1 = None
    for i, c in enumerate(cases):
        t = np.asarray(c["time"], dtype=float)
        if not t.size:
            continue
        y = np.asarray(c["response"], dtype=float) / 1e5
        style = dict(ls=STYLES[i % len(STYLES)], lw=1.6, color=f"C{i}")
        full.plot(*decimate(t, y, cols), label=c["label"], **style)
        t1, t2 = c.get("t1", math.nan), c.get("t2", math.nan)
        if t_step is not None and _finite(t1):
            last = t2 if _finite(t2) else t1
            a, b = t_step - 0.1 * (last - t_step), last + 1.2 * (last - t_step)
            z0, z1 = (a, b) if z0 is None else (min(z0, a), max(z1, b))
    from matplotlib.lines import Line2D

    handles, values = [], []
    if z0 is None:  # no turning points: zoom on the start of the response
        base = t_step if t_step is not None else 0.0
        z0, z1 = base, base + 0.25 * (t_end - base)
    for i, c in enumerate(cases):
        t = np.asarray(c["time"], dtype=float)
        if not t.size:
            continue
        y = np.asarray(c["response"], dtype=float) / 1e5
        color, marker = f"C{i}", MARKERS[i % len(MARKERS)]
        i0, i1 = np.searchsorted(t, z0, "left"), np.searchsorted(t, z1, "right")
        handles.append(
            Line2D(
                [], [], ls=STYLES[i % len(STYLES)], lw=1.6, color=color, marker=marker, mfc="white", label=c["label"]
            )
        )
        zoom.plot(
            *decimate(t[i0:i1], y[i0:i1], cols), ls=STYLES[i % len(STYLES)], lw=1.6, color=color, label=c["label"]
        )
        text = _mark_overshoots(full, zoom, c, i, t, y, (z0, z1))
        if text is not None:
            values.append((text, color))
    _value_boxes(zoom, values)
    zoom.set_xlim(z0, z1)
    if t_step is not None:
        for ax in (full, zoom):
            ax.axvline(t_step, color="0.5", lw=0.8, ls="--")
        full.axvspan(z0, z1, color="0.9", lw=0, zorder=0)
    # how to read the marks, once, in the legend of the zoom
    keys = [
        Line2D([], [], marker="o", mfc="white", color="0.3", ls="none", label="P1 (first peak)"),
        Line2D([], [], marker="o", color="0.3", ls="none", label="T1 (first trough)"),
        Line2D([], [], color="0.3", ls=(0, (1, 2)), label="level implied by the swings"),
    ]
    zoom.legend(handles=keys, fontsize=8, loc="lower right")
    full.legend(handles=handles, fontsize=9, loc="lower right", title="oil (marker at P1, T1)", title_fontsize=8)
    full.set_xlabel("time [s]")
    zoom.set_xlabel("time [s]")
    full.set_ylabel(f"{response} [bar abs]")
    zoom.set_ylabel(f"{response} [bar abs]")
    for ax in (full, zoom):
        ax.grid(True, alpha=0.3)
    what = input_text or (f"the step at {t_step:g} s" if t_step is not None else "the step input")
    full.set_title(f"{response} after {what}, one line per oil (cf. seed 001 Fig. 6)", fontsize=10)
    zoom.set_title(
        f"zoom on the first swings {z0:.3g}–{z1:.3g} s: D1 = P1 − level, D2 = level − T1 "
        "(cosim.output.analysis.step_overshoots)",
        fontsize=9,
    )
    return fig


def _mark_overshoots(full, zoom, c: dict, i: int, t, y, window) -> str | None:
    """Case ``i``'s turning points P1, T1 and their level on both axes, the brackets D1, D2 on
    the zoom; returns the text of its values (None when it has no level or no P1)."""
    z0, z1 = window
    color, marker = f"C{i}", MARKERS[i % len(MARKERS)]
    level, d1, d2 = (c.get(k, math.nan) for k in ("settled", "d1", "d2"))
    t1, t2 = c.get("t1", math.nan), c.get("t2", math.nan)
    if not (_finite(level) and _finite(t1)):
        return None
    level, d1, d2 = level / 1e5, d1 / 1e5, d2 / 1e5
    sign = 1.0 if y[np.searchsorted(t, t1)] >= level else -1.0
    zoom.hlines(level, t1, z1, color=color, lw=1.0, ls=(0, (1, 2)))
    for ax in (full, zoom):
        ax.plot([t1], [level + sign * d1], marker=marker, color=color, ms=7, mfc="white", mew=1.6, ls="none")
    # the brackets D1 (level to P1) and D2 (T1 to level), moved apart a little per case
    shift = 0.012 * (z1 - z0) * i
    arrow = dict(arrowstyle="<->", color=color, lw=1.0, shrinkA=0, shrinkB=0)
    zoom.annotate("", (t1 + shift, level + sign * d1), (t1 + shift, level), arrowprops=arrow)
    text = f"{c['label']}: D1 = {d1:.3g} bar"
    if _finite(t2) and d2 > 0:
        for ax in (full, zoom):
            ax.plot([t2], [level - sign * d2], marker=marker, color=color, ms=7, mew=1.6, ls="none")
        zoom.annotate("", (t2 + shift, level - sign * d2), (t2 + shift, level), arrowprops=arrow)
        text += f", D2 = {d2:.3g} bar, D1/D2 = {d1 / d2:.3g}"
    if i == 0:
        zoom.text(t1 + shift, level + 0.5 * sign * d1, " D1", color=color, fontsize=9, va="center")
        if _finite(t2) and d2 > 0:
            zoom.text(t2 + shift, level - 0.5 * sign * d2, " D2", color=color, fontsize=9, va="center")
    return text


def _value_boxes(zoom, values: list[tuple[str, str]]) -> None:
    """Each case's D1, D2 text, one line each in its colour, at the top right of the zoom."""
    for k, (text, color) in enumerate(values):
        zoom.text(
            0.99,
            0.97 - 0.06 * k,
            text,
            transform=zoom.transAxes,
            ha="right",
            va="top",
            fontsize=8,
            color=color,
            bbox=dict(fc="white", ec="none", alpha=0.8, pad=1),
        )


def plot_step_traces(
    cases: list[dict], response: str, path: Path, t_step: float | None = None, *, input_text: str | None = None
) -> None:
    """Seed 001 Fig. 6: the step response of ``response`` for each oil (``step_traces_figure``)."""
    _save(step_traces_figure(cases, response, t_step, input_text), path)


def _finite(v) -> bool:
    return isinstance(v, (int, float, np.floating)) and not isinstance(v, bool) and math.isfinite(v)


def frequency_response_figure(
    rows: list[dict], response: str, amplitude: float | None = None, valve: str | None = None
):
    """The figure of frequency_response.png (not saved): per oil the amplitude of ``response``
    at the input frequency against the frequency (log axis), every computed point marked
    (sorted by frequency: a refined grid is uneven), each oil's highest point named."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    fig = _figure((8, 5))
    ax = fig.subplots()
    labels = list(dict.fromkeys(r["label"] for r in rows))
    missing = 0
    freqs = []
    for i, label in enumerate(labels):
        mine = [r for r in rows if r["label"] == label]
        sel = sorted(
            (r for r in mine if _finite(r.get("amplitude")) and _finite(r.get("frequency")) and r["frequency"] > 0),
            key=lambda r: r["frequency"],
        )
        missing += len(mine) - len(sel)
        if not sel:
            continue
        f = np.array([r["frequency"] for r in sel])
        a = np.array([r["amplitude"] for r in sel]) / 1e5
        freqs += list(f)
        color = f"C{i}"
        k = int(np.argmax(a))
        ax.plot(
            f,
            a,
            ls=STYLES[i % len(STYLES)],
            marker=MARKERS[i % len(MARKERS)],
            ms=5,
            lw=1.4,
            color=color,
            label=f"{label}: highest {a[k]:.3g} bar at {f[k]:.3g} Hz ({len(sel)} points)",
        )
        # the highest computed point ringed (its value is in the legend, clear of the curves)
        ax.plot([f[k]], [a[k]], ls="none", marker="o", ms=12, mfc="none", mec=color, mew=1.2)
    ax.set_xscale("log")
    ax.xaxis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 3.0, 5.0, 7.0)))
    ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _: f"{x:g}"))
    ax.xaxis.set_minor_formatter(NullFormatter())
    if freqs:
        lo, hi = min(freqs), max(freqs)
        ax.set_xlim(lo / 1.15, hi * 1.15)
    ax.set_xlabel("input frequency [Hz] (log scale)")
    ax.set_ylabel(f"amplitude of {response} at the input frequency [bar]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="upper left", title="oil (ringed: its highest point)", title_fontsize=8)
    source = f"{amplitude:g} V sine" if amplitude is not None else "sine"
    source += f" on {valve}" if valve else " input"
    note = f"; {missing} case(s) without a value left out" if missing else ""
    ax.set_title(
        f"{response} amplitude vs frequency of a {source}, one line per oil (cf. seed 001 Fig. 7){note}", fontsize=10
    )
    return fig


def plot_frequency_response(
    rows: list[dict], response: str, path: Path, *, amplitude: float | None = None, valve: str | None = None
) -> None:
    """Seed 001 Fig. 7: amplitude of ``response`` at the input frequency, one line per oil;
    ``amplitude`` (V) and ``valve``: the sine input, stated in the title."""
    _save(frequency_response_figure(rows, response, amplitude, valve), path)


def spectrum_figure(freq: np.ndarray, amp: np.ndarray, f_input: float, response: str, case: str = ""):
    """The figure of spectrum.png (not saved): the amplitude spectrum of one sine run."""
    fig = _figure((8, 4))
    ax = fig.subplots()
    sel = freq <= max(4 * f_input, 20.0)
    ax.plot(freq[sel], amp[sel] / 1e5)
    ax.axvline(f_input, color="r", lw=0.8, ls="--", label=f"input {f_input:g} Hz")
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel(f"amplitude of {response} [bar]")
    ax.set_title(
        f"spectrum of {response}{', ' + case if case else ''}, second half of the run (cf. seed 001 Fig. 5)",
        fontsize=10,
    )
    ax.grid(True, alpha=0.3)
    ax.legend()
    return fig


def plot_spectrum(freq: np.ndarray, amp: np.ndarray, f_input: float, response: str, path: Path, case: str = "") -> None:
    """Seed 001 Fig. 5: the amplitude spectrum of one sine run (second half of the run)."""
    _save(spectrum_figure(freq, amp, f_input, response, case), path)
