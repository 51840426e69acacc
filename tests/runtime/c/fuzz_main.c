/*
 * Corrupted descriptors never crash the runtime: built with -fsanitize=address,undefined by
 * tests/runtime/test_c_builds.py. For every exported controller it evaluates random
 * parameters on exact-size clones (so that AddressSanitizer reports any read outside the
 * arrays), then corrupts one field or one array entry at a time (targeted cases: every
 * dimension and length off by one or huge, bad offsets, NULL arrays, bad tolerances, bad
 * child, split, leaf, list, row and law indices, every region violated (pass 2); then random
 * ones) and checks that every result is a law index or a negated status (shim_eval: also
 * that the law index is written exactly on success), that the targeted cases give BAD_TABLE
 * (from the evaluation and uqh_empc_check, or from the check alone for an entry the
 * evaluation may not reach), and that the pass-2 case still evaluates.
 * Exit status 0 on success; prints the failures.
 */
#include <stdio.h>

#include "test_shim.h"
#include "uqh_empc_tables.h"

enum { ANY = 0, ALL_BAD = 1, CHECK_BAD = 2, ALL_OK = 3 };

static uint32_t rng_state = 12345u;
static int failures = 0;

static uint32_t next_u32(void)
{
    rng_state = rng_state * 1664525u + 1013904223u;
    return rng_state;
}

static double uniform(double lo, double hi)
{
    return lo + (hi - lo) * ((double)(next_u32() >> 8) / 16777216.0);
}

static void sample(const uqh_empc_controller *c, double width, double *theta)
{
    int i;
    for (i = 0; i < c->n_theta; ++i) {
        theta[i] = (double)c->center[i] + uniform(-width, width) / (double)c->inv_scale[i];
    }
}

static int valid_result(int64_t r)
{
    return r >= 0 || r == -UQH_EMPC_STATUS_OUTSIDE_BOX || r == -UQH_EMPC_STATUS_NON_FINITE ||
           r == -UQH_EMPC_STATUS_BAD_TABLE;
}

static void fail(const char *name, const char *what, const char *why, int64_t value)
{
    printf("FAIL %s (%s): %s %lld\n", name, what, why, (long long)value);
    ++failures;
}

/* Evaluate a corrupted clone at parameters inside the box (so that the walk runs) and free it. */
static void probe(const char *name, const char *what, shim_clone *k, const uqh_empc_controller *orig, int expect)
{
    double theta[UQH_EMPC_MAX_THETA], du0[UQH_EMPC_MAX_OUTPUTS];
    int32_t laws[UQH_EMPC_MAX_OUTPUTS];
    const uqh_empc_controller *d = shim_clone_descriptor(k);
    int p, bad = 0, ok = 0;
    int64_t r;
    for (p = 0; p < 16; ++p) {
        sample(orig, 0.999, theta);
        r = shim_eval(d, theta, orig->n_theta, du0, laws);
        if (!valid_result(r) || !valid_result(shim_region(d, theta, orig->n_theta))) {
            fail(name, what, "result", r);
        }
        bad += r == -UQH_EMPC_STATUS_BAD_TABLE;
        ok += r >= 0;
    }
    if (expect == ALL_BAD && bad != 16) {
        fail(name, what, "BAD_TABLE in evaluations of 16:", bad);
    }
    if (expect == ALL_OK && ok != 16) {
        fail(name, what, "successful evaluations of 16:", ok);
    }
    if ((expect == ALL_BAD || expect == CHECK_BAD) && uqh_empc_check(d) != UQH_EMPC_STATUS_BAD_TABLE) {
        fail(name, what, "uqh_empc_check accepts it", 0);
    }
    if (expect == ALL_BAD && uqh_empc_worst_case_tests(d) != -1) {
        fail(name, what, "uqh_empc_worst_case_tests", uqh_empc_worst_case_tests(d));
    }
    shim_clone_free(k);
}

static void set_int(const char *name, const uqh_empc_controller *c, int field, int index, int32_t value, int expect)
{
    shim_clone *k = shim_clone_new(c);
    if (!shim_clone_set_int(k, field, index, value)) {
        fail(name, "set_int", "unknown field", field);
    }
    probe(name, "an int field or entry", k, c, expect);
}

static void set_real(const char *name, const uqh_empc_controller *c, int field, int index, double value, int expect)
{
    shim_clone *k = shim_clone_new(c);
    if (!shim_clone_set_real(k, field, index, value)) {
        fail(name, "set_real", "unknown field", field);
    }
    probe(name, "a real field or entry", k, c, expect);
}

