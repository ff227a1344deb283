"""Coupling schemes of the co-simulation master: how one macro step t_k → t_k+1 = t0 +
(k+1)·H moves the multibody mechanics and the FMU, and what they exchange.

A scheme is a ``Scheme`` value (coupling, force rule, corrections; written as text
'COUPLING[/FORCES][+N]') whose coupling names a strategy class in ``COUPLINGS``. A
strategy makes one macro step in Python over a ``LoopState`` (the arrays of one run);
the step loop (cosim/stepping/machine_run.py) owns the record loop around it.
A strategy whose ``compiled`` code is set has the same step in C (cosim/stepping/cosim_loop.c,
operation for operation): the master then runs whole blocks of macro steps there, and
the Python step stays the readable reference the tests hold it equal to. A new scheme
is one subclass of ``CouplingStrategy`` registered as a 'machine' stepper
(``@register("machine", NAME)``, cosim/stepping/protocol.py); without a compiled form
it runs in the Python loop.

The couplings:

* "jacobi": both sides start from t_k data — the FMU gets x_k and the rate ẋ_k, the
  mechanics the forces known at t_k. Both steps are independent.
* "gauss-seidel": the mechanics step first; the FMU then gets x_k and the secant rate
  (x_k+1 − x_k)/H, so the cylinder the FMU moves linearly over the step (x(t) = x_k +
  v·(t − t_k)) ends exactly where the mechanics put it. When the FMU declares
  canInterpolateInputs, the rate input also gets its time-derivative a = (ẋ_k+1 −
  ẋ_k)/H (fmi2SetRealInputDerivatives, order 1, one batched call), and the rate sent is
  the secant minus aH/2: the FMU moves the cylinder as x_k + v τ + a τ²/2, still ending
  at x_k+1, with its rate going from ≈ ẋ_k to ≈ ẋ_k+1 (O(H²)) instead of being held.
  Why: everything the FMU evaluates at the rate (the cylinder friction in its force
  output, dV/dt in the chamber pressures) is then at the right time; with the rate
  held, the friction in F_k is that of t_k−1/2, half a step behind the pressure part,
  an O(H) force error that makes every scheme first order. Jacobi sends ẋ_k before the
  mechanics step and has no ẋ_k+1 to interpolate to.

The force rules (what the mechanics use over the step):

* "hold": F_k (zero-order hold).
* "extrapolate": the linear extrapolant of F_k−1, F_k at the step midpoint, 1.5·F_k −
  0.5·F_k−1, held over the step (second order for a force held constant inside one
  RK4 step). Gauss-Seidel holds F_k instead for an actuator whose rate changed sign
  from t_k−1 to t_k: the cylinder friction jumps through its tanh band at a reversal,
  and a slope taken across it overshoots (seen on the crane under a 5 Hz valve sine
  and at the start from rest).

The interface Jacobian (option ``interface_jacobian``; docs/theory.md, "The interface
Jacobian"): the FMU's force output F_j depends on the rate input v_j directly (the cylinder
friction: a damper of slope D_j = ∂F_j/∂v_j, F_C/v_t at rest for a tanh band v_t), and a
force held over the step applies that damper explicitly, which rings at 1/(2H) once
|D_j|·H exceeds the mass the drive moves. With the option, each macro step reads D_j from the
FMU's directional derivative at t_k (fmi2/fmi3GetDirectionalDerivative, one unit seed per pair),
limits its size to DAMPER_LIMIT·m_j/H (m_j the mass the drive moves, so that RK4 integrates it
stably; cosim/stepping/stability.py), and the mechanics integrate
F_j(t) = F_mech,j + D_j·(v_j(t) − w_j,k) inside their RK4 stages (a linear damper of the
kernel's drive, cosim/multibody/kernel.h), w_j,k the rate the FMU's F_j,k was computed at: the rate input at the end of its step (v + aH with input derivatives). Only
the part of F that does not come through D is extrapolated, F_k + (ΔF_k − D_j·Δw_k)/2, and the
corrections use the trapezoidal rate (w_k + w_k+1)/2 as the damper's reference. An FMU
without directional derivatives (or mechanics without drive dampers) keeps D = 0: the
explicit coupling as without the option.

Corrections n ≥ 1: after the step, roll back both sides (FMU state save/restore) and
redo it with the forces (F_k + F_k+1)/2 (trapezoidal in the forces) and the secant rate
(and rate derivative) of the corrected motion; the FMU state restore brings back the
derivative saved at t_k, so it is sent again.

Per macro step the Python step keeps to the batched exchange: one fmi2SetReal (and,
interpolating, one fmi2SetRealInputDerivatives), one fmi2DoStep, one fmi2GetReal and
one compiled RK4 step of the mechanics.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cosim.errors import CosimError
from cosim.stepping.protocol import register, registered
from cosim.stepping.stability import DAMPER_LIMIT

FORCE_RULES = ("hold", "extrapolate")
MAX_CORRECTIONS = 5


class LoopState:
    """The arrays and bound calls one run's macro steps work on, shared by the Python
    step and the compiled loop (which reads and writes the same buffers): the FMU's
    input and output buffers, the mechanics' drive buffers, and the coupling's memory
    (forces at t_k and t_k−1, rates at t_k)."""

    def __init__(self, cosim, scheme: Scheme, H: float):
        slave, sim = cosim.slave, cosim.sim
        na = cosim.n_act
        self.n_act, self.H, self.inv_H = na, float(H), 1.0 / float(H)
        self.scheme = scheme
        self.slave, self.sim = slave, sim
        idx = cosim.actuator_index
        self.index = idx
        contiguous = bool(np.all(idx == np.arange(idx[0], idx[0] + na))) if na else True
        self.act = slice(int(idx[0]), int(idx[0]) + na) if contiguous and na else idx
        self.scatter = not contiguous
        self.closed = cosim.closed_length
        u = slave.inputs
        # the valve commands; after them, with a system of FMUs, the inputs that connections feed
        self.x_in, self.v_in = u[:na], u[na : 2 * na]
        n_c = len(cosim.commands) if hasattr(cosim, "commands") else u.size - 2 * na
        self.c_in = u[2 * na : 2 * na + n_c]
        # a system of FMUs (cosim/fmi/system.py) steps its extra FMUs inside the exchange
        self.system = getattr(cosim, "system", None)
        self.outputs = slave.outputs
        self.F_out = slave.outputs[:na]
        self.drive_forces = sim.drive_forces  # writable view into the mechanics
        # forces the mechanics use over the step (a view into them when contiguous)
        self.F_mech = self.drive_forces[self.act] if contiguous else np.empty(na)
        self.F_k = np.array(self.F_out)  # forces at t_k (initial: the equilibrium forces)
        self.F_km1 = self.F_k.copy()
        self.xd_k = np.zeros(na)  # stroke rates at t_k
        self.x = np.empty(na)  # stroke and rate at the current step
        self.xd = np.empty(na)
        self.x_k = np.empty(na)
        self.dF = np.empty(na)
        self.dv = np.empty(na)
        self.rate_product = np.empty(na)
        self.reversed_rate = np.zeros(na, dtype=bool)
        # the interface Jacobian (module text): D_j from the FMU, w_k (the rate F_k belongs to), w_k−1
        self.jacobian = bool(scheme.interface_jacobian and cosim.feedthrough_bound)
        self.D = slave.feedthrough if self.jacobian else np.zeros(na)
        self.w_k = np.array(self.v_in)
        self.w_km1 = self.w_k.copy()
        self.dw = np.empty(na)
        self.mech_work = np.zeros(na)  # the work the mechanics received, summed over the steps (energy)
        self.work_scratch = np.empty(na)
        # |D| H / m ≤ DAMPER_LIMIT: inside RK4's stable range on the drive's mass (the rest stays explicit)
        mass = np.asarray(getattr(cosim, "drive_mass", np.full(na, np.inf)), float)
        self.D_max = DAMPER_LIMIT * mass / self.H
        self.D_min = -self.D_max
        self.half_ratio = 0.5  # the extrapolant's weight (mechanics_forces)
        self.z, self.zd = sim.z, sim.zd
        self.z_save = np.empty_like(np.asarray(sim.z))
        self.zd_save = np.empty_like(np.asarray(sim.zd))
        # input interpolation of the rate inputs (module text): Gauss-Seidel only
        self.interpolate = bool(cosim.interpolates and scheme.coupling == "gauss-seidel")
        self.a_in = slave.input_derivatives if cosim.interpolates else np.zeros(0)
        self.live = hasattr(sim, "drive_positions")
        if self.live:
            # the mechanics' own buffers, refreshed in C by every step and set_state: no call
            self.L_live, self.Ld_live = sim.drive_positions, sim.drive_rates
        self.kinematics()
        if self.jacobian:
            self.read_feedthrough()  # D at t_0: the FMU's state and inputs after initialization

    def read_feedthrough(self) -> None:
        """D_j = ∂F_j/∂v_j from the FMU, limited to ± D_max,j."""
        self.slave.get_feedthrough()
        np.maximum(self.D, self.D_min, out=self.D)
        np.minimum(self.D, self.D_max, out=self.D)

    def kinematics(self) -> None:
        """Stroke x and rate of each bound actuator at the current mechanical state."""
        if self.live:
            L, Ld = self.L_live, self.Ld_live
        else:
            L, Ld = self.sim.drive_positions_rates()
        np.subtract(L[self.act], self.closed, out=self.x)
        self.xd[:] = Ld[self.act]

    def apply_forces(self) -> None:
        if self.scatter:
            self.drive_forces[self.index] = self.F_mech

    def interpolate_rate(self) -> None:
        """Rate input and its derivative for the step: the rate changes linearly by
        ẋ_k+1 − ẋ_k, a = (ẋ_k+1 − ẋ_k)/H, and starts at the secant rate minus half that
        change, so that the FMU's stroke x_k + v τ + a τ²/2 still ends at x_k+1. Into the
        input buffers; the caller sends them."""
        dv = self.dv
        np.subtract(self.xd, self.xd_k, out=dv)
        np.multiply(dv, self.inv_H, out=self.a_in)
        np.multiply(dv, 0.5, out=dv)
        np.subtract(self.v_in, dv, out=self.v_in)

    def add_mechanics_work(self) -> None:
        """The work of the step's drive force F_mech + D (v − w) on the mechanics' motion:
        F_mech Δx + D (∫v² dt − w Δx), ∫v² dt = H (v_k² + v_k v_k+1 + v_k+1²)/3 (v linear over
        the step; cosim/stepping/energy.py)."""
        q, dx = self.work_scratch, self.dw
        np.subtract(self.x, self.x_in, out=dx)
        np.multiply(self.xd_k, self.xd_k, out=q)
        q += self.xd_k * self.xd
        q += self.xd * self.xd
        q *= self.H / 3.0
        q -= self.w_k * dx
        q *= self.D
        q += self.F_mech * dx
        self.mech_work += q

    def set_damping(self, reference) -> None:
        """The mechanics' drive dampers for the step: D_j about the rate ``reference``."""
        self.sim.drive_damping[self.index] = self.D
        self.sim.drive_rate_ref[self.index] = reference

    def fmu_rate(self, out) -> None:
        """The rate input the FMU's outputs at the step's end were computed at: v, or v + aH
        with input derivatives (the FMU moves the rate linearly over its step)."""
        if self.interpolate:
            np.multiply(self.a_in, self.H, out=out)
            np.add(self.v_in, out, out=out)
        else:
            out[:] = self.v_in

    def send_inputs(self) -> None:
        self.slave.set_inputs()
        if self.interpolate:
            self.slave.set_input_derivatives()


