/* dobguard's FMI layer: instance, state machine, variable access, grid stepping,
 * logging and FMU states (see fmu_core.h).  Version-independent. */
#include "fmu_core.h"

#include <string.h>

static const char *const PHASE_NAME[PH_COUNT] = {"Instantiated", "Initialization Mode", "Step Mode",
                                                  "Terminated", "Error"};
static const char *const TYPE_NAME[2][4] = {{"Real", "Integer", "Boolean", "String"},
                                            {"Float64", "Int32", "Boolean", "String"}};
#define N_VARS (sizeof(VAR_INFO) / sizeof(VAR_INFO[0]))
#define TYPE_OF(I, t) TYPE_NAME[(I)->fmi_version == 3][t]

/* Calls allowed per phase (fmu_core.h; the table of the design note, section 4). */
#define MASK_SET (PHASES(PH_INSTANTIATED) | PHASES(PH_INITIALIZATION) | PHASES(PH_STEP))
#define MASK_GET2 (PHASES(PH_INITIALIZATION) | PHASES(PH_STEP) | PHASES(PH_TERMINATED) | PHASES(PH_ERROR))
#define MASK_GET3 (MASK_GET2 | PHASES(PH_INSTANTIATED))

/* FNV-1a, 64 bit: the state checksum and the token hash. */
static uint64_t fnv1a(const void *data, size_t n)
{
    const unsigned char *p = (const unsigned char *)data;
    uint64_t h = 0xcbf29ce484222325u;
    size_t i;
    for (i = 0; i < n; ++i) {
        h ^= p[i];
        h *= 0x100000001b3u;
    }
    return h;
}

static uint64_t token_hash(int fmi_version)
{
    const char *token = fmi_version == 2 ? MODEL_TOKEN_FMI2 : MODEL_TOKEN_FMI3;
    return fnv1a(token, strlen(token));
}

/* Double every '#' (the escape character of both standards) and hand the text to
 * the version's emitter, which passes it to the host as an argument. */
static void fc_emit(const Instance *I, Status status, const char *category, const char *raw)
{
    char text[2 * MESSAGE_LENGTH];
    size_t j = 0;
    if (!I->emit || !I->host_logger) return;
    for (; *raw != '\0' && j + 2 < sizeof text; ++raw) {
        text[j++] = *raw;
        if (*raw == '#') text[j++] = '#';
    }
    text[j] = '\0';
    I->emit(I, status, category, text);
}

/* Informational messages: only with logging on and the category enabled. */
static void fc_info(const Instance *I, const char *fmt, ...)
{
    char text[MESSAGE_LENGTH];
    va_list ap;
    if (!(I->logging_on && I->log_events)) return;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    fc_emit(I, ST_OK, "logEvents", text);
}

/* "<function>: <text>", bounded by the buffer. */
static void fc_line(char line[MESSAGE_LENGTH], const char *func, const char *fmt, va_list ap)
{
    int k = snprintf(line, MESSAGE_LENGTH, "%s: ", func);
    if (k < 0 || k >= MESSAGE_LENGTH) k = 0;
    vsnprintf(line + k, MESSAGE_LENGTH - (size_t)k, fmt, ap);
}

/* Log "<function>: <reason>" as an error (always, when the host gave a logger),
 * move to the Error phase, return ST_ERROR. */
static Status fc_fail(Instance *I, const char *func, const char *fmt, ...)
{
    char line[MESSAGE_LENGTH];
    va_list ap;
    va_start(ap, fmt);
    fc_line(line, func, fmt, ap);
    va_end(ap);
    I->cur.phase = PH_ERROR;
    fc_emit(I, ST_ERROR, "logStatusError", line);
    return ST_ERROR;
}

/* Log "<function>: <text>" as a warning (when the host gave a logger) and return ST_WARNING: the call
 * did its work, the phase stays. */
static Status fc_warn(Instance *I, const char *func, const char *fmt, ...)
{
    char line[MESSAGE_LENGTH];
    va_list ap;
    va_start(ap, fmt);
    fc_line(line, func, fmt, ap);
    va_end(ap);
    fc_emit(I, ST_WARNING, "logStatusWarning", line);
    return ST_WARNING;
}

/* 1 if the call is allowed in the current phase, else log, move to Error, 0. */
static int fc_allowed(Instance *I, const char *func, unsigned mask)
{
    if (mask & PHASES(I->cur.phase)) return 1;
    fc_fail(I, func, "not allowed in state %s", PHASE_NAME[I->cur.phase]);
    return 0;
}

