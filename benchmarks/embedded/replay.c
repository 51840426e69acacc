/*
 * Replay of a recorded closed loop through one backend (backend.h), for the target and the host.
 *
 *   replay REPLAY RESULTS MEASURES [CALIBRATE [BACKEND-ARGUMENTS...]]
 *
 * REPLAY    the recorded ticks (benchmarks/embedded_target.py writes it), of either kind of
 *           backend.h: REPLAY_KIND_FIRST_MOVE, binary ("UQHRPL01", int32 n_ticks, kind,
 *           n_theta_att, n_theta_alt, then n_ticks records of REPLAY_RECORD_BYTES, little-endian),
 *           or REPLAY_KIND_MEASUREMENT, the text of uqh_empc.sim.replay.replay_text (what
 *           runtime/example/replay_tick.c reads; any file not starting with the magic). Read
 *           through the platform's files (semihosting on the target) one buffer at a time, so
 *           that the image is the same for every replay and holds none of it.
 * RESULTS   one line per job: "<tick> <label> <the backend's result fields>": the same bytes on
 *           the host and the target when the arithmetic is the same bit for bit.
 * MEASURES  "backend <name>", "info <...>", "calibration <counts> <stack>" (CALIBRATE times, default
 *           4: empty brackets), then one line per job "<tick> <label> <counts> <stack>", then
 *           "stack_high_water <bytes>", "stack_size <bytes>", "heap_used <bytes>", "jobs <n>", "end".
 *           counts: timer ticks between the two counter reads around the job (platform.h; the
 *           driver turns them into instructions); stack: bytes of stack below this loop's frame
 *           that the bracketed call used (painted before, scanned after). 0 on the host.
 *
 * BACKEND-ARGUMENTS go to backend_init (the tick backend: --attitude-only, as replay_tick.c).
 *
 * Exit status 0, or 1 (usage, files), 2 (a bad replay or one of another kind), 3 (the backend's
 * set-up failed).
 */
#include <stdint.h>
#include <string.h>

#include "backend.h"
#include "platform.h"

#define IN_BUFFER 4096
#define MAX_LINE 512
#define OUT_BUFFER 4096

typedef struct {
    int handle;
    long len;
    int failed;
    char buf[OUT_BUFFER];
} writer;

/* The replay being read: a buffer of the file, the kind, and the ticks so far. */
typedef struct {
    int handle;
    int kind;
    int32_t n_ticks; /* REPLAY_KIND_FIRST_MOVE: from the header */
    int32_t tick;    /* the next tick's index */
    long pos, len;
    int end; /* the file is read to its end */
    int32_t references;
    double reference[4];
    unsigned char buf[IN_BUFFER];
    char line[MAX_LINE]; /* text: the line being parsed */
} source;

static writer results, measures;
static source replay;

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

/* At least n bytes (n <= IN_BUFFER) from pos in the buffer, or as many as the file has left:
 * the number available. */
static long available(source *s, long n)
{
    while (s->len - s->pos < n && !s->end) {
        long got;
        if (s->pos > 0) {
            memmove(s->buf, s->buf + s->pos, (size_t)(s->len - s->pos));
            s->len -= s->pos;
            s->pos = 0;
        }
        got = plat_read(s->handle, s->buf + s->len, IN_BUFFER - s->len);
        if (got <= 0) {
            s->end = 1;
        } else {
            s->len += got;
        }
    }
    return s->len - s->pos;
}

/* The next line of a text replay into s->line (without its newline, NUL-terminated): 1, 0 at
 * the end of the file, -1 for a line longer than MAX_LINE - 1. */
static int next_line(source *s)
{
    char *line = s->line;
    long n = 0;
    for (;;) {
        if (s->pos >= s->len && available(s, 1) == 0) {
            line[n] = '\0';
            return n > 0;
        }
        if (s->buf[s->pos] == '\n') {
            ++s->pos;
            line[n] = '\0';
            return 1;
        }
        if (n == MAX_LINE - 1) {
            return -1;
        }
        line[n++] = (char)s->buf[s->pos++];
    }
}

static int hex_digit(char c)
{
    if (c >= '0' && c <= '9') {
        return c - '0';
    }
    return c >= 'a' && c <= 'f' ? c - 'a' + 10 : (c >= 'A' && c <= 'F' ? c - 'A' + 10 : -1);
}

static int is_digit(char c)
{
    return c >= '0' && c <= '9';
}

