/* dobguard's own C host for the native CollisionEstimator FMU (tests only).
 *
 * Loads the FMU binary with dlopen into a process without Python and either
 *   trace <lib.so> <2|3> <in.bin> <out.bin>
 *       runs (current_ref, position) pairs of doubles through doStep(t, h),
 *       writes per sample force_disturbance, force_collision, velocity,
 *       collision, exceeding, detection_time, detection_count as doubles;
 *       (the estimator only);
 *   fuzz <lib.so> <2|3> <seed> <sequences> <calls>
 *       plays seeded random FMI call sequences (legal and illegal calls, NaN
 *       and huge values, bad references and strings, states freed, reused,
 *       corrupted, and forged: fields changed and the checksum resealed, or a
 *       held state's memory changed) and checks each status against an oracle
 *       of the standard's state machine, that every reported Real output is
 *       finite after an OK status, that strings end inside their buffer, and
 *       that every Error came with a logged message.  Exit 0 only if all held;
 *   forge <lib.so> <2|3> <params|-> <steps> <field=value>...
 *       initializes (PARAMS as for trace, plus "S <vr> <text>" lines), runs
 *       steps samples, then per case forges one field of the state, once in a
 *       serialized state (checksum resealed) and once in a held state's
 *       memory, and prints "field=value<TAB>deserialize|set<TAB>status<TAB>the
 *       logged message" (a field is a Snapshot member path: ms.n, ms.hx[3],
 *       vars.impact_table; a value a number, nan, inf, -inf, or fill).
 *
 * Either model: compiled by the tests against the FMU's own sources
 * (fmu_state.h: the state's layout, variables.h: value references, token,
 * ranges) and the FMI headers of fmpy.  DRIVER_RESOURCES names the FMU's
 * resources folder (default: none).
 */
#define _POSIX_C_SOURCE 200809L
#include "dl.h"
#include <math.h>
#include <stdarg.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <stddef.h>
#include <stdint.h>

#include "fmi2FunctionTypes.h"
#include "fmi3FunctionTypes.h"
#include "fmu_state.h"

/* The plant (BallScrewAxis) has a String parameter, the estimator none. */
#ifdef VR_impact_table
#define PLANT 1
#else
#define PLANT 0
#endif

/* ------------------------------------------------------------------ loading */
static void *lib;
static int version;
static long logged_errors;
static char last_message[4096];

static void *sym(const char *name)
{
    void *p = dlsym(lib, name);
    if (!p) {
        fprintf(stderr, "driver: %s missing: %s\n", name, dlerror());
        exit(3);
    }
    return p;
}

/* A C host's logger: the FMI 2 message is a printf format, formatted here. */
static void logger2(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                    fmi2String message, ...)
{
    char text[4096];
    va_list ap;
    (void)env, (void)name, (void)category;
    va_start(ap, message);
    vsnprintf(text, sizeof text, message, ap);
    va_end(ap);
    snprintf(last_message, sizeof last_message, "%s", text);
    if (status >= fmi2Error) logged_errors++;
    if (getenv("DRIVER_VERBOSE")) fprintf(stderr, "[%d] %s\n", (int)status, text);
}

static void logger3(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message)
{
    (void)env, (void)category;
    snprintf(last_message, sizeof last_message, "%s", message);
    if (status >= fmi3Error) logged_errors++;
    if (getenv("DRIVER_VERBOSE")) fprintf(stderr, "[%d] %s\n", (int)status, message);
}

/* One interface over both versions; statuses are numbered alike. */
typedef struct {
    void *(*instantiate)(const char *name, const char *token);
    void (*free_instance)(void *c);
    int (*setup)(void *c, double t0); /* FMI 2 setupExperiment + enter; FMI 3 enter */
    int (*exit_init)(void *c);
    int (*do_step)(void *c, double t, double h);
    int (*terminate)(void *c);
    int (*reset)(void *c);
    int (*set_real)(void *c, const unsigned *vr, size_t n, const double *v);
    int (*get_real)(void *c, const unsigned *vr, size_t n, double *v);
    int (*set_int)(void *c, const unsigned *vr, size_t n, const int *v);
    int (*get_int)(void *c, const unsigned *vr, size_t n, int *v);
    int (*set_bool)(void *c, const unsigned *vr, size_t n, const int *v);
    int (*get_bool)(void *c, const unsigned *vr, size_t n, int *v);
    int (*set_string)(void *c, const unsigned *vr, size_t n, const char *const *v);
    int (*get_string)(void *c, const unsigned *vr, size_t n, const char **v);
    int (*get_state)(void *c, void **s);
    int (*set_state)(void *c, void *s);
    int (*free_state)(void *c, void **s);
    int (*ser_size)(void *c, void *s, size_t *n);
    int (*serialize)(void *c, void *s, unsigned char *b, size_t n);
    int (*deserialize)(void *c, const unsigned char *b, size_t n, void **s);
    int (*debug)(void *c, int on, size_t n, const char *const *cats);
    int (*unsupported)(void *c);
} Api;

static Api api;
static fmi2CallbackFunctions callbacks2 = {logger2, calloc, free, NULL, NULL};

/* The FMU's resources: DRIVER_RESOURCES, as FMI 2's file URI and FMI 3's path. */
static char resources_uri[4200] = "file:///nonexistent", resources_path[4200] = "/nonexistent/";
static void find_resources(void)
{
    const char *dir = getenv("DRIVER_RESOURCES");
    if (!dir || !dir[0]) return;
    snprintf(resources_uri, sizeof resources_uri, "file://%s", dir);
    snprintf(resources_path, sizeof resources_path, "%s/", dir);
}

