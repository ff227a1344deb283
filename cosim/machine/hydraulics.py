"""Python binding of the C hydraulics through cffi (API mode), for any circuit file
or variable table.

It compiles the SAME C files the FMU is built from (the circuit runtime and the
component library with the C data fmu_build.circuit generates from a circuit file,
or a variable table's own sources, plus ``model_table.c``/``model_config.h``) into
an extension module in the one compile cache (fmu_build.compile.cache_dir), keyed
by a hash of every input, so an edit of any C file or of the circuit rebuilds it.
No equation is written twice: Python only moves numbers in and out of ModelData.

    >>> m = CompiledModel("jib-hydraulics")    # a registered name, or a path
    >>> m.set("oil.airFraction", 0.02)
    >>> m.initialize()
    >>> m.do_step(0.0, 1e-3)
    >>> m.get("lift.pA")

The FMI layer is not in here; the three model.h functions are (``initialize``,
``derivatives``, ``do_step``), and for circuits the runtime's own helpers
(``bulk_modulus``, ``node_pressure``, ``stiffest_eigenvalue``) and the library's
orifice laws (``orifice_flow``, ``orifice_node_pressure``).
"""

from __future__ import annotations

import fcntl
import hashlib
import importlib.util
import os
import shutil
import sys
import sysconfig
import tempfile
from pathlib import Path

import numpy as np

from fmu_build.compile import cache_dir
from fmu_build.errors import BuildFailure, RunFailure
from fmu_build.table import ModelTable, TableError, generate_c

_MODEL_H_DIR = Path(__import__("fmu_build").__file__).resolve().parent / "c"
JIB = "jib-hydraulics"
_DOUBLE = 8  # every ModelData field is a double (model.h contract)


class HydraulicsError(RunFailure, RuntimeError):
    """The C model refused a call; the message is the model's own reason."""


class CompilerNotFoundError(BuildFailure, RuntimeError):
    """No working C compiler to build the binding."""


# Declarations cffi needs. ModelData stays opaque ("...;"): its layout is the
# compiler's, read through the generated offset table, never restated here.
_CDEF = """
typedef struct { ...; } ModelData;
void model_set_start_values(ModelData *m);
int model_initialize(ModelData *m, double t, char *msg, size_t msg_len);
int model_derivatives(ModelData *m, double t, char *msg, size_t msg_len);
int model_do_step(ModelData *m, double t, double h, char *msg, size_t msg_len);

size_t hc_sizeof_model(void);
size_t hc_n_variables(void);
size_t hc_n_states(void);
size_t hc_variable_offset(size_t vr);
size_t hc_state_offset(size_t i);
size_t hc_derivative_offset(size_t i);
size_t hc_n_input_derivatives(void);
size_t hc_input_derivative_vr(size_t k);
size_t hc_input_derivative_offset(size_t k);
int hc_derivatives(ModelData *m, double t, const double *x, size_t n_inputs,
                   const size_t *input_offsets, const double *u, double *dx,
                   char *msg, size_t msg_len);
"""

# Extra declarations of a circuit's runtime and library functions.
_CDEF_CIRCUIT = """
double orifice_flow(double a, double dp, double dp_lam, double *dQ_ddp);
double orifice_node_pressure(int n, const double *a, const double *p, double dp_lam,
                             double p_guess, int *iterations);
double hc_oil_bulk_modulus(const ModelData *m, double p);
double hc_oil_bulk_modulus_with_hose(const ModelData *m, double beta_e, double hose_fraction);
double hc_node_pressure(ModelData *m, int node, int *status);
int hc_node_index(const char *pressure_name);
double hc_stiffest_eigenvalue(const ModelData *m);
int circuit_integrated_derivatives(ModelData *m, double t, char *msg, size_t msg_len);
int hc_held_derivatives(ModelData *m, double t, const double *x, size_t n_inputs,
                        const size_t *input_offsets, const double *u, double *dx, char *msg, size_t msg_len);
int model_directional_derivative(ModelData *m, const unsigned int vr_unknown[], size_t n_unknown,
                                 const unsigned int vr_known[], size_t n_known,
                                 const double seed[], double sensitivity[]);
int circuit_jacobian_matrix(ModelData *m, const unsigned int vr_unknown[], size_t n_unknown,
                            const unsigned int vr_known[], size_t n_known, double J[]);
int circuit_jacobian_assembled(ModelData *m, const unsigned int vr_unknown[], size_t n_unknown,
                               const unsigned int vr_known[], size_t n_known, double J[]);
int circuit_lu_factor(int n, double *A, int *piv);
void circuit_lu_solve(int n, const double *A, const int *piv, double *b);
void hc_held_states(const ModelData *m, int *held);
"""

