/* dobguard's FMI layer, shared by every native model and both FMI versions.
 *
 * It knows the FMI state machine, the generated variable table (VAR_INFO),
 * sampled-data stepping, logging and FMU states; it knows nothing of a
 * model's physics (model.h is the contract) nor of an FMI version's types
 * (fmi2_api.c and fmi3_api.c are the thin entry points over it).
 * No globals: everything a run changes is in Instance.cur (a Snapshot).
 */
#ifndef DOBGUARD_FMU_CORE_H
#define DOBGUARD_FMU_CORE_H

#include "fmu_state.h"

#include <stdarg.h>

/* What the layer calls in the model (model.h; core.h defines ModelState). */
static int model_init(ModelState *s, ModelVars *v, double start_time, const char *resource_dir,
                      char *msg, size_t n);
static int model_do_step(ModelState *s, ModelVars *v, double t, double H, int64_t count, char *msg,
                         size_t n_msg);
static void model_timing(const ModelState *s, double *h, double *t0, int64_t *n);
static int model_check_state(const ModelState *s, const ModelVars *v, double start_time, char *msg,
                             size_t n);

/* Statuses, numbered as fmi2Status and fmi3Status. */
typedef enum { ST_OK = 0, ST_WARNING = 1, ST_DISCARD = 2, ST_ERROR = 3, ST_FATAL = 4 } Status;

/* Phases: Instantiated, Initialization, Step (FMI 2 stepComplete / FMI 3 Step Mode), Terminated, Error. */
typedef enum { PH_INSTANTIATED = 0, PH_INITIALIZATION, PH_STEP, PH_TERMINATED, PH_ERROR, PH_COUNT } Phase;
#define PHASES(a) (1u << (a))
#define MASK_ANY 0x1fu

/* Relative tolerance on communication points; the pythonfmu base uses the same numbers. */
#define STEP_RTOL 1e-9
/* A grid sample at or after t + H - REMAINDER*h belongs to the next step. */
#define REMAINDER 1e-6
/* Most samples one communication step may run. */
#define MAX_SAMPLES_PER_STEP 1000000.0
/* A step within STEP_MULTIPLE_TOL*h of a whole multiple of sample_time is one (else: the warning). */
#define STEP_MULTIPLE_TOL 1e-6
/* The FMI 3 independent variable `time`, outside the table's references. */
#define VR_TIME 1000000u
/* Live FMU states one instance may hold (each is sizeof(StateNode)). */
#define MAX_STATES 4096u
#define MESSAGE_LENGTH 1024
#define NAME_LENGTH 256
#define PATH_LENGTH 4096

typedef struct StateNode {
    struct StateNode *next;
    Snapshot snap;
} StateNode;

typedef struct Instance Instance;
/* Forwards text to the host's logger as an argument, never as a format. */
typedef void (*EmitFn)(const Instance *I, Status status, const char *category, const char *text);

struct Instance {
    int fmi_version;
    char name[NAME_LENGTH];
    char resource_dir[PATH_LENGTH];
    int logging_on, log_events;
    EmitFn emit;
    void (*host_logger)(void); /* cast back to its version's type by the emitter */
    void *host_env;
    StateNode *states;
    size_t n_states;
    int warned_step;  /* the warning of a step that is not a multiple of sample_time: once per instance */
    int warned_model; /* the model's own warning about a step (model_do_step): once per instance */
    int initial_stale; /* Initialization Mode: a set since the initial values were last computed */
    Snapshot cur;
};

#endif
