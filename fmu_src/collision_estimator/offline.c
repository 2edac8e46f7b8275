/* The estimator's C core over whole arrays, for dobguard's offline paths (long idle runs, budget
 * calibrations, studies): the same core.c as the native FMUs, no FMI layer, called through ctypes
 * (dobguard.fmi.corelib).  Every sample's arithmetic is core.c's, in its order, so the results are
 * CollisionEstimator.step()'s bit for bit; the per-sample Python core stays the oracle and the fallback
 * where no compiler is.
 *
 * What differs is the schedule.  Detector 1's bank (27 windowed sums over the last 128 residuals, 887
 * multiply-adds a sample in sample()) is computed for a block of samples at once: each onset's running
 * sum acc_{j+1} = acc_j + q_j r_{onset+j} is the very sum sample() forms for the window that starts
 * there, read off when j + 1 is a window length, so one pass over the 128 taps serves all 14 windows
 * (256 multiply-adds a sample), with 16 onsets side by side in vector lanes (IEEE operations per lane:
 * the same bits at any vector width).  The serial parts (the DOB, the cutting level, the decision) run
 * per sample as in sample().
 *
 * The idle generator (dobguard.detection.fastpath.FastIdle.chunk) is here too, for hours of idle cruise
 * without arrays in Python: numpy's own standard normal generator (libnpyrandom, numpy's C API for
 * extensions, on the caller's numpy Generator; its common case inline, zig_normal), scipy's sosfilt and
 * lfilter recursions written out in their order, the ripple and the encoder's quantization; then the
 * estimator and the counters of dobguard.detection.budget (upcrossings of the directional statistic, the
 * paper rule's detections), with a screen that leaves most samples out of the exact bank where only high
 * levels are counted (screen_statistic).
 */
#include "core.c"

#include <stdlib.h>

#if defined(__GNUC__) || defined(__clang__)
#define EST_EXPORT __attribute__((visibility("default")))
#else
#define EST_EXPORT
#endif

/* Vector types (GCC, clang) and, on x86, an AVX2 variant chosen at run time; OFF_PORTABLE: plain C99
 * loops only (the same bits: tested) */
#if (defined(__GNUC__) || defined(__clang__)) && !defined(OFF_PORTABLE)
#define OFF_VECTORS 1
#endif

/* Sizes of the two structs the caller allocates (opaque to it). */
EST_EXPORT size_t est_vars_size(void) { return sizeof(ModelVars); }
EST_EXPORT size_t est_state_size(void) { return sizeof(ModelState); }

/* The variable table's start values. */
EST_EXPORT void est_defaults(ModelVars *v) { model_vars_defaults(v); }

/* Set a Real, Integer or Boolean variable by value reference; 1 for a reference that is none of those. */
EST_EXPORT int est_set(ModelVars *v, uint32_t vr, double value)
{
    const VarInfo *var;
    char *at;
    if (vr >= sizeof VAR_INFO / sizeof VAR_INFO[0]) return 1;
    var = &VAR_INFO[vr];
    at = (char *)v + var->offset;
    if (var->type == VT_REAL) {
        memcpy(at, &value, sizeof value);
    } else if (var->type == VT_INTEGER || var->type == VT_BOOLEAN) {
        int32_t i = (int32_t)value;
        memcpy(at, &i, sizeof i);
    } else {
        return 1;
    }
    return 0;
}

/* Read a Real, Integer or Boolean variable by value reference into *value; 1 for a reference that is none. */
EST_EXPORT int est_get(const ModelVars *v, uint32_t vr, double *value)
{
    const VarInfo *var;
    const char *at;
    if (vr >= sizeof VAR_INFO / sizeof VAR_INFO[0]) return 1;
    var = &VAR_INFO[vr];
    at = (const char *)v + var->offset;
    if (var->type == VT_REAL) {
        memcpy(value, at, sizeof *value);
    } else if (var->type == VT_INTEGER || var->type == VT_BOOLEAN) {
        int32_t i;
        memcpy(&i, at, sizeof i);
        *value = (double)i;
    } else {
        return 1;
    }
    return 0;
}

/* The adaptation's outputs of the last sample (sample() writes them each sample, run_block at its end). */
EST_EXPORT void est_adaptation_outputs(const ModelState *s, ModelVars *v) { adapt_outputs(s, v); }

/* The adaptation's learnt model (CollisionEstimator.learnt): the sums A (packed) and b, the terms, the
 * innovation variance, the filters' variances, in that order into or from
 * EST_ADAPT_INFO + 2 EST_ADAPT_TERMS + 1 + EST_GLR_FILTERS doubles. */
EST_EXPORT size_t est_learnt_size(void) { return EST_ADAPT_INFO + 2 * EST_ADAPT_TERMS + 1 + EST_GLR_FILTERS; }

EST_EXPORT void est_learnt_get(const ModelState *s, double *out)
{
    memcpy(out, s->adapt_info, sizeof s->adapt_info);
    memcpy(out + EST_ADAPT_INFO, s->adapt_vec, sizeof s->adapt_vec);
    memcpy(out + EST_ADAPT_INFO + EST_ADAPT_TERMS, s->adapt_theta, sizeof s->adapt_theta);
    out[EST_ADAPT_INFO + 2 * EST_ADAPT_TERMS] = s->adapt_var;
    memcpy(out + EST_ADAPT_INFO + 2 * EST_ADAPT_TERMS + 1, s->adapt_fvar, sizeof s->adapt_fvar);
}

/* (the caller has checked the model: CollisionEstimator.load_learnt's checks) */
EST_EXPORT void est_learnt_set(ModelState *s, const double *in)
{
    memcpy(s->adapt_info, in, sizeof s->adapt_info);
    memcpy(s->adapt_vec, in + EST_ADAPT_INFO, sizeof s->adapt_vec);
    memcpy(s->adapt_theta, in + EST_ADAPT_INFO + EST_ADAPT_TERMS, sizeof s->adapt_theta);
    s->adapt_var = in[EST_ADAPT_INFO + 2 * EST_ADAPT_TERMS];
    memcpy(s->adapt_fvar, in + EST_ADAPT_INFO + 2 * EST_ADAPT_TERMS + 1, sizeof s->adapt_fvar);
}

/* model_init: 0, or 1 with the reason in msg (the caller has checked the declared ranges). */
EST_EXPORT int est_init(ModelState *s, ModelVars *v, double start_time, char *msg, size_t n)
{
    return model_init(s, v, start_time, "", msg, n);
}

/* The next sample's index (model_timing). */
EST_EXPORT int64_t est_sample_index(const ModelState *s)
{
    double h, t0;
    int64_t next;
    model_timing(s, &h, &t0, &next);
    return next;
}

/* ------------------------------------------------------------------------------------------------ */
/* Detector 1's bank for a block of samples                                                          */

/* Samples per block (the work arrays are a few hundred kB: they stay in the cache) and the most onsets
 * a pass of the bank (the float one's 4 x 8) */
#define OFF_BLOCK 1024
#define OFF_MAX_ONSETS 32
/* The screen's head: the first OFF_HEAD taps of every filter; the windows up to it are those taps (OFF_HEAD_WINDOWS
 * windows, OFF_HEAD_FILTERS filters), the longer ones add a bounded tail (screen_tails_body) */
#define OFF_HEAD 16
#define OFF_HEAD_WINDOWS 8
#define OFF_HEAD_FILTERS (2 * OFF_HEAD_WINDOWS - 1)
#if (EST_GLR_WINDOWS - OFF_HEAD_WINDOWS) % 2 != 0
#error "screen_tails_body's vector loop takes the long windows two by two"
#endif
/* the residuals a block reads: the 127 before it, its own, and zeros for the last onsets' unused taps */
#define OFF_EXT (EST_GLR_HISTORY - 1 + OFF_BLOCK + EST_GLR_HISTORY + OFF_MAX_ONSETS)

typedef struct {
    SampleFront front[OFF_BLOCK];
    /* whitening input x with its 16 predecessors first; residuals with their 127 predecessors first */
    double x[EST_WHITEN_ORDER + OFF_BLOCK];
    double ext[OFF_EXT];
    /* each filter's sum at each sample of the block, then the statistic */
    double sums[EST_GLR_FILTERS][OFF_BLOCK];
    /* the screen (idle_count): the residuals and the head's sums by onset in float, each sample's bound on the head
     * windows; the residuals' prefix sums (of r, t r and r^2), each sample's bound */
    float ext32[OFF_EXT], head32[2][OFF_EXT], top32[OFF_BLOCK];
    double prefix[3][OFF_EXT + 1], top[OFF_BLOCK];
    /* the screen's lines (screen_setup): step and ramp's c0, c1; per long window and shape 1 / norm and the miss's
     * factor; per onset the head's sum with the prefix sums' part of the line (screen_tails_body) */
    double line[2][2], window_line[EST_GLR_WINDOWS - OFF_HEAD_WINDOWS][2][2], gsum[2][OFF_EXT];
    /* the head windows' taps in float, each filter's aligned to its window's end (zeros before it), and 1 / norm */
    float head_taps[OFF_HEAD_FILTERS][OFF_HEAD], head_inv[OFF_HEAD_FILTERS];
    /* the samples whose statistic the screen left to the exact bank */
    int64_t exact;
    /* run_block's step 1: a sample of the block is muted; one that does not test the statistic is beyond a threshold
     * it may cross; one tests the statistic (its thresholds are then the estimator's: quiet_block) */
    int muted, beyond, banked;
    /* the state at the start of a block the adaptation runs as one (run_block) */
    ModelState snap;
    double stat[OFF_BLOCK];
    /* a generated block's inputs, and what the counters read */
    double cur[OFF_BLOCK], pos[OFF_BLOCK], f_col[OFF_BLOCK], vel[OFF_BLOCK];
} Work;

/* The filter index of window number w's step (its ramp is the next; window 1 has no ramp). */
static int filter_of_window(int w) { return w == 0 ? 0 : 2 * w - 1; }

