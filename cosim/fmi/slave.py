"""An FMI 2.0 Co-Simulation slave for the master's inner loop.

fmpy's FMU2Slave loads the binary and does the one-off calls (instantiate, set
parameters by name, initialize). The per-macro-step calls go straight to the
FMU's fmi2SetReal / fmi2DoStep / fmi2GetReal function pointers with value
references and values in ctypes arrays allocated once (``bind``), one call per
direction: fmpy's convenience methods convert Python lists on every call, which costs
several times a call through preallocated arrays (scripts/bench_fmu.py measures both). The
numpy arrays ``inputs`` and ``outputs`` share memory with those ctypes arrays,
so the master writes commands and reads results with plain numpy slicing.
An FMU that declares canInterpolateInputs also takes the first time-derivatives
of chosen inputs (``bind_input_derivatives``: fmi2SetRealInputDerivatives, order 1)
in one more call per step through arrays of the same kind.

What fmi2DoStep may answer (FMI 2.0.4 4.2.3) is told apart (``step_failed``):
fmi2Discard raises StepDiscarded with the FMU's fmi2Terminated and
fmi2LastSuccessfulTime, for the master to end the run or redo the step shorter;
fmi2Pending (an asynchronous step) is cancelled and refused; fmi2Error and
fmi2Fatal stop. ``fmi_state`` follows the FMU's state machine (4.2.4) where a
failure moves it, so that ``close`` makes only the calls that state allows.

The one-off calls follow the order of the standard's state machine and of the mainstream
importers: instantiate, fmi2SetupExperiment, the start values (``set_parameters`` before
``initialize`` keeps them until then: an FMU may reset its parameters in setup experiment),
enter and exit initialization mode. fmi2DoStep's noSetFMUStatePriorToCurrentPoint is
fmi2True unless a saved state may still be restored after the step (``save_state`` until
``release_state``): an FMU may drop the history it keeps for a rollback on fmi2True.
"""

from __future__ import annotations

import ctypes
import difflib
import math
import os
from collections import deque
from ctypes import CFUNCTYPE, byref, c_double, c_int, c_size_t, c_uint, c_void_p
from pathlib import Path

import numpy as np

from cosim.errors import CosimError, StepDiscarded
from cosim.fmi.feedthrough import declared_dependencies, feedthrough_groups

FMI2_OK, FMI2_WARNING, FMI2_DISCARD, FMI2_ERROR, FMI2_FATAL, FMI2_PENDING = range(6)
FMI2_LAST_SUCCESSFUL_TIME, FMI2_TERMINATED = 2, 3  # fmi2StatusKind
_STATUS = {0: "OK", 1: "Warning", 2: "Discard", 3: "Error", 4: "Fatal", 5: "Pending"}

# Prototypes without argument conversion: the master passes plain integers
# (addresses), which ctypes hands to C as they are.
_ARRAY_CALL = CFUNCTYPE(c_int, c_void_p, c_void_p, c_size_t, c_void_p)
_DO_STEP = CFUNCTYPE(c_int, c_void_p, c_double, c_double, c_int)
_STATE_CALL = CFUNCTYPE(c_int, c_void_p, c_void_p)
_DERIVATIVE_CALL = CFUNCTYPE(c_int, c_void_p, c_void_p, c_size_t, c_void_p, c_void_p)
_DIRECTIONAL_CALL = CFUNCTYPE(c_int, c_void_p, c_void_p, c_size_t, c_void_p, c_size_t, c_void_p, c_void_p)
_STATUS_CALL = CFUNCTYPE(c_int, c_void_p, c_int, c_void_p)
_CANCEL = CFUNCTYPE(c_int, c_void_p)


def _raw(function, prototype):
    return prototype(ctypes.cast(function, c_void_p).value)