/* FMI 2 */
static void *i2(const char *name, const char *token)
{
    return ((fmi2InstantiateTYPE *)sym("fmi2Instantiate"))(name, fmi2CoSimulation, token, resources_uri,
                                                          &callbacks2, fmi2False, fmi2True);
}
static void f2(void *c) { ((fmi2FreeInstanceTYPE *)sym("fmi2FreeInstance"))(c); }
static int s2(void *c, double t0)
{
    int st = ((fmi2SetupExperimentTYPE *)sym("fmi2SetupExperiment"))(c, fmi2False, 0.0, t0, fmi2False, 0.0);
    if (st != fmi2OK) return st;
    return ((fmi2EnterInitializationModeTYPE *)sym("fmi2EnterInitializationMode"))(c);
}
static int x2(void *c) { return ((fmi2ExitInitializationModeTYPE *)sym("fmi2ExitInitializationMode"))(c); }
static int d2(void *c, double t, double h) { return ((fmi2DoStepTYPE *)sym("fmi2DoStep"))(c, t, h, fmi2True); }
static int t2(void *c) { return ((fmi2TerminateTYPE *)sym("fmi2Terminate"))(c); }
static int r2(void *c) { return ((fmi2ResetTYPE *)sym("fmi2Reset"))(c); }
static int sr2(void *c, const unsigned *vr, size_t n, const double *v) { return ((fmi2SetRealTYPE *)sym("fmi2SetReal"))(c, vr, n, v); }
static int gr2(void *c, const unsigned *vr, size_t n, double *v) { return ((fmi2GetRealTYPE *)sym("fmi2GetReal"))(c, vr, n, v); }
static int si2(void *c, const unsigned *vr, size_t n, const int *v) { return ((fmi2SetIntegerTYPE *)sym("fmi2SetInteger"))(c, vr, n, v); }
static int gi2(void *c, const unsigned *vr, size_t n, int *v) { return ((fmi2GetIntegerTYPE *)sym("fmi2GetInteger"))(c, vr, n, v); }
static int sb2(void *c, const unsigned *vr, size_t n, const int *v) { return ((fmi2SetBooleanTYPE *)sym("fmi2SetBoolean"))(c, vr, n, v); }
static int gb2(void *c, const unsigned *vr, size_t n, int *v) { return ((fmi2GetBooleanTYPE *)sym("fmi2GetBoolean"))(c, vr, n, v); }
static int ts2(void *c, const unsigned *vr, size_t n, const char *const *v) { return ((fmi2SetStringTYPE *)sym("fmi2SetString"))(c, vr, n, v); }
static int gt2(void *c, const unsigned *vr, size_t n, const char **v) { return ((fmi2GetStringTYPE *)sym("fmi2GetString"))(c, vr, n, v); }
static int gs2(void *c, void **s) { return ((fmi2GetFMUstateTYPE *)sym("fmi2GetFMUstate"))(c, s); }
static int ss2(void *c, void *s) { return ((fmi2SetFMUstateTYPE *)sym("fmi2SetFMUstate"))(c, s); }
static int fs2(void *c, void **s) { return ((fmi2FreeFMUstateTYPE *)sym("fmi2FreeFMUstate"))(c, s); }
static int zs2(void *c, void *s, size_t *n) { return ((fmi2SerializedFMUstateSizeTYPE *)sym("fmi2SerializedFMUstateSize"))(c, s, n); }
static int se2(void *c, void *s, unsigned char *b, size_t n) { return ((fmi2SerializeFMUstateTYPE *)sym("fmi2SerializeFMUstate"))(c, s, (fmi2Byte *)b, n); }
static int de2(void *c, const unsigned char *b, size_t n, void **s) { return ((fmi2DeSerializeFMUstateTYPE *)sym("fmi2DeSerializeFMUstate"))(c, (const fmi2Byte *)b, n, s); }
static int db2(void *c, int on, size_t n, const char *const *cats) { return ((fmi2SetDebugLoggingTYPE *)sym("fmi2SetDebugLogging"))(c, on, n, cats); }
static int un2(void *c) { return ((fmi2CancelStepTYPE *)sym("fmi2CancelStep"))(c); }

/* FMI 3 */
static void *i3(const char *name, const char *token)
{
    return ((fmi3InstantiateCoSimulationTYPE *)sym("fmi3InstantiateCoSimulation"))(
        name, token, resources_path, false, true, false, false, NULL, 0, NULL, logger3, NULL);
}
static void f3(void *c) { ((fmi3FreeInstanceTYPE *)sym("fmi3FreeInstance"))(c); }
static int s3(void *c, double t0) { return ((fmi3EnterInitializationModeTYPE *)sym("fmi3EnterInitializationMode"))(c, false, 0.0, t0, false, 0.0); }
static int x3(void *c) { return ((fmi3ExitInitializationModeTYPE *)sym("fmi3ExitInitializationMode"))(c); }
static int d3(void *c, double t, double h)
{
    bool a = true, b = true, e = true;
    double last = NAN; /* a restored state's time is finite: NaN is never written */
    int st = ((fmi3DoStepTYPE *)sym("fmi3DoStep"))(c, t, h, true, &a, &b, &e, &last);
    if (a || b || e || isnan(last)) {
        fprintf(stderr, "driver: fmi3DoStep left an output argument unwritten\n");
        exit(4);
    }
    return st;
}
static int t3(void *c) { return ((fmi3TerminateTYPE *)sym("fmi3Terminate"))(c); }
static int r3(void *c) { return ((fmi3ResetTYPE *)sym("fmi3Reset"))(c); }
static int sr3(void *c, const unsigned *vr, size_t n, const double *v) { return ((fmi3SetFloat64TYPE *)sym("fmi3SetFloat64"))(c, vr, n, v, n); }
static int gr3(void *c, const unsigned *vr, size_t n, double *v) { return ((fmi3GetFloat64TYPE *)sym("fmi3GetFloat64"))(c, vr, n, v, n); }
static int si3(void *c, const unsigned *vr, size_t n, const int *v) { return ((fmi3SetInt32TYPE *)sym("fmi3SetInt32"))(c, vr, n, v, n); }
static int gi3(void *c, const unsigned *vr, size_t n, int *v) { return ((fmi3GetInt32TYPE *)sym("fmi3GetInt32"))(c, vr, n, v, n); }
static int sb3(void *c, const unsigned *vr, size_t n, const int *v)
{
    bool b[8];
    size_t i;
    for (i = 0; i < n && i < 8; ++i) b[i] = v[i] != 0;
    return ((fmi3SetBooleanTYPE *)sym("fmi3SetBoolean"))(c, vr, n, v ? b : NULL, n);
}
static int gb3(void *c, const unsigned *vr, size_t n, int *v)
{
    bool b[8] = {0};
    size_t i;
    int st = ((fmi3GetBooleanTYPE *)sym("fmi3GetBoolean"))(c, vr, n, v ? b : NULL, n);
    for (i = 0; v && i < n && i < 8; ++i) v[i] = b[i];
    return st;
}
static int ts3(void *c, const unsigned *vr, size_t n, const char *const *v) { return ((fmi3SetStringTYPE *)sym("fmi3SetString"))(c, vr, n, v, n); }
static int gt3(void *c, const unsigned *vr, size_t n, const char **v) { return ((fmi3GetStringTYPE *)sym("fmi3GetString"))(c, vr, n, v, n); }
static int gs3(void *c, void **s) { return ((fmi3GetFMUStateTYPE *)sym("fmi3GetFMUState"))(c, s); }
static int ss3(void *c, void *s) { return ((fmi3SetFMUStateTYPE *)sym("fmi3SetFMUState"))(c, s); }
static int fs3(void *c, void **s) { return ((fmi3FreeFMUStateTYPE *)sym("fmi3FreeFMUState"))(c, s); }
static int zs3(void *c, void *s, size_t *n) { return ((fmi3SerializedFMUStateSizeTYPE *)sym("fmi3SerializedFMUStateSize"))(c, s, n); }
static int se3(void *c, void *s, unsigned char *b, size_t n) { return ((fmi3SerializeFMUStateTYPE *)sym("fmi3SerializeFMUState"))(c, s, b, n); }
static int de3(void *c, const unsigned char *b, size_t n, void **s) { return ((fmi3DeserializeFMUStateTYPE *)sym("fmi3DeserializeFMUState"))(c, b, n, s); }
static int db3(void *c, int on, size_t n, const char *const *cats) { return ((fmi3SetDebugLoggingTYPE *)sym("fmi3SetDebugLogging"))(c, on, n, cats); }
static int un3(void *c) { return ((fmi3EnterEventModeTYPE *)sym("fmi3EnterEventMode"))(c); }