/* The windowed sums of samples [0, m) from ext (ext[127 + k] is sample k's residual): for each onset o,
 * acc_0 = 0, acc_{j+1} = acc_j + q_j ext[o + j], which at j + 1 = L is glr_statistic()'s sum for the
 * window of length L ending at sample o + L - 128.  Written once for both real types: OFF_DEFINE_BANK
 * (Real, Vec, W) makes the pass over 4 W onsets at a time, as four vectors of W lanes a shape (4 W
 * independent sums: the adds' latency hidden; written out so they stay in registers at -O2).  double
 * is the exact bank (each lane's arithmetic is the scalar one: the same bits at any vector width), float
 * the screen's estimate. */
#ifdef OFF_VECTORS
/* four lanes an operation (SSE2 does them two by two) */
typedef double Lanes __attribute__((vector_size(4 * sizeof(double))));
typedef float Lanes8 __attribute__((vector_size(8 * sizeof(float))));
typedef int64_t LaneMask __attribute__((vector_size(4 * sizeof(int64_t))));

/* acc = t where t > acc, lane by lane (comparisons only, as the scalar t > top ? t : top; a macro: a function
 * returning a 256-bit vector would change the ABI where AVX is off) */
#define OFF_LANES_MAX(acc, t) do { \
        const LaneMask more_ = (t) > (acc); \
        acc = (Lanes)(((LaneMask)(t) & more_) | ((LaneMask)(acc) & ~more_)); \
    } while (0)
#define OFF_ACC_DECL(Real, Vec, W) Vec s0 = {0}, s1 = {0}, s2 = {0}, s3 = {0}, r0 = {0}, r1 = {0}, r2 = {0}, r3 = {0}
/* acc += q_j r: the product rounded, then the sum (no fused multiply-add); a scalar times a vector is
 * the scalar in every lane */
#define OFF_ACC_STEP(Real, Vec, W, at, qs, qr) do { \
        Vec e0, e1, e2, e3; \
        memcpy(&e0, (at), sizeof e0); memcpy(&e1, (at) + (W), sizeof e1); \
        memcpy(&e2, (at) + 2 * (W), sizeof e2); memcpy(&e3, (at) + 3 * (W), sizeof e3); \
        s0 = s0 + (qs) * e0; s1 = s1 + (qs) * e1; s2 = s2 + (qs) * e2; s3 = s3 + (qs) * e3; \
        r0 = r0 + (qr) * e0; r1 = r1 + (qr) * e1; r2 = r2 + (qr) * e2; r3 = r3 + (qr) * e3; \
    } while (0)
#define OFF_ACC_OUT(W, out_s, out_r) do { \
        memcpy((out_s), &s0, sizeof s0); memcpy((out_s) + (W), &s1, sizeof s1); \
        memcpy((out_s) + 2 * (W), &s2, sizeof s2); memcpy((out_s) + 3 * (W), &s3, sizeof s3); \
        memcpy((out_r), &r0, sizeof r0); memcpy((out_r) + (W), &r1, sizeof r1); \
        memcpy((out_r) + 2 * (W), &r2, sizeof r2); memcpy((out_r) + 3 * (W), &r3, sizeof r3); \
    } while (0)
#else
#define OFF_ACC_DECL(Real, Vec, W) Real acc_s[4 * (W)] = {0}, acc_r[4 * (W)] = {0}
#define OFF_ACC_STEP(Real, Vec, W, at, qs, qr) do { \
        int lane; \
        for (lane = 0; lane < 4 * (W); ++lane) { \
            acc_s[lane] = acc_s[lane] + (qs) * (at)[lane]; \
            acc_r[lane] = acc_r[lane] + (qr) * (at)[lane]; \
        } \
    } while (0)
#define OFF_ACC_OUT(W, out_s, out_r) do { \
        memcpy((out_s), acc_s, sizeof acc_s); memcpy((out_r), acc_r, sizeof acc_r); \
    } while (0)
#endif

/* name(s, wk, m): the sums of samples [0, m) from wk->ext_field into wk->sums_field (window 1 has a step
 * and no ramp: filter_of_window) */
#define OFF_DEFINE_BANK(name, Real, Vec, W, ext_field, sums_out, TAPS, EVENTS, heads) \
    DOB_INLINE void name(const ModelState *s, Work *wk, int m) \
    { \
        const Real *ext = wk->ext_field; \
        Real (*sums)[OFF_BLOCK] = sums_out; \
        Real (*head)[OFF_EXT] = heads; \
        int o0, j, w, i; \
        for (o0 = 0; o0 < EST_GLR_HISTORY - 1 + m; o0 += 4 * (W)) { \
            Real out_s[4 * (W)], out_r[4 * (W)]; \
            OFF_ACC_DECL(Real, Vec, W); \
            for (j = 0, w = 0; j < (TAPS); ++j) { \
                const Real qs = (Real)s->shape[0][j], qr = (Real)s->shape[1][j]; \
                OFF_ACC_STEP(Real, Vec, W, ext + o0 + j, qs, qr); \
                if ((EVENTS) && j + 1 == GLR_WINDOWS[w]) { \
                    const int f = filter_of_window(w), k0 = o0 + j + 1 - EST_GLR_HISTORY; \
                    OFF_ACC_OUT(W, out_s, out_r); \
                    if (k0 >= 0 && k0 + 4 * (W) <= m) { \
                        memcpy(&sums[f][k0], out_s, sizeof out_s); \
                        if (w > 0) memcpy(&sums[f + 1][k0], out_r, sizeof out_r); \
                    } else { \
                        for (i = 0; i < 4 * (W); ++i) { \
                            if (k0 + i < 0 || k0 + i >= m) continue; \
                            sums[f][k0 + i] = out_s[i]; \
                            if (w > 0) sums[f + 1][k0 + i] = out_r[i]; \
                        } \
                    } \
                    ++w; \
                } \
            } \
            /* the head's whole sums by onset (o0 + 4 W <= 127 + m + 31 < OFF_EXT) */ \
            if (head) { \
                OFF_ACC_OUT(W, out_s, out_r); \
                memcpy(&head[0][o0], out_s, sizeof out_s); \
                memcpy(&head[1][o0], out_r, sizeof out_r); \
            } \
        } \
    }

/* the exact bank (all 128 taps, every window's sums), and the screen's head in float (the sums of OFF_HEAD taps
 * by onset only) */
OFF_DEFINE_BANK(bank_sums_body, double, Lanes, 4, ext, wk->sums, EST_GLR_HISTORY, 1, (double (*)[OFF_EXT])NULL)
OFF_DEFINE_BANK(bank_pass32, float, Lanes8, 8, ext32, (float (*)[OFF_BLOCK])NULL, OFF_HEAD, 0, wk->head32)

static void bank_sums_generic(const ModelState *s, Work *wk, int m) { bank_sums_body(s, wk, m); }

#if defined(OFF_VECTORS) && (defined(__x86_64__) || defined(__i386__))
/* The same code for AVX2, chosen where the CPU has it (FMA is a separate extension and stays off) */
__attribute__((target("avx2"))) static void bank_sums_avx2(const ModelState *s, Work *wk, int m)
{
    bank_sums_body(s, wk, m);
}
#define OFF_HAVE_AVX2 1
#endif

static void bank_sums(const ModelState *s, Work *wk, int m)
{
#ifdef OFF_HAVE_AVX2
    if (__builtin_cpu_supports("avx2")) {
        bank_sums_avx2(s, wk, m);
        return;
    }
#endif
    bank_sums_generic(s, wk, m);
}

/* glr_whiten()'s sums for samples [0, m): acc_k = sum_j a_j x_{k-1-j}, j in order, into acc (16 samples side by
 * side in four vectors, their sums in registers over j; each lane's operations are the scalar's) */
DOB_INLINE void whiten_sums_body(const ModelState *s, const Work *wk, double *acc, int m)
{
    int i = 0, j;
#ifdef OFF_VECTORS
    for (; i + 16 <= m; i += 16) {
        Lanes s0 = {0.0, 0.0, 0.0, 0.0}, s1 = s0, s2 = s0, s3 = s0;
        for (j = 0; j < EST_WHITEN_ORDER; ++j) {
            const double a = s->whiten[j];
            const double *xj = wk->x + EST_WHITEN_ORDER - 1 - j + i;
            Lanes x0, x1, x2, x3;
            memcpy(&x0, xj, sizeof x0);
            memcpy(&x1, xj + 4, sizeof x1);
            memcpy(&x2, xj + 8, sizeof x2);
            memcpy(&x3, xj + 12, sizeof x3);
            s0 = s0 + a * x0;
            s1 = s1 + a * x1;
            s2 = s2 + a * x2;
            s3 = s3 + a * x3;
        }
        memcpy(acc + i, &s0, sizeof s0);
        memcpy(acc + i + 4, &s1, sizeof s1);
        memcpy(acc + i + 8, &s2, sizeof s2);
        memcpy(acc + i + 12, &s3, sizeof s3);
    }
#endif
    for (; i < m; ++i) {
        double sum = 0.0;
        for (j = 0; j < EST_WHITEN_ORDER; ++j) sum = sum + s->whiten[j] * wk->x[EST_WHITEN_ORDER - 1 - j + i];
        acc[i] = sum;
    }
}

/* glr_statistic()'s selection for samples [i0, i1): the filters in order, t = sum / norm_f, kept where
 * |t| > |best| (so the first on ties, and +0 where every sum is 0), into wk->stat; norms: the filters' norms
 * (or, with the adaptation, glr_statistic_adapt's denominators norm_f sqrt(V_f)). */
DOB_INLINE void select_statistic_body(const double *norms, Work *wk, int i0, int i1)
{
    int i, f;
    for (i = i0; i < i1; ++i) wk->stat[i] = 0.0;
    for (f = 0; f < EST_GLR_FILTERS; ++f) {
        const double norm = norms[f];
        const double *sum = wk->sums[f];
#ifdef OFF_VECTORS
        typedef int64_t Mask __attribute__((vector_size(4 * sizeof(int64_t))));
        const Lanes vn = {norm, norm, norm, norm};
        const Mask magnitude = {INT64_MAX, INT64_MAX, INT64_MAX, INT64_MAX};
        for (i = i0; i + 4 <= i1; i += 4) {
            Lanes t, best;
            Mask keep;
            memcpy(&t, sum + i, sizeof t);
            memcpy(&best, wk->stat + i, sizeof best);
            t = t / vn;
            /* |t| > |best| on the magnitudes' bits: the comparison fabs() would make */
            keep = (Lanes)((Mask)t & magnitude) > (Lanes)((Mask)best & magnitude);
            best = (Lanes)(((Mask)t & keep) | ((Mask)best & ~keep));
            memcpy(wk->stat + i, &best, sizeof best);
        }
#else
        i = i0;
#endif
        for (; i < i1; ++i) {
            const double t = sum[i] / norm;
            if (fabs(t) > fabs(wk->stat[i])) wk->stat[i] = t;
        }
    }
}

