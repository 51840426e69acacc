/*
 * The explicit first move of one controller of an exported table set, one sample after another,
 * for instruction counts (the counterpart of benchmarks/daqp_c/harness.c).
 *
 *   harness LOOP MODE SAMPLES OUT [--calibrate K] [--exhaustive]
 *
 * LOOP is 0 (attitude) or 1 (altitude); MODE the mode number. Compiled with the runtime
 * (runtime/uqh_empc.c) and the files of `uqh-empc export-c` (uqh_empc_tables.h and every
 * controller), in any of the runtime's precisions. Each sample's evaluation (uqh_empc_evaluate:
 * the checks, the normalisation, the symmetry maps, the tree walk, the list and the move) runs
 * between CALLGRIND_ZERO_STATS and CALLGRIND_DUMP_STATS, so that under
 * `valgrind --tool=callgrind --combine-dumps=yes` part k of the profile holds exactly that work's
 * cost; --calibrate K first runs K empty brackets (their cost is the bracket's overhead);
 * --exhaustive (a build with -DUQH_EMPC_MEASURE) sets uqh_empc_exhaustive for every sample. The
 * conversion of theta to the compute precision happens outside the bracket.
 *
 * Files (native byte order):
 *   SAMPLES  int32 N, n_theta, then float64 theta (N x n_theta), row-major;
 *   OUT      float64 (N x (n_u + 2)): du0 (NaN unless OK), the status (0 or the negated status)
 *            and the law index.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "uqh_empc.h"
#include "uqh_empc_tables.h"

#include "../callgrind_bracket.h"

static void die(const char *what, const char *name)
{
    fprintf(stderr, "harness: %s: %s\n", what, name);
    exit(2);
}

typedef struct {
    const uqh_empc_controller *c;
    uqh_empc_real du0[UQH_EMPC_MAX_OUTPUTS];
    int64_t law;
    int status;
} Eval;

/* One sample's work (theta == NULL: nothing, for the calibration brackets). */
static __attribute__((noinline)) void evaluate_sample(Eval *e, const uqh_empc_real *theta)
{
    if (theta == NULL) {
        return;
    }
    e->status = uqh_empc_evaluate(e->c, theta, e->du0, NULL, &e->law);
}

static __attribute__((noinline)) void bracketed(Eval *e, const uqh_empc_real *theta)
{
    CALLGRIND_ZERO_STATS;
    evaluate_sample(e, theta);
    CALLGRIND_DUMP_STATS;
}

int main(int argc, char **argv)
{
    int loop, mode, dims[2], i, j, calibrate = 0;
    FILE *fp;
    double *theta, *out;
    uqh_empc_real t[UQH_EMPC_MAX_THETA];
    Eval e;
    if (argc < 5) {
        die("usage", "harness LOOP MODE SAMPLES OUT [--calibrate K] [--exhaustive]");
    }
    loop = atoi(argv[1]);
    mode = atoi(argv[2]);
    for (i = 5; i < argc; ++i) {
        if (strcmp(argv[i], "--calibrate") == 0 && i + 1 < argc) {
            calibrate = atoi(argv[++i]);
#ifdef UQH_EMPC_MEASURE
        } else if (strcmp(argv[i], "--exhaustive") == 0) {
            uqh_empc_exhaustive = 1;
#endif
        } else {
            die("unknown option", argv[i]);
        }
    }
    if (loop == 0 && mode >= 1 && mode <= UQH_EMPC_N_ATTITUDE_MODES) {
        e.c = uqh_empc_attitude[mode - 1];
    } else if (loop == 1 && mode >= 1 && mode <= UQH_EMPC_N_ALTITUDE_MODES) {
        e.c = uqh_empc_altitude[mode - 1];
    } else {
        die("no such controller", argv[2]);
    }
    if (e.c == NULL || uqh_empc_check(e.c) != UQH_EMPC_STATUS_OK) {
        die("the controller's descriptor fails uqh_empc_check", argv[2]);
    }
    fp = fopen(argv[3], "rb");
    if (fp == NULL || fread(dims, sizeof(int), 2, fp) != 2 || dims[1] != e.c->n_theta) {
        die("cannot read samples (or another n_theta)", argv[3]);
    }
    theta = malloc((size_t)dims[0] * (size_t)dims[1] * sizeof(double) + 1);
    out = malloc((size_t)dims[0] * (size_t)(e.c->n_u + 2) * sizeof(double) + 1);
    if (theta == NULL || out == NULL ||
        fread(theta, sizeof(double), (size_t)dims[0] * (size_t)dims[1], fp) != (size_t)dims[0] * (size_t)dims[1]) {
        die("cannot read samples", argv[3]);
    }
    fclose(fp);
    for (i = 0; i < calibrate; ++i) {
        bracketed(&e, NULL);
    }
    for (i = 0; i < dims[0]; ++i) {
        double *o = out + (size_t)i * (size_t)(e.c->n_u + 2);
        for (j = 0; j < dims[1]; ++j) {
            t[j] = (uqh_empc_real)theta[(size_t)i * (size_t)dims[1] + (size_t)j];
        }
        e.law = -1;
        bracketed(&e, t);
        for (j = 0; j < e.c->n_u; ++j) {
            volatile double zero = 0.0;
            o[j] = e.status == 0 ? (double)e.du0[j] : zero / zero;
        }
        o[e.c->n_u] = (double)e.status;
        o[e.c->n_u + 1] = e.status == 0 ? (double)e.law : -1.0;
    }
    fp = fopen(argv[4], "wb");
    if (fp == NULL || fwrite(out, sizeof(double), (size_t)dims[0] * (size_t)(e.c->n_u + 2), fp) !=
                          (size_t)dims[0] * (size_t)(e.c->n_u + 2)) {
        die("cannot write", argv[4]);
    }
    fclose(fp);
    free(theta);
    free(out);
    return 0;
}
