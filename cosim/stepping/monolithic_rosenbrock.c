/* The monolithic system y = [z, zd, x_h] (seed 000) by the linearly implicit, L-stable RODAS3
 * with error-controlled steps, in one C loop: the compiled stiff integrator of
 * cosim/stepping/monolithic.py (method "rosenbrock"). The right-hand side is
 * monolithic_coupled.h's; the scheme is the one the hydraulics FMU's own Rosenbrock doStep uses
 * (hydraulics_c/circuit_model.c, Sandu et al. 1997), here over the whole machine, so the
 * stiffness of the oil columns against the masses is taken by the method and a step is as
 * long as the error estimate allows: no coupling step, no coupling error.
 *
 * The Jacobian J = df/dy at each new step's start is assembled from its blocks:
 *   - the hydraulics' own analytic partials (circuit_jacobian_assembled through the binding, a
 *     block of knowns per pass over the circuit): of the state rates g and the drive forces F
 *     with respect to the hydraulic states, the strokes s, the stroke rates v and the valve
 *     commands c (an algebraic node's slot has rate 0 by construction: its row is 0, its
 *     root's dependence is inside the partials);
 *   - the mechanics': d zdd/dF exact from the kernel (mbs_drive_response; differences where it
 *     has none, cut joints), and forward differences of the kernel's accelerations for
 *     d zdd/dz and d zdd/dzd at fixed forces and the drive kinematics ds/dz, dv/dz, dv/dzd;
 *   - the chain rule between them: d zdd/dy = A_y + A_F (F_s s_y + F_v v_y + F_x),
 *     dg/dy = g_s s_y + g_v v_y + g_x; and f_t = [0, A_F F_c c', g_c c'] for commands that ramp.
 *
 * Output rows lie on the caller's grid: the state there by the cubic Hermite interpolant of the
 * step that spans it (y and f at both ends), then one evaluation there for the outputs.
 */
#include <math.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "monolithic_coupled.h"
#include "rodas3.h" /* hydraulics_c/: the FMU's Rosenbrock doStep steps by the same table */

typedef int (*jacobian_function)(void *model, const unsigned int *vr_unknown, size_t n_unknown,
                                 const unsigned int *vr_known, size_t n_known, double *J);
typedef int (*lu_factor_function)(int n, double *A, int *pivots);
typedef int (*drive_response_function)(const void *mb_model, void *mb_data, const double *z, const double *zd,
                                       int n, const long *drives, double *out);
typedef void (*lu_solve_function)(int n, const double *A, const int *pivots, double *b);

#define STAGES ROS_STAGES
#define ERROR_EXPONENT ROS_ERROR_EXPONENT
#define MAX_GROWTH 6.0
#define MIN_SHRINK 0.2
#define MECH_MAX 32               /* joints and bound actuators the mechanics' partials hold */
#define DIFFERENCE 1e-7             /* forward-difference step, times max(|y_k|, scale_k) */

enum { ROS_OK = 0, ROS_DIVERGED = 1, ROS_REFUSED = 2, ROS_MECHANICS = 3, ROS_BAD_ARGUMENTS = 4, ROS_STALLED = 5 };

typedef struct {
    Coupled c;
    drive_response_function drive_response; /* the kernel's exact d zdd/dF (0 where it has none) */
    jacobian_function jacobian;
    lu_factor_function lu_factor;
    lu_solve_function lu_solve;
    const unsigned int *vr_unknown;  /* the integrated (not held) states' derivatives, then nb drive forces */
    const unsigned int *vr_known;    /* nh states, nb strokes, nb stroke rates, nc commands */
    const int *held;                 /* per hydraulic state: 1 an algebraic slot (rate 0) */
    const double *scale;             /* per entry of y: its magnitude (tolerances, difference steps) */
    double rtol;
    int n_times;                     /* the commands: values cv[k * nc + j] at tc[k], linear between */
    const double *tc, *cv;
    double *Jh, *J, *G, *ftau, *f0;  /* scratch (one allocation) */
    int *pivots;
    long *stats;                     /* accepted, rejected, jacobians, evaluations */
} Rosenbrock;

