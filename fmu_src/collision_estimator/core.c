/* C twin of core.py: the paper's DOB collision-force estimator and detector.
 *
 * Every expression is core.py's, written in the same order of operations (C
 * evaluates a - b - c and a * b / c left to right as Python does, and the
 * build keeps IEEE semantics: -ffp-contract=off, no fast-math), so each
 * sample is bit-equal to CollisionEstimator.step().  Knows nothing of FMI.
 */
#include "core.h"

#include <math.h>
#include <stdio.h>

/* math.pi */
#define EST_PI 3.141592653589793

/* core.MAX_CUTOFF_TIMES_STEP */
#define MAX_CUTOFF_TIMES_STEP 1.0

/* core.NO_EDGE */
#define NO_EDGE (-((int64_t)1 << 62))

/* core.GLR_WINDOWS */
static const int32_t GLR_WINDOWS[EST_GLR_WINDOWS] = {1, 2, 3, 4, 6, 8, 12, 16, 24, 32, 48, 64, 96, 128};

/* EstimatorParameters._check, in its order, so the first message names the same parameter. */
static int check_parameters(const ModelVars *v, char *msg, size_t n)
{
    char a[32], b[32];
    const char *positive[] = {"torque_constant", "lead", "mass_total", "cutoff", "sample_time"};
    const double positive_v[] = {v->torque_constant, v->lead, v->mass_total, v->cutoff, v->sample_time};
    const char *nonneg[] = {"mass_stage", "damping", "coulomb", "velocity_deadband", "settle_time", "cutting_settle"};
    const double nonneg_v[] = {v->mass_stage, v->damping, v->coulomb, v->velocity_deadband, v->settle_time,
                               v->cutting_settle};
    double gh;
    int i;
    for (i = 0; i < 5; ++i) {
        if (positive_v[i] <= 0.0) {
            snprintf(msg, n, "parameter '%s' must be > 0, got %s", positive[i], dob_repr(positive_v[i], a));
            return 1;
        }
    }
    for (i = 0; i < 6; ++i) {
        if (nonneg_v[i] < 0.0) {
            snprintf(msg, n, "parameter '%s' must be >= 0, got %s", nonneg[i], dob_repr(nonneg_v[i], a));
            return 1;
        }
    }
    if (v->mass_stage > v->mass_total) {
        snprintf(msg, n, "parameter 'mass_stage' (%s kg) exceeds 'mass_total' (%s kg): the total includes the stage",
                 dob_repr(v->mass_stage, a), dob_repr(v->mass_total, b));
        return 1;
    }
    if (v->consecutive < 1) {
        snprintf(msg, n, "parameter 'consecutive' must be >= 1, got %d", (int)v->consecutive);
        return 1;
    }
    if (v->threshold_lower >= v->threshold) {
        snprintf(msg, n, "parameter 'threshold_lower' (%s N) must be below 'threshold' (%s N)",
                 dob_repr(v->threshold_lower, a), dob_repr(v->threshold, b));
        return 1;
    }
    if (v->detector == 1) {
        const char *glr_names[] = {"glr_sigma", "glr_threshold", "velocity_deadband"};
        const double glr_v[] = {v->glr_sigma, v->glr_threshold, v->velocity_deadband};
        for (i = 0; i < 3; ++i) {
            if (glr_v[i] <= 0.0) {
                snprintf(msg, n, "parameter '%s' must be > 0 with detector = 1, got %s", glr_names[i],
                         dob_repr(glr_v[i], a));
                return 1;
            }
        }
    }
    if (v->adapt == 1) {
        if (v->adapt_time < v->sample_time) {
            snprintf(msg, n, "parameter 'adapt_time' (%s s) must be at least 'sample_time' (%s s) with adapt = 1",
                     dob_repr(v->adapt_time, a), dob_repr(v->sample_time, b));
            return 1;
        }
        if (v->adapt_band <= 0.0) {
            snprintf(msg, n, "parameter 'adapt_band' must be > 0 with adapt = 1, got %s", dob_repr(v->adapt_band, a));
            return 1;
        }
    }
    gh = v->cutoff * v->sample_time;
    if (gh > MAX_CUTOFF_TIMES_STEP) {
        snprintf(msg, n, "parameter 'cutoff' = %s rad/s is too high for sample_time = %s s: "
                 "cutoff*sample_time = %.3g > %s (Nyquist is pi/h = %.4g rad/s)",
                 dob_repr(v->cutoff, a), dob_repr(v->sample_time, b), gh, "1.0", EST_PI / v->sample_time);
        return 1;
    }
    return 0;
}

/* CollisionEstimator.reset(start_time) */
static void reset_run(ModelState *s, double start_time)
{
    int i;
    s->primed = 0;
    s->s1 = s->sv = s->s2 = s->z_prev = 0.0;
    s->run_up = s->run_lo = 0;
    s->latched = 0;
    s->detection_index = -1;
    s->detection_count = 0;
    s->n = 0;
    s->start_time = start_time;
    /* detector 1: histories at zero, the next write at 0 */
    for (i = 0; i < EST_WHITEN_ORDER; ++i) s->hx[i] = 0.0;
    for (i = 0; i < 2 * EST_GLR_HISTORY; ++i) s->rbuf[i] = 0.0;
    s->rpos = EST_GLR_HISTORY - 1;
    s->statistic = 0.0;
    s->cutting = 0;
    s->cut_level = 0.0;
    s->cut_edge = NO_EDGE;
    /* host_step: no communication point yet (the first step holds) */
    s->host_primed = 0;
    s->host_t = s->host_cur = s->host_pos = 0.0;
    /* adaptation: the regressor's filter at rest, the prior alone, the terms at nominal, var = glr_sigma^2
     * (detector 0: force_collision_sigma^2), the filters' variances at 1 */
    s->adapt_vprev = s->adapt_sa = 0.0;
    for (i = 0; i < EST_ADAPT_INFO; ++i) s->adapt_info[i] = s->adapt_info0[i];
    for (i = 0; i < EST_ADAPT_TERMS; ++i) s->adapt_vec[i] = s->adapt_theta[i] = 0.0;
    {
        const double sigma0 = s->adapt_sigma0 > 0.0 ? s->adapt_sigma0 : s->glr_sigma;
        s->adapt_var = sigma0 * sigma0;
    }
    for (i = 0; i < EST_GLR_FILTERS; ++i) s->adapt_fvar[i] = 1.0;
    s->adapt_quiet = 1;
}

