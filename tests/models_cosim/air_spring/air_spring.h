/* Isothermal air spring test model: data of one instance (see model.h). */
#ifndef AIR_SPRING_H
#define AIR_SPRING_H

typedef struct {
    double time;
    double area, dead_length, stroke, damping, p0, p_amb, q_per_volt, substeps; /* parameters */
    double x, v, u;   /* inputs: m, m/s, V */
    double p, F;      /* state/output Pa abs, output N */
    double dp;        /* derivative Pa/s */
} ModelData;

#endif
