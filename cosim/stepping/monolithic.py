"""Monolithic coupling (seed 000): the mechanics and the hydraulics as ONE system of
equations, y = [z, ż, x_h], integrated by one integrator.

The hydraulics are the cffi binding of the circuit's C sources (cosim/machine/hydraulics.py),
compiled from the same C sources and variable table as the FMU: no hydraulic
equation is written in Python. The machine ↔ hydraulics binding is the same
``[cosim]`` table of the model file the co-simulation reads (cosim/machine/binding.py), and
the start is the co-simulation's own static-equilibrium start (CoSimulation.start,
run here against the binding through ``CompiledSlave``, an FmuSlave look-alike).

One evaluation of the coupled right-hand side f(t, y) (``MonolithicSystem.rhs``):
drive positions and rates from the mechanics (Simulator.drive_positions_rates) →
cylinder strokes x = L − L_closed and rates, and motor angles and speeds (rotary
entries of the binding), into the hydraulics inputs, valve commands at t → hydraulic
state derivatives, rod forces and motor torques from the binding → those as drive
forces into the mechanics (Simulator.accelerations: actuator forces and joint drives).

Integrators (``METHODS``):

* ``rk4``: classical fixed-step RK4 on y (seed 001's integrator, now on the whole system).
* ``trapezoidal``: the implicit trapezoidal rule, for the mechanics in the index-3
  augmented-Lagrangian form of seed 000 (ALi3: unknown z_{n+1}, ż and z̈ from the
  Newmark relations with β = 1/4, γ = 1/2; residual h²/4 (M z̈ + Φ_zᵀ(αΦ + λ) − Q),
  λ ← λ + αΦ per iteration) and, for the hydraulic states, x_{n+1} = x_n +
  h/2 (g_n + g_{n+1}). The coupled residual is solved by Newton with a tangent
  formed by finite differences on the FULL coupled residual (not the analytic
  tangent: it would need derivatives of the C hydraulics), reused across
  iterations and steps (modified Newton) and refreshed when convergence slows.
  The crane is an open tree: Φ is empty and ALi3 reduces to the trapezoidal rule
  on M z̈ = Q. Models with cut joints get, after each converged step, the ALi3-P
  velocity and acceleration projections, mass-orthogonal and iterated to the exact
  projection (``_Trapezoidal.project``; docs/tutorial_monolithic.md).
* ``reference``: ``scipy.integrate.solve_ivp`` (Radau by default, rtol 1e-9),
  restarted at every discontinuity of the valve commands.

Algebraic hydraulic states: in singular-perturbation mode the binding overwrites
the supply-node state with its flow-balance root in every evaluation (its rate is
0). After each accepted step the state vector adopts what the last evaluation left
in the C model (``CompiledModel.state``), exactly as the FMU's own integrator does.

Valve commands are evaluated at the stage times (RK4), at t_{n+1} (trapezoidal),
and continuously (reference): a smooth input does not lose an order to a hold.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from cosim.errors import CosimError, DivergenceError, RunInterrupted
from cosim.machine.bound import as_commands, load_machine
from cosim.machine.inputs import Step
from cosim.machine.limits import check_run_length, step_count
from cosim.output.report import run_report
from cosim.output.results import ResultsWriter
from cosim.run.envelope import RunEnvelope, run_plots
from cosim.stepping.compiled import compiled_library, coupling_arrays
from cosim.stepping.compiled import multibody_handles as _multibody_handles
from cosim.stepping.master import CoSimulation, RunResult
from cosim.stepping.protocol import register, registered

METHODS = ("rk4", "trapezoidal", "reference", "rosenbrock", "rk4-python")
RK4_SOURCE = Path(__file__).resolve().parent / "monolithic_rk4.c"  # resolved once (a filesystem walk)
REFERENCE_RTOL = 1e-9
# The reference's work budget per segment between command changes: right-hand-side evaluations
# (its Jacobians' differences included) up to REFERENCE_EVALUATIONS_BASE plus
# REFERENCE_EVALUATIONS_PER_S per simulated second. A smooth open tree takes some thousands per
# second, a stiff closed loop (the penalty and Baumgarte terms of a four-bar) up to about a
# million in its fastest transient; a step fallen to microseconds at a discontinuity it cannot
# pass (a node held on the cavitation floor with constant-modulus oil) takes tens of millions
# per second, and would grind on for hours without it.
REFERENCE_EVALUATIONS_BASE = 200_000
REFERENCE_EVALUATIONS_PER_S = 2_000_000


class _ReferenceStalled(Exception):
    def __init__(self, t: float, evaluations: int, span: float):
        super().__init__(t)
        self.t, self.evaluations, self.span = t, evaluations, span

    def error(self, start: float) -> DivergenceError:
        """The run's error: where it stopped, its work, why, and what it keeps."""
        return DivergenceError(
            f"reference solver stalled at t = {self.t:.6g} s: {self.evaluations} right-hand-side "
            f"evaluations for {self.span:.3g} s since the segment's start at {start:g} s (its step fell to "
            f"microseconds at a discontinuity it cannot pass, such as a node held on the cavitation "
            f"floor with constant-modulus oil); the rows before {start:g} s are kept",
            float(self.t),
            "solve_ivp",
            math.nan,
        )


# --------------------------------------------------------------------------- the hydraulics
class CompiledSlave:
    """The FmuSlave interface (cosim/fmi/slave.py) over the cffi binding of a variable table,
    so the co-simulation's binding checks, equilibrium start, columns and divergence
    checks run unchanged against the compiled C hydraulics.

    ``preset`` and ``values`` play the role of the FMU's built-in start values: they are
    re-applied after every ``reset`` (as an FMU built with them would have them)."""

    def __init__(self, table_source, preset: str | None = None, values: dict | None = None):
        from cosim.machine.hydraulics import CompiledModel
        from fmu_build.build import find_table, resolve_start_values
        from fmu_build.table import TableError

        try:
            table = find_table(table_source)
            self.start_values = resolve_start_values(table, values, preset)
        except TableError as e:
            raise CosimError(str(e)) from None
        self.model = CompiledModel(table)
        self.table = self.model.table
        self.path = Path(table.path)
        self.variables = {}
        for vr, v in enumerate(self.table.variables):
            self.variables[v.name] = SimpleNamespace(
                name=v.name, causality=v.causality, type=v.type, start=v.start, valueReference=vr, unit=v.unit
            )
        self.model_description = SimpleNamespace(
            modelVariables=list(self.variables.values()), coSimulation=SimpleNamespace(canGetAndSetFMUstate=True)
        )
        self.inputs = np.zeros(0)
        self.outputs = np.zeros(0)
        self.input_names: list[str] = []
        self.output_names: list[str] = []
        self.initialized = False
        self._saved = None
        self.reset()

    # names
    def variable(self, name: str, causality=None, role: str = "variable"):
        from cosim.fmi.slave import lookup_variable

        return lookup_variable(self.variables, f"hydraulics {self.path.name}", name, causality, role)

    def start_value(self, name: str) -> float:
        self.variable(name)
        return float(self.model.get(name))

    def has(self, name: str) -> bool:
        return name in self.variables

    # one-off calls
    def set_parameters(self, values: dict) -> None:
        from fmu_build.table import TableError

        for name, value in values.items():
            self.variable(name, ("parameter", "input"), "parameter")
            try:
                self.model.set(name, float(value))
            except TableError as e:
                raise CosimError(str(e)) from None

    def get_real(self, names) -> np.ndarray:
        return np.array([self.model.get(n) for n in names])

    def bind(self, inputs: list[str], outputs: list[str]) -> None:
        for n in inputs:
            self.variable(n, ("input",), "input")
        for n in outputs:
            self.variable(n, ("output", "local"), "output")
        self.input_names, self.output_names = list(inputs), list(outputs)
        self.inputs = np.array([self.model.get(n) for n in inputs], float)
        self.outputs = np.zeros(len(outputs))

    def set_inputs(self) -> None:
        for name, value in zip(self.input_names, self.inputs):
            self.model.set(name, float(value))

    def get_outputs(self) -> None:
        for j, name in enumerate(self.output_names):
            self.outputs[j] = self.model.get(name)

    def initialize(self, start_time: float = 0.0, stop_time=None) -> None:
        from cosim.machine.hydraulics import HydraulicsError

        self.set_inputs()
        try:
            self.model.initialize(start_time)
        except HydraulicsError as e:
            raise CosimError(f"hydraulics {self.path.name}: {e}") from None
        self.initialized = True
        self.get_outputs()

    def reset(self) -> None:
        self.model.reset()
        self.model.set_many(self.start_values)
        self.initialized = False

    def do_step(self, t: float, h: float) -> None:
        from cosim.machine.hydraulics import HydraulicsError

        try:
            self.model.do_step(t, h)
        except HydraulicsError as e:
            raise CosimError(f"hydraulics {self.path.name}: {e}") from None

    def save_state(self) -> None:
        self._saved = _hydraulics_values(self.model).copy()

    def restore_state(self) -> None:
        _hydraulics_values(self.model)[:] = self._saved

    @property
    def can_rollback(self) -> bool:
        return True

    def close(self) -> None:
        pass


