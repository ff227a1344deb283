#include <math.h>
#include "orifice.h"

double orifice_flow(double a, double dp, double dp_lam, double *dQ_ddp) {
    if (!(a > 0.0)) {
        if (dQ_ddp) *dQ_ddp = 0.0;
        return 0.0;
    }
    const double mag = fabs(dp);
    if (dp_lam > 0.0 && mag < dp_lam) {
        const double s = sqrt(dp_lam);
        const double q = (dp / dp_lam) * (dp / dp_lam);
        if (dQ_ddp) *dQ_ddp = a * (5.0 - 3.0 * q) / (4.0 * s);
        return a * (dp / s) * (1.25 - 0.25 * q);
    }
    const double root = sqrt(mag);
    if (dQ_ddp) *dQ_ddp = root > 0.0 ? a / (2.0 * root) : 0.0;
    return dp >= 0.0 ? a * root : -a * root;
}

double orifice_turbulent_coefficient(double discharge_coefficient, double area, double density) {
    return discharge_coefficient * area * sqrt(2.0 / density);
}

double orifice_flow_second_derivative(double a, double dp, double dp_lam) {
    if (!(a > 0.0)) return 0.0;
    const double mag = fabs(dp);
    if (dp_lam > 0.0 && mag < dp_lam) return -1.5 * a * dp / (dp_lam * dp_lam * sqrt(dp_lam));
    if (!(mag > 0.0)) return 0.0;
    return (dp > 0.0 ? -0.25 : 0.25) * a / (mag * sqrt(mag));
}
