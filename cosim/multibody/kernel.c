/* Semi-recursive multibody dynamics in composite ("origin") velocities.
 *
 * The formulation of García de Jalón, Cuadrado and Avello as used by seed 001
 * (eqs. 1-10) and seed 000: joint coordinates z, the velocity transformation
 * q_dot = R z_dot, and the equations of motion in joint space
 *     R^T M R zdd = R^T (Q - C) - R^T M Rdot zd                 (seed 001 eq. 9)
 * formed by a forward pass (base to tip: poses, Z_j = Z_i + b_j zd_j, and the
 * accelerations at zdd = 0) and a backward pass (tip to base: accumulated body
 * mass matrices and forces). Bodies are referred to the global origin, so a
 * child's accumulated mass adds to its parent's with no transformation.
 * Closed loops are cut; the cut-joint constraints Phi(z) = 0 are enforced with
 * the penalty / augmented Lagrangian method and mass-orthogonal projections.
 *
 * No allocation here: every buffer lives in mbs_data, allocated by the binding.
 */
#include <math.h>
#include <string.h>
#include "kernel.h"

/* ---------- small dense helpers ---------- */

static void cross(const double *a, const double *b, double *c)
{
    double c0 = a[1] * b[2] - a[2] * b[1];
    double c1 = a[2] * b[0] - a[0] * b[2];
    double c2 = a[0] * b[1] - a[1] * b[0];
    c[0] = c0; c[1] = c1; c[2] = c2;
}

static double dot3(const double *a, const double *b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

static void mat3_vec(const double *A, const double *x, double *y)
{
    double y0 = A[0] * x[0] + A[1] * x[1] + A[2] * x[2];
    double y1 = A[3] * x[0] + A[4] * x[1] + A[5] * x[2];
    double y2 = A[6] * x[0] + A[7] * x[1] + A[8] * x[2];
    y[0] = y0; y[1] = y1; y[2] = y2;
}

static void mat3_mul(const double *A, const double *B, double *C)
{
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            C[3 * i + j] = A[3 * i] * B[j] + A[3 * i + 1] * B[3 + j] + A[3 * i + 2] * B[6 + j];
}

static void mat6_vec(const double *A, const double *x, double *y)
{
    for (int i = 0; i < 6; i++) {
        const double *a = A + 6 * i;
        y[i] = a[0] * x[0] + a[1] * x[1] + a[2] * x[2] + a[3] * x[3] + a[4] * x[4] + a[5] * x[5];
    }
}

static double dot6(const double *a, const double *b)
{
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3] + a[4] * b[4] + a[5] * b[5];
}

/* Rodrigues: rotation by angle about the unit axis u */
static void axis_angle(const double *u, double angle, double *R)
{
    double c = cos(angle), s = sin(angle), v = 1.0 - c;
    R[0] = c + v * u[0] * u[0];        R[1] = v * u[0] * u[1] - s * u[2]; R[2] = v * u[0] * u[2] + s * u[1];
    R[3] = v * u[1] * u[0] + s * u[2]; R[4] = c + v * u[1] * u[1];        R[5] = v * u[1] * u[2] - s * u[0];
    R[6] = v * u[2] * u[0] - s * u[1]; R[7] = v * u[2] * u[1] + s * u[0]; R[8] = c + v * u[2] * u[2];
}

/* In-place Cholesky A = L L^T of an n x n SPD matrix (lower triangle). */
static int cholesky(double *A, int n)
{
    for (int j = 0; j < n; j++) {
        double *aj = A + n * j;
        double diag = aj[j];
        for (int k = 0; k < j; k++) diag -= aj[k] * aj[k];
        if (!(diag > 0.0)) return MBS_ERR_NOT_POSITIVE_DEFINITE;
        diag = sqrt(diag);
        aj[j] = diag;
        for (int i = j + 1; i < n; i++) {
            double *ai = A + n * i;
            double sum = ai[j];
            for (int k = 0; k < j; k++) sum -= ai[k] * aj[k];
            ai[j] = sum / diag;
        }
    }
    return MBS_OK;
}

static void cholesky_solve(const double *L, int n, double *x)
{
    for (int i = 0; i < n; i++) {
        double sum = x[i];
        const double *li = L + n * i;
        for (int k = 0; k < i; k++) sum -= li[k] * x[k];
        x[i] = sum / li[i];
    }
    for (int i = n - 1; i >= 0; i--) {
        double sum = x[i];
        for (int k = i + 1; k < n; k++) sum -= L[n * k + i] * x[k];
        x[i] = sum / L[n * i + i];
    }
}

/* Gaussian elimination with partial pivoting, in place: solves A x = b (b in x). */
static int lu_solve(double *A, int n, double *x)
{
    for (int c = 0; c < n; c++) {
        int p = c;
        for (int r = c + 1; r < n; r++)
            if (fabs(A[n * r + c]) > fabs(A[n * p + c])) p = r;
        if (!(fabs(A[n * p + c]) > 0.0)) return MBS_ERR_NOT_POSITIVE_DEFINITE;
        if (p != c) {
            for (int k = 0; k < n; k++) { double t = A[n * c + k]; A[n * c + k] = A[n * p + k]; A[n * p + k] = t; }
            double t = x[c]; x[c] = x[p]; x[p] = t;
        }
        for (int r = c + 1; r < n; r++) {
            double f = A[n * r + c] / A[n * c + c];
            if (f == 0.0) continue;
            for (int k = c; k < n; k++) A[n * r + k] -= f * A[n * c + k];
            x[r] -= f * x[c];
        }
    }
    for (int r = n - 1; r >= 0; r--) {
        double sum = x[r];
        for (int k = r + 1; k < n; k++) sum -= A[n * r + k] * x[k];
        x[r] = sum / A[n * r + r];
    }
    return MBS_OK;
}

/* ---------- the passes ---------- */

/* Forward pass, base to tip: pose, joint column b of R, composite velocity Z
 * and composite acceleration Zd0 at zdd = 0, centre of mass, body mass matrix. */