class CouplingStrategy:
    """One macro step of a coupling. Subclasses implement ``exchange`` (the order in which
    the mechanics and the FMU step, and what the FMU gets); the force rule, the
    corrections and the history are shared here. ``compiled``: the HC_LOOP_* code of the
    same step in cosim/stepping/cosim_loop.c, or None (Python loop only)."""

    name = ""
    compiled: int | None = None
    hold_at_reversal = False  # extrapolate: hold F_k for an actuator whose rate changed sign

    def __init__(self, scheme: Scheme):
        self.scheme = scheme
        self.hold = scheme.forces == "hold"
        self.corrections = scheme.corrections

    def check(self, cosim) -> None:
        """Refuse what this scheme cannot do with this FMU (before any step)."""
        if self.corrections and not cosim.slave.can_rollback:
            raise CosimError(
                f"scheme {self.scheme.name} rolls the FMU back, but {cosim.slave.path.name} "
                f"cannot get and set its state (canGetAndSetFMUstate=false)"
            )

    def mechanics_forces(self, s: LoopState) -> None:
        """The forces the mechanics use over [t_k, t_k+1]: F_k, or the linear extrapolant at
        the step midpoint F_k + (F_k − F_k−1)/2."""
        if self.hold:
            s.F_mech[:] = s.F_k
            return
        np.subtract(s.F_k, s.F_km1, out=s.dF)
        if s.jacobian:
            # the damper's part of the change is not extrapolated: the mechanics integrate it
            np.subtract(s.w_k, s.w_km1, out=s.dw)
            np.multiply(s.dw, s.D, out=s.dw)
            np.subtract(s.dF, s.dw, out=s.dF)
        s.dF *= s.half_ratio  # ½, or ½ h_k+1/h_k for a step of another length (cosim/stepping/adaptive.py)
        if self.hold_at_reversal:
            # not across a rate reversal between t_k−1 (xd_k, still last step's) and t_k
            np.multiply(s.xd, s.xd_k, out=s.rate_product)
            np.less(s.rate_product, 0.0, out=s.reversed_rate)
            np.copyto(s.dF, 0.0, where=s.reversed_rate)
        np.add(s.F_k, s.dF, out=s.F_mech)

    def held_forces(self, F_k, F_km1, xd_k, xd_km1):
        """``mechanics_forces`` over recorded rows (arrays of steps × actuators): the force the
        mechanics held over each step, for the interface energy (cosim/stepping/energy.py)."""
        if self.hold:
            return F_k
        dF = 0.5 * (F_k - F_km1)
        if self.hold_at_reversal:
            dF = np.where(xd_k * xd_km1 < 0.0, 0.0, dF)
        return F_k + dF

    def fmu_displacement(self, dx, xd_k, H: float):
        """How far the FMU moved each cylinder over a step whose mechanics moved it dx: the
        secant ends where the mechanics did."""
        return dx

    def exchange(self, s: LoopState, t: float) -> None:
        raise NotImplementedError

    def correct(self, s: LoopState, t: float) -> None:
        """Roll both sides back to t_k; redo with trapezoidal forces and the corrected secant rate
        (with the interface Jacobian, the damper about the trapezoidal rate (w_k + w_k+1)/2)."""
        np.add(s.F_out, s.F_k, out=s.dF)
        s.dF *= 0.5
        s.sim.set_state(s.z_save, s.zd_save, t)
        s.F_mech[:] = s.dF
        s.apply_forces()
        if s.jacobian:
            s.fmu_rate(s.dw)
            np.add(s.dw, s.w_k, out=s.dw)
            s.dw *= 0.5
            s.set_damping(s.dw)
        s.sim.step_rk4(s.H)
        s.kinematics()
        np.subtract(s.x, s.x_k, out=s.v_in)
        s.v_in *= s.inv_H
        if s.interpolate:
            s.interpolate_rate()
        s.x_in[:] = s.x_k
        s.slave.restore_state()  # also brings back the derivative saved at t_k:
        s.send_inputs()  # send the inputs and the new derivative after it
        s.slave.do_step(t, s.H)
        s.slave.get_outputs()

    def step(self, s: LoopState, t: float, command) -> None:
        """One macro step from t: both sides end at t + H, the FMU outputs and x, ẋ current."""
        s.x_in[:] = s.x
        s.c_in[:] = command
        if self.corrections:
            s.x_k[:] = s.x
            s.z_save[:] = s.z
            s.zd_save[:] = s.zd
            s.slave.save_state()
        self.mechanics_forces(s)
        if s.jacobian:
            s.set_damping(s.w_k)
        s.xd_k[:] = s.xd
        self.exchange(s, t)
        if s.jacobian and not self.corrections:
            s.add_mechanics_work()
        s.slave.get_outputs()
        for c in range(self.corrections):
            if c == self.corrections - 1 and hasattr(s.slave, "release_state"):
                s.slave.release_state()  # the last redo is not rolled back: fmi2True unless kept
            self.correct(s, t)
        s.F_km1[:] = s.F_k
        s.F_k[:] = s.F_out
        if s.jacobian:
            s.w_km1[:] = s.w_k
            s.fmu_rate(s.w_k)
            s.read_feedthrough()  # D at t_k+1


