"""The error-controlled macro step (``cosim run --rtol R --atol A``; docs/adaptive.md): each
macro step is tried from a rollback point (the FMU state, the mechanics' state and the
coupling's memory: ``StepRedo``), its local error is estimated on the interface signals,
and the step is accepted (its row recorded) or rolled back and tried again shorter.

The estimate, per actuator j over the step t_k → t_k + h (docs/adaptive.md, eqs. A1–A4), with
tol_j = atol + rtol max(|F_j,k|, |F_j,k+1|):

* (A1) the force error e_j = F̂_j − ½ (F_j,k + F_j,k+1): the force the mechanics held over the
  step (the scheme's extrapolant; its step mean with the interface Jacobian's damper, the FMU's
  forces then taken at the mechanics' rates) against the trapezoidal mean of what the FMU
  returned at both ends — the predictor–corrector difference, O(h²) extrapolating, O(h) hold;
* (A2) the Jacobi motion mismatch as a force, k_j |d_j − Δx_j| (d_j = h ẋ_k the FMU's motion, Δx_j
  the mechanics', k_j the hydraulic stiffness of the stable-step estimate);
* (A3) the step's interface energy residual r_j = ½ (F_j,k + F_j,k+1) d_j − W_j (W_j the work the
  mechanics received; cosim/stepping/energy.py), per unit motion, floored by tol_j²/k_j;
* (A4) ε = max_j max(|e_j| / tol_j, k_j |d_j − Δx_j| / tol_j, |r_j| / (tol_j max(|d_j|, |Δx_j|) + tol_j²/k_j)).

A step with ε ≤ 1 is accepted; the next one is h·s·ε^(−0.7/q)·ε_prev^(0.4/q) (the PI
controller, q the estimate's order: 2, or 1 for the hold rule), its growth limited to
[SHRINK, GROW] and to [min_step, max_step]. A step with ε > 1 is rolled back and tried with
h·max(SHRINK, s·ε^(−1/q)); at min_step it is accepted as it is (counted in the summary).

The steps are the scheme's Python step (the compiled loop takes fixed steps): with the same
sequence of steps the rows are those of that Python step, bit for bit, whatever was rolled
back on the way (the mechanics' RK4 is a one-step method: its state is z, ż and t).
"""

from __future__ import annotations

import math
from array import array
from dataclasses import dataclass

import numpy as np

from cosim.errors import CosimError, StepDiscarded
from cosim.multibody import SimulationError
from cosim.stepping.energy import InterfaceEnergy
from cosim.stepping.machine_run import MachineRun, StepRedo, takes_shorter_steps
from cosim.stepping.step_error import ATOL_FLOOR, interface_stiffness

SAFETY = 0.9  # s: the controller aims at 0.9 of the tolerance
GROW = 5.0  # the largest growth of the step from one step to the next
SHRINK = 0.2  # the largest shrink (also after a rejection)
MIN_STEP_SHARE = 1e-3  # default min_step: this share of the first step (--macro-step)
MAX_STEP_SHARE = 100.0  # default max_step without a stable-step estimate: this many first steps
PI_I, PI_P = 0.7, 0.4  # the PI controller's exponents times q (module text)


