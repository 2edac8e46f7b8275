/* Trivial plant: the least work a sample can do behind the same FMI layer. */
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
    double x = (double)s->n * 1e-6;
    v->current_ref = x;
    v->position = x;
    v->position_true = x;
    v->velocity_true = x;
    v->force_collision_true = x;
    v->force_cutting_true = x;
    v->current_actual = x;
    v->position_reference = x;
    v->contact = v->stop;
    v->tool_broken = v->stop;
    v->stopped = v->stop;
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
