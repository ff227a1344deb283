/* Hydraulic oil: effective bulk modulus beta_e(p) with entrained air.
 *
 * All pressures absolute [Pa]. p_atm = 1.01325e5 Pa is the reference at which
 * the free-air volume fraction X0 is given. Four models, selected by
 * OilParams.model (stored as a double, read as an integer):
 *   0  constant: beta_e = beta_l (pure oil, no air);
 *   1  "Merritt" series formula with a constant air fraction,
 *      1/beta = (1-X0)/beta_l + X0/(n p). Textbook comparison only: freezing the
 *      air fraction at its 1-bar value badly underestimates beta at high
 *      pressure (0.43 GPa instead of 1.43 GPa at 80 bar gauge, X0 = 1.9 %);
 *   2  polytropic entrained air, IFP/Nykanen form (legacy Simscape fluid):
 *      beta = beta_l (1 + R r) / (1 + R beta_l p_atm^(1/n) / (n p^((n+1)/n))),
 *      R = X0/(1-X0), r = (p_atm/p)^(1/n);
 *   3  air compression + dissolution (seed 001 eq. 19, written dimensionally
 *      consistently, docs/theory.md): tangent modulus of a unit
 *      mixture whose liquid part is (1-X0) exp(-(p-p_atm)/beta_l) and whose
 *      free air X0 theta(p) r dissolves linearly between p_atm and p_c:
 *      beta = [(1-X0)E + X0 theta r] / [(1-X0)E/beta_l + X0 r (theta/(n p) + H)],
 *      H = -d theta/dp. The two corners of theta (at p_atm and p_c) are
 *      smoothed over dissolution_width so beta and d beta/dp stay continuous.
 * Optional hose compliance in series: 1/beta_tot = 1/beta_e + (V_hose/V)/beta_hose.
 * The pressure is floored at cavitation_pressure before any power is taken.
 */
#ifndef HYDRAULICS_OIL_H
#define HYDRAULICS_OIL_H

#define OIL_ATMOSPHERIC_PRESSURE 1.01325e5 /* Pa, reference of the air fraction */

enum {
    OIL_MODEL_CONSTANT = 0,
    OIL_MODEL_MERRITT = 1,
    OIL_MODEL_POLYTROPIC_AIR = 2,
    OIL_MODEL_AIR_DISSOLUTION = 3,
    OIL_N_MODELS = 4
};

typedef struct {
    double model;               /* 0..3, see above */
    double air_fraction;        /* X0: free-air volume fraction at p_atm [1] */
    double bulk_modulus;        /* beta_l: air-free oil [Pa] */
    double polytropic_index;    /* n: 1.0 isothermal ... 1.4 adiabatic [1] */
    double critical_pressure;   /* p_c: all air dissolved above it [Pa abs] (model 3) */
    double dissolution_width;   /* width of the smoothed corners of theta(p) [Pa] (model 3) */
    double density;             /* rho [kg/m3], for the turbulent-orifice law */
    double cavitation_pressure; /* floor for every pressure [Pa abs] */
    double hose_compliant;      /* 0/1: add hose compliance in series */
    double hose_bulk_modulus;   /* beta_hose [Pa] of the hose wall */
    double temperature;         /* oil temperature T [K], a parameter of the run */
    double viscosity40;         /* kinematic viscosity at 40 C [m2/s] (the leakage parameters' reference) */
    double viscosity100;        /* kinematic viscosity at 100 C [m2/s] */
} OilParams;

/* beta_e(p) of the oil-air mixture [Pa]; p absolute (floored inside). */
double oil_bulk_modulus(const OilParams *oil, double p);

/* Series combination with hose compliance: hose_fraction = V_hose / V_total.
 * Returns beta_e unchanged when hoses are rigid (hose_compliant == 0). */
double oil_bulk_modulus_with_hose(const OilParams *oil, double beta_e, double hose_fraction);

/* d beta_e / dp [1/1] of oil_bulk_modulus at p, analytic (0 on the cavitation floor
 * and for the constant model); the Jacobian of a node's pressure rate needs it. */
double oil_bulk_modulus_slope(const OilParams *oil, double p);

/* Series-with-hose modulus and its partials: *dbeta_dbeta_e = d beta / d beta_e and
 * *dbeta_dfraction = d beta / d hose_fraction (both of oil_bulk_modulus_with_hose). */
double oil_bulk_modulus_with_hose_slopes(const OilParams *oil, double beta_e, double hose_fraction,
                                         double *dbeta_dbeta_e, double *dbeta_dfraction);

/* Free-air fraction still undissolved, theta(p) in [0, 1], with the smoothed
 * corners of model 3; dtheta_dp receives its derivative (may be NULL). */
double oil_undissolved_share(const OilParams *oil, double p, double *dtheta_dp);

/* Kinematic viscosity nu(T) [m2/s] at the temperature T [K] by the Walther equation
 * (ASTM D341): log10(log10(nu + 0.7)) = A - B log10(T), nu in mm2/s, A and B through the
 * two data points viscosity40 (313.15 K) and viscosity100 (373.15 K). */
double oil_kinematic_viscosity(const OilParams *oil, double temperature);

/* The factor on every laminar leakage conductance at the oil's temperature: the
 * conductances are given at 40 C and a laminar flow goes as 1/mu = 1/(rho nu) (Hagen-
 * Poiseuille, density constant), so the factor is nu(40 C) / nu(T): exactly 1 at 40 C. */
double oil_leakage_scale(const OilParams *oil);

#endif
