/*
 * uqh_empc_tick.h - the whole switching-MPC controller of one 10 ms tick, in C99.
 *
 * uqh_empc_controller_step does what uqh_empc.runtime.Controller.step does, in the same order
 * (spec section 5.9; docs/embedding-c.md): the measurement updates of both Kalman filters (the
 * attitude filter's start-up covariance recursion until it reaches the active mode's steady
 * state, decision O-3; the altitude filter's time-varying form started at rest, O-4), the mode
 * selection of both loops with hysteresis (uqh_empc_attitude_mode, uqh_empc_altitude_mode), the
 * parameters of both loops (yaw error wrapped to (-pi, pi]), clipping into the mode's box (D-22),
 * the first moves (uqh_empc_evaluate, either table representation), u = u_prev + du0, the thrust
 * feed-forward U1 = U1_ff + dU1 (D-11), the mixer saturation, the time updates with the realised
 * inputs and u_prev <- realised (D-3). A non-finite measurement (or an estimate that overflows)
 * holds the last realised input with UQH_EMPC_STATUS_NON_FINITE.
 *
 * Everything the tick needs is constant data (uqh_empc_tick_data, written by `uqh-empc export-c`
 * beside the tables as uqh_empc_tick in uqh_empc_tick_data.c, or built by the Python native backend); the state
 * (uqh_empc_tick_state) is the caller's: no malloc, no global state, reentrant for distinct
 * states. Needs <math.h> (sqrt, fmod: both exact in IEEE arithmetic; cos is the tick's own,
 * uqh_empc_cos, so the commands are the same bits on every C library) besides uqh_empc.h. Compute precision uqh_empc_real
 * (UQH_EMPC_USE_FLOAT: float). The build options are those of uqh_empc.h.
 */
#ifndef UQH_EMPC_TICK_H
#define UQH_EMPC_TICK_H

#include "uqh_empc.h"

