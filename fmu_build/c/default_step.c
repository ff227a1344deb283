/* The default Co-Simulation step, written once over model_derivatives (as the
 * Modelica Reference FMUs' cosimulation.c does): a model whose variable table says
 * `do_step = "default"` writes only its derivatives, and doStep integrates its states
 * by classical RK4 sub-steps.
 *
 * Sub-steps per doStep: the Integer parameter the table names as `substeps`, or
 * ceil(h / the Real parameter it names as `internal_step`), at most
 * DEFAULT_STEP_MAX_SUBSTEPS (a longer step is refused, naming the parameter, so an
 * importer never waits unboundedly). Inputs with a derivative_field move as
 * u_k + du (t - t_k) inside the step (fmi2SetRealInputDerivatives, 0: held); every
 * other input is held. After the step the inputs are the master's values again and
 * the outputs are those at t + h (with the inputs of t + h).
 */
#include <math.h>
#include <stdio.h>
#include <string.h>
#include "model.h"

#if defined(MODEL_DEFAULT_DO_STEP)

#define DEFAULT_STEP_MAX_SUBSTEPS 100000

#define FAIL(...) do { snprintf(msg, msg_len, __VA_ARGS__); return 1; } while (0)

#if MODEL_N_STATES > 0
static double *field_at(ModelData *m, size_t offset) { return (double *)((char *)m + offset); }
#endif

#if MODEL_N_INPUT_DERIVATIVES > 0
/* Interpolable inputs at tau after the step start. */
static void inputs_at(ModelData *m, const double *u0, double tau) {
    for (int k = 0; k < MODEL_N_INPUT_DERIVATIVES; k++)
        *model_value_ptr(m, model_input_derivatives[k].vr) =
            u0[k] + *(const double *)((const char *)m + model_input_derivatives[k].offset) * tau;
}
#endif

int model_do_step(ModelData *m, double t, double h, char *msg, size_t msg_len) {
    if (!(h > 0.0) || !isfinite(h)) FAIL("communication step h = %g s must be > 0 and finite", h);
#if defined(MODEL_SUBSTEPS_VR)
    const double count = *model_value_ptr(m, MODEL_SUBSTEPS_VR);
    if (!(count >= 1.0 && count <= DEFAULT_STEP_MAX_SUBSTEPS))
        FAIL("%s = %g sub-steps per doStep; allowed: 1 ... %d", model_variables[MODEL_SUBSTEPS_VR].name, count,
             DEFAULT_STEP_MAX_SUBSTEPS);
    const long n = (long)count;
#else
    const double internal = *model_value_ptr(m, MODEL_INTERNAL_STEP_VR);
    if (!(internal > 0.0)) FAIL("%s = %g s must be > 0", model_variables[MODEL_INTERNAL_STEP_VR].name, internal);
    const double wanted = ceil(h / internal * (1.0 - 1e-12));
    if (!(wanted <= DEFAULT_STEP_MAX_SUBSTEPS))
        FAIL("communication step h = %g s would take %.3g RK4 sub-steps of %s = %g s (allowed: at most %d per "
             "doStep); use a shorter communication step or a larger %s", h, wanted,
             model_variables[MODEL_INTERNAL_STEP_VR].name, internal, DEFAULT_STEP_MAX_SUBSTEPS,
             model_variables[MODEL_INTERNAL_STEP_VR].name);
    const long n = wanted < 1.0 ? 1 : (long)wanted;
#endif
    const double dt = h / (double)n;
#if MODEL_N_INPUT_DERIVATIVES > 0
    double u0[MODEL_N_INPUT_DERIVATIVES];
    for (int k = 0; k < MODEL_N_INPUT_DERIVATIVES; k++) u0[k] = *model_value_ptr(m, model_input_derivatives[k].vr);
#define INPUTS_AT(tau) inputs_at(m, u0, (tau))
#else
#define INPUTS_AT(tau) ((void)0)
#endif
#if MODEL_N_STATES > 0
    double x[MODEL_N_STATES], k[4][MODEL_N_STATES];
    static const double stage_tau[4] = { 0.0, 0.5, 0.5, 1.0 };
    for (int i = 0; i < MODEL_N_STATES; i++) x[i] = *field_at(m, model_state_offsets[i]);
    for (long s = 0; s < n; s++) {
        const double t0 = (double)s * dt;
        for (int j = 0; j < 4; j++) {
            for (int i = 0; i < MODEL_N_STATES; i++)
                *field_at(m, model_state_offsets[i]) = x[i] + (j == 0 ? 0.0 : stage_tau[j] * dt * k[j - 1][i]);
            INPUTS_AT(t0 + stage_tau[j] * dt);
            if (model_derivatives(m, t + t0 + stage_tau[j] * dt, msg, msg_len)) return 1;
            for (int i = 0; i < MODEL_N_STATES; i++) k[j][i] = *field_at(m, model_derivative_offsets[i]);
        }
        for (int i = 0; i < MODEL_N_STATES; i++) {
            x[i] += dt / 6.0 * (k[0][i] + 2.0 * k[1][i] + 2.0 * k[2][i] + k[3][i]);
            if (!isfinite(x[i])) FAIL("state %d became non-finite in the step from t = %g s (h = %g s)", i, t, h);
        }
    }
    for (int i = 0; i < MODEL_N_STATES; i++) *field_at(m, model_state_offsets[i]) = x[i];
#else
    (void)dt;
#endif
    INPUTS_AT(h);
    const int status = model_derivatives(m, t + h, msg, msg_len); /* outputs at t + h */
#if MODEL_N_INPUT_DERIVATIVES > 0
    for (int k2 = 0; k2 < MODEL_N_INPUT_DERIVATIVES; k2++) *model_value_ptr(m, model_input_derivatives[k2].vr) = u0[k2];
#endif
    return status;
}

#endif
