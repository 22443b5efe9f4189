/* The three tracking laws in C99: a port of controller/_kernels.py control_step (see law.h).
 *
 * Equations: docs/controllers.md §3 (paper eqs. 11, 18-25, 31-32, 43). The fast path (default) computes
 * the same arithmetic as the straightforward port (-DLAW_STRAIGHT) restructured for a chip without a
 * floating-point unit (docs/firmware.md, "The control law in C"):
 *   - the hidden layer uses q_j = -1/(2 b_j^2) kept with the widths (no division per neuron);
 *   - the normalisation 1/sum is folded into f1, f2 and the weight update (no pass over the neurons);
 *   - exp: float32 builds keep the exponents in base 2 (q carries log2 e 2^24) and exponentiate in integer
 *     arithmetic (exp2_fixed: a 257-entry table and linear interpolation); float64 builds use the Python
 *     kernel's exp_nonpos1;
 *   - the projection clips compare float bit patterns as integers (float32 builds).
 */
#include "law.h"
#include "law_exp2.h"

#include <math.h>

#ifdef LAW_FLOAT32
#define R(x) ((law_real)(x))
#define L_SIN sinf
#define L_COS cosf
#define L_ATAN atanf
#define L_SQRT sqrtf
#define L_FLOOR floorf
#define L_EXP expf
#define L_FABS fabsf
#else
#define R(x) ((law_real)(x))
#define L_SIN sin
#define L_COS cos
#define L_ATAN atan
#define L_SQRT sqrt
#define L_FLOOR floor
#define L_EXP exp
#define L_FABS fabs
#endif

#define L_PI R(3.14159265358979323846)
#define L_2PI R(6.28318530717958647692)

static law_real sat1(law_real s) { return s > R(1.0) ? R(1.0) : (s < R(-1.0) ? R(-1.0) : s); }
static law_real sgn(law_real s) { return s > R(0.0) ? R(1.0) : (s < R(0.0) ? R(-1.0) : R(0.0)); }
static law_real lmax(law_real a, law_real b) { return a >= b ? a : b; }
static law_real lmin(law_real a, law_real b) { return a <= b ? a : b; }
static inline law_real clip(law_real x, law_real lo, law_real hi) { return lmin(lmax(x, lo), hi); }

/* wrap to [-pi, pi): a - 2 pi floor((a + pi) / 2 pi) (the Python kernel's wrap_angle) */
static law_real wrap_angle(law_real a) { return a - L_2PI * L_FLOOR((a + L_PI) / L_2PI); }

/* ---- exp for x <= 0 --------------------------------------------------------------------------- */
#ifdef LAW_FLOAT32
/* the bit pattern of a float: 32-bit integers (a 64-bit long would leave half of it undefined on a host) */
typedef union { float f; uint32_t u; int32_t i; } fbits;
#ifdef __AVR__
#include <avr/pgmspace.h> /* the table stays in flash */
#define TAB_ATTR PROGMEM
#define TAB_READ(i) pgm_read_dword(&exp2_tab[i])
#else
#define TAB_ATTR
#define TAB_READ(i) exp2_tab[i]
#endif
static const unsigned long exp2_tab[257] TAB_ATTR = LAW_EXP2_TABLE;

/* 2^(t 2^-24) for t <= 0 (t: a base-2 exponent in units of 2^-24), in integer arithmetic: n = floor, the
 * fraction's top 8 bits index the table of 2^(i/256), its next 16 bits interpolate linearly (relative
 * error of the chord <= (ln 2 / 256)^2 / 8 = 9.2e-7), and n becomes the exponent field. t below -126 2^24
 * gives 0 (exp of less than -87.3 is below float32's normal range). */
/* 2^(k 2^-24) for -126 2^24 <= k <= 0 */
static float exp2_int(long k)
{
    fbits u;
    unsigned long f, a, b;
    unsigned char i;
    f = (unsigned long)k & 0xffffffUL;                  /* fraction of floor: k = 2^24 n + f */
    i = (unsigned char)(f >> 16);
    a = TAB_READ(i);
    b = TAB_READ(i + 1);
    a += ((b - a) * (f & 0xffffUL)) >> 16;
    u.u = ((unsigned long)((k >> 24) + 127) << 23) | (a & 0x7fffffUL);
    return u.f;
}

static float exp2_fixed(float t)
{
    fbits u;
    u.f = t;
    if ((u.u & 0x7fffffffUL) > 0x4efc0000UL) return 0.0f; /* |t| > 126 2^24 */
    return exp2_int((long)t);                           /* t <= 0: truncation is within 2^-24 */
}
#define Q_SCALE 24204406.0f /* log2(e) 2^24: the fast path keeps q and the exponents in units of exp2_fixed */

/* exp(x), x <= 0: exp2_fixed(x log2(e) 2^24); relative error <= 1e-6 (1 + |x|) (tested) */
law_real law_exp_nonpos(law_real x) { return exp2_fixed(x * Q_SCALE); }
#else
#define LAW_EXP_DEGREE 13
/* the Python kernel's exp_nonpos1: degree-13 Taylor polynomial on |r| <= ln2/2 */
law_real law_exp_nonpos(law_real x)
{
    union { double f; long long i; } u;
    double xx = x < -700.0 ? -700.0 : x;
    double nf = floor(xx * 1.44269504088896338700e00 + 0.5);
    double r = (xx - nf * 6.93147180369123816490e-01) - nf * 1.90821492927058770002e-10;
    double p = 1.0 + r * (1.0 + r * (0.5 + r * (1.0 / 6 + r * (1.0 / 24 + r * (1.0 / 120 + r * (
        1.0 / 720 + r * (1.0 / 5040 + r * (1.0 / 40320 + r * (1.0 / 362880 + r * (1.0 / 3628800 + r * (
            1.0 / 39916800 + r * (1.0 / 479001600 + r * (1.0 / 6227020800)))))))))))));
    u.i = ((long long)nf + 1023) << 52;
    return p * u.f;
}
#endif

