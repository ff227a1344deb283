"""cosim/stepping/monolithic_rosenbrock.c bound to one MonolithicSystem: the monolithic machine
by the error-controlled RODAS3 in one C call per stretch of the run (cosim/stepping/monolithic.py,
method "rosenbrock", runs it).

The C loop calls the multibody kernel and the hydraulics binding's own functions through their
addresses (the same evaluations as the RK4 loop's), the circuit's analytic partials
(circuit_jacobian_assembled) for the hydraulic blocks of the Jacobian and the circuit's LU
(circuit_lu_factor / circuit_lu_solve) for the linear solves: nothing of the physics is here.
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cosim.errors import CosimError
from cosim.stepping.compiled import compiled_library, coupling_arrays, multibody_handles

# at least as accurate as the co-simulation on the shipped machines' default runs, or within a tenth
# of a bar of it (scripts/bench_machines.py: the forestry crane's 0.21 bar against 0.13)
DEFAULT_RTOL = 1e-5
RTOL_RANGE = (1e-10, 0.1)
SOURCE = Path(__file__).resolve().parent / "monolithic_rosenbrock.c"  # resolved once (a filesystem walk)
MECHANICS_MAX, STATES_MAX = 32, 384  # monolithic_rosenbrock.c: MECH_MAX, 2 MAX_N + MAX_N
STATUS_TEXT = {
    1: "a state left its range (non-finite, a pressure outside [0, relief + margin] bar abs, or refused by the models)",
    2: "the hydraulics refused the start of a stretch",
    3: "the mechanics failed (mass matrix or non-finite accelerations)",
    4: "bad arguments",
    5: "the step size collapsed",
}


@dataclass
class Stretch:
    """What one call returned: status (0 ok), the rows made (rows[:done]), the time reached and
    the C loop's message."""

    status: int
    rows: np.ndarray
    done: int
    t_reached: float
    message: str
    bad_entry: int = -1  # the entry of y out of its range where status is 1 (-1: the models refused)
    bad_value: float = float("nan")


