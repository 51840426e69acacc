/*
 * uqh_empc_tick.c - the controller tick of uqh_empc_tick.h (the operations of
 * uqh_empc.runtime.Controller.step and uqh_empc.runtime.estimator, in their order).
 */
#include "uqh_empc_tick.h"

#include <math.h>

#ifdef UQH_EMPC_USE_FLOAT
#define R_SQRT sqrtf
#define R_FMOD fmodf
#define R_PI 3.14159265358979323846f
#else
#define R_SQRT sqrt
#define R_FMOD fmod
#define R_PI 3.14159265358979323846
#endif

#define NX UQH_EMPC_ATT_NX
#define NA UQH_EMPC_ATT_N
#define NU UQH_EMPC_ATT_NU
#define PSI 4 /* the yaw angle's index in the attitude state */

static int real_is_finite(uqh_empc_real v)
{
    return v == v && v - v == v - v; /* NaN fails the first, an infinity the second (inf - inf is NaN) */
}

static uqh_empc_real clamp(uqh_empc_real v, uqh_empc_real lo, uqh_empc_real hi)
{
    return v < lo ? lo : (v > hi ? hi : v);
}

/* cos by IEEE double operations only (no libm cos; in double in every build): the same result on
 * every platform and C library, so a firmware's commands equal the host build's bit for bit.
 * |x| <= 1e5: k = the nearest integer of x / (pi / 2), r = x - k pi / 2 with pi / 2 in three
 * parts of 33, 33 and 53 bits (k times either of the first two is exact); larger |x| is first
 * reduced exactly by fmod to (-2 pi, 2 pi) with respect to the double nearest 2 pi (a shift of
 * the angle below 2.5e-16 per turn). Then on |r| <= pi / 4 the Taylor series of cos and sin to
 * r^18 and r^19 (remainders below 1e-20) in Horner form: within a few units in the last place. */
#define PIO2_1 1.57079632673412561417e+00
#define PIO2_2 6.07710050630396597660e-11
#define PIO2_3 2.02226624879595063154e-21
#define TWO_PI 6.28318530717958647693

static double taylor_cos(double r)
{
    const double z = r * r;
    double p = 1.0 / 6402373705728000.0; /* 1 / 18! */
    p = -1.0 / 20922789888000.0 + z * p; /* -1 / 16! */
    p = 1.0 / 87178291200.0 + z * p;
    p = -1.0 / 479001600.0 + z * p;
    p = 1.0 / 3628800.0 + z * p;
    p = -1.0 / 40320.0 + z * p;
    p = 1.0 / 720.0 + z * p;
    p = -1.0 / 24.0 + z * p;     /* -(1/4! - z/6! + ...) */
    return 1.0 - (0.5 * z + z * z * p);
}

static double taylor_sin(double r)
{
    const double z = r * r;
    double p = -1.0 / 121645100408832000.0; /* -1 / 19! */
    p = 1.0 / 355687428096000.0 + z * p;
    p = -1.0 / 1307674368000.0 + z * p;
    p = 1.0 / 6227020800.0 + z * p;
    p = -1.0 / 39916800.0 + z * p;
    p = 1.0 / 362880.0 + z * p;
    p = -1.0 / 5040.0 + z * p;
    p = 1.0 / 120.0 + z * p;
    p = -1.0 / 6.0 + z * p;
    return r + r * z * p;
}

uqh_empc_real uqh_empc_cos(uqh_empc_real angle)
{
    double x = (double)angle, q, r, kd;
    long k;
    if (!(x - x == 0.0)) {
        return (uqh_empc_real)(x - x); /* NaN for a NaN or infinite angle */
    }
    if (x > 1e5 || x < -1e5) {
        x = fmod(x, TWO_PI);
    }
    q = x * (1.0 / PIO2_1);
    k = (long)(q < 0.0 ? q - 0.5 : q + 0.5); /* |k| <= 63662 */
    kd = (double)k;
    r = ((x - kd * PIO2_1) - kd * PIO2_2) - kd * PIO2_3;
    switch ((int)(((k % 4) + 4) % 4)) {
    case 0:
        return (uqh_empc_real)taylor_cos(r);
    case 1:
        return (uqh_empc_real)-taylor_sin(r);
    case 2:
        return (uqh_empc_real)-taylor_cos(r);
    default:
        return (uqh_empc_real)taylor_sin(r);
    }
}