/* One real of a text replay (leading blanks skipped), exactly: a C99 hexadecimal literal in the
 * normalised form that Python's float.hex and C's %a write (an optional sign, 0x, the digit 1 or
 * 0, up to 13 fraction digits, p and a decimal exponent: a double's bits, no rounding), "nan",
 * "inf", or a decimal integer below 2^53 (has_sonar). The end of the field, or NULL for
 * anything else. No strtod (newlib's would bring malloc) and no floating point: the bits are
 * assembled as integers, so that the scaffold adds no soft-float code to the M4F's image. */
static const char *parse_real(const char *p, double *out)
{
    uint64_t sign = 0, frac = 0, bits = 0;
    while (*p == ' ' || *p == '\t') {
        ++p;
    }
    if (*p == '-' || *p == '+') {
        sign = *p++ == '-' ? (uint64_t)1 << 63 : 0;
    }
    if (p[0] == 'n' && p[1] == 'a' && p[2] == 'n') {
        bits = (uint64_t)0x7FF8 << 48;
        p += 3;
    } else if (p[0] == 'i' && p[1] == 'n' && p[2] == 'f') {
        bits = (uint64_t)0x7FF << 52;
        p += 3;
    } else if (p[0] == '0' && (p[1] == 'x' || p[1] == 'X')) {
        const int lead = hex_digit(p[2]);
        int n = 0, negative = 0;
        long e = 0;
        p += 3;
        if (lead != 0 && lead != 1) {
            return NULL;
        }
        if (*p == '.') {
            for (++p; hex_digit(*p) >= 0; ++p) {
                if (++n > 13) {
                    return NULL;
                }
                frac = frac << 4 | (uint64_t)hex_digit(*p);
            }
        }
        if (*p != 'p' && *p != 'P') {
            return NULL;
        }
        ++p;
        if (*p == '-' || *p == '+') {
            negative = *p++ == '-';
        }
        if (!is_digit(*p)) {
            return NULL;
        }
        for (; is_digit(*p); ++p) {
            if (e > 100000) {
                return NULL;
            }
            e = 10 * e + (*p - '0');
        }
        e = negative ? -e : e;
        frac <<= 4 * (13 - n);
        if (lead == 1 && e >= -1022 && e <= 1023) {
            bits = (uint64_t)(e + 1023) << 52 | frac; /* normal */
        } else if (lead == 0 && (frac == 0 || e == -1022)) {
            bits = frac; /* zero or subnormal */
        } else {
            return NULL;
        }
    } else if (is_digit(*p)) {
        uint64_t u = 0;
        int top = 52;
        for (; is_digit(*p); ++p) {
            if (u >= ((uint64_t)1 << 53) / 10u) {
                return NULL;
            }
            u = 10u * u + (uint64_t)(*p - '0');
        }
        if (u != 0) { /* the double's bits by integer operations (no floating point in the scaffold) */
            while (!(u >> top)) {
                --top;
            }
            bits = (uint64_t)(top + 1023) << 52 | ((u << (52 - top)) & (((uint64_t)1 << 52) - 1u));
        }
    } else {
        return NULL;
    }
    if (*p != '\0' && *p != ' ' && *p != '\t' && *p != '\r') {
        return NULL;
    }
    bits |= sign;
    memcpy(out, &bits, sizeof bits);
    return p;
}

/* Whether the double's bits are those of a nonzero value (no floating point in the scaffold). */
static int nonzero(const double *v)
{
    uint64_t bits;
    memcpy(&bits, v, sizeof bits);
    return (bits << 1) != 0u;
}

/* n reals, then nothing but blanks: 1, or 0. */
static int parse_reals(const char *p, double *out, int n)
{
    int i;
    for (i = 0; i < n; ++i) {
        p = parse_real(p, &out[i]);
        if (p == NULL) {
            return 0;
        }
    }
    while (*p == ' ' || *p == '\t' || *p == '\r') {
        ++p;
    }
    return *p == '\0';
}

/* Start reading the replay of handle: its kind, or -1 (not a replay). */
static int source_open(source *s, int handle)
{
    const unsigned char *head;
    memset(s, 0, sizeof *s);
    s->handle = handle;
    if (available(s, 24) >= 24 && memcmp(s->buf, REPLAY_MAGIC, 8) == 0) {
        head = s->buf;
        s->kind = REPLAY_KIND_FIRST_MOVE;
        s->n_ticks = get_i32(head + 8);
        s->pos = 24;
        if (s->n_ticks < 0 || get_i32(head + 12) != REPLAY_KIND_FIRST_MOVE ||
            get_i32(head + 16) != REPLAY_N_THETA_ATT || get_i32(head + 20) != REPLAY_N_THETA_ALT) {
            return -1;
        }
        return s->kind;
    }
    s->kind = REPLAY_KIND_MEASUREMENT;
    s->reference[3] = 1.0; /* the tick's default set-points until an r line */
    return s->kind;
}

