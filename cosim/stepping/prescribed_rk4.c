/* Fixed-step classical RK4 of any model.h model (fmu_build/c/model.h) whose inputs
 * follow a prescribed table: the hydraulics alone, with the cylinder motion and the
 * valve commands given. It is an integrator only — every rate comes from the model's
 * own model_derivatives (the same C the FMU is built from), reached through a
 * function pointer taken from the cffi binding (hydraulics_c/binding.py).
 *
 * Used by the small-volume study (cosim/study/coupling.py) to find the largest
 * stable RK4 step of a stiff small volume: steps down to ~1e-8 s over a 0.1 s
 * window are millions of steps, which a Python loop cannot afford.
 *
 * Inputs: table[k * n_inputs + j] is input j at time table_t0 + k * table_dt,
 * linearly interpolated in between and held beyond the ends (np.interp's rule, so a
 * Python reference sees exactly the same inputs).
 * Algebraic states: after the evaluation at the start of each step the state the
 * model left in its data (e.g. a singular-perturbation node set to its flow-balance
 * root) is adopted into y, as the FMU's own integrator does.
 */
#include <math.h>
#include <stddef.h>
#include <string.h>

#include "rk4_loop.h"

typedef int (*model_function)(void *model, double t, char *msg, size_t msg_len);


static void set_inputs(char *base, int n_inputs, const size_t *input_offsets, const double *table,
                       long n_table, double table_t0, double table_dt, double t) {
    double s = (t - table_t0) / table_dt;
    long k;
    double w;
    if (s <= 0.0) { k = 0; w = 0.0; }
    else if (s >= (double)(n_table - 1)) { k = n_table - 1; w = 0.0; }
    else { k = (long)floor(s); w = s - (double)k; }
    for (int j = 0; j < n_inputs; j++) {
        double a = table[k * n_inputs + j];
        double value = (w > 0.0 && k + 1 < n_table) ? a + w * (table[(k + 1) * n_inputs + j] - a) : a;
        *(double *)(base + input_offsets[j]) = value;
    }
}

typedef struct {
    void *model;
    model_function derivatives;
    int n_states;
    const size_t *state_offsets, *derivative_offsets;
    int n_inputs;
    const size_t *input_offsets;
    const double *table;
    long n_table;
    double table_t0, table_dt;
    char *msg;
    size_t msg_len;
} Prescribed;

/* rk4_loop's stage function: inputs from the table at t, rates at (t, y) into dy;
 * adopt: copy the model's state back into y afterwards. */
static int stage(void *ctx, long k, int which, double t, double *y, double *dy, int adopt) {
    const Prescribed *p = (const Prescribed *)ctx;
    char *base = (char *)p->model;
    (void)k;
    (void)which; /* the inputs are a function of t */
    set_inputs(base, p->n_inputs, p->input_offsets, p->table, p->n_table, p->table_t0, p->table_dt, t);
    for (int i = 0; i < p->n_states; i++) *(double *)(base + p->state_offsets[i]) = y[i];
    if (p->derivatives(p->model, t, p->msg, p->msg_len)) return RK4_REFUSED;
    for (int i = 0; i < p->n_states; i++) dy[i] = *(const double *)(base + p->derivative_offsets[i]);
    if (adopt)
        for (int i = 0; i < p->n_states; i++) y[i] = *(const double *)(base + p->state_offsets[i]);
    return 0;
}

/* Returns 0 when all n_steps were taken; 1 when a state left [lower, upper] or became
 * non-finite (y holds the last good state, *steps_done the steps taken); 2 when the
 * model refused the first evaluation (its reason in msg); 3 on bad arguments.
 * record: states after every record_every steps (row 0 = the initial state). The loop
 * is rk4_loop.h's. */
int hc_rk4_prescribed(void *model, model_function derivatives, int n_states, const size_t *state_offsets,
                      const size_t *derivative_offsets, int n_inputs, const size_t *input_offsets,
                      const double *table, long n_table, double table_t0, double table_dt,
                      double t0, double h, long n_steps, double *y, long record_every, double *record,
                      const double *lower, const double *upper, long *steps_done,
                      char *msg, size_t msg_len) {
    *steps_done = 0;
    if (n_states > RK4_MAX || n_states < 1 || !(h > 0.0) || n_table < 1 || !(table_dt > 0.0)
        || record_every < 1) {
        if (msg_len) strncpy(msg, "hc_rk4_prescribed: bad arguments", msg_len - 1);
        return 3;
    }
    Prescribed p = { model, derivatives, n_states, state_offsets, derivative_offsets, n_inputs, input_offsets,
                     table, n_table, table_t0, table_dt, msg, msg_len };
    return rk4_loop(&p, stage, n_states, t0, h, n_steps, y, lower, upper, record_every, record, steps_done, NULL);
}