#if defined(LAW_STRAIGHT) || defined(LAW_EXACT_EXP)
#define EXPN(x) L_EXP(x)
#define QS R(1.0)
#elif defined(LAW_FLOAT32)
#define EXPN(t) exp2_fixed(t) /* q, and so the exponents, carry the factor Q_SCALE */
#define QS Q_SCALE
#else
#define EXPN(x) law_exp_nonpos(x)
#define QS R(1.0)
#endif

/* ---- clips of the projection ------------------------------------------------------------------ */
#if defined(LAW_FLOAT32) && !defined(LAW_STRAIGHT)
/* clip(x, -c, c) for c > 0: |x| > c compared on the bit patterns (IEEE 754 order of magnitudes) */
static float clip_sym(float x, float c)
{
    fbits a, b;
    a.f = x;
    b.f = c;
    if ((a.u & 0x7fffffffUL) > b.u) return (a.u & 0x80000000UL) ? -c : c;
    return x;
}
#else
static inline law_real clip_sym(law_real x, law_real c) { return clip(x, -c, c); }
#endif

/* Order keys: compare magnitudes (key_abs) and positive values (key_pos) with integer compares in float32
 * builds (the IEEE 754 bit patterns of non-negative floats are ordered like their values). */
#if defined(LAW_FLOAT32) && !defined(LAW_STRAIGHT)
typedef int32_t law_key;
static law_key key_abs(float x)
{
    fbits u;
    u.f = x;
    return (int32_t)(u.u & 0x7fffffffUL);
}
static law_key key_pos(float x)
{
    fbits u;
    u.f = x;
    return u.i; /* negative for x < 0, so below the key of any positive bound */
}
#else
typedef law_real law_key;
static inline law_key key_abs(law_real x) { return L_FABS(x); }
static inline law_key key_pos(law_real x) { return x; }
#endif

/* ---- the RBF network ---------------------------------------------------------------------------- */
#ifdef LAW_FIXED_DIST
static int cfx_sync(law_state *s, int rows, int m, float zmax);
#endif
/* cth, sth: cos and sin of the measured heading xm[2], which law_output has already computed */
static int rbf_inputs(int kind_in, const law_real xm[5], const law_real *G, law_real cth, law_real sth,
                      law_real z[LAW_D_MAX])
{
    law_real v = xm[3], om = xm[4];
    if (kind_in == LAW_INPUTS_PAPER) {
        z[0] = xm[0];
        z[1] = xm[1];
        z[2] = xm[2];
        z[3] = v * cth;
        z[4] = v * sth;
        z[5] = om;
        return 6;
    }
    z[0] = cth;
    z[1] = sth;
    z[2] = v / G[LAW_G_V_SCALE];
    z[3] = om / G[LAW_G_W_SCALE];
    return 4;
}

#ifdef LAW_STRAIGHT
void law_sync(law_state *s, int m)
{
    int j;
    for (j = 0; j < m && j < LAW_M_CAP; ++j) s->q[j] = R(-0.5) / (s->B[j] * s->B[j]);
    s->sc = s->sb = R(1.0);
}

void law_flush(law_state *s, int m, int nd)
{
    (void)nd;
    law_sync(s, m);
}

/* Hidden layer and the estimates f = W h (eq. 32), as the Python kernel writes them: printed (eq. 31 as
 * printed, exp(-d^2 / b^2), not normalised) or the normalised layer (log-sum-exp); h in s->h; returns 1 (the
 * factor the adaptation multiplies h by). */
static law_real rbf_layer(law_state *s, const law_real z[LAW_D_MAX], int nd, int m, int printed, law_real *f1,
                          law_real *f2)
{
    law_real *h = s->h;
    law_real mx, tot = R(0.0), inv, a1 = R(0.0), a2 = R(0.0);
    int i, j;
    for (j = 0; j < m; ++j) {
        law_real d2 = R(0.0);
        for (i = 0; i < nd; ++i) {
            law_real dz = z[i] - s->C[i][j];
            d2 += dz * dz;
        }
        h[j] = printed ? L_EXP(-d2 / (s->B[j] * s->B[j])) : -d2 / (R(2.0) * s->B[j] * s->B[j]); /* eq. 31 */
    }
    if (printed) {
        for (j = 0; j < m; ++j) {
            a1 += s->W[0][j] * h[j];
            a2 += s->W[1][j] * h[j];
        }
        *f1 = a1;
        *f2 = a2;
        return R(1.0);
    }
    mx = h[0];
    for (j = 1; j < m; ++j)
        if (h[j] > mx) mx = h[j];
    for (j = 0; j < m; ++j) {
        law_real e = L_EXP(h[j] - mx);
        h[j] = e;
        tot += e;
    }
    inv = R(1.0) / tot;
    for (j = 0; j < m; ++j) h[j] *= inv;
    for (j = 0; j < m; ++j) {
        a1 += s->W[0][j] * h[j];
        a2 += s->W[1][j] * h[j];
    }
    *f1 = a1;
    *f2 = a2;
    return R(1.0);
}

/* Adaptation (eq. 43) with projection onto |W_i| <= w_max, |c| <= c_max, b in [b_min, b_max] if
 * G[LAW_G_PROJECTION] (else no bounds: eq. 43 as printed); returns |W|_F. */
static law_real rbf_adapt(law_state *s, const law_real *G, int nd, int m, law_real w1, law_real w2,
                          law_real gc, law_real gb)
{
    int project = G[LAW_G_PROJECTION] != R(0.0);
    law_real n0 = R(0.0), n1 = R(0.0), wmax = project ? G[LAW_G_W_MAX] : (law_real)INFINITY;
    law_real cmax = project ? G[LAW_G_C_MAX] : (law_real)INFINITY;
    law_real bmin = project ? G[LAW_G_B_MIN] : -(law_real)INFINITY, bmax = project ? G[LAW_G_B_MAX] : (law_real)INFINITY;
    int i, j;
    for (j = 0; j < m; ++j) {
        s->W[0][j] += w1 * s->h[j];
        s->W[1][j] += w2 * s->h[j];
        n0 += s->W[0][j] * s->W[0][j];
        n1 += s->W[1][j] * s->W[1][j];
    }
    n0 = L_SQRT(n0);
    n1 = L_SQRT(n1);
    if (n0 > wmax) {
        for (j = 0; j < m; ++j) s->W[0][j] *= wmax / n0;
        n0 = wmax;
    }
    if (n1 > wmax) {
        for (j = 0; j < m; ++j) s->W[1][j] *= wmax / n1;
        n1 = wmax;
    }
    for (i = 0; i < nd; ++i)
        for (j = 0; j < m; ++j) s->C[i][j] = clip(s->C[i][j] * gc, -cmax, cmax);
    for (j = 0; j < m; ++j) s->B[j] = clip(s->B[j] * gb, bmin, bmax);
    return L_SQRT(n0 * n0 + n1 * n1);
}

