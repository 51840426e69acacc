/*
 * Backend of the whole controller tick: per tick one uqh_empc_controller_step (runtime/uqh_empc_tick.c,
 * runtime/uqh_empc.c and the files of `uqh-empc export-c`: the tables and uqh_empc_tick) on the
 * replayed measurement, as runtime/example/replay_tick.c does on the host. The measurement is
 * converted to uqh_empc_real and new set-points applied outside the bracket; the bracket holds the
 * whole step: both Kalman filters' measurement updates, the mode selections, the parameters,
 * the clipping, both first moves, U1's feed-forward, the mixer and the time updates.
 *
 * Built with TICK_REPLAYED_MOVES (and the link option --wrap=uqh_empc_evaluate), the bracket
 * holds the same step with its two first moves replayed: before the bracket the step runs on a
 * copy of the state with the real uqh_empc_evaluate, whose results (status, law, du0) are kept;
 * in the bracket the tick's calls of uqh_empc_evaluate return them (a check of the descriptor
 * and a copy of du0). The commands are the same bits as the real tick's, and the count is the
 * rest of the tick: what an online controller needs around its QP solves.
 *
 * Backend arguments: --attitude-only (the altitude loop off, U1 = m g: scenarios S1, S3).
 * Result fields: "<status> <mode_att> <mode_alt> <region_att> <region_alt> <U1..U4 bits> <startup>"
 * (the fields of replay_tick.c's lines, U as the IEEE bits of uqh_empc_real; startup 1 while the
 * attitude filter's start-up covariance recursion runs, decision O-3: from the state before the
 * step, outside the bracket).
 */
#include <string.h>

#include "uqh_empc.h"
#include "uqh_empc_tables.h"
#include "uqh_empc_tick.h"
#include "uqh_empc_tick_data.h"

#include "backend.h"
#include "fmt_real.h"

struct backend_job {
    uqh_empc_measurement m;
    uqh_empc_command cmd;
    int status;
    int startup; /* the attitude filter's start-up covariance recursion runs in this tick */
};

static uqh_empc_tick_state state;
static backend_job job;
static int32_t references_applied;
static int altitude = 1;
static char info[160];

#define COMPUTE (sizeof(uqh_empc_real) == sizeof(double) ? "double" : "float")

#ifdef TICK_REPLAYED_MOVES
#define VARIANT "tick-replayed-moves-"
typedef struct {
    const uqh_empc_controller *c;
    int status;
    int64_t law;
    uqh_empc_real du0[UQH_EMPC_MAX_OUTPUTS];
} recorded_move;

static uqh_empc_tick_state shadow;
static uqh_empc_command shadow_cmd;
static recorded_move moves[2];
static int n_moves, next_move, recording;

int __real_uqh_empc_evaluate(const uqh_empc_controller *c, const uqh_empc_real *theta, uqh_empc_real *du0,
                             int32_t *law_per_output, int64_t *law_index);
int __wrap_uqh_empc_evaluate(const uqh_empc_controller *c, const uqh_empc_real *theta, uqh_empc_real *du0,
                             int32_t *law_per_output, int64_t *law_index);

/* The tick's uqh_empc_evaluate: recording, the real one (kept); replaying, the kept result. */
int __wrap_uqh_empc_evaluate(const uqh_empc_controller *c, const uqh_empc_real *theta, uqh_empc_real *du0,
                             int32_t *law_per_output, int64_t *law_index)
{
    recorded_move *r;
    if (recording) {
        r = &moves[n_moves < 2 ? n_moves++ : 1];
        r->c = c;
        r->law = -1;
        r->status = __real_uqh_empc_evaluate(c, theta, r->du0, law_per_output, &r->law);
    } else {
        r = &moves[next_move < 2 ? next_move++ : 1];
        if (r->c != c) { /* not the call recorded: never with the same state and measurement */
            return -UQH_EMPC_STATUS_BAD_TABLE;
        }
    }
    memcpy(du0, r->du0, (size_t)c->n_u * sizeof du0[0]);
    if (law_index != NULL) {
        *law_index = r->law;
    }
    return r->status;
}
#else
#define VARIANT "tick-"
#endif

