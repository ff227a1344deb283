"""An FMI 3.0 Co-Simulation slave with the interface of cosim.fmi.slave.FmuSlave.

fmpy's FMU3Slave loads the binary and does the one-off calls; the per-step calls
(fmi3SetFloat64, fmi3DoStep, fmi3GetFloat64, fmi3Get/SetFMUState) go through raw
function pointers with value references and values in ctypes arrays allocated once
(``bind``), as in the FMI 2.0 slave. The rest of the master speaks FMI 2.0 names: the
model description the slave shows has the FMI 2.0 type of each variable (Float64 and
Float32 are "Real", the Int and UInt types "Integer", Boolean, String, Enumeration),
and ``fmu`` takes setInteger/getInteger/setBoolean/getBoolean/setReal/getReal and makes
the typed FMI 3.0 calls. The variable's own FMI 3.0 type is ``fmi3_types[name]``.

What this master imports of FMI 3.0: Co-Simulation, scalar Float64/Float32/Int*/UInt*/
Boolean/String/Enumeration variables, FMU state for rollback. Refused at open, each by
name: array variables, clocks (and clocked variables), Binary variables, an FMU with
scheduled execution or model exchange only. The instance is made without event mode
and without early return, which FMI 3.0 lets an importer ask for. The start values are set
in the instantiated state, before fmi3EnterInitializationMode (FMI 3.0 has no setup
experiment: start and stop time go with entering initialization mode). fmi3DoStep's
noSetFMUStatePriorToCurrentPoint is true unless a saved state may still be restored after
the step (``save_state`` until ``release_state``), as in the FMI 2.0 slave.

``read_any_archive`` reads an archive by its fmiVersion (cosim.fmi.slaves.make_slave chooses the slave).
"""

from __future__ import annotations

import ctypes
import os
from collections import deque
from ctypes import CFUNCTYPE, byref, c_bool, c_double, c_int, c_size_t, c_uint32, c_void_p
from pathlib import Path

import numpy as np

from cosim.errors import CosimError, StepDiscarded
from cosim.fmi.feedthrough import declared_dependencies, feedthrough_groups
from cosim.fmi.slave import check_range, lookup_variable

OK, WARNING, DISCARD, ERROR, FATAL = range(5)
_STATUS = {0: "OK", 1: "Warning", 2: "Discard", 3: "Error", 4: "Fatal"}
FMI2_TYPE = {
    "Float64": "Real",
    "Float32": "Real",
    "Boolean": "Boolean",
    "String": "String",
    "Enumeration": "Enumeration",
    **{t: "Integer" for t in ("Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64")},
}
CALLS = {
    "set_real": "fmi3SetFloat64",
    "get_real": "fmi3GetFloat64",
    "do_step": "fmi3DoStep",
    "save": "fmi3GetFMUState",
    "restore": "fmi3SetFMUState",
    "set_derivatives": "fmi3SetFloat64",
    "instantiate": "fmi3InstantiateCoSimulation",
    "exit_init": "fmi3ExitInitializationMode",
    "reset": "fmi3Reset",
}

FMI3_NAME = {
    "fmi2SetReal": "fmi3SetFloat64",
    "fmi2GetReal": "fmi3GetFloat64",
    "fmi2DoStep": "fmi3DoStep",
    "fmi2GetFMUstate": "fmi3GetFMUState",
    "fmi2SetFMUstate": "fmi3SetFMUState",
    "fmi2GetDirectionalDerivative": "fmi3GetDirectionalDerivative",
}

_ARRAY_CALL = CFUNCTYPE(c_int, c_void_p, c_void_p, c_size_t, c_void_p, c_size_t)
_DO_STEP = CFUNCTYPE(c_int, c_void_p, c_double, c_double, c_bool, c_void_p, c_void_p, c_void_p, c_void_p)
_STATE_CALL = CFUNCTYPE(c_int, c_void_p, c_void_p)
_DIRECTIONAL_CALL = CFUNCTYPE(
    c_int, c_void_p, c_void_p, c_size_t, c_void_p, c_size_t, c_void_p, c_size_t, c_void_p, c_size_t
)


