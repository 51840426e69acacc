/*
 * Kernel of the search-tree construction: on which side(s) of a hyperplane does each region's
 * part inside a tree cell lie?  One small LP per region, started from a known interior point and
 * stopped once the region is seen to reach the other side.  side[i]: bit 1 the region reaches the
 * left (a'x < b - tol), bit 2 the right (a'x > b + tol); wl[i], wr[i]: points of the region's part
 * of the cell on each side (interior points for the children).
 */
#include "mpt_kernels.h"

#include <math.h>

size_t mpt_tree_work_doubles(int n, int max_rows) {
    return (size_t)max_rows * (size_t)n + (size_t)max_rows + 2 * (size_t)n + lp_work_doubles(max_rows, n) + 16;
}

size_t mpt_tree_work_ints(int n, int max_rows) { return lp_work_ints(max_rows, n) + 16; }

static double tdot(const double *a, const double *b, int n) {
    double s = 0.0;
    for (int k = 0; k < n; ++k) s += a[k] * b[k];
    return s;
}

/* Fill rows: region rows (signed references into hp; a region's minimal rows already include the box
 * faces that bound it) and the cell rows. Returns the count. */
static int gather_rows(int n, const double *hp, const long long *off, const int *refs, int r, int nc,
                       const double *cell, double *A, double *b) {
    int q = 0;
    for (long long k = off[r]; k < off[r + 1]; ++k) {
        int ref = refs[k];
        int h = (ref > 0 ? ref : -ref) - 1;
        double sgn = ref > 0 ? 1.0 : -1.0;
        const double *row = hp + (size_t)h * (n + 1);
        for (int c = 0; c < n; ++c) A[(size_t)q * n + c] = sgn * row[c];
        b[q++] = sgn * row[n];
    }
    for (int i = 0; i < nc; ++i) {
        const double *row = cell + (size_t)i * (n + 1);
        for (int c = 0; c < n; ++c) A[(size_t)q * n + c] = row[c];
        b[q++] = row[n];
    }
    return q;
}

/* Which sides of the hyperplane h'x = hb does the polytope {A x <= b} (q rows) reach, p inside it?
 * Returns flags (1: left, 2: right).  An LP towards +h unless p is already clearly right, towards -h
 * unless clearly left; it runs on past the crossing (up to `reach`) so the point found is well inside
 * that side: pl / pr (initialised to p) receive the points found on the left / right. */
static int classify_polytope(int n, int q, const double *A, const double *b, const double *h, double hb,
                             const double *p, double tol, double reach, int max_iter, double *c, double *x,
                             double *pl, double *pr, double *lpw, int *iwork, long long *stats) {
    double sp = tdot(h, p, n) - hb;
    int flags = 0;
    if (sp < -tol) flags |= 1;
    if (sp > tol) flags |= 2;
    for (int k = 0; k < n; ++k) pl[k] = pr[k] = p[k];
    for (int dir = 0; dir < 2; ++dir) {
        double sg = dir == 0 ? 1.0 : -1.0;
        if ((dir == 0 && (flags & 2)) || (dir == 1 && (flags & 1))) continue;
        for (int k = 0; k < n; ++k) {
            c[k] = sg * h[k];
            x[k] = p[k];
        }
        double obj;
        int iters;
        int st = lp_maximise(q, n, A, b, c, 0, x, sg * hb + reach, max_iter, &obj, &iters, lpw, iwork);
        stats[STAT_LP] += 1;
        stats[STAT_LP_ITER] += iters;
        if (st == LP_MAXITER) stats[STAT_LP_FAIL] += 1;
        if (st == LP_UNBOUNDED || st == LP_MAXITER || obj > sg * hb + tol) {
            flags |= dir == 0 ? 2 : 1;
            if (st != LP_MAXITER) {
                double *dst = dir == 0 ? pr : pl;
                for (int k = 0; k < n; ++k) dst[k] = x[k];
            }
        }
    }
    return flags;
}

