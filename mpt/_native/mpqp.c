/*
 * Per-active-set kernels of the mpQP solver: the KKT solve in dual form with
 * its Cholesky-based LICQ test, the region's half-spaces, the Chebyshev LP
 * (full-dimensionality), and the removal of redundant half-spaces.
 */
#include "mpt_kernels.h"

#include <math.h>

#define ROWS(P) ((P)->m + 2 * (P)->n)
/* WARM_VERTICES: LP vertices kept per region as warm starts of the redundancy LPs */
#define WARM_VERTICES 16

size_t mpt_work_doubles(int m, int n, int nz) {
    size_t R = (size_t)(m + 2 * n), K = (size_t)(nz + 1); /* candidates have <= nz + 1 rows */
    return 3 * K * K + K * (size_t)nz    /* L, (L')^-1, (LL')^-1, Q */
           + K * (size_t)(n + 1) + 2 * K /* L^-1 D_AS, its row norms, Q M_i' */
           + (size_t)nz * (size_t)(n + 1) /* u law */
           + K                         /* multiplier scales */
           + R * (size_t)(n + 2)      /* Chebyshev LP rows [a, 1] and rhs */
           + R * (size_t)(n + 1)      /* normalised rows a, rhs */
           + 2 * R                    /* scales */
           + (size_t)(n + 2)          /* LP point */
           + (size_t)(n + 1)          /* objective */
           + (size_t)(n + 1)          /* one row */
           + (size_t)(nz + 1)         /* lexicographic coefficients */
           + R + (size_t)n             /* slacks at the centre, ray direction */
           + lp_work_doubles((int)R, n + 1)
           + mpt_primal_work_doubles(nz, nz + 1, n)
           + (size_t)WARM_VERTICES * (size_t)n * (2 * (size_t)n + 1) /* warm starts of the redundancy LPs */
           + 16;
}

size_t mpt_work_ints(int m, int n, int nz) {
    size_t R = (size_t)(m + 2 * n);
    return 6 * R + lp_work_ints((int)R, n + 1) + (size_t)(2 * nz + 1) /* primal laws */
           + (size_t)WARM_VERTICES * (n + 1) /* their working sets */ + 16;
}

static double vdot(const double *a, const double *b, int n) {
    double s = 0.0;
    for (int k = 0; k < n; ++k) s += a[k] * b[k];
    return s;
}

/* Gram-Schmidt (with one re-orthogonalisation pass) of the active dual rows M_as[i]:
 * M_AS = L Q with L lower triangular (k x k, stride k) and Q orthonormal rows (k x nz).  L L' is the
 * Gram block (MM)_AS,AS, factorised without squaring its condition number.  Returns -1 on success,
 * else the first row p whose residual is below tol_licq |M_as[p]| (LICQ fails). */
static int active_qr(const mpt_problem *P, int k, const int *as, double *L, double *Q) {
    const int nz = P->nz;
    for (int i = 0; i < k; ++i) {
        const double *mi = P->M + (size_t)as[i] * nz;
        double *qi = Q + (size_t)i * nz;
        double *li = L + (size_t)i * k;
        for (int c = 0; c < nz; ++c) qi[c] = mi[c];
        for (int l = 0; l < k; ++l) li[l] = 0.0;
        for (int pass = 0; pass < 2; ++pass)
            for (int l = 0; l < i; ++l) {
                const double *ql = Q + (size_t)l * nz;
                double h = vdot(ql, qi, nz);
                li[l] += h;
                for (int c = 0; c < nz; ++c) qi[c] -= h * ql[c];
            }
        double r = sqrt(vdot(qi, qi, nz));
        if (!(P->Mnorm[as[i]] > 0.0) || !(r > P->tol_licq * P->Mnorm[as[i]])) return i;
        li[i] = r;
        for (int c = 0; c < nz; ++c) qi[c] /= r;
    }
    return -1;
}

/* The rows of a linear dependency found by gram_cholesky at row p: as[p] and the earlier rows
 * with a non-negligible coefficient in M_as[p] = sum_l alpha_l M_as[l].  Removing any one of them
 * breaks this dependency; removing another row cannot. */
