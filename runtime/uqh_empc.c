/*
 * uqh_empc.c - embeddable C99 evaluator of the uqh-empc explicit MPC tables.
 * See uqh_empc.h for the API and docs/table-format.md for the contract implemented here.
 *
 * No malloc, no stdio, no recursion, no libm; only <stdint.h> and <stddef.h> (and <immintrin.h>
 * in the four-lane build where the compiler targets AVX).
 */
#include "uqh_empc.h"

/* The four-lane sums in one AVX register, where the compiler targets AVX (-mavx, -mavx2,
 * -march=native on an x86-64 that has it) and the compute precision is double: the same lanes,
 * the same additions in the same order as the scalar four-lane sums, so the same results bit for
 * bit, with a quarter of the multiplications, additions and loads. UQH_EMPC_NO_SIMD keeps the
 * scalar lanes. The only header beyond <stdint.h> and <stddef.h>, and only then. */
#if defined(UQH_EMPC_SUM_LANES) && defined(__AVX__) && !defined(UQH_EMPC_USE_FLOAT) && !defined(UQH_EMPC_NO_SIMD)
#define UQH_EMPC_AVX_LANES 1
#include <immintrin.h>
#endif

/* The regions and the offsets are int32 and returned as int (uqh_empc_region,
 * uqh_empc_worst_case_tests): int must hold them (C99 only promises 16 bits). */
typedef char uqh_empc_int_holds_int32[(sizeof(int) >= sizeof(int32_t)) ? 1 : -1];

#define UQH_EMPC_BAD (-UQH_EMPC_STATUS_BAD_TABLE)

/* UQH_EMPC_MEASURE: a measurement build, never for control. It defines the global
 * uqh_empc_exhaustive (uqh_empc.h); while it is nonzero every candidate of a list is checked in
 * full (no test stops at its first failure) and none is accepted early: a laws list always goes on
 * to pass 2, an active-set list returns the largest candidate's move after checking them all, and
 * the domain map compares every key of every element and maps through the element it picks. The
 * same compiled code runs both ways (the early exits are runtime decisions of this build), so in
 * this build an evaluation ending in a leaf executes at most the instructions of an exhaustive
 * evaluation in that leaf: benchmarks/small_tables.py counts these as the static bound. */
#ifdef UQH_EMPC_MEASURE
int uqh_empc_exhaustive = 0;
#define UQH_EMPC_EARLY_EXIT (!uqh_empc_exhaustive)
#else
#define UQH_EMPC_EARLY_EXIT 1
#endif

#if defined(UQH_EMPC_USE_FLOAT) || defined(UQH_EMPC_STORAGE_FLOAT)
/* In float, t = (theta - center) * inv_scale carries a few float rounding errors (and a
 * float 1 + 1e-9 is 1): a parameter clipped to the box must never be refused, so the box
 * check uses at least 1 + 2^-20 (about 8 float ulps of 1). The double build uses the
 * table's 1 + box_tolerance exactly, as the contract does. */
#define UQH_EMPC_MIN_BOX_LIMIT ((uqh_empc_real)1.00000095367431640625)
#endif

/* Finite without libm: x - x is 0 for a finite x and NaN for an infinity or a NaN. */
static int uqh_empc_finite(uqh_empc_real x)
{
    return (x - x) == (uqh_empc_real)0;
}

static int uqh_empc_all_finite(const uqh_empc_real *x, int32_t n)
{
    int32_t i;
    for (i = 0; i < n; ++i) {
        if (!uqh_empc_finite(x[i])) {
            return 0;
        }
    }
    return 1;
}

static uqh_empc_real uqh_empc_abs(uqh_empc_real x)
{
    return x < (uqh_empc_real)0 ? -x : x;
}

/* a * b equals len (a >= 0, b >= 1; the product in 64 bits, so it fits int32 when equal) */
static int uqh_empc_len_ok(int32_t len, int32_t a, int32_t b)
{
    return a >= 0 && (int64_t)a * (int64_t)b == (int64_t)len;
}

/* The box and normalisation every descriptor has (a mapped one: only these of its own). */
static int uqh_empc_box_ok(const uqh_empc_controller *c)
{
    return c->center != NULL && c->inv_scale != NULL && c->n_theta >= 1 && c->n_theta <= UQH_EMPC_MAX_THETA &&
           c->n_u >= 1 && c->n_u <= UQH_EMPC_MAX_OUTPUTS && c->len_center == c->n_theta &&
           uqh_empc_finite(c->box_tol) && c->box_tol >= (uqh_empc_real)0;
}

/* The O(1) checks of the tree shared by both representations, and of the symmetry fields. */
static int uqh_empc_tree_ok(const uqh_empc_controller *c, int32_t n_payload)
{
    const int32_t w = c->n_theta + 1;
    if (c->tree_hp == NULL || c->node_hp == NULL || c->node_next == NULL || c->list_offsets == NULL ||
        c->n_nodes < 1 || c->tree_depth < 0 || c->n_lists < 0 || c->n_lists == INT32_MAX || n_payload < 1 ||
        n_payload == INT32_MAX || !uqh_empc_len_ok(c->len_tree_hp, c->n_tree_hp, w) || c->len_nodes != c->n_nodes ||
        c->len_list_offsets != c->n_lists + 1 || c->list_offsets[0] != 0 ||
        c->list_offsets[c->n_lists] != c->len_list_regions || c->len_list_regions < 0) {
        return 0;
    }
    if (c->tree_axis != NULL && c->len_tree_axis != c->n_tree_hp) {
        return 0; /* the axis marks: one per split row */
    }
    if (c->n_elements < 0 || c->n_elements > UQH_EMPC_MAX_ELEMENTS || (c->n_elements > 1 && c->elements == NULL) ||
        c->n_keys < 0 || c->n_keys > c->n_theta || (c->n_elements > 1 && c->n_keys < 1)) {
        return 0;
    }
    return 1;
}

/* The O(1) checks of an active-set descriptor beyond the tree. */
static int uqh_empc_active_set_ok(const uqh_empc_controller *c)
{
    if (c->list_regions16 == NULL || c->list_row_masks == NULL || c->region_sets == NULL || c->set_offsets == NULL ||
        c->set_rows == NULL || c->kkt_r == NULL || c->kkt_m == NULL || c->kkt_k == NULL || c->kkt_z == NULL ||
        c->n_rows < 1 || c->n_rows > UQH_EMPC_MAX_ROWS || c->n_regions < 1 || c->n_regions > 65535 ||
        c->len_region_offsets != c->n_regions + 1 || c->n_sets < c->n_regions || c->n_sets == INT32_MAX ||
        c->region_sets[0] != 0 || c->region_sets[c->n_regions] != c->n_sets || c->set_offsets[0] != 0 ||
        c->set_offsets[c->n_sets] != c->len_set_rows || c->len_set_rows < 0) {
        return 0;
    }
    return uqh_empc_tree_ok(c, c->n_regions) && uqh_empc_finite(c->kkt_tol) && c->kkt_tol >= (uqh_empc_real)0;
}

static int uqh_empc_laws_ok(const uqh_empc_controller *c);

/* The O(1) checks of every call: dimensions, lengths, pointers, the ends of the offsets; a mapped
 * descriptor's own box and its representative's (a stored descriptor of the same dimensions). */
static int uqh_empc_descriptor_ok(const uqh_empc_controller *c)
{
    const uqh_empc_controller *s;
    if (c == NULL || !uqh_empc_box_ok(c)) {
        return 0;
    }
    s = c->representative != NULL ? c->representative : c;
    if (s != c && (s->representative != NULL || !uqh_empc_box_ok(s) || s->n_theta != c->n_theta || s->n_u != c->n_u)) {
        return 0;
    }
    if (s->representation == UQH_EMPC_REP_ACTIVE_SET) {
        return uqh_empc_active_set_ok(s);
    }
    return s->representation == UQH_EMPC_REP_LAWS && uqh_empc_laws_ok(s);
}