/* core._tri: the index of A_ij (i <= j) in the packed upper triangle */
static int adapt_tri(int i, int j) { return i * EST_ADAPT_TERMS - i * (i - 1) / 2 + (j - i); }

/* core.adapt_solve: A theta = b by LDL^T without pivoting (A positive definite: the prior is on its
 * diagonal), every sum in core.py's order; the pivots d into d (NULL: not wanted) */
static void adapt_solve(const double *info, const double *vec, double *theta, double *pivots)
{
    double low[EST_ADAPT_TERMS][EST_ADAPT_TERMS], d[EST_ADAPT_TERMS], y[EST_ADAPT_TERMS], acc;
    int i, j, k;
    for (j = 0; j < EST_ADAPT_TERMS; ++j) {
        /* d_j = A_jj - sum_k L_jk^2 d_k;  L_ij = (A_ij - sum_k L_ik L_jk d_k) / d_j */
        acc = info[adapt_tri(j, j)];
        for (k = 0; k < j; ++k) acc -= low[j][k] * low[j][k] * d[k];
        d[j] = acc;
        for (i = j + 1; i < EST_ADAPT_TERMS; ++i) {
            acc = info[adapt_tri(j, i)];
            for (k = 0; k < j; ++k) acc -= low[i][k] * low[j][k] * d[k];
            low[i][j] = acc / d[j];
        }
    }
    /* L y = b, then L^T theta = D^-1 y */
    for (i = 0; i < EST_ADAPT_TERMS; ++i) {
        acc = vec[i];
        for (k = 0; k < i; ++k) acc -= low[i][k] * y[k];
        y[i] = acc;
    }
    for (i = EST_ADAPT_TERMS - 1; i >= 0; --i) {
        acc = y[i] / d[i];
        for (k = i + 1; k < EST_ADAPT_TERMS; ++k) acc -= low[k][i] * theta[k];
        theta[i] = acc;
    }
    if (pivots) {
        for (j = 0; j < EST_ADAPT_TERMS; ++j) pivots[j] = d[j];
    }
}

/* CollisionEstimator._learn_model: A = lam A + w phi phi' + w rho^2 I;  b = lam b + w phi F_col,nominal;
 * theta = A^-1 b */
static void adapt_learn(ModelState *s, const double *phi, double f_nom)
{
    const double lam = s->adapt_lambda, w = s->adapt_weight, prior = s->adapt_prior;
    int i, j, k = 0;
    for (i = 0; i < EST_ADAPT_TERMS; ++i) {
        for (j = i; j < EST_ADAPT_TERMS; ++j) {
            if (i == j)
                s->adapt_info[k] = lam * s->adapt_info[k] + (w * (phi[i] * phi[j]) + prior);
            else
                s->adapt_info[k] = lam * s->adapt_info[k] + w * (phi[i] * phi[j]);
            ++k;
        }
        s->adapt_vec[i] = lam * s->adapt_vec[i] + w * (phi[i] * f_nom);
    }
    adapt_solve(s->adapt_info, s->adapt_vec, s->adapt_theta, NULL);
}

/* core.glr_bank: a unit force step and ramp through the low-pass twice, whitened; each window's norm */
static void glr_bank(ModelState *s)
{
    const double a = s->alpha, b = s->beta;
    double seen[EST_GLR_HISTORY];
    int ramp, j, i, w, f = 0;
    for (ramp = 0; ramp < 2; ++ramp) {
        double s1 = 0.0, s2 = 0.0;
        for (j = 0; j < EST_GLR_HISTORY; ++j) {
            const double u = ramp ? (double)(j + 1) : 1.0;
            /* y = alpha u + s;  s = alpha u - beta y, twice */
            const double y1 = a * u + s1;
            double y2;
            s1 = a * u - b * y1;
            y2 = a * y1 + s2;
            s2 = a * y1 - b * y2;
            seen[j] = y2;
        }
        /* q_j = seen_j - sum_i a_i seen_{j-1-i} (zero history) */
        for (j = 0; j < EST_GLR_HISTORY; ++j) {
            double acc = 0.0;
            const int m = j < EST_WHITEN_ORDER ? j : EST_WHITEN_ORDER;
            for (i = 0; i < m; ++i) acc += s->whiten[i] * seen[j - 1 - i];
            s->shape[ramp][j] = seen[j] - acc;
        }
    }
    for (w = 0; w < EST_GLR_WINDOWS; ++w) {
        for (ramp = 0; ramp < 2; ++ramp) {
            double ss = 0.0;
            if (ramp && GLR_WINDOWS[w] == 1) continue;
            for (j = 0; j < GLR_WINDOWS[w]; ++j) ss += s->shape[ramp][j] * s->shape[ramp][j];
            s->filter_window[f] = GLR_WINDOWS[w];
            s->filter_ramp[f] = ramp;
            s->filter_norm[f] = sqrt(ss);
            ++f;
        }
    }
}

