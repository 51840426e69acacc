/*
 * Replay of a recorded closed loop through one backend (backend.h), for the target and the host.
 *
 *   replay REPLAY RESULTS MEASURES [CALIBRATE]
 *
 * REPLAY    the recorded ticks (benchmarks/embedded_target.py writes it): "UQHRPL01", int32
 *           n_ticks, kind (REPLAY_KIND_FIRST_MOVE), n_theta_att, n_theta_alt, then n_ticks
 *           records of REPLAY_RECORD_BYTES (backend.h), little-endian. Read through the platform's
 *           files (semihosting on the target) one block of records at a time, so that the image
 *           is the same for every replay and holds none of it.
 * RESULTS   one line per job: "<tick> <label> <the backend's result fields>": the same bytes on
 *           the host and the target when the arithmetic is the same bit for bit.
 * MEASURES  "backend <name>", "info <...>", "calibration <counts> <stack>" (CALIBRATE times, default
 *           4: empty brackets), then one line per job "<tick> <label> <counts> <stack>", then
 *           "stack_high_water <bytes>", "stack_size <bytes>", "heap_used <bytes>", "jobs <n>", "end".
 *           counts: timer ticks between the two counter reads around the job (platform.h; the
 *           driver turns them into instructions); stack: bytes of stack below this loop's frame
 *           that the bracketed call used (painted before, scanned after). 0 on the host.
 *
 * Exit status 0, or 1 (usage, files), 2 (a bad replay), 3 (the backend's set-up failed).
 */
#include <stdint.h>
#include <string.h>

#include "backend.h"
#include "platform.h"

#define RECORDS_PER_READ 64
#define OUT_BUFFER 4096

typedef struct {
    int handle;
    long len;
    int failed;
    char buf[OUT_BUFFER];
} writer;

static writer results, measures;
static unsigned char records[RECORDS_PER_READ * REPLAY_RECORD_BYTES];

static void flush(writer *w)
{
    if (w->len > 0 && plat_write(w->handle, w->buf, w->len) != 0) {
        w->failed = 1;
    }
    w->len = 0;
}

/* Append one line (the text up to end) and a newline. */
static void put_line(writer *w, const char *text, const char *end)
{
    const long n = (long)(end - text);
    if (w->len + n + 1 > OUT_BUFFER) {
        flush(w);
    }
    memcpy(w->buf + w->len, text, (size_t)n);
    w->len += n;
    w->buf[w->len++] = '\n';
}

char *fmt_str(char *p, const char *s)
{
    while (*s != '\0') {
        *p++ = *s++;
    }
    return p;
}

char *fmt_int(char *p, int64_t v)
{
    char digits[24];
    int n = 0;
    uint64_t u = v < 0 ? (uint64_t)0 - (uint64_t)v : (uint64_t)v;
    if (v < 0) {
        *p++ = '-';
    }
    do {
        digits[n++] = (char)('0' + (int)(u % 10u));
        u /= 10u;
    } while (u != 0u);
    while (n > 0) {
        *p++ = digits[--n];
    }
    return p;
}

char *fmt_hex(char *p, uint64_t v, int digits)
{
    int i;
    for (i = digits - 1; i >= 0; --i) {
        p[i] = "0123456789abcdef"[v & 15u];
        v >>= 4;
    }
    return p + digits;
}

char *fmt_double_bits(char *p, double v)
{
    uint64_t bits;
    memcpy(&bits, &v, sizeof bits);
    return fmt_hex(p, bits, 16);
}

char *fmt_float_bits(char *p, float v)
{
    uint32_t bits;
    memcpy(&bits, &v, sizeof bits);
    return fmt_hex(p, bits, 8);
}

