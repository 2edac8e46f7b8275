/* C twin of core.py (Workspace): state and the model functions of model.h. */
#ifndef MACHINE_WORKSPACE_CORE_H
#define MACHINE_WORKSPACE_CORE_H

/* The prefix of the restore checks' messages (model.h; core.py set_state writes the same). */
#define MODEL_STATE_LABEL "workspace state"

#include "variables.h"

/* The inputs are held over a communication step: the FMI layer runs model_step per sample. */
#define MODEL_HOLDS_INPUTS 1

/* variables.BODIES: workpiece (cut where the spindle turns), fixture, table */
#define WS_BODIES 3

typedef struct {
    /* constants derived at init (Workspace.__init__) */
    double h, k_side, f_side, k_end, f_end, f_torque;
    double boxes[WS_BODIES][6];
    /* the run */
    double start_time, pen_ref, force_peak, cut_floor;
    int64_t n;
    int32_t phase;
    /* the face a touch came in by (-1: none) and its body (0: none) */
    int32_t entry_face, entry_body;
} ModelState;

#endif
