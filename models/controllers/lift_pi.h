/* PI position controller of one joint angle: data of one instance (see model.h). */
#ifndef LIFT_PI_H
#define LIFT_PI_H

typedef struct {
    double setpoint, kp, ki, u_min, u_max, anti_windup;   /* rad, V/rad, V/(rad s), V, V, 0/1 */
    double angle;                                          /* input: measured angle, rad */
    double u;                                              /* output: valve command, V */
    double error;                                          /* output: setpoint - angle, rad */
    double integral;                                       /* local: integral part of u, V */
} ModelData;

#endif