# --------------------------------------------------------------------------- the coupled system
class MonolithicSystem:
    """y = [z, ż, x_h] of a machine bound to its hydraulics; ``rhs`` is f(t, y)."""

    def __init__(self, model, binding, slave: CompiledSlave, simulator=None):
        self.cs = CoSimulation(model, binding, slave, simulator)
        self.model, self.binding, self.slave, self.sim = model, binding, slave, self.cs.sim
        self.hyd = slave.model
        names = self.hyd.input_names
        self.nd = model.n_dof
        self.nh = len(self.hyd.state_names)
        self.n = 2 * self.nd + self.nh
        acts = binding.actuators
        self.stroke_pos = np.array([names.index(a.stroke) for a in acts], int)
        self.rate_pos = np.array([names.index(a.rate) for a in acts], int)
        self.command_names = list(self.cs.commands)
        self.command_pos = np.array([names.index(c) for c in self.command_names], int)
        self.force_names = [a.force for a in acts]
        self.force_index = self.hyd.indices(self.force_names)  # their places in the binding's values
        self.act = self.cs.actuator_index  # positions in the mechanics' drive arrays
        self.closed = self.cs.closed_length  # 0 for a motor: its angle is the drive position
        self.n_act = len(acts)
        self.u = np.zeros(len(names))
        # every drive of the model (actuators, then one joint drive per coordinate): the
        # cylinders' forces and the motors' torques; unbound ones stay 0
        self.n_drives = len(model.actuators) + model.n_dof
        self.forces = np.zeros(self.n_drives)
        self.nominal = np.array([(s.nominal or 1.0) for s, _ in self.hyd.table.states])
        self.evaluations = 0
        # pressure states (unit Pa): every one must stay in [0, relief + margin] Pa abs. The
        # binding's divergence checks cover the chambers it lists; this also covers internal
        # nodes such as a lumped supply node, which an unstable explicit step drives negative
        self.pressure_states = np.array(
            [2 * self.nd + i for i, (s, _) in enumerate(self.hyd.table.states) if s.unit == "Pa"], int
        )
        self.pressure_state_names = [s.name for s, _ in self.hyd.table.states if s.unit == "Pa"]
        self.p_state_max = math.inf

    def check_pressures(self, t: float, y) -> DivergenceError | None:
        p = y[self.pressure_states]
        bad = np.nonzero(~((p >= 0.0) & (p <= self.p_state_max)))[0]
        if bad.size:
            j = int(bad[0])
            name = self.pressure_state_names[j]
            return DivergenceError(
                f"diverged at t = {t:.6g} s: {name} = {p[j] / 1e5:.5g} bar is outside "
                f"[0, {self.p_state_max / 1e5:g}] bar (absolute, relief + margin)",
                float(t),
                name,
                float(p[j]),
            )
        return None

    # ---- start
    def start(self, z0=None, parameters: dict | None = None, equilibrium: bool = True) -> np.ndarray:
        """Static-equilibrium start of the co-simulation (CoSimulation.start) → y0."""
        self.cs.start(z0=z0, parameters=parameters, equilibrium=equilibrium)
        self.u[:] = [self.hyd.get(n) for n in self.hyd.input_names]
        self.p_state_max = self.cs.pressure_limits()[1]
        y0 = np.concatenate([np.asarray(self.sim.z, float), np.asarray(self.sim.zd, float), self.hyd.state])
        self.t0 = float(self.sim.t)
        return y0

    # ---- one evaluation of the coupled right-hand side
    def hydraulics(self, t: float, z, zd, xh, command) -> tuple[np.ndarray, np.ndarray]:
        """(g, F): hydraulic state rates and drive forces (rod forces, motor torques) at
        mechanical state (z, ż)."""
        sim = self.sim
        sim.z[:] = z
        sim.zd[:] = zd
        L, Ld = sim.drive_positions_rates()
        u = self.u
        u[self.stroke_pos] = L[self.act] - self.closed
        u[self.rate_pos] = Ld[self.act]
        if self.command_pos.size:
            u[self.command_pos] = command
        g = self.hyd.derivatives(xh, u, t, held_roots=True)
        self.evaluations += 1
        return g, self.hyd.get_many(indices=self.force_index)

    def rhs(self, t: float, y, command) -> np.ndarray:
        nd = self.nd
        z, zd, xh = y[:nd], y[nd : 2 * nd], y[2 * nd :]
        g, F = self.hydraulics(t, z, zd, xh, command)
        self.forces[self.act] = F
        zdd = self.sim.accelerations(z, zd, self.forces)
        return np.concatenate([zd, zdd, g])

    def outputs_at(self, t: float, y, command) -> None:
        """Evaluate at y (outputs readable, algebraic states set) and leave the mechanics at y."""
        nd = self.nd
        self.hydraulics(t, y[:nd], y[nd : 2 * nd], y[2 * nd :], command)


# --------------------------------------------------------------------------- private handles
# The compiled loops need the raw C pointers of the multibody Simulator and of the
# hydraulics binding, which neither exposes publicly (cosim/multibody and hydraulics_c
# are other components; their owners keep these names stable). Every use of those
# private attributes is in cosim/stepping/compiled.py (the Simulator's) and in the three
# functions below (the binding's), nowhere else in this package.
def _constraint_velocity_term(sim, z, zd) -> np.ndarray:
    """dot(Phi_z) zd of the cut joints at (z, zd): the kernel computes it with Phi, Phi_z
    (MBS_EVAL_CONSTRAINTS) into its workspace, which Simulator.constraints does not return."""
    sim.constraints(z, zd)
    return sim._ws["Phizd_zd"][: sim.model.n_cut_rows].copy()


def _hydraulics_handles(hyd) -> dict:
    """Address of the binding's ModelData and of its model_derivatives function, and the
    byte offsets in ModelData of the states, their derivatives and the named variables."""
    ffi, lib = hyd.ffi, hyd.lib
    n = len(hyd.state_names)
    return {
        "model": int(ffi.cast("uintptr_t", hyd._m)),
        # a circuit's algebraic slots are held by the model (rate 0, root in ModelData):
        # the integrator needs no rate for what is only a solver's warm start
        "derivatives": int(
            ffi.cast(
                "uintptr_t",
                ffi.addressof(lib, "circuit_integrated_derivatives" if hyd.is_circuit else "model_derivatives"),
            )
        ),
        "state_offsets": np.array([lib.hc_state_offset(i) for i in range(n)], np.uintp),
        "derivative_offsets": np.array([lib.hc_derivative_offset(i) for i in range(n)], np.uintp),
        "offset": lambda name: lib.hc_variable_offset(hyd.table.index(name)),
    }


