"""Coupling studies (seed 000): co-simulation vs monolithic, and the small volume.

* ``compare_coupling``: the crane under the binding's step input, co-simulated with
  each scheme and simulated monolithically with RK4 and the trapezoidal rule, for a
  list of steps; max pressure error and max boom-angle error against the monolithic
  reference (solve_ivp), whether the run stayed stable, wall time.
* ``small_volume_study``: the supply-node volume ``supply.V`` from 1e-5 to 1e-8 m³,
  lumped ODE (``supply.method`` = 0) vs singular perturbation (= 1); the largest stable
  fixed RK4 step found by bisection, the pressure error at that step, the wall time.

Small-volume study set-up (a decision, written down here where it lives):
the HYDRAULICS ALONE with PRESCRIBED MOTION are integrated, not the monolithic
crane. The strokes and stroke rates of both cylinders and the valve commands are
taken once from the monolithic reference run of the crane (default circuit, valve
step at ``step_time``) and prescribed as inputs, linearly interpolated. Why: (1) the
stiffness under study, β/V·∂ΣQ/∂p of the supply node, is a property of the
hydraulics; the mechanics only set the operating point, which the prescribed motion
reproduces; (2) with V = 1e-8 m³ the lumped node needs RK4 steps of ~1e-8 s, so a
0.1 s window is ~10⁷ steps — affordable in compiled code (cosim/stepping/prescribed_rk4.c, an
integrator over the binding's model_derivatives; no hydraulic equation in it), not in
a Python loop over the coupled system; (3) every case then sees the same motion,
so the cases differ only in the supply node.

"Stable" at step h (precise definition): the fixed-step RK4 run over the whole
window (a) keeps every state finite, (b) keeps every pressure state within
[0, relief pressure + the binding's pressure margin] Pa absolute, and (c) stays
within ``divergence_bound`` (default 10 %) of the pump pressure of the reference
solution at every recorded point. (c) matters: past its RK4 limit the lumped node
does not blow up but limit-cycles inside the pressure range, bounded and wrong by up
to the whole pump pressure; the largest step moves by ~2× between bounds of 1 %, 10 %
and 100 % (docs/tutorial_monolithic.md has the study's figures). The
reference of each case is solve_ivp (Radau, rtol 1e-10) on the same hydraulics with
the same prescribed inputs and the same supply-node method. The seed's claim is then
checked as: h_SP / h_lumped ≥ 10 with the SP run's max pressure error < 1 % of pump.p.
"""

from __future__ import annotations

import ctypes
import math
import sys
import time
from pathlib import Path

import numpy as np

from cosim.errors import CosimError
from cosim.output.results import OutputFolder
from cosim.study.presets import StudyResult, run_cases, write_tables

COMPARE_STEPS = (1e-4, 2e-4, 5e-4, 1e-3, 2e-3, 5e-3)
COMPARE_SCHEMES = (
    "jacobi/hold",
    "jacobi/extrapolate",
    "gauss-seidel/hold",
    "gauss-seidel/extrapolate",
    "gauss-seidel/extrapolate+1",
)
SMALL_VOLUMES = (1e-5, 1e-6, 1e-7, 1e-8)
VOLUME_METHODS = {0: "lumped", 1: "singular perturbation"}


# --------------------------------------------------------------------------- compare-coupling
def _errors_against(result, reference, pressures, angles, ref_step):
    """(max pressure error Pa, max angle error rad) at the run's rows, the reference
    sampled on its grid of spacing ref_step (the runs' steps are multiples of it)."""
    t = result.time
    if t.size == 0:
        return math.nan, math.nan
    idx = np.rint((t - reference.time[0]) / ref_step).astype(int)
    ok = (idx >= 0) & (idx < reference.time.size)
    idx, rows = idx[ok], np.nonzero(ok)[0]
    if np.max(np.abs(reference.time[idx] - t[rows])) > 1e-9:
        raise CosimError(
            "compare-coupling: a run's output times are not on the reference grid "
            "(steps must be multiples of the smallest step)"
        )
    ep = max(float(np.max(np.abs(result[p][rows] - reference[p][idx]))) for p in pressures)
    ea = max(float(np.max(np.abs(result[a][rows] - reference[a][idx]))) for a in angles)
    return ep, ea


def _compare_case(case: dict) -> dict:
    from cosim.api import run_cosim
    from cosim.stepping.monolithic import run_monolithic

    kind, h = case["kind"], case["step"]
    common = dict(inputs=case["inputs"], duration=case["duration"], plots=False, progress=False)
    t0 = time.perf_counter()
    try:
        if kind == "cosim":
            r = run_cosim(case["model"], fmu=case["fmu"], macro_step=h, scheme=case["scheme"], **common)
        else:
            r = run_monolithic(
                case["model"], method=case["method"], step=h, record_every=case.get("record_every", 1), **common
            )
        error = r.summary.get("stopped")
    except CosimError as e:
        r, error = None, str(e)
    wall = time.perf_counter() - t0
    row = {
        "label": case["label"],
        "kind": kind,
        "scheme": case.get("scheme") or case.get("method"),
        "step_s": h,
        "wall_time_s": wall,
        "stopped": error,
    }
    if r is not None:
        row["columns"] = r.columns
        row["data"] = r.data
        row["solver_wall_time_s"] = r.summary.get("wall_time_s")
    return row