@dataclass(frozen=True)
class StepControl:
    """The adaptive macro step's tolerances and bounds (module text); None: the defaults
    (``resolve``). ``steps``: a given sequence of step lengths taken without control (every
    step accepted), for a replay of another run's steps."""

    rtol: float
    atol: float | None = None
    min_step: float | None = None
    max_step: float | None = None
    steps: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        def bad(value) -> bool:
            return isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value)

        if bad(self.rtol) or not 0.0 < self.rtol < 1.0:
            raise CosimError(f"--rtol {self.rtol!r}: the relative tolerance must be a number in (0, 1), e.g. 1e-3")
        if self.atol is not None and (bad(self.atol) or self.atol < 0.0):
            raise CosimError(f"--atol {self.atol!r}: the absolute force tolerance must be a number ≥ 0 (N)")
        for option, value in (("--min-step", self.min_step), ("--max-step", self.max_step)):
            if value is not None and (bad(value) or value < 1e-9):
                raise CosimError(f"{option} {value!r}: a macro step bound must be a number of seconds ≥ 1e-9")
        if self.min_step is not None and self.max_step is not None and self.min_step > self.max_step:
            raise CosimError(
                f"--min-step {self.min_step:g} s is above --max-step {self.max_step:g} s: it must be ≤ --max-step"
            )

    def check_run(self, duration: float) -> None:
        """Refuse bounds the run's duration cannot hold (before anything is written)."""
        for option, value in (("--min-step", self.min_step), ("--max-step", self.max_step)):
            if value is not None and value > duration:
                raise CosimError(f"{option} {value:g} s: must be ≤ the run's duration {duration:g} s")

    def resolve(self, cosim, H: float, duration: float) -> StepControl:
        """The bounds and atol filled in (the defaults of docs/adaptive.md), checked against the run."""
        self.check_run(duration)
        limit = (getattr(cosim, "stable_step", None) or {}).get("limit_s")
        max_step = self.max_step
        if max_step is None:
            max_step = min(duration, limit if limit else MAX_STEP_SHARE * H)
            if self.min_step is not None:
                max_step = max(max_step, self.min_step)
        min_step = self.min_step if self.min_step is not None else min(MIN_STEP_SHARE * H, max_step)
        atol = self.atol
        if atol is None:  # forces near zero are not asked for relative accuracy
            forces = np.abs(np.asarray(cosim.slave.outputs[: cosim.n_act], float))
            atol = self.rtol * max(float(forces.max()) if forces.size else 0.0, ATOL_FLOOR)
        return StepControl(self.rtol, float(atol), float(min_step), float(max_step), self.steps)


def refuse(cosim, scheme, loop: str) -> None:
    """One CosimError when this machine or scheme cannot take the adaptive step (module text)."""
    slave = cosim.slave
    if loop == "compiled":
        raise CosimError("--rtol: the adaptive macro step runs in the Python loop; use loop='python' or 'auto'")
    name = getattr(getattr(slave, "path", None), "name", "the FMU")
    if cosim.system is not None:
        raise CosimError("--rtol: a machine with further FMUs ([[cosim.fmus]]) cannot be rolled back; drop --rtol")
    if not (getattr(slave, "can_rollback", False) and getattr(slave, "state_slots", 1) > 1):
        raise CosimError(
            f"--rtol rolls rejected steps back, but FMU {name} cannot get and set its state "
            f"(canGetAndSetFMUstate=false); drop --rtol"
        )
    if not takes_shorter_steps(slave):
        raise CosimError(
            f"--rtol varies the macro step, but FMU {name} takes one step length only "
            f"(canHandleVariableCommunicationStepSize=false); drop --rtol"
        )
    if scheme.corrections:
        raise CosimError(
            f"--rtol: scheme {scheme.name} corrects each step, the adaptive step estimates the error of the "
            f"uncorrected one; use a scheme without '+N'"
        )


class StepEnergy(InterfaceEnergy):
    """The interface energy of cosim/stepping/energy.py summed per accepted step (the steps
    differ in length, which the row formulas there do not know); in floats, per actuator."""

    def __init__(self, cosim, strategy, cols, H, state) -> None:
        super().__init__(cosim, strategy, cols, H, 1, state)
        self.reason = None
        n = len(self.names)
        self.sums = [[0.0] * n for _ in range(4)]  # FMU work, its scale, mechanics work, piston work

    def add(self, rows) -> None:  # the sums come from add_step
        return

    def check(self, rows, times):  # rows of unequal steps: the estimate's (A3) term watches the energy
        return None

    def add_step(self, seen, work, row_k, row_k1, d) -> None:
        fmu, scale, mech, piston = self.sums
        for j, (a, b) in enumerate(zip(seen, work, strict=True)):
            fmu[j] += a
            scale[j] += abs(a)
            mech[j] += b
        for i, (ca, area_a, cb, area_b) in self.pistons.items():
            p_k = row_k[ca] * area_a - row_k[cb] * area_b
            p_k1 = row_k1[ca] * area_a - row_k1[cb] * area_b
            piston[i] += float(0.5 * (p_k + p_k1) * d[i])

    def summary(self) -> dict:
        self.fmu, self.scale, self.mech, self.piston = (np.array(x) for x in self.sums)
        return super().summary()