/* The O(1) checks of a laws descriptor. */
static int uqh_empc_laws_ok(const uqh_empc_controller *c)
{
    int32_t w, j;
    int64_t product = 1;
    if (c == NULL || c->center == NULL || c->inv_scale == NULL || c->laws == NULL || c->tree_hp == NULL ||
        c->node_hp == NULL || c->node_next == NULL || c->list_offsets == NULL || c->list_regions == NULL ||
        c->hyperplanes == NULL || c->region_offsets == NULL || c->region_rows == NULL || c->region_law == NULL) {
        return 0;
    }
    if (c->n_theta < 1 || c->n_theta > UQH_EMPC_MAX_THETA || c->n_u < 1 || c->n_u > UQH_EMPC_MAX_OUTPUTS ||
        c->n_laws < 1 || c->n_nodes < 1 || c->tree_depth < 0 || c->n_lists < 0 || c->n_lists == INT32_MAX ||
        c->n_regions < 1 || c->n_regions == INT32_MAX) {
        return 0;
    }
    w = c->n_theta + 1;
    if (c->len_center != c->n_theta || !uqh_empc_len_ok(c->len_laws, c->n_laws, w) ||
        !uqh_empc_len_ok(c->len_tree_hp, c->n_tree_hp, w) || c->len_nodes != c->n_nodes ||
        c->len_list_offsets != c->n_lists + 1 || !uqh_empc_len_ok(c->len_hyperplanes, c->n_hyperplanes, w) ||
        c->len_region_offsets != c->n_regions + 1 || !uqh_empc_len_ok(c->len_region_law, c->n_regions, c->n_u)) {
        return 0;
    }
    if (c->list_offsets[0] != 0 || c->list_offsets[c->n_lists] != c->len_list_regions || c->len_list_regions < 0 ||
        c->region_offsets[0] != 0 || c->region_offsets[c->n_regions] != c->len_region_rows ||
        c->len_region_rows < 0) {
        return 0;
    }
    if (c->list_row_offsets != NULL &&
        (c->list_rows == NULL || c->len_list_rows < 0 || c->list_row_offsets[0] != 0 ||
         c->list_row_offsets[c->len_list_regions] != c->len_list_rows)) {
        return 0; /* resolved rows: offsets from 0 to their array's length */
    }
    if (!uqh_empc_tree_ok(c, c->n_regions)) {
        return 0;
    }
    if (c->law_offsets[0] != 0 || c->law_offsets[c->n_u] != c->n_laws) {
        return 0;
    }
    for (j = 0; j < c->n_u; ++j) {
        int32_t count;
        if (c->law_offsets[j + 1] <= c->law_offsets[j] || c->law_offsets[j + 1] > c->n_laws) {
            return 0; /* every output has at least one law */
        }
        count = c->law_offsets[j + 1] - c->law_offsets[j]; /* in [1, n_laws]: the offsets from 0 increase */
        /* the product of the law counts fits int64, so every law index does (it is smaller);
         * a product <= INT32_MAX times a count <= INT32_MAX is below 2^62: divide only beyond */
        if (product > INT32_MAX && product > INT64_MAX / count) {
            return 0;
        }
        product *= count;
    }
    if (c->n_elements > 1 && product > INT64_MAX / c->n_elements) {
        return 0; /* the law index times the stabiliser's order, plus the element, fits int64 */
    }
    /* also false for a NaN; a negative list_tol (shrunken regions: more pass 2) is harmless */
    return uqh_empc_finite(c->box_tol) && c->box_tol >= (uqh_empc_real)0 && uqh_empc_finite(c->list_tol);
}

#ifdef UQH_EMPC_SUM_LANES
#if UQH_EMPC_SUM_LANES != 4
#error "UQH_EMPC_SUM_LANES: only 4 lanes are implemented"
#endif
/* sum_{i<n} a[i] * t[i] in four lanes (UQH_EMPC_SUM_LANES=4): lane k sums the terms i = k mod 4
 * left to right, the sum is (s0 + s1) + (s2 + s3), lanes without terms left out (n < 4: left to
 * right). Four chains of additions a quarter as long as one, so that a decision that depends on
 * the sum is known sooner. One jump on n into a written-out sum per n (C evaluates + from left
 * to right and, without -ffast-math, keeps the grouping written here); a loop beyond 16. */
#ifdef UQH_EMPC_AVX_LANES
#define UQH_EMPC_DOT_LANES uqh_empc_dot_lanes /* below 8 terms (the AVX sum below takes the others) */
#else
#define UQH_EMPC_DOT_LANES uqh_empc_dot
#endif
#define UQH_EMPC_T(i) ((uqh_empc_real)a[i] * t[i])
#define UQH_EMPC_LANES(s0, s1, s2, s3) (((s0) + (s1)) + ((s2) + (s3)))
static inline uqh_empc_real UQH_EMPC_DOT_LANES(const uqh_empc_store *a, const uqh_empc_real *t, int32_t n)
{
    uqh_empc_real s[4];
    int32_t i;
    switch (n) {
    case 1:
        return UQH_EMPC_T(0);
    case 2:
        return UQH_EMPC_T(0) + UQH_EMPC_T(1);
    case 3:
        return (UQH_EMPC_T(0) + UQH_EMPC_T(1)) + UQH_EMPC_T(2);
    case 4:
        return UQH_EMPC_LANES(UQH_EMPC_T(0),
                              UQH_EMPC_T(1),
                              UQH_EMPC_T(2),
                              UQH_EMPC_T(3));
    case 5:
        return UQH_EMPC_LANES(UQH_EMPC_T(0) + UQH_EMPC_T(4),
                              UQH_EMPC_T(1),
                              UQH_EMPC_T(2),
                              UQH_EMPC_T(3));
    case 6:
        return UQH_EMPC_LANES(UQH_EMPC_T(0) + UQH_EMPC_T(4),
                              UQH_EMPC_T(1) + UQH_EMPC_T(5),
                              UQH_EMPC_T(2),
                              UQH_EMPC_T(3));
    case 7:
        return UQH_EMPC_LANES(UQH_EMPC_T(0) + UQH_EMPC_T(4),
                              UQH_EMPC_T(1) + UQH_EMPC_T(5),
                              UQH_EMPC_T(2) + UQH_EMPC_T(6),
                              UQH_EMPC_T(3));
    case 8:
        return UQH_EMPC_LANES(UQH_EMPC_T(0) + UQH_EMPC_T(4),
                              UQH_EMPC_T(1) + UQH_EMPC_T(5),
                              UQH_EMPC_T(2) + UQH_EMPC_T(6),
                              UQH_EMPC_T(3) + UQH_EMPC_T(7));
    case 9:
        return UQH_EMPC_LANES(UQH_EMPC_T(0) + UQH_EMPC_T(4) + UQH_EMPC_T(8),
                              UQH_EMPC_T(1) + UQH_EMPC_T(5),
                              UQH_EMPC_T(2) + UQH_EMPC_T(6),
                              UQH_EMPC_T(3) + UQH_EMPC_T(7));
    case 10:
        return UQH_EMPC_LANES(UQH_EMPC_T(0) + UQH_EMPC_T(4) + UQH_EMPC_T(8),
                              UQH_EMPC_T(1) + UQH_EMPC_T(5) + UQH_EMPC_T(9),
                              UQH_EMPC_T(2) + UQH_EMPC_T(6),
                              UQH_EMPC_T(3) + UQH_EMPC_T(7));
    case 11:
        return UQH_EMPC_LANES(UQH_EMPC_T(0) + UQH_EMPC_T(4) + UQH_EMPC_T(8),
                              UQH_EMPC_T(1) + UQH_EMPC_T(5) + UQH_EMPC_T(9),
                              UQH_EMPC_T(2) + UQH_EMPC_T(6) + UQH_EMPC_T(10),
                              UQH_EMPC_T(3) + UQH_EMPC_T(7));
    case 12:
        return UQH_EMPC_LANES(UQH_EMPC_T(0) + UQH_EMPC_T(4) + UQH_EMPC_T(8),
                              UQH_EMPC_T(1) + UQH_EMPC_T(5) + UQH_EMPC_T(9),
                              UQH_EMPC_T(2) + UQH_EMPC_T(6) + UQH_EMPC_T(10),
                              UQH_EMPC_T(3) + UQH_EMPC_T(7) + UQH_EMPC_T(11));
    case 13:
        return UQH_EMPC_LANES(UQH_EMPC_T(0) + UQH_EMPC_T(4) + UQH_EMPC_T(8) + UQH_EMPC_T(12),
                              UQH_EMPC_T(1) + UQH_EMPC_T(5) + UQH_EMPC_T(9),
                              UQH_EMPC_T(2) + UQH_EMPC_T(6) + UQH_EMPC_T(10),
                              UQH_EMPC_T(3) + UQH_EMPC_T(7) + UQH_EMPC_T(11));
    case 14:
        return UQH_EMPC_LANES(UQH_EMPC_T(0) + UQH_EMPC_T(4) + UQH_EMPC_T(8) + UQH_EMPC_T(12),
                              UQH_EMPC_T(1) + UQH_EMPC_T(5) + UQH_EMPC_T(9) + UQH_EMPC_T(13),
                              UQH_EMPC_T(2) + UQH_EMPC_T(6) + UQH_EMPC_T(10),
                              UQH_EMPC_T(3) + UQH_EMPC_T(7) + UQH_EMPC_T(11));
    case 15:
        return UQH_EMPC_LANES(UQH_EMPC_T(0) + UQH_EMPC_T(4) + UQH_EMPC_T(8) + UQH_EMPC_T(12),
                              UQH_EMPC_T(1) + UQH_EMPC_T(5) + UQH_EMPC_T(9) + UQH_EMPC_T(13),
                              UQH_EMPC_T(2) + UQH_EMPC_T(6) + UQH_EMPC_T(10) + UQH_EMPC_T(14),
                              UQH_EMPC_T(3) + UQH_EMPC_T(7) + UQH_EMPC_T(11));
    case 16:
        return UQH_EMPC_LANES(UQH_EMPC_T(0) + UQH_EMPC_T(4) + UQH_EMPC_T(8) + UQH_EMPC_T(12),
                              UQH_EMPC_T(1) + UQH_EMPC_T(5) + UQH_EMPC_T(9) + UQH_EMPC_T(13),
                              UQH_EMPC_T(2) + UQH_EMPC_T(6) + UQH_EMPC_T(10) + UQH_EMPC_T(14),
                              UQH_EMPC_T(3) + UQH_EMPC_T(7) + UQH_EMPC_T(11) + UQH_EMPC_T(15));
    default:
        break;
    }
    for (i = 0; i < 4; ++i) {
        s[i] = UQH_EMPC_T(i);
    }
    for (i = 4; i < n; ++i) {
        s[i & 3] += UQH_EMPC_T(i);
    }
    return UQH_EMPC_LANES(s[0], s[1], s[2], s[3]);
}
#undef UQH_EMPC_T
#undef UQH_EMPC_LANES
#ifdef UQH_EMPC_AVX_LANES
#ifdef UQH_EMPC_STORAGE_FLOAT
#define UQH_EMPC_LOAD4(p) _mm256_cvtps_pd(_mm_loadu_ps(p))
#define UQH_EMPC_LOAD2(p) _mm_cvtps_pd(_mm_castsi128_ps(_mm_loadl_epi64((const __m128i *)(const void *)(p))))
#else
#define UQH_EMPC_LOAD4(p) _mm256_loadu_pd(p)
#define UQH_EMPC_LOAD2(p) _mm_loadu_pd(p)
#endif
/* the products of terms i .. i + 3, and v plus them */
#define UQH_EMPC_V(i) _mm256_mul_pd(UQH_EMPC_LOAD4(a + (i)), _mm256_loadu_pd(t + (i)))
#define UQH_EMPC_ADD(v, i) _mm256_add_pd((v), UQH_EMPC_V(i))

