/*
 * Backend of DAQP (the online QP solver the explicit tables are compared with): per tick and
 * loop one solve of the condensed QP of the tick's mode (daqp_problems.h) at the tick's
 * parameter, as benchmarks/daqp_c/harness.c does on the host: DAQP set up once per loop and mode
 * at theta = 0 (backend_init: factorisation of H, M = G R^-1, the workspace from malloc); per
 * solve f + F theta and w + S theta formed, DAQP's LDP updated (v and d) and solved from the
 * working set this mode's previous solve left (warm start; each loop and mode has its own
 * workspace, so a mode's solves run in the order of the ticks that use it, as the harness runs a
 * sequence of samples). The bracket holds the two products, the update and the solve.
 *
 * Result fields: "<mode> <exit flag> <iterations> <z[0..n_u) bits>..." (the IEEE bits of the
 * double solution's first move, whatever the exit flag).
 */
#include <stdlib.h>
#include <string.h>

#include "api.h"
#include "constants.h"
#include "utils.h"

#include "backend.h"
#include "daqp_problems.h"

#define MAX_PROBLEMS 16
#define MAX_THETA 16

typedef struct {
    const daqp_problem *p;
    DAQPProblem qp;
    DAQPWorkspace work;
    DAQPResult res;
} solver;

struct backend_job {
    const char *label;
    solver *s;
    double theta[MAX_THETA];
};

static DAQPSettings settings;
static solver solvers[MAX_PROBLEMS];
static backend_job jobs[2];

const char *backend_name(void)
{
    return "daqp-" DAQP_BENCH_VERSION;
}

const char *backend_info(void)
{
    return "warm start, one workspace per loop and mode";
}

static double *doubles(int count)
{
    return malloc((size_t)(count > 0 ? count : 1) * sizeof(double));
}

int backend_kind(void)
{
    return REPLAY_KIND_FIRST_MOVE;
}

int backend_init(int argc, char **argv)
{
    int k, i;
    (void)argc;
    (void)argv;
    if (daqp_n_problems > MAX_PROBLEMS) {
        return 1;
    }
    daqp_default_settings(&settings);
    settings.primal_tol = daqp_primal_tol;
    settings.dual_tol = daqp_dual_tol;
    for (k = 0; k < daqp_n_problems; ++k) {
        solver *s = &solvers[k];
        const daqp_problem *p = &daqp_problems[k];
        double *f = doubles(p->n), *bu = doubles(p->m), *bl = doubles(p->m);
        if (p->n_theta > MAX_THETA || f == NULL || bu == NULL || bl == NULL) {
            return 1;
        }
        s->p = p;
        for (i = 0; i < p->n; ++i) {
            f[i] = p->f[i];
        }
        for (i = 0; i < p->m; ++i) {
            bu[i] = p->w[i];
            bl[i] = -DAQP_INF;
        }
        memset(&s->qp, 0, sizeof s->qp);
        s->qp.n = p->n;
        s->qp.m = p->m;
        s->qp.ms = 0;
        s->qp.H = (c_float *)p->H; /* read only: DAQP never writes H or A */
        s->qp.f = f;
        s->qp.A = (c_float *)p->G;
        s->qp.bupper = bu;
        s->qp.blower = bl;
        s->qp.sense = NULL; /* every row an ordinary inequality */
        memset(&s->work, 0, sizeof s->work);
        s->work.settings = &settings;
        if (setup_daqp(&s->qp, &s->work, NULL) < 0) {
            return 1;
        }
        memset(&s->res, 0, sizeof s->res);
        s->res.x = doubles(p->n);
        s->res.lam = doubles(p->m);
        if (s->res.x == NULL || s->res.lam == NULL) {
            return 1;
        }
    }
    return 0;
}

static solver *find(const char *loop, int32_t mode)
{
    int k;
    for (k = 0; k < daqp_n_problems; ++k) {
        if (solvers[k].p->mode == mode && strcmp(solvers[k].p->loop, loop) == 0) {
            return &solvers[k];
        }
    }
    return NULL;
}

static int prepare(backend_job *job, const char *label, int32_t mode, const double *theta, int n_theta)
{
    solver *s = mode > 0 ? find(label, mode) : NULL;
    if (s == NULL || s->p->n_theta != n_theta) {
        return 0;
    }
    job->label = label;
    job->s = s;
    memcpy(job->theta, theta, (size_t)n_theta * sizeof(double));
    return 1;
}

int backend_jobs(const replay_tick *tick, backend_job **out)
{
    int n = 0;
    if (prepare(&jobs[n], "attitude", tick->mode_att, tick->theta_att, REPLAY_N_THETA_ATT)) {
        out[n] = &jobs[n];
        ++n;
    }
    if (prepare(&jobs[n], "altitude", tick->mode_alt, tick->theta_alt, REPLAY_N_THETA_ALT)) {
        out[n] = &jobs[n];
        ++n;
    }
    return n;
}

/* y = a + B x, B (rows x cols) row-major: the sums in the order of the host harness's affine(). */
static void affine(double *y, const double *a, const double *B, const double *x, int rows, int cols)
{
    int i, j;
    for (i = 0; i < rows; i++) {
        double s = a[i];
        for (j = 0; j < cols; j++) {
            s += B[i * cols + j] * x[j];
        }
        y[i] = s;
    }
}

void backend_run(backend_job *job)
{
    solver *s;
    int flag;
    if (job == NULL) {
        return;
    }
    s = job->s;
    affine(s->qp.f, s->p->f, s->p->F, job->theta, s->p->n, s->p->n_theta);
    affine(s->qp.bupper, s->p->w, s->p->S, job->theta, s->p->m, s->p->n_theta);
    flag = daqp_update_ldp(DAQP_UPDATE_v | DAQP_UPDATE_d, &s->work, &s->qp);
    if (flag < 0) {
        s->res.exitflag = flag;
        s->res.iter = 0;
        return;
    }
    daqp_solve(&s->res, &s->work);
}

const char *backend_label(const backend_job *job)
{
    return job->label;
}

char *backend_result(const backend_job *job, char *p)
{
    const solver *s = job->s;
    int j;
    p = fmt_int(p, s->p->mode);
    *p++ = ' ';
    p = fmt_int(p, s->res.exitflag);
    *p++ = ' ';
    p = fmt_int(p, s->res.iter);
    for (j = 0; j < s->p->n_u; ++j) {
        *p++ = ' ';
        p = fmt_double_bits(p, s->res.x[j]);
    }
    return p;
}
