/* The FMI 2.0 layer: Co-Simulation and Model Exchange for any model that
 * implements model.h. Written once; it never names a model variable.
 *
 * - Every entry point first asks the state machine (call_table below: one
 *   mask of allowed states and one of allowed interfaces per function) and
 *   logs the reason for every refusal through the logger callback.
 * - Values are read and written by value reference through model_variables[]
 *   (an offset into ModelData), with type, causality, finiteness and min/max
 *   checked before anything is written: a refused fmi2Set* changes nothing.
 * - All that an instance *is* lives in SimulationState (ModelData + time +
 *   FMI state, no pointers), so an FMU state is a struct copy and serialises
 *   as bytes behind a header (magic, format, size, GUID).
 * - No global mutable state: any number of instances per process.
 * - Input interpolation (canInterpolateInputs): fmi2SetRealInputDerivatives
 *   with order 1 stores the first time-derivative of each input the table
 *   gives a derivative_field (model_input_derivatives[]) in that ModelData
 *   field, for the model's doStep; it is part of the FMU state.
 *
 * Logging: logStatusError/logStatusWarning/logStatusFatal are on from
 * instantiation even with loggingOn = false, because a refusal without its
 * reason helps nobody; fmi2SetDebugLogging can switch any category off.
 * logEvents (mode changes) and logAll (every call) follow loggingOn.
 *
 * Errors: a refused call (wrong state, bad argument) returns fmi2Error and
 * leaves the instance as it was. A failure inside the model (model_* returned
 * non-zero, or left a NaN or inf in any value it computes) puts the instance
 * into the error state, from which only getters, fmi2SetFMUstate,
 * fmi2(De)SerializeFMUstate, fmi2Reset and fmi2FreeInstance are accepted
 * (FMI 2.0.4 section 2.1.3 and the state tables of 3.2.3 and 4.2.4).
 *
 * Discard (Co-Simulation): a model_do_step answering MODEL_STEP_ENDED or
 * MODEL_STEP_REFUSED (model.h) took no part of the step, so fmi2DoStep returns
 * fmi2Discard with fmi2LastSuccessfulTime = the step's start and
 * fmi2Terminated = whether the model ended the simulation (4.2.3), and the
 * instance enters stepFailed. There, by the table of 4.2.4: getters (the
 * values at the last successful time, no model call), fmi2Get*Status,
 * fmi2GetFMUstate (saved as the state of the last successful step: the model
 * took nothing), fmi2SetFMUstate (how a master redoes the step shorter),
 * fmi2Terminate, fmi2Reset, fmi2FreeInstance; no fmi2Set*, no fmi2DoStep.
 *
 * No value leaves with fmi2OK unless it is finite: the model's results are
 * checked after every model call, getters refuse NaN/inf left by a failure,
 * and a restored or deserialized FMU state is checked like start values (one
 * legal FMI state, finite times, parameters and inputs within their ranges,
 * everything finite) before it is accepted. */
#include <float.h>
#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "model.h"

/* ---- FMI states (FMI 2.0.4 figures 7 and 10) ------------------------------ */
enum {
    ST_INSTANTIATED = 1u << 0,
    ST_INITIALIZATION = 1u << 1,
    ST_STEP_COMPLETE = 1u << 2,      /* CS */
    ST_STEP_FAILED = 1u << 3,        /* CS: after fmi2DoStep returned fmi2Discard */
    ST_EVENT = 1u << 4,              /* ME */
    ST_CONTINUOUS_TIME = 1u << 5,    /* ME */
    ST_TERMINATED = 1u << 6,
    ST_ERROR = 1u << 7
};
#define N_STATES_FMI 8
static const char *const state_names[N_STATES_FMI] = {
    "instantiated", "initializationMode", "stepComplete", "stepFailed",
    "eventMode", "continuousTimeMode", "terminated", "error"};

#define ST_ANY_LIVE (ST_INSTANTIATED | ST_INITIALIZATION | ST_STEP_COMPLETE | ST_STEP_FAILED | \
                     ST_EVENT | ST_CONTINUOUS_TIME | ST_TERMINATED | ST_ERROR)
#define ST_READABLE (ST_INITIALIZATION | ST_STEP_COMPLETE | ST_STEP_FAILED | ST_EVENT | \
                     ST_CONTINUOUS_TIME | ST_TERMINATED | ST_ERROR)

enum { IF_CS = 1u << 0, IF_ME = 1u << 1, IF_BOTH = IF_CS | IF_ME };

typedef enum {
    CALL_SET_DEBUG_LOGGING, CALL_SETUP_EXPERIMENT, CALL_ENTER_INIT, CALL_EXIT_INIT,
    CALL_TERMINATE, CALL_RESET, CALL_GET, CALL_SET, CALL_GET_FMU_STATE, CALL_SET_FMU_STATE,
    CALL_FREE_FMU_STATE, CALL_SERIALIZE, CALL_DIRECTIONAL_DERIVATIVE,
    CALL_ENTER_EVENT_MODE, CALL_NEW_DISCRETE_STATES, CALL_ENTER_CONTINUOUS_TIME,
    CALL_COMPLETED_INTEGRATOR_STEP, CALL_SET_TIME, CALL_SET_CONTINUOUS_STATES,
    CALL_GET_DERIVATIVES, CALL_GET_EVENT_INDICATORS, CALL_GET_CONTINUOUS_STATES,
    CALL_GET_NOMINALS, CALL_SET_INPUT_DERIVATIVES, CALL_GET_OUTPUT_DERIVATIVES,
    CALL_DO_STEP, CALL_CANCEL_STEP, CALL_GET_STATUS, N_CALLS
} FmiCall;

/* Where each function may be called (FMI 2.0.4 tables in 3.2.3 and 4.2.4). */
static const struct { const char *name; unsigned states; unsigned interfaces; } call_table[N_CALLS] = {
    [CALL_SET_DEBUG_LOGGING] = {"fmi2SetDebugLogging", ST_ANY_LIVE, IF_BOTH},
    [CALL_SETUP_EXPERIMENT] = {"fmi2SetupExperiment", ST_INSTANTIATED, IF_BOTH},
    [CALL_ENTER_INIT] = {"fmi2EnterInitializationMode", ST_INSTANTIATED, IF_BOTH},
    [CALL_EXIT_INIT] = {"fmi2ExitInitializationMode", ST_INITIALIZATION, IF_BOTH},
    [CALL_TERMINATE] = {"fmi2Terminate", ST_STEP_COMPLETE | ST_STEP_FAILED | ST_EVENT | ST_CONTINUOUS_TIME, IF_BOTH},
    [CALL_RESET] = {"fmi2Reset", ST_ANY_LIVE, IF_BOTH},
    [CALL_GET] = {"fmi2Get*", ST_READABLE, IF_BOTH},
    [CALL_SET] = {"fmi2Set*", ST_INSTANTIATED | ST_INITIALIZATION | ST_STEP_COMPLETE | ST_EVENT | ST_CONTINUOUS_TIME, IF_BOTH},
    [CALL_GET_FMU_STATE] = {"fmi2GetFMUstate", ST_ANY_LIVE, IF_BOTH},
    [CALL_SET_FMU_STATE] = {"fmi2SetFMUstate", ST_ANY_LIVE, IF_BOTH},
    [CALL_FREE_FMU_STATE] = {"fmi2FreeFMUstate", ST_ANY_LIVE, IF_BOTH},
    [CALL_SERIALIZE] = {"fmi2(De)SerializeFMUstate", ST_ANY_LIVE, IF_BOTH},
    [CALL_DIRECTIONAL_DERIVATIVE] = {"fmi2GetDirectionalDerivative", ST_READABLE, IF_BOTH},
    [CALL_ENTER_EVENT_MODE] = {"fmi2EnterEventMode", ST_EVENT | ST_CONTINUOUS_TIME, IF_ME},
    [CALL_NEW_DISCRETE_STATES] = {"fmi2NewDiscreteStates", ST_EVENT, IF_ME},
    [CALL_ENTER_CONTINUOUS_TIME] = {"fmi2EnterContinuousTimeMode", ST_EVENT, IF_ME},
    [CALL_COMPLETED_INTEGRATOR_STEP] = {"fmi2CompletedIntegratorStep", ST_CONTINUOUS_TIME, IF_ME},
    [CALL_SET_TIME] = {"fmi2SetTime", ST_EVENT | ST_CONTINUOUS_TIME, IF_ME},
    [CALL_SET_CONTINUOUS_STATES] = {"fmi2SetContinuousStates", ST_CONTINUOUS_TIME, IF_ME},
    [CALL_GET_DERIVATIVES] = {"fmi2GetDerivatives", ST_INITIALIZATION | ST_EVENT | ST_CONTINUOUS_TIME | ST_TERMINATED | ST_ERROR, IF_ME},
    [CALL_GET_EVENT_INDICATORS] = {"fmi2GetEventIndicators", ST_INITIALIZATION | ST_EVENT | ST_CONTINUOUS_TIME | ST_TERMINATED | ST_ERROR, IF_ME},
    [CALL_GET_CONTINUOUS_STATES] = {"fmi2GetContinuousStates", ST_INITIALIZATION | ST_EVENT | ST_CONTINUOUS_TIME | ST_TERMINATED | ST_ERROR, IF_ME},
    [CALL_GET_NOMINALS] = {"fmi2GetNominalsOfContinuousStates", ST_INSTANTIATED | ST_EVENT | ST_CONTINUOUS_TIME | ST_TERMINATED | ST_ERROR, IF_ME},
    [CALL_SET_INPUT_DERIVATIVES] = {"fmi2SetRealInputDerivatives", ST_INSTANTIATED | ST_INITIALIZATION | ST_STEP_COMPLETE, IF_CS},
    [CALL_GET_OUTPUT_DERIVATIVES] = {"fmi2GetRealOutputDerivatives", ST_STEP_COMPLETE | ST_STEP_FAILED | ST_TERMINATED | ST_ERROR, IF_CS},
    [CALL_DO_STEP] = {"fmi2DoStep", ST_STEP_COMPLETE, IF_CS},
    [CALL_CANCEL_STEP] = {"fmi2CancelStep", 0u, IF_CS},
    [CALL_GET_STATUS] = {"fmi2Get*Status", ST_STEP_COMPLETE | ST_STEP_FAILED | ST_TERMINATED, IF_CS},
};