/* The commands at t (linear in the table, held beyond its ends) and their slope there. */
static void commands_at(const Rosenbrock *R, double t, double *c, double *slope) {
    const int nc = R->c.nc, m = R->n_times;
    int k = 0, above = m - 1; /* the last k <= m - 2 with tc[k] <= t (0 before the table), by bisection */
    while (above - k > 1) {
        const int mid = (k + above) / 2;
        if (t >= R->tc[mid]) k = mid;
        else above = mid;
    }
    if (k > m - 2) k = m > 1 ? m - 2 : 0;
    const double t0 = R->tc[k], t1 = m > 1 ? R->tc[k + 1] : t0;
    const double span = t1 - t0, theta = span > 0.0 ? fmin(1.0, fmax(0.0, (t - t0) / span)) : 0.0;
    const int inside = span > 0.0 && t >= t0 && t <= t1;
    for (int j = 0; j < nc; j++) {
        const double a = R->cv[k * nc + j], b = m > 1 ? R->cv[(k + 1) * nc + j] : a;
        c[j] = a + theta * (b - a);
        if (slope) slope[j] = inside ? (b - a) / span : 0.0;
    }
}

static int evaluate(Rosenbrock *R, double t, double *y, double *dy, int adopt) {
    double command[MAX_N];
    commands_at(R, t, command, NULL);
    R->stats[3]++;
    return coupled_rhs(&R->c, t, y, command, dy, adopt);
}

/* The mechanics at (z, zd) with the drive forces `force`: joint accelerations, and the bound
 * actuators' strokes and rates (the kinematics the hydraulics see), which the kernel's
 * accelerations write on its way (its drive forces act along them), as mbs_update_elements. */
static int mechanics_at(const Coupled *c, const double *z, const double *zd, const double *force, double *zdd,
                        double *stroke, double *rate) {
    if (c->accelerations(c->mb_model, c->mb_settings, c->mb_data, z, zd, force, zdd)) return ROS_MECHANICS;
    for (int j = 0; j < c->nb; j++) {
        stroke[j] = c->act_length[c->act_index[j]] - c->closed_length[j];
        rate[j] = c->act_rate[c->act_index[j]];
    }
    return 0;
}

/* J and f_t at (t, y), where the last evaluation was f = f(t, y) (the hydraulics' ModelData is
 * at the point, the simulator's z, zd buffers too). The mechanics' differences pass their points
 * to the kernel's accelerations directly and leave those buffers as they are. */
