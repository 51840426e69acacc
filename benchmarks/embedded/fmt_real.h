/*
 * The result fields of uqh_empc_real values (the backends on the runtime's tables): include after
 * uqh_empc.h and backend.h.
 */
#ifndef EMBEDDED_FMT_REAL_H
#define EMBEDDED_FMT_REAL_H

/* Append " <bits>" for each of the n values: the IEEE bits of uqh_empc_real (8 hex digits in the
 * float build, 16 in the double build). */
static inline char *fmt_reals(char *p, const uqh_empc_real *v, int n)
{
    int i;
    for (i = 0; i < n; ++i) {
        *p++ = ' ';
#ifdef UQH_EMPC_USE_FLOAT
        p = fmt_float_bits(p, v[i]);
#else
        p = fmt_double_bits(p, v[i]);
#endif
    }
    return p;
}

#endif /* EMBEDDED_FMT_REAL_H */