/* ---- Log categories, declared in modelDescription.xml -------------------- */
typedef enum { LOG_EVENTS, LOG_WARNING, LOG_ERROR, LOG_FATAL, LOG_ALL, N_LOG_CATEGORIES } LogCategory;
static const char *const log_category_names[N_LOG_CATEGORIES] = {
    "logEvents", "logStatusWarning", "logStatusError", "logStatusFatal", "logAll"};

/* ---- The instance ------------------------------------------------------- */

/* Everything that is the simulation: copied by fmi2GetFMUstate, serialised
 * as bytes. Plain values only. */
typedef struct {
    ModelData model;
    double time;
    double start_time;
    double stop_time;
    double step_origin;          /* time = step_origin + steps_since_origin * step_size */
    double step_size;
    unsigned long long steps_since_origin;
    int stop_time_defined;
    unsigned int fmi_state;      /* one ST_* bit */
    int values_stale;            /* inputs, parameters, states or time changed since outputs were computed */
} SimulationState;

typedef struct {
    SimulationState sim;
    fmi2Type interface_type;
    char *instance_name;
    fmi2CallbackFunctions callbacks;
    int logging_on_at_instantiate;
    int log_enabled[N_LOG_CATEGORIES];
    int independent_vr;          /* value reference of the time variable, or -1 */
    int end_requested;           /* the model ended the simulation (fmi2Terminated); not part of an
                                    FMU state: a state is saved as of its last successful step */
} Instance;

#define SERIAL_MAGIC "HCFMU2S"   /* 7 chars + NUL */
#define SERIAL_FORMAT 1u
typedef struct {
    char magic[8];
    unsigned int format;
    unsigned int state_size;     /* sizeof(SimulationState) */
    char guid[64];
    unsigned long long checksum; /* FNV-1a of the state bytes: a damaged blob is refused */
} SerialHeader;

static unsigned long long fnv1a(const void *data, size_t size) {
    const unsigned char *bytes = (const unsigned char *)data;
    unsigned long long hash = 14695981039346656037ULL;
    for (size_t i = 0; i < size; i++) {
        hash ^= bytes[i];
        hash *= 1099511628211ULL;
    }
    return hash;
}

/* FMI states a saved state may carry, so the only ones a state restored from
 * elsewhere may have (one saved in stepFailed carries stepComplete: fmi2GetFMUstate). */
#define ST_CS_STATES (ST_INSTANTIATED | ST_INITIALIZATION | ST_STEP_COMPLETE | ST_TERMINATED | ST_ERROR)
#define ST_ME_STATES (ST_INSTANTIATED | ST_INITIALIZATION | ST_EVENT | ST_CONTINUOUS_TIME | ST_TERMINATED | ST_ERROR)

/* ---- Logging -------------------------------------------------------------- */

static void log_message(const Instance *inst, fmi2Status status, LogCategory category,
                        const char *format, ...) {
    char text[1024], escaped[2048];
    va_list args;
    size_t i, j;
    if (!inst || !inst->callbacks.logger || !inst->log_enabled[category]) return;
    va_start(args, format);
    vsnprintf(text, sizeof text, format, args);
    va_end(args);
    /* The logger's message is itself a printf format (FMI 2.0.4 2.1.5). */
    for (i = 0, j = 0; text[i] && j + 2 < sizeof escaped; i++) {
        if (text[i] == '%') escaped[j++] = '%';
        escaped[j++] = text[i];
    }
    escaped[j] = '\0';
    inst->callbacks.logger(inst->callbacks.componentEnvironment, inst->instance_name, status,
                           log_category_names[category], escaped);
}

#define LOG_ERROR_MSG(inst, ...) log_message((inst), fmi2Error, LOG_ERROR, __VA_ARGS__)
#define LOG_FATAL_MSG(inst, ...) log_message((inst), fmi2Fatal, LOG_FATAL, __VA_ARGS__)

static const char *state_name(unsigned int state) {
    for (int k = 0; k < N_STATES_FMI; k++)
        if (state == (1u << k)) return state_names[k];
    return "?";
}

/* The state machine: may `call` be made on `inst` now? Logs why not. */
static int call_allowed(Instance *inst, FmiCall call) {
    char allowed[256] = "";
    if (!inst) return 0;
    if (inst->log_enabled[LOG_ALL])
        log_message(inst, fmi2OK, LOG_ALL, "%s in state %s", call_table[call].name, state_name(inst->sim.fmi_state));
    if (!(call_table[call].interfaces & (inst->interface_type == fmi2CoSimulation ? IF_CS : IF_ME))) {
        LOG_ERROR_MSG(inst, "%s is a %s function; this instance was instantiated for %s", call_table[call].name,
                      inst->interface_type == fmi2CoSimulation ? "Model Exchange" : "Co-Simulation",
                      inst->interface_type == fmi2CoSimulation ? "Co-Simulation" : "Model Exchange");
        return 0;
    }
    if (call_table[call].states & inst->sim.fmi_state) return 1;
    for (int k = 0; k < N_STATES_FMI; k++) {
        if (call_table[call].states & (1u << k)) {
            if (allowed[0]) strncat(allowed, ", ", sizeof allowed - strlen(allowed) - 1);
            strncat(allowed, state_names[k], sizeof allowed - strlen(allowed) - 1);
        }
    }
    LOG_ERROR_MSG(inst, "%s is not allowed in state %s (allowed in: %s)", call_table[call].name,
                  state_name(inst->sim.fmi_state), allowed[0] ? allowed : "no state: not supported");
    return 0;
}

static int null_argument(Instance *inst, const char *function, const char *argument, const void *p) {
    if (p) return 0;
    LOG_ERROR_MSG(inst, "%s: argument %s is NULL", function, argument);
    return 1;
}

/* ---- Model calls ---------------------------------------------------------- */

static void sync_time_variable(Instance *inst) {
    if (inst->independent_vr >= 0)
        *model_value_ptr(&inst->sim.model, (unsigned int)inst->independent_vr) = inst->sim.time;
}