static void kinematics_base_to_tip(const mbs_model *m, mbs_data *d, const double *z, const double *zd)
{
    static const double zero6[6] = {0, 0, 0, 0, 0, 0};
    static const double identity[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    static const double origin[3] = {0, 0, 0};
    for (int k = 0; k < m->n_bodies; k++) {
        int i = m->parent[k];
        const double *rot_i = i >= 0 ? d->rot + 9 * i : identity;
        const double *pos_i = i >= 0 ? d->pos + 3 * i : origin;
        const double *Z_i = i >= 0 ? d->Z + 6 * i : zero6;
        const double *Zd0_i = i >= 0 ? d->Zd0 + 6 * i : zero6;
        double *rot = d->rot + 9 * k, *pos = d->pos + 3 * k;
        double *u = d->axis + 3 * k, *rJ = d->jpoint + 3 * k;
        double *b = d->b + 6 * k, *Z = d->Z + 6 * k, *Zd0 = d->Zd0 + 6 * k;
        const double *u0 = m->joint_axis + 3 * k, *r0 = m->joint_point + 3 * k;
        int dof = m->dof_of_body[k];
        double q = dof >= 0 ? z[dof] : 0.0, qd = dof >= 0 ? zd[dof] : 0.0;
        double bdot[6] = {0, 0, 0, 0, 0, 0};
        const double *w_i = Z_i + 3, *sd_i = Z_i;

        mat3_vec(rot_i, u0, u);
        mat3_vec(rot_i, r0, rJ);
        rJ[0] += pos_i[0]; rJ[1] += pos_i[1]; rJ[2] += pos_i[2];
        memset(b, 0, 6 * sizeof(double));
        if (m->joint_type[k] == MBS_JOINT_REVOLUTE) {
            /* x = rot_i (Rrel (x_ref - r0) + r0) + pos_i */
            double Rrel[9], t[3];
            axis_angle(u0, q, Rrel);
            mat3_mul(rot_i, Rrel, rot);
            mat3_vec(Rrel, r0, t);
            t[0] = r0[0] - t[0]; t[1] = r0[1] - t[1]; t[2] = r0[2] - t[2];
            mat3_vec(rot_i, t, pos);
            pos[0] += pos_i[0]; pos[1] += pos_i[1]; pos[2] += pos_i[2];
            /* b = [rJ x u; u]; bdot = [rJdot x u + rJ x udot; udot] (seed 001 eqs. 3-6; docs/theory.md) */
            double udot[3], rJdot[3], a1[3], a2[3];
            cross(rJ, u, b);
            b[3] = u[0]; b[4] = u[1]; b[5] = u[2];
            cross(w_i, u, udot);
            cross(w_i, rJ, rJdot);
            rJdot[0] += sd_i[0]; rJdot[1] += sd_i[1]; rJdot[2] += sd_i[2];
            cross(rJdot, u, a1);
            cross(rJ, udot, a2);
            bdot[0] = a1[0] + a2[0]; bdot[1] = a1[1] + a2[1]; bdot[2] = a1[2] + a2[2];
            bdot[3] = udot[0]; bdot[4] = udot[1]; bdot[5] = udot[2];
        } else if (m->joint_type[k] == MBS_JOINT_PRISMATIC) {
            memcpy(rot, rot_i, 9 * sizeof(double));
            pos[0] = pos_i[0] + u[0] * q; pos[1] = pos_i[1] + u[1] * q; pos[2] = pos_i[2] + u[2] * q;
            /* b = [u; 0]; bdot = [w_i x u; 0] */
            b[0] = u[0]; b[1] = u[1]; b[2] = u[2];
            cross(w_i, u, bdot);
        } else {
            memcpy(rot, rot_i, 9 * sizeof(double));
            memcpy(pos, pos_i, 3 * sizeof(double));
        }
        for (int r = 0; r < 6; r++) {
            Z[r] = Z_i[r] + b[r] * qd;
            Zd0[r] = Zd0_i[r] + bdot[r] * qd;
        }
        /* centre of mass and its velocity g_dot = s_dot + w x g */
        double *g = d->g + 3 * k, *gd = d->gd + 3 * k;
        mat3_vec(rot, m->com + 3 * k, g);
        g[0] += pos[0]; g[1] += pos[1]; g[2] += pos[2];
        cross(Z + 3, g, gd);
        gd[0] += Z[0]; gd[1] += Z[1]; gd[2] += Z[2];
    }
}

/* One marker's position, velocity and (with_acceleration) acceleration at zdd = 0:
 * r = rot x_ref + pos, v = s_dot + w x r, a0 = s_ddot0 + w_dot0 x r + w x v. */
static void marker_state(const mbs_model *m, mbs_data *d, int k, int with_acceleration)
{
    int body = m->marker_body[k];
    double *r = d->mpos + 3 * k, *v = d->mvel + 3 * k, *a = d->macc0 + 3 * k;
    const double *x = m->marker_point + 3 * k;
    if (body < 0) {
        memcpy(r, x, 3 * sizeof(double));
        memset(v, 0, 3 * sizeof(double));
        memset(a, 0, 3 * sizeof(double));
        return;
    }
    const double *Z = d->Z + 6 * body, *Zd0 = d->Zd0 + 6 * body;
    double t[3];
    mat3_vec(d->rot + 9 * body, x, r);
    const double *p = d->pos + 3 * body;
    r[0] += p[0]; r[1] += p[1]; r[2] += p[2];
    cross(Z + 3, r, v);
    v[0] += Z[0]; v[1] += Z[1]; v[2] += Z[2];
    if (!with_acceleration) return;
    cross(Zd0 + 3, r, a);
    cross(Z + 3, v, t);
    a[0] += Zd0[0] + t[0]; a[1] += Zd0[1] + t[1]; a[2] += Zd0[2] + t[2];
}

/* Every marker (outputs, constraints: the accelerations feed the cut joints' terms). */
static void marker_kinematics(const mbs_model *m, mbs_data *d)
{
    for (int k = 0; k < m->n_markers; k++) marker_state(m, d, k, 1);
}

/* Only what the forces of an open tree need: positions and velocities of the markers of
 * springs, actuators and loads (a marker only drawn or read out is skipped; a shared one
 * is computed twice, with the same result). The other markers are refreshed by
 * mbs_update_elements after every step and by every mbs_evaluate. */
static void force_marker_kinematics(const mbs_model *m, mbs_data *d)
{
    for (int k = 0; k < m->n_springs; k++) {
        marker_state(m, d, m->spring_marker[2 * k], 0);
        marker_state(m, d, m->spring_marker[2 * k + 1], 0);
    }
    for (int k = 0; k < m->n_actuators; k++) {
        marker_state(m, d, m->actuator_marker[2 * k], 0);
        marker_state(m, d, m->actuator_marker[2 * k + 1], 0);
    }
    for (int k = 0; k < m->n_loads; k++) marker_state(m, d, m->load_marker[k], 0);
}

/* Length, unit vector from 'from' to 'to', and rate of a two-marker element. */
static double element_geometry(const mbs_data *d, int from, int to, double *e, double *rate)
{
    const double *rp = d->mpos + 3 * from, *rq = d->mpos + 3 * to;
    const double *vp = d->mvel + 3 * from, *vq = d->mvel + 3 * to;
    double dx[3] = {rq[0] - rp[0], rq[1] - rp[1], rq[2] - rp[2]};
    double length = sqrt(dot3(dx, dx));
    double inv = length > 0.0 ? 1.0 / length : 0.0;
    e[0] = dx[0] * inv; e[1] = dx[1] * inv; e[2] = dx[2] * inv;
    double dv[3] = {vq[0] - vp[0], vq[1] - vp[1], vq[2] - vp[2]};
    *rate = dot3(e, dv);
    return length;
}

/* Force f applied at global point r of a body: Qbar += [f; r x f]. */
static void add_point_force(mbs_data *d, int body, const double *r, const double *f, double sign)
{
    if (body < 0) return;
    double *Q = d->Qbar + 6 * body, n[3];
    cross(r, f, n);
    Q[0] += sign * f[0]; Q[1] += sign * f[1]; Q[2] += sign * f[2];
    Q[3] += sign * n[0]; Q[4] += sign * n[1]; Q[5] += sign * n[2];
}

/* Drive k's force at rate `rate` (kernel.h, mbs_data: drive damping): F + D (rate - rate_ref), the
 * linear damper of the coupling's interface Jacobian; F itself where there is none. */
static double damped_drive(const mbs_data *d, int k, double force, double rate)
{
    if (!d->drive_damping || d->drive_damping[k] == 0.0) return force;
    return force + d->drive_damping[k] * (rate - d->drive_rate_ref[k]);
}

/* Joint drives (kernel.h, Drives): positions and rates are the coordinates; with forces,
 * tau on coordinate j acts on the child as the wrench w = [0; tau u] (revolute: a torque about
 * the axis u) or w = [tau u; rJ x tau u] (prismatic: a force along u through the joint point)
 * and on the parent as -w. b_j^T w = tau (b = [rJ x u; u] or [u; 0]), and the pair cancels in
 * every subtree holding both bodies: a generalized force on z_j alone. */
static void joint_drives(const mbs_model *m, mbs_data *d, const double *z, const double *zd,
                         const double *force, int with_force)
{
    int na = m->n_actuators;
    for (int k = 0; k < m->n_bodies; k++) {
        int dof = m->dof_of_body[k];
        if (dof < 0) continue;
        d->act_length[na + dof] = z[dof];
        d->act_rate[na + dof] = zd[dof];
        double tau = with_force && force ? force[na + dof] : 0.0;
        if (with_force && force) tau = damped_drive(d, na + dof, tau, zd[dof]);
        if (tau == 0.0) continue;
        const double *u = d->axis + 3 * k;
        double w[6] = {0, 0, 0, 0, 0, 0};
        if (m->joint_type[k] == MBS_JOINT_REVOLUTE) {
            w[3] = tau * u[0]; w[4] = tau * u[1]; w[5] = tau * u[2];
        } else {
            w[0] = tau * u[0]; w[1] = tau * u[1]; w[2] = tau * u[2];
            cross(d->jpoint + 3 * k, w, w + 3);
        }
        int i = m->parent[k];
        for (int r = 0; r < 6; r++) {
            d->Qbar[6 * k + r] += w[r];
            if (i >= 0) d->Qbar[6 * i + r] -= w[r];
        }
    }
}

/* Body mass matrix Mbar = [[m I, -m g~], [m g~, J_G - m g~ g~]] and forces
 * Qbar = [f - m w x g_dot; g x (f - m w x g_dot) - w x J_G w] (seed 001 eq. 5 in origin
 * coordinates; docs/theory.md, "Composite velocities"),
 * then the force elements, loads, actuators and joint drives. A body flagged in
 * `welded` (fixed to the ground through fixed joints only: no coordinate moves it) gets
 * neither: its inertia and forces go to the ground and no recursion reads them. */
static void body_mass_and_forces(const mbs_model *m, mbs_data *d, const double *z, const double *zd,
                                 const double *force, int with_force, const unsigned char *welded)
{
    for (int k = 0; k < m->n_bodies; k++) {
        if (welded && welded[k]) {
            memset(d->Qbar + 6 * k, 0, 6 * sizeof(double));   /* the element forces add into it */
            continue;
        }
        const double *rot = d->rot + 9 * k, *J0 = m->inertia + 9 * k, *g = d->g + 3 * k;
        double mass = m->mass[k], RJ[9], J[9];
        /* J_G = rot J0 rot^T */
        mat3_mul(rot, J0, RJ);
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 3; j++)
                J[3 * i + j] = RJ[3 * i] * rot[3 * j] + RJ[3 * i + 1] * rot[3 * j + 1] + RJ[3 * i + 2] * rot[3 * j + 2];
        double *Mb = d->Mbar + 36 * k;
        double gt[9] = {0, -g[2], g[1], g[2], 0, -g[0], -g[1], g[0], 0};
        double gg = dot3(g, g);
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 3; j++) {
                Mb[6 * i + j] = i == j ? mass : 0.0;
                Mb[6 * i + j + 3] = -mass * gt[3 * i + j];
                Mb[6 * (i + 3) + j] = mass * gt[3 * i + j];
                /* -g~ g~ = |g|^2 I - g g^T */
                Mb[6 * (i + 3) + j + 3] = J[3 * i + j] + mass * ((i == j ? gg : 0.0) - g[i] * g[j]);
            }
        if (!with_force) continue;
        const double *w = d->Z + 6 * k + 3, *gd = d->gd + 3 * k;
        double f[3], t[3], Jw[3], gyro[3], n[3];
        cross(w, gd, t);
        f[0] = mass * (m->gravity[0] - t[0]);
        f[1] = mass * (m->gravity[1] - t[1]);
        f[2] = mass * (m->gravity[2] - t[2]);
        mat3_vec(J, w, Jw);
        cross(w, Jw, gyro);
        cross(g, f, n);
        double *Q = d->Qbar + 6 * k;
        Q[0] = f[0]; Q[1] = f[1]; Q[2] = f[2];
        Q[3] = n[0] - gyro[0]; Q[4] = n[1] - gyro[1]; Q[5] = n[2] - gyro[2];
    }
    for (int k = 0; k < m->n_springs; k++) {
        int from = m->spring_marker[2 * k], to = m->spring_marker[2 * k + 1];
        const double *p = m->spring_param + 3 * k;
        double e[3], rate, length = element_geometry(d, from, to, e, &rate);
        d->spring_length[k] = length;
        d->spring_rate[k] = rate;
        if (!with_force) continue;
        /* force pushing the points apart = -(k (L - L0) + c L_dot) */
        double push = -(p[0] * (length - p[2]) + p[1] * rate);
        double f[3] = {push * e[0], push * e[1], push * e[2]};
        add_point_force(d, m->marker_body[to], d->mpos + 3 * to, f, 1.0);
        add_point_force(d, m->marker_body[from], d->mpos + 3 * from, f, -1.0);
    }
    for (int k = 0; k < m->n_actuators; k++) {
        int from = m->actuator_marker[2 * k], to = m->actuator_marker[2 * k + 1];
        double e[3], rate, length = element_geometry(d, from, to, e, &rate);
        d->act_length[k] = length;
        d->act_rate[k] = rate;
        if (!with_force) continue;
        double push = force ? damped_drive(d, k, force[k], rate) : 0.0;
        double f[3] = {push * e[0], push * e[1], push * e[2]};
        add_point_force(d, m->marker_body[to], d->mpos + 3 * to, f, 1.0);
        add_point_force(d, m->marker_body[from], d->mpos + 3 * from, f, -1.0);
    }
    joint_drives(m, d, z, zd, force, with_force);
    if (!with_force) return;
    for (int k = 0; k < m->n_loads; k++) {
        int mk = m->load_marker[k], body = m->marker_body[mk];
        if (body < 0) continue;
        const double *L = m->load_value + 6 * k;
        add_point_force(d, body, d->mpos + 3 * mk, L, 1.0);
        double *Q = d->Qbar + 6 * body;
        Q[3] += L[3]; Q[4] += L[4]; Q[5] += L[5];
    }
}