static int jacobian_at(Rosenbrock *R, double t, const double *y, const double *f) {
    const Coupled *c = &R->c;
    const int nd = c->nd, nh = c->nh, nb = c->nb, nc = c->nc, n = 2 * nd + nh;
    double force[MAX_N], zdd[MECH_MAX], s0[MECH_MAX], v0[MECH_MAX], s[MECH_MAX], v[MECH_MAX], yp[2 * MECH_MAX];
    double command[MAX_N], slope[MAX_N];
    /* per bound actuator j and mechanical entry col of y: ds, dv; per joint r: A (cols of y), AF (per j) */
    double ds[MECH_MAX * 2 * MECH_MAX], dv[MECH_MAX * 2 * MECH_MAX], A[MECH_MAX * 2 * MECH_MAX], AF[MECH_MAX * MECH_MAX];
    commands_at(R, t, command, slope);
    int ramps = 0; /* the commands' columns are needed only where a command moves (f_t) */
    for (int k = 0; k < nc; k++) ramps |= slope[k] != 0.0;
    int n_rates = 0; /* the integrated states' rates: an algebraic slot's is 0, not asked */
    for (int u = 0; u < nh; u++) n_rates += !R->held[u];
    const int nu = n_rates + nb, nk = nh + 2 * nb + (ramps ? nc : 0);
    const double *Jh = R->Jh;
    if (R->jacobian(c->hyd, R->vr_unknown, (size_t)nu, R->vr_known, (size_t)nk, R->Jh)) return ROS_REFUSED;
    for (int a = 0; a < c->n_actuators; a++) force[a] = 0.0;
    for (int j = 0; j < nb; j++) {
        force[c->act_index[j]] = *(const double *)(c->hyd + c->force_offsets[j]);
        s0[j] = c->act_length[c->act_index[j]] - c->closed_length[j]; /* the last evaluation's, at y */
        v0[j] = c->act_rate[c->act_index[j]];
    }
    const double *zdd0 = f + nd;
    int bad = 0;
    memcpy(yp, y, 2 * nd * sizeof(double));
    for (int col = 0; col < 2 * nd && !bad; col++) {
        const double d = DIFFERENCE * fmax(fabs(y[col]), R->scale[col]);
        yp[col] = y[col] + d;
        bad = mechanics_at(c, yp, yp + nd, force, zdd, s, v);
        yp[col] = y[col];
        for (int j = 0; j < nb; j++) {
            ds[j * 2 * nd + col] = (s[j] - s0[j]) / d;
            dv[j * 2 * nd + col] = (v[j] - v0[j]) / d;
        }
        for (int r = 0; r < nd; r++) A[r * 2 * nd + col] = (zdd[r] - zdd0[r]) / d;
    }
    /* d zdd/dF: the kernel's own (exact: zdd is affine in F), or by differences where it has none
     * (cut joints) */
    const int exact = !bad && nb > 0 && R->drive_response(c->mb_model, c->mb_data, y, y + nd, nb, c->act_index, AF) == 0;
    for (int j = 0; j < nb && !bad && !exact; j++) {
        const long a = c->act_index[j];
        const double keep = force[a], d = DIFFERENCE * fmax(fabs(keep), 1.0);
        force[a] = keep + d;
        bad = c->accelerations(c->mb_model, c->mb_settings, c->mb_data, y, y + nd, force, zdd) ? ROS_MECHANICS : 0;
        force[a] = keep;
        for (int r = 0; r < nd; r++) AF[r * nb + j] = (zdd[r] - zdd0[r]) / d;
    }
    if (bad) return bad;
    R->stats[2]++;
    /* dF_j/dy and dg_i/dy, then the rows of J */
    double *J = R->J;
    memset(J, 0, (size_t)n * n * sizeof(double));
    memset(R->ftau, 0, (size_t)n * sizeof(double));
    for (int r = 0; r < nd; r++) J[r * n + nd + r] = 1.0;
    int jh_row = 0; /* Jh's rows: the integrated states' rates, then the forces */
    for (int u = 0; u < nh + nb; u++) { /* u < nh: rate of hydraulic state u; else force of actuator u - nh */
        if (u < nh && R->held[u]) continue; /* an algebraic slot: rate 0 at every y */
        const double *row = Jh + (size_t)(jh_row++) * nk;
        double dy_row[2 * MAX_N + MAX_N * 2], rate_t = 0.0;
        double *out = dy_row; /* d(unknown u)/dy over all n entries */
        for (int col = 0; col < n; col++) out[col] = 0.0;
        for (int col = 0; col < 2 * nd; col++) {
            double sum = 0.0;
            for (int j = 0; j < nb; j++) sum += row[nh + j] * ds[j * 2 * nd + col] + row[nh + nb + j] * dv[j * 2 * nd + col];
            out[col] = sum;
        }
        for (int k = 0; k < nh; k++) out[2 * nd + k] = row[k];
        for (int k = 0; ramps && k < nc; k++) rate_t += row[nh + 2 * nb + k] * slope[k];
        if (u < nh) {
            memcpy(J + (size_t)(2 * nd + u) * n, out, (size_t)n * sizeof(double));
            R->ftau[2 * nd + u] = rate_t;
        } else {
            const int j = u - nh;
            for (int r = 0; r < nd; r++) {
                double *Jr = J + (size_t)(nd + r) * n;
                for (int col = 0; col < n; col++) Jr[col] += AF[r * nb + j] * out[col];
                R->ftau[nd + r] += AF[r * nb + j] * rate_t;
            }
        }
    }
    for (int r = 0; r < nd; r++)
        for (int col = 0; col < 2 * nd; col++) J[(size_t)(nd + r) * n + col] += A[r * 2 * nd + col];
    return 0;
}