/* v with the last m = 1, 2, 3 products (a[0 .. m) * t[0 .. m)) added to its first m lanes; the
 * other lanes kept as they are (a blend, so that a lane's -0 stays -0 as in the scalar sums);
 * nothing read beyond a[m - 1] */
static inline __m256d uqh_empc_tail(__m256d v, const uqh_empc_store *a, const uqh_empc_real *t, int32_t m)
{
    const __m128d zero = _mm_setzero_pd();
    __m128d lo = m == 1 ? _mm_set_sd((uqh_empc_real)a[0] * t[0]) : _mm_mul_pd(UQH_EMPC_LOAD2(a), _mm_loadu_pd(t));
    __m128d hi = m == 3 ? _mm_set_sd((uqh_empc_real)a[2] * t[2]) : zero;
    const __m256d w = _mm256_add_pd(v, _mm256_insertf128_pd(_mm256_castpd128_pd256(lo), hi, 1));
    return m == 1 ? _mm256_blend_pd(v, w, 1) : m == 2 ? _mm256_blend_pd(v, w, 3) : _mm256_blend_pd(v, w, 7);
}

/* The four-lane sum above with lane k in element k of one register (n >= 8; fewer terms: the
 * scalar lanes): four products per step, the last n mod 4 added to the first lanes only
 * (uqh_empc_tail); then (s0 + s1) + (s2 + s3) by one horizontal addition. */
static inline uqh_empc_real uqh_empc_dot(const uqh_empc_store *a, const uqh_empc_real *t, int32_t n)
{
    __m256d v;
    int32_t i;
    if (n < 8) {
        return uqh_empc_dot_lanes(a, t, n); /* one or two steps: the scalar lanes are as quick */
    }
    v = UQH_EMPC_ADD(UQH_EMPC_V(0), 4);
    for (i = 8; i + 4 <= n; i += 4) {
        v = UQH_EMPC_ADD(v, i);
    }
    if ((n & 3) != 0) {
        v = uqh_empc_tail(v, a + (n & ~3), t + (n & ~3), n & 3);
    }
    v = _mm256_hadd_pd(v, v); /* (s0 + s1, s0 + s1, s2 + s3, s2 + s3) */
    return _mm_cvtsd_f64(_mm_add_sd(_mm256_castpd256_pd128(v), _mm256_extractf128_pd(v, 1)));
}
#endif /* UQH_EMPC_AVX_LANES */
#else
/* sum_{i<n} a[i] * t[i], left to right.
 *
 * For n <= 16 the terms 1 .. n-1 are a written-out run entered by one jump on n (case n - 1
 * adds p[-(n-1)] * q[-(n-1)] = a[1] * t[1] and falls through to a[n-1] * t[n-1]; p and q
 * point one past the last term): a jump that takes the same way at every call for one
 * controller and is predicted, in place of 4.2's test per term (more instructions) or a
 * counted loop, whose exit was mispredicted (paired measurements, benchmarks/BENCHMARKS.md).
 * The sums and their order are the same either way. */
static inline uqh_empc_real uqh_empc_dot(const uqh_empc_store *a, const uqh_empc_real *t, int32_t n)
{
    uqh_empc_real s = (uqh_empc_real)a[0] * t[0];
    const uqh_empc_store *p = a + n;
    const uqh_empc_real *q = t + n;
    int32_t i;
    if (n > 16) {
        for (i = 1; i < n; ++i) {
            s += (uqh_empc_real)a[i] * t[i];
        }
        return s;
    }
    switch (n - 1) {
    case 15:
        s += (uqh_empc_real)p[-15] * q[-15];
        /* fall through */
    case 14:
        s += (uqh_empc_real)p[-14] * q[-14];
        /* fall through */
    case 13:
        s += (uqh_empc_real)p[-13] * q[-13];
        /* fall through */
    case 12:
        s += (uqh_empc_real)p[-12] * q[-12];
        /* fall through */
    case 11:
        s += (uqh_empc_real)p[-11] * q[-11];
        /* fall through */
    case 10:
        s += (uqh_empc_real)p[-10] * q[-10];
        /* fall through */
    case 9:
        s += (uqh_empc_real)p[-9] * q[-9];
        /* fall through */
    case 8:
        s += (uqh_empc_real)p[-8] * q[-8];
        /* fall through */
    case 7:
        s += (uqh_empc_real)p[-7] * q[-7];
        /* fall through */
    case 6:
        s += (uqh_empc_real)p[-6] * q[-6];
        /* fall through */
    case 5:
        s += (uqh_empc_real)p[-5] * q[-5];
        /* fall through */
    case 4:
        s += (uqh_empc_real)p[-4] * q[-4];
        /* fall through */
    case 3:
        s += (uqh_empc_real)p[-3] * q[-3];
        /* fall through */
    case 2:
        s += (uqh_empc_real)p[-2] * q[-2];
        /* fall through */
    case 1:
        s += (uqh_empc_real)p[-1] * q[-1];
        /* fall through */
    default:
        break;
    }
    return s;
}
#endif /* UQH_EMPC_SUM_LANES */

/* Span [lo, hi) of offsets o[i], o[i+1] inside [0, length], or 0. */
static int uqh_empc_span(const int32_t *o, int32_t i, int32_t length, int32_t *lo, int32_t *hi)
{
    *lo = o[i];
    *hi = o[i + 1];
    return *lo >= 0 && *hi >= *lo && *hi <= length;
}

/* Index of the lowest set bit of m != 0 (portable: a de Bruijn multiply, no builtin; the
 * product is taken in 64 bits and cut to 32, whatever the width of int). */
static int32_t uqh_empc_lowest_bit(uint32_t m)
{
    static const unsigned char position[32] = {0,  1,  28, 2,  29, 14, 24, 3, 30, 22, 20, 15, 25, 17, 4,  8,
                                               31, 27, 13, 23, 21, 19, 16, 7, 26, 12, 18, 6,  11, 5,  10, 9};
    const uint32_t low = m & (uint32_t)(0u - m);
    return (int32_t)position[(uint32_t)(((uint64_t)low * UINT64_C(0x077CB531)) & UINT64_C(0xffffffff)) >> 27];
}

/* v = a . t - b (or b - a . t) of the row reference ref (+-(h+1): hyperplane h, as in
 * region_rows) at t, in the contract's order. Returns 0 for an invalid reference (v not
 * written), else 1. Inline: called per row from pass 1 (both layouts) and pass 2, where a call
 * cost about 5 % of a first move's instructions. */
static inline int uqh_empc_row_value(const uqh_empc_controller *c, int32_t ref, const uqh_empc_real *t,
                                     uqh_empc_real *v)
{
    const int32_t n = c->n_theta;
    const uqh_empc_store *a;
    uqh_empc_real s;
    if (ref == 0 || ref < -c->n_hyperplanes || ref > c->n_hyperplanes) {
        return 0; /* (so ref > INT32_MIN and -ref is defined) */
    }
    a = c->hyperplanes + (size_t)((ref > 0 ? ref : -ref) - 1) * (size_t)(n + 1);
    s = uqh_empc_dot(a, t, n);
    *v = ref > 0 ? s - (uqh_empc_real)a[n] : (uqh_empc_real)a[n] - s;
    return 1;
}

/* The row references a region or a list entry tests, in order: refs[q] for the q given by
 * uqh_empc_rows_next (-1 after the last). For a region under a mask: row i of the region when
 * i >= 32 or bit i is set, lowest first; for an entry with resolved rows: its list_rows. */
typedef struct {
    const int32_t *refs;
    uint32_t mask;     /* the selected rows among the first 32, not yet given (a region under a mask) */
    int32_t lo, q, hi; /* the rows [lo, hi) of refs; q the next row from lo + 32 on (resolved: from lo) */
} uqh_empc_rows;

/* The rows of region r that mask selects; 0 for an invalid region. */
static int uqh_empc_rows_start(const uqh_empc_controller *c, int32_t r, uint32_t mask, uqh_empc_rows *it)
{
    if (r < 0 || r >= c->n_regions || !uqh_empc_span(c->region_offsets, r, c->len_region_rows, &it->lo, &it->hi)) {
        return 0;
    }
    if (it->hi - it->lo < 32) {
        mask &= ((uint32_t)1 << (it->hi - it->lo)) - 1u; /* bits beyond the region's rows select nothing */
    }
    it->refs = c->region_rows;
    it->mask = mask;
    it->q = it->lo + 32;
    return 1;
}

/* The mask of list entry e (every row without list masks). */
static uint32_t uqh_empc_entry_mask(const uqh_empc_controller *c, int32_t e)
{
    return c->list_masks != NULL ? c->list_masks[e] : ~(uint32_t)0;
}