static void whiten_sums_generic(const ModelState *s, const Work *wk, double *acc, int m)
{
    whiten_sums_body(s, wk, acc, m);
}

static void select_statistic_generic(const double *norms, Work *wk, int i0, int i1)
{
    select_statistic_body(norms, wk, i0, i1);
}

#ifdef OFF_HAVE_AVX2
__attribute__((target("avx2"))) static void whiten_sums_avx2(const ModelState *s, const Work *wk, double *acc, int m)
{
    whiten_sums_body(s, wk, acc, m);
}

__attribute__((target("avx2"))) static void select_statistic_avx2(const double *norms, Work *wk, int i0, int i1)
{
    select_statistic_body(norms, wk, i0, i1);
}
#endif

static void whiten_sums(const ModelState *s, const Work *wk, double *acc, int m)
{
#ifdef OFF_HAVE_AVX2
    if (__builtin_cpu_supports("avx2")) {
        whiten_sums_avx2(s, wk, acc, m);
        return;
    }
#endif
    whiten_sums_generic(s, wk, acc, m);
}

static void select_statistic(const double *norms, Work *wk, int i0, int i1)
{
#ifdef OFF_HAVE_AVX2
    if (__builtin_cpu_supports("avx2")) {
        select_statistic_avx2(norms, wk, i0, i1);
        return;
    }
#endif
    select_statistic_generic(norms, wk, i0, i1);
}

/* glr_statistic_adapt for samples [0, m) from the bank's sums: between two samples whose filters' variances
 * learn (front[].learn at an index that is a multiple of 16) the denominators norm_f sqrt(V_f) are fixed, so
 * each stretch up to and including such a sample is one selection; then V_f learns (adapt_filter_learn). */
static void select_adapt(ModelState *s, Work *wk, int m)
{
    double denom[EST_GLR_FILTERS];
    int f, i0 = 0, u;
    for (f = 0; f < EST_GLR_FILTERS; ++f) denom[f] = adapt_filter_denominator(s, f);
    while (i0 < m) {
        for (u = i0; u < m; ++u) {
            if (wk->front[u].learn && wk->front[u].n % EST_ADAPT_FILTER_EVERY == 0) break;
        }
        /* the learning sample itself is selected with the variances before it */
        select_statistic(denom, wk, i0, u < m ? u + 1 : m);
        if (u == m) break;
        for (f = 0; f < EST_GLR_FILTERS; ++f) {
            adapt_filter_learn(s, f, wk->sums[f][u]);
            denom[f] = adapt_filter_denominator(s, f);
        }
        i0 = u + 1;
    }
}

/* ------------------------------------------------------------------------------------------------ */
/* The screen of idle_count: which samples' statistic is certainly below every level counted         */

/* A sample whose bound on the statistic is below level - OFF_SCREEN_MARGIN is below the level.  The bound of a
 * filter is |its estimate| / norm plus what the estimate may miss:
 * - windows up to OFF_HEAD taps: cleared at once where the energy of their last L residuals is below the cut
 *   (|T| <= |r_L|, Cauchy-Schwarz), else the estimate is the float sum.  With |r| <= OFF_SCREEN_R_MAX over the
 *   block its error is at most gamma_18 sum_j |q_j r_j| <= 1.1e-6 |q| |r_window| (Cauchy-Schwarz; |r_window| <=
 *   64 sqrt(128) = 724), i.e. below 0.001 on the statistic, and the division's and conversions' a few float
 *   roundings more;
 * - longer windows: the head's float sum (the same error) plus the taps beyond it as a line c0 + c1 (j - OFF_HEAD)
 *   (the least-squares one of the longest window's, for all of them), summed from the residuals' prefix sums in
 *   double (terms below 1e6, so their roundings are below 1e-9 on the statistic), plus |q_tail - line| |r_window|
 *   for what the line misses (Cauchy-Schwarz again, |r_window| from the prefix sum of squares: the largest of the
 *   block's windows).  A loose bound costs little: the samples it cannot clear take the exact bank, about one in
 *   a thousand at 5 sigma.
 * The margin covers the roundings; the taps' distance from their line is in the bound itself. */
#define OFF_SCREEN_MARGIN 0.01
#define OFF_SCREEN_R_MAX 64.0

/* The least-squares line through the taps q_j beyond the head of the longest window, c0 + c1 (j - OFF_HEAD) for j in
 * [OFF_HEAD, 128): the same line for every long window (its prefix sums' part is then one per onset) */
static void screen_line(const double *q, double *c0, double *c1)
{
    const int n = EST_GLR_HISTORY - OFF_HEAD;
    double sx = 0.0, sxx = 0.0, sy = 0.0, sxy = 0.0, det;
    int j;
    for (j = 0; j < n; ++j) {
        sx += j;
        sxx += (double)j * j;
        sy += q[OFF_HEAD + j];
        sxy += j * q[OFF_HEAD + j];
    }
    det = n * sxx - sx * sx;
    *c1 = (n * sxy - sx * sy) / det;
    *c0 = (sy - *c1 * sx) / n;
}

/* The norm of the taps' distance from the line over a window of L taps (j in [OFF_HEAD, L)), rounded up */
static double screen_miss(const double *q, int L, double c0, double c1)
{
    double ss = 0.0;
    int j;
    for (j = OFF_HEAD; j < L; ++j) {
        const double d = q[j] - (c0 + c1 * (j - OFF_HEAD));
        ss += d * d;
    }
    /* (the sum's relative rounding is below 1e-13: a millionth more is an upper bound) */
    return sqrt(ss) * (1.0 + 1e-6) + 1e-12;
}

/* The lines and the long windows' factors, once per idle_count (they depend on the taps only) */
static void screen_setup(const ModelState *s, Work *wk)
{
    int w, r, f, j;
    for (r = 0; r < 2; ++r) screen_line(s->shape[r], &wk->line[r][0], &wk->line[r][1]);
    for (f = 0; f < OFF_HEAD_FILTERS; ++f) {
        const int L = s->filter_window[f];
        const double *q = s->shape[s->filter_ramp[f]];
        for (j = 0; j < OFF_HEAD; ++j) wk->head_taps[f][j] = j < OFF_HEAD - L ? 0.0f : (float)q[j - (OFF_HEAD - L)];
        wk->head_inv[f] = (float)(1.0 / s->filter_norm[f]);
    }
    for (w = OFF_HEAD_WINDOWS; w < EST_GLR_WINDOWS; ++w) {
        for (r = 0; r < 2; ++r) {
            const int f = filter_of_window(w) + r;
            double *wl = wk->window_line[w - OFF_HEAD_WINDOWS][r];
            wl[0] = 1.0 / s->filter_norm[f];
            wl[1] = screen_miss(s->shape[r], GLR_WINDOWS[w], wk->line[r][0], wk->line[r][1]) * wl[0] * (1.0 + 1e-12);
        }
    }
}

/* filters [f0, f1) of the head: the largest |sum / norm| of sample i's, over its last 16 residuals rw, and top */
DOB_INLINE float head_filters(const Work *wk, const float *rw, int f0, int f1, float top)
{
    int f;
#ifdef OFF_VECTORS
    /* the 16 products of a filter in two vectors, then their sum (in any order: the error bound holds) */
    Lanes8 r0, r1;
    memcpy(&r0, rw, sizeof r0);
    memcpy(&r1, rw + 8, sizeof r1);
    for (f = f0; f < f1; ++f) {
        Lanes8 q0, q1, p;
        float t;
        memcpy(&q0, wk->head_taps[f], sizeof q0);
        memcpy(&q1, wk->head_taps[f] + 8, sizeof q1);
        p = q0 * r0 + q1 * r1;
        t = fabsf(((p[0] + p[4]) + (p[1] + p[5])) + ((p[2] + p[6]) + (p[3] + p[7]))) * wk->head_inv[f];
        top = t > top ? t : top;
    }
#else
    int j;
    for (f = f0; f < f1; ++f) {
        float acc = 0.0f, t;
        for (j = 0; j < OFF_HEAD; ++j) acc += wk->head_taps[f][j] * rw[j];
        t = fabsf(acc) * wk->head_inv[f];
        top = t > top ? t : top;
    }
#endif
    return top;
}

/* The head in float into wk->head32 (its sums by onset, 32 onsets a pass), then each sample's bound on the head
 * windows into wk->top32: 0 where the energy of its last L residuals proves the windows of up to L taps below the cut
 * (|T| <= |r_L| for L = 16, 12, 8 in turn, Cauchy-Schwarz; the prefix sums' rounding below 2e-6), else the
 * largest |sum / norm| of the rest, summed in float (head_filters) */
DOB_INLINE void bank_sums32_body(const ModelState *s, Work *wk, int m, double cut)
{
    const double *p2 = wk->prefix[2];
    const double cut2 = cut > 0.0 ? cut * cut - 2e-6 : -1.0;
    /* the filters of the windows of 16, of 12 and of up to 8 taps (filter_of_window: 13 and 14, 11 and 12, 0 to 10) */
    const int f16 = filter_of_window(OFF_HEAD_WINDOWS - 1), f12 = filter_of_window(OFF_HEAD_WINDOWS - 2);
    int i;
    bank_pass32(s, wk, m);
    for (i = 0; i < m; ++i) {
        /* the energy of sample i's last L residuals ext[128 + i - L .. 128 + i): |T| <= sqrt of it for windows <= L */
        const double *at = p2 + EST_GLR_HISTORY + i;
        const float *rw = wk->ext32 + EST_GLR_HISTORY - OFF_HEAD + i;
        float top = 0.0f;
        if (!(at[0] - at[-16] < cut2)) {
            top = head_filters(wk, rw, f16, OFF_HEAD_FILTERS, top);
            if (!(at[0] - at[-12] < cut2)) {
                top = head_filters(wk, rw, f12, f16, top);
                if (!(at[0] - at[-8] < cut2)) top = head_filters(wk, rw, 0, f12, top);
            }
        }
        wk->top32[i] = top;
    }
}

