/* A hand-written FMI 2.0 Co-Simulation FMU that fails on purpose, for the tests of the
 * out-of-process slaves (tests/test_fmu_isolation.py). No fmu_build code: it stands for
 * an FMU from another tool. The state is x' = u (Euler per communication step, exact for
 * a held u) and a step counter.
 *   fault = 1 segfault, 2 abort(), 3 exit(0), 4 endless loop: in fmi2DoStep from the
 *   first step that starts at or after faultTime.
 * An instance whose name starts with "hang" loops for ever inside fmi2Instantiate. */
#include <signal.h>
#include <stdlib.h>
#include <string.h>
#include "fmi2Functions.h"

enum { VR_FAULT, VR_FAULT_TIME, VR_U, VR_X, VR_STEPS };

typedef struct {
    double fault, fault_time, u, x;
    int steps;
} State;

typedef struct {
    State s;
} Instance;

static volatile int spin = 1;

static void fail_now(int fault) {
    if (fault == 1) {
        volatile int *nowhere = NULL;
        *nowhere = 1;
    } else if (fault == 2) {
        abort();
    } else if (fault == 3) {
        exit(0);
    } else if (fault == 4) {
        while (spin) { }
    }
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String location,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logging) {
    (void)type; (void)guid; (void)location; (void)cb; (void)visible; (void)logging;
    if (name && strncmp(name, "hang", 4) == 0)
        while (spin) { }
    Instance *inst = calloc(1, sizeof(Instance));
    if (inst) { inst->s.fault_time = 0.05; inst->s.u = 1.0; }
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
    (void)c; (void)tol_on; (void)tol; (void)t0; (void)stop_on; (void)stop; return fmi2OK;
}
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) {
    State *s = &((Instance *)c)->s;
    memset(s, 0, sizeof *s); s->fault_time = 0.05; s->u = 1.0;
    return fmi2OK;
}

static double *real_ptr(Instance *inst, fmi2ValueReference vr) {
    switch (vr) {
    case VR_FAULT: return &inst->s.fault;
    case VR_FAULT_TIME: return &inst->s.fault_time;
    case VR_U: return &inst->s.u;
    case VR_X: return &inst->s.x;
    default: return NULL;
    }
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    for (size_t i = 0; i < n; i++) {
        double *p = real_ptr(c, vr[i]);
        if (!p) return fmi2Error;
        v[i] = *p;
    }
    return fmi2OK;
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    for (size_t i = 0; i < n; i++) {
        double *p = real_ptr(c, vr[i]);
        if (!p || vr[i] == VR_X) return fmi2Error;
        *p = v[i];
    }
    return fmi2OK;
}
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) {
    for (size_t i = 0; i < n; i++) {
        if (vr[i] != VR_STEPS) return fmi2Error;
        v[i] = ((Instance *)c)->s.steps;
    }
    return fmi2OK;
}


fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_prior) {
    (void)no_prior;
    State *s = &((Instance *)c)->s;
    if (s->fault != 0.0 && t >= s->fault_time - 1e-9 * h)
        fail_now((int)s->fault);
    s->x += s->u * h;
    s->steps += 1;
    return fmi2OK;
}
fmi2Status fmi2CancelStep(fmi2Component c) { (void)c; return fmi2Error; }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v) {
    (void)c; (void)k; (void)v; return fmi2Discard;
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v) {
    (void)c; (void)k; (void)v; return fmi2Discard;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v) {
    (void)c; (void)k; (void)v; return fmi2Discard;
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v) {
    (void)c; (void)k; (void)v; return fmi2Discard;
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v) {
    (void)c; (void)k; (void)v; return fmi2Discard;
}

#define TEST_FMU_OWN_GET_INTEGER
#include "test_fmu_common.h" /* FMU states, the typed variables and derivatives it has not */
