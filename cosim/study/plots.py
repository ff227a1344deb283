"""The plots of a parameter study (``cosim study``): one PNG per response.

* one factor: the response against the factor (a categorical factor — preset, scheme — as
  categories on the axis);
* two factors: a heat map on their grid (also a partly run grid), or, for a scattered sample,
  a scatter of the two factors coloured by the response;
* more: a main-effects chart, the mean of the response per level (or per bin of a sampled
  factor) of each factor, one panel per factor.

Only ``done`` cases with a finite response enter lines, cells and means. A ``diverged``
case (its responses come from the rows before it stopped) is drawn as a red cross where it
lies, a ``failed`` one is left out; every figure states how many of each there were.
SI inside; pressures (Pa) shown in bar."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from cosim.output.plots import _figure, _save
from cosim.study.responses import response_unit

# units of the factors cosim.study.engine knows by name (an FMU parameter's comes from its variable table)
SPECIAL_UNITS = {"amplitude": "V", "frequency": "Hz", "macro_step": "s", "preset": None, "scheme": None}
# display: SI unit → (shown unit, factor)
DISPLAY = {"Pa": ("bar", 1e-5)}
HEAT_MAP_TEXT_GRID = (12, 20)  # values written in the cells up to this many columns × rows (else they overflow)
MAX_LEVELS = 8  # a numeric factor with more distinct values is binned in a main-effects chart
BINS = 5


def _name(response) -> str:
    return response["name"] if isinstance(response, dict) else str(response)


def _finite(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _categorical(rows, factor) -> bool:
    return any(isinstance(r.get(factor), str) and r.get(factor) != "" for r in rows)


def _natural(text: str):
    """Sort key reading the numbers in a name as numbers (oil-3.45 before oil-4.4 before oil-10)."""
    import re

    return [
        (0, float(p), "") if re.fullmatch(r"\d+(?:\.\d+)?", p) else (1, 0.0, p)
        for p in re.split(r"(\d+(?:\.\d+)?)", text)
        if p
    ]


def _levels(rows, factor) -> list:
    """The factor's distinct values, sorted (names naturally: the table is in finishing order)."""
    values = [r.get(factor) for r in rows if r.get(factor) not in (None, "")]
    if _categorical(rows, factor):
        return sorted({str(v) for v in values}, key=_natural)
    return sorted({float(v) for v in values if _finite(v)})


def _is_grid(rows, factors) -> bool:
    """Two factors on a grid (every value of one met with several of the other), not a scattered sample."""
    a, b = factors
    if _categorical(rows, a) or _categorical(rows, b):
        return True
    pairs = {(r.get(a), r.get(b)) for r in rows}
    na, nb = len(_levels(rows, a)), len(_levels(rows, b))
    return na >= 1 and nb >= 1 and na * nb <= 2 * max(1, len(pairs))


def choose_kind(rows, factors) -> str:
    """'line' (one numeric factor), 'categories' (one categorical factor), 'heatmap', 'scatter'
    (two factors, on a grid or sampled) or 'main-effects' (more, or no factor: 'none')."""
    if not factors:
        return "none"
    if len(factors) == 1:
        return "categories" if _categorical(rows, factors[0]) else "line"
    if len(factors) == 2:
        return "heatmap" if _is_grid(rows, factors) else "scatter"
    return "main-effects"


# --------------------------------------------------------------------------- units
def _signal_units(model) -> dict:
    """Units of the machine's FMU variables and recorded mechanics columns (best effort: {})."""
    units: dict = {}
    try:
        from cosim.api import load_machine
        from fmu_build.build import find_table

        mech, binding, _ = load_machine(model)
        try:
            table = find_table(binding.fmu_model())
            units.update({v.name: v.unit for v in table.variables if getattr(v, "unit", None)})
        except Exception:  # noqa: BLE001 — no table: the mechanics' units still help
            pass
        for j in mech.joints:
            if j.name in mech.coordinate_names:
                lin = j.type != "revolute"
                units[j.name] = "m" if lin else "rad"
                units[f"{j.name}.rate"] = "m/s" if lin else "rad/s"
        for a in binding.actuators:
            name = getattr(a, "actuator", None)
            if name:
                units.update({f"{name}.stroke": "m", f"{name}.strokeRate": "m/s", f"{name}.force": "N"})
    except Exception:  # noqa: BLE001 — units are a label; the plot is drawn without them
        pass
    return units


