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

/* variables.MAX_TOOLS: tool 0 (the tool parameters) and the magazine's 1 to 8 */
#define WS_MAX_TOOLS 8
#define WS_TOOLS (WS_MAX_TOOLS + 1)

typedef struct {
    /* constants derived at init (Workspace.__init__): each tool's length, diameter and tool_constants */
    double h;
    double tool_length[WS_TOOLS], tool_diameter[WS_TOOLS], k_side[WS_TOOLS], f_side[WS_TOOLS], k_end[WS_TOOLS],
        f_end[WS_TOOLS], f_torque[WS_TOOLS];
    double boxes[WS_BODIES][6];
    /* the run */
    double start_time, pen_ref, force_peak, cut_floor;
    int64_t n;
    int32_t phase;
    /* the face a touch came in by (-1: none) and its body (0: none) */
    int32_t entry_face, entry_body;
    /* the tool in the spindle, and the tools that broke there (bit k: tool k) */
    int32_t active, broken;
} ModelState;

#endif