static Status fc_unsupported(Instance *I, const char *func)
{
    return fc_fail(I, func, "not supported by this FMU (co-simulation only, no event mode, "
                            "clocks, derivatives or configuration mode)");
}

/* The run state after instantiation or reset: defaults, Instantiated, zeroed
 * padding (so equal states serialize to equal bytes). */
static void fc_reset_snapshot(Instance *I)
{
    memset(&I->cur, 0, sizeof I->cur);
    I->cur.magic = SNAPSHOT_MAGIC;
    I->cur.layout = SNAPSHOT_LAYOUT;
    I->cur.size = (uint32_t)sizeof(Snapshot);
    I->cur.fmi_version = (uint32_t)I->fmi_version;
    I->cur.token_hash = token_hash(I->fmi_version);
    I->cur.phase = PH_INSTANTIATED;
    model_vars_defaults(&I->cur.vars);
}

/* fmuResourceLocation (FMI 2: a file URI) to a path: file:///p, file:/p and
 * file://localhost/p, percent-decoded.  Anything else gives "". */
static DOB_UNUSED void fc_path_from_uri(const char *uri, char *out, size_t n)
{
    const char *p = NULL;
    size_t j = 0;
    out[0] = '\0';
    if (!uri) return;
    if (strncmp(uri, "file://localhost/", 17) == 0) p = uri + 16;
    else if (strncmp(uri, "file:///", 8) == 0) p = uri + 7;
    else if (strncmp(uri, "file:/", 6) == 0) p = uri + 5;
    if (!p) return;
    for (; *p != '\0' && j + 1 < n; ++p) {
        if (p[0] == '%' && p[1] != '\0' && p[2] != '\0') {
            char hex[3] = {p[1], p[2], '\0'};
            char *end;
            long c = strtol(hex, &end, 16);
            if (*end == '\0' && c > 0) {
                out[j++] = (char)c;
                p += 2;
                continue;
            }
        }
        out[j++] = *p;
    }
    out[j] = '\0';
}

/* A new instance, or NULL (logged through a temporary instance) for a wrong token. */
static Instance *fc_instantiate(int fmi_version, const char *func, const char *name, const char *token,
                                const char *resource_dir, int logging_on, EmitFn emit,
                                void (*host_logger)(void), void *host_env)
{
    const char *expected = fmi_version == 2 ? MODEL_TOKEN_FMI2 : MODEL_TOKEN_FMI3;
    Instance *I = (Instance *)calloc(1, sizeof(Instance));
    if (!I) return NULL;
    I->fmi_version = fmi_version;
    snprintf(I->name, sizeof I->name, "%s", name ? name : "");
    snprintf(I->resource_dir, sizeof I->resource_dir, "%s", resource_dir ? resource_dir : "");
    I->logging_on = logging_on != 0;
    I->log_events = 1;
    I->emit = emit;
    I->host_logger = host_logger;
    I->host_env = host_env;
    fc_reset_snapshot(I);
    if (!token || strcmp(token, expected) != 0) {
        fc_fail(I, func, "instantiation token %s is not this FMU's %s (another build of %s?)",
                token ? token : "(null)", expected, MODEL_NAME);
        free(I);
        return NULL;
    }
    fc_info(I, "%s: instantiated %s (native, FMI %d)", func, MODEL_NAME, fmi_version);
    return I;
}

static void fc_free_instance(Instance *I)
{
    StateNode *s = I->states;
    while (s) {
        StateNode *next = s->next;
        free(s);
        s = next;
    }
    free(I);
}

static Status fc_set_debug_logging(Instance *I, const char *func, int on, size_t n, const char *const *categories)
{
    size_t i;
    int events = 0;
    if (n > 0 && !categories) return fc_fail(I, func, "categories is NULL with nCategories = %lu", (unsigned long)n);
    for (i = 0; i < n; ++i) {
        if (categories[i] && strcmp(categories[i], "logEvents") == 0) events = 1;
        else if (!categories[i] || (strcmp(categories[i], "logStatusError") != 0
                                    && strcmp(categories[i], "logStatusWarning") != 0))
            return fc_fail(I, func, "unknown log category '%s' (known: logEvents, logStatusWarning, logStatusError)",
                           categories[i] ? categories[i] : "(null)");
    }
    I->logging_on = on != 0;
    I->log_events = n == 0 ? 1 : events;
    return ST_OK;
}

