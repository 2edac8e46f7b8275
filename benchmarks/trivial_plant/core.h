/* Trivial plant for the benchmarks (see variables.py). */
#ifndef TRIVIAL_PLANT_CORE_H
#define TRIVIAL_PLANT_CORE_H

#include "variables.h"

typedef struct {
    double sample_time, start_time;
    int64_t n;
} ModelState;

#endif
