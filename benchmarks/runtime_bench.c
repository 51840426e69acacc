/*
 * Timing loop of benchmarks/runtime.py: the C runtime called from C, on the parameters the
 * Python side passes in. Compiled with the runtime and the exported tables into a shared
 * library; the clock is read outside the loop only.
 */
#define _POSIX_C_SOURCE 199309L
#include <stdlib.h>
#include <time.h>

#include "uqh_empc.h"
#include "uqh_empc_tables.h"

const uqh_empc_controller *bench_controller(int loop, int mode)
{
    if (loop == 0 && mode >= 1 && mode <= UQH_EMPC_N_ATTITUDE_MODES) {
        return uqh_empc_attitude[mode - 1];
    }
    if (loop == 1 && mode >= 1 && mode <= UQH_EMPC_N_ALTITUDE_MODES) {
        return uqh_empc_altitude[mode - 1];
    }
    return NULL;
}

static double now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e9 + (double)ts.tv_nsec;
}

/* Evaluate parameter p (row-major, n_theta each) with controller cs[p * cs_step], every p, `reps`
 * times; the mean nanoseconds per evaluation (negative if one failed). `checksum` receives the
 * sum of the first moves (keeps the compiler from dropping the loop). */
static double time_evaluations(const uqh_empc_controller *const *cs, size_t cs_step, int n_points,
                               const double *theta, int n_theta, int reps, double *checksum)
{
    uqh_empc_real *t = (uqh_empc_real *)malloc(sizeof(uqh_empc_real) * (size_t)n_points * (size_t)n_theta);
    uqh_empc_real du0[UQH_EMPC_MAX_OUTPUTS];
    volatile double sink = 0.0;
    double start, stop, acc = 0.0;
    int p, r, i, failed = 0;
    if (t == NULL) {
        return -1.0;
    }
    for (i = 0; i < n_points * n_theta; ++i) {
        t[i] = (uqh_empc_real)theta[i];
    }
    start = now_ns();
    for (r = 0; r < reps; ++r) {
        for (p = 0; p < n_points; ++p) {
            const int k = uqh_empc_evaluate(cs[(size_t)p * cs_step], t + (size_t)p * (size_t)n_theta, du0, NULL, NULL);
            failed |= k != UQH_EMPC_STATUS_OK;
            acc += (double)du0[0];
        }
    }
    stop = now_ns();
    sink = acc;
    *checksum = sink;
    free(t);
    return failed ? -1.0 : (stop - start) / ((double)reps * (double)n_points);
}

/* The n_points parameters with controller c, `reps` times (time_evaluations). */
double bench_loop(const uqh_empc_controller *c, int n_points, const double *theta, int reps, double *checksum)
{
    return time_evaluations(&c, 0, n_points, theta, c->n_theta, reps, checksum);
}

/* The mode selection: mean nanoseconds of one attitude + one altitude selection. */
double bench_modes(int n_points, const double *rates, int reps)
{
    volatile int sink = 0;
    double start, stop;
    int p, r, prev = 0, acc = 0;
    start = now_ns();
    for (r = 0; r < reps; ++r) {
        for (p = 0; p < n_points; ++p) {
            const uqh_empc_real a = (uqh_empc_real)rates[2 * p], b = (uqh_empc_real)rates[2 * p + 1];
            prev = uqh_empc_attitude_mode(&uqh_empc_switching_data, a, b, prev > 0 ? prev : 0);
            acc += prev + uqh_empc_altitude_mode(&uqh_empc_switching_data, a, b, 1);
        }
    }
    stop = now_ns();
    sink = acc;
    (void)sink;
    return (stop - start) / ((double)reps * (double)n_points);
}

/* The first moves of a closed-loop run in tick order, each with the controller of its mode
 * (loop 0 attitude, 1 altitude; modes[p] 1-based), `reps` times: the mean nanoseconds per
 * evaluation (negative if one failed or a mode has no controller). The tables stay warm in the
 * caches, as on a core that runs only the controller. */
double bench_sequence(int loop, int n_points, const int *modes, const double *theta, int n_theta, int reps,
                      double *checksum)
{
    const uqh_empc_controller **cs =
        (const uqh_empc_controller **)malloc(sizeof(*cs) * (size_t)(n_points > 0 ? n_points : 1));
    double ns = -1.0;
    int p, missing = 0;
    if (cs == NULL) {
        return -1.0;
    }
    for (p = 0; p < n_points; ++p) {
        cs[p] = bench_controller(loop, modes[p]);
        missing |= cs[p] == NULL;
    }
    if (!missing) {
        ns = time_evaluations(cs, 1, n_points, theta, n_theta, reps, checksum);
    }
    free(cs);
    return ns;
}