def _response_tables(folder, responses) -> dict:
    """{response name: its table (signal, kind, ...)} from the arguments and the folder's study.json."""
    tables = {_name(r): r for r in responses if isinstance(r, dict)}
    meta = Path(folder) / "study.json" if folder is not None else None
    if meta is not None and meta.is_file():
        try:
            for r in json.loads(meta.read_text()).get("responses", []):
                if isinstance(r, dict) and r.get("name"):
                    tables.setdefault(r["name"], r)
        except (OSError, ValueError, AttributeError):
            pass
    return tables


def study_units(folder, factors, responses) -> dict:
    """SI unit per factor and response name, from the study folder's study.json (the model and
    each response's signal) and the machine's variable table; a name left out has no known unit."""
    units = {f: SPECIAL_UNITS[f] for f in factors if f in SPECIAL_UNITS}
    signals = {_name(r): r.get("signal") for r in responses if isinstance(r, dict)}
    kinds = {_name(r): r.get("kind") for r in responses if isinstance(r, dict)}
    model = None
    meta = Path(folder) / "study.json" if folder is not None else None
    if meta is not None and meta.is_file():
        try:
            fixed = json.loads(meta.read_text())
            model = fixed.get("model")
            for r in fixed.get("responses", []):
                signals.setdefault(r.get("name"), r.get("signal"))
                kinds.setdefault(r.get("name"), r.get("kind"))
        except (OSError, ValueError, AttributeError):
            pass
    wanted = [f for f in factors if f not in units] + [s for s in signals.values() if s]
    if wanted:
        table = _signal_units(model)
        for f in factors:
            if f not in units and f in table:
                units[f] = table[f]
        for name, sig in signals.items():
            # an energy is in J, a time in s, a ratio in 1, whatever the signal's unit
            unit = response_unit(kinds.get(name) or "", table.get(sig))
            if unit is not None:
                units[name] = unit
    return units


def _scale(unit):
    """(shown unit, factor to multiply SI values by)."""
    if unit in DISPLAY:
        return DISPLAY[unit]
    return unit, 1.0


def _label(name, unit, categorical=False) -> str:
    if categorical:
        return f"{name} (category)"
    shown, _ = _scale(unit)
    return f"{name} [{shown}]" if shown else f"{name} [unit not known]"


# --------------------------------------------------------------------------- drawing
def _split(rows, response):
    """(done rows with a finite response, diverged rows, failed rows, done rows with no value)."""
    done, diverged, failed, empty = [], [], [], []
    for r in rows:
        status = r.get("status")
        if status == "failed":
            failed.append(r)
        elif status == "diverged":
            diverged.append(r)
        elif _finite(r.get(response)):
            done.append(r)
        else:
            empty.append(r)
    return done, diverged, failed, empty


def _note(n_rows, diverged, failed, empty) -> str:
    parts = [f"{n_rows} cases"]
    if diverged:
        parts.append(f"{len(diverged)} diverged (red ×, not in lines, cells or means)")
    if failed:
        parts.append(f"{len(failed)} failed (left out)")
    if empty:
        parts.append(f"{len(empty)} without a value (left out)")
    return "; ".join(parts)


def _xy(rows, factor, levels, categorical, k=1.0):
    xs = [levels.index(str(r[factor])) if categorical else k * float(r[factor]) for r in rows]
    return np.asarray(xs, dtype=float)


