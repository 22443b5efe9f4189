/* The three tracking laws in C99: a port of controller/_kernels.py control_step (see law.h).
 *
 * Equations: docs/controllers.md §3 (paper eqs. 11, 18-25, 31-32, 43). The fast path (default) computes
 * the same arithmetic as the straightforward port (-DLAW_STRAIGHT) restructured for a chip without a
 * floating-point unit (docs/firmware.md, "The control law in C"):
 *   - the hidden layer uses q_j = -1/(2 b_j^2) kept with the widths (no division per neuron);
 *   - the normalisation 1/sum is folded into f1, f2 and the weight update (no pass over the neurons);
 *   - exp is law_exp_nonpos (Cody-Waite reduction to |r| <= 1/2, a polynomial, 2^n in the exponent bits);
 *   - the projection clips compare float bit patterns as integers (float32 builds).
 */
#include "law.h"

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
/* exp(x) = 2^n 2^f, n = round(x log2 e), |f| <= 1/2, 2^f by a polynomial of degree 5 with p(0) = 1, fitted
 * for least maximum relative error on [-1/2, 1/2] (Lawson-weighted least squares on Chebyshev nodes): with
 * its float32 coefficients it is within 1.1e-7 of 2^f; the whole function, in float32 arithmetic, is within
 * 1.5e-7 (1 + |x|) relative of exp(x) (tested; the |x| part is the rounding of x log2 e, the order of exp's
 * own condition |x| eps for a float32 argument). ~10 float operations instead of libm's expf. */
#define LAW_EXP_DEGREE 5
law_real law_exp_nonpos(law_real x)
{
    union { float f; long i; } u;
    float t, nf, f, p;
    if (x < -87.0f) x = -87.0f;
    t = x * 1.44269504088896341f;
    u.f = t + 12582912.0f; /* 1.5 * 2^23: round(t) in the low mantissa bits */
    nf = u.f - 12582912.0f;
    f = t - nf;
    p = 1.326472731e-03f;
    p = p * f + 9.671512991e-03f;
    p = p * f + 5.550733581e-02f;
    p = p * f + 2.402224243e-01f;
    p = p * f + 6.931470037e-01f;
    p = p * f + 1.0f;
    u.f = p;
    u.i += (long)nf << 23;
    return u.f;
}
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
#else
#define EXPN(x) law_exp_nonpos(x)
#endif

/* ---- clips of the projection ------------------------------------------------------------------ */
#if defined(LAW_FLOAT32) && !defined(LAW_STRAIGHT)
/* clip(x, -c, c) for c > 0: |x| > c compared on the bit patterns (IEEE 754 order of magnitudes) */
typedef union { float f; unsigned long u; long i; } fbits;
static float clip_sym(float x, float c)
{
    fbits a, b;
    a.f = x;
    b.f = c;
    if ((a.u & 0x7fffffffUL) > b.u) return (a.u & 0x80000000UL) ? -c : c;
    return x;
}
/* clip(x, lo, hi) for 0 < lo <= hi: a negative x has a negative signed pattern */
static float clip_pos(float x, float lo, float hi)
{
    fbits a, l, h;
    a.f = x;
    l.f = lo;
    h.f = hi;
    if (a.i < l.i) return lo;
    if (a.i > h.i) return hi;
    return x;
}
#else
static law_real clip_sym(law_real x, law_real c) { return clip(x, -c, c); }
static inline law_real clip_pos(law_real x, law_real lo, law_real hi) { return clip(x, lo, hi); }
#endif

/* ---- the RBF network ---------------------------------------------------------------------------- */
static int rbf_inputs(int kind_in, const law_real xm[5], const law_real *G, law_real z[LAW_D_MAX])
{
    law_real th = xm[2], v = xm[3], om = xm[4];
    if (kind_in == LAW_INPUTS_PAPER) {
        z[0] = xm[0];
        z[1] = xm[1];
        z[2] = th;
        z[3] = v * L_COS(th);
        z[4] = v * L_SIN(th);
        z[5] = om;
        return 6;
    }
    z[0] = L_COS(th);
    z[1] = L_SIN(th);
    z[2] = v / G[LAW_G_V_SCALE];
    z[3] = om / G[LAW_G_W_SCALE];
    return 4;
}

