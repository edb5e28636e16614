/* hybridwalk: driver of the C controller step, for tests and benchmarks.
 *
 *   hw_check            read a configuration (hybridwalk.controller.c_config_text), then lines
 *                       "t F_L F_R q_d[6] dq_d[6] q[6] theta[6] dq[6] dtheta[6]" until EOF (dq_d, the
 *                       reference's rate, is passed on only with a feedforward, else NULL); print
 *                       for each "mode u[6]" (%.17g). Initial mode DS entered at the first sample's t.
 *   hw_check bench N    read the configuration and one sample line, time N control steps
 *                       (the FSM held in its mode) and print nanoseconds per step.
 */
#define _POSIX_C_SOURCE 199309L   /* clock_gettime under -std=c99 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include "hw_controller.h"

static int read_config(hw_config* c)
{
    memset(c, 0, sizeof *c);
    if (scanf("%lf %lf %lf %lf %lf %d", &c->F_high, &c->F_low, &c->dwell, &c->filter_tau, &c->gc_ramp,
              &c->feedforward) != 6 || c->feedforward < HW_FF_NONE || c->feedforward > HW_FF_RATES) return 0;
    for (int m = 0; m < HW_NMODES; ++m) {
        int nq, nm;
        if (scanf("%d %d", &nq, &nm) != 2 || nq < 1 || nq > HW_NPHYS || nm < 1 || nm > HW_NPHYS) return 0;
        c->n_q[m] = nq; c->n_m[m] = nm;
        for (int i = 0; i < nq * HW_NPHYS; ++i) if (scanf("%lf", &c->Eq_pinv[m][i]) != 1) return 0;
        for (int i = 0; i < nm * HW_NPHYS; ++i) if (scanf("%lf", &c->Em_pinv[m][i]) != 1) return 0;
        for (int i = 0; i < HW_NPHYS * nm; ++i) if (scanf("%lf", &c->Em[m][i]) != 1) return 0;
        for (int i = 0; i < nm * HW_NPHYS; ++i) if (scanf("%lf", &c->R[m][i]) != 1) return 0;
        for (int i = 0; i < nm * nq; ++i) if (scanf("%lf", &c->S[m][i]) != 1) return 0;
        for (int k = 0; k < nm; ++k) if (scanf("%lf", &c->K1[m][k]) != 1) return 0;
        for (int k = 0; k < nm; ++k) if (scanf("%lf", &c->K2[m][k]) != 1) return 0;
        for (int k = 0; k < nm; ++k) if (scanf("%lf", &c->K3[m][k]) != 1) return 0;
        for (int k = 0; k < nm; ++k) if (scanf("%lf", &c->u_max[m][k]) != 1) return 0;
        for (int k = 0; k < nm; ++k) if (scanf("%lf", &c->band_gain[m][k]) != 1) return 0;
        for (int k = 0; k < nm; ++k) if (scanf("%lf", &c->band[m][k]) != 1) return 0;
        for (int i = 0; i < nm * nq; ++i) if (scanf("%lf", &c->G[m][i]) != 1) return 0;
    }
    return 1;
}

static int read_sample(double* t, double* F, double v[6][HW_NPHYS])
{
    if (scanf("%lf %lf %lf", t, &F[0], &F[1]) != 3) return 0;
    for (int a = 0; a < 6; ++a)
        for (int i = 0; i < HW_NPHYS; ++i) if (scanf("%lf", &v[a][i]) != 1) return 0;
    return 1;
}

int main(int argc, char** argv)
{
    hw_config c;
    hw_fsm s;
    double t, F[2], v[6][HW_NPHYS], u[HW_NPHYS];
    int first = 1;
    if (!read_config(&c)) { fprintf(stderr, "hw_check: bad configuration\n"); return 2; }
    const double* dq_d = c.feedforward != HW_FF_NONE ? v[1] : 0;   /* v: q_d dq_d q theta dq dtheta */
    if (argc == 3 && strcmp(argv[1], "bench") == 0) {
        long n = atol(argv[2]);
        struct timespec a, b;
        double sink = 0.0;
        if (!read_sample(&t, F, v)) { fprintf(stderr, "hw_check: bad sample\n"); return 2; }
        hw_fsm_init(&s, HW_DS, t);
        clock_gettime(CLOCK_MONOTONIC, &a);
        for (long k = 0; k < n; ++k) {
            v[0][k % HW_NPHYS] += 1e-9;           /* a new reference every step */
            hw_control_step(&c, &s, t + 1e-3 * (double)k, F[0], F[1], v[0], dq_d, v[2], v[3], v[4], v[5], u);
            sink += u[k % HW_NPHYS];
        }
        clock_gettime(CLOCK_MONOTONIC, &b);
        printf("%.3f ns/step (%ld steps, checksum %.6g)\n",
               ((b.tv_sec - a.tv_sec) * 1e9 + (b.tv_nsec - a.tv_nsec)) / (double)n, n, sink);
        return 0;
    }
    while (read_sample(&t, F, v)) {
        if (first) { hw_fsm_init(&s, HW_DS, t); first = 0; }
        if (hw_control_step(&c, &s, t, F[0], F[1], v[0], dq_d, v[2], v[3], v[4], v[5], u) < 0) {
            fprintf(stderr, "hw_check: evaluation failed\n");
            return 1;
        }
        printf("%d", s.mode);
        for (int i = 0; i < HW_NPHYS; ++i) printf(" %.17g", u[i]);
        printf("\n");
    }
    return 0;
}