def _check_archive(path: Path) -> None:
    """What an FMI 2.0 archive is before fmpy reads it, each as one message naming the file:
    a zip archive, with a modelDescription.xml (within the size limit of a description,
    cosim/fmi/archive.py) that is XML and says fmiVersion 2.0."""
    import zipfile
    from xml.etree import ElementTree

    from cosim.fmi.archive import read_text_member

    try:
        with zipfile.ZipFile(path) as archive:
            try:
                text = read_text_member(archive, "modelDescription.xml", f"FMU {path}")
            except KeyError:
                raise CosimError(f"FMU {path}: not an FMU: the archive has no modelDescription.xml") from None
    except zipfile.BadZipFile:
        raise CosimError(f"FMU {path}: not an FMU: the file is not a zip archive") from None
    except (OSError, RuntimeError, NotImplementedError, EOFError) as e:  # unreadable, encrypted, bad compression
        raise CosimError(f"FMU {path}: cannot read the archive ({e})") from None
    try:
        version = ElementTree.fromstring(text).get("fmiVersion")
    except ElementTree.ParseError as e:
        raise CosimError(f"FMU {path}: modelDescription.xml is not valid XML ({e})") from None
    if version != "2.0":
        raise CosimError(
            f"FMU {path}: an FMI {version or '(no fmiVersion)'} FMU; this master imports FMI 2.0 and 3.0 "
            f"(Co-Simulation, or Model Exchange which it integrates)"
        )


def _check_binary(path: Path, folder: Path, identifier: str) -> None:
    """One message naming the FMU and the platforms it has when it has no binary for this one."""
    from fmpy import platform, sharedLibraryExtension

    binaries = folder / "binaries"
    if (binaries / platform / (identifier + sharedLibraryExtension)).is_file():
        return
    have = sorted(p.name for p in binaries.iterdir() if p.is_dir()) if binaries.is_dir() else []
    raise CosimError(
        f"FMU {path}: no binary for this platform ({platform}: binaries/{platform}/"
        f"{identifier}{sharedLibraryExtension} is missing); it has "
        f"{', '.join(have) if have else 'no binaries'}"
    )


def interface(md):
    """The interface the master uses of an FMI 2.0 FMU: Co-Simulation where it offers it, else
    Model Exchange (cosim.fmi.me_slave integrates it)."""
    return md.coSimulation if md.coSimulation is not None else md.modelExchange


def read_archive(path: Path, unzipped: Path | None = None):
    """(model description, folder, owned) of an FMI 2.0 FMU (Co-Simulation or Model Exchange): checked, then
    unpacked within the archive limits into a new temporary folder (owned: the caller
    removes it with cosim.fmi.cleanup.remove_folder), or taken as already unpacked in
    ``unzipped``. One CosimError naming the file otherwise (the folder then removed)."""
    from fmpy import read_model_description

    from cosim.fmi.archive import extract_all
    from cosim.fmi.cleanup import make_folder, remove_folder

    if not path.is_file():
        raise CosimError(f"FMU {path}: " + ("a folder, not an FMU file" if path.is_dir() else "no such file"))
    _check_archive(path)
    try:
        md = read_model_description(str(path), validate=False)
    except Exception as e:  # fmpy raises plain Exceptions for invalid archives
        raise CosimError(f"FMU {path}: cannot read modelDescription.xml ({e})") from None
    if md.fmiVersion != "2.0":
        raise CosimError(
            f"FMU {path}: an FMI {md.fmiVersion} FMU; this master imports FMI 2.0 and 3.0 (Co-Simulation, "
            "or Model Exchange which it integrates)"
        )
    if md.coSimulation is None and md.modelExchange is None:
        raise CosimError(f"FMU {path}: offers neither Co-Simulation nor Model Exchange")
    if unzipped is not None:
        return md, Path(unzipped), False
    folder = make_folder("hydrocosim-fmu-")
    try:
        # validation is fmu-build --validate's job, not the master's
        extract_all(path, folder, f"FMU {path}")
        _check_binary(path, folder, interface(md).modelIdentifier)
    except BaseException:
        remove_folder(folder)
        raise
    return md, folder, True