/* The rows list entry e (valid index) tests: its resolved rows, else its region's rows under its
 * mask; 0 for an invalid span or region. */
static int uqh_empc_entry_start(const uqh_empc_controller *c, int32_t e, uqh_empc_rows *it)
{
    if (c->list_row_offsets == NULL) {
        return uqh_empc_rows_start(c, c->list_regions[e], uqh_empc_entry_mask(c, e), it);
    }
    if (!uqh_empc_span(c->list_row_offsets, e, c->len_list_rows, &it->lo, &it->hi)) {
        return 0;
    }
    it->refs = c->list_rows;
    it->mask = 0;
    it->q = it->lo;
    return 1;
}

static int32_t uqh_empc_rows_next(uqh_empc_rows *it)
{
    if (it->mask != 0) {
        const int32_t q = it->lo + uqh_empc_lowest_bit(it->mask);
        it->mask &= it->mask - 1u;
        return q;
    }
    return it->q < it->hi ? it->q++ : -1;
}

/* Whether every row of it holds at t (v <= list_tol): 1, 0 at the first violated row, -1 for an
 * invalid row reference. Pass 1 of a list: stops early and keeps no values. */
static int uqh_empc_holds(const uqh_empc_controller *c, uqh_empc_rows *it, const uqh_empc_real *t)
{
    uqh_empc_real v;
    int32_t q;
    int held = 1;
    while ((q = uqh_empc_rows_next(it)) >= 0) {
        if (!uqh_empc_row_value(c, it->refs[q], t, &v)) {
            return -1;
        }
        if (!(v <= c->list_tol)) {
            held = 0;
            if (UQH_EMPC_EARLY_EXIT) {
                return 0;
            }
        }
    }
    return held;
}

/* The largest v over the rows of it (pass 2 of a list; the first row sets it, *worst is left as
 * is without a row). Returns 0 for an invalid row reference, else 1. */
static int uqh_empc_worst_row(const uqh_empc_controller *c, uqh_empc_rows *it, const uqh_empc_real *t,
                              uqh_empc_real *worst)
{
    uqh_empc_real v;
    int32_t q;
    int first = 1;
    while ((q = uqh_empc_rows_next(it)) >= 0) {
        if (!uqh_empc_row_value(c, it->refs[q], t, &v)) {
            return 0;
        }
        if (first || v > *worst) {
            *worst = v;
            first = 0;
        }
    }
    return 1;
}

/* The region of list g at t: the first holding t, else the least violated (first of ties). */
static int32_t uqh_empc_pick(const uqh_empc_controller *c, int32_t g, const uqh_empc_real *t)
{
    uqh_empc_rows it;
    int32_t lo, hi, e, best = -1;
    uqh_empc_real worst = 0, least = 0;
    if (g < 0 || g >= c->n_lists || !uqh_empc_span(c->list_offsets, g, c->len_list_regions, &lo, &hi) || hi == lo) {
        return UQH_EMPC_BAD;
    }
    for (e = lo; e < hi; ++e) { /* pass 1 */
        const int32_t r = c->list_regions[e];
        int held = -1;
        if (c->list_row_offsets == NULL) { /* the region's rows under the mask (rows_start checks r) */
            if (uqh_empc_rows_start(c, r, uqh_empc_entry_mask(c, e), &it)) {
                held = uqh_empc_holds(c, &it, t);
            }
        } else if (r >= 0 && r < c->n_regions) {
            int32_t q, end;
            held = uqh_empc_span(c->list_row_offsets, e, c->len_list_rows, &q, &end) ? 1 : -1;
            for (; (UQH_EMPC_EARLY_EXIT ? held > 0 : held >= 0) && q < end; ++q) { /* the resolved rows: one run */
                uqh_empc_real v;
                held = !uqh_empc_row_value(c, c->list_rows[q], t, &v) ? -1 : (held && v <= c->list_tol);
            }
        }
        if (held < 0 || (held > 0 && UQH_EMPC_EARLY_EXIT)) {
            return held > 0 ? r : UQH_EMPC_BAD;
        }
    }
    /* pass 2: t is in none of them (a numerical gap); each has a row, else it would hold */
    for (e = lo; e < hi; ++e) {
        (void)uqh_empc_entry_start(c, e, &it); /* checked in pass 1 */
        (void)uqh_empc_worst_row(c, &it, t, &worst);
        if (e == lo || worst < least) {
            least = worst;
            best = c->list_regions[e];
        }
    }
    return best;
}

/* The contract's tree walk of the normalised point t: the leaf node reached, or UQH_EMPC_BAD.
 *
 * One level per step, the decision a branch whose two sides load different nodes: a processor
 * that predicts it goes on to the next split's loads and product before the sum is known,
 * instead of waiting for each decision (a select of the child index, which compilers prefer
 * for a plain two-way choice, keeps every level in one chain of dependent loads and sums).
 * A split marked as an axis (tree_axis, a unit row e_i) is decided by t_i <= c: the value of
 * the row's sum 1 * t_i + 0 * t_j (t is finite here), known a few cycles after h instead of
 * after n products and their additions. A mark outside [0, n) is ignored (the full sum). */
static int32_t uqh_empc_walk(const uqh_empc_controller *c, const uqh_empc_real *t)
{
    const int32_t n = c->n_theta;
    const int32_t *node_hp = c->node_hp, *node_next = c->node_next, *axis = c->tree_axis;
    const uint32_t n_tree_hp = (uint32_t)c->n_tree_hp, last = (uint32_t)c->n_nodes - 1u;
    int32_t k = 0; /* node index, always in [0, n_nodes) */
    int32_t d, h = node_hp[0], next;

    for (d = c->tree_depth; d > 0 && h >= 0; --d) {
        const uqh_empc_store *a;
        int32_t i;
        next = node_next[k];
        if ((uint32_t)h >= n_tree_hp || (uint32_t)next >= last || next <= k) {
            return UQH_EMPC_BAD; /* the split exists; the children follow their parent and exist */
        }
        a = c->tree_hp + (size_t)h * (size_t)(n + 1);
        i = axis != NULL ? axis[h] : -1;
        if (((uint32_t)i < (uint32_t)n ? t[i] : uqh_empc_dot(a, t, n)) <= (uqh_empc_real)a[n]) {
            k = next;
            h = node_hp[next];
        } else {
            k = next + 1;
            h = node_hp[next + 1];
        }
    }
    return h < 0 ? k : UQH_EMPC_BAD; /* an internal node after tree_depth tests: corrupted */
}

/* The contract's point location (laws) of the normalised point t: the region, or UQH_EMPC_BAD. */
static int32_t uqh_empc_locate(const uqh_empc_controller *c, const uqh_empc_real *t)
{
    const int32_t k = uqh_empc_walk(c, t);
    int32_t h, next;
    if (k < 0) {
        return k;
    }
    h = c->node_hp[k];
    next = c->node_next[k];
    if (h == UQH_EMPC_LEAF) {
        return (next >= 0 && next < c->n_regions) ? next : UQH_EMPC_BAD;
    }
    if (h == UQH_EMPC_LIST_LEAF) {
        return uqh_empc_pick(c, next, t);
    }
    return UQH_EMPC_BAD; /* an invalid code */
}

/* ---- the active-set representation (mpt.table_contract.evaluate_active_set), in double -- */

#ifdef UQH_EMPC_USE_FLOAT
/* The tree walk in double (the float build's own walk computes in float). */
static int32_t uqh_empc_walk_double(const uqh_empc_controller *c, const double *t)
{
    const int32_t n = c->n_theta;
    int32_t k = 0, d, h = c->node_hp[0], next, i;
    for (d = c->tree_depth; d > 0 && h >= 0; --d) {
        const uqh_empc_store *a;
        double s;
        next = c->node_next[k];
        if ((uint32_t)h >= (uint32_t)c->n_tree_hp || (uint32_t)next >= (uint32_t)c->n_nodes - 1u || next <= k) {
            return UQH_EMPC_BAD;
        }
        a = c->tree_hp + (size_t)h * (size_t)(n + 1);
        s = (double)a[0] * t[0];
        for (i = 1; i < n; ++i) {
            s += (double)a[i] * t[i];
        }
        k = s <= (double)a[n] ? next : next + 1;
        h = c->node_hp[k];
    }
    return h < 0 ? k : UQH_EMPC_BAD;
}
#define UQH_EMPC_WALK_DOUBLE uqh_empc_walk_double
#else
#define UQH_EMPC_WALK_DOUBLE uqh_empc_walk
#endif

/* The rows of active set s (a valid index): *rows and their count, 0 for an invalid span or row. */
static int uqh_empc_set(const uqh_empc_controller *c, int32_t s, const uint8_t **rows, int32_t *k)
{
    int32_t lo, hi, i;
    if (s < 0 || s >= c->n_sets || !uqh_empc_span(c->set_offsets, s, c->len_set_rows, &lo, &hi) ||
        hi - lo > UQH_EMPC_MAX_ACTIVE) {
        return 0;
    }
    for (i = lo; i < hi; ++i) {
        if (c->set_rows[i] >= (uint32_t)c->n_rows || (i > lo && c->set_rows[i] <= c->set_rows[i - 1])) {
            return 0;
        }
    }
    *rows = c->set_rows + lo;
    *k = hi - lo;
    return 1;
}

