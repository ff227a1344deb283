"""The co-simulation master: the multibody mechanics (RK4, seed 001) coupled with
an FMI 2.0 or 3.0 Co-Simulation FMU of the hydraulics through a macro step H.

Per macro step t_k → t_k+1 = t0 + (k+1)·H the FMU receives each cylinder's
stroke x = L − L_closed and rate, and the valve commands; it returns the rod
forces (and pressures). How the two sides step and what they exchange is the
coupling scheme (cosim/stepping/schemes.py: the schemes, their registry and their Python
step). ``CoSimulation`` binds the mechanics (any engine of the mechanics interface,
cosim/machine/mechanics.py) to the FMU and starts them; ``CoSimulation.run`` checks a
run's options and hands it to the step loop (cosim/stepping/machine_run.py): the
record loop (rows in blocks, divergence checks, incremental CSV, progress, Ctrl-C,
snapshots) and the choice of the loop that makes the steps — the compiled one
(cosim/stepping/cosim_loop.c, for any in-process FMI 2.0 or 3.0 CS FMU and the multibody kernel) wherever the
scheme has a compiled form, else the Python steps, which stay the readable reference.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cosim.errors import CosimError, DivergenceError, RunInterrupted
from cosim.machine.binding import Binding, refuse_bound_twice
from cosim.machine.inputs import Commands
from cosim.machine.mechanics import make_mechanics
from cosim.output.progress import Progress
from cosim.output.results import ResultsWriter
from cosim.run.envelope import write_summary  # noqa: F401  (public re-export)
from cosim.stepping import machine_run as _machine_run
from cosim.stepping.machine_run import MAX_STEP_HALVINGS, MachineRun, StepRedo  # noqa: F401
from cosim.stepping.schemes import COUPLINGS as _STRATEGIES
from cosim.stepping.schemes import DEFAULT_SCHEME, FORCE_RULES, LoopState, Scheme  # noqa: F401  (public re-exports)

# the step loop's chunk of sampled commands and longest block between checks; read per run here
# (cosim/stepping/machine_run.py), so that a test can set them
CHUNK_STEPS = _machine_run.CHUNK_STEPS
BLOCK_TIME = _machine_run.BLOCK_TIME
COUPLINGS = tuple(_STRATEGIES)
LOOPS = ("auto", "compiled", "python")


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

    def __init__(self, model, binding: Binding, slave, simulator=None, extras: dict | None = None, log=None):
        """``extras``: {instance: FmuSlave} of the binding's [[cosim.fmus]] (default: loaded here
        and closed by ``close_system``)."""
        self.model = model
        self.binding = binding
        self.slave = slave
        # the mechanics: any engine of the mechanics interface (cosim/machine/mechanics.py)
        self.sim = simulator if simulator is not None else make_mechanics(model)
        # each bound drive's position in the mechanics' drive arrays (sim.drive_forces,
        # drive_positions, drive_rates): a cylinder's actuator index, or n_actuators + the
        # coordinate index of a motor's revolute joint; the FMU's stroke input is
        # position − closed length (0 for a motor: its angle)
        self.actuator_index = np.array(
            [
                model.drive_index(joint=a.joint) if a.rotary else model.drive_index(actuator=a.actuator)
                for a in binding.actuators
            ],
            dtype=int,
        )
        self.closed_length = np.array(
            [
                0.0 if a.rotary else model.actuators[i].closed_length
                for a, i in zip(binding.actuators, self.actuator_index)
            ],
            float,
        )
        self.n_act = len(binding.actuators)
        self.commands = binding.command_names
        self.system = None
        if binding.fmus or binding.connections:
            from cosim.fmi.system import System

            self.system = System(self, extras, log=log)
            # a valve command that a connection feeds is no longer a command of the run's input
            self.commands = [c for c in self.commands if c not in self.system.fed_commands]
        self._check_names(binding, slave)
        self._bind_io(binding, slave)
        self.pressure_index = [self.output_names.index(p) for p in self.pressure_names]
        # FMI input interpolation (canInterpolateInputs): gauss-seidel sends the time-derivative
        # of each actuator's rate input with the step (module text)
        self.interpolates = bool(getattr(slave, "can_interpolate_inputs", False))
        if self.interpolates:
            slave.bind_input_derivatives([a.rate for a in binding.actuators])
        self.initial_parameters: dict[str, float] = {}
        self.static_forces = None
        self.log = log
        self.stable_step: dict | None = None  # the last run's stable-step estimate (cosim/stepping/stability.py)
        self.feedthrough_bound = False  # the FMU's dF/dv pairs are bound (interface_jacobian)
        self.drive_mass = np.full(self.n_act, np.inf)  # the mass each bound drive moves, at the start

    @staticmethod
    def _check_names(binding: Binding, slave) -> None:
        """Every name of the binding exists in the FMU with the right causality, and no FMU
        variable has two roles (a clear error otherwise)."""
        for a in binding.actuators:
            for name, role, caus in (
                (a.stroke, "input", ("input",)),
                (a.rate, "input", ("input",)),
                (a.force, "output", ("output",)),
            ):
                slave.variable(
                    name,
                    caus,
                    f"{role} ({a.actuator} {'stroke' if name == a.stroke else 'rate' if name == a.rate else 'force'})",
                )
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

        # one variable, one role, also for a Binding not made by parse_binding and for two
        # names of one FMU variable (aliases share type and value reference)
        def variable_key(name):
            v = slave.variable(name)
            vr = getattr(v, "valueReference", None)
            return name if vr is None else (getattr(v, "type", None), vr)

        refuse_bound_twice(
            f"{binding.source}: [cosim] with FMU {Path(str(getattr(slave, 'path', 'FMU'))).name}",
            binding.roles(),
            same=variable_key,
        )

    def _bind_io(self, binding: Binding, slave) -> None:
        """The recorded outputs and the FMU's input and output buffer layout, bound to the slave
        (and to the connected FMUs)."""
        if binding.record is not None:
            record = list(binding.record)
            for name in record:
                slave.variable(name, ("output", "local"), "output (record)")
        else:
            record = [
                v.name for v in slave.model_description.modelVariables if v.causality == "output" and v.type == "Real"
            ]
        forces = [a.force for a in binding.actuators]
        self.record = [r for r in record if r not in forces]
        self.pressure_names = [p for a in binding.actuators for p in a.pressures]
        extra = [p for p in self.pressure_names if p not in self.record]
        # Output buffer layout: forces first (contiguous slice for the mechanics), then the rest.
        self.output_names = forces + self.record + extra
        self.input_names = [a.stroke for a in binding.actuators] + [a.rate for a in binding.actuators] + self.commands
        if self.system is not None:
            # connected hydraulics inputs after the commands, sources read after the rest
            self.input_names += self.system.hyd_targets
            self.output_names += [n for n in self.system.hyd_sources if n not in self.output_names]
        slave.bind(self.input_names, self.output_names)
        if self.system is not None:
            self.system.bind()

    # ---- start ------------------------------------------------------------
    def parameter_value(self, ref, parameters: dict) -> float:
        """A binding value that is a number or the name of an FMU parameter: the value set
        in ``parameters`` if there, else the FMU's start value."""
        if isinstance(ref, str):
            return float(parameters.get(ref, self.slave.start_value(ref)))
        return float(ref)

    def start(self, z0=None, parameters: dict | None = None, equilibrium: bool = True) -> None:
        """``_start`` (below), then the system's extra FMUs (cosim/fmi/system.py) from the start."""
        self._start(z0, parameters, equilibrium)
        if self.system is not None:
            L, Ld = self.sim.drive_positions_rates()
            from types import SimpleNamespace

            self._system_state = SimpleNamespace(
                x=np.asarray(L)[self.actuator_index] - self.closed_length, xd=np.asarray(Ld)[self.actuator_index]
            )
            self.system.initialize(float(self.sim.t))

    def close_system(self) -> None:
        """Close the extra FMUs this CoSimulation loaded."""
        if self.system is not None:
            self.system.close()

    def _start(self, z0=None, parameters: dict | None = None, equilibrium: bool = True) -> None:
        """Put the crane at rest at z0 (default: the model's initial pose) and initialize the
        FMU so that its initial cylinder forces equal the static forces that hold that pose.

        Equilibrium (a consistent start, no jump): the actuator forces that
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
                continue  # a motor's angle has no stroke range
            stroke = float(self.model.actuators[i].stroke)
            if not (-1e-9 <= x <= stroke + 1e-9):
                raise CosimError(
                    f"{self.binding.source}: actuator {a.actuator!r} starts at stroke {x:.4g} m, "
                    f"outside its range 0 … {stroke:g} m (check initial_z and closed_length)"
                )
        self._x0 = x0
        solve = {}
        if equilibrium and any(a.equilibrium for a in self.binding.actuators):
            # actuators, then the motors' joints: drive_index order for the bound ones
            motors = [a.joint for a in self.binding.actuators if a.rotary]
            held = np.asarray(sim.static_actuator_forces(z0, joints=motors), float)
            na_model = len(self.model.actuators)
            F_static = np.array(
                [
                    held[na_model + motors.index(a.joint)] if a.rotary else held[i]
                    for a, i in zip(self.binding.actuators, self.actuator_index)
                ],
                float,
            )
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
        # a pressure unknown stays within the physical range; another (e.g. a motor's torque bias) is free
        bounds = {
            j: self._pressure_bounds(params) if self._unit(name) == "Pa" else (-math.inf, math.inf)
            for j, name in solve.items()
        }
        for _ in range(8):
            trial = dict(params)
            trial.update({solve[j]: guess[j] for j in solve})
            F = self._initialize(trial)
            err = {j: F[j] - target[j] for j in solve}
            scale = max(1.0, float(np.max(np.abs(target))))
            if all(abs(e) <= 1e-7 * scale for e in err.values()):
                self.initial_parameters = trial
                return
            new = {
                j: self._next_guess(
                    guess[j],
                    err[j],
                    None if p_prev is None or F_prev[j] == F[j] else (F[j] - F_prev[j]) / (guess[j] - p_prev[j]),
                    bounds[j],
                )
                for j in solve
            }
            p_prev, F_prev = dict(guess), F.copy()
            guess = new
            self.slave.reset()
        raise CosimError(
            f"{self.binding.source}: could not find initial pressures that hold the start pose "
            f"(static forces {target} N, FMU forces {F} N)"
        )

    def _unit(self, name: str) -> str | None:
        """The FMU variable's unit (its own or its declared type's), if it has one."""
        v = self.slave.variable(name)
        unit = getattr(v, "unit", None)
        declared = getattr(v, "declaredType", None)
        return unit or (getattr(declared, "unit", None) if declared is not None else None)

    def _pressure_bounds(self, params: dict) -> tuple[float, float]:
        """[cavitation floor, relief + margin] with the start parameters ``params``."""
        lim = self.binding.limits
        p_min = self.parameter_value(lim.min_pressure, params)
        p_max = (
            self.parameter_value(lim.relief_pressure, params) + lim.pressure_margin
            if lim.relief_pressure is not None
            else math.inf
        )
        return p_min, p_max

    @staticmethod
    def _next_guess(p: float, err: float, slope: float | None, bounds: tuple[float, float]) -> float:
        """The equilibrium's next trial pressure: a 10 bar probe (towards the force wanted, or the
        other way where that leaves the physical range: an unloaded actuator sits near the floor),
        else the secant step, kept within the range."""
        lo, hi = bounds
        if slope is None:
            step = 10e5 if err < 0 else -10e5
            new = p + step
            if not lo <= new <= hi:
                new = p - step
            return min(max(new, lo), hi)
        new = p - err / slope
        return new if lo <= new <= hi else min(max(new, lo), hi)

    def pressure_limits(self) -> tuple[float, float]:
        """(cavitation floor, relief + margin) in Pa from the binding's [cosim.limits] and the
        start parameters; the divergence checks of every run of this machine use them."""
        lim = self.binding.limits
        p_min = self.parameter_value(lim.min_pressure, self.initial_parameters)
        p_max = (
            self.parameter_value(lim.relief_pressure, self.initial_parameters) + lim.pressure_margin
            if lim.relief_pressure is not None
            else math.inf
        )
        return p_min, p_max

    def _initialize(self, params: dict) -> np.ndarray:
        s = self.slave
        s.set_parameters(params)
        na = self.n_act
        s.inputs[:na] = self._x0
        s.inputs[na : 2 * na] = 0.0
        s.inputs[2 * na :] = 0.0
        s.initialize(0.0)
        return np.array(s.outputs[:na])

    # ---- run --------------------------------------------------------------
    def columns(self) -> list[str]:
        names = list(self.model.coordinate_names)
        acts = [a.actuator for a in self.binding.actuators]
        return (
            ["time"]
            + names
            + [f"{n}.rate" for n in names]
            + [f"{a}.stroke" for a in acts]
            + [f"{a}.strokeRate" for a in acts]
            + [f"{a}.force" for a in acts]
            + self.record
            + list(self.commands)
            + (self.system.record if self.system is not None else [])
        )

    def column_info(self) -> dict[str, tuple[str, str]]:
        """{column: (unit, description)} of ``columns()``: SI units of the mechanics' signals,
        the FMU's declared unit and description of its variables ("" where it declares none)."""
        joint_unit = {j.name: "rad" if j.type == "revolute" else "m" for j in self.model.joints}
        info = {"time": ("s", "simulation time")}
        for n in self.model.coordinate_names:
            info[n] = (joint_unit.get(n, ""), f"joint coordinate of {n}")
            info[f"{n}.rate"] = (joint_unit.get(n, "") + "/s", f"rate of the joint coordinate {n}")
        for a in self.binding.actuators:
            kind = "angle of rotary drive" if a.rotary else "stroke of actuator"
            unit = "rad" if a.rotary else "m"
            info[f"{a.actuator}.stroke"] = (unit, f"{kind} {a.actuator}")
            info[f"{a.actuator}.strokeRate"] = (unit + "/s", f"rate of the {kind} {a.actuator}")
            force_unit = self._unit(a.force) or ("N.m" if a.rotary else "N")
            info[f"{a.actuator}.force"] = (
                force_unit,
                f"{'torque' if a.rotary else 'force'} of {a.actuator} ({a.force})",
            )
        for name in self.record + list(self.commands):
            v = self.slave.variables.get(name) if hasattr(self.slave, "variables") else None
            info[name] = ((self._unit(name) or "") if v is not None else "", getattr(v, "description", None) or "")
        return {c: info.get(c, ("", "")) for c in self.columns()}

    def run(
        self,
        commands: Commands,
        duration: float,
        macro_step: float,
        scheme: Scheme = DEFAULT_SCHEME,
        writer: ResultsWriter | None = None,
        progress: Progress | None = None,
        block_steps: int = 1000,
        keep_in_memory: bool = True,
        record_every: int = 1,
        snapshot_times: tuple[float, ...] = (),
        memory_rows: int | None = None,
        on_loop_end=None,
        loop: str = "auto",
        timing: bool = False,
        adaptive=None,
    ) -> RunResult:
        """Run for ``duration`` s at macro step H. Every recorded row goes to ``writer``;
        in memory (the RunResult) stay all rows, or with ``memory_rows`` at most that many
        (every n-th: cosim.output.results.RowKeeper; the summary's peaks stay exact). The times
        and commands are made per chunk of CHUNK_STEPS steps: memory is flat in the run length.
        ``on_loop_end()`` is called as soon as the step loop ends (however it ends): from then
        on a Ctrl-C should wait for the results to be written (cosim.output.results.deferred_interrupt).
        ``loop``: "auto" (the compiled loop where the scheme has one, else Python), "compiled"
        (refused where it does not apply) or "python" (the reference steps). ``timing``: the
        compiled loop also clocks its FMU calls and mechanics steps; the summary then gives
        their µs per macro step (``split_us``: the benchmark's split). ``adaptive``: a
        cosim.stepping.adaptive.StepControl, the error-controlled macro step from H on."""
        from cosim.machine.limits import check_run_length, step_count

        self._last_row_time = None  # time of the last row flushed (an interrupted run ends there)
        duration, H = check_run_length(duration, macro_step)
        if not (isinstance(record_every, int) and record_every >= 1):
            raise CosimError(f"record_every {record_every!r} must be a whole number ≥ 1")
        if loop not in LOOPS:
            raise CosimError(f"loop {loop!r} unknown; allowed: {', '.join(LOOPS)}")
        scheme = Scheme.parse(scheme) if isinstance(scheme, str) else scheme
        strategy = scheme.strategy()
        strategy.check(self)
        if adaptive is not None:
            from cosim.stepping.adaptive import refuse

            refuse(self, scheme, loop)
        if self.system is not None and scheme.corrections:
            raise CosimError(
                f"scheme {scheme.name}: corrections roll the FMUs back, and a system with "
                f"further FMUs ([[cosim.fmus]]) has no rollback of them; use a scheme without "
                f"'+N'"
            )
        ignored = []
        if self.system is not None and self.system.fed_commands:
            # a command input that a connection feeds is not taken from the run's input
            fed = self.system.fed_commands
            ignored = sorted(n for n in commands.signals if n in fed)
            kept_signals = {n: sig for n, sig in commands.signals.items() if n not in fed}
            commands = Commands(
                kept_signals,
                description=", ".join(f"{n}: {sig.describe()}" for n, sig in kept_signals.items())
                or "other valves 0 V",
            )
        n_steps = step_count(duration, H)
        jacobian_off = self.prepare_interface_jacobian() if scheme.interface_jacobian else None
        self.stable_step = self.check_stable_step(H, scheme)
        runner, extra = MachineRun, {}
        if adaptive is not None:
            from cosim.stepping.adaptive import AdaptiveRun

            runner, extra = AdaptiveRun, {"control": adaptive.resolve(self, H, duration), "duration": duration}
        steps = runner(
            self,
            commands,
            H,
            n_steps,
            scheme,
            strategy,
            writer=writer,
            progress=progress,
            block_steps=block_steps,
            keep_in_memory=keep_in_memory,
            record_every=record_every,
            snapshot_times=snapshot_times,
            memory_rows=memory_rows,
            loop=loop,
            timing=timing,
            chunk_steps=CHUNK_STEPS,
            block_time=BLOCK_TIME,
            **extra,
        )
        try:
            result = steps.run(RunResult, on_loop_end, ignored)
        except RunInterrupted as stop:
            self._jacobian_summary(stop.result.summary, scheme, jacobian_off)
            raise
        finally:
            if hasattr(self.sim, "drive_damping"):
                self.sim.drive_damping[:] = 0.0  # the dampers are this run's: no later use sees them
        self._jacobian_summary(result.summary, scheme, jacobian_off)
        return result

    def prepare_interface_jacobian(self) -> str | None:
        """Bind each actuator's (force, rate) pair for the FMU's directional derivative
        (cosim/stepping/schemes.py, the interface Jacobian); None, or why it has no effect
        (D = 0: the explicit coupling) when the FMU or the mechanics cannot take it."""
        if self.feedthrough_bound:
            return None
        name = Path(str(getattr(self.slave, "path", "the FMU"))).name
        if not hasattr(self.slave, "provides_directional_derivative"):
            return f"FMU {name}: its slave (a worker process) does not ask for directional derivatives"
        if not self.slave.provides_directional_derivative:
            return f"FMU {name} gives no directional derivatives (providesDirectionalDerivative=false)"
        if not hasattr(self.sim, "drive_damping"):
            return "the mechanics engine has no drive dampers (only the built-in multibody engine has)"
        from cosim.stepping.stability import drive_masses

        self.slave.bind_feedthrough([a.force for a in self.binding.actuators], [a.rate for a in self.binding.actuators])
        self.drive_mass = drive_masses(self)  # the damper limit's masses (cosim/stepping/schemes.py)
        self.feedthrough_bound = True
        return None

    @staticmethod
    def _jacobian_summary(summary: dict, scheme: Scheme, off: str | None) -> None:
        if scheme.interface_jacobian:
            summary["interface_jacobian"] = "on" if off is None else f"no effect: {off}"

    def check_stable_step(self, H: float, scheme: Scheme) -> dict | None:
        """The stable-step estimate at the start state (cosim/stepping/stability.py), and a
        warning (to ``log``, else stderr) when H exceeds it."""
        import sys

        from cosim.stepping import stability

        est = stability.estimate(self, H, scheme)
        if est is not None and H > est["limit_s"]:
            text = (
                f"warning: macro step {H:g} s exceeds the estimated stable step {est['limit_s']:.3g} s of "
                f"scheme {scheme.name} at actuator {est['actuator']} (docs/reliability.md)"
            )
            with_jacobian = est.get("limit_with_interface_jacobian_s", 0.0)
            if H <= with_jacobian:
                text += f"; with --interface-jacobian on it is {with_jacobian:.3g} s (docs/theory.md)"
            (self.log or (lambda m: print(m, file=sys.stderr)))(text)
        return est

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
        closed-loop constraint violation. The earliest offending row names time and variable;
        the error's ``row`` is its index in b (the rows before it are the good ones)."""
        if b.shape[0] == 0:
            return None
        first = None  # (row, column, why): the earliest row that fails any per-row check
        bad = ~np.isfinite(b)
        if bad.any():
            r, c = np.argwhere(bad)[0]
            first = (int(r), int(c), f"{cols[c]} is {b[r, c]}")
        position = {c: i for i, c in enumerate(cols)}
        recorded = [(name, position[name]) for name in self.pressure_names if name in self.record]
        if recorded:
            p = b[:, [c for _, c in recorded]]  # in pressure_names order: a row's first offender wins
            # NaN fails neither comparison: the non-finite check above has it
            out_of = (p < p_min * (1 - 1e-9)) | (p > p_max)
            rows = np.nonzero(out_of.any(axis=1))[0]
            if rows.size and (first is None or rows[0] < first[0]):
                r = int(rows[0])
                name, c = recorded[int(np.argmax(out_of[r]))]
                first = (
                    r,
                    c,
                    f"{name} = {b[r, c] / 1e5:.5g} bar is outside [{p_min / 1e5:g}, "
                    f"{p_max / 1e5:g}] bar (cavitation floor, relief + margin)",
                )
        if first is not None:
            r, c, why = first
            # a bad command is the next step's input: the row's state is still good, so kept
            keep = r + 1 if cols[c] in self.commands else r
            return DivergenceError(
                f"diverged at t = {b[r, 0]:.6g} s: {why}", float(b[r, 0]), cols[c], float(b[r, c]), keep
            )
        last = b.shape[0] - 1
        # pressures not recorded are checked at the block end from the live buffer
        for name, j in zip(self.pressure_names, self.pressure_index):
            if name not in self.record:
                p = float(self.slave.outputs[j])
                if not (p_min * (1 - 1e-9) <= p <= p_max):
                    return DivergenceError(
                        f"diverged at t = {b[-1, 0]:.6g} s: {name} = {p / 1e5:.5g} bar "
                        f"is outside [{p_min / 1e5:g}, {p_max / 1e5:g}] bar",
                        float(b[-1, 0]),
                        name,
                        p,
                        last,
                    )
        violation = float(self.sim.constraint_violation())
        if violation > self.binding.limits.constraint_tolerance:
            return DivergenceError(
                f"diverged at t = {b[-1, 0]:.6g} s: constraint violation {violation:.3g} m "
                f"exceeds the tolerance {self.binding.limits.constraint_tolerance:g} m",
                float(b[-1, 0]),
                "constraint violation",
                violation,
                last,
            )
        return None

    def summarize(self, cols, data, simulated, wall, steps, H, scheme: str, commands, error, extremes=None) -> dict:
        """The run summary (summary.json, format_summary): timing, peak and final values;
        ``extremes`` (column maxima, minima over every row) when ``data`` is decimated."""
        s = {
            "simulated_time_s": simulated,
            "wall_time_s": wall,
            "macro_steps": steps,
            "macro_step_s": H,
            "scheme": scheme,
            "input": commands.description,
            "real_time_factor": simulated / wall if wall > 0 else math.inf,
            "us_per_macro_step": 1e6 * wall / steps if steps else math.nan,
            "fmu": str(self.slave.path),
            "stopped": None if error is None else str(error),
        }
        if data.shape[0]:
            hi = extremes[0] if extremes is not None else np.max(data, axis=0)
            lo = extremes[1] if extremes is not None else np.min(data, axis=0)
            s["peak_pressures_bar"] = {n: float(hi[cols.index(n)] / 1e5) for n in self.pressure_names if n in cols}
            s["min_pressures_bar"] = {n: float(lo[cols.index(n)] / 1e5) for n in self.pressure_names if n in cols}
            last = data[-1]
            s["final_pose"] = {n: float(last[cols.index(n)]) for n in self.model.coordinate_names}
            s["initial_pose"] = {n: float(data[0, cols.index(n)]) for n in self.model.coordinate_names}
            s["coordinate_units"] = {
                j.name: ("rad" if j.type == "revolute" else "m") for j in self.model.joints if j.type != "fixed"
            }
            s["final_strokes_m"] = {
                a.actuator: float(last[cols.index(a.actuator + ".stroke")]) for a in self.binding.actuators
            }
        s["initial_parameters"] = {k: float(v) for k, v in self.initial_parameters.items()}
        if self.static_forces is not None:
            s["static_forces_N"] = [float(f) for f in self.static_forces]
        return s