/* Each sample's bound into wk->top: the head windows' (top32) and the long windows'.  Sample i's window of L taps
 * starts at onset o = 128 + i - L (ext's index); its estimate is the head's sum from o plus the line over the tail
 * ext[o + OFF_HEAD .. o + L): c0 s0 + c1 s1 with s0 = A0 - B0, s1 = (A1 - B1) - (o + OFF_HEAD) s0, where A and B are
 * the prefix sums of r and t r at 128 + i and o + OFF_HEAD.  Gathered by what each depends on:
 *   estimate = G(o) + U(i) - (o + OFF_HEAD) V(i),  G(o) = head(o) - c0 B0 - c1 (B1 - (o + OFF_HEAD) B0),
 *   U(i) = c0 A0 + c1 A1,  V(i) = c1 A0 */
DOB_INLINE void screen_tails_body(Work *wk, int m)
{
    const double *p0 = wk->prefix[0], *p1 = wk->prefix[1], *p2 = wk->prefix[2];
    double e2 = 0.0, window, misses[EST_GLR_WINDOWS - OFF_HEAD_WINDOWS][2];
    const int onsets = EST_GLR_HISTORY - GLR_WINDOWS[OFF_HEAD_WINDOWS] + m;
    int i, w, r;
    /* |r_window| over each sample's last 128 residuals, the block's largest (the sums' rounding below 1e-5) */
    {
        /* four running maxima (no chain through all m) */
        double e[4] = {0.0, 0.0, 0.0, 0.0};
        for (i = 0; i + 4 <= m; i += 4) {
            int k;
            for (k = 0; k < 4; ++k) {
                const double d = p2[EST_GLR_HISTORY + i + k] - p2[i + k];
                e[k] = d > e[k] ? d : e[k];
            }
        }
        for (; i < m; ++i) {
            const double d = p2[EST_GLR_HISTORY + i] - p2[i];
            e[0] = d > e[0] ? d : e[0];
        }
        e2 = e[0] > e[1] ? e[0] : e[1];
        e2 = e2 > e[2] ? e2 : e[2];
        e2 = e2 > e[3] ? e2 : e[3];
    }
    window = sqrt(e2 + 1e-5);
    for (w = 0; w < EST_GLR_WINDOWS - OFF_HEAD_WINDOWS; ++w) {
        for (r = 0; r < 2; ++r) misses[w][r] = wk->window_line[w][r][1] * window;
    }
    for (r = 0; r < 2; ++r) {
        const double c0 = wk->line[r][0], c1 = wk->line[r][1];
        double *g = wk->gsum[r];
        i = 0;
#ifdef OFF_VECTORS
        {
            typedef float Floats4 __attribute__((vector_size(4 * sizeof(float))));
            const Lanes steps = {0.0, 1.0, 2.0, 3.0};
            for (; i + 4 <= onsets; i += 4) {
                Lanes b0, b1, gv;
                Floats4 h;
                memcpy(&b0, &p0[i + OFF_HEAD], sizeof b0);
                memcpy(&b1, &p1[i + OFF_HEAD], sizeof b1);
                memcpy(&h, &wk->head32[r][i], sizeof h);
                gv = __builtin_convertvector(h, Lanes) - c0 * b0 - c1 * (b1 - ((double)(i + OFF_HEAD) + steps) * b0);
                memcpy(&g[i], &gv, sizeof gv);
            }
        }
#endif
        for (; i < onsets; ++i) {
            const double b0 = p0[i + OFF_HEAD], b1 = p1[i + OFF_HEAD];
            g[i] = (double)wk->head32[r][i] - c0 * b0 - c1 * (b1 - (double)(i + OFF_HEAD) * b0);
        }
    }
    i = 0;
#ifdef OFF_VECTORS
    {
        /* the loop below, four samples side by side, the maxima in four vectors (no chain through all twelve) */
        typedef float Floats4 __attribute__((vector_size(4 * sizeof(float))));
        typedef int64_t Mask __attribute__((vector_size(4 * sizeof(int64_t))));
        const Mask magnitude = {INT64_MAX, INT64_MAX, INT64_MAX, INT64_MAX};
        const Lanes steps = {0.0, 1.0, 2.0, 3.0};
        const double c0s = wk->line[0][0], c1s = wk->line[0][1], c0r = wk->line[1][0], c1r = wk->line[1][1];
/* long window w's template r: t = |G(o) + U - (o + OFF_HEAD) V| / norm + miss, into the maximum acc */
#define OFF_TAIL(w, r, u, v, acc) do { \
        const int o = EST_GLR_HISTORY + i - GLR_WINDOWS[w]; \
        Lanes t; \
        memcpy(&t, &wk->gsum[r][o], sizeof t); \
        t = (t + (u)) - (base - (double)GLR_WINDOWS[w]) * (v); \
        t = (Lanes)((Mask)t & magnitude) * wk->window_line[(w) - OFF_HEAD_WINDOWS][r][0] \
            + misses[(w) - OFF_HEAD_WINDOWS][r]; \
        OFF_LANES_MAX(acc, t); \
    } while (0)
        for (; i + 4 <= m; i += 4) {
            Lanes a0, a1, u_s, v_s, u_r, v_r, base, top, t0, t1, t2, t3;
            Floats4 h;
            memcpy(&a0, &p0[EST_GLR_HISTORY + i], sizeof a0);
            memcpy(&a1, &p1[EST_GLR_HISTORY + i], sizeof a1);
            u_s = c0s * a0 + c1s * a1;
            v_s = c1s * a0;
            u_r = c0r * a0 + c1r * a1;
            v_r = c1r * a0;
            /* o + OFF_HEAD = base - L */
            base = (double)(EST_GLR_HISTORY + OFF_HEAD + i) + steps;
            memcpy(&h, &wk->top32[i], sizeof h);
            t0 = t1 = t2 = t3 = __builtin_convertvector(h, Lanes);
            /* (written out: the windows' lengths as constants) */
#pragma GCC unroll 8
            for (w = OFF_HEAD_WINDOWS; w < EST_GLR_WINDOWS; w += 2) {
                /* (the even windows into t0 and t1, the odd ones into t2 and t3) */
                OFF_TAIL(w, 0, u_s, v_s, t0);
                OFF_TAIL(w, 1, u_r, v_r, t1);
                OFF_TAIL(w + 1, 0, u_s, v_s, t2);
                OFF_TAIL(w + 1, 1, u_r, v_r, t3);
            }
            OFF_LANES_MAX(t0, t1);
            OFF_LANES_MAX(t2, t3);
            OFF_LANES_MAX(t0, t2);
            top = t0;
            memcpy(&wk->top[i], &top, sizeof top);
        }
#undef OFF_TAIL
    }
#endif
    for (; i < m; ++i) {
        const double a0 = p0[EST_GLR_HISTORY + i], a1 = p1[EST_GLR_HISTORY + i];
        double top = (double)wk->top32[i];
        for (w = OFF_HEAD_WINDOWS; w < EST_GLR_WINDOWS; ++w) {
            const int o = EST_GLR_HISTORY + i - GLR_WINDOWS[w];
            for (r = 0; r < 2; ++r) {
                const double c0 = wk->line[r][0], c1 = wk->line[r][1];
                const double t = fabs((wk->gsum[r][o] + (c0 * a0 + c1 * a1)) - (double)(o + OFF_HEAD) * (c1 * a0))
                                 * wk->window_line[w - OFF_HEAD_WINDOWS][r][0] + misses[w - OFF_HEAD_WINDOWS][r];
                top = t > top ? t : top;
            }
        }
        wk->top[i] = top;
    }
}

static void bank_sums32_generic(const ModelState *s, Work *wk, int m, double cut)
{
    bank_sums32_body(s, wk, m, cut);
    screen_tails_body(wk, m);
}

#ifdef OFF_HAVE_AVX2
__attribute__((target("avx2"))) static void bank_sums32_avx2(const ModelState *s, Work *wk, int m, double cut)
{
    bank_sums32_body(s, wk, m, cut);
    screen_tails_body(wk, m);
}
#endif

/* Each sample's bound into wk->top (the AVX2 variant where the CPU has it) */
static void screen_bounds(const ModelState *s, Work *wk, int m, double cut)
{
#ifdef OFF_HAVE_AVX2
    if (__builtin_cpu_supports("avx2")) {
        bank_sums32_avx2(s, wk, m, cut);
        return;
    }
#endif
    bank_sums32_generic(s, wk, m, cut);
}

/* The screen's inputs from the block's residuals wk->ext: 0 where one is beyond OFF_SCREEN_R_MAX (the block cannot
 * be screened), else 1 with the residuals in float (wk->ext32) and their prefix sums from the first (its 127
 * predecessors' oldest: prefix[.][i] sums ext[0 .. i)) of r, t r and r^2 in double */
static int screen_prepare(Work *wk, int m)
{
    const double *ext = wk->ext;
    double *p0 = wk->prefix[0], *p1 = wk->prefix[1], *p2 = wk->prefix[2];
    /* (the running sums in locals: through the arrays, each would wait for its own store) */
    double a0 = 0.0, a1 = 0.0, a2 = 0.0;
    int i, beyond = 0;
    p0[0] = p1[0] = p2[0] = 0.0;
    for (i = 0; i < EST_GLR_HISTORY - 1 + m; ++i) {
        const double r = ext[i];
        beyond |= !(fabs(r) <= OFF_SCREEN_R_MAX);
        wk->ext32[i] = (float)r;
        a0 = a0 + r;
        a1 = a1 + i * r;
        a2 = a2 + r * r;
        p0[i + 1] = a0;
        p1[i + 1] = a1;
        p2[i + 1] = a2;
    }
    /* (the zeros after the block, which the last onsets' unused taps read) */
    for (; i < OFF_EXT; ++i) wk->ext32[i] = 0.0f;
    return !beyond;
}

