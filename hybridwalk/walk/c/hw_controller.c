/* hybridwalk: one step of the switched walking controller (see hw_controller.h). */
#include <math.h>
#include "hw_controller.h"

#ifndef HW_MODEL_HEADER
#define HW_MODEL_HEADER "hybridwalk_coman.h"
#endif
#include HW_MODEL_HEADER

typedef int (*hw_law)(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem);
static const hw_law LAWS[HW_NMODES] = { ds_control, lss_control, rss_control };
static const hw_law GRAVITY_JACOBIANS[HW_NMODES] = { ds_dtau_g_dq, lss_dtau_g_dq, rss_dtau_g_dq };

void hw_fsm_init(hw_fsm* s, int mode, double t0)
{
    s->mode = mode;
    s->since = t0;
    s->started = 0;
    s->F_L = s->F_R = s->t = 0.0;
    for (int i = 0; i < HW_NPHYS; ++i) s->ramp_delta[i] = 0.0;
    s->ramp_start = -INFINITY;
}

int hw_fsm_step(hw_fsm* s, const hw_config* c, double t, double F_L, double F_R)
{
    int next = s->mode;
    if (c->filter_tau > 0 && s->started) {
        double a = (t - s->t) / (c->filter_tau + (t - s->t));
        F_L = s->F_L + a * (F_L - s->F_L);
        F_R = s->F_R + a * (F_R - s->F_R);
    }
    s->F_L = F_L;
    s->F_R = F_R;
    s->t = t;
    s->started = 1;
    if (t - s->since < c->dwell) return 0;
    switch (s->mode) {   /* the rows of hybridwalk.hybrid.TRANSITIONS, first match wins */
    case HW_DS:
        if (F_L > c->F_high && F_L >= F_R) next = HW_LSS;
        else if (F_R > c->F_high && F_R > F_L) next = HW_RSS;
        break;
    case HW_LSS:
        if (F_L < c->F_low && F_R > c->F_high) next = HW_RSS;
        else if (F_L < c->F_low) next = HW_DS;
        break;
    case HW_RSS:
        if (F_R < c->F_low && F_L > c->F_high) next = HW_LSS;
        else if (F_R < c->F_low) next = HW_DS;
        break;
    }
    if (next == s->mode) return 0;
    s->mode = next;
    s->since = t;
    return 1;
}

static void hw_map(const double* A, int rows, const double* x, double* y)
{
    for (int i = 0; i < rows; ++i) {
        double acc = 0.0;
        for (int j = 0; j < HW_NPHYS; ++j) acc += A[i * HW_NPHYS + j] * x[j];
        y[i] = acc;
    }
}

/* The gravity compensation of mode m in physical motor order: E_m control(q_d, q, S q_d, 0, 0). */
static int hw_gravity(const hw_config* c, int m, const double* q_d, const double* q, double* out)
{
    double qd_m[HW_NPHYS], q_m[HW_NPHYS], th_m[HW_NPHYS], zero[HW_NPHYS] = {0}, g_m[HW_NPHYS];
    const casadi_real* arg[8];
    casadi_real* res[1];
    int nq = c->n_q[m], nm = c->n_m[m];
    hw_map(c->Eq_pinv[m], nq, q_d, qd_m);
    hw_map(c->Eq_pinv[m], nq, q, q_m);
    for (int k = 0; k < nm; ++k) {
        double acc = 0.0;
        for (int j = 0; j < nq; ++j) acc += c->S[m][k * nq + j] * qd_m[j];
        th_m[k] = acc;
    }
    arg[0] = qd_m; arg[1] = q_m; arg[2] = th_m; arg[3] = zero; arg[4] = zero;
    arg[5] = c->K1[m]; arg[6] = c->K2[m]; arg[7] = c->K3[m];
    res[0] = g_m;
    if (LAWS[m](arg, res, 0, 0, 0)) return -1;
    for (int i = 0; i < HW_NPHYS; ++i) {
        double acc = 0.0;
        for (int k = 0; k < nm; ++k) acc += c->Em[m][i * nm + k] * g_m[k];
        out[i] = acc;
    }
    return 0;
}

/* The reference-rate feedforward of mode m (see hw_controller.h), added to u_m (mode drives):
 * K2 theta_d' (motor) or K2 theta_d' + K3 S dq_m (rates), at the reference's mode coordinates qd_m. */
