/* The co-simulation macro-step loop in C: the compiled form of the Python loop in
 * cosim/stepping/master.py and cosim/stepping/schemes.py (which stays the readable reference; the tests
 * hold the two equal). Any FMI 2.0 Co-Simulation FMU, through its function pointers;
 * the multibody mechanics through the kernel (cosim/multibody/kernel.h).
 *
 * This header is also the cffi declaration of the loop (cosim/stepping/compiled_loop.py passes
 * it, minus its preprocessor lines, to ffi.cdef): plain C declarations only, the
 * kernel's structs as void pointers.
 *
 * Per macro step k (t = t0 + k H), scheme by scheme (cosim/stepping/schemes.py says why):
 *   forces for the mechanics: hold F_k, or extrapolate F_k + (F_k - F_k-1)/2 (held
 *     back to F_k for an actuator whose rate changed sign, Gauss-Seidel only);
 *   Jacobi: FMU inputs (x_k, rate_k, commands) -> doStep, mechanics RK4 step;
 *   Gauss-Seidel: mechanics RK4 step -> FMU inputs (x_k, secant rate, and with input
 *     interpolation the rate derivative) -> doStep;
 *   then get outputs, and `corrections` times: roll both back, redo with the
 *     trapezoidal forces (F_k + F_k+1)/2;
 *   with redo: the redo's rollback point first, at the step's start;
 *   with the interface Jacobian: the drives' dampers D_j about w_k over the step (about
 *     (w_k + w_k+1)/2 in a correction), the damper's part D_j (w_k - w_k-1) left out of the
 *     extrapolation, and D_j read from the FMU after the step.
 * A row (z, zd, strokes, rates, the FMU outputs) is written after every record_every
 * steps and after the last; the caller fills the rows' time and command columns. */
#ifndef HC_COSIM_LOOP_H
#define HC_COSIM_LOOP_H

#include <stddef.h>

/* FMI 2.0 functions, with plain C types (fmi2Component = void *, fmi2ValueReference =
 * unsigned int, fmi2Status/fmi2Integer/fmi2Boolean = int) */
typedef int (*hc_fmi2_array_fn)(void *component, const unsigned int *vr, size_t n, double *value);
typedef int (*hc_fmi2_derivatives_fn)(void *component, const unsigned int *vr, size_t n, const int *order,
                                      const double *value);
typedef int (*hc_fmi2_do_step_fn)(void *component, double t, double h, int no_set_prior_state);
typedef int (*hc_fmi2_get_state_fn)(void *component, void **state);
typedef int (*hc_fmi2_set_state_fn)(void *component, void *state);
typedef int (*hc_fmi2_directional_fn)(void *component, const unsigned int *vr_unknown, size_t n_unknown,
                                      const unsigned int *vr_known, size_t n_known, const double *seed,
                                      double *value);
/* the kernel's mbs_step_rk4 and mbs_update_elements */
typedef int (*hc_mbs_step_fn)(const void *model, const void *settings, void *data, double h);
typedef void (*hc_mbs_update_fn)(const void *model, void *data);

#define HC_LOOP_JACOBI 0
#define HC_LOOP_GAUSS_SEIDEL 1