def _raw(function, prototype):
    return prototype(ctypes.cast(function, c_void_p).value)


def fmi_version(path: Path) -> str | None:
    """The fmiVersion of an FMU archive's modelDescription.xml, or None where it cannot be read
    (the FMI 2.0 slave then says why)."""
    import zipfile
    from xml.etree import ElementTree

    from cosim.fmi.archive import read_text_member

    try:
        with zipfile.ZipFile(path) as archive:
            text = read_text_member(archive, "modelDescription.xml", f"FMU {path}")
        return ElementTree.fromstring(text).get("fmiVersion")
    except Exception:
        return None


def is_fmi3(path: str | Path) -> bool:
    return Path(path).is_file() and (fmi_version(Path(path)) or "").startswith("3.")


def check_archive(path: Path) -> None:
    """An FMI 3.0 archive as this master imports it, else what cosim.fmi.slave checks of
    an FMI 2.0 one: one CosimError naming the file otherwise."""
    if (fmi_version(path) or "").startswith("3."):
        from fmpy import read_model_description

        try:
            md = read_model_description(str(path), validate=False)
        except Exception as e:  # fmpy raises plain Exceptions for invalid archives
            raise CosimError(f"FMU {path}: cannot read modelDescription.xml as FMI 3.0 ({e})") from None
        _refusals(md, path)
        return
    from cosim.fmi.slave import _check_archive

    _check_archive(path)


def _refusals(md, path: Path) -> None:
    """One CosimError naming what of the FMU this master does not import (module text)."""
    where = f"FMU {path}"
    if md.coSimulation is None and md.modelExchange is None:
        offers = [
            k
            for k, i in (
                ("model exchange", md.modelExchange),
                ("scheduled execution", getattr(md, "scheduledExecution", None)),
            )
            if i is not None
        ]
        raise CosimError(
            f"{where}: an FMI 3.0 FMU without Co-Simulation or Model Exchange (it offers "
            f"{' and '.join(offers) or 'no interface'}); this master imports FMI 3.0 Co-Simulation and Model Exchange"
        )
    for v in md.modelVariables:
        what = None
        if v.dimensions:
            what = "an array variable"
        elif v.type == "Clock":
            what = "a clock"
        elif v.clocks:
            what = "a clocked variable"
        elif v.type not in FMI2_TYPE:
            what = f"a {v.type} variable"
        if what:
            raise CosimError(
                f"{where}: {v.name!r} is {what}; this master imports FMI 3.0 FMUs with scalar "
                f"Float64, Float32, Int, UInt, Boolean, String and Enumeration variables only "
                f"(no arrays, clocks or Binary)"
            )


def _check_binary(path: Path, folder: Path, identifier: str) -> None:
    """One message naming the FMU and the platforms it has when it has no binary for this
    one (FMI 3.0 names platforms by tuple, e.g. x86_64-linux)."""
    from fmpy import platform_tuple, sharedLibraryExtension

    binaries = folder / "binaries"
    if (binaries / platform_tuple / (identifier + sharedLibraryExtension)).is_file():
        return
    have = sorted(p.name for p in binaries.iterdir() if p.is_dir()) if binaries.is_dir() else []
    raise CosimError(
        f"FMU {path}: no binary for this platform ({platform_tuple}: binaries/{platform_tuple}/"
        f"{identifier}{sharedLibraryExtension} is missing); it has "
        f"{', '.join(have) if have else 'no binaries'}"
    )


def _shown(md):
    """The model description with FMI 2.0 type names (module text)."""
    import attrs

    return attrs.evolve(md, modelVariables=[attrs.evolve(v, type=FMI2_TYPE[v.type]) for v in md.modelVariables])


