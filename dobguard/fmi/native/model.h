/* The contract between dobguard's shared FMI layer and a model core.
 *
 * A model is one C file (core.c beside its Python core) and its header core.h,
 * which includes the generated variables.h (ModelVars, VAR_INFO, defaults) and
 * defines a plain ModelState (no pointers: a state snapshot is a byte copy).
 * It provides, knowing nothing of FMI:
 *
 *   int  model_init(ModelState *s, ModelVars *v, double start_time,
 *                   const char *resource_dir, char *msg, size_t n);
 *        validate the parameters in v beyond their declared ranges (the
 *        layer has checked finiteness and ranges in table order), derive the
 *        constants, reset the run state, compute initial outputs;
 *        0 = ok, otherwise the reason is written into msg (n bytes).
 *   void model_step(ModelState *s, ModelVars *v);
 *        one sample with the inputs in v; writes the outputs into v; cannot fail.
 *   int  model_do_step(ModelState *s, ModelVars *v, double t, double H, int64_t count,
 *                      char *msg, size_t n);
 *        the count samples of the communication step [t, t+H) (the layer has
 *        counted the grid samples inside it and checked the inputs in v, which
 *        are the host's values at t); a model that holds its inputs runs
 *        model_step count times, one that reconstructs them between
 *        communication points keeps what it needs in its ModelState.
 *        1 = done, with a warning about the step written into msg (the layer
 *        says the first one of an instance, as fmiWarning); 0 = done.  A model
 *        whose core.h defines MODEL_HOLDS_INPUTS gets the layer's: model_step
 *        count times.
 *   void model_timing(const ModelState *s, double *h, double *t0, int64_t *n);
 *        sample time, time of sample 0 and index of the next sample: the
 *        next sample runs at t0 + n*h.
 *   int  model_check_state(const ModelState *s, const ModelVars *v, double start_time,
 *                          char *msg, size_t n);
 *        a state being restored (set or deserialized in Step Mode or
 *        Terminated; the layer has checked its own fields and the variables):
 *        0 if every field is one the model can produce from the parameters in
 *        v and start_time (derived constants re-derived, indices and counts
 *        within their arrays, counters non-negative, doubles finite, flags 0
 *        or 1), else the first field that is not, named in msg with the
 *        dob_check_* helpers below.  A state is input: a crafted one must not
 *        reach memory out of bounds or make a step run forever.
 *
 * core.h defines MODEL_STATE_LABEL ("estimator state", ...), the prefix of the
 * restore checks' messages, which the Python core's set_state writes alike.
 *
 * The whole native FMU is one translation unit (all.c includes every .c), so
 * everything but the FMI entry points is static: nothing else is exported.
 */
#ifndef DOBGUARD_MODEL_H
#define DOBGUARD_MODEL_H

#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#if defined(__GNUC__) || defined(__clang__)
#define DOB_UNUSED __attribute__((unused))
/* a per-sample helper the compiler should inline into its loops (an offline block's, a step's) */
#define DOB_INLINE static inline __attribute__((always_inline))
#else
#define DOB_UNUSED
#define DOB_INLINE static
#endif

typedef enum { VT_REAL = 0, VT_INTEGER = 1, VT_BOOLEAN = 2, VT_STRING = 3 } VarType;
/* Ends the generated lists of value references. */
#define END_OF_LIST 0xffffffffu
/* Bytes of a String variable in ModelVars, its terminating NUL included (a longer value is refused). */
#define DOB_STRING_LENGTH 1024
typedef enum { CA_PARAMETER = 0, CA_INPUT = 1, CA_OUTPUT = 2 } VarCausality;

/* One row of the generated variable table; the value reference is the index. */
typedef struct {
    const char *name;
    const char *unit;       /* "" where the table gives none */
    VarType type;
    VarCausality causality;
    size_t offset;          /* of the value in ModelVars: double, int32_t (Integer, Boolean) or char[] */
    int has_min, has_max;   /* declared range, inclusive */
    double min, max;
} VarInfo;

/* x as Python's repr() writes it for the values messages name: integers below
 * 1e16 as "2000.0", others as the shortest "%g" text that reads back as x. */
