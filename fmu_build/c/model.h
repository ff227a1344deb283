/* The contract between the generic FMI 2.0 layer (fmi2_layer.c) and a model.
 *
 * A model is plain C99 with no FMI types in it. It provides:
 *   - a struct type ModelData holding everything the model is: parameters,
 *     inputs, outputs, states, derivatives, locals — every one a double
 *     (Integer and Boolean variables are stored as doubles too) and no
 *     pointers, so that an FMU state is a memcpy and serialises as bytes;
 *   - the three functions declared below.
 * Everything else — value references, names, start values, ranges, which
 * fields are states and derivatives — comes from the model's variable table
 * (a TOML file), from which fmu_build generates model_table.h/.c and
 * modelDescription.xml. Adding a variable is one entry in that table.
 */
#ifndef HYDROCOSIM_MODEL_H
#define HYDROCOSIM_MODEL_H

#include <stddef.h>
#include "model_config.h" /* generated: MODEL_IDENTIFIER, MODEL_HEADER include,
                              MODEL_N_VARIABLES, MODEL_N_STATES,
                              MODEL_N_INPUT_DERIVATIVES */

typedef enum { MODEL_REAL = 0, MODEL_INTEGER = 1, MODEL_BOOLEAN = 2 } ModelVarType;

typedef enum {
    MODEL_PARAMETER = 0,
    MODEL_CALCULATED_PARAMETER = 1,
    MODEL_INPUT = 2,
    MODEL_OUTPUT = 3,
    MODEL_LOCAL = 4,
    MODEL_INDEPENDENT = 5
} ModelCausality;

typedef enum {
    MODEL_CONSTANT = 0,
    MODEL_FIXED = 1,
    MODEL_TUNABLE = 2,
    MODEL_DISCRETE = 3,
    MODEL_CONTINUOUS = 4
} ModelVariability;

/* One row of the variable table. The value reference is the row index. */
typedef struct {
    const char *name;
    ModelVarType type;
    ModelCausality causality;
    ModelVariability variability;
    size_t offset;   /* offsetof(ModelData, field) */
    double start;
    double min;      /* -HUGE_VAL when unbounded */
    double max;      /* +HUGE_VAL when unbounded */
} ModelVariable;

/* Generated from the variable table (model_table.c). The GUID (FMI 2.0) or instantiation
   token (FMI 3.0) lives there too, with the start values it depends on, so that no other
   translation unit changes when only start values do (fmu_build.compile caches objects). */
extern const char model_guid[];
#define MODEL_GUID model_guid
extern const ModelVariable model_variables[MODEL_N_VARIABLES];
#if MODEL_N_STATES > 0
extern const size_t model_state_offsets[MODEL_N_STATES];      /* offsetof of each state */
extern const size_t model_derivative_offsets[MODEL_N_STATES]; /* offsetof of its derivative */
extern const double model_state_nominals[MODEL_N_STATES];     /* nominal magnitude (table key 'nominal', default 1) */
#endif

/* Inputs that accept a first time-derivative (table key 'derivative_field'):
 * fmi2SetRealInputDerivatives with order 1 stores it at offset, where the
 * model's doStep reads it (FMI 2.0.4 4.2.1, canInterpolateInputs). The field
 * starts at 0 (model_set_start_values zeroes ModelData) and keeps its value
 * until set again or reset. */
typedef struct {
    unsigned int vr;  /* the input's value reference */
    size_t offset;   /* offsetof(ModelData, derivative field) */
} ModelInputDerivative;
#if MODEL_N_INPUT_DERIVATIVES > 0
extern const ModelInputDerivative model_input_derivatives[MODEL_N_INPUT_DERIVATIVES]; /* generated */
#endif

/* Sets every variable of m to its start value (generated). */
void model_set_start_values(ModelData *m);

/* Access a variable's storage through the table. */
static inline double *model_value_ptr(ModelData *m, unsigned int vr) {
    return (double *)((char *)m + model_variables[vr].offset);
}

/* ---- Written by the model ------------------------------------------------
 * Each returns 0 on success; on failure it returns non-zero (never one of the
 * two codes only model_do_step may answer, below) and writes a one-line
 * reason (naming the variable and the allowed range where that applies) into
 * msg[0..msg_len).
 */

/* Called once when the importer leaves initialization mode, after start
 * values, parameters and initial inputs are set: checks consistency, sets the
 * initial states from the parameters and computes the outputs at t. */
int model_initialize(ModelData *m, double t, char *msg, size_t msg_len);

/* Model Exchange: from the states and inputs stored in m, compute the
 * derivative fields and the outputs at time t. */
int model_derivatives(ModelData *m, double t, char *msg, size_t msg_len);

/* Analytic directional derivative, for models whose generated model_config.h
 * defines MODEL_PROVIDES_DIRECTIONAL_DERIVATIVE 1 (the circuits; the layers call it
 * only then): sensitivity = J·seed, J = ∂(unknowns)/∂(knowns) at the current state,
 * both given by value reference. The knowns must be continuous states or inputs; an
 * unknown may be any variable (a derivative, an output or local, a state or input
 * itself: its seed, a parameter: 0). Returns 0 on success; MODEL_DD_BAD_KNOWN if a
 * known is no state or input, MODEL_DD_BAD_REFERENCE for a value reference out of
 * range, or another non-zero code if the model cannot be evaluated at the state. */
#define MODEL_DD_BAD_KNOWN 2
#define MODEL_DD_BAD_REFERENCE 3
int model_directional_derivative(ModelData *m, const unsigned int vr_unknown[], size_t n_unknown,
                                 const unsigned int vr_known[], size_t n_known,
                                 const double seed[], double sensitivity[]);

/* Co-Simulation: advance the states from t to t + h with the inputs held as
 * the model documents (moving with their derivative fields where the table
 * names them), and leave the outputs at t + h.
 *
 * Besides 0 and a failure, model_do_step may answer one of the two codes
 * below, FMI 2.0.4 4.2.3's fmi2Discard. With either the model takes no part
 * of the step: it leaves m exactly as it was at t (so t is the last
 * successful time) and may write a one-line reason into msg. The layer then
 * returns fmi2Discard and enters stepFailed (4.2.4), where the importer may
 * read values and status, restore an FMU state, terminate, reset or free,
 * but not step. */
#define MODEL_STEP_ENDED 100    /* the model ends the simulation at t: fmi2Terminated is true */
#define MODEL_STEP_REFUSED 101  /* not this step size from t; a shorter step may succeed */
int model_do_step(ModelData *m, double t, double h, char *msg, size_t msg_len);

#endif