/* A model function failed: log its reason and enter the error state. */
static fmi2Status model_failed(Instance *inst, const char *function, const char *msg) {
    LOG_ERROR_MSG(inst, "%s at t = %.17g: %s", function, inst->sim.time, msg[0] ? msg : "model reported failure");
    inst->sim.fmi_state = ST_ERROR;
    return fmi2Error;
}

/* ---- No non-finite value leaves the FMU with fmi2OK ------------------------
 * Every value the model computes is checked after each model call that
 * produces values (update_values, fmi2ExitInitializationMode, fmi2DoStep):
 * every variable of model_variables[], every state and derivative, every
 * input-derivative field. A NaN or inf there is a model failure. */

static double field_value(const ModelData *m, size_t offset) {
    return *(const double *)((const char *)m + offset);
}

/* The first non-finite value of m: writes its name and value, returns 1; 0 if all are finite. */
static int find_non_finite(const ModelData *m, char *name, size_t size, double *value) {
    for (unsigned int vr = 0; vr < MODEL_N_VARIABLES; vr++) {
        double x = field_value(m, model_variables[vr].offset);
        if (!isfinite(x)) {
            snprintf(name, size, "%s", model_variables[vr].name);
            *value = x;
            return 1;
        }
    }
#if MODEL_N_STATES > 0
    for (int i = 0; i < MODEL_N_STATES; i++) {
        double x = field_value(m, model_state_offsets[i]), dx = field_value(m, model_derivative_offsets[i]);
        if (!isfinite(x) || !isfinite(dx)) {
            snprintf(name, size, "%s %d", isfinite(x) ? "the derivative of continuous state" : "continuous state", i);
            *value = isfinite(x) ? dx : x;
            return 1;
        }
    }
#endif
#if MODEL_N_INPUT_DERIVATIVES > 0
    for (int k = 0; k < MODEL_N_INPUT_DERIVATIVES; k++) {
        double x = field_value(m, model_input_derivatives[k].offset);
        if (!isfinite(x)) {
            snprintf(name, size, "d(%s)/dt", model_variables[model_input_derivatives[k].vr].name);
            *value = x;
            return 1;
        }
    }
#endif
    return 0;
}

/* After a model call that succeeded: a non-finite value is a model failure. */
static fmi2Status check_computed_values(Instance *inst, const char *function) {
    char name[256], msg[512];
    double value;
    if (!find_non_finite(&inst->sim.model, name, sizeof name, &value)) return fmi2OK;
    snprintf(msg, sizeof msg, "the model computed %s = %g, not a finite number", name, value);
    return model_failed(inst, function, msg);
}

/* A getter about to hand out value x of `what`: never a non-finite number
 * with fmi2OK (in the error state the model's last values may be NaN or inf). */
static int deliverable(Instance *inst, const char *function, const char *what, double x) {
    if (isfinite(x)) return 1;
    LOG_ERROR_MSG(inst, "%s: %s is %g, not a finite number (instance in state %s)", function, what, x,
                  state_name(inst->sim.fmi_state));
    if (!(inst->sim.fmi_state & ST_ERROR)) inst->sim.fmi_state = ST_ERROR; /* cannot happen: values are checked */
    return 0;
}

/* Bring outputs (and ME derivatives) up to date with inputs, parameters, states and time. */
static fmi2Status update_values(Instance *inst, const char *function) {
    char msg[512] = "";
    int rc;
    /* stepFailed: the values stay those of the last successful time (FMI 2.0.4 4.2.4, note 8) */
    if (!inst->sim.values_stale ||
        (inst->sim.fmi_state & (ST_INSTANTIATED | ST_STEP_FAILED | ST_TERMINATED | ST_ERROR)))
        return fmi2OK;
    sync_time_variable(inst);
    /* In initialization mode the states follow from the parameters; then
     * derivatives and outputs follow from states and inputs. */
    rc = inst->sim.fmi_state == ST_INITIALIZATION ? model_initialize(&inst->sim.model, inst->sim.time, msg, sizeof msg) : 0;
    if (!rc) rc = model_derivatives(&inst->sim.model, inst->sim.time, msg, sizeof msg);
    if (rc) return model_failed(inst, function, msg);
    if (check_computed_values(inst, function) != fmi2OK) return fmi2Error;
    inst->sim.values_stale = 0;
    return fmi2OK;
}

/* ---- Instance life cycle ---------------------------------------------------- */

static void set_fresh_state(Instance *inst) {
    memset(&inst->sim, 0, sizeof inst->sim);
    inst->end_requested = 0;
    model_set_start_values(&inst->sim.model);
    inst->sim.fmi_state = ST_INSTANTIATED;
    inst->sim.values_stale = 1;
    for (int k = 0; k < N_LOG_CATEGORIES; k++)
        inst->log_enabled[k] = (k == LOG_WARNING || k == LOG_ERROR || k == LOG_FATAL) ? 1 : inst->logging_on_at_instantiate;
    sync_time_variable(inst);
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    Instance probe; /* for logging before an instance exists */
    Instance *inst;
    (void)fmuResourceLocation; /* the models need no resources */
    (void)visible;
    if (!functions || !functions->allocateMemory || !functions->freeMemory) return NULL;
    memset(&probe, 0, sizeof probe);
    probe.callbacks = *functions;
    probe.instance_name = (char *)(instanceName ? instanceName : "?");
    probe.log_enabled[LOG_ERROR] = 1;
    if (!instanceName || !instanceName[0]) {
        LOG_ERROR_MSG(&probe, "fmi2Instantiate: instanceName must be a non-empty string");
        return NULL;
    }
    if (fmuType != fmi2CoSimulation && fmuType != fmi2ModelExchange) {
        LOG_ERROR_MSG(&probe, "fmi2Instantiate: fmuType %d is neither fmi2ModelExchange (0) nor fmi2CoSimulation (1)", (int)fmuType);
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, MODEL_GUID) != 0) {
        LOG_ERROR_MSG(&probe, "fmi2Instantiate: GUID %s does not match this binary's %s (modelDescription.xml from another build?)",
                      fmuGUID ? fmuGUID : "(null)", MODEL_GUID);
        return NULL;
    }
    inst = (Instance *)functions->allocateMemory(1, sizeof *inst);
    if (!inst) {
        probe.log_enabled[LOG_FATAL] = 1;
        LOG_FATAL_MSG(&probe, "fmi2Instantiate: out of memory (allocateMemory returned NULL)");
        return NULL;
    }
    memset(inst, 0, sizeof *inst);
    inst->instance_name = (char *)functions->allocateMemory(strlen(instanceName) + 1, 1);
    if (!inst->instance_name) {
        functions->freeMemory(inst);
        probe.log_enabled[LOG_FATAL] = 1;
        LOG_FATAL_MSG(&probe, "fmi2Instantiate: out of memory (allocateMemory returned NULL)");
        return NULL;
    }
    strcpy(inst->instance_name, instanceName);
    inst->callbacks = *functions;
    inst->interface_type = fmuType;
    inst->logging_on_at_instantiate = loggingOn ? 1 : 0;
    inst->independent_vr = -1;
    for (unsigned int vr = 0; vr < MODEL_N_VARIABLES; vr++)
        if (model_variables[vr].causality == MODEL_INDEPENDENT) inst->independent_vr = (int)vr;
    set_fresh_state(inst);
    log_message(inst, fmi2OK, LOG_EVENTS, "instantiated for %s, GUID %s",
                fmuType == fmi2CoSimulation ? "Co-Simulation" : "Model Exchange", MODEL_GUID);
    return inst;
}

