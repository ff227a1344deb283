/* The FMI 3.0 layer: Co-Simulation and Model Exchange for any model that
 * implements model.h, the same models and tables as fmi2_layer.c. Written
 * once; it never names a model variable.
 *
 * - Every entry point first asks the state machine (call_table: one mask of
 *   allowed states and one of allowed interfaces per function, FMI 3.0
 *   sections 3.2 and 4.2) and logs the reason for every refusal.
 * - Values are read and written by value reference through model_variables[]
 *   (table Real = Float64, Integer = Int32, Boolean = Boolean), with type,
 *   causality, finiteness and min/max checked before anything is written: a
 *   refused fmi3Set* changes nothing. Accessors of every other type exist and
 *   refuse any value reference (the model has no such variables).
 * - FMI 3.0 requires exactly one independent variable: a table without one
 *   gets `time` at value reference MODEL_N_VARIABLES (fmu_build/xml3.py writes
 *   it), read-only through fmi3GetFloat64.
 * - All that an instance *is* lives in SimulationState (ModelData + time +
 *   FMI state, no pointers): an FMU state is a struct copy and serialises as
 *   bytes behind a header (magic, format, size, token, checksum).
 * - No early return, no clocks, no event mode in Co-Simulation, no
 *   structural parameters; the model has no event indicators and no discrete
 *   states, so every event iteration converges at once.
 * - Directional and adjoint derivatives only when the model provides
 *   model_directional_derivative (MODEL_PROVIDES_DIRECTIONAL_DERIVATIVE);
 *   the adjoint is the transposed product, one tangent column per known.
 *
 * Logging: logStatusError/logStatusWarning/logStatusFatal are on from
 * instantiation; logEvents and logAll follow loggingOn. A failure inside the
 * model (non-zero return, or a NaN/inf left in any value) enters the error
 * state, from which only getters, FMU state functions, fmi3Reset and
 * fmi3FreeInstance are accepted. A model_do_step answering MODEL_STEP_ENDED or
 * MODEL_STEP_REFUSED took no part of the step: fmi3DoStep returns fmi3Discard
 * with lastSuccessfulTime = the step's start, terminateSimulation = whether
 * the model ended the simulation, and the instance stays in Step Mode at that
 * time (FMI 3.0 4.2.1). */
#include <float.h>
#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "model.h"

#if defined(MODEL_PROVIDES_DIRECTIONAL_DERIVATIVE) && MODEL_PROVIDES_DIRECTIONAL_DERIVATIVE
#define HAVE_DERIVATIVES 1
#else
#define HAVE_DERIVATIVES 0
#endif

/* ---- FMI states (FMI 3.0 figures of 3.2 and 4.2) --------------------------- */
enum {
    ST_INSTANTIATED = 1u << 0,
    ST_INITIALIZATION = 1u << 1,
    ST_STEP = 1u << 2,               /* CS: Step Mode */
    ST_EVENT = 1u << 3,              /* ME */
    ST_CONTINUOUS_TIME = 1u << 4,    /* ME */
    ST_TERMINATED = 1u << 5,
    ST_ERROR = 1u << 6
};
#define N_STATES_FMI 7
static const char *const state_names[N_STATES_FMI] = {
    "instantiated", "initializationMode", "stepMode", "eventMode", "continuousTimeMode", "terminated", "error"};

#define ST_ANY_LIVE (ST_INSTANTIATED | ST_INITIALIZATION | ST_STEP | ST_EVENT | ST_CONTINUOUS_TIME | \
                     ST_TERMINATED | ST_ERROR)
#define ST_READABLE (ST_INITIALIZATION | ST_STEP | ST_EVENT | ST_CONTINUOUS_TIME | ST_TERMINATED | ST_ERROR)
#define ST_ME_READ (ST_INITIALIZATION | ST_EVENT | ST_CONTINUOUS_TIME | ST_TERMINATED | ST_ERROR)

enum { IF_CS = 1u << 0, IF_ME = 1u << 1, IF_BOTH = IF_CS | IF_ME };

typedef enum {
    CALL_SET_DEBUG_LOGGING, CALL_ENTER_INIT, CALL_EXIT_INIT, CALL_TERMINATE, CALL_RESET, CALL_GET, CALL_SET,
    CALL_FMU_STATE, CALL_DERIVATIVE, CALL_ENTER_EVENT_MODE, CALL_UPDATE_DISCRETE, CALL_ENTER_CONTINUOUS_TIME,
    CALL_ENTER_STEP_MODE, CALL_COMPLETED_INTEGRATOR_STEP, CALL_SET_TIME, CALL_SET_CONTINUOUS_STATES,
    CALL_GET_DERIVATIVES, CALL_GET_EVENT_INDICATORS, CALL_GET_CONTINUOUS_STATES, CALL_GET_NOMINALS,
    CALL_GET_NUMBERS, CALL_GET_OUTPUT_DERIVATIVES, CALL_DO_STEP, CALL_UNSUPPORTED, N_CALLS
} FmiCall;

static const struct { const char *name; unsigned states; unsigned interfaces; } call_table[N_CALLS] = {
    [CALL_SET_DEBUG_LOGGING] = {"fmi3SetDebugLogging", ST_ANY_LIVE, IF_BOTH},
    [CALL_ENTER_INIT] = {"fmi3EnterInitializationMode", ST_INSTANTIATED, IF_BOTH},
    [CALL_EXIT_INIT] = {"fmi3ExitInitializationMode", ST_INITIALIZATION, IF_BOTH},
    [CALL_TERMINATE] = {"fmi3Terminate", ST_STEP | ST_EVENT | ST_CONTINUOUS_TIME, IF_BOTH},
    [CALL_RESET] = {"fmi3Reset", ST_ANY_LIVE, IF_BOTH},
    [CALL_GET] = {"fmi3Get*", ST_READABLE, IF_BOTH},
    [CALL_SET] = {"fmi3Set*", ST_INSTANTIATED | ST_INITIALIZATION | ST_STEP | ST_EVENT | ST_CONTINUOUS_TIME, IF_BOTH},
    [CALL_FMU_STATE] = {"fmi3 FMU state functions", ST_ANY_LIVE, IF_BOTH},
    [CALL_DERIVATIVE] = {"fmi3Get{Directional,Adjoint}Derivative", ST_READABLE, IF_BOTH},
    [CALL_ENTER_EVENT_MODE] = {"fmi3EnterEventMode", ST_CONTINUOUS_TIME, IF_ME},
    [CALL_UPDATE_DISCRETE] = {"fmi3UpdateDiscreteStates", ST_EVENT, IF_ME},
    [CALL_ENTER_CONTINUOUS_TIME] = {"fmi3EnterContinuousTimeMode", ST_EVENT, IF_ME},
    [CALL_ENTER_STEP_MODE] = {"fmi3EnterStepMode", 0u, IF_CS},  /* hasEventMode = false */
    [CALL_COMPLETED_INTEGRATOR_STEP] = {"fmi3CompletedIntegratorStep", ST_CONTINUOUS_TIME, IF_ME},
    [CALL_SET_TIME] = {"fmi3SetTime", ST_EVENT | ST_CONTINUOUS_TIME, IF_ME},
    [CALL_SET_CONTINUOUS_STATES] = {"fmi3SetContinuousStates", ST_CONTINUOUS_TIME, IF_ME},
    [CALL_GET_DERIVATIVES] = {"fmi3GetContinuousStateDerivatives", ST_ME_READ, IF_ME},
    [CALL_GET_EVENT_INDICATORS] = {"fmi3GetEventIndicators", ST_ME_READ, IF_ME},
    [CALL_GET_CONTINUOUS_STATES] = {"fmi3GetContinuousStates", ST_ME_READ, IF_ME},
    [CALL_GET_NOMINALS] = {"fmi3GetNominalsOfContinuousStates", ST_INSTANTIATED | ST_ME_READ, IF_ME},
    [CALL_GET_NUMBERS] = {"fmi3GetNumberOf*", ST_ANY_LIVE, IF_BOTH},
    [CALL_GET_OUTPUT_DERIVATIVES] = {"fmi3GetOutputDerivatives", ST_STEP | ST_TERMINATED | ST_ERROR, IF_CS},
    [CALL_DO_STEP] = {"fmi3DoStep", ST_STEP, IF_CS},
    [CALL_UNSUPPORTED] = {"a function this FMU does not provide", ST_ANY_LIVE, IF_BOTH},
};

