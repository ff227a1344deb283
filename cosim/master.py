"""The co-simulation master: the multibody mechanics (RK4, seed 001) coupled with
an FMI 2.0 Co-Simulation FMU of the hydraulics through a macro step H.

Per macro step t_k → t_k+1 = t0 + (k+1)·H the FMU receives each cylinder's
stroke x = L − L_closed and rate, and the valve commands; it returns the rod
forces (and pressures). The schemes (``Scheme``):

* coupling "jacobi": both sides start from t_k data — the FMU gets x_k and the
  rate ẋ_k, the mechanics the forces known at t_k. Both steps are independent.
* coupling "gauss-seidel": the mechanics step first; the FMU then gets x_k and
  the secant rate (x_k+1 − x_k)/H, so the cylinder the FMU moves linearly over
  the step (issue 2: x(t) = x_k + v·(t − t_k)) ends exactly where the mechanics
  put it. When the FMU declares canInterpolateInputs, the rate input also gets
  its time-derivative a = (ẋ_k+1 − ẋ_k)/H (fmi2SetRealInputDerivatives, order 1,
  one batched call), and the rate sent is the secant minus aH/2: the FMU moves the
  cylinder as x_k + v τ + a τ²/2, still ending at x_k+1, with its rate going from
  ≈ ẋ_k to ≈ ẋ_k+1 (O(H²)) instead of being held. Why: everything the FMU
  evaluates at the rate (the cylinder friction in its force output, dV/dt in the
  chamber pressures) is then at the right time; with the rate held the friction
  in F_k is that of t_k−1/2, half a step behind the pressure part, an O(H) force
  error that makes every scheme first order (measured: README.md, "Coupling schemes and the default").
  Jacobi sends ẋ_k before the mechanics step and has no ẋ_k+1 to interpolate to.
* forces "hold": the mechanics use F_k over the step (zero-order hold).
  forces "extrapolate": the linear extrapolant of F_k−1, F_k at the step
  midpoint, 1.5·F_k − 0.5·F_k−1, held over the step (second order for a force
  held constant inside one RK4 step).
* corrections n ≥ 1: after the step, roll back both sides (FMU state
  save/restore) and redo it with the forces (F_k + F_k+1)/2 (trapezoidal in the
  forces) and the secant rate (and rate derivative) of the corrected motion; the
  FMU state restore brings back the derivative saved at t_k, so it is sent again.
* gauss-seidel/extrapolate holds F_k instead for an actuator whose rate changed
  sign from t_k−1 to t_k: the cylinder friction jumps through its tanh band at a
  reversal, and a slope taken across it overshoots (measured on the crane under a
  5 Hz valve sine: 0.448 instead of 0.513 bar at 1 ms; in the step response the
  start from rest is such a crossing, 2 ms: 0.015 instead of 0.042 bar).

All loops keep Python to the batched exchange: one fmi2SetReal (and, interpolating,
one fmi2SetRealInputDerivatives), one fmi2DoStep, one fmi2GetReal and one compiled
RK4 step of the mechanics per macro step.
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .binding import Binding
from .errors import CosimError, DivergenceError, RunInterrupted
from .multibody import SimulationError
from .inputs import Commands
from .progress import Progress
from .results import ResultsWriter, RowKeeper

CHUNK_STEPS = 8192   # macro steps whose times and commands are sampled at once (run)

COUPLINGS = ("jacobi", "gauss-seidel")
FORCE_RULES = ("hold", "extrapolate")


@dataclass(frozen=True)
class Scheme:
    coupling: str = "gauss-seidel"
    forces: str = "extrapolate"
    corrections: int = 0

    def __post_init__(self):
        if self.coupling not in COUPLINGS:
            raise CosimError(f"scheme coupling {self.coupling!r} unknown; allowed: {', '.join(COUPLINGS)}")
        if self.forces not in FORCE_RULES:
            raise CosimError(f"scheme forces {self.forces!r} unknown; allowed: {', '.join(FORCE_RULES)}")
        if not (isinstance(self.corrections, int) and 0 <= self.corrections <= 5):
            raise CosimError(f"scheme corrections {self.corrections!r} out of range (allowed: 0 … 5)")

    @property
    def name(self) -> str:
        s = f"{self.coupling}/{self.forces}"
        return s + (f"+{self.corrections} correction{'s' if self.corrections > 1 else ''}" if self.corrections else "")

    @classmethod
    def parse(cls, text: str) -> "Scheme":
        """From 'COUPLING[/FORCES][+N]', e.g. 'jacobi', 'gauss-seidel/hold', 'gauss-seidel/extrapolate+1'."""
        if isinstance(text, Scheme):
            return text
        body, _, corr = text.partition("+")
        coupling, _, forces = body.partition("/")
        try:
            n = int(corr) if corr else 0
        except ValueError:
            raise CosimError(f"scheme {text!r}: corrections after '+' must be a whole number") from None
        return cls(coupling.strip(), (forces or "extrapolate").strip(), n)


DEFAULT_SCHEME = Scheme()


@dataclass
class RunResult:
    """What a run computed: the recorded columns (SI), the summary and where files went."""
    columns: list[str]
    data: np.ndarray
    summary: dict
    output_dir: Path | None = None
    files: dict[str, Path] = field(default_factory=dict)
    error: DivergenceError | None = None
    snapshots: list[tuple[float, dict, dict]] = field(default_factory=list)  # (t, markers, body poses)

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.data[:, self.columns.index(name)]
        except ValueError:
            raise KeyError(f"no column {name!r}; columns: {', '.join(self.columns)}") from None

    @property
    def time(self) -> np.ndarray:
        return self["time"]


class CoSimulation:
    """A multibody Simulator bound to an FmuSlave by a Binding (the [cosim] table)."""

    def __init__(self, model, binding: Binding, slave, simulator=None):
        from .multibody import Simulator

        self.model = model
        self.binding = binding
        self.slave = slave
        self.sim = simulator if simulator is not None else Simulator(model)
        # each bound drive's position in the mechanics' drive arrays (sim.drive_forces,
        # drive_positions, drive_rates): a cylinder's actuator index, or n_actuators + the
        # coordinate index of a motor's revolute joint; the FMU's stroke input is
        # position − closed length (0 for a motor: its angle)
        self.actuator_index = np.array([model.drive_index(joint=a.joint) if a.rotary
                                        else model.drive_index(actuator=a.actuator)
                                        for a in binding.actuators], dtype=int)
        self.closed_length = np.array([0.0 if a.rotary else model.actuators[i].closed_length
                                       for a, i in zip(binding.actuators, self.actuator_index)], float)
        self.n_act = len(binding.actuators)
        self.commands = binding.command_names
        # Every name of the binding must exist in the FMU with the right causality (clear error otherwise).
        for a in binding.actuators:
            for name, role, caus in ((a.stroke, "input", ("input",)), (a.rate, "input", ("input",)),
                                     (a.force, "output", ("output",))):
                slave.variable(name, caus, f"{role} ({a.actuator} {'stroke' if name == a.stroke else 'rate' if name == a.rate else 'force'})")
            if a.command:
                slave.variable(a.command, ("input",), f"input ({a.actuator} valve command)")
            if a.stroke_parameter:
                slave.variable(a.stroke_parameter, ("parameter",), f"parameter ({a.actuator} stroke)")
            for p in a.pressures:
                slave.variable(p, ("output", "local"), f"output ({a.actuator} pressure)")
            if a.equilibrium:
                for p in (a.equilibrium.push, a.equilibrium.pull):
                    if p:
                        slave.variable(p, ("parameter",), f"parameter ({a.actuator} initial pressure)")
                if isinstance(a.equilibrium.other, str):
                    slave.variable(a.equilibrium.other, ("parameter",), f"parameter ({a.actuator} other chamber)")
        for name in binding.parameters:
            slave.variable(name, ("parameter",), "parameter (binding parameters)")
        if binding.record is not None:
            record = list(binding.record)
            for name in record:
                slave.variable(name, ("output", "local"), "output (record)")
        else:
            record = [v.name for v in slave.model_description.modelVariables
                      if v.causality == "output" and v.type == "Real"]
        forces = [a.force for a in binding.actuators]
        self.record = [r for r in record if r not in forces]
        self.pressure_names = [p for a in binding.actuators for p in a.pressures]
        extra = [p for p in self.pressure_names if p not in self.record]
        # Output buffer layout: forces first (contiguous slice for the mechanics), then the rest.
        self.output_names = forces + self.record + extra
        self.input_names = ([a.stroke for a in binding.actuators] + [a.rate for a in binding.actuators]
                            + self.commands)
        slave.bind(self.input_names, self.output_names)
        self.pressure_index = [self.output_names.index(p) for p in self.pressure_names]
        # FMI input interpolation (canInterpolateInputs): gauss-seidel sends the time-derivative
        # of each actuator's rate input with the step (module text)
        self.interpolates = bool(getattr(slave, "can_interpolate_inputs", False))
        if self.interpolates:
            slave.bind_input_derivatives([a.rate for a in binding.actuators])
        self.initial_parameters: dict[str, float] = {}
        self.static_forces = None

    # ---- start ------------------------------------------------------------
    def parameter_value(self, ref, parameters: dict) -> float:
        """A binding value that is a number or the name of an FMU parameter: the value set
        in ``parameters`` if there, else the FMU's start value."""
        if isinstance(ref, str):
            return float(parameters.get(ref, self.slave.start_value(ref)))
        return float(ref)

    def start(self, z0=None, parameters: dict | None = None, equilibrium: bool = True) -> None:
        """Put the crane at rest at z0 (default: the model's initial pose) and initialize the
        FMU so that its initial cylinder forces equal the static forces that hold that pose.

        Equilibrium (issue 4: a consistent start, no jump): the actuator forces that
        hold z0 at rest come from the mechanics (static_actuator_forces); for each
        actuator the binding names the chamber-pressure parameter solved for that force
        (push side when it pushes, pull side when it pulls) and the value given to the
        other chamber. The FMU's force is affine in the solved pressure (F = p_A·A_A −
        p_B·A_B at rest), so a secant iteration on the FMU's own initial force output is
        exact after two evaluations and needs no knowledge of the FMU's formulas; a third
        initialization verifies it and is kept."""
        sim = self.sim
        z0 = np.array(self.model.initial_z if z0 is None else z0, float)
        sim.set_state(z0, np.zeros_like(z0), 0.0)
        params = dict(self.binding.parameters)
        for a, i in zip(self.binding.actuators, self.actuator_index):
            if a.stroke_parameter:
                params[a.stroke_parameter] = float(self.model.actuators[i].stroke)
        params.update(parameters or {})
        L, _ = sim.drive_positions_rates()
        x0 = np.asarray(L)[self.actuator_index] - self.closed_length
        for a, x, i in zip(self.binding.actuators, x0, self.actuator_index):
            if a.rotary:
                continue   # a motor's angle has no stroke range
            stroke = float(self.model.actuators[i].stroke)
            if not (-1e-9 <= x <= stroke + 1e-9):
                raise CosimError(f"{self.binding.source}: actuator {a.actuator!r} starts at stroke {x:.4g} m, "
                                 f"outside its range 0 … {stroke:g} m (check initial_z and closed_length)")
        self._x0 = x0
        solve = {}
        if equilibrium and any(a.equilibrium for a in self.binding.actuators):
            # actuators, then the motors' joints: drive_index order for the bound ones
            motors = [a.joint for a in self.binding.actuators if a.rotary]
            held = np.asarray(sim.static_actuator_forces(z0, joints=motors), float)
            na_model = len(self.model.actuators)
            F_static = np.array([held[na_model + motors.index(a.joint)] if a.rotary else held[i]
                                 for a, i in zip(self.binding.actuators, self.actuator_index)], float)
            self.static_forces = F_static
            for j, a in enumerate(self.binding.actuators):
                eq = a.equilibrium
                if eq is None:
                    continue
                if F_static[j] >= 0 or eq.pull is None:
                    unknown, other = eq.push, eq.pull
                else:
                    unknown, other = eq.pull, eq.push
                if other and eq.other is not None:
                    params[other] = self.parameter_value(eq.other, params)
                solve[j] = unknown
        if not solve:
            self._initialize(params)
            self.initial_parameters = params
            return
        target = self.static_forces
        guess = {j: self.parameter_value(name, params) for j, name in solve.items()}
        p_prev, F_prev = None, None
        for iteration in range(8):
            trial = dict(params)
            trial.update({solve[j]: guess[j] for j in solve})
            F = self._initialize(trial)
            err = {j: F[j] - target[j] for j in solve}
            scale = max(1.0, float(np.max(np.abs(target))))
            if all(abs(e) <= 1e-7 * scale for e in err.values()):
                self.initial_parameters = trial
                return
            new = {}
            for j in solve:
                if p_prev is None or F_prev[j] == F[j]:
                    # first probe: a 10 bar change of the unknown pressure
                    new[j] = guess[j] + (10e5 if err[j] < 0 else -10e5)
                else:
                    slope = (F[j] - F_prev[j]) / (guess[j] - p_prev[j])
                    new[j] = guess[j] - err[j] / slope
            p_prev, F_prev = dict(guess), F.copy()
            guess = new
            self.slave.reset()
        raise CosimError(f"{self.binding.source}: could not find initial pressures that hold the start pose "
                         f"(static forces {target} N, FMU forces {F} N)")

    def pressure_limits(self) -> tuple[float, float]:
        """(cavitation floor, relief + margin) in Pa from the binding's [cosim.limits] and the
        start parameters; the divergence checks of every run of this machine use them."""
        lim = self.binding.limits
        p_min = self.parameter_value(lim.min_pressure, self.initial_parameters)
        p_max = (self.parameter_value(lim.relief_pressure, self.initial_parameters) + lim.pressure_margin
                 if lim.relief_pressure is not None else math.inf)
        return p_min, p_max

    def _initialize(self, params: dict) -> np.ndarray:
        s = self.slave
        s.set_parameters(params)
        na = self.n_act
        s.inputs[:na] = self._x0
        s.inputs[na:2 * na] = 0.0
        s.inputs[2 * na:] = 0.0
        s.initialize(0.0)
        return np.array(s.outputs[:na])

    # ---- run --------------------------------------------------------------
    def columns(self) -> list[str]:
        names = list(self.model.coordinate_names)
        acts = [a.actuator for a in self.binding.actuators]
        return (["time"] + names + [f"{n}.rate" for n in names]
                + [f"{a}.stroke" for a in acts] + [f"{a}.strokeRate" for a in acts]
                + [f"{a}.force" for a in acts] + self.record + list(self.commands))

    def run(self, commands: Commands, duration: float, macro_step: float, scheme: Scheme = DEFAULT_SCHEME,
            writer: ResultsWriter | None = None, progress: Progress | None = None,
            block_steps: int = 200, keep_in_memory: bool = True, record_every: int = 1,
            snapshot_times: tuple[float, ...] = (), memory_rows: int | None = None,
            on_loop_end=None) -> RunResult:
        """Run for ``duration`` s at macro step H. Every recorded row goes to ``writer``;
        in memory (the RunResult) stay all rows, or with ``memory_rows`` at most that many
        (every n-th: cosim.results.RowKeeper; the summary's peaks stay exact). The times
        and commands are made per chunk of CHUNK_STEPS steps: memory is flat in the run length.
        ``on_loop_end()`` is called as soon as the step loop ends (however it ends): from then
        on a Ctrl-C should wait for the results to be written (cosim.results.deferred_interrupt)."""
        H = float(macro_step)
        duration = float(duration)
        self._last_row_time = None  # time of the last row flushed (an interrupted run ends there)
        if not (math.isfinite(H) and H > 0):
            raise CosimError(f"macro step {H:g} s must be > 0")
        if not (math.isfinite(duration) and duration > 0):
            raise CosimError(f"duration {duration:g} s must be > 0")
        if H > duration:
            raise CosimError(f"macro step {H:g} s is larger than the run ({duration:g} s); "
                             f"allowed: 0 < macro step ≤ duration")
        if not (isinstance(record_every, int) and record_every >= 1):
            raise CosimError(f"record_every {record_every!r} must be a whole number ≥ 1")
        scheme = Scheme.parse(scheme) if isinstance(scheme, str) else scheme
        if scheme.corrections and not self.slave.can_rollback:
            raise CosimError(f"scheme {scheme.name} rolls the FMU back, but {self.slave.path.name} "
                             f"cannot get and set its state (canGetAndSetFMUstate=false)")
        n_steps = int(round(duration / H))
        if abs(n_steps * H - duration) > 1e-9 * duration:
            n_steps = int(math.ceil(duration / H - 1e-9))
        t0 = float(self.sim.t)
        names = self.commands

        def time_at(k):  # the time of macro step k, equal to (t0 + H * np.arange(...))[k]
            return float(t0 + H * np.float64(k))

        def command_chunk(k):
            """(times, commands) of the steps k … k + CHUNK_STEPS (one more than the loop uses,
            for the row recorded after the last step of the chunk)."""
            t = t0 + H * np.arange(k, min(k + CHUNK_STEPS, n_steps) + 1)
            return t, (commands.sample(names, t) if names else np.zeros((t.size, 0)))

        times, cmd = command_chunk(0)
        c0, c_next = 0, CHUNK_STEPS

        sim, slave = self.sim, self.slave
        na = self.n_act
        idx = self.actuator_index
        contiguous = bool(np.all(idx == np.arange(idx[0], idx[0] + na))) if na else True
        act = slice(int(idx[0]), int(idx[0]) + na) if contiguous else idx
        closed = self.closed_length
        u_in = slave.inputs
        x_in, v_in, c_in = u_in[:na], u_in[na:2 * na], u_in[2 * na:]
        out = slave.outputs
        F_out = out[:na]
        F_applied = sim.drive_forces  # writable view into the mechanics (actuators, joint drives)
        F_mech = F_applied[act] if contiguous else np.empty(na)  # view: writes go to the mechanics
        scatter = not contiguous
        F_k = np.array(F_out)            # forces at t_k (initial: the equilibrium forces)
        F_km1 = F_k.copy()
        # input interpolation of the rate inputs (module text): gauss-seidel only
        interpolate = self.interpolates and scheme.coupling == "gauss-seidel"
        dF = np.empty(na)
        x_k = np.empty(na)
        xd_k = np.zeros(na)              # stroke rates at t_k (a copy: xd may be a live view)
        rate_product = np.empty(na)
        reversed_rate = np.zeros(na, dtype=bool)
        dv = np.empty(na)
        if self.interpolates:
            # zero first (the FMU keeps a derivative until it is sent again, also from an
            # earlier run); a refusal shows here, before any step
            a_in = slave.input_derivatives
            a_in[:] = 0.0
            slave.set_input_derivatives()
        z_save = np.empty_like(np.asarray(sim.z))
        zd_save = np.empty_like(np.asarray(sim.zd))
        n_dof = z_save.size
        cols = self.columns()
        nc = len(cols)
        # column offsets of a results row
        o_z, o_zd = 1, 1 + n_dof
        o_x = 1 + 2 * n_dof
        o_v, o_F = o_x + na, o_x + 2 * na
        o_c = o_F + na + len(self.record)   # forces and recorded outputs: one copy of the FMU buffer
        # rows are checked and flushed per block: at most every 0.2 s simulated, so a large
        # macro step still stops soon after a pressure leaves its range
        block_steps = max(1, min(block_steps, int(0.2 / (H * record_every))))
        block = np.empty((block_steps, nc))
        block_k = np.zeros(block_steps, dtype=np.intp)  # macro-step index of each row
        kept = RowKeeper(nc, memory_rows) if keep_in_memory else None
        p_min, p_max = self.pressure_limits()
        hold = scheme.forces == "hold"
        gauss_seidel = scheme.coupling == "gauss-seidel"
        corrections = scheme.corrections
        inv_H = 1.0 / H
        step_rk4 = sim.step_rk4
        lengths_rates = sim.drive_positions_rates
        z_view, zd_view = sim.z, sim.zd
        set_inputs, do_step, get_outputs = slave.set_inputs, slave.do_step, slave.get_outputs
        set_input_derivatives = slave.set_input_derivatives if interpolate else None
        subtract, add = np.subtract, np.add
        error: DivergenceError | None = None
        snapshots: list[tuple[float, dict, dict]] = []
        snap_steps = sorted({min(n_steps, max(0, int(round((s - t0) / H)))) for s in snapshot_times})

        live = hasattr(sim, "drive_positions") and contiguous
        if live:
            # the mechanics' own buffers, refreshed in C by every step and set_state: no call
            L_live, Ld_live = sim.drive_positions[act], sim.drive_rates[act]
        x_buf = np.empty(na)

        def kinematics():
            """Stroke x and rate of each bound actuator at the current mechanical state."""
            if live:
                return subtract(L_live, closed, out=x_buf), Ld_live
            L, Ld = lengths_rates()
            return subtract(L[act], closed, out=x_buf), Ld[act]

        def interpolate_rate(xd_next):
            """Rate input and its derivative for the step: the rate changes linearly by
            ẋ_k+1 − ẋ_k, a = (ẋ_k+1 − ẋ_k)/H, and starts at the secant rate minus half that
            change, so that the FMU's stroke x_k + v τ + a τ²/2 still ends at x_k+1. Into the
            input buffers; the caller sends them."""
            subtract(xd_next, xd_k, out=dv)
            np.multiply(dv, inv_H, out=a_in)
            np.multiply(dv, 0.5, out=dv)
            subtract(v_in, dv, out=v_in)

        def fill_row(row, x, xd):
            # time and commands are filled per block from the precomputed arrays (finish)
            row[o_z:o_zd] = z_view
            row[o_zd:o_x] = zd_view
            row[o_x:o_v] = x
            row[o_v:o_F] = xd
            row[o_F:o_c] = out[:o_c - o_F]

        def finish(n):
            # times and commands of the block's rows (a block may span command chunks)
            ks = block_k[:n]
            t_rows = t0 + H * ks
            block[:n, 0] = t_rows
            if names:
                block[:n, o_c:] = commands.sample(names, t_rows)

        t_list = times.tolist()
        interrupted = False
        wall0 = time.perf_counter()
        n_in_block = 0
        k_done = 0
        try:
            x, xd = kinematics()          # one kinematics evaluation per macro step, reused
            fill_row(block[0], x, xd)
            block_k[0] = 0
            n_in_block = 1
            if 0 in snap_steps:
                snapshots.append((t0, sim.marker_positions(), sim.body_poses()))
            for k in range(n_steps):
                if k >= c_next:
                    times, cmd = command_chunk(k)
                    t_list = times.tolist()
                    c0, c_next = k, k + CHUNK_STEPS
                t = t_list[k - c0]
                x_in[:] = x
                c_in[:] = cmd[k - c0]
                if corrections:
                    x_k[:] = x
                    z_save[:] = z_view
                    zd_save[:] = zd_view
                    slave.save_state()
                # forces the mechanics use over [t_k, t_k+1]: F_k, or the linear
                # extrapolant at the step midpoint F_k + (F_k - F_k-1)/2
                if hold:
                    F_mech[:] = F_k
                else:
                    subtract(F_k, F_km1, out=dF)
                    dF *= 0.5
                    # not across a rate reversal between t_k-1 (xd_k, still last step's) and
                    # t_k: the friction jumps through its band there (module text)
                    if gauss_seidel:  # (jacobi measured: no gain, 2 ms worse)
                        np.multiply(xd, xd_k, out=rate_product)
                        np.less(rate_product, 0.0, out=reversed_rate)
                        np.copyto(dF, 0.0, where=reversed_rate)
                    add(F_k, dF, out=F_mech)
                xd_k[:] = xd
                if gauss_seidel:
                    if scatter:
                        F_applied[idx] = F_mech
                    step_rk4(H)
                    x, xd = kinematics()
                    subtract(x, x_in, out=v_in)      # secant rate: the FMU ends where the mechanics did
                    v_in *= inv_H
                    if interpolate:
                        interpolate_rate(xd)
                    set_inputs()
                    if interpolate:
                        set_input_derivatives()
                    do_step(t, H)
                else:
                    v_in[:] = xd
                    set_inputs()
                    do_step(t, H)
                    if scatter:
                        F_applied[idx] = F_mech
                    step_rk4(H)
                    x, xd = kinematics()
                get_outputs()
                for _ in range(corrections):
                    # roll both sides back; redo with trapezoidal forces and the corrected secant rate
                    add(F_out, F_k, out=dF)
                    dF *= 0.5
                    sim.set_state(z_save, zd_save, t)
                    F_mech[:] = dF
                    if scatter:
                        F_applied[idx] = F_mech
                    step_rk4(H)
                    x, xd = kinematics()
                    subtract(x, x_k, out=v_in)
                    v_in *= inv_H
                    if interpolate:
                        interpolate_rate(xd)
                    x_in[:] = x_k
                    slave.restore_state()        # also brings back the derivative saved at t_k:
                    set_inputs()                 # send the inputs and the new derivative after it
                    if interpolate:
                        set_input_derivatives()
                    do_step(t, H)
                    get_outputs()
                F_km1, F_k = F_k, F_km1   # the history moves by one step without a copy
                F_k[:] = F_out
                k_done = k + 1
                if k_done % record_every == 0 or k_done == n_steps:
                    fill_row(block[n_in_block], x, xd)
                    block_k[n_in_block] = k_done
                    n_in_block += 1
                    if n_in_block == block_steps:
                        finish(n_in_block)
                        error = self.check_rows(block[:n_in_block], cols, p_min, p_max)
                        self._flush(block, n_in_block, writer, kept)
                        n_in_block = 0
                        if error:
                            break
                        if progress:
                            wall = time.perf_counter() - wall0
                            done = time_at(k_done) - t0
                            progress.update(done, f"{done / max(wall, 1e-9):.0f}× real time")
                if snap_steps and k_done in snap_steps:
                    snapshots.append((time_at(k_done), sim.marker_positions(), sim.body_poses()))
            else:
                finish(n_in_block)
                error = self.check_rows(block[:n_in_block], cols, p_min, p_max)
        except KeyboardInterrupt:
            finish(n_in_block)
            self._flush(block, n_in_block, writer, kept)
            n_in_block = 0
            interrupted = True
        except (CosimError, SimulationError) as e:
            # an FMU call or a mechanics step failed: keep what was computed, say when. The
            # rows since the last check usually show the cause first (a pressure that left
            # its range before the state became non-finite): name that if so.
            finish(n_in_block)
            t_fail = time_at(k_done)
            error = self.check_rows(block[:n_in_block], cols, p_min, p_max) or DivergenceError(
                f"stopped at t = {t_fail:.6g} s: {e}", t_fail,
                "fmu" if isinstance(e, CosimError) else "mechanics", math.nan)
            self._flush(block, n_in_block, writer, kept)
            n_in_block = 0
        finally:
            if on_loop_end is not None:
                on_loop_end()
            if n_in_block:
                finish(n_in_block)
                self._flush(block, n_in_block, writer, kept)
        wall = time.perf_counter() - wall0
        data = kept.data() if kept is not None else np.zeros((0, nc))
        simulated = time_at(k_done) - t0
        if interrupted and getattr(self, "_last_row_time", None) is not None:
            # Ctrl-C can land between a step and its row: the run is what its rows say
            simulated = min(simulated, self._last_row_time - t0)
            k_done = int(round(simulated / H))
        summary = self.summarize(cols, data, simulated, wall, k_done, H, scheme.name, commands, error,
                                 extremes=(kept.maxima, kept.minima) if kept is not None and kept.rows_seen else None)
        if kept is not None:
            summary["rows_recorded"] = kept.rows_seen
            summary["rows_in_memory"] = int(data.shape[0])
        result = RunResult(cols, data, summary, error=error, snapshots=snapshots)
        if interrupted:
            summary["stopped"] = f"interrupted at t = {t0 + simulated:.6g} s"
            raise RunInterrupted(result)
        return result

    def _flush(self, block, n, writer, kept):
        if n == 0:
            return
        part = block[:n].copy()
        self._last_row_time = float(part[-1, 0])
        if writer is not None:
            writer.write_block(part)
        if kept is not None:
            kept.add(part)

    def check_rows(self, b: np.ndarray, cols: list[str], p_min: float, p_max: float) -> DivergenceError | None:
        """Divergence checks of a block of result rows b (columns ``cols``; the FMU outputs and
        the mechanics at the block's last row): NaN/inf anywhere, pressures outside
        [p_min, p_max] = [cavitation floor, relief + margin] (``pressure_limits``), the
        closed-loop constraint violation. The first offending row names time and variable."""
        if b.shape[0] == 0:
            return None
        bad = ~np.isfinite(b)
        if bad.any():
            r, c = np.argwhere(bad)[0]
            return DivergenceError(f"diverged at t = {b[r, 0]:.6g} s: {cols[c]} is {b[r, c]}",
                                   float(b[r, 0]), cols[c], float(b[r, c]))
        if self.pressure_names:
            first = None  # (row, name): the earliest row where any recorded pressure is out of range
            for name in self.pressure_names:
                if name in self.record:
                    p = b[:, cols.index(name)]
                    out_of = np.nonzero((p < p_min * (1 - 1e-9)) | (p > p_max))[0]
                    if out_of.size and (first is None or out_of[0] < first[0]):
                        first = (int(out_of[0]), name)
            if first is not None:
                r, name = first
                p = float(b[r, cols.index(name)])
                return DivergenceError(
                    f"diverged at t = {b[r, 0]:.6g} s: {name} = {p / 1e5:.5g} bar is outside "
                    f"[{p_min / 1e5:g}, {p_max / 1e5:g}] bar (cavitation floor, relief + margin)",
                    float(b[r, 0]), name, p)
            # pressures not recorded are checked at the block end from the live buffer
            for name, j in zip(self.pressure_names, self.pressure_index):
                if name not in self.record:
                    p = float(self.slave.outputs[j])
                    if not (p_min * (1 - 1e-9) <= p <= p_max):
                        return DivergenceError(f"diverged at t = {b[-1, 0]:.6g} s: {name} = {p / 1e5:.5g} bar "
                                               f"is outside [{p_min / 1e5:g}, {p_max / 1e5:g}] bar",
                                               float(b[-1, 0]), name, p)
        violation = float(self.sim.constraint_violation())
        if violation > self.binding.limits.constraint_tolerance:
            return DivergenceError(f"diverged at t = {b[-1, 0]:.6g} s: constraint violation {violation:.3g} m "
                                   f"exceeds the tolerance {self.binding.limits.constraint_tolerance:g} m",
                                   float(b[-1, 0]), "constraint violation", violation)
        return None

    def summarize(self, cols, data, simulated, wall, steps, H, scheme: str, commands, error,
                  extremes=None) -> dict:
        """The run summary (summary.json, format_summary): timing, peak and final values;
        ``extremes`` (column maxima, minima over every row) when ``data`` is decimated."""
        s = {"simulated_time_s": simulated, "wall_time_s": wall, "macro_steps": steps,
             "macro_step_s": H, "scheme": scheme, "input": commands.description,
             "real_time_factor": simulated / wall if wall > 0 else math.inf,
             "us_per_macro_step": 1e6 * wall / steps if steps else math.nan,
             "fmu": str(self.slave.path), "stopped": None if error is None else str(error)}
        if data.shape[0]:
            hi = extremes[0] if extremes is not None else np.max(data, axis=0)
            lo = extremes[1] if extremes is not None else np.min(data, axis=0)
            s["peak_pressures_bar"] = {n: float(hi[cols.index(n)] / 1e5)
                                       for n in self.pressure_names if n in cols}
            s["min_pressures_bar"] = {n: float(lo[cols.index(n)] / 1e5)
                                      for n in self.pressure_names if n in cols}
            last = data[-1]
            s["final_pose"] = {n: float(last[cols.index(n)]) for n in self.model.coordinate_names}
            s["initial_pose"] = {n: float(data[0, cols.index(n)]) for n in self.model.coordinate_names}
            s["coordinate_units"] = {j.name: ("rad" if j.type == "revolute" else "m")
                                     for j in self.model.joints if j.type != "fixed"}
            s["final_strokes_m"] = {a.actuator: float(last[cols.index(a.actuator + '.stroke')])
                                    for a in self.binding.actuators}
        s["initial_parameters"] = {k: float(v) for k, v in self.initial_parameters.items()}
        if self.static_forces is not None:
            s["static_forces_N"] = [float(f) for f in self.static_forces]
        return s