/* Backward pass, tip to base: Msum_i = Mbar_i + sum Msum_child,
 * Psum_i = Qbar_i - Mbar_i Zd0_i + sum Psum_child. */
static void composite_tip_to_base(const mbs_model *m, mbs_data *d, int with_mass, int with_force)
{
    int nb = m->n_bodies;
    if (with_mass) memcpy(d->Msum, d->Mbar, 36 * nb * sizeof(double));
    if (with_force)
        for (int k = 0; k < nb; k++) {
            double t[6];
            mat6_vec(d->Mbar + 36 * k, d->Zd0 + 6 * k, t);
            for (int r = 0; r < 6; r++) d->Psum[6 * k + r] = d->Qbar[6 * k + r] - t[r];
        }
    for (int k = nb - 1; k >= 0; k--) {
        int i = m->parent[k];
        if (i < 0) continue;
        if (with_mass)
            for (int r = 0; r < 36; r++) d->Msum[36 * i + r] += d->Msum[36 * k + r];
        if (with_force)
            for (int r = 0; r < 6; r++) d->Psum[6 * i + r] += d->Psum[6 * k + r];
    }
}

/* Joint space: (R^T M R)_kj = b_k^T Msum_j b_j for k an ancestor of j (or j),
 * [R^T (Q - C - M Rdot zd)]_j = b_j^T Psum_j. */
