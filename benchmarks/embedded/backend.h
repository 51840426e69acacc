/*
 * The measured work of the replay firmware (replay.c), one implementation per image:
 *
 *   backend_explicit.c  the explicit first move: uqh_empc_evaluate per loop and tick
 *                       (runtime/uqh_empc.c and the files of `uqh-empc export-c`);
 *   backend_daqp.c      DAQP's solve of the same loop's condensed QP, warm-started, per loop and tick;
 *   backend_tick.c      the whole controller tick: uqh_empc_controller_step per tick
 *                       (runtime/uqh_empc_tick.c on the exported tables and tick data), or the same
 *                       tick with its first moves replayed (TICK_REPLAYED_MOVES: the rest of the tick);
 *   backend_null.c      nothing (the scaffold's own flash, RAM and stack).
 *
 * replay.c reads the replay one tick at a time, asks the backend to split the tick into its
 * measured calls ("jobs"), runs each between two reads of the counter and writes its result and
 * its count. A job is whatever one bracket should hold: one loop's first move (explicit, DAQP),
 * or one whole controller tick (estimator, mode selection, parameters, clipping, both first
 * moves, mixer, time updates). The first-move backends read REPLAY_KIND_FIRST_MOVE replays, the
 * tick backend REPLAY_KIND_MEASUREMENT replays (backend_kind).
 */
#ifndef EMBEDDED_BACKEND_H
#define EMBEDDED_BACKEND_H

#include <stdint.h>

#define REPLAY_MAGIC "UQHRPL01"
/* Replay kinds (replay.c tells them by the file's first bytes). */
#define REPLAY_KIND_FIRST_MOVE 1 /* binary: per tick the clipped parameters and the modes of both loops */
#define REPLAY_KIND_MEASUREMENT 2 /* text (uqh_empc.sim.replay.replay_text): set-points, per tick a measurement */

#define REPLAY_N_THETA_ATT 12
#define REPLAY_N_THETA_ALT 5
#define REPLAY_RECORD_BYTES (8 + 8 * (REPLAY_N_THETA_ATT + REPLAY_N_THETA_ALT))
#define REPLAY_N_MEASUREMENT 8

/* One tick of a replay.
 * REPLAY_KIND_FIRST_MOVE (file layout: "UQHRPL01", int32 n_ticks, kind, n_theta_att, n_theta_alt,
 * then per tick int32 mode_att, int32 mode_alt, float64 theta_att[12], float64 theta_alt[5],
 * little-endian): the modes and the parameters.
 * REPLAY_KIND_MEASUREMENT (the text runtime/example/replay_tick.c reads: "r phi theta psi z" sets
 * the set-points, "m phi theta psi phi_dot theta_dot psi_dot z_accel sonar has_sonar" is one
 * tick, reals as C99 hexadecimal literals, '#' a comment): the measurement and the set-points in
 * force, with the count of r lines read so far (a new one: apply them before the tick). */
typedef struct replay_tick {
    int32_t kind;
    int32_t tick;
    int32_t mode_att; /* 1.. the attitude mode; 0: the loop is not evaluated at this tick */
    int32_t mode_alt; /* 1.. the altitude mode; 0: not evaluated */
    double theta_att[REPLAY_N_THETA_ATT];
    double theta_alt[REPLAY_N_THETA_ALT];
    double measurement[REPLAY_N_MEASUREMENT]; /* phi theta psi phi_dot theta_dot psi_dot z_accel sonar */
    int32_t has_sonar;
    int32_t references;    /* r lines read so far */
    double reference[4];   /* the last r line's phi, theta, psi, z */
} replay_tick;

#define BACKEND_MAX_JOBS 4

typedef struct backend_job backend_job; /* each backend's own */

/* Name and identity of what is measured (one line of the measurement file each; the info is
 * asked for after backend_init). */
const char *backend_name(void);
const char *backend_info(void);
/* The replay kind the backend reads (REPLAY_KIND_*), or 0: any. */
int backend_kind(void);
/* Once before the replay, outside the brackets, with the command line's arguments after
 * CALIBRATE: 0, or nonzero on an error (reported). */
int backend_init(int argc, char **argv);
/* The measured calls of one tick (at most BACKEND_MAX_JOBS, in order): their number. The jobs
 * hold their inputs converted to what the measured call takes, so that the bracket holds only
 * the call; they stay valid until the next call of backend_jobs. */
int backend_jobs(const replay_tick *tick, backend_job **jobs);
/* The measured work of one job; NULL: nothing (the calibration of the empty bracket). */
void backend_run(backend_job *job);
/* The job's label in the output ("attitude", "altitude", ...). */
const char *backend_label(const backend_job *job);
/* Append the job's result fields (space separated, no newline) at p; return the new end. At
 * most 160 characters. Must be the same on every platform for the same arithmetic. */
char *backend_result(const backend_job *job, char *p);

/* Formatting helpers of replay.c (no printf on the target). */
char *fmt_str(char *p, const char *s);
char *fmt_int(char *p, int64_t v);
char *fmt_hex(char *p, uint64_t v, int digits);
/* the IEEE bits of a double / float as 16 / 8 lower-case hex digits */
char *fmt_double_bits(char *p, double v);
char *fmt_float_bits(char *p, float v);

#endif /* EMBEDDED_BACKEND_H */