void fmi2FreeInstance(fmi2Component c) {
    Instance *inst = (Instance *)c;
    if (!inst) return;
    inst->callbacks.freeMemory(inst->instance_name);
    inst->callbacks.freeMemory(inst);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    Instance *inst = (Instance *)c;
    int chosen[N_LOG_CATEGORIES] = {0};
    if (!call_allowed(inst, CALL_SET_DEBUG_LOGGING)) return fmi2Error;
    if (nCategories > 0 && null_argument(inst, "fmi2SetDebugLogging", "categories", categories)) return fmi2Error;
    for (size_t i = 0; i < nCategories; i++) {
        int found = -1;
        for (int k = 0; k < N_LOG_CATEGORIES; k++)
            if (categories[i] && strcmp(categories[i], log_category_names[k]) == 0) found = k;
        if (found < 0) {
            LOG_ERROR_MSG(inst, "fmi2SetDebugLogging: unknown log category '%s' (known: logEvents, logStatusWarning, "
                          "logStatusError, logStatusFatal, logAll); nothing changed", categories[i] ? categories[i] : "(null)");
            return fmi2Error;
        }
        chosen[found] = 1;
    }
    for (int k = 0; k < N_LOG_CATEGORIES; k++)
        if (nCategories == 0 || chosen[k]) inst->log_enabled[k] = loggingOn ? 1 : 0;
    return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    Instance *inst = (Instance *)c;
    (void)toleranceDefined; /* the models integrate with fixed steps */
    (void)tolerance;
    if (!call_allowed(inst, CALL_SETUP_EXPERIMENT)) return fmi2Error;
    if (!isfinite(startTime)) {
        LOG_ERROR_MSG(inst, "fmi2SetupExperiment: startTime %g is not finite", startTime);
        return fmi2Error;
    }
    if (stopTimeDefined && !(stopTime >= startTime && isfinite(stopTime))) {
        LOG_ERROR_MSG(inst, "fmi2SetupExperiment: stopTime %.17g must be finite and >= startTime %.17g", stopTime, startTime);
        return fmi2Error;
    }
    inst->sim.start_time = inst->sim.time = inst->sim.step_origin = startTime;
    inst->sim.steps_since_origin = 0;
    inst->sim.step_size = 0.0;
    inst->sim.stop_time_defined = stopTimeDefined ? 1 : 0;
    inst->sim.stop_time = stopTimeDefined ? stopTime : 0.0;
    sync_time_variable(inst);
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    Instance *inst = (Instance *)c;
    if (!call_allowed(inst, CALL_ENTER_INIT)) return fmi2Error;
    inst->sim.fmi_state = ST_INITIALIZATION;
    inst->sim.values_stale = 1;
    log_message(inst, fmi2OK, LOG_EVENTS, "initialization mode at t = %.17g", inst->sim.time);
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Instance *inst = (Instance *)c;
    char msg[512] = "";
    if (!call_allowed(inst, CALL_EXIT_INIT)) return fmi2Error;
    sync_time_variable(inst);
    if (model_initialize(&inst->sim.model, inst->sim.time, msg, sizeof msg) ||
        model_derivatives(&inst->sim.model, inst->sim.time, msg, sizeof msg))
        return model_failed(inst, "fmi2ExitInitializationMode", msg);
    if (check_computed_values(inst, "fmi2ExitInitializationMode") != fmi2OK) return fmi2Error;
    inst->sim.values_stale = 0;
    inst->sim.fmi_state = inst->interface_type == fmi2CoSimulation ? ST_STEP_COMPLETE : ST_EVENT;
    log_message(inst, fmi2OK, LOG_EVENTS, "initialized at t = %.17g", inst->sim.time);
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    Instance *inst = (Instance *)c;
    if (!call_allowed(inst, CALL_TERMINATE)) return fmi2Error;
    inst->sim.fmi_state = ST_TERMINATED;
    log_message(inst, fmi2OK, LOG_EVENTS, "terminated at t = %.17g", inst->sim.time);
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    Instance *inst = (Instance *)c;
    if (!call_allowed(inst, CALL_RESET)) return fmi2Error;
    set_fresh_state(inst); /* as after fmi2Instantiate (FMI 2.0.4 2.1.6) */
    log_message(inst, fmi2OK, LOG_EVENTS, "reset to the instantiated state with start values");
    return fmi2OK;
}

/* ---- Getting and setting values by value reference -------------------------- */

static const char *type_name(ModelVarType t) {
    return t == MODEL_REAL ? "Real" : t == MODEL_INTEGER ? "Integer" : "Boolean";
}

static int check_reference(Instance *inst, const char *function, fmi2ValueReference vr, ModelVarType type) {
    if (vr >= MODEL_N_VARIABLES) {
        LOG_ERROR_MSG(inst, "%s: value reference %u does not exist (0 ... %u)", function, vr, MODEL_N_VARIABLES - 1);
        return 0;
    }
    if (model_variables[vr].type != type) {
        LOG_ERROR_MSG(inst, "%s: %s (value reference %u) is a %s variable, not %s", function,
                      model_variables[vr].name, vr, type_name(model_variables[vr].type), type_name(type));
        return 0;
    }
    return 1;
}

/* May variable vr take `value` now? FMI 2.0.4 2.2.7: parameters with
 * variability fixed only before initialization ends, tunable ones also
 * between steps/in event mode; inputs whenever fmi2Set* is allowed; nothing else. */
static int check_settable(Instance *inst, const char *function, fmi2ValueReference vr, double value) {
    const ModelVariable *v = &model_variables[vr];
    unsigned int state = inst->sim.fmi_state;
    if (v->causality == MODEL_PARAMETER) {
        unsigned int allowed = ST_INSTANTIATED | ST_INITIALIZATION;
        if (v->variability == MODEL_TUNABLE) allowed |= ST_STEP_COMPLETE | ST_EVENT;
        if (!(state & allowed)) {
            LOG_ERROR_MSG(inst, "%s: %s is a %s parameter and cannot be set in state %s", function, v->name,
                          v->variability == MODEL_TUNABLE ? "tunable" : "fixed", state_name(state));
            return 0;
        }
    } else if (v->causality == MODEL_INPUT) {
        if (v->variability != MODEL_CONTINUOUS && state == ST_CONTINUOUS_TIME) {
            LOG_ERROR_MSG(inst, "%s: %s is a discrete input and can only change in event mode", function, v->name);
            return 0;
        }
    } else {
        LOG_ERROR_MSG(inst, "%s: %s is not a parameter or an input and cannot be set", function, v->name);
        return 0;
    }
    if (!isfinite(value)) {
        LOG_ERROR_MSG(inst, "%s: %s = %g refused: not a finite number (allowed: %g ... %g)", function, v->name,
                      value, v->min, v->max);
        return 0;
    }
    if (value < v->min || value > v->max) {
        LOG_ERROR_MSG(inst, "%s: %s = %.17g refused: out of range (allowed: %g ... %g)", function, v->name,
                      value, v->min, v->max);
        return 0;
    }
    return 1;
}

/* Validate every element before writing any, so a refused call changes nothing. */
static fmi2Status set_values(Instance *inst, const char *function, const fmi2ValueReference vr[], size_t nvr,
                             ModelVarType type, const double *values) {
    for (size_t i = 0; i < nvr; i++)
        if (!check_reference(inst, function, vr[i], type) || !check_settable(inst, function, vr[i], values[i]))
            return fmi2Error;
    for (size_t i = 0; i < nvr; i++) *model_value_ptr(&inst->sim.model, vr[i]) = values[i];
    if (nvr > 0) inst->sim.values_stale = 1;
    return fmi2OK;
}

#define SET_CHUNK 64

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    Instance *inst = (Instance *)c;
    if (!call_allowed(inst, CALL_SET)) return fmi2Error;
    if (nvr > 0 && (null_argument(inst, "fmi2SetReal", "vr", vr) || null_argument(inst, "fmi2SetReal", "value", value)))
        return fmi2Error;
    return set_values(inst, "fmi2SetReal", vr, nvr, MODEL_REAL, value);
}

/* Integer and Boolean values are stored as doubles (model.h); convert in
 * chunks on the stack so no allocation is needed, after checking all. */