static void assemble_joint_space(const mbs_model *m, mbs_data *d, int with_mass, int with_force)
{
    int nd = m->n_dof;
    if (with_mass) memset(d->M, 0, nd * nd * sizeof(double));
    for (int j = 0; j < m->n_bodies; j++) {
        int dj = m->dof_of_body[j];
        if (dj < 0) continue;
        const double *bj = d->b + 6 * j;
        if (with_force) d->Q[dj] = dot6(bj, d->Psum + 6 * j);
        if (!with_mass) continue;
        double F[6];
        mat6_vec(d->Msum + 36 * j, bj, F);
        d->M[nd * dj + dj] = dot6(bj, F);
        for (int k = m->parent[j]; k >= 0; k = m->parent[k]) {
            int dk = m->dof_of_body[k];
            if (dk < 0) continue;
            double v = dot6(d->b + 6 * k, F);
            d->M[nd * dk + dj] = v;
            d->M[nd * dj + dk] = v;
        }
    }
}

/* J (3 x nd, row-major) of the velocity of a marker: column k = b_k,t + b_k,r x r. */
void mbs_point_jacobian(const mbs_model *m, const mbs_data *d, int marker, double *J)
{
    int nd = m->n_dof;
    memset(J, 0, 3 * nd * sizeof(double));
    const double *r = d->mpos + 3 * marker;
    for (int k = m->marker_body[marker]; k >= 0; k = m->parent[k]) {
        int dk = m->dof_of_body[k];
        if (dk < 0) continue;
        const double *b = d->b + 6 * k;
        double c[3];
        cross(b + 3, r, c);
        J[dk] = b[0] + c[0];
        J[nd + dk] = b[1] + c[1];
        J[2 * nd + dk] = b[2] + c[2];
    }
}

/* row = e^T (J_to - J_from): the derivative of an element's length. */
static void length_gradient(const mbs_model *m, mbs_data *d, int from, int to, const double *e, double *row)
{
    int nd = m->n_dof;
    double *Jp = d->work + 14 * nd, *Jq = Jp + 3 * nd; /* 6 nd scratch, see kernel.h */
    mbs_point_jacobian(m, d, from, Jp);
    mbs_point_jacobian(m, d, to, Jq);
    for (int c = 0; c < nd; c++)
        row[c] = e[0] * (Jq[c] - Jp[c]) + e[1] * (Jq[nd + c] - Jp[nd + c]) + e[2] * (Jq[2 * nd + c] - Jp[2 * nd + c]);
}

/* Cut-joint constraints: Phi, Phi_z, dPhi/dt = Phi_z zd and dot(Phi_z) zd. */
static void cut_constraints(const mbs_model *m, mbs_data *d)
{
    int nd = m->n_dof;
    for (int c = 0; c < m->n_cuts; c++) {
        int row = m->cut_row[c], p = m->cut_marker[2 * c], q = m->cut_marker[2 * c + 1];
        const double *rp = d->mpos + 3 * p, *rq = d->mpos + 3 * q;
        const double *vp = d->mvel + 3 * p, *vq = d->mvel + 3 * q;
        const double *ap = d->macc0 + 3 * p, *aq = d->macc0 + 3 * q;
        if (m->cut_type[c] == MBS_CUT_POINT) {
            double *Jp = d->work + 14 * nd, *Jq = Jp + 3 * nd;
            mbs_point_jacobian(m, d, p, Jp);
            mbs_point_jacobian(m, d, q, Jq);
            for (int r = 0; r < 3; r++) {
                d->Phi[row + r] = rp[r] - rq[r];
                d->Phid[row + r] = vp[r] - vq[r];
                d->Phizd_zd[row + r] = ap[r] - aq[r];
                for (int k = 0; k < nd; k++) d->Phiz[nd * (row + r) + k] = Jp[nd * r + k] - Jq[nd * r + k];
            }
        } else {
            double e[3], rate, length = element_geometry(d, p, q, e, &rate);
            double dv[3] = {vq[0] - vp[0], vq[1] - vp[1], vq[2] - vp[2]};
            double da[3] = {aq[0] - ap[0], aq[1] - ap[1], aq[2] - ap[2]};
            d->Phi[row] = length - m->cut_length[c];
            d->Phid[row] = rate;
            /* d2|d|/dt2 = e.a + (v.v - (e.v)^2)/|d| */
            d->Phizd_zd[row] = dot3(e, da) + (length > 0.0 ? (dot3(dv, dv) - rate * rate) / length : 0.0);
            length_gradient(m, d, p, q, e, d->Phiz + nd * row);
        }
    }
}

int mbs_evaluate(const mbs_model *m, mbs_data *d, const double *z, const double *zd,
                 const double *force, int flags)
{
    int with_mass = (flags & MBS_EVAL_MASS) != 0, with_force = (flags & MBS_EVAL_FORCE) != 0;
    kinematics_base_to_tip(m, d, z, zd);
    marker_kinematics(m, d);
    body_mass_and_forces(m, d, z, zd, force, with_force, NULL);
    composite_tip_to_base(m, d, with_mass, with_force);
    assemble_joint_space(m, d, with_mass, with_force);
    if ((flags & MBS_EVAL_CONSTRAINTS) && m->n_cut_rows > 0) cut_constraints(m, d);
    return MBS_OK;
}

/* Forward dynamics of an open tree in O(N): articulated inertias in composite
 * coordinates. Because every quantity is referred to the global origin, the
 * recursion needs no transformation between bodies. With d_k = bdot_k zd_k and
 * the joint force f_k = IA_k Zdot_k + pA_k (leaf: IA = Mbar, pA = -Qbar):
 *   tip to base: U = IA b, D = b^T U, u = -U^T d - b^T pA,
 *                IA_parent += IA - U U^T / D,  pA_parent += pA + IA d + U u / D
 *   base to tip: zdd_k = (u - U^T Zdot_parent) / D,  Zdot_k = Zdot_parent + b zdd_k + d_k
 * It solves the same equations as R^T M R zdd = R^T (Q - C - M Rdot zd). */
