/* FMI 3.0 Co-Simulation calls behind the FMI 2.0 signatures of the compiled loop
 * (cosim/stepping/cosim_loop.h): the loop's "component" is an hc_fmi3_shim, which holds the
 * FMI 3.0 instance, its functions and where fmi3DoStep's flags go (the slave reads them
 * when a step fails: cosim/fmi/slave3.py). Plain C types: fmi3Instance = void *,
 * fmi3ValueReference = uint32_t, fmi3Status = int, fmi3Boolean = bool. */
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

typedef int (*f3_set_float64)(void *, const uint32_t *, size_t, const double *, size_t);
typedef int (*f3_get_float64)(void *, const uint32_t *, size_t, double *, size_t);
typedef int (*f3_do_step)(void *, double, double, bool, bool *, bool *, bool *, double *);
typedef int (*f3_get_state)(void *, void **);
typedef int (*f3_set_state)(void *, void *);
typedef int (*f3_directional)(void *, const uint32_t *, size_t, const uint32_t *, size_t, const double *, size_t,
                              double *, size_t);

typedef struct {
    void *instance;
    f3_set_float64 set_float64;
    f3_get_float64 get_float64;
    f3_do_step do_step;
    f3_get_state get_state;
    f3_set_state set_state;
    bool *event_handling_needed, *terminate, *early_return;
    double *last_successful_time;
    f3_directional get_directional;
} hc_fmi3_shim;

enum { DISCARD = 2, ERROR = 3 };

int hc_fmi3_set_real(void *c, const unsigned int *vr, size_t n, double *value) {
    const hc_fmi3_shim *s = c;
    return s->set_float64(s->instance, (const uint32_t *)vr, n, value, n);
}

int hc_fmi3_get_real(void *c, const unsigned int *vr, size_t n, double *value) {
    const hc_fmi3_shim *s = c;
    return s->get_float64(s->instance, (const uint32_t *)vr, n, value, n);
}

int hc_fmi3_do_step(void *c, double t, double h, int no_set_prior_state) {
    const hc_fmi3_shim *s = c;
    int status = s->do_step(s->instance, t, h, no_set_prior_state != 0, s->event_handling_needed, s->terminate,
                            s->early_return, s->last_successful_time);
    /* a completed step whose FMU asks to end the run stops the loop like a Discard would;
     * the slave tells the two apart by terminateSimulation */
    if (status < DISCARD && *s->terminate) return DISCARD;
    return status;
}

int hc_fmi3_set_derivatives(void *c, const unsigned int *vr, size_t n, const int *order, const double *value) {
    (void)c; (void)vr; (void)n; (void)order; (void)value;
    return ERROR;   /* FMI 3.0 Co-Simulation has no input derivatives; never bound */
}

int hc_fmi3_get_state(void *c, void **state) {
    const hc_fmi3_shim *s = c;
    return s->get_state(s->instance, state);
}

int hc_fmi3_set_state(void *c, void *state) {
    const hc_fmi3_shim *s = c;
    return s->set_state(s->instance, state);
}

/* fmi2GetDirectionalDerivative's signature: the seed has one entry per known, the result one per unknown */
int hc_fmi3_get_directional(void *c, const unsigned int *vr_unknown, size_t n_unknown, const unsigned int *vr_known,
                            size_t n_known, const double *seed, double *value) {
    const hc_fmi3_shim *s = c;
    return s->get_directional(s->instance, (const uint32_t *)vr_unknown, n_unknown, (const uint32_t *)vr_known,
                              n_known, seed, n_known, value, n_unknown);
}
