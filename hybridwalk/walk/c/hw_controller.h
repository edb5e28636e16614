/* hybridwalk: one step of the switched walking controller, in C (paper §III, Fig. 2 and 3).
 *
 * The same four steps as hybridwalk.controller.ControllerRuntime:
 *   1. the foot-force FSM (hybridwalk.hybrid.fsm_step: first-order low-pass of the forces, then the
 *      rows of TRANSITIONS with hysteresis F_high/F_low and a minimum dwell);
 *   2. physical -> mode coordinates: q_mode = E^+ q_phys, theta_mode = E_m^+ theta_phys;
 *   3. the generated <mode>_control function (PDD + desired gravity compensation, eqs. (7)/(8)
 *      in single support, (11)/(12) in double support), with that mode's gains, plus K1 (R q_d)
 *      (R = 0 except for the per-leg DS reference, see ControllerRuntime.reference_correction);
 *   4. the drive saturation of hybridwalk.walk.saturation, per drive k of the mode:
 *      u = clip(clip(u, g theta' - b, g theta' + b), -u_max, u_max), g = D/V, b = tau_max/V
 *      (the current limit as a band around the back-EMF, then the supply; b = inf: no current
 *      limit), and u_phys = E_m u_mode (physical motor order).
 *   Optional reference-rate feedforward (feedforward = 1 "motor" or 2 "rates", beyond the paper;
 *   hybridwalk.derivation.laws.rate_feedforward), added before the saturation, from the reference's
 *   physical rate dq_d: with dq_m = E^+ dq_d and the generated <mode>_dtau_g_dq at q_d,mode,
 *      theta_d' = S dq_m - G (dtau_g/dq(q_d,mode) dq_m) + R dq_d,   G = (S^T)^+ / P (row-wise),
 *      u += K2 theta_d'  (motor)      u += K2 theta_d' + K3 S dq_m  (rates);
 *   zero along a still reference (dq_d = 0), so the paper's law there.
 *   Optional bumpless transfer (gc_ramp = T > 0, ControllerRuntime.update): at a switch at t_s
 *   Delta = (old mode's E_m u_gc + what is left of an earlier ramp) - new mode's E_m u_gc, with
 *   u_gc = <mode>_control(q_d, q, S q_d, 0, 0) (mode coordinates), is added before the
 *   saturation as E_m^+ (w Delta), w = max(0, 1 - (t - t_s) / T).
 * Modes: HW_DS = 0, HW_LSS = 1, HW_RSS = 2 (the order of hybridwalk.hybrid.MODES).
 * No allocation, no I/O; the generated functions need no work memory.
 */
#ifndef HW_CONTROLLER_H
#define HW_CONTROLLER_H

#define HW_NPHYS 6
#define HW_NMODES 3
enum { HW_DS = 0, HW_LSS = 1, HW_RSS = 2 };
enum { HW_FF_NONE = 0, HW_FF_MOTOR = 1, HW_FF_RATES = 2 };   /* hybridwalk.model.gains.FEEDFORWARDS */

typedef struct {
    int n_q[HW_NMODES];                          /* joints of each mode (3 or 6) */
    int n_m[HW_NMODES];                          /* drives of each mode (6) */
    double Eq_pinv[HW_NMODES][HW_NPHYS * HW_NPHYS];  /* E^+, n_q x 6, row-major */
    double Em_pinv[HW_NMODES][HW_NPHYS * HW_NPHYS];  /* E_m^+, n_m x 6 */
    double Em[HW_NMODES][HW_NPHYS * HW_NPHYS];       /* E_m, 6 x n_m */
    double R[HW_NMODES][HW_NPHYS * HW_NPHYS];        /* n_m x 6: u += K1 (R q_d) (per-leg DS reference) */
    double S[HW_NMODES][HW_NPHYS * HW_NPHYS];        /* n_m x n_q: drives per joint (eq. (5); I in SS) */
    double K1[HW_NMODES][HW_NPHYS], K2[HW_NMODES][HW_NPHYS], K3[HW_NMODES][HW_NPHYS];
    double u_max[HW_NMODES][HW_NPHYS];           /* V, supply limit of each drive of the mode */
    double band_gain[HW_NMODES][HW_NPHYS];       /* D/V (V s/rad): the back-EMF voltage per motor rate */
    double band[HW_NMODES][HW_NPHYS];            /* tau_max/V (V): the current limit's half width; inf: none */
    double F_high, F_low, dwell, filter_tau;
    double gc_ramp;                              /* s, bumpless transfer; 0: off */
    int feedforward;                             /* HW_FF_NONE, HW_FF_MOTOR or HW_FF_RATES */
    double G[HW_NMODES][HW_NPHYS * HW_NPHYS];        /* n_m x n_q: (S^T)^+ / P, theta_d' = S dq - G (dtau_g/dq dq) */
} hw_config;

typedef struct {
    int mode;            /* active mode */
    double since;        /* time it was entered (s) */
    int started;         /* 0 until the first sample (filter state unset) */
    double F_L, F_R, t;  /* filtered forces at the last sample t */
    double ramp_delta[HW_NPHYS];  /* the gravity-compensation step carried over (physical, V) */
    double ramp_start;            /* time of the last switch (s; -inf: none) */
} hw_fsm;

/* The FSM entering `mode` at time t0, no sample seen yet. */
void hw_fsm_init(hw_fsm* s, int mode, double t0);

/* One FSM sample; returns 1 if the mode changed. */
int hw_fsm_step(hw_fsm* s, const hw_config* c, double t, double F_L, double F_R);

/* One control step: FSM, then the voltages u[6] (V, physical motor order, saturated).
 * All vectors are physical (6); dq_d is the reference's rate, read only with a feedforward (may be
 * NULL when c->feedforward is HW_FF_NONE). Returns 1 if the FSM switched, -1 on an evaluation
 * error or a missing dq_d. */
int hw_control_step(const hw_config* c, hw_fsm* s, double t, double F_L, double F_R,
                    const double* q_d, const double* dq_d, const double* q, const double* theta,
                    const double* dq, const double* dtheta, double* u);

#endif
