/*
 * Native kernels of the mpt solver (called from Python through ctypes).
 *
 * Conventions: dense row-major arrays of doubles, no allocation (the caller
 * passes work arrays sized by the *_work_* functions), no global state.
 * Parameters are the normalised ones (the box is [-1, 1]^n).
 */
#ifndef MPT_KERNELS_H
#define MPT_KERNELS_H

#include <stddef.h>

/* ---- LP: maximise c'x s.t. A x <= b from a feasible x ---- */
enum { LP_OPTIMAL = 0, LP_UNBOUNDED = 1, LP_ABOVE = 2, LP_MAXITER = 3 };

size_t lp_work_doubles(int m, int n);
size_t lp_work_ints(int m, int n);
int lp_maximise(int m, int n, const double *A, const double *b, const double *c, const unsigned char *skip,
                double *x, double stop_above, int max_iter, double *obj, int *iterations, double *dwork, int *iwork);

/* ---- mpQP in dual (least-distance) form ----
 * With H = R'R and M = G R^-1, an active set AS factorises as M_AS = L Q (Gram-Schmidt).  With
 * W = L^-1 D_AS, everything is affine in theta = [theta; 1]:
 *   lambda_AS = -(L')^-1 W theta,   mu_i = (D_i - (Q M_i')' W) theta,
 *   u = Q' W theta,                 z = (Zf + R^-1 Q' W) theta.
 */
typedef struct {
    int m;                /* constraint rows */
    int n;                /* free normalised parameters */
    int nz;               /* decision variables */
    const double *M;      /* m x nz  G R^-1 (H = R'R): the dual rows */
    const double *Mnorm;  /* m      their norms */
    const double *D;      /* m x (n+1)  rhs law d = w + S theta + G H^-1 (f + F theta) */
    const double *Rinv;   /* nz x nz  R^-1 (upper triangular) */
    const double *Zf;     /* nz x (n+1)  unconstrained optimiser law */
    const double *dnorm;  /* m   norms of the rows of D (scale references) */
    double tol_zero;      /* constant-row test, relative to the row's scale */
    double tol_licq;      /* relative residual of an active dual row against the others */
    double tol_radius;    /* full-dimensional when the Chebyshev radius >= this */
    double tol_feas;      /* empty when the Chebyshev radius < -this */
    double tol_red;       /* redundancy level */
    double tol_dup;       /* identical normalised rows */
    int max_lp_iter;
} mpt_problem;

enum {
    EVAL_FULL = 0,   /* optimal active set with a full-dimensional region */
    EVAL_LOWER = 1,  /* non-empty region of lower dimension */
    EVAL_EMPTY = 2,  /* empty region (the active set is never optimal) */
    EVAL_LICQ = 3,   /* active rows linearly dependent */
    EVAL_WEAK = 4,   /* an identically-zero multiplier or slack: rejected by the lexicographic rule */
    EVAL_LPFAIL = 5  /* an LP hit its iteration limit */
};

enum { EVAL_MINIMAL = 1 };  /* flags: remove redundant half-spaces of full regions */

/* statistics accumulated by the batch evaluation */
enum { STAT_LP = 0, STAT_LP_ITER = 1, STAT_LP_FAIL = 2, STAT_COUNT = 4 };

size_t mpt_work_doubles(int m, int n, int nz);
size_t mpt_work_ints(int m, int n, int nz);

/* Per candidate c (strides: R = m + 2n rows, n1 = n + 1):
 *   rows[c][0..n_rows[c]) the half-spaces [a, b] (minimal with EVAL_MINIMAL), row_ids their sources,
 *   witness[c][q] (optional) a point just beyond facet q and inside the other half-spaces,
 *   lams[c] the multiplier law (|AS| x n1), zs[c] the optimiser law (nz x n1),
 *   aux[c][0..n_aux[c]): for FULL, constraint rows identical to a kept facet (also crossed by the walk);
 *   for WEAK, the identically-zero rows whose lexicographic sign rejects the set (toggled by the walk);
 *   for LICQ, the rows of the linear dependency found (the walk removes one of them). */
int mpt_evaluate_batch(const mpt_problem *P, int n_cand, const int *offsets, const int *indices, int flags,
                       int *status, double *centres, double *radii, int *n_rows, int *row_ids, double *rows,
                       double *witness, double *lams, double *zs, int *n_aux, int *aux, double *dwork, int *iwork,
                       long long *stats);

/* ---- point location over a list of polytopes (rows of region r in offsets[r]..offsets[r+1]) ----
 * first[p]: lowest region with every row a'x <= b + tol_out (-1 if none);
 * inner[p]: number of regions with every row a'x <= b - tol_in (strict interior, for overlap checks). */
void mpt_locate(int n, long long n_regions, const long long *offsets, const double *A, const double *b,
                long long n_points, const double *X, double tol_out, double tol_in, int *first, int *inner);

#endif
