/* A hand-written FMI 3.0 Co-Simulation FMU for the conformance tests (tests/test_conformance.py):
 * no fmu_build code, it stands for an FMU from another tool, one variable of each FMI 3.0 type
 * the master imports.
 *   x' = -k x, x(t0) = x0: each fmi3DoStep multiplies x by exp(-k h), so x = x0 exp(-k (t - t0))
 *   at every communication point (the exact solution, whatever the step);
 *   i32Out = i32 + 1 (Int32), i64Out = i64 + 2^32 (Int64: beyond 32 bits), bOut = !b (Boolean),
 *   gearOut = gear (Enumeration of the declared type Gear), feedthroughs of the inputs as last set;
 *   labelLength = strlen(label) (Int32), the String parameter's echo;
 *   steps (Int32) counts the fmi3DoStep calls since initialization: n at t0 + n h.
 * fmi3Get/SetFMUState save and restore x, the time and steps; the serialized state is the same bytes.
 * The calls of what the description offers none of (Model Exchange, Scheduled Execution, clocks,
 * Binary) are tests/models_common/test_fmu3_common.h's, which refuse. */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include "fmi3Functions.h"

enum { VR_TIME, VR_K, VR_X, VR_X0, VR_I32, VR_I32_OUT, VR_I64, VR_I64_OUT, VR_B, VR_B_OUT, VR_LABEL, VR_LABEL_LENGTH,
       VR_GEAR, VR_GEAR_OUT, VR_STEPS };
#define I64_OFFSET 4294967296LL

typedef struct {
    double x, time;
    fmi3Int32 steps;
} State;

typedef struct {
    double k, x0;
    fmi3Int32 i32;
    fmi3Int64 i64, gear;
    fmi3Boolean b;
    char label[64];
    State s;
} Instance;

static void defaults(Instance *inst) {
    memset(inst, 0, sizeof(*inst));
    inst->k = 2.0;
    inst->x0 = 1.0;
    inst->gear = 1;
    strcpy(inst->label, "none");
}

const char *fmi3GetVersion(void) { return fmi3Version; }
fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean on, size_t n, const fmi3String cat[]) {
    (void)c; (void)on; (void)n; (void)cat; return fmi3OK;
}
fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String resources, fmi3Boolean visible,
                                         fmi3Boolean logging, fmi3Boolean event_mode, fmi3Boolean early_return,
                                         const fmi3ValueReference required[], size_t n_required,
                                         fmi3InstanceEnvironment env, fmi3LogMessageCallback log,
                                         fmi3IntermediateUpdateCallback update) {
    (void)name; (void)token; (void)resources; (void)visible; (void)logging; (void)required; (void)n_required;
    (void)env; (void)log; (void)update;
    if (event_mode || early_return) return NULL; /* the description offers neither */
    Instance *inst = malloc(sizeof(Instance));
    if (inst) defaults(inst);
    return inst;
}
void fmi3FreeInstance(fmi3Instance c) { free(c); }
fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean tol_on, fmi3Float64 tol, fmi3Float64 t0,
                                       fmi3Boolean stop_on, fmi3Float64 stop) {
    (void)tol_on; (void)tol; (void)stop_on; (void)stop;
    ((Instance *)c)->s.time = t0;
    return fmi3OK;
}
fmi3Status fmi3ExitInitializationMode(fmi3Instance c) {
    Instance *inst = c;
    inst->s.x = inst->x0;
    inst->s.steps = 0;
    return fmi3OK;
}
fmi3Status fmi3EnterEventMode(fmi3Instance c) { (void)c; return fmi3Error; }
fmi3Status fmi3Terminate(fmi3Instance c) { (void)c; return fmi3OK; }
fmi3Status fmi3Reset(fmi3Instance c) { defaults(c); return fmi3OK; }

/* One getter and setter per type: the variables of that type by value reference, the other
 * types' calls refuse any variable. */
