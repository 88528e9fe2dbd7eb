/*
 * rptcal_emulator.h - the emulator step of an rptcal parameter bundle as portable C99.
 *
 * Every sample (rptcal_dt() seconds, 1 ms by default) call rptcal_step() with the measured runner
 * speeds (and, where the rig has them, the shaft torques and encoder angles); it returns the
 * DTC-calibrated, limited torque setpoints of the two drives and the model's state. The step is
 * the one of rptcal's Python runtime (rptcal.runtime.Emulator.step), ported expression by
 * expression; the bundle's parameters are in rptcal_params.c (with its content_sha256).
 *
 * Memory: rptcal_emulator is a fixed-size struct (RPTCAL_P_SIZE + RPTCAL_S_SIZE doubles, see
 * rptcal_config.h) that the caller provides, e.g. as a static variable - not on a small stack.
 * Nothing is allocated, ever; the step touches only the struct (no globals are written, so
 * several emulators may run side by side). Only libm is used.
 *
 * Units: SI throughout (rad/s, N*m, m^3/s, m, rad).
 */
#ifndef RPTCAL_EMULATOR_H
#define RPTCAL_EMULATOR_H

#include <stddef.h>

#include "rptcal_config.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Operating modes (the argument of rptcal_init). */
#define RPTCAL_PUMP 0
#define RPTCAL_TURBINE 1

/* Return codes of rptcal_init. */
#define RPTCAL_OK 0
#define RPTCAL_ERR_MODE (-1)       /* the mode is unknown or not in this export */
#define RPTCAL_ERR_FALLHEAD (-2)   /* the fallhead is not a finite number >= 0 m */
#define RPTCAL_ERR_NULL (-3)       /* e is NULL */

/* The outputs of one step: the setpoints [N*m] and the model's state (the fields of
 * rptcal.runtime.EmulatorState). After a non-finite input the model values are those of the last
 * valid step. */
typedef struct {
    double tau_set1, tau_set2;     /* drive torque setpoints [N*m]: always finite, within limits */
    double Q;                      /* flow rate [m^3/s] */
    double lambda1, lambda2, zeta; /* tip speed ratios, speed ratio [-] */
    double Ch1, Ch2, eta1, eta2;   /* head coefficients, efficiencies [-] */
    double h1, h2;                 /* runner heads [m] */
    double tau_h1, tau_h2;         /* hydraulic torques, eq. (3) [N*m] */
    double tau_r1, tau_r2;         /* eq. (9) torques before the DTC map [N*m] */
    double domega1, domega2;       /* dω/dt estimates [rad/s^2] */
    int inside;                    /* 1: the operating point is described */
    int fault;                     /* latched fault bits RPTCAL_FAULT_* (0: healthy) */
    int extrapolated;              /* 1: the 4Q lookup used nodes outside every CFD run */
} rptcal_output;

/* One emulator: the parameter buffer of its mode (with its fallhead) and the state buffer. */
struct rptcal_emulator {
    double P[RPTCAL_P_SIZE];       /* parameters (the bundle's, packed by rptcal) */
    double S[RPTCAL_S_SIZE];       /* state */
    int mode;                      /* RPTCAL_PUMP or RPTCAL_TURBINE; -1 before rptcal_init */
    double fallhead;               /* level difference between the reservoirs [m] */
    int started;                   /* 1 once reset (rptcal_step resets at its speeds otherwise) */
};
typedef struct rptcal_emulator rptcal_emulator;

/* Load the parameters of a mode with a fallhead [m]; the emulator then waits for rptcal_reset
 * (or resets at the speeds of its first step). Returns RPTCAL_OK (0) or RPTCAL_ERR_* (< 0). */
int rptcal_init(rptcal_emulator *e, int mode, double fallhead);

/* Start (or restart after a fault, which clears it) at the measured speeds [rad/s]: the flow at
 * its steady value for these speeds, the setpoints at zero. With bumpless != 0 the first setpoint
 * is not rate-limited and the load observer starts in the steady state of these speeds.
 * Returns 1 when the speeds have a steady flow at a described point, 0 otherwise, and
 * RPTCAL_ERR_NULL or RPTCAL_ERR_MODE (< 0) when e is NULL or not initialised. */
int rptcal_reset(rptcal_emulator *e, double omega1, double omega2, int bumpless);

/* One sample: measured speeds omega1, omega2 [rad/s] (the encoders' count difference over the
 * last sample), the shaft torques tau_shaft[2] [N*m] (positive when the IM drives the AF-PMSM) or
 * NULL, the encoder angles theta[2] [rad] (wrapped or not) or NULL -> *out (may be NULL).
 * A non-finite input trips the emulator like a non-finite speed. */
void rptcal_step(rptcal_emulator *e, double omega1, double omega2, const double *tau_shaft,
                 const double *theta, rptcal_output *out);

/* Set the hydraulic torques to zero from the next step on (the coast-down test). */
void rptcal_release(rptcal_emulator *e);

/* The latched fault bits (0: healthy); RPTCAL_FAULT_* of rptcal_config.h. */
int rptcal_fault(const rptcal_emulator *e);

/* The bundle's content_sha256 (64 hex digits). */
const char *rptcal_bundle_sha256(void);

/* The sample time the parameters were packed for [s]. */
double rptcal_dt(void);

/* Extras: the bundle's name and version, the runtime options of the export (JSON), whether a
 * mode is in the export, and sizeof(rptcal_emulator) for callers through a foreign interface. */
const char *rptcal_bundle_name(void);
int rptcal_bundle_version(void);
const char *rptcal_options_json(void);
int rptcal_has_mode(int mode);
size_t rptcal_sizeof(void);

#ifdef __cplusplus
}
#endif

#endif /* RPTCAL_EMULATOR_H */
