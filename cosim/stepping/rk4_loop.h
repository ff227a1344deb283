/* The fixed-step classical RK4 loop shared by cosim/stepping/monolithic_rk4.c (the coupled
 * machine) and cosim/stepping/prescribed_rk4.c (the hydraulics with prescribed inputs). An
 * integrator only: the rates come from the caller's stage function.
 *
 * stage(ctx, k, which, t, y, dy, adopt) writes dy = f(t, y) for step k at
 *   which = RK4_START (t_k, right limit of the inputs), RK4_HALF (t_k + h/2) or
 *   RK4_END (t_k+1, left limit); with adopt != 0 it also copies the algebraic states
 *   the model set (a singular-perturbation node) back into y. It returns 0, or
 *   RK4_REFUSED if the model refused the evaluation, or its own code (>= 3).
 *
 * After every step the state is finite-checked, evaluated once more (the next step's
 * first stage, adopting the algebraic states; a refusal there is divergence), and
 * checked against [lower, upper]. record: the state after every record_every steps
 * (row 0 = the initial state); after each row, on_row(ctx, row) (unless NULL) while the
 * model is still at that row's evaluation (its outputs are the row's).
 * Returns 0 (all steps), RK4_DIVERGED (*steps_done steps kept, y the last good
 * state), RK4_REFUSED (the first evaluation was refused) or the stage's own code. */
#ifndef HC_RK4_LOOP_H
#define HC_RK4_LOOP_H

#include <math.h>
#include <string.h>

#define RK4_MAX 128
#define RK4_DIVERGED 1
#define RK4_REFUSED 2
enum { RK4_START = 0, RK4_HALF = 1, RK4_END = 2 };

typedef int (*rk4_stage)(void *ctx, long k, int which, double t, double *y, double *dy, int adopt);
typedef void (*rk4_row_hook)(void *ctx, long row);

static int rk4_loop(void *ctx, rk4_stage stage, int n, double t0, double h, long n_steps, double *y,
                    const double *lower, const double *upper, long record_every, double *record,
                    long *steps_done, rk4_row_hook on_row) {
    double k1[RK4_MAX], k2[RK4_MAX], k3[RK4_MAX], k4[RK4_MAX], tmp[RK4_MAX], next[RK4_MAX];
    int err;
    *steps_done = 0;
    if ((err = stage(ctx, 0, RK4_START, t0, y, k1, 1))) return err;
    long n_rec = 0;
    memcpy(record, y, n * sizeof(double));
    if (on_row) on_row(ctx, n_rec);
    n_rec++;
    for (long k = 0; k < n_steps; k++) {
        const double t = t0 + (double)k * h, t_half = t + 0.5 * h, t_end = t0 + (double)(k + 1) * h;
        for (int i = 0; i < n; i++) tmp[i] = y[i] + 0.5 * h * k1[i];
        if ((err = stage(ctx, k, RK4_HALF, t_half, tmp, k2, 0))) return err;
        for (int i = 0; i < n; i++) tmp[i] = y[i] + 0.5 * h * k2[i];
        if ((err = stage(ctx, k, RK4_HALF, t_half, tmp, k3, 0))) return err;
        for (int i = 0; i < n; i++) tmp[i] = y[i] + h * k3[i];
        if ((err = stage(ctx, k, RK4_END, t_end, tmp, k4, 0))) return err;
        for (int i = 0; i < n; i++) {
            next[i] = y[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            if (!isfinite(next[i])) return RK4_DIVERGED;
        }
        /* the next step's first stage (also sets the algebraic states) */
        if ((err = stage(ctx, k + 1, RK4_START, t_end, next, k1, 1)))
            return err == RK4_REFUSED ? RK4_DIVERGED : err;
        for (int i = 0; i < n; i++)
            if (!(next[i] >= lower[i] && next[i] <= upper[i])) return RK4_DIVERGED;
        memcpy(y, next, n * sizeof(double));
        *steps_done = k + 1;
        if ((k + 1) % record_every == 0) {
            memcpy(record + n_rec * n, y, n * sizeof(double));
            if (on_row) on_row(ctx, n_rec); /* the model is at the next step's first stage: this row */
            n_rec++;
        }
    }
    return 0;
}

#endif