/* The statistic of samples [0, m) where it may reach `level`, exactly (glr_statistic() on the block's
 * residuals); 0 where it is certainly below (|T| < level).  0 when the block cannot be screened (a
 * residual beyond the bound's): then every sample needs the exact bank. */
static int screen_statistic(const ModelState *s, Work *wk, int m, double level)
{
    const double *ext = wk->ext;
    const double cut = level - OFF_SCREEN_MARGIN;
    int i;
#ifdef OFF_VECTORS
    int j;
#endif
    if (!screen_prepare(wk, m)) return 0;
    screen_bounds(s, wk, m, cut);
    i = 0;
#ifdef OFF_VECTORS
    {
        /* four samples at a time: all four cleared is the common case */
        typedef int64_t Mask __attribute__((vector_size(4 * sizeof(int64_t))));
        for (; i + 4 < m; i += 4) {
            Lanes top;
            Mask below;
            memcpy(&top, &wk->top[i], sizeof top);
            below = top < cut;
            if (below[0] & below[1] & below[2] & below[3]) {
                wk->stat[i] = wk->stat[i + 1] = wk->stat[i + 2] = wk->stat[i + 3] = 0.0;
                continue;
            }
            for (j = i; j < i + 4; ++j) {
                if (wk->top[j] < cut) {
                    wk->stat[j] = 0.0;
                } else {
                    wk->stat[j] = glr_statistic(s, ext + EST_GLR_HISTORY + j);
                    wk->exact += 1;
                }
            }
        }
    }
#endif
    for (; i < m; ++i) {
        /* the last sample's exactly too: it is the state's statistic */
        if (wk->top[i] < cut && i < m - 1) {
            wk->stat[i] = 0.0;
        } else {
            wk->stat[i] = glr_statistic(s, ext + EST_GLR_HISTORY + i);
            wk->exact += 1;
        }
    }
    return 1;
}

/* The screen's bound for samples [0, m) of residuals r (its 127 predecessors first, then the m samples'; each
 * |r| <= OFF_SCREEN_R_MAX) at `level`: what screen_statistic compares with level - OFF_SCREEN_MARGIN, so a test
 * can hold it against the exact statistic (where it is below, |T| < level; with level <= 0, |T| <= bound +
 * OFF_SCREEN_MARGIN everywhere).  0, or -1 (m beyond a block, a residual beyond the bound, no memory), -2 for an
 * estimator without detector 1. */
EST_EXPORT int est_screen_bound(const ModelState *s, const double *r, int m, double level, double *bound)
{
    const double cut = level - OFF_SCREEN_MARGIN;
    Work *wk;
    int i;
    if (!s->glr) return -2;
    if (m < 1 || m > OFF_BLOCK) return -1;
    wk = (Work *)malloc(sizeof(Work));
    if (!wk) return -1;
    memcpy(wk->ext, r, (size_t)(EST_GLR_HISTORY - 1 + m) * sizeof(double));
    for (i = EST_GLR_HISTORY - 1 + m; i < OFF_EXT; ++i) wk->ext[i] = 0.0;
    if (!screen_prepare(wk, m)) {
        free(wk);
        return -1;
    }
    screen_setup(s, wk);
    screen_bounds(s, wk, m, cut);
    memcpy(bound, wk->top, (size_t)m * sizeof(double));
    free(wk);
    return 0;
}

/* The acknowledge input of the next sample: ack's, or with auto_ack (an operator acknowledging each
 * alarm, CollisionEstimator.run's auto_acknowledge) the first sample after an alarm's exceedance ends */
static int32_t next_ack(const ModelState *s, const uint8_t *ack, int i, int auto_ack)
{
    if (ack) return ack[i] != 0;
    return auto_ack && s->latched && !(s->run_up > 0 || s->run_lo > 0);
}

/* sample() per sample for m <= OFF_BLOCK samples, outputs into the arrays given (NULL: not wanted), and
 * f_col, vel and the statistic into wk */
static void serial_block(ModelState *s, ModelVars *v, Work *wk, const double *cur, const double *pos,
                         const uint8_t *ack, const uint8_t *cut, int m, int auto_ack, double *f_dist, double *f_col,
                         double *vel, double *stat, uint8_t *collision, uint8_t *exceeding, uint8_t *detected)
{
    int i;
    if (s->glr) wk->exact += m;
    for (i = 0; i < m; ++i) {
        const int64_t count = s->detection_count;
        v->acknowledge = next_ack(s, ack, i, auto_ack);
        v->cutting = cut ? cut[i] != 0 : 0;
        sample(s, v, cur[i], pos[i]);
        wk->f_col[i] = v->force_collision;
        wk->vel[i] = v->velocity;
        wk->stat[i] = v->glr_statistic;
        if (f_dist) f_dist[i] = v->force_disturbance;
        if (f_col) f_col[i] = v->force_collision;
        if (vel) vel[i] = v->velocity;
        if (stat) stat[i] = v->glr_statistic;
        if (collision) collision[i] = (uint8_t)(v->collision != 0);
        if (exceeding) exceeding[i] = (uint8_t)(v->exceeding != 0);
        if (detected) detected[i] = (uint8_t)(s->detection_count != count);
    }
}

/* run_block's steps 2 and 3 for detector 1: the block's residuals from wk->x (its whitening input, after its
 * 16 predecessors), the ring updated as m glr_push() calls leave it, the statistic into wk->stat */
static void bank_block(ModelState *s, Work *wk, int m, double screen)
{
    int i, j;
    /* 2. whitening, x's history oldest first (filled with the first x at the first sample) */
    for (j = 0; j < EST_WHITEN_ORDER; ++j)
        wk->x[EST_WHITEN_ORDER - 1 - j] = wk->front[0].n == 0 ? wk->x[EST_WHITEN_ORDER] : s->hx[j];
    {
        double *ext = wk->ext + EST_GLR_HISTORY - 1;
        /* acc = sum_j a_j x[k-1-j] in j's order, for all samples side by side */
        whiten_sums(s, wk, ext, m);
        if (!s->adapt) {
            /* r = (x - acc) / sigma, 0 where muted */
            const double sigma = s->glr_sigma;
            i = 0;
#ifdef OFF_VECTORS
            for (; i + 4 <= m; i += 4) {
                Lanes x4, acc4;
                memcpy(&x4, wk->x + EST_WHITEN_ORDER + i, sizeof x4);
                memcpy(&acc4, ext + i, sizeof acc4);
                acc4 = (x4 - acc4) / sigma;
                memcpy(ext + i, &acc4, sizeof acc4);
            }
#endif
            for (; i < m; ++i) ext[i] = (wk->x[EST_WHITEN_ORDER + i] - ext[i]) / sigma;
            for (i = 0; wk->muted && i < m; ++i) {
                if (wk->front[i].mute) ext[i] = 0.0;
            }
        } else {
            /* glr_whiten with the adaptation: r = u / sqrt(var), 0 where muted; var += w (u^2 - var) where learning */
            for (i = 0; i < m; ++i) {
                const double u = wk->x[EST_WHITEN_ORDER + i] - ext[i];
                ext[i] = wk->front[i].mute ? 0.0 : u / sqrt(s->adapt_var);
                if (wk->front[i].learn) s->adapt_var = s->adapt_var + s->adapt_weight * (u * u - s->adapt_var);
            }
        }
        for (i = m; i < OFF_EXT - (EST_GLR_HISTORY - 1); ++i) ext[i] = 0.0;
    }
    for (j = 0; j < EST_WHITEN_ORDER; ++j) s->hx[j] = wk->x[EST_WHITEN_ORDER + m - 1 - j];
    /* the 127 residuals before the block, oldest first (the ring's newest is rbuf[rpos + 128]) */
    memcpy(wk->ext, s->rbuf + s->rpos + 2, (EST_GLR_HISTORY - 1) * sizeof(double));
    /* 3. the bank's sums, then glr_statistic()'s selection: largest |sum / norm|, first on ties (or, for
     * counts at levels >= screen only, the exact statistic only where it may reach them; with the
     * adaptation every sample's: the filters' variances learn from the sums) */
    if (s->adapt) {
        bank_sums(s, wk, m);
        select_adapt(s, wk, m);
        wk->exact += m;
    } else if (!(screen > OFF_SCREEN_MARGIN && screen_statistic(s, wk, m, screen))) {
        bank_sums(s, wk, m);
        select_statistic(s->filter_norm, wk, 0, m);
        wk->exact += m;
    }
    /* the ring as m glr_push() calls leave it: the last (up to 128) residuals in their slots */
    {
        const int first = m > EST_GLR_HISTORY ? m - EST_GLR_HISTORY : 0;
        int slot = (int)((s->rpos + 1 + first) % EST_GLR_HISTORY);
        for (i = first; i < m; ++i) {
            s->rbuf[slot] = s->rbuf[slot + EST_GLR_HISTORY] = wk->ext[EST_GLR_HISTORY - 1 + i];
            slot = slot + 1 == EST_GLR_HISTORY ? 0 : slot + 1;
        }
        s->rpos = (int32_t)((s->rpos + m) % EST_GLR_HISTORY);
    }
}

/* 1 where no sample of the block tests beyond a threshold it may cross: those that test the statistic have the
 * estimator's thresholds (sample_front sets others only while cutting, when the bank is muted), so the block's
 * largest and smallest statistic decide for them all; step 1 found the others' */
static int quiet_block(const ModelState *s, const Work *wk, int m)
{
    double top[4] = {-INFINITY, -INFINITY, -INFINITY, -INFINITY}, bottom[4] = {INFINITY, INFINITY, INFINITY, INFINITY};
    int i, k;
    if (wk->beyond) return 0;
    if (!wk->banked) return 1;
    for (i = 0; i + 4 <= m; i += 4) {
        for (k = 0; k < 4; ++k) {
            const double t = wk->stat[i + k];
            top[k] = t > top[k] ? t : top[k];
            bottom[k] = t < bottom[k] ? t : bottom[k];
        }
    }
    for (; i < m; ++i) {
        top[0] = wk->stat[i] > top[0] ? wk->stat[i] : top[0];
        bottom[0] = wk->stat[i] < bottom[0] ? wk->stat[i] : bottom[0];
    }
    for (k = 1; k < 4; ++k) {
        top[0] = top[k] > top[0] ? top[k] : top[0];
        bottom[0] = bottom[k] < bottom[0] ? bottom[k] : bottom[0];
    }
    return !(top[0] > s->threshold) && !(bottom[0] < s->threshold_lower);
}