/* sum_{i<n} a[i] * t[i] left to right, in double (the active-set representation's dot product). */
static double uqh_empc_dot_double(const double *a, const double *t, int32_t n)
{
    double s = a[0] * t[0];
    int32_t i;
    for (i = 1; i < n; ++i) {
        s += a[i] * t[i];
    }
    return s;
}

/* The rows of set s of a list whose rows are mask (bits below n_rows): 1, or 0 unless s is a set of
 * at most UQH_EMPC_MAX_ACTIVE rows, all of the list's (their order, checked by uqh_empc_check, only
 * matters to the arithmetic: a repeated row fails the solve's pivot test). */
static int uqh_empc_set_of_list(const uqh_empc_controller *c, int32_t s, uint64_t mask, const uint8_t **rows,
                                int32_t *k)
{
    int32_t lo, hi, i;
    if (s < 0 || s >= c->n_sets || !uqh_empc_span(c->set_offsets, s, c->len_set_rows, &lo, &hi) ||
        hi - lo > UQH_EMPC_MAX_ACTIVE) {
        return 0;
    }
    for (i = lo; i < hi; ++i) {
        if (c->set_rows[i] >= (uint32_t)c->n_rows || !((mask >> c->set_rows[i]) & 1u)) {
            return 0;
        }
    }
    *rows = c->set_rows + lo;
    *k = hi - lo;
    return 1;
}

/* r_i = R_i . [t; 1] of row i. */
static double uqh_empc_residual(const uqh_empc_controller *c, int32_t i, const double *t)
{
    const double *a = c->kkt_r + (size_t)i * (size_t)(c->n_theta + 1);
    return uqh_empc_dot_double(a, t, c->n_theta) + a[c->n_theta];
}

/* lambda with M_AA lambda = -r_A by LDL' (no square root), in the contract's order of operations:
 * 1, or 0 for a pivot that is not positive (dependent rows: the candidate fails). */
static int uqh_empc_kkt_solve(const uqh_empc_controller *c, const uint8_t *rows, int32_t k, const double *r,
                              double *lam)
{
    double L[UQH_EMPC_MAX_ACTIVE][UQH_EMPC_MAX_ACTIVE], d[UQH_EMPC_MAX_ACTIVE], v[UQH_EMPC_MAX_ACTIVE];
    double y[UQH_EMPC_MAX_ACTIVE];
    const size_t m = (size_t)c->n_rows;
    int32_t i, j, q;
    for (j = 0; j < k; ++j) {
        double dj = c->kkt_m[(size_t)rows[j] * m + rows[j]];
        for (q = 0; q < j; ++q) {
            v[q] = L[j][q] * d[q];
        }
        for (q = 0; q < j; ++q) {
            dj -= L[j][q] * v[q];
        }
        if (!(dj > (double)0)) {
            return 0;
        }
        d[j] = dj;
        for (i = j + 1; i < k; ++i) {
            double x = c->kkt_m[(size_t)rows[i] * m + rows[j]];
            for (q = 0; q < j; ++q) {
                x -= L[i][q] * v[q];
            }
            L[i][j] = x / dj;
        }
    }
    for (i = 0; i < k; ++i) { /* L y = -r_A */
        double x = -r[rows[i]];
        for (q = 0; q < i; ++q) {
            x -= L[i][q] * y[q];
        }
        y[i] = x;
    }
    for (i = k - 1; i >= 0; --i) { /* D L' lambda = y */
        double x = y[i] / d[i];
        for (q = i + 1; q < k; ++q) {
            x -= L[q][i] * lam[q];
        }
        lam[i] = x;
    }
    return 1;
}

/* One condition of the certificate (a multiplier or a slack of row i): 1 if its violation
 * -value / kkt_scale[i] is at most kkt_tol (the largest so far kept in *worst), else 0. */
static int uqh_empc_condition(const uqh_empc_controller *c, double value, int32_t i, double *worst)
{
    if (value < 0.0 || !UQH_EMPC_EARLY_EXIT) { /* measured: every condition as a violated one */
        const double v = -value / c->kkt_scale[i];
        if (v > c->kkt_tol) {
            return 0;
        }
        if (v > *worst) {
            *worst = v;
        }
    }
    return 1;
}

/* The candidate's violation w (>= 0: the largest of -lambda_j / kkt_scale and -s_i / kkt_scale over
 * its multipliers and the slacks of the list's rows idx[0..u) (ascending; the set's own skipped)),
 * or -1 as soon as one exceeds kkt_tol: the KKT conditions of the QP restricted to the list's rows. */
static double uqh_empc_violation(const uqh_empc_controller *c, const uint8_t *rows, int32_t k, const double *lam,
                                 const double *r, const uint8_t *idx, int32_t u)
{
    const size_t m = (size_t)c->n_rows;
    uint64_t in_set = 0;
    double worst = 0.0;
    int32_t j, p;
    int ok = 1;
    for (j = 0; j < k; ++j) {
        if (!uqh_empc_condition(c, lam[j], rows[j], &worst)) {
            ok = 0;
            if (UQH_EMPC_EARLY_EXIT) {
                return -1.0;
            }
        }
        in_set |= (uint64_t)1 << rows[j];
    }
    for (p = 0; p < u; ++p) {
        const int32_t i = idx[p];
        if (!((in_set >> i) & 1u)) {
            double x = r[i];
            const double *row = c->kkt_m + (size_t)i * m;
            for (j = 0; j < k; ++j) {
                x += row[rows[j]] * lam[j];
            }
            if (!uqh_empc_condition(c, x, i, &worst)) {
                ok = 0;
                if (UQH_EMPC_EARLY_EXIT) {
                    return -1.0;
                }
            }
        }
    }
    return ok ? worst : -1.0;
}

/* du0 = Z [t; 1] - K_(:,A) lambda. */
static void uqh_empc_kkt_move(const uqh_empc_controller *c, const uint8_t *rows, int32_t k, const double *lam,
                              const double *t, double *out)
{
    int32_t j, q;
    for (j = 0; j < c->n_u; ++j) {
        const double *z = c->kkt_z + (size_t)j * (size_t)(c->n_theta + 1);
        const double *kr = c->kkt_k + (size_t)j * (size_t)c->n_rows;
        double x = uqh_empc_dot_double(z, t, c->n_theta) + z[c->n_theta];
        for (q = 0; q < k; ++q) {
            x -= kr[rows[q]] * lam[q];
        }
        out[j] = x;
    }
}

/* The active-set evaluation at the normalised point t: the set (>= 0) and its move in out, or
 * -UQH_EMPC_STATUS_UNCERTIFIED, or UQH_EMPC_BAD. */
static int32_t uqh_empc_kkt(const uqh_empc_controller *c, const double *t, double *out)
{
    double r[UQH_EMPC_MAX_ROWS], lam[UQH_EMPC_MAX_ACTIVE];
    uint8_t idx[UQH_EMPC_MAX_ROWS];
    const uint8_t *rows;
    int32_t k, h, next, lo, hi, e, i, g, u;
    uint64_t mask;
    double worst_lam[UQH_EMPC_MAX_ACTIVE], best_lam[UQH_EMPC_MAX_ACTIVE], best_w = 0.0;
    const uint8_t *worst_rows = NULL, *best_rows = NULL;
    int32_t worst_k = -1, worst_set = 0, best_k = 0, best_set = -1;
    if (!UQH_EMPC_EARLY_EXIT) {
        for (i = 0; i < UQH_EMPC_MAX_ACTIVE; ++i) {
            lam[i] = 0.0; /* a candidate whose pivot fails leaves its multipliers unset */
        }
    }
    const int32_t leaf = UQH_EMPC_WALK_DOUBLE(c, t);
    if (leaf < 0) {
        return leaf;
    }
    h = c->node_hp[leaf];
    next = c->node_next[leaf];
    if (h == UQH_EMPC_LEAF) { /* resolved: the region's first set's law is the cell's first-move law */
        if (next < 0 || next >= c->n_regions || !uqh_empc_set(c, c->region_sets[next], &rows, &k)) {
            return UQH_EMPC_BAD;
        }
        for (i = 0; i < k; ++i) {
            r[rows[i]] = uqh_empc_residual(c, rows[i], t);
        }
        if (!uqh_empc_kkt_solve(c, rows, k, r, lam)) {
            return -UQH_EMPC_STATUS_UNCERTIFIED;
        }
        uqh_empc_kkt_move(c, rows, k, lam, t, out);
        return c->region_sets[next];
    }
    g = next;
    if (h != UQH_EMPC_LIST_LEAF || g < 0 || g >= c->n_lists ||
        !uqh_empc_span(c->list_offsets, g, c->len_list_regions, &lo, &hi) || hi == lo) {
        return UQH_EMPC_BAD;
    }
    mask = c->list_row_masks[g];
    if (c->n_rows < 64 && (mask >> c->n_rows) != 0) {
        return UQH_EMPC_BAD;
    }
    for (i = 0, u = 0; i < c->n_rows; ++i) { /* the list's rows, once: their residuals and indices */
        if ((mask >> i) & 1u) {
            r[i] = uqh_empc_residual(c, i, t);
            idx[u++] = (uint8_t)i;
        }
    }
    for (e = lo; e < hi; ++e) {
        const int32_t region = c->list_regions16[e];
        int32_t s, s_end;
        if (region >= c->n_regions || !uqh_empc_span(c->region_sets, region, c->n_sets, &s, &s_end)) {
            return UQH_EMPC_BAD;
        }
        for (; s < s_end; ++s) {
            double w;
            if (!uqh_empc_set_of_list(c, s, mask, &rows, &k)) {
                return UQH_EMPC_BAD;
            }
            if (!uqh_empc_kkt_solve(c, rows, k, r, lam)) {
                continue; /* dependent rows: not a candidate here */
            }
            w = uqh_empc_violation(c, rows, k, lam, r, idx, u);
            if (w == 0.0 && UQH_EMPC_EARLY_EXIT) { /* every multiplier and slack non-negative: the optimum */
                uqh_empc_kkt_move(c, rows, k, lam, t, out);
                return s;
            }
            if ((w >= 0.0 && (best_set < 0 || w < best_w)) || !UQH_EMPC_EARLY_EXIT) { /* the least violated so far */
                best_w = w;
                best_set = s;
                best_rows = rows;
                best_k = k;
                for (i = 0; i < k; ++i) {
                    best_lam[i] = lam[i];
                }
            }
            if (!UQH_EMPC_EARLY_EXIT && k >= worst_k) { /* measured: the largest candidate's move, the dearest */
                worst_k = k;
                worst_rows = rows;
                worst_set = s;
                for (i = 0; i < k; ++i) {
                    worst_lam[i] = lam[i];
                }
            }
        }
    }
    if (!UQH_EMPC_EARLY_EXIT && worst_rows != NULL) {
        uqh_empc_kkt_move(c, worst_rows, worst_k, worst_lam, t, out); /* every candidate checked: the dearest move */
        return worst_set;
    }
    if (best_set >= 0) { /* no candidate exact within rounding: the least violated within the tolerance */
        uqh_empc_kkt_move(c, best_rows, best_k, best_lam, t, out);
        return best_set;
    }
    return -UQH_EMPC_STATUS_UNCERTIFIED;
}

