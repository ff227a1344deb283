/* Semi-recursive multibody kernel: the declarations shared by kernel.c and the
 * cffi binding (cosim/multibody/_build.py passes this file, minus its
 * preprocessor lines, to ffi.cdef — so it must stay plain C declarations).
 *
 * Conventions (all SI, global axes):
 *   3-vectors, 3x3 matrices row-major; 6-vectors [translation(3), rotation(3)];
 *   6x6 matrices row-major. A body's pose maps a point given at the reference
 *   pose x_ref (the geometry of the model file, z = 0) to x = rot*x_ref + pos.
 *   Z = [s_dot; omega] is the composite ("origin") velocity of a body: s_dot is
 *   the velocity of the body point that coincides with the global origin.
 */
#ifndef HYDROCOSIM_MBS_KERNEL_H
#define HYDROCOSIM_MBS_KERNEL_H

/* joint types */
#define MBS_JOINT_FIXED 0
#define MBS_JOINT_REVOLUTE 1
#define MBS_JOINT_PRISMATIC 2
/* cut-joint types */
#define MBS_CUT_POINT 0
#define MBS_CUT_DISTANCE 1
/* tangent of the trapezoidal Newton iteration */
#define MBS_TANGENT_ANALYTIC 0
#define MBS_TANGENT_FINITE_DIFFERENCE 1
/* forward dynamics of an open tree */
#define MBS_FORWARD_MASS_MATRIX 0   /* assemble R^T M R, Cholesky (seed 001 eq. 9): O(N^2) + O(N^3) */
#define MBS_FORWARD_ARTICULATED 1   /* articulated inertias in composite coordinates: O(N) */
/* return codes */
#define MBS_OK 0
#define MBS_ERR_NOT_POSITIVE_DEFINITE 1
#define MBS_ERR_NEWTON 2
#define MBS_ERR_PROJECTION 3
#define MBS_ERR_NOT_FINITE 4
#define MBS_ERR_STEP 5              /* the step h is not a positive finite number */
#define MBS_ERR_NOT_APPLICABLE 6    /* mbs_drive_response: a model with cut joints, or no such drive */

/* Constant model data (Pinocchio's Model): flat arrays, bodies in topological
 * order (parent index < own index, -1 = ground). */
typedef struct {
    int n_bodies, n_dof, n_markers, n_springs, n_actuators, n_loads, n_cuts, n_cut_rows;
    const int *parent;          /* [nb] parent body of each body's inboard joint */
    const int *joint_type;      /* [nb] MBS_JOINT_* */
    const int *dof_of_body;     /* [nb] index of the joint coordinate, -1 if fixed */
    const double *joint_point;  /* [3 nb] point on the joint axis, reference pose */
    const double *joint_axis;   /* [3 nb] unit axis, reference pose */
    const double *mass;         /* [nb] kg */
    const double *com;          /* [3 nb] centre of mass, reference pose */
    const double *inertia;      /* [9 nb] about the centre of mass, reference axes */
    const int *marker_body;     /* [nm] body of each marker, -1 = ground */
    const double *marker_point; /* [3 nm] reference pose */
    const int *spring_marker;   /* [2 ns] from, to */
    const double *spring_param; /* [3 ns] stiffness N/m, damping N s/m, free length m */
    const int *actuator_marker; /* [2 na] from, to */
    const int *load_marker;     /* [nl] */
    const double *load_value;   /* [6 nl] force N, torque N m, global, constant */
    const int *cut_type;        /* [nc] MBS_CUT_* */
    const int *cut_marker;      /* [2 nc] */
    const double *cut_length;   /* [nc] distance constraints: the length, m */
    const int *cut_row;         /* [nc] first row of the cut in Phi */
    double gravity[3];          /* m/s^2 */
} mbs_model;

/* Numerical settings (seed 000 / notes: alpha = 1e7, omega = 10, xi = 1). */
typedef struct {
    double alpha, omega, xi;    /* penalty factor, Baumgarte frequency and damping */
    int al_max_iter;            /* augmented-Lagrangian iterations per evaluation */
    double al_tol;              /* on the change of zdd, 1/s^2 */
    int proj_max_iter;          /* Newton iterations of the position projection */
    double proj_tol;            /* on |Phi|_inf, m */
    int newton_max_iter;        /* trapezoidal rule */
    double newton_tol;          /* on |dz|_inf */
    int tangent;                /* MBS_TANGENT_* */
    double fd_step;             /* relative perturbation of the finite-difference tangent */
    int forward_dynamics;       /* MBS_FORWARD_* (open trees; cut joints always use the mass matrix) */
} mbs_settings;

/* Drives: the inputs through which the outside (the hydraulics) moves the machine, in one
 * flat array of n_actuators + n_dof entries, the layout of actuator_force, act_length and
 * act_rate (and of every `force` argument below):
 *   [0, na)        linear actuators: force along the line between their two markers (N,
 *                  positive pushes them apart); length and rate are the pin-to-pin distance
 *                  and its rate;
 *   [na, na + nd)  joint drives, one per joint coordinate j: a generalized force on z_j
 *                  (N m on a revolute joint, N on a prismatic one), applied as an equal and
 *                  opposite pair on the joint's child and parent bodies (a torque about the
 *                  axis, or a force along it); length and rate are z_j and zd_j.
 * A joint drive does work only on its own coordinate: the pair cancels in every subtree
 * that holds both bodies, so b_k^T Psum_k gets it for k = j only. */

