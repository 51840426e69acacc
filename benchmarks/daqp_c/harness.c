/*
 * DAQP's C solve of a parametric QP, one sample after another, for instruction counts.
 *
 *   harness PROBLEM SAMPLES OUT [--cold] [--calibrate K]
 *
 * The QP at a parameter theta is
 *
 *   minimise 1/2 z'Hz + (f + F theta)'z   subject to   G z <= w + S theta,
 *
 * every row one-sided (DAQP's general constraints, lower bound -DAQP_INF). DAQP is set up once
 * (at theta = 0; setup factorises H and forms M = G R^-1); per sample the harness forms
 * f + F theta and w + S theta, updates DAQP's LDP (v and d only, as daqp.Model.update does for
 * new f and bupper) and solves. By default the working set of the previous sample stays in
 * DAQP's workspace (warm start); with --cold it is emptied before each update.
 *
 * Each sample's work (the two matrix-vector products, the reset of a cold start, the update and
 * the solve) runs between CALLGRIND_ZERO_STATS and CALLGRIND_DUMP_STATS, so that under
 * `valgrind --tool=callgrind --combine-dumps=yes` part k of the profile (k = 1, 2, ...) holds
 * exactly that work's cost. --calibrate K first runs K empty brackets (the same call with
 * nothing to do), whose cost is the overhead of the bracket. The last part is written at exit.
 * Natively the client requests are a few no-op instructions; without valgrind's headers they
 * compile to nothing (unless -DHARNESS_REQUIRE_CALLGRIND, which makes that an error).
 *
 * Files (native byte order):
 *   PROBLEM  "UQHDAQP1", int32 n, m, n_theta, n_u, then float64 H (n x n), f (n),
 *            F (n x n_theta), G (m x n), w (m), S (m x n_theta), all row-major;
 *   SAMPLES  int32 N, n_theta, then float64 theta (N x n_theta), row-major;
 *   OUT      float64 (N x (n_u + 2)): z[0:n_u], DAQP's exit flag and its iteration count.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <math.h>

#include "api.h"
#include "constants.h"
#include "auxiliary.h"
#include "utils.h"

#include "../callgrind_bracket.h"

static void die(const char *what, const char *name){
    fprintf(stderr, "harness: %s: %s\n", what, name);
    exit(2);
}

static void read_exact(FILE *fp, void *buf, size_t size, size_t count, const char *name){
    if(fread(buf, size, count, fp) != count) die("file too short", name);
}

static double *read_doubles(FILE *fp, size_t count, const char *name){
    double *p = malloc((count ? count : 1)*sizeof(double));
    if(p == NULL) die("out of memory reading", name);
    read_exact(fp, p, sizeof(double), count, name);
    return p;
}

typedef struct{
    int n, m, n_theta, cold;
    const double *f0, *F, *w, *S;
    DAQPProblem qp;
    DAQPWorkspace work;
    DAQPResult res;
} Solver;

/* y = a + B x, B (rows x cols) row-major */
static void affine(double *y, const double *a, const double *B, const double *x, int rows, int cols){
    int i, j;
    for(i = 0; i < rows; i++){
        double s = a[i];
        for(j = 0; j < cols; j++) s += B[i*cols+j]*x[j];
        y[i] = s;
    }
}

/* One sample's work (theta == NULL: nothing, for the calibration brackets). */
static __attribute__((noinline)) void solve_sample(Solver *s, const double *theta){
    int flag;
    if(theta == NULL) return;
    affine(s->qp.f, s->f0, s->F, theta, s->n, s->n_theta);
    affine(s->qp.bupper, s->w, s->S, theta, s->m, s->n_theta);
    if(s->cold) daqp_deactivate_constraints(&s->work); /* empty working set */
    flag = daqp_update_ldp(DAQP_UPDATE_v | DAQP_UPDATE_d, &s->work, &s->qp);
    if(flag < 0){
        s->res.exitflag = flag;
        s->res.iter = 0;
        return;
    }
    daqp_solve(&s->res, &s->work);
}

/* One sample between the client requests. The bracket is one function, so what it adds to a
 * part (the call, solve_sample's test of theta and its return, the setup of the dump request:
 * 18 instructions with gcc 12 -O2) is the same for every call, and the calibration brackets
 * measure it. */
static __attribute__((noinline)) void bracketed(Solver *s, const double *theta){
    CALLGRIND_ZERO_STATS;
    solve_sample(s, theta);
    CALLGRIND_DUMP_STATS;
}