class AdaptiveRun(MachineRun):
    """MachineRun's loop with error-controlled steps (module text); rows at the accepted steps."""

    def __init__(self, cosim, commands, H, n_steps, scheme, strategy, *, control: StepControl, duration, **kw):
        kw["loop"] = "python"
        super().__init__(cosim, commands, H, n_steps, scheme, strategy, **kw)
        self.control, self.t_end = control, self.t0 + float(duration)
        self.order = 1 if strategy.hold else 2
        s = self.state
        self.redo = StepRedo(cosim, s)
        self.energy = StepEnergy(cosim, strategy, self.cols, H, s)
        self.trace = None  # the estimate is this loop's own (the summary's adaptive section)
        self.block_t = np.full(self.block_steps, self.t0)  # the first row (the loop's) is at t0
        self.damper_limit = s.D_max * s.H  # DAMPER_LIMIT m: D_max = that / h (cosim/stepping/schemes.py)
        self.row_k, self.row_k1 = np.empty(self.nc), np.empty(self.nc)
        self.F_start, self.work0 = np.empty(s.n_act), np.empty(s.n_act)
        self.h_taken = array("d")  # the accepted steps' lengths
        # k_j, the actuators' hydraulic stiffness from the stable-step estimate (cosim/stepping/stability.py);
        # without one, 0: the terms (A2) and the floor of (A3) are absent
        self.stiffness = interface_stiffness(cosim)
        self.stiffness_list = self.stiffness.tolist()
        self.signals = [commands.signals.get(n) for n in self.names]  # the commands, sampled per step
        self.t_now, self.rejected, self.forced, self.eps_max = self.t0, 0, 0, 0.0
        cosim.loop_used = "python"

    # ---- rows at the accepted steps' times -------------------------------------
    def time_at(self, k) -> float:
        return self.t_now if k >= len(self.h_taken) else self.t0 + float(sum(self.h_taken[:k]))

    def steps_in(self, simulated: float) -> int:
        t, k = self.t0, 0
        for h in self.h_taken:
            if t + h > self.t0 + simulated * (1 + 1e-12):
                break
            t, k = t + h, k + 1
        return k

    def finish(self, n: int) -> None:
        t_rows = self.block_t[:n]
        self.block[:n, 0] = t_rows
        if self.names:
            self.block[:n, self.o_c : self.o_s] = self.commands.sample(self.names, t_rows)

    def cut(self, e):
        out = super().cut(e)
        if e is not None and e.row is not None:
            self.t_now = float(self.block_t[self.n_in_block - 1]) if self.n_in_block else self.t_now
        return out

    def record(self, last: bool) -> None:
        if self.k_done % self.record_every == 0 or last:
            self.fill_row(self.block[self.n_in_block])
            self.block_k[self.n_in_block] = self.k_done
            self.block_t[self.n_in_block] = self.t_now
            self.n_in_block += 1

    # ---- one step and its estimate ---------------------------------------------
    def attempt(self, t: float, h: float) -> float:
        """Step t → t + h from a new rollback point; its error estimate ε (module text)."""
        s, redo = self.state, self.redo
        redo.save(self.n_in_block)
        self.slave.release_state(1)  # restored only to redo this step (machine_run.py)
        s.H, s.inv_H = h, 1.0 / h
        if s.jacobian:
            s.D_max = self.damper_limit / h
            s.D_min = -s.D_max
            np.clip(s.D, s.D_min, s.D_max, out=s.D)
            self.work0[:] = s.mech_work
        s.half_ratio = 0.5 * h / self.h_taken[-1] if self.h_taken else 0.5
        self.F_start[:] = s.F_k
        t_arr = np.array([t])
        cmd = [float(sig.sample(t_arr)[0]) if sig is not None else 0.0 for sig in self.signals]
        if self.energy.pistons:
            self.fill_row(self.row_k)
        self.strategy.step(s, t, cmd)
        return self.estimate(h)

    def estimate(self, h: float) -> float:
        """ε of the step just made (module text), and its energy terms kept for ``accept``: per
        actuator in floats (a few actuators: cheaper than numpy's small-array calls)."""
        s, c = self.state, self.control
        rtol, atol = c.rtol, c.atol
        F0, F1, dx = self.F_start.tolist(), s.F_k.tolist(), (s.x - s.x_in).tolist()
        d = self.strategy.fmu_displacement(s.x - s.x_in, s.xd_k, h).tolist()
        G0, G1 = F0, F1  # the FMU's forces the estimate compares with
        if s.jacobian:  # the damper's force about its reference rate, as a step mean
            D, w = self.sim.drive_damping[s.index], self.sim.drive_rate_ref[s.index]
            held = (s.F_mech + D * ((s.x - s.x_in) / h - w)).tolist()
            work = (s.mech_work - self.work0).tolist()
            # the FMU's forces at the mechanics' rates through its Jacobian, F + D (ẋ − w): the rate
            # the FMU saw differs from the mechanics' by the step before's error, not this one's
            G0 = (self.F_start + D * (s.xd_k - w)).tolist()
            G1 = (s.F_k + s.D * (s.xd - s.w_k)).tolist()
        else:
            held = s.F_mech.tolist()
            work = [f * x for f, x in zip(held, dx, strict=True)]
        seen, eps = [], 0.0
        for j, k in enumerate(self.stiffness_list):
            seen.append(0.5 * (F0[j] + F1[j]) * d[j])
            G_bar = 0.5 * (G0[j] + G1[j])
            tol = atol + rtol * max(abs(F0[j]), abs(F1[j]))
            e_F = abs(held[j] - G_bar) / tol  # (A1)
            e_x = k * abs(d[j] - dx[j]) / tol  # (A2): the FMU's force error from its own motion
            # (A3): the residual per unit motion against the force tolerance, or below the energy
            # the hydraulic stiffness stores at the force tolerance, tol²/k
            scale = tol * max(abs(d[j]), abs(dx[j])) + (tol * tol / k if k > 0 else 0.0)
            e_E = abs(G_bar * d[j] - work[j]) / scale if scale > 0 else 0.0
            eps = max(eps, e_F, e_x, e_E)
        self._energy = seen, work, d
        return eps

    def accept(self, h: float, t_new: float, eps: float, last: bool) -> None:
        self.h_taken.append(h)
        self.t_now = t_new
        self.k_done += 1
        self.eps_max = max(self.eps_max, eps)
        if self.energy.pistons:
            self.fill_row(self.row_k1)
        seen, work, d = self._energy
        self.energy.add_step(seen, work, self.row_k, self.row_k1, d)
        self.record(last)

    # ---- the loop ----------------------------------------------------------------
    def breakpoints(self) -> list[float]:
        """The commands' jumps inside the run (a step's start and end, a sine's start): a step
        ends on each, so that a jump is met at a step boundary as on the fixed grid."""
        times = {
            float(t)
            for sig in self.commands.signals.values()
            for t in (getattr(sig, "start_time", None), getattr(sig, "end_time", None))
            if t is not None
        }
        return sorted(t for t in times if self.t0 < t < self.t_end)

    def next_step(self, t: float, h: float) -> tuple[float, float, bool]:
        """(h, the step's end time, whether it ends the run): h shortened to end on the next
        breakpoint or the run's end, leaving no sliver shorter than min_step before it."""
        while self.breaks and self.breaks[0] <= t:
            self.breaks.pop(0)
        end = self.breaks[0] if self.breaks else self.t_end
        rest = end - t
        if h >= rest or rest - h < self.control.min_step:
            if rest <= self.control.max_step or h >= rest:
                return rest, end, end == self.t_end
            h = 0.5 * rest
        return h, t + h, False

    def _blocks(self) -> None:
        c, q = self.control, self.order
        replay = list(c.steps) if c.steps is not None else None
        snaps = sorted(t for t in (self.t0 + (k * self.H) for k in self.snap_steps))
        if snaps and snaps[0] <= self.t0:
            self.snapshots.append((self.t0, self.sim.marker_positions(), self.sim.body_poses()))
            snaps = snaps[1:]
        h = min(max(self.H, c.min_step), c.max_step)
        eps_prev, after_reject = 1e-4, False
        self.breaks = self.breakpoints()
        while self.t_now < self.t_end and (replay is None or replay):
            if replay is not None:
                h = replay.pop(0)
            h, t_new, last = self.next_step(self.t_now, h)
            last = last or replay == []
            try:
                eps = self.attempt(self.t_now, h)
            except (StepDiscarded, SimulationError) as d:
                # a discarded FMU step or a failed mechanics step (non-finite): rejected, shorter
                self.redo.restore()
                self.n_in_block = self.redo.n_rows
                if isinstance(d, StepDiscarded) and d.terminated:
                    self.ended = d
                    break
                if h <= c.min_step or replay is not None:
                    raise
                self.rejected += 1
                h, after_reject = max(c.min_step, SHRINK * h), True
                continue
            if not eps <= 1.0:
                eps = math.inf if math.isnan(eps) else eps  # a non-finite step is rejected, never accepted
            if replay is None and eps > 1.0 and h > c.min_step:
                self.redo.restore()  # rejected: from the rollback point, shorter
                self.n_in_block = self.redo.n_rows
                self.rejected += 1
                h = max(c.min_step, h * max(SHRINK, SAFETY * eps ** (-1.0 / q)))
                after_reject = True
                continue
            self.forced += eps > 1.0
            self.accept(h, t_new, eps, last)
            e = max(eps, 1e-10)
            fac = min(GROW, max(SHRINK, SAFETY * e ** (-PI_I / q) * eps_prev ** (PI_P / q)))
            h = min(c.max_step, max(c.min_step, h * (min(fac, 1.0) if after_reject else fac)))
            eps_prev, after_reject = min(max(eps, 1e-4), 1e4), False
            if snaps and self.t_now >= snaps[0] - 1e-12 * abs(snaps[0]):
                snaps.pop(0)
                self.snapshots.append((self.t_now, self.sim.marker_positions(), self.sim.body_poses()))
            if self.n_in_block == self.block_steps:
                self.error = self.check_block()
                self.flush()
                if self.error:
                    return
                if self.progress:
                    self.progress.update(self.t_now - self.t0, f"{self.k_done} steps")
        self.error = self.check_block()

    # ---- the result ----------------------------------------------------------------
    def _summarize(self, summary: dict, ignored) -> None:
        super()._summarize(summary, ignored)
        c, h = self.control, self.h_taken
        summary["adaptive"] = {
            "rtol": c.rtol,
            "atol_N": c.atol,
            "min_step_s": c.min_step,
            "max_step_s": c.max_step,
            "accepted_steps": len(h),
            "rejected_steps": self.rejected,
            "accepted_at_min_step": self.forced,
            "smallest_step_s": min(h) if h else math.nan,
            "largest_step_s": max(h) if h else math.nan,
            "largest_error_estimate": self.eps_max,
            "loop": "python (the compiled loop takes fixed steps)",
        }
        summary.pop("redone_steps", None)  # a discarded step is a rejected one here

    def run(self, result_type, on_loop_end=None, ignored=()):
        result = super().run(result_type, on_loop_end, ignored)
        result.step_lengths = np.array(self.h_taken)  # the accepted steps, for a replay (StepControl.steps)
        return result


def format_adaptive(a: dict) -> str:
    """The printed summary's line of the adaptive step."""
    return (
        f"adaptive macro step (rtol {a['rtol']:g}, atol {a['atol_N']:.3g} N): {a['accepted_steps']} accepted, "
        f"{a['rejected_steps']} rejected, {1e3 * a['smallest_step_s']:.4g} … {1e3 * a['largest_step_s']:.4g} ms, "
        f"largest error estimate {a['largest_error_estimate']:.3g}; Python loop (the compiled loop takes fixed steps)"
        + (f"; {a['accepted_at_min_step']} steps accepted at --min-step" if a["accepted_at_min_step"] else "")
    )