static void targeted(const char *name, const uqh_empc_controller *c)
{
    static const int32_t huge[] = {INT32_MAX, INT32_MIN, -1, 1 << 30};
    volatile double zero = 0.0;
    shim_clone *k;
    int f, h, j, s, i;
    const int32_t last_row = c->len_region_rows - 1;

    for (f = 0; f < SHIM_N_SCALARS; ++f) { /* every dimension and length */
        const int32_t truth = shim_get_int(c, f);
        const int expect = f == SHIM_TREE_DEPTH ? ANY : ALL_BAD; /* a larger depth is harmless */
        for (s = -1; s <= 1; s += 2) {
            set_int(name, c, f, 0, truth + s, expect);
        }
        for (h = 0; h < 4; ++h) {
            set_int(name, c, f, 0, huge[h], f == SHIM_TREE_DEPTH && huge[h] >= 0 ? ANY : ALL_BAD);
        }
    }
    for (j = 0; j <= c->n_u; ++j) {
        for (h = 0; h < 4; ++h) {
            set_int(name, c, SHIM_LAW_OFFSET, j, huge[h], ALL_BAD);
        }
    }
    for (f = SHIM_NODE_HP; f <= SHIM_HYPERPLANES; ++f) {
        if (f != SHIM_BOX_TOL && f != SHIM_LIST_TOL && f != SHIM_THETA_LO && f != SHIM_THETA_HI) {
            k = shim_clone_new(c);
            shim_clone_set_null(k, f);
            /* no resolved list rows is the compact layout, no axis marks the full sums at every
             * split: valid; every other NULL array is not */
            probe(name, "a NULL array", k, c, f == SHIM_LIST_ROW_OFFSETS || f == SHIM_TREE_AXIS ? ALL_OK : ALL_BAD);
        }
    }
    set_real(name, c, SHIM_BOX_TOL, 0, zero / zero, ALL_BAD);
    set_real(name, c, SHIM_BOX_TOL, 0, -1.0, ALL_BAD);
    set_real(name, c, SHIM_LIST_TOL, 0, zero / zero, ALL_BAD);
    set_real(name, c, SHIM_LIST_TOL, 0, 1.0 / zero, ALL_BAD);
    /* the ends of the offsets */
    set_int(name, c, SHIM_LIST_OFFSETS, 0, 1, ALL_BAD);
    set_int(name, c, SHIM_LIST_OFFSETS, c->n_lists, c->len_list_regions + 1, ALL_BAD);
    set_int(name, c, SHIM_REGION_OFFSETS, 0, -1, ALL_BAD);
    set_int(name, c, SHIM_REGION_OFFSETS, c->n_regions, c->len_region_rows - 1, ALL_BAD);
    /* every region's laws invalid: every evaluation reaches one */
    k = shim_clone_new(c);
    for (i = 0; i < c->len_region_law; ++i) {
        shim_clone_set_int(k, SHIM_REGION_LAW, i, (i % 2) ? -1 : c->n_laws);
    }
    probe(name, "every region law", k, c, ALL_BAD);
    /* every leaf's region or list out of range: every evaluation reaches one */
    k = shim_clone_new(c);
    for (i = 0; i < c->n_nodes; ++i) {
        if (c->node_hp[i] < 0) {
            shim_clone_set_int(k, SHIM_NODE_NEXT, i, c->node_hp[i] == UQH_EMPC_LEAF ? c->n_regions : c->n_lists);
        }
    }
    probe(name, "every leaf", k, c, ALL_BAD);
    for (h = 0; h < 4; ++h) { /* the root a leaf of a region, or a list, out of range */
        k = shim_clone_new(c);
        shim_clone_set_int(k, SHIM_NODE_HP, 0, h < 2 ? UQH_EMPC_LEAF : UQH_EMPC_LIST_LEAF);
        shim_clone_set_int(k, SHIM_NODE_NEXT, 0, h % 2 ? -1 : (h < 2 ? c->n_regions : c->n_lists));
        probe(name, "root leaf", k, c, ALL_BAD);
    }
    /* every list but the last empty, every list entry or every region row out of range */
    k = shim_clone_new(c);
    for (i = 0; i < c->n_lists; ++i) {
        shim_clone_set_int(k, SHIM_LIST_OFFSETS, i, 0);
    }
    probe(name, "empty lists", k, c, c->n_lists > 1 ? CHECK_BAD : ANY);
    k = shim_clone_new(c);
    for (i = 0; i < c->len_list_regions; ++i) {
        shim_clone_set_int(k, SHIM_LIST_REGIONS, i, (i % 2) ? -1 : c->n_regions);
    }
    probe(name, "every list entry", k, c, c->n_lists > 0 ? CHECK_BAD : ANY);
    k = shim_clone_new(c);
    for (i = 0; i < c->len_region_rows; ++i) {
        shim_clone_set_int(k, SHIM_REGION_ROWS, i, (i % 3) ? ((i % 3) == 1 ? INT32_MIN : 0) : c->n_hyperplanes + 1);
    }
    probe(name, "every region row", k, c, c->len_region_rows > 0 ? CHECK_BAD : ANY);
    /* every region violated everywhere (b = -1e3 for a . t <= b): pass 2 for every list */
    k = shim_clone_new(c);
    for (i = 0; i < c->n_hyperplanes; ++i) {
        shim_clone_set_real(k, SHIM_HYPERPLANES, i * (c->n_theta + 1) + c->n_theta, -1e3);
    }
    probe(name, "pass 2 everywhere", k, c, ALL_OK);
    if (c->node_hp[0] >= 0) { /* the root */
        static const int32_t children[] = {0, -1, -5, INT32_MAX, INT32_MIN};
        set_int(name, c, SHIM_TREE_DEPTH, 0, 0, ALL_BAD);
        for (h = 0; h < 5; ++h) {
            set_int(name, c, SHIM_NODE_NEXT, 0, children[h], ALL_BAD);
        }
        set_int(name, c, SHIM_NODE_NEXT, 0, c->n_nodes - 1, ALL_BAD); /* the right child past the tree */
        set_int(name, c, SHIM_NODE_HP, 0, INT32_MAX, ALL_BAD);
        set_int(name, c, SHIM_NODE_HP, 0, c->n_tree_hp, ALL_BAD);
        set_int(name, c, SHIM_NODE_HP, 0, -7, ALL_BAD);
    }
    /* entries the evaluation may not reach: uqh_empc_check refuses them */
    set_int(name, c, SHIM_NODE_HP, c->n_nodes - 1, -3, CHECK_BAD);
    set_int(name, c, SHIM_NODE_NEXT, c->n_nodes - 1, INT32_MAX, CHECK_BAD); /* the last node is a leaf */
    if (c->len_list_regions > 0) {
        set_int(name, c, SHIM_LIST_REGIONS, c->len_list_regions - 1, c->n_regions, CHECK_BAD);
        set_int(name, c, SHIM_LIST_REGIONS, 0, -1, CHECK_BAD);
    }
    if (c->n_lists > 1) {
        set_int(name, c, SHIM_LIST_OFFSETS, 1, c->list_offsets[2] + 1, CHECK_BAD); /* decreasing */
        set_int(name, c, SHIM_LIST_OFFSETS, 1, 0, CHECK_BAD);                      /* an empty list */
    }
    set_int(name, c, SHIM_REGION_OFFSETS, 1, c->len_region_rows + 1, CHECK_BAD);
    if (c->list_row_offsets != NULL && c->len_list_rows > 0) { /* the resolved rows */
        set_int(name, c, SHIM_LIST_ROW_OFFSETS, 1, c->len_list_rows + 1, CHECK_BAD);
        set_int(name, c, SHIM_LIST_ROWS, 0, 0, CHECK_BAD);
        set_int(name, c, SHIM_LIST_ROWS, c->len_list_rows - 1, INT32_MIN, CHECK_BAD);
        set_int(name, c, SHIM_LIST_ROWS, 0, c->n_hyperplanes + 1, CHECK_BAD);
        set_int(name, c, SHIM_LIST_ROWS, c->len_list_rows - 1, -c->list_rows[c->len_list_rows - 1], CHECK_BAD);
    }
    for (h = 0, j = 0; c->tree_axis != NULL && h < c->n_tree_hp && j < 24; ++h) { /* the first 24 axis marks */
        const int32_t mark = c->tree_axis[h];
        if (mark < 0 && h >= 8) {
            continue;
        }
        j += mark >= 0;
        /* unmarked: the full sum, the same results; an oblique row marked: refused by the check */
        set_int(name, c, SHIM_TREE_AXIS, h, mark >= 0 ? -1 : 0, mark >= 0 ? ALL_OK : CHECK_BAD);
        set_int(name, c, SHIM_TREE_AXIS, h, c->n_theta, CHECK_BAD); /* outside [0, n_theta): ignored */
        set_int(name, c, SHIM_TREE_AXIS, h, INT32_MIN, CHECK_BAD);  /* by the walk, refused by the check */
        if (mark >= 0) { /* a unit row marked with another axis */
            set_int(name, c, SHIM_TREE_AXIS, h, (mark + 1) % c->n_theta, CHECK_BAD);
        }
    }
    if (last_row >= 0) {
        set_int(name, c, SHIM_REGION_ROWS, last_row, 0, CHECK_BAD);
        set_int(name, c, SHIM_REGION_ROWS, last_row, INT32_MIN, CHECK_BAD);
        set_int(name, c, SHIM_REGION_ROWS, 0, c->n_hyperplanes + 1, CHECK_BAD);
        set_int(name, c, SHIM_REGION_ROWS, 0, -c->n_hyperplanes - 1, CHECK_BAD);
    }
    set_int(name, c, SHIM_REGION_LAW, c->len_region_law - 1, c->law_offsets[c->n_u] - c->law_offsets[c->n_u - 1],
            CHECK_BAD);
}