def compare_coupling(
    model=None,
    *,
    steps=COMPARE_STEPS,
    schemes=COMPARE_SCHEMES,
    duration: float = 2.0,
    inputs=None,
    fmu=None,
    jobs: int | None = None,
    output_dir=None,
    progress: bool | None = None,
    rtol: float = 1e-9,
) -> StudyResult:
    """Co-simulation (each scheme) vs monolithic RK4 vs monolithic trapezoidal vs the
    monolithic reference (solve_ivp Radau at ``rtol``) for each macro/fixed step.
    Rows: max pressure error [Pa] over the binding's pressures, max joint-angle error
    [rad] over the model's coordinates, stable (the run finished and stayed inside the
    binding's limits), wall time [s]. The default input is the binding's valve step; with
    a 2 s run the step sits at 1 s, so the compared second holds the whole response."""
    from cosim.api import as_commands, load_machine, resolve_fmu
    from cosim.stepping.monolithic import run_monolithic

    steps = _compare_steps(steps, duration)
    base = steps[0]
    model_obj, binding, model_file = load_machine(model)
    commands = as_commands(inputs, binding)
    folder = OutputFolder.checked(output_dir, log=lambda m: print(m, file=sys.stderr))  # before any work
    fmu_path = str(resolve_fmu(binding, fmu, None, log=lambda m: print(m, file=sys.stderr)))
    pressures = [p for a in binding.actuators for p in a.pressures]
    angles = list(model_obj.coordinate_names)

    # the reference, on the grid of the smallest step (in this process, before the cases)
    t_ref = time.perf_counter()
    reference = run_monolithic(
        str(model_file),
        method="reference",
        step=base,
        duration=duration,
        inputs=commands,
        plots=False,
        progress=False,
        rtol=rtol,
    )
    t_ref = time.perf_counter() - t_ref
    if reference.error is not None:
        raise CosimError(f"compare-coupling: the reference run failed: {reference.error}")

    cases = _compare_cases(steps, schemes, str(model_file), fmu_path, commands, duration)
    raw, interrupted = run_cases(_compare_case, cases, jobs, progress, "compare-coupling ")
    rows = _compare_rows(raw, cases[: len(schemes) + 2], reference, pressures, angles, base)
    observed = _observed_orders(rows)
    table = _compare_table(
        rows,
        observed,
        commands=commands,
        duration=duration,
        rtol=rtol,
        t_ref=t_ref,
        pressures=pressures,
        angles=angles,
        interrupted=interrupted,
        n_cases=len(cases),
    )
    result = StudyResult(
        rows,
        table,
        interrupted=interrupted,
        extra={"observed_orders": {f"{k[0]} {k[1]}": v for k, v in observed.items()}, "reference_wall_time_s": t_ref},
    )
    case = f"{model_obj.name}, {commands.description}, {duration:g} s"
    _write_study(folder, result, lambda out: _write_compare(out, result, rows, case))
    return result


def _compare_steps(steps, duration: float) -> list[float]:
    """The steps sorted, checked > 0, multiples of the smallest and shorter than the run."""
    steps = sorted(float(s) for s in steps)
    if not steps or steps[0] <= 0:
        raise CosimError(f"steps {steps} must be > 0 s")
    base = steps[0]
    for s in steps:
        if abs(s / base - round(s / base)) > 1e-6:
            raise CosimError(
                f"step {s:g} s is not a multiple of the smallest step {base:g} s "
                "(the errors are read on the reference's grid)"
            )
    if not duration > steps[-1]:
        raise CosimError(f"duration {duration:g} s must exceed the largest step {steps[-1]:g} s")
    return steps


def _compare_cases(steps, schemes, model_file: str, fmu_path: str, commands, duration: float) -> list[dict]:
    """Per step: one co-simulation case per scheme, then monolithic RK4 and trapezoidal."""
    cases = []
    for h in steps:
        for sc in schemes:
            cases.append(
                dict(
                    kind="cosim",
                    scheme=sc,
                    label=f"cosim {sc} H={h:g}",
                    step=h,
                    model=model_file,
                    fmu=fmu_path,
                    inputs=commands,
                    duration=duration,
                )
            )
        for m in ("rk4", "trapezoidal"):
            cases.append(
                dict(
                    kind="monolithic",
                    method=m,
                    label=f"monolithic {m} h={h:g}",
                    step=h,
                    model=model_file,
                    inputs=commands,
                    duration=duration,
                )
            )
    return cases


def _compare_rows(raw, first_cases, reference, pressures, angles, base: float) -> list[dict]:
    """Rows without the run data, with the errors against the reference and stable; sorted by
    scheme/integrator in the order of ``first_cases`` (the cases of one step), then by step."""
    from cosim.stepping.master import RunResult

    rows = []
    for r in raw:
        row = {k: v for k, v in r.items() if k not in ("columns", "data")}
        if "data" in r and r["data"].shape[0] > 1:
            res = RunResult(r["columns"], r["data"], {})
            ep, ea = _errors_against(res, reference, pressures, angles, base)
            finished = abs(res.time[-1] - reference.time[-1]) < 1e-9
        else:
            ep, ea, finished = math.nan, math.nan, False
        row.update(
            max_pressure_error_Pa=ep,
            max_angle_error_rad=ea,
            stable=bool(finished and not r.get("stopped") and math.isfinite(ep)),
        )
        rows.append(row)
    order = {(c["kind"], c.get("scheme") or c.get("method")): i for i, c in enumerate(first_cases)}
    rows.sort(key=lambda r: (order.get((r["kind"], r["scheme"]), 99), r["step_s"]))
    return rows


