/* A co-simulation master's step loop in C, over FMUs that FMPy has loaded and initialized.
 *
 * The loop of dobguard.fmi.hostloop (its docstring has the scheme): at each communication point
 * t_k = t0 + k h (never summed) every FMU whose point it is has its outputs read, every connection
 * is copied from its source's buffer to its target's inputs, and every such FMU steps from t_k by
 * its own H = every * h (Jacobi); the row of t_k records every output.  The same FMI calls in the
 * same order as the Python loop it replaces, so the rows are the same bits; it only saves the
 * interpreter's time between the calls (a few microseconds a step).
 *
 * No global state: everything is in the caller's structures.  Every buffer is the caller's, sized
 * by the counts it passes.
 */
#include <stddef.h>
#include <stdint.h>
#include <stdbool.h>

#if defined(__GNUC__) || defined(__clang__)
#define HL_EXPORT __attribute__((visibility("default")))
#else
#define HL_EXPORT
#endif

/* The FMI 2.0 and 3.0 co-simulation calls the loop makes (the standards' signatures). */
typedef int (*Fmi2GetReal)(void *, const unsigned *, size_t, double *);
typedef int (*Fmi2GetInteger)(void *, const unsigned *, size_t, int32_t *);
typedef int (*Fmi2GetBoolean)(void *, const unsigned *, size_t, int *);
typedef int (*Fmi2SetReal)(void *, const unsigned *, size_t, const double *);
typedef int (*Fmi2SetInteger)(void *, const unsigned *, size_t, const int32_t *);
typedef int (*Fmi2SetBoolean)(void *, const unsigned *, size_t, const int *);
typedef int (*Fmi2DoStep)(void *, double, double, int);
typedef int (*Fmi3GetFloat64)(void *, const unsigned *, size_t, double *, size_t);
typedef int (*Fmi3GetInt32)(void *, const unsigned *, size_t, int32_t *, size_t);
typedef int (*Fmi3GetBoolean)(void *, const unsigned *, size_t, bool *, size_t);
typedef int (*Fmi3SetFloat64)(void *, const unsigned *, size_t, const double *, size_t);
typedef int (*Fmi3SetInt32)(void *, const unsigned *, size_t, const int32_t *, size_t);
typedef int (*Fmi3SetBoolean)(void *, const unsigned *, size_t, const bool *, size_t);
typedef int (*Fmi3DoStep)(void *, double, double, bool, bool *, bool *, bool *, double *);

#define HL_MAX_VARS 256

/* The calls as the caller passes them: one function pointer type, cast to each call's own. */
typedef void (*HlFunc)(void);

/* One FMU as the loop sees it; the caller fills every field (ctypes mirrors this layout). */
typedef struct {
    void *instance;
    int32_t fmi_version;   /* 2 or 3 */
    int32_t every;         /* its communication step is every * h; its points are k % every == 0 */
    HlFunc get_real, get_integer, get_boolean, set_real, set_integer, set_boolean, do_step;
    /* outputs read at its points, by type (value references) */
    int32_t n_real, n_integer, n_boolean;
    const unsigned *vr_real, *vr_integer, *vr_boolean;
    /* inputs set at its points, by type: value references and where each value comes from,
     * (source FMU, index among the source's outputs of that type) */
    int32_t n_in_real, n_in_integer, n_in_boolean;
    const unsigned *vr_in_real, *vr_in_integer, *vr_in_boolean;
    const int32_t *src_real_fmu, *src_real_index, *src_integer_fmu, *src_integer_index, *src_boolean_fmu,
        *src_boolean_index;
    /* the buffers: the outputs as last read (Booleans as 0/1) */
    double *real;
    int32_t *integer;
    int32_t *boolean;
} HlFmu;

