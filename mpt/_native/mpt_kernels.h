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
/* The same from a warm start: on entry iwork[0..*n_working) are rows tight at x (a vertex of a
 * previous solve), taken as the initial working set (dependent ones dropped); on exit *n_working and
 * iwork[0..*n_working) hold the final working set and dwork[0..2 n^2) its factors (Q, then L).
 * factors (optional, 2 n^2 doubles): those factors as a previous solve left them for the same
 * working set, which is then taken as is instead of being factorised again. */
int lp_maximise_warm(int m, int n, const double *A, const double *b, const double *c, const unsigned char *skip,
                     double *x, int *n_working, const double *factors, double stop_above, int max_iter, double *obj,
                     int *iterations, double *dwork, int *iwork);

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
    const double *H;      /* nz x nz  Hessian (primal KKT solve of the stored laws) */
    const double *G;      /* m x nz   constraint rows */
    const double *C;      /* nz x (n+1)  linear cost law f + F theta */
    const double *E;      /* m x (n+1)   right-hand side law w + S theta */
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

enum { EVAL_MINIMAL = 1, EVAL_PRIMAL_LAWS = 2 };
/* flags: remove redundant half-spaces of full regions; re-solve full regions' laws from the primal
 * KKT system (mpt_primal_laws, 2 refinement steps; the dual-form laws are kept if it fails) */

/* Optimiser (nz x n1) and multiplier (k x n1) laws of active set AS from the primal KKT system
 * [[H, G_AS'], [G_AS, 0]] [Z; Lam] = [-C; E_AS]: LU with partial pivoting, then `refine` steps of
 * iterative refinement with residuals accumulated in long double.  If centre (n) is not NULL, the
 * multipliers at that point are solved too (one more right-hand side, refined alike) into
 * lam_centre (k).  Returns 0 on success, -1 if a pivot is exactly zero or the solution is not
 * finite (outputs then unspecified).  work: at least mpt_primal_work_doubles(nz, k, n) doubles,
 * iwork nz + k ints. */
#define MPT_PRIMAL_REFINE_STEPS 2 /* the solver's steps (mpt.dual.REFINEMENT_STEPS mirrors it) */
size_t mpt_primal_work_doubles(int nz, int k, int n);
int mpt_primal_laws(const mpt_problem *P, int k, const int *as, int refine, const double *centre, double *z,
                    double *lam, double *lam_centre, double *work, int *iwork);

/* statistics accumulated by the batch evaluation */
enum { STAT_LP = 0, STAT_LP_ITER = 1, STAT_LP_FAIL = 2, STAT_COUNT = 4 };

size_t mpt_work_doubles(int m, int n, int nz);
size_t mpt_work_ints(int m, int n, int nz);

/* Per candidate c (strides: R = m + 2n rows, n1 = n + 1):
 *   rows[c][0..n_rows[c]) the half-spaces [a, b] (minimal with EVAL_MINIMAL), row_ids their sources,
 *   lams[c] the multiplier law (|AS| x n1, stride nz rows), lam_centres[c] the multipliers at the
 *   Chebyshev centre (|AS|, stride nz; solved there, not evaluated from the law), zs[c] the optimiser
 *   law (nz x n1),
 *   aux[c][0..n_aux[c]): for FULL, constraint rows identical to a kept facet (also crossed by the walk);
 *   for WEAK, the identically-zero rows whose lexicographic sign rejects the set (toggled by the walk);
 *   for LICQ, the rows of the linear dependency found (the walk removes one of them). */
int mpt_evaluate_batch(const mpt_problem *P, int n_cand, const int *offsets, const int *indices, int flags,
                       int *status, double *centres, double *radii, int *n_rows, int *row_ids, double *rows,
                       double *lams, double *lam_centres, double *zs, int *n_aux, int *aux,
                       double *dwork, int *iwork, long long *stats);

/* ---- point location over a list of polytopes (rows of region r in offsets[r]..offsets[r+1]) ----
 * first[p]: lowest region with every row a'x <= b + tol_out (-1 if none);
 * inner[p]: number of regions with every row a'x <= b - tol_in (strict interior, for overlap checks). */
void mpt_locate(int n, long long n_regions, const long long *offsets, const double *A, const double *b,
                long long n_points, const double *X, double tol_out, double tol_in, int *first, int *inner);

/* ---- search-tree construction (tree.c) ----
 * Regions are lists of signed references into hp (H x (n+1) rows [a, b]): +(h+1) is a_h'x <= b_h,
 * -(h+1) the reverse.  For each region reg[i] with a point pts[i] of its part of the cell
 * {cell rows, box}: side[i] bit 1 if that part reaches a'x < b - tol, bit 2 if it reaches
 * a'x > b + tol (h = [a, b]); wl[i] / wr[i] points of it on the left / right. */
size_t mpt_tree_work_doubles(int n, int max_rows);
size_t mpt_tree_work_ints(int n, int max_rows);
void mpt_tree_classify(int n, const double *hp, const long long *off, const int *refs, int nc, const double *cell,
                       const double *h, int nreg, const int *reg, const double *pts, double tol, double reach,
                       int max_iter, int *side, double *wl, double *wr, double *dwork, int *iwork, long long *stats);

/* The whole law-labelled tree construction (offline; allocates).  node_hp holds original hyperplane
 * indices (-1 for leaves), node_next the left child of internal nodes (right = left + 1) or the law of
 * leaves.  Returns 0, or -1 (more than node_cap nodes), -2 (depth limit), -3 (no separating facet),
 * -4 (out of memory). */
int mpt_build_tree(int n, int H, const double *hp, int N, const long long *off, const int *refs, const int *law,
                   int n_laws, const double *centres, const double *radii, const double *bbox, int max_candidates,
                   int exact_candidates, double tol, double reach, int max_depth, int max_lp_iter,
                   unsigned long long seed, int node_cap,
                   int leaf_size, int *lists, long long list_cap, long long *list_len_out,
                   int *node_hp, int *node_next, int *n_nodes_out, int *depth_max_out, double *depth_sum_out,
                   int *n_leaves_out, int *empty_leaves_out, long long *stats);

/* Support intervals of polytopes (signed references into hp) along D directions (rows of dirs):
 * out[r] = [lo (D), hi (D)], clipped to the unit box's interval; work sizes as mpt_tree_work_*(n, max rows). */
void mpt_region_support(int n, const double *hp, int N, const long long *off, const int *refs, const double *centres,
                        int D, const double *dirs, int max_iter, double *out, double *dwork, int *iwork,
                        long long *stats);

/* Validity of half-spaces for polytopes (region merging): valid[k] = max over polytope k of the test
 * row's a'x is <= b + tol. */
void mpt_rows_valid(int n, const double *hp, int nchecks, const long long *poff, const int *prow,
                    const int *test_ref, const double *pts, double tol, int max_iter, int *valid, double *dwork,
                    int *iwork, long long *stats);

#endif
