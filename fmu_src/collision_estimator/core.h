/* C twin of core.py (CollisionEstimator): state and the model functions of model.h. */
#ifndef COLLISION_ESTIMATOR_CORE_H
#define COLLISION_ESTIMATOR_CORE_H

#include "variables.h"

typedef struct {
    /* constants derived at init (Coefficients.tustin and the detector settings) */
    double alpha, beta, gamma, thrust_gain, g_mass, force_gravity;
    double damping, coulomb, threshold, threshold_lower, deadband, sample_time;
    int64_t n_required, n_settle;
    double start_time;
    /* run state (core.py _STATE_KEYS) */
    int32_t primed, latched;
    double s1, sv, s2, z_prev;
    int64_t run_up, run_lo, detection_index, detection_count, n;
} ModelState;

#endif