static void load(const char *path, int v)
{
    lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "driver: dlopen %s: %s\n", path, dlerror());
        exit(3);
    }
    version = v;
    find_resources();
    if (v == 2) {
        Api a = {i2, f2, s2, x2, d2, t2, r2, sr2, gr2, si2, gi2, sb2, gb2, ts2, gt2, gs2, ss2, fs2, zs2, se2, de2, db2, un2};
        api = a;
    } else {
        Api a = {i3, f3, s3, x3, d3, t3, r3, sr3, gr3, si3, gi3, sb3, gb3, ts3, gt3, gs3, ss3, fs3, zs3, se3, de3, db3, un3};
        api = a;
    }
}

static const char *token(void) { return version == 2 ? MODEL_TOKEN_FMI2 : MODEL_TOKEN_FMI3; }

/* -------------------------------------------------------------------- trace */
/* PARAMS file: lines "R <vr> <value>", "I <vr> <value>" or "S <vr> <text>", set before initialization ends */
static int set_params(void *c, const char *path)
{
    FILE *f = fopen(path, "r");
    char kind, text[1100];
    unsigned vr;
    if (!f) return 1;
    while (fscanf(f, " %c %u", &kind, &vr) == 2) {
        int st;
        if (kind == 'S') {
            const char *value = text;
            if (fscanf(f, " %1023s", text) != 1) break;
            st = api.set_string(c, &vr, 1, &value);
        } else {
            double value;
            int iv;
            if (fscanf(f, " %lf", &value) != 1) break;
            iv = (int)value;
            st = kind == 'I' ? api.set_int(c, &vr, 1, &iv) : api.set_real(c, &vr, 1, &value);
        }
        if (st) {
            fclose(f);
            return 1;
        }
    }
    fclose(f);
    return 0;
}

#if !PLANT
static int run_trace(const char *in_path, const char *out_path, const char *params)
{
    static const unsigned vr_in[2] = {VR_current_ref, VR_position};
    static const unsigned vr_real[4] = {VR_force_disturbance, VR_force_collision, VR_velocity, VR_detection_time};
    static const unsigned vr_bool[2] = {VR_collision, VR_exceeding};
    static const unsigned vr_int[1] = {VR_detection_count};
    FILE *in = fopen(in_path, "rb"), *out = fopen(out_path, "wb");
    double pair[2], real[4], h = 0.000125, row[7];
    int b[2], cnt;
    long k = 0;
    void *c;
    if (!in || !out) {
        fprintf(stderr, "driver: cannot open %s or %s\n", in_path, out_path);
        return 2;
    }
    c = api.instantiate("trace", token());
    if (!c || api.setup(c, 0.0) || (params && set_params(c, params)) || api.exit_init(c)) {
        fprintf(stderr, "driver: initialization failed\n");
        return 1;
    }
    while (fread(pair, sizeof(double), 2, in) == 2) {
        if (api.set_real(c, vr_in, 2, pair) || api.do_step(c, (double)k * h, h) || api.get_real(c, vr_real, 4, real) ||
            api.get_bool(c, vr_bool, 2, b) || api.get_int(c, vr_int, 1, &cnt)) {
            fprintf(stderr, "driver: sample %ld refused\n", k);
            return 1;
        }
        row[0] = real[0], row[1] = real[1], row[2] = real[2], row[3] = b[0], row[4] = b[1], row[5] = real[3];
        row[6] = cnt;
        fwrite(row, sizeof(double), 7, out);
        ++k;
    }
    api.terminate(c);
    api.free_instance(c);
    fclose(in);
    fclose(out);
    printf("trace: %ld samples\n", k);
    return 0;
}
#endif

/* --------------------------------------------------------------------- fuzz */
static uint64_t rng_state;
static uint64_t next_u64(void)
{
    /* xorshift64*: reproducible from the seed alone */
    rng_state ^= rng_state >> 12;
    rng_state ^= rng_state << 25;
    rng_state ^= rng_state >> 27;
    return rng_state * 0x2545F4914F6CDD1Du;
}
static int pick(int n) { return (int)(next_u64() % (uint64_t)n); }
static double uniform(double lo, double hi) { return lo + (hi - lo) * ((double)(next_u64() >> 11) / 9007199254740992.0); }

/* FNV-1a, 64 bit, over the bytes before the checksum: anyone can reseal a forged state. */
static void reseal(unsigned char *bytes)
{
    uint64_t hash = 0xcbf29ce484222325u;
    size_t i;
    for (i = 0; i < offsetof(Snapshot, checksum); ++i) {
        hash ^= bytes[i];
        hash *= 0x100000001b3u;
    }
    memcpy(bytes + offsetof(Snapshot, checksum), &hash, sizeof hash);
}

enum { INST, INIT, STEP, TERM, ERR };

