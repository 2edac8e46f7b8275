/* dobguard's own C host for the native CollisionEstimator FMU (tests only).
 *
 * Loads the FMU binary with dlopen into a process without Python and either
 *   trace <lib.so> <2|3> <in.bin> <out.bin>
 *       runs (current_ref, position) pairs of doubles through doStep(t, h),
 *       writes per sample force_disturbance, force_collision, velocity,
 *       collision, exceeding, detection_time, detection_count as doubles;
 *   fuzz <lib.so> <2|3> <seed> <sequences> <calls>
 *       plays seeded random FMI call sequences (legal and illegal calls, NaN
 *       and huge values, bad references, states freed, reused, corrupted) and
 *       checks each status against an oracle of the standard's state machine,
 *       that every reported Real output is finite after an OK status, and that
 *       every Error came with a logged message.  Exit 0 only if all held.
 *
 * Compiled by the tests against the FMU's own sources/variables.h (value
 * references, token, declared ranges) and the FMI headers of fmpy.
 */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2FunctionTypes.h"
#include "fmi3FunctionTypes.h"
#include "variables.h"

/* ------------------------------------------------------------------ loading */
static void *lib;
static int version;
static long logged_errors;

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
    if (status >= fmi2Error) logged_errors++;
    if (getenv("DRIVER_VERBOSE")) fprintf(stderr, "[%d] %s\n", (int)status, text);
}