/* ---- Log categories, declared in modelDescription.xml -------------------- */
typedef enum { LOG_EVENTS, LOG_WARNING, LOG_ERROR, LOG_FATAL, LOG_ALL, N_LOG_CATEGORIES } LogCategory;
static const char *const log_category_names[N_LOG_CATEGORIES] = {
    "logEvents", "logStatusWarning", "logStatusError", "logStatusFatal", "logAll"};

/* ---- The instance ------------------------------------------------------- */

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
    int is_cs;
    char *instance_name;
    fmi3InstanceEnvironment environment;
    fmi3LogMessageCallback logger;
    int logging_on_at_instantiate;
    int log_enabled[N_LOG_CATEGORIES];
    int independent_vr;          /* the table's time variable, or -1 */
    int end_requested;           /* the model ended the simulation; not part of an FMU state */
} Instance;

/* The value reference of the independent variable: the table's, or the one xml3.py adds. */
static unsigned int time_vr(const Instance *inst) {
    return inst->independent_vr >= 0 ? (unsigned int)inst->independent_vr : (unsigned int)MODEL_N_VARIABLES;
}

#define SERIAL_MAGIC "HCFMU3S"   /* 7 chars + NUL */
#define SERIAL_FORMAT 1u
typedef struct {
    char magic[8];
    unsigned int format;
    unsigned int state_size;     /* sizeof(SimulationState) */
    char token[64];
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

#define ST_CS_STATES (ST_INSTANTIATED | ST_INITIALIZATION | ST_STEP | ST_TERMINATED | ST_ERROR)
#define ST_ME_STATES (ST_INSTANTIATED | ST_INITIALIZATION | ST_EVENT | ST_CONTINUOUS_TIME | ST_TERMINATED | ST_ERROR)

/* ---- Logging -------------------------------------------------------------- */

static void log_message(const Instance *inst, fmi3Status status, LogCategory category, const char *format, ...) {
    char text[1024];
    va_list args;
    if (!inst || !inst->logger || !inst->log_enabled[category]) return;
    va_start(args, format);
    vsnprintf(text, sizeof text, format, args);
    va_end(args);
    /* FMI 3.0 messages are plain text, not printf formats */
    inst->logger(inst->environment, status, log_category_names[category], text);
}

#define LOG_ERROR_MSG(inst, ...) log_message((inst), fmi3Error, LOG_ERROR, __VA_ARGS__)
#define LOG_FATAL_MSG(inst, ...) log_message((inst), fmi3Fatal, LOG_FATAL, __VA_ARGS__)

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
        log_message(inst, fmi3OK, LOG_ALL, "%s in state %s", call_table[call].name, state_name(inst->sim.fmi_state));
    if (!(call_table[call].interfaces & (inst->is_cs ? IF_CS : IF_ME))) {
        LOG_ERROR_MSG(inst, "%s is a %s function; this instance was instantiated for %s", call_table[call].name,
                      inst->is_cs ? "Model Exchange" : "Co-Simulation", inst->is_cs ? "Co-Simulation" : "Model Exchange");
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

/* A function of the FMI 3.0 API this FMU does not provide (its capability flag is false). */
static fmi3Status unsupported(fmi3Instance instance, const char *function, const char *why) {
    Instance *inst = (Instance *)instance;
    if (!call_allowed(inst, CALL_UNSUPPORTED)) return fmi3Error;
    LOG_ERROR_MSG(inst, "%s: not provided (%s)", function, why);
    return fmi3Error;
}

/* ---- Model calls ---------------------------------------------------------- */

static void sync_time_variable(Instance *inst) {
    if (inst->independent_vr >= 0)
        *model_value_ptr(&inst->sim.model, (unsigned int)inst->independent_vr) = inst->sim.time;
}

static fmi3Status model_failed(Instance *inst, const char *function, const char *msg) {
    LOG_ERROR_MSG(inst, "%s at t = %.17g: %s", function, inst->sim.time, msg[0] ? msg : "model reported failure");
    inst->sim.fmi_state = ST_ERROR;
    return fmi3Error;
}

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

static fmi3Status check_computed_values(Instance *inst, const char *function) {
    char name[256], msg[512];
    double value;
    if (!find_non_finite(&inst->sim.model, name, sizeof name, &value)) return fmi3OK;
    snprintf(msg, sizeof msg, "the model computed %s = %g, not a finite number", name, value);
    return model_failed(inst, function, msg);
}

/* A getter about to hand out x: never a non-finite number with fmi3OK. */
static int deliverable(Instance *inst, const char *function, const char *what, double x) {
    if (isfinite(x)) return 1;
    LOG_ERROR_MSG(inst, "%s: %s is %g, not a finite number (instance in state %s)", function, what, x,
                  state_name(inst->sim.fmi_state));
    inst->sim.fmi_state = ST_ERROR;
    return 0;
}

/* Bring outputs (and ME derivatives) up to date with inputs, parameters, states and time;
 * in initialization mode the states follow from the parameters first (as fmi2_layer.c). */
static fmi3Status update_values(Instance *inst, const char *function) {
    char msg[512] = "";
    int rc;
    if (!inst->sim.values_stale || (inst->sim.fmi_state & (ST_INSTANTIATED | ST_TERMINATED | ST_ERROR)))
        return fmi3OK;
    sync_time_variable(inst);
    rc = inst->sim.fmi_state == ST_INITIALIZATION ? model_initialize(&inst->sim.model, inst->sim.time, msg, sizeof msg) : 0;
    if (!rc) rc = model_derivatives(&inst->sim.model, inst->sim.time, msg, sizeof msg);
    if (rc) return model_failed(inst, function, msg);
    if (check_computed_values(inst, function) != fmi3OK) return fmi3Error;
    inst->sim.values_stale = 0;
    return fmi3OK;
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

const char *fmi3GetVersion(void) { return fmi3Version; }

static Instance *instantiate(fmi3String instanceName, fmi3String token, int is_cs, fmi3Boolean loggingOn,
                             fmi3InstanceEnvironment environment, fmi3LogMessageCallback logMessage,
                             const char *function) {
    Instance probe; /* for logging before an instance exists */
    Instance *inst;
    memset(&probe, 0, sizeof probe);
    probe.logger = logMessage;
    probe.environment = environment;
    probe.log_enabled[LOG_ERROR] = probe.log_enabled[LOG_FATAL] = 1;
    if (!instanceName || !instanceName[0]) {
        LOG_ERROR_MSG(&probe, "%s: instanceName must be a non-empty string", function);
        return NULL;
    }
    if (!token || strcmp(token, MODEL_GUID) != 0) {
        LOG_ERROR_MSG(&probe, "%s: instantiationToken %s does not match this binary's %s (modelDescription.xml "
                      "from another build?)", function, token ? token : "(null)", MODEL_GUID);
        return NULL;
    }
    inst = (Instance *)calloc(1, sizeof *inst);
    if (inst) inst->instance_name = (char *)malloc(strlen(instanceName) + 1);
    if (!inst || !inst->instance_name) {
        free(inst);
        LOG_FATAL_MSG(&probe, "%s: out of memory", function);
        return NULL;
    }
    strcpy(inst->instance_name, instanceName);
    inst->logger = logMessage;
    inst->environment = environment;
    inst->is_cs = is_cs;
    inst->logging_on_at_instantiate = loggingOn ? 1 : 0;
    inst->independent_vr = -1;
    for (unsigned int vr = 0; vr < MODEL_N_VARIABLES; vr++)
        if (model_variables[vr].causality == MODEL_INDEPENDENT) inst->independent_vr = (int)vr;
    set_fresh_state(inst);
    log_message(inst, fmi3OK, LOG_EVENTS, "%s: instance %s, token %s", function, instanceName, MODEL_GUID);
    return inst;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)resourcePath; /* the models need no resources */
    (void)visible;
    return instantiate(instanceName, instantiationToken, 0, loggingOn, instanceEnvironment, logMessage,
                       "fmi3InstantiateModelExchange");
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)resourcePath;
    (void)visible;
    (void)earlyReturnAllowed;      /* the FMU never returns early (mightReturnEarlyFromDoStep = false) */
    (void)requiredIntermediateVariables;
    (void)intermediateUpdate;      /* providesIntermediateUpdate = false: never called */
    if (eventModeUsed || nRequiredIntermediateVariables > 0) {
        Instance probe;
        memset(&probe, 0, sizeof probe);
        probe.logger = logMessage;
        probe.environment = instanceEnvironment;
        probe.log_enabled[LOG_ERROR] = 1;
        LOG_ERROR_MSG(&probe, "fmi3InstantiateCoSimulation: %s", eventModeUsed
                      ? "eventModeUsed = true refused: this FMU has no event mode in Co-Simulation (hasEventMode = false)"
                      : "requiredIntermediateVariables refused: providesIntermediateUpdate = false");
        return NULL;
    }
    return instantiate(instanceName, instantiationToken, 1, loggingOn, instanceEnvironment, logMessage,
                       "fmi3InstantiateCoSimulation");
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    Instance probe;
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    memset(&probe, 0, sizeof probe);
    probe.logger = logMessage;
    probe.environment = instanceEnvironment;
    probe.log_enabled[LOG_ERROR] = 1;
    LOG_ERROR_MSG(&probe, "fmi3InstantiateScheduledExecution: this FMU provides Model Exchange and Co-Simulation only");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) {
    Instance *inst = (Instance *)instance;
    if (!inst) return;
    free(inst->instance_name);
    free(inst);
}

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    Instance *inst = (Instance *)instance;
    int chosen[N_LOG_CATEGORIES] = {0};
    if (!call_allowed(inst, CALL_SET_DEBUG_LOGGING)) return fmi3Error;
    if (nCategories > 0 && null_argument(inst, "fmi3SetDebugLogging", "categories", categories)) return fmi3Error;
    for (size_t i = 0; i < nCategories; i++) {
        int found = -1;
        for (int k = 0; k < N_LOG_CATEGORIES; k++)
            if (categories[i] && strcmp(categories[i], log_category_names[k]) == 0) found = k;
        if (found < 0) {
            LOG_ERROR_MSG(inst, "fmi3SetDebugLogging: unknown log category '%s' (known: logEvents, logStatusWarning, "
                          "logStatusError, logStatusFatal, logAll); nothing changed", categories[i] ? categories[i] : "(null)");
            return fmi3Error;
        }
        chosen[found] = 1;
    }
    for (int k = 0; k < N_LOG_CATEGORIES; k++)
        if (nCategories == 0 || chosen[k]) inst->log_enabled[k] = loggingOn ? 1 : 0;
    return fmi3OK;
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    Instance *inst = (Instance *)instance;
    (void)toleranceDefined; /* the models integrate with fixed steps */
    (void)tolerance;
    if (!call_allowed(inst, CALL_ENTER_INIT)) return fmi3Error;
    if (!isfinite(startTime)) {
        LOG_ERROR_MSG(inst, "fmi3EnterInitializationMode: startTime %g is not finite", startTime);
        return fmi3Error;
    }
    if (stopTimeDefined && !(stopTime >= startTime && isfinite(stopTime))) {
        LOG_ERROR_MSG(inst, "fmi3EnterInitializationMode: stopTime %.17g must be finite and >= startTime %.17g",
                      stopTime, startTime);
        return fmi3Error;
    }
    inst->sim.start_time = inst->sim.time = inst->sim.step_origin = startTime;
    inst->sim.steps_since_origin = 0;
    inst->sim.step_size = 0.0;
    inst->sim.stop_time_defined = stopTimeDefined ? 1 : 0;
    inst->sim.stop_time = stopTimeDefined ? stopTime : 0.0;
    inst->sim.fmi_state = ST_INITIALIZATION;
    inst->sim.values_stale = 1;
    sync_time_variable(inst);
    log_message(inst, fmi3OK, LOG_EVENTS, "initialization mode at t = %.17g", inst->sim.time);
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    Instance *inst = (Instance *)instance;
    char msg[512] = "";
    if (!call_allowed(inst, CALL_EXIT_INIT)) return fmi3Error;
    sync_time_variable(inst);
    if (model_initialize(&inst->sim.model, inst->sim.time, msg, sizeof msg) ||
        model_derivatives(&inst->sim.model, inst->sim.time, msg, sizeof msg))
        return model_failed(inst, "fmi3ExitInitializationMode", msg);
    if (check_computed_values(inst, "fmi3ExitInitializationMode") != fmi3OK) return fmi3Error;
    inst->sim.values_stale = 0;
    /* FMI 3.0 3.2.2 / 4.2.1: ME enters Event Mode, CS without event mode Step Mode */
    inst->sim.fmi_state = inst->is_cs ? ST_STEP : ST_EVENT;
    log_message(inst, fmi3OK, LOG_EVENTS, "initialized at t = %.17g", inst->sim.time);
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    Instance *inst = (Instance *)instance;
    if (!call_allowed(inst, CALL_TERMINATE)) return fmi3Error;
    inst->sim.fmi_state = ST_TERMINATED;
    log_message(inst, fmi3OK, LOG_EVENTS, "terminated at t = %.17g", inst->sim.time);
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    Instance *inst = (Instance *)instance;
    if (!call_allowed(inst, CALL_RESET)) return fmi3Error;
    set_fresh_state(inst); /* as after instantiation, with the start values */
    log_message(inst, fmi3OK, LOG_EVENTS, "reset to the instantiated state with start values");
    return fmi3OK;
}