/* The model's side of the oracle: parameters with good and bad values, inputs, outputs. */
#if PLANT
#define N_PARAMS 6
#define K_SAMPLE_TIME 1
#define K_TABLE 5 /* the String impact_table: bad only with impact_type 5 */
#define K_IMPACT_TYPE 4
static const unsigned PARAM_VR[N_PARAMS] = {VR_mass_stage, VR_sample_time, VR_substeps, VR_noise_force_std,
                                            VR_impact_type, VR_impact_table};
static const int PARAM_INT[N_PARAMS] = {0, 0, 1, 0, 1, 0};
static const unsigned VR_OUT_REAL[] = {VR_current_ref, VR_position, VR_position_true, VR_velocity_true,
                                       VR_force_collision_true, VR_force_cutting_true, VR_current_actual,
                                       VR_position_reference};
static const unsigned VR_OUT_BOOL[] = {VR_contact, VR_tool_broken, VR_stopped, VR_cutting};
#define VR_SOME_BOOLEAN VR_stop
#else
#define N_PARAMS 5
#define K_SAMPLE_TIME 3
static const unsigned PARAM_VR[N_PARAMS] = {VR_mass_total, VR_threshold, VR_consecutive, VR_sample_time, VR_cutoff};
static const int PARAM_INT[N_PARAMS] = {0, 0, 1, 0, 0};
static const unsigned VR_OUT_REAL[] = {VR_force_disturbance, VR_force_collision, VR_velocity, VR_detection_time};
static const unsigned VR_OUT_BOOL[] = {VR_collision, VR_exceeding};
#define VR_SOME_BOOLEAN VR_acknowledge
#endif
#define N_OUT_REAL (sizeof VR_OUT_REAL / sizeof VR_OUT_REAL[0])
#define N_OUT_BOOL (sizeof VR_OUT_BOOL / sizeof VR_OUT_BOOL[0])

/* A parameter value: good, or bad (refused at initialization); *iv for Integers, *text for the String. */
static double param_value(int k, int bad, int *iv, const char **text)
{
#if PLANT
    static char long_text[1100];
#endif
    double v = 0.0;
    *iv = 0;
    *text = NULL;
#if PLANT
    switch (k) {
    case 0: { double b[4] = {NAN, -1.0, 0.0, INFINITY}; v = bad ? b[pick(4)] : uniform(20, 100); } break;
    case 1: { double b[4] = {0.0, -1.0, NAN, 0.01}; double g[2] = {0.000125, 0.00025}; v = bad ? b[pick(4)] : g[pick(2)]; } break;
    case 2: { int b[3] = {0, -3, 2000000}; *iv = bad ? b[pick(3)] : 1 + pick(8); } break;
    case 3: { double b[3] = {NAN, -1.0, INFINITY}; v = bad ? b[pick(3)] : uniform(0, 200); } break;
    case 4: { int b[2] = {99, -1}; *iv = bad ? b[pick(2)] : (pick(2) ? 5 : 0); } break;
    default:
        if (!bad) *text = "double_hit.csv";
        else if (pick(2)) *text = pick(2) ? "" : "no_such_profile.csv";
        else {
            memset(long_text, 'x', sizeof long_text - 1); /* longer than the 1023 bytes the FMU holds */
            long_text[sizeof long_text - 1] = '\0';
            *text = long_text;
        }
        break;
    }
#else
    switch (k) {
    case 0: { double b[4] = {NAN, -1.0, 1e308, INFINITY}; v = bad ? b[pick(4)] : uniform(200, 500); } break;
    case 1: { double b[2] = {NAN, -500.0}; v = bad ? b[pick(2)] : uniform(300, 600); } break;
    case 2: { int b[3] = {0, -3, 2000000}; *iv = bad ? b[pick(3)] : 1 + pick(5); } break;
    case 3: { double b[4] = {0.0, -1.0, NAN, 2.0}; double g[2] = {0.000125, 0.00025}; v = bad ? b[pick(4)] : g[pick(2)]; } break;
    default: { double b[4] = {0.0, 1e7, NAN, 1e5}; v = bad ? b[pick(4)] : uniform(500, 3000); } break;
    }
#endif
    return v;
}

/* What the oracle knows of an instance: enough to predict every status. */
typedef struct {
    int phase;
    double time, h_param, h;
    int bad_param[N_PARAMS];
    int bad_input;
    int impact_type;
} Model;

typedef struct {
    void *ptr;
    Model m;
} Held;

#define MAX_HELD 8
static Held held[MAX_HELD];
static int n_held;
static unsigned char blob[sizeof(Snapshot)];
static size_t blob_size;
static Model blob_model;
static long n_calls, n_ok, n_error, n_forged, n_forged_refused;

static void fresh(Model *m)
{
    memset(m, 0, sizeof *m);
    m->phase = INST;
    m->h_param = 0.000125;
#if PLANT
    m->bad_param[K_TABLE] = 1; /* impact_table is "" by default: bad with impact_type 5 only */
#endif
}

static int fail_at(uint64_t seed, int seq, int call, const char *what, int expected, int got)
{
    fprintf(stderr, "FUZZ FAILURE seed=%llu sequence=%d call=%d %s: expected status %d, got %d\n",
            (unsigned long long)seed, seq, call, what, expected, got);
    exit(1);
}

#define EXPECT(what, expected, expr) \
    do { \
        long before = logged_errors; \
        int got_ = (expr); \
        int exp_ = (expected); \
        n_calls++; \
        if (got_ != exp_) fail_at(seed, seq, call, what, exp_, got_); \
        if (got_ == 3) { \
            n_error++; \
            m.phase = ERR; \
            if (logged_errors == before) fail_at(seed, seq, call, what " (no error logged)", exp_, got_); \
        } else \
            n_ok++; \
    } while (0)

/* A forged state's statuses are not predicted: OK or a logged Error, never anything else. */
#define EITHER(what, expr) \
    do { \
        long before = logged_errors; \
        int got_ = (expr); \
        n_calls++; \
        if (got_ == 3) { \
            n_error++; \
            if (logged_errors == before) fail_at(seed, seq, call, what " (no error logged)", 0, got_); \
        } else if (got_ == 0 || got_ == 1) \
            n_ok++; \
        else \
            fail_at(seed, seq, call, what, 0, got_); \
        st_ = got_; \
    } while (0)

