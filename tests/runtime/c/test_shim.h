/* Test-only helpers around the C runtime; see test_shim.c. */
#ifndef UQH_EMPC_TEST_SHIM_H
#define UQH_EMPC_TEST_SHIM_H

#include "uqh_empc.h"

#ifdef __cplusplus
extern "C" {
#endif

/* field codes of shim_clone_set_* (mirrored in tests/runtime/crt_support.py) */
enum {
    /* the int32 scalars, in the order of uqh_empc_controller */
    SHIM_N_THETA = 0, SHIM_N_U, SHIM_N_LAWS, SHIM_N_TREE_HP, SHIM_N_NODES, SHIM_TREE_DEPTH, SHIM_N_LISTS,
    SHIM_N_HYPERPLANES, SHIM_N_REGIONS, SHIM_LEN_CENTER, SHIM_LEN_LAWS, SHIM_LEN_TREE_HP, SHIM_LEN_NODES,
    SHIM_LEN_LIST_OFFSETS, SHIM_LEN_LIST_REGIONS, SHIM_LEN_HYPERPLANES, SHIM_LEN_REGION_OFFSETS,
    SHIM_LEN_REGION_ROWS, SHIM_LEN_REGION_LAW, SHIM_LEN_LIST_ROWS, SHIM_LEN_TREE_AXIS,
    SHIM_N_SCALARS,
    SHIM_LAW_OFFSET = SHIM_N_SCALARS, /* law_offsets[index] */
    /* the int32 arrays (entry index) */
    SHIM_NODE_HP, SHIM_NODE_NEXT, SHIM_LIST_OFFSETS, SHIM_LIST_REGIONS, SHIM_LIST_ROW_OFFSETS, SHIM_LIST_ROWS,
    SHIM_REGION_OFFSETS, SHIM_REGION_ROWS, SHIM_TREE_AXIS, SHIM_REGION_LAW,
    /* the reals */
    SHIM_BOX_TOL, SHIM_LIST_TOL,
    /* the real arrays (entry index) */
    SHIM_CENTER, SHIM_INV_SCALE, SHIM_THETA_LO, SHIM_THETA_HI, SHIM_LAWS, SHIM_TREE_HP, SHIM_HYPERPLANES,
    SHIM_N_FIELDS
};
#define SHIM_N_INT_ARRAYS (SHIM_REGION_LAW - SHIM_NODE_HP + 1)
#define SHIM_N_REAL_ARRAYS (SHIM_HYPERPLANES - SHIM_CENTER + 1)

typedef struct shim_clone shim_clone;

/* shim_eval's result for a return value of uqh_empc_evaluate outside its contract */
#define SHIM_NOT_A_STATUS ((int64_t)-100)

int shim_real_size(void);
int shim_store_size(void);
int shim_field_count(void);
const uqh_empc_controller *shim_controller(int loop, int mode);
const char *shim_sha256(void);
int64_t shim_eval(const uqh_empc_controller *c, const double *theta, int n_theta, double *du0, int32_t *laws);
int shim_region(const uqh_empc_controller *c, const double *theta, int n_theta);
void shim_batch(const uqh_empc_controller *c, int n_points, int n_theta, int n_u, const double *theta, double *du0,
                int32_t *laws, int64_t *result, int32_t *region);
int shim_clip(const uqh_empc_controller *c, const double *theta, int n_theta, double *out, uint32_t *mask);
int shim_attitude_mode(double phi_dot, double theta_dot, int previous);
int shim_altitude_mode(double phi, double theta, int previous);
int shim_attitude_mode_with(const uqh_empc_switching *s, double phi_dot, double theta_dot, int previous);
int shim_altitude_mode_with(const uqh_empc_switching *s, double phi, double theta, int previous);
int shim_switching_size(void);
shim_clone *shim_clone_new(const uqh_empc_controller *c);
void shim_clone_free(shim_clone *k);
const uqh_empc_controller *shim_clone_descriptor(const shim_clone *k);
int shim_clone_length(const shim_clone *k, int field);
int32_t shim_get_int(const uqh_empc_controller *c, int field);
int shim_clone_set_int(shim_clone *k, int field, int index, int32_t value);
int shim_clone_set_real(shim_clone *k, int field, int index, double value);
int shim_clone_set_null(shim_clone *k, int field);
void shim_clone_set_masks(shim_clone *k, const uint32_t *masks);

#ifdef __cplusplus
}
#endif

#endif