static int32_t get_i32(const unsigned char *p)
{
    uint32_t u = (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
    return (int32_t)u;
}

static double get_f64(const unsigned char *p)
{
    uint64_t u = 0;
    double v;
    int i;
    for (i = 7; i >= 0; --i) {
        u = u << 8 | p[i];
    }
    memcpy(&v, &u, sizeof v);
    return v;
}

static void decode(const unsigned char *p, int32_t tick, replay_tick *t)
{
    int i;
    t->tick = tick;
    t->mode_att = get_i32(p);
    t->mode_alt = get_i32(p + 4);
    for (i = 0; i < REPLAY_N_THETA_ATT; ++i) {
        t->theta_att[i] = get_f64(p + 8 + 8 * i);
    }
    for (i = 0; i < REPLAY_N_THETA_ALT; ++i) {
        t->theta_alt[i] = get_f64(p + 8 + 8 * (REPLAY_N_THETA_ATT + i));
    }
}

/* The bracket: the job's work between two reads of the counter. One function, so that what it
 * adds to a count (the call, backend_run's test of job and its return, the second read) is the
 * same for every job; the empty brackets of the calibration measure it. */
static __attribute__((noinline)) uint32_t bracketed(backend_job *job)
{
    const uint32_t t0 = plat_counter();
    backend_run(job);
    return plat_counter() - t0;
}

/* One bracket with the stack painted below this frame before and scanned after (and scanned
 * before the paint too, for the high-water mark of what ran since the last scan). */
static uint32_t measured(backend_job *job, uint32_t *stack, uintptr_t *lowest)
{
    uintptr_t sp, low = plat_stack_lowest();
    uint32_t counts;
    if (low < *lowest) {
        *lowest = low;
    }
    plat_counter_restart();
    plat_stack_paint();
    sp = plat_sp();
    counts = bracketed(job);
    low = plat_stack_lowest();
    *stack = (uint32_t)(sp - low);
    if (low < *lowest) {
        *lowest = low;
    }
    return counts;
}

static int fail(const char *text, int status)
{
    plat_message(text);
    plat_message("\n");
    return status;
}

int main(int argc, char **argv)
{
    unsigned char header[24];
    char line[256], *p;
    int in, calibrate = 4, k, j, n_jobs;
    int32_t n_ticks, tick = 0;
    long jobs_done = 0;
    uintptr_t lowest = UINTPTR_MAX;
    backend_job *jobs[BACKEND_MAX_JOBS];
    replay_tick t;

    if (argc < 4) {
        return fail("usage: replay REPLAY RESULTS MEASURES [CALIBRATE]", 1);
    }
    if (argc > 4) {
        calibrate = 0;
        for (p = argv[4]; *p >= '0' && *p <= '9'; ++p) {
            calibrate = 10 * calibrate + (*p - '0');
        }
    }
    in = plat_open(argv[1], 0);
    if (in < 0) {
        return fail("cannot open the replay", 1);
    }
    if (plat_read(in, header, 24) != 24 || memcmp(header, REPLAY_MAGIC, 8) != 0) {
        return fail("not a replay file", 2);
    }
    n_ticks = get_i32(header + 8);
    if (n_ticks < 0 || get_i32(header + 12) != REPLAY_KIND_FIRST_MOVE || get_i32(header + 16) != REPLAY_N_THETA_ATT ||
        get_i32(header + 20) != REPLAY_N_THETA_ALT) {
        return fail("the replay is of another kind or dimension", 2);
    }
    results.handle = plat_open(argv[2], 1);
    measures.handle = plat_open(argv[3], 1);
    if (results.handle < 0 || measures.handle < 0) {
        return fail("cannot open the output files", 1);
    }
    p = fmt_str(fmt_str(line, "backend "), backend_name());
    put_line(&measures, line, p);
    p = fmt_str(fmt_str(line, "info "), backend_info());
    put_line(&measures, line, p);
    if (backend_init() != 0) {
        flush(&measures);
        return fail("the backend's set-up failed", 3);
    }
    lowest = plat_stack_lowest(); /* the set-up's stack */
    for (k = 0; k < calibrate; ++k) {
        uint32_t stack, counts = measured(NULL, &stack, &lowest);
        p = fmt_int(fmt_str(fmt_int(fmt_str(line, "calibration "), counts), " "), stack);
        put_line(&measures, line, p);
    }
    while (tick < n_ticks) {
        const int32_t block = n_ticks - tick < RECORDS_PER_READ ? n_ticks - tick : RECORDS_PER_READ;
        if (plat_read(in, records, (long)block * REPLAY_RECORD_BYTES) != (long)block * REPLAY_RECORD_BYTES) {
            return fail("the replay is shorter than its header says", 2);
        }
        for (k = 0; k < block; ++k, ++tick) {
            decode(records + (size_t)k * REPLAY_RECORD_BYTES, tick, &t);
            n_jobs = backend_jobs(&t, jobs);
            for (j = 0; j < n_jobs; ++j) {
                uint32_t stack, counts = measured(jobs[j], &stack, &lowest);
                char *q = fmt_str(fmt_str(fmt_int(line, tick), " "), backend_label(jobs[j]));
                p = backend_result(jobs[j], fmt_str(q, " "));
                put_line(&results, line, p);
                p = fmt_int(fmt_str(fmt_int(fmt_str(q, " "), counts), " "), stack);
                put_line(&measures, line, p);
                ++jobs_done;
            }
        }
    }
    plat_close(in);
    {
        const uintptr_t now = plat_stack_lowest();
        if (now < lowest) {
            lowest = now;
        }
    }
    p = fmt_int(fmt_str(line, "stack_high_water "), (int64_t)(plat_stack_top() - lowest));
    put_line(&measures, line, p);
    p = fmt_int(fmt_str(line, "stack_size "), (int64_t)plat_stack_size());
    put_line(&measures, line, p);
    p = fmt_int(fmt_str(line, "heap_used "), (int64_t)plat_heap_used());
    put_line(&measures, line, p);
    p = fmt_int(fmt_str(line, "jobs "), (int64_t)jobs_done);
    put_line(&measures, line, p);
    p = fmt_str(line, "end");
    put_line(&measures, line, p);
    flush(&results);
    flush(&measures);
    plat_close(results.handle);
    plat_close(measures.handle);
    if (results.failed || measures.failed) {
        return fail("writing the outputs failed", 1);
    }
    return 0;
}