class CompiledRosenbrock:
    """The C loop's arguments, prepared once for a MonolithicSystem (``hydraulics``: its binding's
    handles, monolithic.py ``_hydraulics_handles``); ``run`` integrates one stretch."""

    def __init__(self, system, hydraulics: dict, record: list[str], rtol: float):
        hyd = system.hyd
        if not hyd.is_circuit:
            raise CosimError(
                f"{hyd.table.source}: the monolithic Rosenbrock integrator needs a circuit's analytic "
                "Jacobian; this hydraulics model is a variable table without one (use --method rk4)"
            )
        if system.nd > MECHANICS_MAX or system.n_act > MECHANICS_MAX or system.n > STATES_MAX:
            raise CosimError(
                f"the monolithic Rosenbrock integrator holds at most {MECHANICS_MAX} joint coordinates and "
                f"{MECHANICS_MAX} bound drives and {STATES_MAX} states in all; this machine has {system.nd}, "
                f"{system.n_act} and {system.n} (use --method rk4 or trapezoidal, or the co-simulation)"
            )
        lo, hi = RTOL_RANGE
        if not (lo <= rtol <= hi):
            raise CosimError(f"rosenbrock rtol {rtol:g} out of range (allowed: {lo:g} ≤ rtol ≤ {hi:g})")
        lib = compiled_library(SOURCE)
        self.f = lib.hc_monolithic_rosenbrock
        self.f.restype = ctypes.c_int
        self.s, self.rtol = system, float(rtol)
        sim = system.sim
        mb = multibody_handles(sim)
        self.mb = (mb["model"], mb["settings"], mb["data"], mb["update_elements"], mb["accelerations"])
        self.mb += (mb["accelerations_updated"], mb["drive_response"])
        self.z_buf, self.zd_buf = sim.z, sim.zd
        self.act_length, self.act_rate = sim.drive_positions, sim.drive_rates
        ffi, clib = hyd.ffi, hyd.lib
        address = lambda name: int(ffi.cast("uintptr_t", ffi.addressof(clib, name)))  # noqa: E731
        self.hyd = (hydraulics["model"], hydraulics["derivatives"])
        self.linear = (address("circuit_jacobian_assembled"), address("circuit_lu_factor"), address("circuit_lu_solve"))
        off = hydraulics["offset"]
        index = hyd.table.index  # a value reference by name (its error names the model)
        acts = system.binding.actuators
        self.state_offsets, self.derivative_offsets = hydraulics["state_offsets"], hydraulics["derivative_offsets"]
        for name, value in coupling_arrays(system, off).items():  # act_index ... lower, upper
            setattr(self, name, value)
        states = hyd.table.states  # (state, derivative) variable pairs
        self.held = np.zeros(max(system.nh, 1), np.intc)
        clib.hc_held_states(hyd._m, ffi.cast("int *", ffi.from_buffer(self.held)))
        # the partials: of the integrated states' rates (an algebraic slot's is 0) and the forces, by
        # the states, strokes, rates and commands
        unknown = [index(d.name) for i, (_, d) in enumerate(states) if not self.held[i]]
        unknown += [index(a.force) for a in acts]
        known = [index(s.name) for s, _ in states] + [index(a.stroke) for a in acts]
        known += [index(a.rate) for a in acts] + [index(c) for c in system.command_names]
        self.vr_unknown = np.array(unknown, np.uint32)
        self.vr_known = np.array(known, np.uint32)
        self.scale = np.concatenate([np.ones(2 * system.nd), system.nominal])
        self.record_offsets = np.array([off(r) for r in record] or [0], np.uintp)
        self.n_record = len(record)
        self.row_length = system.n + 3 * len(acts) + len(record)
        self.stats = np.zeros(4, np.int64)  # accepted, rejected, Jacobians, evaluations
        self.msg = ctypes.create_string_buffer(512)
        self._fixed_arguments()

    def _fixed_arguments(self) -> None:
        """The C loop's arguments that stay for every stretch (the models' handles, the coupling's
        arrays, the tolerance), converted to ctypes once."""
        s = self.s
        P = lambda a: ctypes.c_void_p(a.ctypes.data)  # noqa: E731
        I, D = ctypes.c_int, ctypes.c_double  # noqa: E741  (the C types' initials)
        self._head = (
            *(ctypes.c_void_p(a) for a in self.mb),
            P(self.z_buf), P(self.zd_buf), P(self.act_length), P(self.act_rate), I(s.nd), I(s.n_drives),
            *(ctypes.c_void_p(a) for a in self.hyd), I(s.nh), P(self.state_offsets), P(self.derivative_offsets),
            I(s.n_act), P(self.act_index), P(self.closed), P(self.stroke_offsets), P(self.rate_offsets),
            P(self.force_offsets), I(len(s.command_names)), P(self.command_offsets),
            *(ctypes.c_void_p(a) for a in self.linear), P(self.vr_unknown), P(self.vr_known), P(self.held),
            P(self.scale), D(self.rtol),
        )  # fmt: skip
        self._bounds = (P(self.lower), P(self.upper))
        self._record = (I(self.n_record), P(self.record_offsets))
        self._tail = (P(self.stats),)

    def jacobian(self, y, t: float, command, slope=None) -> tuple[np.ndarray, np.ndarray]:
        """(J, f_t) at (t, y) as the C loop assembles them: J = df/dy, f_t = df/dt with the commands
        at `command` moving at `slope` per s (None: held)."""
        n = self.s.n
        out = np.zeros(n * n + n)
        c0 = np.asarray(command, float)
        values = np.array([c0, c0 + (0.0 if slope is None else np.asarray(slope, float))]).reshape(2, -1)
        part = self.run(np.array(y, float), t, t + 1.0, np.array([1e-3]), [t, t + 1.0], values, [], jacobian_out=out)
        if part.status != 0:
            raise CosimError(f"the Jacobian at t = {t:g} s: {STATUS_TEXT.get(part.status, part.message)}")
        return out[: n * n].reshape(n, n), out[n * n :]

    def run(self, y, t0: float, t_end: float, dt: np.ndarray, times, values, row_times, jacobian_out=None) -> Stretch:
        """Integrate y (in place) from t0 to t_end with the commands `values` at `times` (linear
        between), rows at `row_times` in (t0, t_end]; dt: the step proposal, carried (in place)."""
        s = self.s
        P = lambda a: ctypes.c_void_p(a.ctypes.data)  # noqa: E731
        I, D = ctypes.c_int, ctypes.c_double  # noqa: E741  (the C types' initials)
        nc = len(s.command_names)
        times = np.ascontiguousarray(times, float)
        values = np.ascontiguousarray(values if nc else np.zeros((len(times), 1)), float)
        row_times = np.ascontiguousarray(row_times, float)
        rows = np.full((max(len(row_times), 1), self.row_length), np.nan)
        done, reached = ctypes.c_int(0), ctypes.c_double(t0)
        bad_entry, bad_value = ctypes.c_int(-1), ctypes.c_double(float("nan"))
        z_save, zd_save = self.z_buf.copy(), self.zd_buf.copy()
        status = self.f(
            *self._head, I(len(times)), P(times), P(values), D(t0), D(t_end), P(y), P(dt), D(t_end - t0),
            *self._bounds, I(len(row_times)), P(row_times), *self._record, P(rows), ctypes.byref(done),
            ctypes.byref(reached), ctypes.byref(bad_entry), ctypes.byref(bad_value), *self._tail,
            None if jacobian_out is None else P(jacobian_out), self.msg, ctypes.c_size_t(512),
        )  # fmt: skip
        self.z_buf[:], self.zd_buf[:] = z_save, zd_save
        message = self.msg.value.decode(errors="replace")
        return Stretch(
            int(status), rows, int(done.value), float(reached.value), message, bad_entry.value, bad_value.value
        )