def read_archive3(path: Path, unzipped: Path | None = None):
    """(shown model description, folder, owned, fmpy's model description) of an FMI 3.0
    Co-Simulation FMU, as cosim.fmi.slave.read_archive does for FMI 2.0."""
    from fmpy import read_model_description

    from cosim.fmi.archive import extract_all
    from cosim.fmi.cleanup import make_folder, remove_folder

    try:
        md = read_model_description(str(path), validate=False)
    except Exception as e:  # fmpy raises plain Exceptions for invalid archives
        raise CosimError(f"FMU {path}: cannot read modelDescription.xml as FMI 3.0 ({e})") from None
    _refusals(md, path)
    if unzipped is not None:
        return _shown(md), Path(unzipped), False, md
    folder = make_folder("hydrocosim-fmu-")
    try:
        extract_all(path, folder, f"FMU {path}")
        _check_binary(path, folder, (md.coSimulation or md.modelExchange).modelIdentifier)
    except BaseException:
        remove_folder(folder)
        raise
    return _shown(md), folder, True, md


def read_any_archive(path: Path):
    """(model description as the master reads it, folder, owned) of an FMI 2.0 or 3.0 FMU."""
    if is_fmi3(path):
        return read_archive3(path)[:3]
    from cosim.fmi.slave import read_archive

    return read_archive(path)


class _TypedCalls:
    """FMI 2.0 named get/set calls by value reference, made as the typed FMI 3.0 calls."""

    def __init__(self, fmu, types_by_vr: dict[int, str]):
        self._fmu, self._types = fmu, types_by_vr

    def _set(self, vrs, values, cast) -> None:
        for vr, value in zip(vrs, values):
            t = self._types[vr]
            getattr(self._fmu, "setInt64" if t == "Enumeration" else "set" + t)([vr], [cast(value)])

    def _get(self, vrs) -> list:
        return [
            getattr(self._fmu, "getInt64" if self._types[vr] == "Enumeration" else "get" + self._types[vr])([vr])[0]
            for vr in vrs
        ]

    def setReal(self, vrs, values):
        self._set(vrs, values, float)

    def setInteger(self, vrs, values):
        self._set(vrs, values, int)

    def setBoolean(self, vrs, values):
        self._set(vrs, values, bool)

    def setString(self, vrs, values):
        self._set(vrs, values, str)

    def getReal(self, vrs):
        return [float(v) for v in self._get(vrs)]

    def getInteger(self, vrs):
        return [int(v) for v in self._get(vrs)]

    def getBoolean(self, vrs):
        return [bool(v) for v in self._get(vrs)]


def _provides_directional_derivatives(folder: Path) -> bool:
    """The CoSimulation element's providesDirectionalDerivatives (fmpy's model description does
    not carry it for FMI 3.0), from the unpacked modelDescription.xml."""
    from xml.etree import ElementTree

    try:
        element = ElementTree.parse(folder / "modelDescription.xml").getroot().find("CoSimulation")
    except (OSError, ElementTree.ParseError):
        return False
    return element is not None and element.get("providesDirectionalDerivatives") in ("true", "1")


class _Shim(ctypes.Structure):
    """hc_fmi3_shim of cosim/fmi/fmi3_shim.c: the instance, its functions, fmi3DoStep's flags."""

    _fields_ = [
        (name, c_void_p)
        for name in (
            "instance",
            "set_float64",
            "get_float64",
            "do_step",
            "get_state",
            "set_state",
            "event_handling_needed",
            "terminate",
            "early_return",
            "last_successful_time",
            "get_directional",
        )
    ]


_shim_library = None


def _shim():
    """The compiled shim (cosim/fmi/fmi3_shim.c), built into the cache folder once."""
    global _shim_library
    if _shim_library is None:
        from cosim.stepping.compiled import library_path

        _shim_library = ctypes.CDLL(str(library_path(Path(__file__).with_name("fmi3_shim.c"))))
    return _shim_library