/* ---- Getting and setting values by value reference -------------------------- */

static const char *type_name(ModelVarType t) {
    return t == MODEL_REAL ? "Float64" : t == MODEL_INTEGER ? "Int32" : "Boolean";
}

/* Does vr exist with the FMI type `wanted` (a ModelVarType, or -1 for a type the model never has)? */
static int check_reference(Instance *inst, const char *function, fmi3ValueReference vr, int wanted,
                           const char *wanted_name) {
    if (vr == time_vr(inst) && inst->independent_vr < 0) {
        if (wanted == MODEL_REAL) return 1;
        LOG_ERROR_MSG(inst, "%s: time (value reference %u) is a Float64 variable, not %s", function, vr, wanted_name);
        return 0;
    }
    if (vr >= MODEL_N_VARIABLES) {
        LOG_ERROR_MSG(inst, "%s: value reference %u does not exist (0 ... %u)", function, vr,
                      inst->independent_vr < 0 ? MODEL_N_VARIABLES : MODEL_N_VARIABLES - 1);
        return 0;
    }
    if ((int)model_variables[vr].type != wanted) {
        LOG_ERROR_MSG(inst, "%s: %s (value reference %u) is a %s variable, not %s", function,
                      model_variables[vr].name, vr, type_name(model_variables[vr].type), wanted_name);
        return 0;
    }
    return 1;
}

