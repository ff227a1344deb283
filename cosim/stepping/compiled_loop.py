"""The compiled co-simulation loop (cosim/stepping/cosim_loop.c) bound to one run's LoopState.

``CompiledLoop(cosim, state, strategy, block, block_k)`` fills the C loop's
description once — the FMU's function pointers and the slave's value-reference and
value buffers (FmuSlave.c_handles), the kernel's model, settings and data
(cosim.stepping.compiled.multibody_handles), the binding, the scheme, and the LoopState's
arrays — and ``steps`` then runs blocks of macro steps in C. Between calls Python
owns the run (progress, Ctrl-C, divergence checks, incremental CSV): a call returns
when the row block is full, so it never runs longer than one block.

The header cosim_loop.h is the one declaration of the struct: cffi (ABI mode) reads
it once per version and lays the struct out as the C compiler does.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cosim.errors import CosimError
from cosim.stepping.compiled import library_path, mechanics_error, multibody_handles

HERE = Path(__file__).resolve().parent
_CALLS = {
    0: "fmi2SetReal",
    1: "fmi2SetRealInputDerivatives",
    2: "fmi2DoStep",
    3: "fmi2GetReal",
    4: "fmi2GetFMUstate",
    5: "fmi2SetFMUstate",
    6: "fmi2GetDirectionalDerivative",
}
_ffi_lib = None


def _load():
    global _ffi_lib
    if _ffi_lib is None:
        _ffi_lib = _declarations(), None
        ffi = _ffi_lib[0]
        _ffi_lib = ffi, ffi.dlopen(str(library_path(HERE / "cosim_loop.c")))
    return _ffi_lib


def _declarations():
    """cffi's FFI of cosim_loop.h, made once per header version into the cache folder as
    cffi's out-of-line ABI module (its types come pre-parsed: no C parser at each start)."""
    import hashlib
    import importlib.util
    import os
    import tempfile

    from fmu_build.compile import cache_dir

    header = (HERE / "cosim_loop.h").read_text()
    name = "_hc_cosim_loop_ffi_" + hashlib.sha256(header.encode()).hexdigest()[:16]
    folder = cache_dir()
    path = folder / f"{name}.py"
    if not path.is_file():
        import cffi

        ffi = cffi.FFI()
        lines = [
            ln
            for ln in header.splitlines()
            if not ln.lstrip().startswith(("#ifndef", "#endif", "#include", "#define HC_COSIM_LOOP_H"))
        ]
        ffi.cdef("\n".join(lines))
        ffi.set_source(name, None)
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=folder) as tmp:
            built = ffi.compile(tmpdir=tmp, verbose=False)
            os.replace(built, path)  # atomic: a half-written module is never imported
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.ffi


def available(cosim, strategy) -> bool:
    """The compiled loop applies: a compiled form of the scheme, our multibody Simulator and
    an FmuSlave with its C handles."""
    return (
        strategy.compiled is not None
        and hasattr(cosim.sim, "_c_data")
        and hasattr(cosim.slave, "c_handles")
        and getattr(cosim.slave, "compiled_exchange", True)
        and hasattr(cosim.sim, "drive_positions")
    )


def unavailable(cosim, scheme_name: str) -> str:
    """Why loop='compiled' cannot run (``available`` is false), as the refusal's message."""
    if getattr(cosim.slave, "model_exchange", False):
        return (
            f"FMU {Path(str(cosim.slave.path)).name} is a Model Exchange FMU, integrated by the master in Python; "
            "use loop='python' or 'auto'"
        )
    if not getattr(cosim.slave, "compiled_exchange", True):
        return (
            f"FMU {Path(str(cosim.slave.path)).name} exchanges Float32 variables: the compiled loop exchanges "
            f"Float64 only; use loop='python' or 'auto' (which runs the Python loop for it)"
        )
    return f"scheme {scheme_name} has no compiled loop for this simulator and FMU; use loop='python' or 'auto'"