/* G = c I - J, c = 1/(gamma dt), by its first block: J's rows of z are [0, I, 0] (dz/dt = zd), so
 * G k = r gives k_z = (r_z + k_zd) / c and, over the rest w = (zd, x_h),
 *   (c I - J_ww - J_wz P / c) k_w = r_w + J_wz r_z / c   (P: the zd part of w),
 * one LU of order nd + nh instead of 2 nd + nh. Factors it into R->G; 0 if singular. */
static int factor_stage_matrix(Rosenbrock *R, double c) {
    const int nd = R->c.nd, n = 2 * nd + R->c.nh, m = n - nd;
    double *G = R->G;
    for (int i = 0; i < m; i++) {
        const double *Jr = R->J + (size_t)(nd + i) * n;
        for (int j = 0; j < m; j++) G[i * m + j] = -Jr[nd + j] - (j < nd ? Jr[j] / c : 0.0);
        G[i * m + i] += c;
    }
    return R->lu_factor(m, G, R->pivots);
}

/* k = G^-1 r in place (factor_stage_matrix's G at c). */
static void solve_stage(const Rosenbrock *R, double c, double *k) {
    const int nd = R->c.nd, n = 2 * nd + R->c.nh, m = n - nd;
    double *w = k + nd;
    for (int i = 0; i < m; i++) {
        const double *Jr = R->J + (size_t)(nd + i) * n;
        double v = 0.0;
        for (int j = 0; j < nd; j++) v += Jr[j] * k[j];
        w[i] += v / c;
    }
    R->lu_solve(m, R->G, R->pivots, w);
    for (int j = 0; j < nd; j++) k[j] = (k[j] + w[j]) / c;
}

/* One RODAS3 step of dt from (t, y) into y_new, with *err its scaled error estimate; nonzero if
 * it cannot be made (G singular, a stage the models refuse, non-finite). */
static int attempt(Rosenbrock *R, double t, double dt, const double *y, double *y_new, double *err) {
    const int n = 2 * R->c.nd + R->c.nh, nd = R->c.nd;
    double k[STAGES][2 * MAX_N + MAX_N], F[2 * MAX_N + MAX_N], Y[2 * MAX_N + MAX_N];
    const double c = 1.0 / (ros_gamma[0] * dt);
    if (!factor_stage_matrix(R, c)) return 1;
    memcpy(F, R->f0, (size_t)n * sizeof(double));
    memcpy(Y, y, (size_t)n * sizeof(double));
    for (int s = 0; s < STAGES; s++) {
        if (s > 0 && ros_new_f[s]) {
            for (int r = 0; r < n; r++) {
                if (r >= 2 * nd && R->held[r - 2 * nd]) continue; /* a root's warm start: the last stage's */
                double v = 0.0;
                for (int j = 0; j < s; j++) v += ros_a[s][j] * k[j][r];
                Y[r] = y[r] + v;
            }
            if (evaluate(R, t + ros_alpha[s] * dt, Y, F, 1)) return 1;
        }
        for (int r = 0; r < n; r++) {
            double v = F[r] + dt * ros_gamma[s] * R->ftau[r];
            for (int j = 0; j < s; j++) v += ros_c[s][j] / dt * k[j][r];
            k[s][r] = v;
        }
        solve_stage(R, c, k[s]);
    }
    double sum = 0.0;
    int counted = 0;
    for (int r = 0; r < n; r++) {
        double v = y[r];
        for (int s = 0; s < STAGES; s++) v += ros_m[s] * k[s][r];
        const double e = k[STAGES - 1][r]; /* sum_s ros_e[s] k_s: ros_e = (0, 0, 0, 1) */
        if (!isfinite(v) || !isfinite(e)) return 1;
        y_new[r] = r >= 2 * nd && R->held[r - 2 * nd] ? Y[r] : v; /* a root: the last stage's, near t + dt */
        if (r >= 2 * nd && R->held[r - 2 * nd]) continue;
        const double scale = R->rtol * (R->scale[r] + fmax(fabs(y[r]), fabs(v)));
        sum += (e / scale) * (e / scale);
        counted++;
    }
    *err = counted ? sqrt(sum / counted) : 0.0;
    return 0;
}

