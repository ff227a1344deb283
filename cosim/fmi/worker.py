"""FMUs in a worker process: a crash, an exit or a hang of a foreign FMU becomes one error.

``WorkerSlave`` has the interface of cosim.fmi.slave.FmuSlave (the master, the systems of
FMUs and the SSP runs call it unchanged). The parent reads and unpacks the FMU (no FMU
code runs there); a child process (``python -m cosim.fmi.worker``) loads the binary and
makes every FMI call through an FmuSlave of its own. They talk over a socket pair with
pickled messages; the child's stdout goes to stderr, so an FMU that prints cannot
disturb the protocol or the command's output.

One macro step is one round trip: the calls that return nothing (inputs, input
derivatives, parameters, Integer/Boolean inputs, FMU state saves and restores) wait in
the parent and go with the next call that answers; ``do_step`` sends them, steps, and
brings back the Real outputs (and the Integer/Boolean outputs read before), so the
``get_outputs`` after it costs nothing.

Every answer must come within ``timeout`` seconds ($HYDROCOSIM_FMU_TIMEOUT, default
``DEFAULT_TIMEOUT``). The child writes the name of each FMI call into a small shared
file before making it, so that when it dies by a signal, exits, or does not answer in
time (then it is killed), the one ``FmuCrashed`` (exit code 4) names the instance, the
FMU file, the FMI call, the time and the signal or exit status. The child dies with the
parent (PR_SET_PDEATHSIG) and ignores Ctrl-C, which the parent handles.

Which FMUs run here (``open_slave``, $HYDROCOSIM_ISOLATE): ``foreign`` (default) every FMU
not built by hydrocosim — neither in the FMU cache nor a file this user's fmu-build wrote
(fmu_build.provenance) — so that its own FMUs keep the compiled in-process loop; ``always``; ``never``.
A worker contains faults; it is no sandbox: the FMU's code still runs as the user.
"""

from __future__ import annotations

import math
import mmap
import os
import pickle
import signal
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np

from cosim.errors import CosimError, StepDiscarded
from cosim.fmi.slave import interface
from fmu_build.errors import FmuCrashed

ISOLATE_ENV = "HYDROCOSIM_ISOLATE"
TIMEOUT_ENV = "HYDROCOSIM_FMU_TIMEOUT"
MODES = ("foreign", "always", "never")
DEFAULT_TIMEOUT = 60.0  # s per answer: instantiating a large FMU may take a while
START_TIMEOUT = 60.0  # s for the child's interpreter to start (its imports), before any FMU code
CALL_FILE = ".fmi-call"  # in the unpacked folder: the FMI call the child is in
CALL_BYTES = 128


def isolation_mode() -> str:
    mode = os.environ.get(ISOLATE_ENV, "foreign").strip().lower() or "foreign"
    if mode not in MODES:
        raise CosimError(f"{ISOLATE_ENV}={os.environ[ISOLATE_ENV]!r}: must be one of {', '.join(MODES)}")
    return mode


