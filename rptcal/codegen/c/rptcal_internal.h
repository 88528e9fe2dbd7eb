/*
 * rptcal_internal.h - the functions shared by the two translation units of the C step.
 *
 * Not part of the API (rptcal_emulator.h is). Every function is a C99 port of the Python function
 * of the same name in rptcal/runtime/ (the module is named at each definition), on the same flat
 * parameter buffer P and state buffer S, with the slot constants of the generated rptcal_layout.h.
 * Tuples of the Python code are returned through pointers; the expressions are written in the
 * order of the Python source, so that the results agree to the last bit.
 */
#ifndef RPTCAL_INTERNAL_H
#define RPTCAL_INTERNAL_H

#include "rptcal_layout.h"

/* rptcal/runtime/lookup.py */
double rc_lookup1d(const double *P, int o, double x);
double rc_lookup2d_odd(const double *P, int o, double x, double y);

/* The parts of the QSS model that depend on the speeds alone (rpt.speed_context). Within one
 * step the model is evaluated several times at the same (held) speeds - the four RK4 stages of the
 * water column, the iterations of the quasi-static solve, the operating point - so these are
 * computed once per pair of speeds (rc_speeds_at): the expressions of the Python functions on the
 * same values, hence the same bits. The step keeps a copy in S[S_CTX] (rc_speeds_store, the SC_*
 * slots of rpt.store_speed_context) where and when the Python step does. A context is valid for
 * exactly the speeds it holds (compared bit for bit, so that -0.0 and +0.0 are different speeds,
 * as they are to atan2). */
typedef struct {
    double omega1, omega2;          /* the speeds [rad/s] */
    double zeta;                    /* omega2 / floored omega1 (rpt._coefficients_at) */
    double lo[2], hi[2], w[2];      /* usable_range of each runner's C_h table at zeta */
    int j[2], z_ok[2];
    int four_quadrant;              /* has_four_quadrant(P) */
    int fq_ready;                   /* the four-quadrant parts below are there (speed_context:
                                     * yes with 4Q tables; speed_context_near: where the point
                                     * is outside the limits at the previous flow, else on
                                     * first use, see four_quadrant_parts) */
    double us, psi;                 /* rpt4q.four_quadrant_speeds: sqrt(U1^2 + U2^2), psi */
    int jp[2];                      /* rpt4q.four_quadrant_psi: psi's interval, clamped */
    double v[2];                    /* and its weight, per runner (all 0 without 4Q tables) */
    int inside_floor;               /* inside both runners' limits at Q <= Q_FLOOR */
} rc_speeds;
void rc_speeds_at(const double *P, double omega1, double omega2, rc_speeds *sp);
void rc_speeds_near(const double *P, double omega1, double omega2, double Q, rc_speeds *sp);
rc_speeds *rc_speeds_for(const double *P, rc_speeds *sp, double omega1, double omega2);
void rc_speeds_store(double *S, int o, const rc_speeds *sp);

/* rptcal/runtime/rpt.py: the QSS model */
int rc_has_four_quadrant(const double *P);
typedef struct {
    double lambda1, lambda2, zeta, ch1, ch2, eta1, eta2, h1, h2, tau_h1, tau_h2;
    int described, extrapolated;
} rc_point;
void rc_operating_point(const double *P, double Q, rc_speeds *sp, rc_point *op);

/* rptcal/runtime/conduit.py: the flow (sp: the context of the step's speeds; the RK4 stages
 * recompute it, and keep it in S[S_CTX], where a stage's speeds differ from it) */
void rc_water_column_step(double t, double dt, const double *P, double *S, int xo, int n, int wo,
                          rc_speeds *sp);
double rc_quasi_static_flow(const double *P, rc_speeds *sp, double q_guess, int *ok);

/* rptcal/runtime/correction.py (the friction term also used by the flow-independent parts) */
double rc_friction_table_torque(const double *P, int o, double omega);

/* the data of the generated rptcal_params.c */
extern const double *const rptcal_param_buffers[2];   /* per mode (RPTCAL_PUMP, RPTCAL_TURBINE),
                                                          NULL when the mode is not exported */
extern const int rptcal_param_lengths[2];             /* used slots of each buffer */
extern const char rptcal_param_sha256[];
extern const char rptcal_param_name[];
extern const int rptcal_param_version;
extern const char rptcal_param_options[];
extern const double rptcal_param_dt;

#endif /* RPTCAL_INTERNAL_H */