static int model_init(ModelState *s, ModelVars *v, double start_time, const char *resource_dir,
                      char *msg, size_t n)
{
    double gh;
    (void)resource_dir;
    if (check_parameters(v, msg, n)) return 1;
    /* Coefficients.tustin: alpha = gh/(2+gh), beta = (gh-2)/(gh+2), gamma = 2g/(2+gh) */
    gh = v->cutoff * v->sample_time;
    s->alpha = gh / (2.0 + gh);
    s->beta = (gh - 2.0) / (gh + 2.0);
    s->gamma = 2.0 * v->cutoff / (2.0 + gh);
    /* kf = 2 pi Ktn / l, evaluated ((2 pi) Ktn) / l as Python does */
    s->thrust_gain = 2.0 * EST_PI * v->torque_constant / v->lead;
    s->g_mass = v->cutoff * v->mass_total;
    s->force_gravity = v->mass_stage * v->gravity;
    s->damping = v->damping;
    s->coulomb = v->coulomb;
    s->threshold = v->threshold;
    s->threshold_lower = v->threshold_lower;
    s->deadband = v->velocity_deadband;
    s->sample_time = v->sample_time;
    s->n_required = v->consecutive;
    /* n_settle = ceil(settle/h - 1e-9): a settle time on the grid is not one sample longer */
    s->n_settle = (int64_t)ceil(v->settle_time / v->sample_time - 1e-9);
    s->glr = v->detector == 1;
    s->glr_mean = v->glr_mean;
    s->glr_sigma = v->glr_sigma;
    s->whiten[0] = v->whiten_1;  s->whiten[1] = v->whiten_2;  s->whiten[2] = v->whiten_3;
    s->whiten[3] = v->whiten_4;  s->whiten[4] = v->whiten_5;  s->whiten[5] = v->whiten_6;
    s->whiten[6] = v->whiten_7;  s->whiten[7] = v->whiten_8;  s->whiten[8] = v->whiten_9;
    s->whiten[9] = v->whiten_10; s->whiten[10] = v->whiten_11; s->whiten[11] = v->whiten_12;
    s->whiten[12] = v->whiten_13; s->whiten[13] = v->whiten_14; s->whiten[14] = v->whiten_15;
    s->whiten[15] = v->whiten_16;
    if (s->glr) {
        glr_bank(s);
        /* the statistic's threshold (one-sided by the direction of motion); each run's first sample detects */
        s->threshold = v->glr_threshold;
        s->threshold_lower = -v->glr_threshold;
        s->n_required = 1;
    }
    /* lam = min(1, h/tau); the level's mean: glr_mean, or the paper thresholds' midpoint */
    s->cut_lambda = v->sample_time / v->cutting_time_constant;
    if (s->cut_lambda > 1.0) s->cut_lambda = 1.0;
    s->n_cut_settle = (int64_t)ceil(v->cutting_settle / v->sample_time - 1e-9);
    s->cut_mid = s->glr ? v->glr_mean : (v->threshold + v->threshold_lower) / 2.0;
    s->rule_upper = v->threshold;
    s->rule_lower = v->threshold_lower;
    s->rule_count = v->consecutive;
    s->interpolate = v->input_interpolation == 1;
    /* adaptation: scale_i = band nominal_i (static force: band (Can + |Mzn g|)); w = h/tau, lam = 1 - w;
     * the prior w rho^2; A starts at rho^2 I; the guard at guard x the paper thresholds' half band from their
     * midpoint (both detectors: a model mismatch raises detector 1's statistic as a collision does) */
    s->adapt = v->adapt == 1;
    s->adapt_band = v->adapt_band;
    s->adapt_scale[0] = v->adapt_band * (v->coulomb + fabs(s->force_gravity));
    s->adapt_scale[1] = v->adapt_band * v->damping;
    s->adapt_scale[2] = v->adapt_band * v->coulomb;
    s->adapt_scale[3] = v->adapt_band * v->mass_total;
    s->adapt_weight = v->sample_time / v->adapt_time;
    s->adapt_lambda = 1.0 - s->adapt_weight;
    /* W = min(1, 16 w): the filters' variances learn every 16th sample */
    {
        const double w16 = EST_ADAPT_FILTER_EVERY * s->adapt_weight;
        s->adapt_filter_weight = w16 < 1.0 ? w16 : 1.0;
    }
    {
        const double rho2 = v->adapt_prior * v->adapt_prior;
        int i, j, k = 0;
        s->adapt_prior = s->adapt_weight * rho2;
        for (i = 0; i < EST_ADAPT_TERMS; ++i) {
            for (j = i; j < EST_ADAPT_TERMS; ++j) s->adapt_info0[k++] = i == j ? rho2 : 0.0;
        }
    }
    s->adapt_acceleration = v->adapt_acceleration;
    s->adapt_mid = (v->threshold + v->threshold_lower) / 2.0;
    s->adapt_guard = v->adapt_guard * ((v->threshold - v->threshold_lower) / 2.0);
    /* detector 0: the thresholds' scale follows F_col's tracked sigma over the calibration's (0: fixed) */
    s->adapt_sigma0 = s->adapt && !s->glr ? v->force_collision_sigma : 0.0;
    reset_run(s, start_time);
    return 0;
}