/* sample() for m <= OFF_BLOCK samples by block: the fronts, detector 1's bank (see the top), the decisions;
 * outputs per sample into the arrays given (NULL: not wanted), and f_col, vel and the statistic into wk.
 *
 * With the adaptation, a sample's model depends on the samples before it only through the state its front
 * part leaves (sample_front: the learnt terms, and whether the estimate was quiet) and through the latched
 * alarm, which sample_decide sets.  So the block runs as one as long as no alarm latches: it starts from an
 * unlatched state with no acknowledge in it, and if a detection latches the alarm before the block's last
 * sample the state goes back to the block's start and the block runs sample by sample (serial_block).  The
 * same bits either way; detections are rare where speed matters (hours of idle feeding). */
static void run_block(ModelState *s, ModelVars *v, Work *wk, const double *cur, const double *pos,
                      const uint8_t *ack, const uint8_t *cut, int m, double screen, int auto_ack, double *f_dist,
                      double *f_col, double *vel, double *stat, uint8_t *collision, uint8_t *exceeding,
                      uint8_t *detected)
{
    int i, speculate = 0;
    if (s->adapt) {
        int acks = 0;
        for (i = 0; ack && i < m; ++i) acks += ack[i] != 0;
        if (s->latched || acks) {
            serial_block(s, v, wk, cur, pos, ack, cut, m, auto_ack, f_dist, f_col, vel, stat, collision, exceeding,
                         detected);
            return;
        }
        wk->snap = *s;
        speculate = 1;
    }
    /* 1. the DOB and the cutting state, sample by sample; x = value - mean (glr_whiten) */
    {
        DobStates d = dob_states(s);
        int muted = 0, beyond = 0, banked = 0;
        for (i = 0; i < m; ++i) {
            SampleFront *o = &wk->front[i];
            sample_front(s, &d, cut ? cut[i] != 0 : 0, cur[i], pos[i], o);
            muted |= o->mute;
            banked |= o->bank;
            /* (no branch on the comparisons: they are all false in the common case, and many) */
            beyond |= (o->bank == 0) & ((o->up_ok & (o->test > o->thr)) | (o->lo_ok & (o->test < o->thr_lo)));
            wk->x[EST_WHITEN_ORDER + i] = o->bank_in - s->glr_mean;
            wk->f_col[i] = o->f_col;
            wk->vel[i] = o->vel;
        }
        dob_store(s, &d);
        wk->muted = muted;
        wk->beyond = beyond;
        wk->banked = banked;
    }
    /* 2. and 3. detector 1's whitening and bank (detector 0: the statistic stays as it is) */
    if (s->glr) {
        bank_block(s, wk, m, screen);
    } else {
        for (i = 0; i < m; ++i) wk->stat[i] = s->statistic;
    }
    /* 4. the decisions and the outputs wanted, sample by sample; v's as m sample() calls leave it, at the end */
    if (!ack && !(auto_ack && s->latched) && quiet_block(s, wk, m)) {
        /* hours of idle feeding: no acknowledge and no sample beyond a threshold, so each sample's decision clears
         * the run counters (sample_decide's settle, pause or below-threshold case) and nothing is detected */
        s->run_up = s->run_lo = 0;
        v->acknowledge = 0;
        if (detected) memset(detected, 0, (size_t)m);
        for (i = 0; (f_dist || f_col || vel || stat || collision || exceeding) && i < m; ++i) {
            if (f_dist) f_dist[i] = wk->front[i].f_l;
            if (f_col) f_col[i] = wk->f_col[i];
            if (vel) vel[i] = wk->vel[i];
            if (stat) stat[i] = wk->stat[i];
            if (collision) collision[i] = (uint8_t)(s->latched != 0);
            if (exceeding) exceeding[i] = 0;
        }
    } else {
        for (i = 0; i < m; ++i) {
            SampleFront *o = &wk->front[i];
            const int64_t count = s->detection_count;
            const int32_t acknowledge = next_ack(s, ack, i, auto_ack);
            if (o->bank) o->test = wk->stat[i];
            sample_decide(s, acknowledge, o);
            if (speculate && s->latched && i < m - 1) {
                /* an alarm latched inside the block: the samples after it learn nothing; again, one by one */
                *s = wk->snap;
                serial_block(s, v, wk, cur, pos, ack, cut, m, auto_ack, f_dist, f_col, vel, stat, collision,
                             exceeding, detected);
                return;
            }
            if (i == m - 1) v->acknowledge = acknowledge;
            if (f_dist) f_dist[i] = o->f_l;
            if (f_col) f_col[i] = o->f_col;
            if (vel) vel[i] = o->vel;
            if (stat) stat[i] = wk->stat[i];
            if (collision) collision[i] = (uint8_t)(s->latched != 0);
            if (exceeding) exceeding[i] = (uint8_t)(s->run_up > 0 || s->run_lo > 0);
            if (detected) detected[i] = (uint8_t)(s->detection_count != count);
        }
    }
    s->statistic = wk->stat[m - 1];
    v->cutting = cut ? cut[m - 1] != 0 : 0;
    sample_outputs(s, v, &wk->front[m - 1]);
}

/* n samples: inputs per sample (ack and cut may be NULL: never), outputs per sample, detected[k] = 1
 * where sample k is a detection; returns the detections in these samples, or -1 where the work arrays
 * could not be allocated (nothing processed). */
EST_EXPORT int64_t est_run(ModelState *s, ModelVars *v, const double *cur, const double *pos, const uint8_t *ack,
                           const uint8_t *cut, int64_t n, int auto_ack, double *f_dist, double *f_col, double *vel,
                           double *stat, uint8_t *collision, uint8_t *exceeding, uint8_t *detected)
{
    const int64_t before = s->detection_count;
    int64_t k;
    Work *wk = (Work *)malloc(sizeof(Work));
    if (!wk) return -1;
    wk->exact = 0;
    for (k = 0; k < n; k += OFF_BLOCK) {
        const int m = (int)(n - k < OFF_BLOCK ? n - k : OFF_BLOCK);
        run_block(s, v, wk, cur + k, pos + k, ack ? ack + k : NULL, cut ? cut + k : NULL, m, 0.0, auto_ack,
                  f_dist + k, f_col + k, vel + k, stat + k, collision + k, exceeding + k, detected + k);
    }
    free(wk);
    return s->detection_count - before;
}

/* ------------------------------------------------------------------------------------------------ */
/* The idle generator and the counters (where numpy's random library is linked: OFF_NUMPY_RANDOM)    */

#ifdef OFF_NUMPY_RANDOM
/* numpy's C API (numpy/random/bitgen.h, libnpyrandom): the caller's Generator's bit generator */
typedef struct bitgen {
    void *state;
    uint64_t (*next_uint64)(void *st);
    uint32_t (*next_uint32)(void *st);
    double (*next_double)(void *st);
    uint64_t (*next_raw)(void *st);
} bitgen_t;
double random_standard_normal(bitgen_t *bitgen_state);

/* numpy's standard normal deviate with its common case inline.  random_standard_normal draws one 64-bit word r
 * and, 99 % of the time, returns +-(rabs wi[idx]) at once: idx = r & 0xff, the sign bit r >> 8 & 1, the 52 bits
 * rabs = r >> 9, when rabs < ki[idx].  The tables are numpy's own, read off random_standard_normal itself by
 * words scripted for it (zig_tables); every other word goes to random_standard_normal, which is given the same
 * word first (Replay), so each deviate is numpy's, bit for bit.  zig_tables checks the inline case against
 * random_standard_normal on scripted words before it is used at all (ok = 0: every deviate from numpy). */
typedef struct {
    uint64_t ki[256];
    double wi[256];
    int ok;
} ZigTables;

/* A bit generator that gives `word` first, then the caller's (real), or scripted values where real is NULL
 * (zig_tables: each further draw counted in `extra`; 0 and 0.5 end numpy's loops at once) */
typedef struct {
    bitgen_t gen;
    bitgen_t *real;
    uint64_t word;
    int pending, extra;
} Replay;

static uint64_t replay_uint64(void *st)
{
    Replay *rp = (Replay *)st;
    if (rp->pending) {
        rp->pending = 0;
        return rp->word;
    }
    if (rp->real) return rp->real->next_uint64(rp->real->state);
    rp->extra += 1;
    return 0;
}

static uint32_t replay_uint32(void *st)
{
    Replay *rp = (Replay *)st;
    if (rp->real) return rp->real->next_uint32(rp->real->state);
    rp->extra += 1;
    return 0;
}

static double replay_double(void *st)
{
    Replay *rp = (Replay *)st;
    if (rp->real) return rp->real->next_double(rp->real->state);
    rp->extra += 1;
    return 0.5;
}

static void replay_init(Replay *rp, bitgen_t *real)
{
    rp->gen.state = rp;
    rp->gen.next_uint64 = replay_uint64;
    rp->gen.next_uint32 = replay_uint32;
    rp->gen.next_double = replay_double;
    rp->gen.next_raw = replay_uint64;
    rp->real = real;
    rp->pending = rp->extra = 0;
    rp->word = 0;
}

/* numpy's deviate for the word r alone (*fast: 1 where it needed no other draw) */
static double zig_numpy(Replay *probe, uint64_t r, int *fast)
{
    double x;
    probe->word = r;
    probe->pending = 1;
    probe->extra = 0;
    x = random_standard_normal(&probe->gen);
    *fast = !probe->pending && probe->extra == 0;
    return x;
}

#define ZIG_MANTISSA 0x000fffffffffffffULL

