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
 */
#include "mpt_kernels.h"

#include <math.h>

size_t mpt_primal_work_doubles(int nz, int k, int n) {
    size_t nk = (size_t)(nz + k), n1 = (size_t)(n + 1);
    return nk * nk + 3 * nk * n1 + 8; /* LU factors, right-hand side, solution, correction */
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

/* Solve LU x = Pb in place for nr right-hand sides (columns of X, row stride n1). */
static void lu_solve(int nk, const double *LU, const int *piv, int n1, double *X) {
    for (int i = 0; i < nk; ++i)
        if (piv[i] != i)
            for (int c = 0; c < n1; ++c) {
                double t = X[(size_t)i * n1 + c];
                X[(size_t)i * n1 + c] = X[(size_t)piv[i] * n1 + c];
                X[(size_t)piv[i] * n1 + c] = t;
            }
    for (int i = 1; i < nk; ++i)
        for (int l = 0; l < i; ++l) {
            double f = LU[(size_t)i * nk + l];
            if (f != 0.0)
                for (int c = 0; c < n1; ++c) X[(size_t)i * n1 + c] -= f * X[(size_t)l * n1 + c];
        }
    for (int i = nk - 1; i >= 0; --i) {
        double d = LU[(size_t)i * nk + i];
        for (int l = i + 1; l < nk; ++l) {
            double f = LU[(size_t)i * nk + l];
            if (f != 0.0)
                for (int c = 0; c < n1; ++c) X[(size_t)i * n1 + c] -= f * X[(size_t)l * n1 + c];
        }
        for (int c = 0; c < n1; ++c) X[(size_t)i * n1 + c] /= d;
    }
}

int mpt_primal_laws(const mpt_problem *P, int k, const int *as, int refine, double *z, double *lam, double *work,
                    int *iwork) {
    const int nz = P->nz, n1 = P->n + 1, nk = nz + k;
    double *LU = work;
    double *X = LU + (size_t)nk * nk;  /* solution */
    double *Rs = X + (size_t)nk * n1;  /* residual / correction */
    int *piv = iwork;
    for (int i = 0; i < nk; ++i)
        for (int j = 0; j < nk; ++j) LU[(size_t)i * nk + j] = kkt_entry(P, k, as, i, j);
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
    for (int i = 0; i < nk; ++i)
        for (int c = 0; c < n1; ++c) X[(size_t)i * n1 + c] = rhs_entry(P, as, i, c);
    lu_solve(nk, LU, piv, n1, X);
    for (int step = 0; step < refine; ++step) {
        for (int i = 0; i < nk; ++i)
            for (int c = 0; c < n1; ++c) {
                long double r = (long double)rhs_entry(P, as, i, c);
                for (int l = 0; l < nk; ++l) r -= (long double)kkt_entry(P, k, as, i, l) * (long double)X[(size_t)l * n1 + c];
                Rs[(size_t)i * n1 + c] = (double)r;
            }
        lu_solve(nk, LU, piv, n1, Rs);
        for (size_t e = 0; e < (size_t)nk * n1; ++e) X[e] += Rs[e];
    }
    for (size_t e = 0; e < (size_t)nk * n1; ++e)
        if (!isfinite(X[e])) return -1;
    for (size_t e = 0; e < (size_t)nz * n1; ++e) z[e] = X[e];
    for (size_t e = 0; e < (size_t)k * n1; ++e) lam[e] = X[(size_t)nz * n1 + e];
    return 0;
}