static int dependency_support(int k, const int *as, int p, const double *Lc, double *alpha, int *out) {
    double big = 0.0;
    for (int i = p - 1; i >= 0; --i) {
        double r = Lc[p * k + i];
        for (int l = i + 1; l < p; ++l) r -= Lc[l * k + i] * alpha[l];
        alpha[i] = r / Lc[i * k + i];
        if (fabs(alpha[i]) > big) big = fabs(alpha[i]);
    }
    int q = 0;
    out[q++] = as[p];
    for (int i = 0; i < p; ++i)
        if (fabs(alpha[i]) > 1e-9 * big) out[q++] = as[i];
    return q;
}

/* Keep the warm-start vertices (rows of xw, working sets in Ww/Wn, stride n, their LP factors in QLw,
 * stride 2 n^2) inside a'x <= b; returns their number. */
static int drop_cut_vertices(int n, int n_vert, double *xw, int *Ww, int *Wn, double *QLw, const double *a, double b) {
    int kept = 0;
    const size_t nf = 2 * (size_t)n * n;
    for (int w = 0; w < n_vert; ++w) {
        if (vdot(a, xw + (size_t)w * n, n) > b) continue;
        if (kept != w) {
            for (int k = 0; k < n; ++k) xw[(size_t)kept * n + k] = xw[(size_t)w * n + k];
            for (size_t e = 0; e < nf; ++e) QLw[kept * nf + e] = QLw[w * nf + e];
            for (int j = 0; j < Wn[w]; ++j) Ww[(size_t)kept * n + j] = Ww[(size_t)w * n + j];
            Wn[kept] = Wn[w];
        }
        ++kept;
    }
    return kept;
}

/* Remove redundant rows of {a'x <= b} (R rows, unit norm, n columns); the point xc
 * is strictly interior.  keep[i] is set to 1 for the rows that remain. */
/* PROBE_DEPTH: an LP that reaches this far beyond a row (normalised distance) has shown it a facet */
#define PROBE_DEPTH 1e-7

/* Ray from the interior point xc along u: the first row (among those with cand[j]) it crosses, its
 * crossing parameter t1 and the next one t2 (INFINITY if none).  Returns -1 if it crosses none. */
static int ray_first_hit(int R, int n, const double *A, const double *slack, const unsigned char *cand,
                         const double *u, double *t1, double *t2) {
    int first = -1;
    double best = INFINITY, second = INFINITY;
    for (int j = 0; j < R; ++j) {
        if (!cand[j]) continue;
        double ad = vdot(A + (size_t)j * n, u, n);
        if (ad <= 0.0) continue;
        double t = slack[j] / ad;
        if (t < best) {
            second = best;
            best = t;
            first = j;
        } else if (t < second) {
            second = t;
        }
    }
    *t1 = best;
    *t2 = second;
    return first;
}

/* Remove redundant rows of {a'x <= b} (R rows, unit norm, n columns) by Clarkson's method: for each
 * undecided row i, an LP over the facets found so far (plus row i, relaxed by 1) either proves i
 * redundant or reaches a point beyond it; the ray from the interior point xc to that point then
 * crosses a facet first, which joins the LP rows.  LPs stay as small as the facet set.  keep[i] = 1
 * for the rows that remain. */