#else /* the fast path */

/* The fast path keeps the centres as sc C and the widths as sb B: eq. 43 scales every centre by the same
 * gc and every width by the same gb, so one multiplication per step replaces one per coordinate. The
 * stored values are rewritten (materialised, with the clips of the projection) only on the step where
 * the scaled values would leave their bounds; cabs, bmin_s, bmax_s (the extremes of the stored values)
 * tell when. The hidden layer needs no scaled copy: |z - sc c|^2 / (sb b)^2 = (sc / sb)^2 |z / sc - c|^2 / b^2. */
static void network_bounds(law_state *s, int m)
{
    int i, j;
    law_real ca = R(0.0), lo = s->B[0], hi = s->B[0];
    for (i = 0; i < LAW_D_MAX; ++i)
        for (j = 0; j < m; ++j) ca = lmax(ca, L_FABS(s->C[i][j]));
    for (j = 1; j < m; ++j) {
        lo = lmin(lo, s->B[j]);
        hi = lmax(hi, s->B[j]);
    }
    s->cabs = ca;
    s->bmin_s = lo;
    s->bmax_s = hi;
}

void law_sync(law_state *s, int m)
{
    int j;
    if (m > LAW_M_CAP) m = LAW_M_CAP;
    for (j = 0; j < m; ++j) s->q[j] = R(-0.5) * QS / (s->B[j] * s->B[j]);
    s->sc = s->sb = R(1.0);
    s->q_next = 0;
    if (m > 0) network_bounds(s, m);
#ifdef LAW_FIXED_DIST
    s->cfx_ok = 0;
    s->zmax = R(0.0);
    if (m > 0) cfx_sync(s, LAW_D_MAX, m, R(0.0));
#endif
}

#ifdef LAW_FIXED_DIST
/* 2^e as a float (|e| <= 100), from its bit pattern */
static float pow2f(int e)
{
    fbits u;
    u.u = (unsigned long)(127 + e) << 23;
    return u.f;
}

/* the smallest e in [-60, 60] with x < 2^e, from the bit pattern of x >= 0 (x < 2^-60: -60) */
static int exp_above(float x)
{
    fbits u;
    int e;
    u.f = x;
    e = (int)(u.u >> 23) - 126; /* x in [2^(e-1), 2^e) */
    return e < -60 ? -60 : e;
}

/* The fixed-point copy of the stored centres: cfx = C 2^(29 - e), e the smallest exponent with the stored
 * centres below 2^e and zmax below 2^(e - 1) (a factor 2 of headroom for the inputs of the coming steps;
 * the centres only shrink until the next copy).
 * Rows (inputs) below rows. Returns 0 (and leaves cfx_ok 0) when they are beyond 2^59: the float
 * distances then. */
static int cfx_sync(law_state *s, int rows, int m, float zmax)
{
    int i, j, e = exp_above(s->cabs), ez = exp_above(zmax) + 1;
    if (ez > e) e = ez;
    float k;
    s->cfx_ok = 0;
    if (e > 60) return 0;
    k = pow2f(29 - e);
    for (i = 0; i < rows; ++i)
        for (j = 0; j < m; ++j) s->cfx[i][j] = (int32_t)(s->C[i][j] * k);
    s->cfx_e = e;
    s->cfx_scale = k;
    s->cfx_ok = 1;
    return 1;
}

/* squared distances of the stored centres from zs in fixed point (the caller checked |zs_i| < 2^cfx_e):
 * with a = |zs_i - c_ij| in units u = 2^(e - 29) (a < 2^30, a = 2^16 ah + al), a^2 2^-32 is
 * ah^2 + 2 ah al 2^-16 + al^2 2^-32, computed as ah^2 + 2 floor(ah al 2^-16) (at most 3 below it: 2^-32 al^2
 * < 1 and twice the floor), summed in 32 bits (< 6 2^28 + 12 2^14); the distance is the sum times 2^32 u^2. Writes
 * the sums times q_j into h (the factor 2^(2e - 26) is the caller's). */
static void fixed_distances(law_state *s, const float zs[LAW_D_MAX], int nd, int m)
{
    int32_t zq[LAW_D_MAX];
    int i, j;
    for (i = 0; i < nd; ++i) zq[i] = (int32_t)(zs[i] * s->cfx_scale);
    for (j = 0; j < m; ++j) {
        uint32_t acc = 0;
        for (i = 0; i < nd; ++i) {
            int32_t d = zq[i] - s->cfx[i][j];
            uint32_t a = d < 0 ? (uint32_t)(-d) : (uint32_t)d;
            uint16_t ah = (uint16_t)(a >> 16), al = (uint16_t)a;
            uint32_t t = ((uint32_t)ah * al) >> 16; /* a shift by whole bytes: a byte move on the AVR */
            acc += (uint32_t)ah * ah + t + t;
        }
        s->h[j] = (float)acc * s->q[j];
    }
}
#endif

void law_flush(law_state *s, int m, int nd)
{
    int i, j;
    if (m > LAW_M_CAP) m = LAW_M_CAP;
    if (s->sc != R(1.0))
        for (i = 0; i < nd; ++i)
            for (j = 0; j < m; ++j) s->C[i][j] *= s->sc;
    if (s->sb != R(1.0))
        for (j = 0; j < m; ++j) s->B[j] *= s->sb;
    law_sync(s, m);
}