/* Read the outputs of one FMU into its buffers: the status of the first call that is not OK. */
static int hl_read(HlFmu *f)
{
    int st = 0, i;
    if (f->fmi_version == 3) {
        bool b[HL_MAX_VARS];
        if (f->n_real > 0 && (st = ((Fmi3GetFloat64)f->get_real)(f->instance, f->vr_real, (size_t)f->n_real, f->real,
                                                                  (size_t)f->n_real)) > 1)
            return st;
        if (f->n_integer > 0 && (st = ((Fmi3GetInt32)f->get_integer)(f->instance, f->vr_integer, (size_t)f->n_integer,
                                                                     f->integer, (size_t)f->n_integer)) > 1)
            return st;
        if (f->n_boolean > 0) {
            if ((st = ((Fmi3GetBoolean)f->get_boolean)(f->instance, f->vr_boolean, (size_t)f->n_boolean, b,
                                                       (size_t)f->n_boolean)) > 1)
                return st;
            for (i = 0; i < f->n_boolean; ++i) f->boolean[i] = b[i] ? 1 : 0;
        }
        return 0;
    }
    if (f->n_real > 0 && (st = ((Fmi2GetReal)f->get_real)(f->instance, f->vr_real, (size_t)f->n_real, f->real)) > 1)
        return st;
    if (f->n_integer > 0
        && (st = ((Fmi2GetInteger)f->get_integer)(f->instance, f->vr_integer, (size_t)f->n_integer, f->integer)) > 1)
        return st;
    if (f->n_boolean > 0) {
        int b[HL_MAX_VARS];
        if ((st = ((Fmi2GetBoolean)f->get_boolean)(f->instance, f->vr_boolean, (size_t)f->n_boolean, b)) > 1)
            return st;
        for (i = 0; i < f->n_boolean; ++i) f->boolean[i] = b[i] ? 1 : 0;
    }
    return 0;
}

/* Set the inputs of one FMU from its sources' buffers: Booleans, Integers, Reals. */
static int hl_write(HlFmu *f, HlFmu *all)
{
    double r[HL_MAX_VARS];
    int32_t z[HL_MAX_VARS];
    int i, st;
    for (i = 0; i < f->n_in_real; ++i) r[i] = all[f->src_real_fmu[i]].real[f->src_real_index[i]];
    for (i = 0; i < f->n_in_integer; ++i) z[i] = all[f->src_integer_fmu[i]].integer[f->src_integer_index[i]];
    if (f->n_in_boolean > 0) {
        if (f->fmi_version == 3) {
            bool b[HL_MAX_VARS];
            for (i = 0; i < f->n_in_boolean; ++i) b[i] = all[f->src_boolean_fmu[i]].boolean[f->src_boolean_index[i]] != 0;
            if ((st = ((Fmi3SetBoolean)f->set_boolean)(f->instance, f->vr_in_boolean, (size_t)f->n_in_boolean, b,
                                                       (size_t)f->n_in_boolean)) > 1)
                return st;
        } else {
            int b[HL_MAX_VARS];
            for (i = 0; i < f->n_in_boolean; ++i) b[i] = all[f->src_boolean_fmu[i]].boolean[f->src_boolean_index[i]] != 0;
            if ((st = ((Fmi2SetBoolean)f->set_boolean)(f->instance, f->vr_in_boolean, (size_t)f->n_in_boolean, b)) > 1)
                return st;
        }
    }
    if (f->n_in_integer > 0) {
        st = f->fmi_version == 3 ? ((Fmi3SetInt32)f->set_integer)(f->instance, f->vr_in_integer,
                                                                  (size_t)f->n_in_integer, z, (size_t)f->n_in_integer)
                                 : ((Fmi2SetInteger)f->set_integer)(f->instance, f->vr_in_integer,
                                                                   (size_t)f->n_in_integer, z);
        if (st > 1) return st;
    }
    if (f->n_in_real > 0) {
        st = f->fmi_version == 3
                 ? ((Fmi3SetFloat64)f->set_real)(f->instance, f->vr_in_real, (size_t)f->n_in_real, r, (size_t)f->n_in_real)
                 : ((Fmi2SetReal)f->set_real)(f->instance, f->vr_in_real, (size_t)f->n_in_real, r);
        if (st > 1) return st;
    }
    return 0;
}

static int hl_step(HlFmu *f, double t, double H)
{
    if (f->fmi_version == 3) {
        bool event = false, terminate = false, early = false;
        double last = t;
        return ((Fmi3DoStep)f->do_step)(f->instance, t, H, true, &event, &terminate, &early, &last);
    }
    return ((Fmi2DoStep)f->do_step)(f->instance, t, H, 1);
}