def unit_of(v) -> str:
    """A variable's unit (its own or its declared type's), '' when it has none."""
    declared = getattr(v, "declaredType", None)
    return v.unit or (getattr(declared, "unit", None) if declared is not None else None) or ""


def check_range(v, value, owner: str) -> None:
    """A Real parameter value outside the variable's min … max: one CosimError naming the
    variable, the value and the allowed range with the unit (and in bar for pascals)."""
    if v.type not in ("Real", "Float64", "Float32"):
        return
    low = float(v.min) if v.min is not None else -math.inf
    high = float(v.max) if v.max is not None else math.inf
    x = float(value)
    if low <= x <= high:
        return
    unit = unit_of(v)
    u = f" {unit}" if unit else ""
    shown = f"{low:g} … {high:g}{u}"
    if unit == "Pa":
        shown += f" ({low / 1e5:g} … {high / 1e5:g} bar)"
    raise CosimError(f"{owner}: {v.name} = {x:g}{u} is out of range: allowed {shown} (SI units, pressures absolute)")


def lookup_variable(
    variables: dict, owner: str, name: str, causality: tuple[str, ...] | None = None, role: str = "variable"
):
    """variables[name], checked: one CosimError naming ``owner`` (e.g. "FMU jib.fmu"), the
    variable and its wanted role, with close matches if it does not exist or the causality
    it would need if it has another; exchanged inputs/outputs must be Real."""
    v = variables.get(name)
    if v is None:
        close = difflib.get_close_matches(name, variables, n=4, cutoff=0.5)
        hint = f"; close matches: {', '.join(close)}" if close else ""
        raise CosimError(f"{owner} has no variable {name!r} (wanted as {role}){hint}")
    if causality and v.causality not in causality:
        raise CosimError(
            f"{owner}: {name!r} is a {v.causality}, but the binding uses it as {role} (needs {' or '.join(causality)})"
        )
    if v.type != "Real" and role in ("input", "output"):
        raise CosimError(f"{owner}: {name!r} is {v.type}; exchanged variables must be Real")
    return v