def _seconds(text: str, what: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise CosimError(f"{what}: must be a number of seconds > 0")
    return value


def fmu_timeout() -> float:
    text = os.environ.get(TIMEOUT_ENV)
    if text is None or not text.strip():
        return DEFAULT_TIMEOUT
    return _seconds(text, f"{TIMEOUT_ENV}={text!r}")


def set_fmu_timeout(text: str, option: str) -> None:
    """The timeout for this process and the processes it starts (sweep cases, workers)."""
    _seconds(text, f"{option} {text!r}")
    os.environ[TIMEOUT_ENV] = text


def built_by_hydrocosim(path: Path) -> bool:
    """The FMU is one of ours: a file of the FMU cache, or a file whose bytes this user's
    fmu-build wrote (fmu_build.provenance: not its generationTool, which anyone can write)."""
    from cosim.fmi.fmu_cache import fmu_cache_dir
    from fmu_build.provenance import was_built_here

    try:
        if path.resolve().is_relative_to(fmu_cache_dir().resolve()):
            return True
    except OSError:
        return False
    return was_built_here(path)


def open_slave(fmu_path: str | Path, instance_name: str = "hydraulics"):
    """The slave for one FMU instance, FMI 2.0 or 3.0 by its fmiVersion: in this process or
    in a worker (module text)."""
    from cosim.fmi.slaves import make_slave

    path = Path(fmu_path)
    mode = isolation_mode()
    if mode == "never" or (mode == "foreign" and built_by_hydrocosim(path)):
        return make_slave(path, instance_name=instance_name)
    return WorkerSlave(path, instance_name=instance_name)


class _DiscreteCalls:
    """What cosim.fmi.system.Extra calls on ``slave.fmu`` for Integer and Boolean variables,
    through the worker: setters wait for the next answered call; a getter's value
    references are remembered and read again with every step's answer."""

    def __init__(self, owner: WorkerSlave):
        self.owner = owner

    def setInteger(self, vrs, values) -> None:
        self.owner._pending.append(("set_int", list(vrs), [int(v) for v in values]))

    def setBoolean(self, vrs, values) -> None:
        self.owner._pending.append(("set_bool", list(vrs), [bool(v) for v in values]))

    def getInteger(self, vrs) -> list[int]:
        return self.owner._discrete("int", list(vrs))

    def getBoolean(self, vrs) -> list[bool]:
        return self.owner._discrete("bool", list(vrs))


class WorkerSlave:
    """An FmuSlave whose FMU runs in a child process (module text)."""

    state_slots = 2
    isolated = True

    def __init__(self, fmu_path: str | Path, instance_name: str = "hydraulics", timeout: float | None = None):
        from cosim.fmi.slave3 import read_any_archive

        from .cleanup import register_process

        self.path = Path(fmu_path)
        self.instance_name = instance_name
        self.timeout = fmu_timeout() if timeout is None else float(timeout)
        self._proc = self._conn = self._call_map = None
        self._pending: list[tuple] = []
        self._fresh = False  # outputs (and remembered discrete reads) are of the last answer
        self._reads = {"int": None, "bool": None}
        self._read_values = {"int": [], "bool": []}
        self._time: float | None = None
        self.dead = False
        md, folder, _ = read_any_archive(self.path)
        self._tmp = folder
        self.model_description = md
        self.fmi_version = md.fmiVersion
        self.variables = {v.name: v for v in md.modelVariables}
        self.guid = md.guid
        from collections import deque

        self.log: deque[str] = deque(maxlen=20)
        self.fmu = _DiscreteCalls(self)
        self.inputs = self.outputs = self.input_derivatives = np.zeros(0)
        self.input_names: list[str] = []
        self.output_names: list[str] = []
        self.input_derivative_names: list[str] = []
        self.initialized = False
        self.fmi_state = "instantiated"
        try:
            self._start(folder)
            register_process(self._proc)
            self._call(
                "open",
                str(self.path),
                instance_name,
                hint="fmi3InstantiateCoSimulation" if md.fmiVersion.startswith("3.") else "fmi2Instantiate",
            )
        except BaseException:
            self.close()
            raise

    def _start(self, folder: Path) -> None:
        from multiprocessing.connection import Connection

        call_file = folder / CALL_FILE
        call_file.write_bytes(b"\0" * CALL_BYTES)
        with open(call_file, "r+b") as f:
            self._call_map = mmap.mmap(f.fileno(), CALL_BYTES)
        parent, child = socket.socketpair()
        try:
            self._proc = subprocess.Popen(
                [sys.executable, "-m", "cosim.fmi.worker", str(child.fileno()), str(folder), str(os.getpid())],
                pass_fds=(child.fileno(),),
                stdin=subprocess.DEVNULL,
                stdout=sys.stderr.fileno() if _has_fileno(sys.stderr) else None,
                close_fds=True,
            )
        finally:
            child.close()
        self._conn = Connection(parent.detach())
        # the child says "ready" once imported, so the FMU's timeout starts with its first call
        try:
            ready = self._conn.poll(max(START_TIMEOUT, self.timeout)) and self._conn.recv() == "ready"
        except (EOFError, OSError):
            ready = False
        if not ready:
            self._proc.kill()
            raise CosimError(
                f"FMU {self.instance_name!r} ({self.path.name}): its worker process did not start "
                f"(exit status {self._proc.wait()})"
            )

    # ---- the protocol -------------------------------------------------------
    def _call(self, op: str, *args, hint: str = "an FMI call", t: float | None = None):
        """Send ``op`` with the waiting calls; its answer, or FmuCrashed (module text)."""
        if self.dead:
            raise CosimError(f"FMU {self.instance_name!r} ({self.path.name}): its worker process has ended")
        pending, self._pending = self._pending, []
        self._fresh = False
        self._clear_call()
        try:
            self._conn.send((op, args, pending))
            answered = self._conn.poll(self.timeout)
        except (BrokenPipeError, ConnectionError, OSError):
            answered = True  # it is gone: recv says so
        if not answered:
            self._failed(hint, t, hung=True)
        try:
            kind, value, log, state, initialized = self._conn.recv()
        except (EOFError, ConnectionError, OSError, pickle.UnpicklingError):
            self._failed(hint, t)
        self.log.extend(log)
        self.fmi_state, self.initialized = state, initialized
        if kind == "error":
            raise value
        return value

    def _clear_call(self) -> None:
        self._call_map[:1] = b"\0"

    def _call_in_child(self) -> str | None:
        raw = bytes(self._call_map[:CALL_BYTES])
        name = raw.split(b"\0", 1)[0].decode(errors="replace")
        return name or None

    def _failed(self, hint: str, t: float | None, hung: bool = False):
        """The child died, exited or hung in an FMI call: stop it and raise FmuCrashed."""
        call = self._call_in_child() or hint
        if hung:
            self._proc.kill()
        try:
            rc = self._proc.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            rc = self._proc.wait()
        self.dead = True
        self.fmi_state = "fatal"
        self._shut()
        at = f" at t={t:.6g} s" if t is not None else ""
        who = f"FMU {self.instance_name!r} ({self.path.name})"
        if hung:
            what = (
                f"{who} hung in {call}{at}: no answer within {self.timeout:g} s ({TIMEOUT_ENV}); "
                f"its process was stopped"
            )
        elif rc < 0:
            what = f"{who} crashed in {call}{at} (signal {_signal_name(-rc)})"
        else:
            what = f"{who} ended its process in {call}{at} (exit status {rc})"
        raise FmuCrashed(what, instance=self.instance_name, fmu=self.path.name, call=call, time=t) from None

    # ---- names ----------------------------------------------------------------
    def variable(self, name: str, causality: tuple[str, ...] | None = None, role: str = "variable"):
        from cosim.fmi.slave import lookup_variable

        return lookup_variable(self.variables, f"FMU {self.path.name}", name, causality, role)

    def start_value(self, name: str) -> float:
        v = self.variable(name)
        return float(v.start) if v.start is not None else float("nan")

    def has(self, name: str) -> bool:
        return name in self.variables

    @property
    def can_interpolate_inputs(self) -> bool:
        return bool(getattr(interface(self.model_description), "canInterpolateInputs", False))

    @property
    def can_rollback(self) -> bool:
        return bool(interface(self.model_description).canGetAndSetFMUstate)

    # ---- one-off calls ----------------------------------------------------------
    def set_parameters(self, values: dict[str, float]) -> None:
        for name in values:
            self.variable(name, ("parameter", "input"), "parameter")
        self._pending.append(("params", dict(values)))

    def get_real(self, names: list[str]) -> np.ndarray:
        for n in names:
            self.variable(n)
        return np.array(self._call("get_real", list(names), hint="fmi2GetReal", t=self._time))

    def bind(self, inputs: list[str], outputs: list[str]) -> None:
        for n in inputs:
            self.variable(n, ("input",), "input")
        for n in outputs:
            self.variable(n, ("output", "local"), "output")
        starts = self._call("bind", list(inputs), list(outputs))
        self.input_names, self.output_names = list(inputs), list(outputs)
        self.inputs = np.array(starts, dtype=float)
        self.outputs = np.zeros(len(outputs))

    def bind_input_derivatives(self, names: list[str]) -> None:
        if names and not self.can_interpolate_inputs:
            raise CosimError(f"FMU {self.path.name} cannot take input derivatives (canInterpolateInputs=false)")
        for n in names:
            self.variable(n, ("input",), "input")
        self._call("bind_derivatives", list(names))
        self.input_derivative_names = list(names)
        self.input_derivatives = np.zeros(len(names))

    def initialize(self, start_time: float = 0.0, stop_time: float | None = None) -> None:
        answer = self._call(
            "initialize", start_time, stop_time, self.inputs.copy(), hint="fmi2ExitInitializationMode", t=start_time
        )
        self._time = start_time
        self._take(answer)

    def reset(self) -> None:
        self._call("reset", hint="fmi2Reset")
        self._time = None

    # ---- the inner loop ---------------------------------------------------------
    def set_inputs(self) -> None:
        self._pending.append(("inputs", self.inputs.copy()))
        self._fresh = False

    def set_input_derivatives(self) -> None:
        self._pending.append(("derivatives", self.input_derivatives.copy()))

    def get_outputs(self) -> None:
        if self._fresh and not self._pending:
            return
        self._take(self._call("get_outputs", self._reads, hint="fmi2GetReal", t=self._time))

    def do_step(self, t: float, h: float) -> None:
        try:
            answer = self._call("step", t, h, self._reads, hint="fmi2DoStep", t=t)
        except StepDiscarded:
            self._fresh = False  # the outputs then are read again (fmi2GetReal after fmi2Discard)
            raise
        self._time = t + h
        self._take(answer)

    def _take(self, answer) -> None:
        outputs, reads = answer
        if len(outputs):
            self.outputs[:] = outputs
        self._read_values = reads
        self._fresh = True

    def _discrete(self, kind: str, vrs: list[int]) -> list:
        if self._fresh and not self._pending and self._reads[kind] == vrs:
            return list(self._read_values[kind])
        self._reads = {**self._reads, kind: vrs}
        self._take(
            self._call(
                "get_outputs", self._reads, hint="fmi2GetInteger" if kind == "int" else "fmi2GetBoolean", t=self._time
            )
        )
        return list(self._read_values[kind])

    def save_state(self, slot: int = 0) -> None:
        self._pending.append(("save", slot))

    def release_state(self, slot: int = 0) -> None:
        self._pending.append(("release", slot))

    def keep_state(self, slot: int = 0) -> None:
        self._pending.append(("keep", slot))

    def restore_state(self, slot: int = 0) -> None:
        self._pending.append(("restore", slot))
        self._fresh = False
        self.fmi_state = "stepComplete"

    def _log_text(self) -> str:
        return "FMU log: " + " | ".join(self.log) if self.log else "the FMU logged nothing"

    # ---- the end ----------------------------------------------------------------
    def close(self) -> None:
        """Ask the child to free the instance and exit; kill it if it does not in time."""
        proc = getattr(self, "_proc", None)
        if proc is not None and proc.poll() is None and not self.dead:
            try:
                self._conn.send(("close", (), []))
                proc.wait(timeout=min(self.timeout, 5.0))
            except (OSError, ValueError, subprocess.TimeoutExpired):
                proc.kill()
                proc.wait()
        self.dead = True
        self._shut()

    def _shut(self) -> None:
        from .cleanup import forget_process, remove_folder

        proc = getattr(self, "_proc", None)
        if proc is not None:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
            forget_process(proc)
            self._proc = None
        for name in ("_conn", "_call_map"):
            handle = getattr(self, name, None)
            if handle is not None:
                try:
                    handle.close()
                except (OSError, ValueError, BufferError):
                    pass
                setattr(self, name, None)
        remove_folder(getattr(self, "_tmp", None))
        self._tmp = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass


def _has_fileno(stream) -> bool:
    try:
        stream.fileno()
        return True
    except (AttributeError, OSError, ValueError):
        return False


def _signal_name(number: int) -> str:
    try:
        return signal.Signals(number).name
    except ValueError:
        return f"signal {number}"


# ---- the child ----------------------------------------------------------------------


def _die_with_parent(parent: int) -> None:
    """PR_SET_PDEATHSIG (Linux): SIGKILL when the parent ends; then make sure it has not yet."""
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL, 0, 0, 0)  # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):
        pass
    if os.getppid() != parent:
        os._exit(1)