def _compare_table(rows, observed, *, commands, duration, rtol, t_ref, pressures, angles, interrupted, n_cases) -> str:
    """The Markdown table of the errors per case and of the observed orders."""
    lines = [
        f"Valve input: {commands.description}; {duration:g} s; errors against the monolithic reference "
        f"(solve_ivp Radau, rtol {rtol:g}; {t_ref:.1f} s wall) over {', '.join(pressures)} and "
        f"{', '.join(angles)}",
        "",
        "| coupling | scheme / integrator | step [ms] | max pressure error [bar] | max angle error [deg] "
        "| stable | wall [s] |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        stable = "yes" if r["stable"] else "NO" + (f" ({r['stopped'][:70]}…)" if r.get("stopped") else "")
        lines.append(
            f"| {r['kind']} | {r['scheme']} | {1e3 * r['step_s']:g} | "
            f"{_fmt(r['max_pressure_error_Pa'], 1e-5)} | {_fmt(r['max_angle_error_rad'], 180 / math.pi)} | "
            f"{stable} | {r['wall_time_s']:.2f} |"
        )
    lines += [
        "",
        "Observed order: slope of log error vs log step between the two smallest stable steps whose "
        "error is above 10× the smallest monolithic-RK4 error (the reference's floor):",
        "",
        "| coupling | scheme / integrator | pressure order | angle order |",
        "|---|---|---|---|",
    ]
    for (kind, sc), (op, oa) in observed.items():
        lines.append(f"| {kind} | {sc} | {_fmt(op)} | {_fmt(oa)} |")
    if interrupted:
        lines.append(f"\n(interrupted: {len(rows)} of {n_cases} cases finished)")
    return "\n".join(lines)


def _write_compare(out: Path, result: StudyResult, rows, case: str) -> None:
    """The study's files: tables (Markdown, JSON, CSV) and the error-vs-step figure."""
    write_tables(result, out, {"rows": rows, **result.extra})
    _write_csv(
        out / "table.csv",
        rows,
        [
            "kind",
            "scheme",
            "step_s",
            "max_pressure_error_Pa",
            "max_angle_error_rad",
            "stable",
            "wall_time_s",
            "stopped",
        ],
    )
    result.files["csv"] = out / "table.csv"
    if rows:
        result.files["plot"] = _plot_compare(rows, out / "error_vs_step.png", case=case)


def _write_study(folder, result: StudyResult, write) -> None:
    """Write a finished study's files into a working folder and move it into place whole."""
    if folder is None:
        return
    with folder:
        work = folder.path
        folder.started = True
        write(work)
        final = folder.commit()
    result.files = {k: final / Path(p).relative_to(work) for k, p in result.files.items()}


def _observed_orders(rows) -> dict:
    floor_p = min(
        (
            r["max_pressure_error_Pa"]
            for r in rows
            if r["kind"] == "monolithic" and r["scheme"] == "rk4" and r["stable"]
        ),
        default=0.0,
    )
    floor_a = min(
        (r["max_angle_error_rad"] for r in rows if r["kind"] == "monolithic" and r["scheme"] == "rk4" and r["stable"]),
        default=0.0,
    )
    groups: dict = {}
    for r in rows:
        groups.setdefault((r["kind"], r["scheme"]), []).append(r)

    def slope(rs, col, floor):
        # asymptotic order: the slope between the two smallest stable steps whose error
        # is above 10x the reference's floor (larger steps may sit near a stability limit)
        pts = sorted((r["step_s"], r[col]) for r in rs if r["stable"] and r[col] > 10 * floor and r[col] > 0)
        if len(pts) < 2:
            return math.nan
        (h1, e1), (h2, e2) = pts[0], pts[1]
        return float(math.log(e2 / e1) / math.log(h2 / h1))

    return {
        key: (slope(rs, "max_pressure_error_Pa", floor_p), slope(rs, "max_angle_error_rad", floor_a))
        for key, rs in groups.items()
    }


def _fmt(x, scale=1.0) -> str:
    return "–" if x is None or not math.isfinite(x) else f"{x * scale:.3g}"


def _write_csv(path: Path, rows: list[dict], keys: list[str]) -> None:
    import csv

    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(keys)
        for r in rows:
            w.writerow([r.get(k) for k in keys])


# one (marker, line style) per scheme or integrator, so overlapping curves stay visible;
# markers hollow and shrinking along the list, so equal points show as concentric marks
COMPARE_MARKS = (
    ("o", "-"),
    ("s", "--"),
    ("D", "-."),
    ("^", ":"),
    ("v", "-"),
    ("P", "--"),
    ("X", "-."),
    ("<", ":"),
    (">", "-"),
)


def compare_figure(rows, case: str | None = None):
    """The figure of error_vs_step.png (not saved): max pressure and angle error against the
    reference vs the step, one curve per scheme/integrator over its stable steps; an unstable
    (diverged) case is a mark in the band at the top, never an error value. ``case``: the
    machine and input, in the title."""
    from matplotlib.transforms import blended_transform_factory

    from cosim.output.plots import _figure

    fig = _figure((12, 6.2))
    axes = fig.subplots(1, 2)
    groups: dict = {}
    for r in rows:
        groups.setdefault((r["kind"], r["scheme"]), []).append(r)
    panels = ((axes[0], "max_pressure_error_Pa", 1e-5), (axes[1], "max_angle_error_rad", 180 / math.pi))
    any_bad = False
    for g, ((kind, sc), rs) in enumerate(groups.items()):
        rs = sorted(rs, key=lambda r: r["step_s"])
        marker, ls = COMPARE_MARKS[g % len(COMPARE_MARKS)]
        color = f"C{g % 10}"
        size = max(4.0, 10.0 - 0.9 * g)
        label = f"{kind} {sc}"
        for ax, col, scale in panels:
            pts = [
                (1e3 * r["step_s"], r[col] * scale) for r in rs if r["stable"] and math.isfinite(r[col]) and r[col] > 0
            ]
            if pts:
                ax.plot(
                    *zip(*pts), ls=ls, marker=marker, color=color, ms=size, mfc="none", mew=1.4, lw=1.3, label=label
                )
            bad = [1e3 * r["step_s"] for r in rs if not r["stable"]]
            if bad:
                any_bad = True
                top = blended_transform_factory(ax.transData, ax.transAxes)
                ax.plot(
                    bad,
                    [0.955] * len(bad),
                    ls="none",
                    marker=marker,
                    color=color,
                    ms=size,
                    mfc="none",
                    mew=1.4,
                    transform=top,
                    clip_on=False,
                    label=f"{label}: diverged" if ax is axes[0] else None,
                )
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    for ax, _col, _ in panels:
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.xaxis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
        ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _: f"{x:g}"))
        ax.xaxis.set_minor_formatter(NullFormatter())
        if any_bad:  # room above the curves for the band of diverged cases
            lo, hi = ax.get_ylim()
            ax.set_ylim(lo, hi * (hi / lo) ** 0.15)
            from matplotlib.patches import Rectangle

            ax.add_patch(Rectangle((0, 0.91), 1, 0.09, transform=ax.transAxes, color="#fde0dc", lw=0, zorder=0))
            ax.text(
                0.01,
                0.955,
                "diverged (no error value):",
                transform=ax.transAxes,
                fontsize=8,
                color="#b2182b",
                va="center",
                ha="left",
            )
        ax.set_xlabel("macro / integrator step [ms] (log scale)")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("max pressure error [bar]")
    axes[1].set_ylabel("max joint-angle error [deg]")
    axes[0].set_title("pressures", fontsize=10)
    axes[1].set_title("joint angles", fontsize=10)
    handles, labels = axes[0].get_legend_handles_labels()
    keep = [(h, text) for h, text in zip(handles, labels) if not text.endswith(": diverged")]
    if keep:
        fig.legend(*zip(*keep), loc="lower center", ncol=min(4, len(keep)), fontsize=8, frameon=False)
    fig.suptitle(
        "compare-coupling" + (f" ({case})" if case else "") + ": max error against the monolithic "
        "reference (solve_ivp Radau) vs step,\nco-simulation schemes and monolithic integrators",
        fontsize=10,
    )
    rows_legend = math.ceil(len(keep) / 4) if keep else 0
    fig.tight_layout(rect=(0, 0.035 * rows_legend + 0.01, 1, 1))
    fig.set_layout_engine(None)
    fig.layout_done = True
    return fig


