"""An FMI 2.0 Co-Simulation slave for the master's inner loop.

fmpy's FMU2Slave loads the binary and does the one-off calls (instantiate, set
parameters by name, initialize). The per-macro-step calls go straight to the
FMU's fmi2SetReal / fmi2DoStep / fmi2GetReal function pointers with value
references and values in ctypes arrays allocated once (``bind``), one call per
direction: /work/shared/notes/fmi.md measures 12–22 µs per exchange through
fmpy's convenience methods against 6–7 µs through preallocated arrays. The
numpy arrays ``inputs`` and ``outputs`` share memory with those ctypes arrays,
so the master writes commands and reads results with plain numpy slicing.
An FMU that declares canInterpolateInputs also takes the first time-derivatives
of chosen inputs (``bind_input_derivatives``: fmi2SetRealInputDerivatives, order 1)
in one more call per step through arrays of the same kind.
"""
from __future__ import annotations

import ctypes
import difflib
import shutil
import tempfile
from collections import deque
from ctypes import CFUNCTYPE, byref, c_double, c_int, c_size_t, c_uint, c_void_p
from pathlib import Path

import numpy as np

from .errors import CosimError

FMI2_OK, FMI2_WARNING, FMI2_DISCARD, FMI2_ERROR, FMI2_FATAL = range(5)
_STATUS = {0: "OK", 1: "Warning", 2: "Discard", 3: "Error", 4: "Fatal", 5: "Pending"}

# Prototypes without argument conversion: the master passes plain integers
# (addresses), which ctypes hands to C as they are.
_ARRAY_CALL = CFUNCTYPE(c_int, c_void_p, c_void_p, c_size_t, c_void_p)
_DO_STEP = CFUNCTYPE(c_int, c_void_p, c_double, c_double, c_int)
_STATE_CALL = CFUNCTYPE(c_int, c_void_p, c_void_p)
_DERIVATIVE_CALL = CFUNCTYPE(c_int, c_void_p, c_void_p, c_size_t, c_void_p, c_void_p)


def _raw(function, prototype):
    return prototype(ctypes.cast(function, c_void_p).value)