/* The next tick: 1, 0 after the last, -1 for a bad record. */
static int source_next(source *s, replay_tick *t)
{
    const char *line = s->line;
    if (s->kind == REPLAY_KIND_FIRST_MOVE) {
        if (s->tick >= s->n_ticks) {
            return 0;
        }
        if (available(s, REPLAY_RECORD_BYTES) < REPLAY_RECORD_BYTES) {
            return -1; /* shorter than its header says */
        }
        memset(t, 0, sizeof *t);
        decode(s->buf + s->pos, s->tick++, t);
        t->kind = s->kind;
        s->pos += REPLAY_RECORD_BYTES;
        return 1;
    }
    for (;;) {
        double v[REPLAY_N_MEASUREMENT + 1];
        const int got = next_line(s);
        if (got <= 0) {
            return got;
        }
        if (line[0] == 'r' && parse_reals(line + 1, s->reference, 4)) {
            ++s->references;
        } else if (line[0] == 'm' && parse_reals(line + 1, v, REPLAY_N_MEASUREMENT + 1)) {
            memset(t, 0, sizeof *t);
            t->kind = s->kind;
            t->tick = s->tick++;
            memcpy(t->measurement, v, sizeof t->measurement);
            t->has_sonar = nonzero(&v[REPLAY_N_MEASUREMENT]);
            t->references = s->references;
            memcpy(t->reference, s->reference, sizeof t->reference);
            return 1;
        } else if (line[0] != '#' && line[0] != '\0' && line[0] != '\r') {
            return -1;
        }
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
    static replay_tick t; /* static: the scaffold's stack stays small */
    char line[256], *p;
    int in, calibrate = 4, k, j, n_jobs, got;
    long jobs_done = 0;
    uintptr_t lowest = UINTPTR_MAX;
    backend_job *jobs[BACKEND_MAX_JOBS];

    if (argc < 4) {
        return fail("usage: replay REPLAY RESULTS MEASURES [CALIBRATE [BACKEND-ARGUMENTS...]]", 1);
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
    got = source_open(&replay, in);
    if (got < 0) {
        return fail("not a replay file, or one of another dimension", 2);
    }
    if (backend_kind() != 0 && backend_kind() != got) {
        return fail("the replay is of another kind than the backend reads", 2);
    }
    results.handle = plat_open(argv[2], 1);
    measures.handle = plat_open(argv[3], 1);
    if (results.handle < 0 || measures.handle < 0) {
        return fail("cannot open the output files", 1);
    }
    p = fmt_str(fmt_str(line, "backend "), backend_name());
    put_line(&measures, line, p);
    if (backend_init(argc > 5 ? argc - 5 : 0, argv + (argc > 5 ? 5 : argc)) != 0) {
        flush(&measures);
        return fail("the backend's set-up failed", 3);
    }
    p = fmt_str(fmt_str(line, "info "), backend_info());
    put_line(&measures, line, p);
    lowest = plat_stack_lowest(); /* the set-up's stack */
    for (k = 0; k < calibrate; ++k) {
        uint32_t stack, counts = measured(NULL, &stack, &lowest);
        p = fmt_int(fmt_str(fmt_int(fmt_str(line, "calibration "), counts), " "), stack);
        put_line(&measures, line, p);
    }
    while ((got = source_next(&replay, &t)) > 0) {
        n_jobs = backend_jobs(&t, jobs);
        for (j = 0; j < n_jobs; ++j) {
            uint32_t stack, counts = measured(jobs[j], &stack, &lowest);
            char *q = fmt_str(fmt_str(fmt_int(line, t.tick), " "), backend_label(jobs[j]));
            p = backend_result(jobs[j], fmt_str(q, " "));
            put_line(&results, line, p);
            p = fmt_int(fmt_str(fmt_int(fmt_str(q, " "), counts), " "), stack);
            put_line(&measures, line, p);
            ++jobs_done;
        }
    }
    if (got < 0) {
        flush(&results);
        flush(&measures);
        return fail(replay.kind == REPLAY_KIND_FIRST_MOVE ? "the replay is shorter than its header says"
                                                          : "a bad line in the replay",
                    2);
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