def _plot_compare(rows, path: Path, case: str | None = None) -> Path:
    from cosim.output.plots import _save

    _save(compare_figure(rows, case), path)
    return path


# --------------------------------------------------------------------------- the prescribed-input RK4 driver
def _driver():
    """ctypes function hc_rk4_prescribed of cosim/stepping/prescribed_rk4.c (compiled on first use)."""
    from cosim.stepping.compiled import HERE as C_SOURCES
    from cosim.stepping.compiled import compiled_library

    f = compiled_library(C_SOURCES / "prescribed_rk4.c").hc_rk4_prescribed
    P, D, L = ctypes.c_void_p, ctypes.c_double, ctypes.c_long
    f.argtypes = [P, P, ctypes.c_int, P, P, ctypes.c_int, P, P, L, D, D, D, D, L, P, L, P, P, P, P, P, ctypes.c_size_t]
    f.restype = ctypes.c_int
    return f


def _address(arr: np.ndarray) -> int:
    return arr.ctypes.data


class PrescribedHydraulics:
    """The hydraulics of a CompiledSlave with every input prescribed by a table."""

    def __init__(self, slave, times: np.ndarray, table: np.ndarray):
        self.slave = slave
        self.hyd = hyd = slave.model
        self.times = np.asarray(times, float)
        self.table = np.ascontiguousarray(table, float)  # (n_times, n_inputs) in hyd.input_names order
        dt = np.diff(self.times)
        if not np.allclose(dt, dt[0], rtol=1e-9, atol=0):
            raise CosimError("prescribed inputs need a uniform time grid")
        self.dt = float(dt[0])
        from cosim.stepping.monolithic import _hydraulics_handles

        handles = _hydraulics_handles(hyd)
        self.n = len(hyd.state_names)
        self.state_offsets, self.derivative_offsets = handles["state_offsets"], handles["derivative_offsets"]
        self.input_offsets = np.array([handles["offset"](n) for n in hyd.input_names], np.uintp)
        self._model, self._function = handles["model"], handles["derivatives"]
        self._msg = ctypes.create_string_buffer(512)

    def inputs_at(self, t: float) -> np.ndarray:
        return np.array([np.interp(t, self.times, self.table[:, j]) for j in range(self.table.shape[1])])

    def rk4(self, y0, t0: float, h: float, n_steps: int, record_every: int, lower, upper):
        """(status, steps done, recorded states (rows every record_every steps), message)."""
        f = _driver()
        y = np.array(y0, float)
        n_rec = n_steps // record_every + 1
        record = np.full((n_rec, self.n), np.nan)
        done = ctypes.c_long(0)
        lower = np.ascontiguousarray(lower, float)
        upper = np.ascontiguousarray(upper, float)
        status = f(
            self._model,
            self._function,
            self.n,
            _address(self.state_offsets),
            _address(self.derivative_offsets),
            len(self.input_offsets),
            _address(self.input_offsets),
            _address(self.table),
            self.table.shape[0],
            float(self.times[0]),
            self.dt,
            float(t0),
            float(h),
            int(n_steps),
            _address(y),
            int(record_every),
            _address(record),
            _address(lower),
            _address(upper),
            ctypes.byref(done),
            self._msg,
            512,
        )
        return status, int(done.value), record, self._msg.value.decode(errors="replace")

    def states_at(self, sol, times) -> np.ndarray:
        """States of a reference solution at times (rows), algebraic states (a singular-
        perturbation node, constant in the ODE) replaced by what the model sets there."""
        y = sol.sol(np.asarray(times, float)).T.copy()
        for k, t in enumerate(np.atleast_1d(times)):
            self.hyd.derivatives(y[k], self.inputs_at(float(t)), float(t), held_roots=True)
            y[k] = self.hyd.state
        return y

    def reference(self, y0, t0: float, t1: float, rtol: float = 1e-10):
        """solve_ivp (Radau) of the same hydraulics with the same inputs; dense output."""
        from scipy.integrate import solve_ivp

        from cosim.stepping.monolithic import fixed_scale_jacobian

        hyd = self.hyd
        nominal = np.array([(s.nominal or 1.0) for s, _ in hyd.table.states])

        def f(t, y):
            return hyd.derivatives(y, self.inputs_at(t), t, held_roots=True)

        def jac(t, y):
            u = self.inputs_at(t)  # the inputs held over the differences
            return fixed_scale_jacobian(lambda tt, v: hyd.derivatives(v, u, tt, held_roots=True), t, y, nominal)

        # segments between the table's kinks would be exact; the kinks are mild (C0
        # inputs), Radau's error control handles them at this tolerance
        sol = solve_ivp(
            f,
            (t0, t1),
            np.array(y0, float),
            method="Radau",
            rtol=rtol,
            atol=rtol * nominal,
            jac=jac,
            dense_output=True,
            max_step=10 * self.dt,
        )
        if sol.status != 0:
            raise CosimError(f"small-volume reference failed: {sol.message}")
        return sol


def _prescribed_setup(model_file: str, step_time: float, window: float, amplitude: float | None, table_step: float):
    """Monolithic reference of the crane (default circuit) → input table and start parameters."""
    from cosim.api import load_machine
    from cosim.machine.inputs import step_input
    from cosim.stepping.monolithic import run_monolithic

    _, binding, _ = load_machine(model_file)
    st = binding.studies
    valve = st.valve or binding.command_names[0]
    amp = st.step_amplitude if amplitude is None else amplitude
    commands = step_input(valve, amp, step_time)
    ref = run_monolithic(
        model_file, method="reference", step=table_step, duration=window, inputs=commands, plots=False, progress=False
    )
    if ref.error is not None:
        raise CosimError(f"small-volume study: the crane reference run failed: {ref.error}")
    return ref, binding, commands