void law_sync(law_state *s, int m)
{
    int j;
    for (j = 0; j < m && j < LAW_M_CAP; ++j) s->q[j] = R(-0.5) / (s->B[j] * s->B[j]);
}

/* Hidden layer (eq. 31, log-sum-exp) and the estimates f = W h (eq. 32). Leaves in s->h the values the
 * adaptation multiplies by (normalised in the straightforward port, unnormalised in the fast path) and
 * returns the factor that normalises them (1 in the straightforward port). */
static law_real rbf_layer(law_state *s, const law_real z[LAW_D_MAX], int nd, int m, law_real *f1, law_real *f2)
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
#ifdef LAW_STRAIGHT
        h[j] = -d2 / (R(2.0) * s->B[j] * s->B[j]);
#else
        h[j] = d2 * s->q[j];
#endif
    }
    mx = h[0];
    for (j = 1; j < m; ++j)
        if (h[j] > mx) mx = h[j];
    for (j = 0; j < m; ++j) {
        law_real e = EXPN(h[j] - mx);
        h[j] = e;
        tot += e;
    }
    inv = R(1.0) / tot;
#ifdef LAW_STRAIGHT
    for (j = 0; j < m; ++j) h[j] *= inv;
    for (j = 0; j < m; ++j) {
        a1 += s->W[0][j] * h[j];
        a2 += s->W[1][j] * h[j];
    }
    *f1 = a1;
    *f2 = a2;
    return R(1.0);
#else
    for (j = 0; j < m; ++j) {
        a1 += s->W[0][j] * h[j];
        a2 += s->W[1][j] * h[j];
    }
    *f1 = a1 * inv;
    *f2 = a2 * inv;
    return inv;
#endif
}

/* Adaptation (eq. 43) with projection onto |W_i| <= w_max, |c| <= c_max, b in [b_min, b_max]; returns |W|_F. */
static law_real rbf_adapt(law_state *s, const law_real *G, int nd, int m, law_real w1, law_real w2,
                          law_real gc, law_real gb)
{
    law_real n0 = R(0.0), n1 = R(0.0), wmax = G[LAW_G_W_MAX];
    law_real cmax = G[LAW_G_C_MAX], bmin = G[LAW_G_B_MIN], bmax = G[LAW_G_B_MAX];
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
#ifdef LAW_STRAIGHT
        for (j = 0; j < m; ++j) s->W[0][j] *= wmax / n0;
#else
        law_real k = wmax / n0;
        for (j = 0; j < m; ++j) s->W[0][j] *= k;
#endif
        n0 = wmax;
    }
    if (n1 > wmax) {
#ifdef LAW_STRAIGHT
        for (j = 0; j < m; ++j) s->W[1][j] *= wmax / n1;
#else
        law_real k = wmax / n1;
        for (j = 0; j < m; ++j) s->W[1][j] *= k;
#endif
        n1 = wmax;
    }
    for (i = 0; i < nd; ++i)
        for (j = 0; j < m; ++j) s->C[i][j] = clip_sym(s->C[i][j] * gc, cmax);
#ifdef LAW_STRAIGHT
    for (j = 0; j < m; ++j) s->B[j] = clip(s->B[j] * gb, bmin, bmax);
#else
    {
        /* q = -1/(2 b^2) follows b: scaled by 1/gb^2 where b is scaled by gb, exact at a bound */
        law_real igb2 = R(1.0) / (gb * gb), qmin = R(-0.5) / (bmin * bmin), qmax = R(-0.5) / (bmax * bmax);
        for (j = 0; j < m; ++j) {
            law_real b = s->B[j] * gb;
            law_real bc = clip_pos(b, bmin, bmax);
            s->B[j] = bc;
            s->q[j] = bc == b ? s->q[j] * igb2 : (bc == bmin ? qmin : qmax);
        }
        /* and one neuron per step is recomputed exactly, so rounding cannot accumulate beyond m steps */
        j = s->q_next < m ? s->q_next : 0;
        s->q[j] = R(-0.5) / (s->B[j] * s->B[j]);
        s->q_next = j + 1;
    }