def _marker(folder: Path):
    """A function that writes an FMI call's name into the shared call file."""
    with open(folder / CALL_FILE, "r+b") as f:
        shared = mmap.mmap(f.fileno(), CALL_BYTES)

    def mark(name: str) -> None:
        data = name.encode()[: CALL_BYTES - 1] + b"\0"
        shared[: len(data)] = data

    return mark


def _call_name(slave, key: str, fmi2_name: str) -> str:
    """The FMI function a slave's call makes: its own name for an FMI 3.0 slave."""
    return getattr(slave, "calls", {}).get(key, fmi2_name)


def _apply(slave, pending, mark) -> None:
    """The calls that waited in the parent, in their order."""
    for item in pending:
        kind = item[0]
        if kind == "params":
            slave.set_parameters(item[1])
        elif kind == "inputs":
            slave.inputs[:] = item[1]
            mark(_call_name(slave, "set_real", "fmi2SetReal"))
            slave.set_inputs()
        elif kind == "derivatives":
            slave.input_derivatives[:] = item[1]
            mark(_call_name(slave, "set_derivatives", "fmi2SetRealInputDerivatives"))
            slave.set_input_derivatives()
        elif kind == "save":
            mark(_call_name(slave, "save", "fmi2GetFMUstate"))
            slave.save_state(item[1])
        elif kind == "restore":
            mark(_call_name(slave, "restore", "fmi2SetFMUstate"))
            slave.restore_state(item[1])
        elif kind == "release":
            slave.release_state(item[1])
        elif kind == "keep":
            slave.keep_state(item[1])
        elif kind in ("set_int", "set_bool"):
            try:
                (slave.fmu.setInteger if kind == "set_int" else slave.fmu.setBoolean)(item[1], item[2])
            except Exception:
                raise CosimError(
                    f"FMU {slave.path.name} ({slave.instance}) refused its Integer/Boolean inputs; {slave._log_text()}"
                ) from None


