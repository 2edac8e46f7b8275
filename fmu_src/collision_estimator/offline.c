/* The estimator's C core over whole arrays, for dobguard's offline paths (long idle runs, budget
 * calibrations, studies): the same core.c as the native FMUs, no FMI layer, called through ctypes
 * (dobguard.fmi.corelib).  Every sample is core.c's, so the results are CollisionEstimator.step()'s
 * bit for bit; the per-sample Python core stays the oracle and the fallback where no compiler is.
 */
#include "core.c"

#if defined(__GNUC__) || defined(__clang__)
#define EST_EXPORT __attribute__((visibility("default")))
#else
#define EST_EXPORT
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

/* n samples: inputs per sample (ack and cut may be NULL: never), outputs per sample, detected[k] = 1
 * where sample k is a detection; returns the detections in these samples.  Exactly the per-sample
 * path of model_do_step. */
EST_EXPORT int64_t est_run(ModelState *s, ModelVars *v, const double *cur, const double *pos, const uint8_t *ack,
                           const uint8_t *cut, int64_t n, double *f_dist, double *f_col, double *vel, double *stat,
                           uint8_t *collision, uint8_t *exceeding, uint8_t *detected)
{
    int64_t k, before = s->detection_count, count;
    for (k = 0; k < n; ++k) {
        v->acknowledge = ack ? ack[k] != 0 : 0;
        v->cutting = cut ? cut[k] != 0 : 0;
        count = s->detection_count;
        sample(s, v, cur[k], pos[k]);
        detected[k] = (uint8_t)(s->detection_count != count);
        f_dist[k] = v->force_disturbance;
        f_col[k] = v->force_collision;
        vel[k] = v->velocity;
        stat[k] = v->glr_statistic;
        collision[k] = (uint8_t)(v->collision != 0);
        exceeding[k] = (uint8_t)(v->exceeding != 0);
    }
    return s->detection_count - before;
}