/* Checks the caller's counts against the fixed buffers; 0 if they fit. */
HL_EXPORT int hl_check(const HlFmu *fmus, int32_t n_fmus)
{
    int32_t i, j;
    for (i = 0; i < n_fmus; ++i) {
        const HlFmu *f = &fmus[i];
        if (f->n_real < 0 || f->n_real > HL_MAX_VARS || f->n_integer < 0 || f->n_integer > HL_MAX_VARS
            || f->n_boolean < 0 || f->n_boolean > HL_MAX_VARS || f->n_in_real < 0 || f->n_in_real > HL_MAX_VARS
            || f->n_in_boolean < 0 || f->n_in_boolean > HL_MAX_VARS || f->n_in_integer < 0
            || f->n_in_integer > HL_MAX_VARS || f->every < 1
            || (f->fmi_version != 2 && f->fmi_version != 3))
            return 1;
        for (j = 0; j < f->n_in_real; ++j)
            if (f->src_real_fmu[j] < 0 || f->src_real_fmu[j] >= n_fmus || f->src_real_index[j] < 0
                || f->src_real_index[j] >= fmus[f->src_real_fmu[j]].n_real)
                return 1;
        for (j = 0; j < f->n_in_boolean; ++j)
            if (f->src_boolean_fmu[j] < 0 || f->src_boolean_fmu[j] >= n_fmus || f->src_boolean_index[j] < 0
                || f->src_boolean_index[j] >= fmus[f->src_boolean_fmu[j]].n_boolean)
                return 1;
        for (j = 0; j < f->n_in_integer; ++j)
            if (f->src_integer_fmu[j] < 0 || f->src_integer_fmu[j] >= n_fmus || f->src_integer_index[j] < 0
                || f->src_integer_index[j] >= fmus[f->src_integer_fmu[j]].n_integer)
                return 1;
    }
    return 0;
}

/* Points k = k_begin .. k_end - 1 of a run of n steps (t_k = t0 + k h): at each, read the outputs of
 * every FMU whose point it is, write the row (time, then every FMU's Reals, Integers, Booleans in
 * order, as doubles; an FMU between its points repeats its last outputs), and, for k < n, set their
 * inputs and step them.  Rows go to rows[(k - k_begin) * width ...].  Returns 0, or the failing
 * call's status with *failed_fmu (its index), *failed_k and *failed_call (0 read, 1 write, 2 step). */
HL_EXPORT int hl_run(HlFmu *fmus, int32_t n_fmus, int64_t k_begin, int64_t k_end, int64_t n, double t0, double h,
                     double *rows, int64_t width, int32_t *failed_fmu, int64_t *failed_k, int32_t *failed_call)
{
    int64_t k;
    int32_t i, j;
    for (k = k_begin; k < k_end; ++k) {
        const double t = t0 + (double)k * h;
        double *row = rows + (k - k_begin) * width;
        int64_t c = 0;
        int st;
        for (i = 0; i < n_fmus; ++i) {
            if (k % fmus[i].every != 0) continue;
            if ((st = hl_read(&fmus[i])) > 1) {
                *failed_fmu = i, *failed_k = k, *failed_call = 0;
                return st;
            }
        }
        row[c++] = t;
        for (i = 0; i < n_fmus; ++i) {
            const HlFmu *f = &fmus[i];
            for (j = 0; j < f->n_real; ++j) row[c++] = f->real[j];
            for (j = 0; j < f->n_integer; ++j) row[c++] = (double)f->integer[j];
            for (j = 0; j < f->n_boolean; ++j) row[c++] = (double)f->boolean[j];
        }
        if (k == n) break;
        for (i = 0; i < n_fmus; ++i) {
            if (k % fmus[i].every != 0) continue;
            if ((st = hl_write(&fmus[i], fmus)) > 1) {
                *failed_fmu = i, *failed_k = k, *failed_call = 1;
                return st;
            }
        }
        for (i = 0; i < n_fmus; ++i) {
            if (k % fmus[i].every != 0) continue;
            if ((st = hl_step(&fmus[i], t, (double)fmus[i].every * h)) > 1) {
                *failed_fmu = i, *failed_k = k, *failed_call = 2;
                return st;
            }
        }
    }
    return 0;
}