static int articulated_dynamics(const mbs_model *m, mbs_data *d, const double *z, const double *zd,
                                const double *force, double *zdd);

static int articulated_forward_dynamics(const mbs_model *m, mbs_data *d, const double *z, const double *zd,
                                        const double *force, double *zdd)
{
    kinematics_base_to_tip(m, d, z, zd);
    force_marker_kinematics(m, d);
    return articulated_dynamics(m, d, z, zd, force, zdd);
}

/* The recursion at the kinematics in d (of z, zd): body forces, tip to base, base to tip. */
static int articulated_dynamics(const mbs_model *m, mbs_data *d, const double *z, const double *zd,
                                const double *force, double *zdd)
{
    static const double zero6[6] = {0, 0, 0, 0, 0, 0};
    int nb = m->n_bodies;
    unsigned char welded[nb > 0 ? nb : 1];   /* fixed to the ground: outside the recursion (topological order) */
    for (int k = 0; k < nb; k++)
        welded[k] = m->dof_of_body[k] < 0 && (m->parent[k] < 0 || welded[m->parent[k]]);
    body_mass_and_forces(m, d, z, zd, force, 1, welded);
    double *IA = d->Msum, *pA = d->Psum;
    memcpy(IA, d->Mbar, 36 * nb * sizeof(double));
    for (int r = 0; r < 6 * nb; r++) pA[r] = -d->Qbar[r];
    for (int k = nb - 1; k >= 0; k--) {
        if (welded[k]) continue;
        int i = m->parent[k], dof = m->dof_of_body[k];
        double *I = IA + 36 * k, *p = pA + 6 * k, dk[6];
        const double *Zd0_i = i >= 0 ? d->Zd0 + 6 * i : zero6;
        for (int r = 0; r < 6; r++) dk[r] = d->Zd0[6 * k + r] - Zd0_i[r];
        double Id[6];
        mat6_vec(I, dk, Id);
        if (dof >= 0) {
            const double *b = d->b + 6 * k;
            double *U = d->art_U + 6 * k;
            mat6_vec(I, b, U);
            double D = dot6(b, U);
            if (!(D > 0.0)) return MBS_ERR_NOT_POSITIVE_DEFINITE;
            double u = -dot6(U, dk) - dot6(b, p);
            d->art_D[k] = D;
            d->art_u[k] = u;
            if (i < 0) continue;
            double *Ip = IA + 36 * i, *pp = pA + 6 * i, inv = 1.0 / D;
            for (int r = 0; r < 6; r++) {
                for (int c = 0; c < 6; c++) Ip[6 * r + c] += I[6 * r + c] - U[r] * U[c] * inv;
                pp[r] += p[r] + Id[r] + U[r] * u * inv;
            }
        } else {
            if (i < 0) continue;
            double *Ip = IA + 36 * i, *pp = pA + 6 * i;
            for (int r = 0; r < 36; r++) Ip[r] += I[r];
            for (int r = 0; r < 6; r++) pp[r] += p[r] + Id[r];
        }
    }
    for (int k = 0; k < nb; k++) {
        int i = m->parent[k], dof = m->dof_of_body[k];
        const double *Zdd_i = i >= 0 ? d->Zdd + 6 * i : zero6;
        const double *Zd0_i = i >= 0 ? d->Zd0 + 6 * i : zero6;
        double *Zdd_k = d->Zdd + 6 * k, qdd = 0.0;
        if (dof >= 0) {
            qdd = (d->art_u[k] - dot6(d->art_U + 6 * k, Zdd_i)) / d->art_D[k];
            zdd[dof] = qdd;
        }
        const double *b = d->b + 6 * k;
        for (int r = 0; r < 6; r++) Zdd_k[r] = Zdd_i[r] + b[r] * qdd + (d->Zd0[6 * k + r] - Zd0_i[r]);
    }
    for (int k = 0; k < m->n_dof; k++)
        if (!isfinite(zdd[k])) return MBS_ERR_NOT_FINITE;
    return MBS_OK;
}

/* A = M + alpha Phi_z^T Phi_z (into d->A, or only M when there are no cuts). */
static void penalized_mass(const mbs_model *m, const mbs_settings *s, mbs_data *d, double *A, double scale)
{
    int nd = m->n_dof, nr = m->n_cut_rows;
    memcpy(A, d->M, nd * nd * sizeof(double));
    double a = s->alpha * scale;
    for (int r = 0; r < nr; r++) {
        const double *row = d->Phiz + nd * r;
        for (int i = 0; i < nd; i++) {
            if (row[i] == 0.0) continue;
            double ai = a * row[i];
            for (int j = 0; j < nd; j++) A[nd * i + j] += ai * row[j];
        }
    }
}

/* y += scale Phi_z^T x */
static void add_phiz_transpose(const mbs_model *m, const mbs_data *d, const double *x, double scale, double *y)
{
    int nd = m->n_dof;
    for (int r = 0; r < m->n_cut_rows; r++) {
        double xr = scale * x[r];
        if (xr == 0.0) continue;
        const double *row = d->Phiz + nd * r;
        for (int k = 0; k < nd; k++) y[k] += row[k] * xr;
    }
}

/* The W-orthogonal projection onto Phi_z x + offset = 0 with the factor L of the
 * penalized matrix T = W + kappa Phi_z^T Phi_z: solve T x = rhs0 - Phi_z^T s, starting
 * from s = kappa offset (the single projection of seed 000 §2; docs/theory.md), then
 * s <- s + kappa (Phi_z x + offset) until the constraint holds to proj_tol. The single
 * solve leaves a residual of about W / (kappa |Phi_z|^2) of the unprojected one: small
 * with kappa = alpha in the RK4 projection, but with alpha h^2/4 in the trapezoidal rule
 * (2.5 at alpha = 1e7, h = 1 ms) a light mechanism keeps ~1e-4 of its velocity
 * violation. The iterations (an augmented Lagrangian on the projection, one
 * back-substitution each) remove it; their fixed point is the exact projection. */
static void iterated_projection(const mbs_model *m, const mbs_settings *s, mbs_data *d, const double *L,
                                const double *rhs0, const double *offset, double kappa, double *x)
{
    int nd = m->n_dof, nr = m->n_cut_rows;
    double *sigma = d->work + 20 * nd + 2 * nr, *residual = sigma + nr;
    for (int r = 0; r < nr; r++) sigma[r] = offset ? kappa * offset[r] : 0.0;
    double previous = INFINITY;
    for (int it = 0;; it++) {
        memcpy(x, rhs0, nd * sizeof(double));
        add_phiz_transpose(m, d, sigma, -1.0, x);
        cholesky_solve(L, nd, x);
        double worst = 0.0;
        for (int r = 0; r < nr; r++) {
            const double *row = d->Phiz + nd * r;
            double value = offset ? offset[r] : 0.0;
            for (int k = 0; k < nd; k++) value += row[k] * x[k];
            residual[r] = value;
            worst = fmax(worst, fabs(value));
        }
        /* stop when met, after proj_max_iter refinements, or when rounding stalls it */
        if (worst <= s->proj_tol || it >= s->proj_max_iter || !(worst < previous)) break;
        previous = worst;
        for (int r = 0; r < nr; r++) sigma[r] += kappa * residual[r];
    }
}