static Status fc_setup_experiment(Instance *I, const char *func, double start, int stop_defined, double stop)
{
    if (!fc_allowed(I, func, PHASES(PH_INSTANTIATED))) return ST_ERROR;
    if (!(start - start == 0.0)) {
        char a[32];
        return fc_fail(I, func, "start time %s is not finite", dob_repr(start, a));
    }
    if (stop_defined && !(stop >= start)) {
        char a[32], b[32];
        return fc_fail(I, func, "stop time %s is before the start time %s", dob_repr(stop, a), dob_repr(start, b));
    }
    I->cur.start_time = start;
    I->cur.stop_time_defined = stop_defined != 0;
    I->cur.stop_time = stop;
    return ST_OK;
}

static Status fc_enter_initialization(Instance *I, const char *func)
{
    if (!fc_allowed(I, func, PHASES(PH_INSTANTIATED))) return ST_ERROR;
    I->cur.phase = PH_INITIALIZATION;
    I->initial_stale = 1;
    return ST_OK;
}

/* A value as the Python core's messages write it: Reals as repr(), Integers without ".0". */
static const char *fc_value_text(VarType type, double value, char buf[32])
{
    if (type == VT_REAL) return dob_repr(value, buf);
    snprintf(buf, 32, "%.0f", value);
    return buf;
}

/* The parameters' declared ranges in table order (EstimatorParameters.from_values): 0, or the
 * first parameter outside them named in msg. */
static int fc_check_parameters(const ModelVars *vars, char *msg, size_t n)
{
    char a[32], b[32];
    size_t i;
    for (i = 0; i < N_VARS; ++i) {
        const VarInfo *var = &VAR_INFO[i];
        const char *base = (const char *)vars + var->offset;
        double value;
        if (var->causality != CA_PARAMETER || var->type == VT_BOOLEAN || var->type == VT_STRING) continue;
        if (var->type == VT_REAL) {
            memcpy(&value, base, sizeof value);
            if (!(value - value == 0.0)) {
                snprintf(msg, n, "parameter '%s' must be finite, got %s", var->name, dob_repr(value, a));
                return 1;
            }
        } else {
            int32_t iv;
            memcpy(&iv, base, sizeof iv);
            value = iv;
        }
        if (var->has_min && value < var->min) {
            snprintf(msg, n, "parameter '%s' must be >= %s, got %s", var->name, fc_value_text(var->type, var->min, a),
                     fc_value_text(var->type, value, b));
            return 1;
        }
        if (var->has_max && value > var->max) {
            snprintf(msg, n, "parameter '%s' must be <= %s, got %s", var->name, fc_value_text(var->type, var->max, a),
                     fc_value_text(var->type, value, b));
            return 1;
        }
    }
    return 0;
}

/* The Real and Integer inputs as the model will read them: finite and within their declared ranges.
 * 0, or the first that is not named in msg, `when` saying where ("at t=... s", "at initialization"). */
static int fc_check_inputs(const ModelVars *vars, const char *when, char *msg, size_t n)
{
    char a[32], lo[32], hi[32];
    size_t i;
    for (i = 0; CHECKED_INPUTS[i] != END_OF_LIST; ++i) {
        const VarInfo *var = &VAR_INFO[CHECKED_INPUTS[i]];
        double value;
        if (var->type == VT_REAL) {
            memcpy(&value, (const char *)vars + var->offset, sizeof value);
        } else {
            int32_t iv;
            memcpy(&iv, (const char *)vars + var->offset, sizeof iv);
            value = iv;
        }
        if (!(value - value == 0.0)) {
            snprintf(msg, n, "input '%s' is %s %s", var->name, dob_repr(value, a), when);
            return 1;
        }
        if ((var->has_min && value < var->min) || (var->has_max && value > var->max)) {
            /* "5.0 m, beyond its range [-1000.0, 1000.0] m" (a unitless one without the unit) */
            const char *sp = var->unit[0] ? " " : "";
            snprintf(msg, n, "input '%s' is %s%s%s, beyond its range [%s, %s]%s%s, %s", var->name,
                     fc_value_text(var->type, value, a), sp, var->unit, fc_value_text(var->type, var->min, lo),
                     fc_value_text(var->type, var->max, hi), sp, var->unit, when);
            return 1;
        }
    }
    return 0;
}

/* The declared ranges (parameters and inputs), then the model's own checks and derivations: 0, or why
 * not in msg. */