def _hydraulics_values(hyd) -> np.ndarray:
    """The binding's whole ModelData as a writable float64 view (state save/restore)."""
    return hyd._values


class CompiledRK4:
    """cosim/stepping/monolithic_rk4.c bound to one MonolithicSystem: the RK4 loop in C over the
    multibody kernel's and the hydraulics' own compiled functions."""

    def __init__(self, system: MonolithicSystem):
        import ctypes

        lib = compiled_library(RK4_SOURCE)
        f = lib.hc_monolithic_rk4
        P, I, D, L = ctypes.c_void_p, ctypes.c_int, ctypes.c_double, ctypes.c_long  # noqa: E741  (the C types' initials)
        f.argtypes = [
            P,  # the five handles: model, settings, data and two kernel functions
            P,
            P,
            P,
            P,
            P,
            P,
            P,
            P,
            I,
            I,
            P,
            P,
            I,
            P,
            P,
            I,
            P,
            P,
            P,
            P,
            P,
            I,
            P,
            P,
            P,
            P,
            D,
            D,
            L,
            P,
            P,
            P,
            L,
            P,
            I,  # the recorded variables: their count, offsets, and the rows of outputs
            P,
            P,
            P,
            P,
            ctypes.c_size_t,
        ]
        f.restype = I
        self.f = f
        self.s = system
        sim, hyd = system.sim, system.hyd
        mb = _multibody_handles(sim)
        self.mb = (mb["model"], mb["settings"], mb["data"], mb["update_elements"], mb["accelerations_updated"])
        self.z_buf, self.zd_buf = sim.z, sim.zd
        self.act_length, self.act_rate = sim.drive_positions, sim.drive_rates  # actuators, then joints
        hh = _hydraulics_handles(hyd)
        self.hyd = (hh["model"], hh["derivatives"])
        self.state_offsets, self.derivative_offsets = hh["state_offsets"], hh["derivative_offsets"]
        for name, value in coupling_arrays(system, hh["offset"]).items():  # act_index ... lower, upper
            setattr(self, name, value)
        record = list(system.cs.record)
        self.record_offsets = np.array([hh["offset"](r) for r in record] or [0], np.uintp)
        self.n_record = len(record)
        self.msg = ctypes.create_string_buffer(512)

    def run(self, y, t0, h, n_steps, c0, ch, c1, record_every):
        """(status, steps done, recorded rows, message); y is updated in place. A recorded row is
        the state, then its strokes, rates, forces and recorded variables (the layout of the
        Rosenbrock loop's rows), from the evaluation the loop made at that state."""
        import ctypes

        s = self.s
        ptr = lambda a: a.ctypes.data  # noqa: E731
        nc = len(s.command_names)
        c0, ch, c1 = (np.ascontiguousarray(c if nc else np.zeros((len(c), 1)), float) for c in (c0, ch, c1))
        n_rec = n_steps // record_every + 1
        record = np.full((n_rec, y.size), np.nan)
        outputs = np.full((n_rec, 3 * s.n_act + self.n_record), np.nan)
        done = ctypes.c_long(0)
        z_save, zd_save = self.z_buf.copy(), self.zd_buf.copy()
        status = self.f(
            *self.mb,
            ptr(self.z_buf),
            ptr(self.zd_buf),
            ptr(self.act_length),
            ptr(self.act_rate),
            s.nd,
            s.n_drives,
            *self.hyd,
            s.nh,
            ptr(self.state_offsets),
            ptr(self.derivative_offsets),
            s.n_act,
            ptr(self.act_index),
            ptr(self.closed),
            ptr(self.stroke_offsets),
            ptr(self.rate_offsets),
            ptr(self.force_offsets),
            nc,
            ptr(self.command_offsets),
            ptr(c0),
            ptr(ch),
            ptr(c1),
            float(t0),
            float(h),
            int(n_steps),
            ptr(y),
            ptr(self.lower),
            ptr(self.upper),
            int(record_every),
            ptr(record),
            self.n_record,
            ptr(self.record_offsets),
            ptr(outputs),
            ctypes.byref(done),
            self.msg,
            512,
        )
        self.z_buf[:], self.zd_buf[:] = z_save, zd_save
        return status, int(done.value), np.hstack((record, outputs)), self.msg.value.decode(errors="replace")


# --------------------------------------------------------------------------- integrators
class _Recorder:
    """Rows in the co-simulation's column layout (CoSimulation.columns), flushed in blocks
    to the same ResultsWriter and checked with the same divergence checks."""

    def __init__(
        self, system: MonolithicSystem, writer: ResultsWriter | None, block_steps: int = 200, snapshot_times=()
    ):
        self.s = system
        self.snapshot_times = sorted(snapshot_times)
        self.snapshots: list = []
        cs = system.cs
        self.cols = cs.columns()
        self.writer = writer
        self.block = np.empty((block_steps, len(self.cols)))
        self.n = 0
        self.taken = 0  # rows the last add_rows took
        self.kept: list[np.ndarray] = []
        self.p_min, self.p_max = cs.pressure_limits()
        self.error: DivergenceError | None = None
        # column positions by name (the co-simulation's layout, whatever its order)
        col = {c: i for i, c in enumerate(self.cols)}
        names = list(system.model.coordinate_names)
        acts = [a.actuator for a in system.binding.actuators]
        self.c_z = np.array([col[n] for n in names] + [col[f"{n}.rate"] for n in names], int)
        self.c_x = np.array([col[f"{a}.stroke"] for a in acts], int)
        self.c_v = np.array([col[f"{a}.strokeRate"] for a in acts], int)
        self.c_F = np.array([col[f"{a}.force"] for a in acts], int)
        self.c_cmd = np.array([col[c] for c in system.command_names], int)
        self.c_rec = np.array([col[r] for r in cs.record], int)
        self.i_rec = system.hyd.indices(cs.record)  # the recorded variables in the binding's values

    def add(self, t: float, y, command) -> bool:
        """Record the row at (t, y) (the system must have been evaluated at y); False if diverged."""
        s = self.s
        hyd = s.hyd
        row = self.block[self.n]
        row[0] = t
        row[self.c_z] = y[: 2 * s.nd]
        row[self.c_x] = s.u[s.stroke_pos]
        row[self.c_v] = s.u[s.rate_pos]
        row[self.c_F] = hyd.get_many(indices=s.force_index)
        row[self.c_cmd] = command
        row[self.c_rec] = hyd.get_many(indices=self.i_rec)
        if self.snapshot_times and t >= self.snapshot_times[0] - 1e-12:
            # the mechanics sit at y (the evaluation at y set them): draw the machine there
            self.snapshot_times.pop(0)
            self.snapshots.append((float(t), s.sim.marker_positions(), s.sim.body_poses()))
        self.n += 1
        if self.n == len(self.block):
            return self.flush()
        return True

    def add_rows(self, times, ys, strokes, rates, forces, commands, recorded) -> bool:
        """Record rows whose outputs the caller has (a compiled loop's), in blocks; False if diverged."""
        i, total = 0, len(times)
        self.taken = 0  # rows of this call taken (all, or up to the block whose checks stopped the run)
        while i < total:
            k = min(total - i, len(self.block) - self.n)
            rows = self.block[self.n : self.n + k]
            rows[:, 0] = times[i : i + k]
            rows[:, self.c_z] = ys[i : i + k, : 2 * self.s.nd]
            rows[:, self.c_x], rows[:, self.c_v], rows[:, self.c_F] = (
                strokes[i : i + k],
                rates[i : i + k],
                forces[i : i + k],
            )
            rows[:, self.c_cmd] = commands[i : i + k]
            rows[:, self.c_rec] = recorded[i : i + k]
            self.n += k
            i += k
            self.taken = i
            if self.n == len(self.block) and not self.flush():
                return False
        return True

    def flush(self) -> bool:
        if self.n == 0:
            return self.error is None
        if self.error is None:
            self.s.slave.get_outputs()  # the live outputs of the last row, for the block-end checks
        # also after an integrator's own stop: a row before it may already have left the bounds
        found = self.s.cs.check_rows(self.block[: self.n], self.cols, self.p_min, self.p_max)
        if found is not None and (self.error is None or found.time <= self.error.time):
            self.error = found
        part = self.block[: self.n].copy()
        if self.error is not None and self.error.row is not None:
            part = part[: self.error.row]  # the rows before the first bad one
        elif self.error is not None:
            # keep the rows up to the failure
            bad = np.nonzero(part[:, 0] > self.error.time)[0]
            part = part[: bad[0]] if bad.size else part
        if self.writer is not None:
            self.writer.write_block(part)
        self.kept.append(part)
        self.n = 0
        return self.error is None

    def data(self) -> np.ndarray:
        return np.concatenate(self.kept) if self.kept else np.zeros((0, len(self.cols)))