/* Accelerations: (M + a Phi_z^T Phi_z) zdd = Q - a Phi_z^T (dot(Phi_z) zd + 2 xi w Phi_dot + w^2 Phi) - Phi_z^T lambda,
 * lambda <- lambda + a (Phi_ddot + 2 xi w Phi_dot + w^2 Phi) (augmented Lagrangian; docs/theory.md, "Closed loops"). */
int mbs_accelerations(const mbs_model *m, const mbs_settings *s, mbs_data *d,
                      const double *z, const double *zd, const double *force, double *zdd)
{
    int nd = m->n_dof, nr = m->n_cut_rows;
    if (nr == 0 && s->forward_dynamics == MBS_FORWARD_ARTICULATED)
        return articulated_forward_dynamics(m, d, z, zd, force, zdd);
    mbs_evaluate(m, d, z, zd, force, MBS_EVAL_MASS | MBS_EVAL_FORCE | MBS_EVAL_CONSTRAINTS);
    if (nr == 0) {
        memcpy(d->A, d->M, nd * nd * sizeof(double));
        if (cholesky(d->A, nd)) return MBS_ERR_NOT_POSITIVE_DEFINITE;
        memcpy(zdd, d->Q, nd * sizeof(double));
        cholesky_solve(d->A, nd, zdd);
        return MBS_OK;
    }
    double *target = d->work + 20 * nd, *lambda = target + nr, *prev = d->work;
    double w = s->omega, xi = s->xi;
    for (int r = 0; r < nr; r++) {
        /* Phi_ddot must equal -(2 xi w Phi_dot + w^2 Phi); target = dot(Phi_z) zd + 2 xi w Phi_dot + w^2 Phi */
        target[r] = d->Phizd_zd[r] + 2.0 * xi * w * d->Phid[r] + w * w * d->Phi[r];
        lambda[r] = 0.0;
    }
    penalized_mass(m, s, d, d->A, 1.0);
    if (cholesky(d->A, nd)) return MBS_ERR_NOT_POSITIVE_DEFINITE;
    for (int it = 0; it <= s->al_max_iter; it++) {
        memcpy(zdd, d->Q, nd * sizeof(double));
        add_phiz_transpose(m, d, target, -s->alpha, zdd);
        add_phiz_transpose(m, d, lambda, -1.0, zdd);
        cholesky_solve(d->A, nd, zdd);
        double change = 0.0;
        for (int k = 0; k < nd; k++) {
            if (it > 0) change = fmax(change, fabs(zdd[k] - prev[k]));
            prev[k] = zdd[k];
        }
        if (it > 0 && change < s->al_tol) break;
        for (int r = 0; r < nr; r++) {
            const double *row = d->Phiz + nd * r;
            double acc = 0.0;
            for (int k = 0; k < nd; k++) acc += row[k] * zdd[k];
            lambda[r] += s->alpha * (acc + target[r]);
        }
    }
    for (int k = 0; k < nd; k++)
        if (!isfinite(zdd[k])) return MBS_ERR_NOT_FINITE;
    return MBS_OK;
}

/* kernel.h. mbs_update_elements computed the kinematics of d->z, d->zd and every marker (a
 * superset of the force markers), so the articulated recursion starts from them; the
 * mass-matrix and cut-joint paths evaluate afresh. */
int mbs_accelerations_updated(const mbs_model *m, const mbs_settings *s, mbs_data *d, const double *force,
                              double *zdd)
{
    if (m->n_cut_rows == 0 && s->forward_dynamics == MBS_FORWARD_ARTICULATED)
        return articulated_dynamics(m, d, d->z, d->zd, force, zdd);
    return mbs_accelerations(m, s, d, d->z, d->zd, force, zdd);
}

/* Mass-orthogonal projections after a step (docs/theory.md, "Closed loops"):
 * positions (M + a Phi_z^T Phi_z) dz = -a Phi_z^T Phi, iterated; then velocities
 * (M + a Phi_z^T Phi_z) zd = M zd*, iterated to Phi_z zd = 0 (iterated_projection). */
int mbs_project(const mbs_model *m, const mbs_settings *s, mbs_data *d)
{
    int nd = m->n_dof, nr = m->n_cut_rows;
    if (nr == 0) return MBS_OK;
    double *dz = d->work;
    int converged = 0;
    for (int it = 0; it <= s->proj_max_iter; it++) {
        mbs_evaluate(m, d, d->z, d->zd, NULL, MBS_EVAL_MASS | MBS_EVAL_CONSTRAINTS);
        double violation = 0.0;
        for (int r = 0; r < nr; r++) violation = fmax(violation, fabs(d->Phi[r]));
        if (violation < s->proj_tol) { converged = 1; break; }
        if (it == s->proj_max_iter) break;
        penalized_mass(m, s, d, d->A, 1.0);
        if (cholesky(d->A, nd)) return MBS_ERR_NOT_POSITIVE_DEFINITE;
        memset(dz, 0, nd * sizeof(double));
        add_phiz_transpose(m, d, d->Phi, -s->alpha, dz);
        cholesky_solve(d->A, nd, dz);
        for (int k = 0; k < nd; k++) d->z[k] += dz[k];
    }
    penalized_mass(m, s, d, d->A, 1.0);
    if (cholesky(d->A, nd)) return MBS_ERR_NOT_POSITIVE_DEFINITE;
    double *rhs = d->work + nd;   /* M zd*; the RK4 stage vectors there are spent */
    for (int i = 0; i < nd; i++) {
        double sum = 0.0;
        for (int j = 0; j < nd; j++) sum += d->M[nd * i + j] * d->zd[j];
        rhs[i] = sum;
    }
    iterated_projection(m, s, d, d->A, rhs, NULL, s->alpha, d->zd);
    return converged ? MBS_OK : MBS_ERR_PROJECTION;
}

/* Lengths and rates of the force elements and drives at the state in d (kinematics only). */
void mbs_update_elements(const mbs_model *m, mbs_data *d)
{
    kinematics_base_to_tip(m, d, d->z, d->zd);
    marker_kinematics(m, d);
    for (int k = 0; k < m->n_actuators; k++) {
        double e[3];
        d->act_length[k] = element_geometry(d, m->actuator_marker[2 * k], m->actuator_marker[2 * k + 1], e,
                                            &d->act_rate[k]);
    }
    joint_drives(m, d, d->z, d->zd, NULL, 0);
    for (int k = 0; k < m->n_springs; k++) {
        double e[3];
        d->spring_length[k] = element_geometry(d, m->spring_marker[2 * k], m->spring_marker[2 * k + 1], e,
                                               &d->spring_rate[k]);
    }
}