void mpt_tree_classify(int n, const double *hp, const long long *off, const int *refs, int nc, const double *cell,
                       const double *h, int nreg, const int *reg, const double *pts, double tol, double reach,
                       int max_iter, int *side, double *wl, double *wr, double *dwork, int *iwork, long long *stats) {
    int max_rows = 0;
    for (int i = 0; i < nreg; ++i) {
        int q = (int)(off[reg[i] + 1] - off[reg[i]]) + nc + 2 * n;
        if (q > max_rows) max_rows = q;
    }
    double *A = dwork;
    double *b = A + (size_t)max_rows * n;
    double *c = b + max_rows;
    double *x = c + n;
    double *lpw = x + n;
    const double hb = h[n];
    for (int i = 0; i < nreg; ++i) {
        const double *p = pts + (size_t)i * n;
        double *pl = wl + (size_t)i * n, *pr = wr + (size_t)i * n;
        int q = gather_rows(n, hp, off, refs, reg[i], nc, cell, A, b);
        int flags = classify_polytope(n, q, A, b, h, hb, p, tol, reach, max_iter, c, x, pl, pr, lpw, iwork, stats);
        side[i] = flags;
    }
}

/* Is each half-space valid for a polytope?  Check k: polytope rows prow[poff[k]..poff[k+1]) (signed
 * references into hp), test row test_ref[k], interior point pts[k].  valid[k] = 1 when the maximum of
 * a'x over the polytope is at most b + tol (one LP, stopped as soon as it exceeds that). */
void mpt_rows_valid(int n, const double *hp, int nchecks, const long long *poff, const int *prow,
                    const int *test_ref, const double *pts, double tol, int max_iter, int *valid, double *dwork,
                    int *iwork, long long *stats) {
    int max_rows = 0;
    for (int k = 0; k < nchecks; ++k) {
        int q = (int)(poff[k + 1] - poff[k]);
        if (q > max_rows) max_rows = q;
    }
    double *A = dwork;
    double *b = A + (size_t)max_rows * n;
    double *c = b + max_rows;
    double *x = c + n;
    double *lpw = x + n;
    long long one[2];
    for (int k = 0; k < nchecks; ++k) {
        one[0] = poff[k];
        one[1] = poff[k + 1];
        int q = gather_rows(n, hp, one, prow, 0, 0, 0, A, b);
        int ref = test_ref[k];
        int h = (ref > 0 ? ref : -ref) - 1;
        double sgn = ref > 0 ? 1.0 : -1.0;
        const double *row = hp + (size_t)h * (n + 1);
        for (int i = 0; i < n; ++i) {
            c[i] = sgn * row[i];
            x[i] = pts[(size_t)k * n + i];
        }
        double bound = sgn * row[n], obj;
        int iters;
        int st = lp_maximise(q, n, A, b, c, 0, x, bound + tol, max_iter, &obj, &iters, lpw, iwork);
        stats[STAT_LP] += 1;
        stats[STAT_LP_ITER] += iters;
        if (st == LP_MAXITER) stats[STAT_LP_FAIL] += 1;
        valid[k] = st == LP_OPTIMAL && obj <= bound + tol;
    }
}

/* ---------------------------------------------------------------------------------------------
 * The whole tree construction (offline kernel: allocates with malloc).
 * ------------------------------------------------------------------------------------------- */
#include <stdlib.h>
#include <string.h>

typedef struct {
    int node;       /* node id */
    int depth;
    int parent;     /* item index of the parent (-1 for the root) */
    int hp;         /* split hyperplane that led here (original index) */
    int side;       /* +1: left (a'x <= b), -1: right */
    long long ro;   /* region list offset in the pool */
    int k;          /* number of regions */
} tree_item;

typedef struct {
    void *p;
    size_t len, cap, elem;
} vec;

static int vec_reserve(vec *v, size_t extra) {
    if (v->len + extra <= v->cap) return 1;
    size_t cap = v->cap ? v->cap : 1024;
    while (cap < v->len + extra) cap *= 2;
    void *q = realloc(v->p, cap * v->elem);
    if (!q) return 0;
    v->p = q;
    v->cap = cap;
    return 1;
}