/* A bad parameter, or a bad input (NaN, Inf, beyond its range): initialization refuses either, naming it. */
static int any_bad(const Model *m)
{
    int i;
    if (m->bad_input) return 1;
    for (i = 0; i < N_PARAMS; ++i) {
#if PLANT
        if (i == K_TABLE && m->impact_type != 5) continue;
#endif
        if (m->bad_param[i]) return 1;
    }
    return 0;
}

/* A get's status where the phase allows it: in Initialization Mode the FMU computes the initial values
 * the parameters and inputs set so far give, which a bad one refuses (as exitInitializationMode does). */
static int get_status(const Model *m, int allowed)
{
    if (!allowed) return 3;
    return m->phase == INIT && any_bad(m) ? 3 : 0;
}

/* One field of a state changed as a crafted file would: a double, an int32, an int64 or a run of
 * bytes without NUL, where the fields are (the layer's, the variables, both ends of the model's). */
static void forge(unsigned char *bytes)
{
    static const double doubles[] = {NAN, INFINITY, -INFINITY, -1e308, 1e308, 0.0, -1.0, 1e18, 0.5, 2.0, -0.0};
    static const int32_t ints[] = {-1, INT32_MIN, INT32_MAX, 2, 3, 13, 624, 625, 4096, 4097, 1 << 20, 0};
    static const int64_t longs[] = {-1, INT64_MIN, INT64_MAX, (int64_t)1 << 62, -((int64_t)1 << 62),
                                    (int64_t)1 << 53, ((int64_t)1 << 53) + 1, 1000000000000000000};
    const size_t ms = offsetof(Snapshot, ms), end = offsetof(Snapshot, checksum), model = sizeof(ModelState);
    const size_t edge = model < 1024 ? model : 1024;
    size_t lo, span, at;
    int kind;
    switch (pick(5)) {
    case 0: lo = 0, span = offsetof(Snapshot, vars); break;
    case 1: lo = offsetof(Snapshot, vars), span = sizeof(ModelVars); break;
    case 2: lo = ms, span = edge; break;
    case 3: lo = ms + model - edge, span = edge; break;
    default: lo = 0, span = end; break;
    }
    at = lo + (size_t)pick((int)span);
    kind = pick(4);
    if (getenv("DRIVER_VERBOSE")) fprintf(stderr, "forge kind %d near byte %lu of %lu (model state from %lu)\n",
                                          kind, (unsigned long)at, (unsigned long)end, (unsigned long)ms);
    switch (kind) {
    case 0:
        at &= ~(size_t)7;
        if (at + 8 <= end) memcpy(bytes + at, &doubles[pick(sizeof doubles / sizeof doubles[0])], 8);
        break;
    case 1:
        at &= ~(size_t)3;
        if (at + 4 <= end) memcpy(bytes + at, &ints[pick(sizeof ints / sizeof ints[0])], 4);
        break;
    case 2:
        at &= ~(size_t)7;
        if (at + 8 <= end) memcpy(bytes + at, &longs[pick(sizeof longs / sizeof longs[0])], 8);
        break;
    default: {
        size_t n = 1 + (size_t)pick(1100);
        if (at + n > end) n = end - at;
        memset(bytes + at, 'A', n);
    } break;
    }
}

/* After a forged state was accepted: steps from its time and outputs, none predicted but each OK
 * (finite outputs, strings inside their buffer) or a logged Error. */
static void probe(void *c, const Snapshot *snap, uint64_t seed, int seq, int call)
{
    double v[N_OUT_REAL], h = snap->vars.sample_time, t = snap->time;
    int b[N_OUT_BOOL], k, st_;
    size_t i;
    for (k = 0; k < 4; ++k) {
        if (k > 0) {
            const double H = h * (double)(1 + pick(8));
            EITHER("doStep from a forged state", api.do_step(c, t, H));
            if (st_ == 3) break;
            t += H;
        }
        EITHER("get Real outputs of a forged state", api.get_real(c, VR_OUT_REAL, N_OUT_REAL, v));
        for (i = 0; st_ != 3 && i < N_OUT_REAL; ++i) {
            if (isfinite(v[i])) continue;
            fprintf(stderr, "output %lu = %g after %d steps from a state in phase %d at t = %.17g\n",
                    (unsigned long)i, v[i], k, (int)snap->phase, snap->time);
            fail_at(seed, seq, call, "non-finite output after OK from a forged state", 0, 0);
        }
        EITHER("get Boolean outputs of a forged state", api.get_bool(c, VR_OUT_BOOL, N_OUT_BOOL, b));
    }
#if PLANT
    {
        const char *text = NULL;
        unsigned vr = VR_impact_table;
        EITHER("get String of a forged state", api.get_string(c, &vr, 1, &text));
        if (st_ != 3 && (!text || strlen(text) >= DOB_STRING_LENGTH))
            fail_at(seed, seq, call, "a string past its buffer from a forged state", 0, 0);
    }
#endif
}