def _speed_ratio(ratio: float) -> str:
    """Simulated over wall time for display: whole numbers from 10 on, two digits below
    (a machine slower than real time reads 0.22×, not 0×)."""
    return f"{ratio:.0f}" if ratio >= 10 or not math.isfinite(ratio) else f"{ratio:.2g}"


def format_summary(summary: dict) -> str:
    lines = [
        f"simulated {summary['simulated_time_s']:.4g} s in {summary['wall_time_s']:.3g} s wall "
        f"({_speed_ratio(summary['real_time_factor'])}× real time, {summary['us_per_macro_step']:.1f} µs per "
        + ("accepted macro step" if summary.get("adaptive") else f"macro step of {summary['macro_step_s'] * 1e3:g} ms")
        + f", scheme {summary['scheme']})",
        f"input: {summary['input']}",
    ]
    if "peak_pressures_bar" in summary:
        lines.append(
            "peak pressures: " + ", ".join(f"{n} {p:.2f} bar" for n, p in summary["peak_pressures_bar"].items())
        )
        units = summary.get("coordinate_units", {})
        lines.append(
            "final pose: "
            + ", ".join(
                f"{n} {math.degrees(v):.3f}°" if units.get(n, "rad") == "rad" else f"{n} {1e3 * v:.1f} mm"
                for n, v in summary["final_pose"].items()
            )
            + strokes_text(summary["final_strokes_m"], units)
        )
    from cosim.stepping.energy import format_energy
    from cosim.stepping.energy_books import format_books
    from cosim.stepping.oil_balance import format_oil
    from cosim.stepping.step_error import format_step_error

    for line in (
        format_energy(summary.get("energy")),
        format_step_error(summary.get("macro_step_error")),
        format_oil(summary.get("oil")),
        format_books(summary.get("energy")),
    ):
        if line:
            lines.append(line)
    if summary.get("adaptive"):
        from cosim.stepping.adaptive import format_adaptive

        lines.append(format_adaptive(summary["adaptive"]))
    if summary.get("stable_step"):
        st = summary["stable_step"]
        lines.append(f"stable step (estimate): {st['limit_s']:.3g} s at actuator {st['actuator']}")
    if summary.get("fmu_terminated_s") is not None:
        lines.append(f"ended: {summary['stopped']}")
    elif summary.get("stopped"):
        lines.append(f"STOPPED: {summary['stopped']}")
    return "\n".join(lines)


def strokes_text(strokes: dict, units: dict) -> str:
    """The cylinders' final strokes in mm; a rotary drive, named by its joint, is in the pose in
    degrees already and not a stroke."""
    linear = [(n, v) for n, v in strokes.items() if units.get(n) != "rad"]
    return "  (strokes " + ", ".join(f"{n} {1e3 * v:.1f} mm" for n, v in linear) + ")" if linear else ""