static int fc_model_init(Instance *I, char *msg, size_t n)
{
    msg[0] = '\0';
    if (!fc_check_parameters(&I->cur.vars, msg, n) && !fc_check_inputs(&I->cur.vars, "at initialization", msg, n)
        && model_init(&I->cur.ms, &I->cur.vars, I->cur.start_time, I->resource_dir, msg, n) && msg[0] == '\0')
        snprintf(msg, n, "the model refused its parameters");
    return msg[0] != '\0';
}

/* Initialization Mode: a get returns the initial values of the parameters and inputs set so far (the
 * outputs are "calculated"), as exitInitializationMode will: a master that passes them on before it
 * leaves the mode (OMSimulator does) gives the next FMU the values of the run.  Computed again at the
 * first get after a set; exitInitializationMode computes them once more from the final values. */
static int fc_initial_values(Instance *I, const char *func)
{
    char msg[MESSAGE_LENGTH];
    if (I->cur.phase != PH_INITIALIZATION || !I->initial_stale) return 1;
    if (fc_model_init(I, msg, sizeof msg)) {
        fc_fail(I, func, "%s has no initial values: %s", MODEL_NAME, msg);
        return 0;
    }
    I->initial_stale = 0;
    return 1;
}

static Status fc_exit_initialization(Instance *I, const char *func)
{
    char msg[MESSAGE_LENGTH], a[32], b[32];
    if (!fc_allowed(I, func, PHASES(PH_INITIALIZATION))) return ST_ERROR;
    if (fc_model_init(I, msg, sizeof msg)) return fc_fail(I, func, "%s not initialized: %s", MODEL_NAME, msg);
    I->cur.time = I->cur.start_time;
    I->cur.phase = PH_STEP;
    {
        double h, t0;
        int64_t n;
        model_timing(&I->cur.ms, &h, &t0, &n);
        fc_info(I, "%s: initialized, sample time %s s from t = %s s", func, dob_repr(h, a), dob_repr(t0, b));
    }
    return ST_OK;
}

static Status fc_terminate(Instance *I, const char *func)
{
    if (!fc_allowed(I, func, PHASES(PH_STEP))) return ST_ERROR;
    I->cur.phase = PH_TERMINATED;
    return ST_OK;
}

static Status fc_reset(Instance *I)
{
    fc_reset_snapshot(I);
    return ST_OK;
}

/* The value of one variable for get (set = 0) or set (set = 1), or NULL after
 * logging why not.  FMI 3's `time` is read-only. */
static void *fc_variable(Instance *I, const char *func, unsigned vr, VarType type, int set)
{
    const VarInfo *var;
    if (vr == VR_TIME && I->fmi_version == 3 && type == VT_REAL && !set) return &I->cur.time;
    if (vr >= N_VARS) {
        if (vr == VR_TIME && I->fmi_version == 3)
            fc_fail(I, func, "'time' is the independent variable: %s", set ? "it cannot be set" : "it is a Float64");
        else
            fc_fail(I, func, "value reference %u is not a variable of %s", vr, MODEL_NAME);
        return NULL;
    }
    var = &VAR_INFO[vr];
    if (var->type != type) {
        fc_fail(I, func, "'%s' (value reference %u) is a %s, not a %s", var->name, vr,
                TYPE_OF(I, var->type), TYPE_OF(I, type));
        return NULL;
    }
    if (set && var->causality == CA_OUTPUT) {
        fc_fail(I, func, "'%s' is an output: it cannot be set", var->name);
        return NULL;
    }
    if (set && var->causality == CA_PARAMETER && I->cur.phase != PH_INSTANTIATED &&
        I->cur.phase != PH_INITIALIZATION) {
        fc_fail(I, func, "'%s' is a fixed parameter: it cannot be set after initialization", var->name);
        return NULL;
    }
    return (char *)&I->cur.vars + var->offset;
}

/* The value of a reference fc_prepare has accepted (no checks: the second pass). */
static void *fc_address(Instance *I, unsigned vr)
{
    if (vr >= N_VARS) return &I->cur.time; /* FMI 3's `time`, the one reference beyond the table */
    return (char *)&I->cur.vars + VAR_INFO[vr].offset;
}

/* Checks every reference before it writes any, so a refused call changes nothing. */
static int fc_prepare(Instance *I, const char *func, const unsigned vr[], size_t n, const void *values,
                      VarType type, int set)
{
    size_t i;
    if (!fc_allowed(I, func, set ? MASK_SET : (I->fmi_version == 3 ? MASK_GET3 : MASK_GET2))) return 0;
    if (n > 0 && (!vr || !values)) {
        fc_fail(I, func, "NULL %s array for %lu variables", !vr ? "valueReferences" : "values", (unsigned long)n);
        return 0;
    }
    for (i = 0; i < n; ++i)
        if (!fc_variable(I, func, vr[i], type, set)) return 0;
    if (set) I->initial_stale = 1;
    else if (n > 0 && !fc_initial_values(I, func)) return 0;
    return 1;
}