#ifdef __cplusplus
extern "C" {
#endif

/* 1.0: the first controller tick (uqh_empc.runtime.Controller.step). */
#define UQH_EMPC_TICK_VERSION_MAJOR 1
#define UQH_EMPC_TICK_VERSION_MINOR 0

/* Dimensions of the two loops (uqh_empc.loops; a test checks these lines). */
#define UQH_EMPC_ATT_NX 6     /* attitude states [phi, phi_dot, theta, theta_dot, psi, psi_dot] */
#define UQH_EMPC_ATT_ND 3     /* attitude disturbances [d_phi, d_theta, d_psi] */
#define UQH_EMPC_ATT_NU 3     /* attitude inputs [U2, U3, U4] */
#define UQH_EMPC_ATT_NTHETA 12
#define UQH_EMPC_ALT_NTHETA 5
#define UQH_EMPC_ALT_MODES 2
#define UQH_EMPC_MAX_ATTITUDE_MODES (UQH_EMPC_MAX_RATE_CELLS * UQH_EMPC_MAX_RATE_CELLS)
#define UQH_EMPC_ATT_N (UQH_EMPC_ATT_NX + UQH_EMPC_ATT_ND)

/**
 * The controller's constant data. Matrices are row-major; per-mode arrays hold mode j (1-based)
 * at offset (j - 1) times the matrix size.
 */
typedef struct uqh_empc_tick_data {
    int32_t n_attitude_modes;                    /* 1..UQH_EMPC_MAX_ATTITUDE_MODES */
    const uqh_empc_controller *const *attitude;  /* [n_attitude_modes] first-move tables */
    const uqh_empc_controller *const *altitude;  /* [UQH_EMPC_ALT_MODES] */
    const uqh_empc_switching *switching;         /* rate grid, tilt limit, hystereses */
    /* attitude filter on [x; d] (9 states), y = x */
    const uqh_empc_real *att_a;       /* [n_attitude_modes][9][9] [[A_d, B_dist], [0, I]] */
    const uqh_empc_real *att_b;       /* [n_attitude_modes][9][3] [B_d; 0] */
    const uqh_empc_real *att_gain;    /* [n_attitude_modes][9][6] steady-state gain L */
    const uqh_empc_real *att_steady;  /* [n_attitude_modes][9][9] steady-state prior covariance */
    uqh_empc_real att_q[UQH_EMPC_ATT_N];   /* process-noise covariance (diagonal) */
    uqh_empc_real att_r[UQH_EMPC_ATT_NX];  /* measurement-noise covariance (diagonal) */
    uqh_empc_real att_p0[UQH_EMPC_ATT_N];  /* start-up covariance (diagonal) */
    int32_t att_startup;                   /* 1: the start-up recursion runs (0: steady gains at once) */
    uqh_empc_real att_startup_tol;         /* steady once max|P - P_ss| <= tol max|P_ss| */
    /* altitude filter on [z, z_dot, d_z] */
    uqh_empc_real alt_a[9];
    uqh_empc_real alt_b[3];
    uqh_empc_real alt_q[3];                /* process-noise covariance (diagonal) */
    uqh_empc_real alt_r_accel, alt_r_sonar;
    uqh_empc_real alt_p0_sonar[3];         /* start-up covariance (diagonal) with a first sonar sample */
    uqh_empc_real alt_p0_no_sonar[3];      /* and without one (altitude then 0) */
    /* plant, mixer and loop constants */
    uqh_empc_real mass, gravity, hover_thrust, u1_max;
    uqh_empc_real thrust_coeff, drag_coeff, omega_max_sq; /* b, d, Omega_max^2 */
    uqh_empc_real u1_ff_min_cos;           /* floor of cos(phi) cos(theta) in U1_ff (D-11) */
    uqh_empc_real iota_clamp;              /* anti-windup bound of the altitude integral (m s) */
    uqh_empc_real ts;                      /* sample time (s) */
    const char *config_hash;               /* the configuration's hash (the manifest's) */
} uqh_empc_tick_data;

/** One tick of sensor data (SI units). */
typedef struct uqh_empc_measurement {
    uqh_empc_real phi, theta, psi;             /* AHRS angles (rad) */
    uqh_empc_real phi_dot, theta_dot, psi_dot; /* gyro rates (rad/s) */
    uqh_empc_real z_accel;                     /* vertical acceleration, z up, gravity removed (m/s^2) */
    uqh_empc_real sonar;                       /* slant range (m), used when has_sonar */
    int32_t has_sonar;                         /* 0: no new sonar sample this tick */
} uqh_empc_measurement;

/** What one tick produced (the fields of uqh_empc.runtime.Command). */
typedef struct uqh_empc_command {
    uqh_empc_real u[4];          /* [U1, U2, U3, U4] after the mixer: apply these */
    int32_t mode_att, mode_alt;  /* active modes (0: none yet / altitude loop off) */
    int32_t status, status_att, status_alt; /* UQH_EMPC_STATUS_* (the tick's: the worst) */
    uqh_empc_real u_cmd[4];      /* before the mixer */
    uqh_empc_real u_mpc_att[3];  /* u_prev + du0 of the attitude loop (NaN on a held tick) */
    uqh_empc_real du1_mpc;       /* dU1_prev + du0 of the altitude loop (NaN when off or held) */
    uqh_empc_real u1_ff;         /* thrust feed-forward (NaN on a held tick) */
    uqh_empc_real theta_att[UQH_EMPC_ATT_NTHETA]; /* parameters before clipping (NaN when not formed) */
    uqh_empc_real theta_alt[UQH_EMPC_ALT_NTHETA];
    uint32_t clipped_att, clipped_alt; /* bit i: component i clipped to the box */
    int64_t region_att, region_alt;    /* law index of the first move (-1: none) */
    uint32_t saturated;                /* bit i: motor i + 1 clipped by the mixer */
    int32_t has_estimate;              /* the estimate below is valid */
    uqh_empc_real estimate_att[UQH_EMPC_ATT_N]; /* after the measurement update */
    uqh_empc_real estimate_alt[3];
    uqh_empc_real estimate_iota;
} uqh_empc_command;

/** The controller's state (the caller's memory; initialise with uqh_empc_controller_init). */
typedef struct uqh_empc_tick_state {
    const uqh_empc_tick_data *data;
    int32_t altitude_on;            /* 0: attitude only, U1 = m g (scenarios S1, S3) */
    int32_t att_initialized, alt_initialized;
    int32_t att_transient;          /* 1: the start-up covariance att_p is in use */
    int32_t att_filter_mode;        /* the mode of the last time update (its gain corrects next) */
    uqh_empc_real att_x[UQH_EMPC_ATT_N];
    uqh_empc_real att_p[UQH_EMPC_ATT_N * UQH_EMPC_ATT_N];
    uqh_empc_real alt_x[3];
    uqh_empc_real alt_p[9];
    uqh_empc_real u_prev[UQH_EMPC_ATT_NU];
    uqh_empc_real du1_prev, iota;
    uqh_empc_real u_last[4];        /* the last realised input (held on a non-finite tick) */
    int32_t mode_att, mode_alt;     /* previous modes (0: none) */
    uqh_empc_real reference[4];     /* set-points phi, theta, psi (rad), z (m) */
    int64_t ticks;
    int64_t clip_counts_att[UQH_EMPC_ATT_NTHETA], clip_counts_alt[UQH_EMPC_ALT_NTHETA];
    int64_t clip_ticks_att, clip_ticks_alt;
    int64_t status_counts[UQH_EMPC_STATUS_UNCERTIFIED + 1];
} uqh_empc_tick_state;

/**
 * Check the data (every table with uqh_empc_check, the dimensions of the loops, the constants)
 * and start the state: set-points 0, 0, 0 and z = 1 m, then uqh_empc_controller_reset.
 * @param altitude  nonzero: run the altitude loop; 0: attitude only with U1 = m g
 * @return UQH_EMPC_STATUS_OK or -UQH_EMPC_STATUS_BAD_TABLE (the state is then unusable).
 */
int uqh_empc_controller_init(uqh_empc_tick_state *s, const uqh_empc_tick_data *data, int altitude);

/** Forget estimates, inputs, modes and counters (keeps the data and the set-points). */
void uqh_empc_controller_reset(uqh_empc_tick_state *s);

/**
 * Set the constant set-points (D-21).
 * @return UQH_EMPC_STATUS_OK, or -UQH_EMPC_STATUS_NON_FINITE (nothing changed).
 */
int uqh_empc_set_reference(uqh_empc_tick_state *s, uqh_empc_real phi, uqh_empc_real theta, uqh_empc_real psi,
                           uqh_empc_real z);

/**
 * Run one tick. cmd->u is finite in every case.
 * @return the tick's status (UQH_EMPC_STATUS_*, >= 0), or -UQH_EMPC_STATUS_BAD_TABLE for a state
 *         that uqh_empc_controller_init did not accept (cmd untouched).
 */
int uqh_empc_controller_step(uqh_empc_tick_state *s, const uqh_empc_measurement *m, uqh_empc_command *cmd);

/** The mixer of section 1.3: per-motor saturation of U_cmd into U; returns the saturated bits. */
uint32_t uqh_empc_mix(const uqh_empc_tick_data *d, const uqh_empc_real *u_cmd, uqh_empc_real *u);

/** cos(x) by IEEE operations only (the same bits on every platform; within 2 ulp of cos). */
uqh_empc_real uqh_empc_cos(uqh_empc_real x);

/** angle wrapped to (-pi, pi] (uqh_empc.runtime.estimator.wrap_angle). */
uqh_empc_real uqh_empc_wrap_angle(uqh_empc_real angle);

#ifdef __cplusplus
}
#endif

#endif /* UQH_EMPC_TICK_H */