const char *backend_name(void)
{
    return sizeof(uqh_empc_real) == sizeof(double) ? VARIANT UQH_EMPC_TABLES_REPRESENTATION "-double"
                                                   : VARIANT UQH_EMPC_TABLES_REPRESENTATION "-float";
}

const char *backend_info(void)
{
    return info;
}

int backend_kind(void)
{
    return REPLAY_KIND_MEASUREMENT;
}

static int same_text(const char *a, const char *b)
{
    while (*a != '\0' && *a == *b) {
        ++a;
        ++b;
    }
    return *a == *b;
}

int backend_init(int argc, char **argv)
{
    int i;
    char *p;
    for (i = 0; i < argc; ++i) {
        if (!same_text(argv[i], "--attitude-only")) {
            return 1;
        }
        altitude = 0;
    }
    p = fmt_str(fmt_str(info, "tables "), UQH_EMPC_TABLES_SHA256);
    p = fmt_str(fmt_str(fmt_str(p, " storage "), UQH_EMPC_TABLES_PRECISION), " compute ");
    p = fmt_str(fmt_str(fmt_str(p, COMPUTE), " altitude "), altitude ? "on" : "off");
    *p = '\0';
    return uqh_empc_controller_init(&state, &uqh_empc_tick, altitude) == UQH_EMPC_STATUS_OK ? 0 : 1;
}

int backend_jobs(const replay_tick *tick, backend_job **out)
{
    const double *v = tick->measurement;
    if (tick->references != references_applied) {
        const double *r = tick->reference;
        if (uqh_empc_set_reference(&state, (uqh_empc_real)r[0], (uqh_empc_real)r[1], (uqh_empc_real)r[2],
                                   (uqh_empc_real)r[3]) != UQH_EMPC_STATUS_OK) {
            return 0; /* as replay_tick.c refuses the line; the driver sees the missing ticks */
        }
        references_applied = tick->references;
    }
    job.m.phi = (uqh_empc_real)v[0];
    job.m.theta = (uqh_empc_real)v[1];
    job.m.psi = (uqh_empc_real)v[2];
    job.m.phi_dot = (uqh_empc_real)v[3];
    job.m.theta_dot = (uqh_empc_real)v[4];
    job.m.psi_dot = (uqh_empc_real)v[5];
    job.m.z_accel = (uqh_empc_real)v[6];
    job.m.sonar = (uqh_empc_real)v[7];
    job.m.has_sonar = tick->has_sonar;
    job.status = -1000;
    job.startup = !state.att_initialized || state.att_transient;
#ifdef TICK_REPLAYED_MOVES
    memcpy(&shadow, &state, sizeof shadow);
    recording = 1;
    n_moves = 0;
    (void)uqh_empc_controller_step(&shadow, &job.m, &shadow_cmd);
    recording = 0;
    next_move = 0;
#endif
    out[0] = &job;
    return 1;
}

void backend_run(backend_job *j)
{
    if (j == NULL) {
        return;
    }
    j->status = uqh_empc_controller_step(&state, &j->m, &j->cmd);
}

const char *backend_label(const backend_job *j)
{
    (void)j;
    return "tick";
}

char *backend_result(const backend_job *j, char *p)
{
    const uqh_empc_command *c = &j->cmd;
    const int64_t fields[5] = {j->status, c->mode_att, c->mode_alt, c->region_att, c->region_alt};
    int i;
    for (i = 0; i < 5; ++i) {
        if (i > 0) {
            *p++ = ' ';
        }
        p = fmt_int(p, fields[i]);
    }
    p = fmt_reals(p, c->u, 4);
    *p++ = ' ';
    return fmt_int(p, j->startup);
}
