/* Trivial plant for the benchmarks (see variables.py). */
#ifndef TRIVIAL_PLANT_CORE_H
#define TRIVIAL_PLANT_CORE_H

#include "variables.h"

typedef struct {
    double sample_time, start_time;
    int64_t n;
} ModelState;

static int model_init(ModelState *s, ModelVars *v, double start_time, const char *resource_dir,
                      char *msg, size_t n);
static void model_step(ModelState *s, ModelVars *v);
static void model_timing(const ModelState *s, double *h, double *t0, int64_t *n);

#endif