/* Hidden layer and f = W h (eq. 32). Normalised layer (log-sum-exp): leaves the unnormalised exponentials in
 * s->h and returns the factor 1/sum that normalises them (folded into f here and into the weight update).
 * printed (eq. 31 as printed): h_j = exp(-d_j^2 / b_j^2) = exp(2 q_j d_j^2) in s->h, not normalised, with the
 * float distances (the unnormalised layer's relative error grows with the exponent, so the fixed-point
 * distances, exact to a unit of the largest exponent, are kept for the normalised layer); returns 1. */
static law_real rbf_layer(law_state *s, const law_real z[LAW_D_MAX], int nd, int m, int printed, law_real *f1,
                          law_real *f2)
{
    law_real *h = s->h;
    law_real zs[LAW_D_MAX];
    law_real mx, kk, tot = R(0.0), inv, a1 = R(0.0), a2 = R(0.0);
    int i, j;
#ifdef LAW_FIXED_DIST
    int fixed = 0;
#endif
    if (s->sc != R(1.0)) {
        law_real isc = R(1.0) / s->sc;
        for (i = 0; i < nd; ++i) zs[i] = z[i] * isc;
    } else {
        for (i = 0; i < nd; ++i) zs[i] = z[i];
    }
    kk = s->sc / s->sb;
    kk *= kk;
#ifdef LAW_FIXED_DIST
    if (!printed) {
        law_key kz = key_abs(zs[0]), k;
        float zmax = zs[0];
        for (i = 1; i < nd; ++i) {
            k = key_abs(zs[i]);
            if (k > kz) {
                kz = k;
                zmax = zs[i];
            }
        }
        zmax = L_FABS(zmax);
        s->zmax = zmax;
        /* inputs below 2^cfx_e with the stored copy, or a new copy (inputs grown past it) */
        if ((s->cfx_ok && kz < (law_key)((unsigned long)(127 + s->cfx_e) << 23)) || cfx_sync(s, nd, m, zmax)) {
            fixed_distances(s, zs, nd, m);
            kk *= pow2f(2 * s->cfx_e - 26);
            fixed = 1;
            goto exponents;
        }
    }
#endif
    for (j = 0; j < m; ++j) {
        law_real dz = zs[0] - s->C[0][j];
        law_real d2 = dz * dz;
        for (i = 1; i < nd; ++i) {
            dz = zs[i] - s->C[i][j];
            d2 += dz * dz;
        }
        h[j] = d2 * s->q[j];
    }
    if (printed) {
        kk *= R(2.0); /* -d^2 / b^2 = 2 q d^2 (q = -1 / (2 b^2), times QS) */
        for (j = 0; j < m; ++j) {
            law_real e = EXPN(kk * h[j]); /* eq. 31 */
            h[j] = e;
            a1 += s->W[0][j] * e;
            a2 += s->W[1][j] * e;
        }
        *f1 = a1;
        *f2 = a2;
        return R(1.0);
    }
#ifdef LAW_FIXED_DIST
exponents:
#endif
    {
        /* the largest exponent (all are <= 0): the one of least magnitude */
        law_key km = key_abs(h[0]), k;
        mx = h[0];
        for (j = 1; j < m; ++j) {
            k = key_abs(h[j]);
            if (k < km) {
                km = k;
                mx = h[j];
            }
        }
    }
#ifdef LAW_FIXED_DIST
    /* the exponents' differences from the largest in integer arithmetic: kk h_j and kk mx are truncated to
     * integers (units 2^-24 of a base-2 exponent) before the subtraction, which moves a difference by less
     * than 2 units (a relative 1e-7 of the exponential); an exponent below -2^31 units is more than 64 below
     * the largest (>= -2^30 here), its exponential (< 2^-64 of the largest) is taken as 0 */
    if (fixed && kk * mx > R(-1073741824.0)) {
        long kmx = (long)(kk * mx);
        for (j = 0; j < m; ++j) {
            fbits u;
            law_real e;
            long d;
            u.f = kk * h[j];
            d = (u.u & 0x7fffffffUL) >= 0x4f000000UL ? -0x7f000000L : (long)u.f - kmx; /* |kk h_j| >= 2^31 */
            e = d < -0x7e000000L ? R(0.0) : exp2_int(d);
            h[j] = e;
            tot += e;
            a1 += s->W[0][j] * e;
            a2 += s->W[1][j] * e;
        }
    } else
#endif
    if (kk == R(1.0)) {
        for (j = 0; j < m; ++j) {
            law_real e = EXPN(h[j] - mx);
            h[j] = e;
            tot += e;
            a1 += s->W[0][j] * e;
            a2 += s->W[1][j] * e;
        }
    } else {
        for (j = 0; j < m; ++j) {
            law_real e = EXPN(kk * (h[j] - mx));
            h[j] = e;
            tot += e;
            a1 += s->W[0][j] * e;
            a2 += s->W[1][j] * e;
        }
    }
    inv = R(1.0) / tot;
    *f1 = a1 * inv;
    *f2 = a2 * inv;
    return inv;
}

/* Adaptation (eq. 43) with projection onto |W_i| <= w_max, |c| <= c_max, b in [b_min, b_max] if
 * G[LAW_G_PROJECTION] (else none: eq. 43 as printed); returns |W|_F. */
