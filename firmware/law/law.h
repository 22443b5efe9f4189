/* The three tracking laws (BHSMC, ABHSMC, RBFN-SOSMC), both variants, in C99: one control period.
 *
 * A port of controller/_kernels.py control_step (docs/controllers.md gives the equations, with the
 * paper's equation numbers). No allocation, no libc beyond math.h. The float type is chosen at build
 * time: -DLAW_FLOAT32 gives float (implied where double has 32 bits, as with avr-gcc), otherwise double.
 *
 * Build options (each measured in docs/firmware.md):
 *   -DLAW_M_CAP=n       neurons the state struct has room for (default LAW_M_MAX = 64; the Mega uses 30)
 *   -DLAW_STRAIGHT      the straightforward port (libm exp, one division per neuron, a normalisation
 *                       pass, float compares): the peer the benchmark measures the fast path against
 *   -DLAW_EXACT_EXP     the fast path with libm exp instead of law_exp_nonpos
 *   -DLAW_FLOAT_DIST    float32 fast path: the hidden layer's distances in float instead of fixed point
 *
 * The gain vector (LAW_NG values, indices LAW_G_*) and the output vector (LAW_N_OUT, LAW_OUT_*) have the
 * layout of the Python kernel; law_layout.h and law_gains.h are generated from the Python specification
 * (scripts/gen_firmware_headers.py).
 */
#ifndef LAW_H
#define LAW_H

#include "law_layout.h"

#include <stdint.h>

/* a compiler whose double has 32 bits (avr-gcc) builds the float32 law */
#if !defined(LAW_FLOAT32) && defined(__SIZEOF_DOUBLE__) && __SIZEOF_DOUBLE__ == 4
#define LAW_FLOAT32
#endif

#ifdef LAW_FLOAT32
typedef float law_real;
#else
typedef double law_real;
#endif

/* the float32 fast path computes the hidden layer's distances in fixed point unless told otherwise */
#if defined(LAW_FLOAT32) && !defined(LAW_STRAIGHT) && !defined(LAW_EXACT_EXP) && !defined(LAW_FLOAT_DIST)
#define LAW_FIXED_DIST 1
#endif

#ifndef LAW_M_CAP
#define LAW_M_CAP LAW_M_MAX
#endif

/* return codes of law_step / law_init */
#define LAW_OK 0
#define LAW_E_KIND (-1)     /* kind not one of LAW_KIND_* */
#define LAW_E_VARIANT (-2)  /* variant not one of LAW_VARIANT_* */
#define LAW_E_NEURONS (-3)  /* G[LAW_G_N_NEURONS] not in [1, LAW_M_CAP] for an RBF law */
#define LAW_E_INPUTS (-4)   /* G[LAW_G_INPUTS] not one of LAW_INPUTS_* */
#define LAW_E_ADAPT (-5)    /* ABHSMC: G[LAW_G_ADAPT] not one of LAW_ADAPT_* */
#define LAW_E_LAYER (-6)    /* RBF law: G[LAW_G_RBF_LAYER] not one of LAW_RBF_LAYER_* */

/* The controller's state, owned by the caller (static or on its stack). C[i][j] = input i of the centre
 * of neuron j (input-major, as the Python kernel). The fast path holds the centres and widths as sc C and
 * sb B: call law_flush before reading C or B, and law_sync after writing W, C, B or st directly. */
typedef struct law_state {
    law_real W[2][LAW_M_CAP];         /* RBF output weights (eq. 32), adapted (eq. 43) */
    law_real C[LAW_D_MAX][LAW_M_CAP]; /* RBF centres, adapted (eq. 43) */
    law_real B[LAW_M_CAP];            /* RBF widths, adapted (eq. 43) */
    law_real st[LAW_N_ST];            /* controller state, slots LAW_ST_*: super-twisting integrators (RBFN-SOSMC),
                                       * predicted v, omega, adapted b2 / b2n, predictor started (lumped) */
    law_real q[LAW_M_CAP];            /* derived: -1 / (2 B_j^2), kept in step with B */
    law_real h[LAW_M_CAP];            /* scratch: the hidden layer's (unnormalised) outputs */
    law_real sc, sb;                  /* fast path: the centres are sc C, the widths sb B (1 after law_sync) */
    law_real cabs, bmin_s, bmax_s;    /* derived: max |C|, min B, max B of the stored values */
    int q_next;                       /* derived: the neuron whose q is recomputed exactly next */
    law_real up[6];                   /* the update law_output leaves to law_update: w1, w2, gc, gb of eq. 43;
                                       * lumped: av h, aw h, 1 - sigma dt, the increments of v_hat, w_hat, b2_hat */
    int up_nd, up_m, up_lumped;       /* its inputs and neurons; up_m = 0: nothing to update; which update */
    law_real gate_key[3], gate_val[2]; /* derived: lam1, beta1, steer_max and their |(lam1, beta1)|, cos */
    int gate_ok;                      /* gate_val belongs to gate_key (0 in a zeroed state: recomputed) */
#ifdef LAW_FIXED_DIST
    int32_t cfx[LAW_D_MAX][LAW_M_CAP]; /* derived: C in fixed point, units 2^(cfx_e - 29) */
    law_real cfx_scale;               /* 2^(29 - cfx_e) */
    int cfx_e, cfx_ok;                /* |C|, |z / sc| < 2^cfx_e; cfx_ok = 0: cfx is recomputed */
    law_real zmax;                    /* max |z / sc| of the last step */
#endif
} law_state;