static void remove_redundant(const mpt_problem *P, int R, const double *A, const double *b, const double *xc,
                             const int *order, unsigned char *skip, int *keep, int *alias, double *x,
                             double *bb, double *slack, double *u, unsigned char *cand, double *xw, int *Ww,
                             int *Wn, double *QLw, double *dwork, int *iwork, long long *stats) {
    int n = P->n;
    /* warm starts: the optimal vertices (with their working sets) of the LPs that proved rows
     * redundant, up to WARM_VERTICES, each inside every facet found (a vertex a new facet cuts off is
     * dropped).  A row is decided from the vertex furthest along its normal: beyond the row there
     * (no LP), or by an LP from it, a few pivots (often none) where a start from xc walks to a vertex
     * first. */
    int n_vert = 0, next_vert = 0;
    enum { UNKNOWN = 0, FACET = 1, REDUNDANT = 2 };
    int *state = keep; /* reused: decided per row, converted to keep flags at the end */
    for (int i = 0; i < R; ++i) {
        state[i] = keep[i] ? UNKNOWN : REDUNDANT;
        alias[i] = -1;
        bb[i] = b[i];
        slack[i] = b[i] - vdot(A + (size_t)i * n, xc, n);
    }
    /* identical rows: keep the first in `order` */
    for (int oi = 0; oi < R; ++oi) {
        int i = order[oi];
        if (state[i] == REDUNDANT) continue;
        for (int oj = oi + 1; oj < R; ++oj) {
            int j = order[oj];
            if (state[j] == REDUNDANT || fabs(b[i] - b[j]) > P->tol_dup) continue;
            int same = 1;
            for (int k = 0; k < n && same; ++k) same = fabs(A[(size_t)i * n + k] - A[(size_t)j * n + k]) <= P->tol_dup;
            if (same) {
                state[j] = REDUNDANT;
                alias[j] = i;
            }
        }
    }
    for (int oi = 0; oi < R; ++oi) {
        int i = order[oi];
        if (state[i] != UNKNOWN) continue;
        const double *a = A + (size_t)i * n;
        for (;;) {
            for (int j = 0; j < R; ++j) skip[j] = !(state[j] == FACET || j == i);
            double obj, best = -INFINITY;
            int iters, st, nw = 0, v = -1;
            for (int w = 0; w < n_vert; ++w) {
                double av = vdot(a, xw + (size_t)w * n, n);
                if (av > best) {
                    best = av;
                    v = w;
                }
            }
            if (v >= 0 && best > b[i] + P->tol_red) {
                for (int k = 0; k < n; ++k) x[k] = xw[(size_t)v * n + k]; /* a point of the facets beyond row i */
            } else {
                bb[i] = b[i] + 1.0;
                for (int k = 0; k < n; ++k) x[k] = v >= 0 ? xw[(size_t)v * n + k] : xc[k];
                if (v >= 0) {
                    nw = Wn[v];
                    for (int j = 0; j < nw; ++j) iwork[j] = Ww[(size_t)v * n + j];
                }
                st = lp_maximise_warm(R, n, A, bb, a, skip, x, &nw, v >= 0 ? QLw + (size_t)v * 2 * n * n : 0,
                                      b[i] + P->tol_red, P->max_lp_iter, &obj, &iters, dwork, iwork);
                bb[i] = b[i];
                stats[STAT_LP] += 1;
                stats[STAT_LP_ITER] += iters;
                if (st == LP_MAXITER) stats[STAT_LP_FAIL] += 1;
                if (st == LP_OPTIMAL && obj <= b[i] + P->tol_red) {
                    state[i] = REDUNDANT; /* implied by the facets: by all rows */
                    int w = n_vert < WARM_VERTICES ? n_vert++ : next_vert++ % WARM_VERTICES;
                    for (int k = 0; k < n; ++k) xw[(size_t)w * n + k] = x[k];
                    for (int j = 0; j < nw; ++j) Ww[(size_t)w * n + j] = iwork[j];
                    Wn[w] = nw;
                    for (size_t e = 0; e < 2 * (size_t)n * n; ++e) QLw[(size_t)w * 2 * n * n + e] = dwork[e];
                    break;
                }
            }
            /* x lies beyond row i and inside every facet found: shoot from xc towards it */
            for (int k = 0; k < n; ++k) u[k] = x[k] - xc[k];
            for (int j = 0; j < R; ++j) cand[j] = state[j] == UNKNOWN;
            double t1, t2;
            int f = ray_first_hit(R, n, A, slack, cand, u, &t1, &t2);
            if (f < 0 || t2 - t1 <= 1e-12 * (t1 > 1.0 ? t1 : 1.0)) {
                /* no clean first crossing (ties through a lower-dimensional face): decide i by an LP
                 * over every row not known redundant */
                for (int j = 0; j < R; ++j) skip[j] = state[j] == REDUNDANT || j == i;
                for (int k = 0; k < n; ++k) x[k] = xc[k];
                st = lp_maximise(R, n, A, b, a, skip, x, b[i] + PROBE_DEPTH, P->max_lp_iter, &obj, &iters, dwork,
                                 iwork);
                stats[STAT_LP] += 1;
                stats[STAT_LP_ITER] += iters;
                if (st == LP_MAXITER) stats[STAT_LP_FAIL] += 1;
                if (st == LP_OPTIMAL && obj <= b[i] + P->tol_red) {
                    state[i] = REDUNDANT;
                } else {
                    state[i] = FACET;
                    n_vert = drop_cut_vertices(n, n_vert, xw, Ww, Wn, QLw, a, b[i]);
                    next_vert = 0;
                }
                break;
            }
            state[f] = FACET;
            n_vert = drop_cut_vertices(n, n_vert, xw, Ww, Wn, QLw, A + (size_t)f * n, b[f]);
            next_vert = 0;
            if (f == i) break;
        }
    }
    for (int i = 0; i < R; ++i) keep[i] = state[i] == FACET;
}

