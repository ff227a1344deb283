/* Fixed-step classical RK4 of any model.h model (fmu_build/c/model.h) whose inputs
 * follow a prescribed table: the hydraulics alone, with the cylinder motion and the
 * valve commands given. It is an integrator only — every rate comes from the model's
 * own model_derivatives (the same C the FMU is built from), reached through a
 * function pointer taken from the cffi binding (hydraulics_c/binding.py).
 *
 * Used by the small-volume study (cosim/coupling_studies.py) to find the largest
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

typedef int (*model_function)(void *model, double t, char *msg, size_t msg_len);

#define MAX_STATES 64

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

/* Rates at (t, y) into dy. adopt: copy the model's state back into y afterwards. */
static int evaluate(void *model, model_function derivatives, int n_states, const size_t *state_offsets,
                    const size_t *derivative_offsets, int n_inputs, const size_t *input_offsets,
                    const double *table, long n_table, double table_t0, double table_dt, double t,
                    double *y, double *dy, int adopt, char *msg, size_t msg_len) {
    char *base = (char *)model;
    set_inputs(base, n_inputs, input_offsets, table, n_table, table_t0, table_dt, t);
    for (int i = 0; i < n_states; i++) *(double *)(base + state_offsets[i]) = y[i];
    int status = derivatives(model, t, msg, msg_len);
    for (int i = 0; i < n_states; i++) dy[i] = *(const double *)(base + derivative_offsets[i]);
    if (adopt)
        for (int i = 0; i < n_states; i++) y[i] = *(const double *)(base + state_offsets[i]);
    return status;
}

/* Returns 0 when all n_steps were taken; 1 when a state left [lower, upper] or became
 * non-finite (y holds the last good state, *steps_done the steps taken); 2 when the
 * model refused an evaluation (its reason in msg); 3 on bad arguments.
 * record: states after every record_every steps (row 0 = the initial state). */
int hc_rk4_prescribed(void *model, model_function derivatives, int n_states, const size_t *state_offsets,
                      const size_t *derivative_offsets, int n_inputs, const size_t *input_offsets,
                      const double *table, long n_table, double table_t0, double table_dt,
                      double t0, double h, long n_steps, double *y, long record_every, double *record,
                      const double *lower, const double *upper, long *steps_done,
                      char *msg, size_t msg_len) {
    double k1[MAX_STATES], k2[MAX_STATES], k3[MAX_STATES], k4[MAX_STATES], tmp[MAX_STATES], next[MAX_STATES];
    *steps_done = 0;
    if (n_states > MAX_STATES || n_states < 1 || !(h > 0.0) || n_table < 1 || !(table_dt > 0.0)
        || record_every < 1) {
        if (msg_len) strncpy(msg, "hc_rk4_prescribed: bad arguments", msg_len - 1);
        return 3;
    }
#define EVAL(t, yy, dy, adopt) \
    if (evaluate(model, derivatives, n_states, state_offsets, derivative_offsets, n_inputs, input_offsets, \
                 table, n_table, table_t0, table_dt, (t), (yy), (dy), (adopt), msg, msg_len)) return 2
    EVAL(t0, y, k1, 1);
    long n_rec = 0;
    memcpy(record, y, n_states * sizeof(double));
    n_rec++;
    for (long k = 0; k < n_steps; k++) {
        const double t = t0 + (double)k * h, t_half = t + 0.5 * h, t_end = t0 + (double)(k + 1) * h;
        for (int i = 0; i < n_states; i++) tmp[i] = y[i] + 0.5 * h * k1[i];
        EVAL(t_half, tmp, k2, 0);
        for (int i = 0; i < n_states; i++) tmp[i] = y[i] + 0.5 * h * k2[i];
        EVAL(t_half, tmp, k3, 0);
        for (int i = 0; i < n_states; i++) tmp[i] = y[i] + h * k3[i];
        EVAL(t_end, tmp, k4, 0);
        int bad = 0;
        for (int i = 0; i < n_states; i++) {
            next[i] = y[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            if (!isfinite(next[i]) || next[i] < lower[i] || next[i] > upper[i]) bad = 1;
        }
        if (bad) return 1;
        memcpy(y, next, n_states * sizeof(double));
        /* the rates at the step end are the next step's k1 (and set the algebraic states) */
        EVAL(t_end, y, k1, 1);
        *steps_done = k + 1;
        if ((k + 1) % record_every == 0) {
            memcpy(record + n_rec * n_states, y, n_states * sizeof(double));
            n_rec++;
        }
    }
#undef EVAL
    return 0;
}