/* May variable vr take `value` now? Parameters fixed until initialization ends, tunable ones
 * also in Step and Event Mode; inputs whenever fmi3Set* is allowed, discrete ones not in
 * Continuous-Time Mode; nothing else (FMI 3.0 2.2.8, the state tables of 3.2 and 4.2). */
static int check_settable(Instance *inst, const char *function, fmi3ValueReference vr, double value) {
    const ModelVariable *v;
    unsigned int state = inst->sim.fmi_state;
    if (vr >= MODEL_N_VARIABLES) {
        LOG_ERROR_MSG(inst, "%s: time (value reference %u) is the independent variable and cannot be set", function, vr);
        return 0;
    }
    v = &model_variables[vr];
    if (v->causality == MODEL_PARAMETER) {
        unsigned int allowed = ST_INSTANTIATED | ST_INITIALIZATION;
        if (v->variability == MODEL_TUNABLE) allowed |= ST_STEP | ST_EVENT;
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

/* The common prologue of every accessor: state, arguments, one value per scalar reference. */
static int accessor_ok(Instance *inst, FmiCall call, const char *function, const fmi3ValueReference vr[],
                       size_t nvr, const void *values, size_t nValues) {
    if (!call_allowed(inst, call)) return 0;
    if (nvr == 0) return 1;
    if (null_argument(inst, function, "valueReferences", vr) || null_argument(inst, function, "values", values))
        return 0;
    if (nValues != nvr) {
        LOG_ERROR_MSG(inst, "%s: nValues = %lu for %lu value references; every variable of this FMU is a scalar",
                      function, (unsigned long)nValues, (unsigned long)nvr);
        return 0;
    }
    return 1;
}

/* Set nvr values (read through `value_at`), every one checked before any is written. */
static fmi3Status set_values(Instance *inst, const char *function, const fmi3ValueReference vr[], size_t nvr,
                             ModelVarType type, const void *values, double (*value_at)(const void *, size_t)) {
    for (size_t i = 0; i < nvr; i++)
        if (!check_reference(inst, function, vr[i], (int)type, type_name(type)) ||
            !check_settable(inst, function, vr[i], value_at(values, i)))
            return fmi3Error;
    for (size_t i = 0; i < nvr; i++) *model_value_ptr(&inst->sim.model, vr[i]) = value_at(values, i);
    if (nvr > 0) inst->sim.values_stale = 1;
    return fmi3OK;
}

static double float64_at(const void *v, size_t i) { return ((const fmi3Float64 *)v)[i]; }
static double int32_at(const void *v, size_t i) { return (double)((const fmi3Int32 *)v)[i]; }
static double boolean_at(const void *v, size_t i) { return ((const fmi3Boolean *)v)[i] ? 1.0 : 0.0; }

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Float64 values[], size_t nValues) {
    Instance *inst = (Instance *)instance;
    if (!accessor_ok(inst, CALL_SET, "fmi3SetFloat64", vr, nvr, values, nValues)) return fmi3Error;
    return set_values(inst, "fmi3SetFloat64", vr, nvr, MODEL_REAL, values, float64_at);
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Int32 values[], size_t nValues) {
    Instance *inst = (Instance *)instance;
    if (!accessor_ok(inst, CALL_SET, "fmi3SetInt32", vr, nvr, values, nValues)) return fmi3Error;
    return set_values(inst, "fmi3SetInt32", vr, nvr, MODEL_INTEGER, values, int32_at);
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Boolean values[], size_t nValues) {
    Instance *inst = (Instance *)instance;
    if (!accessor_ok(inst, CALL_SET, "fmi3SetBoolean", vr, nvr, values, nValues)) return fmi3Error;
    return set_values(inst, "fmi3SetBoolean", vr, nvr, MODEL_BOOLEAN, values, boolean_at);
}

/* Read nvr values of `type` after bringing them up to date; never a non-finite one. */
static fmi3Status get_values(Instance *inst, const char *function, const fmi3ValueReference vr[], size_t nvr,
                             ModelVarType type, double out[], size_t chunk) {
    fmi3Status status;
    for (size_t i = 0; i < nvr; i++)
        if (!check_reference(inst, function, vr[i], (int)type, type_name(type))) return fmi3Error;
    status = update_values(inst, function);
    if (status != fmi3OK) return status;
    for (size_t i = 0; i < nvr && i < chunk; i++) {
        double x = vr[i] >= MODEL_N_VARIABLES ? inst->sim.time : *model_value_ptr(&inst->sim.model, vr[i]);
        if (!deliverable(inst, function, vr[i] >= MODEL_N_VARIABLES ? "time" : model_variables[vr[i]].name, x))
            return fmi3Error;
        out[i] = x;
    }
    return fmi3OK;
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Float64 values[], size_t nValues) {
    Instance *inst = (Instance *)instance;
    if (!accessor_ok(inst, CALL_GET, "fmi3GetFloat64", vr, nvr, values, nValues)) return fmi3Error;
    return get_values(inst, "fmi3GetFloat64", vr, nvr, MODEL_REAL, values, nvr);
}

#define GET_CHUNK 64
/* Int32 and Boolean are stored as doubles (model.h): convert in chunks on the stack. */
static fmi3Status get_converted(Instance *inst, const char *function, const fmi3ValueReference vr[], size_t nvr,
                                ModelVarType type, void *values) {
    double buffer[GET_CHUNK];
    for (size_t start = 0; start < nvr; start += GET_CHUNK) {
        size_t n = nvr - start < GET_CHUNK ? nvr - start : GET_CHUNK;
        fmi3Status status = get_values(inst, function, vr + start, n, type, buffer, n);
        if (status != fmi3OK) return status;
        for (size_t i = 0; i < n; i++) {
            if (type == MODEL_BOOLEAN) {
                ((fmi3Boolean *)values)[start + i] = buffer[i] != 0.0;
            } else if (!(buffer[i] >= (double)INT_MIN && buffer[i] <= (double)INT_MAX)) {
                LOG_ERROR_MSG(inst, "%s: %s = %g is outside the range of fmi3Int32", function,
                              model_variables[vr[start + i]].name, buffer[i]);
                return fmi3Error;
            } else {
                ((fmi3Int32 *)values)[start + i] = (fmi3Int32)buffer[i];
            }
        }
    }
    return fmi3OK;
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Int32 values[], size_t nValues) {
    Instance *inst = (Instance *)instance;
    if (!accessor_ok(inst, CALL_GET, "fmi3GetInt32", vr, nvr, values, nValues)) return fmi3Error;
    return get_converted(inst, "fmi3GetInt32", vr, nvr, MODEL_INTEGER, values);
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Boolean values[], size_t nValues) {
    Instance *inst = (Instance *)instance;
    if (!accessor_ok(inst, CALL_GET, "fmi3GetBoolean", vr, nvr, values, nValues)) return fmi3Error;
    return get_converted(inst, "fmi3GetBoolean", vr, nvr, MODEL_BOOLEAN, values);
}

/* Accessors of the types no table has: the call is legal, any value reference is not. */
static fmi3Status no_such_type(fmi3Instance instance, FmiCall call, const char *function, const char *type,
                               const fmi3ValueReference vr[], size_t nvr) {
    Instance *inst = (Instance *)instance;
    if (!call_allowed(inst, call)) return fmi3Error;
    if (nvr == 0) return fmi3OK;
    if (null_argument(inst, function, "valueReferences", vr)) return fmi3Error;
    check_reference(inst, function, vr[0], -1, type);
    return fmi3Error;
}

#define NO_SUCH_GETTER(T, CT)                                                                                   \
    fmi3Status fmi3Get##T(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, CT values[],       \
                          size_t nValues) {                                                                    \
        (void)values; (void)nValues;                                                                           \
        return no_such_type(instance, CALL_GET, "fmi3Get" #T, #T, vr, nvr);                                    \
    }                                                                                                          \
    fmi3Status fmi3Set##T(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const CT values[], \
                          size_t nValues) {                                                                    \
        (void)values; (void)nValues;                                                                           \
        return no_such_type(instance, CALL_SET, "fmi3Set" #T, #T, vr, nvr);                                    \
    }
NO_SUCH_GETTER(Float32, fmi3Float32)
NO_SUCH_GETTER(Int8, fmi3Int8)
NO_SUCH_GETTER(UInt8, fmi3UInt8)
NO_SUCH_GETTER(Int16, fmi3Int16)
NO_SUCH_GETTER(UInt16, fmi3UInt16)
NO_SUCH_GETTER(UInt32, fmi3UInt32)
NO_SUCH_GETTER(Int64, fmi3Int64)
NO_SUCH_GETTER(UInt64, fmi3UInt64)

fmi3Status fmi3GetString(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3String values[],
                         size_t nValues) {
    (void)values; (void)nValues;
    return no_such_type(instance, CALL_GET, "fmi3GetString", "String", vr, nvr);
}

fmi3Status fmi3SetString(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3String values[],
                         size_t nValues) {
    (void)values; (void)nValues;
    return no_such_type(instance, CALL_SET, "fmi3SetString", "String", vr, nvr);
}

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, size_t valueSizes[],
                         fmi3Binary values[], size_t nValues) {
    (void)valueSizes; (void)values; (void)nValues;
    return no_such_type(instance, CALL_GET, "fmi3GetBinary", "Binary", vr, nvr);
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const size_t valueSizes[],
                         const fmi3Binary values[], size_t nValues) {
    (void)valueSizes; (void)values; (void)nValues;
    return no_such_type(instance, CALL_SET, "fmi3SetBinary", "Binary", vr, nvr);
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Clock values[]) {
    (void)values;
    return no_such_type(instance, CALL_GET, "fmi3GetClock", "Clock", vr, nvr);
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Clock values[]) {
    (void)values;
    return no_such_type(instance, CALL_SET, "fmi3SetClock", "Clock", vr, nvr);
}

