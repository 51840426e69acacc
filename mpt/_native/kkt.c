/*
 * The stored laws of a full region from the primal KKT system of its active set:
 *
 *     [ H     G_A' ] [ Z   ]   [ -C   ]
 *     [ G_A   0    ] [ Lam ] = [ E_A  ]      (n + 1 right-hand sides, one per law column),
 *
 * solved by LU with partial pivoting (row interchanges, largest pivot of the column) and a few
 * steps of iterative refinement whose residuals are accumulated in long double.  The dual-form
 * laws of the kernel lose digits when the unconstrained optimiser is much larger than the
 * constrained one (nearly singular H); plain double LU leaves errors of cond(K) eps |Z| in the
 * coefficients; each refinement step gains -log10(cond(K) eps) digits, so two steps give the
 * exactly rounded solution on the problems seen (where long double is wider than double, as on
 * x86-64; elsewhere the refinement is in fixed precision).  No allocation, no BLAS: the
 * matrices are at most (2 nz + 1) square.
 *
 * Given a point (the region's Chebyshev centre), the multipliers there are solved as one more
 * right-hand side: in a thin region the multiplier law can be steep (coefficients ~1e7 for
 * values ~1 on the CDC problem 50), and evaluating even the exactly rounded law there loses
 * eps |Lam| |theta| to cancellation, which the KKT residual at the centre amplifies by |G|.
 */
#include "mpt_kernels.h"

#include <math.h>

size_t mpt_primal_work_doubles(int nz, int k, int n) {
    size_t nk = (size_t)(nz + k), nc = (size_t)(n + 2);
    return nk * nk + 3 * nk * nc + 8; /* LU factors, right-hand sides, solution, correction */
}

/* K [i][j] of the KKT matrix of active set as (k rows). */
static double kkt_entry(const mpt_problem *P, int k, const int *as, int i, int j) {
    const int nz = P->nz;
    (void)k;
    if (i < nz && j < nz) return P->H[(size_t)i * nz + j];
    if (i < nz) return P->G[(size_t)as[j - nz] * nz + i];
    if (j < nz) return P->G[(size_t)as[i - nz] * nz + j];
    return 0.0;
}

static double rhs_entry(const mpt_problem *P, const int *as, int i, int c) {
    const int nz = P->nz, n1 = P->n + 1;
    return i < nz ? -P->C[(size_t)i * n1 + c] : P->E[(size_t)as[i - nz] * n1 + c];
}

/* Solve LU x = Pb in place for nc right-hand sides (columns of X, row stride nc). */
static void lu_solve(int nk, const double *LU, const int *piv, int nc, double *X) {
    for (int i = 0; i < nk; ++i)
        if (piv[i] != i)
            for (int c = 0; c < nc; ++c) {
                double t = X[(size_t)i * nc + c];
                X[(size_t)i * nc + c] = X[(size_t)piv[i] * nc + c];
                X[(size_t)piv[i] * nc + c] = t;
            }
    for (int i = 1; i < nk; ++i)
        for (int l = 0; l < i; ++l) {
            double f = LU[(size_t)i * nk + l];
            if (f != 0.0)
                for (int c = 0; c < nc; ++c) X[(size_t)i * nc + c] -= f * X[(size_t)l * nc + c];
        }
    for (int i = nk - 1; i >= 0; --i) {
        double d = LU[(size_t)i * nk + i];
        for (int l = i + 1; l < nk; ++l) {
            double f = LU[(size_t)i * nk + l];
            if (f != 0.0)
                for (int c = 0; c < nc; ++c) X[(size_t)i * nc + c] -= f * X[(size_t)l * nc + c];
        }
        for (int c = 0; c < nc; ++c) X[(size_t)i * nc + c] /= d;
    }
}

int mpt_primal_laws(const mpt_problem *P, int k, const int *as, int refine, const double *centre, double *z,
                    double *lam, double *lam_centre, double *work, int *iwork) {
    const int nz = P->nz, n = P->n, n1 = n + 1, nk = nz + k;
    const int nc = centre ? n1 + 1 : n1; /* the law columns, then the values at the centre */
    double *LU = work;
    double *B = LU + (size_t)nk * nk; /* right-hand sides */
    double *X = B + (size_t)nk * nc;  /* solution */
    double *Rs = X + (size_t)nk * nc; /* residual / correction */
    int *piv = iwork;
    for (int i = 0; i < nk; ++i)
        for (int j = 0; j < nk; ++j) LU[(size_t)i * nk + j] = kkt_entry(P, k, as, i, j);
    for (int i = 0; i < nk; ++i) {
        for (int c = 0; c < n1; ++c) B[(size_t)i * nc + c] = rhs_entry(P, as, i, c);
        if (centre) { /* the right-hand side at the centre, summed in long double */
            long double v = (long double)B[(size_t)i * nc + n];
            for (int c = 0; c < n; ++c) v += (long double)B[(size_t)i * nc + c] * (long double)centre[c];
            B[(size_t)i * nc + n1] = (double)v;
        }
    }
    /* LU with partial pivoting (the unblocked getrf recurrence): piv[i] is the row swapped with i */
    for (int j = 0; j < nk; ++j) {
        int p = j;
        double best = fabs(LU[(size_t)j * nk + j]);
        for (int i = j + 1; i < nk; ++i) {
            double v = fabs(LU[(size_t)i * nk + j]);
            if (v > best) {
                best = v;
                p = i;
            }
        }
        piv[j] = p;
        if (!(best > 0.0)) return -1; /* exactly zero (or NaN) pivot: singular */
        if (p != j)
            for (int c = 0; c < nk; ++c) {
                double t = LU[(size_t)j * nk + c];
                LU[(size_t)j * nk + c] = LU[(size_t)p * nk + c];
                LU[(size_t)p * nk + c] = t;
            }
        double d = LU[(size_t)j * nk + j];
        for (int i = j + 1; i < nk; ++i) {
            double f = LU[(size_t)i * nk + j] / d;
            LU[(size_t)i * nk + j] = f;
            if (f != 0.0)
                for (int c = j + 1; c < nk; ++c) LU[(size_t)i * nk + c] -= f * LU[(size_t)j * nk + c];
        }
    }
    for (size_t e = 0; e < (size_t)nk * nc; ++e) X[e] = B[e];
    lu_solve(nk, LU, piv, nc, X);
    for (int step = 0; step < refine; ++step) {
        for (int i = 0; i < nk; ++i)
            for (int c = 0; c < nc; ++c) {
                long double r = (long double)B[(size_t)i * nc + c];
                for (int l = 0; l < nk; ++l) r -= (long double)kkt_entry(P, k, as, i, l) * (long double)X[(size_t)l * nc + c];
                Rs[(size_t)i * nc + c] = (double)r;
            }
        lu_solve(nk, LU, piv, nc, Rs);
        for (size_t e = 0; e < (size_t)nk * nc; ++e) X[e] += Rs[e];
    }
    for (size_t e = 0; e < (size_t)nk * nc; ++e)
        if (!isfinite(X[e])) return -1;
    for (int i = 0; i < nz; ++i)
        for (int c = 0; c < n1; ++c) z[(size_t)i * n1 + c] = X[(size_t)i * nc + c];
    for (int i = 0; i < k; ++i) {
        for (int c = 0; c < n1; ++c) lam[(size_t)i * n1 + c] = X[(size_t)(nz + i) * nc + c];
        if (centre) lam_centre[i] = X[(size_t)(nz + i) * nc + n1];
    }
    return 0;
}
