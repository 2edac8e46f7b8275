/* A minimal FMI 2.0 co-simulation master in C: the native BallScrewAxis and
 * CollisionEstimator in one process without Python, connected as dobguard's
 * master (dobguard/bench/master.py) connects them, so its trace must equal the bench's.
 *
 *   cosim PLANT_LIB PLANT_GUID EST_LIB EST_GUID PARAMS STEPS H STOP_REACTION OUT
 *
 * PARAMS holds one start value a line, "<p|e> <R|I|B|S> <value reference> <value>"
 * (p: plant, e: estimator; a String value is the rest of the line).  The value
 * references of the connected and recorded variables come from the model
 * descriptions at compile time: -DP_REAL=..., -DP_BOOL=..., -DP_STOP=...,
 * -DE_IN=..., -DE_REAL=... (comma lists, in the master's column order).
 * OUT receives STEPS + 1 rows of 15 doubles: time, the 7 plant Reals, the 3
 * plant Booleans, the 4 estimator Reals, the alarm.  stdout: the loop's wall time.
 *
 * Communication at t_k = k h (never summed): read the plant, write the
 * estimator's inputs, read the estimator, record; wire the alarm to the
 * plant's stop (with STOP_REACTION); step both from t_k to t_k+1 (Jacobi).
 */
#define _POSIX_C_SOURCE 199309L
#include "dl.h"
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2FunctionTypes.h"

static const fmi2ValueReference p_real[] = {P_REAL}, p_bool[] = {P_BOOL}, p_stop[] = {P_STOP};
static const fmi2ValueReference e_in[] = {E_IN}, e_real[] = {E_REAL}, e_cut[] = {E_CUT};
#define N_PR (sizeof p_real / sizeof p_real[0])
#define N_PB (sizeof p_bool / sizeof p_bool[0])
#define N_ER (sizeof e_real / sizeof e_real[0])

typedef struct {
    void *lib;
    fmi2Component c;
    fmi2SetRealTYPE *set_real;
    fmi2GetRealTYPE *get_real;
    fmi2SetIntegerTYPE *set_integer;
    fmi2SetBooleanTYPE *set_boolean;
    fmi2GetBooleanTYPE *get_boolean;
    fmi2SetStringTYPE *set_string;
    fmi2DoStepTYPE *do_step;
    fmi2FreeInstanceTYPE *free_instance;
} Fmu;

static void die(const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vfprintf(stderr, fmt, ap);
    va_end(ap);
    fputc('\n', stderr);
    exit(2);
}

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...)
{
    char text[4096];
    va_list ap;
    (void)env, (void)category;
    va_start(ap, message);
    vsnprintf(text, sizeof text, message, ap);
    va_end(ap);
    if (status >= fmi2Warning) fprintf(stderr, "%s [%d]: %s\n", name, (int)status, text);
}

static fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};

static void *sym(void *lib, const char *name)
{
    void *p = dlsym(lib, name);
    if (!p) die("cosim: %s missing: %s", name, dlerror());
    return p;
}

static void load(Fmu *f, const char *path, const char *guid, const char *name)
{
    fmi2InstantiateTYPE *instantiate;
    f->lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!f->lib) die("cosim: %s", dlerror());
    instantiate = (fmi2InstantiateTYPE *)sym(f->lib, "fmi2Instantiate");
    f->set_real = (fmi2SetRealTYPE *)sym(f->lib, "fmi2SetReal");
    f->get_real = (fmi2GetRealTYPE *)sym(f->lib, "fmi2GetReal");
    f->set_integer = (fmi2SetIntegerTYPE *)sym(f->lib, "fmi2SetInteger");
    f->set_boolean = (fmi2SetBooleanTYPE *)sym(f->lib, "fmi2SetBoolean");
    f->get_boolean = (fmi2GetBooleanTYPE *)sym(f->lib, "fmi2GetBoolean");
    f->set_string = (fmi2SetStringTYPE *)sym(f->lib, "fmi2SetString");
    f->do_step = (fmi2DoStepTYPE *)sym(f->lib, "fmi2DoStep");
    f->free_instance = (fmi2FreeInstanceTYPE *)sym(f->lib, "fmi2FreeInstance");
    f->c = instantiate(name, fmi2CoSimulation, guid, "", &callbacks, fmi2False, fmi2False);
    if (!f->c) die("cosim: %s refused instantiation", name);
}

static void check(fmi2Status status, const char *what, double t)
{
    if (status > fmi2Warning) die("cosim: %s failed with status %d at t = %.17g", what, (int)status, t);
}

static void start(Fmu *f, double stop_time)
{
    check(((fmi2SetupExperimentTYPE *)sym(f->lib, "fmi2SetupExperiment"))(f->c, fmi2False, 0.0, 0.0, fmi2True,
                                                                          stop_time), "setupExperiment", 0.0);
    check(((fmi2EnterInitializationModeTYPE *)sym(f->lib, "fmi2EnterInitializationMode"))(f->c),
          "enterInitializationMode", 0.0);
}