class CompiledLoop:
    def __init__(
        self, cosim, state, strategy, block: np.ndarray, block_k: np.ndarray, offsets: dict, timing: bool = False
    ):
        ffi, lib = _load()
        self.ffi, self.lib = ffi, lib
        self.cosim, self.state = cosim, state
        self._keep = []
        L = ffi.new("hc_cosim_loop *")
        fmu = cosim.slave.c_handles()
        ptr = self._pointer
        L.component = ffi.cast("void *", fmu["component"])
        for field, key, ctype in (
            ("set_real", "set_real", "hc_fmi2_array_fn"),
            ("get_real", "get_real", "hc_fmi2_array_fn"),
            ("set_derivatives", "set_derivatives", "hc_fmi2_derivatives_fn"),
            ("do_step", "do_step", "hc_fmi2_do_step_fn"),
            ("get_state", "get_state", "hc_fmi2_get_state_fn"),
            ("set_state", "set_state", "hc_fmi2_set_state_fn"),
        ):
            setattr(L, field, ffi.cast(ctype, fmu[key]))
        L.state = ffi.cast("void **", fmu["state"])
        self._redo_state = fmu["redo_state"]  # (c_handles makes a new FMI 3.0 shim per call: once only)
        L.in_vr = ffi.cast("unsigned int *", fmu["in_vr"])
        L.inputs = ffi.cast("double *", fmu["inputs"])
        L.n_in = fmu["n_in"]
        L.out_vr = ffi.cast("unsigned int *", fmu["out_vr"])
        L.outputs = ffi.cast("double *", fmu["outputs"])
        L.n_out = fmu["n_out"]
        if state.interpolate:
            L.der_vr = ffi.cast("unsigned int *", fmu["der_vr"])
            L.der_order = ffi.cast("int *", fmu["der_order"])
            L.derivatives = ffi.cast("double *", fmu["derivatives"])
        L.jacobian = int(state.jacobian)
        if state.jacobian:
            L.get_directional = ffi.cast("hc_fmi2_directional_fn", fmu["get_directional"])
            L.ft_out_vr = ffi.cast("unsigned int *", fmu["ft_out_vr"])
            L.ft_in_vr = ffi.cast("unsigned int *", fmu["ft_in_vr"])
            L.ft_seed = ffi.cast("double *", fmu["ft_seed"])
            L.ft_groups = ffi.cast("int *", fmu["ft_groups"])
            L.D = ffi.cast("double *", fmu["feedthrough"])
            for field in ("w_k", "w_km1", "dw", "D_min", "D_max", "mech_work"):
                setattr(L, field, ptr(getattr(state, field)))
        mb = multibody_handles(cosim.sim)
        L.mb_model = ffi.cast("void *", mb["model"])
        L.mb_settings = ffi.cast("void *", mb["settings"])
        L.mb_data = ffi.cast("void *", mb["data"])
        L.step_rk4 = ffi.cast("hc_mbs_step_fn", mb["step_rk4"])
        L.update_elements = ffi.cast("hc_mbs_update_fn", mb["update_elements"])
        L.n_act = state.n_act
        L.n_commands = int(state.c_in.size)
        self.long = np.dtype(f"i{ffi.sizeof('long')}")
        L.act_index = ptr(np.ascontiguousarray(state.index, dtype=self.long), "long *")
        L.closed_length = ptr(np.ascontiguousarray(state.closed, float))
        L.coupling = strategy.compiled
        L.hold = int(strategy.hold)
        L.corrections = strategy.corrections
        L.interpolate = int(state.interpolate)
        L.H = state.H
        for field in ("x", "xd", "F_k", "F_km1", "xd_k", "dF", "x_k", "z_save", "zd_save"):
            setattr(L, field, ptr(getattr(state, field)))
        # F_mech may be a view into the mechanics' drive forces: the C loop writes the forces
        # there itself, so it gets a scratch array and the LoopState's view stays untouched
        self._F_mech = np.empty(state.n_act)
        L.F_mech = ptr(self._F_mech)
        L.rows = ptr(block)
        if block_k.dtype != self.long:
            raise CosimError("compiled loop: the row-step buffer must be of C long")
        L.row_step = ptr(block_k, "long *")
        L.n_columns = block.shape[1]
        L.o_z, L.o_zd, L.o_x, L.o_v, L.o_F = (offsets[k] for k in ("z", "zd", "x", "v", "F"))
        L.n_row_outputs = offsets["n_outputs"]
        L.timing = int(timing)
        self.L = L
        self.max_rows = block.shape[0]
        self._n_rows = ffi.new("long *")
        self._done = ffi.new("long *")

    def take_rollback_points(self, redo) -> None:
        """The loop takes ``redo``'s rollback point (a StepRedo) at the start of every step, as
        the Python loop's StepRedo.save does: the FMU state into the slave's slot 1, the
        mechanics' state and the coupling's memory into its arrays."""
        ffi, L = self.ffi, self.L
        L.redo_state = ffi.cast("void **", self._redo_state)
        L.redo_z, L.redo_zd, L.redo_t = (self._pointer(a) for a in redo.mechanics_arrays())
        pairs = redo.coupling_arrays()
        self._redo_src = ffi.new("double *[]", [self._pointer(src) for src, _ in pairs])
        self._redo_dst = ffi.new("double *[]", [self._pointer(dst) for _, dst in pairs])
        n = np.array([src.size for src, _ in pairs], dtype=self.long)
        L.redo_src, L.redo_dst, L.redo_n = self._redo_src, self._redo_dst, self._pointer(n, "long *")
        L.n_redo = len(pairs)
        L.redo = 1

    def _pointer(self, arr: np.ndarray, ctype: str = "double *"):
        if not arr.flags.c_contiguous:
            raise CosimError("compiled loop: a buffer is not contiguous")
        self._keep.append(arr)
        return self.ffi.cast(ctype, self.ffi.from_buffer(arr))

    def steps(
        self, t0: float, k0: int, k_end: int, n_total: int, record_every: int, commands: np.ndarray, n_rows: int
    ) -> None:
        """Macro steps k0 … < k_end in C (commands: one row per step from k0); rows into the
        block from n_rows. ``progress()`` then says how far it got, also after an error;
        raises what the Python step would (CosimError for an FMU call, StepDiscarded for an
        fmi2Discard of fmi2DoStep, the Simulator's error for the mechanics)."""
        commands = np.ascontiguousarray(commands, float)
        self._n_rows[0] = n_rows
        self._done[0] = 0
        # fmi2True unless a rollback point is kept over these steps (the redo's own is per step)
        self.L.no_set_prior = int(getattr(self.cosim.slave, "no_set_prior", 1))
        status = self.lib.hc_cosim_steps(
            self.L,
            float(t0),
            int(k0),
            int(k_end),
            int(n_total),
            int(record_every),
            self.ffi.cast("double *", self.ffi.from_buffer(commands)) if commands.size else self.ffi.NULL,
            self.max_rows,
            self._n_rows,
            self._done,
        )
        if status == 0:
            return
        L = self.L
        if status == 1:
            if L.failed_call == 2:  # fmi2DoStep: Discard, Pending, Error told apart as the Python step does
                self.cosim.slave.step_failed(L.failed_time, L.H, L.fmu_status)
            self.cosim.slave._fail(_CALLS.get(L.failed_call, "an FMI call"), L.fmu_status)
        if status == 2:
            raise mechanics_error(self.cosim.sim, L.mechanics_code, "RK4 step", L.H)
        raise CosimError("compiled loop: inconsistent set-up (a bug: please report it)")

    def progress(self) -> tuple[int, int]:
        """(macro steps the last call completed, rows in the block); reset for the next call,
        so a call interrupted before it started reports nothing done."""
        done, rows = int(self._done[0]), int(self._n_rows[0])
        self._done[0] = 0
        return done, rows
