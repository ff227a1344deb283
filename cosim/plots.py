"""PNG plots of runs and studies (matplotlib, Agg backend: no display needed).
SI inside; pressures shown in bar, strokes in mm, angles in degrees."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np


def _pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def plot_run(result, model, binding, folder: Path) -> dict[str, Path]:
    """time_series.png (pressures, strokes, joint angles vs time) and machine.png (the machine
    drawn at a few instants from its body poses)."""
    plt = _pyplot()
    folder = Path(folder)
    t = result.time
    fig, axes = plt.subplots(3, 1, figsize=(8, 9), sharex=True)
    pressures = [p for a in binding.actuators for p in a.pressures if p in result.columns]
    for name in pressures:
        axes[0].plot(t, result[name] / 1e5, label=name)
    axes[0].set_ylabel("pressure [bar abs]")
    for a in binding.actuators:
        axes[1].plot(t, 1e3 * result[f"{a.actuator}.stroke"], label=f"{a.actuator} stroke")
    axes[1].set_ylabel("stroke [mm]")
    for name in model.coordinate_names:
        joint = next(j for j in model.joints if j.name == name)
        y = result[name]
        if joint.type == "revolute":
            axes[2].plot(t, np.degrees(y), label=f"{name} [deg]")
        else:
            axes[2].plot(t, 1e3 * y, label=f"{name} [mm]")
    axes[2].set_ylabel("joint coordinate [deg | mm]")
    axes[2].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    fig.suptitle(f"{model.name}: {result.summary.get('input', '')}", fontsize=10)
    fig.tight_layout()
    files = {"time_series": folder / "time_series.png"}
    fig.savefig(files["time_series"], dpi=110)
    plt.close(fig)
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
    if len(points) < 3:
        return points
    try:
        from scipy.spatial import ConvexHull
        return points[ConvexHull(points).vertices]
    except Exception:  # collinear points: draw them as a line
        order = np.argsort(points[:, 0] + 1e-3 * points[:, 1])
        return points[order]


def draw_machine(model, snapshots, path: Path) -> None:
    """Each body as the hull of its markers and joint points, each actuator as a thick line,
    at each snapshot (t, markers, body poses); later instants drawn darker."""
    plt = _pyplot()
    ia, ib = _plane_axes(model)
    labels = "xyz"
    fig, ax = plt.subplots(figsize=(8, 6))
    n = len(snapshots)
    for k, (t, markers, poses) in enumerate(snapshots):
        shade = 0.25 + 0.75 * (k + 1) / n
        color = plt.cm.viridis(k / max(1, n - 1))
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
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_step_traces(cases: list[dict], response: str, path: Path, t_step: float | None = None) -> None:
    """Seed 001 Fig. 6: the step response of ``response`` for each oil."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for c in cases:
        ax.plot(c["time"], np.asarray(c["response"]) / 1e5, label=c["label"])
    if t_step is not None:
        ax.axvline(t_step, color="0.6", lw=0.8, ls="--")
    ax.set_xlabel("time [s]")
    ax.set_ylabel(f"{response} [bar abs]")
    ax.grid(True, alpha=0.3)
    ax.legend()
    ax.set_title(f"{response} under the step input (cf. seed 001 Fig. 6)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_frequency_response(rows: list[dict], response: str, path: Path) -> None:
    """Seed 001 Fig. 7: amplitude of ``response`` at the input frequency, one line per oil."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 4.5))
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
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_spectrum(freq: np.ndarray, amp: np.ndarray, f_input: float, response: str, path: Path,
                  case: str = "") -> None:
    """Seed 001 Fig. 5: the amplitude spectrum of one sine run (second half of the run)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 4))
    sel = freq <= max(4 * f_input, 20.0)
    ax.plot(freq[sel], amp[sel] / 1e5)
    ax.axvline(f_input, color="r", lw=0.8, ls="--", label=f"input {f_input:g} Hz")
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel(f"amplitude of {response} [bar]")
    ax.set_title(f"spectrum of {response}{', ' + case if case else ''}, second half of the run (cf. seed 001 Fig. 5)",
                 fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
