"""An FMI 2.0 Model Exchange FMU as a co-simulation slave: the master integrates it.

An FMU that offers only Model Exchange has no fmi2DoStep; ``MeSlave`` gives it the interface
of cosim.fmi.slave.FmuSlave, so that the master, the systems of FMUs and the SSP runs call it
as any other slave. Its ``do_step(t, h)`` integrates the FMU's continuous states from t to
t + h with SUNDIALS CVODE (BDF with Newton iterations and a dense Jacobian, as fmpy ships it;
its own step size, error-controlled to ``relative_tolerance``, the absolute tolerance of
each state ``relative_tolerance`` × its nominal), with the inputs the master set held over
the macro step. Within the step it handles the three kinds of event the standard defines
(FMI 2.0.4 3.1):

- **time events**: the integration stops at the nextEventTime the FMU announced;
- **state events**: a sign change of an event indicator, located by CVODE's root finding;
- **step events**: fmi2CompletedIntegratorStep asking for event mode;

each by event mode and the event iteration (fmi2NewDiscreteStates until no new discrete
states are needed), then continuous-time mode and a restart of the integrator. The solver
also restarts at a macro step whose inputs differ from the last ones (the equations jump
there), and after a restored FMU state. An FMU that
asks to terminate ends the run at that time as a CS FMU answering fmi2Discard with
fmi2Terminated does (StepDiscarded, terminated). FMU states (fmi2GetFMUstate) serve the
master's rollbacks when the FMU can get and set them; the integrator restarts from a
restored state.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from cosim.errors import CosimError, StepDiscarded
from cosim.fmi.slave import FmuSlave
from cosim.fmi.slave3 import Fmu3Slave

# CVODE's relative tolerance: tight, since the macro step's coupling error should dominate
DEFAULT_RELATIVE_TOLERANCE = 1e-8
# the event iteration of one event: more rounds than this is a model that never settles
MAX_EVENT_ITERATIONS = 100


class _HeldInputs:
    """What fmpy's CVodeSolver calls before each event-indicator evaluation: the master's
    inputs are set once per macro step and held, so there is nothing to apply."""

    def apply(self, time: float, continuous: bool = True, discrete: bool = True, after_event: bool = False) -> None:
        return None


class _EventIntegration:
    """The integration over a macro step with its events, for an FMI 2.0 or 3.0 Model Exchange
    slave (module text). The slave class gives ``_me`` (fmpy's FMU2Model or FMU3Model),
    ``_update_discrete_states`` and ``_derivatives_call``, and FmuSlave's or Fmu3Slave's calls."""

    compiled_exchange = False  # do_step is an integration in Python: no compiled loop
    model_exchange = True
    _model_attribute = "fmu"  # where the slave class keeps fmpy's model object

    def __init__(
        self,
        fmu_path: str | Path,
        instance_name: str = "hydraulics",
        unzipped: Path | None = None,
        relative_tolerance: float = DEFAULT_RELATIVE_TOLERANCE,
    ):
        _check_tolerance(relative_tolerance)
        self.relative_tolerance = relative_tolerance
        super().__init__(fmu_path, instance_name, unzipped)  # the Co-Simulation slave's set-up, with the hooks
        self._me = getattr(self, self._model_attribute)
        self._init_integration(self.model_description)

    def _init_integration(self, md) -> None:
        self.n_states = int(md.numberOfContinuousStates)
        self.n_indicators = int(md.numberOfEventIndicators)
        self._needs_completed_step = bool(getattr(md.modelExchange, "needsCompletedIntegratorStep", True))
        self._solver = None
        self.time = 0.0
        self._next_event: float | None = None  # the FMU's nextEventTime, None when it gives none
        self._saved_times: dict[int, tuple[float, float | None]] = {}
        self._sent = np.zeros(0)  # the inputs last set
        self._restart = True
        self.events = {"time": 0, "state": 0, "step": 0}  # how many of each were handled

    @property
    def can_interpolate_inputs(self) -> bool:
        return False

    @property
    def can_rollback(self) -> bool:
        return bool(self.model_description.modelExchange.canGetAndSetFMUstate)

    def set_input_derivatives(self) -> None:
        raise CosimError(f"FMU {self.path.name} is a Model Exchange FMU: its inputs are held over each macro step")

    def c_handles(self) -> dict:
        raise CosimError(f"FMU {self.path.name} is a Model Exchange FMU: it runs in the Python loop")

    def close(self) -> None:
        self._solver = None  # CVODE's memory before the instance it calls back into
        super().close()

    def _after_initialization(self, start_time: float) -> None:
        self._enter_continuous_time(start_time)

    def _enter_continuous_time(self, start_time: float) -> None:
        """After exit initialization mode: the initial event iteration, continuous-time mode and
        the integrator at start_time."""
        self.time = float(start_time)
        if self._event_iteration():
            raise CosimError(f"FMU {self.path.name} asked to terminate in its initial event iteration")
        self._me.enterContinuousTimeMode()
        self._solver = self._new_solver(start_time)

    def _new_solver(self, start_time: float):
        from fmpy.sundials import CVodeSolver

        fmu = self._me
        return CVodeSolver(
            nx=self.n_states,
            nz=self.n_indicators,
            get_x=fmu.getContinuousStates,
            set_x=fmu.setContinuousStates,
            get_dx=getattr(fmu, self._derivatives_call),
            get_z=fmu.getEventIndicators,
            get_nominals=fmu.getNominalsOfContinuousStates,
            set_time=fmu.setTime,
            input=_HeldInputs(),
            startTime=start_time,
            relativeTolerance=self.relative_tolerance,
            maxNumSteps=100_000,
        )

    def set_inputs(self) -> None:
        """As FmuSlave.set_inputs; an input that changed restarts the integrator at the next step
        (the equations jump there), unchanged inputs let it go on with its history."""
        if not np.array_equal(self.inputs, self._sent):
            self._restart = True
            self._sent = self.inputs.copy()
        super().set_inputs()

    def _update_discrete_states(self) -> tuple:
        raise NotImplementedError

    def _event_iteration(self) -> bool:
        """fmi2NewDiscreteStates until the FMU needs no more; True if it asks to terminate.
        Keeps its nextEventTime."""
        for _ in range(MAX_EVENT_ITERATIONS):
            needed, terminate, _, _, defined, next_time = self._update_discrete_states()
            if terminate:
                return True
            if not needed:
                self._next_event = float(next_time) if defined else None
                return False
        raise CosimError(
            f"FMU {self.path.name}: the event iteration at t = {self.time:.6g} s did not settle in "
            f"{MAX_EVENT_ITERATIONS} rounds of fmi2NewDiscreteStates"
        )

    def reset(self) -> None:
        super().reset()
        self._solver = None
        self._restart = True
        self._saved_times.clear()

    # ---- the inner loop --------------------------------------------------------
    def do_step(self, t: float, h: float) -> None:
        """Integrate from t to t + h with the held inputs, handling every event on the way."""
        end = t + h
        tolerance = 1e-12 * max(1.0, abs(end))
        try:
            if self._restart or t != self.time:  # inputs changed, a restored state, or another time
                self._me.setTime(t)
                self._solver.reset(t)  # a fresh start of the BDF history from the FMU's states
                self._restart = False
            self.time = t
            while self.time < end - tolerance:
                self._advance(end, tolerance)
        except (CosimError, StepDiscarded):
            raise
        except Exception as e:
            self.fmi_state = "error"
            raise CosimError(
                f"FMU {self.path.name}: integrating its Model Exchange equations from t = {t:.6g} s "
                f"over {h:g} s failed at t = {self.time:.6g} s ({e}); {self._log_text()}"
            ) from None

    def _advance(self, end: float, tolerance: float) -> None:
        """One integration up to the macro step's end or the next time event, then the events."""
        target = end
        if self._next_event is not None and self._next_event < end - tolerance:
            target = max(self._next_event, self.time)
        state_event, _, reached = self._solver.step(self.time, target)
        self.time = reached if state_event else target
        self._me.setTime(self.time)
        step_event = terminate = False
        if self._needs_completed_step:
            step_event, terminate = self._me.completedIntegratorStep(self.no_set_prior)
        if terminate:
            self._terminated()
        time_event = self._next_event is not None and self._next_event <= self.time + tolerance
        if not (state_event or step_event or time_event):
            return
        self.events["state"] += int(state_event)
        self.events["step"] += int(step_event)
        self.events["time"] += int(time_event)
        self._me.enterEventMode()
        if self._event_iteration():
            self._terminated()
        self._me.enterContinuousTimeMode()
        self._solver.reset(self.time)

    def _terminated(self) -> None:
        self.fmi_state = "stepFailed"
        raise StepDiscarded(
            f"the FMU ended the run at t = {self.time:.6g} s (it asked to terminate)",
            fmu=self.path.name,
            time=self.time,
            step=0.0,
            terminated=True,
            last_time=self.time,
            log=self._log_text(),
        )

    # ---- rollback --------------------------------------------------------------
    def save_state(self, slot: int = 0) -> None:
        super().save_state(slot)
        self._saved_times[slot] = (self.time, self._next_event)
        # the integrator restarts here as it will after a restore: a redo from this point
        # repeats the step exactly
        self._restart = True

    def restore_state(self, slot: int = 0) -> None:
        super().restore_state(slot)
        self.time, self._next_event = self._saved_times.get(slot, (self.time, self._next_event))
        self._restart = True  # the next do_step restarts the integrator from the restored states


class MeSlave(_EventIntegration, FmuSlave):
    """One instance of an FMI 2.0 Model Exchange FMU, stepped by CVODE (module text)."""

    _interface = "modelExchange"
    _derivatives_call = "getDerivatives"

    @staticmethod
    def _fmpy_class():
        from fmpy.fmi2 import FMU2Model

        return FMU2Model

    def _bind_step_calls(self, dll) -> None:
        """No fmi2DoStep: do_step integrates (module text)."""

    def _update_discrete_states(self) -> tuple:
        return self.fmu.newDiscreteStates()


class Me3Slave(_EventIntegration, Fmu3Slave):
    """One instance of an FMI 3.0 Model Exchange FMU, stepped by CVODE as MeSlave is."""

    _interface = "modelExchange"
    _derivatives_call = "getContinuousStateDerivatives"
    _instantiate_call = "fmi3InstantiateModelExchange"
    _model_attribute = "_fmu3"

    @staticmethod
    def _fmpy_class():
        from fmpy.fmi3 import FMU3Model

        return FMU3Model

    def _instantiate(self, logger) -> None:
        self._fmu3.instantiate(visible=False, loggingOn=False, logMessage=logger)

    def _bind_step_calls(self, dll) -> None:
        """No fmi3DoStep: do_step integrates (module text)."""

    def _update_discrete_states(self) -> tuple:
        return self._fmu3.updateDiscreteStates()


def _check_tolerance(relative_tolerance: float) -> None:
    if not (math.isfinite(relative_tolerance) and 0.0 < relative_tolerance < 1.0):
        raise CosimError(f"relative tolerance {relative_tolerance!r} of the Model Exchange solver must be in (0, 1)")