static Status fc_get_real(Instance *I, const char *func, const unsigned vr[], size_t n, double values[])
{
    size_t i;
    if (!fc_prepare(I, func, vr, n, values, VT_REAL, 0)) return ST_ERROR;
    for (i = 0; i < n; ++i) memcpy(&values[i], fc_address(I, vr[i]), sizeof(double));
    return ST_OK;
}

static Status fc_set_real(Instance *I, const char *func, const unsigned vr[], size_t n, const double values[])
{
    size_t i;
    if (!fc_prepare(I, func, vr, n, values, VT_REAL, 1)) return ST_ERROR;
    for (i = 0; i < n; ++i) memcpy(fc_address(I, vr[i]), &values[i], sizeof(double));
    return ST_OK;
}

static Status fc_get_integer(Instance *I, const char *func, const unsigned vr[], size_t n, int32_t values[])
{
    size_t i;
    if (!fc_prepare(I, func, vr, n, values, VT_INTEGER, 0)) return ST_ERROR;
    for (i = 0; i < n; ++i) memcpy(&values[i], fc_address(I, vr[i]), sizeof(int32_t));
    return ST_OK;
}

static Status fc_set_integer(Instance *I, const char *func, const unsigned vr[], size_t n, const int32_t values[])
{
    size_t i;
    if (!fc_prepare(I, func, vr, n, values, VT_INTEGER, 1)) return ST_ERROR;
    for (i = 0; i < n; ++i) memcpy(fc_address(I, vr[i]), &values[i], sizeof(int32_t));
    return ST_OK;
}

/* Booleans are int in FMI 2 and bool in FMI 3: the glue passes one flag array of
 * either kind through these two accessors. */
static Status fc_get_boolean(Instance *I, const char *func, const unsigned vr[], size_t n, void *values,
                             void (*put)(void *values, size_t i, int value))
{
    size_t i;
    int32_t b;
    if (!fc_prepare(I, func, vr, n, values, VT_BOOLEAN, 0)) return ST_ERROR;
    for (i = 0; i < n; ++i) {
        memcpy(&b, fc_address(I, vr[i]), sizeof b);
        put(values, i, b != 0);
    }
    return ST_OK;
}

static Status fc_set_boolean(Instance *I, const char *func, const unsigned vr[], size_t n, const void *values,
                             int (*take)(const void *values, size_t i))
{
    size_t i;
    int32_t b;
    if (!fc_prepare(I, func, vr, n, values, VT_BOOLEAN, 1)) return ST_ERROR;
    for (i = 0; i < n; ++i) {
        b = take(values, i) != 0;
        memcpy(fc_address(I, vr[i]), &b, sizeof b);
    }
    return ST_OK;
}

/* Strings: a get returns pointers into the instance (valid until its next call
 * that sets them, as both standards allow); a set copies, refusing a NULL or a
 * value longer than the variable's buffer before it writes any. */
static Status fc_get_string(Instance *I, const char *func, const unsigned vr[], size_t n, const char *values[])
{
    size_t i;
    if (!fc_prepare(I, func, vr, n, values, VT_STRING, 0)) return ST_ERROR;
    for (i = 0; i < n; ++i) values[i] = (const char *)fc_address(I, vr[i]);
    return ST_OK;
}

static Status fc_set_string(Instance *I, const char *func, const unsigned vr[], size_t n, const char *const values[])
{
    size_t i;
    if (!fc_prepare(I, func, vr, n, values, VT_STRING, 1)) return ST_ERROR;
    for (i = 0; i < n; ++i) {
        if (!values[i]) return fc_fail(I, func, "'%s': the value is NULL", VAR_INFO[vr[i]].name);
        if (strlen(values[i]) >= DOB_STRING_LENGTH)
            return fc_fail(I, func, "'%s': %lu bytes, longer than the %d this FMU holds", VAR_INFO[vr[i]].name,
                           (unsigned long)strlen(values[i]), DOB_STRING_LENGTH - 1);
    }
    for (i = 0; i < n; ++i) memcpy(fc_address(I, vr[i]), values[i], strlen(values[i]) + 1);
    return ST_OK;
}