static int run_fuzz(uint64_t seed, int sequences, int calls)
{
#if !PLANT
    static const unsigned vr_in[2] = {VR_current_ref, VR_position};
#endif
    int seq, call;
    rng_state = seed * 0x9E3779B97F4A7C15u + 1u;
    for (seq = 0; seq < sequences; ++seq) {
        Model m;
        void *c;
        const char *name = pick(4) == 0 ? "%s%n%s%n#" : "fuzz";
        int warned = 0; /* the layer's step warning: once per instance, kept over reset and restored states */
        fresh(&m);
        n_held = 0;
        blob_size = 0;
        call = -1;
        if (pick(20) == 0) { /* a wrong token: refused, with a message that holds it */
            long before = logged_errors;
            c = api.instantiate(name, "{%s%n-not-the-token}");
            if (c || logged_errors == before) fail_at(seed, seq, call, "instantiate with a wrong token", 0, c != NULL);
            continue;
        }
        c = api.instantiate(name, token());
        if (!c) fail_at(seed, seq, call, "instantiate", 0, 3);
        for (call = 0; call < calls; ++call) {
            int op = pick(100);
            int p = m.phase;
            /* weighted towards the legal path: recover from Error, initialize, step */
            if (p == ERR && pick(2)) op = pick(2) && n_held > 0 ? 83 : 74;
            else if (p == INST && pick(3) == 0) op = pick(2) ? 0 : 6;
            else if (p == INIT && pick(3) == 0) op = 14;
            if (op < 6) { /* setup + enter initialization */
                double t0s[4] = {0.0, 0.25, 1000.0, NAN};
                double t0 = t0s[pick(4)];
                int ok = p == INST && !isnan(t0);
                EXPECT("enter initialization", ok ? 0 : 3, api.setup(c, t0));
                if (ok) m.phase = INIT, m.time = t0;
            } else if (op < 14) { /* a parameter, good or bad */
                int k = pick(N_PARAMS), bad = pick(4) == 0, iv;
                const char *text;
                double v = param_value(k, bad, &iv, &text);
                int ok = p == INST || p == INIT;
                if (text) {
                    /* a String longer than the buffer is refused by the set itself */
                    int refused = strlen(text) >= DOB_STRING_LENGTH;
                    EXPECT("set String parameter", ok && !refused ? 0 : 3, api.set_string(c, &PARAM_VR[k], 1, &text));
                    ok = ok && !refused;
                } else if (PARAM_INT[k]) {
                    EXPECT("set Integer parameter", ok ? 0 : 3, api.set_int(c, &PARAM_VR[k], 1, &iv));
                } else {
                    EXPECT("set Real parameter", ok ? 0 : 3, api.set_real(c, &PARAM_VR[k], 1, &v));
                }
                if (ok) {
                    m.bad_param[k] = bad;
                    if (k == K_SAMPLE_TIME && !bad) m.h_param = v;
#if PLANT
                    if (k == K_IMPACT_TYPE) m.impact_type = bad ? -1 : iv;
#endif
                }
            } else if (op < 19) { /* exit initialization */
                int ok = p == INIT && !any_bad(&m);
                EXPECT("exit initialization", ok ? 0 : 3, api.exit_init(c));
                if (ok) m.phase = STEP, m.h = m.h_param;
            } else if (op < 31) { /* inputs: mostly sane, sometimes NaN, Inf or absurd */
                int ok = p == INST || p == INIT || p == STEP;
#if PLANT
                int stop = pick(8) == 0;
                unsigned vr = VR_stop;
                EXPECT("set stop", ok ? 0 : 3, api.set_bool(c, &vr, 1, &stop));
#else
                double v[2] = {uniform(-5, 5), uniform(-0.5, 0.5)};
                int bad = pick(10) == 0;
                if (bad) {
                    double b[4] = {NAN, INFINITY, 2e6, -2e6};
                    v[pick(2)] = b[pick(4)]; /* +-2e6 is beyond both ranges (1e6 A, 1e3 m) */
                }
                EXPECT("set inputs", ok ? 0 : 3, api.set_real(c, vr_in, 2, v));
                if (ok) m.bad_input = bad;
#endif
            } else if (op < 34) {
#if PLANT
                /* the String parameter read back: inside its buffer */
                const char *text = NULL;
                unsigned vr = VR_impact_table;
                int ok = p == INIT || p == STEP || p == TERM || p == ERR || (version == 3 && p == INST), st;
                EXPECT("get String", get_status(&m, ok), st = api.get_string(c, &vr, 1, &text));
                if (st == 0 && (!text || strlen(text) >= DOB_STRING_LENGTH))
                    fail_at(seed, seq, call, "a string past its buffer", 0, 0);
#else
                int ack = pick(2), ok = p == INST || p == INIT || p == STEP;
                unsigned vr = VR_acknowledge;
                EXPECT("set acknowledge", ok ? 0 : 3, api.set_bool(c, &vr, 1, &ack));
#endif
            } else if (op < 58) { /* doStep */
                double hs[10] = {1, 8, 0, 2.45e-14, 0.5, 3.3, NAN, -1, 1e9, INFINITY};
                int j = pick(10);
                double h = m.h > 0 ? m.h : 0.000125;
                double H = j == 2 ? 1e-3 : (j == 3 ? 2.45e-14 : hs[j] * h);
                double t = pick(12) == 0 ? m.time + 0.01 : (pick(30) == 0 ? NAN : m.time);
                int ok = p == STEP && t == m.time && isfinite(H) && H >= 0 && H <= 1e6 * h && !m.bad_input;
                /* a step that is not a whole multiple of h: fmiWarning the first time */
                int odd = ok && H > 0 && fabs(H - floor(H / h + 0.5) * h) > 1e-6 * h;
                EXPECT("doStep", ok ? (odd && !warned ? 1 : 0) : 3, api.do_step(c, t, H));
                if (odd) warned = 1;
                if (ok) m.time = t + H;
            } else if (op < 68) { /* outputs: finite after every OK */
                double v[N_OUT_REAL];
                int b[N_OUT_BOOL], st;
                size_t i;
                int ok = p == INIT || p == STEP || p == TERM || p == ERR || (version == 3 && p == INST);
                EXPECT("get Real outputs", get_status(&m, ok), st = api.get_real(c, VR_OUT_REAL, N_OUT_REAL, v));
                for (i = 0; st == 0 && i < N_OUT_REAL; ++i)
                    if (!isfinite(v[i])) fail_at(seed, seq, call, "non-finite output after an OK status", 0, 0);
                p = m.phase;
                ok = p == INIT || p == STEP || p == TERM || p == ERR || (version == 3 && p == INST);
                EXPECT("get Boolean outputs", get_status(&m, ok), api.get_bool(c, VR_OUT_BOOL, N_OUT_BOOL, b));
#if !PLANT
                {
                    int n;
                    unsigned vi = VR_detection_count;
                    p = m.phase;
                    ok = p == INIT || p == STEP || p == TERM || p == ERR || (version == 3 && p == INST);
                    EXPECT("get Integer output", get_status(&m, ok), api.get_int(c, &vi, 1, &n));
                }
#endif
            } else if (op < 71) { /* bad references, wrong types, outputs set, NULL arrays */
                unsigned bad_vr = pick(2) ? 9999u : VR_SOME_BOOLEAN; /* unknown, or a Boolean read as Real */
                double v = 1.0;
                unsigned out = VR_OUT_REAL[0];
                switch (pick(3)) {
                case 0: EXPECT("get a bad reference", 3, api.get_real(c, &bad_vr, 1, &v)); break;
                case 1: EXPECT("set an output", 3, api.set_real(c, &out, 1, &v)); break;
                default: EXPECT("NULL values", 3, api.get_real(c, &out, 1, NULL)); break;
                }
            } else if (op < 74) {
                EXPECT("terminate", p == STEP ? 0 : 3, api.terminate(c));
                if (p == STEP) m.phase = TERM;
            } else if (op < 77) {
                EXPECT("reset", 0, api.reset(c));
                fresh(&m);
            } else if (op < 83) { /* get a state: new, or into a held one */
                if (n_held > 0 && pick(3) == 0) {
                    int k = pick(n_held);
                    EXPECT("get state into a held one", 0, api.get_state(c, &held[k].ptr));
                    held[k].m = m;
                } else if (n_held < MAX_HELD) {
                    void *s = NULL;
                    EXPECT("get state", 0, api.get_state(c, &s));
                    held[n_held].ptr = s, held[n_held].m = m, n_held++;
                }
            } else if (op < 88) { /* set a held state, a freed one, garbage, or a held one whose memory changed */
                int k;
                if (n_held > 0 && pick(5) == 0) {
                    /* the host's memory of a held state overwritten: checked as a serialized one is */
                    static Snapshot saved;
                    int st_;
                    k = pick(n_held);
                    memcpy(&saved, held[k].ptr, sizeof saved);
                    forge((unsigned char *)held[k].ptr);
                    n_forged++;
                    EITHER("set a forged held state", api.set_state(c, held[k].ptr));
                    if (st_ == 3) {
                        n_forged_refused++;
                        m.phase = ERR;
                        memcpy(held[k].ptr, &saved, sizeof saved);
                    } else {
                        /* accepted: what it restored is not predicted; probe, then reset (the probe's steps
                         * are whole multiples of the restored h: the layer's step warning stays unsaid) */
                        probe(c, (const Snapshot *)held[k].ptr, seed, seq, call);
                        memcpy(held[k].ptr, &saved, sizeof saved);
                        EXPECT("reset after a forged state", 0, api.reset(c));
                        fresh(&m);
                    }
                } else if (n_held > 0 && pick(4) != 0) {
                    k = pick(n_held);
                    EXPECT("set state", 0, api.set_state(c, held[k].ptr));
                    m = held[k].m;
                } else {
                    static char garbage[64];
                    EXPECT("set a garbage state", 3, api.set_state(c, pick(2) ? (void *)garbage : (void *)&n_held));
                }
            } else if (op < 92) { /* free a held state (NULLed), NULL, or garbage twice */
                if (n_held > 0 && pick(3) != 0) {
                    int k = pick(n_held);
                    void *s = held[k].ptr, *again = s;
                    EXPECT("free state", 0, api.free_state(c, &s));
                    if (s != NULL) fail_at(seed, seq, call, "freed state not NULLed", 0, 0);
                    EXPECT("free a freed state", 3, api.free_state(c, &again));
                    held[k] = held[--n_held];
                } else {
                    void *s = NULL;
                    EXPECT("free NULL", 0, api.free_state(c, &s));
                }
            } else if (op < 95) { /* serialize a held state */
                size_t n = 0;
                if (n_held > 0) {
                    int k = pick(n_held);
                    EXPECT("serialized size", 0, api.ser_size(c, held[k].ptr, &n));
                    if (n != sizeof(Snapshot)) fail_at(seed, seq, call, "serialized size", 0, (int)n);
                    EXPECT("serialize", 0, api.serialize(c, held[k].ptr, blob, n));
                    blob_size = n, blob_model = held[k].m;
                }
            } else if (op < 98) { /* deserialize: intact, corrupted, truncated, or forged and resealed */
                if (blob_size > 0 && n_held < MAX_HELD) {
                    int how = pick(5);
                    void *s = NULL;
                    static unsigned char copy[sizeof(Snapshot)];
                    memcpy(copy, blob, blob_size);
                    if (how == 1) copy[pick((int)blob_size)] ^= (unsigned char)(1u << pick(8));
                    if (how >= 3) {
                        int st_;
                        forge(copy);
                        reseal(copy);
                        n_forged++;
                        EITHER("deserialize a forged state", api.deserialize(c, copy, blob_size, &s));
                        if (st_ == 3) {
                            n_forged_refused++;
                            m.phase = ERR;
                            continue;
                        }
                        /* accepted: what it restores is not predicted; set, probe, free it, reset */
                        EITHER("set a forged state that deserialized", api.set_state(c, s));
                        if (st_ == 3) fail_at(seed, seq, call, "set refused what deserialize accepted", 0, 3);
                        probe(c, (const Snapshot *)(const void *)copy, seed, seq, call);
                        EXPECT("free a forged state", 0, api.free_state(c, &s));
                        EXPECT("reset after a forged state", 0, api.reset(c));
                        fresh(&m);
                        continue;
                    }
                    EXPECT("deserialize", how == 0 ? 0 : 3,
                           api.deserialize(c, copy, how == 2 ? blob_size - 1 - (size_t)pick(8) : blob_size, &s));
                    if (how == 0) held[n_held].ptr = s, held[n_held].m = blob_model, n_held++;
                }
            } else if (op < 99) {
                const char *cats[1] = {pick(2) ? "logEvents" : "%s-no-such-category"};
                int known = cats[0][0] == 'l';
                EXPECT("set debug logging", known ? 0 : 3, api.debug(c, pick(2), 1, cats));
            } else {
                EXPECT("unsupported function", 3, api.unsupported(c));
            }
        }
        api.free_instance(c); /* frees its held states too */
    }
    printf("fuzz: seed %llu, %d sequences, %ld calls: %ld ok, %ld error, %ld forged states (%ld refused), "
           "all as the oracle expected\n",
           (unsigned long long)seed, sequences, n_calls, n_ok, n_error, n_forged, n_forged_refused);
    return 0;
}

