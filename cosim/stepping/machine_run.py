"""The step loop of a machine's co-simulation run: the macro steps of its coupling
(cosim/stepping/schemes.py) in the compiled loop or the Python reference steps, the record rows
in blocks, their divergence checks, the rollback and shorter redo of a discarded step,
progress, snapshots and Ctrl-C. ``CoSimulation.run`` (cosim/stepping/master.py) checks the
run's options and hands them here; ``MachineRun.run`` makes the steps and returns the
RunResult.
"""

from __future__ import annotations

import math
import time

import numpy as np

from cosim.errors import CosimError, DivergenceError, FmuCrashed, RunInterrupted, StepDiscarded
from cosim.machine.inputs import Commands
from cosim.multibody import SimulationError
from cosim.output.results import RowKeeper
from cosim.stepping.energy import InterfaceEnergy
from cosim.stepping.energy_books import EnergyBooks, merge
from cosim.stepping.oil_balance import OilBalance
from cosim.stepping.schemes import LoopState
from cosim.stepping.step_error import StepErrorTrace, interface_stiffness

CHUNK_STEPS = 8192  # macro steps whose times and commands are sampled at once (chunk_steps)
MAX_STEP_HALVINGS = 5  # a discarded macro step is redone in 2, 4, … 2**MAX_STEP_HALVINGS sub-steps
BLOCK_TIME = 1.0  # s simulated: the longest block of rows between divergence checks (block_time)