def format_summary(summary: dict) -> str:
    lines = [f"simulated {summary['simulated_time_s']:.4g} s in {summary['wall_time_s']:.3g} s wall "
             f"({summary['real_time_factor']:.0f}× real time, {summary['us_per_macro_step']:.1f} µs per macro step "
             f"of {summary['macro_step_s'] * 1e3:g} ms, scheme {summary['scheme']})",
             f"input: {summary['input']}"]
    if "peak_pressures_bar" in summary:
        lines.append("peak pressures: " + ", ".join(f"{n} {p:.2f} bar" for n, p in summary["peak_pressures_bar"].items()))
        units = summary.get("coordinate_units", {})
        lines.append("final pose: " + ", ".join(
            f"{n} {math.degrees(v):.3f}°" if units.get(n, "rad") == "rad" else f"{n} {1e3 * v:.1f} mm"
            for n, v in summary["final_pose"].items())
                     + "  (strokes " + ", ".join(f"{n} {1e3 * v:.1f} mm" for n, v in summary["final_strokes_m"].items()) + ")")
    if summary.get("stopped"):
        lines.append(f"STOPPED: {summary['stopped']}")
    return "\n".join(lines)


def write_summary(path: Path, summary: dict) -> None:
    path.write_text(json.dumps(summary, indent=2) + "\n")
