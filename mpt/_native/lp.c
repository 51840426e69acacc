/*
 * Dense primal active-set LP for small polytopes:  maximise c'x  s.t.  A x <= b.
 *
 * The method walks from a feasible start point along the projection of c onto
 * the null space of the current working set (rows held tight), adding the
 * blocking row of each ratio test, and drops the row with the most negative
 * multiplier when the projection vanishes.  On a vertex this is the simplex
 * method; from an interior point the first step is a ray shot along c, which
 * is why the redundancy tests (early stop above a level) are cheap for rows
 * that are facets.  Bland's smallest-index rule takes over after a run of
 * degenerate steps, so the walk terminates.
 *
 * The working set is kept as an orthonormal basis Q of its rows with the lower
 * triangular factor L (A_W = L Q), built by Gram-Schmidt with one
 * re-orthogonalisation pass.  No allocation: the caller passes the work arrays
 * (see lp_work_doubles / lp_work_ints).
 */
#include "mpt_kernels.h"

#include <math.h>

#define LP_DIR_EPS 1e-12   /* |P c| below this (relative to |c|): no ascent direction */
#define LP_AD_EPS 1e-11    /* a_i'd above this * |d|: row i blocks the step */
#define LP_MULT_EPS 1e-11  /* multiplier below -this: row leaves the working set */
#define LP_HARRIS 1e-12    /* largest violation the ratio test tolerates */
#define LP_DEGEN_RUN 4     /* degenerate steps before Bland's rule */

size_t lp_work_doubles(int m, int n) { return (size_t)(2 * n * n + 2 * m + 5 * n + 8); }
size_t lp_work_ints(int m, int n) { return (size_t)(n + 2 * m + 8); }

static double dot(const double *a, const double *b, int n) {
    double s = 0.0;
    for (int k = 0; k < n; ++k) s += a[k] * b[k];
    return s;
}

/* Append row a to the factorisation (Q, L) of nw rows; returns its residual norm. */
static double gs_append(int n, int nw, const double *a, double *Q, double *L) {
    double *q = Q + (size_t)nw * n;
    double *l = L + (size_t)nw * n;
    for (int k = 0; k < n; ++k) q[k] = a[k];
    for (int k = 0; k <= nw; ++k) l[k] = 0.0;
    double before = sqrt(dot(q, q, n)), nrm = before;
    /* classical Gram-Schmidt, repeated while a pass cancels more than half the norm ("twice is
     * enough": Kahan-Parlett; at most 2 passes) */
    for (int pass = 0; pass < 2 && nw > 0; ++pass) {
        for (int j = 0; j < nw; ++j) {
            const double *qj = Q + (size_t)j * n;
            double h = dot(qj, q, n);
            l[j] += h;
            for (int k = 0; k < n; ++k) q[k] -= h * qj[k];
        }
        nrm = sqrt(dot(q, q, n));
        if (nrm > 0.7071067811865476 * before) break;
        before = nrm;
    }
    l[nw] = nrm;
    if (nrm > 0.0)
        for (int k = 0; k < n; ++k) q[k] /= nrm;
    return nrm;
}

int lp_maximise(int m, int n, const double *A, const double *b, const double *c, const unsigned char *skip,
                double *x, double stop_above, int max_iter, double *obj, int *iterations, double *dwork, int *iwork) {
    int nw = 0;
    return lp_maximise_warm(m, n, A, b, c, skip, x, &nw, 0, stop_above, max_iter, obj, iterations, dwork, iwork);
}

