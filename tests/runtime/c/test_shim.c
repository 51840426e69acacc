/*
 * Test-only helpers around the C runtime (not part of it; they may use malloc):
 * batch evaluation, the exported descriptors by loop and mode, exact-size clones of a
 * descriptor whose fields and arrays the tests corrupt (under AddressSanitizer any read
 * outside the clone's arrays is reported), and the mode-selection helpers with double
 * arguments. Compiled with the runtime and the exported tables by tests/runtime.
 */
#include <stdlib.h>
#include <string.h>

#include "uqh_empc.h"
#include "uqh_empc_tables.h"

#include "test_shim.h"

int shim_real_size(void)
{
    return (int)sizeof(uqh_empc_real);
}

int shim_store_size(void)
{
    return (int)sizeof(uqh_empc_store);
}

const uqh_empc_controller *shim_controller(int loop, int mode)
{
    if (loop == 0 && mode >= 1 && mode <= UQH_EMPC_N_ATTITUDE_MODES) {
        return uqh_empc_attitude[mode - 1];
    }
    if (loop == 1 && mode >= 1 && mode <= UQH_EMPC_N_ALTITUDE_MODES) {
        return uqh_empc_altitude[mode - 1];
    }
    return NULL;
}

const char *shim_sha256(void)
{
    return UQH_EMPC_TABLES_SHA256;
}

int shim_field_count(void)
{
    return SHIM_N_FIELDS;
}

/* uqh_empc_evaluate in the tests' convention: the law index (>= 0) or the negated status.
 * SHIM_NOT_A_STATUS when the return value is neither OK nor a negated status, or the law index
 * was written on a failure or not written on a success. */
int64_t shim_eval(const uqh_empc_controller *c, const double *theta, int n_theta, double *du0, int32_t *laws)
{
    uqh_empc_real t[UQH_EMPC_MAX_THETA];
    uqh_empc_real out[UQH_EMPC_MAX_OUTPUTS];
    int64_t index = SHIM_NOT_A_STATUS;
    int i, r, n_u = c != NULL && c->n_u > 0 && c->n_u <= UQH_EMPC_MAX_OUTPUTS ? c->n_u : 0;
    for (i = 0; i < n_theta && i < UQH_EMPC_MAX_THETA; ++i) {
        t[i] = (uqh_empc_real)theta[i];
    }
    r = uqh_empc_evaluate(c, t, out, laws, &index);
    if (r != UQH_EMPC_STATUS_OK) {
        return r < 0 && index == SHIM_NOT_A_STATUS ? (int64_t)r : SHIM_NOT_A_STATUS;
    }
    if (index < 0) {
        return SHIM_NOT_A_STATUS;
    }
    for (i = 0; i < n_u; ++i) {
        du0[i] = (double)out[i];
    }
    return index;
}

int shim_region(const uqh_empc_controller *c, const double *theta, int n_theta)
{
    uqh_empc_real t[UQH_EMPC_MAX_THETA];
    int i;
    for (i = 0; i < n_theta && i < UQH_EMPC_MAX_THETA; ++i) {
        t[i] = (uqh_empc_real)theta[i];
    }
    return uqh_empc_region(c, t);
}

void shim_batch(const uqh_empc_controller *c, int n_points, int n_theta, int n_u, const double *theta, double *du0,
                int32_t *laws, int64_t *result, int32_t *region)
{
    int p;
    for (p = 0; p < n_points; ++p) {
        const double *th = theta + (size_t)p * (size_t)n_theta;
        result[p] = shim_eval(c, th, n_theta, du0 + (size_t)p * (size_t)n_u, laws + (size_t)p * (size_t)n_u);
        region[p] = shim_region(c, th, n_theta);
    }
}

int shim_clip(const uqh_empc_controller *c, const double *theta, int n_theta, double *out, uint32_t *mask)
{
    uqh_empc_real t[UQH_EMPC_MAX_THETA] = {0}, o[UQH_EMPC_MAX_THETA] = {0};
    int i, r;
    for (i = 0; i < n_theta && i < UQH_EMPC_MAX_THETA; ++i) {
        t[i] = (uqh_empc_real)theta[i];
    }
    r = uqh_empc_clip(c, t, o, mask);
    if (r >= 0) {
        for (i = 0; i < n_theta && i < UQH_EMPC_MAX_THETA; ++i) {
            out[i] = (double)o[i];
        }
    }
    return r;
}