/* the inline case: 1 and *x where the word r needs nothing more */
DOB_INLINE int zig_inline(const ZigTables *z, uint64_t r, double *x)
{
    const int idx = (int)(r & 0xff);
    const uint64_t rabs = (r >> 9) & ZIG_MANTISSA;
    double v;
    uint64_t bits;
    if (!(rabs < z->ki[idx])) return 0;
    /* rabs < 2^52: exact as a signed integer too; -v is v with its sign bit flipped (no branch on a random bit) */
    v = (double)(int64_t)rabs * z->wi[idx];
    memcpy(&bits, &v, sizeof bits);
    bits ^= ((r >> 8) & 1) << 63;
    memcpy(x, &bits, sizeof bits);
    return 1;
}

/* The tables read off numpy's function (ki: the least rabs it does not return at once, by bisection; 0 where it
 * never does; wi: the deviate of rabs = 1), then checked on 4096 pseudo-random words and the words beside each ki */
static void zig_tables(ZigTables *z)
{
    Replay probe;
    uint64_t seed = 0x9E3779B97F4A7C15ULL;
    int idx, i, fast;
    replay_init(&probe, NULL);
    z->ok = 0;
    for (idx = 0; idx < 256; ++idx) {
        /* fast at lo, not at hi (hi past the last rabs counts as not) */
        uint64_t lo = 0, hi = ZIG_MANTISSA + 1;
        zig_numpy(&probe, (uint64_t)idx, &fast);
        if (!fast) hi = 0;
        while (hi - lo > 1) {
            const uint64_t mid = lo + (hi - lo) / 2;
            zig_numpy(&probe, (mid << 9) | (uint64_t)idx, &fast);
            if (fast) lo = mid;
            else hi = mid;
        }
        z->ki[idx] = hi;
        /* (with ki <= 1 only rabs = 0 is inline, whose deviate is +-0 for any finite wi) */
        z->wi[idx] = hi > 1 ? zig_numpy(&probe, (1ULL << 9) | (uint64_t)idx, &fast) : 0.0;
    }
    for (i = 0; i < 4096 + 4 * 256; ++i) {
        uint64_t r;
        double mine = 0.0, theirs;
        int inline_case;
        if (i < 4096) {
            /* splitmix64 */
            uint64_t t = (seed += 0x9E3779B97F4A7C15ULL);
            t = (t ^ (t >> 30)) * 0xBF58476D1CE4E5B9ULL;
            t = (t ^ (t >> 27)) * 0x94D049BB133111EBULL;
            r = t ^ (t >> 31);
        } else {
            /* rabs = ki - 1 and ki, each sign */
            const int k = i - 4096, at = k / 4;
            const uint64_t rabs = (z->ki[at] - 1 + (uint64_t)(k & 1)) & ZIG_MANTISSA;
            r = (rabs << 9) | ((uint64_t)((k >> 1) & 1) << 8) | (uint64_t)at;
        }
        inline_case = zig_inline(z, r, &mine);
        theirs = zig_numpy(&probe, r, &fast);
        if (inline_case != fast || (fast && memcmp(&mine, &theirs, sizeof mine) != 0)) return;
    }
    z->ok = 1;
}

/* The next deviate of the caller's generator: numpy's random_standard_normal, its common case inline */
DOB_INLINE double zig_normal(const ZigTables *z, Replay *rp, bitgen_t *bitgen)
{
    uint64_t r;
    double x;
    if (!z->ok) return random_standard_normal(bitgen);
    r = bitgen->next_uint64(bitgen->state);
    if (zig_inline(z, r, &x)) return x;
    rp->real = bitgen;
    rp->word = r;
    rp->pending = 1;
    return random_standard_normal(&rp->gen);
}

#define IDLE_MAX_SECTIONS 8
/* fastpath.RIPPLE_BLOCK */
#define IDLE_RIPPLE_BLOCK 256

/* FastIdle's state: the closed loop's two outputs as second-order sections, the random force, the cruise */
typedef struct {
    int32_t n_sections[2];
    double sos[2][IDLE_MAX_SECTIONS][6];
    double zi[2][IDLE_MAX_SECTIONS][2];
    double noise_a, noise_b, noise_state;
    double i_ss, start_position, v_ref, h, ripple_amplitude, ripple_period, direction, counts_per_meter;
    /* FastIdle.ripple_table: sin and cos of the phase steps phi_j */
    double ripple_sin[IDLE_RIPPLE_BLOCK], ripple_cos[IDLE_RIPPLE_BLOCK];
    int64_t k;
} IdleGen;

static int sections_ok(const IdleGen *g)
{
    return g->n_sections[0] >= 1 && g->n_sections[0] <= IDLE_MAX_SECTIONS && g->n_sections[1] >= 1
           && g->n_sections[1] <= IDLE_MAX_SECTIONS;
}

/* One second-order section of scipy's sosfilt: y = b0 x + z0;  z0 = b1 x - a1 y + z1;  z1 = b2 x - a2 y */
DOB_INLINE double sos_section(const double *c, double *z, double x)
{
    const double y = c[0] * x + z[0];
    z[0] = c[1] * x - c[4] * y + z[1];
    z[1] = c[2] * x - c[5] * y;
    return y;
}

#ifdef OFF_VECTORS
/* sos_section on both outputs at once, output 0 in lane 0 and output 1 in lane 1 (each lane's operations are
 * the scalar's, in its order) */
typedef double Pair __attribute__((vector_size(2 * sizeof(double))));

DOB_INLINE Pair sos_pair(const Pair *c, Pair *z0, Pair *z1, Pair x)
{
    const Pair y = c[0] * x + *z0;
    *z0 = c[1] * x - c[4] * y + *z1;
    *z1 = c[2] * x - c[5] * y;
    return y;
}
#endif

/* The closed loop's input at sample k, -(noise + ripple), first: the block's first sample.  The random force's
 * filter state in *z and *noise, the ripple's angle at the start of its block of 256 in *sin_b, *cos_b */
DOB_INLINE double idle_drive(const IdleGen *g, double white, int64_t k, int first, double *z, double *noise,
                             double *sin_b, double *cos_b)
{
    /* white = N(0,1) noise_b;  lfilter([1], [1, -a]): y = z + 1 x;  z = x 0 - y (-a) */
    const double w = white * g->noise_b;
    const int jr = (int)(k % IDLE_RIPPLE_BLOCK);
    *noise = *z + 1.0 * w;
    *z = w * 0.0 - *noise * (-g->noise_a);
    /* FastIdle.ripple: A (sin(theta_b) cos(phi_j) + cos(theta_b) sin(phi_j)) dir, theta_b at the block's start */
    if (jr == 0 || first) {
        const double theta = 2.0 * EST_PI * (g->start_position + g->v_ref * ((double)(k - jr) * g->h))
                             / g->ripple_period;
        *sin_b = sin(theta);
        *cos_b = cos(theta);
    }
    return -(*noise + g->ripple_amplitude * (*sin_b * g->ripple_cos[jr] + *cos_b * g->ripple_sin[jr]) * g->direction);
}

/* FastIdle.chunk for m <= OFF_BLOCK samples: current reference [A] and encoder position [m].  Three passes,
 * each sample's arithmetic as before: the block's normal deviates first (the same calls in the same order,
 * so the recursions' states stay in registers: a call would spill them every sample), then the recursions,
 * then the encoder, which depends on no state (side by side in vector lanes). */
DOB_INLINE void idle_block_body(IdleGen *g, bitgen_t *bitgen, const ZigTables *zig, int m, double *cur,
                                 double *pos)
{
    double z = g->noise_a * g->noise_state, noise = g->noise_state, sin_b = 0.0, cos_b = 1.0;
    /* the sections' states and coefficients here, not behind g (the compiler keeps them close) */
    double zl[2][IDLE_MAX_SECTIONS][2], c[2][IDLE_MAX_SECTIONS][6];
    /* the deviates, then the position before the encoder */
    double white[OFF_BLOCK], p_true[OFF_BLOCK];
    const int n0 = g->n_sections[0], n1 = g->n_sections[1], three = n0 == 3 && n1 == 3;
    const double i_ss = g->i_ss, cpm = g->counts_per_meter;
    int i, sec;
    Replay replay;
    replay_init(&replay, bitgen);
    for (i = 0; i < m; ++i) white[i] = zig_normal(zig, &replay, bitgen);
    memcpy(zl, g->zi, sizeof zl);
    memcpy(c, g->sos, sizeof c);
    i = 0;
#ifdef OFF_VECTORS
    if (three) {
        /* the loop below with the two outputs' sections side by side (the states in registers) */
        Pair cp[3][6], za0, zb0, za1, zb1, za2, zb2;
        int j;
        for (sec = 0; sec < 3; ++sec) {
            for (j = 0; j < 6; ++j) cp[sec][j] = (Pair){c[0][sec][j], c[1][sec][j]};
        }
        za0 = (Pair){zl[0][0][0], zl[1][0][0]};
        zb0 = (Pair){zl[0][0][1], zl[1][0][1]};
        za1 = (Pair){zl[0][1][0], zl[1][1][0]};
        zb1 = (Pair){zl[0][1][1], zl[1][1][1]};
        za2 = (Pair){zl[0][2][0], zl[1][2][0]};
        zb2 = (Pair){zl[0][2][1], zl[1][2][1]};
        for (; i < m; ++i) {
            const double u = idle_drive(g, white[i], g->k + i, i == 0, &z, &noise, &sin_b, &cos_b);
            Pair x = {1.0 * u, 1.0 * u};
            x = sos_pair(cp[0], &za0, &zb0, x);
            x = sos_pair(cp[1], &za1, &zb1, x);
            x = sos_pair(cp[2], &za2, &zb2, x);
            cur[i] = i_ss + x[0];
            p_true[i] = x[1];
        }
        zl[0][0][0] = za0[0];
        zl[1][0][0] = za0[1];
        zl[0][0][1] = zb0[0];
        zl[1][0][1] = zb0[1];
        zl[0][1][0] = za1[0];
        zl[1][1][0] = za1[1];
        zl[0][1][1] = zb1[0];
        zl[1][1][1] = zb1[1];
        zl[0][2][0] = za2[0];
        zl[1][2][0] = za2[1];
        zl[0][2][1] = zb2[0];
        zl[1][2][1] = zb2[1];
    }
#endif
    for (; i < m; ++i) {
        const double u = idle_drive(g, white[i], g->k + i, i == 0, &z, &noise, &sin_b, &cos_b);
        double x0, x1;
        /* scipy's sosfilt, both outputs from u (x_cur = 1 u) */
        x0 = 1.0 * u;
        x1 = 1.0 * u;
        if (three) {
            /* the closed loop's order 5 gives three sections each: written out, the states stay in registers */
            x0 = sos_section(c[0][0], zl[0][0], x0);
            x1 = sos_section(c[1][0], zl[1][0], x1);
            x0 = sos_section(c[0][1], zl[0][1], x0);
            x1 = sos_section(c[1][1], zl[1][1], x1);
            x0 = sos_section(c[0][2], zl[0][2], x0);
            x1 = sos_section(c[1][2], zl[1][2], x1);
        } else {
            for (sec = 0; sec < n0; ++sec) x0 = sos_section(c[0][sec], zl[0][sec], x0);
            for (sec = 0; sec < n1; ++sec) x1 = sos_section(c[1][sec], zl[1][sec], x1);
        }
        /* the current: i_ss + di;  the position error, for the encoder below */
        cur[i] = i_ss + x0;
        p_true[i] = x1;
    }
    /* p_ref = start + v (k h);  the encoder: floor((p_ref + e) cpm) / cpm */
    for (i = 0; i < m; ++i) p_true[i] = (g->start_position + g->v_ref * ((double)(g->k + i) * g->h) + p_true[i]) * cpm;
    i = 0;
#ifdef OFF_VECTORS
    {
        /* four at a time: floor by the round-to-nearest of adding and taking off 1.5 2^52, exact for |x| < 2^51,
         * less one where that rounded up (a vector with a larger |x|, an infinity or a NaN takes the loop below) */
        typedef int64_t Mask __attribute__((vector_size(4 * sizeof(int64_t))));
        const Mask magnitude = {INT64_MAX, INT64_MAX, INT64_MAX, INT64_MAX};
        const double shift = 6755399441055744.0, small = 2251799813685248.0;
        for (; i + 4 <= m; i += 4) {
            Lanes x, t;
            Mask up, big;
            memcpy(&x, &p_true[i], sizeof x);
            big = ~((Lanes)((Mask)x & magnitude) < small);
            if (big[0] | big[1] | big[2] | big[3]) break;
            t = (x + shift) - shift;
            up = t > x;
            t = t - (Lanes)((Mask)(Lanes){1.0, 1.0, 1.0, 1.0} & up);
            /* floor(-0) is -0: a zero takes x's sign */
            t = (Lanes)((Mask)t | ((Mask)x & ~magnitude & (t == 0.0)));
            t = t / cpm;
            memcpy(&pos[i], &t, sizeof t);
        }
    }
#endif
    for (; i < m; ++i) pos[i] = floor(p_true[i]) / cpm;
    memcpy(g->zi, zl, sizeof zl);
    g->noise_state = noise;
    g->k += m;
}