/* Classical fourth-order Runge-Kutta (seed 001) with the actuator forces held
 * over the step, then the projections when the model has cut joints. */
int mbs_step_rk4(const mbs_model *m, const mbs_settings *s, mbs_data *d, double h)
{
    int nd = m->n_dof, err;
    if (!(h > 0.0 && isfinite(h))) return MBS_ERR_STEP;
    double *z0 = d->work + nd, *zd0 = z0 + nd, *zs = zd0 + nd, *zds = zs + nd;
    double *sum_zd = zds + nd, *sum_zdd = sum_zd + nd, *acc = sum_zdd + nd;
    memcpy(z0, d->z, nd * sizeof(double));
    memcpy(zd0, d->zd, nd * sizeof(double));
    static const double stage_c[3] = {0.5, 0.5, 1.0};
    static const double weight[4] = {1.0, 2.0, 2.0, 1.0};
    memcpy(zs, z0, nd * sizeof(double));
    memcpy(zds, zd0, nd * sizeof(double));
    for (int stage = 0; stage < 4; stage++) {
        if ((err = mbs_accelerations(m, s, d, zs, zds, d->actuator_force, acc))) return err;
        if (stage == 0) memcpy(d->zdd, acc, nd * sizeof(double));
        double wgt = weight[stage];
        for (int k = 0; k < nd; k++) {
            double zd_stage = zds[k];
            if (stage == 0) { sum_zd[k] = zd_stage; sum_zdd[k] = acc[k]; }
            else { sum_zd[k] += wgt * zd_stage; sum_zdd[k] += wgt * acc[k]; }
            if (stage < 3) {
                zs[k] = z0[k] + stage_c[stage] * h * zd_stage;
                zds[k] = zd0[k] + stage_c[stage] * h * acc[k];
            }
        }
    }
    for (int k = 0; k < nd; k++) {
        d->z[k] = z0[k] + h / 6.0 * sum_zd[k];
        d->zd[k] = zd0[k] + h / 6.0 * sum_zdd[k];
        if (!isfinite(d->z[k]) || !isfinite(d->zd[k])) return MBS_ERR_NOT_FINITE;
    }
    d->t[0] += h;
    d->zdd_valid = 0;
    err = mbs_project(m, s, d);
    mbs_update_elements(m, d);   /* lengths and rates at the new state, for the coupling */
    return err;
}

/* ---------- implicit trapezoidal rule, index-3 augmented Lagrangian (ALi3-P, seed 000) ---------- */

/* f = h^2/4 (M zdd + Phi_z^T (a Phi + lambda) - Q) at z, with zd and zdd from
 * the trapezoidal relations zd = 2/h z + zd_hat, zdd = 4/h^2 z + zdd_hat. */
static void trapezoidal_residual(const mbs_model *m, const mbs_settings *s, mbs_data *d, const double *z,
                                 const double *zd_hat, const double *zdd_hat, double h,
                                 double *zd, double *zdd, double *f, int update_lambda)
{
    int nd = m->n_dof, nr = m->n_cut_rows;
    for (int k = 0; k < nd; k++) {
        zd[k] = 2.0 / h * z[k] + zd_hat[k];
        zdd[k] = 4.0 / (h * h) * z[k] + zdd_hat[k];
    }
    mbs_evaluate(m, d, z, zd, d->actuator_force, MBS_EVAL_MASS | MBS_EVAL_FORCE | MBS_EVAL_CONSTRAINTS);
    for (int i = 0; i < nd; i++) {
        double sum = -d->Q[i];
        for (int j = 0; j < nd; j++) sum += d->M[nd * i + j] * zdd[j];
        f[i] = sum;
    }
    double *mult = d->work + 20 * nd + nr; /* a Phi + lambda */
    /* lambda_{i+1} = lambda_i + a Phi(z_{i+1}): the multiplier update of ALi3 at the new iterate */
    if (update_lambda)
        for (int r = 0; r < nr; r++) d->lambda[r] += s->alpha * d->Phi[r];
    for (int r = 0; r < nr; r++) mult[r] = s->alpha * d->Phi[r] + d->lambda[r];
    add_phiz_transpose(m, d, mult, 1.0, f);
    for (int i = 0; i < nd; i++) f[i] *= h * h / 4.0;
}

/* Analytic tangent: M + h^2/4 a Phi_z^T Phi_z + sum_springs (h/2 c + h^2/4 k) L_z^T L_z
 * (the force-element stiffness and damping; the geometric terms of gravity and
 * the velocity-dependent inertia forces are neglected, as is usual for ALi3). */
static void analytic_tangent(const mbs_model *m, const mbs_settings *s, mbs_data *d, double h, double *T)
{
    int nd = m->n_dof;
    penalized_mass(m, s, d, T, h * h / 4.0);
    double *row = d->work + 12 * nd;
    for (int k = 0; k < m->n_springs; k++) {
        int from = m->spring_marker[2 * k], to = m->spring_marker[2 * k + 1];
        const double *p = m->spring_param + 3 * k;
        double e[3], rate;
        element_geometry(d, from, to, e, &rate);
        length_gradient(m, d, from, to, e, row);
        double c = h / 2.0 * p[1] + h * h / 4.0 * p[0];
        for (int i = 0; i < nd; i++)
            for (int j = 0; j < nd; j++) T[nd * i + j] += c * row[i] * row[j];
    }
}