class _Exchange:
    """The value references and values of bound Real variables for one direction: one
    Float64 call on the numpy ``values`` themselves when all are Float64, else one call per
    FMI 3.0 type through buffers of that type (``calls``: {type: raw set or get function})."""

    def __init__(self, component, variables, types: dict[str, str], calls: dict):
        n = len(variables)
        kinds = [types[v.name] for v in variables]
        self.groups = []
        if all(k == "Float64" for k in kinds):
            vr, buf = (c_uint32 * n)(*[v.valueReference for v in variables]), (c_double * n)()
            self.values = np.ctypeslib.as_array(buf) if n else np.zeros(0)
            self.direct = (calls["Float64"], (component, ctypes.addressof(vr), n, ctypes.addressof(buf), n))
            self._keep = (vr, buf)
            return
        self.direct = None
        self.values = np.zeros(n)
        for kind, ctype in (("Float64", c_double), ("Float32", ctypes.c_float)):
            index = np.array([i for i, k in enumerate(kinds) if k == kind], dtype=int)
            if len(index):
                m = len(index)
                vr, buf = (c_uint32 * m)(*[variables[i].valueReference for i in index]), (ctype * m)()
                args = (component, ctypes.addressof(vr), m, ctypes.addressof(buf), m)
                self.groups.append((calls[kind], args, index, np.ctypeslib.as_array(buf), (vr, buf)))

    def send(self) -> int:
        if self.direct:
            return self.direct[0](*self.direct[1])
        status = OK
        for call, args, index, view, _ in self.groups:
            view[:] = self.values[index]
            status = max(status, call(*args))
        return status

    def receive(self) -> int:
        if self.direct:
            return self.direct[0](*self.direct[1])
        status = OK
        for call, args, index, view, _ in self.groups:
            status = max(status, call(*args))
            self.values[index] = view
        return status