def lookup_variable(variables: dict, owner: str, name: str, causality: tuple[str, ...] | None = None,
                    role: str = "variable"):
    """variables[name], checked: one CosimError naming ``owner`` (e.g. "FMU jib.fmu"), the
    variable and its wanted role, with close matches if it does not exist or the causality
    it would need if it has another; exchanged inputs/outputs must be Real."""
    v = variables.get(name)
    if v is None:
        close = difflib.get_close_matches(name, variables, n=4, cutoff=0.5)
        hint = f"; close matches: {', '.join(close)}" if close else ""
        raise CosimError(f"{owner} has no variable {name!r} (wanted as {role}){hint}")
    if causality and v.causality not in causality:
        raise CosimError(f"{owner}: {name!r} is a {v.causality}, "
                         f"but the binding uses it as {role} (needs {' or '.join(causality)})")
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

    def __init__(self, fmu_path: str | Path, instance_name: str = "hydraulics"):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE

        self.path = Path(fmu_path)
        if not self.path.is_file():
            raise CosimError(f"FMU {self.path}: no such file")
        try:
            self.model_description = md = read_model_description(str(self.path), validate=False)
        except Exception as e:  # fmpy raises plain Exceptions for invalid archives
            raise CosimError(f"FMU {self.path}: cannot read modelDescription.xml ({e})") from None
        if md.fmiVersion != "2.0" or md.coSimulation is None:
            raise CosimError(f"FMU {self.path}: needs FMI 2.0 Co-Simulation "
                             f"(found FMI {md.fmiVersion}, co-simulation: {md.coSimulation is not None})")
        self.variables = {v.name: v for v in md.modelVariables}
        self.guid = md.guid
        self.log: deque[str] = deque(maxlen=20)
        self._tmp = tempfile.mkdtemp(prefix="hydrocosim-fmu-")
        try:
            extract(str(self.path), self._tmp)  # validation is fmu-build --validate's job, not the master's
        except Exception as e:  # a bad zip, a full disk
            self.close()
            raise CosimError(f"FMU {self.path}: cannot unpack it ({e})") from None
        self._check_binary(md.coSimulation.modelIdentifier)

        def logger(env, instance, status, category, message):
            self.log.append(f"[{_STATUS.get(status, status)}] {(message or b'').decode(errors='replace')}")

        self._logger = fmi2CallbackLoggerTYPE(logger)  # keep a reference for the C side
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = self._logger
        from fmpy.fmi2 import defaultCallbacks
        callbacks.allocateMemory = defaultCallbacks.allocateMemory  # libc calloc/free
        callbacks.freeMemory = defaultCallbacks.freeMemory
        self._callbacks = callbacks
        try:
            self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=self._tmp,
                                 modelIdentifier=md.coSimulation.modelIdentifier, instanceName=instance_name)
        except Exception as e:  # the binary does not load (wrong architecture, missing library)
            self.close()
            raise CosimError(f"FMU {self.path}: cannot load its binary for this platform ({e})") from None
        try:
            self.fmu.instantiate(callbacks=callbacks, loggingOn=False)
        except Exception as e:
            raise CosimError(f"FMU {self.path}: instantiate failed ({e}); {self._log_text()}") from None
        dll = self.fmu.dll
        self._component = self.fmu.component
        self._set_real = _raw(dll.fmi2SetReal, _ARRAY_CALL)
        self._get_real = _raw(dll.fmi2GetReal, _ARRAY_CALL)
        self._do_step = _raw(dll.fmi2DoStep, _DO_STEP)
        self._set_derivatives = _raw(dll.fmi2SetRealInputDerivatives, _DERIVATIVE_CALL)
        self.input_derivatives = np.zeros(0)
        self.input_derivative_names: list[str] = []
        self._state = c_void_p()
        self.initialized = False
        self.inputs = np.zeros(0)
        self.outputs = np.zeros(0)
        self.input_names: list[str] = []
        self.output_names: list[str] = []

    def _check_binary(self, identifier: str) -> None:
        """One message naming the FMU and the platforms it has when it has no binary for this one."""
        from fmpy import platform, sharedLibraryExtension

        binaries = Path(self._tmp) / "binaries"
        if (binaries / platform / (identifier + sharedLibraryExtension)).is_file():
            return
        have = sorted(p.name for p in binaries.iterdir() if p.is_dir()) if binaries.is_dir() else []
        self.close()
        raise CosimError(f"FMU {self.path}: no binary for this platform ({platform}: binaries/{platform}/"
                         f"{identifier}{sharedLibraryExtension} is missing); it has "
                         f"{', '.join(have) if have else 'no binaries'}")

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
        """Set parameters (or input start values) by name, before ``initialize``."""
        for name, value in values.items():
            v = self.variable(name, ("parameter", "input"), "parameter")
            try:
                if v.type == "Real":
                    self.fmu.setReal([v.valueReference], [float(value)])
                elif v.type == "Integer":
                    self.fmu.setInteger([v.valueReference], [int(value)])
                elif v.type == "Boolean":
                    self.fmu.setBoolean([v.valueReference], [bool(value)])
                else:
                    raise CosimError(f"FMU {self.path.name}: cannot set {v.type} variable {name!r}")
            except CosimError:
                raise
            except Exception:
                raise CosimError(f"FMU {self.path.name} refused {name} = {value!r}; {self._log_text()}") from None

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
        self._args_out = (self._component, ctypes.addressof(self._out_vr), len(out_vars), ctypes.addressof(self._out_buf))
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
        self._args_der = (self._component, ctypes.addressof(self._der_vr), len(variables),
                          ctypes.addressof(self._der_order), ctypes.addressof(self._der_buf))

    def initialize(self, start_time: float = 0.0, stop_time: float | None = None) -> None:
        """setup experiment, initialization mode with the current inputs, exit: outputs valid at start_time."""
        try:
            self.fmu.setupExperiment(startTime=start_time, stopTime=stop_time)
            self.fmu.enterInitializationMode()
            if self.input_names:
                self.set_inputs()
            self.fmu.exitInitializationMode()
        except CosimError:
            raise
        except Exception as e:
            raise CosimError(f"FMU {self.path.name}: initialization failed ({e}); {self._log_text()}") from None
        self.initialized = True
        if self.output_names:
            self.get_outputs()

    def reset(self) -> None:
        """fmi2Reset: back to the instantiated state with default start values."""
        try:
            self.fmu.reset()
        except Exception as e:
            raise CosimError(f"FMU {self.path.name}: reset failed ({e}); {self._log_text()}") from None
        self.initialized = False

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
        status = self._do_step(self._component, t, h, 0)
        if status > FMI2_WARNING:
            self._fail(f"fmi2DoStep(t={t:.6g} s, h={h:g} s)", status)

    def save_state(self) -> None:
        """Keep the FMU state (one buffer, overwritten on each save) for a rollback."""
        status = self.fmu.fmi2GetFMUstate(self._component, byref(self._state))
        if status > FMI2_WARNING:
            self._fail("fmi2GetFMUstate", status)

    def restore_state(self) -> None:
        status = self.fmu.fmi2SetFMUstate(self._component, self._state)
        if status > FMI2_WARNING:
            self._fail("fmi2SetFMUstate", status)

    def c_handles(self) -> dict:
        """Addresses a compiled loop (cosim/cosim_loop.c) calls the bound exchange with: the
        instance, the FMI functions, the state slot of save_state/restore_state, and the
        value-reference and value buffers of bind / bind_input_derivatives (the numpy
        ``inputs``, ``outputs`` and ``input_derivatives`` share them)."""
        dll = self.fmu.dll
        address = lambda f: ctypes.cast(f, c_void_p).value  # noqa: E731
        h = {"component": self._component, "set_real": address(dll.fmi2SetReal),
             "get_real": address(dll.fmi2GetReal), "do_step": address(dll.fmi2DoStep),
             "set_derivatives": address(dll.fmi2SetRealInputDerivatives),
             "get_state": address(dll.fmi2GetFMUstate), "set_state": address(dll.fmi2SetFMUstate),
             "state": ctypes.addressof(self._state),
             "in_vr": ctypes.addressof(self._in_vr), "inputs": ctypes.addressof(self._in_buf),
             "n_in": len(self.input_names), "out_vr": ctypes.addressof(self._out_vr),
             "outputs": ctypes.addressof(self._out_buf), "n_out": len(self.output_names)}
        if self.input_derivative_names:
            h.update(der_vr=ctypes.addressof(self._der_vr), der_order=ctypes.addressof(self._der_order),
                     derivatives=ctypes.addressof(self._der_buf))
        return h

    @property
    def can_rollback(self) -> bool:
        return bool(self.model_description.coSimulation.canGetAndSetFMUstate)

    def _log_text(self) -> str:
        return "FMU log: " + " | ".join(self.log) if self.log else "the FMU logged nothing"

    def _fail(self, call: str, status: int):
        raise CosimError(f"FMU {self.path.name}: {call} returned {_STATUS.get(status, status)}; {self._log_text()}")

    def close(self) -> None:
        fmu = getattr(self, "fmu", None)
        if fmu is not None:
            try:
                if self._state:
                    self.fmu.fmi2FreeFMUstate(self._component, byref(self._state))
                if self.initialized:
                    fmu.terminate()
                fmu.freeInstance()
            except Exception:
                pass
            self.fmu = None
        if getattr(self, "_tmp", None):
            shutil.rmtree(self._tmp, ignore_errors=True)
            self._tmp = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):
        self.close()