/* -------------------------------------------------------------------- forge */
/* A Snapshot member the forge mode can change: its path, place, kind (d double, i int32, l int64,
 * s bytes) and elements. */
typedef struct {
    const char *path;
    size_t offset;
    char kind;
    size_t count;
} Field;
#define FIELD(path, kind, type) {#path, offsetof(Snapshot, path), kind, sizeof(((Snapshot *)0)->path) / sizeof(type)}
#define D(path) FIELD(path, 'd', double)
#define I(path) FIELD(path, 'i', int32_t)
#define L(path) FIELD(path, 'l', int64_t)
#define S(path) FIELD(path, 's', char)

static const Field FIELDS[] = {
    I(phase), I(stop_time_defined), D(start_time), D(stop_time), D(time),
#if PLANT
    S(vars.impact_table), D(vars.position_true), D(vars.current_ref), I(vars.contact), D(vars.mass_stage),
    L(ms.n), D(ms.start_time), D(ms.z), D(ms.v), D(ms.integ), D(ms.noise), D(ms.stop_direction), I(ms.phase),
    I(ms.hits), I(ms.broken), I(ms.stopped), I(ms.rng.index), I(ms.rng.has_gauss_next), D(ms.rng.gauss_next),
    I(ms.n_table), D(ms.table_time), D(ms.table_force), I(ms.fwd.n_segments), D(ms.fwd.t), D(ms.kf), D(ms.h),
    D(ms.noise_a), I(ms.impact_on),
#else
    D(vars.force_collision), D(vars.current_ref), D(vars.position), I(vars.collision), D(vars.threshold),
    L(ms.n), I(ms.primed), D(ms.s1), D(ms.sv), D(ms.s2), D(ms.z_prev), L(ms.run_up), L(ms.run_lo), I(ms.latched),
    L(ms.detection_index), L(ms.detection_count), D(ms.start_time), D(ms.hx), D(ms.rbuf), I(ms.rpos),
    D(ms.statistic), I(ms.cutting), D(ms.cut_level), L(ms.cut_edge), I(ms.host_primed), D(ms.host_t),
    D(ms.host_cur), D(ms.host_pos), D(ms.alpha), D(ms.sample_time), L(ms.n_settle), I(ms.glr),
    I(ms.filter_window), D(ms.filter_norm), D(ms.shape), L(ms.n_required), D(ms.adapt_vprev), D(ms.adapt_sa),
    D(ms.adapt_info), D(ms.adapt_vec), D(ms.adapt_theta), D(ms.adapt_var), I(ms.adapt_quiet), I(ms.adapt),
    D(ms.adapt_lambda), D(ms.adapt_info0), D(ms.adapt_fvar),
#endif
};