/* CollisionEstimator._prime: TDF-II states at steady state for constant inputs, axis at rest. */
static void prime(ModelState *s, double current_ref, double position)
{
    double f0 = s->thrust_gain * current_ref;
    s->s1 = (s->alpha - s->beta) * f0;
    s->s2 = (s->alpha - s->beta) * f0;
    s->sv = 0.0;
    s->z_prev = position;
    s->primed = 1;
}

/* CollisionEstimator._detect */
static void detect(ModelState *s, int64_t n)
{
    s->detection_count += 1;
    if (!s->latched) {
        s->latched = 1;
        s->detection_index = n;
    }
}

/* CollisionEstimator._glr_step, first half: whiten x = value - mean against its history (the history starts
 * at the first sample's x) and push x into it; the residual r, 0 where muted */
static double glr_whiten(ModelState *s, double value, int64_t n, int mute, int learn)
{
    const double x = value - s->glr_mean;
    double acc = 0.0, u, r;
    int i;
    if (n == 0) {
        for (i = 0; i < EST_WHITEN_ORDER; ++i) s->hx[i] = x;
    }
    /* r = (x - sum_i a_i x[k-i]) / sigma */
    for (i = 0; i < EST_WHITEN_ORDER; ++i) acc += s->whiten[i] * s->hx[i];
    for (i = EST_WHITEN_ORDER - 1; i > 0; --i) s->hx[i] = s->hx[i - 1];
    s->hx[0] = x;
    /* muted (while cutting and in the pause after it): the residual enters the bank as no evidence */
    if (!s->adapt) return mute ? 0.0 : (x - acc) / s->glr_sigma;
    u = x - acc;
    r = mute ? 0.0 : u / sqrt(s->adapt_var);
    /* var += w (u^2 - var): the innovation variance, on the samples the model learns from */
    if (learn) s->adapt_var = s->adapt_var + s->adapt_weight * (u * u - s->adapt_var);
    return r;
}

/* The residual ring: r written twice (a window is one contiguous read), rpos its slot */
static void glr_push(ModelState *s, double r)
{
    int p = s->rpos + 1;
    if (p == EST_GLR_HISTORY) p = 0;
    s->rbuf[p] = s->rbuf[p + EST_GLR_HISTORY] = r;
    s->rpos = p;
}

/* Filter f's sum_j q_j r[k-L+1+j], j in order; end[-1] is the newest residual */
DOB_INLINE double glr_filter_sum(const ModelState *s, int f, const double *end)
{
    const int32_t w = s->filter_window[f];
    const double *q = s->shape[s->filter_ramp[f]];
    const double *rw = end - w;
    double acc = 0.0;
    int j;
    for (j = 0; j < w; ++j) acc += q[j] * rw[j];
    return acc;
}

/* With the adaptation, filter f's denominator: norm sqrt(V_f) */
DOB_INLINE double adapt_filter_denominator(const ModelState *s, int f)
{
    return s->filter_norm[f] * sqrt(s->adapt_fvar[f]);
}

/* V_f += W ((sum / norm)^2 - V_f): filter f's variance learns from its sum (offline.c calls it too) */
DOB_INLINE void adapt_filter_learn(ModelState *s, int f, double sum)
{
    const double v_f = s->adapt_fvar[f], u = sum / s->filter_norm[f];
    s->adapt_fvar[f] = v_f + s->adapt_filter_weight * (u * u - v_f);
}

/* T = the filter output (sum_j q_j r[k-L+1+j]) / norm of largest |T|, first on ties; end[-1] is the newest
 * residual (offline.c computes the same sums for a block of samples at once) */
static double glr_statistic(const ModelState *s, const double *end)
{
    double best = 0.0, t;
    int f;
    for (f = 0; f < EST_GLR_FILTERS; ++f) {
        t = glr_filter_sum(s, f, end) / s->filter_norm[f];
        if (fabs(t) > fabs(best)) best = t;
    }
    return best;
}

/* glr_statistic with the adaptation: T_f = sum / (norm sqrt(V_f)); where learn (a learning sample whose index
 * is a multiple of 16), V_f learns after T_f */
static double glr_statistic_adapt(ModelState *s, const double *end, int learn)
{
    double best = 0.0, acc, t;
    int f;
    for (f = 0; f < EST_GLR_FILTERS; ++f) {
        acc = glr_filter_sum(s, f, end);
        t = acc / adapt_filter_denominator(s, f);
        if (learn) adapt_filter_learn(s, f, acc);
        if (fabs(t) > fabs(best)) best = t;
    }
    return best;
}

/* CollisionEstimator._glr_step: whiten, push the residual, the bank's signed statistic of largest magnitude */
static double glr_step(ModelState *s, double value, int64_t n, int mute, int learn)
{
    const double *end;
    glr_push(s, glr_whiten(s, value, n, mute, learn));
    end = s->rbuf + s->rpos + EST_GLR_HISTORY + 1;
    s->statistic = s->adapt ? glr_statistic_adapt(s, end, learn && n % EST_ADAPT_FILTER_EVERY == 0)
                            : glr_statistic(s, end);
    return s->statistic;
}

/* One sample of CollisionEstimator.step up to its decision: the estimate, the cutting state and the value
 * the detector tests (detector 1 outside a cut: the bank's statistic, which sample() or offline.c adds) */