static DOB_UNUSED const char *dob_repr(double x, char buf[32])
{
    int p;
    if (x != x) return "nan";
    if (x > 1.7976931348623157e308) return "inf";
    if (x < -1.7976931348623157e308) return "-inf";
    if (x == floor(x) && fabs(x) < 1e16) {
        snprintf(buf, 32, "%.1f", x);
        return buf;
    }
    for (p = 1; p <= 17; ++p) {
        snprintf(buf, 32, "%.*g", p, x);
        if (strtod(buf, NULL) == x) break;
    }
    return buf;
}

#ifndef MODEL_STATE_LABEL /* core.h defines it; a host including variables.h alone gets this */
#define MODEL_STATE_LABEL "model state"
#endif

/* The restore checks: each writes "<label>: <field> ..." into msg and returns 1 when the field is
 * not one the model produces (the Python cores' set_state raise the same text). */
static DOB_UNUSED int dob_check_finite(char *msg, size_t n, const char *field, double x)
{
    char a[32];
    if (x - x == 0.0) return 0;
    snprintf(msg, n, "%s: %s = %s is not finite", MODEL_STATE_LABEL, field, dob_repr(x, a));
    return 1;
}

static DOB_UNUSED int dob_check_finite_array(char *msg, size_t n, const char *field, const double *x, int count)
{
    char a[32];
    int i;
    for (i = 0; i < count; ++i) {
        if (x[i] - x[i] == 0.0) continue;
        snprintf(msg, n, "%s: %s[%d] = %s is not finite", MODEL_STATE_LABEL, field, i, dob_repr(x[i], a));
        return 1;
    }
    return 0;
}

static DOB_UNUSED int dob_check_within(char *msg, size_t n, const char *field, int64_t x, int64_t lo, int64_t hi)
{
    if (lo <= x && x <= hi) return 0;
    snprintf(msg, n, "%s: %s = %lld is outside [%lld, %lld]", MODEL_STATE_LABEL, field, (long long)x,
             (long long)lo, (long long)hi);
    return 1;
}

/* A constant a model derives at initialization (model_check_state compares each with its
 * re-derivation): its name, place and size; ``real``: doubles, compared within a relative
 * tolerance where one is given, else every byte exactly. */
typedef struct {
    const char *name;
    size_t offset, size;
    int real;
} DobConstant;
#define DOB_REAL(type, f) {#f, offsetof(type, f), sizeof(((type *)0)->f), 1}
#define DOB_EXACT(type, f) {#f, offsetof(type, f), sizeof(((type *)0)->f), 0}

/* 0 if each constant of ``state`` is the one of ``derived`` (doubles within ``rtol`` where it is
 * above 0 and finite, all else byte for byte), else 1 naming the first that is not. */
static DOB_UNUSED int dob_check_constants(char *msg, size_t n, const void *state, const void *derived,
                                          const DobConstant *constants, size_t count, double rtol)
{
    size_t i, k;
    for (i = 0; i < count; ++i) {
        const DobConstant *c = &constants[i];
        const char *got = (const char *)state + c->offset, *want = (const char *)derived + c->offset;
        int failed = 0;
        if (!c->real || rtol <= 0.0) {
            failed = memcmp(got, want, c->size) != 0;
        } else {
            for (k = 0; k < c->size / sizeof(double) && !failed; ++k) {
                double x, y;
                memcpy(&x, got + k * sizeof(double), sizeof x);
                memcpy(&y, want + k * sizeof(double), sizeof y);
                /* finite and within the tolerance (an infinity would be within any relative one) */
                failed = !(x - x == 0.0 && fabs(x - y) <= rtol * (fabs(x) > fabs(y) ? fabs(x) : fabs(y)));
            }
        }
        if (failed) {
            snprintf(msg, n, "%s: constant '%s' is not the one its parameters give", MODEL_STATE_LABEL, c->name);
            return 1;
        }
    }
    return 0;
}

/* Most samples a restored counter may hold: sample times t0 + n*h stay exact integers times h. */
#define DOB_MAX_SAMPLE_INDEX 9007199254740992LL /* 2^53 */

#endif
