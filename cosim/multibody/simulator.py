"""Simulator: the workspace (Data) of a Model plus the compiled kernel.

Every buffer the kernel touches is a numpy array allocated here once; the C
structs hold pointers into them, so ``sim.z``, ``sim.zd`` and
``sim.actuator_forces`` are writable views of the C state, and a step is one
cffi call with no allocation.
"""

from __future__ import annotations

import numpy as np

from fmu_build.errors import RunFailure

from ._build import load_kernel
from .model import Model

KERNEL_ERRORS = {
    1: "the (penalized) mass matrix is not positive definite",
    2: "the Newton iteration of the trapezoidal rule did not converge (with cut joints the ALi3 multipliers "
    "converge fast only while alpha h^2/4 |Phi_z|^2 is large against the joint-space mass: raise alpha, "
    "the step, or newton_max_iter)",
    3: "the position projection on the cut-joint constraints did not converge",
    4: "the state became non-finite (NaN or inf)",
}


# "mass_matrix": R^T M R and Cholesky (seed 001 eq. 9); "articulated": the O(N)
# articulated-inertia recursion in the same composite coordinates (open trees only).
FORWARD_DYNAMICS = ("auto", "mass_matrix", "articulated")


def _buffer(size) -> np.ndarray:
    """Zeros for a C buffer: at least one entry, so that the pointer is valid."""
    return np.zeros(max(int(size), 1))