/* The row of output at t_row in (t, t + dt]: the Hermite state, an evaluation there, and what
 * the recorder keeps of it: y, the strokes, stroke rates and forces, then the recorded values.
 * before: the row this step wrote last (its roots solved at t_before), or NULL. */
static int output_row(Rosenbrock *R, double t, double dt, const double *y, const double *f, const double *y1,
                      const double *f1, double t_row, const double *before, double t_before, int n_record,
                      const size_t *record_offsets, double *row) {
    const Coupled *c = &R->c;
    const int n = 2 * c->nd + c->nh, nb = c->nb;
    double dy[2 * MAX_N + MAX_N];
    const double th = (t_row - t) / dt, th2 = th * th, th3 = th2 * th;
    const double h00 = 2.0 * th3 - 3.0 * th2 + 1.0, h10 = th3 - 2.0 * th2 + th, h01 = 3.0 * th2 - 2.0 * th3, h11 = th3 - th2;
    for (int i = 0; i < n; i++) row[i] = h00 * y[i] + h10 * dt * f[i] + h01 * y1[i] + h11 * dt * f1[i];
    /* a root's warm start: on the line from the last root solved in this step (the row before, else
     * the step's start) to the step's end */
    const double *from = before ? before : y, t_from = before ? t_before : t;
    const double share = (t_row - t_from) / (t + dt - t_from);
    for (int i = 2 * c->nd; i < n; i++)
        if (R->held[i - 2 * c->nd]) row[i] = from[i] + share * (y1[i] - from[i]);
    double command[MAX_N];
    commands_at(R, t_row, command, NULL);
    R->stats[3]++;
    const int status = coupled_hydraulics(c, t_row, row, command, dy, 1); /* the outputs need no accelerations */
    if (status) return status;
    double *out = row + n;
    for (int j = 0; j < nb; j++) {
        out[j] = *(const double *)(c->hyd + c->stroke_offsets[j]);
        out[nb + j] = *(const double *)(c->hyd + c->rate_offsets[j]);
        out[2 * nb + j] = *(const double *)(c->hyd + c->force_offsets[j]);
    }
    for (int i = 0; i < n_record; i++) out[3 * nb + i] = *(const double *)(c->hyd + record_offsets[i]);
    return 0;
}

/* The first entry of y outside [lower, upper] (or not finite), -1 if none. */
static int out_of_bounds(int n, const double *y, const double *lower, const double *upper) {
    for (int i = 0; i < n; i++) if (!(y[i] >= lower[i] && y[i] <= upper[i])) return i;
    return -1;
}

static void fail(const Rosenbrock *R, const char *text, double t, double dt) {
    if (!R->c.msg_len) return;
    snprintf(R->c.msg, R->c.msg_len, "%s at t = %.9g s (step %.3g s)", text, t, dt);
}