uqh_empc_real uqh_empc_wrap_angle(uqh_empc_real angle)
{
    uqh_empc_real shifted = R_FMOD(angle + R_PI, (uqh_empc_real)2.0 * R_PI); /* in (-2 pi, 2 pi) */
    if (shifted <= (uqh_empc_real)0.0) {
        shifted += (uqh_empc_real)2.0 * R_PI; /* in (0, 2 pi] */
    }
    return shifted - R_PI;
}

/* ---------------------------------------------------------------------------------------------
 * the mixer (uqh_empc.mixer.mix) */

uint32_t uqh_empc_mix(const uqh_empc_tick_data *d, const uqh_empc_real *u_cmd, uqh_empc_real *u)
{
    const uqh_empc_real b = d->thrust_coeff, dd = d->drag_coeff;
    const uqh_empc_real common = u_cmd[0] / ((uqh_empc_real)4.0 * b);
    const uqh_empc_real t2 = u_cmd[1] / ((uqh_empc_real)2.0 * b), t3 = u_cmd[2] / ((uqh_empc_real)2.0 * b);
    const uqh_empc_real t4 = u_cmd[3] / ((uqh_empc_real)4.0 * dd);
    uqh_empc_real w[4];
    uint32_t saturated = 0;
    int i;
    w[0] = common + t3 - t4;
    w[1] = common - t2 + t4;
    w[2] = common - t3 - t4;
    w[3] = common + t2 + t4;
    for (i = 0; i < 4; ++i) {
        if (w[i] < (uqh_empc_real)0.0 || w[i] > d->omega_max_sq) {
            saturated |= 1u << i;
        }
        w[i] = clamp(w[i], (uqh_empc_real)0.0, d->omega_max_sq);
    }
    u[0] = b * (w[0] + w[1] + w[2] + w[3]);
    u[1] = b * (w[3] - w[1]);
    u[2] = b * (w[0] - w[2]);
    u[3] = dd * (-w[0] + w[1] - w[2] + w[3]);
    return saturated;
}

/* ---------------------------------------------------------------------------------------------
 * the attitude filter (uqh_empc.runtime.estimator.AttitudeFilter) */

static void att_initialize(uqh_empc_tick_state *s, const uqh_empc_real *y)
{
    const uqh_empc_tick_data *d = s->data;
    int i;
    for (i = 0; i < NX; ++i) {
        s->att_x[i] = y[i];
    }
    s->att_x[PSI] = uqh_empc_wrap_angle(s->att_x[PSI]);
    for (i = NX; i < NA; ++i) {
        s->att_x[i] = (uqh_empc_real)0.0;
    }
    s->att_transient = d->att_startup != 0;
    for (i = 0; i < NA * NA; ++i) {
        s->att_p[i] = (uqh_empc_real)0.0;
    }
    for (i = 0; i < NA; ++i) {
        s->att_p[i * NA + i] = d->att_p0[i];
    }
    s->att_initialized = 1;
}

/* The start-up gain L = P C' (C P C' + R)^-1 (9 x 6, C = [I 0]) by the Cholesky factor of the 6 x 6
 * innovation covariance; P <- P - L C P. Returns 0 if that covariance is not positive definite. */