/* Sign of the lexicographic perturbation w_i -> w_i + eps^(i+1) in a row that is identically
 * zero in theta.  coef[q] multiplies eps^(as[q]+1); extra (if >= 0) is the row's own index with
 * coefficient 1 (slack rows).  Returns +1 or -1 (the first non-negligible coefficient). */
static int lex_sign(int k, const int *as, const double *coef, int extra) {
    double big = extra >= 0 ? 1.0 : 0.0;
    for (int q = 0; q < k; ++q)
        if (fabs(coef[q]) > big) big = fabs(coef[q]);
    double tiny = 1e-9 * big;
    int q = 0;
    for (;;) {
        int next_as = q < k ? as[q] : -1;
        if (extra >= 0 && (next_as < 0 || extra < next_as)) return 1; /* own eps^(extra+1) first */
        if (next_as < 0) return 1;
        if (fabs(coef[q]) > tiny) return coef[q] > 0.0 ? 1 : -1;
        ++q;
    }
}

static int evaluate_one(const mpt_problem *P, int k, const int *as, int flags, double *centre, double *radius,
                        int *n_rows, int *row_ids, double *rows_out, double *lam,
                        double *lam_centre, double *z, int *n_aux, int *aux, double *dwork, int *iwork,
                        long long *stats) {
    const int m = P->m, n = P->n, nz = P->nz, R = ROWS(P), n1 = n + 1, K = nz + 1;
    double *Lc = dwork;                  /* K x K  M_AS = L Q */
    double *Ut = Lc + (size_t)K * K;     /* K x K  (L')^-1, upper triangular */
    double *Mi = Ut + (size_t)K * K;     /* K x K  (L L')^-1 */
    double *Qa = Mi + (size_t)K * K;     /* K x nz orthonormal active rows */
    double *Wl = Qa + (size_t)K * nz;    /* K x (n+1)  L^-1 D_AS */
    double *wn = Wl + (size_t)K * n1;    /* K  norms of the rows of Wl */
    double *g = wn + K;                  /* K  Q M_i' */
    double *ul = g + K;                  /* nz x (n+1)  u law Q' Wl */
    double *CA = ul + (size_t)nz * n1;   /* R x (n+1): Chebyshev rows [a, 1] */
    double *Cb = CA + (size_t)R * n1;    /* R */
    double *NA = Cb + R;                 /* R x n normalised rows */
    double *Nb = NA + (size_t)R * n;     /* R */
    double *scale = Nb + R;              /* K  scales of the multiplier rows */
    double *xp = scale + K;              /* n + 2 */
    double *cobj = xp + (n + 2);         /* n + 1 */
    double *row = cobj + n1;             /* n + 1 */
    double *lexc = row + n1;             /* K */
    double *scratch = lexc + K;          /* R + n: slacks at the centre, ray direction */
    double *lpw = scratch + R + n;
    int *rid = iwork;                    /* R: row id of each valid row */
    int *keep = rid + R;                 /* R */
    int *order = keep + R;               /* R */
    int *alias = order + R;              /* R */
    unsigned char *skip = (unsigned char *)(alias + R); /* R bytes in R ints */
    unsigned char *cand = (unsigned char *)(alias + 2 * R); /* R bytes in R ints */
    int *lpi = alias + 3 * R;
    double *pkw = lpw + lp_work_doubles(R, n1);                  /* primal KKT solve */
    double *warm_x = pkw + mpt_primal_work_doubles(nz, nz + 1, n); /* WARM_VERTICES x n vertices */
    double *warm_f = warm_x + (size_t)WARM_VERTICES * n;           /* their LP factors, 2 n^2 each */
    int *pki = lpi + lp_work_ints(R, n1);                         /* 2 nz + 1 */
    int *warm_w = pki + 2 * nz + 1;                               /* WARM_VERTICES x n working sets */
    int *warm_n = warm_w + (size_t)WARM_VERTICES * n;             /* their sizes */

    *n_aux = 0;
    if (k > K) return EVAL_LICQ; /* more rows than the work arrays hold: dependent anyway */
    if (k > 0) {
        int p = active_qr(P, k, as, Lc, Qa);
        if (p >= 0) {
            *n_aux = dependency_support(k, as, p, Lc, Mi, aux);
            return EVAL_LICQ;
        }
    }
    if (k > nz) { /* rounding let a dependent set through the residual test */
        for (int i = 0; i < k; ++i) aux[i] = as[i];
        *n_aux = k;
        return EVAL_LICQ;
    }
    /* Wl = L^-1 D_AS (forward substitution), Ut = (L')^-1, Mi = Ut Ut' */
    for (int i = 0; i < k; ++i) {
        double *wi = Wl + (size_t)i * n1;
        const double *Di = P->D + (size_t)as[i] * n1;
        for (int c = 0; c < n1; ++c) {
            double r = Di[c];
            for (int l = 0; l < i; ++l) r -= Lc[(size_t)i * k + l] * Wl[(size_t)l * n1 + c];
            wi[c] = r / Lc[(size_t)i * k + i];
        }
        wn[i] = sqrt(vdot(wi, wi, n1));
    }
    for (int col = 0; col < k; ++col) /* column col of (L')^-1: solve L' x = e_col (upper) */
        for (int i = k - 1; i >= 0; --i) {
            double r = (i == col) ? 1.0 : 0.0;
            for (int l = i + 1; l < k; ++l) r -= Lc[(size_t)l * k + i] * Ut[(size_t)l * k + col];
            Ut[(size_t)i * k + col] = r / Lc[(size_t)i * k + i];
        }
    for (int i = 0; i < k; ++i)
        for (int j = 0; j < k; ++j) {
            double s = 0.0;
            for (int l = 0; l < k; ++l) s += Ut[(size_t)i * k + l] * Ut[(size_t)j * k + l];
            Mi[(size_t)i * k + j] = s;
        }
    /* multiplier law lambda = -(L')^-1 Wl and its scale */
    for (int i = 0; i < k; ++i) {
        double *li = lam + (size_t)i * n1;
        double ref = 0.0;
        for (int c = 0; c < n1; ++c) li[c] = 0.0;
        for (int l = i; l < k; ++l) {
            double u = Ut[(size_t)i * k + l];
            const double *wl = Wl + (size_t)l * n1;
            for (int c = 0; c < n1; ++c) li[c] -= u * wl[c];
            ref += fabs(u) * wn[l];
        }
        scale[i] = ref;
    }
    /* least-distance solution u = Q' Wl and optimiser z = Zf + R^-1 u */
    for (int r = 0; r < nz; ++r)
        for (int c = 0; c < n1; ++c) {
            double s = 0.0;
            for (int l = 0; l < k; ++l) s += Qa[(size_t)l * nz + r] * Wl[(size_t)l * n1 + c];
            ul[(size_t)r * n1 + c] = s;
        }
    for (int r = 0; r < nz; ++r)
        for (int c = 0; c < n1; ++c) {
            double s = P->Zf[(size_t)r * n1 + c];
            for (int l = r; l < nz; ++l) s += P->Rinv[(size_t)r * nz + l] * ul[(size_t)l * n1 + c];
            z[(size_t)r * n1 + c] = s;
        }

    /* half-spaces a'theta <= b: lambda_i >= 0 and mu_j >= 0, normalised; constant rows tested */
    int nv = 0, weak = 0, pos = 0;
    for (int i = 0; i < m; ++i) {
        double ref;
        if (pos < k && as[pos] == i) {
            const double *li = lam + (size_t)pos * n1;
            for (int c = 0; c < n1; ++c) row[c] = li[c];
            ref = scale[pos];
            ++pos;
        } else {
            /* mu_i = d_i - g' Wl with g = Q M_i'; its lexicographic coefficients are -(L')^-1 g */
            const double *Di = P->D + (size_t)i * n1;
            const double *mi = P->M + (size_t)i * nz;
            ref = P->dnorm[i];
            for (int c = 0; c < n1; ++c) row[c] = Di[c];
            for (int q = 0; q < k; ++q) {
                g[q] = vdot(Qa + (size_t)q * nz, mi, nz);
                const double *wq = Wl + (size_t)q * n1;
                for (int c = 0; c < n1; ++c) row[c] -= g[q] * wq[c];
                ref += fabs(g[q]) * wn[q];
            }
            for (int q = 0; q < k; ++q) {
                double b = 0.0;
                for (int l = q; l < k; ++l) b += Ut[(size_t)q * k + l] * g[l];
                lexc[q] = -b;
            }
        }
        /* value(theta) = row[:n] theta + row[n] >= 0  <=>  -row[:n] theta <= row[n] */
        double na = sqrt(vdot(row, row, n));
        double cst = row[n];
        int is_lambda = pos > 0 && as[pos - 1] == i;
        if (!(na > P->tol_zero * ref)) {
            if (cst < -P->tol_zero * ref) return EVAL_EMPTY;
            if (cst > P->tol_zero * ref) continue;
            /* identically zero: the lexicographic perturbation decides (degenerate sets) */
            int sign;
            if (is_lambda) {
                int p = pos - 1;
                for (int q = 0; q < k; ++q) lexc[q] = -Mi[(size_t)q * k + p];
                sign = lex_sign(k, as, lexc, -1);
            } else {
                sign = lex_sign(k, as, lexc, i);
            }
            if (sign < 0) {
                if (*n_aux < R) aux[(*n_aux)++] = i;
                weak = 1;
            }
            continue;
        }
        double *a = NA + (size_t)nv * n, l1 = 0.0;
        for (int c = 0; c < n; ++c) {
            a[c] = -row[c] / na;
            l1 += fabs(a[c]);
        }
        Nb[nv] = cst / na;
        /* over the unit box a'theta ranges over [-|a|_1, |a|_1] */
        if (Nb[nv] < -l1 - P->tol_feas) return EVAL_EMPTY;
        if (Nb[nv] > l1 + P->tol_red) continue; /* implied by the box: never a facet, never binds the ball */
        rid[nv] = i;
        ++nv;
    }
    /* the box rows: theta_j <= 1 (id m + j) and -theta_j <= 1 (id m + n + j) */
    for (int s = 0; s < 2; ++s)
        for (int j = 0; j < n; ++j) {
            double *a = NA + (size_t)nv * n;
            for (int c = 0; c < n; ++c) a[c] = 0.0;
            a[j] = s == 0 ? 1.0 : -1.0;
            Nb[nv] = 1.0;
            rid[nv] = m + s * n + j;
            ++nv;
        }

    /* Chebyshev LP: maximise r s.t. a'theta + r <= b */
    double r0 = 1.0;
    for (int i = 0; i < nv; ++i) {
        double *ca = CA + (size_t)i * n1;
        for (int c = 0; c < n; ++c) ca[c] = NA[(size_t)i * n + c];
        ca[n] = 1.0;
        Cb[i] = Nb[i];
        if (Nb[i] < r0) r0 = Nb[i];
    }
    for (int c = 0; c < n; ++c) {
        xp[c] = 0.0;
        cobj[c] = 0.0;
    }
    xp[n] = r0;
    cobj[n] = 1.0;
    double obj;
    int iters;
    int st = lp_maximise(nv, n1, CA, Cb, cobj, 0, xp, INFINITY, P->max_lp_iter, &obj, &iters, lpw, lpi);
    stats[STAT_LP] += 1;
    stats[STAT_LP_ITER] += iters;
    if (st != LP_OPTIMAL) {
        stats[STAT_LP_FAIL] += 1;
        return EVAL_LPFAIL;
    }
    *radius = xp[n];
    for (int c = 0; c < n; ++c) centre[c] = xp[c];
    if (xp[n] < -P->tol_feas) return EVAL_EMPTY;
    /* a non-empty region of a set the lexicographic rule rejects: the walk goes on from it */
    if (weak) return EVAL_WEAK;
    if (xp[n] < P->tol_radius) return EVAL_LOWER;

    for (int i = 0; i < nv; ++i) keep[i] = 1;
    if (flags & EVAL_MINIMAL) {
        /* rows implied by the box alone: max over the box of a'theta is |a|_1 */
        for (int i = 0; i < nv; ++i) {
            if (rid[i] >= m) continue;
            double l1 = 0.0;
            for (int c = 0; c < n; ++c) l1 += fabs(NA[(size_t)i * n + c]);
            if (l1 <= Nb[i] - P->tol_red) keep[i] = 0;
        }
        /* box rows first, so that a constraint row equal to a box face is the one dropped */
        int o = 0;
        for (int i = nv - 2 * n; i < nv; ++i) order[o++] = i;
        for (int i = 0; i < nv - 2 * n; ++i) order[o++] = i;
        remove_redundant(P, nv, NA, Nb, centre, order, skip, keep, alias, xp, Cb, scratch, scratch + R,
                         cand, warm_x, warm_w, warm_n, warm_f, lpw, lpi, stats);
        /* constraint rows identical to a kept constraint facet: the walk crosses them too */
        for (int j = 0; j < nv; ++j) {
            int i = alias[j];
            if (i >= 0 && keep[i] && rid[i] < m && rid[j] < m && *n_aux < R) aux[(*n_aux)++] = rid[j];
        }
    }
    int q = 0;
    for (int i = 0; i < nv; ++i) {
        if (!keep[i]) continue;
        row_ids[q] = rid[i];
        double *ro = rows_out + (size_t)q * n1;
        for (int c = 0; c < n; ++c) ro[c] = NA[(size_t)i * n + c];
        ro[n] = Nb[i];
        ++q;
    }
    *n_rows = q;
    /* on failure the dual-form laws stay, and their values at the centre are summed in long double */
    if (!(flags & EVAL_PRIMAL_LAWS) ||
        mpt_primal_laws(P, k, as, MPT_PRIMAL_REFINE_STEPS, centre, z, lam, lam_centre, pkw, pki) != 0)
        for (int i = 0; i < k; ++i) {
            const double *li = lam + (size_t)i * n1;
            long double v = (long double)li[n];
            for (int c = 0; c < n; ++c) v += (long double)li[c] * (long double)centre[c];
            lam_centre[i] = (double)v;
        }
    return EVAL_FULL;
}

