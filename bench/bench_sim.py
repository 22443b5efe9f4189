"""Closed-loop simulation speed: the compiled batch engine vs python-control.

Run: ``.venv/bin/python bench/bench_sim.py [--runs 1000] [--duration 20]``

Scenario: ABHSMC (corrected variant, Table 2 gains, 30 neurons) tracking the paper's straight line
q_r1 for 20 s from a 5 cm offset, nominal robot, no disturbance.

Peer: ``control.input_output_response`` (python-control) on ONE ``NonlinearIOSystem`` holding the
plant and the controller's adaptive states (the continuous-time form of eq. 43: W' = gamma lambda S2 h,
c' = gamma_c c S2, b' = gamma_b b S2), integrated by ``solve_ivp`` (RK45, rtol 1e-6).  To be generous
to the peer its right-hand side calls our compiled control law (``controller.kernel_abi.compiled_law().control_step``
with dt = 0, i.e. no discrete update) instead of a numpy re-implementation.

Ours: :func:`sim.engine.simulate` with control period = plant step (the controller is then the
Euler discretisation of the same continuous law).  "Equal accuracy": the step is halved from 1 ms
until our final state agrees with python-control's to 1e-4 (max abs over x, y, theta, v, omega);
that step is used for all timings.  Timings are the best of a few repetitions (shared machine), for
the peer too, whose compiled control law is loaded before its timing as ours is.
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np


def scenario():
    from sim.trajectories import LineTrajectory

    return LineTrajectory(), np.array([0.0, 0.05, math.pi / 4, 0.0, 0.0])


def python_control_run(duration_s: float, reps: int = 3):
    import control

    from controller import kernel_abi as K
    from controller.gains import ABHSMCGains
    from sim.dynamics import RobotParams, dynamics

    law = K.compiled_law()
    traj, x0 = scenario()
    g = ABHSMCGains()
    G = g.to_array("corrected")
    C0, B0 = g.initial_network("corrected")
    m, d = C0.shape
    p = RobotParams()
    b1, b2 = p.b1, p.b2
    h = np.zeros(2 * K.M_MAX)
    z = np.zeros(K.D_MAX)
    out = np.zeros(K.N_OUT)
    st = np.zeros(K.N_ST)
    Cfull = np.zeros((m, K.D_MAX))
    lam1, beta1 = g.lam1, g.beta1

    def rhs(t, X, u, params):
        x = X[:5]
        W = X[5:5 + 2 * m].reshape(2, m).copy()
        Cfull[:, :d] = X[5 + 2 * m:5 + 2 * m + m * d].reshape(m, d)
        B = X[5 + 2 * m + m * d:].copy()
        q, dq, ddq = traj.sample(t)
        ref = np.concatenate((q, dq, ddq))
        law.control_step(K.KIND_ABHSMC, K.VARIANT_CORRECTED, G, b1, b2, x, ref, 0.0, W, Cfull, B, st, h, z, out)
        S2 = out[K.OUT_S2]
        cp, sp = math.cos(q[2]), math.sin(q[2])
        dW = np.concatenate(((g.gamma1 * (lam1 * cp - beta1 * sp) * S2) * h[:m],
                             (g.gamma2 * (lam1 * sp + beta1 * cp) * S2) * h[:m]))
        dC = g.gamma_c * S2 * Cfull[:, :d].ravel()
        dB = g.gamma_b * S2 * B
        return np.concatenate((dynamics(t, x, out[:2], p), dW, dC, dB))

    n_states = 5 + 2 * m + m * d + m
    sys_ = control.nlsys(rhs, None, states=n_states, inputs=0, outputs=n_states, name="abhsmc_loop")
    X0 = np.concatenate((x0, np.zeros(2 * m), C0.ravel(), B0))
    T = np.linspace(0.0, duration_s, 201)
    # load (or, after an edit of the kernels, compile) the compiled control law outside the timing,
    # as ours() does for its kernel: otherwise the first run charges that one-off cost to the peer
    rhs(0.0, X0, None, None)
    wall = cpu = math.inf
    for _ in range(reps):  # best of a few, like ours (shared machine)
        t0, c0 = time.perf_counter(), time.process_time()
        resp = control.input_output_response(sys_, T, 0.0, X0, solve_ivp_method="RK45",
                                             solve_ivp_kwargs={"rtol": 1e-6})
        wall, cpu = min(wall, time.perf_counter() - t0), min(cpu, time.process_time() - c0)
    return wall, cpu, np.asarray(resp.states)[:5, -1]


def ours(n_runs: int, dt: float, duration_s: float, reps: int):
    from sim.engine import RunSpec, simulate

    traj, x0 = scenario()
    specs = [RunSpec("abhsmc", "corrected", x0=x0, trajectory=traj, duration_s=duration_s, plant_dt_s=dt,
                     control_dt_s=dt, record_every=max(1, int(round(0.1 / dt)))) for _ in range(n_runs)]
    simulate(specs[:1])  # compile / load cache outside the timing
    best = best_cpu = math.inf
    res = None
    for _ in range(reps):
        t0, c0 = time.perf_counter(), time.process_time()
        res = simulate(specs)
        best = min(best, time.perf_counter() - t0)
        best_cpu = min(best_cpu, time.process_time() - c0)
    return best, best_cpu, res[0].state[-1], int(round(duration_s / dt))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=1000, help="batch size N for the batch timing")
    ap.add_argument("--duration", type=float, default=20.0, help="simulated time per run [s]")
    args = ap.parse_args(argv)

    print("python-control input_output_response (RK45, rtol 1e-6) ...", file=sys.stderr)
    t_pc, c_pc, xf_pc = python_control_run(args.duration)
    print(f"python-control: {t_pc:.3f} s wall ({c_pc:.3f} s CPU) per run, final state "
          f"{np.array2string(xf_pc, precision=6)}")

    dt = 1e-3
    while True:
        t1, c1, xf, n_steps = ours(1, dt, args.duration, reps=3)
        diff = float(np.max(np.abs(xf - xf_pc)))
        print(f"ours dt = {dt:.2e} s: final-state difference to python-control {diff:.2e}")
        if diff <= 1e-4 or dt < 1e-5:
            break
        dt /= 2
    if diff > 1e-4:
        print("could not reach 1e-4 agreement; ratios below are NOT at equal accuracy")
    tN, cN, _, _ = ours(args.runs, dt, args.duration, reps=2)
    print(f"ours N=1:    {t1 * 1e3:.2f} ms wall ({c1 * 1e3:.2f} ms CPU) per run, "
          f"{n_steps / t1:,.0f} closed-loop steps/s (dt = {dt:.2e} s)")
    print(f"ours N={args.runs}: {tN:.3f} s wall ({cN:.3f} s CPU, all threads) per batch, "
          f"{tN / args.runs * 1e3:.3f} ms wall per run, {args.runs * n_steps / tN:,.0f} steps/s")
    r1, rN = t_pc / t1, t_pc / (tN / args.runs)
    print(f"ratio single run vs python-control (wall): {r1:.1f}x   (goal >= 10x)  {'OK' if r1 >= 10 else 'MISSED'}")
    print(f"ratio batch per-run rate vs python-control (wall): {rN:.1f}x   (goal >= 300x)  "
          f"{'OK' if rN >= 300 else 'MISSED'}")
    # CPU-time ratios are robust to other processes on a shared machine (not to the core count)
    print(f"ratio single run (CPU time): {c_pc / c1:.1f}x;  batch per run (CPU time): {c_pc / (cN / args.runs):.1f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
