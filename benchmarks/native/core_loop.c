/* The C estimator core alone over a trace: samples per second (benchmarks/bench_native.py).
 * Usage: core_loop IN.bin REPEATS  (IN: (current_ref, position) pairs of doubles). */
#define _POSIX_C_SOURCE 200809L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "core.c"

int main(int argc, char **argv)
{
    FILE *in;
    long n, k, r, repeats;
    double *pairs, sum = 0.0, seconds;
    struct timespec t0, t1;
    ModelVars v;
    ModelState s;
    char msg[256];
    if (argc < 3 || !(in = fopen(argv[1], "rb"))) return 2;
    repeats = atol(argv[2]);
    fseek(in, 0, SEEK_END);
    n = ftell(in) / (long)(2 * sizeof(double));
    rewind(in);
    pairs = malloc((size_t)n * 2 * sizeof(double));
    if (!pairs || fread(pairs, 2 * sizeof(double), (size_t)n, in) != (size_t)n) return 2;
    model_vars_defaults(&v);
    if (model_init(&s, &v, 0.0, "", msg, sizeof msg)) return 1;
    {
        double h, t_0;
        int64_t next;
        model_timing(&s, &h, &t_0, &next); /* the FMU's grid: sample n at t0 + n*h */
        if (next != 0) return 1;
    }
    clock_gettime(CLOCK_MONOTONIC, &t0);
    for (r = 0; r < repeats; ++r) {
        for (k = 0; k < n; ++k) {
            v.current_ref = pairs[2 * k];
            v.position = pairs[2 * k + 1];
            model_step(&s, &v);
            sum += v.force_collision; /* keeps the loop from being optimized away */
        }
    }
    clock_gettime(CLOCK_MONOTONIC, &t1);
    seconds = (double)(t1.tv_sec - t0.tv_sec) + 1e-9 * (double)(t1.tv_nsec - t0.tv_nsec);
    printf("%.6e %.17g\n", (double)n * (double)repeats / seconds, sum);
    free(pairs);
    return 0;
}
