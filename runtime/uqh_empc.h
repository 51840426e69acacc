/*
 * uqh_empc.h - embeddable C99 evaluator of the uqh-empc explicit MPC tables.
 *
 * Fixed, reviewed code: the tables come as data-only files written by
 * `uqh-empc export-c` (static const arrays and one uqh_empc_controller descriptor per
 * controller). The evaluator implements the point-location contract of
 * docs/table-format.md ("Point location (the runtime contract)", schema 3) operation for
 * operation, so the double build is bit-for-bit equal to a scalar reference loop.
 *
 * Needs only <stdint.h> and <stddef.h> (and <immintrin.h> in the AVX lanes build, below): no
 * malloc, no stdio, no recursion, no libm.
 * Every call is bounded (the tree walk by the recorded depth, the list checks by the
 * array lengths) and every index is checked against the array lengths of the
 * descriptor, so a corrupted descriptor returns UQH_EMPC_STATUS_BAD_TABLE instead of
 * reading out of bounds or looping. The functions keep no state: they are reentrant and
 * thread-safe.
 *
 * Build options (define them identically for this file, the exported data files
 * and every file including this header):
 *   UQH_EMPC_USE_FLOAT       compute in float (default: double)
 *   UQH_EMPC_STORAGE_FLOAT   the table arrays are float (default: double); must match
 *                            the --precision given to `uqh-empc export-c` (the exported
 *                            data header stops the build with #error otherwise)
 *   UQH_EMPC_MAX_THETA       largest n_theta of a descriptor (default 16)
 *   UQH_EMPC_MAX_OUTPUTS     largest n_u of a descriptor (default 4)
 *   UQH_EMPC_MAX_RATE_CELLS  largest number of rate cells per axis of the attitude
 *                            switching grid (default 8)
 *   UQH_EMPC_SUM_LANES       4: every dot product in four lanes (lane k sums the terms
 *                            i = k mod 4 left to right, then (s0 + s1) + (s2 + s3)) instead
 *                            of the contract's left-to-right sum: shorter chains of
 *                            additions, 6-10 % faster first moves on the attitude modes of an
 *                            AMD Zen 4 (benchmarks/BENCHMARKS.md); results equal to the default
 *                            build within rounding (the same region except within rounding of
 *                            a split or facet), bit for bit only with a reference in the same order.
 *                            Where the compiler targets AVX (-mavx, -mavx2, -march=native on a
 *                            processor with it) and the compute is double, the lanes are the four
 *                            elements of one AVX register: the same sums bit for bit, 0.81-0.84
 *                            of the scalar lanes' time per attitude first move on a Zen 3
 *                            (benchmarks/BENCHMARKS.md; includes <immintrin.h>, nothing else)
 *   UQH_EMPC_NO_SIMD         keep the scalar lanes where the compiler targets AVX
 * Do not compile with -ffast-math (or -ffinite-math-only): the finiteness test and the
 * operation order rely on IEEE semantics. Use -ffp-contract=off for results equal to
 * the contract's reference bit for bit (no fused multiply-add).
 */
