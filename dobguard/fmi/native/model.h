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
#else
#define DOB_UNUSED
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

#endif