/* Steps from (t, y) to t_end, rows at row_times (increasing, in (t, t_end]). */
static int integrate(Rosenbrock *R, double t, double t_end, double *y, double *dt_io, double dt_max,
                     const double *lower, const double *upper, int n_rows, const double *row_times, int n_record,
                     const size_t *record_offsets, double *rows, int *rows_done, double *t_reached,
                     int *bad_entry, double *bad_value) {
    const int n = 2 * R->c.nd + R->c.nh, row_len = n + 3 * R->c.nb + n_record;
    double y_new[2 * MAX_N + MAX_N], f1[2 * MAX_N + MAX_N], err = 0.0;
    const double span = t_end - t;
    double dt = *dt_io;
    int status, rejected = 0, next_row = 0;
    long tries = 0;
    *rows_done = 0;
    *t_reached = t;
    *bad_entry = -1;
    if ((status = evaluate(R, t, y, R->f0, 1))) return status;
    if ((status = jacobian_at(R, t, y, R->f0))) return status;
    while (t < t_end) {
        if (dt > dt_max) dt = dt_max;
        const int last = dt >= (t_end - t) * (1.0 - 1e-9);
        const double step = last ? t_end - t : dt;
        if (!(step > 1e-12 * span) || ++tries > 100000L + 1000L * n_rows) {
            fail(R, "the Rosenbrock step fell below 1e-12 of the run or took too many tries", t, step);
            return ROS_STALLED;
        }
        const int bad = attempt(R, t, step, y, y_new, &err);
        if (bad || !(err <= 1.0)) { /* reject: shorter, by the estimate where there is one */
            dt = step * (bad ? 0.25 : fmax(MIN_SHRINK, 0.9 * pow(err, -ERROR_EXPONENT)));
            rejected = 1;
            R->stats[1]++;
            continue;
        }
        const double t_new = last ? t_end : t + step;
        if ((status = evaluate(R, t_new, y_new, f1, 1))) { /* the new point refused: diverged there */
            *t_reached = t_new;
            if (status == ROS_MECHANICS) fail(R, "the mechanics failed on the new state", t_new, step);
            return ROS_DIVERGED; /* the hydraulics' own message names what it refused */
        }
        if ((*bad_entry = out_of_bounds(n, y_new, lower, upper)) >= 0) {
            *t_reached = t_new;
            *bad_value = y_new[*bad_entry];
            return ROS_DIVERGED;
        }
        R->stats[0]++;
        /* the next step's J while the models are at the new point (its rows move them); a failure
         * there is returned after this step's rows */
        const int next_jacobian = t_new < t_end ? jacobian_at(R, t_new, y_new, f1) : 0;
        const int first_row = next_row;
        while (next_row < n_rows && row_times[next_row] <= t_new + 1e-12 * span) {
            const double *before = next_row > first_row ? rows + (size_t)(next_row - 1) * row_len : NULL;
            if ((status = output_row(R, t, step, y, R->f0, y_new, f1, fmin(row_times[next_row], t_new), before,
                                     before ? row_times[next_row - 1] : t, n_record, record_offsets,
                                     rows + (size_t)next_row * row_len)))
                return status == ROS_REFUSED ? ROS_DIVERGED : status;
            *rows_done = ++next_row;
        }
        double grow = err > 0.0 ? 0.9 * pow(err, -ERROR_EXPONENT) : MAX_GROWTH;
        grow = fmin(rejected ? 1.0 : MAX_GROWTH, fmax(MIN_SHRINK, grow));
        const double proposal = step * grow;
        dt = last ? fmax(proposal, dt) : proposal;
        t = t_new;
        memcpy(y, y_new, (size_t)n * sizeof(double));
        *t_reached = t;
        rejected = 0;
        memcpy(R->f0, f1, (size_t)n * sizeof(double));
        if (next_jacobian) return next_jacobian;
    }
    *dt_io = dt;
    return ROS_OK;
}

/* The RODAS3 run of one stretch [t0, t_end] with the commands of the table (tc, cv), rows at
 * row_times. stats: accepted, rejected, Jacobians, evaluations (added to). Returns ROS_OK, or
 * ROS_DIVERGED (a state left [lower, upper] or the models refused it: rows_done rows kept,
 * *t_reached where, *bad_entry the entry of y out of range and *bad_value its value, -1 where the
 * models refused it), ROS_REFUSED / ROS_MECHANICS (at the start), ROS_BAD_ARGUMENTS, ROS_STALLED.
 * With jacobian_out (n x n + n) it only writes J at (t0, y) there (row-major), then f_t. */