static unsigned long long xorshift(unsigned long long *s) {
    unsigned long long x = *s;
    x ^= x << 13;
    x ^= x >> 7;
    x ^= x << 17;
    return *s = x;
}

typedef struct {
    int n, H, N, n_laws;
    const double *hp;
    const long long *off;
    const int *refs;
    const int *law;
} tree_data;

/* distinct laws among regions regs[0..k) selected by mask (NULL: all); marks is n_laws ints */
static int count_laws(const tree_data *T, const int *regs, int k, const unsigned char *sel, int *marks, int *gen) {
    ++*gen;
    int c = 0;
    for (int i = 0; i < k; ++i) {
        if (sel && !sel[i]) continue;
        int l = T->law[regs[i]];
        if (marks[l] != *gen) {
            marks[l] = *gen;
            ++c;
        }
    }
    return c;
}

/* Split quality (lower is better): the larger child's share of the regions (balance and
 * duplication, as Tondel et al.) plus the larger child's share of the laws. */
static double split_score(int nL, int nR, int k, int lawsL, int lawsR, int nl) {
    double regions = (double)(nL > nR ? nL : nR) / k;
    double laws = (double)(lawsL > lawsR ? lawsL : lawsR) / nl;
    return regions + laws + 1e-6 * (double)(nL + nR) / k;
}