static void random_corruptions(const char *name, const uqh_empc_controller *c, int count)
{
    static const int32_t values[] = {0, 1, -1, 2, 3, 7, 100, INT32_MAX, INT32_MIN, 1 << 20, -2};
    static const double reals[] = {0.0, -1.0, 1e308, -1e308, 1e-300};
    int q;
    for (q = 0; q < count; ++q) {
        shim_clone *k = shim_clone_new(c);
        const int field = (int)(next_u32() % (uint32_t)(SHIM_REGION_LAW + 1));
        const int32_t value = values[next_u32() % 11u];
        int index = (int)(next_u32() % 5u);
        if (field >= SHIM_NODE_HP) { /* an entry of an int array */
            const int n = shim_clone_length(k, field);
            index = n > 0 ? (int)(next_u32() % (uint32_t)n) : 0;
        }
        shim_clone_set_int(k, field, index, value);
        if (next_u32() % 4u == 0u) { /* an absurd real too */
            const int rf = SHIM_BOX_TOL + (int)(next_u32() % (uint32_t)(SHIM_HYPERPLANES - SHIM_BOX_TOL + 1));
            const int n = shim_clone_length(k, rf);
            shim_clone_set_real(k, rf, n > 0 ? (int)(next_u32() % (uint32_t)n) : 0, reals[next_u32() % 5u]);
        }
        probe(name, "random corruption", k, c, ANY);
    }
}