class MachineRun:
    """One run's step loop over ``n_steps`` macro steps of H (module text)."""

    def __init__(
        self,
        cosim,
        commands: Commands,
        H: float,
        n_steps: int,
        scheme,
        strategy,
        *,
        writer=None,
        progress=None,
        block_steps: int = 1000,
        keep_in_memory: bool = True,
        record_every: int = 1,
        snapshot_times: tuple[float, ...] = (),
        memory_rows: int | None = None,
        loop: str = "auto",
        timing: bool = False,
        chunk_steps: int = CHUNK_STEPS,
        block_time: float = BLOCK_TIME,
    ) -> None:
        self.cosim, self.commands, self.H, self.n_steps = cosim, commands, H, n_steps
        self.scheme, self.strategy = scheme, strategy
        self.writer, self.progress, self.record_every, self.timing = writer, progress, record_every, timing
        self.chunk_steps = chunk_steps
        self.t0 = float(cosim.sim.t)
        self.names = cosim.commands
        self.sim, self.slave, self.system = cosim.sim, cosim.slave, cosim.system
        if cosim.interpolates:
            # zero first (the FMU keeps a derivative until it is sent again, also from an
            # earlier run); a refusal shows here, before any step
            self.slave.input_derivatives[:] = 0.0
            self.slave.set_input_derivatives()
        self.state = state = LoopState(cosim, scheme, H)
        cosim._system_state = state  # the mechanics' stroke signals of the connections
        self._layout(state.z_save.size)
        # rows are checked and flushed per block: at most every BLOCK_TIME simulated, so a
        # large macro step still stops soon after a pressure leaves its range; a block is also
        # one call of the compiled loop, long enough that the per-block Python is small
        self.block_steps = max(1, min(block_steps, int(block_time / (H * record_every))))
        self.block = np.empty((self.block_steps, self.nc))
        self.block_k = np.zeros(self.block_steps, dtype=np.intp)  # macro-step index of each row
        self.kept = RowKeeper(self.nc, memory_rows) if keep_in_memory else None
        self.p_min, self.p_max = cosim.pressure_limits()
        self.energy = InterfaceEnergy(cosim, strategy, self.cols, H, record_every, state)
        self.trace: StepErrorTrace | None = StepErrorTrace(self.energy, strategy, H, interface_stiffness(cosim))
        self.oil = OilBalance(self.slave)
        self.books = EnergyBooks(self.slave)
        self.error: DivergenceError | None = None
        self.snapshots: list[tuple[float, dict, dict]] = []
        self.snap_steps = sorted({min(n_steps, max(0, int(round((s - self.t0) / H)))) for s in snapshot_times})
        self.out = self.slave.outputs
        self._row_slices = (
            slice(self.o_z, self.o_zd),
            slice(self.o_zd, self.o_x),
            slice(self.o_x, self.o_v),
            slice(self.o_v, self.o_F),
            slice(self.o_F, self.o_c),
            slice(self.o_s, None),
        )
        self._out_head = self.out[: self.o_c - self.o_F]  # forces and recorded outputs (a view)
        self.compiled = self._compiled_loop(loop)
        cosim.loop_used = "compiled" if self.compiled is not None else "python"
        self.steps = self.compiled_steps if self.compiled is not None else self.python_steps
        # fmi2Discard (FMI 2.0.4 4.2.3): with fmi2Terminated the run ends cleanly at the last
        # step both sides completed; otherwise an FMU that can be rolled back has the step
        # redone shorter (StepRedo), else the run stops there naming the FMU, call and time
        # (not with extra FMUs: their states are not rolled back with the hydraulics')
        self.redo = (
            StepRedo(cosim, state)
            if getattr(self.slave, "can_rollback", False)
            and getattr(self.slave, "state_slots", 1) > 1
            and takes_shorter_steps(self.slave)
            and self.system is None
            else None
        )
        if self.redo is not None and self.compiled is not None:
            self.compiled.take_rollback_points(self.redo)  # at every step's start, as stepwise_guarded_steps
        self.ended: StepDiscarded | None = None
        self.k_done = 0
        self.k_flushed = 0  # the macro step of the last row written
        self.n_in_block = 0

    def _layout(self, n_dof: int) -> None:
        """The column offsets of a results row."""
        na = self.cosim.n_act
        self.cols = self.cosim.columns()
        self.nc = len(self.cols)
        self.o_z, self.o_zd = 1, 1 + n_dof
        self.o_x = 1 + 2 * n_dof
        self.o_v, self.o_F = self.o_x + na, self.o_x + 2 * na
        self.o_c = self.o_F + na + len(self.cosim.record)  # forces and recorded outputs: one copy of the FMU buffer
        self.o_s = self.o_c + len(self.names)  # the extra FMUs' outputs (a system of FMUs)

    def _compiled_loop(self, loop: str):
        """The compiled loop where it applies (``loop`` 'auto' or 'compiled'), else None."""
        if self.system is not None and loop == "compiled":
            raise CosimError(
                "a machine with further FMUs ([[cosim.fmus]]) runs in the Python loop; use loop='python' or 'auto'"
            )
        # the compiled loop exchanges with one FMU: a system of FMUs runs the Python steps
        if loop == "python" or self.system is not None:
            return None
        from cosim.stepping import compiled_loop

        if compiled_loop.available(self.cosim, self.strategy):
            return compiled_loop.CompiledLoop(
                self.cosim,
                self.state,
                self.strategy,
                self.block,
                self.block_k,
                {
                    "z": self.o_z,
                    "zd": self.o_zd,
                    "x": self.o_x,
                    "v": self.o_v,
                    "F": self.o_F,
                    "n_outputs": self.o_c - self.o_F,
                },
                timing=self.timing,
            )
        if loop == "compiled":
            raise CosimError(compiled_loop.unavailable(self.cosim, self.scheme.name))
        return None

    # ---- rows -----------------------------------------------------------------
    def time_at(self, k) -> float:
        """The time of macro step k, equal to (t0 + H * np.arange(...))[k]."""
        return float(self.t0 + self.H * np.float64(k))

    def steps_in(self, simulated: float) -> int:
        """The macro steps that make ``simulated`` seconds from t0."""
        return int(round(simulated / self.H))

    def command_chunk(self, k):
        """The commands of the steps k … k + chunk_steps (one more than the loop uses,
        for the row recorded after the last step of the chunk)."""
        t = self.t0 + self.H * np.arange(k, min(k + self.chunk_steps, self.n_steps) + 1)
        return self.commands.sample(self.names, t) if self.names else np.zeros((t.size, 0))

    def fill_row(self, row) -> None:
        # time and commands are filled per block from the precomputed arrays (finish)
        s = self.state
        z, zd, x, v, F, rest = self._row_slices
        row[z] = s.z
        row[zd] = s.zd
        row[x] = s.x
        row[v] = s.xd
        row[F] = self._out_head
        if self.system is not None:
            row[rest] = self.system.record_values()

    def add_row(self, k_done: int) -> None:
        """The row after step ``k_done`` when it is recorded (every record_every-th, and the last)."""
        if k_done % self.record_every == 0 or k_done == self.n_steps:
            self.fill_row(self.block[self.n_in_block])
            self.block_k[self.n_in_block] = k_done
            self.n_in_block += 1

    def finish(self, n: int) -> None:
        # times and commands of the block's rows (a block may span command chunks)
        t_rows = self.t0 + self.H * self.block_k[:n]
        self.block[:n, 0] = t_rows
        if self.names:
            self.block[:n, self.o_c : self.o_s] = self.commands.sample(self.names, t_rows)

    def check_block(self) -> DivergenceError | None:
        self.finish(self.n_in_block)
        rows = self.block[: self.n_in_block]
        e = self.cosim.check_rows(rows, self.cols, self.p_min, self.p_max)
        # the interface energy over the rows before any bad one: the earlier stop wins
        good = rows if e is None or e.row is None else rows[: e.row]
        return self.cut(self.energy.check(good, good[:, 0]) or e)

    def cut(self, e: DivergenceError | None) -> DivergenceError | None:
        """The run ends at the last good row: the block keeps the rows before the first bad one
        (nothing after it is written) and the run's length is that row's time."""
        if e is None or e.row is None:
            return e
        self.n_in_block = min(self.n_in_block, e.row)
        self.k_done = int(self.block_k[self.n_in_block - 1]) if self.n_in_block else self.k_flushed
        return self.explain(e)

    def explain(self, e: DivergenceError) -> DivergenceError:
        """The error with where it showed (the FMU or the mechanics) and its likely cause."""
        name = getattr(self.slave, "path", None)
        fmu = name.name if name is not None else "the FMU"
        where = (
            f"FMU {fmu}"
            if e.variable in self.cosim.output_names or e.variable.endswith(".force")
            else "the system's FMUs"
            if self.system is not None and e.variable in self.system.record
            else "the mechanics"
        )
        limit = self.cosim.stable_step
        # the actuator the variable belongs to (its pressures, stroke, rate or force), if any
        owner = next(
            (
                a.actuator
                for a in self.cosim.binding.actuators
                if e.variable in a.pressures or e.variable.split(".")[0] == a.actuator
            ),
            None,
        )
        too_long = [
            r
            for r in (limit or {}).get("actuators", ())
            if self.H > r["stable_step_s"] and (owner is None or r["name"] == owner)
        ]
        if e.variable in self.names:
            where, cause = "the input", "a command that is not a finite number (check the input file or signal)"
        elif e.variable.endswith(".energyResidual"):
            where = f"the coupling of actuator {owner}"
            cause = (
                too_long_cause(self.H, too_long)
                if too_long
                else "the explicit coupling creates or destroys energy at this interface (a macro step too long "
                "for its stiffness and damping); try a shorter macro step or --interface-jacobian on"
            )
        elif too_long:
            cause = too_long_cause(self.H, too_long)
        elif e.variable in self.cosim.pressure_names and e.value < self.p_min:
            cause = "a chamber emptied (cavitation): the load outran the pump, or the valve opened against it"
        elif e.variable in self.cosim.pressure_names:
            cause = (
                "a pressure above relief: a blocked motion (end stop, closed valve) or a load the circuit cannot hold"
            )
        else:
            cause = "an unstable exchange or a mechanics step that failed; try a shorter macro step"
        out = DivergenceError(f"{e} in {where}; likely cause: {cause}", e.time, e.variable, e.value, e.row)
        out.details = {"time_s": e.time, "variable": e.variable, "value": e.value, "in": where, "cause": cause}
        if getattr(e, "interface", None):
            out.details["interface"] = e.interface
        return out

    def flush(self) -> None:
        if self.n_in_block:
            self.k_flushed = int(self.block_k[self.n_in_block - 1])
            self.energy.add(self.block[: self.n_in_block])
            if self.trace is not None:  # the steps the energy books have just read, shared
                self.trace.add(self.block[: self.n_in_block], self.energy.last_steps)
        self.cosim._flush(self.block, self.n_in_block, self.writer, self.kept)
        self.n_in_block = 0

    # ---- steps ----------------------------------------------------------------
    def python_steps(self, k0: int, k_end: int, cmd) -> None:
        """The reference loop: the strategy's Python step, rows as the compiled loop writes them."""
        step, state, record_every, n_steps = self.strategy.step, self.state, self.record_every, self.n_steps
        block, block_k, fill_row, block_steps = self.block, self.block_k, self.fill_row, self.block_steps
        t_list = (self.t0 + self.H * np.arange(k0, k_end)).tolist()
        n, k_done = self.n_in_block, self.k_done
        try:
            for k in range(k0, k_end):
                step(state, t_list[k - k0], cmd[k - k0])
                k_done = k + 1
                if k_done % record_every == 0 or k_done == n_steps:
                    fill_row(block[n])
                    block_k[n] = k_done
                    n += 1
                    if n == block_steps:
                        return
        finally:  # also when a step raised: the steps and rows made count
            self.k_done, self.n_in_block = k_done, n

    def compiled_steps(self, k0: int, k_end: int, cmd) -> None:
        try:
            self.compiled.steps(self.t0, k0, k_end, self.n_steps, self.record_every, cmd[: k_end - k0], self.n_in_block)
        finally:
            # also when the call raised or a Ctrl-C landed around it: what C completed counts
            done, self.n_in_block = self.compiled.progress()
            self.k_done = k0 + done

    def redo_shorter(self, k: int) -> None:
        """Macro step k again from the rollback point at its start, as 2, 4, … sub-steps
        of the scheme's Python step; its row as the loops write it. A sub-step after the first
        may be rolled back to that point, before its own start: it gets
        noSetFMUStatePriorToCurrentPoint = fmi2False (the first, from the point itself, fmi2True)."""
        H, state, names = self.H, self.state, self.names
        t_k = self.time_at(k)
        for level in range(1, MAX_STEP_HALVINGS + 1):
            n = 2**level
            h = H / n
            t_sub = t_k + h * np.arange(n)
            cmd_sub = self.commands.sample(names, t_sub) if names else np.zeros((n, 0))
            state.H, state.inv_H = h, 1.0 / h
            try:
                for j in range(n):
                    if j == 1:
                        self.slave.keep_state(1)
                    self.strategy.step(state, float(t_sub[j]), cmd_sub[j])
            except StepDiscarded as d:
                self.slave.release_state(1)
                self.redo.restore()
                if d.terminated:
                    raise
                if level == MAX_STEP_HALVINGS:
                    log = getattr(self.slave, "log", None)
                    raise CosimError(
                        f"FMU {d.fmu}: fmi2DoStep from t = {t_k:.6g} s returned Discard for the macro step "
                        f"of {H:g} s and again when redone as 2, 4, … {n} steps (h = {h:g} s)"
                        + (f"; last FMU message: {log[-1]}" if log else "")
                    ) from None
                continue
            finally:
                state.H, state.inv_H = H, 1.0 / H
            self.slave.release_state(1)
            self.redo.redone += 1
            self.k_done = k + 1
            self.add_row(self.k_done)
            return

    def guarded_steps(self, k0: int, k_end: int, cmd) -> None:
        """``steps`` with the redo's rollback point at the start of every step (FMI 2.0.4 4.2.3:
        restoring it restores the current communication point, never an earlier one, so every
        step keeps noSetFMUStatePriorToCurrentPoint = fmi2True): a discarded step (not
        terminated) is redone shorter from its own start. The compiled loop takes the point
        itself (CompiledLoop.take_rollback_points), the Python loop here step by step."""
        redo = self.redo
        if redo is None:
            return self.steps(k0, k_end, cmd)
        if self.compiled is None:
            return self.stepwise_guarded_steps(k0, k_end, cmd)
        try:
            self.steps(k0, k_end, cmd)
        except StepDiscarded as d:
            if d.terminated:
                raise
            redo.restore()  # the point of the failing step, k_done: the rows before it are kept
            self.redo_shorter(self.k_done)

    def stepwise_guarded_steps(self, k0: int, k_end: int, cmd) -> None:
        """The Python loop's rollback points: one at the start of every step, released at once
        (the FMU is not told to keep it: restoring it goes back to the step's own start)."""
        redo = self.redo
        for k in range(k0, k_end):
            redo.save(self.n_in_block)
            self.slave.release_state(1)
            try:
                self.steps(k, k + 1, cmd[k - k0 :])
            except StepDiscarded as d:
                if d.terminated:
                    raise
                redo.restore()
                self.n_in_block, self.k_done = redo.n_rows, k
                self.redo_shorter(k)
            if self.n_in_block == self.block_steps:
                return

    # ---- the loop -------------------------------------------------------------
    def loop(self, on_loop_end=None) -> bool:
        """Every step from the start row, rows checked and flushed per block; True when
        Ctrl-C stopped it. A failed FMU call or mechanics step ends it with ``error``."""
        interrupted = False
        self.wall0 = time.perf_counter()
        try:
            self.fill_row(self.block[0])
            self.block_k[0] = 0
            self.n_in_block = 1
            self._blocks()
        except KeyboardInterrupt:
            self.finish(self.n_in_block)
            self.flush()
            interrupted = True
        except (CosimError, SimulationError, FmuCrashed) as e:
            self._failed(e)
        finally:
            if on_loop_end is not None:
                on_loop_end()
            if self.n_in_block:
                self.finish(self.n_in_block)
                self.flush()
        return interrupted

    def _blocks(self) -> None:
        t0, n_steps, chunk = self.t0, self.n_steps, self.chunk_steps
        if 0 in self.snap_steps:
            self.snapshots.append((t0, self.sim.marker_positions(), self.sim.body_poses()))
        next_snaps = [s for s in self.snap_steps if s > 0]
        cmd, c0 = self.command_chunk(0), 0
        while self.k_done < n_steps:
            k_done = self.k_done
            if k_done >= c0 + chunk:
                cmd, c0 = self.command_chunk(k_done), k_done
            # a call ends at the command chunk's end, at a snapshot and when the block is full
            k_end = min(n_steps, c0 + chunk, next_snaps[0] if next_snaps else n_steps)
            try:
                self.guarded_steps(k_done, k_end, cmd[k_done - c0 :])
            except StepDiscarded as d:
                if not d.terminated:
                    raise
                self.ended = d  # the FMU ended the run: a finished run up to k_done
                break
            if self.n_in_block == self.block_steps:
                self.error = self.check_block()
                self.flush()
                if self.error:
                    break
                if self.progress:
                    wall = time.perf_counter() - self.wall0
                    done = self.time_at(self.k_done) - t0
                    self.progress.update(done, f"{done / max(wall, 1e-9):.0f}× real time")
            if next_snaps and self.k_done == next_snaps[0]:
                next_snaps.pop(0)
                self.snapshots.append((self.time_at(self.k_done), self.sim.marker_positions(), self.sim.body_poses()))
        else:
            self.error = self.check_block()
        if self.ended is not None:  # its rows are checked as a finished run's last block
            self.error = self.check_block()

    def _failed(self, e: Exception) -> None:
        """An FMU call or a mechanics step failed: keep what was computed, say when. The
        rows since the last check usually show the cause first (a pressure that left its
        range before the state became non-finite): name that if so."""
        self.finish(self.n_in_block)
        t_fail = self.time_at(self.k_done)
        if isinstance(e, StepDiscarded) and self.redo is None:
            why = (
                "cannot take a step of another length (canHandleVariableCommunicationStepSize=false)"
                if not takes_shorter_steps(self.slave)
                else "cannot be rolled back to redo the step shorter (canGetAndSetFMUstate=false)"
            )
            e = CosimError(f"{e}; {self.slave.path.name} {why}; {e.log}")
        elif isinstance(e, StepDiscarded):
            e = CosimError(f"{e}; {e.log}")
        if isinstance(e, FmuCrashed):  # a dead FMU says why itself
            self.error = e
            self.flush()
            return
        self.error = self.cut(
            self.cosim.check_rows(self.block[: self.n_in_block], self.cols, self.p_min, self.p_max)
        ) or DivergenceError(
            f"stopped at t = {t_fail:.6g} s: {e}", t_fail, "fmu" if isinstance(e, CosimError) else "mechanics", math.nan
        )
        self.flush()

    # ---- the result -----------------------------------------------------------
    def run(self, result_type, on_loop_end=None, ignored=()):
        """The loop, then its result (``result_type``: cosim.stepping.master.RunResult);
        RunInterrupted (carrying it) after a Ctrl-C."""
        interrupted = self.loop(on_loop_end)
        wall = time.perf_counter() - self.wall0
        kept, cosim, H = self.kept, self.cosim, self.H
        data = kept.data() if kept is not None else np.zeros((0, self.nc))
        simulated = self.time_at(self.k_done) - self.t0
        if interrupted and getattr(cosim, "_last_row_time", None) is not None:
            # Ctrl-C can land between a step and its row: the run is what its rows say
            simulated = min(simulated, cosim._last_row_time - self.t0)
            self.k_done = self.steps_in(simulated)
        summary = cosim.summarize(
            self.cols,
            data,
            simulated,
            wall,
            self.k_done,
            H,
            self.scheme.name,
            self.commands,
            self.error,
            extremes=(kept.maxima, kept.minima) if kept is not None and kept.rows_seen else None,
        )
        summary["loop"] = cosim.loop_used
        summary["energy"] = merge(self.energy.summary(), self.books.summary())
        summary["oil"] = self.oil.summary()
        if self.trace is not None:
            summary["macro_step_error"] = self.trace.summary()
        self._summarize(summary, ignored)
        if kept is not None:
            summary["rows_recorded"] = kept.rows_seen
            summary["rows_in_memory"] = int(data.shape[0])
        result = result_type(self.cols, data, summary, error=self.error, snapshots=self.snapshots)
        if interrupted:
            summary["stopped"] = f"interrupted at t = {self.t0 + simulated:.6g} s"
            raise RunInterrupted(result)
        return result

    def _summarize(self, summary: dict, ignored) -> None:
        """The summary's entries of the system, the redone steps, the FMU's end and the split."""
        system, cosim = self.system, self.cosim
        if system is not None:
            summary["fmus"] = {x.name: str(x.slave.path) for x in system.extras}
            summary["connections"] = [c.text for c in cosim.binding.connections]
            if system.fed_commands:
                summary["connected_commands"] = dict(system.fed_commands)
                summary["input"] += (
                    "; "
                    + ", ".join(f"{v} from {src}" for v, src in system.fed_commands.items())
                    + " (connections, not from the input"
                    + (f": its {', '.join(ignored)} unused)" if ignored else ")")
                )
        if getattr(self.error, "details", None):  # (an FmuCrashed has none: it says why itself)
            summary["divergence"] = dict(self.error.details)
        if self.cosim.stable_step is not None:
            summary["stable_step"] = self.cosim.stable_step
        if self.redo is not None and self.redo.redone:
            summary["redone_steps"] = self.redo.redone  # discarded macro steps redone in shorter steps
        ended = self.ended
        if ended is not None and self.error is None:
            # a finished run that the FMU ended: said as such, not as a divergence
            at = ended.last_time if ended.last_time is not None else ended.time
            log = getattr(self.slave, "log", None)
            reason = log[-1][len("[Discard] ") :] if log and log[-1].startswith("[Discard] ") else ""
            summary["stopped"] = str(ended) + (f": {reason}" if reason else "")
            summary["fmu_terminated_s"] = float(at)
        if self.timing and self.compiled is not None and self.k_done:
            summary["split_us"] = {
                "fmu": 1e6 * self.compiled.L.fmu_seconds / self.k_done,
                "mechanics": 1e6 * self.compiled.L.mechanics_seconds / self.k_done,
            }


