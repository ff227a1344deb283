/* Fixed-step classical RK4 of the monolithic system y = [z, zd, x_h] (seed 000) in
 * one C loop: the compiled path of cosim/stepping/monolithic.py's RK4 (the Python loop there is
 * the readable version and the test's independent check).
 *
 * Nothing physical is written here. Each stage calls
 *   - the multibody kernel (cosim/multibody/kernel.c) through function pointers:
 *     mbs_update_elements (actuator lengths and rates at the z, zd written into the
 *     simulator's own buffers) and mbs_accelerations (joint accelerations for given
 *     actuator forces);
 *   - the hydraulics' model_derivatives (model.h, the same C as the FMU) through the
 *     cffi binding's function pointer, with inputs, states, rates and rod forces moved
 *     through the variable table's byte offsets.
 * The coupling per stage is the one of MonolithicSystem.rhs: strokes x = L - L_closed
 * and rates into the hydraulics, the valve commands of the stage, rod forces back as
 * actuator forces (unbound actuators keep force 0).
 */
#include <math.h>
#include <stddef.h>
#include <string.h>

#include "rk4_loop.h"

typedef int (*model_function)(void *model, double t, char *msg, size_t msg_len);
typedef void (*update_elements_function)(const void *mb_model, void *mb_data);
typedef int (*accelerations_function)(const void *mb_model, const void *mb_settings, void *mb_data,
                                      const double *z, const double *zd, const double *force, double *zdd);

#define MAX_N 128

typedef struct {
    const void *mb_model, *mb_settings;
    void *mb_data;
    update_elements_function update_elements;
    accelerations_function accelerations;
    double *z_buffer, *zd_buffer;              /* the simulator's own z, zd (mbs_update_elements reads them) */
    const double *act_length, *act_rate;       /* the simulator's actuator lengths/rates */
    int nd, n_actuators;
    char *hyd;
    model_function derivatives;
    int nh;
    const size_t *state_offsets, *derivative_offsets;
    int nb;                                    /* bound actuators */
    const long *act_index;
    const double *closed_length;
    const size_t *stroke_offsets, *rate_offsets, *force_offsets;
    int nc;
    const size_t *command_offsets;
    const double *c0, *ch, *c1;                /* commands per step at t_k, t_k + h/2, t_k+1 (left) */
    char *msg;
    size_t msg_len;
} Coupled;

static int rhs(const Coupled *c, double t, double *y, const double *command, double *dy, int adopt) {
    const int nd = c->nd;
    double force[MAX_N];
    memcpy(c->z_buffer, y, nd * sizeof(double));
    memcpy(c->zd_buffer, y + nd, nd * sizeof(double));
    c->update_elements(c->mb_model, c->mb_data);
    for (int j = 0; j < c->nb; j++) {
        const long a = c->act_index[j];
        *(double *)(c->hyd + c->stroke_offsets[j]) = c->act_length[a] - c->closed_length[j];
        *(double *)(c->hyd + c->rate_offsets[j]) = c->act_rate[a];
    }
    for (int j = 0; j < c->nc; j++) *(double *)(c->hyd + c->command_offsets[j]) = command[j];
    double *xh = y + 2 * nd;
    for (int i = 0; i < c->nh; i++) *(double *)(c->hyd + c->state_offsets[i]) = xh[i];
    if (c->derivatives(c->hyd, t, c->msg, c->msg_len)) return 2;
    for (int i = 0; i < c->nh; i++) dy[2 * nd + i] = *(const double *)(c->hyd + c->derivative_offsets[i]);
    if (adopt)
        for (int i = 0; i < c->nh; i++) xh[i] = *(const double *)(c->hyd + c->state_offsets[i]);
    for (int a = 0; a < c->n_actuators; a++) force[a] = 0.0;
    for (int j = 0; j < c->nb; j++) force[c->act_index[j]] = *(const double *)(c->hyd + c->force_offsets[j]);
    memcpy(dy, y + nd, nd * sizeof(double));
    if (c->accelerations(c->mb_model, c->mb_settings, c->mb_data, y, y + nd, force, dy + nd)) return 3;
    return 0;
}

/* rk4_loop's stage function: the commands of step k at the stage, then rhs. */
static int stage(void *ctx, long k, int which, double t, double *y, double *dy, int adopt) {
    const Coupled *c = (const Coupled *)ctx;
    const double *command = (which == RK4_HALF ? c->ch : which == RK4_END ? c->c1 : c->c0) + k * c->nc;
    return rhs(c, t, y, command, dy, adopt);
}

/* n_steps RK4 steps of length h from (t0, y) (the loop: rk4_loop.h). Commands per step
 * k: c0[k] at t_k (right limit; n_steps + 1 rows), ch[k] at t_k + h/2, c1[k] at t_k+1
 * (left limit), each nc values. lower/upper: bounds of every entry of y (the pressure
 * states in [0, relief + margin], the others unbounded).
 * record (rows of n = 2 nd + nh): the state after every record_every steps.
 * Returns 0 (all steps), 1 (diverged: *steps_done steps kept), 2 (hydraulics refused
 * an evaluation: reason in msg), 3 (mechanics failed), 4 (bad arguments). */
int hc_monolithic_rk4(const void *mb_model, const void *mb_settings, void *mb_data,
                      update_elements_function update_elements, accelerations_function accelerations,
                      double *z_buffer, double *zd_buffer, const double *act_length, const double *act_rate,
                      int nd, int n_actuators,
                      void *hyd, model_function derivatives, int nh,
                      const size_t *state_offsets, const size_t *derivative_offsets,
                      int nb, const long *act_index, const double *closed_length,
                      const size_t *stroke_offsets, const size_t *rate_offsets, const size_t *force_offsets,
                      int nc, const size_t *command_offsets,
                      const double *c0, const double *ch, const double *c1,
                      double t0, double h, long n_steps, double *y, const double *lower, const double *upper,
                      long record_every, double *record, long *steps_done, char *msg, size_t msg_len) {
    const int n = 2 * nd + nh;
    *steps_done = 0;
    if (n > RK4_MAX || n_actuators > MAX_N || record_every < 1 || !(h > 0.0)) {
        if (msg_len) strncpy(msg, "hc_monolithic_rk4: bad arguments", msg_len - 1);
        return 4;
    }
    Coupled c = { mb_model, mb_settings, mb_data, update_elements, accelerations, z_buffer, zd_buffer,
                  act_length, act_rate, nd, n_actuators, (char *)hyd, derivatives, nh, state_offsets,
                  derivative_offsets, nb, act_index, closed_length, stroke_offsets, rate_offsets,
                  force_offsets, nc, command_offsets, c0, ch, c1, msg, msg_len };
    return rk4_loop(&c, stage, n, t0, h, n_steps, y, lower, upper, record_every, record, steps_done);
}