int main(void)
{
    int loop, mode, p, j;
    for (loop = 0; loop < 2; ++loop) {
        const int n_modes = loop == 0 ? UQH_EMPC_N_ATTITUDE_MODES : UQH_EMPC_N_ALTITUDE_MODES;
        for (mode = 1; mode <= n_modes; ++mode) {
            const uqh_empc_controller *c = shim_controller(loop, mode);
            char name[32];
            double theta[UQH_EMPC_MAX_THETA], du0[UQH_EMPC_MAX_OUTPUTS], du1[UQH_EMPC_MAX_OUTPUTS];
            int32_t laws[UQH_EMPC_MAX_OUTPUTS];
            shim_clone *k;
            if (c == NULL) {
                continue;
            }
            snprintf(name, sizeof name, "%s-%d", loop == 0 ? "attitude" : "altitude", mode);
            if (uqh_empc_check(c) != UQH_EMPC_STATUS_OK || uqh_empc_worst_case_tests(c) < c->tree_depth) {
                fail(name, "exported descriptor", "refused", 0);
            }
            /* clean evaluations on the static data and on an exact-size clone agree */
            k = shim_clone_new(c);
            for (p = 0; p < 20000; ++p) {
                int64_t r0, r1;
                sample(c, 1.02, theta);
                r0 = shim_eval(c, theta, c->n_theta, du0, laws);
                r1 = shim_eval(shim_clone_descriptor(k), theta, c->n_theta, du1, laws);
                for (j = 0; r0 >= 0 && j < c->n_u; ++j) {
                    r1 = du0[j] == du1[j] ? r1 : -100;
                }
                if (r0 != r1 || !valid_result(r0) || r0 == -UQH_EMPC_STATUS_BAD_TABLE) {
                    fail(name, "clean evaluation", "returned", r0 == r1 ? r0 : r1);
                    break;
                }
            }
            shim_clone_free(k);
            targeted(name, c);
            random_corruptions(name, c, 400);
            if (failures > 20) {
                return 1;
            }
        }
    }
    printf("%d failures\n", failures);
    return failures == 0 ? 0 : 1;
}