/* what stopped a call (hc_cosim_steps' return value) */
#define HC_LOOP_OK 0            /* every step asked for, or the row buffer is full */
#define HC_LOOP_FMU 1           /* an FMU call returned Discard/Error/Fatal/Pending: failed_call,
                                   fmu_status, failed_time (the step's start); *steps_done counts
                                   the steps before it, so the caller can end the run there or
                                   redo that step (the master's handling of fmi2Discard) */
#define HC_LOOP_MECHANICS 2     /* the mechanics step failed: mechanics_code (MBS_ERR_*) */
#define HC_LOOP_ARGUMENTS 3     /* the set-up is inconsistent */

/* which FMU call failed */
#define HC_CALL_SET_REAL 0
#define HC_CALL_SET_DERIVATIVES 1
#define HC_CALL_DO_STEP 2
#define HC_CALL_GET_REAL 3
#define HC_CALL_GET_STATE 4
#define HC_CALL_SET_STATE 5
#define HC_CALL_DIRECTIONAL 6

typedef struct {
    /* the FMU */
    void *component;
    hc_fmi2_array_fn set_real, get_real;
    hc_fmi2_derivatives_fn set_derivatives;
    hc_fmi2_do_step_fn do_step;
    hc_fmi2_get_state_fn get_state;
    hc_fmi2_set_state_fn set_state;
    void **state;                   /* the slave's one saved-state slot */
    const unsigned int *in_vr;      /* [n_in] strokes, rates, commands (the slave's buffers) */
    double *inputs;
    size_t n_in;
    const unsigned int *out_vr;     /* [n_out] forces first */
    double *outputs;
    size_t n_out;
    const unsigned int *der_vr;     /* [n_act] the rate inputs, derivative order 1 */
    const int *der_order;
    double *derivatives;
    /* the mechanics: the kernel's mbs_model, mbs_settings, mbs_data (its state, drive
     * forces, positions and rates are read and written there) and two of its functions */
    const void *mb_model, *mb_settings;
    void *mb_data;
    hc_mbs_step_fn step_rk4;
    hc_mbs_update_fn update_elements;
    /* the binding */
    int n_act, n_commands;
    const long *act_index;          /* [n_act] drive of each bound actuator */
    const double *closed_length;    /* [n_act] stroke = drive position - closed length */
    /* the scheme */
    int coupling;                   /* HC_LOOP_* */
    int hold;                       /* 1: forces held, 0: extrapolated */
    int corrections;
    int interpolate;                /* send the rate inputs' derivatives (Gauss-Seidel) */
    double H;
    int no_set_prior;               /* fmi2DoStep's noSetFMUStatePriorToCurrentPoint for a step no
                                       correction rolls back: 0 while a rollback point is kept */
    /* the redo's rollback point (cosim/stepping/machine_run.py, StepRedo): with redo != 0 it is
     * taken at the start of every step, so restoring it never goes back before the current
     * communication point: the FMU state into *redo_state (an existing state is overwritten),
     * the mechanics' z, zd [n_dof] and t [1], and n_redo arrays redo_src[i] into redo_dst[i]
     * (redo_n[i] values each: the coupling's memory) */
    int redo;
    void **redo_state;
    double *redo_z, *redo_zd, *redo_t;
    int n_redo;
    double **redo_src, **redo_dst;
    const long *redo_n;
    /* the interface Jacobian (schemes.py): D_j = dF_j/dv_j read after every step (one
     * fmi2GetDirectionalDerivative per run of ft_groups[g] consecutive pairs ft_out_vr[j..],
     * ft_in_vr[j..], seeds ft_seed[] all 1: cosim/fmi/feedthrough.py), the mechanics' drive
     * dampers D_j about the rate w_k the FMU's forces belong to */
    int jacobian;
    hc_fmi2_directional_fn get_directional;
    const unsigned int *ft_out_vr, *ft_in_vr;
    const double *ft_seed;
    const int *ft_groups;
    double *D, *w_k, *w_km1, *dw;   /* [n_act] each */
    const double *D_min, *D_max;    /* [n_act] the limits of D (schemes.py, read_feedthrough) */
    double *mech_work;              /* [n_act] the work on the mechanics, summed (without corrections) */
    /* the loop's state between calls, [n_act] each */
    double *x, *xd;                 /* stroke and rate at the current step */
    double *F_k, *F_km1;            /* the FMU's forces at t_k and t_k-1 */
    double *xd_k;                   /* the rates at t_k (the previous step's) */
    /* scratch, [n_act] each, and [n_dof] each for the rollback */
    double *F_mech, *dF, *x_k, *z_save, *zd_save;
    /* rows */
    double *rows;                   /* [max_rows x n_columns] */
    long *row_step;                 /* [max_rows] macro-step index of each row */
    int n_columns, o_z, o_zd, o_x, o_v, o_F, n_row_outputs;
    /* with timing != 0 the loop adds the wall time of its FMU calls and of its mechanics
     * steps to these (s; the benchmark's split of a macro step) */
    int timing;
    double fmu_seconds, mechanics_seconds;
    /* what stopped the last call */
    int failed_call, fmu_status, mechanics_code;
    double failed_time;
} hc_cosim_loop;

/* Macro steps k0 ... up to k_end - 1 (commands: one row of n_commands per step, from
 * step k0), writing rows from row index *n_rows until max_rows; n_total is the run's
 * step count (the last step always records). *steps_done: the steps completed. */
int hc_cosim_steps(hc_cosim_loop *loop, double t0, long k0, long k_end, long n_total, long record_every,
                   const double *commands, long max_rows, long *n_rows, long *steps_done);

#endif