/* Per-evaluation workspace (Pinocchio's Data); every buffer is allocated once
 * by the binding. */
typedef struct {
    double *t;                  /* [1] s */
    double *z, *zd, *zdd;       /* [nd] joint coordinates, rates, accelerations */
    double *actuator_force;     /* [na + nd] drive forces (see Drives): actuators, then joint drives */
    double *lambda;             /* [nr] multipliers kept between trapezoidal steps */
    int zdd_valid;              /* zdd holds the accelerations of the current state */
    int last_iterations;        /* Newton iterations of the last trapezoidal step */
    /* per body, filled by the passes */
    double *rot, *pos;          /* [9 nb], [3 nb] pose */
    double *axis, *jpoint;      /* [3 nb] joint axis and point, global */
    double *b, *Z, *Zd0;        /* [6 nb] R column, velocity, acceleration at zdd = 0 */
    double *g, *gd;             /* [3 nb] centre of mass and its velocity */
    double *Mbar;               /* [36 nb] body mass matrix in composite coordinates */
    double *Qbar;               /* [6 nb] body forces incl. velocity terms */
    double *Msum, *Psum;        /* [36 nb], [6 nb] accumulated over the subtree */
    /* markers and force elements */
    double *mpos, *mvel, *macc0;            /* [3 nm] */
    double *act_length, *act_rate;          /* [na + nd] drive positions and rates (see Drives) */
    double *spring_length, *spring_rate;    /* [ns] */
    /* joint space */
    double *M, *Q;              /* [nd nd], [nd] R^T M R and R^T (Q - C - M Rdot zd) */
    double *Phi, *Phid, *Phizd_zd;          /* [nr] Phi, dPhi/dt, dot(Phi_z) zd */
    double *Phiz;               /* [nr nd] */
    double *A;                  /* [nd nd] system matrix, then its Cholesky factor */
    double *W, *T;              /* [nd nd] scratch matrices */
    double *work;               /* [20 nd + 4 nr + 6] scratch vectors */
    /* articulated-inertia recursion (Msum, Psum hold the articulated inertia and bias) */
    double *art_U, *art_D, *art_u, *Zdd; /* [6 nb], [nb], [nb], [6 nb] */
    /* drive damping, the coupling's interface Jacobian (docs/theory.md, "The interface Jacobian"):
     * with these set, drive k pushes with actuator_force[k] + drive_damping[k] (rate_k - drive_rate_ref[k])
     * at every evaluation, rate_k that of the evaluated state; a drive whose damping is 0, and every
     * drive while drive_damping is NULL, pushes with actuator_force[k] alone. [na + nd] each. */
    double *drive_damping, *drive_rate_ref;
} mbs_data;

/* one evaluation: flags select what is computed */
#define MBS_EVAL_MASS 1
#define MBS_EVAL_FORCE 2
#define MBS_EVAL_CONSTRAINTS 4

int mbs_evaluate(const mbs_model *m, mbs_data *d, const double *z, const double *zd,
                 const double *force, int flags);
int mbs_accelerations(const mbs_model *m, const mbs_settings *s, mbs_data *d,
                      const double *z, const double *zd, const double *force, double *zdd);
/* mbs_accelerations at d->z, d->zd right after mbs_update_elements there (nothing moved d's
 * state or kinematics since): the same accelerations, without computing the kinematics again. */
int mbs_accelerations_updated(const mbs_model *m, const mbs_settings *s, mbs_data *d, const double *force,
                              double *zdd);
int mbs_step_rk4(const mbs_model *m, const mbs_settings *s, mbs_data *d, double h);
int mbs_step_trapezoidal(const mbs_model *m, const mbs_settings *s, mbs_data *d, double h);
int mbs_project(const mbs_model *m, const mbs_settings *s, mbs_data *d);
void mbs_point_jacobian(const mbs_model *m, const mbs_data *d, int marker, double *J);
void mbs_actuator_jacobian(const mbs_model *m, mbs_data *d, const double *z, double *Lz);
void mbs_update_elements(const mbs_model *m, mbs_data *d);
/* d zdd / d force of the drives drives[0..n) (indices into actuator_force: elements, then a
 * joint drive per coordinate) at (z, zd), out[r n + j] (nd x n), exact: the accelerations are
 * affine in the drive forces. An open tree only: MBS_ERR_NOT_APPLICABLE with cut joints (their
 * penalized accelerations: take differences of mbs_accelerations) or a drive out of range. */
int mbs_drive_response(const mbs_model *m, mbs_data *d, const double *z, const double *zd, int n,
                       const long *drives, double *out);
void mbs_energy(const mbs_model *m, mbs_data *d, double *kinetic_potential);

#endif
