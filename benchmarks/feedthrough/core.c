/* Feedthrough model: the least work a sample can do behind the same FMI layer. */
#include "core.h"

static int model_init(ModelState *s, ModelVars *v, double start_time, const char *resource_dir,
                      char *msg, size_t n)
{
    (void)resource_dir, (void)msg, (void)n;
    s->sample_time = v->sample_time;
    s->start_time = start_time;
    s->n = 0;
    return 0;
}

static void model_step(ModelState *s, ModelVars *v)
{
    v->force_disturbance = v->current_ref;
    v->force_collision = v->current_ref;
    v->velocity = v->position;
    v->collision = v->acknowledge;
    v->exceeding = v->acknowledge;
    v->detection_time = v->position;
    v->detection_count = (int32_t)(s->n & 0xffff);
    s->n += 1;
}

static void model_timing(const ModelState *s, double *h, double *t0, int64_t *n)
{
    *h = s->sample_time;
    *t0 = s->start_time;
    *n = s->n;
}

/* A restored state: its sample count within the run (the layer checks the rest). */
static int model_check_state(const ModelState *s, const ModelVars *v, double start_time, char *msg, size_t n)
{
    (void)v, (void)start_time;
    return dob_check_within(msg, n, "n", s->n, 0, DOB_MAX_SAMPLE_INDEX);
}
