/*
 * The empty backend: no jobs. Its image is the scaffold alone (start-up, semihosting, the
 * replay loop), whose flash and RAM the driver subtracts from the other images' to give what
 * the explicit tables, DAQP or the tick add. It reads a replay of any kind.
 */
#include <stddef.h>

#include "backend.h"

struct backend_job {
    int unused;
};

const char *backend_name(void) { return "null"; }
const char *backend_info(void) { return "-"; }
int backend_kind(void) { return 0; }

int backend_init(int argc, char **argv)
{
    (void)argc;
    (void)argv;
    return 0;
}

int backend_jobs(const replay_tick *tick, backend_job **jobs)
{
    (void)tick;
    (void)jobs;
    return 0;
}

void backend_run(backend_job *job)
{
    if (job == NULL) {
        return;
    }
    job->unused = 0;
}

const char *backend_label(const backend_job *job)
{
    (void)job;
    return "-";
}

char *backend_result(const backend_job *job, char *p)
{
    (void)job;
    return p;
}
