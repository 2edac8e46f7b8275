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

/* EstimatorParameters._check, in its order, so the first message names the same parameter. */
static int check_parameters(const ModelVars *v, char *msg, size_t n)
{
    char a[32], b[32];
    const char *positive[] = {"torque_constant", "lead", "mass_total", "cutoff", "sample_time"};
    const double positive_v[] = {v->torque_constant, v->lead, v->mass_total, v->cutoff, v->sample_time};
    const char *nonneg[] = {"mass_stage", "damping", "coulomb", "velocity_deadband", "settle_time"};
    const double nonneg_v[] = {v->mass_stage, v->damping, v->coulomb, v->velocity_deadband, v->settle_time};
    double gh;
    int i;
    for (i = 0; i < 5; ++i) {
        if (positive_v[i] <= 0.0) {
            snprintf(msg, n, "parameter '%s' must be > 0, got %s", positive[i], dob_repr(positive_v[i], a));
            return 1;
        }
    }
    for (i = 0; i < 5; ++i) {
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
    s->primed = 0;
    s->s1 = s->sv = s->s2 = s->z_prev = 0.0;
    s->run_up = s->run_lo = 0;
    s->latched = 0;
    s->detection_index = -1;
    s->detection_count = 0;
    s->n = 0;
    s->start_time = start_time;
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

static void model_step(ModelState *s, ModelVars *v)
{
    const double a = s->alpha, b = s->beta, c = s->gamma, gm = s->g_mass;
    const double current_ref = v->current_ref, position = v->position;
    double f_in, f_f, vel, w, y, f_l, sgn, f_col;
    int64_t n;

    if (!s->primed) prime(s, current_ref, position);
    /* F_in = kf I */
    f_in = s->thrust_gain * current_ref;
    /* input-side LPF (TDF-II): F_f = alpha F_in + s1;  s1 = alpha F_in - beta F_f */
    f_f = a * f_in + s->s1;
    s->s1 = a * f_in - b * f_f;
    /* pseudo-derivative: v = gamma (z - z_prev) + sv;  sv = -beta v */
    vel = c * (position - s->z_prev) + s->sv;
    s->sv = -b * vel;
    s->z_prev = position;
    /* DOB: w = F_f + g Man v;  y = alpha w + s2;  s2 = alpha w - beta y;  F_l = y - g Man v */
    w = f_f + gm * vel;
    y = a * w + s->s2;
    s->s2 = a * w - b * y;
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

    /* detector: acknowledge > settle > upper > lower > reset */
    n = s->n;
    s->n = n + 1;
    if (v->acknowledge) {
        s->latched = 0;
        s->detection_index = -1;
        s->run_up = s->run_lo = 0;
    } else if (n < s->n_settle) {
        /* settling after the start: counters stay at zero */
    } else if (f_col > s->threshold) {
        s->run_lo = 0;
        s->run_up += 1;
        if (s->run_up == s->n_required) detect(s, n);
    } else if (f_col < s->threshold_lower) {
        s->run_up = 0;
        s->run_lo += 1;
        if (s->run_lo == s->n_required) detect(s, n);
    } else {
        s->run_up = s->run_lo = 0;
    }

    v->force_disturbance = f_l;
    v->force_collision = f_col;
    v->velocity = vel;
    v->collision = s->latched;
    v->exceeding = s->run_up > 0 || s->run_lo > 0;
    /* detection_time = start + idx*h; -1 while no alarm is latched */
    v->detection_time = s->detection_index < 0 ? -1.0
                        : s->start_time + (double)s->detection_index * s->sample_time;
    /* an FMI Integer: saturates (2^31 detections are days of alarms) */
    v->detection_count = s->detection_count > INT32_MAX ? INT32_MAX : (int32_t)s->detection_count;
}

static void model_timing(const ModelState *s, double *h, double *t0, int64_t *n)
{
    *h = s->sample_time;
    *t0 = s->start_time;
    *n = s->n;
}