@register("machine", "jacobi")
class Jacobi(CouplingStrategy):
    """Both sides from t_k: the FMU gets x_k and ẋ_k, the mechanics the forces of t_k."""

    name = "jacobi"
    compiled = 0  # HC_LOOP_JACOBI

    def fmu_displacement(self, dx, xd_k, H: float):
        return H * xd_k  # the FMU moves at the rate of t_k, wherever the mechanics went

    def exchange(self, s, t):
        if s.system is not None:
            s.system.jacobi(t, s.H)  # every connection from t_k, before any side steps
        s.v_in[:] = s.xd
        s.slave.set_inputs()
        s.slave.do_step(t, s.H)
        s.apply_forces()
        s.sim.step_rk4(s.H)
        s.kinematics()


@register("machine", "gauss-seidel")
class GaussSeidel(CouplingStrategy):
    """The mechanics first; the FMU follows along the secant (and interpolated rate)."""

    name = "gauss-seidel"
    compiled = 1  # HC_LOOP_GAUSS_SEIDEL
    hold_at_reversal = True  # (not for jacobi: there it did not reduce the error)

    def exchange(self, s, t):
        s.apply_forces()
        s.sim.step_rk4(s.H)
        s.kinematics()
        if s.system is not None:
            s.system.gauss_seidel(t, s.H)  # the extra FMUs after the mechanics, before the hydraulics
        np.subtract(s.x, s.x_in, out=s.v_in)  # secant rate: the FMU ends where the mechanics did
        s.v_in *= s.inv_H
        if s.interpolate:
            s.interpolate_rate()
        s.send_inputs()
        s.slave.do_step(t, s.H)