/* ---- Functions this FMU does not provide (capability false, or no clocks) --- */

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference,
                                               size_t *nDependencies) {
    (void)valueReference; (void)nDependencies;
    return unsupported(instance, "fmi3GetNumberOfVariableDependencies", "providesPerElementDependencies = false");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) {
    (void)dependent; (void)elementIndicesOfDependent; (void)independents; (void)elementIndicesOfIndependents;
    (void)dependencyKinds; (void)nDependencies;
    return unsupported(instance, "fmi3GetVariableDependencies", "providesPerElementDependencies = false");
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    return unsupported(instance, "fmi3EnterConfigurationMode", "the FMU has no structural parameters");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    return unsupported(instance, "fmi3ExitConfigurationMode", "the FMU has no structural parameters");
}

#define NO_CLOCKS "the FMU has no clocks"
fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                  fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[]) {
    (void)vr; (void)nvr; (void)intervals; (void)qualifiers;
    return unsupported(instance, "fmi3GetIntervalDecimal", NO_CLOCKS);
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                   fmi3UInt64 counters[], fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions; (void)qualifiers;
    return unsupported(instance, "fmi3GetIntervalFraction", NO_CLOCKS);
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 shifts[]) {
    (void)vr; (void)nvr; (void)shifts;
    return unsupported(instance, "fmi3GetShiftDecimal", NO_CLOCKS);
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return unsupported(instance, "fmi3GetShiftFraction", NO_CLOCKS);
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                  const fmi3Float64 intervals[]) {
    (void)vr; (void)nvr; (void)intervals;
    return unsupported(instance, "fmi3SetIntervalDecimal", NO_CLOCKS);
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                   const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return unsupported(instance, "fmi3SetIntervalFraction", NO_CLOCKS);
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                               const fmi3Float64 shifts[]) {
    (void)vr; (void)nvr; (void)shifts;
    return unsupported(instance, "fmi3SetShiftDecimal", NO_CLOCKS);
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return unsupported(instance, "fmi3SetShiftFraction", NO_CLOCKS);
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    return unsupported(instance, "fmi3EvaluateDiscreteStates", "providesEvaluateDiscreteStates = false");
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    (void)clockReference; (void)activationTime;
    return unsupported(instance, "fmi3ActivateModelPartition", "no Scheduled Execution");
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                    const fmi3Int32 orders[], fmi3Float64 values[], size_t nValues) {
    Instance *inst = (Instance *)instance;
    (void)vr; (void)orders; (void)values; (void)nValues;
    if (!call_allowed(inst, CALL_GET_OUTPUT_DERIVATIVES)) return fmi3Error;
    if (nvr == 0) return fmi3OK;
    LOG_ERROR_MSG(inst, "fmi3GetOutputDerivatives: not provided (maxOutputDerivativeOrder = 0)");
    return fmi3Error;
}

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    Instance *inst = (Instance *)instance;
    call_allowed(inst, CALL_ENTER_STEP_MODE); /* never allowed: no event mode in Co-Simulation */
    return fmi3Error;
}

/* ---- FMU state: a copy of SimulationState ---------------------------------- */

/* A state handed in (fmi3SetFMUState) or read from bytes (fmi3DeserializeFMUState) is
 * checked as start values are before it becomes the instance: one FMI state this
 * interface can be in, finite times on the t0 + n*h grid (CS), every parameter and input
 * within its table range, every value finite. Logs the first problem and returns 0. */