static int att_transient_gain(uqh_empc_tick_state *s, uqh_empc_real *gain)
{
    uqh_empc_real chol[NX * NX], cp[NX * NA], p_new[NA * NA];
    uqh_empc_real *p = s->att_p;
    int i, j, k;
    for (i = 0; i < NX; ++i) {
        for (j = 0; j <= i; ++j) {
            uqh_empc_real v = p[i * NA + j] + (i == j ? s->data->att_r[i] : (uqh_empc_real)0.0);
            for (k = 0; k < j; ++k) {
                v -= chol[i * NX + k] * chol[j * NX + k];
            }
            if (i == j) {
                if (!(v > (uqh_empc_real)0.0)) {
                    return 0;
                }
                chol[i * NX + i] = R_SQRT(v);
            } else {
                chol[i * NX + j] = v / chol[j * NX + j];
            }
        }
    }
    /* X = S^-1 (C P), column by column of C P (6 x 9); gain = X' */
    for (j = 0; j < NA; ++j) {
        uqh_empc_real z[NX];
        for (i = 0; i < NX; ++i) { /* forward: chol z = (C P)[:, j] */
            uqh_empc_real v = p[i * NA + j];
            for (k = 0; k < i; ++k) {
                v -= chol[i * NX + k] * z[k];
            }
            z[i] = v / chol[i * NX + i];
        }
        for (i = NX - 1; i >= 0; --i) { /* backward: chol' x = z */
            uqh_empc_real v = z[i];
            for (k = i + 1; k < NX; ++k) {
                v -= chol[k * NX + i] * z[k];
            }
            z[i] = v / chol[i * NX + i];
        }
        for (i = 0; i < NX; ++i) {
            gain[j * NX + i] = z[i];
            cp[i * NA + j] = p[i * NA + j];
        }
    }
    for (i = 0; i < NA; ++i) { /* P - L C P is symmetric: its upper triangle, mirrored */
        for (j = i; j < NA; ++j) {
            uqh_empc_real v = (uqh_empc_real)0.0;
            for (k = 0; k < NX; ++k) {
                v += gain[i * NX + k] * cp[k * NA + j];
            }
            p_new[i * NA + j] = p_new[j * NA + i] = p[i * NA + j] - v;
        }
    }
    for (i = 0; i < NA * NA; ++i) {
        p[i] = p_new[i];
    }
    return 1;
}

static void att_measurement_update(uqh_empc_tick_state *s, const uqh_empc_real *y)
{
    uqh_empc_real innovation[NX], transient[NA * NX];
    const uqh_empc_real *gain;
    int i, k;
    for (i = 0; i < NX; ++i) {
        innovation[i] = y[i] - s->att_x[i];
    }
    innovation[PSI] = uqh_empc_wrap_angle(innovation[PSI]);
    if (s->att_transient && att_transient_gain(s, transient)) {
        gain = transient;
    } else {
        if (s->att_transient) { /* not positive definite: cannot happen with R > 0; the steady gain */
            s->att_transient = 0;
        }
        gain = s->data->att_gain + (size_t)(s->att_filter_mode - 1) * NA * NX;
    }
    for (i = 0; i < NA; ++i) {
        uqh_empc_real v = (uqh_empc_real)0.0;
        for (k = 0; k < NX; ++k) {
            v += gain[i * NX + k] * innovation[k];
        }
        s->att_x[i] += v;
    }
    s->att_x[PSI] = uqh_empc_wrap_angle(s->att_x[PSI]);
}

static void att_time_update(uqh_empc_tick_state *s, int j, const uqh_empc_real *u)
{
    const uqh_empc_tick_data *d = s->data;
    const uqh_empc_real *a = d->att_a + (size_t)(j - 1) * NA * NA;
    const uqh_empc_real *b = d->att_b + (size_t)(j - 1) * NA * NU;
    uqh_empc_real x[NA], ap[NA * NA];
    int i, k, l;
    for (i = 0; i < NA; ++i) {
        uqh_empc_real ax = (uqh_empc_real)0.0, bu = (uqh_empc_real)0.0;
        for (k = 0; k < NA; ++k) {
            ax += a[i * NA + k] * s->att_x[k];
        }
        for (k = 0; k < NU; ++k) {
            bu += b[i * NU + k] * u[k];
        }
        x[i] = ax + bu;
    }
    for (i = 0; i < NA; ++i) {
        s->att_x[i] = x[i];
    }
    s->att_x[PSI] = uqh_empc_wrap_angle(s->att_x[PSI]);
    s->att_filter_mode = j;
    if (s->att_transient) {
        const uqh_empc_real *steady = d->att_steady + (size_t)(j - 1) * NA * NA;
        uqh_empc_real diff = (uqh_empc_real)0.0, scale = (uqh_empc_real)0.0;
        int nz[NA][NA], n_nz[NA]; /* the nonzero columns of each row of A (its zero terms add nothing) */
        for (i = 0; i < NA; ++i) {
            n_nz[i] = 0;
            for (k = 0; k < NA; ++k) {
                if (a[i * NA + k] != (uqh_empc_real)0.0) {
                    nz[i][n_nz[i]++] = k;
                }
            }
        }
        for (i = 0; i < NA; ++i) { /* A P */
            for (l = 0; l < NA; ++l) {
                uqh_empc_real v = (uqh_empc_real)0.0;
                for (k = 0; k < n_nz[i]; ++k) {
                    v += a[i * NA + nz[i][k]] * s->att_p[nz[i][k] * NA + l];
                }
                ap[i * NA + l] = v;
            }
        }
        for (i = 0; i < NA; ++i) { /* (A P) A' + Q: symmetric, its upper triangle mirrored */
            for (l = i; l < NA; ++l) {
                uqh_empc_real v = (uqh_empc_real)0.0;
                for (k = 0; k < n_nz[l]; ++k) {
                    v += ap[i * NA + nz[l][k]] * a[l * NA + nz[l][k]];
                }
                v += i == l ? d->att_q[i] : (uqh_empc_real)0.0;
                s->att_p[i * NA + l] = s->att_p[l * NA + i] = v;
            }
        }
        for (i = 0; i < NA * NA; ++i) { /* the distance to the mode's steady state */
            uqh_empc_real e = s->att_p[i] - steady[i], m = steady[i];
            e = e < (uqh_empc_real)0.0 ? -e : e;
            m = m < (uqh_empc_real)0.0 ? -m : m;
            diff = e > diff ? e : diff;
            scale = m > scale ? m : scale;
        }
        if (diff <= d->att_startup_tol * scale) {
            s->att_transient = 0;
        }
    }
}