class FmuSlave:
    """One instance of an FMI 2.0 Co-Simulation FMU.

    Typical use::

        s = FmuSlave("jib.fmu")
        s.set_parameters({"lift.pA0": 40e5})
        s.bind(inputs=["lift.x", "lift.v"], outputs=["lift.F"])
        s.initialize(0.0)
        s.inputs[:] = x, v; s.set_inputs(); s.do_step(t, h); s.get_outputs(); s.outputs[0]
    """

    state_slots = 2  # save_state/restore_state slots (below)
    _interface = "coSimulation"  # the interface of modelDescription.xml this slave instantiates

    def __init__(self, fmu_path: str | Path, instance_name: str = "hydraulics", unzipped: Path | None = None):
        """``unzipped``: the FMU's folder, already unpacked by the caller (who removes it)."""
        from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE

        self.path = Path(fmu_path)
        self._tmp = None
        self.fmu = None
        md, folder, owned = read_archive(self.path, unzipped)
        self._tmp = folder if owned else None  # removed by close
        if getattr(md, self._interface) is None:
            self.close()
            raise CosimError(f"FMU {self.path}: no {self._interface} interface for this slave (make_slave chooses)")
        self.model_description = md
        self.variables = {v.name: v for v in md.modelVariables}
        self.guid = md.guid
        self.log: deque[str] = deque(maxlen=20)

        def logger(env, instance, status, category, message):
            self.log.append(f"[{_STATUS.get(status, status)}] {(message or b'').decode(errors='replace')}")

        self._logger = fmi2CallbackLoggerTYPE(logger)  # keep a reference for the C side
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = self._logger
        from fmpy.fmi2 import defaultCallbacks

        callbacks.allocateMemory = defaultCallbacks.allocateMemory  # libc calloc/free
        callbacks.freeMemory = defaultCallbacks.freeMemory
        self._callbacks = callbacks
        cwd = os.getcwd()
        try:
            self.fmu = self._fmpy_class()(
                guid=md.guid,
                unzipDirectory=str(folder),
                modelIdentifier=getattr(md, self._interface).modelIdentifier,
                instanceName=instance_name,
            )
        except Exception as e:  # the binary does not load (wrong architecture, missing library)
            os.chdir(cwd)  # fmpy loads from the binary's folder and leaves it there on failure
            self.close()
            raise CosimError(f"FMU {self.path}: cannot load its binary for this platform ({e})") from None
        try:
            self.fmu.instantiate(callbacks=callbacks, loggingOn=False)
        except Exception as e:
            text = self._log_text()
            try:
                self.fmu.freeLibrary()  # no instance to free
            except Exception:
                pass
            self.fmu = None
            self.close()
            raise CosimError(f"FMU {self.path}: instantiate failed ({e}); {text}") from None
        dll = self.fmu.dll
        self._component = self.fmu.component
        self._set_real = _raw(dll.fmi2SetReal, _ARRAY_CALL)
        self._get_real = _raw(dll.fmi2GetReal, _ARRAY_CALL)
        self._get_state = _raw(dll.fmi2GetFMUstate, _STATE_CALL)
        self._set_state = _raw(dll.fmi2SetFMUstate, _STATE_CALL)
        self._bind_step_calls(dll)
        self._directional = _raw(dll.fmi2GetDirectionalDerivative, _DIRECTIONAL_CALL)
        self.feedthrough = np.zeros(0)  # bind_feedthrough: dF_j/dv_j of the bound pairs
        self.input_derivatives = np.zeros(0)
        self.input_derivative_names: list[str] = []
        # saved FMU states: slot 0 for the corrections' rollback (also the compiled loop's),
        # slot 1 for the master's redo of a discarded step
        self._states = (c_void_p(), c_void_p())
        self._state = self._states[0]
        self._kept_slots: set[int] = set()  # saved states a restore may still come back to
        self.no_set_prior = 1  # fmi2DoStep's noSetFMUStatePriorToCurrentPoint
        self._start_values: dict = {}  # set_parameters before initialize, set after setup
        self.initialized = False
        self.fmi_state = "instantiated"  # as far as the calls made tell (module text)
        self.inputs = np.zeros(0)
        self.outputs = np.zeros(0)
        self.input_names: list[str] = []
        self.output_names: list[str] = []

    @staticmethod
    def _fmpy_class():
        from fmpy.fmi2 import FMU2Slave

        return FMU2Slave

    def _bind_step_calls(self, dll) -> None:
        """The Co-Simulation calls the inner loop makes through their function pointers."""
        self._do_step = _raw(dll.fmi2DoStep, _DO_STEP)
        self._set_derivatives = _raw(dll.fmi2SetRealInputDerivatives, _DERIVATIVE_CALL)
        self._real_status = _raw(dll.fmi2GetRealStatus, _STATUS_CALL)
        self._boolean_status = _raw(dll.fmi2GetBooleanStatus, _STATUS_CALL)
        self._cancel_step = _raw(dll.fmi2CancelStep, _CANCEL)

    def _after_initialization(self, start_time: float) -> None:
        """What follows exit initialization mode: nothing for Co-Simulation (a Model Exchange
        slave enters continuous-time mode here)."""

    # ---- names ------------------------------------------------------------
    def variable(self, name: str, causality: tuple[str, ...] | None = None, role: str = "variable"):
        """The model variable called ``name``; a clear error with close matches otherwise."""
        return lookup_variable(self.variables, f"FMU {self.path.name}", name, causality, role)

    def start_value(self, name: str) -> float:
        v = self.variable(name)
        return float(v.start) if v.start is not None else float("nan")

    def has(self, name: str) -> bool:
        return name in self.variables

    # ---- one-off calls ----------------------------------------------------
    def set_parameters(self, values: dict[str, float]) -> None:
        """Set parameters (or input start values) by name. Before ``initialize`` they are
        checked here and set there, after fmi2SetupExperiment (module text)."""
        for name, value in values.items():
            v = self.variable(name, ("parameter", "input"), "parameter")
            if v.type not in ("Real", "Integer", "Boolean", "Enumeration"):
                raise CosimError(f"FMU {self.path.name}: cannot set {v.type} variable {name!r}")
            if self.initialized:
                self._set_value(v, value)
            else:
                self._start_values[name] = (v, value)

    def _set_value(self, v, value) -> None:
        check_range(v, value, f"FMU {self.path.name}")
        try:
            if v.type == "Real":
                self.fmu.setReal([v.valueReference], [float(value)])
            elif v.type in ("Integer", "Enumeration"):  # an FMI 2.0 Enumeration is an Integer of its type
                self.fmu.setInteger([v.valueReference], [int(value)])
            else:
                self.fmu.setBoolean([v.valueReference], [bool(value)])
        except Exception:
            raise CosimError(f"FMU {self.path.name} refused {v.name} = {value!r}; {self._log_text()}") from None

    def get_real(self, names: list[str]) -> np.ndarray:
        """Values by name (slow path: for set-up and checks, not the inner loop)."""
        vrs = [self.variable(n).valueReference for n in names]
        return np.array(self.fmu.getReal(vrs))

    def bind(self, inputs: list[str], outputs: list[str]) -> None:
        """Fix the exchanged variables: their value references and value buffers are
        allocated here once; ``inputs``/``outputs`` are numpy views of them."""
        in_vars = [self.variable(n, ("input",), "input") for n in inputs]
        out_vars = [self.variable(n, ("output", "local"), "output") for n in outputs]
        self.input_names, self.output_names = list(inputs), list(outputs)
        self._in_vr = (c_uint * len(in_vars))(*[v.valueReference for v in in_vars])
        self._out_vr = (c_uint * len(out_vars))(*[v.valueReference for v in out_vars])
        self._in_buf = (c_double * len(in_vars))()
        self._out_buf = (c_double * len(out_vars))()
        self.inputs = np.ctypeslib.as_array(self._in_buf) if in_vars else np.zeros(0)
        self.outputs = np.ctypeslib.as_array(self._out_buf) if out_vars else np.zeros(0)
        # Everything a call needs, as plain integers: no conversion per step.
        self._args_in = (self._component, ctypes.addressof(self._in_vr), len(in_vars), ctypes.addressof(self._in_buf))
        self._args_out = (
            self._component,
            ctypes.addressof(self._out_vr),
            len(out_vars),
            ctypes.addressof(self._out_buf),
        )
        for v in in_vars:
            if v.start is not None:
                self.inputs[self.input_names.index(v.name)] = float(v.start)

    @property
    def can_interpolate_inputs(self) -> bool:
        """The FMU takes input derivatives (canInterpolateInputs in modelDescription.xml)."""
        return bool(self.model_description.coSimulation.canInterpolateInputs)

    def bind_input_derivatives(self, names: list[str]) -> None:
        """Fix the inputs whose first time-derivative ``set_input_derivatives`` sends;
        ``input_derivatives`` is the numpy view of their value buffer (zeros)."""
        if names and not self.can_interpolate_inputs:
            raise CosimError(f"FMU {self.path.name} cannot take input derivatives (canInterpolateInputs=false)")
        variables = [self.variable(n, ("input",), "input") for n in names]
        self.input_derivative_names = list(names)
        self._der_vr = (c_uint * len(variables))(*[v.valueReference for v in variables])
        self._der_order = (c_int * len(variables))(*([1] * len(variables)))
        self._der_buf = (c_double * len(variables))()
        self.input_derivatives = np.ctypeslib.as_array(self._der_buf) if variables else np.zeros(0)
        self._args_der = (
            self._component,
            ctypes.addressof(self._der_vr),
            len(variables),
            ctypes.addressof(self._der_order),
            ctypes.addressof(self._der_buf),
        )

    @property
    def provides_directional_derivative(self) -> bool:
        """The FMU answers fmi2GetDirectionalDerivative (providesDirectionalDerivative)."""
        return bool(getattr(getattr(self.model_description, self._interface), "providesDirectionalDerivative", False))

    def bind_feedthrough(self, outputs: list[str], inputs: list[str], batched: bool = True) -> None:
        """Fix the pairs (output j, input j) whose partial derivative ``get_feedthrough`` reads:
        ``feedthrough`` is the numpy view of their value buffer (zeros). batched=False: one
        call per pair even where the dependencies allow one per run (the same numbers)."""
        if not self.provides_directional_derivative:
            raise CosimError(
                f"FMU {self.path.name} gives no directional derivatives (providesDirectionalDerivative=false)"
            )
        out_vars = [self.variable(n, ("output",), "output") for n in outputs]
        in_vars = [self.variable(n, ("input",), "input") for n in inputs]
        n = len(out_vars)
        self._ft_out_vr = (c_uint * n)(*[v.valueReference for v in out_vars])
        self._ft_in_vr = (c_uint * n)(*[v.valueReference for v in in_vars])
        self._ft_seed = (c_double * max(n, 1))(*([1.0] * max(n, 1)))
        self._ft_buf = (c_double * n)()
        self.feedthrough = np.ctypeslib.as_array(self._ft_buf) if n else np.zeros(0)
        size_vr, size_real = ctypes.sizeof(c_uint), ctypes.sizeof(c_double)
        out0, in0, buf0 = (ctypes.addressof(a) for a in (self._ft_out_vr, self._ft_in_vr, self._ft_buf))
        seed = ctypes.addressof(self._ft_seed)
        # the diagonal of dF/dv: one call (unit seeds on the inputs) per run of pairs whose
        # forces do not depend on each other's rates (cosim/fmi/feedthrough.py), else per pair
        sizes = (
            feedthrough_groups(outputs, inputs, declared_dependencies(self.model_description)) if batched else [1] * n
        )
        self._ft_groups = (c_int * max(len(sizes), 1))(*sizes)
        starts = [sum(sizes[:g]) for g in range(len(sizes))]
        self._args_ft = [
            (self._component, out0 + j * size_vr, m, in0 + j * size_vr, m, seed, buf0 + j * size_real)
            for j, m in zip(starts, sizes, strict=True)
        ]

    def get_feedthrough(self) -> None:
        """fmi2GetDirectionalDerivative of each bound pair, at the FMU's current state and inputs."""
        for args in self._args_ft:
            status = self._directional(*args)
            if status > FMI2_WARNING:
                self._fail("fmi2GetDirectionalDerivative", status)

    def initialize(self, start_time: float = 0.0, stop_time: float | None = None) -> None:
        """setup experiment, the start values kept by ``set_parameters``, initialization mode
        with the current inputs, exit: outputs valid at start_time."""
        try:
            self.fmu.setupExperiment(startTime=start_time, stopTime=stop_time)
            starts, self._start_values = self._start_values, {}
            for v, value in starts.values():
                self._set_value(v, value)
            self.fmu.enterInitializationMode()
            if self.input_names:
                self.set_inputs()
            self.fmu.exitInitializationMode()
            self._after_initialization(start_time)
        except CosimError:
            raise
        except Exception as e:
            raise CosimError(f"FMU {self.path.name}: initialization failed ({e}); {self._log_text()}") from None
        self.initialized = True
        self.fmi_state = "stepComplete"
        if self.output_names:
            self.get_outputs()

    def reset(self) -> None:
        """fmi2Reset: back to the instantiated state with default start values."""
        try:
            self.fmu.reset()
        except Exception as e:
            raise CosimError(f"FMU {self.path.name}: reset failed ({e}); {self._log_text()}") from None
        self._kept_slots.clear()  # the states saved before are of the run that ended
        self.no_set_prior = 1
        self.initialized = False
        self.fmi_state = "instantiated"

    # ---- the inner loop ---------------------------------------------------
    def set_inputs(self) -> None:
        status = self._set_real(*self._args_in)
        if status > FMI2_WARNING:
            self._fail("fmi2SetReal", status)

    def set_input_derivatives(self) -> None:
        """fmi2SetRealInputDerivatives (order 1) of the bound inputs: kept by the FMU for
        the following steps until sent again."""
        status = self._set_derivatives(*self._args_der)
        if status > FMI2_WARNING:
            self._fail("fmi2SetRealInputDerivatives", status)

    def get_outputs(self) -> None:
        status = self._get_real(*self._args_out)
        if status > FMI2_WARNING:
            self._fail("fmi2GetReal", status)

    def do_step(self, t: float, h: float) -> None:
        status = self._do_step(self._component, t, h, self.no_set_prior)
        if status > FMI2_WARNING:
            self.step_failed(t, h, status)

    def step_failed(self, t: float, h: float, status: int):
        """Raise what fmi2DoStep(t, h) answering ``status`` (> fmi2Warning) means (FMI 2.0.4
        4.2.3): StepDiscarded for fmi2Discard (with fmi2Terminated and fmi2LastSuccessfulTime
        as the FMU gives them); for fmi2Pending the step is cancelled (fmi2CancelStep) and
        refused, since this master runs every step to its end; a CosimError otherwise."""
        call = f"fmi2DoStep(t={t:.6g} s, h={h:g} s)"
        if status == FMI2_DISCARD:
            self.fmi_state = "stepFailed"
            terminated = self._status(self._boolean_status, FMI2_TERMINATED, ctypes.c_int)
            last = self._status(self._real_status, FMI2_LAST_SUCCESSFUL_TIME, c_double)
            terminated = bool(terminated)
            if terminated:
                what = f"the FMU ended the run at t = {last if last is not None else t:.6g} s (fmi2Terminated)"
            else:
                what = (
                    f"FMU {self.path.name}: {call} returned Discard: it computed the step only up to "
                    + (f"t = {last:.6g} s" if last is not None else "a time it does not give")
                    + " (fmi2LastSuccessfulTime)"
                )
            raise StepDiscarded(
                what, fmu=self.path.name, time=t, step=h, terminated=terminated, last_time=last, log=self._log_text()
            )
        if status == FMI2_PENDING:
            cancelled = self._cancel_step(self._component) <= FMI2_WARNING
            self.fmi_state = "stepCanceled"  # also when refused: the step is not to be waited for
            how = "cancelled (fmi2CancelStep)" if cancelled else "abandoned (fmi2CancelStep refused)"
            raise CosimError(
                f"FMU {self.path.name}: {call} returned Pending (an asynchronous step); this "
                f"master runs every step to its end and does not wait for asynchronous steps, "
                f"so the step was {how}; {self._log_text()}"
            )
        self._fail(call, status)

    def _status(self, function, kind: int, ctype):
        """fmi2Get*Status(kind), or None where the FMU does not give it (fmi2Discard, 2.1.3)."""
        value = ctype()
        try:
            status = function(self._component, kind, ctypes.addressof(value))
        except Exception:
            return None
        return value.value if status <= FMI2_WARNING else None

    def save_state(self, slot: int = 0) -> None:
        """Keep the FMU state in ``slot`` (one buffer each, overwritten on each save) for a
        rollback: 0 for the corrections, 1 for the redo of a discarded step."""
        status = self._get_state(self._component, ctypes.addressof(self._states[slot]))
        if status > FMI2_WARNING:
            self._fail("fmi2GetFMUstate", status)
        self._kept_slots.add(slot)
        self.no_set_prior = 0

    def release_state(self, slot: int = 0) -> None:
        """The state in ``slot`` is not restored after the coming steps (it is kept for a
        save_state): they get noSetFMUStatePriorToCurrentPoint = fmi2True if no other is."""
        self._kept_slots.discard(slot)
        self.no_set_prior = 0 if self._kept_slots else 1

    def keep_state(self, slot: int = 0) -> None:
        """The state in ``slot`` (saved, here or by the compiled loop) may be restored after the
        coming steps: they get noSetFMUStatePriorToCurrentPoint = fmi2False until release_state."""
        self._kept_slots.add(slot)
        self.no_set_prior = 0

    def restore_state(self, slot: int = 0) -> None:
        status = self._set_state(self._component, self._states[slot].value)
        if status > FMI2_WARNING:
            self._fail("fmi2SetFMUstate", status)
        self.fmi_state = "stepComplete"  # the states saved here are of completed steps

    def c_handles(self) -> dict:
        """Addresses a compiled loop (cosim/stepping/cosim_loop.c) calls the bound exchange with: the
        instance, the FMI functions, the state slots of save_state/restore_state (0, and 1 for
        the redo's rollback point the loop takes itself), and the
        value-reference and value buffers of bind / bind_input_derivatives (the numpy
        ``inputs``, ``outputs`` and ``input_derivatives`` share them)."""
        address = lambda f: ctypes.cast(f, c_void_p).value  # noqa: E731
        # the calls through the pointers the Python loop uses (a test may stand in for one)
        h = {
            "component": self._component,
            "set_real": address(self._set_real),
            "get_real": address(self._get_real),
            "do_step": address(self._do_step),
            "set_derivatives": address(self._set_derivatives),
            "get_state": address(self._get_state),
            "set_state": address(self._set_state),
            "state": ctypes.addressof(self._state),
            "redo_state": ctypes.addressof(self._states[1]),
            "in_vr": ctypes.addressof(self._in_vr),
            "inputs": ctypes.addressof(self._in_buf),
            "n_in": len(self.input_names),
            "out_vr": ctypes.addressof(self._out_vr),
            "outputs": ctypes.addressof(self._out_buf),
            "n_out": len(self.output_names),
        }
        if self.feedthrough.size:
            h.update(
                get_directional=address(self._directional),
                ft_out_vr=ctypes.addressof(self._ft_out_vr),
                ft_in_vr=ctypes.addressof(self._ft_in_vr),
                ft_seed=ctypes.addressof(self._ft_seed),
                ft_groups=ctypes.addressof(self._ft_groups),
                feedthrough=ctypes.addressof(self._ft_buf),
            )
        if self.input_derivative_names:
            h.update(
                der_vr=ctypes.addressof(self._der_vr),
                der_order=ctypes.addressof(self._der_order),
                derivatives=ctypes.addressof(self._der_buf),
            )
        return h

    @property
    def can_rollback(self) -> bool:
        return bool(self.model_description.coSimulation.canGetAndSetFMUstate)

    def _log_text(self) -> str:
        return "FMU log: " + " | ".join(self.log) if self.log else "the FMU logged nothing"

    def _fail(self, call: str, status: int):
        if status == FMI2_ERROR:
            self.fmi_state = "error"
        elif status == FMI2_FATAL:
            self.fmi_state = "fatal"
        raise CosimError(f"FMU {self.path.name}: {call} returned {_STATUS.get(status, status)}; {self._log_text()}")

    def close(self) -> None:
        """Free the instance with the calls its state allows (FMI 2.0.4 4.2.4): fmi2Terminate
        from stepComplete or stepFailed only; after fmi2Fatal no call at all."""
        fmu = getattr(self, "fmu", None)
        if fmu is not None:
            if getattr(self, "fmi_state", "instantiated") != "fatal":
                try:
                    for state in getattr(self, "_states", ()):
                        if state:
                            fmu.fmi2FreeFMUstate(self._component, byref(state))
                    if getattr(self, "initialized", False) and self.fmi_state in ("stepComplete", "stepFailed"):
                        fmu.terminate()
                except Exception:
                    pass
                try:
                    fmu.freeInstance()
                except Exception:
                    pass
            self.fmu = None
        if getattr(self, "_tmp", None):
            from cosim.fmi.cleanup import remove_folder

            remove_folder(self._tmp)
            self._tmp = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):
        self.close()