/* "<p|e> <R|I|B|S> <vr> <value>" lines into the two FMUs (bounded line length). */
static void set_parameters(const char *path, Fmu *plant, Fmu *est)
{
    char line[2048];
    FILE *fh = fopen(path, "r");
    if (!fh) die("cosim: cannot open %s", path);
    while (fgets(line, sizeof line, fh)) {
        char who, type;
        unsigned vr;
        int used = 0;
        Fmu *f;
        fmi2ValueReference ref;
        size_t len = strlen(line);
        while (len && (line[len - 1] == '\n' || line[len - 1] == '\r')) line[--len] = '\0';
        if (len == 0) continue;
        if (sscanf(line, "%c %c %u %n", &who, &type, &vr, &used) != 3) die("cosim: bad line '%s'", line);
        f = who == 'p' ? plant : est;
        ref = vr;
        if (type == 'R') {
            double x = strtod(line + used, NULL);
            check(f->set_real(f->c, &ref, 1, &x), line, 0.0);
        } else if (type == 'I' || type == 'B') {
            int x = atoi(line + used);
            check(type == 'I' ? f->set_integer(f->c, &ref, 1, &x) : f->set_boolean(f->c, &ref, 1, &x), line, 0.0);
        } else {
            fmi2String x = line + used;
            check(f->set_string(f->c, &ref, 1, &x), line, 0.0);
        }
    }
    fclose(fh);
}

int main(int argc, char **argv)
{
    Fmu plant, est;
    long n, k;
    double h, row[1 + N_PR + N_PB + N_ER + 1], pr[N_PR], er[N_ER], elapsed;
    int stop_reaction, stop_state = 0, cut_state = 0, pb[N_PB];
    size_t i, j;
    FILE *out;
    double t0, t1;
    if (argc != 10) die("usage: cosim PLANT_LIB PLANT_GUID EST_LIB EST_GUID PARAMS STEPS H STOP_REACTION OUT");
    n = atol(argv[6]);
    h = strtod(argv[7], NULL);
    stop_reaction = atoi(argv[8]);
    load(&plant, argv[1], argv[2], "plant");
    load(&est, argv[3], argv[4], "estimator");
    start(&plant, (double)n * h);
    start(&est, (double)n * h);
    set_parameters(argv[5], &plant, &est);
    check(((fmi2ExitInitializationModeTYPE *)sym(plant.lib, "fmi2ExitInitializationMode"))(plant.c),
          "plant exitInitializationMode", 0.0);
    check(((fmi2ExitInitializationModeTYPE *)sym(est.lib, "fmi2ExitInitializationMode"))(est.c),
          "estimator exitInitializationMode", 0.0);
    out = fopen(argv[9], "wb");
    if (!out) die("cosim: cannot write %s", argv[9]);
    t0 = seconds_now();
    for (k = 0;; ++k) {
        double t = (double)k * h; /* t_k = t0 + k h, never summed */
        int alarm;
        check(plant.get_real(plant.c, p_real, N_PR, pr), "plant getReal", t);
        check(plant.get_boolean(plant.c, p_bool, N_PB, pb), "plant getBoolean", t);
        /* current_ref and position are the first two plant Reals */
        check(est.set_real(est.c, e_in, 2, pr), "estimator setReal", t);
        /* the NC's cutting signal (the plant's output), set when it changes, as the master does */
        if ((pb[I_CUT] != 0) != cut_state) {
            cut_state = pb[I_CUT] != 0;
            check(est.set_boolean(est.c, e_cut, 1, &cut_state), "estimator setBoolean", t);
        }
        check(est.get_real(est.c, e_real, N_ER, er), "estimator getReal", t);
        alarm = er[N_ER - 1] >= 0.0; /* detection_time: -1 while no alarm is latched */
        j = 0;
        row[j++] = t;
        for (i = 0; i < N_PR; ++i) row[j++] = pr[i];
        for (i = 0; i < N_PB; ++i) row[j++] = pb[i] ? 1.0 : 0.0;
        for (i = 0; i < N_ER; ++i) row[j++] = er[i];
        row[j++] = alarm;
        if (fwrite(row, sizeof row, 1, out) != 1) die("cosim: write failed");
        if (k == n) break;
        if (stop_reaction && alarm != stop_state) {
            stop_state = alarm;
            check(plant.set_boolean(plant.c, p_stop, 1, &stop_state), "plant setBoolean", t);
        }
        check(plant.do_step(plant.c, t, h, fmi2True), "plant doStep", t);
        check(est.do_step(est.c, t, h, fmi2True), "estimator doStep", t);
    }
    t1 = seconds_now();
    fclose(out);
    elapsed = t1 - t0;
    printf("%ld steps in %.6f s\n", n, elapsed);
    plant.free_instance(plant.c);
    est.free_instance(est.c);
    dlclose(plant.lib);
    dlclose(est.lib);
    return 0;
}