/* ---------------------------------------------------------------------------------------------
 * the altitude filter (uqh_empc.runtime.estimator.AltitudeFilter) */

static void alt_initialize(uqh_empc_tick_state *s, int has_z, uqh_empc_real z)
{
    const uqh_empc_real *p0 = has_z ? s->data->alt_p0_sonar : s->data->alt_p0_no_sonar;
    int i;
    s->alt_x[0] = has_z ? z : (uqh_empc_real)0.0;
    s->alt_x[1] = s->alt_x[2] = (uqh_empc_real)0.0;
    for (i = 0; i < 9; ++i) {
        s->alt_p[i] = (uqh_empc_real)0.0;
    }
    for (i = 0; i < 3; ++i) {
        s->alt_p[i * 3 + i] = p0[i];
    }
    s->alt_initialized = 1;
}

/* measurement of state h with the residual and the variance r */
static void alt_scalar_update(uqh_empc_tick_state *s, int h, uqh_empc_real residual, uqh_empc_real r)
{
    uqh_empc_real ph[3], k[3], p[9];
    uqh_empc_real den;
    int i, j;
    for (i = 0; i < 3; ++i) {
        ph[i] = s->alt_p[i * 3 + h];
    }
    den = ph[h] + r;
    for (i = 0; i < 3; ++i) {
        k[i] = ph[i] / den;
        s->alt_x[i] = s->alt_x[i] + k[i] * residual;
    }
    for (i = 0; i < 3; ++i) {
        for (j = 0; j < 3; ++j) {
            p[i * 3 + j] = s->alt_p[i * 3 + j] - k[i] * ph[j];
        }
    }
    for (i = 0; i < 3; ++i) {
        for (j = 0; j < 3; ++j) {
            s->alt_p[i * 3 + j] = (uqh_empc_real)0.5 * (p[i * 3 + j] + p[j * 3 + i]);
        }
    }
}

static uqh_empc_real vertical_accel(const uqh_empc_tick_data *d, uqh_empc_real c_hat, uqh_empc_real u1)
{
    return c_hat * u1 / d->mass - d->gravity;
}