# Thin glue, generic over any table: copies vectors through the generated offset
# tables, so one cffi call evaluates the derivatives.
_GLUE = r"""
#include <string.h>
#include "model.h"
size_t hc_sizeof_model(void) { return sizeof(ModelData); }
size_t hc_n_variables(void) { return MODEL_N_VARIABLES; }
size_t hc_n_states(void) { return MODEL_N_STATES; }
size_t hc_variable_offset(size_t vr) { return model_variables[vr].offset; }
#if MODEL_N_STATES > 0
size_t hc_state_offset(size_t i) { return model_state_offsets[i]; }
size_t hc_derivative_offset(size_t i) { return model_derivative_offsets[i]; }
#else
size_t hc_state_offset(size_t i) { (void)i; return 0; }
size_t hc_derivative_offset(size_t i) { (void)i; return 0; }
#endif
size_t hc_n_input_derivatives(void) { return MODEL_N_INPUT_DERIVATIVES; }
#if MODEL_N_INPUT_DERIVATIVES > 0
size_t hc_input_derivative_vr(size_t k) { return model_input_derivatives[k].vr; }
size_t hc_input_derivative_offset(size_t k) { return model_input_derivatives[k].offset; }
#else
size_t hc_input_derivative_vr(size_t k) { (void)k; return 0; }
size_t hc_input_derivative_offset(size_t k) { (void)k; return 0; }
#endif
/* Inputs and states in, f (a model.h derivatives function) on them, rates out. */
typedef int (*DerivativesFn)(ModelData *m, double t, char *msg, size_t msg_len);
static int derivatives_via(DerivativesFn f, ModelData *m, double t, const double *x, size_t n_inputs,
                           const size_t *input_offsets, const double *u, double *dx, char *msg, size_t msg_len) {
    char *base = (char *)m;
    for (size_t i = 0; i < n_inputs; i++) *(double *)(base + input_offsets[i]) = u[i];
#if MODEL_N_STATES > 0
    for (size_t i = 0; i < MODEL_N_STATES; i++) *(double *)(base + model_state_offsets[i]) = x[i];
#endif
    int status = f(m, t, msg, msg_len);
#if MODEL_N_STATES > 0
    for (size_t i = 0; i < MODEL_N_STATES; i++) dx[i] = *(const double *)(base + model_derivative_offsets[i]);
#endif
    return status;
}
int hc_derivatives(ModelData *m, double t, const double *x, size_t n_inputs,
                   const size_t *input_offsets, const double *u, double *dx,
                   char *msg, size_t msg_len) {
    return derivatives_via(model_derivatives, m, t, x, n_inputs, input_offsets, u, dx, msg, msg_len);
}"""

