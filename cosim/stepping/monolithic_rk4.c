/* Fixed-step classical RK4 of the monolithic system y = [z, zd, x_h] (seed 000) in
 * one C loop: the compiled path of cosim/stepping/monolithic.py's RK4 (the Python loop there is
 * the readable version and the test's independent check). The right-hand side, and what it
 * calls, is monolithic_coupled.h's.
 */
#include <math.h>
#include <stddef.h>
#include <string.h>

#include "monolithic_coupled.h"
#include "rk4_loop.h"

/* rk4_loop's stage function: the commands of step k at the stage, then rhs. */
static int stage(void *ctx, long k, int which, double t, double *y, double *dy, int adopt) {
    const Coupled *c = (const Coupled *)ctx;
    const double *command = (which == RK4_HALF ? c->ch : which == RK4_END ? c->c1 : c->c0) + k * c->nc;
    return coupled_rhs(c, t, y, command, dy, adopt);
}

/* The coupled system and where a row's outputs go (rk4_loop's on_row). */
typedef struct {
    Coupled c;
    int n_record;
    const size_t *record_offsets;
    double *outputs; /* rows of 3 nb + n_record: strokes, rates, forces, recorded variables */
} RowsCoupled;

/* A row's outputs, from the evaluation the loop has just made at its state (the next step's
 * first stage, commands at the row's time): what the hydraulics hold now, no evaluation more. */
static void row_outputs(void *ctx, long row) {
    const RowsCoupled *r = (const RowsCoupled *)ctx;
    const Coupled *c = &r->c;
    double *out = r->outputs + (size_t)row * (size_t)(3 * c->nb + r->n_record);
    for (int j = 0; j < c->nb; j++) {
        out[j] = *(const double *)(c->hyd + c->stroke_offsets[j]);
        out[c->nb + j] = *(const double *)(c->hyd + c->rate_offsets[j]);
        out[2 * c->nb + j] = *(const double *)(c->hyd + c->force_offsets[j]);
    }
    for (int i = 0; i < r->n_record; i++) out[3 * c->nb + i] = *(const double *)(c->hyd + r->record_offsets[i]);
}

/* n_steps RK4 steps of length h from (t0, y) (the loop: rk4_loop.h). Commands per step
 * k: c0[k] at t_k (right limit; n_steps + 1 rows), ch[k] at t_k + h/2, c1[k] at t_k+1
 * (left limit), each nc values. lower/upper: bounds of every entry of y (the pressure
 * states in [0, relief + margin], the others unbounded).
 * record (rows of n = 2 nd + nh): the state after every record_every steps; outputs (rows of
 * 3 nb + n_record): that row's strokes, rates, forces and the variables at record_offsets.
 * Returns 0 (all steps), 1 (diverged: *steps_done steps kept), 2 (hydraulics refused
 * an evaluation: reason in msg), 3 (mechanics failed), 4 (bad arguments). */
int hc_monolithic_rk4(const void *mb_model, const void *mb_settings, void *mb_data,
                      update_elements_function update_elements, accelerations_updated_function accelerations_updated,
                      double *z_buffer, double *zd_buffer, const double *act_length, const double *act_rate,
                      int nd, int n_actuators,
                      void *hyd, model_function derivatives, int nh,
                      const size_t *state_offsets, const size_t *derivative_offsets,
                      int nb, const long *act_index, const double *closed_length,
                      const size_t *stroke_offsets, const size_t *rate_offsets, const size_t *force_offsets,
                      int nc, const size_t *command_offsets,
                      const double *c0, const double *ch, const double *c1,
                      double t0, double h, long n_steps, double *y, const double *lower, const double *upper,
                      long record_every, double *record, int n_record, const size_t *record_offsets,
                      double *outputs, long *steps_done, char *msg, size_t msg_len) {
    const int n = 2 * nd + nh;
    *steps_done = 0;
    if (n > RK4_MAX || n_actuators > MAX_N || record_every < 1 || !(h > 0.0)) {
        if (msg_len) strncpy(msg, "hc_monolithic_rk4: bad arguments", msg_len - 1);
        return 4;
    }
    /* the full accelerations (from z, zd) are the Rosenbrock Jacobian's: RK4 needs none */
    RowsCoupled r = { { mb_model, mb_settings, mb_data, update_elements, NULL, accelerations_updated, z_buffer,
                        zd_buffer, act_length, act_rate, nd, n_actuators, (char *)hyd, derivatives, nh, state_offsets,
                        derivative_offsets, nb, act_index, closed_length, stroke_offsets, rate_offsets,
                        force_offsets, nc, command_offsets, c0, ch, c1, msg, msg_len },
                      n_record, record_offsets, outputs };
    return rk4_loop(&r, stage, n, t0, h, n_steps, y, lower, upper, record_every, record, steps_done, row_outputs);
}
