/*
 * Backend of the explicit MPC: per tick and loop one uqh_empc_evaluate of the exported table of
 * the tick's mode (runtime/uqh_empc.c, the files of `uqh-empc export-c`; the build options
 * UQH_EMPC_USE_FLOAT / UQH_EMPC_STORAGE_FLOAT as exported). The parameter is converted to
 * uqh_empc_real outside the bracket (as benchmarks/explicit_c/harness.c does); the bracket holds
 * the whole uqh_empc_evaluate: checks, normalisation, symmetry map, tree walk, the leaf's
 * candidates and the move.
 *
 * Result fields: "<mode> <status> <law index> <du0 bits>..." (status 0 or the negated status;
 * the law index -1 and du0 0 unless OK; du0 as the IEEE bits of uqh_empc_real).
 */
#include <string.h>

#include "uqh_empc.h"
#include "uqh_empc_tables.h"

#include "backend.h"
#include "fmt_real.h"

struct backend_job {
    const char *label;
    int32_t mode;
    const uqh_empc_controller *c;
    uqh_empc_real theta[UQH_EMPC_MAX_THETA];
    uqh_empc_real du0[UQH_EMPC_MAX_OUTPUTS];
    int64_t law;
    int status;
};

static backend_job jobs[2];

const char *backend_name(void)
{
    return sizeof(uqh_empc_real) == sizeof(double) ? "explicit-" UQH_EMPC_TABLES_REPRESENTATION "-double"
                                                   : "explicit-" UQH_EMPC_TABLES_REPRESENTATION "-float";
}

const char *backend_info(void)
{
    return "tables " UQH_EMPC_TABLES_SHA256 " storage " UQH_EMPC_TABLES_PRECISION;
}

int backend_kind(void)
{
    return REPLAY_KIND_FIRST_MOVE;
}

int backend_init(int argc, char **argv)
{
    int j;
    (void)argc;
    (void)argv;
    for (j = 0; j < UQH_EMPC_N_ATTITUDE_MODES; ++j) {
        if (uqh_empc_check(uqh_empc_attitude[j]) != UQH_EMPC_STATUS_OK) {
            return 1;
        }
    }
    for (j = 0; j < UQH_EMPC_N_ALTITUDE_MODES; ++j) {
        if (uqh_empc_check(uqh_empc_altitude[j]) != UQH_EMPC_STATUS_OK) {
            return 1;
        }
    }
    return 0;
}

static void prepare(backend_job *job, const char *label, int32_t mode, const uqh_empc_controller *c,
                    const double *theta, int n_theta)
{
    int i;
    job->label = label;
    job->mode = mode;
    job->c = c;
    for (i = 0; i < n_theta; ++i) {
        job->theta[i] = (uqh_empc_real)theta[i];
    }
    memset(job->du0, 0, sizeof job->du0);
    job->law = -1;
    job->status = 1; /* never returned by uqh_empc_evaluate */
}

int backend_jobs(const replay_tick *tick, backend_job **out)
{
    int n = 0;
    if (tick->mode_att >= 1 && tick->mode_att <= UQH_EMPC_N_ATTITUDE_MODES) {
        prepare(&jobs[n], "attitude", tick->mode_att, uqh_empc_attitude[tick->mode_att - 1], tick->theta_att,
                REPLAY_N_THETA_ATT);
        out[n] = &jobs[n];
        ++n;
    }
    if (tick->mode_alt >= 1 && tick->mode_alt <= UQH_EMPC_N_ALTITUDE_MODES) {
        prepare(&jobs[n], "altitude", tick->mode_alt, uqh_empc_altitude[tick->mode_alt - 1], tick->theta_alt,
                REPLAY_N_THETA_ALT);
        out[n] = &jobs[n];
        ++n;
    }
    return n;
}

void backend_run(backend_job *job)
{
    if (job == NULL) {
        return;
    }
    job->status = uqh_empc_evaluate(job->c, job->theta, job->du0, NULL, &job->law);
}

const char *backend_label(const backend_job *job)
{
    return job->label;
}

char *backend_result(const backend_job *job, char *p)
{
    p = fmt_int(p, job->mode);
    *p++ = ' ';
    p = fmt_int(p, job->status);
    *p++ = ' ';
    p = fmt_int(p, job->status == UQH_EMPC_STATUS_OK ? job->law : -1);
    return fmt_reals(p, job->du0, job->c->n_u);
}