static void logger3(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message)
{
    (void)env, (void)category;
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

/* FMI 2 */
static void *i2(const char *name, const char *token)
{
    return ((fmi2InstantiateTYPE *)sym("fmi2Instantiate"))(name, fmi2CoSimulation, token, "file:///nonexistent",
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
        name, token, "/nonexistent/", false, true, false, false, NULL, 0, NULL, logger3, NULL);
}
static void f3(void *c) { ((fmi3FreeInstanceTYPE *)sym("fmi3FreeInstance"))(c); }
static int s3(void *c, double t0) { return ((fmi3EnterInitializationModeTYPE *)sym("fmi3EnterInitializationMode"))(c, false, 0.0, t0, false, 0.0); }
static int x3(void *c) { return ((fmi3ExitInitializationModeTYPE *)sym("fmi3ExitInitializationMode"))(c); }
static int d3(void *c, double t, double h)
{
    bool a = true, b = true, e = true;
    double last = -1.0;
    int st = ((fmi3DoStepTYPE *)sym("fmi3DoStep"))(c, t, h, true, &a, &b, &e, &last);
    if (a || b || e || last == -1.0) {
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
    if (v == 2) {
        Api a = {i2, f2, s2, x2, d2, t2, r2, sr2, gr2, si2, gi2, sb2, gb2, gs2, ss2, fs2, zs2, se2, de2, db2, un2};
        api = a;
    } else {
        Api a = {i3, f3, s3, x3, d3, t3, r3, sr3, gr3, si3, gi3, sb3, gb3, gs3, ss3, fs3, zs3, se3, de3, db3, un3};
        api = a;
    }
}

static const char *token(void) { return version == 2 ? MODEL_TOKEN_FMI2 : MODEL_TOKEN_FMI3; }

/* -------------------------------------------------------------------- trace */
/* PARAMS file: lines "R <vr> <value>" or "I <vr> <value>", set before initialization ends */
static int set_params(void *c, const char *path)
{
    FILE *f = fopen(path, "r");
    char kind;
    unsigned vr;
    double value;
    if (!f) return 1;
    while (fscanf(f, " %c %u %lf", &kind, &vr, &value) == 3) {
        int iv = (int)value, st = kind == 'I' ? api.set_int(c, &vr, 1, &iv) : api.set_real(c, &vr, 1, &value);
        if (st) {
            fclose(f);
            return 1;
        }
    }
    fclose(f);
    return 0;
}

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

enum { INST, INIT, STEP, TERM, ERR };
#define N_PARAMS 5
static const unsigned PARAM_VR[N_PARAMS] = {VR_mass_total, VR_threshold, VR_consecutive, VR_sample_time, VR_cutoff};

/* What the oracle knows of an instance: enough to predict every status. */
typedef struct {
    int phase;
    double time, h_param, h;
    int bad_param[N_PARAMS];
    int bad_input;
} Model;

typedef struct {
    void *ptr;
    Model m;
} Held;

#define MAX_HELD 8
static Held held[MAX_HELD];
static int n_held;
static unsigned char blob[1 << 16];
static size_t blob_size;
static Model blob_model;
static long n_calls, n_ok, n_error;

static void fresh(Model *m)
{
    memset(m, 0, sizeof *m);
    m->phase = INST;
    m->h_param = 0.000125;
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

static int any_bad(const Model *m)
{
    int i;
    for (i = 0; i < N_PARAMS; ++i)
        if (m->bad_param[i]) return 1;
    return 0;
}

static int run_fuzz(uint64_t seed, int sequences, int calls)
{
    static const unsigned vr_out_real[4] = {VR_force_disturbance, VR_force_collision, VR_velocity, VR_detection_time};
    static const unsigned vr_in[2] = {VR_current_ref, VR_position};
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
                int k = pick(N_PARAMS), bad = pick(4) == 0, iv = 0;
                double v = 0.0;
                int ok = p == INST || p == INIT;
                switch (k) {
                case 0: { double b[4] = {NAN, -1.0, 1e308, INFINITY}; v = bad ? b[pick(4)] : uniform(200, 500); } break;
                case 1: { double b[2] = {NAN, -500.0}; v = bad ? b[pick(2)] : uniform(300, 600); } break;
                case 2: { int b[3] = {0, -3, 2000000}; iv = bad ? b[pick(3)] : 1 + pick(5); } break;
                case 3: { double b[4] = {0.0, -1.0, NAN, 2.0}; double g[2] = {0.000125, 0.00025}; v = bad ? b[pick(4)] : g[pick(2)]; } break;
                default: { double b[4] = {0.0, 1e7, NAN, 1e5}; v = bad ? b[pick(4)] : uniform(500, 3000); } break;
                }
                if (k == 2) EXPECT("set Integer parameter", ok ? 0 : 3, api.set_int(c, &PARAM_VR[k], 1, &iv));
                else EXPECT("set Real parameter", ok ? 0 : 3, api.set_real(c, &PARAM_VR[k], 1, &v));
                if (ok) {
                    m.bad_param[k] = bad;
                    if (k == 3 && !bad) m.h_param = v;
                }
            } else if (op < 19) { /* exit initialization */
                int ok = p == INIT && !any_bad(&m);
                EXPECT("exit initialization", ok ? 0 : 3, api.exit_init(c));
                if (ok) m.phase = STEP, m.h = m.h_param;
            } else if (op < 31) { /* inputs: mostly sane, sometimes NaN, Inf or absurd */
                double v[2] = {uniform(-5, 5), uniform(-0.5, 0.5)};
                int bad = pick(10) == 0, ok = p == INST || p == INIT || p == STEP;
                if (bad) {
                    double b[4] = {NAN, INFINITY, 2e6, -2e6};
                    v[pick(2)] = b[pick(4)]; /* +-2e6 is beyond both ranges (1e6 A, 1e3 m) */
                }
                EXPECT("set inputs", ok ? 0 : 3, api.set_real(c, vr_in, 2, v));
                if (ok) m.bad_input = bad;
            } else if (op < 34) {
                int ack = pick(2), ok = p == INST || p == INIT || p == STEP;
                unsigned vr = VR_acknowledge;
                EXPECT("set acknowledge", ok ? 0 : 3, api.set_bool(c, &vr, 1, &ack));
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
                double v[4];
                int b[2], n, st;
                unsigned vb[2] = {VR_collision, VR_exceeding}, vi = VR_detection_count;
                int ok = p == INIT || p == STEP || p == TERM || p == ERR || (version == 3 && p == INST);
                EXPECT("get Real outputs", ok ? 0 : 3, st = api.get_real(c, vr_out_real, 4, v));
                if (st == 0 && !(isfinite(v[0]) && isfinite(v[1]) && isfinite(v[2]) && isfinite(v[3])))
                    fail_at(seed, seq, call, "non-finite output after an OK status", 0, 0);
                p = m.phase;
                ok = p == INIT || p == STEP || p == TERM || p == ERR || (version == 3 && p == INST);
                EXPECT("get Boolean outputs", ok ? 0 : 3, api.get_bool(c, vb, 2, b));
                p = m.phase;
                ok = p == INIT || p == STEP || p == TERM || p == ERR || (version == 3 && p == INST);
                EXPECT("get Integer output", ok ? 0 : 3, api.get_int(c, &vi, 1, &n));
            } else if (op < 71) { /* bad references, wrong types, outputs set, NULL arrays */
                unsigned bad_vr = pick(2) ? 9999u : VR_acknowledge; /* unknown, or a Boolean read as Real */
                double v = 1.0;
                unsigned out = VR_force_collision;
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
            } else if (op < 88) { /* set a held state, a freed one, or garbage */
                int k;
                if (n_held > 0 && pick(4) != 0) {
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
                    if (n == 0 || n > sizeof blob) fail_at(seed, seq, call, "serialized size", 0, (int)n);
                    EXPECT("serialize", 0, api.serialize(c, held[k].ptr, blob, n));
                    blob_size = n, blob_model = held[k].m;
                }
            } else if (op < 98) { /* deserialize: intact, corrupted or truncated */
                if (blob_size > 0 && n_held < MAX_HELD) {
                    int how = pick(3);
                    void *s = NULL;
                    unsigned char copy[1 << 16];
                    memcpy(copy, blob, blob_size);
                    if (how == 1) copy[pick((int)blob_size)] ^= (unsigned char)(1u << pick(8));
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
    printf("fuzz: seed %llu, %d sequences, %ld calls: %ld ok, %ld error, all as the oracle expected\n",
           (unsigned long long)seed, sequences, n_calls, n_ok, n_error);
    return 0;
}

int main(int argc, char **argv)
{
    if (argc >= 6 && strcmp(argv[1], "trace") == 0) {
        load(argv[2], atoi(argv[3]));
        return run_trace(argv[4], argv[5], argc >= 7 ? argv[6] : NULL);
    }
    if (argc >= 7 && strcmp(argv[1], "fuzz") == 0) {
        load(argv[2], atoi(argv[3]));
        return run_fuzz(strtoull(argv[4], NULL, 10), atoi(argv[5]), atoi(argv[6]));
    }
    fprintf(stderr, "usage: driver trace LIB 2|3 IN OUT [PARAMS] | driver fuzz LIB 2|3 SEED SEQUENCES CALLS\n");
    return 2;
}