int mbs_step_trapezoidal(const mbs_model *m, const mbs_settings *s, mbs_data *d, double h)
{
    int nd = m->n_dof, nr = m->n_cut_rows, err;
    if (!(h > 0.0 && isfinite(h))) return MBS_ERR_STEP;
    double *zd_hat = d->work + nd, *zdd_hat = zd_hat + nd, *zd = zdd_hat + nd, *zdd = zd + nd;
    double *f = zdd + nd, *dz = f + nd, *fp = dz + nd, *zp = fp + nd, *zdp = zp + nd, *zddp = zdp + nd;
    if (!d->zdd_valid) {
        if ((err = mbs_accelerations(m, s, d, d->z, d->zd, d->actuator_force, d->zdd))) return err;
        d->zdd_valid = 1;
    }
    for (int k = 0; k < nd; k++) {
        zd_hat[k] = -(2.0 / h * d->z[k] + d->zd[k]);
        zdd_hat[k] = -(4.0 / (h * h) * d->z[k] + 4.0 / h * d->zd[k] + d->zdd[k]);
        d->z[k] += h * d->zd[k] + 0.5 * h * h * d->zdd[k]; /* predictor */
    }
    int converged = 0, it;
    for (it = 0; it < s->newton_max_iter; it++) {
        trapezoidal_residual(m, s, d, d->z, zd_hat, zdd_hat, h, zd, zdd, f, it > 0);
        if (s->tangent == MBS_TANGENT_FINITE_DIFFERENCE) {
            /* T = df/dz column by column; restore the evaluation at z afterwards */
            for (int c = 0; c < nd; c++) {
                double step = s->fd_step * fmax(1.0, fabs(d->z[c]));
                memcpy(zp, d->z, nd * sizeof(double));
                zp[c] += step;
                trapezoidal_residual(m, s, d, zp, zd_hat, zdd_hat, h, zdp, zddp, fp, 0);
                for (int r = 0; r < nd; r++) d->T[nd * r + c] = (fp[r] - f[r]) / step;
            }
            trapezoidal_residual(m, s, d, d->z, zd_hat, zdd_hat, h, zd, zdd, f, 0);
            /* not symmetric in general (gyroscopic and damping terms): LU */
            memcpy(d->A, d->T, nd * nd * sizeof(double));
            for (int k = 0; k < nd; k++) dz[k] = -f[k];
            if (lu_solve(d->A, nd, dz)) return MBS_ERR_NOT_POSITIVE_DEFINITE;
        } else {
            analytic_tangent(m, s, d, h, d->T);
            memcpy(d->A, d->T, nd * nd * sizeof(double));
            if (cholesky(d->A, nd)) return MBS_ERR_NOT_POSITIVE_DEFINITE;
            for (int k = 0; k < nd; k++) dz[k] = -f[k];
            cholesky_solve(d->A, nd, dz);
        }
        double step_norm = 0.0;
        for (int k = 0; k < nd; k++) {
            d->z[k] += dz[k];
            step_norm = fmax(step_norm, fabs(dz[k]));
        }
        if (!isfinite(step_norm)) return MBS_ERR_NOT_FINITE;
        if (step_norm < s->newton_tol) { converged = 1; break; }
    }
    d->last_iterations = it + 1;
    if (!converged) return MBS_ERR_NEWTON;
    for (int k = 0; k < nd; k++) {
        d->zd[k] = 2.0 / h * d->z[k] + zd_hat[k];
        d->zdd[k] = 4.0 / (h * h) * d->z[k] + zdd_hat[k];
    }
    if (nr > 0) {
        /* velocity and acceleration projections with the tangent T and
         * W = T - h^2/4 a Phi_z^T Phi_z (= M + h/2 C + h^2/4 K):
         * T zd = W zd*,  T zdd = W zdd* - h^2/4 a Phi_z^T dot(Phi_z) zd, each iterated to the
         * exact projection (iterated_projection) */
        mbs_evaluate(m, d, d->z, d->zd, d->actuator_force, MBS_EVAL_MASS | MBS_EVAL_FORCE | MBS_EVAL_CONSTRAINTS);
        analytic_tangent(m, s, d, h, d->T);
        memcpy(d->W, d->T, nd * nd * sizeof(double));
        double a = s->alpha * h * h / 4.0;
        for (int r = 0; r < nr; r++) {
            const double *row = d->Phiz + nd * r;
            for (int i = 0; i < nd; i++)
                for (int j = 0; j < nd; j++) d->W[nd * i + j] -= a * row[i] * row[j];
        }
        memcpy(d->A, d->T, nd * nd * sizeof(double));
        if (cholesky(d->A, nd)) return MBS_ERR_NOT_POSITIVE_DEFINITE;
        for (int i = 0; i < nd; i++) {
            double sum = 0.0;
            for (int j = 0; j < nd; j++) sum += d->W[nd * i + j] * d->zd[j];
            fp[i] = sum;
        }
        iterated_projection(m, s, d, d->A, fp, NULL, a, d->zd);
        mbs_evaluate(m, d, d->z, d->zd, d->actuator_force, MBS_EVAL_CONSTRAINTS);
        for (int i = 0; i < nd; i++) {
            double sum = 0.0;
            for (int j = 0; j < nd; j++) sum += d->W[nd * i + j] * d->zdd[j];
            fp[i] = sum;
        }
        iterated_projection(m, s, d, d->A, fp, d->Phizd_zd, a, d->zdd);
    }
    d->t[0] += h;
    d->zdd_valid = 1;
    mbs_update_elements(m, d);
    return MBS_OK;
}

/* rows dL_a/dz of the actuator lengths at z (zd taken from d->zd for the rates) */
void mbs_actuator_jacobian(const mbs_model *m, mbs_data *d, const double *z, double *Lz)
{
    mbs_evaluate(m, d, z, d->zd, NULL, 0);
    for (int k = 0; k < m->n_actuators; k++) {
        int from = m->actuator_marker[2 * k], to = m->actuator_marker[2 * k + 1];
        double e[3], rate;
        element_geometry(d, from, to, e, &rate);
        length_gradient(m, d, from, to, e, Lz + m->n_dof * k);
    }
}

/* kernel.h. A drive pushes with its force plus a damping term in its rate (damped_drive), so the
 * accelerations are affine in the forces and d zdd / d force_k = M^-1 g_k, g_k the generalized
 * force of a unit push: L_z^T for an element (its length gradient, by virtual power), the unit
 * vector of its coordinate for a joint drive (joint_drives). */
int mbs_drive_response(const mbs_model *m, mbs_data *d, const double *z, const double *zd, int n,
                       const long *drives, double *out)
{
    int nd = m->n_dof, na = m->n_actuators;
    if (m->n_cut_rows > 0) return MBS_ERR_NOT_APPLICABLE;
    mbs_evaluate(m, d, z, zd, NULL, MBS_EVAL_MASS);
    memcpy(d->A, d->M, nd * nd * sizeof(double));
    if (cholesky(d->A, nd)) return MBS_ERR_NOT_POSITIVE_DEFINITE;
    double *g = d->work; /* nd (length_gradient's scratch lies beyond 14 nd) */
    for (int j = 0; j < n; j++) {
        long k = drives[j];
        if (k < 0 || k >= na + nd) return MBS_ERR_NOT_APPLICABLE;
        if (k < na) {
            int from = m->actuator_marker[2 * k], to = m->actuator_marker[2 * k + 1];
            double e[3], rate;
            element_geometry(d, from, to, e, &rate);
            length_gradient(m, d, from, to, e, g);
        } else {
            for (int c = 0; c < nd; c++) g[c] = c == k - na ? 1.0 : 0.0;
        }
        cholesky_solve(d->A, nd, g);
        for (int r = 0; r < nd; r++) out[r * n + j] = g[r];
    }
    return MBS_OK;
}

/* kinetic = 1/2 sum Z^T Mbar Z, potential = -sum m gravity.g + sum 1/2 k (L - L0)^2 at the state in d */
void mbs_energy(const mbs_model *m, mbs_data *d, double *kinetic_potential)
{
    mbs_evaluate(m, d, d->z, d->zd, NULL, 0);
    double kinetic = 0.0, potential = 0.0;
    for (int k = 0; k < m->n_bodies; k++) {
        double t[6];
        mat6_vec(d->Mbar + 36 * k, d->Z + 6 * k, t);
        kinetic += 0.5 * dot6(d->Z + 6 * k, t);
        potential -= m->mass[k] * dot3(m->gravity, d->g + 3 * k);
    }
    for (int k = 0; k < m->n_springs; k++) {
        double stretch = d->spring_length[k] - m->spring_param[3 * k + 2];
        potential += 0.5 * m->spring_param[3 * k] * stretch * stretch;
    }
    kinetic_potential[0] = kinetic;
    kinetic_potential[1] = potential;
}
