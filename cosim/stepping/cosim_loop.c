/* The co-simulation macro-step loop (cosim_loop.h): the compiled form of the schemes'
 * Python steps in cosim/stepping/schemes.py, operation for operation in the same order, so the
 * two agree to the last bit on the same machine (tests/test_cosim_compiled_loop.py).
 * Nothing physical is written here: the FMU and the kernel compute everything. */
#define _POSIX_C_SOURCE 199309L   /* clock_gettime */
#include <math.h>
#include <string.h>
#include <time.h>

#include "cosim_loop.h"
#include "../multibody/kernel.h"

#define FMI2_WARNING 1
#define MAX_ACT 64

static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* An FMU call's status above fmi2Warning stops the loop (the master's rule). */
#define FMU_CALL(call_id, expr)                                     \
    do {                                                            \
        const double t0_ = L->timing ? now() : 0.0;                 \
        const int status_ = (expr);                                 \
        if (L->timing) L->fmu_seconds += now() - t0_;               \
        if (status_ > FMI2_WARNING) {                               \
            L->failed_call = (call_id);                             \
            L->fmu_status = status_;                                \
            L->failed_time = t;                                     \
            return HC_LOOP_FMU;                                     \
        }                                                           \
    } while (0)

#define MECHANICS_STEP()                                                       \
    do {                                                                       \
        const double t0_ = L->timing ? now() : 0.0;                            \
        const int code_ = L->step_rk4(L->mb_model, L->mb_settings, d, H);      \
        if (L->timing) L->mechanics_seconds += now() - t0_;                    \
        if (code_) {                                                           \
            L->mechanics_code = code_;                                         \
            L->failed_time = t;                                                \
            return HC_LOOP_MECHANICS;                                          \
        }                                                                      \
    } while (0)

/* stroke x = drive position - closed length and rate of each bound actuator, at the
 * mechanics' current state (the kernel refreshes its drive buffers after every step) */
static void kinematics(hc_cosim_loop *L, const mbs_data *d) {
    for (int j = 0; j < L->n_act; j++) {
        L->x[j] = d->act_length[L->act_index[j]] - L->closed_length[j];
        L->xd[j] = d->act_rate[L->act_index[j]];
    }
}

static void apply_forces(hc_cosim_loop *L, mbs_data *d) {
    for (int j = 0; j < L->n_act; j++) d->actuator_force[L->act_index[j]] = L->F_mech[j];
}

/* Rate input and its derivative (schemes.py, interpolate_rate): a = (xd_k+1 - xd_k)/H,
 * the rate sent starts at the secant minus aH/2, so the FMU's stroke still ends at x_k+1. */
static void interpolate_rate(hc_cosim_loop *L, double *v_in, double inv_H) {
    for (int j = 0; j < L->n_act; j++) {
        double dv = L->xd[j] - L->xd_k[j];
        L->derivatives[j] = dv * inv_H;
        dv = dv * 0.5;
        v_in[j] = v_in[j] - dv;
    }
}

/* The drives' dampers for the step (schemes.py, set_damping): D_j about the rate `reference`. */
static void set_damping(const hc_cosim_loop *L, mbs_data *d, const double *reference) {
    for (int j = 0; j < L->n_act; j++) {
        d->drive_damping[L->act_index[j]] = L->D[j];
        d->drive_rate_ref[L->act_index[j]] = reference[j];
    }
}

/* The rate the FMU's outputs at the step's end were computed at (schemes.py, fmu_rate). */
static void fmu_rate(const hc_cosim_loop *L, const double *v_in, double H, double *out) {
    for (int j = 0; j < L->n_act; j++) {
        if (L->interpolate) {
            out[j] = L->derivatives[j] * H;
            out[j] = v_in[j] + out[j];
        } else {
            out[j] = v_in[j];
        }
    }
}

/* The step's work on the mechanics, F_mech dx + D (H (v_k^2 + v_k v_k+1 + v_k+1^2)/3 - w dx)
 * (schemes.py, add_mechanics_work), in its order of operations. */
static void add_mechanics_work(hc_cosim_loop *L, const double *x_in, double H) {
    for (int j = 0; j < L->n_act; j++) {
        const double dx = L->x[j] - x_in[j];
        double q = L->xd_k[j] * L->xd_k[j];
        q = q + L->xd_k[j] * L->xd[j];
        q = q + L->xd[j] * L->xd[j];
        q = q * (H / 3.0);
        q = q - L->w_k[j] * dx;
        q = q * L->D[j];
        q = q + L->F_mech[j] * dx;
        L->mech_work[j] = L->mech_work[j] + q;
    }
}

/* one macro step from t (schemes.py: Jacobi.step / GaussSeidel.step, the forces rule,
 * the corrections) */