int mpt_build_tree(int n, int H, const double *hp, int N, const long long *off, const int *refs, const int *law,
                   int n_laws, const double *centres, const double *radii, const double *bbox, int max_candidates,
                   int exact_candidates,
                   double tol, double reach, int max_depth, int max_lp_iter, unsigned long long seed, int node_cap,
                   int leaf_size, int *lists, long long list_cap, long long *list_len_out,
                   int *node_hp, int *node_next, int *n_nodes_out, int *depth_max_out, double *depth_sum_out,
                   int *n_leaves_out, int *empty_leaves_out, long long *stats) {
    tree_data T = {n, H, N, n_laws, hp, off, refs, law};
    int status = 0, n_nodes = 1, depth_max = 0, n_leaves = 0, empty = 0;
    long long list_len = 0;
    double depth_sum = 0.0;
    unsigned long long rng = seed * 2862933555777941757ULL + 3037000493ULL;
    if (rng == 0) rng = 88172645463325252ULL;
    int max_q = 0;
    for (int r = 0; r < N; ++r)
        if ((int)(off[r + 1] - off[r]) > max_q) max_q = (int)(off[r + 1] - off[r]);
    int max_rows = max_q + max_depth + 1;
    vec items = {0, 0, 0, sizeof(tree_item)}, pool = {0, 0, 0, sizeof(int)}, pts = {0, 0, 0, sizeof(double)};
    int *lawmark = calloc((size_t)(n_laws > 0 ? n_laws : 1), sizeof(int));
    int *hpmark = calloc((size_t)(H > 0 ? H : 1), sizeof(int));
    int *hpcount = calloc((size_t)(H > 0 ? H : 1), sizeof(int));
    unsigned char *hpbox = calloc((size_t)(H > 0 ? H : 1), 1);
    int *candidx = malloc((size_t)(H > 0 ? H : 1) * sizeof(int));
    int *cand = malloc((size_t)(H > 0 ? H : 1) * sizeof(int));
    double *score = malloc((size_t)(max_candidates + 1) * sizeof(double));
    int *corder = malloc((size_t)(max_candidates + 1) * sizeof(int));
    double *A = malloc((size_t)max_rows * (size_t)n * sizeof(double));
    double *b = malloc((size_t)max_rows * sizeof(double));
    double *cellA = malloc(((size_t)max_depth + 1) * (size_t)n * sizeof(double));
    double *cellb = malloc(((size_t)max_depth + 1) * sizeof(double));
    double *lpw = malloc(lp_work_doubles(max_rows, n) * sizeof(double) + 64);
    int *lpi = malloc(lp_work_ints(max_rows, n) * sizeof(int) + 64);
    double cvec[256], x[256];
    int lgen = 0, hgen = 0;
    if (n > 256 || !lawmark || !hpmark || !hpcount || !hpbox || !candidx || !cand || !score || !corder || !A || !b || !cellA || !cellb ||
        !lpw || !lpi) {
        status = -4;
        goto done;
    }
    for (int h = 0; h < H; ++h) {
        candidx[h] = -1;
        /* faces of the unit box never separate regions inside it: never candidates */
        const double *row = hp + (size_t)h * (n + 1);
        int nnz = 0;
        for (int c = 0; c < n; ++c) nnz += fabs(row[c]) > 1e-12;
        if (nnz == 1 && fabs(fabs(row[n]) - 1.0) <= 1e-12) hpbox[h] = 1;
    }
    /* root item: every region with its Chebyshev centre */
    if (!vec_reserve(&items, 1) || !vec_reserve(&pool, (size_t)N) || !vec_reserve(&pts, (size_t)N * n)) {
        status = -4;
        goto done;
    }
    for (int r = 0; r < N; ++r) ((int *)pool.p)[r] = r;
    memcpy(pts.p, centres, (size_t)N * n * sizeof(double));
    pool.len = (size_t)N;
    pts.len = (size_t)N * n;
    ((tree_item *)items.p)[0] = (tree_item){0, 0, -1, -1, 0, 0, N};
    items.len = 1;
    node_hp[0] = -1;
    node_next[0] = 0;

    for (size_t it = 0; it < items.len; ++it) {
        tree_item item = ((tree_item *)items.p)[it];
        const int k = item.k;
        int *regs = (int *)pool.p + item.ro;
        double *P = (double *)pts.p + (size_t)item.ro * n;
        int nl = count_laws(&T, regs, k, 0, lawmark, &lgen);
        if (nl <= 1) {
            node_hp[item.node] = -1;
            node_next[item.node] = k > 0 ? law[regs[0]] : 0;
            if (k == 0) ++empty;
            ++n_leaves;
            depth_sum += item.depth;
            if (item.depth > depth_max) depth_max = item.depth;
            continue;
        }
        if (k <= leaf_size || item.depth >= max_depth) {
        list_leaf:
            /* list leaf: the few regions left (or those no facet separates) are told apart by
             * their own half-spaces at query time */
            if (list_len + k + 1 > list_cap) {
                status = -1;
                goto done;
            }
            node_hp[item.node] = -2;
            node_next[item.node] = (int)list_len;
            lists[list_len++] = k;
            for (int i = 0; i < k; ++i) lists[list_len++] = regs[i];
            ++n_leaves;
            depth_sum += item.depth;
            if (item.depth > depth_max) depth_max = item.depth;
            continue;
        }
        /* the cell: hyperplanes on the path (marked so they are not candidates again) */
        ++hgen;
        int nc_rows = 0;
        for (int p = (int)it; ((tree_item *)items.p)[p].parent >= 0; p = ((tree_item *)items.p)[p].parent) {
            const tree_item *q = (const tree_item *)items.p + p;
            const double *row = hp + (size_t)q->hp * (n + 1);
            for (int c = 0; c < n; ++c) cellA[(size_t)nc_rows * n + c] = q->side * row[c];
            cellb[nc_rows++] = q->side * row[n];
            hpmark[q->hp] = hgen;
        }
        /* candidates: facets of the node's regions, not on the path, counted by how many regions
         * have them as a facet (long shared boundaries split without cutting regions) */
        int ncand = 0;
        for (int i = 0; i < k; ++i)
            for (long long j = off[regs[i]]; j < off[regs[i] + 1]; ++j) {
                int h = (refs[j] > 0 ? refs[j] : -refs[j]) - 1;
                if (hpbox[h]) continue;
                if (hpmark[h] == hgen) {
                    if (hpcount[h] > 0) ++hpcount[h];
                    continue;
                }
                hpmark[h] = hgen;
                hpcount[h] = 1;
                cand[ncand++] = h;
            }
        for (int p = (int)it; ((tree_item *)items.p)[p].parent >= 0; p = ((tree_item *)items.p)[p].parent)
            hpcount[((tree_item *)items.p)[p].hp] = 0; /* path hyperplanes were marked before: never counted */
        if (ncand == 0) goto list_leaf;
        if (ncand > max_candidates) {
            /* half the most shared facets, half a seeded sample of the rest */
            int top = max_candidates / 2;
            for (int c = 0; c < top; ++c) { /* partial selection sort by count (ties: lower index first) */
                int best = c;
                for (int j = c + 1; j < ncand; ++j)
                    if (hpcount[cand[j]] > hpcount[cand[best]] ||
                        (hpcount[cand[j]] == hpcount[cand[best]] && cand[j] < cand[best]))
                        best = j;
                int t = cand[c];
                cand[c] = cand[best];
                cand[best] = t;
            }
            for (int c = top; c < max_candidates; ++c) {
                int j = c + (int)(xorshift(&rng) % (unsigned long long)(ncand - c));
                int t = cand[c];
                cand[c] = cand[j];
                cand[j] = t;
            }
            ncand = max_candidates;
        }
        for (int c = 0; c < ncand; ++c) candidx[cand[c]] = c;
        /* estimated sides: facet membership is exact, otherwise the inscribed ball around the point */
        size_t kc = (size_t)k * ncand;
        unsigned char *onL = malloc(kc ? kc : 1), *onR = malloc(kc ? kc : 1);
        unsigned char *selL = malloc((size_t)k + 1), *selR = malloc((size_t)k + 1);
        unsigned char *bestL = malloc((size_t)k + 1), *bestR = malloc((size_t)k + 1);
        double *wl = malloc(((size_t)k * n + 1) * sizeof(double)), *wr = malloc(((size_t)k * n + 1) * sizeof(double));
        double *bwl = malloc(((size_t)k * n + 1) * sizeof(double)), *bwr = malloc(((size_t)k * n + 1) * sizeof(double));
        if (!onL || !onR || !selL || !selR || !bestL || !bestR || !wl || !wr || !bwl || !bwr) {
            free(onL); free(onR); free(selL); free(selR); free(bestL); free(bestR);
            free(wl); free(wr); free(bwl); free(bwr);
            status = -4;
            goto done;
        }
        for (int i = 0; i < k; ++i) {
            const double *p = P + (size_t)i * n;
            double rad = radii[regs[i]];
            const double *blo = bbox ? bbox + (size_t)regs[i] * 2 * n : 0, *bhi = blo ? blo + n : 0;
            for (int c = 0; c < ncand; ++c) {
                const double *row = hp + (size_t)cand[c] * (n + 1);
                if (blo) { /* the region's bounding box: it can only reach a side its box reaches */
                    double mn = 0.0, mx = 0.0;
                    for (int cc = 0; cc < n; ++cc) {
                        double u = row[cc] * blo[cc], v = row[cc] * bhi[cc];
                        mn += u < v ? u : v;
                        mx += u < v ? v : u;
                    }
                    onL[(size_t)i * ncand + c] = mn < row[n] - tol;
                    onR[(size_t)i * ncand + c] = mx > row[n] + tol;
                } else {
                    double d = tdot(row, p, n) - row[n];
                    onL[(size_t)i * ncand + c] = d <= rad;
                    onR[(size_t)i * ncand + c] = d >= -rad;
                }
            }
            for (long long j = off[regs[i]]; j < off[regs[i] + 1]; ++j) {
                int h = (refs[j] > 0 ? refs[j] : -refs[j]) - 1;
                int c = candidx[h];
                if (c < 0 || c >= ncand || cand[c] != h) continue;
                onL[(size_t)i * ncand + c] = refs[j] > 0;
                onR[(size_t)i * ncand + c] = refs[j] < 0;
            }
        }
        for (int c = 0; c < ncand; ++c) {
            int all_both = 1, nL = 0, nR = 0;
            for (int i = 0; i < k; ++i) {
                selL[i] = onL[(size_t)i * ncand + c];
                selR[i] = onR[(size_t)i * ncand + c];
                nL += selL[i];
                nR += selR[i];
                if (!(selL[i] && selR[i])) all_both = 0;
            }
            int lawsL = count_laws(&T, regs, k, selL, lawmark, &lgen);
            int lawsR = count_laws(&T, regs, k, selR, lawmark, &lgen);
            score[c] = all_both ? INFINITY : split_score(nL, nR, k, lawsL, lawsR, nl);
            corder[c] = c;
        }
        for (int c = 0; c < ncand; ++c) candidx[cand[c]] = -1;
        /* insertion sort of the candidates by score (stable) */
        for (int c = 1; c < ncand; ++c) {
            int v = corder[c], j = c - 1;
            while (j >= 0 && score[corder[j]] > score[v]) {
                corder[j + 1] = corder[j];
                --j;
            }
            corder[j + 1] = v;
        }
        /* exact classification of the best candidates (one LP per region and direction) */
        int best_h = -1, best_strict = 0, tried = 0;
        double best_score = INFINITY;
        for (int oc = 0; oc < ncand; ++oc) {
            int c = corder[oc];
            if (score[c] == INFINITY) break;
            const double *row = hp + (size_t)cand[c] * (n + 1);
            int nL = 0, nR = 0;
            for (int i = 0; i < k; ++i) {
                const double *p = P + (size_t)i * n;
                double *pl = wl + (size_t)i * n, *pr = wr + (size_t)i * n;
                int q = 0;
                for (long long j = off[regs[i]]; j < off[regs[i] + 1]; ++j, ++q) {
                    int ref = refs[j];
                    int h = (ref > 0 ? ref : -ref) - 1;
                    double sg = ref > 0 ? 1.0 : -1.0;
                    for (int cc = 0; cc < n; ++cc) A[(size_t)q * n + cc] = sg * hp[(size_t)h * (n + 1) + cc];
                    b[q] = sg * hp[(size_t)h * (n + 1) + n];
                }
                for (int j = 0; j < nc_rows; ++j, ++q) {
                    for (int cc = 0; cc < n; ++cc) A[(size_t)q * n + cc] = cellA[(size_t)j * n + cc];
                    b[q] = cellb[j];
                }
                int flags = classify_polytope(n, q, A, b, row, row[n], p, tol, reach, max_lp_iter, cvec, x, pl, pr,
                                              lpw, lpi, stats);
                selL[i] = (flags & 1) != 0;
                selR[i] = (flags & 2) != 0;
                nL += selL[i];
                nR += selR[i];
            }
            if (nL == k && nR == k) continue; /* cuts every region: no progress */
            int lawsL = count_laws(&T, regs, k, selL, lawmark, &lgen);
            int lawsR = count_laws(&T, regs, k, selR, lawmark, &lgen);
            int strict = (nL < k && nR < k) || (lawsL < nl && lawsR < nl);
            double sc = split_score(nL, nR, k, lawsL, lawsR, nl);
            if (best_h < 0 || (strict && !best_strict) || (strict == best_strict && sc < best_score)) {
                best_h = cand[c];
                best_strict = strict;
                best_score = sc;
                memcpy(bestL, selL, (size_t)k);
                memcpy(bestR, selR, (size_t)k);
                memcpy(bwl, wl, (size_t)k * n * sizeof(double));
                memcpy(bwr, wr, (size_t)k * n * sizeof(double));
            }
            ++tried;
            if (tried >= exact_candidates && best_strict) break;
        }
        if (best_h < 0) {
            free(onL); free(onR); free(selL); free(selR); free(bestL); free(bestR);
            free(wl); free(wr); free(bwl); free(bwr);
            goto list_leaf;
        }
        if (n_nodes + 2 > node_cap) {
            free(onL); free(onR); free(selL); free(selR); free(bestL); free(bestR);
            free(wl); free(wr); free(bwl); free(bwr);
            status = -1;
            goto done;
        }
        int left = n_nodes;
        n_nodes += 2;
        node_hp[item.node] = best_h;
        node_next[item.node] = left;
        node_hp[left] = node_hp[left + 1] = -1;
        node_next[left] = node_next[left + 1] = 0;
        for (int s = 0; s < 2; ++s) {
            const unsigned char *sel = s == 0 ? bestL : bestR;
            const double *w = s == 0 ? bwl : bwr;
            int cnt = 0;
            for (int i = 0; i < k; ++i) cnt += sel[i];
            if (!vec_reserve(&items, 1) || !vec_reserve(&pool, (size_t)cnt) || !vec_reserve(&pts, (size_t)cnt * n)) {
                free(onL); free(onR); free(selL); free(selR); free(bestL); free(bestR);
                free(wl); free(wr); free(bwl); free(bwr);
                status = -4;
                goto done;
            }
            /* pool and pts may have moved: refresh the parent's pointers before reading them */
            regs = (int *)pool.p + item.ro;
            tree_item child = {left + s, item.depth + 1, (int)it, best_h, s == 0 ? 1 : -1, (long long)pool.len, cnt};
            int *cr = (int *)pool.p + pool.len;
            double *cp = (double *)pts.p + pts.len;
            int q = 0;
            for (int i = 0; i < k; ++i) {
                if (!sel[i]) continue;
                cr[q] = regs[i];
                memcpy(cp + (size_t)q * n, w + (size_t)i * n, (size_t)n * sizeof(double));
                ++q;
            }
            pool.len += (size_t)cnt;
            pts.len += (size_t)cnt * n;
            ((tree_item *)items.p)[items.len++] = child;
        }
        free(onL); free(onR); free(selL); free(selR); free(bestL); free(bestR);
        free(wl); free(wr); free(bwl); free(bwr);
    }
done:
    *list_len_out = list_len;
    *n_nodes_out = n_nodes;
    *depth_max_out = depth_max;
    *depth_sum_out = depth_sum;
    *n_leaves_out = n_leaves;
    *empty_leaves_out = empty;
    free(items.p); free(pool.p); free(pts.p); free(lawmark); free(hpmark); free(hpcount); free(hpbox); free(candidx); free(cand);
    free(score); free(corder); free(A); free(b); free(cellA); free(cellb); free(lpw); free(lpi);
    return status;
}