int shim_attitude_mode(double phi_dot, double theta_dot, int previous)
{
    return uqh_empc_attitude_mode(&uqh_empc_switching_data, (uqh_empc_real)phi_dot, (uqh_empc_real)theta_dot,
                                  previous);
}

int shim_altitude_mode(double phi, double theta, int previous)
{
    return uqh_empc_altitude_mode(&uqh_empc_switching_data, (uqh_empc_real)phi, (uqh_empc_real)theta, previous);
}

int shim_attitude_mode_with(const uqh_empc_switching *s, double phi_dot, double theta_dot, int previous)
{
    return uqh_empc_attitude_mode(s, (uqh_empc_real)phi_dot, (uqh_empc_real)theta_dot, previous);
}

int shim_altitude_mode_with(const uqh_empc_switching *s, double phi, double theta, int previous)
{
    return uqh_empc_altitude_mode(s, (uqh_empc_real)phi, (uqh_empc_real)theta, previous);
}

int shim_switching_size(void)
{
    return (int)sizeof(uqh_empc_switching);
}

/* ---- clones ----------------------------------------------------------------------------- */

struct shim_clone {
    uqh_empc_controller d;
    int32_t *ints[SHIM_N_INT_ARRAYS];         /* the clone's own copies of the arrays ... */
    uqh_empc_store *reals[SHIM_N_REAL_ARRAYS];
    int32_t n_ints[SHIM_N_INT_ARRAYS];        /* ... and their entry counts */
    int32_t n_reals[SHIM_N_REAL_ARRAYS];
};

static int32_t *scalar_field(uqh_empc_controller *d, int field)
{
    int32_t *const p[SHIM_N_SCALARS] = {
        &d->n_theta, &d->n_u, &d->n_laws, &d->n_tree_hp, &d->n_nodes, &d->tree_depth, &d->n_lists,
        &d->n_hyperplanes, &d->n_regions, &d->len_center, &d->len_laws, &d->len_tree_hp, &d->len_nodes,
        &d->len_list_offsets, &d->len_list_regions, &d->len_hyperplanes, &d->len_region_offsets,
        &d->len_region_rows, &d->len_region_law, &d->len_list_rows, &d->len_tree_axis};
    return p[field];
}

/* the descriptor's pointer to int array i (SHIM_NODE_HP + i) and its length */
static const int32_t **int_array(uqh_empc_controller *d, int i, int32_t *length)
{
    const int32_t **const p[SHIM_N_INT_ARRAYS] = {&d->node_hp, &d->node_next, &d->list_offsets, &d->list_regions,
                                                  &d->list_row_offsets, &d->list_rows, &d->region_offsets,
                                                  &d->region_rows, &d->tree_axis, &d->region_law};
    const int32_t n[SHIM_N_INT_ARRAYS] = {d->len_nodes, d->len_nodes, d->len_list_offsets, d->len_list_regions,
                                          d->len_list_regions + 1, d->len_list_rows, d->len_region_offsets,
                                          d->len_region_rows, d->len_tree_axis, d->len_region_law};
    *length = n[i];
    return p[i];
}

static const uqh_empc_store **real_array(uqh_empc_controller *d, int i, int32_t *length)
{
    const uqh_empc_store **const p[SHIM_N_REAL_ARRAYS] = {&d->center, &d->inv_scale, &d->theta_lo, &d->theta_hi,
                                                          &d->laws, &d->tree_hp, &d->hyperplanes};
    const int32_t n[SHIM_N_REAL_ARRAYS] = {d->len_center, d->len_center, d->len_center, d->len_center,
                                           d->len_laws, d->len_tree_hp, d->len_hyperplanes};
    *length = n[i];
    return p[i];
}

static void *copy(const void *src, int32_t n, size_t size)
{
    void *dst;
    if (src == NULL) {
        return NULL;
    }
    dst = malloc(n > 0 ? (size_t)n * size : 1); /* exact size: ASan reports a read past it */
    if (dst != NULL && n > 0) {
        memcpy(dst, src, (size_t)n * size);
    }
    return dst;
}