def _one_factor(fig, rows, factor, response, units, kind):
    ax = fig.subplots()
    cat = kind == "categories"
    _, k = _scale(units.get(response))
    _, kx = _scale(units.get(factor))
    levels = _levels(rows, factor)
    done, diverged, failed, empty = _split(rows, response)
    usable = [r for r in done if r.get(factor) not in (None, "")]
    if usable:
        x = _xy(usable, factor, levels, cat, kx)
        y = k * np.array([r[response] for r in usable])
        order = np.argsort(x, kind="stable")
        ax.plot(x[order], y[order], ("o" if cat else "o-"), ms=6, lw=1.2, color="C0", label="done")
    placed = [r for r in diverged if (str(r.get(factor)) in levels if cat else _finite(r.get(factor)))]
    _mark_diverged(ax, placed, lambda rs: _xy(rs, factor, levels, cat, kx), response, k)
    if cat:
        ax.set_xticks(range(len(levels)), levels, rotation=20 if len(levels) > 3 else 0)
        ax.set_xlim(-0.5, len(levels) - 0.5)
    elif levels and levels[0] > 0 and levels[-1] / levels[0] >= 20:
        ax.set_xscale("log")
    ax.set_xlabel(_label(factor, units.get(factor), cat))
    ax.set_ylabel(_label(response, units.get(response)))
    ax.grid(True, alpha=0.3)
    if diverged:
        ax.legend(fontsize=8, loc="best")
    return _note(len(rows), diverged, failed, empty), f"{response} vs {factor}"


def _mark_diverged(ax, diverged, xs_of, response, k):
    """Diverged cases as red crosses: at their (partial-run) value, or on the top edge when they have none."""
    if not diverged:
        return
    x = xs_of(diverged)
    vals = np.array([r[response] if _finite(r.get(response)) else np.nan for r in diverged], dtype=float) * k
    has = np.isfinite(vals)
    if has.any():
        ax.plot(x[has], vals[has], "x", color="red", ms=9, mew=2, ls="none", label="diverged (value up to the stop)")
    if (~has).any():
        ax.plot(
            x[~has],
            np.ones(int((~has).sum())),
            "x",
            color="red",
            ms=9,
            mew=2,
            ls="none",
            transform=ax.get_xaxis_transform(),
            clip_on=False,
            label="diverged (no value)",
        )


def _heatmap(fig, rows, factors, response, units):
    a, b = factors
    ax = fig.subplots()
    la, lb = _levels(rows, a), _levels(rows, b)
    ca, cb = _categorical(rows, a), _categorical(rows, b)
    _, k = _scale(units.get(response))
    done, diverged, failed, empty = _split(rows, response)

    def cell(r):
        """(row, column) of a case on the grid; None for a factor value that is missing."""
        try:
            i = lb.index(str(r[b])) if cb else lb.index(float(r[b]))
            j = la.index(str(r[a])) if ca else la.index(float(r[a]))
        except (KeyError, ValueError, TypeError):
            return None
        return i, j

    grid = np.full((len(lb), len(la)), np.nan)
    count = np.zeros_like(grid)
    for r in done:
        if cell(r) is None:
            continue
        i, j = cell(r)
        grid[i, j] = (0 if count[i, j] == 0 else grid[i, j]) + k * r[response]
        count[i, j] += 1
    grid = np.where(count > 0, grid / np.maximum(count, 1), np.nan)
    from matplotlib import colormaps

    cmap = colormaps["viridis"].with_extremes(bad="0.85")
    mesh = ax.imshow(
        np.ma.masked_invalid(grid),
        origin="lower",
        aspect="auto",
        cmap=cmap,
        extent=(-0.5, len(la) - 0.5, -0.5, len(lb) - 0.5),
        interpolation="nearest",
    )
    bar = fig.colorbar(mesh, ax=ax)
    bar.set_label(_label(response, units.get(response)) + (" (mean of repeats)" if (count > 1).any() else ""))
    if len(la) <= HEAT_MAP_TEXT_GRID[0] and len(lb) <= HEAT_MAP_TEXT_GRID[1] and np.isfinite(grid).any():
        lo, hi = np.nanmin(grid), np.nanmax(grid)
        for i in range(grid.shape[0]):
            for j in range(grid.shape[1]):
                if math.isfinite(grid[i, j]):
                    light = hi > lo and (grid[i, j] - lo) / (hi - lo) < 0.6
                    ax.text(
                        j,
                        i,
                        f"{grid[i, j]:.4g}",
                        ha="center",
                        va="center",
                        fontsize=8,
                        color="white" if light else "black",
                    )
    for rs, text, style in (
        (diverged, "diverged", dict(color="red", fontweight="bold")),
        (failed, "failed", dict(color="0.3")),
    ):
        for r in rs:
            if cell(r) is not None:
                i, j = cell(r)
                ax.text(j, i, text, ha="center", va="center", fontsize=8, **style)

    def ticks(levels, cat, factor):
        k = _scale(units.get(factor))[1]
        return [str(v) if cat else f"{k * v:.4g}" for v in levels]

    ax.set_xticks(range(len(la)), ticks(la, ca, a), rotation=30 if len(la) > 6 or ca else 0, fontsize=9)
    ax.set_yticks(range(len(lb)), ticks(lb, cb, b), fontsize=9)
    ax.set_xlabel(_label(a, units.get(a), ca))
    ax.set_ylabel(_label(b, units.get(b), cb))
    note = _note(len(rows), diverged, failed, empty).replace("red ×, not in lines, cells or means", "marked")
    if np.isnan(grid).any():
        note += "; grey: no value"
    return note, f"{response} over {a} × {b}"


