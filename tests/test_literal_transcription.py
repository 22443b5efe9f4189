"""The literal law equals a straight transcription of the paper's equations, written here.

The transcription below uses numpy, ``math.exp`` and the equations as printed: eq. 11 (heading
backstepping), eq. 25 (BHSMC) / eq. 33 (ABHSMC: eq. 25 with the estimates of eq. 32), eq. 31 (hidden
layer ``exp(-(|q - c_i|^2 + |q' - c_i|^2) / b_i^2)`` with one centre ``c_i`` in R^3 for q and q'),
eq. 32 (``f_hat = W^T h``) and eq. 43 (Euler-integrated adaptation of W, c, b, no projection).  Both
are driven with the same measured states along a 20 s closed-loop run (the plant integrated with the
compiled law's torques), each keeping its own adaptive state.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller import gains_from_dict, make_controller
from sim import _kernels as SK
from sim.disturbance import DisturbanceSpec
from sim.dynamics import RobotParams
from sim.engine import plant_row
from sim.trajectories import LineTrajectory, SineTrajectory


class PrintedABHSMC:
    """ABHSMC (and, with ``adaptive=False``, BHSMC) as printed, in world-frame errors."""

    def __init__(self, g, b1: float, b2: float, dt: float, adaptive: bool = True):
        self.g, self.b1, self.b2, self.dt, self.adaptive = g, b1, b2, dt, adaptive
        m = g.n_neurons if adaptive else 0
        self.W = np.zeros((2, m))
        self.c = np.repeat(np.linspace(-1.5, 1.5, m)[:, None], 3, axis=1)  # c_i in R^3, shared by q and q'
        self.b = np.full(m, g.width0 if adaptive else 1.0)

    def step(self, xm, ref):
        g, b1, b2 = self.g, self.b1, self.b2
        x, y, th, v, om = xm
        xr, yr, thr, dxr, dyr, dthr, ddxr, ddyr, ddthr = ref
        dx, dy = v * math.cos(th), v * math.sin(th)
        if self.adaptive:
            q = np.array([x, y, th])
            dq = np.array([dx, dy, om])
            h = np.array([math.exp(-(np.sum((q - ci) ** 2) + np.sum((dq - ci) ** 2)) / bi ** 2)
                          for ci, bi in zip(self.c, self.b, strict=True)])  # eq. 31
            f1, f2 = self.W @ h  # eq. 32
        else:
            f1, f2 = -om * v * math.sin(th), om * v * math.cos(th)  # eq. 2
        e1, e2, e3, e4 = x - xr, dx - dxr, y - yr, dy - dyr
        S1 = g.c1 * e1 + e2
        s2 = g.c2 * e3 + e4
        S2 = g.lam1 * S1 + g.beta1 * s2
        g1, g2 = b2 * math.cos(th), b2 * math.sin(th)
        sat = min(max(S2 / g.boundary_layer, -1.0), 1.0)
        u2 = -(g.lam1 * (f1 + g.c1 * e2 - ddxr) + g.beta1 * (f2 + g.c2 * e4 - ddyr) + g.k2 * S2 + g.eta2 * sat) \
            / (g.lam1 * g1 + g.beta1 * g2)  # eq. 25 / 33
        z1 = th - thr
        alpha1 = -g.a1 * z1 + dthr
        z2 = om - alpha1
        dalpha1 = -g.a1 * (om - dthr) + ddthr
        u1 = (-z1 - g.a2 * z2 + dalpha1) / b1  # eq. 11
        if self.adaptive:  # eq. 43, one Euler step
            self.W[0] += self.dt * g.gamma1 * g.lam1 * S2 * h
            self.W[1] += self.dt * g.gamma2 * g.beta1 * S2 * h
            self.c += self.dt * g.gamma_c * self.c * S2
            self.b += self.dt * g.gamma_b * self.b * S2
        return np.array([(u1 + u2) / 2.0, (u2 - u1) / 2.0])


def _run(cid: str, gains: dict, traj, x0, mass_kg: float = 25.0, duration_s: float = 20.0, dt: float = 1e-3):
    """Max |T_kernel - T_transcription| [N m] over the run and the largest |T| [N m]."""
    g = gains_from_dict(cid, gains)
    ctl = make_controller(cid, g, "literal", control_dt_s=dt)
    model = RobotParams().nominal_model()
    ref_impl = PrintedABHSMC(g, model.b1, model.b2, dt, adaptive=cid == "abhsmc")
    n = int(round(duration_s / dt))
    t = np.arange(n) * dt
    ref = np.concatenate(traj.sample(t), axis=1)
    dist = DisturbanceSpec(seed=7).torque(t)
    P = plant_row(RobotParams().with_mass(mass_kg), False)
    x = np.array(x0, dtype=float)
    worst, peak = 0.0, 0.0
    for k in range(n):
        T = ctl.step(x, ref[k])
        Tp = ref_impl.step(x.copy(), ref[k])
        worst = max(worst, float(np.max(np.abs(T - Tp))))
        peak = max(peak, float(np.max(np.abs(T))))
        SK.rk4(x, T[0] + dist[k, 0], T[1] + dist[k, 1], P, dt)
    assert np.all(np.isfinite(x))
    return worst, peak


@pytest.mark.parametrize("cid", ["abhsmc", "bhsmc"])
@pytest.mark.parametrize("traj, x0", [(SineTrajectory(), (0.8, 1.2, 0.0, 0.0, 0.0)),
                                      (LineTrajectory(), (-0.2, 0.2, 0.0, 0.0, 0.0))], ids=["sine", "line"])
def test_literal_kernel_equals_printed_equations_over_20s(cid, traj, x0):
    worst, peak = _run(cid, {}, traj, x0)
    assert peak > 10.0  # the run exercises the law (the start transient)
    assert worst <= 1e-12, f"max torque difference {worst:.3e} N m"


def test_transcription_sees_the_hidden_layer_form():
    """The comparison can fail: the normalised layer (2 b^2, softmax) differs from eq. 31 as printed."""
    worst, _ = _run("abhsmc", {"rbf_layer": "normalised"}, SineTrajectory(), (0.8, 1.2, 0.0, 0.0, 0.0),
                    duration_s=5.0)
    assert worst > 1e-4
    worst, _ = _run("abhsmc", {"projection": "on", "w_max": 0.05}, SineTrajectory(), (0.8, 1.2, 0.0, 0.0, 0.0),
                    duration_s=5.0)
    assert worst > 1e-6


def test_projection_bounds_do_not_act_on_the_literal_law():
    """The bounds are gains of the named deviation ``projection: on``: on the literal law (auto: off) a tight
    w_max changes nothing, bit for bit."""
    a, _ = _run("abhsmc", {}, SineTrajectory(), (0.8, 1.2, 0.0, 0.0, 0.0), duration_s=3.0)
    b, _ = _run("abhsmc", {"w_max": 0.05, "c_max": 0.5, "b_min": 0.99, "b_max": 1.01}, SineTrajectory(),
                (0.8, 1.2, 0.0, 0.0, 0.0), duration_s=3.0)
    assert a <= 1e-12 and b <= 1e-12  # both equal the transcription, which has no bounds