static void alt_time_update(uqh_empc_tick_state *s, uqh_empc_real c_hat, uqh_empc_real u1)
{
    const uqh_empc_tick_data *d = s->data;
    const uqh_empc_real accel = vertical_accel(d, c_hat, u1);
    uqh_empc_real x[3], ap[9];
    int i, j, k;
    for (i = 0; i < 3; ++i) {
        uqh_empc_real v = (uqh_empc_real)0.0;
        for (k = 0; k < 3; ++k) {
            v += d->alt_a[i * 3 + k] * s->alt_x[k];
        }
        x[i] = v + d->alt_b[i] * accel;
    }
    for (i = 0; i < 3; ++i) {
        s->alt_x[i] = x[i];
    }
    for (i = 0; i < 3; ++i) {
        for (j = 0; j < 3; ++j) {
            uqh_empc_real v = (uqh_empc_real)0.0;
            for (k = 0; k < 3; ++k) {
                v += d->alt_a[i * 3 + k] * s->alt_p[k * 3 + j];
            }
            ap[i * 3 + j] = v;
        }
    }
    for (i = 0; i < 3; ++i) {
        for (j = 0; j < 3; ++j) {
            uqh_empc_real v = (uqh_empc_real)0.0;
            for (k = 0; k < 3; ++k) {
                v += ap[i * 3 + k] * d->alt_a[j * 3 + k];
            }
            s->alt_p[i * 3 + j] = v + (i == j ? d->alt_q[i] : (uqh_empc_real)0.0);
        }
    }
}

/* ---------------------------------------------------------------------------------------------
 * the controller */

static int data_ok(const uqh_empc_tick_data *d)
{
    int j, i;
    if (d == NULL || d->n_attitude_modes < 1 || d->n_attitude_modes > UQH_EMPC_MAX_ATTITUDE_MODES ||
        d->attitude == NULL || d->altitude == NULL || d->switching == NULL || d->att_a == NULL ||
        d->att_b == NULL || d->att_gain == NULL || d->att_steady == NULL) {
        return 0;
    }
    if (d->switching->n_cells * d->switching->n_cells != d->n_attitude_modes) {
        return 0;
    }
    for (j = 0; j < d->n_attitude_modes + UQH_EMPC_ALT_MODES; ++j) {
        const int att = j < d->n_attitude_modes;
        const uqh_empc_controller *c = att ? d->attitude[j] : d->altitude[j - d->n_attitude_modes];
        if (c == NULL || uqh_empc_check(c) != UQH_EMPC_STATUS_OK || c->theta_lo == NULL ||
            c->n_theta != (att ? UQH_EMPC_ATT_NTHETA : UQH_EMPC_ALT_NTHETA) || c->n_u != (att ? NU : 1)) {
            return 0;
        }
    }
    for (i = 0; i < NX; ++i) {
        if (!(d->att_r[i] > (uqh_empc_real)0.0)) {
            return 0;
        }
    }
    return d->mass > (uqh_empc_real)0.0 && d->thrust_coeff > (uqh_empc_real)0.0 &&
           d->drag_coeff > (uqh_empc_real)0.0 && d->omega_max_sq > (uqh_empc_real)0.0 &&
           d->u1_ff_min_cos > (uqh_empc_real)0.0 && d->iota_clamp > (uqh_empc_real)0.0 && d->ts > (uqh_empc_real)0.0;
}

void uqh_empc_controller_reset(uqh_empc_tick_state *s)
{
    const uqh_empc_real hover[4] = {s->data->hover_thrust, (uqh_empc_real)0.0, (uqh_empc_real)0.0,
                                    (uqh_empc_real)0.0};
    int i;
    s->att_initialized = s->alt_initialized = 0;
    s->att_transient = 0;
    s->att_filter_mode = 1;
    for (i = 0; i < NA; ++i) {
        s->att_x[i] = (uqh_empc_real)0.0;
    }
    for (i = 0; i < 3; ++i) {
        s->alt_x[i] = (uqh_empc_real)0.0;
        s->u_prev[i] = (uqh_empc_real)0.0;
    }
    s->du1_prev = s->iota = (uqh_empc_real)0.0;
    (void)uqh_empc_mix(s->data, hover, s->u_last);
    s->mode_att = s->mode_alt = 0;
    s->ticks = 0;
    for (i = 0; i < UQH_EMPC_ATT_NTHETA; ++i) {
        s->clip_counts_att[i] = 0;
    }
    for (i = 0; i < UQH_EMPC_ALT_NTHETA; ++i) {
        s->clip_counts_alt[i] = 0;
    }
    s->clip_ticks_att = s->clip_ticks_alt = 0;
    for (i = 0; i <= UQH_EMPC_STATUS_UNCERTIFIED; ++i) {
        s->status_counts[i] = 0;
    }
}