/* Types the FMU has no variables of (FMI 3 Float32, Int8, ..., Binary, Clock):
 * nothing to get or set; any reference is an error naming it. */
static DOB_UNUSED Status fc_no_such_type(Instance *I, const char *func, const unsigned vr[], size_t n, const char *type,
                              int set)
{
    if (!fc_allowed(I, func, set ? MASK_SET : (I->fmi_version == 3 ? MASK_GET3 : MASK_GET2))) return ST_ERROR;
    if (n == 0) return ST_OK;
    if (!vr) return fc_fail(I, func, "NULL valueReferences array for %lu variables", (unsigned long)n);
    if (vr[0] < N_VARS)
        return fc_fail(I, func, "'%s' (value reference %u) is a %s, not a %s", VAR_INFO[vr[0]].name, vr[0],
                       TYPE_OF(I, VAR_INFO[vr[0]].type), type);
    return fc_fail(I, func, "value reference %u is not a variable of %s (it has no %s variables)", vr[0],
                   MODEL_NAME, type);
}

#ifdef MODEL_HOLDS_INPUTS
/* A model that holds its inputs over a step (MODEL_HOLDS_INPUTS in its core.h): its count samples. */
static int model_do_step(ModelState *s, ModelVars *v, double t, double H, int64_t count, char *msg, size_t n_msg)
{
    int64_t k;
    (void)t;
    (void)H;
    (void)msg;
    (void)n_msg;
    for (k = 0; k < count; ++k) model_step(s, v);
    return 0;
}
#endif

/* Sampled-data stepping: [t, t+H) runs every grid sample t0 + n*h inside it with
 * the inputs held; t must be the FMU's time (the end of the previous step).  The
 * pythonfmu base (fmi_slave_base.samples_in_step) does the same arithmetic. */
static Status fc_do_step(Instance *I, const char *func, double t, double H)
{
    char a[32], b[32];
    char said[MESSAGE_LENGTH];
    double h, t0, end, tol, multiple;
    int64_t n, count = 0;
    int model_warns;
    Snapshot *c = &I->cur;
    if (!fc_allowed(I, func, PHASES(PH_STEP))) return ST_ERROR;
    model_timing(&c->ms, &h, &t0, &n);
    /* written as !(ok) so that NaN arguments are refused too */
    if (!(t - t == 0.0 && H - H == 0.0 && H >= 0.0))
        return fc_fail(I, func, "doStep(t=%s, H=%s): time and step must be finite, step >= 0", dob_repr(t, a),
                       dob_repr(H, b));
    tol = STEP_RTOL * (h > fabs(c->time) ? h : fabs(c->time));
    if (!(fabs(t - c->time) <= tol))
        return fc_fail(I, func, "communication point t=%.17g s is not the FMU's time %.17g s (the end of the "
                                "previous step)", t, c->time);
    if (H > MAX_SAMPLES_PER_STEP * h)
        return fc_fail(I, func, "communication step %s s would run more than %.0f samples of sample_time %s s",
                       dob_repr(H, a), MAX_SAMPLES_PER_STEP, dob_repr(h, b));
    {
        char when[64], why[MESSAGE_LENGTH];
        snprintf(when, sizeof when, "at t=%.9g s", t);
        if (fc_check_inputs(&c->vars, when, why, sizeof why)) return fc_fail(I, func, "%s", why);
    }
    end = t + H - REMAINDER * h;
    while (t0 + (double)(n + count) * h < end) ++count;
    said[0] = '\0';
    model_warns = model_do_step(&c->ms, &c->vars, t, H, count, said, sizeof said);
    c->time = t + H;
    /* Each warning once per instance: the model's about this step, then a step that is not a multiple of h. */
    if (model_warns && !I->warned_model) {
        I->warned_model = 1;
        return fc_warn(I, func, "%s", said);
    }
    multiple = (double)(int64_t)(H / h + 0.5); /* the nearest whole number of samples (H <= 1e6 h here) */
    if (!I->warned_step && H > 0.0 && fabs(H - multiple * h) > STEP_MULTIPLE_TOL * h) {
        I->warned_step = 1;
        return fc_warn(I, func, "communication step %s s is not a whole multiple of sample_time %s s: the samples "
                                "inside a step do not line up with the communication points (the outputs at t+H "
                                "are the last sample's before it); step at a multiple of sample_time (said once "
                                "per instance)", dob_repr(H, a), dob_repr(h, b));
    }
    return ST_OK;
}

/* ---------------------------------------------------------------- FMU states */