static void idle_block_generic(IdleGen *g, bitgen_t *bitgen, const ZigTables *zig, int m, double *cur,
                               double *pos)
{
    idle_block_body(g, bitgen, zig, m, cur, pos);
}

#ifdef OFF_HAVE_AVX2
/* (AVX2 machines have SSE4.1's floor instruction: exact either way) */
__attribute__((target("avx2"))) static void idle_block_avx2(IdleGen *g, bitgen_t *bitgen, const ZigTables *zig,
                                                             int m, double *cur, double *pos)
{
    idle_block_body(g, bitgen, zig, m, cur, pos);
}
#endif

static void idle_block(IdleGen *g, bitgen_t *bitgen, const ZigTables *zig, int m, double *cur, double *pos)
{
#ifdef OFF_HAVE_AVX2
    if (__builtin_cpu_supports("avx2")) {
        idle_block_avx2(g, bitgen, zig, m, cur, pos);
        return;
    }
#endif
    idle_block_generic(g, bitgen, zig, m, cur, pos);
}

#define IDLE_MAX_LEVELS 32
#define IDLE_MAX_RULES 8

/* dobguard.detection.budget's counters, carried across calls: upcrossings of the directional statistic
 * (UpcrossingCounter) and the paper rule's detections (RuleCounter), after `skip` samples */
typedef struct {
    int32_t n_levels, n_rules;
    double deadband;
    int64_t skip, samples;
    double levels[IDLE_MAX_LEVELS];
    int64_t counts[IDLE_MAX_LEVELS];
    int32_t above[IDLE_MAX_LEVELS];
    double upper[IDLE_MAX_RULES], lower[IDLE_MAX_RULES];
    int64_t consecutive[IDLE_MAX_RULES], run_up[IDLE_MAX_RULES], run_lo[IDLE_MAX_RULES];
    int64_t rule_counts[IDLE_MAX_RULES];
    /* the estimator's own detections over the counted samples */
    int64_t detections;
    /* 1: detector 1's bank exactly only where the statistic may reach a level counted (the same counts) */
    int32_t screen;
    /* 1: each alarm acknowledged at the first sample after its exceedance ends (run_block's auto_ack) */
    int32_t acknowledge;
    /* the samples detector 1's bank computed exactly (all of them without the screen) */
    int64_t exact;
} IdleCounters;

/* budget.directional: T moving in +, -T moving in -, |T| near rest */
DOB_INLINE double directional(const IdleCounters *c, const Work *wk, int i)
{
    return wk->vel[i] > c->deadband ? wk->stat[i] : (wk->vel[i] < -c->deadband ? -wk->stat[i] : fabs(wk->stat[i]));
}

static void count_block(IdleCounters *c, const Work *wk, const uint8_t *detected, int m)
{
    int i, i0 = 0, l, above = 0, quiet;
    double lowest = INFINITY, a_max = -INFINITY, f_max = -INFINITY, f_min = INFINITY;
    int64_t detections = 0;
    for (; i0 < m && c->skip > 0; ++i0) --c->skip;
    if (i0 == m) return;
    for (l = 0; l < c->n_levels; ++l) {
        above += c->above[l];
        if (c->levels[l] < lowest) lowest = c->levels[l];
    }
    /* the common case first: nothing above a level and no run of the rules starts, so nothing changes but the rules'
     * runs, which end (an F_col within every rule's thresholds) */
    for (i = i0; i < m; ++i) {
        const double a = directional(c, wk, i), f = wk->f_col[i];
        a_max = a > a_max ? a : a_max;
        f_max = f > f_max ? f : f_max;
        f_min = f < f_min ? f : f_min;
        detections += detected[i];
    }
    quiet = !above && !(a_max > lowest);
    for (l = 0; quiet && l < c->n_rules; ++l) {
        quiet = !(f_max > c->upper[l]) && !(f_min < c->lower[l]) && c->consecutive[l] >= 1;
    }
    if (quiet) {
        for (l = 0; l < c->n_rules; ++l) c->run_up[l] = c->run_lo[l] = 0;
        c->detections += detections;
        c->samples += m - i0;
        return;
    }
    for (i = i0; i < m; ++i) {
        const double a = directional(c, wk, i);
        /* (below every level with none above: nothing changes, the common case) */
        if (above || a > lowest) {
            above = 0;
            for (l = 0; l < c->n_levels; ++l) {
                const int32_t beyond = a > c->levels[l];
                if (beyond && !c->above[l]) c->counts[l] += 1;
                c->above[l] = beyond;
                above += beyond;
            }
        }
        for (l = 0; l < c->n_rules; ++l) {
            const double f = wk->f_col[i];
            c->run_up[l] = f > c->upper[l] ? c->run_up[l] + 1 : 0;
            c->run_lo[l] = f < c->lower[l] ? c->run_lo[l] + 1 : 0;
            if (c->run_up[l] == c->consecutive[l] || c->run_lo[l] == c->consecutive[l]) c->rule_counts[l] += 1;
        }
        c->detections += detected[i];
        c->samples += 1;
    }
}

/* n idle samples generated, estimated and counted, in blocks (no array grows with n): 0, or -1 where the
 * work arrays could not be allocated, -2 for counters beyond their sizes (nothing processed). */
EST_EXPORT int idle_count(IdleGen *g, bitgen_t *bitgen, ModelState *s, ModelVars *v, int64_t n, IdleCounters *c)
{
    uint8_t detected[OFF_BLOCK];
    ZigTables zig;
    int64_t k;
    int l;
    double screen;
    Work *wk;
    if (c->n_levels < 0 || c->n_levels > IDLE_MAX_LEVELS || c->n_rules < 0 || c->n_rules > IDLE_MAX_RULES
        || !sections_ok(g))
        return -2;
    /* detector 1's statistic matters only at the levels counted and the estimator's threshold */
    screen = s->threshold;
    for (l = 0; l < c->n_levels; ++l) {
        if (c->levels[l] < screen) screen = c->levels[l];
    }
    wk = (Work *)malloc(sizeof(Work));
    if (!wk) return -1;
    wk->exact = 0;
    if (s->glr) screen_setup(s, wk);
    zig_tables(&zig);
    for (k = 0; k < n; k += OFF_BLOCK) {
        const int m = (int)(n - k < OFF_BLOCK ? n - k : OFF_BLOCK);
        idle_block(g, bitgen, &zig, m, wk->cur, wk->pos);
        run_block(s, v, wk, wk->cur, wk->pos, NULL, NULL, m, c->screen ? screen : 0.0, c->acknowledge, NULL, NULL,
                  NULL, NULL, NULL, NULL, detected);
        count_block(c, wk, detected, m);
    }
    c->exact += s->glr ? wk->exact : 0;
    free(wk);
    return 0;
}

/* FastIdle.chunk into arrays (n samples). */
EST_EXPORT int idle_chunk(IdleGen *g, bitgen_t *bitgen, int64_t n, double *cur, double *pos)
{
    ZigTables zig;
    int64_t k;
    if (!sections_ok(g)) return -2;
    zig_tables(&zig);
    for (k = 0; k < n; k += OFF_BLOCK) {
        const int m = (int)(n - k < OFF_BLOCK ? n - k : OFF_BLOCK);
        idle_block(g, bitgen, &zig, m, cur + k, pos + k);
    }
    return 0;
}
#endif /* OFF_NUMPY_RANDOM */