int uqh_empc_controller_init(uqh_empc_tick_state *s, const uqh_empc_tick_data *data, int altitude)
{
    if (s == NULL) {
        return -UQH_EMPC_STATUS_BAD_TABLE;
    }
    s->data = NULL;
    if (!data_ok(data)) {
        return -UQH_EMPC_STATUS_BAD_TABLE;
    }
    s->data = data;
    s->altitude_on = altitude != 0;
    s->reference[0] = s->reference[1] = s->reference[2] = (uqh_empc_real)0.0;
    s->reference[3] = (uqh_empc_real)1.0;
    uqh_empc_controller_reset(s);
    return UQH_EMPC_STATUS_OK;
}

int uqh_empc_set_reference(uqh_empc_tick_state *s, uqh_empc_real phi, uqh_empc_real theta, uqh_empc_real psi,
                           uqh_empc_real z)
{
    if (!(real_is_finite(phi) && real_is_finite(theta) && real_is_finite(psi) && real_is_finite(z))) {
        return -UQH_EMPC_STATUS_NON_FINITE;
    }
    s->reference[0] = phi;
    s->reference[1] = theta;
    s->reference[2] = psi;
    s->reference[3] = z;
    return UQH_EMPC_STATUS_OK;
}

static void fill_nan(uqh_empc_real *v, int n)
{
    int i;
    for (i = 0; i < n; ++i) {
        v[i] = (uqh_empc_real)NAN;
    }
}

static void command_defaults(uqh_empc_command *c)
{
    int i;
    for (i = 0; i < 4; ++i) {
        c->u_cmd[i] = (uqh_empc_real)NAN;
    }
    fill_nan(c->u_mpc_att, NU);
    c->du1_mpc = c->u1_ff = (uqh_empc_real)NAN;
    fill_nan(c->theta_att, UQH_EMPC_ATT_NTHETA);
    fill_nan(c->theta_alt, UQH_EMPC_ALT_NTHETA);
    c->clipped_att = c->clipped_alt = 0;
    c->region_att = c->region_alt = -1;
    c->saturated = 0;
    c->has_estimate = 0;
    fill_nan(c->estimate_att, NA);
    fill_nan(c->estimate_alt, 3);
    c->estimate_iota = (uqh_empc_real)NAN;
}

static void record_estimate(const uqh_empc_tick_state *s, uqh_empc_command *c)
{
    int i;
    c->has_estimate = 1;
    for (i = 0; i < NA; ++i) {
        c->estimate_att[i] = s->att_x[i];
    }
    for (i = 0; i < 3; ++i) {
        c->estimate_alt[i] = s->alt_x[i];
    }
    c->estimate_iota = s->iota;
}

static int estimates_finite(const uqh_empc_tick_state *s)
{
    int i;
    for (i = 0; i < NA; ++i) {
        if (!real_is_finite(s->att_x[i])) {
            return 0;
        }
    }
    return real_is_finite(s->alt_x[0]) && real_is_finite(s->alt_x[1]) && real_is_finite(s->alt_x[2]);
}

/* Hold the last realised input (Controller._hold). */
static int hold(uqh_empc_tick_state *s, int status, uqh_empc_command *c)
{
    int i;
    command_defaults(c);
    if (s->att_initialized && !estimates_finite(s)) { /* an estimate overflowed: restart the filters */
        s->att_initialized = s->alt_initialized = 0;
    }
    if (s->att_initialized) {
        const uqh_empc_real c_hat = uqh_empc_cos(s->att_x[0]) * uqh_empc_cos(s->att_x[2]);
        record_estimate(s, c);
        att_time_update(s, s->mode_att ? s->mode_att : 1, s->u_last + 1);
        alt_time_update(s, c_hat, s->u_last[0]);
    }
    for (i = 0; i < 4; ++i) {
        c->u[i] = c->u_cmd[i] = s->u_last[i];
    }
    c->mode_att = s->mode_att;
    c->mode_alt = s->altitude_on ? s->mode_alt : 0;
    c->status = c->status_att = status;
    c->status_alt = s->altitude_on ? status : UQH_EMPC_STATUS_OK;
    s->status_counts[status] += 1;
    return status;
}

