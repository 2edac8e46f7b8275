/* Trivial plant for the benchmarks (see variables.py). */
#ifndef TRIVIAL_PLANT_CORE_H
#define TRIVIAL_PLANT_CORE_H

#include "variables.h"

/* The inputs are held over a communication step: the FMI layer runs model_step per sample. */
#define MODEL_HOLDS_INPUTS 1

typedef struct {
    double sample_time, start_time;
    int64_t n;
} ModelState;

#endif
