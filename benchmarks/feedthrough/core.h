/* Feedthrough: the estimator's variables, outputs copied from the inputs (benchmark reference). */
#ifndef FEEDTHROUGH_CORE_H
#define FEEDTHROUGH_CORE_H

#include "variables.h"

typedef struct {
    double sample_time, start_time;
    int64_t n;
} ModelState;

#endif