static int macro_step(hc_cosim_loop *L, mbs_data *d, const mbs_model *m, double t, const double *command) {
    const int na = L->n_act;
    const double H = L->H, inv_H = 1.0 / H;
    const int gauss_seidel = L->coupling == HC_LOOP_GAUSS_SEIDEL;
    const int nd = m->n_dof;
    /* a step the corrections roll back gets noSetFMUStatePriorToCurrentPoint = fmi2False */
    const int first_no_set_prior = L->corrections ? 0 : L->no_set_prior;
    double *x_in = L->inputs, *v_in = L->inputs + na, *c_in = L->inputs + 2 * na;
    const double *F_out = L->outputs;

    if (L->redo) {   /* the rollback point of a discarded step's redo (StepRedo.save) */
        FMU_CALL(HC_CALL_GET_STATE, L->get_state(L->component, L->redo_state));
        memcpy(L->redo_z, d->z, nd * sizeof(double));
        memcpy(L->redo_zd, d->zd, nd * sizeof(double));
        L->redo_t[0] = d->t[0];
        for (int i = 0; i < L->n_redo; i++) memcpy(L->redo_dst[i], L->redo_src[i], (size_t)L->redo_n[i] * sizeof(double));
    }
    for (int j = 0; j < na; j++) x_in[j] = L->x[j];
    for (int j = 0; j < L->n_commands; j++) c_in[j] = command[j];
    if (L->corrections) {
        for (int j = 0; j < na; j++) L->x_k[j] = L->x[j];
        memcpy(L->z_save, d->z, nd * sizeof(double));
        memcpy(L->zd_save, d->zd, nd * sizeof(double));
        FMU_CALL(HC_CALL_GET_STATE, L->get_state(L->component, L->state));
    }
    /* the forces the mechanics use over the step: F_k, or the midpoint extrapolant */
    if (L->hold) {
        for (int j = 0; j < na; j++) L->F_mech[j] = L->F_k[j];
    } else {
        for (int j = 0; j < na; j++) {
            L->dF[j] = L->F_k[j] - L->F_km1[j];
            if (L->jacobian) {   /* the damper's part is not extrapolated (schemes.py) */
                L->dw[j] = L->w_k[j] - L->w_km1[j];
                L->dw[j] = L->dw[j] * L->D[j];
                L->dF[j] = L->dF[j] - L->dw[j];
            }
            L->dF[j] *= 0.5;
            /* not across a rate reversal between t_k-1 and t_k (schemes.py) */
            if (gauss_seidel && L->xd[j] * L->xd_k[j] < 0.0) L->dF[j] = 0.0;
            L->F_mech[j] = L->F_k[j] + L->dF[j];
        }
    }
    if (L->jacobian) set_damping(L, d, L->w_k);
    for (int j = 0; j < na; j++) L->xd_k[j] = L->xd[j];
    if (gauss_seidel) {
        apply_forces(L, d);
        MECHANICS_STEP();
        kinematics(L, d);
        for (int j = 0; j < na; j++) {
            v_in[j] = L->x[j] - x_in[j];   /* secant rate: the FMU ends where the mechanics did */
            v_in[j] *= inv_H;
        }
        if (L->interpolate) interpolate_rate(L, v_in, inv_H);
        FMU_CALL(HC_CALL_SET_REAL, L->set_real(L->component, L->in_vr, L->n_in, L->inputs));
        if (L->interpolate)
            FMU_CALL(HC_CALL_SET_DERIVATIVES,
                     L->set_derivatives(L->component, L->der_vr, (size_t)na, L->der_order, L->derivatives));
        FMU_CALL(HC_CALL_DO_STEP, L->do_step(L->component, t, H, first_no_set_prior));
    } else {
        for (int j = 0; j < na; j++) v_in[j] = L->xd[j];
        FMU_CALL(HC_CALL_SET_REAL, L->set_real(L->component, L->in_vr, L->n_in, L->inputs));
        FMU_CALL(HC_CALL_DO_STEP, L->do_step(L->component, t, H, first_no_set_prior));
        apply_forces(L, d);
        MECHANICS_STEP();
        kinematics(L, d);
    }
    if (L->jacobian && !L->corrections) add_mechanics_work(L, x_in, H);
    FMU_CALL(HC_CALL_GET_REAL, L->get_real(L->component, L->out_vr, L->n_out, L->outputs));
    for (int c = 0; c < L->corrections; c++) {
        /* roll both sides back; redo with trapezoidal forces and the corrected secant rate */
        for (int j = 0; j < na; j++) {
            L->dF[j] = F_out[j] + L->F_k[j];
            L->dF[j] *= 0.5;
        }
        memcpy(d->z, L->z_save, nd * sizeof(double));   /* Simulator.set_state(z, zd, t) */
        memcpy(d->zd, L->zd_save, nd * sizeof(double));
        d->t[0] = t;
        for (int i = 0; i < m->n_cut_rows; i++) d->lambda[i] = 0.0;
        d->zdd_valid = 0;
        L->update_elements(m, d);
        for (int j = 0; j < na; j++) L->F_mech[j] = L->dF[j];
        apply_forces(L, d);
        if (L->jacobian) {   /* the damper about the trapezoidal rate (w_k + w_k+1)/2 */
            fmu_rate(L, v_in, H, L->dw);
            for (int j = 0; j < na; j++) {
                L->dw[j] = L->dw[j] + L->w_k[j];
                L->dw[j] *= 0.5;
            }
            set_damping(L, d, L->dw);
        }
        MECHANICS_STEP();
        kinematics(L, d);
        for (int j = 0; j < na; j++) {
            v_in[j] = L->x[j] - L->x_k[j];
            v_in[j] *= inv_H;
        }
        if (L->interpolate) interpolate_rate(L, v_in, inv_H);
        for (int j = 0; j < na; j++) x_in[j] = L->x_k[j];
        /* the restore also brings back the derivative saved at t_k: send it after */
        FMU_CALL(HC_CALL_SET_STATE, L->set_state(L->component, *L->state));
        FMU_CALL(HC_CALL_SET_REAL, L->set_real(L->component, L->in_vr, L->n_in, L->inputs));
        if (L->interpolate)
            FMU_CALL(HC_CALL_SET_DERIVATIVES,
                     L->set_derivatives(L->component, L->der_vr, (size_t)na, L->der_order, L->derivatives));
        /* noSetFMUStatePriorToCurrentPoint: the last redo is not rolled back (slave.py) */
        FMU_CALL(HC_CALL_DO_STEP, L->do_step(L->component, t, H, c == L->corrections - 1 ? L->no_set_prior : 0));
        FMU_CALL(HC_CALL_GET_REAL, L->get_real(L->component, L->out_vr, L->n_out, L->outputs));
    }
    for (int j = 0; j < na; j++) {
        L->F_km1[j] = L->F_k[j];
        L->F_k[j] = F_out[j];
    }
    if (L->jacobian) {
        for (int j = 0; j < na; j++) L->w_km1[j] = L->w_k[j];
        fmu_rate(L, v_in, H, L->w_k);
        for (int g = 0, j = 0; j < na; j += L->ft_groups[g++]) {   /* D at t_k+1 */
            const size_t m = (size_t)L->ft_groups[g];
            FMU_CALL(HC_CALL_DIRECTIONAL, L->get_directional(L->component, L->ft_out_vr + j, m, L->ft_in_vr + j, m,
                                                             L->ft_seed, L->D + j));
        }
        for (int j = 0; j < na; j++) {   /* within +- D_max (numpy's maximum, then minimum) */
            L->D[j] = L->D[j] > L->D_min[j] ? L->D[j] : L->D_min[j];
            L->D[j] = L->D[j] < L->D_max[j] ? L->D[j] : L->D_max[j];
        }
    }
    return HC_LOOP_OK;
}