static law_real rbf_adapt(law_state *s, const law_real *G, int nd, int m, law_real w1, law_real w2,
                          law_real gc, law_real gb)
{
    /* projection off (eq. 43 as printed): bounds at infinity, so no clip is ever taken */
    int project = G[LAW_G_PROJECTION] != R(0.0);
    law_real n0 = R(0.0), n1 = R(0.0), wmax = project ? G[LAW_G_W_MAX] : (law_real)INFINITY;
    law_real cmax = project ? G[LAW_G_C_MAX] : (law_real)INFINITY;
    law_real bmin = project ? G[LAW_G_B_MIN] : -(law_real)INFINITY, bmax = project ? G[LAW_G_B_MAX] : (law_real)INFINITY;
    law_real sc = s->sc * gc, sb = s->sb * gb;
    int i, j;
    for (j = 0; j < m; ++j) {
        law_real a = s->W[0][j] + w1 * s->h[j];
        law_real b = s->W[1][j] + w2 * s->h[j];
        s->W[0][j] = a;
        s->W[1][j] = b;
        n0 += a * a;
        n1 += b * b;
    }
    n0 = L_SQRT(n0);
    n1 = L_SQRT(n1);
    if (n0 > wmax) {
        law_real k = wmax / n0;
        for (j = 0; j < m; ++j) s->W[0][j] *= k;
        n0 = wmax;
    }
    if (n1 > wmax) {
        law_real k = wmax / n1;
        for (j = 0; j < m; ++j) s->W[1][j] *= k;
        n1 = wmax;
    }
    /* centres: a stored coordinate whose scaled value would pass c_max is set to +-c_max / |sc| (the
     * clip of eq. 43's projection), found by comparing magnitudes with lim = c_max / |sc|; only the
     * coordinates beyond it are written. A scale that is no longer a safe divisor (gc <= 0 makes it 0 or
     * flips its sign; outside [2^-20, 2^20]) is multiplied into the stored values first. */
    if (!(L_FABS(sc) > R(9.5367431640625e-07) && L_FABS(sc) < R(1048576.0))) {
        law_key ka = key_abs(R(0.0)), k;
        law_real c_abs = R(0.0);
        for (i = 0; i < nd; ++i)
            for (j = 0; j < m; ++j) {
                law_real c = clip_sym(s->C[i][j] * sc, cmax);
                s->C[i][j] = c;
                k = key_abs(c);
                if (k > ka) {
                    ka = k;
                    c_abs = c;
                }
            }
        s->cabs = L_FABS(c_abs);
        sc = R(1.0);
#ifdef LAW_FIXED_DIST
        cfx_sync(s, nd, m, s->zmax); /* here, after the torques, not in the next forward pass */
#endif
    } else if (L_FABS(sc) * s->cabs > cmax) {
        law_real lim = cmax / L_FABS(sc);
        law_key kl = key_abs(lim);
        for (i = 0; i < nd; ++i)
            for (j = 0; j < m; ++j)
                if (key_abs(s->C[i][j]) > kl) {
                    s->C[i][j] = s->C[i][j] > R(0.0) ? lim : -lim;
#ifdef LAW_FIXED_DIST
                    s->cfx[i][j] = (int32_t)(s->C[i][j] * s->cfx_scale); /* lim < the old max: in range */
#endif
                }
        s->cabs = lim;
    }
    s->sc = sc;
    /* widths likewise: stored widths beyond [b_min, b_max] / sb are set to the bound / sb, and their q to
     * the bound's q sb^2 (q belongs to the stored width); a scale outside [2^-20, 2^20] (or <= 0: every
     * width at b_min) is multiplied in first, with q scaled alike and one q recomputed exactly */
    if (!(sb > R(9.5367431640625e-07) && sb < R(1048576.0))) {
        law_real isb2 = R(1.0) / (sb * sb), qmin = R(-0.5) * QS / (bmin * bmin);
        law_real qmax = R(-0.5) * QS / (bmax * bmax);
        law_real lo = bmax, hi = bmin;
        for (j = 0; j < m; ++j) {
            law_real b = s->B[j] * sb;
            if (!(b >= bmin)) {
                s->B[j] = bmin;
                s->q[j] = qmin;
            } else if (b > bmax) {
                s->B[j] = bmax;
                s->q[j] = qmax;
            } else {
                s->B[j] = b;
                s->q[j] *= isb2;
            }
            lo = lmin(lo, s->B[j]);
            hi = lmax(hi, s->B[j]);
        }
        j = s->q_next < m ? s->q_next : 0;
        s->q[j] = R(-0.5) * QS / (s->B[j] * s->B[j]);
        s->q_next = j + 1;
        s->bmin_s = lo;
        s->bmax_s = hi;
        sb = R(1.0);
    } else if (sb * s->bmax_s > bmax || sb * s->bmin_s < bmin) {
        law_real isb = R(1.0) / sb, sb2 = sb * sb;
        law_real blo = bmin * isb, bhi = bmax * isb;
        law_real qlo = R(-0.5) * QS / (bmin * bmin) * sb2, qhi = R(-0.5) * QS / (bmax * bmax) * sb2;
        law_key klo = key_pos(blo), khi = key_pos(bhi), k;
        for (j = 0; j < m; ++j) {
            k = key_pos(s->B[j]);
            if (k < klo) {
                s->B[j] = blo;
                s->q[j] = qlo;
            } else if (k > khi) {
                s->B[j] = bhi;
                s->q[j] = qhi;
            }
        }
        s->bmin_s = lmax(s->bmin_s, blo);
        s->bmax_s = lmin(s->bmax_s, bhi);
    }
    s->sb = sb;
    return L_SQRT(n0 * n0 + n1 * n1);
}
#endif

/* The lumped adaptation's weight update (docs/controllers.md, "The lumped adaptation"): W_0 = (1 - sigma dt) W_0
 * + av h, W_1 likewise with aw (h = hn s->h, the normalised hidden layer), then each row projected onto
 * |W_i| <= w_max if G[LAW_G_PROJECTION] (else the leak alone bounds them); the centres and widths stay fixed.
 * Returns |W|_F. */
static law_real lumped_adapt(law_state *s, const law_real *G, int m, law_real av, law_real aw, law_real leak)
{
    law_real n0 = R(0.0), n1 = R(0.0), wmax = G[LAW_G_PROJECTION] != R(0.0) ? G[LAW_G_W_MAX] : (law_real)INFINITY;
    int j;
    for (j = 0; j < m; ++j) {
        law_real a = leak * s->W[0][j] + av * s->h[j];
        law_real b = leak * s->W[1][j] + aw * s->h[j];
        s->W[0][j] = a;
        s->W[1][j] = b;
        n0 += a * a;
        n1 += b * b;
    }
    n0 = L_SQRT(n0);
    n1 = L_SQRT(n1);
    if (n0 > wmax) {
        for (j = 0; j < m; ++j) s->W[0][j] *= wmax / n0;
        n0 = wmax;
    }
    if (n1 > wmax) {
        for (j = 0; j < m; ++j) s->W[1][j] *= wmax / n1;
        n1 = wmax;
    }
    return L_SQRT(n0 * n0 + n1 * n1);
}