_GLUE_CIRCUIT = r"""
#include "orifice.h"
#include "small_volume.h"
double hc_oil_bulk_modulus(const ModelData *m, double p) { return oil_bulk_modulus(&m->g.oil, p); }
double hc_oil_bulk_modulus_with_hose(const ModelData *m, double beta_e, double hose_fraction) {
    return oil_bulk_modulus_with_hose(&m->g.oil, beta_e, hose_fraction);
}
/* The pressure a node has at the stored states: its state, floored, if lumped; the
 * flow-balance root (warm-started from its state) if singular perturbation. */
double hc_node_pressure(ModelData *m, int node, int *status) {
    ModelData scratch = *m;
    *status = circuit_evaluate(&scratch, NULL, scratch.in, scratch.x, scratch.dx, scratch.y, CIRCUIT_STAGE);
    const double fl = m->g.oil.cavitation_pressure;
    return scratch.x[node] > fl ? scratch.x[node] : fl;
}
int hc_node_index(const char *pressure_name) {
    for (int n = 0; n < CIRCUIT_N_NODES; n++)
        if (strcmp(circuit_nodes[n].pressure_name, pressure_name) == 0) return n;
    return -1;
}
double hc_stiffest_eigenvalue(const ModelData *m) { return circuit_stiffest_eigenvalue(m, NULL, 0); }
/* Per state: 1 if it is an algebraic node's slot (singular perturbation: its flow-balance
 * root, rate 0 when held), 0 if it is integrated. */
void hc_held_states(const ModelData *m, int *held) {
    CircuitPlan plan;
    circuit_plan(m, NULL, &plan);
#if MODEL_N_STATES > 0
    const size_t x0 = offsetof(ModelData, x);
    for (size_t i = 0; i < MODEL_N_STATES; i++) {
        const size_t off = model_state_offsets[i], node = (off - x0) / sizeof(double);
        held[i] = off >= x0 && node < (size_t)CIRCUIT_N_NODES && plan.algebraic[node];
    }
#else
    (void)plan;
    (void)held;
#endif
}
/* hc_derivatives through circuit_integrated_derivatives (algebraic slots held). */
int hc_held_derivatives(ModelData *m, double t, const double *x, size_t n_inputs,
                        const size_t *input_offsets, const double *u, double *dx, char *msg, size_t msg_len) {
    return derivatives_via(circuit_integrated_derivatives, m, t, x, n_inputs, input_offsets, u, dx, msg, msg_len);
}
"""


def _find_compiler() -> str:
    """The C compiler fmu_build would use ($CC, else cc, gcc, clang), as a binding error."""
    from fmu_build.compile import BuildError, find_compiler

    try:
        return find_compiler()
    except BuildError as e:
        raise CompilerNotFoundError(f"{e} (the hydraulics binding compiles the C sources on first use)") from None


def _is_circuit(table: ModelTable) -> bool:
    return "circuit_config.h" in table.generated


def _own_sources(table: ModelTable) -> list[Path]:
    return [table.folder / s for s in table.sources if s not in table.generated]


