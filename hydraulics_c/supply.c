#include "orifice.h"
#include "supply.h"

double supply_pump_flow(const SupplyParams *s, double p_s, double dp_lam, double *dQ_dps) {
    double dQ_ddp;
    const double Q = orifice_flow(s->throttle_coefficient, s->pump_pressure - p_s, dp_lam, &dQ_ddp);
    if (dQ_dps) *dQ_dps = -dQ_ddp;
    return Q;
}

double supply_relief_flow(const SupplyParams *s, double p_s, double *dQ_dps) {
    /* C1 ramp: quadratic over [-w/2, w/2] around the cracking pressure */
    const double w = SUPPLY_RELIEF_CORNER;
    const double e = p_s - s->relief_pressure;
    const double G = s->relief_conductance;
    if (e <= -0.5 * w) {
        if (dQ_dps) *dQ_dps = 0.0;
        return 0.0;
    }
    if (e >= 0.5 * w) {
        if (dQ_dps) *dQ_dps = G;
        return G * e;
    }
    const double u = e + 0.5 * w;
    if (dQ_dps) *dQ_dps = G * u / w;
    return G * u * u / (2.0 * w);
}