static fmi2Status set_converted(Instance *inst, const char *function, const fmi2ValueReference vr[], size_t nvr,
                                ModelVarType type, const int *ints) {
    double converted[SET_CHUNK];
    for (size_t i = 0; i < nvr; i++) {
        double x = type == MODEL_BOOLEAN ? (ints[i] ? 1.0 : 0.0) : (double)ints[i];
        if (!check_reference(inst, function, vr[i], type) || !check_settable(inst, function, vr[i], x))
            return fmi2Error;
    }
    for (size_t start = 0; start < nvr; start += SET_CHUNK) {
        size_t n = nvr - start < SET_CHUNK ? nvr - start : SET_CHUNK;
        for (size_t i = 0; i < n; i++)
            converted[i] = type == MODEL_BOOLEAN ? (ints[start + i] ? 1.0 : 0.0) : (double)ints[start + i];
        for (size_t i = 0; i < n; i++) *model_value_ptr(&inst->sim.model, vr[start + i]) = converted[i];
    }
    if (nvr > 0) inst->sim.values_stale = 1;
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    Instance *inst = (Instance *)c;
    if (!call_allowed(inst, CALL_SET)) return fmi2Error;
    if (nvr > 0 && (null_argument(inst, "fmi2SetInteger", "vr", vr) || null_argument(inst, "fmi2SetInteger", "value", value)))
        return fmi2Error;
    return set_converted(inst, "fmi2SetInteger", vr, nvr, MODEL_INTEGER, value);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    Instance *inst = (Instance *)c;
    if (!call_allowed(inst, CALL_SET)) return fmi2Error;
    if (nvr > 0 && (null_argument(inst, "fmi2SetBoolean", "vr", vr) || null_argument(inst, "fmi2SetBoolean", "value", value)))
        return fmi2Error;
    return set_converted(inst, "fmi2SetBoolean", vr, nvr, MODEL_BOOLEAN, value);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    Instance *inst = (Instance *)c;
    (void)vr;
    (void)value;
    if (!call_allowed(inst, CALL_SET)) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    LOG_ERROR_MSG(inst, "fmi2SetString: this model has no String variables");
    return fmi2Error;
}