def _scatter(fig, rows, factors, response, units):
    a, b = factors
    ax = fig.subplots()
    _, k = _scale(units.get(response))
    ka, kb = _scale(units.get(a))[1], _scale(units.get(b))[1]
    done, diverged, failed, empty = _split(rows, response)
    done, diverged = ([r for r in rs if _finite(r.get(a)) and _finite(r.get(b))] for rs in (done, diverged))
    if done:
        sc = ax.scatter(
            [ka * r[a] for r in done],
            [kb * r[b] for r in done],
            c=[k * r[response] for r in done],
            cmap="viridis",
            s=36,
            edgecolors="0.2",
            linewidths=0.4,
        )
        fig.colorbar(sc, ax=ax).set_label(_label(response, units.get(response)))
    if diverged:
        ax.plot(
            [ka * r[a] for r in diverged],
            [kb * r[b] for r in diverged],
            "x",
            color="red",
            ms=9,
            mew=2,
            ls="none",
            label="diverged",
        )
        ax.legend(fontsize=8, loc="best")
    ax.set_xlabel(_label(a, units.get(a)))
    ax.set_ylabel(_label(b, units.get(b)))
    ax.grid(True, alpha=0.3)
    return _note(len(rows), diverged, failed, empty).replace(
        ", not in lines, cells or means", ""
    ), f"{response} over the sampled {a} × {b}"


def _groups(rows, factor, k=1.0, every=None):
    """(tick labels, positions, groups of rows) per level of a factor, or per equal-count bin of
    a numeric factor with many distinct values (a sample). ``every``: all the study's rows, whose
    levels are shown even where ``rows`` (the done ones) have none."""
    every = rows if every is None else every
    levels = _levels(every, factor)
    if _categorical(every, factor):
        return levels, list(range(len(levels))), [[r for r in rows if str(r.get(factor)) == v] for v in levels], True
    vals = [r for r in rows if _finite(r.get(factor))]
    if len(levels) <= MAX_LEVELS:
        groups = [[r for r in vals if float(r[factor]) == v] for v in levels]
        return [f"{k * v:.4g}" for v in levels], [k * v for v in levels], groups, False
    if not vals:
        return [], [], [], False
    edges = np.quantile([float(r[factor]) for r in vals], np.linspace(0, 1, BINS + 1))
    groups, centres = [], []
    for i in range(BINS):
        lo, hi = edges[i], edges[i + 1]
        g = [r for r in vals if lo <= float(r[factor]) <= hi and (i == BINS - 1 or float(r[factor]) < hi)]
        groups.append(g)
        centres.append(float(np.mean([float(r[factor]) for r in g])) if g else 0.5 * (lo + hi))
    return [f"{k * c:.4g}" for c in centres], [k * c for c in centres], groups, False