def _command_sampler(commands, names):
    if not names:
        return lambda times: np.zeros((np.size(times), 0))
    return lambda times: commands.sample(names, np.atleast_1d(np.asarray(times, float)))


def _breakpoints(commands, t0: float, t1: float) -> list[float]:
    """Times in (t0, t1) where a command jumps (steps switching on/off)."""
    pts = set()
    for sig in commands.signals.values():
        for attr in ("start_time", "end_time"):
            v = getattr(sig, attr, None)
            if v is not None and t0 < v < t1 and isinstance(sig, Step):
                pts.add(float(v))
    return sorted(pts)


def _adopt_state(system: MonolithicSystem, y: np.ndarray) -> None:
    """Algebraic states the last evaluation set in the C model (singular perturbation) → y."""
    y[2 * system.nd :] = system.hyd.state


def _accept(system: MonolithicSystem, t: float, y: np.ndarray, command) -> DivergenceError | None:
    """After a step to (t, y): None if every state is finite and every pressure state in
    range, with the outputs evaluated at y and its algebraic states adopted; else why not."""
    if not np.all(np.isfinite(y)):
        return DivergenceError(f"diverged at t = {t:.6g} s: a state is not finite", float(t), "state", math.nan)
    system.outputs_at(t, y, command)
    _adopt_state(system, y)
    return system.check_pressures(t, y)