static fmi2Status prepare_get(Instance *inst, const char *function, const fmi2ValueReference vr[], size_t nvr,
                              const void *value, ModelVarType type) {
    if (!call_allowed(inst, CALL_GET)) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    if (null_argument(inst, function, "vr", vr) || null_argument(inst, function, "value", value)) return fmi2Error;
    for (size_t i = 0; i < nvr; i++)
        if (!check_reference(inst, function, vr[i], type)) return fmi2Error;
    return update_values(inst, function);
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    Instance *inst = (Instance *)c;
    fmi2Status status = prepare_get(inst, "fmi2GetReal", vr, nvr, value, MODEL_REAL);
    if (status != fmi2OK) return status;
    for (size_t i = 0; i < nvr; i++) value[i] = *model_value_ptr(&inst->sim.model, vr[i]);
    for (size_t i = 0; i < nvr; i++)
        if (!deliverable(inst, "fmi2GetReal", model_variables[vr[i]].name, value[i])) return fmi2Error;
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    Instance *inst = (Instance *)c;
    fmi2Status status = prepare_get(inst, "fmi2GetInteger", vr, nvr, value, MODEL_INTEGER);
    if (status != fmi2OK) return status;
    for (size_t i = 0; i < nvr; i++) {
        double x = *model_value_ptr(&inst->sim.model, vr[i]);
        if (!deliverable(inst, "fmi2GetInteger", model_variables[vr[i]].name, x)) return fmi2Error;
        if (!(x >= (double)INT_MIN && x <= (double)INT_MAX)) {
            LOG_ERROR_MSG(inst, "fmi2GetInteger: %s = %g is outside the range of fmi2Integer", model_variables[vr[i]].name, x);
            return fmi2Error;
        }
        value[i] = (fmi2Integer)x;
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    Instance *inst = (Instance *)c;
    fmi2Status status = prepare_get(inst, "fmi2GetBoolean", vr, nvr, value, MODEL_BOOLEAN);
    if (status != fmi2OK) return status;
    for (size_t i = 0; i < nvr; i++) {
        double x = *model_value_ptr(&inst->sim.model, vr[i]);
        if (!deliverable(inst, "fmi2GetBoolean", model_variables[vr[i]].name, x)) return fmi2Error;
        value[i] = x != 0.0 ? fmi2True : fmi2False;
    }
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    Instance *inst = (Instance *)c;
    (void)vr;
    (void)value;
    if (!call_allowed(inst, CALL_GET)) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    LOG_ERROR_MSG(inst, "fmi2GetString: this model has no String variables");
    return fmi2Error;
}

/* ---- FMU state: a copy of SimulationState ---------------------------------- */

/* A state handed in by the importer (fmi2SetFMUstate) or read from bytes
 * (fmi2DeSerializeFMUstate) is checked as start values are before it becomes
 * the instance: one FMI state this interface can be in, finite times on the
 * t0 + n*h grid, every parameter and input finite and within its table range
 * (Integer whole, Boolean 0 or 1), every other value finite. Returns 1 if it
 * may be restored; otherwise logs the first problem and returns 0. A state
 * saved in the error state is checked the same way: holding the NaN or inf
 * that failed, it is refused; it is no restart point anyway (FMI 2.0.4 2.1.3). */
static int check_restored_state(Instance *inst, const char *function, const SimulationState *s) {
    const int cs = inst->interface_type == fmi2CoSimulation;
    const unsigned int possible = cs ? ST_CS_STATES : ST_ME_STATES;
    const double times[5] = {s->time, s->start_time, s->stop_time, s->step_origin, s->step_size};
    static const char *const time_names[5] = {"time", "startTime", "stopTime", "step origin", "step size"};
    char name[256];
    double bad;
    if (s->fmi_state == 0 || (s->fmi_state & (s->fmi_state - 1)) || !(s->fmi_state & possible)) {
        LOG_ERROR_MSG(inst, "%s: the state was saved in FMI state %s (0x%x), which a restored %s instance cannot be in",
                      function, state_name(s->fmi_state), s->fmi_state, cs ? "Co-Simulation" : "Model Exchange");
        return 0;
    }
    for (int k = 0; k < 5; k++) {
        if (!isfinite(times[k])) {
            LOG_ERROR_MSG(inst, "%s: the state's %s is %g, not a finite number", function, time_names[k], times[k]);
            return 0;
        }
    }
    if ((s->stop_time_defined != 0 && s->stop_time_defined != 1) || (s->values_stale != 0 && s->values_stale != 1) ||
        (s->stop_time_defined && !(s->stop_time >= s->start_time)) || !(s->step_size >= 0.0)) {
        LOG_ERROR_MSG(inst, "%s: the state's experiment settings are inconsistent (stopTime defined %d, stopTime %.17g, "
                      "startTime %.17g, step size %.17g)", function, s->stop_time_defined, s->stop_time, s->start_time,
                      s->step_size);
        return 0;
    }
    if (cs) { /* Co-Simulation time only moves on the grid t0 + n*h of fmi2DoStep */
        double grid = s->step_origin + (double)s->steps_since_origin * s->step_size;
        if ((s->step_size == 0.0 && s->steps_since_origin != 0) ||
            !(fabs(grid - s->time) <= 16.0 * DBL_EPSILON * (fabs(s->time) + fabs(s->step_origin)))) {
            LOG_ERROR_MSG(inst, "%s: the state's time %.17g is not its step origin %.17g + %llu steps of %.17g s",
                          function, s->time, s->step_origin, s->steps_since_origin, s->step_size);
            return 0;
        }
    }
    for (unsigned int vr = 0; vr < MODEL_N_VARIABLES; vr++) {
        const ModelVariable *v = &model_variables[vr];
        double x = field_value(&s->model, v->offset);
        int settable = v->causality == MODEL_PARAMETER || v->causality == MODEL_INPUT;
        if (!isfinite(x)) {
            LOG_ERROR_MSG(inst, "%s: the state holds %s = %g, refused: not a finite number (allowed: %g ... %g)",
                          function, v->name, x, settable ? v->min : -HUGE_VAL, settable ? v->max : HUGE_VAL);
            return 0;
        }
        if (settable && (x < v->min || x > v->max)) {
            LOG_ERROR_MSG(inst, "%s: the state holds %s = %.17g, refused: out of range (allowed: %g ... %g)",
                          function, v->name, x, v->min, v->max);
            return 0;
        }
        if ((v->type == MODEL_INTEGER && !(x == floor(x) && x >= (double)INT_MIN && x <= (double)INT_MAX)) ||
            (v->type == MODEL_BOOLEAN && x != 0.0 && x != 1.0)) {
            LOG_ERROR_MSG(inst, "%s: the state holds %s = %.17g, refused: not a%s value", function, v->name, x,
                          v->type == MODEL_INTEGER ? " whole fmi2Integer" : "n fmi2Boolean (0 or 1)");
            return 0;
        }
    }
    if (find_non_finite(&s->model, name, sizeof name, &bad)) {
        LOG_ERROR_MSG(inst, "%s: the state holds %s = %g, refused: not a finite number", function, name, bad);
        return 0;
    }
    return 1;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    Instance *inst = (Instance *)c;
    SimulationState *copy;
    if (!call_allowed(inst, CALL_GET_FMU_STATE)) return fmi2Error;
    if (null_argument(inst, "fmi2GetFMUstate", "FMUstate", FMUstate)) return fmi2Error;
    copy = (SimulationState *)*FMUstate; /* reuse a state handed back in (FMI 2.0.4 2.1.8) */
    if (!copy) copy = (SimulationState *)inst->callbacks.allocateMemory(1, sizeof *copy);
    if (!copy) {
        LOG_FATAL_MSG(inst, "fmi2GetFMUstate: out of memory (allocateMemory returned NULL)");
        return fmi2Error;
    }
    *copy = inst->sim;
    /* after a discarded step the model took nothing: what is saved is the state of the last
     * successful step, a point to redo the step from (FMI 2.0.4 4.2.3) */
    if (copy->fmi_state == ST_STEP_FAILED) copy->fmi_state = ST_STEP_COMPLETE;
    *FMUstate = copy;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    Instance *inst = (Instance *)c;
    if (!call_allowed(inst, CALL_SET_FMU_STATE)) return fmi2Error;
    if (null_argument(inst, "fmi2SetFMUstate", "FMUstate", FMUstate)) return fmi2Error;
    if (!check_restored_state(inst, "fmi2SetFMUstate", (const SimulationState *)FMUstate)) return fmi2Error;
    /* A state saved in the error state restores the error state: FMI 2.0.4
     * 2.1.3 restarts only from a state saved "in non-erroneous state", so after
     * it only getters, fmi2SetFMUstate of another state, fmi2Reset and
     * fmi2FreeInstance are accepted, as after the failure itself. */
    inst->sim = *(const SimulationState *)FMUstate;
    inst->end_requested = 0;
    sync_time_variable(inst);
    log_message(inst, fmi2OK, LOG_EVENTS, "FMU state restored: t = %.17g, state %s", inst->sim.time,
                state_name(inst->sim.fmi_state));
    if (inst->sim.fmi_state == ST_ERROR)
        log_message(inst, fmi2Warning, LOG_WARNING, "fmi2SetFMUstate: the state was saved in the error state, so the "
                    "instance is in the error state again (restart from a state saved before the failure, or fmi2Reset)");
    return inst->sim.fmi_state == ST_ERROR ? fmi2Warning : fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    Instance *inst = (Instance *)c;
    if (!call_allowed(inst, CALL_FREE_FMU_STATE)) return fmi2Error;
    if (!FMUstate || !*FMUstate) return fmi2OK;
    inst->callbacks.freeMemory(*FMUstate);
    *FMUstate = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    Instance *inst = (Instance *)c;
    (void)FMUstate;
    if (!call_allowed(inst, CALL_SERIALIZE)) return fmi2Error;
    if (null_argument(inst, "fmi2SerializedFMUstateSize", "size", size)) return fmi2Error;
    *size = sizeof(SerialHeader) + sizeof(SimulationState);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    Instance *inst = (Instance *)c;
    SerialHeader header;
    if (!call_allowed(inst, CALL_SERIALIZE)) return fmi2Error;
    if (null_argument(inst, "fmi2SerializeFMUstate", "FMUstate", FMUstate) ||
        null_argument(inst, "fmi2SerializeFMUstate", "serializedState", serializedState))
        return fmi2Error;
    if (size < sizeof header + sizeof(SimulationState)) {
        LOG_ERROR_MSG(inst, "fmi2SerializeFMUstate: buffer of %lu bytes is too small (need %lu)", (unsigned long)size,
                      (unsigned long)(sizeof header + sizeof(SimulationState)));
        return fmi2Error;
    }
    memset(&header, 0, sizeof header);
    memcpy(header.magic, SERIAL_MAGIC, sizeof SERIAL_MAGIC);
    header.format = SERIAL_FORMAT;
    header.state_size = (unsigned int)sizeof(SimulationState);
    strncpy(header.guid, MODEL_GUID, sizeof header.guid - 1);
    header.checksum = fnv1a(FMUstate, sizeof(SimulationState));
    memcpy(serializedState, &header, sizeof header);
    memcpy(serializedState + sizeof header, FMUstate, sizeof(SimulationState));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    Instance *inst = (Instance *)c;
    SerialHeader header;
    SimulationState *copy;
    if (!call_allowed(inst, CALL_SERIALIZE)) return fmi2Error;
    if (null_argument(inst, "fmi2DeSerializeFMUstate", "serializedState", serializedState) ||
        null_argument(inst, "fmi2DeSerializeFMUstate", "FMUstate", FMUstate))
        return fmi2Error;
    if (size != sizeof header + sizeof(SimulationState)) {
        LOG_ERROR_MSG(inst, "fmi2DeSerializeFMUstate: %lu bytes is not a state of this FMU (expected %lu)",
                      (unsigned long)size, (unsigned long)(sizeof header + sizeof(SimulationState)));
        return fmi2Error;
    }
    memcpy(&header, serializedState, sizeof header);
    if (memcmp(header.magic, SERIAL_MAGIC, sizeof SERIAL_MAGIC) != 0 || header.format != SERIAL_FORMAT ||
        header.state_size != sizeof(SimulationState)) {
        LOG_ERROR_MSG(inst, "fmi2DeSerializeFMUstate: bytes are not a serialized state of format %u", SERIAL_FORMAT);
        return fmi2Error;
    }
    header.guid[sizeof header.guid - 1] = '\0';
    if (strcmp(header.guid, MODEL_GUID) != 0) {
        LOG_ERROR_MSG(inst, "fmi2DeSerializeFMUstate: state was saved by the FMU with GUID %s, this is %s",
                      header.guid, MODEL_GUID);
        return fmi2Error;
    }
    if (fnv1a(serializedState + sizeof header, sizeof(SimulationState)) != header.checksum) {
        LOG_ERROR_MSG(inst, "fmi2DeSerializeFMUstate: checksum mismatch: the serialized state is damaged");
        return fmi2Error;
    }
    {
        SimulationState restored; /* aligned copy: the bytes may sit anywhere */
        memcpy(&restored, serializedState + sizeof header, sizeof restored);
        if (!check_restored_state(inst, "fmi2DeSerializeFMUstate", &restored)) return fmi2Error;
    }
    copy = (SimulationState *)*FMUstate;
    if (!copy) copy = (SimulationState *)inst->callbacks.allocateMemory(1, sizeof *copy);
    if (!copy) {
        LOG_FATAL_MSG(inst, "fmi2DeSerializeFMUstate: out of memory (allocateMemory returned NULL)");
        return fmi2Error;
    }
    memcpy(copy, serializedState + sizeof header, sizeof *copy);
    *FMUstate = copy;
    return fmi2OK;
}

#if MODEL_PROVIDES_DIRECTIONAL_DERIVATIVE
/* A known of a directional derivative: a continuous state or an input (FMI 2.0.4 3.2.1). */
static int is_state_or_input(unsigned int vr) {
    if (model_variables[vr].causality == MODEL_INPUT) return 1;
#if MODEL_N_STATES > 0
    for (int i = 0; i < MODEL_N_STATES; i++)
        if (model_state_offsets[i] == model_variables[vr].offset) return 1;
#endif
    return 0;
}
#endif

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    static const char *const function = "fmi2GetDirectionalDerivative";
    Instance *inst = (Instance *)c;
    if (!call_allowed(inst, CALL_DIRECTIONAL_DERIVATIVE)) return fmi2Error;
#if MODEL_PROVIDES_DIRECTIONAL_DERIVATIVE
    if (nUnknown == 0) return fmi2OK;
    if (null_argument(inst, function, "vUnknown_ref", vUnknown_ref) ||
        null_argument(inst, function, "dvUnknown", dvUnknown) ||
        (nKnown > 0 && (null_argument(inst, function, "vKnown_ref", vKnown_ref) ||
                        null_argument(inst, function, "dvKnown", dvKnown))))
        return fmi2Error;
    for (size_t i = 0; i < nUnknown; i++)
        if (!check_reference(inst, function, vUnknown_ref[i], MODEL_REAL)) return fmi2Error;
    for (size_t i = 0; i < nKnown; i++) {
        if (!check_reference(inst, function, vKnown_ref[i], MODEL_REAL)) return fmi2Error;
        if (!is_state_or_input(vKnown_ref[i])) {
            LOG_ERROR_MSG(inst, "%s: the known %s (value reference %u) is neither a continuous state nor an input",
                          function, model_variables[vKnown_ref[i]].name, vKnown_ref[i]);
            return fmi2Error;
        }
        if (!isfinite(dvKnown[i])) {
            LOG_ERROR_MSG(inst, "%s: the seed of %s is %g, not a finite number", function,
                          model_variables[vKnown_ref[i]].name, dvKnown[i]);
            return fmi2Error;
        }
    }
    if (update_values(inst, function) != fmi2OK) return fmi2Error;
    if (model_directional_derivative(&inst->sim.model, vUnknown_ref, nUnknown, vKnown_ref, nKnown,
                                     dvKnown, dvUnknown) != 0)
        return model_failed(inst, function, "the model's partial derivatives are not finite at this state");
    return fmi2OK;
#else
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    LOG_ERROR_MSG(inst, "%s: not provided (providesDirectionalDerivative = false)", function);
    return fmi2Error;
#endif
}