/* ---- symmetry ------------------------------------------------------------------------ */

/* The element of s's stabiliser that maps t into its fundamental domain (the lexicographically
 * largest image over the key coordinates, the first of ties) and the image in out; -1 for an
 * invalid element or key. */
static int32_t uqh_empc_canonical(const uqh_empc_controller *s, const uqh_empc_real *t, uqh_empc_real *out)
{
    const int32_t n = s->n_theta;
    uqh_empc_real keys[UQH_EMPC_MAX_THETA], image[UQH_EMPC_MAX_THETA];
    int32_t best = 0, e, j, i, q;
    for (j = 0; j < s->n_keys; ++j) {
        if ((uint32_t)s->keys[j] >= (uint32_t)n) {
            return -1;
        }
        keys[j] = t[s->keys[j]];
    }
    for (e = 1; e < s->n_elements; ++e) {
        const uqh_empc_element *g = s->elements + e;
        int decided = 0; /* +1: the image is larger at the first key that differs; -1 smaller */
        for (j = 0; j < s->n_keys; ++j) {
            const int32_t k = s->keys[j];
            uqh_empc_real v;
            if ((uint32_t)g->perm[k] >= (uint32_t)n) {
                return -1;
            }
            v = (uqh_empc_real)g->sign[k] * t[g->perm[k]];
            if (decided == 0 && v != keys[j]) {
                decided = v > keys[j] ? 1 : -1;
                if (UQH_EMPC_EARLY_EXIT) {
                    break;
                }
            }
        }
        if (decided > 0 || !UQH_EMPC_EARLY_EXIT) { /* the image's keys (measured: always formed) */
            uqh_empc_real *dst = decided > 0 ? keys : image;
            for (q = 0; q < s->n_keys; ++q) {
                dst[q] = (uqh_empc_real)g->sign[s->keys[q]] * t[g->perm[s->keys[q]]];
            }
            if (decided > 0) {
                best = e;
            }
        }
    }
    if (best == 0 && UQH_EMPC_EARLY_EXIT) {
        for (i = 0; i < n; ++i) {
            out[i] = t[i];
        }
        return 0;
    }
    for (i = 0; i < n; ++i) {
        const uqh_empc_element *g = s->elements + best;
        if ((uint32_t)g->perm[i] >= (uint32_t)n) {
            return -1;
        }
        out[i] = (uqh_empc_real)g->sign[i] * t[g->perm[i]];
    }
    return best;
}

/* u = g^-1 x for the first-move map of g: u[u_perm[j]] = u_sign[j] * x[j]; 0 for an invalid map. */
static int uqh_empc_u_inverse(const uqh_empc_element *g, int32_t n_u, const uqh_empc_real *x, uqh_empc_real *u)
{
    int32_t j;
    for (j = 0; j < n_u; ++j) {
        if ((uint32_t)g->u_perm[j] >= (uint32_t)n_u) {
            return 0;
        }
        u[g->u_perm[j]] = (uqh_empc_real)g->u_sign[j] * x[j];
    }
    return 1;
}

/* Checks and normalisation: 0, or the negated status. */
static int32_t uqh_empc_normalise(const uqh_empc_controller *c, const uqh_empc_real *theta, uqh_empc_real *t)
{
    uqh_empc_real limit;
    int32_t n, i;
    if (theta == NULL || !uqh_empc_descriptor_ok(c)) {
        return UQH_EMPC_BAD;
    }
    n = c->n_theta;
    limit = (uqh_empc_real)1 + c->box_tol;
#ifdef UQH_EMPC_MIN_BOX_LIMIT
    if (limit < UQH_EMPC_MIN_BOX_LIMIT) {
        limit = UQH_EMPC_MIN_BOX_LIMIT;
    }
#endif
    /* One pass: a non-finite theta_i gives a non-finite or NaN t_i, which fails the box test
     * (false for a NaN); so only a failed pass asks which status applies, in the contract's
     * order: any non-finite component first, then the box (also a corrupted centre or scale). */
    i = 0;
#ifdef UQH_EMPC_AVX_LANES
    {   /* four components per step, the same operations; a failed test is left to the loop below */
        const __m256d hi = _mm256_set1_pd(limit), lo = _mm256_set1_pd(-limit);
        for (; i + 4 <= n; i += 4) {
            const __m256d x = _mm256_mul_pd(_mm256_sub_pd(_mm256_loadu_pd(theta + i), UQH_EMPC_LOAD4(c->center + i)),
                                            UQH_EMPC_LOAD4(c->inv_scale + i));
            _mm256_storeu_pd(t + i, x);
            if (_mm256_movemask_pd(_mm256_and_pd(_mm256_cmp_pd(x, hi, _CMP_LE_OQ), _mm256_cmp_pd(x, lo, _CMP_GE_OQ))) != 15) {
                break;
            }
        }
    }
#endif
    for (; i < n; ++i) {
        const uqh_empc_real x = (theta[i] - (uqh_empc_real)c->center[i]) * (uqh_empc_real)c->inv_scale[i];
        t[i] = x;
        if (!(x <= limit && x >= -limit)) { /* two tests taken the same way (|x| would be a guess on the sign) */
            return uqh_empc_all_finite(theta, n) ? -UQH_EMPC_STATUS_OUTSIDE_BOX : -UQH_EMPC_STATUS_NON_FINITE;
        }
    }
    return 0;
}

/* The stored descriptor that evaluates c and the point in its fundamental domain: t mapped to the
 * representative (t_rep[perm[i]] = sign[i] t[i]) and into its domain; *element the element used.
 * 0, or UQH_EMPC_BAD for an invalid map. */
static int32_t uqh_empc_into_stored(const uqh_empc_controller *c, const uqh_empc_real *t, uqh_empc_real *t_stored,
                                    const uqh_empc_controller **stored, int32_t *element)
{
    uqh_empc_real mapped[UQH_EMPC_MAX_THETA] = {0};
    const uqh_empc_real *x = t;
    int32_t i;
    *stored = c;
    if (c->representative != NULL) {
        for (i = 0; i < c->n_theta; ++i) {
            if ((uint32_t)c->image.perm[i] >= (uint32_t)c->n_theta) {
                return UQH_EMPC_BAD;
            }
            mapped[c->image.perm[i]] = (uqh_empc_real)c->image.sign[i] * t[i];
        }
        x = mapped;
        *stored = c->representative;
    }
    if ((*stored)->n_elements > 1) {
        *element = uqh_empc_canonical(*stored, x, t_stored);
        return *element < 0 ? UQH_EMPC_BAD : 0;
    }
    for (i = 0; i < c->n_theta; ++i) {
        t_stored[i] = x[i];
    }
    *element = 0;
    return 0;
}

/* The normalised point of theta in the stored descriptor's fundamental domain: 0 or the negated status. */
static int32_t uqh_empc_prepare(const uqh_empc_controller *c, const uqh_empc_real *theta, uqh_empc_real *t_stored,
                                const uqh_empc_controller **stored, int32_t *element)
{
    uqh_empc_real t[UQH_EMPC_MAX_THETA];
    const int32_t r = uqh_empc_normalise(c, theta, t);
    return r < 0 ? r : uqh_empc_into_stored(c, t, t_stored, stored, element);
}

/* uqh_empc_kkt at the point t of the compute precision (converted exactly to double). */
static int32_t uqh_empc_kkt_at(const uqh_empc_controller *s, const uqh_empc_real *t, uqh_empc_real *out)
{
    double td[UQH_EMPC_MAX_THETA], od[UQH_EMPC_MAX_OUTPUTS];
    int32_t i, r;
    for (i = 0; i < s->n_theta; ++i) {
        td[i] = (double)t[i];
    }
    r = uqh_empc_kkt(s, td, od);
    for (i = 0; r >= 0 && i < s->n_u; ++i) {
        out[i] = (uqh_empc_real)od[i];
    }
    return r;
}