static int hw_feedforward(const hw_config* c, int m, const double* qd_m, const double* dq_d, double* u_m)
{
    double dq_m[HW_NPHYS], J[HW_NPHYS * HW_NPHYS], Jdq[HW_NPHYS];
    const casadi_real* arg[1];
    casadi_real* res[1];
    int nq = c->n_q[m], nm = c->n_m[m];
    hw_map(c->Eq_pinv[m], nq, dq_d, dq_m);
    arg[0] = qd_m;
    res[0] = J;                                 /* dense n_q x n_q, column-major (CasADi) */
    if (GRAVITY_JACOBIANS[m](arg, res, 0, 0, 0)) return -1;
    for (int i = 0; i < nq; ++i) {
        double acc = 0.0;
        for (int j = 0; j < nq; ++j) acc += J[j * nq + i] * dq_m[j];
        Jdq[i] = acc;
    }
    for (int k = 0; k < nm; ++k) {
        double sdq = 0.0, gj = 0.0, r = 0.0;
        for (int j = 0; j < nq; ++j) {
            sdq += c->S[m][k * nq + j] * dq_m[j];
            gj += c->G[m][k * nq + j] * Jdq[j];
        }
        for (int j = 0; j < HW_NPHYS; ++j) r += c->R[m][k * HW_NPHYS + j] * dq_d[j];
        u_m[k] += c->K2[m][k] * (sdq - gj + r);
        if (c->feedforward == HW_FF_RATES) u_m[k] += c->K3[m][k] * sdq;
    }
    return 0;
}

static double hw_ramp_weight(const hw_config* c, const hw_fsm* s, double t)
{
    double w = 1.0 - (t - s->ramp_start) / c->gc_ramp;
    return w > 0.0 ? w : 0.0;
}

int hw_control_step(const hw_config* c, hw_fsm* s, double t, double F_L, double F_R,
                    const double* q_d, const double* dq_d, const double* q, const double* theta,
                    const double* dq, const double* dtheta, double* u)
{
    int before = s->mode;
    double offset[HW_NPHYS] = {0};
    double qd_m[HW_NPHYS], q_m[HW_NPHYS], th_m[HW_NPHYS], dq_m[HW_NPHYS], dth_m[HW_NPHYS], u_m[HW_NPHYS];
    const casadi_real* arg[8];
    casadi_real* res[1];
    int switched;
    if (c->feedforward != HW_FF_NONE && dq_d == 0) return -1;
    switched = hw_fsm_step(s, c, t, F_L, F_R);
    int m = s->mode, nq = c->n_q[m], nm = c->n_m[m];
    hw_map(c->Eq_pinv[m], nq, q_d, qd_m);
    hw_map(c->Eq_pinv[m], nq, q, q_m);
    hw_map(c->Eq_pinv[m], nq, dq, dq_m);
    hw_map(c->Em_pinv[m], nm, theta, th_m);
    hw_map(c->Em_pinv[m], nm, dtheta, dth_m);
    arg[0] = qd_m; arg[1] = q_m; arg[2] = th_m; arg[3] = dq_m; arg[4] = dth_m;
    arg[5] = c->K1[m]; arg[6] = c->K2[m]; arg[7] = c->K3[m];
    res[0] = u_m;
    if (LAWS[m](arg, res, 0, 0, 0)) return -1;
    for (int k = 0; k < nm; ++k) {            /* K1 (R q_d), the per-leg DS reference */
        double r = 0.0;
        for (int j = 0; j < HW_NPHYS; ++j) r += c->R[m][k * HW_NPHYS + j] * q_d[j];
        if (r != 0.0) u_m[k] += c->K1[m][k] * r;
    }
    if (c->feedforward != HW_FF_NONE && hw_feedforward(c, m, qd_m, dq_d, u_m)) return -1;
    if (c->gc_ramp > 0) {
        if (switched) {
            double g_old[HW_NPHYS], g_new[HW_NPHYS], w = hw_ramp_weight(c, s, t);
            if (hw_gravity(c, before, q_d, q, g_old) || hw_gravity(c, m, q_d, q, g_new)) return -1;
            for (int i = 0; i < HW_NPHYS; ++i) s->ramp_delta[i] = g_old[i] + w * s->ramp_delta[i] - g_new[i];
            s->ramp_start = t;
        }
        double w = hw_ramp_weight(c, s, t);
        for (int i = 0; i < HW_NPHYS; ++i) offset[i] = w * s->ramp_delta[i];
    }
    for (int k = 0; k < nm; ++k) {
        if (c->gc_ramp > 0) {
            double o = 0.0;
            for (int j = 0; j < HW_NPHYS; ++j) o += c->Em_pinv[m][k * HW_NPHYS + j] * offset[j];
            u_m[k] += o;
        }
        if (!isinf(c->band[m][k])) {   /* the current limit: a band around the back-EMF */
            double centre = c->band_gain[m][k] * dth_m[k];
            if (u_m[k] < centre - c->band[m][k]) u_m[k] = centre - c->band[m][k];
            if (u_m[k] > centre + c->band[m][k]) u_m[k] = centre + c->band[m][k];
        }
        if (u_m[k] > c->u_max[m][k]) u_m[k] = c->u_max[m][k];
        else if (u_m[k] < -c->u_max[m][k]) u_m[k] = -c->u_max[m][k];
    }
    for (int i = 0; i < HW_NPHYS; ++i) {
        double acc = 0.0;
        for (int k = 0; k < nm; ++k) acc += c->Em[m][i * nm + k] * u_m[k];
        u[i] = acc;
    }
    return switched;
}