def _outputs(slave, reads, mark):
    """The Real outputs and the remembered Integer/Boolean reads, after a call."""
    if slave.output_names:
        mark(_call_name(slave, "get_real", "fmi2GetReal"))
        slave.get_outputs()
    values = {"int": [], "bool": []}
    try:
        if reads.get("int"):
            values["int"] = list(slave.fmu.getInteger(reads["int"]))
        if reads.get("bool"):
            values["bool"] = [bool(v) for v in slave.fmu.getBoolean(reads["bool"])]
    except Exception:
        raise CosimError(
            f"FMU {slave.path.name} ({slave.instance}): reading its Integer/Boolean outputs failed; {slave._log_text()}"
        ) from None
    return slave.outputs.copy(), values


def _serve(conn, folder: Path) -> None:
    from cosim.fmi.slaves import make_slave

    mark = _marker(folder)
    import fmpy.fmi1

    call = fmpy.fmi1._FMU._call

    def marked_call(self, fname, *args):  # every call fmpy makes, named before it is made
        mark(fname)
        return call(self, fname, *args)

    fmpy.fmi1._FMU._call = marked_call
    slave = None
    while True:
        try:
            op, args, pending = conn.recv()
        except (EOFError, OSError):
            break
        if op == "close":
            break
        try:
            if op == "open":
                mark("loading the binary")
                slave = make_slave(args[0], instance_name=args[1], unzipped=folder)
                slave.instance = args[1]
                value = None
            else:
                _apply(slave, pending, mark)
                value = _do(slave, op, args, mark)
            answer = ("ok", value)
        except CosimError as e:
            answer = ("error", e)
        except Exception as e:  # anything else as one message naming the FMU
            answer = (
                "error",
                CosimError(f"FMU {Path(args[0] if op == 'open' else slave.path).name}: {type(e).__name__}: {e}"),
            )
        log = list(slave.log) if slave is not None else []
        if slave is not None:
            slave.log.clear()
        state = (log, getattr(slave, "fmi_state", "instantiated"), bool(getattr(slave, "initialized", False)))
        try:
            data = pickle.dumps((*answer, *state))
        except Exception as e:  # an error that does not pickle: its message
            text = str(answer[1]) if answer[0] == "error" else f"{type(e).__name__}: {e}"
            data = pickle.dumps(("error", CosimError(text), *state))
        conn.send_bytes(data)
    if slave is not None:
        slave.close()