/* One control period of BHSMC / ABHSMC / RBFN-SOSMC; updates the state in place.
 *   kind     LAW_KIND_BHSMC, LAW_KIND_ABHSMC or LAW_KIND_SOSMC
 *   variant  LAW_VARIANT_LITERAL (the paper as written) or LAW_VARIANT_CORRECTED
 *   G        gain vector [LAW_NG]
 *   b1n, b2n nominal input gains b1 = L/(r J) [1/(kg m^2)], b2 = 1/(r m) [1/(kg m)]
 *   xm       measured state [x_m, y_m, theta_rad, v_m_s, omega_rad_s]
 *   ref      [x_r, y_r, theta_r, x_r', y_r', theta_r', x_r'', y_r'', theta_r'']
 *   dt       control period [s]
 *   out      written [LAW_N_OUT]: T1, T2 [N m], f1_hat, f2_hat (NaN for BHSMC), |W|_F, S2, z1, denominator,
 *            dv_hat, dw_hat (NaN unless ABHSMC with G[LAW_G_ADAPT] = LAW_ADAPT_LUMPED), the b2 the position loop used,
 *            S1 (eq. 18), s2 (eq. 19)
 * RBF laws: G[LAW_G_RBF_LAYER] = LAW_RBF_LAYER_PRINTED is eq. 31 as printed (exp(-d^2 / b^2), not normalised),
 * LAW_RBF_LAYER_NORMALISED the normalised layer; G[LAW_G_PROJECTION] = 0 leaves the adapted W, c, b unbounded
 * (eq. 43 as printed), otherwise they are projected onto w_max, c_max, [b_min, b_max].
 * ABHSMC with G[LAW_G_ADAPT] = LAW_ADAPT_LUMPED runs the lumped composite adaptation (docs/controllers.md,
 * "The lumped adaptation"; the Python kernel's lumped_step): fixed centres and widths, the weights driven by
 * the errors of a state predictor and by S2, z2, optionally an adapted b2; its state is st[LAW_ST_V_HAT ..].
 * Returns LAW_OK, or a LAW_E_* code (then nothing is written). */
int law_step(int kind, int variant, const law_real G[LAW_NG], law_real b1n, law_real b2n,
             const law_real xm[5], const law_real ref[9], law_real dt, law_state *s, law_real out[LAW_N_OUT]);

/* The same period in two halves, for a board that writes its torques before it adapts:
 * law_output computes everything law_step writes except |W|_F (out[LAW_OUT_WNORM] = 0), and updates the
 * super-twisting integrators (and starts the lumped predictor); it leaves the network's update (eq. 43 with
 * its projection; lumped: the weights' step with its leak and projection, the predictor's and b2's) in the state;
 * law_update then applies it and returns |W|_F (0 for BHSMC or when nothing is pending). law_step is
 * law_output followed by law_update: the values are the same, only the torques come before the update.
 * The next law_output (or law_step) applies a pending update first, so none is lost. */
int law_output(int kind, int variant, const law_real G[LAW_NG], law_real b1n, law_real b2n,
               const law_real xm[5], const law_real ref[9], law_real dt, law_state *s, law_real out[LAW_N_OUT]);
law_real law_update(law_state *s, const law_real G[LAW_NG]);

/* The initial state of the law (controller.gains initial_network): weights 0, integrators 0, centres
 * linspace(-1.5, 1.5, M) in every input (paper inputs) or the first M Halton points (bases 2, 3, 5, 7)
 * in [-1, 1]^4 (heading_velocity inputs), widths width0 [-]. Returns LAW_OK or a LAW_E_* code. */
int law_init(law_state *s, int kind, const law_real G[LAW_NG], law_real width0);

/* Recompute the derived part of the state from C and B (first m neurons); sets sc = sb = 1. */
void law_sync(law_state *s, int m);

/* Multiply the scales sc, sb into C (inputs < nd) and B, so that C and B are the network's centres and
 * widths, then law_sync. The law itself never needs it. */
void law_flush(law_state *s, int m, int nd);

/* exp(x) for x <= 0. float32: 2^(x log2 e) in integer arithmetic (a 257-entry table of 2^(i/256) and
 * linear interpolation; 0 below -87.3), relative error <= 1e-6 (1 + |x|); float64: the Python kernel's
 * exp_nonpos1 (degree-13 polynomial, clamped at -700), < 3e-14. Both tested. */
law_real law_exp_nonpos(law_real x);

#endif /* LAW_H */