class Fmu3Slave:
    """One instance of an FMI 3.0 Co-Simulation FMU, used as FmuSlave is (module text)."""

    state_slots = 2
    fmi_version = "3.0"
    calls = CALLS
    _interface = "coSimulation"

    def __init__(self, fmu_path: str | Path, instance_name: str = "hydraulics", unzipped: Path | None = None):
        self.path = Path(fmu_path)
        self._tmp = None
        self.fmu = None
        if not self.path.is_file():
            raise CosimError(
                f"FMU {self.path}: " + ("a folder, not an FMU file" if self.path.is_dir() else "no such file")
            )
        md, folder, owned, raw = read_archive3(self.path, unzipped)
        if getattr(raw, self._interface) is None:
            if owned:
                from cosim.fmi.cleanup import remove_folder

                remove_folder(folder)
            raise CosimError(f"FMU {self.path}: no {self._interface} interface for this slave (make_slave chooses)")
        self.model_description = md
        self._tmp = folder if owned else None  # removed by close
        self.variables = {v.name: v for v in md.modelVariables}
        self.fmi3_types = {v.name: v.type for v in raw.modelVariables}
        self._provides_derivatives = _provides_directional_derivatives(folder)
        self.guid = md.guid
        self.log: deque[str] = deque(maxlen=20)
        self.instance = instance_name
        self._open(raw, folder, instance_name)
        self._calls = _TypedCalls(self._fmu3, {v.valueReference: v.type for v in raw.modelVariables})
        self.fmu = self._calls  # the FMI 2.0 named calls of cosim.fmi.system
        self._states = (c_void_p(), c_void_p())
        self.initialized = False
        self.fmi_state = "instantiated"
        self.inputs = self.outputs = self.input_derivatives = np.zeros(0)
        self.input_names: list[str] = []
        self.output_names: list[str] = []
        self.input_derivative_names: list[str] = []
        self.no_set_prior = 1  # fmi3DoStep's noSetFMUStatePriorToCurrentPoint (module text)
        self._kept_slots: set[int] = set()
        self._flags = (c_bool(), c_bool(), c_bool(), c_double())  # eventHandlingNeeded, terminate, early, last
        self._flag_args = tuple(ctypes.addressof(f) for f in self._flags)

    _instantiate_call = "fmi3InstantiateCoSimulation"

    @staticmethod
    def _fmpy_class():
        from fmpy.fmi3 import FMU3Slave

        return FMU3Slave

    def _instantiate(self, logger) -> None:
        self._fmu3.instantiate(
            visible=False, loggingOn=False, eventModeUsed=False, earlyReturnAllowed=False, logMessage=logger
        )

    def _after_initialization(self, start_time: float) -> None:
        """What follows exit initialization mode: nothing for Co-Simulation."""

    def _bind_step_calls(self, dll) -> None:
        self._do_step = _raw(dll.fmi3DoStep, _DO_STEP)

    def _open(self, raw, folder: Path, instance_name: str) -> None:
        def logger(env, status, category, message):
            self.log.append(f"[{_STATUS.get(status, status)}] {(message or b'').decode(errors='replace')}")

        cwd = os.getcwd()
        try:
            self._fmu3 = self._fmpy_class()(
                guid=raw.instantiationToken,
                unzipDirectory=str(folder),
                modelIdentifier=getattr(raw, self._interface).modelIdentifier,
                instanceName=instance_name,
            )
        except Exception as e:  # the binary does not load (wrong architecture, missing library)
            os.chdir(cwd)
            self._fmu3 = None
            self.close()
            raise CosimError(f"FMU {self.path}: cannot load its binary for this platform ({e})") from None
        try:
            self._instantiate(logger)
        except Exception as e:
            text = self._log_text()
            try:
                self._fmu3.freeLibrary()
            except Exception:
                pass
            self._fmu3 = None
            self.close()
            raise CosimError(f"FMU {self.path}: {self._instantiate_call} failed ({e}); {text}") from None
        self._bind_raw_calls()

    def _bind_raw_calls(self) -> None:
        """The FMI calls the exchange and the rollbacks make through their function pointers."""
        dll = self._fmu3.dll
        self._component = self._fmu3.component
        self._raw = {
            "Float64": (_raw(dll.fmi3SetFloat64, _ARRAY_CALL), _raw(dll.fmi3GetFloat64, _ARRAY_CALL)),
            "Float32": (_raw(dll.fmi3SetFloat32, _ARRAY_CALL), _raw(dll.fmi3GetFloat32, _ARRAY_CALL)),
        }
        self._bind_step_calls(dll)
        self._get_state = _raw(dll.fmi3GetFMUState, _STATE_CALL)
        self._set_state = _raw(dll.fmi3SetFMUState, _STATE_CALL)
        self._directional = _raw(dll.fmi3GetDirectionalDerivative, _DIRECTIONAL_CALL)
        self.feedthrough = np.zeros(0)  # bind_feedthrough: dF_j/dv_j of the bound pairs

    # ---- names ------------------------------------------------------------
    def variable(self, name: str, causality: tuple[str, ...] | None = None, role: str = "variable"):
        return lookup_variable(self.variables, f"FMU {self.path.name}", name, causality, role)

    def start_value(self, name: str) -> float:
        v = self.variable(name)
        if v.start is None:
            return float("nan")
        if v.type == "Boolean":
            return float(str(v.start).lower() in ("true", "1"))
        return float(v.start)

    def has(self, name: str) -> bool:
        return name in self.variables

    @property
    def can_interpolate_inputs(self) -> bool:
        return False  # FMI 3.0 Co-Simulation has no input derivatives

    @property
    def can_rollback(self) -> bool:
        return bool(self.model_description.coSimulation.canGetAndSetFMUstate)

    @property
    def provides_directional_derivative(self) -> bool:
        """The FMU answers fmi3GetDirectionalDerivative (providesDirectionalDerivatives)."""
        return self._provides_derivatives

    def bind_feedthrough(self, outputs: list[str], inputs: list[str], batched: bool = True) -> None:
        """FmuSlave.bind_feedthrough: the pairs (output j, input j) of ``get_feedthrough``, Float64."""
        pairs = [
            (self.variable(o, ("output",), "output"), self.variable(i, ("input",), "input"))
            for o, i in zip(outputs, inputs, strict=True)
        ]
        for v in (v for pair in pairs for v in pair):
            if self.fmi3_types[v.name] != "Float64":
                raise CosimError(
                    f"FMU {self.path.name}: {v.name} is {self.fmi3_types[v.name]}; the interface Jacobian reads Float64 pairs"
                )
        n = len(pairs)
        self._ft_out_vr = (c_uint32 * n)(*[o.valueReference for o, _ in pairs])
        self._ft_in_vr = (c_uint32 * n)(*[i.valueReference for _, i in pairs])
        self._ft_seed = (c_double * max(n, 1))(*([1.0] * max(n, 1)))
        self._ft_buf = (c_double * n)()
        self.feedthrough = np.ctypeslib.as_array(self._ft_buf) if n else np.zeros(0)
        out0, in0, buf0 = (ctypes.addressof(a) for a in (self._ft_out_vr, self._ft_in_vr, self._ft_buf))
        seed, size_vr, size_real = ctypes.addressof(self._ft_seed), ctypes.sizeof(c_uint32), ctypes.sizeof(c_double)
        # one call per run of pairs the dependencies keep apart (cosim/fmi/feedthrough.py)
        sizes = (
            feedthrough_groups(outputs, inputs, declared_dependencies(self.model_description)) if batched else [1] * n
        )
        self._ft_groups = (c_int * max(len(sizes), 1))(*sizes)
        starts = [sum(sizes[:g]) for g in range(len(sizes))]
        self._args_ft = [
            (self._component, out0 + j * size_vr, m, in0 + j * size_vr, m, seed, m, buf0 + j * size_real, m)
            for j, m in zip(starts, sizes, strict=True)
        ]

    def get_feedthrough(self) -> None:
        """fmi3GetDirectionalDerivative of each bound pair, at the FMU's current state and inputs."""
        for args in self._args_ft:
            status = self._directional(*args)
            if status > WARNING:
                self._fail("fmi3GetDirectionalDerivative", status)

    # ---- one-off calls ----------------------------------------------------
    def set_parameters(self, values: dict[str, float]) -> None:
        """Set parameters (or input start values) by name, before ``initialize``."""
        for name, value in values.items():
            v = self.variable(name, ("parameter", "structuralParameter", "input"), "parameter")
            check_range(v, value, f"FMU {self.path.name}")
            try:
                {
                    "Real": self._calls.setReal,
                    "Integer": self._calls.setInteger,
                    "Enumeration": self._calls.setInteger,
                    "Boolean": self._calls.setBoolean,
                    "String": self._calls.setString,
                }[v.type]([v.valueReference], [value])
            except Exception:
                raise CosimError(f"FMU {self.path.name} refused {name} = {value!r}; {self._log_text()}") from None

    def get_real(self, names: list[str]) -> np.ndarray:
        """Values by name (slow path: for set-up and checks, not the inner loop)."""
        return np.array(self._calls.getReal([self.variable(n).valueReference for n in names]))

    def bind(self, inputs: list[str], outputs: list[str]) -> None:
        """Fix the exchanged variables (Float64 or Float32); ``inputs``/``outputs`` are their values."""
        in_vars = [self.variable(n, ("input",), "input") for n in inputs]
        out_vars = [self.variable(n, ("output", "local"), "output") for n in outputs]
        self.input_names, self.output_names = list(inputs), list(outputs)
        self._in = _Exchange(self._component, in_vars, self.fmi3_types, {k: s for k, (s, _) in self._raw.items()})
        self._out = _Exchange(self._component, out_vars, self.fmi3_types, {k: g for k, (_, g) in self._raw.items()})
        self.inputs, self.outputs = self._in.values, self._out.values
        for i, v in enumerate(in_vars):
            if v.start is not None:
                self.inputs[i] = float(v.start)

    def bind_input_derivatives(self, names: list[str]) -> None:
        if names:
            raise CosimError(f"FMU {self.path.name}: an FMI 3.0 Co-Simulation FMU takes no input derivatives")

    def initialize(self, start_time: float = 0.0, stop_time: float | None = None) -> None:
        """Initialization mode (start and stop time) with the current inputs, exit: outputs valid at start_time."""
        try:
            self._fmu3.enterInitializationMode(startTime=start_time, stopTime=stop_time)
            if self.input_names:
                self.set_inputs()
            self._fmu3.exitInitializationMode()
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
        try:
            self._fmu3.reset()
        except Exception as e:
            raise CosimError(f"FMU {self.path.name}: fmi3Reset failed ({e}); {self._log_text()}") from None
        self._kept_slots.clear()  # the states saved before are of the run that ended
        self.no_set_prior = 1
        self.initialized = False
        self.fmi_state = "instantiated"

    # ---- the inner loop ---------------------------------------------------
    def set_inputs(self) -> None:
        status = self._in.send()
        if status > WARNING:
            self._fail("fmi3SetFloat64", status)

    def set_input_derivatives(self) -> None:
        pass  # none bound (bind_input_derivatives)

    def get_outputs(self) -> None:
        status = self._out.receive()
        if status > WARNING:
            self._fail("fmi3GetFloat64", status)

    def do_step(self, t: float, h: float) -> None:
        status = self._do_step(self._component, t, h, bool(self.no_set_prior), *self._flag_args)
        if status > WARNING or self._flags[1].value:
            self.step_failed(t, h, status)

    def step_failed(self, t: float, h: float, status: int):
        """Raise what fmi3DoStep(t, h) answering ``status`` with its flags means (FMI 3.0
        4.3.1): StepDiscarded for Discard (with terminateSimulation and lastSuccessfulTime)
        and for a step whose terminateSimulation asks to end the run; a CosimError otherwise."""
        call = f"fmi3DoStep(t={t:.6g} s, h={h:g} s)"
        terminated, last = bool(self._flags[1].value), float(self._flags[3].value)
        if status <= WARNING:  # completed, and the FMU asks to end the run
            raise StepDiscarded(
                f"the FMU ended the run at t = {t + h:.6g} s (terminateSimulation)",
                fmu=self.path.name,
                time=t,
                step=h,
                terminated=True,
                last_time=t + h,
                log=self._log_text(),
            )
        if status == DISCARD:
            self.fmi_state = "stepFailed"
            what = (
                f"the FMU ended the run at t = {last:.6g} s (terminateSimulation)"
                if terminated
                else f"FMU {self.path.name}: {call} returned Discard: it computed the step only up to "
                f"t = {last:.6g} s (lastSuccessfulTime)"
            )
            raise StepDiscarded(
                what, fmu=self.path.name, time=t, step=h, terminated=terminated, last_time=last, log=self._log_text()
            )
        self._fail(call, status)

    def save_state(self, slot: int = 0) -> None:
        """Keep the FMU state in ``slot`` (overwritten on each save): 0 for the corrections'
        rollback, 1 for the redo of a discarded step."""
        status = self._get_state(self._component, ctypes.addressof(self._states[slot]))
        if status > WARNING:
            self._fail("fmi3GetFMUState", status)
        self._kept_slots.add(slot)
        self.no_set_prior = 0

    def release_state(self, slot: int = 0) -> None:
        """The state in ``slot`` is not restored after the coming steps: they get
        noSetFMUStatePriorToCurrentPoint = true if no other is kept."""
        self._kept_slots.discard(slot)
        self.no_set_prior = 0 if self._kept_slots else 1

    def keep_state(self, slot: int = 0) -> None:
        """The state in ``slot`` may be restored after the coming steps: they get
        noSetFMUStatePriorToCurrentPoint = false until release_state."""
        self._kept_slots.add(slot)
        self.no_set_prior = 0

    def restore_state(self, slot: int = 0) -> None:
        status = self._set_state(self._component, self._states[slot].value)
        if status > WARNING:
            self._fail("fmi3SetFMUState", status)
        self.fmi_state = "stepComplete"

    @property
    def compiled_exchange(self) -> bool:
        """The bound variables are all Float64, as the compiled loop's buffers are."""
        return bool(getattr(self, "_in", None) and self._in.direct and self._out.direct)

    def c_handles(self) -> dict:
        """What FmuSlave.c_handles gives the compiled loop (cosim/stepping/cosim_loop.c), with
        the FMI 3.0 calls behind the shim's FMI 2.0 signatures (cosim/fmi/fmi3_shim.c): the
        loop's component is the shim, which holds the instance."""
        if not self.compiled_exchange:
            raise CosimError(f"FMU {self.path.name}: the compiled loop exchanges Float64 variables only")
        lib = _shim()
        address = lambda f: ctypes.cast(f, c_void_p).value  # noqa: E731
        set64, get64 = self._raw["Float64"]
        self._shim = _Shim(
            self._component,
            address(set64),
            address(get64),
            address(self._do_step),
            address(self._get_state),
            address(self._set_state),
            *self._flag_args,
            address(self._directional),
        )
        (_, args_in), (_, args_out) = self._in.direct, self._out.direct
        return {
            "component": ctypes.addressof(self._shim),
            "set_real": address(lib.hc_fmi3_set_real),
            "get_real": address(lib.hc_fmi3_get_real),
            "do_step": address(lib.hc_fmi3_do_step),
            "set_derivatives": address(lib.hc_fmi3_set_derivatives),
            "get_state": address(lib.hc_fmi3_get_state),
            "set_state": address(lib.hc_fmi3_set_state),
            "state": ctypes.addressof(self._states[0]),
            "redo_state": ctypes.addressof(self._states[1]),
            "in_vr": args_in[1],
            "inputs": args_in[3],
            "n_in": len(self.input_names),
            "out_vr": args_out[1],
            "outputs": args_out[3],
            "n_out": len(self.output_names),
            **(
                {
                    "get_directional": address(lib.hc_fmi3_get_directional),
                    "ft_out_vr": ctypes.addressof(self._ft_out_vr),
                    "ft_in_vr": ctypes.addressof(self._ft_in_vr),
                    "ft_seed": ctypes.addressof(self._ft_seed),
                    "ft_groups": ctypes.addressof(self._ft_groups),
                    "feedthrough": ctypes.addressof(self._ft_buf),
                }
                if self.feedthrough.size
                else {}
            ),
        }

    def _log_text(self) -> str:
        return "FMU log: " + " | ".join(self.log) if self.log else "the FMU logged nothing"

    def _fail(self, call: str, status: int):
        call = FMI3_NAME.get(call, call)  # the compiled loop names the FMI 2.0 calls it makes
        if status == ERROR:
            self.fmi_state = "error"
        elif status == FATAL:
            self.fmi_state = "fatal"
        raise CosimError(f"FMU {self.path.name}: {call} returned {_STATUS.get(status, status)}; {self._log_text()}")

    def close(self) -> None:
        """Free the instance with the calls its state allows; after Fatal no call at all."""
        fmu = getattr(self, "_fmu3", None)
        if fmu is not None:
            if getattr(self, "fmi_state", "instantiated") != "fatal":
                try:
                    for state in getattr(self, "_states", ()):
                        if state:
                            fmu.fmi3FreeFMUState(self._component, byref(state))
                    if getattr(self, "initialized", False) and self.fmi_state in ("stepComplete", "stepFailed"):
                        fmu.terminate()
                except Exception:
                    pass
                try:
                    fmu.freeInstance()
                except Exception:
                    pass
            self._fmu3 = None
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