def _check_settings(
    alpha, omega, xi, al_iterations, tangent, newton_tol, newton_max_iter, projection_tol, forward_dynamics
) -> None:
    """The simulator's settings in range (ValueError naming the setting otherwise)."""
    for name, value in (("alpha", alpha), ("omega", omega)):
        if not (np.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    if not (np.isfinite(xi) and xi >= 0):
        raise ValueError(f"xi must be >= 0, got {xi!r}")
    for name, value, least in (("al_iterations", al_iterations, 0), ("newton_max_iter", newton_max_iter, 1)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < least:
            raise ValueError(f"{name} must be an integer >= {least}, got {value!r}")
    for name, value in (("newton_tol", newton_tol), ("projection_tol", projection_tol)):
        if not (np.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    if forward_dynamics not in FORWARD_DYNAMICS:
        raise ValueError(f"forward_dynamics must be one of {', '.join(FORWARD_DYNAMICS)}, got {forward_dynamics!r}")
    if tangent not in ("analytic", "finite_difference"):
        raise ValueError(f"tangent must be 'analytic' or 'finite_difference', got {tangent!r}")


class SimulationError(RunFailure, RuntimeError):
    """The kernel refused a step or an evaluation."""


class Simulator:
    """Integrates one Model. alpha, omega, xi: penalty factor and Baumgarte
    frequency (rad/s) and damping of the cut-joint constraints (seed 000);
    al_iterations: augmented-Lagrangian iterations per evaluation (cut joints).
    Those four default to the model file's [loop_closure] table (itself defaulting
    to alpha = 1e7, omega = 10, xi = 1, 5 iterations);
    tangent: "analytic" or "finite_difference" Newton tangent of the trapezoidal
    rule, newton_tol (on |dz|, rad or m) and newton_max_iter; projection_tol (m):
    the position projection after an RK4 step; forward_dynamics: "auto" (the O(N)
    recursion for open trees, eq. 9 with cut joints), "mass_matrix" (seed 001
    eq. 9: R^T M R and Cholesky) or "articulated" (open trees only).

    State (writable views of the C buffers): t (s), z, zd (joint coordinates and
    rates in model.coordinate_names order), actuator_forces (N, positive pushes
    the two points apart), joint_forces (one generalized force per joint coordinate:
    N m on a revolute joint, positive drives its angle positive, applied as equal and
    opposite torques on the joint's child and parent bodies; N on a prismatic one),
    loads (n_loads x 6). Read-only views refreshed by every
    step and set_state: actuator_length (m), actuator_rate (m/s).
    The coupling sees both kinds of input as one array of drives (kernel.h, Drives):
    drive_forces = [actuator_forces, joint_forces] (writable), drive_positions and
    drive_rates = [actuator lengths, z] and [actuator rates, zd] (read-only, live);
    model.drive_index(actuator=... | joint=...) gives a drive's position in them; drive_damping and
    drive_rate_ref (writable, 0 by default) add a linear damper to each drive's force,
    drive_forces + drive_damping (rate − drive_rate_ref), evaluated in every stage of a step
    (the coupling's interface Jacobian, docs/theory.md). zdd holds the
    accelerations at the start of the last RK4 step, or at the end of the last
    trapezoidal step. After a SimulationError the state is that of the failed step:
    set_state before stepping on."""

    def __init__(
        self,
        model: Model,
        alpha: float | None = None,
        omega: float | None = None,
        xi: float | None = None,
        *,
        al_iterations: int | None = None,
        tangent: str = "analytic",
        newton_tol: float = 1e-10,
        newton_max_iter: int = 25,
        projection_tol: float = 1e-12,
        forward_dynamics: str = "auto",
    ):
        # Loop-closure settings not given here come from the model file's [loop_closure].
        closure = model.loop_closure
        alpha = closure["alpha"] if alpha is None else alpha
        omega = closure["omega"] if omega is None else omega
        xi = closure["xi"] if xi is None else xi
        al_iterations = closure["al_iterations"] if al_iterations is None else al_iterations
        _check_settings(
            alpha, omega, xi, al_iterations, tangent, newton_tol, newton_max_iter, projection_tol, forward_dynamics
        )
        kernel = load_kernel()
        self._ffi, self._lib = kernel.ffi, kernel.lib
        self.model = model
        self._keep = []  # every array a C pointer refers to
        self._c_model = self._new_c_model()
        self._c_settings = self._new_c_settings(
            alpha, omega, xi, al_iterations, tangent, newton_tol, newton_max_iter, projection_tol, forward_dynamics
        )
        self._c_data = self._new_c_data()
        self._bind_views()
        # the hot path, bound once
        self._rk4 = self._lib.mbs_step_rk4
        self._trap = self._lib.mbs_step_trapezoidal
        self.set_state(model.initial_z, model.initial_zd)

    # ------------------------------------------------------------ construction
    def _held(self, arr, ctype="double *"):
        """A C pointer into ``arr``, which the simulator keeps alive."""
        self._keep.append(arr)
        return self._ffi.cast(ctype, self._ffi.from_buffer(arr))

    def _new_c_model(self):
        """The kernel's model struct, pointing into the model's arrays (the loads into a copy of
        their own: ``sim.loads``)."""
        model = self.model
        c_model = self._ffi.new("mbs_model *")
        c_model.n_bodies, c_model.n_dof, c_model.n_markers = len(model.bodies), model.n_dof, len(model.markers)
        c_model.n_springs, c_model.n_actuators = len(model.spring_dampers), len(model.actuators)
        c_model.n_loads = len(model.loads)
        c_model.n_cuts, c_model.n_cut_rows = len(model.cut_joints), model.n_cut_rows
        for field, arr in model.arrays.items():
            if field == "load_value":
                arr = arr.copy()  # per simulator: sim.loads may be changed while running
                self._load_value = arr
            ctype = "int *" if arr.dtype == np.intc else "double *"
            setattr(c_model, field, self._held(arr, ctype))
        # external loads [force (N), torque (N m)] per [[loads]] entry, global, writable
        self.loads = self._load_value[: 6 * len(model.loads)].reshape(len(model.loads), 6)
        for k in range(3):
            c_model.gravity[k] = float(model.gravity[k])
        return c_model

    def _new_c_settings(
        self, alpha, omega, xi, al_iterations, tangent, newton_tol, newton_max_iter, projection_tol, forward_dynamics
    ):
        """The kernel's settings struct; sets ``forward_dynamics`` ('auto' resolved)."""
        lib, model = self._lib, self.model
        c_settings = self._ffi.new("mbs_settings *")
        c_settings.alpha, c_settings.omega, c_settings.xi = alpha, omega, xi
        c_settings.al_max_iter, c_settings.al_tol = int(al_iterations), 1e-10
        c_settings.proj_max_iter, c_settings.proj_tol = 10, projection_tol
        c_settings.newton_max_iter, c_settings.newton_tol = int(newton_max_iter), newton_tol
        c_settings.tangent = lib.MBS_TANGENT_ANALYTIC if tangent == "analytic" else lib.MBS_TANGENT_FINITE_DIFFERENCE
        c_settings.fd_step = 1e-7
        if forward_dynamics == "articulated" and model.n_cut_rows:
            raise ValueError(
                "forward_dynamics='articulated' is for open trees; this model has cut joints "
                f"({', '.join(c.name for c in model.cut_joints)}): use 'mass_matrix' or 'auto'"
            )
        if forward_dynamics == "auto":
            # the O(N) recursion scales linearly in the links, eq. 9 with its Cholesky does not
            # (scripts/bench_multibody.py compares both paths); models with cut joints need the mass matrix for the penalty terms anyway
            forward_dynamics = "articulated" if model.n_cut_rows == 0 else "mass_matrix"
        self.forward_dynamics = forward_dynamics
        c_settings.forward_dynamics = (
            lib.MBS_FORWARD_ARTICULATED if forward_dynamics == "articulated" else lib.MBS_FORWARD_MASS_MATRIX
        )
        return c_settings

    def _new_c_data(self):
        """The kernel's state and workspace struct; sets the state arrays (t, z, zd, zdd, the drive
        forces, the multipliers) and the workspace ``_ws`` it points into."""
        model = self.model
        nb, nd, nm = len(model.bodies), model.n_dof, len(model.markers)
        ns, na, nr = len(model.spring_dampers), len(model.actuators), model.n_cut_rows
        c_data = self._ffi.new("mbs_data *")
        self._t = _buffer(1)
        # the C buffers have at least one entry; the public arrays are views of the used length
        z_buf, zd_buf, zdd_buf, force_buf = _buffer(nd), _buffer(nd), _buffer(nd), _buffer(na + nd)
        self.z, self.zd, self.zdd = z_buf[:nd], zd_buf[:nd], zdd_buf[:nd]
        # drives (kernel.h): the actuators' forces, then one generalized force per coordinate
        self.drive_forces = force_buf[: na + nd]
        self.actuator_forces = force_buf[:na]
        self.joint_forces = force_buf[na : na + nd]
        self._lambda = _buffer(nr)
        c_data.t = self._held(self._t)
        c_data.z, c_data.zd, c_data.zdd = self._held(z_buf), self._held(zd_buf), self._held(zdd_buf)
        c_data.actuator_force = self._held(force_buf)
        # the drives' linear dampers (kernel.h, drive damping: the coupling's interface Jacobian), 0 = none
        damping_buf, rate_ref_buf = _buffer(na + nd), _buffer(na + nd)
        self.drive_damping, self.drive_rate_ref = damping_buf[: na + nd], rate_ref_buf[: na + nd]
        c_data.drive_damping, c_data.drive_rate_ref = self._held(damping_buf), self._held(rate_ref_buf)
        setattr(c_data, "lambda", self._held(self._lambda))
        self._ws = {}
        sizes = {
            "rot": 9 * nb,
            "pos": 3 * nb,
            "axis": 3 * nb,
            "jpoint": 3 * nb,
            "b": 6 * nb,
            "Z": 6 * nb,
            "Zd0": 6 * nb,
            "g": 3 * nb,
            "gd": 3 * nb,
            "Mbar": 36 * nb,
            "Qbar": 6 * nb,
            "Msum": 36 * nb,
            "Psum": 6 * nb,
            "mpos": 3 * nm,
            "mvel": 3 * nm,
            "macc0": 3 * nm,
            "act_length": na + nd,
            "act_rate": na + nd,
            "spring_length": ns,
            "spring_rate": ns,
            "M": nd * nd,
            "Q": nd,
            "Phi": nr,
            "Phid": nr,
            "Phizd_zd": nr,
            "Phiz": nr * nd,
            "A": nd * nd,
            "W": nd * nd,
            "T": nd * nd,
            "work": 20 * nd + 4 * nr + 6,
            "art_U": 6 * nb,
            "art_D": nb,
            "art_u": nb,
            "Zdd": 6 * nb,
        }
        for field, size in sizes.items():
            self._ws[field] = _buffer(size)
            setattr(c_data, field, self._held(self._ws[field]))
        return c_data

    def _bind_views(self):
        """The read-only live views of the workspace and the helpers' scratch arrays."""
        nd, na = self.model.n_dof, len(self.model.actuators)
        # actuator lengths (m) and rates (m/s) at the current state: read-only views of
        # the C buffers, refreshed by every step and by set_state (the coupling's hot path)
        self.actuator_length = self._ws["act_length"][:na]
        self.actuator_rate = self._ws["act_rate"][:na]
        self.actuator_length.flags.writeable = False
        self.actuator_rate.flags.writeable = False
        # every drive's position and rate (actuator lengths, then the joint coordinates)
        self.drive_positions = self._ws["act_length"][: na + nd]
        self.drive_rates = self._ws["act_rate"][: na + nd]
        self.drive_positions.flags.writeable = False
        self.drive_rates.flags.writeable = False
        # scratch for the helpers (not used by the step)
        self._zdd_out = _buffer(nd)
        self._Lz = _buffer(na * nd)
        self._energy = _buffer(2)

    # ------------------------------------------------------------ state
    @property
    def t(self) -> float:
        return float(self._t[0])

    @t.setter
    def t(self, value: float):
        self._t[0] = value

    def set_state(self, z, zd=None, t: float = 0.0):
        """Set joint coordinates, rates (default zero) and time; invalidates stored accelerations."""
        nd = self.model.n_dof
        z = np.asarray(z, dtype=float).reshape(-1)
        zd = np.zeros(nd) if zd is None else np.asarray(zd, dtype=float).reshape(-1)
        if z.shape != (nd,) or zd.shape != (nd,):
            raise ValueError(
                f"z and zd must have {nd} entries ({', '.join(self.model.coordinate_names)}), "
                f"got {z.shape} and {zd.shape}"
            )
        self.z[:] = z
        self.zd[:] = zd
        self._t[0] = t
        self._lambda[:] = 0.0
        self._c_data.zdd_valid = 0
        self._lib.mbs_update_elements(self._c_model, self._c_data)

    def _check(self, code: int, what: str, h: float | None = None):
        if code == 5:
            raise ValueError(f"{what}: the step h must be a positive finite number of seconds, got {h!r}")
        if code:
            raise SimulationError(f"{what} at t = {self.t:.6g} s: {KERNEL_ERRORS.get(code, f'error {code}')}")

    # ------------------------------------------------------------ integration
    def step_rk4(self, h: float) -> None:
        """One classical RK4 step of length h (s), actuator forces held; projections included."""
        code = self._rk4(self._c_model, self._c_settings, self._c_data, h)
        if code:
            self._check(code, "RK4 step", h)

    def step_trapezoidal(self, h: float) -> None:
        """One implicit trapezoidal step (index-3 augmented Lagrangian with projections, ALi3-P)."""
        code = self._trap(self._c_model, self._c_settings, self._c_data, h)
        if code == 2 and self.model.n_cut_rows:
            raise SimulationError(f"trapezoidal step at t = {self.t:.6g} s: {KERNEL_ERRORS[2]}; {self._ali3_advice(h)}")
        if code:
            self._check(code, "trapezoidal step", h)

    def _ali3_advice(self, h: float) -> str:
        """The ALi3 multipliers contract by about 1/(1 + r) per Newton iteration, with
        r = alpha h^2/4 |Phi_z|^2 / M (penalty stiffness per step against the joint-space mass);
        a light linkage at r of order 10 converges in a few iterations, r below 1 does not
        (docs/multibody.md, "Choosing α")."""
        z = self.z.copy()
        M = self.mass_matrix(z)
        phiz = self.constraints(z, np.zeros_like(z))[1]
        rows = phiz[np.any(phiz != 0.0, axis=1)]
        if not (rows.size and np.all(np.isfinite(M)) and np.all(np.isfinite(rows))):
            return "the state is not finite"
        mass, gain = float(np.max(np.diag(M))), float(np.mean(np.sum(rows**2, axis=1))) * h * h / 4
        alpha = self._c_settings.alpha
        return (
            f"here r = alpha h^2/4 |Phi_z|^2 / M = {alpha * gain / mass:.3g} (fast convergence needs "
            f"r >~ 10): try alpha >= {10 * mass / gain:.1e} for h = {h:g} s"
        )

    @property
    def newton_iterations(self) -> int:
        """Newton iterations taken by the last trapezoidal step."""
        return int(self._c_data.last_iterations)

    # ------------------------------------------------------------ evaluations
    def _pointer(self, arr):
        return self._ffi.cast("double *", self._ffi.from_buffer(arr))

    def _vector(self, x, n, name):
        arr = np.ascontiguousarray(np.asarray(x, dtype=float).reshape(-1))
        if arr.shape != (n,):
            raise ValueError(f"{name} must have {n} entries, got shape {arr.shape}")
        return arr

    def _drive_vector(self, forces) -> np.ndarray:
        """The kernel's drive array from `forces`: n_actuators entries (the joint drives at
        zero) or n_actuators + n_dof (actuators, then one generalized force per coordinate)."""
        nd, na = self.model.n_dof, len(self.model.actuators)
        f = np.asarray(forces, dtype=float).reshape(-1)
        if f.shape == (na + nd,):
            return np.ascontiguousarray(f) if f.size else np.zeros(1)  # C wants a valid pointer
        if f.shape != (na,):
            raise ValueError(
                f"forces must have {na} entries (actuators) or {na + nd} (actuators, then one "
                f"per joint coordinate), got shape {f.shape}"
            )
        full = np.zeros(max(na + nd, 1))
        full[:na] = f
        return full

    def accelerations(self, z, zd, forces=None) -> np.ndarray:
        """Joint accelerations zdd for state (z, zd) and drive forces: the simulator's own
        (sim.drive_forces: actuator and joint forces) by default, else `forces` with
        n_actuators entries (no joint forces) or n_actuators + n_dof (as drive_forces)."""
        nd = self.model.n_dof
        z, zd = self._vector(z, nd, "z"), self._vector(zd, nd, "zd")
        f = self._drive_vector(self.drive_forces if forces is None else forces)
        out = np.zeros(max(nd, 1))
        self._check(
            self._lib.mbs_accelerations(
                self._c_model,
                self._c_settings,
                self._c_data,
                self._pointer(z),
                self._pointer(zd),
                self._pointer(f),
                self._pointer(out),
            ),
            "acceleration evaluation",
        )
        self._refresh_live_views()
        return out[:nd].copy()

    def _refresh_live_views(self):
        """The helpers evaluate at states of their own, which overwrites the element lengths and
        rates in the workspace: put the live views back to the simulator's state."""
        self._lib.mbs_update_elements(self._c_model, self._c_data)

    def _evaluate(self, z, zd, forces, flags):
        nd = self.model.n_dof
        z, zd = self._vector(z, nd, "z"), self._vector(zd, nd, "zd")
        f = np.zeros(1) if forces is None else self._drive_vector(forces)
        self._lib.mbs_evaluate(
            self._c_model, self._c_data, self._pointer(z), self._pointer(zd), self._pointer(f), flags
        )

    def mass_matrix(self, z=None) -> np.ndarray:
        """R^T M R at z (default: current)."""
        nd = self.model.n_dof
        z = self.z if z is None else z
        self._evaluate(z, np.zeros(nd), None, self._lib.MBS_EVAL_MASS)
        self._refresh_live_views()
        return self._ws["M"][: nd * nd].reshape(nd, nd).copy()

    def drive_response(self, z=None, zd=None) -> np.ndarray:
        """d zdd / d drive_forces at (z, zd) (default: current), n_dof x (n_actuators + n_dof) in
        drive_forces' layout: exact, as the accelerations are affine in the drive forces
        (mbs_drive_response). Open trees only (ValueError for a model with cut joints)."""
        nd, na = self.model.n_dof, len(self.model.actuators)
        if self.model.n_cut_rows:
            raise ValueError("drive_response: the model has cut joints; difference accelerations() instead")
        z = self._vector(self.z if z is None else z, nd, "z")
        zd = self._vector(self.zd if zd is None else zd, nd, "zd")
        drives = self._ffi.new("long[]", list(range(na + nd)) or [0])
        out = np.zeros(max(nd * (na + nd), 1))
        code = self._lib.mbs_drive_response(
            self._c_model, self._c_data, self._pointer(z), self._pointer(zd), na + nd, drives, self._pointer(out)
        )
        self._refresh_live_views()
        self._check(code, "drive response")
        return out[: nd * (na + nd)].reshape(nd, na + nd).copy()

    def generalized_forces(self, z=None, zd=None, forces=None) -> np.ndarray:
        """R^T (Q - C - M Rdot zd): gravity, elements, loads, drives and velocity terms in joint space.
        forces: as in accelerations (default: sim.drive_forces)."""
        nd = self.model.n_dof
        z = self.z if z is None else z
        zd = self.zd if zd is None else zd
        forces = self.drive_forces if forces is None else forces
        self._evaluate(z, zd, forces, self._lib.MBS_EVAL_FORCE)
        self._refresh_live_views()
        return self._ws["Q"][:nd].copy()

    def constraints(self, z=None, zd=None):
        """(Phi, Phi_z, Phi_dot) of the cut joints at (z, zd) (default: current state)."""
        nd, nr = self.model.n_dof, self.model.n_cut_rows
        z = self.z if z is None else z
        zd = self.zd if zd is None else zd
        self._evaluate(z, zd, None, self._lib.MBS_EVAL_CONSTRAINTS)
        self._refresh_live_views()
        return (
            self._ws["Phi"][:nr].copy(),
            self._ws["Phiz"][: nr * nd].reshape(nr, nd).copy(),
            self._ws["Phid"][:nr].copy(),
        )

    def constraint_violation(self) -> float:
        """max |Phi| (m) of the cut joints at the current state; 0 for open trees."""
        if self.model.n_cut_rows == 0:
            return 0.0
        return float(np.max(np.abs(self.constraints()[0])))

    def actuator_lengths_rates(self):
        """(L, Ldot): pin-to-pin lengths (m) and rates (m/s) of the actuators at the current state
        (copies; sim.actuator_length / sim.actuator_rate are the live views)."""
        self._lib.mbs_update_elements(self._c_model, self._c_data)
        return self.actuator_length.copy(), self.actuator_rate.copy()

    def drive_positions_rates(self):
        """(positions, rates) of every drive at the current state (copies of drive_positions,
        drive_rates): actuator lengths (m) and rates, then each joint coordinate and rate."""
        self._lib.mbs_update_elements(self._c_model, self._c_data)
        return self.drive_positions.copy(), self.drive_rates.copy()

    def actuator_jacobian(self, z=None) -> np.ndarray:
        """dL/dz (n_actuators x n_dof): the same kinematics that maps actuator forces to joint space."""
        nd, na = self.model.n_dof, len(self.model.actuators)
        z = np.ascontiguousarray(self.z if z is None else self._vector(z, nd, "z"), dtype=float)
        self._lib.mbs_actuator_jacobian(self._c_model, self._c_data, self._pointer(z), self._pointer(self._Lz))
        self._refresh_live_views()
        return self._Lz[: na * nd].reshape(na, nd).copy()

    def marker_positions(self) -> dict[str, np.ndarray]:
        """Global positions (m) of every marker at the current state, for drawing the machine."""
        self._evaluate(self.z, self.zd, None, 0)
        pos = self._ws["mpos"]
        return {m.name: pos[3 * k : 3 * k + 3].copy() for k, m in enumerate(self.model.markers)}

    def body_poses(self):
        """{body: (rotation 3x3, translation 3)} mapping reference-pose points to current ones."""
        self._evaluate(self.z, self.zd, None, 0)
        rot, pos = self._ws["rot"], self._ws["pos"]
        return {
            b.name: (rot[9 * k : 9 * k + 9].reshape(3, 3).copy(), pos[3 * k : 3 * k + 3].copy())
            for k, b in enumerate(self.model.bodies)
        }

    def energy(self):
        """(kinetic, potential) in J at the current state; potential = gravity + springs."""
        self._lib.mbs_energy(self._c_model, self._c_data, self._pointer(self._energy))
        return float(self._energy[0]), float(self._energy[1])

    # ------------------------------------------------------------ initial conditions
    def solve_loop_closure(self, z_guess, fixed=(), tol: float = 1e-12, max_iter: int = 50) -> np.ndarray:
        """Newton (least-norm Gauss-Newton) on the cut-joint constraints Phi(z) = 0,
        keeping the coordinates named in `fixed` at their guessed values."""
        model = self.model
        z = self._vector(z_guess, model.n_dof, "z_guess").copy()
        if model.n_cut_rows == 0:
            return z
        fixed_idx = {model.coordinate_index(n) for n in fixed}
        free = [k for k in range(model.n_dof) if k not in fixed_idx]
        zero = np.zeros(model.n_dof)
        for _ in range(max_iter):
            phi, phiz, _ = self.constraints(z, zero)
            if np.max(np.abs(phi)) < tol:
                return z
            step, *_ = np.linalg.lstsq(phiz[:, free], -phi, rcond=None)
            z[free] += step
        phi = self.constraints(z, zero)[0]
        raise SimulationError(
            f"loop closure did not converge: max |Phi| = {np.max(np.abs(phi)):.3e} m after "
            f"{max_iter} Newton iterations (fixed: {', '.join(fixed) or 'none'}); "
            "start from a guess nearer an assembled pose"
        )

    def consistent_velocities(self, z, zd_guess, fixed=()) -> np.ndarray:
        """Joint rates satisfying Phi_z zd = 0 at z, keeping the rates named in `fixed`
        (least-norm correction of the others)."""
        model = self.model
        z = self._vector(z, model.n_dof, "z")
        zd = self._vector(zd_guess, model.n_dof, "zd_guess").copy()
        if model.n_cut_rows == 0:
            return zd
        fixed_idx = {model.coordinate_index(n) for n in fixed}
        free = [k for k in range(model.n_dof) if k not in fixed_idx]
        phiz = self.constraints(z, zd)[1]
        step, *_ = np.linalg.lstsq(phiz[:, free], -phiz @ zd, rcond=None)
        zd[free] += step
        return zd

    def static_actuator_forces(self, z, rtol: float = 1e-8, joints=()) -> np.ndarray:
        """Actuator forces (N) that hold pose z at rest under gravity, springs and loads,
        followed by the generalized forces of the joint drives named in `joints` (N m on a
        revolute joint) when some are named.

        Solves L_z^T F + sum_j e_j tau_j - Phi_z^T lambda = -Q(z, 0) in least squares (minimum
        norm if the drives are redundant); raises if no forces can hold the pose."""
        model = self.model
        nd, na = model.n_dof, len(model.actuators)
        z = self._vector(z, nd, "z")
        Q = self.generalized_forces(z, np.zeros(nd), np.zeros(na))
        drive_columns = np.zeros((nd, len(joints)))
        for c, name in enumerate(joints):
            drive_columns[model.coordinate_index(name), c] = 1.0  # a joint drive acts on z_j alone
        columns = [self.actuator_jacobian(z).T] if na else []
        if len(joints):
            columns.append(drive_columns)
        if model.n_cut_rows:
            columns.append(-self.constraints(z, np.zeros(nd))[1].T)
        if not columns:
            raise SimulationError("the model has no actuators (and no joint drives named) to hold a pose")
        A = np.hstack(columns)
        x, *_ = np.linalg.lstsq(A, -Q, rcond=None)
        residual = A @ x + Q
        scale = max(np.max(np.abs(Q)), 1.0)
        if np.max(np.abs(residual)) > rtol * scale:
            worst = int(np.argmax(np.abs(residual)))
            raise SimulationError(
                f"the actuators cannot hold pose z = {np.round(z, 6).tolist()}: unbalanced generalized force "
                f"{residual[worst]:.4g} on coordinate {model.coordinate_names[worst]!r}; a coordinate that no "
                "actuator drives needs a joint force element or a different pose"
            )
        return x[: na + len(joints)].copy()

    def static_equilibrium(self, z_guess, forces=None, tol: float = 1e-9, max_iter: int = 50) -> np.ndarray:
        """Pose z at rest with the given drive forces (as in accelerations; default: sim.drive_forces).

        Newton on Q(z, 0) - Phi_z^T lambda = 0 and Phi(z) = 0 in (z, lambda), with the
        Jacobian by central differences and least squares (redundant cut-joint rows allowed)."""
        model = self.model
        nd, nr = model.n_dof, model.n_cut_rows
        z = self._vector(z_guess, nd, "z_guess").copy()
        forces = self.drive_forces.copy() if forces is None else np.asarray(forces, dtype=float)
        zero = np.zeros(nd)
        if nr:
            z = self.solve_loop_closure(z)

        def residual(x):
            zz, lam = x[:nd], x[nd:]
            Q = self.generalized_forces(zz, zero, forces)
            if not nr:
                return Q
            phi, phiz, _ = self.constraints(zz, zero)
            return np.concatenate([Q - phiz.T @ lam, phi])

        # unbalanced generalized force relative to the weight's: the convergence scale
        scale = max(1.0, float(np.max(np.abs(self.generalized_forces(z, zero, np.zeros_like(forces))))))
        x = np.concatenate([z, np.zeros(nr)])
        if nr:  # multipliers that balance the start pose best
            Q0 = self.generalized_forces(z, zero, forces)
            x[nd:] = np.linalg.lstsq(self.constraints(z, zero)[1].T, Q0, rcond=None)[0]
        for _ in range(max_iter):
            r = residual(x)
            if np.max(np.abs(r[:nd])) < tol * scale and (not nr or np.max(np.abs(r[nd:])) < 1e-12):
                return x[:nd].copy()
            J = np.empty((r.size, x.size))
            for c in range(x.size):
                dx = np.zeros(x.size)
                dx[c] = 1e-6 if c < nd else 1e-6 * max(1.0, abs(x[c]))
                J[:, c] = (residual(x + dx) - residual(x - dx)) / (2 * dx[c])
            x = x - np.linalg.lstsq(J, r, rcond=None)[0]
        raise SimulationError(
            f"static equilibrium did not converge in {max_iter} Newton iterations "
            f"(unbalanced {np.max(np.abs(r)):.3g}); try a guess nearer the equilibrium"
        )

    def marker_jacobian(self, marker: str, z=None) -> np.ndarray:
        """d(position of a marker)/dz, 3 x n_dof, at z (default: current)."""
        model = self.model
        try:
            index = model.marker_names.index(marker)
        except ValueError:
            raise KeyError(f"no marker {marker!r}; markers: {', '.join(model.marker_names)}") from None
        nd = model.n_dof
        z = self.z if z is None else z
        self._evaluate(z, np.zeros(nd), None, 0)
        J = np.zeros(max(3 * nd, 1))
        self._lib.mbs_point_jacobian(self._c_model, self._c_data, index, self._pointer(J))
        self._refresh_live_views()
        return J[: 3 * nd].reshape(3, nd).copy()

    def solve_pose(self, targets: dict, z_guess=None, fixed=(), tol: float = 1e-12, max_iter: int = 50):
        """Joint coordinates that put markers at target positions (m, global) while closing the
        loops: least-squares Gauss-Newton on [r_marker - target; Phi] = 0 from z_guess."""
        model = self.model
        nd = model.n_dof
        z = (model.initial_z if z_guess is None else self._vector(z_guess, nd, "z_guess")).copy()
        fixed_idx = {model.coordinate_index(n) for n in fixed}
        free = [k for k in range(nd) if k not in fixed_idx]
        names = list(targets)
        goal = [np.asarray(targets[n], dtype=float).reshape(3) for n in names]
        zero = np.zeros(nd)
        for _ in range(max_iter):
            self._evaluate(z, zero, None, 0)
            pos = self._ws["mpos"]
            rows = [
                pos[3 * model.marker_names.index(n) : 3 * model.marker_names.index(n) + 3] - g
                for n, g in zip(names, goal)
            ]
            jacs = [self.marker_jacobian(n, z) for n in names]
            if model.n_cut_rows:
                phi, phiz, _ = self.constraints(z, zero)
                rows.append(phi)
                jacs.append(phiz)
            r, J = np.concatenate(rows), np.vstack(jacs)
            if np.max(np.abs(r)) < tol:
                self._refresh_live_views()
                return z
            step = np.linalg.lstsq(J[:, free], -r, rcond=None)[0]
            z[free] += step
            if np.max(np.abs(step)) < tol:
                break
        raise SimulationError(
            f"no pose puts {', '.join(names)} at the targets (residual {np.max(np.abs(r)):.3g} m): "
            "out of reach, or a guess on the wrong branch"
        )
