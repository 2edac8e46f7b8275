/* C twin of core.py (CollisionEstimator): state and the model functions of model.h. */
#ifndef COLLISION_ESTIMATOR_CORE_H
#define COLLISION_ESTIMATOR_CORE_H

/* The prefix of the restore checks' messages (model.h; core.py set_state writes the same). */
#define MODEL_STATE_LABEL "estimator state"

#include "variables.h"

/* core.py WHITEN_ORDER, GLR_WINDOWS, GLR_HISTORY; filters: a step per window, a ramp for L >= 2 */
#define EST_WHITEN_ORDER 16
#define EST_GLR_WINDOWS 14
#define EST_GLR_HISTORY 128
#define EST_GLR_FILTERS (2 * EST_GLR_WINDOWS - 1)
/* core.py ADAPT_FILTER_EVERY: the filters' variances learn on sample indices that are multiples of it */
#define EST_ADAPT_FILTER_EVERY 16
/* core.py HOST_SNAP: a sample within HOST_SNAP*h of its communication point's instant takes its inputs exactly */
#define EST_HOST_SNAP 1e-6
/* core.py ADAPT_TERMS (static force, viscous, Coulomb, mass) and ADAPT_INFO (their packed upper triangle) */
#define EST_ADAPT_TERMS 4
#define EST_ADAPT_INFO (EST_ADAPT_TERMS * (EST_ADAPT_TERMS + 1) / 2)

typedef struct {
    /* constants derived at init (Coefficients.tustin and the detector settings) */
    double alpha, beta, gamma, thrust_gain, g_mass, force_gravity;
    double damping, coulomb, threshold, threshold_lower, deadband, sample_time;
    int64_t n_required, n_settle;
    double start_time;
    /* detector 1 (glr_bank): whitening, the whitened step [0] and ramp [1], each filter's window and norm */
    int32_t glr;
    double glr_mean, glr_sigma, whiten[EST_WHITEN_ORDER];
    double shape[2][EST_GLR_HISTORY];
    int32_t filter_window[EST_GLR_FILTERS], filter_ramp[EST_GLR_FILTERS];
    double filter_norm[EST_GLR_FILTERS];
    /* cutting: level gain lam = min(1, h/tau), level mean, the paper rule's thresholds and count, pause */
    double cut_lambda, cut_mid, rule_upper, rule_lower;
    int64_t rule_count, n_cut_settle;
    /* input_interpolation == 1 */
    int32_t interpolate;
    /* adaptation (adapt == 1): the terms' scales (band x nominal), forgetting lam = 1 - w, w = h/tau, the prior
     * w rho^2 on the diagonal and the information matrix it starts from, the guard (guard x the paper
     * thresholds' half band) and their midpoint, band; the filters' variances' weight W = min(1, 16 w) */
    int32_t adapt;
    double adapt_scale[EST_ADAPT_TERMS], adapt_lambda, adapt_weight, adapt_prior, adapt_info0[EST_ADAPT_INFO];
    double adapt_filter_weight;
    double adapt_guard, adapt_mid, adapt_band, adapt_acceleration;
    /* detector 0: force_collision_sigma, F_col's idle sigma the thresholds were set from (0: fixed thresholds) */
    double adapt_sigma0;
    /* run state (core.py _STATE_KEYS) */
    int32_t primed, latched;
    double s1, sv, s2, z_prev;
    int64_t run_up, run_lo, detection_index, detection_count, n;
    /* detector 1: x history (most recent first), residuals twice over, last write, statistic */
    double hx[EST_WHITEN_ORDER], rbuf[2 * EST_GLR_HISTORY];
    int32_t rpos;
    double statistic;
    /* cutting: the last sample's signal, the tracked level, the sample of the last change */
    int32_t cutting;
    double cut_level;
    int64_t cut_edge;
    /* host_step: the inputs of the last communication point t_p (once one has been stepped from) */
    int32_t host_primed;
    double host_t, host_cur, host_pos;
    /* adaptation: the acceleration regressor's filter (v_prev, its state), the weighted sums A (packed upper
     * triangle) and b, the terms theta = A^-1 b, the tracked variance (detector 1: the innovation's;
     * detector 0: F_col's), the variance of each filter's sum / norm, whether the last test was quiet */
    double adapt_vprev, adapt_sa, adapt_info[EST_ADAPT_INFO], adapt_vec[EST_ADAPT_TERMS];
    double adapt_theta[EST_ADAPT_TERMS], adapt_var, adapt_fvar[EST_GLR_FILTERS];
    int32_t adapt_quiet;
} ModelState;

#endif