def _hydraulics_prober(case: dict):
    """probe(h) → (stable, max pressure error Pa, wall s, steps, reason) for the hydraulics
    alone with the prescribed inputs; plus the eigenvalue bound and the reference traces."""
    from cosim.stepping.monolithic import CompiledSlave

    slave = CompiledSlave(case["source"], case["preset"], None)
    hyd = slave.model
    params = dict(case["initial_parameters"])
    params["supply.V"] = case["volume"]
    params["supply.method"] = case["method"]
    slave.set_parameters(params)
    times, table = np.asarray(case["times"]), np.asarray(case["table"])
    for name, value in zip(hyd.input_names, table[0]):
        hyd.set(name, float(value))
    hyd.initialize(float(times[0]))
    y0 = hyd.state
    ph = PrescribedHydraulics(slave, times, table)
    t0, t1 = float(times[0]), float(times[-1])
    sol = ph.reference(y0, t0, t1)
    pressures = [i for i, (s, _) in enumerate(hyd.table.states) if s.unit == "Pa"]
    lower = np.full(len(y0), -np.inf)
    upper = np.full(len(y0), np.inf)
    lower[pressures] = 0.0
    upper[pressures] = case["p_max"]
    p_pump = case["pump_pressure"]
    n_record = 2000

    def probe(h):
        n_steps = int(math.floor((t1 - t0) / h + 1e-9))
        every = max(1, n_steps // n_record)
        w0 = time.perf_counter()
        status, done, rec, msg = ph.rk4(y0, t0, h, n_steps, every, lower, upper)
        wall = time.perf_counter() - w0
        if status != 0:
            return False, math.inf, wall, n_steps, f"status {status} after {done} steps {msg}".strip()
        t_rec = t0 + h * every * np.arange(rec.shape[0])
        err = float(np.max(np.abs(rec[:, pressures] - ph.states_at(sol, t_rec)[:, pressures])))
        ok = err < case["divergence_bound"] * p_pump
        return ok, err, wall, n_steps, "" if ok else f"error {err / 1e5:.3g} bar above the bound"

    grid = np.linspace(t0, t1, 1001)
    states = ph.states_at(sol, grid)
    traces = {
        "trace_time": grid,
        "trace_supply": states[:, hyd.state_names.index("supply.p")] if "supply.p" in hyd.state_names else None,
        "trace_pressures": states[:, pressures],
        "reference_nfev": int(sol.nfev),
    }
    return probe, hyd.stiffest_eigenvalue() if hasattr(hyd, "stiffest_eigenvalue") else 0.0, traces


def _monolithic_prober(case: dict):
    """The same probe for the monolithic crane (run_monolithic RK4 against its own Radau
    reference with the same supply node), rows compared by linear interpolation of the
    reference on a 1e-5 s grid."""
    from cosim.machine.hydraulics import JibHydraulics
    from cosim.stepping.monolithic import run_monolithic

    values = {"supply.V": case["volume"], "supply.method": case["method"]}
    common = dict(
        duration=case["window"], inputs=case["commands"], plots=False, progress=False, hydraulics_values=values
    )
    ref = run_monolithic(case["model"], method="reference", step=case["reference_grid"], **common)
    if ref.error is not None:
        raise CosimError(f"small-volume monolithic reference (V = {case['volume']:g}) failed: {ref.error}")
    names = [n for n in case["pressure_names"] if n in ref.columns]
    p_pump = case["pump_pressure"]

    def probe(h):
        n_steps = int(round(case["window"] / h))
        every = max(1, n_steps // 2000)
        w0 = time.perf_counter()
        r = run_monolithic(case["model"], method="rk4", step=h, record_every=every, **common)
        wall = time.perf_counter() - w0
        if r.error is not None or abs(r.time[-1] - case["window"]) > h:
            return False, math.inf, wall, n_steps, str(r.error)
        err = max(float(np.max(np.abs(r[n] - np.interp(r.time, ref.time, ref[n])))) for n in names)
        ok = err < case["divergence_bound"] * p_pump
        return ok, err, wall, n_steps, "" if ok else f"error {err / 1e5:.3g} bar above the bound"

    probe_model = JibHydraulics()
    probe_model.set_many(values)
    sel = np.linspace(0, ref.time.size - 1, 1001).astype(int)
    traces = {
        "trace_time": ref.time[sel],
        "trace_supply": ref["supply.p"][sel] if "supply.p" in ref.columns else None,
        "trace_pressures": np.column_stack([ref[n][sel] for n in names]),
    }
    return probe, probe_model.stiffest_eigenvalue(), traces


def _small_volume_case(case: dict) -> dict:
    t_case = time.perf_counter()
    if case["system"] == "monolithic":
        probe, lam, traces = _monolithic_prober(case)
    else:
        probe, lam, traces = _hydraulics_prober(case)
    p_pump = case["pump_pressure"]

    cache = {}

    def largest(criterion, h_guess):
        """Largest h with criterion(h) true: bracket by doubling/halving from h_guess, then
        bisection in log h to a ratio of 1 + rel_tol."""

        def test(h):
            if h not in cache:
                cache[h] = probe(h)
            return criterion(cache[h])

        h = min(h_guess, case["h_max"])
        if test(h):
            lo = h
            while True:
                hi = min(2 * lo, case["h_max"])
                if hi <= lo:
                    return lo, cache[lo], True  # stable up to the largest step tried
                if not test(hi):
                    break
                lo = hi
        else:
            hi = h
            lo = h / 2
            while not test(lo):
                hi, lo = lo, lo / 2
                if lo < 1e-10:
                    return math.nan, None, False
        while hi / lo > 1 + case["rel_tol"]:
            mid = math.sqrt(lo * hi)
            if test(mid):
                lo = mid
            else:
                hi = mid
        return lo, cache[lo], False

    guess = min(case["h_max"], 2.78 / lam) if lam > 0 else 1e-4
    h_stable, at_stable, capped = largest(lambda r: r[0], guess)
    h_accurate, at_accurate, capped_accurate = largest(lambda r: r[0] and r[1] < 0.01 * p_pump, h_stable)
    row = {
        "label": f"V={case['volume']:g} {VOLUME_METHODS[case['method']]}",
        "volume_m3": case["volume"],
        "method": case["method"],
        "method_name": VOLUME_METHODS[case["method"]],
        "stiffest_eigenvalue_bound": lam,
        "h_bound_rk4": 2.78 / lam if lam > 0 else math.nan,
        "largest_stable_step_s": h_stable,
        "error_at_stable_step_Pa": at_stable[1] if at_stable else math.nan,
        "error_at_stable_step_pct_pump": 100 * at_stable[1] / p_pump if at_stable else math.nan,
        "wall_at_stable_step_s": at_stable[2] if at_stable else math.nan,
        "steps_at_stable_step": at_stable[3] if at_stable else 0,
        "largest_accurate_step_s": h_accurate,
        "error_at_accurate_step_pct_pump": 100 * at_accurate[1] / p_pump if at_accurate else math.nan,
        "stable_step_capped": capped,
        "accurate_step_capped": capped_accurate,
        "probes": len(cache),
        "case_wall_time_s": time.perf_counter() - t_case,
        "system": case["system"],
    }
    row.update(traces)
    return row


def _small_volume_options(
    system: str, volumes, methods, window: float, step_time: float, divergence_bound: float
) -> tuple[list[float], list[int]]:
    """(volumes, methods) as numbers, the study's options checked in range (before anything is
    loaded or written)."""
    if system not in ("hydraulics", "monolithic"):
        raise CosimError(f"small-volume system {system!r} unknown; allowed: hydraulics, monolithic")
    volumes = [float(v) for v in volumes]
    methods = [int(m) for m in methods]
    for m in methods:
        if m not in VOLUME_METHODS:
            raise CosimError(f"supply.method {m} unknown; allowed: 0 (lumped), 1 (singular perturbation)")
    if not (0 < step_time < window):
        raise CosimError(f"step time {step_time:g} s must lie inside the window (0 … {window:g} s)")
    if not (0 < divergence_bound <= 1):
        raise CosimError(
            f"divergence bound {divergence_bound:g} out of range (allowed: 0 < bound ≤ 1, "
            "a fraction of the pump pressure)"
        )
    return volumes, methods


def _prescribed_inputs(ref, binding, hyd) -> np.ndarray:
    """The prescribed inputs in the hydraulics' input order: strokes/rates from the run, commands
    too; an input the run did not record keeps the hydraulics' value."""
    inputs = np.empty((ref.time.size, len(hyd.input_names)))
    for j, name in enumerate(hyd.input_names):
        col = None
        for a in binding.actuators:
            if name == a.stroke:
                col = ref[f"{a.actuator}.stroke"]
            elif name == a.rate:
                col = ref[f"{a.actuator}.strokeRate"]
        if col is None and name in ref.columns:
            col = ref[name]
        inputs[:, j] = col if col is not None else hyd.get(name)
    return inputs


def _small_volume_rows(raw) -> tuple[list[dict], dict]:
    """(rows without the traces, raw rows by (volume, method)); each row with the model difference,
    its reference pressures against the other method's at the same volume."""
    rows = [{k: v for k, v in r.items() if not k.startswith("trace")} for r in raw]
    by = {(r["volume_m3"], r["method"]): r for r in raw}
    for r in rows:
        other = by.get((r["volume_m3"], 1 - r["method"]))
        if other is not None:
            d = np.max(np.abs(by[(r["volume_m3"], r["method"])]["trace_pressures"] - other["trace_pressures"]))
            r["sp_vs_lumped_reference_Pa"] = float(d)
    return rows, by


def _small_volume_claims(by: dict, volumes) -> list[dict]:
    """Seed 000's claim per volume with both methods: SP's stable step ≥ 10× lumped's, SP's error < 1 %."""
    claims = []
    for v in volumes:
        lumped, sp = by.get((v, 0)), by.get((v, 1))
        if lumped and sp:
            ratio = sp["largest_stable_step_s"] / lumped["largest_stable_step_s"]
            ok = ratio >= 10 and sp["error_at_stable_step_pct_pump"] < 1.0
            claims.append(
                {
                    "volume_m3": v,
                    "step_ratio": ratio,
                    "sp_error_pct_pump": sp["error_at_stable_step_pct_pump"],
                    "accurate_step_ratio": sp["largest_accurate_step_s"] / lumped["largest_accurate_step_s"],
                    "claim_holds": bool(ok),
                }
            )
    return claims


def _small_volume_table(
    rows, claims, *, system, commands, window, p_max, p_pump, divergence_bound, rel_tol, interrupted, n_cases
) -> str:
    """The Markdown table of the steps per case and of the claim per volume."""
    what = (
        "Hydraulics alone, prescribed crane motion (monolithic reference"
        if system == "hydraulics"
        else "Monolithic crane (mechanics + hydraulics, one RK4; reference solve_ivp Radau of the same system"
    )
    lines = [
        f"{what}, {commands.description}), "
        f"window 0 … {window:g} s, fixed-step RK4; stable = finite, pressures in [0, {p_max / 1e5:g}] bar, "
        f"error < {100 * divergence_bound:g} % of pump.p = {p_pump / 1e5:g} bar; bisection to "
        f"{100 * rel_tol:g} %",
        "",
        "| supply.V [m³] | method | RK4 bound 2.78/λ [s] | largest stable step [s] | error there [% pump] "
        "| wall there [s] | largest step with error < 1 % [s] | SP vs lumped model [bar] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['volume_m3']:g} | {r['method_name']} | {r['h_bound_rk4']:.3g} | "
            f"{'≥ ' if r['stable_step_capped'] else ''}{r['largest_stable_step_s']:.3g} | "
            f"{r['error_at_stable_step_pct_pump']:.3g} | {r['wall_at_stable_step_s']:.3g} | "
            f"{'≥ ' if r['accurate_step_capped'] else ''}{r['largest_accurate_step_s']:.3g} | "
            f"{_fmt(r.get('sp_vs_lumped_reference_Pa', math.nan), 1e-5)} |"
        )
    lines += [
        "",
        "Seed 000's claim — SP allows ≥ 10× the lumped stable step at a pressure error < 1 % of pump pressure:",
        "",
        "| supply.V [m³] | stable-step ratio SP/lumped | SP error at its stable step [% pump] "
        "| accurate-step ratio | claim holds |",
        "|---|---|---|---|---|",
    ]
    for c in claims:
        lines.append(
            f"| {c['volume_m3']:g} | {c['step_ratio']:.3g} | {c['sp_error_pct_pump']:.3g} | "
            f"{c['accurate_step_ratio']:.3g} | {'yes' if c['claim_holds'] else 'NO'} |"
        )
    if interrupted:
        lines.append(f"\n(interrupted: {len(rows)} of {n_cases} cases finished)")
    return "\n".join(lines)


def small_volume_study(
    model=None,
    *,
    volumes=SMALL_VOLUMES,
    methods=(0, 1),
    window: float = 0.1,
    step_time: float = 0.01,
    amplitude: float | None = None,
    divergence_bound: float = 0.10,
    rel_tol: float = 0.02,
    h_max: float = 5e-3,
    table_step: float = 1e-4,
    system: str = "hydraulics",
    jobs: int | None = None,
    output_dir=None,
    progress: bool | None = None,
) -> StudyResult:
    """Largest stable fixed RK4 step of the hydraulics with the supply node lumped vs
    singular perturbation, for each ``supply.V`` in ``volumes`` (m³); see the module text
    for the set-up and the definition of stable. Window [0, window] s with the binding's
    valve stepped at ``step_time``; prescribed motion from the crane's monolithic reference.
    ``system``: 'hydraulics' (default: the hydraulics alone with the prescribed motion, RK4 in
    compiled code) or 'monolithic' (the whole crane, run_monolithic RK4, its compiled loop;
    a cross-check that the prescribed-motion result carries over to the coupled machine)."""
    from cosim.api import load_machine

    volumes, methods = _small_volume_options(system, volumes, methods, window, step_time, divergence_bound)
    _, binding, model_file = load_machine(model)
    folder = OutputFolder.checked(output_dir, log=lambda m: print(m, file=sys.stderr))  # before any work
    source = binding.fmu_model()
    ref, binding, commands = _prescribed_setup(str(model_file), step_time, window, amplitude, table_step)
    from cosim.stepping.monolithic import monolithic_system

    crane, _ = monolithic_system(str(model_file))
    crane.start()
    init = dict(crane.cs.initial_parameters)
    hyd = crane.hyd
    _check_volumes(hyd, volumes)
    inputs = _prescribed_inputs(ref, binding, hyd)
    p_max = crane.cs.pressure_limits()[1]
    p_pump = float(init.get("pump.p", hyd.get("pump.p")))
    cases = [
        dict(
            source=str(source),
            preset=binding.default_preset,
            initial_parameters=init,
            volume=v,
            method=m,
            times=ref.time,
            table=inputs,
            p_max=p_max,
            pump_pressure=p_pump,
            divergence_bound=divergence_bound,
            rel_tol=rel_tol,
            h_max=h_max,
            system=system,
            model=str(model_file),
            window=window,
            commands=commands,
            reference_grid=1e-5,
            pressure_names=[n for (sv, _), n in zip(hyd.table.states, hyd.state_names) if sv.unit == "Pa"],
            label=f"V={v:g} {VOLUME_METHODS[m]}",
        )
        for v in volumes
        for m in methods
    ]
    raw, interrupted = run_cases(_small_volume_case, cases, jobs, progress, "small-volume ")
    raw.sort(key=lambda r: (-r["volume_m3"], r["method"]))
    rows, by = _small_volume_rows(raw)
    claims = _small_volume_claims(by, volumes)
    table = _small_volume_table(
        rows,
        claims,
        system=system,
        commands=commands,
        window=window,
        p_max=p_max,
        p_pump=p_pump,
        divergence_bound=divergence_bound,
        rel_tol=rel_tol,
        interrupted=interrupted,
        n_cases=len(cases),
    )
    result = StudyResult(rows, table, interrupted=interrupted, extra={"claims": claims})
    case = f"{commands.description}, window 0–{window:g} s"
    _write_study(folder, result, lambda out: _write_small_volume(out, result, rows, claims, raw, case))
    return result


def _check_volumes(hyd, volumes) -> None:
    """Each volume inside the range the model table allows for supply.V."""
    from fmu_build.table import TableError

    for v in volumes:
        try:
            hyd.table.variable("supply.V").check_value(v)
        except TableError as e:
            raise CosimError(f"small-volume: {e}") from None


def _write_small_volume(out: Path, result: StudyResult, rows, claims, raw, case: str) -> None:
    """The study's files: tables (Markdown, JSON, CSV) and the step-vs-volume figure."""
    write_tables(result, out, {"rows": rows, "claims": claims})
    _write_csv(
        out / "table.csv",
        rows,
        [
            "volume_m3",
            "method_name",
            "h_bound_rk4",
            "largest_stable_step_s",
            "error_at_stable_step_pct_pump",
            "wall_at_stable_step_s",
            "largest_accurate_step_s",
            "error_at_accurate_step_pct_pump",
            "sp_vs_lumped_reference_Pa",
        ],
    )
    result.files["csv"] = out / "table.csv"
    if rows:
        result.files["plot"] = _plot_small_volume(raw, out / "small_volume.png", case=case)


def small_volume_figure(raw, case: str | None = None):
    """The figure of small_volume.png (not saved): the largest stable and the largest accurate
    RK4 step vs supply.V per method (one curve where the two coincide; ≥ marks a step still
    stable at the largest step tried), and the reference supply pressure of each case, cases
    whose traces coincide within a pixel drawn once with one legend entry naming them all.
    Legends below the panels, off the data. ``case``: the input and window, in the title."""
    from cosim.output.plots import _figure

    fig = _figure((12, 6.4))
    axes = fig.subplots(1, 2)
    _small_volume_steps_panel(axes[0], raw)
    _small_volume_traces_panel(axes[1], raw)
    system = {r.get("system") for r in raw}
    what = "the monolithic crane" if system == {"monolithic"} else "the hydraulics with the crane's motion prescribed"
    fig.suptitle(
        f"small-volume study: supply node lumped ODE vs singular perturbation, fixed-step RK4 on {what}"
        + (f"\n({case})" if case else ""),
        fontsize=10,
    )
    fig.tight_layout()
    fig.set_layout_engine(None)
    fig.layout_done = True
    return fig


def _small_volume_steps_panel(ax, raw) -> None:
    """Left panel: the largest stable and the largest accurate RK4 step vs supply.V per method."""
    for m, (color, marker) in zip(sorted(VOLUME_METHODS), (("C0", "o"), ("C3", "s"))):
        rs = sorted([r for r in raw if r["method"] == m], key=lambda r: r["volume_m3"])
        if not rs:
            continue
        v = np.array([r["volume_m3"] for r in rs])
        stable = np.array([r["largest_stable_step_s"] for r in rs], dtype=float)
        accurate = np.array([r["largest_accurate_step_s"] for r in rs], dtype=float)
        name = VOLUME_METHODS[m]
        same = np.allclose(stable, accurate, rtol=1e-9, equal_nan=True)
        ax.plot(
            v,
            stable,
            "-",
            marker=marker,
            color=color,
            ms=7,
            lw=1.6,
            label=f"{name}: largest stable step" + (" = largest step with error < 1 %" if same else ""),
        )
        if not same:
            ax.plot(
                v,
                accurate,
                "--",
                marker=marker,
                color=color,
                ms=7,
                mfc="white",
                lw=1.2,
                label=f"{name}: largest step with error < 1 %",
            )
        capped = [r["stable_step_capped"] or r["accurate_step_capped"] for r in rs]
        if any(capped):
            sel = np.array(capped)
            ax.plot(
                v[sel],
                stable[sel] * 1.25,
                ls="none",
                marker="^",
                color=color,
                ms=8,
                label=f"{name}: ≥ (still stable at the largest step tried)",
            )
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("supply.V [m³]")
    ax.set_ylabel("fixed RK4 step [s]")
    ax.set_title("largest RK4 step per supply-node volume", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=1, frameon=False)


def _coinciding_traces(traces) -> list[list]:
    """The (row, t, y) traces in groups whose members coincide with the group's first within
    about a pixel of the panel (same time grid, y within 0.25 % of the range of all y)."""
    allv = np.concatenate([y for _, _, y in traces])
    tol = 0.0025 * max(float(np.nanmax(allv) - np.nanmin(allv)), 1e-12)  # about a pixel of the panel
    groups: list[list] = []
    for tr in traces:
        for g in groups:
            _, t0, y0 = g[0]
            if t0.shape == tr[1].shape and np.allclose(t0, tr[1]) and np.nanmax(np.abs(y0 - tr[2])) <= tol:
                g.append(tr)
                break
        else:
            groups.append([tr])
    return groups


def _small_volume_traces_panel(ax, raw) -> None:
    """Right panel: the reference supply pressure of each case, coinciding cases drawn once."""
    traces = [
        (r, np.asarray(r["trace_time"], dtype=float), np.asarray(r["trace_supply"], dtype=float) / 1e5)
        for r in raw
        if r.get("trace_supply") is not None and len(r["trace_supply"])
    ]
    if traces:
        groups = _coinciding_traces(traces)
        for k, g in enumerate(groups):
            r, t, y = g[0]
            names = ", ".join(f"V={q['volume_m3']:g} {q['method_name']}" for q, _, _ in g)
            if len(g) > 1:
                names = f"{len(g)} cases coincide: {names}"
            ax.plot(t, y, lw=1.4, color=f"C{k}", ls=("-", "--", "-.", ":")[k % 4], label=names)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("supply.p, reference solution [bar abs]")
    ax.set_title("reference supply pressure (solve_ivp Radau) of each case", fontsize=10)
    ax.grid(True, alpha=0.3)
    if traces:
        import textwrap

        h, texts = ax.get_legend_handles_labels()
        ax.legend(
            h,
            [textwrap.fill(x, 70) for x in texts],
            fontsize=8,
            loc="upper center",
            bbox_to_anchor=(0.5, -0.13),
            ncol=1,
            frameon=False,
        )


def _plot_small_volume(raw, path: Path, case: str | None = None) -> Path:
    from cosim.output.plots import _save

    _save(small_volume_figure(raw, case), path)
    return path


# --------------------------------------------------------------------------- CLI (options: cosim/cli/coupling.py)
def run_command(args) -> int:
    """Run a command registered by add_commands; returns the exit code (errors raise CosimError)."""
    from cosim.cli.args import parse_floats

    progress = False if args.no_progress else None
    if getattr(args, "coupling", None) == "monolithic" and args.command in (None, "run"):
        return _run_monolithic_command(args, progress)
    if args.command == "compare-coupling":
        steps = parse_floats(args.steps, "--steps") if args.steps else COMPARE_STEPS
        schemes = [x.strip() for x in args.schemes.split(",")] if args.schemes else COMPARE_SCHEMES
        result = compare_coupling(
            args.model,
            steps=steps,
            schemes=schemes,
            duration=args.duration,
            fmu=args.fmu,
            jobs=args.jobs,
            output_dir=Path(args.output or "results/compare-coupling"),
            progress=progress,
        )
    else:
        volumes = parse_floats(args.volumes, "--volumes") if args.volumes else SMALL_VOLUMES
        result = small_volume_study(
            args.model,
            volumes=volumes,
            window=args.window,
            step_time=args.step_time,
            system=args.system,
            jobs=args.jobs,
            output_dir=Path(args.output or "results/small-volume"),
            progress=progress,
        )
    print(result.table)
    print("files: " + ", ".join(str(p) for p in result.files.values()))
    return 130 if result.interrupted else 0


def _run_monolithic_command(args, progress) -> int:
    from cosim.cli.args import parse_inputs, parse_set, report_run
    from cosim.stepping.monolithic import run_monolithic

    if args.fmu:
        raise CosimError(
            "--fmu: the monolithic coupling compiles the model's C sources through the cffi binding "
            "and uses no FMU; drop --fmu or use --coupling cosim"
        )
    if args.scheme:
        raise CosimError("--scheme is a co-simulation option; with --coupling monolithic choose --method")
    if args.rtol is not None and args.method != "rosenbrock":
        raise CosimError(
            f"--rtol does nothing in --coupling monolithic with --method {args.method}: it is the tolerance of "
            f"--method rosenbrock ({args.method} takes the fixed step --macro-step)"
        )
    out = Path(args.output or "results/run-monolithic")
    result = run_monolithic(
        args.model,
        method=args.method,
        preset=args.preset,
        inputs=parse_inputs(args.input),
        duration=args.duration,
        step=args.macro_step,
        rtol=args.rtol if args.method == "rosenbrock" else None,
        parameters=parse_set(args.set),
        output_dir=out,
        plots=not args.no_plots,
        progress=progress,
        record_every=args.record_every,
        formats=args.format,
        report=not args.no_report,
    )
    return report_run(result)
