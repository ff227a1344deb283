/* Torsion motor test model: data of one instance (see model.h). */
#ifndef TORSION_MOTOR_H
#define TORSION_MOTOR_H

typedef struct {
    double time;
    double stiffness, damping, angle0, bias, gain, substeps; /* parameters */
    double angle, speed, u;   /* inputs: rad, rad/s, V */
    double dspeed;            /* d(speed)/dt over the step (fmi2SetRealInputDerivatives), rad/s^2 */
    double T, work;           /* outputs: torque N m; work delivered to the shaft J (a state) */
    double dwork;             /* derivative W: dW/dt = T speed */
} ModelData;

#endif