/* A state being restored is input (a host's file, or memory it holds): 0 if every field is one
 * a run of this FMU produces, else the first that is not, named in msg.  The layer's own fields
 * and the variables here; in Step Mode and Terminated, where the model's state will be stepped or
 * read, the parameters as at initialization, the model's fields (model_check_state) and its next
 * sample against the FMU's time, so that no step can run past its samples or forever. */
static int fc_check_snapshot(const Snapshot *s, char *msg, size_t n)
{
    char a[32], b[32];
    size_t i;
    const int stepped = s->phase == PH_STEP || s->phase == PH_TERMINATED;
    if (s->phase < 0 || s->phase >= PH_COUNT) {
        snprintf(msg, n, "phase = %d is outside [0, %d]", (int)s->phase, PH_COUNT - 1);
        return 1;
    }
    if (s->stop_time_defined != 0 && s->stop_time_defined != 1) {
        snprintf(msg, n, "stop_time_defined = %d is not 0 or 1", (int)s->stop_time_defined);
        return 1;
    }
    if (!(s->start_time - s->start_time == 0.0) || !(s->time - s->time == 0.0)
        || (s->stop_time_defined && !(s->stop_time >= s->start_time && s->stop_time - s->stop_time == 0.0))) {
        snprintf(msg, n, "start time %s, time %s or stop time not finite or out of order",
                 dob_repr(s->start_time, a), dob_repr(s->time, b));
        return 1;
    }
    for (i = 0; i < N_VARS; ++i) {
        const VarInfo *var = &VAR_INFO[i];
        const char *base = (const char *)&s->vars + var->offset;
        if (var->type == VT_STRING) {
            /* a get returns the buffer: its NUL must be inside it */
            if (!memchr(base, '\0', DOB_STRING_LENGTH)) {
                snprintf(msg, n, "%s: '%s' has no terminating NUL within its %d bytes", MODEL_STATE_LABEL, var->name,
                         DOB_STRING_LENGTH);
                return 1;
            }
        } else if (var->type == VT_BOOLEAN) {
            int32_t flag;
            memcpy(&flag, base, sizeof flag);
            if (dob_check_within(msg, n, var->name, flag, 0, 1)) return 1;
        } else if (var->type == VT_REAL && var->causality == CA_OUTPUT) {
            /* outputs are finite after every OK (inputs may hold what a host set: the step checks them) */
            double value;
            memcpy(&value, base, sizeof value);
            if (dob_check_finite(msg, n, var->name, value)) return 1;
        }
    }
    if (!stepped) return 0; /* parameters are the host's to set still; the model is not initialized */
    if (!(s->time >= s->start_time)) {
        snprintf(msg, n, "time %s is before the start time %s", dob_repr(s->time, a), dob_repr(s->start_time, b));
        return 1;
    }
    if (fc_check_parameters(&s->vars, msg, n)) return 1;
    if (model_check_state(&s->ms, &s->vars, s->start_time, msg, n)) return 1;
    {
        /* the next sample t0 + n*h is the first at or after time - REMAINDER*h (fc_do_step's count) */
        double h, t0, next, tol;
        int64_t k;
        model_timing(&s->ms, &h, &t0, &k);
        next = t0 + (double)k * h;
        tol = STEP_RTOL * (h > fabs(s->time) ? h : fabs(s->time));
        if (!(h > 0.0) || t0 != s->start_time || k < 0 || !(next >= s->time - REMAINDER * h - tol)
            || !(next - h < s->time - REMAINDER * h + tol)) {
            snprintf(msg, n, "%s: next sample %lld at %s s does not follow the FMU's time %s s", MODEL_STATE_LABEL,
                     (long long)k, dob_repr(next, a), dob_repr(s->time, b));
            return 1;
        }
    }
    return 0;
}

/* The registered node of a state pointer, or NULL: pointers are only compared,
 * never dereferenced, so a freed or foreign pointer is refused safely. */
static StateNode *fc_find_state(const Instance *I, const void *state)
{
    StateNode *s;
    for (s = I->states; s; s = s->next)
        if ((const void *)&s->snap == state) return s;
    return NULL;
}