def _build(table: ModelTable, circuit: bool):
    """Compile (once per content hash) and import the extension for a table."""
    sources = _own_sources(table)
    headers = sorted(table.folder.rglob("*.h")) + [_MODEL_H_DIR / "model.h", _MODEL_H_DIR / "default_step.c"]
    texts = {
        str(p.relative_to(table.folder)) if p.is_relative_to(table.folder) else p.name: p.read_text()
        for p in sources + headers
    }
    generated = generate_c(table, table.guid(texts))
    h = hashlib.sha256()
    import cffi

    from fmu_build.sources import CFLAGS

    for part in (sys.version, cffi.__version__, _CDEF, _GLUE, str(circuit), _CDEF_CIRCUIT, _GLUE_CIRCUIT, *CFLAGS):
        h.update(part.encode() + b"\0")
    for name in sorted(texts):
        h.update(name.encode() + b"\0" + texts[name].encode() + b"\0")
    for name in sorted(generated):
        h.update(name.encode() + b"\0" + generated[name].encode() + b"\0")
    key = h.hexdigest()[:16]
    module_name = f"_hc_{table.identifier}_{key}"
    out_dir = cache_dir() / module_name
    suffix = sysconfig.get_config_var("EXT_SUFFIX") or ".so"
    library = out_dir / (module_name + suffix)

    if not library.is_file():
        out_dir.parent.mkdir(parents=True, exist_ok=True)
        with open(out_dir.parent / (module_name + ".lock"), "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)  # another process may be compiling the same key
            if not library.is_file():
                _compile(table, generated, module_name, library, circuit)
    spec = importlib.util.spec_from_file_location(module_name, library)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _compile(table: ModelTable, generated: dict[str, str], module_name: str, library: Path, circuit: bool):
    """Stage the sources as an FMU build does (its sources/ layout), compile each translation unit
    through the shared object cache with the FMU's own flags, and let cffi compile only the glue
    and link: the binding and the FMU of a circuit run the same object code, and a library file
    compiles once for every circuit."""
    import cffi

    from fmu_build.compile import compile_objects
    from fmu_build.sources import CFLAGS, collect_model_files

    _find_compiler()
    work = Path(tempfile.mkdtemp(prefix=module_name + "-", dir=library.parent.parent))
    try:
        sources = work / "sources"
        staged = {**collect_model_files(table), **{n: _MODEL_H_DIR / n for n in ("model.h", "default_step.c")}}
        for name, path in staged.items():
            (sources / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(path, sources / name)
        for name, text in generated.items():
            (sources / name).write_text(text)
        own = [s for s in table.sources if s not in table.generated]
        c_files = [*own, "model_table.c", *(s for s in table.sources if s in table.generated), "default_step.c"]
        try:
            objects = compile_objects(sources, c_files, CFLAGS, work)
        except BuildFailure as e:
            raise CompilerNotFoundError(f"compiling the hydraulics binding failed: {e}") from e
        ffi = cffi.FFI()
        ffi.cdef(_CDEF + (_CDEF_CIRCUIT if circuit else ""))
        ffi.set_source(
            module_name,
            _GLUE + (_GLUE_CIRCUIT if circuit else ""),
            extra_objects=[str(o) for o in objects],
            include_dirs=[str(sources)],
            extra_compile_args=["-std=c99", "-O2", "-Wall", "-Werror=implicit-function-declaration"],
            libraries=["m"],
        )
        try:
            built = Path(ffi.compile(tmpdir=str(work / "build"), verbose=False))
        except Exception as e:  # distutils/setuptools wrap compiler failures differently
            raise CompilerNotFoundError(f"compiling the hydraulics binding failed: {e}") from e
        library.parent.mkdir(parents=True, exist_ok=True)
        tmp = library.with_suffix(".tmp")
        shutil.copyfile(built, tmp)
        os.replace(tmp, library)  # atomic: a half-written library is never imported
    finally:
        shutil.rmtree(work, ignore_errors=True)


class CompiledModel:
    """A circuit file or variable table compiled from the FMU's C sources; variables by
    FMI name. ``table``: a registered name ("jib-hydraulics"), a path, or a ModelTable."""

    _modules: dict[tuple[str, str], object] = {}

    def __init__(self, table: str | Path | ModelTable = JIB):
        from fmu_build.build import find_table

        self.table = table if isinstance(table, ModelTable) else find_table(table)
        self.is_circuit = _is_circuit(self.table)
        key = (str(self.table.path), self.table.guid())
        if key not in CompiledModel._modules:
            CompiledModel._modules[key] = _build(self.table, self.is_circuit)
        self._lib_module = CompiledModel._modules[key]
        self.ffi, self.lib = self._lib_module.ffi, self._lib_module.lib
        lib, ffi = self.lib, self.ffi
        self._m = ffi.new("ModelData *")
        size = lib.hc_sizeof_model()
        self._values = np.frombuffer(ffi.buffer(self._m, size), dtype=np.float64)
        self._index = {v.name: lib.hc_variable_offset(i) // _DOUBLE for i, v in enumerate(self.table.variables)}
        self.state_names = [s.name for s, _ in self.table.states]
        self.input_names = [v.name for v in self.table.variables if v.causality == "input"]
        self.output_names = [v.name for v in self.table.variables if v.causality == "output"]
        # Where each interpolable input's first time-derivative lives (table key derivative_field).
        self._derivative_index = {
            self.table.variables[lib.hc_input_derivative_vr(k)].name: lib.hc_input_derivative_offset(k) // _DOUBLE
            for k in range(lib.hc_n_input_derivatives())
        }
        self.interpolable_input_names = list(self._derivative_index)
        self._state_idx = np.array([lib.hc_state_offset(i) // _DOUBLE for i in range(lib.hc_n_states())], dtype=np.intp)
        self._input_offsets = ffi.new(
            "size_t[]", [lib.hc_variable_offset(self.table.index(n)) for n in self.input_names]
        )
        self._x = np.zeros(len(self.state_names))
        self._u = np.zeros(len(self.input_names))
        self._dx = np.zeros(len(self.state_names))
        self._px = ffi.from_buffer("double[]", self._x)
        self._pu = ffi.from_buffer("double[]", self._u)
        self._pdx = ffi.from_buffer("double[]", self._dx)
        self._msg = ffi.new("char[512]")
        self._input_idx = np.array([self._index[n] for n in self.input_names], dtype=np.intp)
        self._jacobian_cache: dict = {}
        self.reset()

    # ---- variables by name
    def reset(self) -> None:
        """All variables back to the table's start values, input derivatives to 0."""
        self.lib.model_set_start_values(self._m)

    def set(self, name: str, value: float) -> None:
        """Set a parameter or input, checked against the table's range."""
        v = self.table.variable(name)
        if v.causality not in ("parameter", "input"):
            raise TableError(f"{name} is a {v.causality}; only parameters and inputs can be set")
        v.check_value(value)
        self._values[self._index[name]] = float(value)

    def set_many(self, values: dict[str, float]) -> None:
        for name, value in values.items():
            self.set(name, value)

    def set_input_derivative(self, name: str, value: float) -> None:
        """The first time-derivative of an input over the coming do_step(s), as
        fmi2SetRealInputDerivatives with order 1: kept until set again or reset()."""
        if name not in self._derivative_index:
            self.table.index(name)  # an unknown name raises with a hint
            raise TableError(
                f"{name} takes no input derivative; interpolable inputs: "
                f"{', '.join(self.interpolable_input_names) or 'none'}"
            )
        if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)) or not np.isfinite(value):
            raise TableError(f"d({name})/dt must be a finite number, got {value!r}")
        self._values[self._derivative_index[name]] = float(value)

    def get_input_derivative(self, name: str) -> float:
        if name not in self._derivative_index:
            self.set_input_derivative(name, 0.0)  # raises the same error
        return float(self._values[self._derivative_index[name]])

    def get(self, name: str) -> float:
        if name not in self._index:
            self.table.index(name)  # raises with a hint
        return float(self._values[self._index[name]])

    def indices(self, names) -> np.ndarray:
        """Positions of variables in the value buffer, for repeated get_many(indices=...)."""
        for name in names:
            if name not in self._index:
                self.table.index(name)  # raises with a hint
        return np.array([self._index[n] for n in names], dtype=np.intp)

    def get_many(self, names=None, *, indices: np.ndarray | None = None) -> np.ndarray:
        """Values of several variables at once (e.g. the rod forces after derivatives())."""
        return self._values[self.indices(names) if indices is None else indices].copy()

    def preset(self, name: str) -> None:
        """Apply one of the table's named presets (e.g. 'oil-1.9')."""
        if name not in self.table.presets:
            raise TableError(f"unknown preset {name!r}; known: {', '.join(self.table.presets)}")
        self.set_many(self.table.presets[name]["values"])

    @property
    def state(self) -> np.ndarray:
        """Copy of the state vector, in the order of state_names."""
        return self._values[self._state_idx].copy()

    @state.setter
    def state(self, x) -> None:
        self._values[self._state_idx] = x

    # ---- model.h
    def _check(self, status: int, what: str) -> None:
        if status != 0:
            raise HydraulicsError(f"{what}: {self.ffi.string(self._msg).decode(errors='replace')}")

    def initialize(self, t: float = 0.0) -> None:
        self._check(self.lib.model_initialize(self._m, t, self._msg, 512), "initialize")

    def do_step(self, t: float, h: float, input_derivatives: dict[str, float] | None = None) -> None:
        """model_do_step from t to t + h; input_derivatives (name -> d/dt) are set first
        with set_input_derivative and, like it, stay for later steps."""
        for name, value in (input_derivatives or {}).items():
            self.set_input_derivative(name, value)
        self._check(self.lib.model_do_step(self._m, t, h, self._msg, 512), "do_step")

    def evaluate(self, t: float = 0.0) -> None:
        """model_derivatives on the stored states and inputs (outputs, der(...))."""
        self._check(self.lib.model_derivatives(self._m, t, self._msg, 512), "derivatives")

    def derivatives(
        self, state, inputs, t: float = 0.0, out: np.ndarray | None = None, held_roots: bool = False
    ) -> np.ndarray:
        """d(state)/dt for a state vector (state_names order) and inputs (input_names
        order), in one C call through preallocated buffers. Also leaves the outputs
        for that point readable by get(). An algebraic node's slot gets, as for a Model
        Exchange importer, the root's time derivative; with ``held_roots`` (a circuit
        integrated monolithically) a zero rate, its root written into the model."""
        self._x[:] = state
        self._u[:] = inputs
        f = self.lib.hc_held_derivatives if held_roots and self.is_circuit else self.lib.hc_derivatives
        status = f(self._m, t, self._px, len(self._u), self._input_offsets, self._pu, self._pdx, self._msg, 512)
        self._check(status, "derivatives")
        if out is None:
            return self._dx.copy()
        out[:] = self._dx
        return out

    # ---- the circuit runtime's helpers (circuits only)
    def _circuit(self, what: str):
        if not self.is_circuit:
            raise TableError(f"{what} needs a circuit file; {self.table.path.name} is a variable table")
        return self.lib

    def bulk_modulus(self, p) -> np.ndarray | float:
        """beta_e(p) [Pa] of the oil as currently parameterised (oil.* values), p absolute."""
        f = self._circuit("bulk_modulus").hc_oil_bulk_modulus
        if np.isscalar(p):
            return f(self._m, float(p))
        return np.array([f(self._m, float(x)) for x in np.asarray(p, dtype=float).ravel()]).reshape(np.shape(p))

    def bulk_modulus_with_hose(self, beta_e: float, hose_fraction: float) -> float:
        return self._circuit("bulk_modulus_with_hose").hc_oil_bulk_modulus_with_hose(self._m, beta_e, hose_fraction)

    def node_pressure(self, pressure: str) -> float:
        """The pressure [Pa] a node has at the stored states and inputs, by the public name
        of its pressure (e.g. "supply.p"): its state if lumped, the flow-balance root if
        singular perturbation (HydraulicsError if it has none)."""
        lib = self._circuit("node_pressure")
        index = lib.hc_node_index(pressure.encode())
        if index < 0:
            self.table.index(pressure)  # an unknown name raises with a hint
            raise TableError(f"{pressure} is not the pressure of a node")
        status = self.ffi.new("int *")
        p = lib.hc_node_pressure(self._m, index, status)
        if status[0] != 0:
            raise HydraulicsError(f"the flow balance around {pressure} has no root")
        return p

    # ---- analytic Jacobians (circuits only; circuit.h, model.h)
    def default_jacobian_names(self) -> tuple[list[str], list[str]]:
        """(unknowns, knowns) of the full Jacobian: the derivatives (state order) and the
        outputs; the states and the inputs."""
        derivs = [d.name for _, d in self.table.states]
        return derivs + self.output_names, self.state_names + self.input_names

    def _jacobian_refs(self, unknowns, knowns):
        key = (tuple(unknowns), tuple(knowns))
        refs = self._jacobian_cache.get(key)
        if refs is None:
            u = self.ffi.new("unsigned int[]", [self.table.index(n) for n in unknowns] or [0])
            k = self.ffi.new("unsigned int[]", [self.table.index(n) for n in knowns] or [0])
            for name in knowns:
                v = self.table.variable(name)
                if v.causality != "input" and name not in self.state_names:
                    raise TableError(f"{name} is a {v.causality}; a Jacobian's knowns are states and inputs")
            refs = self._jacobian_cache[key] = (u, k, len(key[0]), len(key[1]))
        return refs

    def _load_point(self, state, inputs) -> None:
        if state is not None:
            self._values[self._state_idx] = state
        if inputs is not None:
            self._values[self._input_idx] = inputs

    def jacobian(
        self,
        unknowns=None,
        knowns=None,
        *,
        state=None,
        inputs=None,
        out: np.ndarray | None = None,
        assembled: bool = False,
    ) -> np.ndarray:
        """d(unknowns)/d(knowns), dense (len(unknowns) x len(knowns)), analytic from the
        components' own laws, at the stored states and inputs (or those given, written
        into the model as derivatives() does). Default: default_jacobian_names(). One C
        call, one linearisation for all columns; with ``out`` (float64, C order) nothing
        is allocated. An algebraic node's slot: see circuit_linearization_apply. ``assembled``:
        every column block in one pass over the circuit (circuit_jacobian_assembled, the
        monolithic Rosenbrock's), else one pass per known (circuit_jacobian_matrix); the same
        Jacobian to rounding."""
        lib = self._circuit("jacobian")
        if unknowns is None or knowns is None:
            du, dk = self.default_jacobian_names()
            unknowns = du if unknowns is None else unknowns
            knowns = dk if knowns is None else knowns
        u, k, nu, nk = self._jacobian_refs(unknowns, knowns)
        if out is None:
            out = np.empty((nu, nk))
        elif out.shape != (nu, nk) or out.dtype != np.float64 or not out.flags.c_contiguous:
            raise ValueError(f"jacobian: out must be a C-ordered float64 array of shape ({nu}, {nk})")
        self._load_point(state, inputs)
        matrix = lib.circuit_jacobian_assembled if assembled else lib.circuit_jacobian_matrix
        status = matrix(self._m, u, nu, k, nk, self.ffi.from_buffer("double[]", out))
        if status != 0:
            raise HydraulicsError(f"jacobian: the circuit cannot be linearised at this state (code {status})")
        return out

    def directional_derivative(self, unknowns, knowns, seed) -> np.ndarray:
        """J seed for the given unknowns and knowns (model_directional_derivative, what
        fmi2GetDirectionalDerivative returns) at the stored states and inputs."""
        lib = self._circuit("directional_derivative")
        u, k, nu, nk = self._jacobian_refs(unknowns, knowns)
        seed = np.ascontiguousarray(seed, dtype=np.float64)
        if seed.shape != (nk,):
            raise ValueError(f"directional_derivative: seed needs {nk} values, got shape {seed.shape}")
        out = np.empty(nu)
        status = lib.model_directional_derivative(
            self._m, u, nu, k, nk, self.ffi.from_buffer("double[]", seed), self.ffi.from_buffer("double[]", out)
        )
        if status != 0:
            raise HydraulicsError(f"directional_derivative: the circuit cannot be linearised (code {status})")
        return out

    def stiffest_eigenvalue(self) -> float:
        """Upper bound of |lambda| [1/s] the RK4 sub-step must resolve (circuit.h)."""
        return self._circuit("stiffest_eigenvalue").hc_stiffest_eigenvalue(self._m)


_LIBRARY_MODEL = []


def _library_module():
    """A compiled circuit (the jib's) for the library's plain functions, made once."""
    if not _LIBRARY_MODEL:
        _LIBRARY_MODEL.append(JibHydraulics())
    return _LIBRARY_MODEL[0]


def orifice_flow(a: float, dp: float, dp_lam: float) -> tuple[float, float]:
    """(Q, dQ/d(dp)) of the C orifice law (orifice.h) for opening a and drop dp."""
    m = _library_module()
    d = m.ffi.new("double *")
    q = m.lib.orifice_flow(a, dp, dp_lam, d)
    return q, d[0]


def orifice_node_pressure(a, p, dp_lam: float, p_guess: float | None = None) -> tuple[float, int]:
    """(pressure, iterations) of a storage-free node joined by orifices a[k] to pressures p[k]."""
    m = _library_module()
    a = [float(x) for x in a]
    p = [float(x) for x in p]
    if len(a) != len(p) or not a:
        raise ValueError("orifice_node_pressure: a and p need the same, non-zero length")
    it = m.ffi.new("int *")
    guess = 0.5 * (min(p) + max(p)) if p_guess is None else p_guess
    root = m.lib.orifice_node_pressure(len(a), m.ffi.new("double[]", a), m.ffi.new("double[]", p), dp_lam, guess, it)
    return root, it[0]


class JibHydraulics(CompiledModel):
    """The jib-crane hydraulics (models/jib_hydraulics.toml)."""

    def __init__(self, table: str | Path | ModelTable = JIB):
        super().__init__(table)

    def supply_node_root(self) -> tuple[float, int]:
        """(p_s, iterations): the supply node's flow-balance root at the stored chamber
        pressures and spools (singular perturbation)."""
        p = self.node_pressure("supply.p")
        return p, int(self.get("supply.iterations"))