typedef struct {
    double f_l, f_col, vel;
    /* the tested value, its thresholds and count, the sides allowed (detector 1: by the direction of motion) */
    double test, thr, thr_lo;
    int64_t n, n_req;
    int up_ok, lo_ok, paused;
    /* detector 1: the value whitened into the bank, muted or not; bank: the test is the statistic */
    double bank_in;
    int mute, bank;
    /* adapt: this sample updates the learnt model (and detector 1's innovation variance) */
    int learn;
} SampleFront;

/* The DOB's recursions' states (ModelState's s1, sv, s2, z_prev), apart so that a caller stepping many samples
 * keeps them in registers (offline.c: a block's samples) instead of storing and loading them every sample */
typedef struct {
    double s1, sv, s2, z_prev;
} DobStates;

DOB_INLINE DobStates dob_states(const ModelState *s)
{
    DobStates d;
    d.s1 = s->s1;
    d.sv = s->sv;
    d.s2 = s->s2;
    d.z_prev = s->z_prev;
    return d;
}

DOB_INLINE void dob_store(ModelState *s, const DobStates *d)
{
    s->s1 = d->s1;
    s->sv = d->sv;
    s->s2 = d->s2;
    s->z_prev = d->z_prev;
}

/* CollisionEstimator.step, first part: the DOB, the nominal model and the cutting level (the DOB's states in d,
 * the rest in s) */
DOB_INLINE void sample_front(ModelState *s, DobStates *d, int32_t cutting, double current_ref, double position,
                              SampleFront *o)
{
    const double a = s->alpha, b = s->beta, c = s->gamma, gm = s->g_mass;
    double f_in, f_f, vel, w, y, f_l, sgn, f_col, f_nom = 0.0, acc = 0.0, phi[EST_ADAPT_TERMS], scale = 1.0;
    int64_t n;

    if (!s->primed) {
        prime(s, current_ref, position);
        *d = dob_states(s);
    }
    /* F_in = kf I */
    f_in = s->thrust_gain * current_ref;
    /* input-side LPF (TDF-II): F_f = alpha F_in + s1;  s1 = alpha F_in - beta F_f */
    f_f = a * f_in + d->s1;
    d->s1 = a * f_in - b * f_f;
    /* pseudo-derivative: v = gamma (z - z_prev) + sv;  sv = -beta v */
    vel = c * (position - d->z_prev) + d->sv;
    d->sv = -b * vel;
    d->z_prev = position;
    /* DOB: w = F_f + g Man v;  y = alpha w + s2;  s2 = alpha w - beta y;  F_l = y - g Man v */
    w = f_f + gm * vel;
    y = a * w + d->s2;
    d->s2 = a * w - b * y;
    f_l = y - gm * vel;
    /* sgn(v), or a linear zone of half-width deadband; comparisons, not fmin/fmax */
    if (s->deadband > 0.0) {
        sgn = vel / s->deadband;
        sgn = sgn > 1.0 ? 1.0 : (sgn < -1.0 ? -1.0 : sgn);
    } else {
        sgn = vel > 0.0 ? 1.0 : (vel < 0.0 ? -1.0 : 0.0);
    }
    /* F_col = ((F_l - Mzn g) - Dan v) - Can sgn(v) */
    f_col = f_l - s->force_gravity - s->damping * vel - s->coulomb * sgn;
    if (s->adapt) {
        /* a^ = gamma (v - v_prev) + sa;  sa = -beta a^: (g/(s+g))^2 s^2 z, the mass error's regressor */
        const double *th = s->adapt_theta;
        acc = c * (vel - s->adapt_vprev) + s->adapt_sa;
        s->adapt_sa = -b * acc;
        s->adapt_vprev = vel;
        phi[0] = s->adapt_scale[0];
        phi[1] = s->adapt_scale[1] * vel;
        phi[2] = s->adapt_scale[2] * sgn;
        phi[3] = s->adapt_scale[3] * acc;
        f_nom = f_col;
        /* F_col = F_col,nominal - phi . theta (the learnt change of the model) */
        f_col = f_nom - (((phi[0] * th[0] + phi[1] * th[1]) + phi[2] * th[2]) + phi[3] * th[3]);
    }
    o->f_l = f_l;
    o->f_col = f_col;
    o->vel = vel;

    /* detector: acknowledge > settle > upper > lower > reset */
    n = s->n;
    s->n = n + 1;
    o->n = n;
    /* detector 1 tests the statistic, detector 0 (and both while cutting) the force */
    o->thr = s->threshold;
    o->thr_lo = s->threshold_lower;
    o->n_req = s->n_required;
    o->up_ok = o->lo_ok = 1;
    o->bank = o->mute = 0;
    o->bank_in = 0.0;
    /* cut entry or exit: the level starts again from zero */
    if (cutting != s->cutting) {
        s->cutting = cutting;
        s->cut_edge = n;
        s->cut_level = 0.0;
    }
    /* the pause after a change of cutting */
    o->paused = n - s->cut_edge < s->n_cut_settle;
    /* learn in non-cutting motion after a quiet sample, outside every pause, with no alarm latched */
    o->learn = s->adapt && !cutting && !o->paused && n >= s->n_settle && !s->latched && s->adapt_quiet
               && (vel > s->deadband || vel < -s->deadband);
    if (o->learn) {
        /* the mass only from commanded accelerations (the random force's would teach it to cancel noise) */
        if (!(acc > s->adapt_acceleration || acc < -s->adapt_acceleration)) phi[3] = 0.0;
        adapt_learn(s, phi, f_nom);
    }
    if (s->adapt) {
        /* quiet (the next sample may learn): this sample's estimate stayed within the guard (detector 0 with
         * F_col's sigma tracked: in the tracked scale, as its thresholds) */
        double d = f_col - s->adapt_mid;
        if (s->adapt_sigma0 > 0.0) {
            /* detector 0: scale = sigma0 / sqrt(var) (this sample's, before it learns: the test's below);
             * var += w ((F_col - mid)^2 - var) where learning (the paper rule's mu +- k sigma, sigma tracked) */
            scale = s->adapt_sigma0 / sqrt(s->adapt_var);
            if (o->learn) s->adapt_var = s->adapt_var + s->adapt_weight * (d * d - s->adapt_var);
            d = d * scale;
        }
        s->adapt_quiet = -s->adapt_guard < d && d < s->adapt_guard;
    }
    if (cutting) {
        /* L += lam ((F_col - mean) - L): the cutting level; the paper's rule on F_col - L */
        s->cut_level = s->cut_level + s->cut_lambda * ((f_col - s->cut_mid) - s->cut_level);
        o->test = f_col - s->cut_level;
        o->thr = s->rule_upper;
        o->thr_lo = s->rule_lower;
        o->n_req = s->rule_count;
        /* the bank keeps its histories, muted: the cut's harmonics are not idle noise */
        o->bank_in = o->test;
        o->mute = 1;
    } else if (s->glr) {
        o->bank_in = f_col;
        o->mute = o->paused;
        o->bank = 1;
        o->test = 0.0;
        /* one-sided by the direction of motion (a collision opposes it); both sides near rest */
        o->up_ok = vel >= -s->deadband;
        o->lo_ok = vel <= s->deadband;
    } else {
        o->test = f_col;
    }
    /* detector 0: test = mid + (test - mid) sigma0 / sqrt(var), in the calibration's units */
    if (s->adapt_sigma0 > 0.0) o->test = s->adapt_mid + (o->test - s->adapt_mid) * scale;
}