int hc_monolithic_rosenbrock(const void *mb_model, const void *mb_settings, void *mb_data,
                             update_elements_function update_elements, accelerations_function accelerations,
                             accelerations_updated_function accelerations_updated,
                             drive_response_function drive_response, double *z_buffer, double *zd_buffer,
                             const double *act_length, const double *act_rate,
                             int nd, int n_actuators, void *hyd, model_function derivatives, int nh,
                             const size_t *state_offsets, const size_t *derivative_offsets, int nb,
                             const long *act_index, const double *closed_length, const size_t *stroke_offsets,
                             const size_t *rate_offsets, const size_t *force_offsets, int nc,
                             const size_t *command_offsets, jacobian_function jacobian, lu_factor_function lu_factor,
                             lu_solve_function lu_solve, const unsigned int *vr_unknown, const unsigned int *vr_known,
                             const int *held, const double *scale, double rtol, int n_times, const double *tc,
                             const double *cv, double t0, double t_end, double *y, double *dt, double dt_max,
                             const double *lower, const double *upper, int n_rows, const double *row_times,
                             int n_record, const size_t *record_offsets, double *rows, int *rows_done,
                             double *t_reached, int *bad_entry, double *bad_value, long *stats,
                             double *jacobian_out, char *msg, size_t msg_len) {
    const int n = 2 * nd + nh, nk = nh + 2 * nb + nc, nu = nh + nb;
    if (n > 2 * MAX_N + MAX_N || nd > MECH_MAX || nb > MECH_MAX || nc > MAX_N || n_actuators > MAX_N || n_times < 1 ||
        !(rtol > 0.0) || !(t_end > t0) || !(*dt > 0.0) || !jacobian || !lu_factor || !lu_solve || !drive_response) {
        if (msg_len) snprintf(msg, msg_len, "hc_monolithic_rosenbrock: bad arguments");
        return ROS_BAD_ARGUMENTS;
    }
    Rosenbrock R = { { mb_model, mb_settings, mb_data, update_elements, accelerations, accelerations_updated,
                       z_buffer, zd_buffer,
                       act_length, act_rate, nd, n_actuators, (char *)hyd, derivatives, nh, state_offsets,
                       derivative_offsets, nb, act_index, closed_length, stroke_offsets, rate_offsets,
                       force_offsets, nc, command_offsets, NULL, NULL, NULL, msg, msg_len },
                     drive_response, jacobian, lu_factor, lu_solve, vr_unknown, vr_known, held, scale, rtol, n_times, tc, cv,
                     NULL, NULL, NULL, NULL, NULL, NULL, stats };
    double *work = calloc((size_t)nu * nk + 2 * (size_t)n * n + 2 * (size_t)n, sizeof(double));
    int *pivots = calloc((size_t)n, sizeof(int));
    if (!work || !pivots) {
        free(work);
        free(pivots);
        if (msg_len) snprintf(msg, msg_len, "hc_monolithic_rosenbrock: out of memory");
        return ROS_BAD_ARGUMENTS;
    }
    R.Jh = work;
    R.J = R.Jh + (size_t)nu * nk;
    R.G = R.J + (size_t)n * n;
    R.ftau = R.G + (size_t)n * n;
    R.f0 = R.ftau + n;
    R.pivots = pivots;
    int status;
    if (jacobian_out) { /* only J at (t0, y): the check of its assembly against differences */
        status = evaluate(&R, t0, y, R.f0, 1);
        if (!status) status = jacobian_at(&R, t0, y, R.f0);
        if (!status) memcpy(jacobian_out, R.J, (size_t)n * n * sizeof(double));
        if (!status) memcpy(jacobian_out + (size_t)n * n, R.ftau, (size_t)n * sizeof(double));
    } else {
        status = integrate(&R, t0, t_end, y, dt, dt_max, lower, upper, n_rows, row_times, n_record, record_offsets,
                           rows, rows_done, t_reached, bad_entry, bad_value);
    }
    free(work);
    free(pivots);
    return status;
}