COUPLINGS: dict[str, type[CouplingStrategy]] = registered("machine")  # the registry's (cosim/stepping)


@dataclass(frozen=True)
class Scheme:
    """A coupling scheme: the coupling (a key of COUPLINGS), the force rule and the number
    of corrector passes."""

    coupling: str = "gauss-seidel"
    forces: str = "extrapolate"
    corrections: int = 0
    interface_jacobian: bool = False  # the FMU's dF/dv integrated by the mechanics (module text)

    def __post_init__(self):
        if self.coupling not in COUPLINGS:
            raise CosimError(f"scheme coupling {self.coupling!r} unknown; allowed: {', '.join(COUPLINGS)}")
        if self.forces not in FORCE_RULES:
            raise CosimError(f"scheme forces {self.forces!r} unknown; allowed: {', '.join(FORCE_RULES)}")
        if not (isinstance(self.corrections, int) and 0 <= self.corrections <= MAX_CORRECTIONS):
            raise CosimError(f"scheme corrections {self.corrections!r} out of range (allowed: 0 … {MAX_CORRECTIONS})")
        if not isinstance(self.interface_jacobian, bool):
            raise CosimError(f"interface_jacobian {self.interface_jacobian!r} must be true or false")

    @property
    def name(self) -> str:
        s = f"{self.coupling}/{self.forces}"
        s += f"+{self.corrections} correction{'s' if self.corrections > 1 else ''}" if self.corrections else ""
        return s + (" with interface Jacobian" if self.interface_jacobian else "")

    def strategy(self) -> CouplingStrategy:
        return COUPLINGS[self.coupling](self)

    @classmethod
    def parse(cls, text: str) -> Scheme:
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