/* CollisionEstimator.adaptation: the learnt offset, the ratios to nominal (theta_i in bands of nominal_i:
 * 1 + band theta_i), the tracked sigma's ratio, model_health's bits (1, 2, 4, 8: a term beyond its band,
 * 16: sigma) */
static void adapt_outputs(const ModelState *s, ModelVars *v)
{
    const double *th = s->adapt_theta;
    const double band = s->adapt_band;
    double sigma = 1.0;
    int32_t health = 0;
    int i;
    if (s->adapt && s->glr) sigma = sqrt(s->adapt_var) / s->glr_sigma;
    else if (s->adapt_sigma0 > 0.0) sigma = sqrt(s->adapt_var) / s->adapt_sigma0;
    for (i = 0; i < EST_ADAPT_TERMS; ++i) {
        if (th[i] > 1.0 || th[i] < -1.0) health += 1 << i;
    }
    if (sigma - 1.0 > band || sigma - 1.0 < -band) health += 16;
    v->adapt_force_offset = s->adapt_scale[0] * th[0];
    v->adapt_damping_ratio = 1.0 + band * th[1];
    v->adapt_coulomb_ratio = 1.0 + band * th[2];
    v->adapt_mass_ratio = 1.0 + band * th[3];
    v->adapt_sigma_ratio = sigma;
    v->model_health = health;
}

/* CollisionEstimator.step, last part: the decision on the tested value (acknowledge: this sample's input) */
DOB_INLINE void sample_decide(ModelState *s, int32_t acknowledge, const SampleFront *o)
{
    const int64_t n = o->n;
    if (acknowledge) {
        s->latched = 0;
        s->detection_index = -1;
        s->run_up = s->run_lo = 0;
    } else if (n < s->n_settle || o->paused) {
        /* settling after the start or a change of cutting: counters at zero */
        s->run_up = s->run_lo = 0;
    } else if (o->up_ok && o->test > o->thr) {
        s->run_lo = 0;
        s->run_up += 1;
        if (s->run_up == o->n_req) detect(s, n);
    } else if (o->lo_ok && o->test < o->thr_lo) {
        s->run_up = 0;
        s->run_lo += 1;
        if (s->run_lo == o->n_req) detect(s, n);
    } else {
        s->run_up = s->run_lo = 0;
    }
}

/* The outputs after a sample (offline.c writes them after a block's last) */
DOB_INLINE void sample_outputs(const ModelState *s, ModelVars *v, const SampleFront *o)
{
    v->force_disturbance = o->f_l;
    v->force_collision = o->f_col;
    v->velocity = o->vel;
    v->glr_statistic = s->statistic;
    v->collision = s->latched;
    v->exceeding = s->run_up > 0 || s->run_lo > 0;
    /* detection_time = start + idx*h; -1 while no alarm is latched */
    v->detection_time = s->detection_index < 0 ? -1.0
                        : s->start_time + (double)s->detection_index * s->sample_time;
    /* an FMI Integer: saturates (2^31 detections are days of alarms) */
    v->detection_count = s->detection_count > INT32_MAX ? INT32_MAX : (int32_t)s->detection_count;
}

/* CollisionEstimator.step: one sample with these inputs (acknowledge and cutting from v) */
static void sample(ModelState *s, ModelVars *v, double current_ref, double position)
{
    SampleFront o;
    DobStates d = dob_states(s);
    sample_front(s, &d, v->cutting != 0, current_ref, position, &o);
    dob_store(s, &d);
    if (s->glr) {
        const double t = glr_step(s, o.bank_in, o.n, o.mute, o.learn);
        if (o.bank) o.test = t;
    }
    sample_decide(s, v->acknowledge, &o);
    sample_outputs(s, v, &o);
    adapt_outputs(s, v);
}

