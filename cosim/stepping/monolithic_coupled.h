/* The monolithic system's right-hand side f(t, y), y = [z, zd, x_h] (seed 000), shared by the
 * compiled integrators cosim/stepping/monolithic_rk4.c and monolithic_rosenbrock.c.
 *
 * Nothing physical is written here. An evaluation calls
 *   - the multibody kernel (cosim/multibody/kernel.c) through function pointers:
 *     mbs_update_elements (actuator lengths and rates at the z, zd written into the
 *     simulator's own buffers) and mbs_accelerations_updated (joint accelerations for given
 *     actuator forces, from the kinematics that update computed);
 *   - the hydraulics' model_derivatives (model.h, the same C as the FMU) through the
 *     cffi binding's function pointer, with inputs, states, rates and rod forces moved
 *     through the variable table's byte offsets.
 * The coupling is the one of MonolithicSystem.rhs: strokes x = L - L_closed and rates into
 * the hydraulics, the valve commands, rod forces back as actuator forces (unbound actuators
 * keep force 0).
 */
#ifndef HC_MONOLITHIC_COUPLED_H
#define HC_MONOLITHIC_COUPLED_H

#include <math.h>
#include <stddef.h>
#include <string.h>

typedef int (*model_function)(void *model, double t, char *msg, size_t msg_len);
typedef void (*update_elements_function)(const void *mb_model, void *mb_data);
typedef int (*accelerations_function)(const void *mb_model, const void *mb_settings, void *mb_data,
                                      const double *z, const double *zd, const double *force, double *zdd);
typedef int (*accelerations_updated_function)(const void *mb_model, const void *mb_settings, void *mb_data,
                                              const double *force, double *zdd);

#define MAX_N 128

typedef struct {
    const void *mb_model, *mb_settings;
    void *mb_data;
    update_elements_function update_elements;
    accelerations_function accelerations;
    accelerations_updated_function accelerations_updated; /* at the state of the last update_elements */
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

/* The hydraulic half of an evaluation: the mechanics' drive kinematics at (z, zd) into the
 * hydraulics' inputs, the commands, the hydraulic states, then their rates (dy from 2 nd on) and
 * outputs; with adopt, the algebraic states the model set are copied back into y. */
static int coupled_hydraulics(const Coupled *c, double t, double *y, const double *command, double *dy, int adopt) {
    const int nd = c->nd;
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
    return 0;
}

/* dy = f(t, y): the hydraulic half, then the rod forces into the mechanics' accelerations. */
static int coupled_rhs(const Coupled *c, double t, double *y, const double *command, double *dy, int adopt) {
    const int nd = c->nd;
    double force[MAX_N];
    const int status = coupled_hydraulics(c, t, y, command, dy, adopt);
    if (status) return status;
    for (int a = 0; a < c->n_actuators; a++) force[a] = 0.0;
    for (int j = 0; j < c->nb; j++) force[c->act_index[j]] = *(const double *)(c->hyd + c->force_offsets[j]);
    memcpy(dy, y + nd, nd * sizeof(double));
    /* the kinematics of the hydraulic half's mbs_update_elements at (z, zd) serve the accelerations */
    if (c->accelerations_updated(c->mb_model, c->mb_settings, c->mb_data, force, dy + nd)) return 3;
    return 0;
}

#endif