int uqh_empc_region(const uqh_empc_controller *c, const uqh_empc_real *theta)
{
    uqh_empc_real t[UQH_EMPC_MAX_THETA], out[UQH_EMPC_MAX_OUTPUTS];
    const uqh_empc_controller *s;
    int32_t element;
    const int32_t r = uqh_empc_prepare(c, theta, t, &s, &element);
    if (r < 0) {
        return (int)r;
    }
    return (int)(s->representation == UQH_EMPC_REP_LAWS ? uqh_empc_locate(s, t) : uqh_empc_kkt_at(s, t, out));
}

int uqh_empc_evaluate(const uqh_empc_controller *c, const uqh_empc_real *theta, uqh_empc_real *du0,
                      int32_t *law_per_output, int64_t *law_index)
{
    uqh_empc_real t[UQH_EMPC_MAX_THETA];
    uqh_empc_real out[UQH_EMPC_MAX_OUTPUTS], rep[UQH_EMPC_MAX_OUTPUTS];
    int32_t laws[UQH_EMPC_MAX_OUTPUTS];
    const uqh_empc_controller *s;
    int32_t r, j, element;
    int64_t index = 0, radix = 1;

    if (du0 == NULL) {
        return UQH_EMPC_BAD;
    }
    r = uqh_empc_prepare(c, theta, t, &s, &element);
    if (r < 0) {
        return (int)r;
    }
    if (s->representation == UQH_EMPC_REP_LAWS) {
        r = uqh_empc_locate(s, t);
        if (r < 0) {
            return (int)r;
        }
        for (j = 0; j < s->n_u; ++j) {
            const int32_t count = s->law_offsets[j + 1] - s->law_offsets[j];
            const int32_t law = s->region_law[(size_t)r * (size_t)s->n_u + (size_t)j];
            const uqh_empc_store *row;
            if (law < 0 || law >= count) {
                return UQH_EMPC_BAD;
            }
            row = s->laws + (size_t)(s->law_offsets[j] + law) * (size_t)(s->n_theta + 1);
            out[j] = uqh_empc_dot(row, t, s->n_theta) + (uqh_empc_real)row[s->n_theta];
            laws[j] = law;
            /* mixed radix: index += law * prod_{i<j} count_i. index < radix before and after, and
             * radix * count is at most the product of the counts, which fits int64 (checked by
             * uqh_empc_descriptor_ok): no overflow */
            index += (int64_t)law * radix;
            radix *= count;
        }
    } else {
        r = uqh_empc_kkt_at(s, t, out);
        if (r < 0) {
            return (int)r;
        }
        for (j = 0; j < s->n_u; ++j) {
            laws[j] = r;
        }
        index = r;
    }
    if (element > 0) { /* the move at the point before it was mapped into the domain */
        if (!uqh_empc_u_inverse(s->elements + element, s->n_u, out, rep)) {
            return UQH_EMPC_BAD;
        }
        for (j = 0; j < s->n_u; ++j) {
            out[j] = rep[j];
        }
    }
    if (c->representative != NULL) { /* du0_mode = image(du0_rep) */
        for (j = 0; j < c->n_u; ++j) {
            if ((uint32_t)c->image.u_perm[j] >= (uint32_t)c->n_u) {
                return UQH_EMPC_BAD;
            }
            rep[j] = (uqh_empc_real)c->image.u_sign[j] * out[c->image.u_perm[j]];
        }
        for (j = 0; j < c->n_u; ++j) {
            out[j] = rep[j];
        }
    }
    for (j = 0; j < c->n_u; ++j) {
        du0[j] = out[j];
        if (law_per_output != NULL) {
            law_per_output[j] = laws[j];
        }
    }
    if (law_index != NULL) {
        *law_index = s->n_elements > 1 ? index * s->n_elements + element : index;
    }
    return UQH_EMPC_STATUS_OK;
}

int uqh_empc_clip(const uqh_empc_controller *c, const uqh_empc_real *theta, uqh_empc_real *out,
                  uint32_t *clipped_mask)
{
    int32_t i, n, count = 0;
    uint32_t mask = 0;
    if (c == NULL || theta == NULL || out == NULL || c->theta_lo == NULL || c->theta_hi == NULL ||
        c->n_theta < 1 || c->n_theta > UQH_EMPC_MAX_THETA || c->len_center != c->n_theta) {
        return UQH_EMPC_BAD;
    }
    n = c->n_theta;
    if (!uqh_empc_all_finite(theta, n)) {
        return -UQH_EMPC_STATUS_NON_FINITE;
    }
    for (i = 0; i < n; ++i) {
        const uqh_empc_real lo = (uqh_empc_real)c->theta_lo[i], hi = (uqh_empc_real)c->theta_hi[i];
        uqh_empc_real v = theta[i];
        if (v < lo) {
            v = lo;
        } else if (v > hi) {
            v = hi;
        } else {
            out[i] = v;
            continue;
        }
        out[i] = v;
        ++count;
        if (i < 32) {
            mask |= (uint32_t)1u << i;
        }
    }
    if (clipped_mask != NULL) {
        *clipped_mask = mask;
    }
    return (int)count;
}

/* Whether row a (n coefficients) is the unit vector e_i, 0 <= i < n. */
static int uqh_empc_unit_row(const uqh_empc_store *a, int32_t n, int32_t i)
{
    int32_t j;
    if (i < 0 || i >= n) {
        return 0;
    }
    for (j = 0; j < n; ++j) {
        if (a[j] != (uqh_empc_store)(j == i ? 1 : 0)) {
            return 0;
        }
    }
    return 1;
}

/* Whether perm (n entries) is a permutation of 0..n-1 and sign holds only -1 and +1. */
static int uqh_empc_signed_permutation_ok(const int8_t *perm, const int8_t *sign, int32_t n)
{
    int32_t seen[UQH_EMPC_MAX_THETA] = {0};
    int32_t i;
    for (i = 0; i < n; ++i) {
        if ((uint32_t)perm[i] >= (uint32_t)n || seen[perm[i]]++ || (sign[i] != 1 && sign[i] != -1)) {
            return 0;
        }
    }
    return 1;
}

static int uqh_empc_element_ok(const uqh_empc_element *g, int32_t n, int32_t n_u)
{
    return uqh_empc_signed_permutation_ok(g->perm, g->sign, n) && uqh_empc_signed_permutation_ok(g->u_perm, g->u_sign, n_u);
}

/* The symmetry fields of a stored descriptor: valid elements, the identity first, distinct keys. */
static int uqh_empc_check_domain(const uqh_empc_controller *c)
{
    int32_t e, i, j;
    for (e = 0; c->n_elements > 1 && e < c->n_elements; ++e) { /* 0 or 1: the whole box, no elements */
        if (!uqh_empc_element_ok(c->elements + e, c->n_theta, c->n_u)) {
            return 0;
        }
    }
    if (c->n_elements > 1) {
        for (i = 0; i < c->n_theta; ++i) {
            if (c->elements[0].perm[i] != i || c->elements[0].sign[i] != 1) {
                return 0;
            }
        }
        for (j = 0; j < c->n_u; ++j) {
            if (c->elements[0].u_perm[j] != j || c->elements[0].u_sign[j] != 1) {
                return 0;
            }
        }
    }
    for (i = 0; i < c->n_keys; ++i) {
        if ((uint32_t)c->keys[i] >= (uint32_t)c->n_theta) {
            return 0;
        }
        for (j = 0; j < i; ++j) {
            if (c->keys[j] == c->keys[i]) {
                return 0;
            }
        }
    }
    return 1;
}

/* The active-set arrays: every set valid, every list's sets within its row mask. */
static int uqh_empc_check_active_set(const uqh_empc_controller *c)
{
    int32_t s, g, e, k, i, lo, hi, r;
    const uint8_t *rows;
    for (s = 0; s < c->n_sets; ++s) {
        if (!uqh_empc_set(c, s, &rows, &k)) {
            return 0;
        }
    }
    for (r = 0; r < c->n_regions; ++r) {
        if (!uqh_empc_span(c->region_sets, r, c->n_sets, &lo, &hi) || hi == lo) {
            return 0; /* every region has a set */
        }
    }
    for (g = 0; g < c->n_lists; ++g) {
        const uint64_t mask = c->list_row_masks[g];
        if (!uqh_empc_span(c->list_offsets, g, c->len_list_regions, &lo, &hi) || hi == lo ||
            (c->n_rows < 64 && (mask >> c->n_rows) != 0)) {
            return 0;
        }
        for (e = lo; e < hi; ++e) {
            const int32_t region = c->list_regions16[e];
            if (region >= c->n_regions) {
                return 0;
            }
            for (s = c->region_sets[region]; s < c->region_sets[region + 1]; ++s) {
                (void)uqh_empc_set(c, s, &rows, &k); /* checked above */
                for (i = 0; i < k; ++i) {
                    if (!((mask >> rows[i]) & 1u)) {
                        return 0;
                    }
                }
            }
        }
    }
    return 1;
}