#ifndef UQH_EMPC_H
#define UQH_EMPC_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* 6.0: the active-set representation and symmetry (table-format schema 4). A descriptor's
 * representation is UQH_EMPC_REP_LAWS (5.4's fields) or UQH_EMPC_REP_ACTIVE_SET (the tree and
 * its lists name regions, each with its candidate active sets; one KKT solve per candidate,
 * certified by the signs of its multipliers and slacks; none certified:
 * UQH_EMPC_STATUS_UNCERTIFIED, no move). The active-set representation computes in double in
 * every build (its KKT data are double arrays; an active set's Gram block can be nearly singular,
 * which float arithmetic cannot certify): its normalisation, tree walk and KKT solves; the input
 * and the move stay in uqh_empc_real. A stored
 * descriptor may hold a fundamental domain of its stabiliser (elements, keys): the evaluation maps
 * t into it first and the move back. A mapped descriptor (representative != NULL) holds only its
 * box and normalisation and evaluates its representative's tables through its image map. The law
 * index is the stored table's index times the stabiliser's order plus the element used.
 * 5.4: the four-lane sums (UQH_EMPC_SUM_LANES=4) and the normalisation in AVX registers where the
 * compiler targets AVX and the compute is double: the same operations in the same order, the same
 * results bit for bit as the scalar lanes; the descriptor and the default build unchanged.
 * 5.3: axis splits: the descriptor gains len_tree_axis and tree_axis, the axis of every split
 * row that is a unit vector (-1 for the others; NULL: none marked). The walk decides such a
 * split by t_i <= c (the row's sum 1 * t_i plus zero terms has that value), without the dot
 * product's loads and chain of additions: the same decisions, the same results
 * as 5.2, faster where the tree splits along the coordinate axes (attitude-2: 4.5 of its 8.7
 * levels per uniform query).
 * 5.2: the build option UQH_EMPC_SUM_LANES=4 (four-lane dot products); the default build is 5.1's.
 * 5.1: the tree walk takes one level per step, its decision a branch that a predicting
 * processor runs ahead of (5.0 formed a node's and both children's splits together and took the
 * first of the two decisions without a branch: a chain of dependent loads and sums per step);
 * the dot products enter a written-out run of terms by one jump on n; the finiteness test, the
 * normalisation and the box test are one pass. The same sums in the same order, the same
 * statuses: the same results as 5.0, 16-20 % faster on the seed set (paired; 29-31 % along a
 * closed loop).
 * 5.0: resolved list rows (export-c --layout fast, the default): the descriptor gains len_list_rows,
 * list_row_offsets and list_rows, each list entry's tested rows in order, so that pass 1 reads an
 * entry's row references in one run instead of its region's offsets, rows and mask (6-18 %
 * faster on the seed set's attitude modes); NULL (--layout compact): as 4.2. The same results.
 * 4.2: the dot products' first 16 terms are written out instead of a counted loop (the same
 * sums in the same order: the same results as 4.1).
 * 4.1: the tree walk forms a node's and its children's dot products together, then takes the
 * two decisions, and pass 1 of a list keeps no row values (the same results as 4.0).
 * 4.0: list masks (schema 3): a list entry tests only the rows of its region that its mask
 * selects (the descriptor gains list_masks after list_regions).
 * 3.0: uqh_empc_evaluate returns the status and writes the (int64) law index to an
 * out-parameter (2.x returned the law index as an int, limited to 2^31 - 1). */
#define UQH_EMPC_VERSION_MAJOR 6
#define UQH_EMPC_VERSION_MINOR 0
/** Table-format schema the evaluator implements (docs/table-format.md). */
#define UQH_EMPC_SCHEMA 4

/* Status codes: the values of uqh_empc.runtime.Status (a test parses these lines).
 * uqh_empc_evaluate returns UQH_EMPC_STATUS_OK (0) or the negated status. */
#define UQH_EMPC_STATUS_OK 0          /* evaluated */
#define UQH_EMPC_STATUS_CLIPPED 1     /* the caller clipped theta to the box (never returned here) */
#define UQH_EMPC_STATUS_OUTSIDE_BOX 2 /* theta outside the box: nothing evaluated */
#define UQH_EMPC_STATUS_NON_FINITE 3  /* a NaN or infinite input: nothing evaluated */
#define UQH_EMPC_STATUS_BAD_TABLE 4   /* an invalid descriptor or argument: nothing evaluated */
#define UQH_EMPC_STATUS_UNCERTIFIED 5 /* active-set: no candidate certified (proved impossible in the box) */

#ifndef UQH_EMPC_MAX_THETA
#define UQH_EMPC_MAX_THETA 16
#endif
#ifndef UQH_EMPC_MAX_OUTPUTS
#define UQH_EMPC_MAX_OUTPUTS 4
#endif
#ifndef UQH_EMPC_MAX_RATE_CELLS
#define UQH_EMPC_MAX_RATE_CELLS 8
#endif
/* The limits of the table contract (mpt.table_contract; a test checks these lines). */
#ifndef UQH_EMPC_MAX_ELEMENTS
#define UQH_EMPC_MAX_ELEMENTS 16 /* stabiliser elements of a stored table */
#endif
#ifndef UQH_EMPC_MAX_ROWS
#define UQH_EMPC_MAX_ROWS 64 /* constraint rows of an active-set table */
#endif
#ifndef UQH_EMPC_MAX_ACTIVE
#define UQH_EMPC_MAX_ACTIVE 16 /* rows of one active set */
#endif

/* representation codes (mpt.table_contract.REPRESENTATIONS, in order) */
#define UQH_EMPC_REP_LAWS 0
#define UQH_EMPC_REP_ACTIVE_SET 1

/** Compute precision. */
#ifdef UQH_EMPC_USE_FLOAT
typedef float uqh_empc_real;
#else
typedef double uqh_empc_real;
#endif

/** Storage precision of the table arrays (separate from the compute precision). */
#ifdef UQH_EMPC_STORAGE_FLOAT
typedef float uqh_empc_store;
#define UQH_EMPC_STORAGE_IS_FLOAT 1
#else
typedef double uqh_empc_store;
#define UQH_EMPC_STORAGE_IS_FLOAT 0
#endif

/* node_hp codes of the leaves (docs/table-format.md) */
#define UQH_EMPC_LEAF (-1)      /* node_next is the region */
#define UQH_EMPC_LIST_LEAF (-2) /* node_next is the list */

/**
 * A signed permutation of the parameters and of the first move: (g t)_i = sign[i] * t[perm[i]],
 * (g u)_j = u_sign[j] * u[u_perm[j]] (exact: a copy and a sign).
 */
typedef struct uqh_empc_element {
    int8_t perm[UQH_EMPC_MAX_THETA];
    int8_t sign[UQH_EMPC_MAX_THETA];
    int8_t u_perm[UQH_EMPC_MAX_OUTPUTS];
    int8_t u_sign[UQH_EMPC_MAX_OUTPUTS];
} uqh_empc_element;

/**
 * One controller (one loop, one PWA mode): one binary search tree resolving a critical
 * region (a leaf names the region; a list leaf names a short list of regions checked by
 * their own half-spaces), the regions' per-output laws, all in normalised coordinates
 * t = (theta - center) * inv_scale. Field meanings and index conventions are those of
 * the arrays of the same names in docs/table-format.md, with every index array int32,
 * and the product of the outputs' law counts at most INT64_MAX (the law index of
 * uqh_empc_evaluate is smaller). Every array's length is recorded apart from the
 * dimensions, so that one corrupted field cannot make the evaluator read past an array
 * (both must agree). law_offsets is stored inline (entries 0..n_u are used), so a
 * descriptor with n_u <= UQH_EMPC_MAX_OUTPUTS never reads outside itself. In a float
 * build (UQH_EMPC_USE_FLOAT or UQH_EMPC_STORAGE_FLOAT) the box check uses at least
 * 1 + 2^-20 as its limit, to absorb the float rounding of t.
 */
typedef struct uqh_empc_controller {
    int32_t n_theta;       /* parameters, 1..UQH_EMPC_MAX_THETA */
    int32_t n_u;           /* outputs (first-move components), 1..UQH_EMPC_MAX_OUTPUTS */
    int32_t n_laws;        /* rows of laws (each n_theta + 1 values) */
    int32_t n_tree_hp;     /* rows of tree_hp (each n_theta + 1 values) */
    int32_t n_nodes;       /* tree nodes (root 0) */
    int32_t tree_depth;    /* most split tests on a path */
    int32_t n_lists;       /* list leaves */
    int32_t n_hyperplanes; /* rows of hyperplanes (each n_theta + 1 values) */
    int32_t n_regions;     /* critical regions */
    /* array lengths in entries */
    int32_t len_center;         /* center, inv_scale, theta_lo, theta_hi: n_theta */
    int32_t len_laws;           /* laws: n_laws * (n_theta + 1) */
    int32_t len_tree_hp;        /* tree_hp: n_tree_hp * (n_theta + 1) */
    int32_t len_nodes;          /* node_hp, node_next: n_nodes */
    int32_t len_list_offsets;   /* list_offsets: n_lists + 1 */
    int32_t len_list_regions;   /* list_regions: list_offsets[n_lists] */
    int32_t len_hyperplanes;    /* hyperplanes: n_hyperplanes * (n_theta + 1) */
    int32_t len_region_offsets; /* region_offsets: n_regions + 1 */
    int32_t len_region_rows;    /* region_rows: region_offsets[n_regions] */
    int32_t len_region_law;     /* region_law: n_regions * n_u */
    int32_t len_list_rows;      /* list_rows: list_row_offsets[len_list_regions] (0 without them) */
    int32_t len_tree_axis;      /* tree_axis: n_tree_hp (0 without it) */
    uqh_empc_real box_tol;      /* |t_i| > 1 + box_tol is outside the box (>= 0) */
    uqh_empc_real list_tol;     /* a region holds t when every row has a . t - b <= list_tol (finite) */
    const uqh_empc_store *center;    /* [n_theta] box centre */
    const uqh_empc_store *inv_scale; /* [n_theta] 1 / half-width of the box */
    const uqh_empc_store *theta_lo;  /* [n_theta] the box in original units (uqh_empc_clip); may be NULL */
    const uqh_empc_store *theta_hi;  /* [n_theta] */
    const uqh_empc_store *laws;      /* [n_laws][n_theta + 1]: scalar law l is laws[l] . [t; 1] */
    const uqh_empc_store *tree_hp;   /* [n_tree_hp][n_theta + 1]: split [d, c], left when d . t <= c */
    const int32_t *tree_axis;        /* [n_tree_hp] or NULL: i when split row h is the unit vector e_i
                                      * (d_i exactly 1, every other coefficient 0: t_i <= c), else -1 */
    const int32_t *node_hp;          /* [n_nodes] split of an internal node, UQH_EMPC_LEAF, UQH_EMPC_LIST_LEAF */
    const int32_t *node_next;        /* [n_nodes] left child (right = left + 1), a leaf's region, a list */
    const int32_t *list_offsets;     /* [n_lists + 1] list g: list_regions[list_offsets[g] .. list_offsets[g+1]) */
    const int32_t *list_regions;     /* [len_list_regions] the lists' regions, in check order */
    const uint32_t *list_masks;      /* [len_list_regions] rows an entry tests: row i of its region when
                                      * i >= 32 or bit i is set; NULL: every row */
    const int32_t *list_row_offsets; /* [len_list_regions + 1] or NULL: entry e tests the rows
                                      * list_rows[list_row_offsets[e] .. [e+1]) (resolved rows) */
    const int32_t *list_rows;        /* [len_list_rows] each entry's tested rows, in order, as
                                      * region_rows references: those its mask selects */
    const uqh_empc_store *hyperplanes;  /* [n_hyperplanes][n_theta + 1]: facet a . t <= b */
    const int32_t *region_offsets;      /* [n_regions + 1] region r: region_rows[region_offsets[r] .. [r+1]) */
    const int32_t *region_rows;         /* [len_region_rows] +(h+1): a_h . t <= b_h; -(h+1): the reverse */
    const int32_t *region_law;          /* [n_regions][n_u] law of each output (local to the output) */
    int32_t law_offsets[UQH_EMPC_MAX_OUTPUTS + 1]; /* output j: laws rows [o_j, o_j+1) */
    /* 6.0: the representation. UQH_EMPC_REP_LAWS uses the fields above; UQH_EMPC_REP_ACTIVE_SET
     * the tree (tree_hp, node_hp, node_next, list_offsets, tree_axis; a leaf's node_next names a
     * region), n_regions, len_region_offsets (n_regions + 1) and the fields below (laws,
     * hyperplanes, list_regions and the other region_* arrays unused). */
    int32_t representation;            /* UQH_EMPC_REP_LAWS or UQH_EMPC_REP_ACTIVE_SET */
    int32_t n_rows;                    /* active-set: constraint rows m, 1..UQH_EMPC_MAX_ROWS */
    int32_t n_sets;                    /* active-set: candidate active sets, n_regions..INT32_MAX - 1 */
    int32_t len_set_rows;              /* set_rows: set_offsets[n_sets] */
    double kkt_tol;                    /* the certificate's slack, relative to each row's kkt_scale (>= 0) */
    const int32_t *region_sets;        /* [n_regions + 1] region r's sets: [region_sets[r], region_sets[r+1]) */
    const int32_t *set_offsets;        /* [n_sets + 1] set s: set_rows[set_offsets[s] .. [s+1]) */
    const uint8_t *set_rows;           /* [len_set_rows] each set's rows, increasing, < n_rows */
    const uint16_t *list_regions16;    /* [len_list_regions] the lists' regions (at most 65535), in check order */
    const uint64_t *list_row_masks;    /* [n_lists] rows a list's certificate checks (bit i: row i) */
    const double *kkt_r;       /* [n_rows][n_theta + 1] residuals r = R [t; 1] (scaled) */
    const double *kkt_m;       /* [n_rows][n_rows] the unit-diagonal dual Gram matrix */
    const double *kkt_k;       /* [n_u][n_rows] du0 = Z [t; 1] - K_(:,A) lambda */
    const double *kkt_z;       /* [n_u][n_theta + 1] */
    const double *kkt_scale;   /* [n_rows] row i's largest |r_i| over the box: its slack kkt_tol * scale */
    /* 6.0: symmetry. A stored table of a fundamental domain: n_elements (1..UQH_EMPC_MAX_ELEMENTS,
     * the identity first; 0 or 1: the whole box) and the key coordinates compared lexicographically
     * (mpt.table_contract.canonical_element). A mapped controller: representative != NULL (a stored
     * descriptor), theta_mode = image(theta_rep), du0_mode = image(du0_rep); only n_theta, n_u,
     * len_center, box_tol, center, inv_scale, theta_lo and theta_hi of its own are used. */
    int32_t n_elements;
    int32_t n_keys;                    /* 0..n_theta */
    int8_t keys[UQH_EMPC_MAX_THETA];
    const uqh_empc_element *elements;  /* [n_elements] */
    const struct uqh_empc_controller *representative;
    uqh_empc_element image;
} uqh_empc_controller;

/**
 * Evaluate the first move of one controller at the parameter theta.
 *
 * @param c               the controller (from the exported data)
 * @param theta           [c->n_theta] parameter in original units (ARCHITECTURE.md section 3)
 * @param du0             [c->n_u] output: the first move; written only on success
 * @param law_per_output  [c->n_u] output: the law of each output (local to its laws);
 *                        may be NULL; written only on success
 * @param law_index       output: the law index, sum_j law_per_output[j] * prod_{i<j}
 *                        (law count of output i), in [0, product of the law counts): equal
 *                        for two parameters exactly when every output uses the same law.
 *                        int64_t: the product may exceed 2^31 (2927 x 2925 x 3756 laws in
 *                        the seed set). May be NULL; written only on success
 * Active-set descriptors: law_per_output gets the active set for every output and law_index the
 * active set (times the stabiliser's order plus the element, as for laws).
 * @return UQH_EMPC_STATUS_OK (0) or the negated status: -UQH_EMPC_STATUS_NON_FINITE,
 *         -UQH_EMPC_STATUS_OUTSIDE_BOX, -UQH_EMPC_STATUS_BAD_TABLE, -UQH_EMPC_STATUS_UNCERTIFIED
 *         (active-set: no candidate certified).
 */
int uqh_empc_evaluate(const uqh_empc_controller *c, const uqh_empc_real *theta, uqh_empc_real *du0,
                      int32_t *law_per_output, int64_t *law_index);

/**
 * The critical region of theta (the point location of uqh_empc_evaluate without the laws), in the
 * stored table that evaluates c (its representative's for a mapped descriptor); active-set: the
 * certified active set.
 * @return the region (0..n_regions-1) or set, or the negated status of uqh_empc_evaluate.
 */
int uqh_empc_region(const uqh_empc_controller *c, const uqh_empc_real *theta);

/**
 * Clip a parameter to the controller's box (theta_lo <= theta <= theta_hi componentwise), as
 * uqh_empc.runtime.Controller does before the evaluation (D-22): report
 * UQH_EMPC_STATUS_CLIPPED for the tick when the return value is > 0.
 *
 * @param theta         [c->n_theta] parameter in original units
 * @param out           [c->n_theta] output: the clipped parameter (may equal theta); written
 *                      only on success
 * @param clipped_mask  output, may be NULL: bit i set when component i (< 32) was clipped
 * @return the number of clipped components (>= 0), -UQH_EMPC_STATUS_NON_FINITE (a NaN or
 *         infinite component) or -UQH_EMPC_STATUS_BAD_TABLE (no box in the descriptor).
 */
int uqh_empc_clip(const uqh_empc_controller *c, const uqh_empc_real *theta, uqh_empc_real *out,
                  uint32_t *clipped_mask);

/**
 * Check a descriptor once (for example at start-up): the checks of the evaluation
 * (dimensions, lengths, offsets, the product of the law counts fits int64) and every
 * entry of the index arrays: each node's split and children exist and the children
 * follow their parent, each leaf's region and list exist, every list is nonempty and
 * names existing regions, every region row names an existing hyperplane, every region's
 * law of every output exists, every axis mark is -1 or the axis of a unit split row (a
 * wrong mark would change decisions; the evaluation ignores only marks outside [0, n_theta)).
 * A walk longer than the recorded depth is caught by the evaluation (BAD_TABLE).
 * @return UQH_EMPC_STATUS_OK or UQH_EMPC_STATUS_BAD_TABLE.
 * O(n_nodes + n_tree_hp * n_theta + list entries + region rows).
 */
int uqh_empc_check(const uqh_empc_controller *c);

/**
 * A strict bound of the half-plane tests of one evaluation of a laws table (a mapped descriptor:
 * its representative's; -1 for an active-set table), computed from the descriptor:
 * tree_depth plus twice the largest total row count of a list's regions (pass 1 tests at most
 * every row of the list; pass 2, taken only in a numerical gap between regions, tests them all
 * again). The exported UQH_EMPC_<LOOP>_<J>_WORST_CASE_TESTS is the tighter count of the tables
 * (the largest leaf depth plus its list's rows: every evaluation that takes no pass 2).
 * @return the bound, or -1 for an invalid descriptor (uqh_empc_check). O(list entries).
 */
int uqh_empc_worst_case_tests(const uqh_empc_controller *c);

/**
 * Mode selection of the switching MPC (the rules of uqh_empc.switching):
 * attitude: the cells of the filtered rates (phi_dot, theta_dot) on the rate grid
 * (a value exactly on an edge belongs to the cell on the side of zero; on an edge at
 * 0, to the cell above), numbered by mode_of_cells; altitude: mode 1 iff
 * |phi| <= tilt_limit and |theta| <= tilt_limit, else 2. Hysteresis (0 = off): the
 * previous mode is kept while the value stays within the band of the previous cell.
 */
typedef struct uqh_empc_switching {
    int32_t n_cells;                                 /* rate cells per axis, 1..UQH_EMPC_MAX_RATE_CELLS */
    uqh_empc_real edges[UQH_EMPC_MAX_RATE_CELLS - 1]; /* n_cells - 1 strictly increasing inner edges (rad/s) */
    /* mode j (1-based) of the cells (i_phi, i_theta): entry i_phi + n_cells * i_theta */
    int16_t mode_of_cells[UQH_EMPC_MAX_RATE_CELLS * UQH_EMPC_MAX_RATE_CELLS];
    /* cells of mode j: entries [2 (j - 1)] = i_phi, [2 (j - 1) + 1] = i_theta */
    int16_t cells_of_mode[2 * UQH_EMPC_MAX_RATE_CELLS * UQH_EMPC_MAX_RATE_CELLS];
    uqh_empc_real attitude_hysteresis; /* rad/s, >= 0 */
    uqh_empc_real tilt_limit;          /* rad, > 0 */
    uqh_empc_real altitude_hysteresis; /* rad, >= 0 */
} uqh_empc_switching;

/**
 * Attitude mode from the filtered roll and pitch rates.
 * @param previous  the mode of the previous tick (1..n_cells^2), or 0 for none
 * @return the mode j >= 1, -UQH_EMPC_STATUS_NON_FINITE for a non-finite rate, or
 *         -UQH_EMPC_STATUS_BAD_TABLE for invalid switching data or previous mode.
 */
int uqh_empc_attitude_mode(const uqh_empc_switching *s, uqh_empc_real phi_dot, uqh_empc_real theta_dot,
                           int previous);

/**
 * Altitude mode (1 level, 2 tilted) from the estimated roll and pitch angles.
 * @param previous  the mode of the previous tick (1 or 2), or 0 for none
 * @return 1 or 2, -UQH_EMPC_STATUS_NON_FINITE, or -UQH_EMPC_STATUS_BAD_TABLE.
 */
int uqh_empc_altitude_mode(const uqh_empc_switching *s, uqh_empc_real phi, uqh_empc_real theta, int previous);

#ifdef UQH_EMPC_MEASURE
/**
 * Measurement builds only (-DUQH_EMPC_MEASURE, never for control): nonzero makes every evaluation
 * exhaustive (every candidate checked in full, none accepted early; the move returned is not the
 * controller's). benchmarks/small_tables.py counts these evaluations as the static worst case.
 */
extern int uqh_empc_exhaustive;
#endif

#ifdef __cplusplus
}
#endif

#endif /* UQH_EMPC_H */