int main(int argc, char **argv){
    int n, m, n_theta, n_u, dims[4], sdims[2], i, j, cold = 0, calibrate = 0;
    char magic[8];
    FILE *fp;
    Solver s;
    DAQPSettings settings;

    if(argc < 4) die("usage", "harness PROBLEM SAMPLES OUT [--cold] [--calibrate K]");
    for(i = 4; i < argc; i++){
        if(strcmp(argv[i], "--cold") == 0) cold = 1;
        else if(strcmp(argv[i], "--calibrate") == 0 && i+1 < argc) calibrate = atoi(argv[++i]);
        else die("unknown argument", argv[i]);
    }

    /* Problem */
    if((fp = fopen(argv[1], "rb")) == NULL) die("cannot open", argv[1]);
    read_exact(fp, magic, 1, 8, argv[1]);
    if(memcmp(magic, "UQHDAQP1", 8) != 0) die("not a problem file", argv[1]);
    read_exact(fp, dims, sizeof(int), 4, argv[1]);
    n = dims[0]; m = dims[1]; n_theta = dims[2]; n_u = dims[3];
    if(n < 1 || m < 0 || n_theta < 0 || n_u < 1 || n_u > n) die("bad dimensions in", argv[1]);
    double *H = read_doubles(fp, (size_t)n*n, argv[1]);
    s.f0 = read_doubles(fp, n, argv[1]);
    s.F = read_doubles(fp, (size_t)n*n_theta, argv[1]);
    double *G = read_doubles(fp, (size_t)m*n, argv[1]);
    s.w = read_doubles(fp, m, argv[1]);
    s.S = read_doubles(fp, (size_t)m*n_theta, argv[1]);
    fclose(fp);

    /* Samples */
    if((fp = fopen(argv[2], "rb")) == NULL) die("cannot open", argv[2]);
    read_exact(fp, sdims, sizeof(int), 2, argv[2]);
    if(sdims[0] < 0 || sdims[1] != n_theta) die("samples do not match the problem", argv[2]);
    const int N = sdims[0];
    double *theta = read_doubles(fp, (size_t)N*n_theta, argv[2]);
    fclose(fp);
    double *out = malloc(((size_t)N*(n_u+2) + 1)*sizeof(double));
    if(out == NULL) die("out of memory for", argv[3]);

    /* DAQP, set up once at theta = 0 */
    s.n = n; s.m = m; s.n_theta = n_theta; s.cold = cold;
    double *f = malloc(n*sizeof(double)), *bu = malloc((m+1)*sizeof(double));
    double *bl = malloc((m+1)*sizeof(double)), *x = malloc(n*sizeof(double));
    double *lam = malloc((m+1)*sizeof(double));
    for(i = 0; i < n; i++) f[i] = s.f0[i];
    for(i = 0; i < m; i++){ bu[i] = s.w[i]; bl[i] = -DAQP_INF; }
    memset(&s.qp, 0, sizeof(s.qp));
    s.qp.n = n; s.qp.m = m; s.qp.ms = 0;
    s.qp.H = H; s.qp.f = f; s.qp.A = G; s.qp.bupper = bu; s.qp.blower = bl;
    s.qp.sense = NULL; /* all rows ordinary inequalities */
    daqp_default_settings(&settings);
    settings.primal_tol = 1e-12;
    settings.dual_tol = 1e-14;
    memset(&s.work, 0, sizeof(s.work));
    s.work.settings = &settings;
    if(setup_daqp(&s.qp, &s.work, NULL) < 0) die("DAQP setup failed for", argv[1]);
    memset(&s.res, 0, sizeof(s.res));
    s.res.x = x; s.res.lam = lam;

    for(i = -calibrate; i < N; i++){
        bracketed(&s, i < 0 ? NULL : theta + (size_t)i*n_theta);
        if(i < 0) continue;
        double *row = out + (size_t)i*(n_u+2);
        for(j = 0; j < n_u; j++) row[j] = s.res.exitflag > 0 ? x[j] : NAN;
        row[n_u] = s.res.exitflag;
        row[n_u+1] = s.res.iter;
    }

    if((fp = fopen(argv[3], "wb")) == NULL) die("cannot write", argv[3]);
    if(fwrite(out, sizeof(double), (size_t)N*(n_u+2), fp) != (size_t)N*(n_u+2)) die("cannot write", argv[3]);
    fclose(fp);
    s.work.settings = NULL; /* not heap memory */
    free_daqp_workspace(&s.work);
    free_daqp_ldp(&s.work);
    return 0;
}
