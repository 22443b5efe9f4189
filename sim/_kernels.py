"""Compiled plant and closed loop: RK4 plant, the closed-loop core, the batch loop.

The control law is ``control_step`` of :func:`controller.kernel_abi.compiled_law` (its home is
:mod:`controller`, the layout of its arrays :mod:`controller.kernel_abi`); the batch loop here inlines
it, so this module declares the files it inlines for numba's cache (:func:`common.jitcache.stamp_covers`):
an edit of the law, of its layout or of the plant constants recompiles the kernels below.

Closed-loop core
----------------
One control period is: measure (:func:`measure`: the true state plus the measurement noise row),
control (the law), hold, saturate and integrate (:func:`hold`: the commanded torques clipped to the
actuator limit in realistic mode, held over ``n_sub`` RK4 plant steps with the external disturbance
added at each).  The batch loop (:func:`run_one`) calls these stages directly; the Python loops (the
reference loop :func:`sim.engine.simulate_reference` and the navigation simulation) call the same
compiled stages through :class:`sim.engine.ClosedLoop`, with the law evaluated by a controller object.

Why compiled: a closed-loop step is ~100 scalar operations on 5 states, far too little work per
call for numpy vectorisation to pay off at N = 1, and the RBF/RK4/disturbance arithmetic is
branchy.  Compiling the whole loop (one run per thread, ``prange`` over runs) removes the
interpreter entirely; ``bench/bench_sim.py`` measures the gain against python-control.  The plant
stage arithmetic is the same as :func:`sim.dynamics.dynamics` and :func:`sim.integrate.rk4_step`
(to rounding: the stage headings' sin/cos come from the step's first by angle addition).

Speed notes (measured, ``docs/controllers.md`` §5): the stages never allocate and are compiled with
``_nrt=False``, and so is the batch loop's time loop (:func:`run_loop`; :func:`run_one` only allocates):
with reference counting every period's view of the reference row was an atomic increment and decrement
of a count shared by all threads' runs of that trajectory; the loop calls the law's function directly
(``paper_step``, or ``control_step`` for the lumped adaptation), decided once per run; the batch kernel
pads the RBF arrays to whole SIMD vectors (:data:`SIMD_PAD`) so the law's neuron loops have no scalar
remainder.  The law's own compiled function is left as it is: under the fast-math flags any edit of it
moves its results in the last bits.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from common.jitcache import stamp_covers
from controller import kernel_abi
from controller.kernel_abi import (
    ADAPT_LUMPED,
    D_MAX,
    FASTMATH,
    G_ADAPT,
    G_N_INPUTS,
    G_N_NEURONS,
    KIND_ABHSMC,
    M_MAX,
    N_OUT,
    N_ST,
    OUT_B2,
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
)
from sim import dynamics
from sim.dynamics import COULOMB_SMOOTHING_RAD_S

law = kernel_abi.compiled_law()
control_step = law.control_step
paper_step = law.paper_step
# before the first @njit(cache=True): the kernels inline the law and read the plant constants
stamp_covers(__file__, law.__file__, dynamics.__file__)

#: the batch kernel pads its RBF arrays to a multiple of this many neurons (2 AVX2 vectors of float64)
SIMD_PAD = 8


#: control-rate accumulators of a run (:func:`run_one`): sum of T1^2 + T2^2, saturated periods, peak |T|,
#: held periods
CTL_SQ_SUM, CTL_N_SAT, CTL_PEAK, CTL_N_HELD = 0, 1, 2, 3
#: a wheel torque counts as at the actuator limit from |T| >= AT_LIMIT * limit: the controller's own
#: allocation caps |T| at the limit to rounding (a few ulp below it), the plant's clip beyond it
AT_LIMIT = 1.0 - 1e-9
#: columns of the per-record controller signals (``rec_sig``): the sliding surfaces S1, s2, S2 [m/s]
#: (eqs. 18-20) and the heading-loop error z1 [rad] (eq. 11) the law computed, and summaries of the RBF
#: network after the period's adaptation: mean and max |c_ij| of the centres, min, mean and max width
SIG_S1, SIG_S2LAT, SIG_S2, SIG_Z1, SIG_C_MEAN_ABS, SIG_C_MAX_ABS, SIG_B_MIN, SIG_B_MEAN, SIG_B_MAX = range(9)
N_SIG = 9
N_CTL = 4

#: plant parameter row layout
P_B1, P_B2, P_R, P_L, P_VISC, P_COUL, P_TLIM, P_REAL = 0, 1, 2, 3, 4, 5, 6, 7
NP = 8
#: plant steps between exact re-evaluations of the disturbance sinusoids
RESYNC_STEPS = 1000


@njit(cache=True, error_model="numpy", fastmath=FASTMATH, _nrt=False)
def plant_rates(c, s, v, om, T1, T2, P):
    """Right-hand side of the plant (paper eqs. 1-2; friction if P[P_REAL]) at heading cosine/sine
    ``c, s``, speed ``v``, yaw rate ``om``: returns ``(x', y', theta', v', omega')``."""
    if P[P_REAL] != 0.0:
        r, L = P[P_R], P[P_L]
        wr = (v + L * om) / r
        wl = (v - L * om) / r
        T1 = T1 + -(P[P_VISC] * wr + P[P_COUL] * math.tanh(wr / COULOMB_SMOOTHING_RAD_S))
        T2 = T2 + -(P[P_VISC] * wl + P[P_COUL] * math.tanh(wl / COULOMB_SMOOTHING_RAD_S))
    u1 = T1 - T2
    u2 = T1 + T2
    return v * c, v * s, om, P[P_B2] * u2, P[P_B1] * u1


@njit(cache=True, error_model="numpy", fastmath=FASTMATH, _nrt=False)
def rotate_small(c, s, th, d):
    """``(cos(th + d), sin(th + d))`` from ``(c, s) = (cos th, sin th)``.

    For ``|d| <= 1/32`` (an RK4 stage's heading increment at any sane yaw rate) by angle addition
    with the Taylor series of cos d, sin d (truncation < 1e-20, result within a few ulp of the
    library functions at a quarter of their cost); otherwise ``math.cos/sin(th + d)``.
    """
    if abs(d) <= 0.03125:
        d2 = d * d
        sd = d * (1.0 - d2 * (1.0 / 6 - d2 * (1.0 / 120 - d2 * (1.0 / 5040 - d2 * (1.0 / 362880)))))
        omc = d2 * (0.5 - d2 * (1.0 / 24 - d2 * (1.0 / 720 - d2 * (1.0 / 40320))))  # 1 - cos d
        return c - (c * omc + s * sd), s - (s * omc - c * sd)
    return math.cos(th + d), math.sin(th + d)


@njit(cache=True, error_model="numpy", fastmath=FASTMATH, _nrt=False)
def rk4(x, T1, T2, P, dt):
    """One RK4 step of length ``dt`` [s] in place, wheel torques ``T1, T2`` [N m] held (zero-order hold).

    The same stages as :func:`sim.integrate.rk4_step` on :func:`sim.dynamics.dynamics` (paper eqs.
    1-2).  The stage headings' cosine and sine come from the step's initial heading by
    :func:`rotate_small` (one sincos per step instead of four; equal to rounding); the stage values
    are kept in registers.
    """
    th, v, om = x[2], x[3], x[4]
    c, s = math.cos(th), math.sin(th)
    hd = 0.5 * dt
    a0, a1, a2, a3, a4 = plant_rates(c, s, v, om, T1, T2, P)
    cs, ss = rotate_small(c, s, th, hd * a2)
    b0, b1, b2, b3, b4 = plant_rates(cs, ss, v + hd * a3, om + hd * a4, T1, T2, P)
    cs, ss = rotate_small(c, s, th, hd * b2)
    e0, e1, e2, e3, e4 = plant_rates(cs, ss, v + hd * b3, om + hd * b4, T1, T2, P)
    cs, ss = rotate_small(c, s, th, dt * e2)
    f0, f1, f2, f3, f4 = plant_rates(cs, ss, v + dt * e3, om + dt * e4, T1, T2, P)
    w = dt / 6.0
    x[0] = x[0] + w * (a0 + 2.0 * b0 + 2.0 * e0 + f0)
    x[1] = x[1] + w * (a1 + 2.0 * b1 + 2.0 * e1 + f1)
    x[2] = th + w * (a2 + 2.0 * b2 + 2.0 * e2 + f2)
    x[3] = v + w * (a3 + 2.0 * b3 + 2.0 * e3 + f3)
    x[4] = om + w * (a4 + 2.0 * b4 + 2.0 * e4 + f4)


@njit(cache=True, error_model="numpy", fastmath=FASTMATH, _nrt=False)
def measure(x, noise, k, has_noise, xm):
    """Measure stage: ``xm = x + noise[k]`` (realistic mode) or ``xm = x``.

    Parameters
    ----------
    x : float64[5]
        True state ``[x_m, y_m, theta_rad, v_m_s, omega_rad_s]``.
    noise : float64[K, 5]
        Measurement noise rows (white, drawn by the caller), one per control step.
    k : int
        Row of this control step.
    has_noise : bool
        False: the controller gets the exact state (``noise`` is not read).
    xm : float64[5]
        Written: the measured state.
    """
    for j in range(5):
        xm[j] = x[j] + noise[k, j] if has_noise else x[j]


#: columns of the disturbance table ``D`` (nd, ND_COLS), one row per tone q: amplitudes on the two
#: wheels [N m], frequency [Hz], phases [rad], the tone's current sine and cosine on each wheel, and the
#: cosine and sine of its rotation per plant step
D_AMP, D_FREQ, D_PHASE, D_SIN, D_COS, D_ROT_COS, D_ROT_SIN = 0, 2, 3, 5, 7, 9, 10
ND_COLS = 11


@njit(cache=True, error_model="numpy", fastmath=FASTMATH, _nrt=False)
def disturbance_table(amp, freq, phase, nd, plant_dt, D):
    """Fill the disturbance table ``D`` (nd, ND_COLS) of the tones ``amp (nd, 2)``, ``freq (nd,)``,
    ``phase (nd, 2)`` (:meth:`sim.disturbance.DisturbanceSpec.components`) for plant steps of ``plant_dt``
    [s]; the current sines and cosines are set by :func:`hold` at its first step."""
    two_pi = 2.0 * math.pi
    for q in range(nd):
        for i in range(2):
            D[q, D_AMP + i] = amp[q, i]
            D[q, D_PHASE + i] = phase[q, i]
            D[q, D_SIN + i] = 0.0
            D[q, D_COS + i] = 0.0
        D[q, D_FREQ] = freq[q]
        D[q, D_ROT_COS] = math.cos(two_pi * freq[q] * plant_dt)
        D[q, D_ROT_SIN] = math.sin(two_pi * freq[q] * plant_dt)


@njit(cache=True, error_model="numpy", fastmath=FASTMATH, _nrt=False)
def hold(x, T1, T2, P, t, plant_dt, n_sub, g, nd, D):
    """Hold, saturate and integrate stage: one control period of the plant, ``x`` advanced in place.

    The commanded wheel torques ``T1, T2`` [N m] are clipped to ``[-P_TLIM, P_TLIM]`` in realistic
    mode (``P[P_REAL]``), then held over ``n_sub`` RK4 steps of ``plant_dt`` [s] (:func:`rk4`), each
    with the external disturbance ``sum_q amp[q, i] sin(2 pi freq[q] t + phase[q, i])`` on wheel ``i``
    evaluated at the start of the step (:class:`sim.disturbance.DisturbanceSpec`).  The tones are
    advanced by exact rotations (angle addition: 4 multiplications instead of a sine per tone and step)
    and re-synchronised with sin/cos every :data:`RESYNC_STEPS` plant steps.

    Parameters
    ----------
    t : float
        Time [s] at the start of the period.
    g : int
        Plant steps taken so far in the run (the re-synchronisation clock).
    nd : int
        Number of disturbance tones (0: none; ``D`` is not read).
    D : float64[nd, ND_COLS]
        Disturbance table (:func:`disturbance_table`); its sine and cosine columns advance in place.

    Returns
    -------
    int
        ``g`` after the period.
    """
    if P[P_REAL] != 0.0:
        tlim = P[P_TLIM]
        T1 = min(max(T1, -tlim), tlim)
        T2 = min(max(T2, -tlim), tlim)
    two_pi = 2.0 * math.pi
    for s in range(n_sub):
        d1 = 0.0
        d2 = 0.0
        if nd > 0:
            if g % RESYNC_STEPS == 0:
                tp = t + s * plant_dt
                for q in range(nd):
                    w = two_pi * D[q, D_FREQ] * tp
                    for i in range(2):
                        D[q, D_SIN + i] = math.sin(w + D[q, D_PHASE + i])
                        D[q, D_COS + i] = math.cos(w + D[q, D_PHASE + i])
            for q in range(nd):
                d1 += D[q, D_AMP] * D[q, D_SIN]
                d2 += D[q, D_AMP + 1] * D[q, D_SIN + 1]
                rc = D[q, D_ROT_COS]
                rs = D[q, D_ROT_SIN]
                for i in range(2):
                    sn = D[q, D_SIN + i] * rc + D[q, D_COS + i] * rs
                    D[q, D_COS + i] = D[q, D_COS + i] * rc - D[q, D_SIN + i] * rs
                    D[q, D_SIN + i] = sn
        g += 1
        rk4(x, T1 + d1, T2 + d2, P, plant_dt)
    return g


@njit(cache=True, error_model="numpy", fastmath=FASTMATH, _nrt=False)
def record_signals(out, C, B, m, nd, sig):
    """Fill one row ``sig`` (:data:`N_SIG`) from the law's outputs and its RBF network (``m`` neurons,
    ``nd`` inputs; ``nd = 0``: no network, the summaries are NaN)."""
    sig[SIG_S1] = out[OUT_S1]
    sig[SIG_S2LAT] = out[OUT_S2LAT]
    sig[SIG_S2] = out[OUT_S2]
    sig[SIG_Z1] = out[OUT_Z1]
    if nd == 0:
        for j in range(SIG_C_MEAN_ABS, N_SIG):
            sig[j] = np.nan
        return
    csum = 0.0
    cmax = 0.0
    for i in range(nd):
        for j in range(m):
            a = abs(C[i, j])
            csum += a
            cmax = max(cmax, a)
    bmin = np.inf
    bmax = -np.inf
    bsum = 0.0
    for j in range(m):
        bmin = min(bmin, B[j])
        bmax = max(bmax, B[j])
        bsum += B[j]
    sig[SIG_C_MEAN_ABS] = csum / (nd * m)
    sig[SIG_C_MAX_ABS] = cmax
    sig[SIG_B_MIN] = bmin
    sig[SIG_B_MEAN] = bsum / m
    sig[SIG_B_MAX] = bmax


@njit(cache=True, error_model="numpy", fastmath=FASTMATH, _nrt=False)
def run_loop(kind, variant, G, b1n, b2n, P, ref, x, noise, has_noise, nd, D, m, W, C, B, st, h, z, out, xm,
             n_sub, plant_dt, control_dt, n_ctrl, rec_every, err_bound, tlim,
             rec_state, rec_torque, rec_fhat, rec_wnorm, rec_delta, rec_sig, ctl):
    """The closed-loop periods of :func:`run_one` on its allocated state; returns what :func:`run_one` returns.

    Compiled without reference counting: the loop takes views of its arrays at every period (the reference
    row, the record rows), and with it each view was an atomic increment and decrement of the parent's
    count, on a count that every thread's run of the same trajectory shares.
    """
    g = 0
    r = 0
    rec_left = 0
    err_bound2 = err_bound * err_bound
    m_rbf = int(G[G_N_NEURONS])
    # control_step's dispatch, decided once per run: the lumped adaptation, or the paper's law (whose three
    # outputs it does not write are set here once, as control_step sets them at every call)
    lumped = kind == KIND_ABHSMC and G[G_ADAPT] == ADAPT_LUMPED
    if not lumped:
        out[OUT_DV] = np.nan
        out[OUT_DW] = np.nan
        out[OUT_B2] = b2n
    for k in range(n_ctrl + 1):
        measure(x, noise, k, has_noise, xm)
        rk = ref[k]
        if lumped:
            control_step(kind, variant, G, b1n, b2n, xm, rk, control_dt, W, C, B, st, h, z, out)
        else:
            paper_step(kind, variant, G, b1n, b2n, xm, rk, control_dt, W, C, B, st, h, z, out)
        T1 = out[OUT_T1]
        T2 = out[OUT_T2]
        recorded = rec_left == 0
        if recorded:  # every rec_every-th step (a countdown: no integer division per step)
            rec_left = rec_every
            for j in range(5):
                rec_state[r, j] = x[j]
            rec_torque[r, 0] = T1
            rec_torque[r, 1] = T2
            rec_fhat[r, 0] = out[OUT_F1]
            rec_fhat[r, 1] = out[OUT_F2]
            rec_wnorm[r] = out[OUT_WNORM]
            rec_delta[r, 0] = out[OUT_DV]
            rec_delta[r, 1] = out[OUT_DW]
            record_signals(out, C, B, m, int(G[G_N_INPUTS]) if m_rbf > 0 else 0, rec_sig[r])
            r += 1
        rec_left -= 1
        ok = math.isfinite(T1) and math.isfinite(T2)
        for j in range(5):
            ok = ok and math.isfinite(x[j])
        if ok:  # |position error| <= err_bound, compared squared (x is finite here)
            ex = x[0] - rk[0]
            ey = x[1] - rk[1]
            ok = ex * ex + ey * ey <= err_bound2
        if not ok:
            return -(r + 1)
        if k == n_ctrl:
            break
        a1 = abs(T1)
        a2 = abs(T2)
        ctl[CTL_SQ_SUM] += T1 * T1 + T2 * T2
        if a1 >= tlim * AT_LIMIT or a2 >= tlim * AT_LIMIT:  # at the limit, whichever stage capped it
            ctl[CTL_N_SAT] += 1.0
        ctl[CTL_PEAK] = max(ctl[CTL_PEAK], a1, a2)
        ctl[CTL_N_HELD] += 1.0
        v0 = x[3]
        w0 = x[4]
        g = hold(x, T1, T2, P, k * control_dt, plant_dt, n_sub, g, nd, D)
        if recorded:
            if P[P_REAL] != 0.0:
                T1 = min(max(T1, -P[P_TLIM]), P[P_TLIM])
                T2 = min(max(T2, -P[P_TLIM]), P[P_TLIM])
            rec_delta[r - 1, 2] = (x[3] - v0) / control_dt - b2n * (T1 + T2)
            rec_delta[r - 1, 3] = (x[4] - w0) / control_dt - b1n * (T1 - T2)
    return r


@njit(cache=True, error_model="numpy", fastmath=FASTMATH)
def run_one(kind, variant, G, b1n, b2n, P, ref, x0, noise, has_noise, amp, freq, phase, nd, C0, B0,
            n_sub, plant_dt, control_dt, n_ctrl, rec_every, err_bound, tlim,
            rec_state, rec_torque, rec_fhat, rec_wnorm, rec_delta, rec_sig, ctl):
    """Simulate one run through the closed-loop core; fills the record rows and returns the number of
    valid records (negative if the run diverged: ``-(valid + 1)``).

    ``rec_delta`` (rows as the other records, 4 columns): the lumped estimates ``dv_hat, dw_hat`` of the law
    (NaN unless ABHSMC with the lumped adaptation) and the true lumped terms of the period that follows the
    record, ``dv = (v_{k+1} - v_k)/control_dt - b2n u2``, ``dw = (omega_{k+1} - omega_k)/control_dt - b1n u1``
    with the true state and the applied (clipped) inputs ``u2 = T1 + T2``, ``u1 = T1 - T2``: what the law's
    nominal model ``v' = b2n u2 + dv``, ``omega' = b1n u1 + dw`` misses, averaged over the period.

    ``ctl`` (length :data:`N_CTL`) accumulates, over every control period that is held (at the control
    rate, whatever ``rec_every`` is): the sum of ``T1^2 + T2^2`` [N^2 m^2], the number of periods with a
    commanded wheel torque at or beyond ``tlim`` [N m] (inf: none; capped by the law's allocation or
    clipped by the plant), the peak ``|T|`` commanded [N m] and the
    number of held periods.

    Allocates the run's state, then runs its periods in :func:`run_loop`."""
    # RBF arrays padded to whole SIMD vectors (padding neurons: centre 0, width 1, h = 0)
    m = C0.shape[1]
    mp = (m + SIMD_PAD - 1) // SIMD_PAD * SIMD_PAD
    W = np.zeros((2, mp))
    C = np.zeros((D_MAX, mp))
    C[:, :m] = C0
    B = np.ones(mp)
    B[:m] = B0
    st = np.zeros(N_ST)
    h = np.zeros(2 * M_MAX)
    z = np.zeros(D_MAX)
    out = np.zeros(N_OUT)
    x = x0.copy()
    xm = np.zeros(5)
    D = np.empty((nd, ND_COLS))
    disturbance_table(amp, freq, phase, nd, plant_dt, D)
    return run_loop(kind, variant, G, b1n, b2n, P, ref, x, noise, has_noise, nd, D, m, W, C, B, st, h, z, out, xm,
                    n_sub, plant_dt, control_dt, n_ctrl, rec_every, err_bound, tlim,
                    rec_state, rec_torque, rec_fhat, rec_wnorm, rec_delta, rec_sig, ctl)


@njit(parallel=True, cache=True, error_model="numpy", fastmath=FASTMATH)
def run_batch(kind, variant, G, b1n, b2n, P, traj_idx, refs, x0, noise_idx, noise, n_dist, amp, freq, phase,
              n_neur, C0, B0, n_sub, plant_dt, control_dt, n_ctrl, rec_every, err_bound, tlim,
              rec_state, rec_torque, rec_fhat, rec_wnorm, rec_delta, rec_sig, ctl, status):
    """All runs of a batch, one per thread iteration (``prange``)."""
    n = kind.shape[0]
    for i in prange(n):
        ni = noise_idx[i]
        has_noise = ni >= 0
        nz = noise[max(ni, 0)]
        m = max(n_neur[i], 1)
        status[i] = run_one(kind[i], variant[i], G[i], b1n[i], b2n[i], P[i], refs[traj_idx[i]], x0[i], nz, has_noise,
                            amp[i], freq[i], phase[i], n_dist[i], C0[i, :, :m], B0[i, :m], n_sub, plant_dt,
                            control_dt, n_ctrl, rec_every, err_bound, tlim[i],
                            rec_state[i], rec_torque[i], rec_fhat[i], rec_wnorm[i], rec_delta[i],
                            rec_sig[i], ctl[i])