int law_init(law_state *s, int kind, const law_real G[LAW_NG], law_real width0)
{
    int i, j, m, paper;
    static const int bases[4] = {2, 3, 5, 7};
    if (kind != LAW_KIND_BHSMC && kind != LAW_KIND_ABHSMC && kind != LAW_KIND_SOSMC) return LAW_E_KIND;
    m = kind == LAW_KIND_BHSMC ? 0 : (int)G[LAW_G_N_NEURONS];
    if (kind != LAW_KIND_BHSMC && (m < 1 || m > LAW_M_CAP)) return LAW_E_NEURONS;
    paper = (int)G[LAW_G_INPUTS] == LAW_INPUTS_PAPER;
    if (kind != LAW_KIND_BHSMC && !paper && (int)G[LAW_G_INPUTS] != LAW_INPUTS_HEADING_VELOCITY) return LAW_E_INPUTS;
    if (kind == LAW_KIND_ABHSMC && G[LAW_G_ADAPT] != R(LAW_ADAPT_PAPER) && G[LAW_G_ADAPT] != R(LAW_ADAPT_LUMPED))
        return LAW_E_ADAPT;
    if (kind != LAW_KIND_BHSMC && G[LAW_G_RBF_LAYER] != R(LAW_RBF_LAYER_NORMALISED)
        && G[LAW_G_RBF_LAYER] != R(LAW_RBF_LAYER_PRINTED))
        return LAW_E_LAYER;
    for (j = 0; j < LAW_M_CAP; ++j) {
        s->W[0][j] = s->W[1][j] = R(0.0);
        s->B[j] = width0;
        s->h[j] = R(0.0);
        for (i = 0; i < LAW_D_MAX; ++i) s->C[i][j] = R(0.0);
    }
    for (i = 0; i < LAW_N_ST; ++i) s->st[i] = R(0.0);
    s->q_next = 0;
    s->up_m = s->up_nd = s->up_lumped = 0;
    for (j = 0; j < m; ++j) {
        if (paper) {
            /* numpy linspace(-1.5, 1.5, m): start + j step, the last point exactly the stop */
            law_real c = m == 1 ? R(-1.5) : (j == m - 1 ? R(1.5) : R(-1.5) + (law_real)j * (R(3.0) / (law_real)(m - 1)));
            for (i = 0; i < 6; ++i) s->C[i][j] = c;
        } else {
            for (i = 0; i < 4; ++i) {
                law_real f = R(1.0), r = R(0.0);
                int n = j + 1;
                while (n > 0) {
                    f /= (law_real)bases[i];
                    r += f * (law_real)(n % bases[i]);
                    n /= bases[i];
                }
                s->C[i][j] = R(2.0) * r - R(1.0);
            }
        }
    }
    law_sync(s, LAW_M_CAP);
    return LAW_OK;
}

law_real law_update(law_state *s, const law_real G[LAW_NG])
{
    int m = s->up_m;
    if (m < 1 || m > LAW_M_CAP) return R(0.0);
    s->up_m = 0;
    if (s->up_lumped) { /* the lumped adaptation: weights, then the predictor and b2 (with its projection) */
        law_real wn = lumped_adapt(s, G, m, s->up[0], s->up[1], s->up[2]);
        s->st[LAW_ST_V_HAT] += s->up[3];
        s->st[LAW_ST_W_HAT] += s->up[4];
        if (G[LAW_G_GAMMA_B2] > R(0.0)) {
            law_real rmin = G[LAW_G_B2_MIN];
            s->st[LAW_ST_B2_HAT] = lmin(lmax(s->st[LAW_ST_B2_HAT] + s->up[5], rmin), R(1.0) / rmin);
        }
        return wn;
    }
    return rbf_adapt(s, G, s->up_nd, m, s->up[0], s->up[1], s->up[2], s->up[3]);
}

int law_step(int kind, int variant, const law_real G[LAW_NG], law_real b1n, law_real b2n,
             const law_real xm[5], const law_real ref[9], law_real dt, law_state *s, law_real out[LAW_N_OUT])
{
    int rc = law_output(kind, variant, G, b1n, b2n, xm, ref, dt, s, out);
    if (rc == LAW_OK) out[LAW_OUT_WNORM] = law_update(s, G);
    return rc;
}