shim_clone *shim_clone_new(const uqh_empc_controller *c)
{
    shim_clone *k = (shim_clone *)malloc(sizeof(shim_clone));
    int i;
    if (k == NULL) {
        return NULL;
    }
    k->d = *c;
    for (i = 0; i < SHIM_N_INT_ARRAYS; ++i) {
        const int32_t **field = int_array(&k->d, i, &k->n_ints[i]);
        k->ints[i] = (int32_t *)copy(*field, k->n_ints[i], sizeof(int32_t));
        *field = k->ints[i];
    }
    for (i = 0; i < SHIM_N_REAL_ARRAYS; ++i) {
        const uqh_empc_store **field = real_array(&k->d, i, &k->n_reals[i]);
        k->reals[i] = (uqh_empc_store *)copy(*field, k->n_reals[i], sizeof(uqh_empc_store));
        *field = k->reals[i];
    }
    return k;
}

void shim_clone_free(shim_clone *k)
{
    int i;
    if (k == NULL) {
        return;
    }
    for (i = 0; i < SHIM_N_INT_ARRAYS; ++i) {
        free(k->ints[i]);
    }
    for (i = 0; i < SHIM_N_REAL_ARRAYS; ++i) {
        free(k->reals[i]);
    }
    free(k);
}

const uqh_empc_controller *shim_clone_descriptor(const shim_clone *k)
{
    return &k->d;
}

/* An int32 scalar of a descriptor (field < SHIM_N_SCALARS), or -1. */
int32_t shim_get_int(const uqh_empc_controller *c, int field)
{
    uqh_empc_controller d = *c;
    return field >= 0 && field < SHIM_N_SCALARS ? *scalar_field(&d, field) : -1;
}

/* Entries of an array field of the clone (as allocated), or -1. */
int shim_clone_length(const shim_clone *k, int field)
{
    if (field >= SHIM_NODE_HP && field <= SHIM_REGION_LAW) {
        return (int)k->n_ints[field - SHIM_NODE_HP];
    }
    if (field >= SHIM_CENTER && field <= SHIM_HYPERPLANES) {
        return (int)k->n_reals[field - SHIM_CENTER];
    }
    return -1;
}

/* Set an int32 scalar, law_offsets[index] or an entry of an int32 array; 0 if the field or
 * index is unknown. */
int shim_clone_set_int(shim_clone *k, int field, int index, int32_t value)
{
    if (field >= 0 && field < SHIM_N_SCALARS) {
        *scalar_field(&k->d, field) = value;
        return 1;
    }
    if (field == SHIM_LAW_OFFSET && index >= 0 && index <= UQH_EMPC_MAX_OUTPUTS) {
        k->d.law_offsets[index] = value;
        return 1;
    }
    if (field >= SHIM_NODE_HP && field <= SHIM_REGION_LAW && index >= 0 && index < k->n_ints[field - SHIM_NODE_HP]) {
        k->ints[field - SHIM_NODE_HP][index] = value;
        return 1;
    }
    return 0;
}

/* Set a tolerance or an entry of a real array; 0 if the field or index is unknown. */
int shim_clone_set_real(shim_clone *k, int field, int index, double value)
{
    if (field == SHIM_BOX_TOL || field == SHIM_LIST_TOL) {
        *(field == SHIM_BOX_TOL ? &k->d.box_tol : &k->d.list_tol) = (uqh_empc_real)value;
        return 1;
    }
    if (field >= SHIM_CENTER && field <= SHIM_HYPERPLANES && index >= 0 && index < k->n_reals[field - SHIM_CENTER]) {
        k->reals[field - SHIM_CENTER][index] = (uqh_empc_store)value;
        return 1;
    }
    return 0;
}

/* Point the descriptor's list masks at the caller's array (NULL: every row is tested). */
void shim_clone_set_masks(shim_clone *k, const uint32_t *masks)
{
    k->d.list_masks = masks;
}

/* Make one array pointer of the descriptor NULL (the clone keeps its copy to free). */
int shim_clone_set_null(shim_clone *k, int field)
{
    int32_t length;
    if (field >= SHIM_NODE_HP && field <= SHIM_REGION_LAW) {
        *int_array(&k->d, field - SHIM_NODE_HP, &length) = NULL;
        return 1;
    }
    if (field >= SHIM_CENTER && field <= SHIM_HYPERPLANES) {
        *real_array(&k->d, field - SHIM_CENTER, &length) = NULL;
        return 1;
    }
    return 0;
}