#endif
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
    for (j = 0; j < LAW_M_CAP; ++j) {
        s->W[0][j] = s->W[1][j] = R(0.0);
        s->B[j] = width0;
        s->h[j] = R(0.0);
        for (i = 0; i < LAW_D_MAX; ++i) s->C[i][j] = R(0.0);
    }
    s->st[0] = s->st[1] = R(0.0);
    s->q_next = 0;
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

int law_step(int kind, int variant, const law_real G[LAW_NG], law_real b1n, law_real b2n,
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
    int m = 0, nd = 0, clipped1 = 0, clipped2 = 0;
    int corrected = variant == LAW_VARIANT_CORRECTED;

    if (kind != LAW_KIND_BHSMC && kind != LAW_KIND_ABHSMC && kind != LAW_KIND_SOSMC) return LAW_E_KIND;
    if (variant != LAW_VARIANT_CORRECTED && variant != LAW_VARIANT_LITERAL) return LAW_E_VARIANT;
    if (kind != LAW_KIND_BHSMC) {
        int in = (int)G[LAW_G_INPUTS];
        m = (int)G[LAW_G_N_NEURONS];
        if (m < 1 || m > LAW_M_CAP) return LAW_E_NEURONS;
        if (in != LAW_INPUTS_PAPER && in != LAW_INPUTS_HEADING_VELOCITY) return LAW_E_INPUTS;
    }
    cth = L_COS(th);
    sth = L_SIN(th);
    dx = v * cth;
    dy = v * sth;

    /* model terms f1, f2: known (BHSMC, eq. 2) or RBF estimates (eq. 32) */
    if (kind == LAW_KIND_BHSMC) {
        f1 = -om * v * sth;
        f2 = om * v * cth;
    } else {
        nd = rbf_inputs((int)G[LAW_G_INPUTS], xm, G, z);
        hn = rbf_layer(s, z, nd, m, &f1, &f2);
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
        law_real dnorm = b2n * L_SQRT(lam1 * lam1 + beta1 * beta1);
        law_real floor_ = G[LAW_G_DEN_FLOOR] * dnorm;
        law_real don = lmax(L_COS(G[LAW_G_STEER_MAX]), R(2.0) * G[LAW_G_DEN_FLOOR]) * dnorm;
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

    /* adaptation (eq. 43) with projection, scaled by the heading-first gate */
    if (kind != LAW_KIND_BHSMC) {
        law_real dta = dt * wgate;
        law_real w1 = G[LAW_G_GAMMA1] * (lam1 * cp - beta1 * sp) * S2 * dta;
        law_real w2 = G[LAW_G_GAMMA2] * (lam1 * sp + beta1 * cp) * S2 * dta;
        law_real gc = R(1.0) + G[LAW_G_GAMMA_C] * S2 * dta;
        law_real gb = R(1.0) + G[LAW_G_GAMMA_B] * S2 * dta;
        wn = rbf_adapt(s, G, nd, m, w1 * hn, w2 * hn, gc, gb);
        out[LAW_OUT_F1] = f1;
        out[LAW_OUT_F2] = f2;
    } else {
        out[LAW_OUT_F1] = (law_real)NAN;
        out[LAW_OUT_F2] = (law_real)NAN;
    }
    out[LAW_OUT_T1] = R(0.5) * (u1 + u2);
    out[LAW_OUT_T2] = R(0.5) * (u2 - u1);
    out[LAW_OUT_WNORM] = wn;
    out[LAW_OUT_S2] = S2;
    out[LAW_OUT_Z1] = z1;
    out[LAW_OUT_DEN] = den;
    return LAW_OK;
}