def _do(slave, op: str, args: tuple, mark):
    if op == "step":
        t, h, reads = args
        mark(_call_name(slave, "do_step", "fmi2DoStep"))
        slave.do_step(t, h)
        return _outputs(slave, reads, mark)
    if op == "get_outputs":
        return _outputs(slave, args[0], mark)
    if op == "initialize":
        t0, stop, inputs = args
        slave.inputs[:] = inputs
        slave.initialize(t0, stop)
        return slave.outputs.copy(), {"int": [], "bool": []}
    if op == "bind":
        slave.bind(args[0], args[1])
        return slave.inputs.copy()
    if op == "bind_derivatives":
        slave.bind_input_derivatives(args[0])
        return None
    if op == "get_real":
        return slave.get_real(args[0]).tolist()
    if op == "reset":
        slave.reset()
        return None
    raise CosimError(f"worker: unknown request {op!r}")


def main(argv: list[str]) -> None:
    from multiprocessing.connection import Connection

    fd, folder, parent = int(argv[0]), Path(argv[1]), int(argv[2])
    _die_with_parent(parent)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C and closes us
    os.dup2(2, 1)  # what the FMU prints goes to stderr, never into the command's output
    conn = Connection(fd)
    try:
        import fmpy.fmi2  # noqa: F401  (imported before "ready": the FMU's timeout is for FMU code)

        from cosim.fmi import slave  # noqa: F401

        conn.send("ready")
        _serve(conn, folder)
    finally:
        conn.close()


if __name__ == "__main__":
    main(sys.argv[1:])