/* Copy src into *state: the live state *state names, or a new one. */
static Status fc_store(Instance *I, const char *func, void **state, const Snapshot *src)
{
    StateNode *node;
    if (!state) return fc_fail(I, func, "FMUstate pointer is NULL");
    if (*state) {
        node = fc_find_state(I, *state);
        if (!node) return fc_fail(I, func, "*FMUstate %p is not a live state of this instance", *state);
    } else {
        if (I->n_states >= MAX_STATES)
            return fc_fail(I, func, "%u FMU states are held already: free some", MAX_STATES);
        node = (StateNode *)malloc(sizeof(StateNode));
        if (!node) return fc_fail(I, func, "out of memory for an FMU state");
        node->next = I->states;
        I->states = node;
        I->n_states += 1;
    }
    memcpy(&node->snap, src, sizeof(Snapshot));
    *state = &node->snap;
    return ST_OK;
}

static Status fc_get_state(Instance *I, const char *func, void **state)
{
    return fc_store(I, func, state, &I->cur);
}

static Status fc_set_state(Instance *I, const char *func, const void *state)
{
    StateNode *node = fc_find_state(I, state);
    char why[MESSAGE_LENGTH];
    if (!node) return fc_fail(I, func, "FMUstate %p is not a live state of this instance (freed, or another's?)", state);
    /* a held state is host memory: checked again, the instance unchanged when it fails */
    if (fc_check_snapshot(&node->snap, why, sizeof why)) return fc_fail(I, func, "state refused: %s", why);
    memcpy(&I->cur, &node->snap, sizeof(Snapshot));
    return ST_OK;
}

static Status fc_free_state(Instance *I, const char *func, void **state)
{
    StateNode **link;
    if (!state) return fc_fail(I, func, "FMUstate pointer is NULL");
    if (!*state) return ST_OK; /* nothing to free */
    for (link = &I->states; *link; link = &(*link)->next) {
        if ((void *)&(*link)->snap == *state) {
            StateNode *node = *link;
            *link = node->next;
            free(node);
            I->n_states -= 1;
            *state = NULL;
            return ST_OK;
        }
    }
    return fc_fail(I, func, "FMUstate %p is not a live state of this instance (freed twice?)", *state);
}

static Status fc_serialized_size(Instance *I, const char *func, const void *state, size_t *size)
{
    if (!fc_find_state(I, state)) return fc_fail(I, func, "FMUstate %p is not a live state of this instance", state);
    if (!size) return fc_fail(I, func, "size pointer is NULL");
    *size = sizeof(Snapshot);
    return ST_OK;
}

static Status fc_serialize(Instance *I, const char *func, const void *state, unsigned char *bytes, size_t size)
{
    StateNode *node = fc_find_state(I, state);
    Snapshot copy;
    if (!node) return fc_fail(I, func, "FMUstate %p is not a live state of this instance", state);
    if (!bytes || size < sizeof(Snapshot))
        return fc_fail(I, func, "buffer of %lu bytes for a state of %lu", (unsigned long)size,
                       (unsigned long)sizeof(Snapshot));
    memcpy(&copy, &node->snap, sizeof copy);
    copy.checksum = fnv1a(&copy, offsetof(Snapshot, checksum));
    memcpy(bytes, &copy, sizeof copy);
    return ST_OK;
}

static Status fc_deserialize(Instance *I, const char *func, const unsigned char *bytes, size_t size, void **state)
{
    Snapshot copy;
    const char *why = NULL;
    char check[MESSAGE_LENGTH];
    if (!state) return fc_fail(I, func, "FMUstate pointer is NULL");
    if (!bytes) return fc_fail(I, func, "serializedState is NULL");
    if (size != sizeof(Snapshot))
        return fc_fail(I, func, "serialized state has %lu bytes, this build's has %lu", (unsigned long)size,
                       (unsigned long)sizeof(Snapshot));
    memcpy(&copy, bytes, sizeof copy);
    if (copy.magic != SNAPSHOT_MAGIC) why = "not a dobguard state (magic)";
    else if (copy.layout != SNAPSHOT_LAYOUT || copy.size != sizeof(Snapshot)) why = "state layout version differs";
    else if (copy.fmi_version != (uint32_t)I->fmi_version) why = "state of the other FMI version";
    else if (copy.token_hash != token_hash(I->fmi_version)) why = "state of another build or model (token)";
    else if (copy.checksum != fnv1a(&copy, offsetof(Snapshot, checksum))) why = "checksum mismatch (corrupted)";
    if (why) return fc_fail(I, func, "serialized state refused: %s", why);
    if (fc_check_snapshot(&copy, check, sizeof check)) return fc_fail(I, func, "serialized state refused: %s", check);
    copy.checksum = 0; /* live states carry none, as fc_get_state's copies */
    return fc_store(I, func, state, &copy);
}
