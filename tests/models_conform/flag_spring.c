/* A hand-written FMI 2.0 Co-Simulation FMU for the conformance tests (tests/test_conformance.py)
 * that a machine can be built around: a spring-damper on a cylinder's stroke that records the
 * noSetFMUStatePriorToCurrentPoint of every fmi2DoStep it is called with.
 *   spring.F = spring.preload - spring.k (spring.x - spring.xRef) - spring.c spring.v,
 *   the rod moving with the held rate over a step (x += v h);
 *   flag.trueSteps, flag.falseSteps count the fmi2DoStep calls with fmi2True and fmi2False,
 *   every call, also a refused one and one that is rolled back later: the counters are not
 *   part of the FMU state;
 *   a step longer than step.max that starts at or after step.maxFrom is refused (fmi2Discard,
 *   not terminated, fmi2LastSuccessfulTime = its start), so that a master redoes it shorter.
 * fmi2Get/SetFMUstate save and restore x, F and the time (tests/models_common/test_fmu_common.h). */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include "fmi2Functions.h"

enum {
    VR_K, VR_C, VR_PRELOAD, VR_X_REF, VR_MAX, VR_MAX_FROM, VR_X, VR_V, VR_F, VR_TRUE_STEPS, VR_FALSE_STEPS, N_VR
};

typedef struct {
    double x, F, time;
} State;

typedef struct {
    double k, c, preload, x_ref, max_step, max_from, v, true_steps, false_steps;
    State s;
} Instance;

static void force(Instance *inst) {
    inst->s.F = inst->preload - inst->k * (inst->s.x - inst->x_ref) - inst->c * inst->v;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String location,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logging) {
    (void)name; (void)type; (void)guid; (void)location; (void)cb; (void)visible; (void)logging;
    Instance *inst = calloc(1, sizeof(Instance));
    if (inst) {
        inst->k = 2e4; inst->c = 500.0; inst->preload = 1000.0; inst->x_ref = 0.26;
        inst->max_step = 1e300; inst->s.x = 0.26;
    }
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
    ((Instance *)c)->s.time = t0;
    return fmi2OK;
}
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { force(c); return fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { (void)c; return fmi2Error; }

static double *real_at(Instance *inst, fmi2ValueReference vr) {
    double *fields[N_VR] = {&inst->k, &inst->c, &inst->preload, &inst->x_ref, &inst->max_step, &inst->max_from,
                            &inst->s.x, &inst->v, &inst->s.F, &inst->true_steps, &inst->false_steps};
    return vr < N_VR ? fields[vr] : NULL;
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
        if (vr[i] > VR_V) return fmi2Error;   /* parameters and the two inputs */
        *real_at(c, vr[i]) = value[i];
    }
    force(c);
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_set_prior) {
    Instance *inst = c;
    if (no_set_prior) inst->true_steps += 1.0;
    else inst->false_steps += 1.0;
    if (t >= inst->max_from - 1e-6 * h && h > inst->max_step * (1.0 + 1e-9)) return fmi2Discard;
    inst->s.x += inst->v * h;
    inst->s.time = t + h;
    force(inst);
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
    *v = fmi2False;
    return fmi2OK;
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *v) {
    (void)c; (void)s; (void)v; return fmi2Discard;
}

#include "test_fmu_common.h" /* FMU states, the typed variables and derivatives it has not */