/* Support intervals of polytopes given by signed references (2 LPs per direction, from an
 * interior point): out[r] = [lo (D), hi (D)] with lo_d = min d'x, hi_d = max d'x over region r,
 * clipped to [-clip_d, clip_d] (the unit box's own interval, |d|_1). */
void mpt_region_support(int n, const double *hp, int N, const long long *off, const int *refs, const double *centres,
                        int D, const double *dirs, int max_iter, double *out, double *dwork, int *iwork,
                        long long *stats) {
    int max_rows = 0;
    for (int r = 0; r < N; ++r)
        if ((int)(off[r + 1] - off[r]) > max_rows) max_rows = (int)(off[r + 1] - off[r]);
    double *A = dwork;
    double *b = A + (size_t)max_rows * n;
    double *c = b + max_rows;
    double *x = c + n;
    double *lpw = x + n;
    for (int r = 0; r < N; ++r) {
        int q = gather_rows(n, hp, off, refs, r, 0, 0, A, b);
        for (int k = 0; k < D; ++k) {
            const double *d = dirs + (size_t)k * n;
            double clip = 0.0;
            for (int i = 0; i < n; ++i) clip += fabs(d[i]);
            for (int s = 0; s < 2; ++s) {
                for (int i = 0; i < n; ++i) {
                    c[i] = s == 0 ? -d[i] : d[i];
                    x[i] = centres[(size_t)r * n + i];
                }
                double obj;
                int iters;
                int st = lp_maximise(q, n, A, b, c, 0, x, INFINITY, max_iter, &obj, &iters, lpw, iwork);
                stats[STAT_LP] += 1;
                stats[STAT_LP_ITER] += iters;
                if (st != LP_OPTIMAL) { /* unbounded or failed: fall back to the box's interval */
                    stats[STAT_LP_FAIL] += st == LP_MAXITER;
                    obj = clip;
                }
                double v = s == 0 ? -obj : obj;
                if (v < -clip) v = -clip;
                if (v > clip) v = clip;
                out[(size_t)r * 2 * D + (size_t)s * D + k] = v;
            }
        }
    }
}