/* ---- Model Exchange --------------------------------------------------------- */

fmi2Status fmi2EnterEventMode(fmi2Component c) {
    Instance *inst = (Instance *)c;
    if (!call_allowed(inst, CALL_ENTER_EVENT_MODE)) return fmi2Error;
    inst->sim.fmi_state = ST_EVENT;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *eventInfo) {
    Instance *inst = (Instance *)c;
    if (!call_allowed(inst, CALL_NEW_DISCRETE_STATES)) return fmi2Error;
    if (null_argument(inst, "fmi2NewDiscreteStates", "eventInfo", eventInfo)) return fmi2Error;
    /* No discrete states, no time events, no state events. */
    eventInfo->newDiscreteStatesNeeded = fmi2False;
    eventInfo->terminateSimulation = fmi2False;
    eventInfo->nominalsOfContinuousStatesChanged = fmi2False;
    eventInfo->valuesOfContinuousStatesChanged = fmi2False;
    eventInfo->nextEventTimeDefined = fmi2False;
    eventInfo->nextEventTime = 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    Instance *inst = (Instance *)c;
    if (!call_allowed(inst, CALL_ENTER_CONTINUOUS_TIME)) return fmi2Error;
    inst->sim.fmi_state = ST_CONTINUOUS_TIME;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation) {
    Instance *inst = (Instance *)c;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!call_allowed(inst, CALL_COMPLETED_INTEGRATOR_STEP)) return fmi2Error;
    if (null_argument(inst, "fmi2CompletedIntegratorStep", "enterEventMode", enterEventMode) ||
        null_argument(inst, "fmi2CompletedIntegratorStep", "terminateSimulation", terminateSimulation))
        return fmi2Error;
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    Instance *inst = (Instance *)c;
    if (!call_allowed(inst, CALL_SET_TIME)) return fmi2Error;
    if (!isfinite(time)) {
        LOG_ERROR_MSG(inst, "fmi2SetTime: time %g is not finite", time);
        return fmi2Error;
    }
    inst->sim.time = time;
    inst->sim.values_stale = 1;
    return fmi2OK;
}

static int check_state_count(Instance *inst, const char *function, size_t n) {
    if (n == MODEL_N_STATES) return 1;
    LOG_ERROR_MSG(inst, "%s: got %lu states, this model has %d", function, (unsigned long)n, MODEL_N_STATES);
    return 0;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    Instance *inst = (Instance *)c;
    if (!call_allowed(inst, CALL_SET_CONTINUOUS_STATES)) return fmi2Error;
    if (!check_state_count(inst, "fmi2SetContinuousStates", nx)) return fmi2Error;
#if MODEL_N_STATES > 0
    if (null_argument(inst, "fmi2SetContinuousStates", "x", x)) return fmi2Error;
    for (size_t i = 0; i < nx; i++) {
        if (!isfinite(x[i])) {
            LOG_ERROR_MSG(inst, "fmi2SetContinuousStates: state %lu is %g, not a finite number", (unsigned long)i, x[i]);
            return fmi2Error;
        }
    }
    for (size_t i = 0; i < nx; i++)
        *(double *)((char *)&inst->sim.model + model_state_offsets[i]) = x[i];
    inst->sim.values_stale = 1;
#else
    (void)x;
#endif
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
    Instance *inst = (Instance *)c;
    fmi2Status status;
    if (!call_allowed(inst, CALL_GET_DERIVATIVES)) return fmi2Error;
    if (!check_state_count(inst, "fmi2GetDerivatives", nx)) return fmi2Error;
    if (nx > 0 && null_argument(inst, "fmi2GetDerivatives", "derivatives", derivatives)) return fmi2Error;
    status = update_values(inst, "fmi2GetDerivatives");
    if (status != fmi2OK) return status;
#if MODEL_N_STATES > 0
    for (size_t i = 0; i < nx; i++) {
        derivatives[i] = field_value(&inst->sim.model, model_derivative_offsets[i]);
        if (!deliverable(inst, "fmi2GetDerivatives", "a derivative", derivatives[i])) return fmi2Error;
    }
#endif
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
    Instance *inst = (Instance *)c;
    (void)eventIndicators;
    if (!call_allowed(inst, CALL_GET_EVENT_INDICATORS)) return fmi2Error;
    if (ni == 0) return fmi2OK;
    LOG_ERROR_MSG(inst, "fmi2GetEventIndicators: asked for %lu event indicators, this model has 0", (unsigned long)ni);
    return fmi2Error;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    Instance *inst = (Instance *)c;
    fmi2Status status;
    if (!call_allowed(inst, CALL_GET_CONTINUOUS_STATES)) return fmi2Error;
    if (!check_state_count(inst, "fmi2GetContinuousStates", nx)) return fmi2Error;
    if (nx > 0 && null_argument(inst, "fmi2GetContinuousStates", "x", x)) return fmi2Error;
    status = update_values(inst, "fmi2GetContinuousStates"); /* in initialization mode the states come from the parameters */
    if (status != fmi2OK) return status;
#if MODEL_N_STATES > 0
    for (size_t i = 0; i < nx; i++) {
        x[i] = field_value(&inst->sim.model, model_state_offsets[i]);
        if (!deliverable(inst, "fmi2GetContinuousStates", "a continuous state", x[i])) return fmi2Error;
    }
#endif
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    Instance *inst = (Instance *)c;
    if (!call_allowed(inst, CALL_GET_NOMINALS)) return fmi2Error;
    if (!check_state_count(inst, "fmi2GetNominalsOfContinuousStates", nx)) return fmi2Error;
    if (nx > 0 && null_argument(inst, "fmi2GetNominalsOfContinuousStates", "x_nominal", x_nominal)) return fmi2Error;
#if MODEL_N_STATES > 0
    for (size_t i = 0; i < nx; i++) x_nominal[i] = model_state_nominals[i];
#endif
    return fmi2OK;
}

/* ---- Co-Simulation ---------------------------------------------------------- */

/* FMI 2.0.4 4.2.1: the first time-derivative of an input, with respect to the
 * start of the coming communication step, for the inputs the table gives a
 * derivative_field (model_input_derivatives[]). The model's doStep moves such
 * an input as u_k + du (t - t_k); the value stays until set again, and
 * fmi2Reset (or a restored FMU state) puts back the one it had, 0 after a
 * reset. Only order 1 is provided; every element is checked before any is
 * written, so a refused call changes nothing. */
#if MODEL_N_INPUT_DERIVATIVES > 0
static int input_derivative_index(fmi2ValueReference vr) {
    for (int k = 0; k < MODEL_N_INPUT_DERIVATIVES; k++)
        if (model_input_derivatives[k].vr == vr) return k;
    return -1;
}