def too_long_cause(H: float, too_long: list) -> str:
    """The cause of a divergence at a macro step above the stable-step estimate."""
    r = min(too_long, key=lambda r: r["stable_step_s"])
    return (
        f"the macro step {H:g} s exceeds the estimated stable step {r['stable_step_s']:.3g} s "
        f"of the explicit coupling at actuator {r['name']} (docs/reliability.md); "
        f"use --macro-step {r['stable_step_s'] / 2:.2g} or shorter"
    )


def takes_shorter_steps(slave) -> bool:
    """The FMU may be stepped with another communication step than the run's (a redo halves it):
    canHandleVariableCommunicationStepSize of a Co-Simulation FMU; a Model Exchange FMU, which
    the master integrates, and the master's own stand-ins always may."""
    md = getattr(slave, "model_description", None)
    cs = getattr(md, "coSimulation", None)
    if cs is None or getattr(slave, "model_exchange", False):
        return True
    return bool(getattr(cs, "canHandleVariableCommunicationStepSize", True))


class StepRedo:
    """The rollback point from which a macro step that the FMU discarded (fmi2Discard, not
    terminated) is redone shorter: the FMU state (its slot 1, FMI 2.0.4 4.2.3: "redoing a
    step is only possible if the FMU state has been recorded at the beginning of the
    current (failed) step"), the mechanics' state and the coupling's memory (strokes,
    rates, forces at t_k and t_k−1, the FMU's outputs), and the rows in the block then.
    ``save`` takes it in Python; the compiled loop takes it into the same arrays
    (``mechanics_arrays``, ``coupling_arrays``) at the start of each of its steps."""

    def __init__(self, cosim, state) -> None:
        self.slave, self.sim = cosim.slave, cosim.sim
        self._live = (state.x, state.xd, state.F_k, state.F_km1, state.xd_k, cosim.slave.outputs, state.D, state.w_k)
        self._live += (state.w_km1, state.mech_work)
        self._saved = tuple(np.array(a) for a in self._live)
        self._z, self._zd = np.array(self.sim.z), np.array(self.sim.zd)
        self._t = np.array([float(self.sim.t)])
        self.n_rows = 0
        self.redone = 0

    def mechanics_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Where the point keeps the mechanics' z, zd and t."""
        return self._z, self._zd, self._t

    def coupling_arrays(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """(live, saved) of the coupling's memory, each a contiguous float array."""
        return [(live, saved) for live, saved in zip(self._live, self._saved, strict=True) if live.size]

    def save(self, n_rows: int) -> None:
        self.slave.save_state(1)
        for saved, live in zip(self._saved, self._live, strict=True):
            saved[:] = live
        self._z[:] = self.sim.z
        self._zd[:] = self.sim.zd
        self._t[0] = self.sim.t
        self.n_rows = n_rows

    def restore(self) -> None:
        self.slave.restore_state(1)
        self.sim.set_state(self._z, self._zd, float(self._t[0]))
        for saved, live in zip(self._saved, self._live, strict=True):
            live[:] = saved