int lp_maximise_warm(int m, int n, const double *A, const double *b, const double *c, const unsigned char *skip,
                     double *x, int *n_working, const double *factors, double stop_above, int max_iter, double *obj,
                     int *iterations, double *dwork, int *iwork) {
    double *Q = dwork;
    double *L = Q + (size_t)n * n;
    double *s = L + (size_t)n * n;
    double *ad = s + m;
    double *d = ad + m;
    double *qc = d + n;
    double *y = qc + n;
    int *W = iwork;
    int *inW = W + n;
    int *act = inW + m; /* the rows not skipped, ascending */
    int nw = 0, na = 0, degenerate_run = 0, status = LP_MAXITER, it;
    double cn = sqrt(dot(c, c, n));

    for (int i = 0; i < m; ++i) {
        inW[i] = 0;
        if (skip && skip[i]) {
            s[i] = INFINITY;
        } else {
            s[i] = b[i] - dot(A + (size_t)i * n, x, n);
            act[na++] = i;
        }
    }
    /* warm start: the given rows (tight at x, independent) form the initial working set */
    if (factors && *n_working > 0 && *n_working <= n) { /* with their factors, as left by a previous solve */
        for (size_t e = 0; e < 2 * (size_t)n * n; ++e) dwork[e] = factors[e];
        for (int j = 0; j < *n_working; ++j) {
            inW[W[j]] = 1;
            s[W[j]] = 0.0;
        }
        nw = *n_working;
    }
    for (int j = nw; j < *n_working && nw < n; ++j) {
        int i = W[j];
        if (i < 0 || i >= m || inW[i] || (skip && skip[i])) continue;
        const double *ai = A + (size_t)i * n;
        if (gs_append(n, nw, ai, Q, L) <= 1e-9 * sqrt(dot(ai, ai, n))) continue; /* dependent: leave it out */
        W[nw++] = i;
        inW[i] = 1;
        s[i] = 0.0;
    }
    *n_working = 0;
    if (cn == 0.0) {
        *obj = dot(c, x, n);
        *iterations = 0;
        return LP_OPTIMAL;
    }
    for (it = 0; it < max_iter; ++it) {
        /* d = c - Q'(Q c): the ascent direction that keeps the working set tight */
        for (int j = 0; j < nw; ++j) qc[j] = dot(Q + (size_t)j * n, c, n);
        for (int k = 0; k < n; ++k) d[k] = c[k];
        for (int j = 0; j < nw; ++j) {
            const double *qj = Q + (size_t)j * n;
            for (int k = 0; k < n; ++k) d[k] -= qc[j] * qj[k];
        }
        /* second pass: when |d| << |c| the first leaves d off the null space by eps |c| */
        for (int j = 0; j < nw; ++j) {
            const double *qj = Q + (size_t)j * n;
            double h = dot(qj, d, n);
            for (int k = 0; k < n; ++k) d[k] -= h * qj[k];
        }
        double dn = sqrt(dot(d, d, n));
        if (nw < n && dn > LP_DIR_EPS * cn) {
            int bland = degenerate_run >= LP_DEGEN_RUN;
            int jmin = -1, jharris = -1;
            double tmax = INFINITY, tmin = 0.0, admin = 0.0;
            /* Harris two-pass ratio test: pass 1 bounds the step so that no row is violated by more
             * than LP_HARRIS; pass 2 picks, among rows reached within that bound, the one most
             * opposed to d (Bland: the lowest index) */
            for (int e = 0; e < na; ++e) {
                int i = act[e];
                if (inW[i]) {
                    ad[i] = 0.0;
                    continue;
                }
                double a_d = dot(A + (size_t)i * n, d, n);
                ad[i] = a_d;
                if (a_d <= 0.0) continue;
                double t = ((s[i] > 0.0 ? s[i] : 0.0) + LP_HARRIS) / a_d;
                if (t < tmax) {
                    tmax = t;
                    jharris = i;
                }
            }
            for (int e = 0; e < na; ++e) {
                int i = act[e];
                if (inW[i] || ad[i] <= LP_AD_EPS * dn) continue;
                double t = (s[i] > 0.0 ? s[i] : 0.0) / ad[i];
                if (t > tmax) continue;
                if (jmin < 0 || (bland ? i < jmin : ad[i] > admin)) {
                    jmin = i;
                    admin = ad[i];
                    tmin = t;
                }
            }
            if (jmin < 0 && jharris >= 0) { /* only nearly parallel rows block: take the first of them */
                jmin = jharris;
                tmin = (s[jmin] > 0.0 ? s[jmin] : 0.0) / ad[jmin];
            }
            if (jmin < 0) {
                status = LP_UNBOUNDED;
                break;
            }
            for (int k = 0; k < n; ++k) x[k] += tmin * d[k];
            for (int e = 0; e < na; ++e)
                if (!inW[act[e]]) s[act[e]] -= tmin * ad[act[e]];
            s[jmin] = 0.0;
            degenerate_run = (tmin * dn <= 1e-14) ? degenerate_run + 1 : 0;
            gs_append(n, nw, A + (size_t)jmin * n, Q, L);
            W[nw++] = jmin;
            inW[jmin] = 1;
            if (dot(c, x, n) > stop_above) {
                status = LP_ABOVE;
                break;
            }
            continue;
        }
        /* c lies in the span of the working rows: multipliers from L' y = Q c */
        for (int i = nw - 1; i >= 0; --i) {
            double r = qc[i];
            for (int k = i + 1; k < nw; ++k) r -= L[(size_t)k * n + i] * y[k];
            y[i] = r / L[(size_t)i * n + i];
        }
        int leave = -1;
        int bland = degenerate_run >= LP_DEGEN_RUN;
        for (int j = 0; j < nw; ++j) {
            if (y[j] >= -LP_MULT_EPS * cn) continue;
            if (leave < 0 || (bland ? W[j] < W[leave] : y[j] < y[leave])) leave = j;
        }
        if (leave < 0) {
            status = LP_OPTIMAL;
            break;
        }
        inW[W[leave]] = 0;
        for (int j = leave; j + 1 < nw; ++j) W[j] = W[j + 1];
        --nw;
        /* rows before the one that left keep their Gram-Schmidt factors: re-append only the rest */
        for (int j = leave; j < nw; ++j) gs_append(n, j, A + (size_t)W[j] * n, Q, L);
    }
    *obj = dot(c, x, n);
    *iterations = it;
    *n_working = nw;
    return status;
}