int mpt_evaluate_batch(const mpt_problem *P, int n_cand, const int *offsets, const int *indices, int flags,
                       int *status, double *centres, double *radii, int *n_rows, int *row_ids, double *rows,
                       double *lams, double *lam_centres, double *zs, int *n_aux, int *aux,
                       double *dwork, int *iwork, long long *stats) {
    const int n = P->n, nz = P->nz, R = ROWS(P), n1 = n + 1;
    for (int c = 0; c < n_cand; ++c) {
        int k = offsets[c + 1] - offsets[c];
        radii[c] = -INFINITY;
        n_rows[c] = 0;
        status[c] = evaluate_one(P, k, indices + offsets[c], flags, centres + (size_t)c * n, radii + c, n_rows + c,
                                 row_ids + (size_t)c * R, rows + (size_t)c * R * n1,
                                 lams + (size_t)c * nz * n1,
                                 lam_centres + (size_t)c * nz, zs + (size_t)c * nz * n1, n_aux + c,
                                 aux + (size_t)c * R, dwork, iwork, stats);
    }
    return 0;
}

/* Points are tested in blocks of LOCATE_BLOCK against one region at a time, so each region's rows
 * are read once per block instead of once per point (the scan is bound by memory otherwise). */
#define LOCATE_BLOCK 32