int uqh_empc_check(const uqh_empc_controller *c)
{
    int32_t k, g, r, j, lo, hi, e, n_payload;
    uqh_empc_real worst;
    uqh_empc_rows it;
    if (!uqh_empc_descriptor_ok(c)) {
        return UQH_EMPC_STATUS_BAD_TABLE;
    }
    if (c->representative != NULL) { /* the image map, then the representative (stored: checked in descriptor_ok) */
        if (!uqh_empc_element_ok(&c->image, c->n_theta, c->n_u)) {
            return UQH_EMPC_STATUS_BAD_TABLE;
        }
        c = c->representative;
    }
    if (!uqh_empc_check_domain(c)) {
        return UQH_EMPC_STATUS_BAD_TABLE;
    }
    n_payload = c->n_regions;
    for (k = 0; k < c->n_nodes; ++k) {
        const int32_t h = c->node_hp[k], next = c->node_next[k];
        const int ok = h >= 0 ? (h < c->n_tree_hp && next > k && next < c->n_nodes - 1)
                              : h == UQH_EMPC_LEAF ? (next >= 0 && next < n_payload)
                                                   : (h == UQH_EMPC_LIST_LEAF && next >= 0 && next < c->n_lists);
        if (!ok) {
            return UQH_EMPC_STATUS_BAD_TABLE;
        }
    }
    if (c->tree_depth == 0 && c->node_hp[0] >= 0) {
        return UQH_EMPC_STATUS_BAD_TABLE;
    }
    for (k = 0; c->tree_axis != NULL && k < c->n_tree_hp; ++k) { /* -1, or the axis of a unit row */
        const int32_t i = c->tree_axis[k];
        const uqh_empc_store *a = c->tree_hp + (size_t)k * (size_t)(c->n_theta + 1);
        if (i != -1 && !uqh_empc_unit_row(a, c->n_theta, i)) {
            return UQH_EMPC_STATUS_BAD_TABLE;
        }
    }
    if (c->representation == UQH_EMPC_REP_ACTIVE_SET) {
        return uqh_empc_check_active_set(c) ? UQH_EMPC_STATUS_OK : UQH_EMPC_STATUS_BAD_TABLE;
    }
    for (g = 0; g < c->n_lists; ++g) {
        if (!uqh_empc_span(c->list_offsets, g, c->len_list_regions, &lo, &hi) || hi == lo) {
            return UQH_EMPC_STATUS_BAD_TABLE;
        }
        for (e = lo; e < hi; ++e) {
            if (c->list_regions[e] < 0 || c->list_regions[e] >= c->n_regions) {
                return UQH_EMPC_STATUS_BAD_TABLE;
            }
        }
    }
    for (r = 0; r < c->n_regions; ++r) {
        /* the rows' references, at the centre t = 0 (the values do not matter) */
        static const uqh_empc_real zero[UQH_EMPC_MAX_THETA] = {0};
        if (!uqh_empc_rows_start(c, r, ~(uint32_t)0, &it) || !uqh_empc_worst_row(c, &it, zero, &worst)) {
            return UQH_EMPC_STATUS_BAD_TABLE;
        }
        for (j = 0; j < c->n_u; ++j) {
            const int32_t law = c->region_law[(size_t)r * (size_t)c->n_u + (size_t)j];
            if (law < 0 || law >= c->law_offsets[j + 1] - c->law_offsets[j]) {
                return UQH_EMPC_STATUS_BAD_TABLE;
            }
        }
    }
    /* resolved rows: every entry's are exactly its region's rows under its mask, in order */
    for (e = 0; c->list_row_offsets != NULL && e < c->len_list_regions; ++e) {
        uqh_empc_rows own;
        int32_t q, p;
        if (!uqh_empc_entry_start(c, e, &own) ||
            !uqh_empc_rows_start(c, c->list_regions[e], uqh_empc_entry_mask(c, e), &it)) {
            return UQH_EMPC_STATUS_BAD_TABLE;
        }
        do {
            q = uqh_empc_rows_next(&own);
            p = uqh_empc_rows_next(&it);
            if ((q < 0) != (p < 0) || (q >= 0 && own.refs[q] != it.refs[p])) {
                return UQH_EMPC_STATUS_BAD_TABLE;
            }
        } while (q >= 0);
    }
    return UQH_EMPC_STATUS_OK;
}

int uqh_empc_worst_case_tests(const uqh_empc_controller *c)
{
    int32_t g, e, most = 0;
    if (uqh_empc_check(c) != UQH_EMPC_STATUS_OK) {
        return -1;
    }
    if (c->representative != NULL) {
        c = c->representative;
    }
    if (c->representation != UQH_EMPC_REP_LAWS) {
        return -1; /* half-plane tests: a count of the laws representation */
    }
    for (g = 0; g < c->n_lists; ++g) {
        int32_t rows = 0;
        for (e = c->list_offsets[g]; e < c->list_offsets[g + 1]; ++e) {
            uqh_empc_rows it;
            int32_t tested = 0;
            (void)uqh_empc_entry_start(c, e, &it); /* valid: checked */
            while (uqh_empc_rows_next(&it) >= 0) { /* the rows the entry tests */
                ++tested;
            }
            if (tested > INT32_MAX - rows) {
                return -1;
            }
            rows += tested;
        }
        if (rows > most) {
            most = rows;
        }
    }
    /* pass 1 tests at most every row of the list, pass 2 (a gap between regions) all of them again */
    return most > (INT32_MAX - c->tree_depth) / 2 ? -1 : (int)(c->tree_depth + 2 * most);
}

/* ---- mode selection ---------------------------------------------------------------- */

static int uqh_empc_switching_ok(const uqh_empc_switching *s)
{
    int32_t i;
    if (s == NULL || s->n_cells < 1 || s->n_cells > UQH_EMPC_MAX_RATE_CELLS) {
        return 0;
    }
    for (i = 0; i + 1 < s->n_cells; ++i) {
        if (!uqh_empc_finite(s->edges[i]) || (i > 0 && !(s->edges[i] > s->edges[i - 1]))) {
            return 0;
        }
    }
    return 1;
}

/* Cell of v: the number of edges below it; a value on an edge goes to the side of zero
 * (on an edge at 0: the cell above). */
static int32_t uqh_empc_rate_cell(const uqh_empc_switching *s, uqh_empc_real v)
{
    int32_t i, k = 0;
    for (i = 0; i + 1 < s->n_cells; ++i) {
        const uqh_empc_real e = s->edges[i];
        if (v > e || (v == e && e <= (uqh_empc_real)0)) {
            ++k;
        }
    }
    return k;
}

/* The cell of v, keeping the previous cell while v is within the band of it. */
static int32_t uqh_empc_rate_cell_hyst(const uqh_empc_switching *s, uqh_empc_real v, int32_t previous,
                                       uqh_empc_real band)
{
    const int32_t k = uqh_empc_rate_cell(s, v);
    if (previous < 0 || previous == k || !(band > (uqh_empc_real)0)) {
        return k;
    }
    if ((previous == 0 || s->edges[previous - 1] - band <= v) &&
        (previous == s->n_cells - 1 || v <= s->edges[previous] + band)) {
        return previous;
    }
    return k;
}

int uqh_empc_attitude_mode(const uqh_empc_switching *s, uqh_empc_real phi_dot, uqh_empc_real theta_dot,
                           int previous)
{
    int32_t n, n_modes, prev_phi = -1, prev_theta = -1, i_phi, i_theta, j;
    uqh_empc_real band;
    if (!uqh_empc_switching_ok(s)) {
        return UQH_EMPC_BAD;
    }
    if (!uqh_empc_finite(phi_dot) || !uqh_empc_finite(theta_dot)) {
        return -UQH_EMPC_STATUS_NON_FINITE;
    }
    band = s->attitude_hysteresis;
    if (!uqh_empc_finite(band) || !(band >= (uqh_empc_real)0)) {
        return UQH_EMPC_BAD;
    }
    n = s->n_cells;
    n_modes = n * n;
    if (previous < 0 || previous > n_modes) {
        return UQH_EMPC_BAD;
    }
    if (previous > 0) {
        prev_phi = s->cells_of_mode[2 * (previous - 1)];
        prev_theta = s->cells_of_mode[2 * (previous - 1) + 1];
        if (prev_phi < 0 || prev_phi >= n || prev_theta < 0 || prev_theta >= n) {
            return UQH_EMPC_BAD;
        }
    }
    i_phi = uqh_empc_rate_cell_hyst(s, phi_dot, prev_phi, band);
    i_theta = uqh_empc_rate_cell_hyst(s, theta_dot, prev_theta, band);
    j = s->mode_of_cells[i_phi + n * i_theta];
    if (j < 1 || j > n_modes) {
        return UQH_EMPC_BAD;
    }
    return (int)j;
}

int uqh_empc_altitude_mode(const uqh_empc_switching *s, uqh_empc_real phi, uqh_empc_real theta, int previous)
{
    uqh_empc_real limit, band, tilt, a;
    if (s == NULL) {
        return UQH_EMPC_BAD;
    }
    if (!uqh_empc_finite(phi) || !uqh_empc_finite(theta)) {
        return -UQH_EMPC_STATUS_NON_FINITE;
    }
    limit = s->tilt_limit;
    band = s->altitude_hysteresis;
    if (!uqh_empc_finite(limit) || !(limit > (uqh_empc_real)0) || !uqh_empc_finite(band) ||
        !(band >= (uqh_empc_real)0) || previous < 0 || previous > 2) {
        return UQH_EMPC_BAD;
    }
    tilt = uqh_empc_abs(phi);
    a = uqh_empc_abs(theta);
    if (a > tilt) {
        tilt = a;
    }
    if (previous == 1) {
        return tilt <= limit + band ? 1 : 2;
    }
    if (previous == 2 && band > (uqh_empc_real)0) {
        return tilt < limit - band ? 1 : 2;
    }
    return tilt <= limit ? 1 : 2;
}