/* One sample with the inputs in v (the per-sample step; the FMI layer calls model_do_step). */
static DOB_UNUSED void model_step(ModelState *s, ModelVars *v)
{
    sample(s, v, v->current_ref, v->position);
}

/* CollisionEstimator.host_step: the count samples of the communication step [t, t+H).  With
 * input_interpolation = 1 sample s sees the line through the last two communication points:
 *   u(s) = u + d (u - u_p) / (t - t_p),  d = (s - t) - (H - h),
 * and u itself where |d| <= HOST_SNAP h (every sample when H = h: the per-sample step's numbers);
 * t_p is the last communication point whose step ran a sample; the inputs are held before there is
 * one, where t - t_p < H - h, and with input_interpolation = 0. */
/* (unused where the core is built without the FMI layer: the offline library) */
static DOB_UNUSED int model_do_step(ModelState *s, ModelVars *v, double t, double H, int64_t count, char *msg,
                                    size_t n_msg)
{
    const double h = s->sample_time, cur = v->current_ref, pos = v->position, cal = v->calibration_step;
    const double delay = H - h, tol = EST_HOST_SNAP * h, dt = t - s->host_t;
    double slope_c = 0.0, slope_p = 0.0, d;
    const int64_t n = s->n;
    int64_t j;
    /* the line reaches back over (t_p, t] only: a t_p closer than H - h would extrapolate it */
    if (s->interpolate && s->host_primed && dt > 0.0 && dt >= delay - tol) {
        slope_c = (cur - s->host_cur) / dt;
        slope_p = (pos - s->host_pos) / dt;
    }
    for (j = 0; j < count; ++j) {
        d = ((s->start_time + (double)(n + j) * h) - t) - delay;
        if (-tol <= d && d <= tol)
            sample(s, v, cur, pos);
        else
            sample(s, v, cur + d * slope_c, pos + d * slope_p);
    }
    if (count > 0) {
        /* this communication point is t_p of the next step (a step without a sample is none) */
        s->host_primed = 1;
        s->host_t = t;
        s->host_cur = cur;
        s->host_pos = pos;
    }
    /* CollisionEstimator.step_mismatch: thresholds calibrated for another communication step */
    if (cal > 0.0 && H > 0.0 && fabs(H - cal) > EST_HOST_SNAP * h) {
        char a[32], b[32], c[32];
        snprintf(msg, n_msg, "communication step %s s is not the step %s s the thresholds were calibrated for "
                 "(calibration_step): expect another false-alarm rate; calibrate with dobguard calibrate "
                 "--host-step %s (said once per instance)", dob_repr(H, a), dob_repr(cal, b), dob_repr(H, c));
        return 1;
    }
    return 0;
}

static void model_timing(const ModelState *s, double *h, double *t0, int64_t *n)
{
    *h = s->sample_time;
    *t0 = s->start_time;
    *n = s->n;
}

/* A derived constant of the state, for model_check_state (model.h DobConstant). */
#define EST_CONSTANT(f) DOB_EXACT(ModelState, f)

/* ModelState's constants, in its order: everything before the run state (primed). */
static const DobConstant EST_CONSTANTS[] = {
    EST_CONSTANT(alpha), EST_CONSTANT(beta), EST_CONSTANT(gamma), EST_CONSTANT(thrust_gain),
    EST_CONSTANT(g_mass), EST_CONSTANT(force_gravity), EST_CONSTANT(damping), EST_CONSTANT(coulomb),
    EST_CONSTANT(threshold), EST_CONSTANT(threshold_lower), EST_CONSTANT(deadband), EST_CONSTANT(sample_time),
    EST_CONSTANT(n_required), EST_CONSTANT(n_settle), EST_CONSTANT(start_time), EST_CONSTANT(glr),
    EST_CONSTANT(glr_mean), EST_CONSTANT(glr_sigma), EST_CONSTANT(whiten), EST_CONSTANT(shape),
    EST_CONSTANT(filter_window), EST_CONSTANT(filter_ramp), EST_CONSTANT(filter_norm), EST_CONSTANT(cut_lambda),
    EST_CONSTANT(cut_mid), EST_CONSTANT(rule_upper), EST_CONSTANT(rule_lower), EST_CONSTANT(rule_count),
    EST_CONSTANT(n_cut_settle), EST_CONSTANT(interpolate), EST_CONSTANT(adapt), EST_CONSTANT(adapt_scale),
    EST_CONSTANT(adapt_lambda), EST_CONSTANT(adapt_weight), EST_CONSTANT(adapt_prior), EST_CONSTANT(adapt_info0),
    EST_CONSTANT(adapt_filter_weight),
    EST_CONSTANT(adapt_guard), EST_CONSTANT(adapt_mid), EST_CONSTANT(adapt_band), EST_CONSTANT(adapt_acceleration),
    EST_CONSTANT(adapt_sigma0),
};

/* CollisionEstimator.set_state's checks, in its order and with its messages (sample_index first: the
 * counters are bounded by it); then what only the C state holds: the residual ring and the constants. */
