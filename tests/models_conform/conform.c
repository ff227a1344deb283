/* A hand-written FMI 2.0 Co-Simulation FMU for the conformance tests (tests/test_conformance.py):
 * no fmu_build code, it stands for an FMU from another tool and does what some of them do.
 *   x' = p, x(t0) = 0: x = p (t - t0) exactly at any step;
 *   fmi2SetupExperiment resets p to its default 69 (start values set before it are lost);
 *   falseSteps counts the fmi2DoStep calls with noSetFMUStatePriorToCurrentPoint = fmi2False,
 *   and wheel advances like x only on fmi2True steps (it keeps its history for a rollback
 *   otherwise and stays where it was);
 *   at endTime the step returns fmi2Discard with fmi2Terminated = fmi2True and
 *   fmi2LastSuccessfulTime = endTime, its outputs at endTime.
 * y is the input u as last set, kOut the Integer input k, bOut the Boolean input b (feedthroughs,
 * for the connections and transformations of a package).
 * fmi2Get/SetFMUstate save and restore x, wheel and the time (not the counter). */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include "fmi2Functions.h"

enum { VR_P, VR_END, VR_X, VR_FALSE_STEPS, VR_WHEEL, VR_U, VR_Y, VR_K, VR_K_OUT, VR_B, VR_B_OUT };
#define P_DEFAULT 69.0

typedef struct {
    double x, wheel, time;
} State;

typedef struct {
    double p, end_time, t0, false_steps, u;
    fmi2Integer k;
    fmi2Boolean b;
    int terminated;
    State s;
} Instance;

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String location,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logging) {
    (void)name; (void)type; (void)guid; (void)location; (void)cb; (void)visible; (void)logging;
    Instance *inst = calloc(1, sizeof(Instance));
    if (inst) { inst->p = P_DEFAULT; inst->end_time = 1e300; }
    return inst;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) {
    (void)c; (void)on; (void)n; (void)cat; return fmi2OK;
}
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tol_on, fmi2Real tol, fmi2Real t0,
                               fmi2Boolean stop_on, fmi2Real stop) {
    (void)tol_on; (void)tol; (void)stop_on; (void)stop;
    Instance *inst = c;
    inst->p = P_DEFAULT;   /* what some exporters do: parameters back to their defaults */
    inst->t0 = t0;
    inst->s.time = t0;
    return fmi2OK;
}
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Instance *inst = c;
    inst->s.x = 0.0;
    inst->s.wheel = 0.0;
    return fmi2OK;
}
fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) {
    Instance *inst = c;
    memset(inst, 0, sizeof(*inst));
    inst->p = P_DEFAULT;
    inst->end_time = 1e300;
    return fmi2OK;
}

static double *real_at(Instance *inst, fmi2ValueReference vr) {
    switch (vr) {
    case VR_P: return &inst->p;
    case VR_END: return &inst->end_time;
    case VR_X: return &inst->s.x;
    case VR_FALSE_STEPS: return &inst->false_steps;
    case VR_WHEEL: return &inst->s.wheel;
    case VR_U: case VR_Y: return &inst->u;
    default: return NULL;
    }
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real value[]) {
    for (size_t i = 0; i < n; i++) {
        double *v = real_at(c, vr[i]);
        if (!v) return fmi2Error;
        value[i] = *v;
    }
    return fmi2OK;
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real value[]) {
    for (size_t i = 0; i < n; i++) {
        if (vr[i] != VR_P && vr[i] != VR_END && vr[i] != VR_U) return fmi2Error;
        *real_at(c, vr[i]) = value[i];
    }
    return fmi2OK;
}
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) {
    for (size_t i = 0; i < n; i++) {
        if (vr[i] != VR_K && vr[i] != VR_K_OUT) return fmi2Error;
        v[i] = ((Instance *)c)->k;
    }
    return fmi2OK;
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) {
    for (size_t i = 0; i < n; i++) {
        if (vr[i] != VR_K) return fmi2Error;
        ((Instance *)c)->k = v[i];
    }
    return fmi2OK;
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) {
    for (size_t i = 0; i < n; i++) {
        if (vr[i] != VR_B && vr[i] != VR_B_OUT) return fmi2Error;
        v[i] = ((Instance *)c)->b;
    }
    return fmi2OK;
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) {
    for (size_t i = 0; i < n; i++) {
        if (vr[i] != VR_B) return fmi2Error;
        ((Instance *)c)->b = v[i];
    }
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_set_prior) {
    Instance *inst = c;
    double end = t + h;
    int ends = inst->end_time <= end + 1e-12 * fabs(end);
    if (ends) end = inst->end_time;
    double dt = end - inst->s.time;
    inst->s.x += inst->p * dt;
    if (no_set_prior) inst->s.wheel += inst->p * dt;
    else inst->false_steps += 1.0;
    inst->s.time = end;
    if (ends) {
        inst->terminated = 1;
        return fmi2Discard;
    }
    return fmi2OK;
}
fmi2Status fmi2CancelStep(fmi2Component c) { (void)c; return fmi2Error; }

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *v) {
    (void)c; (void)s; (void)v; return fmi2Discard;
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v) {
    if (s != fmi2LastSuccessfulTime) return fmi2Discard;
    *v = ((Instance *)c)->s.time;
    return fmi2OK;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *v) {
    (void)c; (void)s; (void)v; return fmi2Discard;
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v) {
    if (s != fmi2Terminated) return fmi2Discard;
    *v = ((Instance *)c)->terminated;
    return fmi2OK;
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *v) {
    (void)c; (void)s; (void)v; return fmi2Discard;
}

#define TEST_FMU_OWN_INTEGER
#define TEST_FMU_OWN_BOOLEAN
#include "test_fmu_common.h" /* FMU states, the typed variables and derivatives it has not */