static int check_restored_state(Instance *inst, const char *function, const SimulationState *s) {
    const unsigned int possible = inst->is_cs ? ST_CS_STATES : ST_ME_STATES;
    const double times[5] = {s->time, s->start_time, s->stop_time, s->step_origin, s->step_size};
    static const char *const time_names[5] = {"time", "startTime", "stopTime", "step origin", "step size"};
    char name[256];
    double bad;
    if (s->fmi_state == 0 || (s->fmi_state & (s->fmi_state - 1)) || !(s->fmi_state & possible)) {
        LOG_ERROR_MSG(inst, "%s: the state was saved in FMI state %s (0x%x), which a restored %s instance cannot be in",
                      function, state_name(s->fmi_state), s->fmi_state, inst->is_cs ? "Co-Simulation" : "Model Exchange");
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
        LOG_ERROR_MSG(inst, "%s: the state's experiment settings are inconsistent", function);
        return 0;
    }
    if (inst->is_cs) {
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
        if (settable && !(x >= v->min && x <= v->max)) {
            LOG_ERROR_MSG(inst, "%s: the state holds %s = %.17g, refused: out of range (allowed: %g ... %g)",
                          function, v->name, x, v->min, v->max);
            return 0;
        }
        if ((v->type == MODEL_INTEGER && !(x == floor(x) && x >= (double)INT_MIN && x <= (double)INT_MAX)) ||
            (v->type == MODEL_BOOLEAN && x != 0.0 && x != 1.0)) {
            LOG_ERROR_MSG(inst, "%s: the state holds %s = %.17g, refused: not a%s value", function, v->name, x,
                          v->type == MODEL_INTEGER ? " whole fmi3Int32" : "n fmi3Boolean (0 or 1)");
            return 0;
        }
    }
    if (find_non_finite(&s->model, name, sizeof name, &bad)) {
        LOG_ERROR_MSG(inst, "%s: the state holds %s = %g, refused: not a finite number", function, name, bad);
        return 0;
    }
    return 1;
}

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    Instance *inst = (Instance *)instance;
    SimulationState *copy;
    if (!call_allowed(inst, CALL_FMU_STATE)) return fmi3Error;
    if (null_argument(inst, "fmi3GetFMUState", "FMUState", FMUState)) return fmi3Error;
    copy = (SimulationState *)*FMUState; /* a state handed back in is overwritten (FMI 3.0 2.2.7.4) */
    if (!copy) copy = (SimulationState *)malloc(sizeof *copy);
    if (!copy) {
        LOG_FATAL_MSG(inst, "fmi3GetFMUState: out of memory");
        return fmi3Error;
    }
    *copy = inst->sim;
    *FMUState = copy;
    return fmi3OK;
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    Instance *inst = (Instance *)instance;
    if (!call_allowed(inst, CALL_FMU_STATE)) return fmi3Error;
    if (null_argument(inst, "fmi3SetFMUState", "FMUState", FMUState)) return fmi3Error;
    if (!check_restored_state(inst, "fmi3SetFMUState", (const SimulationState *)FMUState)) return fmi3Error;
    inst->sim = *(const SimulationState *)FMUState;
    inst->end_requested = 0;
    sync_time_variable(inst);
    log_message(inst, fmi3OK, LOG_EVENTS, "FMU state restored: t = %.17g, state %s", inst->sim.time,
                state_name(inst->sim.fmi_state));
    if (inst->sim.fmi_state == ST_ERROR)
        log_message(inst, fmi3Warning, LOG_WARNING, "fmi3SetFMUState: the state was saved in the error state, so the "
                    "instance is in the error state again (restart from a state saved before the failure, or fmi3Reset)");
    return inst->sim.fmi_state == ST_ERROR ? fmi3Warning : fmi3OK;
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    Instance *inst = (Instance *)instance;
    if (!call_allowed(inst, CALL_FMU_STATE)) return fmi3Error;
    if (!FMUState || !*FMUState) return fmi3OK;
    free(*FMUState);
    *FMUState = NULL;
    return fmi3OK;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size) {
    Instance *inst = (Instance *)instance;
    (void)FMUState;
    if (!call_allowed(inst, CALL_FMU_STATE)) return fmi3Error;
    if (null_argument(inst, "fmi3SerializedFMUStateSize", "size", size)) return fmi3Error;
    *size = sizeof(SerialHeader) + sizeof(SimulationState);
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                 size_t size) {
    Instance *inst = (Instance *)instance;
    SerialHeader header;
    if (!call_allowed(inst, CALL_FMU_STATE)) return fmi3Error;
    if (null_argument(inst, "fmi3SerializeFMUState", "FMUState", FMUState) ||
        null_argument(inst, "fmi3SerializeFMUState", "serializedState", serializedState))
        return fmi3Error;
    if (size < sizeof header + sizeof(SimulationState)) {
        LOG_ERROR_MSG(inst, "fmi3SerializeFMUState: buffer of %lu bytes is too small (need %lu)", (unsigned long)size,
                      (unsigned long)(sizeof header + sizeof(SimulationState)));
        return fmi3Error;
    }
    memset(&header, 0, sizeof header);
    memcpy(header.magic, SERIAL_MAGIC, sizeof SERIAL_MAGIC);
    header.format = SERIAL_FORMAT;
    header.state_size = (unsigned int)sizeof(SimulationState);
    strncpy(header.token, MODEL_GUID, sizeof header.token - 1);
    header.checksum = fnv1a(FMUState, sizeof(SimulationState));
    memcpy(serializedState, &header, sizeof header);
    memcpy(serializedState + sizeof header, FMUState, sizeof(SimulationState));
    return fmi3OK;
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState) {
    static const char *const function = "fmi3DeserializeFMUState";
    Instance *inst = (Instance *)instance;
    SerialHeader header;
    SimulationState restored, *copy; /* an aligned copy: the bytes may sit anywhere */
    if (!call_allowed(inst, CALL_FMU_STATE)) return fmi3Error;
    if (null_argument(inst, function, "serializedState", serializedState) ||
        null_argument(inst, function, "FMUState", FMUState))
        return fmi3Error;
    if (size != sizeof header + sizeof(SimulationState)) {
        LOG_ERROR_MSG(inst, "%s: %lu bytes is not a state of this FMU (expected %lu)", function, (unsigned long)size,
                      (unsigned long)(sizeof header + sizeof(SimulationState)));
        return fmi3Error;
    }
    memcpy(&header, serializedState, sizeof header);
    if (memcmp(header.magic, SERIAL_MAGIC, sizeof SERIAL_MAGIC) != 0 || header.format != SERIAL_FORMAT ||
        header.state_size != sizeof(SimulationState)) {
        LOG_ERROR_MSG(inst, "%s: bytes are not a serialized FMI 3.0 state of format %u", function, SERIAL_FORMAT);
        return fmi3Error;
    }
    header.token[sizeof header.token - 1] = '\0';
    if (strcmp(header.token, MODEL_GUID) != 0) {
        LOG_ERROR_MSG(inst, "%s: state was saved by the FMU with token %s, this is %s", function, header.token, MODEL_GUID);
        return fmi3Error;
    }
    if (fnv1a(serializedState + sizeof header, sizeof(SimulationState)) != header.checksum) {
        LOG_ERROR_MSG(inst, "%s: checksum mismatch: the serialized state is damaged", function);
        return fmi3Error;
    }
    memcpy(&restored, serializedState + sizeof header, sizeof restored);
    if (!check_restored_state(inst, function, &restored)) return fmi3Error;
    copy = (SimulationState *)*FMUState;
    if (!copy) copy = (SimulationState *)malloc(sizeof *copy);
    if (!copy) {
        LOG_FATAL_MSG(inst, "%s: out of memory", function);
        return fmi3Error;
    }
    *copy = restored;
    *FMUState = copy;
    return fmi3OK;
}

/* ---- Partial derivatives (FMI 3.0 2.2.12) ----------------------------------- */

#if HAVE_DERIVATIVES
/* A known of a partial derivative: a continuous state or an input (FMI 3.0 2.2.12). */
static int is_state_or_input(unsigned int vr) {
    if (model_variables[vr].causality == MODEL_INPUT) return 1;
#if MODEL_N_STATES > 0
    for (int i = 0; i < MODEL_N_STATES; i++)
        if (model_state_offsets[i] == model_variables[vr].offset) return 1;
#endif
    return 0;
}

/* Arguments of both derivative functions: lengths (scalars: one seed per known for the
 * directional, one per unknown for the adjoint) and value references of the table. */