static void write_row(const hc_cosim_loop *L, const mbs_data *d, int nd, double *row) {
    memcpy(row + L->o_z, d->z, nd * sizeof(double));
    memcpy(row + L->o_zd, d->zd, nd * sizeof(double));
    memcpy(row + L->o_x, L->x, L->n_act * sizeof(double));
    memcpy(row + L->o_v, L->xd, L->n_act * sizeof(double));
    memcpy(row + L->o_F, L->outputs, L->n_row_outputs * sizeof(double));
}

int hc_cosim_steps(hc_cosim_loop *L, double t0, long k0, long k_end, long n_total, long record_every,
                   const double *commands, long max_rows, long *n_rows, long *steps_done) {
    mbs_data *d = (mbs_data *)L->mb_data;
    const mbs_model *m = (const mbs_model *)L->mb_model;
    *steps_done = 0;
    if (L->n_act > MAX_ACT || record_every < 1 || !(L->H > 0.0) || *n_rows >= max_rows
        || (size_t)(2 * L->n_act + L->n_commands) != L->n_in || (size_t)L->n_act > L->n_out)
        return HC_LOOP_ARGUMENTS;
    for (long k = k0; k < k_end; k++) {
        const double t = t0 + L->H * (double)k;
        const int status = macro_step(L, d, m, t, commands + (k - k0) * L->n_commands);
        if (status) return status;
        const long k_done = k + 1;
        *steps_done = k_done - k0;
        if (k_done % record_every == 0 || k_done == n_total) {
            write_row(L, d, m->n_dof, L->rows + *n_rows * L->n_columns);
            L->row_step[*n_rows] = k_done;
            if (++*n_rows == max_rows) return HC_LOOP_OK;
        }
    }
    return HC_LOOP_OK;
}
