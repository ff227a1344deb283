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
    first = np.flatnonzero(np.r_[True, col[1:] != col[:-1]])        # each bucket's first sample
    last = np.r_[first[1:] - 1, n - 1]
    bucket = np.repeat(np.arange(first.size), np.diff(np.r_[first, n]))
    bad = ~np.isfinite(y)
    keep = [first, last]
    for pick, fill in ((np.minimum, math.inf), (np.maximum, -math.inf)):
        v = np.where(bad, fill, y) if bad.any() else y
        hit = np.flatnonzero(v == pick.reduceat(v, first)[bucket])   # an all-gap bucket hits its first sample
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
    cost a plot worker pays before the run hands it the data (cosim/plot_worker.py)."""
    fig = _figure((1, 1))
    ax = fig.subplots()
    ax.set_xlabel("t [s]")
    fig.canvas.draw()


def _save(fig, path: Path) -> None:
    fig.tight_layout()
    # tight_layout leaves a placeholder layout engine, which makes savefig draw the whole
    # figure once more before the real draw; the layout is done, so drop the engine
    fig.set_layout_engine(None)
    fig.savefig(path, dpi=DPI, pil_kwargs=dict(PNG_OPTIONS))


def _columns(fig) -> int:
    """Pixel columns of the figure: buckets for ``decimate`` (an axes is narrower)."""
    return int(math.ceil(fig.get_figwidth() * DPI))


def plot_run(result, model, binding, folder: Path) -> dict[str, Path]:
    """time_series.png (pressures, strokes, joint angles vs time) and machine.png (the machine
    drawn at a few instants from its body poses)."""
    folder = Path(folder)
    t = result.time
    fig = _figure((8, 9))
    axes = fig.subplots(3, 1, sharex=True)
    cols = _columns(fig)

    def line(ax, y, label):
        ax.plot(*decimate(t, y, cols), label=label)

    pressures = [p for a in binding.actuators for p in a.pressures if p in result.columns]
    for name in pressures:
        line(axes[0], result[name] / 1e5, name)
    axes[0].set_ylabel("pressure [bar abs]")
    for a in binding.actuators:
        line(axes[1], 1e3 * result[f"{a.actuator}.stroke"], f"{a.actuator} stroke")
    axes[1].set_ylabel("stroke [mm]")
    for name in model.coordinate_names:
        joint = next(j for j in model.joints if j.name == name)
        y = result[name]
        if joint.type == "revolute":
            line(axes[2], np.degrees(y), f"{name} [deg]")
        else:
            line(axes[2], 1e3 * y, f"{name} [mm]")
    axes[2].set_ylabel("joint coordinate [deg | mm]")
    axes[2].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    fig.suptitle(f"{model.name}: {result.summary.get('input', '')}", fontsize=10)
    files = {"time_series": folder / "time_series.png"}
    _save(fig, files["time_series"])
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


def draw_machine(model, snapshots, path: Path) -> None:
    """Each body as the hull of its markers and joint points, each actuator as a thick line,
    at each snapshot (t, markers, body poses); later instants drawn darker."""
    from matplotlib import colormaps

    viridis = colormaps["viridis"]
    ia, ib = _plane_axes(model)
    labels = "xyz"
    fig = _figure((8, 6))
    ax = fig.subplots()
    n = len(snapshots)
    for k, (t, markers, poses) in enumerate(snapshots):
        shade = 0.25 + 0.75 * (k + 1) / n
        color = viridis(k / max(1, n - 1))
        for body in model.bodies:
            rot, pos = poses[body.name]
            ref = [m.point for m in model.markers if m.body == body.name]
            ref += [j.point for j in model.joints if j.child == body.name or j.parent == body.name]
            pts = np.array([rot @ p + pos for p in ref])[:, [ia, ib]]
            hull = _hull(pts)
            closed = np.vstack([hull, hull[:1]]) if len(hull) > 2 else hull
            ax.fill(closed[:, 0], closed[:, 1], color=color, alpha=0.15 * shade)
            ax.plot(closed[:, 0], closed[:, 1], color=color, lw=1.5, alpha=shade)
        for act in model.actuators:
            p, q = markers[act.from_marker], markers[act.to_marker]
            ax.plot([p[ia], q[ia]], [p[ib], q[ib]], color=color, lw=4, alpha=shade, solid_capstyle="round")
        ax.plot([], [], color=color, lw=2, label=f"t = {t:.3g} s")
    ax.set_aspect("equal")
    ax.set_xlabel(f"{labels[ia]} [m]")
    ax.set_ylabel(f"{labels[ib]} [m]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"{model.name}: bodies (outlines) and actuators (thick) at {n} instants", fontsize=10)
    _save(fig, path)


def plot_step_traces(cases: list[dict], response: str, path: Path, t_step: float | None = None) -> None:
    """Seed 001 Fig. 6: the step response of ``response`` for each oil."""
    fig = _figure((8, 4.5))
    ax = fig.subplots()
    cols = _columns(fig)
    for c in cases:
        ax.plot(*decimate(c["time"], np.asarray(c["response"], dtype=float) / 1e5, cols), label=c["label"])
    if t_step is not None:
        ax.axvline(t_step, color="0.6", lw=0.8, ls="--")
    ax.set_xlabel("time [s]")
    ax.set_ylabel(f"{response} [bar abs]")
    ax.grid(True, alpha=0.3)
    ax.legend()
    ax.set_title(f"{response} under the step input (cf. seed 001 Fig. 6)", fontsize=10)
    _save(fig, path)


def plot_frequency_response(rows: list[dict], response: str, path: Path) -> None:
    """Seed 001 Fig. 7: amplitude of ``response`` at the input frequency, one line per oil."""
    fig = _figure((8, 4.5))
    ax = fig.subplots()
    labels = sorted({r["label"] for r in rows}, key=lambda s: [r["label"] for r in rows].index(s))
    for label in labels:
        sel = sorted((r for r in rows if r["label"] == label and math.isfinite(r["amplitude"])),
                     key=lambda r: r["frequency"])
        ax.plot([r["frequency"] for r in sel], [r["amplitude"] / 1e5 for r in sel], "o-", label=label)
    ax.set_xlabel("input frequency [Hz]")
    ax.set_ylabel(f"amplitude of {response} at the input frequency [bar]")
    ax.grid(True, alpha=0.3)
    ax.legend()
    ax.set_title("pressure amplitude vs input frequency (cf. seed 001 Fig. 7)", fontsize=10)
    _save(fig, path)


def plot_spectrum(freq: np.ndarray, amp: np.ndarray, f_input: float, response: str, path: Path,
                  case: str = "") -> None:
    """Seed 001 Fig. 5: the amplitude spectrum of one sine run (second half of the run)."""
    fig = _figure((8, 4))
    ax = fig.subplots()
    sel = freq <= max(4 * f_input, 20.0)
    ax.plot(freq[sel], amp[sel] / 1e5)
    ax.axvline(f_input, color="r", lw=0.8, ls="--", label=f"input {f_input:g} Hz")
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel(f"amplitude of {response} [bar]")
    ax.set_title(f"spectrum of {response}{', ' + case if case else ''}, second half of the run (cf. seed 001 Fig. 5)",
                 fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend()
    _save(fig, path)