static void list_interpolable_inputs(char *text, size_t size) {
    text[0] = '\0';
    for (int k = 0; k < MODEL_N_INPUT_DERIVATIVES; k++) {
        if (k) strncat(text, ", ", size - strlen(text) - 1);
        strncat(text, model_variables[model_input_derivatives[k].vr].name, size - strlen(text) - 1);
    }
}
#endif

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    static const char *const function = "fmi2SetRealInputDerivatives";
    Instance *inst = (Instance *)c;
    if (!call_allowed(inst, CALL_SET_INPUT_DERIVATIVES)) return fmi2Error;
    if (nvr == 0) return fmi2OK;
#if MODEL_N_INPUT_DERIVATIVES > 0
    if (null_argument(inst, function, "vr", vr) || null_argument(inst, function, "order", order) ||
        null_argument(inst, function, "value", value))
        return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        char known[512];
        if (!check_reference(inst, function, vr[i], MODEL_REAL)) return fmi2Error;
        if (input_derivative_index(vr[i]) < 0) {
            list_interpolable_inputs(known, sizeof known);
            LOG_ERROR_MSG(inst, "%s: %s (value reference %u) is not an input this FMU interpolates; "
                          "derivatives are accepted for: %s", function, model_variables[vr[i]].name, vr[i], known);
            return fmi2Error;
        }
        if (order[i] != 1) {
            LOG_ERROR_MSG(inst, "%s: order %d for %s refused: only the first derivative (order 1) is provided",
                          function, (int)order[i], model_variables[vr[i]].name);
            return fmi2Error;
        }
        if (!isfinite(value[i])) {
            LOG_ERROR_MSG(inst, "%s: d(%s)/dt = %g refused: not a finite number", function,
                          model_variables[vr[i]].name, value[i]);
            return fmi2Error;
        }
    }
    for (size_t i = 0; i < nvr; i++)
        *(double *)((char *)&inst->sim.model + model_input_derivatives[input_derivative_index(vr[i])].offset) = value[i];
    return fmi2OK;
#else
    (void)vr; (void)order; (void)value;
    LOG_ERROR_MSG(inst, "%s: not supported (canInterpolateInputs = false: no input has a derivative_field)", function);
    return fmi2Error;
#endif
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    Instance *inst = (Instance *)c;
    (void)vr; (void)order; (void)value;
    if (!call_allowed(inst, CALL_GET_OUTPUT_DERIVATIVES)) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    LOG_ERROR_MSG(inst, "fmi2GetRealOutputDerivatives: not supported (maxOutputDerivativeOrder = 0)");
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentCommunicationPoint) {
    Instance *inst = (Instance *)c;
    SimulationState *sim;
    char msg[512] = "";
    double tolerance, t_end, t_new;
    int same_h, rc;
    (void)noSetFMUStatePriorToCurrentCommunicationPoint;
    if (!call_allowed(inst, CALL_DO_STEP)) return fmi2Error;
    sim = &inst->sim;
    if (!(communicationStepSize > 0.0) || !isfinite(communicationStepSize)) {
        LOG_ERROR_MSG(inst, "fmi2DoStep: communicationStepSize %g must be a finite number > 0", communicationStepSize);
        return fmi2Error;
    }
    /* Importers compute communication points as t0 + n*h in their own arithmetic
     * (libcosim from integer nanoseconds): accept rounding-level differences. */
    tolerance = 1e-6 * communicationStepSize + 16.0 * DBL_EPSILON * fabs(sim->time);
    if (!isfinite(currentCommunicationPoint) || fabs(currentCommunicationPoint - sim->time) > tolerance) {
        LOG_ERROR_MSG(inst, "fmi2DoStep: currentCommunicationPoint %.17g is not the FMU's current time %.17g",
                      currentCommunicationPoint, sim->time);
        return fmi2Error;
    }
    t_end = sim->time + communicationStepSize;
    if (sim->stop_time_defined && t_end > sim->stop_time + tolerance) {
        LOG_ERROR_MSG(inst, "fmi2DoStep: step to t = %.17g would pass stopTime %.17g", t_end, sim->stop_time);
        return fmi2Error;
    }
    /* t = t0 + n*h, restarting the count whenever h changes, so that time
     * does not drift by accumulated rounding; the new time must be a finite
     * double beyond the current one (checked before the model runs). */
    same_h = communicationStepSize == sim->step_size && sim->steps_since_origin < ULLONG_MAX;
    t_new = same_h ? sim->step_origin + (double)(sim->steps_since_origin + 1) * sim->step_size : t_end;
    if (!isfinite(t_end) || !isfinite(t_new) || !(t_new > sim->time)) {
        LOG_ERROR_MSG(inst, "fmi2DoStep: a step of %.17g s from t = %.17g ends at t = %.17g: "
                      "not a finite time after the current one", communicationStepSize, sim->time, t_new);
        return fmi2Error;
    }
    rc = model_do_step(&sim->model, sim->time, communicationStepSize, msg, sizeof msg);
    if (rc == MODEL_STEP_ENDED || rc == MODEL_STEP_REFUSED) {
        /* the model took no part of the step (model.h): t is the last successful time */
        sim->fmi_state = ST_STEP_FAILED;
        inst->end_requested = rc == MODEL_STEP_ENDED;
        log_message(inst, fmi2Discard, LOG_WARNING, "fmi2DoStep from t = %.17g (h = %.17g): %s%s%s", sim->time,
                    communicationStepSize, rc == MODEL_STEP_ENDED ? "the model ended the simulation"
                    : "the model refused this step size", msg[0] ? ": " : "", msg);
        return fmi2Discard;
    }
    if (rc) return model_failed(inst, "fmi2DoStep", msg);
    if (check_computed_values(inst, "fmi2DoStep") != fmi2OK) return fmi2Error;
    if (same_h) {
        sim->steps_since_origin++;
    } else {
        sim->step_origin = sim->time;
        sim->step_size = communicationStepSize;
        sim->steps_since_origin = 1;
    }
    sim->time = t_new;
    sim->values_stale = 0;
    sync_time_variable(inst);
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    Instance *inst = (Instance *)c;
    if (!call_allowed(inst, CALL_CANCEL_STEP)) return fmi2Error;
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    Instance *inst = (Instance *)c;
    if (!call_allowed(inst, CALL_GET_STATUS)) return fmi2Error;
    if (s == fmi2DoStepStatus && value) {
        /* steps are never asynchronous: the status of the last fmi2DoStep */
        *value = inst->sim.fmi_state == ST_STEP_FAILED ? fmi2Discard : fmi2OK;
        return fmi2OK;
    }
    LOG_ERROR_MSG(inst, "fmi2GetStatus: status kind %d not provided", (int)s);
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    Instance *inst = (Instance *)c;
    if (!call_allowed(inst, CALL_GET_STATUS)) return fmi2Error;
    if (s == fmi2LastSuccessfulTime && value) {
        /* the end of the last completed step (a discarded step leaves time at its start):
         * fmi2DoStep only moves time to a finite value */
        if (!deliverable(inst, "fmi2GetRealStatus", "fmi2LastSuccessfulTime", inst->sim.time)) return fmi2Error;
        *value = inst->sim.time;
        return fmi2OK;
    }
    LOG_ERROR_MSG(inst, "fmi2GetRealStatus: status kind %d not provided", (int)s);
    return fmi2Discard;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    Instance *inst = (Instance *)c;
    (void)value;
    if (!call_allowed(inst, CALL_GET_STATUS)) return fmi2Error;
    LOG_ERROR_MSG(inst, "fmi2GetIntegerStatus: status kind %d not provided", (int)s);
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    Instance *inst = (Instance *)c;
    if (!call_allowed(inst, CALL_GET_STATUS)) return fmi2Error;
    if (s == fmi2Terminated && value) {
        *value = inst->end_requested ? fmi2True : fmi2False; /* the model ended the simulation */
        return fmi2OK;
    }
    LOG_ERROR_MSG(inst, "fmi2GetBooleanStatus: status kind %d not provided", (int)s);
    return fmi2Discard;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    Instance *inst = (Instance *)c;
    (void)value;
    if (!call_allowed(inst, CALL_GET_STATUS)) return fmi2Error;
    LOG_ERROR_MSG(inst, "fmi2GetStringStatus: status kind %d not provided", (int)s);
    return fmi2Discard;
}
