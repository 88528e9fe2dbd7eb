/*
 * rptcal_example.c - a small driver of the exported emulator step (C99, stdio only).
 *
 *   rptcal_example MODE FALLHEAD OMEGA1 OMEGA2 [STEPS]
 *       bumpless reset at the speeds [rad/s], STEPS samples (default 1000) at constant speeds;
 *       prints the last output and the mean time per step (clock()).
 *   rptcal_example MODE FALLHEAD -
 *       replays samples from stdin, one line each, comma or blank separated:
 *       omega1 omega2 [tau_shaft1 tau_shaft2 [theta1 theta2]]  (SI units; the first line resets)
 *       and writes one line per sample to stdout: tau_set1,tau_set2,Q,fault
 *
 * MODE is pump or turbine. Exit status 1 on bad arguments or an initialisation error.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "rptcal_emulator.h"

static rptcal_emulator emu;   /* static: the struct holds the whole parameter buffer */

static int parse_mode(const char *text)
{
    if (strcmp(text, "pump") == 0) {
        return RPTCAL_PUMP;
    }
    if (strcmp(text, "turbine") == 0) {
        return RPTCAL_TURBINE;
    }
    return -1;
}

static int replay(void)
{
    char line[512];
    double v[6];
    rptcal_output out;
    int first = 1;
    while (fgets(line, sizeof line, stdin) != NULL) {
        int n = 0;
        char *p = line, *end;
        while (n < 6) {
            while (*p == ',' || *p == ' ' || *p == '\t') {
                p++;
            }
            v[n] = strtod(p, &end);
            if (end == p) {
                break;
            }
            n++;
            p = end;
        }
        if (n < 2) {
            continue;                       /* a header or an empty line */
        }
        if (first) {
            rptcal_reset(&emu, v[0], v[1], 1);
            first = 0;
        }
        rptcal_step(&emu, v[0], v[1], n >= 4 ? &v[2] : NULL, n >= 6 ? &v[4] : NULL, &out);
        printf("%.17g,%.17g,%.17g,%d\n", out.tau_set1, out.tau_set2, out.Q, out.fault);
    }
    return 0;
}

int main(int argc, char **argv)
{
    int mode, rc, steps = 1000, k;
    double fallhead, w1, w2, seconds;
    rptcal_output out;
    clock_t t0;
    if (argc < 4) {
        fprintf(stderr, "usage: %s MODE FALLHEAD OMEGA1 OMEGA2 [STEPS] | MODE FALLHEAD -\n",
                argv[0]);
        return 1;
    }
    mode = parse_mode(argv[1]);
    fallhead = strtod(argv[2], NULL);
    rc = rptcal_init(&emu, mode, fallhead);
    if (rc != RPTCAL_OK) {
        fprintf(stderr, "error: rptcal_init(%s, %s) = %d (%s)\n", argv[1], argv[2], rc,
                rc == RPTCAL_ERR_MODE ? "mode not in this export" : "bad fallhead");
        return 1;
    }
    fprintf(stderr, "bundle %s version %d, content_sha256 %s, dt %g s\n", rptcal_bundle_name(),
            rptcal_bundle_version(), rptcal_bundle_sha256(), rptcal_dt());
    if (strcmp(argv[3], "-") == 0) {
        return replay();
    }
    if (argc < 5) {
        fprintf(stderr, "error: OMEGA2 missing\n");
        return 1;
    }
    w1 = strtod(argv[3], NULL);
    w2 = strtod(argv[4], NULL);
    if (argc > 5) {
        steps = atoi(argv[5]);
    }
    if (steps < 1) {
        steps = 1;
    }
    rc = rptcal_reset(&emu, w1, w2, 1);
    fprintf(stderr, "reset at omega = %g, %g rad/s: %s\n", w1, w2,
            rc == 1 ? "steady flow found" : "no steady flow at a described point");
    t0 = clock();
    for (k = 0; k < steps; k++) {
        rptcal_step(&emu, w1, w2, NULL, NULL, &out);
    }
    seconds = (double)(clock() - t0) / CLOCKS_PER_SEC;
    printf("tau_set1 %.6f N*m\ntau_set2 %.6f N*m\nQ %.6g m^3/s\nlambda1 %.6g\nlambda2 %.6g\n"
           "zeta %.6g\ntau_h1 %.6f N*m\ntau_h2 %.6f N*m\ninside %d\nfault %d\nextrapolated %d\n",
           out.tau_set1, out.tau_set2, out.Q, out.lambda1, out.lambda2, out.zeta, out.tau_h1,
           out.tau_h2, out.inside, out.fault, out.extrapolated);
    fprintf(stderr, "%d steps, %.3f us per step (clock())\n", steps, 1e6 * seconds / steps);
    return 0;
}
