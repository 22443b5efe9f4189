"""The compiled control law of the three tracking controllers (BHSMC, ABHSMC, RBFN-SOSMC).

:func:`control_step` implements all three laws in both variants for ONE robot and one control
period.  The controller objects (:mod:`controller.controllers`) call it directly and the batch
kernel of the simulator inlines it in its loop, so both paths evaluate the very same arithmetic.
Equations: ``docs/controllers.md``; comments give the paper's equation numbers.  The layout of the
arrays it reads and writes (gain vector ``G_*``, output vector ``OUT_*``, ``KIND_*``, sizes) is the public
module :mod:`controller.kernel_abi`; it is re-exported here for the law's own use.

Why compiled: a control step is ~100 scalar operations, far too little work per call for numpy
vectorisation to pay off at one robot, and the RBF arithmetic is branchy.

Speed notes (measured, ``docs/controllers.md`` §5): the law's functions never allocate and are compiled with
``_nrt=False`` (otherwise every call atomically incref'd/decref'd each array argument, ~70 ns per
step); the hidden layer accepts RBF arrays padded to whole SIMD vectors (:func:`rbf_hidden_padded`)
so the neuron loops have no scalar remainder, and fuses distance and exponent and the exp with its sum.

This module inlines only functions defined in it and reads the layout's constants from
:mod:`controller.kernel_abi`, which it declares for numba's cache stamp; modules that inline it
declare it (:mod:`common.jitcache`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from common.jitcache import stamp_covers
from controller import kernel_abi
from controller.kernel_abi import (
    ADAPT_LUMPED,
    FASTMATH,
    G_A1,
    G_A2,
    G_ADAPT,
    G_B2_MIN,
    G_B_MAX,
    G_B_MIN,
    G_BETA1,
    G_BOUNDARY,
    G_C1,
    G_C2,
    G_C_MAX,
    G_DEN_FLOOR,
    G_ETA2,
    G_GAMMA1,
    G_GAMMA2,
    G_GAMMA_B,
    G_GAMMA_B2,
    G_GAMMA_C,
    G_GAMMA_DV,
    G_GAMMA_DW,
    G_INPUTS,
    G_K2,
    G_K_LAT,
    G_LAM1,
    G_N_NEURONS,
    G_PRED_RATE,
    G_PROJECTION,
    G_RBF_LAYER,
    G_SIGMA,
    G_SLIDE_W,
    G_ST_K1_HEAD,
    G_ST_K1_POS,
    G_ST_K2_HEAD,
    G_ST_K2_POS,
    G_STEER_MAX,
    G_TLIM,
    G_V_SCALE,
    G_W_MAX,
    G_W_SCALE,
    INPUTS_PAPER,
    KIND_ABHSMC,
    KIND_BHSMC,
    KIND_SOSMC,
    OUT_B2,
    OUT_DEN,
    OUT_DV,
    OUT_DW,
    OUT_F1,
    OUT_F2,
    OUT_S1,
    OUT_S2,
    OUT_S2LAT,
    OUT_T1,
    OUT_T2,
    OUT_WNORM,
    OUT_Z1,
    RBF_LAYER_PRINTED,
    ST_B2_HAT,
    ST_STARTED,
    ST_V_HAT,
    ST_W_HAT,
    VARIANT_CORRECTED,
)

# before the first @njit(cache=True): the law reads the layout's constants, frozen in at compile time
stamp_covers(__file__, kernel_abi.__file__)

# the law's fixed constants (heading-first gate, speed brake) live with the public layout
_GATE_COS_ON = kernel_abi.GATE_COS_ON
_GATE_COS_OFF = kernel_abi.GATE_COS_OFF
_GATE_Z_ON = kernel_abi.GATE_Z_ON
BRAKE_RATE_PER_S = kernel_abi.BRAKE_RATE_PER_S


@njit(cache=True, error_model="numpy", fastmath=FASTMATH, _nrt=False)
def wrap_angle(a):
    """Wrap a scalar angle [rad] to [-pi, pi).

    The compiled scalar copy of :func:`common.angles.wrap_angle` (the project's one array wrap):
    ``a - 2 pi floor((a + pi) / 2 pi)`` is the same formula as ``(a + pi) mod 2 pi - pi``, written
    with ``floor`` because the law needs it inside compiled code (equal to rounding, tested; under the
    fast-math flags the seam may come out as +pi instead of -pi).
    """
    return a - 2.0 * math.pi * math.floor((a + math.pi) / (2.0 * math.pi))


@njit(cache=True, error_model="numpy", fastmath=FASTMATH, _nrt=False)
def sat(s):
    """Saturation with unit boundary layer: clip(s, -1, 1)."""
    if s > 1.0:
        return 1.0
    if s < -1.0:
        return -1.0
    return s


@njit(cache=True, error_model="numpy", fastmath=FASTMATH, _nrt=False)
def sgn(s):
    """Sign function: -1, 0 or 1."""
    if s > 0.0:
        return 1.0
    if s < 0.0:
        return -1.0
    return 0.0


@njit(cache=True, error_model="numpy", fastmath=FASTMATH, _nrt=False)
def rbf_inputs(kind_in, xm, G, z):
    """Fill ``z`` with the network inputs of the measured state ``xm``; return their number."""
    th, v, om = xm[2], xm[3], xm[4]
    if kind_in == INPUTS_PAPER:
        z[0] = xm[0]
        z[1] = xm[1]
        z[2] = th
        z[3] = v * math.cos(th)
        z[4] = v * math.sin(th)
        z[5] = om
        return 6
    z[0] = math.cos(th)
    z[1] = math.sin(th)
    z[2] = v / G[G_V_SCALE]
    z[3] = om / G[G_W_SCALE]
    return 4


_LN2_HI = 6.93147180369123816490e-01
_LN2_LO = 1.90821492927058770002e-10
_INV_LN2 = 1.44269504088896338700e00
_MAGIC = 6755399441055744.0  # 1.5 * 2**52: n + _MAGIC holds the integer n in its low mantissa bits


@njit(cache=True, error_model="numpy", fastmath=FASTMATH, _nrt=False)
def exp_nonpos1(x):
    """``exp(x)`` for ``x <= 0`` in a form the compiler vectorises when it is called in a loop.

    ``exp(x) = 2^n exp(r)``, ``n = round(x / ln 2)``, ``|r| <= ln2/2`` with a degree-13 Taylor
    polynomial (truncation < 2e-16) and 2^n assembled in the exponent bits; arguments below -700
    are clamped (exp(-700) = 1e-304, negligible next to the largest term 1 of the normalised layer).
    Relative error vs ``math.exp`` < 3e-14 on [-700, 0] (tested).
    """
    xx = max(x, -700.0)
    nf = math.floor(xx * _INV_LN2 + 0.5)
    r = (xx - nf * _LN2_HI) - nf * _LN2_LO
    p = 1.0 + r * (1.0 + r * (0.5 + r * (1.0 / 6 + r * (1.0 / 24 + r * (1.0 / 120 + r * (
        1.0 / 720 + r * (1.0 / 5040 + r * (1.0 / 40320 + r * (1.0 / 362880 + r * (1.0 / 3628800 + r * (
            1.0 / 39916800 + r * (1.0 / 479001600 + r * (1.0 / 6227020800)))))))))))))
    # 2^n from its bit pattern (n + 1023 in the exponent field; n >= -1010, so always a normal number)
    return p * np.int64((np.int64(nf) + 1023) << 52).view(np.float64)


@njit(cache=True, error_model="numpy", fastmath=FASTMATH, _nrt=False)
def rbf_hidden(z, nd, C, B, m, h):
    """Normalised Gaussian hidden layer (the named deviation ``rbf_layer="normalised"`` from eq. 31), log-sum-exp.

    ``h_j = exp(-|z - c_j|^2 / (2 b_j^2)) / sum_k exp(-|z - c_k|^2 / (2 b_k^2))``.  The largest
    exponent is subtracted before exponentiating, so h is finite and sums to 1 for any input
    (the naive form underflows to 0/0 once |z| grows).  ``C`` is stored input-major, shape
    ``(D_MAX, M)`` (column j = centre of neuron j), so the loops over neurons are contiguous.
    """
    rbf_hidden_padded(z, nd, C, B, m, m, h)


@njit(cache=True, error_model="numpy", fastmath=FASTMATH, _nrt=False)
def rbf_hidden_padded(z, nd, C, B, m, mp, h):
    """:func:`rbf_hidden` over ``mp >= m`` columns of ``C, B``, of which the first ``m`` are neurons.

    The padding columns (any finite centres, widths > 0) get ``h_j = 0`` exactly and enter neither
    the maximum nor the sum.  Why: with ``mp`` a multiple of the SIMD width the loops over the
    neurons run in vector instructions only (no scalar remainder iterations); the batch kernel
    pads, the controller objects call with ``mp = m``.  Passes over the neurons: distance and
    exponent (for nd = 4, 6 one fused pass with the inputs in registers), maximum, exp and sum,
    normalisation.
    """
    if nd == 4:
        z0, z1, z2, z3 = z[0], z[1], z[2], z[3]
        for j in range(mp):
            d0 = z0 - C[0, j]
            d1 = z1 - C[1, j]
            d2 = z2 - C[2, j]
            d3 = z3 - C[3, j]
            h[j] = -(((d0 * d0 + d1 * d1) + d2 * d2) + d3 * d3) / (2.0 * B[j] * B[j])
    elif nd == 6:
        z0, z1, z2, z3, z4, z5 = z[0], z[1], z[2], z[3], z[4], z[5]
        for j in range(mp):
            d0 = z0 - C[0, j]
            d1 = z1 - C[1, j]
            d2 = z2 - C[2, j]
            d3 = z3 - C[3, j]
            d4 = z4 - C[4, j]
            d5 = z5 - C[5, j]
            h[j] = -(((((d0 * d0 + d1 * d1) + d2 * d2) + d3 * d3) + d4 * d4) + d5 * d5) / (2.0 * B[j] * B[j])
    else:
        for j in range(mp):
            h[j] = 0.0
        for i in range(nd):
            zi = z[i]
            for j in range(mp):
                dz = zi - C[i, j]
                h[j] += dz * dz
        for j in range(mp):
            h[j] = -h[j] / (2.0 * B[j] * B[j])
    mx = -np.inf
    for j in range(mp):
        e = h[j] if j < m else -np.inf  # (this form vectorises; `if e > mx and j < m` does not)
        if e > mx:
            mx = e
    tot = 0.0
    for j in range(mp):
        e = exp_nonpos1(h[j] - mx)
        if j >= m:
            e = 0.0
        h[j] = e
        tot += e
    inv = 1.0 / tot
    for j in range(mp):
        h[j] *= inv


@njit(cache=True, error_model="numpy", fastmath=FASTMATH, _nrt=False)
def rbf_hidden_printed(z, nd, C, B, m, mp, h):
    """Gaussian hidden layer exactly as eq. 31 prints it: ``h_j = exp(-|z - c_j|^2 / b_j^2)``.

    Not normalised and with ``b_j^2`` (not ``2 b_j^2``) in the denominator.  With the paper inputs
    ``z = [q, q']`` and centre columns whose q and q' halves are equal (they start equal and eq. 43
    scales both alike), ``|z - c_j|^2 = |q - c_j|^2 + |q' - c_j|^2`` as printed.  Columns ``j >= m``
    (SIMD padding) get ``h_j = 0``.
    """
    for j in range(mp):
        d = 0.0
        for i in range(nd):
            dz = z[i] - C[i, j]
            d += dz * dz
        e = math.exp(-d / (B[j] * B[j]))  # eq. 31
        h[j] = e if j < m else 0.0


@njit(cache=True, error_model="numpy", fastmath=FASTMATH, _nrt=False)
def paper_step(kind, variant, G, b1n, b2n, xm, ref, dt, W, C, B, st, h, z, out):
    """:func:`control_step` without the lumped adaptation (``adaptation: paper``, eq. 43, and BHSMC, RBFN-SOSMC).

    The text of the law that produced the published study, kept apart so that its compiled arithmetic
    stays bit for bit what it was (under the fast-math flags any change of the function can reorder its
    floating-point operations at the 1e-15 level); :func:`lumped_step` with ``adaptation: paper`` equals it
    to rounding (tested).  Arguments as :func:`control_step`; ``out`` slots 0-7, ``OUT_S1`` and ``OUT_S2LAT``
    written.

    Parameters
    ----------
    kind : int
        KIND_BHSMC, KIND_ABHSMC or KIND_SOSMC.
    variant : int
        VARIANT_LITERAL (paper as written) or VARIANT_CORRECTED (reference-heading frame +
        cross-track heading reference).
    G : float64[NG]
        Gain vector.
    b1n, b2n : float
        Nominal input gains b1 = L/(rJ), b2 = 1/(rm) the controller believes in.
    xm : float64[5]
        Measured state [x, y, theta, v, omega].
    ref : float64[9]
        [x_r, y_r, theta_r, x_r', y_r', theta_r', x_r'', y_r'', theta_r''].
    dt : float
        Control period [s] (adaptation laws and super-twisting integrators are Euler-integrated).
    W : float64[2, M]
        RBF output weights (eq. 32), adapted in place (eq. 43).
    C : float64[D_MAX, M]
        RBF centres (column j = centre of neuron j), adapted in place (eq. 43).
    B : float64[M]
        RBF widths, adapted in place (eq. 43).
    st : float64[2]
        Super-twisting integrators [v_pos, v_head] (RBFN-SOSMC only).
    h, z : float64 buffers (2 M_MAX,), (D_MAX,) (hidden-layer output in h[:M]; the rest is unused)
    out : float64[N_OUT]
        Written: T1, T2, f1_hat, f2_hat, |W|_F, S2, z1, denominator, S1, s2.
    """
    x, y, th, v, om = xm[0], xm[1], xm[2], xm[3], xm[4]
    xr, yr, thr, dxr, dyr, dthr, ddxr, ddyr, ddthr = (
        ref[0], ref[1], ref[2], ref[3], ref[4], ref[5], ref[6], ref[7], ref[8])
    a1, a2, c1, c2 = G[G_A1], G[G_A2], G[G_C1], G[G_C2]
    k2, eta2, lam1, beta1 = G[G_K2], G[G_ETA2], G[G_LAM1], G[G_BETA1]
    cth, sth = math.cos(th), math.sin(th)
    dx, dy = v * cth, v * sth

    # --- model terms f1, f2: known (BHSMC, eq. 2) or RBF estimates (eq. 32) ---------------
    m = int(G[G_N_NEURONS])
    # columns of W, C, B: m for the controller objects, m rounded up to whole SIMD vectors in the
    # batch kernel (padding columns: h = 0, so W stays 0 there; see rbf_hidden_padded)
    mp = W.shape[1]
    nd = 0
    if kind == KIND_BHSMC:
        f1 = -om * v * sth  # eq. 2: f1 = -theta' v sin(theta)
        f2 = om * v * cth  # eq. 2: f2 = theta' v cos(theta)
    else:
        nd = rbf_inputs(int(G[G_INPUTS]), xm, G, z)
        if int(G[G_RBF_LAYER]) == RBF_LAYER_PRINTED:
            rbf_hidden_printed(z, nd, C, B, m, mp, h)  # eq. 31 as printed
        else:
            rbf_hidden_padded(z, nd, C, B, m, mp, h)  # normalised layer (named deviation from eq. 31)
        f1 = 0.0
        f2 = 0.0
        for j in range(mp):
            f1 += W[0, j] * h[j]  # eq. 32: f1_hat = W1^T h
            f2 += W[1, j] * h[j]  # eq. 32: f2_hat = W2^T h

    # --- position loop: hierarchical sliding surfaces (eqs. 18-25) -------------------------
    # literal: world frame (phi = 0).  corrected: frame rotated with the reference heading.
    if variant == VARIANT_CORRECTED:
        phi, dphi = thr, dthr
    else:
        phi, dphi = 0.0, 0.0
    cp, sp = math.cos(phi), math.sin(phi)
    ex, ey, edx, edy = x - xr, y - yr, dx - dxr, dy - dyr
    e1a = cp * ex + sp * ey
    e1l = -sp * ex + cp * ey
    e2a = cp * edx + sp * edy
    e2l = -sp * edx + cp * edy
    fa = cp * (f1 - ddxr) + sp * (f2 - ddyr)
    fl = -sp * (f1 - ddxr) + cp * (f2 - ddyr)
    ga = b2n * (cth * cp + sth * sp)  # b2 cos(theta - phi) = g1 for phi = 0
    gl = b2n * (sth * cp - cth * sp)  # b2 sin(theta - phi) = g2 for phi = 0
    s1 = c1 * e1a + e2a  # eq. 18: S1 = c1 e1 + e2
    s2 = c2 * e1l + e2l  # eq. 19: s2 = c2 e3 + e4
    S2 = lam1 * s1 + beta1 * s2  # eq. 20: S2 = lambda1 S1 + beta1 s2
    # numerator and denominator of eq. 25 (BHSMC, model f) / eq. 33 (ABHSMC, f_hat of eq. 32); phi = 0:
    # num = lambda1 (c1 e2 + f1 - x_r'') + beta1 (c2 e4 + f2 - y_r''), den = lambda1 g1 + beta1 g2
    num = (lam1 * (c1 * (e2a + dphi * e1l) + fa + dphi * e2l)
           + beta1 * (c2 * (e2l - dphi * e1a) + fl - dphi * e2a))
    den = lam1 * ga + beta1 * gl  # lambda1 g1 + beta1 g2 (zero at theta = atan2(b1, l1) +- 90 deg)
    # heading-first gate (corrected variant).  D = b2 sqrt(l1^2 + b1^2) cos(theta - phi - atan2(b1, l1))
    # is how strongly u2 moves S2.  Near D = 0 the sliding law needs unbounded u2, and for D < 0 (heading
    # error beyond -84.8 / +95.2 deg, e.g. a reference-heading step or an in-place turn of ~180 deg) a law
    # divided by the positive floor D_f pushes S2 the WRONG way (positive feedback: measured run-away to
    # 8e8 m/s).  So the position action is blended from the sliding law (weight w = 1) to a speed brake
    # v' = -BRAKE_RATE_PER_S v (w = 0); w = min(w_D, w_z), each a linear ramp:
    #   w_D: 0 at D <= D_f, 1 at D >= D_on = max(cos(steer_max), 2 den_floor) b2 sqrt(l1^2 + b1^2)
    #   w_z: 0 at |z1| >= 60 deg, 1 at |z1| <= 30 deg (z1 = heading-loop error, below)
    # The robot stops, the heading loop (which does not depend on u2) turns it, then the position loop
    # takes over; adaptation and the super-twisting position integrator are scaled by w.
    wgate = 1.0
    if variant == VARIANT_CORRECTED:
        dnorm = b2n * math.sqrt(lam1 * lam1 + beta1 * beta1)
        floor = G[G_DEN_FLOOR] * dnorm
        don = max(math.cos(G[G_STEER_MAX]), 2.0 * G[G_DEN_FLOOR]) * dnorm
        wgate = min(max((den - floor) / (don - floor), 0.0), 1.0)
        if den < floor:
            den = floor
    if kind == KIND_SOSMC:
        # super-twisting on S2: u_st = -k1 |S2|^(1/2) sgn S2 + v,  v' = -k2 sgn S2
        ust = -G[G_ST_K1_POS] * math.sqrt(abs(S2)) * sgn(S2) + st[0]
        u2 = (-num + ust) / den
    else:
        u2 = -(num + k2 * S2 + eta2 * sat(S2 / G[G_BOUNDARY])) / den  # eq. 25 / eq. 33

    # --- heading reference -----------------------------------------------------------------
    if variant == VARIANT_CORRECTED:
        vr = cp * dxr + sp * dyr
        sg = sgn(vr)
        kl = G[G_K_LAT]
        scl = 2.0 * G[G_STEER_MAX] / math.pi
        el = e1l
        del_ = e2l - dphi * e1a
        # second derivative of e_lat from kinematics (the unicycle's lateral acceleration omega v,
        # measured, not the RBF estimate); its input-dependent part b2 sin(theta - phi) u2 is left
        # out: it vanishes as theta -> theta_r and keeping it couples the two loops with high gain
        # (limit cycles under torque saturation at 100 Hz)
        flk = -sp * (-om * v * sth - ddxr) + cp * (om * v * cth - ddyr)
        ddel = (flk - dphi * e2a) - ddthr * e1a - dphi * (e2a + dphi * e1l)
        q = kl * el
        dd = 1.0 + q * q
        thc = thr - sg * scl * math.atan(q)
        dthc = dthr - sg * scl * kl * del_ / dd
        ddthc = ddthr - sg * scl * (kl * ddel / dd - 2.0 * kl * kl * kl * el * del_ * del_ / (dd * dd))
        z1 = wrap_angle(th - thc)
        # second factor of the heading-first gate: the heading loop's own error z1 (small in normal
        # tracking, where theta_c may be up to steer_max off theta_r; large after a reference step)
        # (|z1| <= 30 deg gives w_z = 1 exactly: skip the cos in normal tracking)
        if abs(z1) > _GATE_Z_ON:
            cz = math.cos(z1)
            wgate = min(wgate, min(max((cz - _GATE_COS_OFF) / (_GATE_COS_ON - _GATE_COS_OFF), 0.0), 1.0))
        if wgate < 1.0:
            u2 = wgate * u2 - (1.0 - wgate) * BRAKE_RATE_PER_S * v / b2n
    else:
        thc, dthc, ddthc = thr, dthr, ddthr
        z1 = th - thc  # eq. 11: z1 = theta - theta_r (no wrap: the law as printed)

    # --- heading loop: backstepping (eq. 11) -------------------------------------------------
    alpha1 = -a1 * z1 + dthc  # eq. 11: alpha1 = -a1 z1 + theta_c'
    z2 = om - alpha1  # eq. 11: z2 = omega - alpha1
    dalpha1 = -a1 * (om - dthc) + ddthc  # eq. 11: alpha1' = -a1 z1' + theta_c''
    if kind == KIND_SOSMC:
        usth = -G[G_ST_K1_HEAD] * math.sqrt(abs(z2)) * sgn(z2) + st[1]
        u1 = (-z1 + dalpha1 + usth) / b1n
    else:
        u1 = (-z1 - a2 * z2 + dalpha1) / b1n  # eq. 11: u1 = (-z1 - a2 z2 + alpha1') / b1

    # --- heading-priority allocation within a known actuator limit (off unless G_TLIM finite) --
    # |T1|, |T2| <= T_max  <=>  |u1| + |u2| <= 2 T_max: keep the steering input u1, give u2 the rest
    clipped1 = False
    clipped2 = False
    tl = G[G_TLIM]
    if tl < np.inf:
        lim = 2.0 * tl
        if abs(u1) > lim:
            u1 = lim * sgn(u1)
            clipped1 = True
        rem = lim - abs(u1)
        if abs(u2) > rem:
            u2 = rem * sgn(u2)
            clipped2 = True
    if kind == KIND_SOSMC:
        # super-twisting integrators (conditional integration: frozen while their input is clipped)
        if not clipped2:  # and scaled by the heading-first gate (frozen while the brake acts)
            st[0] += -G[G_ST_K2_POS] * sgn(S2) * dt * wgate
        if not clipped1:
            st[1] += -G[G_ST_K2_HEAD] * sgn(z2) * dt

    # --- adaptation (eq. 43); projection onto the documented bounds only if G_PROJECTION ------
    wn = 0.0
    if kind != KIND_BHSMC:
        # dS2/dt contains f1 (lambda1 cp - beta1 sp) + f2 (lambda1 sp + beta1 cp); phi = 0 gives eq. 43.
        # Scaled by the heading-first gate: while the brake acts, S2 is not driven by the sliding law,
        # so its growth says nothing about the estimate and must not wind the network up.
        dta = dt * wgate
        w1 = G[G_GAMMA1] * (lam1 * cp - beta1 * sp) * S2 * dta
        w2 = G[G_GAMMA2] * (lam1 * sp + beta1 * cp) * S2 * dta
        n0 = 0.0
        n1 = 0.0
        for j in range(mp):
            W[0, j] += w1 * h[j]  # eq. 43: W1' = gamma1 lambda1 S2 h
            W[1, j] += w2 * h[j]  # eq. 43: W2' = gamma2 beta1 S2 h
            n0 += W[0, j] * W[0, j]
            n1 += W[1, j] * W[1, j]
        project = G[G_PROJECTION] != 0.0
        wmax = G[G_W_MAX] if project else np.inf
        n0 = math.sqrt(n0)
        n1 = math.sqrt(n1)
        if n0 > wmax:
            for j in range(mp):
                W[0, j] *= wmax / n0
            n0 = wmax
        if n1 > wmax:
            for j in range(mp):
                W[1, j] *= wmax / n1
            n1 = wmax
        wn = math.sqrt(n0 * n0 + n1 * n1)
        gc = 1.0 + G[G_GAMMA_C] * S2 * dta  # c' = gamma_c c S2
        gb = 1.0 + G[G_GAMMA_B] * S2 * dta  # b' = gamma_b b S2
        if project:
            cmax, bmin, bmax = G[G_C_MAX], G[G_B_MIN], G[G_B_MAX]
            for i in range(nd):
                for j in range(mp):
                    C[i, j] = min(max(C[i, j] * gc, -cmax), cmax)
            for j in range(mp):
                B[j] = min(max(B[j] * gb, bmin), bmax)
        else:
            for i in range(nd):
                for j in range(mp):
                    C[i, j] = C[i, j] * gc  # eq. 43: c' = gamma_c c S2
            for j in range(mp):
                B[j] = B[j] * gb  # eq. 43: b' = gamma_b b S2
        out[OUT_F1] = f1
        out[OUT_F2] = f2
    else:
        out[OUT_F1] = np.nan
        out[OUT_F2] = np.nan

    out[OUT_T1] = 0.5 * (u1 + u2)  # u1 = T1 - T2, u2 = T1 + T2 (eq. 1)
    out[OUT_T2] = 0.5 * (u2 - u1)
    out[OUT_WNORM] = wn
    out[OUT_S2] = S2
    out[OUT_S1] = s1
    out[OUT_S2LAT] = s2
    out[OUT_Z1] = z1
    out[OUT_DEN] = den


@njit(cache=True, error_model="numpy", fastmath=FASTMATH, _nrt=False)
def lumped_step(kind, variant, G, b1n, b2n, xm, ref, dt, W, C, B, st, h, z, out):
    """The whole law of :func:`control_step` with the lumped adaptation (the one function a port needs).

    For ``adaptation: paper`` and the other controllers it computes what :func:`paper_step` computes, to
    rounding; :func:`control_step` calls it only for ABHSMC with ``adaptation: lumped``.

    Parameters
    ----------
    kind : int
        KIND_BHSMC, KIND_ABHSMC or KIND_SOSMC.
    variant : int
        VARIANT_LITERAL (paper as written) or VARIANT_CORRECTED (reference-heading frame +
        cross-track heading reference).
    G : float64[NG]
        Gain vector.
    b1n, b2n : float
        Nominal input gains b1 = L/(rJ), b2 = 1/(rm) the controller believes in.
    xm : float64[5]
        Measured state [x, y, theta, v, omega].
    ref : float64[9]
        [x_r, y_r, theta_r, x_r', y_r', theta_r', x_r'', y_r'', theta_r''].
    dt : float
        Control period [s] (adaptation laws and super-twisting integrators are Euler-integrated).
    W : float64[2, M]
        RBF output weights (eq. 32), adapted in place (eq. 43).
    C : float64[D_MAX, M]
        RBF centres (column j = centre of neuron j), adapted in place (eq. 43).
    B : float64[M]
        RBF widths, adapted in place (eq. 43).
    st : float64[N_ST]
        Controller state (slots ``ST_*``): super-twisting integrators [v_pos, v_head] (RBFN-SOSMC), the
        predicted [v_hat, omega_hat], the adapted b2 / b2n and the predictor's started flag (lumped
        adaptation; zeros before the first step).
    h, z : float64 buffers (2 M_MAX,), (D_MAX,) (hidden-layer output in h[:M]; the rest is unused)
    out : float64[N_OUT]
        Written: T1, T2, f1_hat, f2_hat, |W|_F, S2, z1, denominator, dv_hat, dw_hat, b2 used, S1, s2.

    Notes
    -----
    ``adaptation: lumped`` (ABHSMC, ``G[G_ADAPT] == ADAPT_LUMPED``; docs/controllers.md, "The lumped
    adaptation"), with h the hidden layer at the measured state and Euler steps of ``dt``:

    * estimates ``dv_hat = W[0] . h``, ``dw_hat = W[1] . h`` (``out[OUT_DV]`` reports
      ``dv_hat + (rho - 1) b2n u2``, the estimate of the whole unknown of the nominal model); the position loop uses
      ``f1 = -omega v sin(theta) + cos(theta) dv_hat``, ``f2 = omega v cos(theta) + sin(theta) dv_hat`` and
      ``b2 = rho b2n`` (rho = 1 unless ``G_GAMMA_B2 > 0``); the heading loop
      ``u1 = (-z1 - a2 z2 + alpha1' - dw_hat) / b1n``;
    * prediction errors ``ev = v - v_hat``, ``ew = omega - omega_hat`` (measured minus predicted);
    * weights ``W[0] += dt (gamma_dv h (ev + k_s g_v S2 w_gate c2) - sigma W[0])``,
      ``W[1] += dt (gamma_dw h (ew + k_s z2 c1) - sigma W[1])``, then each row projected onto
      ``|W_i| <= w_max`` if ``G_PROJECTION`` (``projection: off`` leaves the sigma-modification alone); ``g_v = lambda1 cos(theta - phi) + beta1 sin(theta - phi)``; ``c2``, ``c1`` are 0
      in a period whose u2, u1 the allocation clipped, else 1;
    * ``rho += dt gamma_b2 b2n u2 (ev + k_s g_v S2 w_gate c2)``, clipped to [b2_min, 1/b2_min];
    * predictor ``v_hat += dt (rho b2n u2 + dv_hat + a_p ev)``, ``omega_hat += dt (b1n u1 + dw_hat + a_p ew)``
      with the u1, u2 of this period after allocation and the rho, dv_hat, dw_hat before their update.

    At the first step the predictor starts at the measurement (``v_hat = v``, ``omega_hat = omega``, rho = 1).
    """
    x, y, th, v, om = xm[0], xm[1], xm[2], xm[3], xm[4]
    xr, yr, thr, dxr, dyr, dthr, ddxr, ddyr, ddthr = (
        ref[0], ref[1], ref[2], ref[3], ref[4], ref[5], ref[6], ref[7], ref[8])
    a1, a2, c1, c2 = G[G_A1], G[G_A2], G[G_C1], G[G_C2]
    k2, eta2, lam1, beta1 = G[G_K2], G[G_ETA2], G[G_LAM1], G[G_BETA1]
    cth, sth = math.cos(th), math.sin(th)
    dx, dy = v * cth, v * sth

    # --- model terms f1, f2: known (BHSMC, eq. 2) or RBF estimates (eq. 32) ---------------
    lumped = kind != KIND_BHSMC and kind != KIND_SOSMC and G[G_ADAPT] == ADAPT_LUMPED
    if lumped and st[ST_STARTED] == 0.0:  # the predictor starts at the first measurement
        st[ST_V_HAT] = v
        st[ST_W_HAT] = om
        st[ST_B2_HAT] = 1.0
        st[ST_STARTED] = 1.0
    dvh = 0.0
    dwh = 0.0
    b2u = b2n  # the input gain of the position loop: b2n, or the adapted rho b2n (lumped, gamma_b2 > 0)
    if lumped:
        b2u = b2n * st[ST_B2_HAT]
    m = int(G[G_N_NEURONS])
    # columns of W, C, B: m for the controller objects, m rounded up to whole SIMD vectors in the
    # batch kernel (padding columns: h = 0, so W stays 0 there; see rbf_hidden_padded)
    mp = W.shape[1]
    nd = 0
    if kind == KIND_BHSMC:
        f1 = -om * v * sth
        f2 = om * v * cth
    else:
        nd = rbf_inputs(int(G[G_INPUTS]), xm, G, z)
        if int(G[G_RBF_LAYER]) == RBF_LAYER_PRINTED:
            rbf_hidden_printed(z, nd, C, B, m, mp, h)  # eq. 31 as printed
        else:
            rbf_hidden_padded(z, nd, C, B, m, mp, h)  # normalised layer (named deviation from eq. 31)
        f1 = 0.0
        f2 = 0.0
        for j in range(mp):
            f1 += W[0, j] * h[j]
            f2 += W[1, j] * h[j]
        if lumped:
            # the network's outputs are the lumped unknowns; the model adds them along the heading (the
            # lateral acceleration omega v is known)
            dvh = f1
            dwh = f2
            f1 = -om * v * sth + cth * dvh
            f2 = om * v * cth + sth * dvh

    # --- position loop: hierarchical sliding surfaces (eqs. 18-25) -------------------------
    # literal: world frame (phi = 0).  corrected: frame rotated with the reference heading.
    if variant == VARIANT_CORRECTED:
        phi, dphi = thr, dthr
    else:
        phi, dphi = 0.0, 0.0
    cp, sp = math.cos(phi), math.sin(phi)
    ex, ey, edx, edy = x - xr, y - yr, dx - dxr, dy - dyr
    e1a = cp * ex + sp * ey
    e1l = -sp * ex + cp * ey
    e2a = cp * edx + sp * edy
    e2l = -sp * edx + cp * edy
    fa = cp * (f1 - ddxr) + sp * (f2 - ddyr)
    fl = -sp * (f1 - ddxr) + cp * (f2 - ddyr)
    ga = b2u * (cth * cp + sth * sp)  # b2 cos(theta - phi) = g1 for phi = 0
    gl = b2u * (sth * cp - cth * sp)  # b2 sin(theta - phi) = g2 for phi = 0
    s1 = c1 * e1a + e2a  # S1 = c1 e1 + e2
    s2 = c2 * e1l + e2l  # s2 = c2 e3 + e4
    S2 = lam1 * s1 + beta1 * s2  # S2 = lambda1 S1 + beta1 s2
    num = (lam1 * (c1 * (e2a + dphi * e1l) + fa + dphi * e2l)
           + beta1 * (c2 * (e2l - dphi * e1a) + fl - dphi * e2a))
    den = lam1 * ga + beta1 * gl  # lambda1 g1 + beta1 g2 (zero at theta = atan2(b1, l1) +- 90 deg)
    # heading-first gate (corrected variant).  D = b2 sqrt(l1^2 + b1^2) cos(theta - phi - atan2(b1, l1))
    # is how strongly u2 moves S2.  Near D = 0 the sliding law needs unbounded u2, and for D < 0 (heading
    # error beyond -84.8 / +95.2 deg, e.g. a reference-heading step or an in-place turn of ~180 deg) a law
    # divided by the positive floor D_f pushes S2 the WRONG way (positive feedback: measured run-away to
    # 8e8 m/s).  So the position action is blended from the sliding law (weight w = 1) to a speed brake
    # v' = -BRAKE_RATE_PER_S v (w = 0); w = min(w_D, w_z), each a linear ramp:
    #   w_D: 0 at D <= D_f, 1 at D >= D_on = max(cos(steer_max), 2 den_floor) b2 sqrt(l1^2 + b1^2)
    #   w_z: 0 at |z1| >= 60 deg, 1 at |z1| <= 30 deg (z1 = heading-loop error, below)
    # The robot stops, the heading loop (which does not depend on u2) turns it, then the position loop
    # takes over; adaptation and the super-twisting position integrator are scaled by w.
    wgate = 1.0
    if variant == VARIANT_CORRECTED:
        dnorm = b2u * math.sqrt(lam1 * lam1 + beta1 * beta1)
        floor = G[G_DEN_FLOOR] * dnorm
        don = max(math.cos(G[G_STEER_MAX]), 2.0 * G[G_DEN_FLOOR]) * dnorm
        wgate = min(max((den - floor) / (don - floor), 0.0), 1.0)
        if den < floor:
            den = floor
    if kind == KIND_SOSMC:
        # super-twisting on S2: u_st = -k1 |S2|^(1/2) sgn S2 + v,  v' = -k2 sgn S2
        ust = -G[G_ST_K1_POS] * math.sqrt(abs(S2)) * sgn(S2) + st[0]
        u2 = (-num + ust) / den
    else:
        u2 = -(num + k2 * S2 + eta2 * sat(S2 / G[G_BOUNDARY])) / den  # eq. 25

    # --- heading reference -----------------------------------------------------------------
    if variant == VARIANT_CORRECTED:
        vr = cp * dxr + sp * dyr
        sg = sgn(vr)
        kl = G[G_K_LAT]
        scl = 2.0 * G[G_STEER_MAX] / math.pi
        el = e1l
        del_ = e2l - dphi * e1a
        # second derivative of e_lat from kinematics (the unicycle's lateral acceleration omega v,
        # measured, not the RBF estimate); its input-dependent part b2 sin(theta - phi) u2 is left
        # out: it vanishes as theta -> theta_r and keeping it couples the two loops with high gain
        # (limit cycles under torque saturation at 100 Hz)
        flk = -sp * (-om * v * sth - ddxr) + cp * (om * v * cth - ddyr)
        ddel = (flk - dphi * e2a) - ddthr * e1a - dphi * (e2a + dphi * e1l)
        q = kl * el
        dd = 1.0 + q * q
        thc = thr - sg * scl * math.atan(q)
        dthc = dthr - sg * scl * kl * del_ / dd
        ddthc = ddthr - sg * scl * (kl * ddel / dd - 2.0 * kl * kl * kl * el * del_ * del_ / (dd * dd))
        z1 = wrap_angle(th - thc)
        # second factor of the heading-first gate: the heading loop's own error z1 (small in normal
        # tracking, where theta_c may be up to steer_max off theta_r; large after a reference step)
        # (|z1| <= 30 deg gives w_z = 1 exactly: skip the cos in normal tracking)
        if abs(z1) > _GATE_Z_ON:
            cz = math.cos(z1)
            wgate = min(wgate, min(max((cz - _GATE_COS_OFF) / (_GATE_COS_ON - _GATE_COS_OFF), 0.0), 1.0))
        if wgate < 1.0:
            u2 = wgate * u2 - (1.0 - wgate) * BRAKE_RATE_PER_S * v / b2u
    else:
        thc, dthc, ddthc = thr, dthr, ddthr
        z1 = th - thc

    # --- heading loop: backstepping (eq. 11) -------------------------------------------------
    alpha1 = -a1 * z1 + dthc
    z2 = om - alpha1
    dalpha1 = -a1 * (om - dthc) + ddthc
    if kind == KIND_SOSMC:
        usth = -G[G_ST_K1_HEAD] * math.sqrt(abs(z2)) * sgn(z2) + st[1]
        u1 = (-z1 + dalpha1 + usth) / b1n
    elif lumped:
        u1 = (-z1 - a2 * z2 + dalpha1 - dwh) / b1n
    else:  # (its own expression: the paper's law keeps its compiled arithmetic bit for bit)
        u1 = (-z1 - a2 * z2 + dalpha1) / b1n

    # --- heading-priority allocation within a known actuator limit (off unless G_TLIM finite) --
    # |T1|, |T2| <= T_max  <=>  |u1| + |u2| <= 2 T_max: keep the steering input u1, give u2 the rest
    clipped1 = False
    clipped2 = False
    tl = G[G_TLIM]
    if tl < np.inf:
        lim = 2.0 * tl
        if abs(u1) > lim:
            u1 = lim * sgn(u1)
            clipped1 = True
        rem = lim - abs(u1)
        if abs(u2) > rem:
            u2 = rem * sgn(u2)
            clipped2 = True
    if kind == KIND_SOSMC:
        # super-twisting integrators (conditional integration: frozen while their input is clipped)
        if not clipped2:  # and scaled by the heading-first gate (frozen while the brake acts)
            st[0] += -G[G_ST_K2_POS] * sgn(S2) * dt * wgate
        if not clipped1:
            st[1] += -G[G_ST_K2_HEAD] * sgn(z2) * dt

    # --- adaptation (eq. 43 or lumped); projection onto the documented bounds only if G_PROJECTION --
    wn = 0.0
    project = G[G_PROJECTION] != 0.0
    if lumped:
        # composite adaptation (docs/controllers.md, "The lumped adaptation"): the predictor's errors and the
        # sliding variables, whose terms are dropped in a period whose input the allocation clipped
        ev = v - st[ST_V_HAT]
        ew = om - st[ST_W_HAT]
        ks = G[G_SLIDE_W]
        gv = lam1 * (cth * cp + sth * sp) + beta1 * (sth * cp - cth * sp)  # dS2/d(dv): g_v
        sv = ks * gv * S2 * wgate
        if clipped2:
            sv = 0.0
        sw = ks * z2
        if clipped1:
            sw = 0.0
        av = G[G_GAMMA_DV] * (ev + sv) * dt
        aw = G[G_GAMMA_DW] * (ew + sw) * dt
        leak = 1.0 - G[G_SIGMA] * dt
        n0 = 0.0
        n1 = 0.0
        for j in range(mp):
            W[0, j] = leak * W[0, j] + av * h[j]
            W[1, j] = leak * W[1, j] + aw * h[j]
            n0 += W[0, j] * W[0, j]
            n1 += W[1, j] * W[1, j]
        wmax = G[G_W_MAX] if project else np.inf
        n0 = math.sqrt(n0)
        n1 = math.sqrt(n1)
        if n0 > wmax:
            for j in range(mp):
                W[0, j] *= wmax / n0
            n0 = wmax
        if n1 > wmax:
            for j in range(mp):
                W[1, j] *= wmax / n1
            n1 = wmax
        wn = math.sqrt(n0 * n0 + n1 * n1)
        rho = st[ST_B2_HAT]
        # predictor, with this period's inputs and the estimates the law used
        st[ST_V_HAT] += dt * (rho * b2n * u2 + dvh + G[G_PRED_RATE] * ev)
        st[ST_W_HAT] += dt * (b1n * u1 + dwh + G[G_PRED_RATE] * ew)
        if G[G_GAMMA_B2] > 0.0:
            rmin = G[G_B2_MIN]
            rho += G[G_GAMMA_B2] * b2n * u2 * (ev + sv) * dt
            st[ST_B2_HAT] = min(max(rho, rmin), 1.0 / rmin)
        out[OUT_F1] = f1
        out[OUT_F2] = f2
        # the estimate of the unknown of the nominal model v' = b2n u2 + dv: the network's part plus the
        # input-gain part (rho - 1) b2n u2 (rho as the law used it)
        out[OUT_DV] = dvh + (b2u - b2n) * u2
        out[OUT_DW] = dwh
    elif kind != KIND_BHSMC:
        # dS2/dt contains f1 (lambda1 cp - beta1 sp) + f2 (lambda1 sp + beta1 cp); phi = 0 gives eq. 43.
        # Scaled by the heading-first gate: while the brake acts, S2 is not driven by the sliding law,
        # so its growth says nothing about the estimate and must not wind the network up.
        dta = dt * wgate
        w1 = G[G_GAMMA1] * (lam1 * cp - beta1 * sp) * S2 * dta
        w2 = G[G_GAMMA2] * (lam1 * sp + beta1 * cp) * S2 * dta
        n0 = 0.0
        n1 = 0.0
        for j in range(mp):
            W[0, j] += w1 * h[j]  # eq. 43: W1' = gamma1 lambda1 S2 h
            W[1, j] += w2 * h[j]  # eq. 43: W2' = gamma2 beta1 S2 h
            n0 += W[0, j] * W[0, j]
            n1 += W[1, j] * W[1, j]
        wmax = G[G_W_MAX] if project else np.inf
        n0 = math.sqrt(n0)
        n1 = math.sqrt(n1)
        if n0 > wmax:
            for j in range(mp):
                W[0, j] *= wmax / n0
            n0 = wmax
        if n1 > wmax:
            for j in range(mp):
                W[1, j] *= wmax / n1
            n1 = wmax
        wn = math.sqrt(n0 * n0 + n1 * n1)
        gc = 1.0 + G[G_GAMMA_C] * S2 * dta  # c' = gamma_c c S2
        gb = 1.0 + G[G_GAMMA_B] * S2 * dta  # b' = gamma_b b S2
        if project:
            cmax, bmin, bmax = G[G_C_MAX], G[G_B_MIN], G[G_B_MAX]
            for i in range(nd):
                for j in range(mp):
                    C[i, j] = min(max(C[i, j] * gc, -cmax), cmax)
            for j in range(mp):
                B[j] = min(max(B[j] * gb, bmin), bmax)
        else:
            for i in range(nd):
                for j in range(mp):
                    C[i, j] = C[i, j] * gc  # eq. 43: c' = gamma_c c S2
            for j in range(mp):
                B[j] = B[j] * gb  # eq. 43: b' = gamma_b b S2
        out[OUT_F1] = f1
        out[OUT_F2] = f2
    else:
        out[OUT_F1] = np.nan
        out[OUT_F2] = np.nan
    if not lumped:
        out[OUT_DV] = np.nan
        out[OUT_DW] = np.nan
    out[OUT_B2] = b2u

    out[OUT_T1] = 0.5 * (u1 + u2)
    out[OUT_T2] = 0.5 * (u2 - u1)
    out[OUT_WNORM] = wn
    out[OUT_S2] = S2
    out[OUT_S1] = s1
    out[OUT_S2LAT] = s2
    out[OUT_Z1] = z1
    out[OUT_DEN] = den


@njit(cache=True, error_model="numpy", fastmath=FASTMATH, _nrt=False)
def control_step(kind, variant, G, b1n, b2n, xm, ref, dt, W, C, B, st, h, z, out):
    """One control period of BHSMC / ABHSMC / RBFN-SOSMC; updates the controller state in place.

    ABHSMC with ``adaptation: lumped`` (``G[G_ADAPT] == ADAPT_LUMPED``) runs :func:`lumped_step`, every
    other law :func:`paper_step` (then ``OUT_DV``, ``OUT_DW`` are NaN and ``OUT_B2`` is b2n).  Arguments and
    outputs: :func:`lumped_step`.
    """
    if kind == KIND_ABHSMC and G[G_ADAPT] == ADAPT_LUMPED:
        lumped_step(kind, variant, G, b1n, b2n, xm, ref, dt, W, C, B, st, h, z, out)
    else:
        paper_step(kind, variant, G, b1n, b2n, xm, ref, dt, W, C, B, st, h, z, out)
        out[OUT_DV] = np.nan
        out[OUT_DW] = np.nan
        out[OUT_B2] = b2n