def _main_effects(fig, rows, factors, response, units):
    from matplotlib.ticker import MaxNLocator

    n = len(factors)
    ncols = min(n, 3)
    nrows = math.ceil(n / ncols)
    axes = np.atleast_1d(fig.subplots(nrows, ncols, sharey=True, squeeze=False)).ravel()
    _, k = _scale(units.get(response))
    done, diverged, failed, empty = _split(rows, response)
    overall = k * float(np.mean([r[response] for r in done])) if done else math.nan
    for ax, factor in zip(axes, factors):
        labels, pos, groups, cat = _groups(done, factor, _scale(units.get(factor))[1], every=rows)
        means = [k * float(np.mean([r[response] for r in g])) if g else math.nan for g in groups]
        ax.plot(pos, means, "o-", ms=6, color="C0")
        if math.isfinite(overall):
            ax.axhline(overall, color="0.5", lw=0.8, ls="--", label="mean of all done cases")
        if cat:
            ax.set_xticks(pos, labels, rotation=20, fontsize=8)
            ax.set_xlim(-0.5, len(pos) - 0.5)
        else:
            ax.xaxis.set_major_locator(MaxNLocator(5))
        ax.set_xlabel(_label(factor, units.get(factor), cat))
        ax.grid(True, alpha=0.3)
    for ax in axes[n:]:
        ax.set_visible(False)
    for ax in axes[::ncols]:
        ax.set_ylabel("mean " + _label(response, units.get(response)), fontsize=9)
    if math.isfinite(overall):
        axes[0].legend(fontsize=7, loc="best")
    note = _note(len(rows), diverged, failed, empty).replace("red ×, not in lines, cells or means", "not in the means")
    binned = [f for f in factors if not _categorical(rows, f) and len(_levels(rows, f)) > MAX_LEVELS]
    how = f"; {', '.join(binned)} in {BINS} equal-count bins" if binned else ""
    return note, f"main effects on {response} (mean per level of each factor{how})"


def study_figure(rows, factors, response, units=None, kind=None, study=None, what=None):
    """The figure of one response (not saved): the kind from ``choose_kind`` unless given;
    ``study``: the study's name and ``what``: the response's meaning ("max of lift.pA"), in the title."""
    units = units or {}
    name = _name(response)
    kind = kind or choose_kind(rows, factors)
    n = len(factors)
    size = {"main-effects": (4.2 * min(n, 3), 3.6 * math.ceil(n / 3) + 0.9)}.get(kind, (8, 5))
    fig = _figure(size)
    if kind in ("line", "categories"):
        note, shown = _one_factor(fig, rows, factors[0], name, units, kind)
    elif kind == "heatmap":
        note, shown = _heatmap(fig, rows, factors, name, units)
    elif kind == "scatter":
        note, shown = _scatter(fig, rows, factors, name, units)
    elif kind == "main-effects":
        note, shown = _main_effects(fig, rows, factors, name, units)
    else:
        raise ValueError(f"study plot kind {kind!r} unknown")
    head = f"study {study}: {shown}" if study else f"study: {shown}"
    fig.suptitle(head + (f"  ({what})" if what else "") + f"\n{note}", fontsize=10)
    fig.study_kind = kind
    return fig


def plot_study(rows, factors, responses, folder, *, units=None) -> dict[str, Path]:
    """``study_<response>.png`` in ``folder`` for each response; {response name: path}.
    ``rows`` as cosim.study.engine.read_table gives them; ``responses`` names (or the study's
    response tables); ``units``: SI unit per factor/response name, else found from the
    folder's study.json and the machine. A study without factors or rows draws nothing."""
    folder = Path(folder)
    factors = list(factors)
    rows = list(rows)
    if not factors or not rows:
        return {}
    found = study_units(folder, factors, responses)
    found.update(units or {})
    tables = _response_tables(folder, responses)
    files = {}
    for response in responses:
        name = _name(response)
        t = tables.get(name, {})
        what = f"{t['kind']} of {t['signal']}" if t.get("kind") and t.get("signal") else None
        fig = study_figure(rows, factors, name, found, study=folder.name or None, what=what)
        safe = "".join(c if c.isalnum() or c in "._-" else "_" for c in name)
        path = folder / f"study_{safe}.png"
        _save(fig, path)
        files[name] = path
    return files
