/* C twin of core.py (BallScrewAxis): state and the model functions of model.h. */
#ifndef BALLSCREW_AXIS_CORE_H
#define BALLSCREW_AXIS_CORE_H

/* The prefix of the restore checks' messages (model.h; core.py set_state writes the same). */
#define MODEL_STATE_LABEL "plant state"

#include "variables.h"

/* The inputs are held over a communication step: the FMI layer runs model_step per sample. */
#define MODEL_HOLDS_INPUTS 1

/* core.MAX_TABLE_ROWS: the impact table lives in the state (a snapshot is a byte copy). */
#define MAX_TABLE_ROWS 4096
#define MT_N 624

/* Python's random.Random: MT19937 words, position, and gauss()'s cached second value. */
typedef struct {
    uint32_t mt[MT_N];
    int32_t index, has_gauss_next;
    double gauss_next;
} PyRandom;

/* core._Profile: up to seven jerk segments; t[k] is the start of segment k. */
typedef struct {
    int32_t n_segments;
    double t[8], p[7], v[7], a[7], j[7];
    double end, duration;
} Profile;

typedef struct {
    /* constants derived at init (BallScrewAxis.__init__) */
    double kf, mass_screw, mass_stage, mass_total, h, dt, tool_stiffness, tool_break_force;
    double counts_per_meter, kp_v, ki_v, force_gravity, stop_current, stop_deceleration;
    double noise_a, noise_b, lag, lag_avg, f_tooth, ripple_k;
    int32_t impact_on, cut_on;
    Profile fwd, back;
    int32_t n_table;
    double table_time[MAX_TABLE_ROWS], table_force[MAX_TABLE_ROWS];
    /* run state (core.py _STATE_FLOATS, _STATE_OTHER and the generator) */
    PyRandom rng;
    double start_time;
    int64_t n;
    double z, v, zs, vs, i_act, i_ref, integ, pos_prev, noise, pen_ref, pen_break, offset;
    double stop_t, stop_direction, hold_position, position, position_reference;
    int32_t phase, hits, broken, stop_prev, stopping, contact, stopped;
} ModelState;

#endif
