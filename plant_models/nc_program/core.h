/* C twin of core.py (NcProgram): state and the model functions of model.h. */
#ifndef NC_PROGRAM_CORE_H
#define NC_PROGRAM_CORE_H

/* The prefix of the restore checks' messages (model.h; core.py set_state writes the same). */
#define MODEL_STATE_LABEL "NC state"

#include "variables.h"

/* The NC has no inputs: the layer's model_do_step runs model_step per sample. */
#define MODEL_HOLDS_INPUTS 1

/* core.MAX_BLOCKS, MAX_PHASES, MAX_LINE: the table lives in the state (a snapshot is a byte copy). */
#define NC_MAX_BLOCKS 1024
#define NC_MAX_PHASES (8 * NC_MAX_BLOCKS)
#define NC_MAX_LINE 500

/* core.MAX_TOOLS: a block's tool is 0 to this */
#define NC_MAX_TOOLS 8

/* core.TableBlock */
typedef struct {
    int32_t kind, line, cutting, tool;
    double p0[3], u[3], center[2], radius, theta0, w, spindle_speed, q;
} NcBlock;

typedef struct {
    /* the table (core.PathTable), read at init */
    double start[3], end[3], end_time;
    int32_t n_blocks, n_phases;
    NcBlock blocks[NC_MAX_BLOCKS];
    double phase_t[NC_MAX_PHASES], phase_s0[NC_MAX_PHASES], phase_v0[NC_MAX_PHASES], phase_a0[NC_MAX_PHASES],
        phase_j[NC_MAX_PHASES];
    int32_t phase_block[NC_MAX_PHASES];
    /* constants and the run (core.NcProgram: h, start_delay; n, start_time) */
    double h, start_delay, start_time;
    /* the samples played (the program time: (played + 1) h - start_delay); the feed hold; the stop given */
    int64_t played;
    int32_t held, stop;
    int64_t n;
} ModelState;

#endif