void mpt_locate(int n, long long n_regions, const long long *offsets, const double *A, const double *b,
                long long n_points, const double *X, double tol_out, double tol_in, int *first, int *inner) {
    for (long long p0 = 0; p0 < n_points; p0 += LOCATE_BLOCK) {
        int np = n_points - p0 < LOCATE_BLOCK ? (int)(n_points - p0) : LOCATE_BLOCK;
        const double *Xb = X + (size_t)p0 * n;
        int *fb = first + p0, *cb = inner + p0;
        for (int p = 0; p < np; ++p) {
            fb[p] = -1;
            cb[p] = 0;
        }
        for (long long r = 0; r < n_regions; ++r) {
            const long long lo = offsets[r], hi = offsets[r + 1];
            long long hint = lo; /* the row that rejected the block's previous point: tried first */
            for (int p = 0; p < np; ++p) {
                const double *x = Xb + (size_t)p * n;
                if (vdot(A + (size_t)hint * n, x, n) - b[hint] > tol_out) continue; /* outside */
                double vmax = -INFINITY;
                for (long long i = lo; i < hi; ++i) {
                    double v = vdot(A + (size_t)i * n, x, n) - b[i];
                    if (v > vmax) {
                        vmax = v;
                        if (vmax > tol_out) {
                            hint = i;
                            break;
                        }
                    }
                }
                if (vmax <= tol_out && fb[p] < 0) fb[p] = (int)r;
                if (vmax <= -tol_in) ++cb[p];
            }
        }
    }
}