/* One loop's first move (Controller._first_move): clip, evaluate, u = u_prev + du0. */
static int first_move(const uqh_empc_controller *c, const uqh_empc_real *theta, const uqh_empc_real *u_prev,
                      uqh_empc_real *u, uint32_t *clipped, int64_t *region, int64_t *counts, int64_t *clip_ticks)
{
    uqh_empc_real theta_in[UQH_EMPC_MAX_THETA], du0[UQH_EMPC_MAX_OUTPUTS];
    int status, i, n_clipped;
    *region = -1;
    *clipped = 0;
    n_clipped = uqh_empc_clip(c, theta, theta_in, clipped);
    if (n_clipped > 0) {
        for (i = 0; i < c->n_theta; ++i) {
            counts[i] += (*clipped >> i) & 1u;
        }
        *clip_ticks += 1;
    }
    if (n_clipped < 0) {
        status = -n_clipped;
    } else {
        int64_t law = -1;
        const int r = uqh_empc_evaluate(c, theta_in, du0, NULL, &law);
        status = r == 0 ? UQH_EMPC_STATUS_OK : -r;
        if (status == UQH_EMPC_STATUS_OK) {
            *region = law;
            for (i = 0; i < c->n_u; ++i) {
                if (!real_is_finite(du0[i])) {
                    status = UQH_EMPC_STATUS_BAD_TABLE;
                }
            }
        }
    }
    if (status != UQH_EMPC_STATUS_OK) {
        for (i = 0; i < c->n_u; ++i) {
            u[i] = u_prev[i]; /* hold the last realised input */
        }
        return status;
    }
    for (i = 0; i < c->n_u; ++i) {
        u[i] = u_prev[i] + du0[i];
    }
    return n_clipped > 0 ? UQH_EMPC_STATUS_CLIPPED : UQH_EMPC_STATUS_OK;
}

static void measurement_update(uqh_empc_tick_state *s, const uqh_empc_measurement *m)
{
    const uqh_empc_real y[NX] = {m->phi, m->phi_dot, m->theta, m->theta_dot, m->psi, m->psi_dot};
    uqh_empc_real c_hat;
    if (!s->att_initialized) {
        att_initialize(s, y);
        c_hat = uqh_empc_cos(m->phi) * uqh_empc_cos(m->theta);
        alt_initialize(s, m->has_sonar, m->sonar * c_hat);
        return;
    }
    att_measurement_update(s, y);
    c_hat = uqh_empc_cos(s->att_x[0]) * uqh_empc_cos(s->att_x[2]);
    alt_scalar_update(s, 2, m->z_accel - vertical_accel(s->data, c_hat, s->u_last[0]) - s->alt_x[2],
                      s->data->alt_r_accel);
    if (m->has_sonar) {
        alt_scalar_update(s, 0, m->sonar * c_hat - s->alt_x[0], s->data->alt_r_sonar);
    }
}

static int measurement_finite(const uqh_empc_measurement *m)
{
    return real_is_finite(m->phi) && real_is_finite(m->theta) && real_is_finite(m->psi) && real_is_finite(m->phi_dot) && real_is_finite(m->theta_dot) &&
           real_is_finite(m->psi_dot) && real_is_finite(m->z_accel) && (!m->has_sonar || real_is_finite(m->sonar));
}

