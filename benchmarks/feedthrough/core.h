/* Feedthrough: the estimator's variables, outputs copied from the inputs (benchmark reference). */
#ifndef FEEDTHROUGH_CORE_H
#define FEEDTHROUGH_CORE_H

#include "variables.h"

/* The inputs are held over a communication step: the FMI layer runs model_step per sample. */
#define MODEL_HOLDS_INPUTS 1

typedef struct {
    double sample_time, start_time;
    int64_t n;
} ModelState;

#endif