#define ARGS(T) fmi3Instance c, const fmi3ValueReference vr[], size_t n, T v[], size_t nv
#define NONE_OF(T)                                                                   \
    fmi3Status fmi3Get##T(ARGS(fmi3##T)) { (void)c; (void)vr; (void)v; (void)nv; return n ? fmi3Error : fmi3OK; } \
    fmi3Status fmi3Set##T(ARGS(const fmi3##T)) { (void)c; (void)vr; (void)v; (void)nv; return n ? fmi3Error : fmi3OK; }
NONE_OF(Float32)
NONE_OF(Int8)
NONE_OF(UInt8)
NONE_OF(Int16)
NONE_OF(UInt16)
NONE_OF(UInt32)
NONE_OF(UInt64)

fmi3Status fmi3GetFloat64(ARGS(fmi3Float64)) {
    Instance *inst = c;
    if (nv != n) return fmi3Error;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == VR_TIME) v[i] = inst->s.time;
        else if (vr[i] == VR_K) v[i] = inst->k;
        else if (vr[i] == VR_X) v[i] = inst->s.x;
        else if (vr[i] == VR_X0) v[i] = inst->x0;
        else return fmi3Error;
    }
    return fmi3OK;
}
fmi3Status fmi3SetFloat64(ARGS(const fmi3Float64)) {
    Instance *inst = c;
    if (nv != n) return fmi3Error;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == VR_K) inst->k = v[i];
        else if (vr[i] == VR_X0) inst->x0 = v[i];
        else return fmi3Error;
    }
    return fmi3OK;
}
fmi3Status fmi3GetInt32(ARGS(fmi3Int32)) {
    Instance *inst = c;
    if (nv != n) return fmi3Error;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == VR_I32) v[i] = inst->i32;
        else if (vr[i] == VR_I32_OUT) v[i] = inst->i32 + 1;
        else if (vr[i] == VR_LABEL_LENGTH) v[i] = (fmi3Int32)strlen(inst->label);
        else if (vr[i] == VR_STEPS) v[i] = inst->s.steps;
        else return fmi3Error;
    }
    return fmi3OK;
}
fmi3Status fmi3SetInt32(ARGS(const fmi3Int32)) {
    if (nv != n) return fmi3Error;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] != VR_I32) return fmi3Error;
        ((Instance *)c)->i32 = v[i];
    }
    return fmi3OK;
}
/* Int64 and Enumeration variables share the fmi3Get/SetInt64 calls (as FMI 3.0 asks). */
fmi3Status fmi3GetInt64(ARGS(fmi3Int64)) {
    Instance *inst = c;
    if (nv != n) return fmi3Error;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == VR_I64) v[i] = inst->i64;
        else if (vr[i] == VR_I64_OUT) v[i] = inst->i64 + I64_OFFSET;
        else if (vr[i] == VR_GEAR || vr[i] == VR_GEAR_OUT) v[i] = inst->gear;
        else return fmi3Error;
    }
    return fmi3OK;
}
fmi3Status fmi3SetInt64(ARGS(const fmi3Int64)) {
    Instance *inst = c;
    if (nv != n) return fmi3Error;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == VR_I64) inst->i64 = v[i];
        else if (vr[i] == VR_GEAR && v[i] >= 1 && v[i] <= 4) inst->gear = v[i]; /* Gear's items */
        else return fmi3Error;
    }
    return fmi3OK;
}
fmi3Status fmi3GetBoolean(ARGS(fmi3Boolean)) {
    Instance *inst = c;
    if (nv != n) return fmi3Error;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == VR_B) v[i] = inst->b;
        else if (vr[i] == VR_B_OUT) v[i] = !inst->b;
        else return fmi3Error;
    }
    return fmi3OK;
}
fmi3Status fmi3SetBoolean(ARGS(const fmi3Boolean)) {
    if (nv != n) return fmi3Error;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] != VR_B) return fmi3Error;
        ((Instance *)c)->b = v[i];
    }
    return fmi3OK;
}
fmi3Status fmi3GetString(ARGS(fmi3String)) {
    if (nv != n) return fmi3Error;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] != VR_LABEL) return fmi3Error;
        v[i] = ((Instance *)c)->label;
    }
    return fmi3OK;
}
fmi3Status fmi3SetString(ARGS(const fmi3String)) {
    Instance *inst = c;
    if (nv != n) return fmi3Error;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] != VR_LABEL || !v[i] || strlen(v[i]) >= sizeof(inst->label)) return fmi3Error;
        strcpy(inst->label, v[i]);
    }
    return fmi3OK;
}

fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 t, fmi3Float64 h, fmi3Boolean no_set_prior,
                      fmi3Boolean *event_needed, fmi3Boolean *terminate, fmi3Boolean *early, fmi3Float64 *last) {
    Instance *inst = c;
    (void)t; (void)no_set_prior;
    inst->s.x *= exp(-inst->k * h); /* the exact solution of x' = -k x over the step */
    inst->s.time += h;
    inst->s.steps += 1;
    *event_needed = fmi3False;
    *terminate = fmi3False;
    *early = fmi3False;
    *last = inst->s.time;
    return fmi3OK;
}
fmi3Status fmi3EnterStepMode(fmi3Instance c) { (void)c; return fmi3Error; }
fmi3Status fmi3GetOutputDerivatives(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Int32 order[],
                                    fmi3Float64 v[], size_t nv) {
    (void)c; (void)vr; (void)order; (void)v; (void)nv; return n ? fmi3Error : fmi3OK;
}
fmi3Status fmi3GetDirectionalDerivative(fmi3Instance c, const fmi3ValueReference z[], size_t nz,
                                        const fmi3ValueReference u[], size_t nu, const fmi3Float64 seed[],
                                        size_t ns, fmi3Float64 dz[], size_t ndz) {
    (void)c; (void)z; (void)nz; (void)u; (void)nu; (void)seed; (void)ns; (void)dz; (void)ndz; return fmi3Error;
}
fmi3Status fmi3GetAdjointDerivative(fmi3Instance c, const fmi3ValueReference z[], size_t nz,
                                    const fmi3ValueReference u[], size_t nu, const fmi3Float64 seed[], size_t ns,
                                    fmi3Float64 du[], size_t ndu) {
    (void)c; (void)z; (void)nz; (void)u; (void)nu; (void)seed; (void)ns; (void)du; (void)ndu; return fmi3Error;
}

fmi3Status fmi3GetFMUState(fmi3Instance c, fmi3FMUState *state) {
    if (!*state) *state = malloc(sizeof(State));
    if (!*state) return fmi3Error;
    memcpy(*state, &((Instance *)c)->s, sizeof(State));
    return fmi3OK;
}
fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState state) {
    if (!state) return fmi3Error;
    memcpy(&((Instance *)c)->s, state, sizeof(State));
    return fmi3OK;
}
fmi3Status fmi3FreeFMUState(fmi3Instance c, fmi3FMUState *state) {
    (void)c; free(*state); *state = NULL; return fmi3OK;
}
fmi3Status fmi3SerializedFMUStateSize(fmi3Instance c, fmi3FMUState state, size_t *size) {
    (void)c; (void)state; *size = sizeof(State); return fmi3OK;
}
fmi3Status fmi3SerializeFMUState(fmi3Instance c, fmi3FMUState state, fmi3Byte b[], size_t size) {
    (void)c; if (size < sizeof(State)) return fmi3Error; memcpy(b, state, sizeof(State)); return fmi3OK;
}
fmi3Status fmi3DeserializeFMUState(fmi3Instance c, const fmi3Byte b[], size_t size, fmi3FMUState *state) {
    (void)c; if (size < sizeof(State)) return fmi3Error;
    if (!*state) *state = malloc(sizeof(State));
    if (!*state) return fmi3Error;
    memcpy(*state, b, sizeof(State)); return fmi3OK;
}

#include "test_fmu3_common.h" /* the calls it offers none of */