int uqh_empc_controller_step(uqh_empc_tick_state *s, const uqh_empc_measurement *m, uqh_empc_command *c)
{
    const uqh_empc_tick_data *d;
    uqh_empc_real c_hat, u_att[NU], du1 = (uqh_empc_real)0.0, u1, value;
    int j_att, j_alt = 0, status_att, status_alt = UQH_EMPC_STATUS_OK, i;
    if (s == NULL || s->data == NULL || m == NULL || c == NULL) {
        return -UQH_EMPC_STATUS_BAD_TABLE;
    }
    d = s->data;
    s->ticks += 1;
    if (!measurement_finite(m)) {
        return hold(s, UQH_EMPC_STATUS_NON_FINITE, c);
    }
    measurement_update(s, m);
    if (!estimates_finite(s)) { /* a huge measurement overflowed them */
        return hold(s, UQH_EMPC_STATUS_NON_FINITE, c);
    }
    command_defaults(c);
    record_estimate(s, c);
    c_hat = uqh_empc_cos(s->att_x[0]) * uqh_empc_cos(s->att_x[2]);

    /* 2) mode selection */
    j_att = uqh_empc_attitude_mode(d->switching, s->att_x[1], s->att_x[3], s->mode_att);
    if (s->altitude_on) {
        j_alt = uqh_empc_altitude_mode(d->switching, s->att_x[0], s->att_x[2], s->mode_alt);
    }
    if (j_att < 1 || j_alt < 0) { /* invalid switching data (finite estimates) */
        return hold(s, UQH_EMPC_STATUS_BAD_TABLE, c);
    }

    /* 3)-5) parameters, clipping, first moves */
    c->theta_att[0] = s->att_x[0] - s->reference[0];
    c->theta_att[1] = s->att_x[1];
    c->theta_att[2] = s->att_x[2] - s->reference[1];
    c->theta_att[3] = s->att_x[3];
    c->theta_att[4] = uqh_empc_wrap_angle(s->att_x[4] - s->reference[2]);
    c->theta_att[5] = s->att_x[5];
    for (i = 0; i < NU; ++i) {
        c->theta_att[6 + i] = s->u_prev[i];
        c->theta_att[9 + i] = s->att_x[6 + i];
    }
    status_att = first_move(d->attitude[j_att - 1], c->theta_att, s->u_prev, u_att, &c->clipped_att,
                            &c->region_att, s->clip_counts_att, &s->clip_ticks_att);
    value = d->hover_thrust / (c_hat > d->u1_ff_min_cos ? c_hat : d->u1_ff_min_cos);
    c->u1_ff = value < (uqh_empc_real)0.0 ? (uqh_empc_real)0.0 : value;
    c->u1_ff = c->u1_ff > d->u1_max ? d->u1_max : c->u1_ff;
    if (s->altitude_on) {
        c->theta_alt[0] = s->alt_x[0] - s->reference[3];
        c->theta_alt[1] = s->alt_x[1];
        c->theta_alt[2] = s->iota;
        c->theta_alt[3] = s->du1_prev;
        c->theta_alt[4] = s->alt_x[2];
        status_alt = first_move(d->altitude[j_alt - 1], c->theta_alt, &s->du1_prev, &du1, &c->clipped_alt,
                                &c->region_alt, s->clip_counts_alt, &s->clip_ticks_alt);
        u1 = c->u1_ff + du1;
        c->du1_mpc = du1;
    } else {
        u1 = d->hover_thrust;
    }
    for (i = 0; i < NU; ++i) {
        c->u_mpc_att[i] = u_att[i];
    }

    /* 6) mixer saturation */
    c->u_cmd[0] = u1;
    for (i = 0; i < NU; ++i) {
        c->u_cmd[1 + i] = u_att[i];
    }
    for (i = 0; i < 4; ++i) {
        if (!real_is_finite(c->u_cmd[i])) { /* cannot happen with finite estimates and checked tables */
            return hold(s, UQH_EMPC_STATUS_BAD_TABLE, c);
        }
    }
    c->saturated = uqh_empc_mix(d, c->u_cmd, c->u);

    /* 7) time updates with the realised inputs, u_prev <- realised (D-3) */
    att_time_update(s, j_att, c->u + 1);
    alt_time_update(s, c_hat, c->u[0]);
    if (s->altitude_on) {
        const uqh_empc_real ts = d->ts;
        value = s->iota + ts * c->theta_alt[0] + (uqh_empc_real)0.5 * ts * ts * c->theta_alt[1];
        s->iota = clamp(value, -d->iota_clamp, d->iota_clamp);
        s->du1_prev = c->u[0] - c->u1_ff;
    }
    for (i = 0; i < NU; ++i) {
        s->u_prev[i] = c->u[1 + i];
    }
    for (i = 0; i < 4; ++i) {
        s->u_last[i] = c->u[i];
    }
    s->mode_att = j_att;
    s->mode_alt = j_alt;
    c->mode_att = j_att;
    c->mode_alt = j_alt;
    c->status_att = status_att;
    c->status_alt = status_alt;
    c->status = status_att > status_alt ? status_att : status_alt;
    s->status_counts[c->status] += 1;
    return c->status;
}