int law_output(int kind, int variant, const law_real G[LAW_NG], law_real b1n, law_real b2n,
               const law_real xm[5], const law_real ref[9], law_real dt, law_state *s, law_real out[LAW_N_OUT])
{
    law_real x = xm[0], y = xm[1], th = xm[2], v = xm[3], om = xm[4];
    law_real xr = ref[0], yr = ref[1], thr = ref[2], dxr = ref[3], dyr = ref[4], dthr = ref[5];
    law_real ddxr = ref[6], ddyr = ref[7], ddthr = ref[8];
    law_real a1 = G[LAW_G_A1], a2 = G[LAW_G_A2], c1 = G[LAW_G_C1], c2 = G[LAW_G_C2];
    law_real k2 = G[LAW_G_K2], eta2 = G[LAW_G_ETA2], lam1 = G[LAW_G_LAM1], beta1 = G[LAW_G_BETA1];
    law_real cth, sth, dx, dy, f1, f2, hn = R(1.0);
    law_real phi, dphi, cp, sp, ex, ey, edx, edy, e1a, e1l, e2a, e2l, fa, fl, ga, gl, s1, s2, S2, num, den;
    law_real wgate = R(1.0), u1, u2, thc, dthc, ddthc, z1, alpha1, z2, dalpha1, tl, wn = R(0.0);
    law_real z[LAW_D_MAX];
    law_real dvh = R(0.0), dwh = R(0.0), b2nom = b2n; /* lumped: the network's dv, dw; the nominal b2 */
    int m = 0, nd = 0, clipped1 = 0, clipped2 = 0;
    int corrected = variant == LAW_VARIANT_CORRECTED;
    int lumped = kind == LAW_KIND_ABHSMC && G[LAW_G_ADAPT] == R(LAW_ADAPT_LUMPED);

    if (kind != LAW_KIND_BHSMC && kind != LAW_KIND_ABHSMC && kind != LAW_KIND_SOSMC) return LAW_E_KIND;
    if (variant != LAW_VARIANT_CORRECTED && variant != LAW_VARIANT_LITERAL) return LAW_E_VARIANT;
    if (kind != LAW_KIND_BHSMC) {
        int in = (int)G[LAW_G_INPUTS];
        m = (int)G[LAW_G_N_NEURONS];
        if (m < 1 || m > LAW_M_CAP) return LAW_E_NEURONS;
        if (in != LAW_INPUTS_PAPER && in != LAW_INPUTS_HEADING_VELOCITY) return LAW_E_INPUTS;
        if (G[LAW_G_RBF_LAYER] != R(LAW_RBF_LAYER_NORMALISED) && G[LAW_G_RBF_LAYER] != R(LAW_RBF_LAYER_PRINTED))
            return LAW_E_LAYER;
    }
    if (kind == LAW_KIND_ABHSMC && !lumped && G[LAW_G_ADAPT] != R(LAW_ADAPT_PAPER)) return LAW_E_ADAPT;
    if (s->up_m) law_update(s, G); /* an update law_update was not called for */
    cth = L_COS(th);
    sth = L_SIN(th);
    dx = v * cth;
    dy = v * sth;

    /* model terms f1, f2: known (BHSMC, eq. 2) or RBF estimates (eq. 32) */
    if (kind == LAW_KIND_BHSMC) {
        f1 = -om * v * sth;
        f2 = om * v * cth;
    } else {
        nd = rbf_inputs((int)G[LAW_G_INPUTS], xm, G, cth, sth, z);
        hn = rbf_layer(s, z, nd, m, G[LAW_G_RBF_LAYER] == R(LAW_RBF_LAYER_PRINTED), &f1, &f2);
        if (lumped) { /* the network's outputs are the lumped unknowns, added along the heading */
            if (s->st[LAW_ST_STARTED] == R(0.0)) { /* the predictor starts at the first measurement */
                s->st[LAW_ST_V_HAT] = v;
                s->st[LAW_ST_W_HAT] = om;
                s->st[LAW_ST_B2_HAT] = R(1.0);
                s->st[LAW_ST_STARTED] = R(1.0);
            }
            b2n = b2nom * s->st[LAW_ST_B2_HAT]; /* from here on b2n is the b2 the position loop uses */
            dvh = f1;
            dwh = f2;
            f1 = -om * v * sth + cth * dvh;
            f2 = om * v * cth + sth * dvh;
        }
    }

    /* position loop: hierarchical sliding surfaces (eqs. 18-25); corrected: frame of the reference heading */
    if (corrected) {
        phi = thr;
        dphi = dthr;
        cp = L_COS(phi);
        sp = L_SIN(phi);
    } else {
        phi = R(0.0);
        dphi = R(0.0);
        cp = R(1.0);
        sp = R(0.0);
    }
    (void)phi;
    ex = x - xr;
    ey = y - yr;
    edx = dx - dxr;
    edy = dy - dyr;
    e1a = cp * ex + sp * ey;
    e1l = -sp * ex + cp * ey;
    e2a = cp * edx + sp * edy;
    e2l = -sp * edx + cp * edy;
    fa = cp * (f1 - ddxr) + sp * (f2 - ddyr);
    fl = -sp * (f1 - ddxr) + cp * (f2 - ddyr);
    ga = b2n * (cth * cp + sth * sp);
    gl = b2n * (sth * cp - cth * sp);
    s1 = c1 * e1a + e2a;
    s2 = c2 * e1l + e2l;
    S2 = lam1 * s1 + beta1 * s2;
    num = (lam1 * (c1 * (e2a + dphi * e1l) + fa + dphi * e2l)
           + beta1 * (c2 * (e2l - dphi * e1a) + fl - dphi * e2a));
    den = lam1 * ga + beta1 * gl;
    /* heading-first gate (corrected variant), docs/controllers.md flaw 1 */
    if (corrected) {
        law_real dnorm, floor_, don;
        /* |(lam1, beta1)| and cos(steer_max) change only with the gains: kept with the gains they came from */
        if (!s->gate_ok || s->gate_key[0] != lam1 || s->gate_key[1] != beta1 || s->gate_key[2] != G[LAW_G_STEER_MAX]) {
            s->gate_key[0] = lam1;
            s->gate_key[1] = beta1;
            s->gate_key[2] = G[LAW_G_STEER_MAX];
            s->gate_val[0] = L_SQRT(lam1 * lam1 + beta1 * beta1);
            s->gate_val[1] = L_COS(G[LAW_G_STEER_MAX]);
            s->gate_ok = 1;
        }
        dnorm = b2n * s->gate_val[0];
        floor_ = G[LAW_G_DEN_FLOOR] * dnorm;
        don = lmax(s->gate_val[1], R(2.0) * G[LAW_G_DEN_FLOOR]) * dnorm;
        wgate = lmin(lmax((den - floor_) / (don - floor_), R(0.0)), R(1.0));
        if (den < floor_) den = floor_;
    }
    if (kind == LAW_KIND_SOSMC) {
        law_real ust = -G[LAW_G_ST_K1_POS] * L_SQRT(L_FABS(S2)) * sgn(S2) + s->st[0];
        u2 = (-num + ust) / den;
    } else {
        u2 = -(num + k2 * S2 + eta2 * sat1(S2 / G[LAW_G_BOUNDARY])) / den; /* eq. 25 */
    }

    /* heading reference: cross-track steering (corrected) or theta_r (literal) */
    if (corrected) {
        law_real vr = cp * dxr + sp * dyr;
        law_real sg = sgn(vr);
        law_real kl = G[LAW_G_K_LAT];
        law_real scl = R(2.0) * G[LAW_G_STEER_MAX] / L_PI;
        law_real el = e1l;
        law_real del = e2l - dphi * e1a;
        law_real flk = -sp * (-om * v * sth - ddxr) + cp * (om * v * cth - ddyr);
        law_real ddel = (flk - dphi * e2a) - ddthr * e1a - dphi * (e2a + dphi * e1l);
        law_real q = kl * el;
        law_real dd = R(1.0) + q * q;
        thc = thr - sg * scl * L_ATAN(q);
        dthc = dthr - sg * scl * kl * del / dd;
        ddthc = ddthr - sg * scl * (kl * ddel / dd - R(2.0) * kl * kl * kl * el * del * del / (dd * dd));
        z1 = wrap_angle(th - thc);
        if (L_FABS(z1) > R(LAW_GATE_Z_ON)) {
            law_real cz = L_COS(z1);
            wgate = lmin(wgate, lmin(lmax((cz - R(LAW_GATE_COS_OFF)) / (R(LAW_GATE_COS_ON) - R(LAW_GATE_COS_OFF)),
                                          R(0.0)), R(1.0)));
        }
        if (wgate < R(1.0)) u2 = wgate * u2 - (R(1.0) - wgate) * R(LAW_BRAKE_RATE_PER_S) * v / b2n;
    } else {
        thc = thr;
        dthc = dthr;
        ddthc = ddthr;
        z1 = th - thc;
    }

    /* heading loop: backstepping (eq. 11) */
    alpha1 = -a1 * z1 + dthc;
    z2 = om - alpha1;
    dalpha1 = -a1 * (om - dthc) + ddthc;
    if (kind == LAW_KIND_SOSMC) {
        law_real usth = -G[LAW_G_ST_K1_HEAD] * L_SQRT(L_FABS(z2)) * sgn(z2) + s->st[1];
        u1 = (-z1 + dalpha1 + usth) / b1n;
    } else if (lumped) {
        u1 = (-z1 - a2 * z2 + dalpha1 - dwh) / b1n;
    } else {
        u1 = (-z1 - a2 * z2 + dalpha1) / b1n;
    }

    /* heading-priority allocation within a known actuator limit (off unless G_TLIM is finite) */
    tl = G[LAW_G_TLIM];
    if (tl < (law_real)INFINITY) {
        law_real lim = R(2.0) * tl, rem;
        if (L_FABS(u1) > lim) {
            u1 = lim * sgn(u1);
            clipped1 = 1;
        }
        rem = lim - L_FABS(u1);
        if (L_FABS(u2) > rem) {
            u2 = rem * sgn(u2);
            clipped2 = 1;
        }
    }
    if (kind == LAW_KIND_SOSMC) {
        if (!clipped2) s->st[0] += -G[LAW_G_ST_K2_POS] * sgn(S2) * dt * wgate;
        if (!clipped1) s->st[1] += -G[LAW_G_ST_K2_HEAD] * sgn(z2) * dt;
    }

    /* adaptation (eq. 43) with projection, scaled by the heading-first gate; or the lumped composite adaptation
     * (the predictor's errors and the sliding variables, whose terms drop in a period the allocation clipped) */
    out[LAW_OUT_DV] = (law_real)NAN; /* (no estimates of the lumped unknowns unless lumped) */
    out[LAW_OUT_DW] = (law_real)NAN;
    if (lumped) {
        law_real ev = v - s->st[LAW_ST_V_HAT], ew = om - s->st[LAW_ST_W_HAT], ks = G[LAW_G_SLIDE_W];
        law_real gv = lam1 * (cth * cp + sth * sp) + beta1 * (sth * cp - cth * sp); /* dS2/d(dv) */
        law_real sv = clipped2 ? R(0.0) : ks * gv * S2 * wgate;
        law_real sw = clipped1 ? R(0.0) : ks * z2;
        law_real av = G[LAW_G_GAMMA_DV] * (ev + sv) * dt;
        law_real aw = G[LAW_G_GAMMA_DW] * (ew + sw) * dt;
        law_real rho = s->st[LAW_ST_B2_HAT];
        /* left to law_update: the weights' steps and leak, the predictor's and b2's increments, computed here
         * with this period's inputs and the estimates the law used */
        s->up[0] = av * hn;
        s->up[1] = aw * hn;
        s->up[2] = R(1.0) - G[LAW_G_SIGMA] * dt;
        s->up[3] = dt * (rho * b2nom * u2 + dvh + G[LAW_G_PRED_RATE] * ev);
        s->up[4] = dt * (b1n * u1 + dwh + G[LAW_G_PRED_RATE] * ew);
        s->up[5] = G[LAW_G_GAMMA_B2] > R(0.0) ? G[LAW_G_GAMMA_B2] * b2nom * u2 * (ev + sv) * dt : R(0.0);
        s->up_nd = nd;
        s->up_m = m;
        s->up_lumped = 1;
        out[LAW_OUT_F1] = f1;
        out[LAW_OUT_F2] = f2;
        out[LAW_OUT_DV] = dvh + (b2n - b2nom) * u2; /* the unknown of the nominal model v' = b2n u2 + dv */
        out[LAW_OUT_DW] = dwh;
    } else if (kind != LAW_KIND_BHSMC) {
        law_real dta = dt * wgate;
        law_real w1 = G[LAW_G_GAMMA1] * (lam1 * cp - beta1 * sp) * S2 * dta;
        law_real w2 = G[LAW_G_GAMMA2] * (lam1 * sp + beta1 * cp) * S2 * dta;
        law_real gc = R(1.0) + G[LAW_G_GAMMA_C] * S2 * dta;
        law_real gb = R(1.0) + G[LAW_G_GAMMA_B] * S2 * dta;
        s->up[0] = w1 * hn;
        s->up[1] = w2 * hn;
        s->up[2] = gc;
        s->up[3] = gb;
        s->up_nd = nd;
        s->up_m = m;
        s->up_lumped = 0;
        out[LAW_OUT_F1] = f1;
        out[LAW_OUT_F2] = f2;
    } else {
        out[LAW_OUT_F1] = (law_real)NAN;
        out[LAW_OUT_F2] = (law_real)NAN;
    }
    out[LAW_OUT_B2] = b2n;
    out[LAW_OUT_T1] = R(0.5) * (u1 + u2);
    out[LAW_OUT_T2] = R(0.5) * (u2 - u1);
    out[LAW_OUT_WNORM] = wn;
    out[LAW_OUT_S2] = S2;
    out[LAW_OUT_S1] = s1; /* eq. 18 */
    out[LAW_OUT_S2LAT] = s2; /* eq. 19 */
    out[LAW_OUT_Z1] = z1;
    out[LAW_OUT_DEN] = den;
    return LAW_OK;
}
