/* Force source test model: data of one instance (see model.h). */
#ifndef FORCE_SOURCE_H
#define FORCE_SOURCE_H

typedef struct {
    double gain, tau, stroke, substeps;   /* parameters: N/V, s, m, RK4 sub-steps (Integer) */
    double x, v, u;                       /* inputs: m, m/s, V */
    double F;                             /* state and output, N */
    double dF;                            /* derivative, N/s */
} ModelData;

#endif
