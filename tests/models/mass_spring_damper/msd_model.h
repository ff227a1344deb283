/* Mass-spring-damper test model: data of one instance (see model.h). */
#ifndef MSD_MODEL_H
#define MSD_MODEL_H

typedef struct {
    double m, k, d, damper_enabled;    /* parameters: kg, N/m, N·s/m, 0/1 */
    double x0, v0;                     /* initial position m, velocity m/s */
    double substeps;                   /* RK4 sub-steps per doStep (Integer) */
    double F;                          /* input force, N */
    double x, v;                       /* states: m, m/s */
    double support_F;                  /* output, N */
    double dx, dv;                     /* derivatives: m/s, m/s² */
} ModelData;

#endif