static int derivative_arguments_ok(Instance *inst, const char *function, const fmi3ValueReference unknowns[],
                                   size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns,
                                   const fmi3Float64 seed[], size_t nSeed, const fmi3Float64 sensitivity[],
                                   size_t nSensitivity, size_t want_seed, size_t want_sensitivity) {
    if (!call_allowed(inst, CALL_DERIVATIVE)) return 0;
    if (nSeed != want_seed || nSensitivity != want_sensitivity) {
        LOG_ERROR_MSG(inst, "%s: nSeed = %lu and nSensitivity = %lu for %lu unknowns and %lu knowns (expected %lu and "
                      "%lu: every variable is a scalar)", function, (unsigned long)nSeed, (unsigned long)nSensitivity,
                      (unsigned long)nUnknowns, (unsigned long)nKnowns, (unsigned long)want_seed,
                      (unsigned long)want_sensitivity);
        return 0;
    }
    if ((nUnknowns && (null_argument(inst, function, "unknowns", unknowns))) ||
        (nKnowns && null_argument(inst, function, "knowns", knowns)) ||
        (nSeed && null_argument(inst, function, "seed", seed)) ||
        (nSensitivity && null_argument(inst, function, "sensitivity", sensitivity)))
        return 0;
    for (size_t i = 0; i < nUnknowns + nKnowns; i++) {
        fmi3ValueReference vr = i < nUnknowns ? unknowns[i] : knowns[i - nUnknowns];
        if (vr >= MODEL_N_VARIABLES || model_variables[vr].type != MODEL_REAL) {
            LOG_ERROR_MSG(inst, "%s: value reference %u is no Float64 variable of the model's table (0 ... %u)",
                          function, vr, MODEL_N_VARIABLES - 1);
            return 0;
        }
        if (i >= nUnknowns && !is_state_or_input(vr)) {
            LOG_ERROR_MSG(inst, "%s: the known %s (value reference %u) is neither a continuous state nor an input",
                          function, model_variables[vr].name, vr);
            return 0;
        }
    }
    return update_values(inst, function) == fmi3OK;
}

static fmi3Status derivative_failed(Instance *inst, const char *function) {
    LOG_ERROR_MSG(inst, "%s: the model could not compute the partial derivatives at t = %.17g", function, inst->sim.time);
    return fmi3Error;
}
#endif

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                        size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
#if HAVE_DERIVATIVES
    static const char *const function = "fmi3GetDirectionalDerivative";
    Instance *inst = (Instance *)instance;
    if (!derivative_arguments_ok(inst, function, unknowns, nUnknowns, knowns, nKnowns, seed, nSeed, sensitivity,
                                 nSensitivity, nKnowns, nUnknowns))
        return fmi3Error;
    if (nUnknowns == 0) return fmi3OK;
    /* sensitivity = J seed, J = d(unknowns)/d(knowns) at the current state */
    if (model_directional_derivative(&inst->sim.model, unknowns, nUnknowns, knowns, nKnowns, seed, sensitivity))
        return derivative_failed(inst, function);
    for (size_t i = 0; i < nUnknowns; i++)
        if (!deliverable(inst, function, "a directional derivative", sensitivity[i])) return fmi3Error;
    return fmi3OK;
#else
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity;
    (void)nSensitivity;
    return unsupported(instance, "fmi3GetDirectionalDerivative", "providesDirectionalDerivatives = false");
#endif
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                    size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
#if HAVE_DERIVATIVES
    static const char *const function = "fmi3GetAdjointDerivative";
    Instance *inst = (Instance *)instance;
    double *column;
    const double one = 1.0;
    if (!derivative_arguments_ok(inst, function, unknowns, nUnknowns, knowns, nKnowns, seed, nSeed, sensitivity,
                                 nSensitivity, nUnknowns, nKnowns))
        return fmi3Error;
    if (nKnowns == 0) return fmi3OK;
    column = (double *)malloc((nUnknowns ? nUnknowns : 1) * sizeof *column);
    if (!column) {
        LOG_FATAL_MSG(inst, "%s: out of memory", function);
        return fmi3Error;
    }
    /* sensitivity^T = seed^T J: entry j is seed . (column j of J), the tangent of e_j */
    for (size_t j = 0; j < nKnowns; j++) {
        double sum = 0.0;
        if (nUnknowns && model_directional_derivative(&inst->sim.model, unknowns, nUnknowns, &knowns[j], 1, &one,
                                                      column)) {
            free(column);
            return derivative_failed(inst, function);
        }
        for (size_t i = 0; i < nUnknowns; i++) sum += seed[i] * column[i];
        sensitivity[j] = sum;
    }
    free(column);
    for (size_t j = 0; j < nKnowns; j++)
        if (!deliverable(inst, function, "an adjoint derivative", sensitivity[j])) return fmi3Error;
    return fmi3OK;
#else
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity;
    (void)nSensitivity;
    return unsupported(instance, "fmi3GetAdjointDerivative", "providesAdjointDerivatives = false");
#endif
}

/* ---- Model Exchange --------------------------------------------------------- */

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    Instance *inst = (Instance *)instance;
    if (!call_allowed(inst, CALL_ENTER_EVENT_MODE)) return fmi3Error;
    inst->sim.fmi_state = ST_EVENT;
    return fmi3OK;
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    Instance *inst = (Instance *)instance;
    if (!call_allowed(inst, CALL_UPDATE_DISCRETE)) return fmi3Error;
    /* No discrete states, no time events, no state events: the iteration has converged.
     * The out-arguments may be NULL when the importer does not want them (FMI 3.0 3.2.2). */
    if (discreteStatesNeedUpdate) *discreteStatesNeedUpdate = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (nominalsOfContinuousStatesChanged) *nominalsOfContinuousStatesChanged = fmi3False;
    if (valuesOfContinuousStatesChanged) *valuesOfContinuousStatesChanged = fmi3False;
    if (nextEventTimeDefined) *nextEventTimeDefined = fmi3False;
    if (nextEventTime) *nextEventTime = 0.0;
    return fmi3OK;
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    Instance *inst = (Instance *)instance;
    if (!call_allowed(inst, CALL_ENTER_CONTINUOUS_TIME)) return fmi3Error;
    inst->sim.fmi_state = ST_CONTINUOUS_TIME;
    return fmi3OK;
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation) {
    Instance *inst = (Instance *)instance;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!call_allowed(inst, CALL_COMPLETED_INTEGRATOR_STEP)) return fmi3Error;
    if (null_argument(inst, "fmi3CompletedIntegratorStep", "enterEventMode", enterEventMode) ||
        null_argument(inst, "fmi3CompletedIntegratorStep", "terminateSimulation", terminateSimulation))
        return fmi3Error;
    *enterEventMode = fmi3False;
    *terminateSimulation = fmi3False;
    return fmi3OK;
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    Instance *inst = (Instance *)instance;
    if (!call_allowed(inst, CALL_SET_TIME)) return fmi3Error;
    if (!isfinite(time)) {
        LOG_ERROR_MSG(inst, "fmi3SetTime: time %g is not finite", time);
        return fmi3Error;
    }
    inst->sim.time = time;
    inst->sim.values_stale = 1;
    return fmi3OK;
}

static int check_count(Instance *inst, const char *function, size_t n, size_t want, const char *what) {
    if (n == want) return 1;
    LOG_ERROR_MSG(inst, "%s: got %lu %s, this model has %lu", function, (unsigned long)n, what, (unsigned long)want);
    return 0;
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 x[], size_t nx) {
    Instance *inst = (Instance *)instance;
    if (!call_allowed(inst, CALL_SET_CONTINUOUS_STATES)) return fmi3Error;
    if (!check_count(inst, "fmi3SetContinuousStates", nx, MODEL_N_STATES, "states")) return fmi3Error;
#if MODEL_N_STATES > 0
    if (null_argument(inst, "fmi3SetContinuousStates", "continuousStates", x)) return fmi3Error;
    for (size_t i = 0; i < nx; i++) {
        if (!isfinite(x[i])) {
            LOG_ERROR_MSG(inst, "fmi3SetContinuousStates: state %lu is %g, not a finite number", (unsigned long)i, x[i]);
            return fmi3Error;
        }
    }
    for (size_t i = 0; i < nx; i++)
        *(double *)((char *)&inst->sim.model + model_state_offsets[i]) = x[i];
    inst->sim.values_stale = 1;
#else
    (void)x;
#endif
    return fmi3OK;
}