/* "path" or "path[k]" = value into bytes; 0 if the path is not known. */
static int forge_field(unsigned char *bytes, const char *spec)
{
    char path[200];
    const char *eq = strchr(spec, '='), *value;
    size_t len, i, k = 0;
    char *bracket;
    if (!eq || (len = (size_t)(eq - spec)) >= sizeof path) return 0;
    memcpy(path, spec, len);
    path[len] = '\0';
    value = eq + 1;
    if ((bracket = strchr(path, '[')) != NULL) {
        k = (size_t)strtoul(bracket + 1, NULL, 10);
        *bracket = '\0';
    }
    for (i = 0; i < sizeof FIELDS / sizeof FIELDS[0]; ++i) {
        const Field *f = &FIELDS[i];
        if (strcmp(f->path, path) != 0) continue;
        if (f->kind == 's') {
            memset(bytes + f->offset, 'A', f->count); /* "fill": no NUL in the whole buffer */
            return 1;
        }
        if (k >= f->count) return 0;
        if (f->kind == 'd') {
            double x = strtod(value, NULL);
            memcpy(bytes + f->offset + k * sizeof x, &x, sizeof x);
        } else if (f->kind == 'i') {
            int32_t x = (int32_t)strtol(value, NULL, 10);
            memcpy(bytes + f->offset + k * sizeof x, &x, sizeof x);
        } else {
            int64_t x = (int64_t)strtoll(value, NULL, 10);
            memcpy(bytes + f->offset + k * sizeof x, &x, sizeof x);
        }
        return 1;
    }
    return 0;
}

/* An initialized instance after steps samples, or NULL. */
static void *stepped_instance(const char *params, int steps)
{
    void *c = api.instantiate("forge", token());
    double h = 0.0, t = 0.0;
    int k;
    unsigned vr = VR_sample_time;
    if (!c || api.setup(c, 0.0) || (params && strcmp(params, "-") != 0 && set_params(c, params)) || api.exit_init(c)
        || api.get_real(c, &vr, 1, &h))
        return NULL;
    for (k = 0; k < steps; ++k) {
        if (api.do_step(c, t, h)) return NULL;
        t = (double)(k + 1) * h;
    }
    return c;
}

static int run_forge(const char *params, int steps, int n_cases, char **cases)
{
    int i;
    for (i = 0; i < n_cases; ++i) {
        static unsigned char bytes[sizeof(Snapshot)];
        void *c = stepped_instance(params, steps), *s = NULL, *t = NULL;
        size_t n = 0;
        int st;
        if (!c || api.get_state(c, &s) || api.ser_size(c, s, &n) || n != sizeof bytes || api.serialize(c, s, bytes, n)) {
            fprintf(stderr, "driver: the run before the forging failed: %s\n", last_message);
            return 1;
        }
        if (!forge_field(bytes, cases[i])) {
            fprintf(stderr, "driver: no field %s\n", cases[i]);
            return 2;
        }
        reseal(bytes);
        last_message[0] = '\0';
        st = api.deserialize(c, bytes, n, &t);
        printf("%s\tdeserialize\t%d\t%s\n", cases[i], st, st ? last_message : "");
        api.free_instance(c);
        /* the same field changed in a held state's memory */
        c = stepped_instance(params, steps);
        s = NULL;
        if (!c || api.get_state(c, &s)) return 1;
        forge_field((unsigned char *)s, cases[i]);
        last_message[0] = '\0';
        st = api.set_state(c, s);
        printf("%s\tset\t%d\t%s\n", cases[i], st, st ? last_message : "");
        api.free_instance(c);
    }
    return 0;
}

int main(int argc, char **argv)
{
#if !PLANT
    if (argc >= 6 && strcmp(argv[1], "trace") == 0) {
        load(argv[2], atoi(argv[3]));
        return run_trace(argv[4], argv[5], argc >= 7 ? argv[6] : NULL);
    }
#endif
    if (argc >= 7 && strcmp(argv[1], "fuzz") == 0) {
        load(argv[2], atoi(argv[3]));
        return run_fuzz(strtoull(argv[4], NULL, 10), atoi(argv[5]), atoi(argv[6]));
    }
    if (argc >= 6 && strcmp(argv[1], "forge") == 0) {
        load(argv[2], atoi(argv[3]));
        return run_forge(argv[4], atoi(argv[5]), argc - 6, argv + 6);
    }
    fprintf(stderr, "usage: driver trace LIB 2|3 IN OUT [PARAMS] | driver fuzz LIB 2|3 SEED SEQUENCES CALLS | "
                    "driver forge LIB 2|3 PARAMS|- STEPS FIELD=VALUE...\n");
    return 2;
}