static DOB_UNUSED int model_check_state(const ModelState *s, const ModelVars *v, double start_time, char *msg,
                                        size_t n)
{
    const int64_t k = s->n;
    ModelState derived;
    ModelVars vars;
    int j;
    if (dob_check_within(msg, n, "sample_index", k, 0, DOB_MAX_SAMPLE_INDEX)) return 1;
    if (dob_check_within(msg, n, "primed", s->primed, 0, 1) || dob_check_finite(msg, n, "s1", s->s1)
        || dob_check_finite(msg, n, "sv", s->sv) || dob_check_finite(msg, n, "s2", s->s2)
        || dob_check_finite(msg, n, "z_prev", s->z_prev) || dob_check_within(msg, n, "run_up", s->run_up, 0, k)
        || dob_check_within(msg, n, "run_lo", s->run_lo, 0, k) || dob_check_within(msg, n, "latched", s->latched, 0, 1))
        return 1;
    /* the latched alarm's sample, -1 with none */
    if (s->latched ? dob_check_within(msg, n, "detection_index", s->detection_index, 0, k - 1)
                   : dob_check_within(msg, n, "detection_index", s->detection_index, -1, -1))
        return 1;
    if (dob_check_within(msg, n, "detection_count", s->detection_count, 0, k)
        || dob_check_finite(msg, n, "start_time", s->start_time)
        || dob_check_finite_array(msg, n, "whiten_history", s->hx, EST_WHITEN_ORDER))
        return 1;
    /* the residuals twice over (a window is one contiguous read), the last write at rpos */
    if (dob_check_within(msg, n, "rpos", s->rpos, 0, EST_GLR_HISTORY - 1)) return 1;
    for (j = 0; j < EST_GLR_HISTORY; ++j) {
        if (memcmp(&s->rbuf[j], &s->rbuf[j + EST_GLR_HISTORY], sizeof(double)) != 0) {
            snprintf(msg, n, "%s: the residual ring's two copies differ at %d", MODEL_STATE_LABEL, j);
            return 1;
        }
    }
    if (dob_check_finite_array(msg, n, "residual_history", s->rbuf + s->rpos + 1, EST_GLR_HISTORY)
        || dob_check_finite(msg, n, "statistic", s->statistic)
        || dob_check_within(msg, n, "cutting", s->cutting, 0, 1)
        || dob_check_finite(msg, n, "cutting_level", s->cut_level))
        return 1;
    /* the sample of the last change of cutting, NO_EDGE before the first */
    if (s->cut_edge != NO_EDGE && dob_check_within(msg, n, "cutting_edge", s->cut_edge, 0, k - 1)) return 1;
    if (dob_check_within(msg, n, "host_primed", s->host_primed, 0, 1)
        || dob_check_finite(msg, n, "host_time", s->host_t)
        || dob_check_finite(msg, n, "host_current_ref", s->host_cur)
        || dob_check_finite(msg, n, "host_position", s->host_pos))
        return 1;
    /* the adaptation (core._check_adaptation): A positive definite, theta its solution bit for bit */
    if (dob_check_finite(msg, n, "adapt_velocity", s->adapt_vprev)
        || dob_check_finite(msg, n, "adapt_acceleration_state", s->adapt_sa)
        || dob_check_finite_array(msg, n, "adapt_information", s->adapt_info, EST_ADAPT_INFO)
        || dob_check_finite_array(msg, n, "adapt_vector", s->adapt_vec, EST_ADAPT_TERMS)
        || dob_check_finite_array(msg, n, "adapt_parameters", s->adapt_theta, EST_ADAPT_TERMS))
        return 1;
    {
        double solved[EST_ADAPT_TERMS], pivots[EST_ADAPT_TERMS];
        char a[32], b[32];
        adapt_solve(s->adapt_info, s->adapt_vec, solved, pivots);
        for (j = 0; j < EST_ADAPT_TERMS; ++j) {
            if (!(pivots[j] > 0.0 && isfinite(pivots[j]))) {
                snprintf(msg, n, "%s: adapt_information is not positive definite (pivot %d = %s)", MODEL_STATE_LABEL,
                         j, dob_repr(pivots[j], a));
                return 1;
            }
        }
        for (j = 0; j < EST_ADAPT_TERMS; ++j) {
            if (s->adapt_theta[j] != solved[j]) {
                snprintf(msg, n, "%s: adapt_parameters[%d] = %s is not the solution %s of adapt_information and "
                         "adapt_vector", MODEL_STATE_LABEL, j, dob_repr(s->adapt_theta[j], a), dob_repr(solved[j], b));
                return 1;
            }
        }
    }
    if (dob_check_finite(msg, n, "adapt_variance", s->adapt_var)) return 1;
    if (!(s->adapt_var > 0.0)) {
        char a[32];
        snprintf(msg, n, "%s: adapt_variance = %s is not > 0", MODEL_STATE_LABEL, dob_repr(s->adapt_var, a));
        return 1;
    }
    if (dob_check_finite_array(msg, n, "adapt_filter_variance", s->adapt_fvar, EST_GLR_FILTERS)) return 1;
    for (j = 0; j < EST_GLR_FILTERS; ++j) {
        if (!(s->adapt_fvar[j] > 0.0)) {
            char a[32];
            snprintf(msg, n, "%s: adapt_filter_variance[%d] = %s is not > 0", MODEL_STATE_LABEL, j,
                     dob_repr(s->adapt_fvar[j], a));
            return 1;
        }
    }
    if (dob_check_within(msg, n, "adapt_quiet", s->adapt_quiet, 0, 1)) return 1;
    /* the constants: what model_init derives from these parameters and start time, bit for bit (sqrt and
     * arithmetic only: IEEE-exact wherever the state is restored) */
    memset(&derived, 0, sizeof derived);
    memcpy(&vars, v, sizeof vars);
    if (model_init(&derived, &vars, start_time, NULL, msg, n)) return 1;
    return dob_check_constants(msg, n, s, &derived, EST_CONSTANTS, sizeof EST_CONSTANTS / sizeof EST_CONSTANTS[0],
                               0.0);
}