/* Copy the states (or their derivatives, at `offsets`) out after bringing them up to date. */
static fmi3Status get_state_vector(Instance *inst, FmiCall call, const char *function, double out[], size_t nx,
                                   int derivatives) {
    fmi3Status status;
    if (!call_allowed(inst, call)) return fmi3Error;
    if (!check_count(inst, function, nx, MODEL_N_STATES, "states")) return fmi3Error;
    if (nx > 0 && null_argument(inst, function, "values", out)) return fmi3Error;
    status = update_values(inst, function); /* in initialization mode the states come from the parameters */
    if (status != fmi3OK) return status;
#if MODEL_N_STATES > 0
    for (size_t i = 0; i < nx; i++) {
        out[i] = field_value(&inst->sim.model, derivatives ? model_derivative_offsets[i] : model_state_offsets[i]);
        if (!deliverable(inst, function, derivatives ? "a derivative" : "a continuous state", out[i])) return fmi3Error;
    }
#else
    (void)derivatives;
#endif
    return fmi3OK;
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[], size_t nx) {
    return get_state_vector((Instance *)instance, CALL_GET_DERIVATIVES, "fmi3GetContinuousStateDerivatives",
                            derivatives, nx, 1);
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 x[], size_t nx) {
    return get_state_vector((Instance *)instance, CALL_GET_CONTINUOUS_STATES, "fmi3GetContinuousStates", x, nx, 0);
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t ni) {
    Instance *inst = (Instance *)instance;
    (void)eventIndicators;
    if (!call_allowed(inst, CALL_GET_EVENT_INDICATORS)) return fmi3Error;
    return check_count(inst, "fmi3GetEventIndicators", ni, 0, "event indicators") ? fmi3OK : fmi3Error;
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[], size_t nx) {
    Instance *inst = (Instance *)instance;
    if (!call_allowed(inst, CALL_GET_NOMINALS)) return fmi3Error;
    if (!check_count(inst, "fmi3GetNominalsOfContinuousStates", nx, MODEL_N_STATES, "states")) return fmi3Error;
    if (nx > 0 && null_argument(inst, "fmi3GetNominalsOfContinuousStates", "nominals", nominals)) return fmi3Error;
#if MODEL_N_STATES > 0
    for (size_t i = 0; i < nx; i++) nominals[i] = model_state_nominals[i];
#endif
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators) {
    Instance *inst = (Instance *)instance;
    if (!call_allowed(inst, CALL_GET_NUMBERS)) return fmi3Error;
    if (null_argument(inst, "fmi3GetNumberOfEventIndicators", "nEventIndicators", nEventIndicators)) return fmi3Error;
    *nEventIndicators = 0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates) {
    Instance *inst = (Instance *)instance;
    if (!call_allowed(inst, CALL_GET_NUMBERS)) return fmi3Error;
    if (null_argument(inst, "fmi3GetNumberOfContinuousStates", "nContinuousStates", nContinuousStates)) return fmi3Error;
    *nContinuousStates = MODEL_N_STATES;
    return fmi3OK;
}

/* ---- Co-Simulation ---------------------------------------------------------- */

/* The time a step of h from the current time ends at (t = t0 + n*h while h stays the same,
 * so time does not drift by accumulated rounding); 0 and a logged reason if refused. */
static int step_end(Instance *inst, double t, double h, double *t_new, int *same_h) {
    SimulationState *sim = &inst->sim;
    double tolerance, t_end;
    if (!(h > 0.0) || !isfinite(h)) {
        LOG_ERROR_MSG(inst, "fmi3DoStep: communicationStepSize %g must be a finite number > 0", h);
        return 0;
    }
    /* importers compute communication points in their own arithmetic: accept rounding */
    tolerance = 1e-6 * h + 16.0 * DBL_EPSILON * fabs(sim->time);
    if (!isfinite(t) || fabs(t - sim->time) > tolerance) {
        LOG_ERROR_MSG(inst, "fmi3DoStep: currentCommunicationPoint %.17g is not the FMU's current time %.17g", t,
                      sim->time);
        return 0;
    }
    t_end = sim->time + h;
    if (sim->stop_time_defined && t_end > sim->stop_time + tolerance) {
        LOG_ERROR_MSG(inst, "fmi3DoStep: step to t = %.17g would pass stopTime %.17g", t_end, sim->stop_time);
        return 0;
    }
    *same_h = h == sim->step_size && sim->steps_since_origin < ULLONG_MAX;
    *t_new = *same_h ? sim->step_origin + (double)(sim->steps_since_origin + 1) * sim->step_size : t_end;
    if (!isfinite(t_end) || !isfinite(*t_new) || !(*t_new > sim->time)) {
        LOG_ERROR_MSG(inst, "fmi3DoStep: a step of %.17g s from t = %.17g ends at t = %.17g: not a finite time after "
                      "the current one", h, sim->time, *t_new);
        return 0;
    }
    return 1;
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentCommunicationPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime) {
    Instance *inst = (Instance *)instance;
    SimulationState *sim;
    char msg[512] = "";
    double t_new;
    int same_h, rc;
    (void)noSetFMUStatePriorToCurrentCommunicationPoint;
    if (!call_allowed(inst, CALL_DO_STEP)) return fmi3Error;
    if (null_argument(inst, "fmi3DoStep", "eventHandlingNeeded", eventHandlingNeeded) ||
        null_argument(inst, "fmi3DoStep", "terminateSimulation", terminateSimulation) ||
        null_argument(inst, "fmi3DoStep", "earlyReturn", earlyReturn) ||
        null_argument(inst, "fmi3DoStep", "lastSuccessfulTime", lastSuccessfulTime))
        return fmi3Error;
    sim = &inst->sim;
    *eventHandlingNeeded = fmi3False; /* never: no event mode in Co-Simulation */
    *earlyReturn = fmi3False;         /* never: mightReturnEarlyFromDoStep = false */
    *terminateSimulation = fmi3False;
    *lastSuccessfulTime = sim->time;
    if (!step_end(inst, currentCommunicationPoint, communicationStepSize, &t_new, &same_h)) return fmi3Error;
    rc = model_do_step(&sim->model, sim->time, communicationStepSize, msg, sizeof msg);
    if (rc == MODEL_STEP_ENDED || rc == MODEL_STEP_REFUSED) {
        /* the model took no part of the step (model.h): t is the last successful time */
        inst->end_requested = rc == MODEL_STEP_ENDED;
        *terminateSimulation = inst->end_requested ? fmi3True : fmi3False;
        log_message(inst, fmi3Discard, LOG_WARNING, "fmi3DoStep from t = %.17g (h = %.17g): %s%s%s", sim->time,
                    communicationStepSize, rc == MODEL_STEP_ENDED ? "the model ended the simulation"
                    : "the model refused this step size", msg[0] ? ": " : "", msg);
        return fmi3Discard;
    }
    if (rc) return model_failed(inst, "fmi3DoStep", msg);
    if (check_computed_values(inst, "fmi3DoStep") != fmi3OK) return fmi3Error;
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
    *lastSuccessfulTime = sim->time;
    return fmi3OK;
}