def fixed_scale_jacobian(f, t: float, y: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """Forward-difference Jacobian of f(t, y) with the step of state k fixed at
    1e-7·max(|y_k|, scale_k). scipy's adaptive num_jac grows its step without bound on a
    column that is exactly zero (a singular-perturbation node, whose rate is 0 by
    construction); a step tied to each state's scale does not."""
    f0 = f(t, y)
    J = np.empty((y.size, y.size))
    for k in range(y.size):
        d = 1e-7 * max(abs(y[k]), scale[k])
        yp = y.copy()
        yp[k] += d
        J[:, k] = (f(t, yp) - f0) / d
    return J


def _left(t_end: np.ndarray, h: float) -> np.ndarray:
    """Times just before the step ends: commands are right-continuous (a step switches at
    t >= t_on), and a step [t_k, t_k+1] must see the command of its own interval, not
    the value that starts at t_k+1 (otherwise a jump on the grid costs an O(h) error)."""
    return t_end - 1e-9 * h


@register("monolithic", "rk4")
def integrate_rk4(system, y, t0, h, n_steps, sample, recorder, record_every, progress, wall0):
    """RK4 in compiled code (cosim/stepping/monolithic_rk4.c), in chunks so the progress bar moves
    and the rows are flushed as the run goes; the same steps as integrate_rk4_python. A row's
    outputs come from the loop's own evaluation at its state (the next step's first stage)."""
    compiled = CompiledRK4(system)
    chunk = max(record_every, (20000 // record_every) * record_every)
    done = 0
    y = np.array(y, float)
    while done < n_steps:
        n = min(chunk, n_steps - done)
        t_start = t0 + h * done
        times = t_start + h * np.arange(n + 1)
        status, k, rec, msg = compiled.run(
            y, t_start, h, n, sample(times), sample(times[:-1] + 0.5 * h), sample(_left(times[1:], h)), record_every
        )
        # the C loop's evaluations: the chunk's first stage, then four per step made (the last
        # is the next step's first stage, whose outputs are a row's)
        system.evaluations += 1 + 4 * k
        rows = k // record_every
        if rows:
            row_times = t_start + h * record_every * np.arange(1, rows + 1)
            taken = _record_compiled_rows(
                system, recorder, row_times, rec[1 : rows + 1], sample(row_times), compiled.n_record
            )
            if taken < rows:
                return rec[taken, : system.n].copy(), done + taken * record_every
        if status != 0:
            t_fail = t_start + h * (k + 1)
            text = {
                1: "a state left its range (non-finite, or a pressure outside "
                f"[0, {system.p_state_max / 1e5:g}] bar abs)",
                2: f"the hydraulics refused: {msg}",
                3: "the mechanics failed (mass matrix or non-finite accelerations)",
            }.get(status, msg)
            recorder.error = DivergenceError(
                f"diverged at t = {t_fail:.6g} s: {text}", float(t_fail), "state", math.nan
            )
            if k % record_every and k:
                pass  # the last rows between records are not kept (as with record_every in the co-simulation)
            return y, done + k
        if n % record_every and done + n == n_steps:
            # the final state when the run does not end on a record
            t = t0 + h * n_steps
            c = sample(t)[0]
            system.outputs_at(t, y, c)
            recorder.add(t, y.copy(), c)
        done += n
        if progress:
            progress.update(h * done, f"{h * done / max(time.perf_counter() - wall0, 1e-9):.1f}× real time")
    return y, done


def _rosenbrock_stretches(t0: float, t_end: float, cuts: list[float], h: float, rows_per_call: int):
    """[a, b] pieces of the run: split at the command jumps (the integrator restarts there, as
    the reference does) and at most rows_per_call macro steps long (the progress bar moves, Ctrl-C
    is seen between calls)."""
    edges = [t0, *cuts, t_end]
    out = []
    for a, b in zip(edges[:-1], edges[1:]):
        n = max(1, math.ceil((b - a) / (h * rows_per_call) - 1e-9))
        out += [(a + (b - a) * i / n, b if i == n - 1 else a + (b - a) * (i + 1) / n) for i in range(n)]
    return out


def _stretch_commands(sample, a: float, b: float, h: float, steps_only: bool = False):
    """The command table of one stretch: on the macro-step grid, the right limit at a and the
    left limit at b (a jump lies on a stretch's edge). With steps_only (every command a step,
    constant between the jumps that bound the stretches) its two ends: the same table, linear
    between."""
    eps = 1e-9 * (b - a)
    if steps_only:
        return np.array([a, b]), sample(np.array([a + eps, b - eps]))
    times = np.linspace(a, b, max(1, math.ceil((b - a) / h - 1e-9)) + 1)
    return times, sample(np.clip(times, a + eps, b - eps))


@register("monolithic", "rosenbrock")
def integrate_rosenbrock(
    system, y, t0, h, n_steps, sample, recorder, record_every, progress, wall0, commands=None, rtol=None
):
    """RODAS3 with error-controlled steps over the whole machine in compiled code
    (cosim/stepping/monolithic_rosenbrock.c); rows on the grid t0 + k·h·record_every, each at its
    Hermite state with one evaluation there, written as the co-simulation's rows."""
    from cosim.stepping.monolithic_rosenbrock import DEFAULT_RTOL, STATUS_TEXT, CompiledRosenbrock

    record = list(system.cs.record)
    compiled = CompiledRosenbrock(
        system, _hydraulics_handles(system.hyd), record, DEFAULT_RTOL if rtol is None else rtol
    )
    t_end = t0 + h * n_steps
    grid = t0 + h * np.arange(record_every, n_steps + 1, record_every)
    if n_steps % record_every:
        grid = np.append(grid, t_end)
    cuts = _breakpoints(commands, t0, t_end) if commands is not None else []
    steps_only = commands is not None and all(isinstance(sig, Step) for sig in commands.signals.values())
    y = np.array(y, float)
    dt = np.array([min(h, 1e-4)])
    done = 0
    for a, b in _rosenbrock_stretches(t0, t_end, cuts, h, rows_per_call=2000):
        eps = 1e-12 * max(1.0, abs(b))
        row_times = grid[(grid > a + eps) & (grid <= b + eps)]
        times, values = _stretch_commands(sample, a, b, h, steps_only)
        part = compiled.run(y, a, b, dt, times, values, row_times)
        taken = row_times[: part.done]
        if (
            _record_compiled_rows(system, recorder, taken, part.rows[: part.done], sample(taken), compiled.n_record)
            < part.done
        ):
            return y, done
        done = int(round((row_times[part.done - 1] - t0) / h)) if part.done else done
        if part.status != 0:
            recorder.error = _rosenbrock_divergence(system, part, STATUS_TEXT)
            break
        if progress:
            progress.update(b - t0, f"{(b - t0) / max(time.perf_counter() - wall0, 1e-9):.1f}× real time")
    else:
        done = n_steps
    stats = dict(zip(("accepted_steps", "rejected_steps", "jacobians", "evaluations"), map(int, compiled.stats)))
    system.rosenbrock_stats = {**stats, "rtol": compiled.rtol}
    system.evaluations += stats["evaluations"]
    return y, done


def _rosenbrock_divergence(system, part, status_text: dict) -> DivergenceError:
    """Why a stretch of the Rosenbrock loop stopped, naming the state that left its range."""
    t, i = part.t_reached, part.bad_entry
    if part.status == 1 and i >= 0:
        nd, names = system.nd, list(system.model.coordinate_names)
        name = names[i] if i < nd else f"{names[i - nd]}.rate" if i < 2 * nd else system.hyd.state_names[i - 2 * nd]
        value = part.bad_value
        if i in set(system.pressure_states.tolist()) and math.isfinite(value):
            why = (
                "a pressure above relief (a blocked motion such as an end stop or a closed valve, or a load the "
                "circuit cannot hold)"
                if value > 0.0
                else "a pressure below vacuum, which no step of an accurate integration reaches (a tighter --rtol)"
            )
            text = f"{name} = {value / 1e5:.5g} bar is outside [0, {system.p_state_max / 1e5:g}] bar (absolute, relief + margin): {why}"
        else:
            text = f"{name} = {value:.6g} is not finite"
        return DivergenceError(f"diverged at t = {t:.6g} s: {text}", t, name, value)
    if part.status == 1:
        return DivergenceError(
            f"diverged at t = {t:.6g} s: the models refused the new state: {part.message}", t, "state", math.nan
        )
    text = status_text.get(part.status, "")
    return DivergenceError(
        f"stopped at t = {t:.6g} s: {text}{': ' + part.message if part.message else ''}", t, "state", math.nan
    )


def _record_compiled_rows(system, recorder, times, rows, commands, n_record: int) -> int:
    """A compiled loop's rows (the state, then strokes, rates, forces and recorded variables)
    into the recorder, in blocks (a snapshot's row through the mechanics at its state, as
    recorder.add draws it); the number of rows taken, fewer than given when the recorder
    stops the run."""
    n, nb, done = system.n, system.n_act, len(times)
    i = 0
    while i < done:
        snap = recorder.snapshot_times[0] - 1e-12 if recorder.snapshot_times else math.inf
        j = int(np.searchsorted(times, snap, side="left")) if snap <= times[-1] else done
        j = max(j, i)
        block = slice(i, j)
        if not recorder.add_rows(
            times[block], rows[block, :n], rows[block, n : n + nb], rows[block, n + nb : n + 2 * nb],
            rows[block, n + 2 * nb : n + 3 * nb], commands[block], rows[block, n + 3 * nb : n + 3 * nb + n_record],
        ):  # fmt: skip
            return i + recorder.taken
        if j < done:  # the snapshot's row
            y = rows[j, :n].copy()
            system.outputs_at(float(times[j]), y, commands[j])
            if not recorder.add(float(times[j]), y, commands[j]):
                return j + 1
            j += 1
        i = j
    return done


@register("monolithic", "rk4-python")
def integrate_rk4_python(system, y, t0, h, n_steps, sample, recorder, record_every, progress, wall0):
    """The RK4 loop in Python: the readable form of monolithic_rk4.c (and its test)."""
    rhs = system.rhs
    times = t0 + h * np.arange(n_steps + 1)
    c0 = sample(times)  # at t_k (right limit), also the recorded value
    ch = sample(times[:-1] + 0.5 * h)
    c1 = sample(_left(times[1:], h))  # at t_k+1 (left limit)
    done = 0
    for k in range(n_steps):
        t = times[k]
        k1 = rhs(t, y, c0[k])
        k2 = rhs(t + 0.5 * h, y + 0.5 * h * k1, ch[k])
        k3 = rhs(t + 0.5 * h, y + 0.5 * h * k2, ch[k])
        k4 = rhs(times[k + 1], y + h * k3, c1[k])
        y = y + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        recorder.error = _accept(system, times[k + 1], y, c0[k + 1])
        if recorder.error is not None:
            break
        done = k + 1
        if not _record_and_report(
            recorder, progress, times, t0, wall0, y, c0[done], done, n_steps, record_every, every=500
        ):
            break
    return y, done


def _record_and_report(recorder, progress, times, t0, wall0, y, command, done, n_steps, record_every, every):
    """After step `done` of a Python step loop: record the row if due and update the
    progress bar every `every` steps; False when the recorder stops the run."""
    if (done % record_every == 0 or done == n_steps) and not recorder.add(times[done], y, command):
        return False
    if progress and done % every == 0:
        progress.update(
            times[done] - t0, f"{(times[done] - t0) / max(time.perf_counter() - wall0, 1e-9):.2f}× real time"
        )
    return True


class _Trapezoidal:
    """Implicit trapezoidal step of the coupled system (ALi3 for the mechanics, seed 000),
    Newton with a finite-difference tangent of the full coupled residual; with cut joints
    followed by the velocity and acceleration projections of ALi3-P (``project``)."""

    # ALi3-P projections after every converged step of a model with cut joints (a switch for
    # the tests that show what they remove; open trees have none either way)
    projections = True

    def __init__(self, system: MonolithicSystem, tol: float = 1e-9, max_iter: int = 12):
        self.s = system
        self.tol = tol
        self.max_iter = max_iter
        self.J_lu = None
        self.J_h = None
        self.iterations = 0
        self.jacobians = 0
        model = system.model
        self.nr = model.n_cut_rows
        self.lam = np.zeros(self.nr)
        handles = _multibody_handles(system.sim)
        self.alpha = handles["alpha"] if self.nr else 0.0
        self.projection_tol, self.projection_max_iter = handles["projection_tol"], handles["projection_max_iter"]
        self.scale = np.concatenate([np.ones(system.nd), system.nominal])

    def project(self, z1, zd1, zdd1, h):
        """ALi3-P velocity and acceleration projections (seed 000; docs/theory.md, "The trapezoidal rule with ALi3-P"),
        mass-orthogonal: (M + k Phi_z^T Phi_z) zd = M zd* - Phi_z^T s and the same for zdd with
        the offset dot(Phi_z) zd, k = alpha h^2/4, each iterated s <- s + k (Phi_z x + offset)
        to the exact projection onto Phi_z zd = 0 / Phi_z zdd + dot(Phi_z) zd = 0, as the
        engine's iterated_projection (cosim/multibody/kernel.c) does. W = M, not the seed's
        M + h/2 C + h^2/4 K: what stiffens and damps this system is the hydraulics (the cylinder
        force follows the pressure states, not z), which has no mechanical K, C; the iterated
        fixed point is the W-orthogonal projection whatever alpha, and M makes it the
        correction of least kinetic energy (the engine's W is M too on a model without
        spring-dampers)."""
        import scipy.linalg

        sim = self.s.sim
        M = sim.mass_matrix(z1)
        phiz = sim.constraints(z1, zd1)[1]
        k = self.alpha * h * h / 4.0
        factor = scipy.linalg.cho_factor(M + k * phiz.T @ phiz)

        def iterated(rhs, offset):
            sigma = k * offset
            previous = math.inf
            for _ in range(self.projection_max_iter + 1):
                x = scipy.linalg.cho_solve(factor, rhs - phiz.T @ sigma)
                residual = phiz @ x + offset
                worst = float(np.max(np.abs(residual)))
                # stop when met, after the engine's refinements, or when rounding stalls it
                if worst <= self.projection_tol or not worst < previous:
                    break
                previous = worst
                sigma = sigma + k * residual
            return x

        zd = iterated(M @ zd1, np.zeros(self.nr))
        zdd = iterated(M @ zdd1, _constraint_velocity_term(sim, z1, zd))
        return zd, zdd

    def residual(self, w, t1, h, z0, zd0, zdd0, xh0, g0, c1):
        s = self.s
        nd = s.nd
        z1, xh1 = w[:nd], w[nd:] * s.nominal
        dz = z1 - z0
        zd1 = 2.0 / h * dz - zd0
        zdd1 = 4.0 / (h * h) * dz - 4.0 / h * zd0 - zdd0
        g1, F = s.hydraulics(t1, z1, zd1, xh1, c1)
        s.forces[s.act] = F
        sim = s.sim
        M = sim.mass_matrix(z1)
        Q = sim.generalized_forces(z1, zd1, s.forces)
        r_m = M @ zdd1 - Q
        if self.nr:
            phi, phiz, _ = sim.constraints(z1, zd1)
            r_m += phiz.T @ (self.alpha * phi + self.lam)
        r_m *= h * h / 4.0
        # mechanics residual per unit of joint coordinate: divide by the mass-matrix diagonal
        r_m /= np.diag(M)
        r_h = (xh1 - xh0 - 0.5 * h * (g0 + g1)) / s.nominal
        return np.concatenate([r_m, r_h]), zd1, zdd1, g1

    def jacobian(self, w, args):
        import scipy.linalg

        # w is scaled (joint coordinates, hydraulic states / nominal): unit scale per entry
        J = fixed_scale_jacobian(lambda _t, v: self.residual(v, *args)[0], 0.0, w, np.ones(w.size))
        self.jacobians += 1
        self.J_lu = scipy.linalg.lu_factor(J)

    def step(self, t0, h, z0, zd0, zdd0, xh0, g0, c1):
        import scipy.linalg

        s = self.s
        nd = s.nd
        t1 = t0 + h
        args = (t1, h, z0, zd0, zdd0, xh0, g0, c1)
        w_pred = np.concatenate([z0 + h * zd0 + 0.5 * h * h * zdd0, (xh0 + h * g0) / s.nominal])
        fresh = False
        if self.J_lu is None or self.J_h != h:
            self.jacobian(w_pred, args)
            self.J_h, fresh = h, True
        for _attempt in range(2):
            w = w_pred.copy()
            self.lam[:] = 0.0
            prev = math.inf
            for it in range(self.max_iter):
                r, zd1, zdd1, g1 = self.residual(w, *args)
                dw = scipy.linalg.lu_solve(self.J_lu, -r)
                w += dw
                if self.nr:
                    phi = s.sim.constraints(w[:nd], zd1)[0]
                    self.lam += self.alpha * phi
                norm = float(np.max(np.abs(dw)))
                self.iterations += 1
                if not math.isfinite(norm):
                    break
                if norm < self.tol:
                    r, zd1, zdd1, g1 = self.residual(w, *args)
                    if it > 4:
                        self.J_lu = None  # slow: fresh tangent next step
                    z1, xh1 = w[:nd].copy(), w[nd:] * s.nominal
                    if self.nr and self.projections:
                        zd1, zdd1 = self.project(z1, zd1, zdd1, h)
                        # g_n+1 of the next step at the projected rates (the actuator rate moved)
                        g1 = s.hydraulics(t1, z1, zd1, xh1, c1)[0]
                    return z1, zd1, zdd1, xh1, g1
                if it >= 3 and norm > 0.9 * prev:
                    break  # not contracting with this tangent
                prev = norm
            if fresh:
                break
            self.jacobian(w_pred, args)
            fresh = True
        raise CosimError(
            f"trapezoidal Newton did not converge at t = {t1:.6g} s (h = {h:g} s)"
            + (f"; {self.penalty_advice(z0, h)}" if self.nr else "")
        )

    def penalty_advice(self, z, h: float) -> str:
        """With cut joints the multipliers contract by ~1/(1 + r) per iteration,
        r = alpha h^2/4 |Phi_z|^2 / M (docs/multibody.md, "Choosing α"): say r and the alpha for r = 10."""
        sim = self.s.sim
        M = sim.mass_matrix(z)
        rows = sim.constraints(z, np.zeros_like(z))[1]
        rows = rows[np.any(rows != 0.0, axis=1)]
        mass, gain = float(np.max(np.diag(M))), float(np.mean(np.sum(rows**2, axis=1))) * h * h / 4.0
        return (
            f"r = alpha h^2/4 |Phi_z|^2 / M = {self.alpha * gain / mass:.3g} (needs r >~ 10): "
            f"pass mechanics={{'alpha': {10 * mass / gain:.1e}}} or more"
        )


@register("monolithic", "trapezoidal")
def integrate_trapezoidal(system, y, t0, h, n_steps, sample, recorder, record_every, progress, wall0):
    s = system
    nd = s.nd
    times = t0 + h * np.arange(n_steps + 1)
    cmd = sample(times)  # right limits (recorded, and g_n of each step)
    cmd_end = sample(_left(times[1:], h))  # left limits at t_n+1 (g_n+1 of each step)
    trap = _Trapezoidal(system)
    z, zd, xh = y[:nd].copy(), y[nd : 2 * nd].copy(), y[2 * nd :].copy()
    f = s.rhs(t0, y, cmd[0])
    zdd, g = f[nd : 2 * nd].copy(), f[2 * nd :].copy()
    _adopt_state(s, y)
    xh = y[2 * nd :].copy()
    done = 0
    for k in range(n_steps):
        if k and not np.array_equal(cmd[k], cmd_end[k - 1]):
            # a command jump at t_n: g_n with the new command (x_h, z, ż unchanged)
            g = s.hydraulics(times[k], z, zd, xh, cmd[k])[0]
        try:
            z, zd, zdd, xh, g = trap.step(times[k], h, z, zd, zdd, xh, g, cmd_end[k])
        except CosimError as e:
            recorder.error = DivergenceError(str(e), float(times[k + 1]), "newton", math.nan)
            break
        y = np.concatenate([z, zd, xh])
        recorder.error = _accept(s, times[k + 1], y, cmd[k + 1])
        if recorder.error is not None:
            break
        xh = y[2 * nd :].copy()
        done = k + 1
        if not _record_and_report(
            recorder, progress, times, t0, wall0, y, cmd[done], done, n_steps, record_every, every=200
        ):
            break
    system.newton = {"iterations": trap.iterations, "jacobians": trap.jacobians}
    return y, done


@register("monolithic", "reference")
def integrate_reference(
    system,
    y,
    t0,
    h,
    n_steps,
    sample,
    recorder,
    record_every,
    progress,
    wall0,
    commands=None,
    rtol: float = REFERENCE_RTOL,
    method: str = "Radau",
):
    """solve_ivp between the command discontinuities; rows on the grid t0 + k·h·record_every."""
    from scipy.integrate import solve_ivp

    s = system
    nd = s.nd
    t_end = t0 + h * n_steps
    grid = t0 + h * np.arange(0, n_steps + 1, record_every)
    if grid[-1] < t_end - 1e-12 * max(1.0, t_end):
        grid = np.append(grid, t_end)
    # absolute tolerances from each state's scale: joint coordinates ~1, rates ~1, pressures by nominal
    atol = rtol * np.concatenate([np.ones(2 * nd), s.nominal])
    cuts = [t0] + _breakpoints(commands, t0, t_end) + [t_end] if commands is not None else [t0, t_end]

    segment = [t0, t_end]

    def command(t):
        # inside the current segment [a, b): the command of that interval, also at t = b
        a, b = segment
        return sample(min(max(t, a), b - 1e-9 * (b - a)))[0]

    work = {"evaluations": 0, "reached": t0}

    def rhs(t, yy, c):
        work["evaluations"] += 1
        span = work["reached"] - segment[0]
        if work["evaluations"] > REFERENCE_EVALUATIONS_BASE + REFERENCE_EVALUATIONS_PER_S * span:
            raise _ReferenceStalled(work["reached"], work["evaluations"], span)
        return s.rhs(t, yy, c)

    def f(t, yy):
        work["reached"] = max(work["reached"], t)
        return rhs(t, yy, command(t))

    y_scale = np.concatenate([np.ones(2 * nd), s.nominal])

    def jac(t, yy):
        c = command(t)  # the command held over the differences
        return fixed_scale_jacobian(lambda tt, v: rhs(tt, v, c), t, yy, y_scale)

    n_done = 0
    stats = {"nfev": 0, "njev": 0, "nlu": 0}
    for a, b in zip(cuts[:-1], cuts[1:]):
        # rows of this segment (a breakpoint row belongs to the segment that starts there);
        # b is always evaluated, for the restart of the next segment
        last = b == t_end
        eps_a, eps_b = 1e-12 * max(1.0, abs(a)), 1e-12 * max(1.0, abs(b))
        after_a = (grid > a + eps_a) if a == t0 else (grid >= a - eps_a)  # t0's row is already recorded
        sel = after_a & ((grid < b - eps_b) | last)
        t_eval = np.unique(np.append(grid[sel], b))
        segment[:] = [a, b]
        work.update(evaluations=0, reached=a)
        try:
            sol = solve_ivp(f, (a, b), y, method=method, rtol=rtol, atol=atol, t_eval=t_eval, jac=jac)
        except _ReferenceStalled as stall:
            recorder.error = stall.error(a)
            break
        for key in stats:
            stats[key] += int(getattr(sol, key, 0))
        if sol.status != 0:
            recorder.error = DivergenceError(
                f"reference solver failed at t = {sol.t[-1]:.6g} s: {sol.message}",
                float(sol.t[-1]),
                "solve_ivp",
                math.nan,
            )
            break
        keep = set(np.round(grid[sel], 12).tolist())
        for j, t in enumerate(sol.t):
            if round(float(t), 12) not in keep:
                continue
            yy = sol.y[:, j].copy()
            c = sample(t)[0]
            s.outputs_at(t, yy, c)
            n_done += 1
            if not recorder.add(float(t), yy, c):
                break
        y = sol.y[:, -1].copy()
        if progress:
            progress.update(b - t0, "reference")
        if recorder.error is not None:
            break
    system.reference_stats = stats
    return y, int(round(n_done * record_every))


# the integrators by method: the stepping registry's 'monolithic' steppers (cosim/stepping/protocol.py),
# each the whole run of steps from y at t0 (one C call per block for rk4, trapezoidal)
_INTEGRATORS = registered("monolithic")


# --------------------------------------------------------------------------- public entry point
def monolithic_system(
    model=None, *, preset: str | None = None, hydraulics_values: dict | None = None, mechanics: dict | None = None
):
    """(system, model file) for a model file / Model / None (the shipped crane). ``mechanics``:
    settings of the multibody Simulator (e.g. {"alpha": 1e11}; default its own defaults)."""
    from cosim.multibody import Simulator

    model, binding, model_file = load_machine(model)
    if binding.fmus:
        raise CosimError(
            f"{binding.source}: the monolithic coupling integrates the mechanics and the hydraulics "
            f"only; this machine's [[cosim.fmus]] ({', '.join(f.name for f in binding.fmus)}) "
            f"need the co-simulation (--coupling cosim)"
        )
    source = binding.fmu_model()
    if source is None:
        raise CosimError(
            f"{binding.source}: [cosim] names no 'fmu' model; the monolithic coupling compiles "
            "that model's C sources through the cffi binding"
        )
    preset = preset if preset is not None else binding.default_preset
    slave = CompiledSlave(source, preset, hydraulics_values)
    simulator = None
    if mechanics:
        try:
            simulator = Simulator(model, **mechanics)
        except (TypeError, ValueError) as e:
            raise CosimError(f"mechanics settings {mechanics!r}: {e}") from None
    return MonolithicSystem(model, binding, slave, simulator), model_file


def run_monolithic(
    model=None,
    *,
    method: str = "rk4",
    preset: str | None = None,
    inputs=None,
    duration: float | None = None,
    step: float | None = None,
    parameters: dict | None = None,
    output_dir=None,
    plots: bool = True,
    progress: bool | None = None,
    record_every: int = 1,
    z0=None,
    equilibrium: bool = True,
    hydraulics_values: dict | None = None,
    rtol: float | None = None,
    reference_method: str = "Radau",
    mechanics: dict | None = None,
    log=None,
    formats=("csv",),
    report: bool | None = None,
) -> RunResult:
    """Simulate a machine with its hydraulics as one system of equations (seed 000).

    Same arguments as ``cosim.run_cosim`` where they mean the same thing; ``step`` is the
    integrator's fixed step (s; default the binding's macro step), and for ``method =
    'reference'`` the spacing of the output rows. ``method``: 'rk4', 'trapezoidal' or
    'reference' (solve_ivp with ``reference_method`` 'Radau' or 'BDF' at ``rtol`` ≤ 1e-8).
    ``hydraulics_values``: start values of hydraulic parameters (what fmu_values are for the
    FMU). ``mechanics``: keyword settings of the multibody Simulator, e.g. {"alpha": 1e11} for the
    trapezoidal rule on a heavy closed loop (docs/multibody.md, "Choosing α"). Returns a RunResult with
    the co-simulation's columns and summary keys; ``formats`` as for run_cosim."""
    if method not in METHODS:
        raise CosimError(f"monolithic method {method!r} unknown; allowed: {', '.join(METHODS)}")
    if reference_method not in ("Radau", "BDF"):
        raise CosimError(f"reference method {reference_method!r} unknown; allowed: Radau, BDF")
    rtol = _method_rtol(method, rtol)
    system, model_file = monolithic_system(
        model, preset=preset, hydraulics_values=hydraulics_values, mechanics=mechanics
    )
    binding = system.binding
    commands = as_commands(inputs, binding)
    duration = binding.duration if duration is None else float(duration)
    h = binding.macro_step if step is None else float(step)
    duration, h = check_run_length(duration, h, "step")
    if not (isinstance(record_every, int) and record_every >= 1):
        raise CosimError(f"record_every {record_every!r} must be a whole number ≥ 1")
    n_steps = step_count(duration, h)

    commands.sample(list(binding.command_names), np.zeros(1))  # valve names, before any folder is touched
    # the run writes into a working folder beside output_dir, moved into place at the end
    # (cosim/run/envelope.py, as cosim run does): a refused run changes nothing
    report = plots if report is None else report  # report.html, as run_cosim writes it
    envelope = RunEnvelope(output_dir, plots=plots, log=log, formats=formats, report=bool(report))
    with envelope:
        return _run_monolithic(
            system,
            model_file,
            binding,
            commands,
            method,
            duration,
            h,
            n_steps,
            parameters,
            envelope,
            progress,
            record_every,
            z0,
            equilibrium,
            rtol,
            reference_method,
        )


def _method_rtol(method: str, rtol: float | None) -> float | None:
    """The relative tolerance of an error-controlled method (its default for None), checked;
    None for the fixed-step methods, which take none."""
    from cosim.stepping.monolithic_rosenbrock import DEFAULT_RTOL, RTOL_RANGE

    if method == "reference":
        rtol = REFERENCE_RTOL if rtol is None else float(rtol)
        if not (0 < rtol <= 1e-8):
            raise CosimError(f"reference rtol {rtol:g} out of range (allowed: 0 < rtol ≤ 1e-8)")
        return rtol
    if method == "rosenbrock":
        rtol = DEFAULT_RTOL if rtol is None else float(rtol)
        lo, hi = RTOL_RANGE
        if not (lo <= rtol <= hi):
            raise CosimError(f"rosenbrock rtol {rtol:g} out of range (allowed: {lo:g} ≤ rtol ≤ {hi:g})")
        return rtol
    if rtol is not None:
        raise CosimError(
            f"rtol is a tolerance of the error-controlled methods (rosenbrock, reference); the {method} "
            "method takes a fixed step (--macro-step): drop it"
        )
    return None


def _run_monolithic(
    system,
    model_file,
    binding,
    commands,
    method,
    duration,
    h,
    n_steps,
    parameters,
    envelope: RunEnvelope,
    progress,
    record_every,
    z0,
    equilibrium,
    rtol,
    reference_method,
) -> RunResult:
    y = system.start(z0=z0, parameters=parameters, equilibrium=equilibrium)
    t0 = system.t0
    sample = _command_sampler(commands, system.command_names)
    writer = envelope.results_writer(system.cs.columns(), system.cs.column_info())
    recorder = _Recorder(system, writer, snapshot_times=envelope.snapshot_times(duration, t0))
    bar = envelope.progress_bar(duration, f"monolithic {method} ", progress)
    _build_compiled_loop(method)  # a first run compiles it: set-up, not the timed run
    wall0 = time.perf_counter()
    try:
        interrupted = _integrate(
            system,
            y,
            t0,
            h,
            n_steps,
            sample,
            recorder,
            record_every,
            bar,
            wall0,
            method,
            dict(commands=commands, rtol=rtol, method=reference_method),
        )
    finally:
        bar.close()
        envelope.close_writer()
    wall = time.perf_counter() - wall0
    data = recorder.data()
    simulated = float(data[-1, 0] - t0) if data.shape[0] else 0.0
    done = int(round(simulated / h)) if interrupted else recorder.done
    if method == "reference":
        label = f"reference ({reference_method}, rtol {rtol:g})"
    elif method == "rosenbrock":
        label = f"rosenbrock (RODAS3, rtol {rtol:g})"
    else:
        label = method
    summary = system.cs.summarize(
        recorder.cols, data, simulated, wall, max(done, 1), h, f"monolithic {label}", commands, recorder.error
    )
    summary.pop("fmu", None)
    if interrupted:
        summary["stopped"] = f"interrupted at t = {t0 + simulated:.6g} s"
    summary.update(
        coupling="monolithic",
        method=method,
        hydraulics=str(system.slave.path),
        rhs_evaluations=system.evaluations,
        model=str(model_file),
    )
    if recorder.error is not None and not interrupted:
        e = recorder.error
        summary["divergence"] = {
            "time_s": e.time,
            "variable": e.variable,
            "value": e.value,
            "in": "the monolithic system",
            "cause": (
                "a pressure beyond relief + margin (a blocked motion or a load the circuit cannot hold): the "
                "steps are error-controlled, so a tighter --rtol moves the stop only where the physics does not"
                if method == "rosenbrock"
                else f"the {method} step {h:g} s is too long for the system's stiffest mode, or "
                "a load the circuit cannot hold; try a shorter step or --method trapezoidal"
            ),
        }
    if getattr(system, "newton", None):
        summary["newton"] = system.newton
    if getattr(system, "reference_stats", None):
        summary["reference_stats"] = system.reference_stats
    if getattr(system, "rosenbrock_stats", None):
        summary["rosenbrock_stats"] = system.rosenbrock_stats
    result = RunResult(recorder.cols, data, summary, error=recorder.error, snapshots=recorder.snapshots)
    stop = envelope.complete(
        result,
        run_plots(result, system.model, binding),
        RunInterrupted(result) if interrupted else None,
        on_interrupt=lambda: RunInterrupted(result),
        report=run_report(result, system.model, binding),
    )
    if stop is not None:
        raise stop
    return result


def _build_compiled_loop(method: str) -> None:
    """Build (or load from the cache) the C loop of ``method`` before the run's clock starts, so
    that the wall time and real-time factor of a first run are its integration's. A build that
    fails is left to the integrator, which reports it as it always has."""
    from cosim.stepping.monolithic_rosenbrock import SOURCE as ROSENBROCK_SOURCE

    source = {"rk4": RK4_SOURCE, "rosenbrock": ROSENBROCK_SOURCE}.get(method)
    if source is None:
        return
    try:
        compiled_library(source)
    except Exception:  # noqa: BLE001 — the integrator raises it again, in its place
        pass


def _integrate(system, y, t0, h, n_steps, sample, recorder, record_every, bar, wall0, method, reference) -> bool:
    """The integrator's steps from the start row; True when Ctrl-C stopped them. An
    evaluation refused mid-step (a stage state the C models reject) is the run diverging
    there; the rows recorded so far are kept either way (``recorder.done``: steps made)."""
    from cosim.machine.hydraulics import HydraulicsError
    from cosim.multibody import SimulationError

    interrupted = False
    recorder.done = 0
    c0 = sample(t0)[0]
    system.outputs_at(t0, y, c0)
    _adopt_state(system, y)
    recorder.add(t0, y, c0)
    if method == "reference":
        kwargs = reference
    elif method == "rosenbrock":
        kwargs = dict(commands=reference["commands"], rtol=reference["rtol"])
    else:
        kwargs = {}
    try:
        y, recorder.done = _INTEGRATORS[method](
            system, y, t0, h, n_steps, sample, recorder, record_every, bar, wall0, **kwargs
        )
    except (CosimError, HydraulicsError, SimulationError) as e:
        t_last = float(recorder.block[recorder.n - 1, 0]) if recorder.n else t0
        recorder.error = recorder.error or DivergenceError(
            f"stopped after t = {t_last:.6g} s: {e}", t_last, "evaluation", math.nan
        )
    except KeyboardInterrupt:  # Ctrl-C: keep the rows so far, write the files, then stop the caller
        interrupted = True
    recorder.flush()
    return interrupted


__all__ = ["run_monolithic", "monolithic_system", "MonolithicSystem", "CompiledSlave", "METHODS"]
