/* A hand-written FMI 2.0 Model Exchange FMU (no Co-Simulation) for the conformance tests
 * (tests/test_conformance.py): no fmu_build code, it stands for an ME-only FMU of another tool.
 *   a ball: h' = v, v' = u - g (u an input acceleration, held by the importer);
 *   a state event: the event indicator is h; on h <= 0 with v < 0 the ball bounces,
 *   v := -e v, h := 0, and `bounces` counts it;
 *   a time event at tKick: v := v + kick (nextEventTime announced until then);
 *   a step event: with stepEvents = 1, fmi2CompletedIntegratorStep asks for event mode
 *   after every integrator step (the event changes nothing; `stepEventCount` counts them).
 * fmi2Get/SetFMUstate save and restore the whole instance but its counters of step events. */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include "fmi2Functions.h"

enum { VR_H, VR_V, VR_DER_H, VR_DER_V, VR_G, VR_E, VR_U, VR_T_KICK, VR_KICK, VR_BOUNCES, VR_H0,
       VR_STEP_EVENTS, VR_STEP_EVENT_COUNT, VR_N };

typedef struct {
    double r[VR_N];
    double time;
    int kicked;
} State;

typedef struct {
    State s;
    double step_event_count;
} Instance;

static void defaults(Instance *inst) {
    memset(inst, 0, sizeof(*inst));
    inst->s.r[VR_G] = 9.81;
    inst->s.r[VR_E] = 0.8;
    inst->s.r[VR_T_KICK] = 0.3;
    inst->s.r[VR_KICK] = 2.0;
    inst->s.r[VR_H0] = 1.0;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String location,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logging) {
    (void)name; (void)guid; (void)location; (void)cb; (void)visible; (void)logging;
    if (type != fmi2ModelExchange) return NULL;
    Instance *inst = calloc(1, sizeof(Instance));
    if (inst) defaults(inst);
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
fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Instance *inst = c;
    inst->s.r[VR_H] = inst->s.r[VR_H0];
    inst->s.r[VR_V] = 0.0;
    return fmi2OK;
}
fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { defaults(c); return fmi2OK; }

static void derivatives(Instance *inst) {
    inst->s.r[VR_DER_H] = inst->s.r[VR_V];
    inst->s.r[VR_DER_V] = inst->s.r[VR_U] - inst->s.r[VR_G];
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real value[]) {
    Instance *inst = c;
    derivatives(inst);
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == VR_STEP_EVENT_COUNT) { value[i] = inst->step_event_count; continue; }
        if (vr[i] >= VR_N) return fmi2Error;
        value[i] = inst->s.r[vr[i]];
    }
    return fmi2OK;
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real value[]) {
    Instance *inst = c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == VR_DER_H || vr[i] == VR_DER_V || vr[i] == VR_BOUNCES || vr[i] >= VR_STEP_EVENT_COUNT)
            return fmi2Error;
        inst->s.r[vr[i]] = value[i];
    }
    return fmi2OK;
}

/* ---- Model Exchange ---- */
fmi2Status fmi2EnterEventMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info) {
    Instance *inst = c;
    double *r = inst->s.r;
    if (r[VR_H] <= 0.0 && r[VR_V] < 0.0) { /* the bounce */
        r[VR_H] = 0.0;
        r[VR_V] = -r[VR_E] * r[VR_V];
        r[VR_BOUNCES] += 1.0;
    }
    if (!inst->s.kicked && inst->s.time >= r[VR_T_KICK]) { /* the time event */
        r[VR_V] += r[VR_KICK];
        inst->s.kicked = 1;
    }
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = fmi2True;
    info->nextEventTimeDefined = inst->s.kicked ? fmi2False : fmi2True;
    info->nextEventTime = r[VR_T_KICK];
    return fmi2OK;
}
fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean no_set_prior, fmi2Boolean *enter_event_mode,
                                       fmi2Boolean *terminate) {
    (void)no_set_prior;
    Instance *inst = c;
    *enter_event_mode = inst->s.r[VR_STEP_EVENTS] != 0.0 ? fmi2True : fmi2False;
    if (*enter_event_mode) inst->step_event_count += 1.0;
    *terminate = fmi2False;
    return fmi2OK;
}
fmi2Status fmi2SetTime(fmi2Component c, fmi2Real t) { ((Instance *)c)->s.time = t; return fmi2OK; }
fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    Instance *inst = c;
    if (nx != 2) return fmi2Error;
    inst->s.r[VR_H] = x[0];
    inst->s.r[VR_V] = x[1];
    return fmi2OK;
}
fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t nx) {
    Instance *inst = c;
    if (nx != 2) return fmi2Error;
    derivatives(inst);
    dx[0] = inst->s.r[VR_DER_H];
    dx[1] = inst->s.r[VR_DER_V];
    return fmi2OK;
}
fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t nz) {
    if (nz != 1) return fmi2Error;
    z[0] = ((Instance *)c)->s.r[VR_H];
    return fmi2OK;
}
fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    Instance *inst = c;
    if (nx != 2) return fmi2Error;
    x[0] = inst->s.r[VR_H];
    x[1] = inst->s.r[VR_V];
    return fmi2OK;
}
fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    (void)c;
    for (size_t i = 0; i < nx; i++) x[i] = 1.0;
    return fmi2OK;
}

#include "test_fmu_common.h" /* FMU states, the typed variables and derivatives it has not */
