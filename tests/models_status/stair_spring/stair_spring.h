/* Stair spring test model: data of one instance (see model.h). */
#ifndef STAIR_SPRING_H
#define STAIR_SPRING_H

typedef struct {
    double time;
    double k, c, preload, x_ref;      /* spring parameters */
    double end_time;                  /* the model ends the run from here on */
    double max_step, max_from;        /* the longest step taken from max_from on */
    double period;                    /* the stair's tread */
    double x, v;                      /* inputs: m, m/s */
    double F, count;                  /* outputs: N, treads passed */
} ModelData;

#endif
