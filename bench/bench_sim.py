"""Closed-loop simulation speed: the compiled batch engine against its own RBF floor and python-control.

Run: ``.venv/bin/python bench/bench_sim.py [--runs 1000] [--duration 20] [--reps 5]``

Scenario: ABHSMC (corrected variant, Table 2 gains, 30 neurons) tracking the paper's straight line
q_r1 for 20 s from a 5 cm offset, nominal robot, no disturbance.

Targets, as ratios against a peer measured in the same process (the machine is shared, so every
figure is the median of ``--reps`` repetitions, printed with its spread):

* per closed-loop step, the batch costs <= 2x the RBF floor: the CPU time of the law's own hidden layer
  (``controller.kernel_abi.compiled_law().rbf_hidden_padded``, 30 neurons padded to 32, heading_velocity
  inputs) per call.  That layer (30 distances, exponents, exponentials, a normalisation) is work every
  ABHSMC step must do, whatever the engine; the rest of the step is the scalar law, the adaptation
  (eq. 43) and the RK4 plant.  The law alone (``control_step`` in a compiled loop, no plant, no
  engine) is measured beside it and printed as the same ratio, and so is one RK4 plant step: law plus plant
  is the least a closed-loop step can cost, whatever the engine does around them.  Measured, that bound is
  ~3.6x the floor (the law alone ~3.2x: its libm calls, sincos of the heading and of the reference
  heading, cos(steer_max), atan, and its scalar arithmetic and adaptation beside the layer), so <= 2x is not
  reachable by the engine: it would need a faster law, and under the fast-math flags (reassociation,
  contraction) any edit of the law's compiled function (its trigonometry passed in precomputed, for one)
  moves its results in the last bits (measured: up to 3e-13 in the law's outputs, 1.5e-8 relative in the
  paper study's metrics), which the study's bit-for-bit reproducibility does not allow.
* throughput (runs per second of wall time, two threads) rises or holds with batch size 1, 10, 100,
  ``--runs``.  Printed beside it: the cores the process obtained (CPU time / wall time); on a loaded
  machine that, not the engine, sets the wall rate.

python-control is kept as the external reference: ``control.input_output_response`` on ONE
``NonlinearIOSystem`` holding the plant and the controller's adaptive states (the continuous-time form
of eq. 43: W' = gamma lambda S2 h, c' = gamma_c c S2, b' = gamma_b b S2), integrated by ``solve_ivp``
(RK45, rtol 1e-6), its right-hand side calling our compiled control law (``control_step`` with dt = 0)
to be generous to it.  Our plant step is halved from 1 ms until our final state agrees with
python-control's to 1e-4 (max abs over x, y, theta, v, omega); that step is used for all timings.  A
batch rate of 300x python-control is NOT a target: with the peer at ~0.15 s per 20 s run it needs
about 22 ns of CPU per closed-loop step on the two cores, a third of the RBF floor alone.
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


def rbf_floor_and_law(n_calls: int = 400_000):
    """CPU ns per call of the RBF hidden layer (the floor), of the whole control law and of one RK4 plant
    step (``sim._kernels.rk4``, the bench's dt), one thread."""
    from numba import njit

    from controller import kernel_abi as K
    from controller.gains import ABHSMCGains
    from sim import _kernels as SK
    from sim.dynamics import RobotParams
    from sim.engine import plant_row

    law = K.compiled_law()
    rbf, step = law.rbf_hidden_padded, law.control_step

    @njit
    def rbf_loop(n, z, C, B, h):
        acc = 0.0
        for k in range(n):
            z[2] = 1e-3 * (k & 7)  # a varying input, so nothing is hoisted out of the loop
            rbf(z, 4, C, B, 30, 32, h)
            acc += h[0]
        return acc

    @njit
    def law_loop(n, G, xm, ref, W, C, B, st, h, z, out):
        acc = 0.0
        for k in range(n):
            xm[1] = 0.05 + 1e-6 * (k & 7)
            ref[0] = 5e-4 * k
            step(K.KIND_ABHSMC, K.VARIANT_CORRECTED, G, 10.0, 2.0, xm, ref, 1e-3, W, C, B, st, h, z, out)
            acc += out[K.OUT_T1]
        return acc

    rk4 = SK.rk4

    @njit
    def plant_loop(n, x, P):
        acc = 0.0
        for k in range(n):
            x[2] = 0.7 + 1e-6 * (k & 7)  # the heading varies (and the state stays put), so nothing is hoisted
            x[3] = 0.5
            x[4] = 0.1
            rk4(x, 0.3, 0.2, P, 1e-3)
            acc += x[0]
        return acc

    g = ABHSMCGains()
    G = g.to_array("corrected")
    C0, B0 = g.initial_network("corrected")
    C = np.zeros((K.D_MAX, 32))
    C[: C0.shape[1], :30] = C0.T
    B = np.ones(32)
    B[:30] = B0
    z = np.zeros(K.D_MAX)
    z[:4] = (math.cos(0.7), math.sin(0.7), 0.0, 0.0)
    h = np.zeros(2 * K.M_MAX)
    xm = np.array([0.0, 0.05, math.pi / 4, 0.0, 0.0])
    ref = np.zeros(9)
    ref[3] = 0.5

    def law_args():
        return G, xm, ref, np.zeros((2, 32)), C.copy(), B.copy(), np.zeros(2), h, z.copy(), np.zeros(K.N_OUT)

    rbf_loop(10, z, C, B, h)
    law_loop(10, *law_args())
    c0 = time.process_time()
    rbf_loop(n_calls, z, C, B, h)
    t_rbf = (time.process_time() - c0) / n_calls * 1e9
    a = law_args()
    c0 = time.process_time()
    law_loop(n_calls, *a)
    t_law = (time.process_time() - c0) / n_calls * 1e9
    P = plant_row(RobotParams(), False)
    xp = np.zeros(5)
    plant_loop(10, xp, P)
    c0 = time.process_time()
    plant_loop(n_calls, xp, P)
    t_plant = (time.process_time() - c0) / n_calls * 1e9
    return t_rbf, t_law, t_plant


def _med(xs) -> str:
    return f"{float(np.median(xs)):.3g} (spread {min(xs):.3g}-{max(xs):.3g})"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=1000, help="largest batch size N")
    ap.add_argument("--duration", type=float, default=20.0, help="simulated time per run [s]")
    ap.add_argument("--reps", type=int, default=5, help="repetitions of every measurement (median reported)")
    ap.add_argument("--no-python-control", action="store_true", help="skip the python-control reference "
                    "(plant step 1 ms)")
    args = ap.parse_args(argv)
    if args.runs < 1 or args.duration <= 0 or args.reps < 1:
        ap.error("--runs and --reps must be >= 1 and --duration > 0")

    dt = 1e-3
    t_pc = None
    if not args.no_python_control:
        print("python-control input_output_response (RK45, rtol 1e-6) ...", file=sys.stderr)
        t_pc, c_pc, xf_pc = python_control_run(args.duration)
        print(f"python-control: {t_pc:.3f} s wall ({c_pc:.3f} s CPU) per run, final state "
              f"{np.array2string(xf_pc, precision=6)}")
        while True:
            _, _, xf, _ = ours(1, dt, args.duration, reps=1)
            diff = float(np.max(np.abs(xf - xf_pc)))
            print(f"ours dt = {dt:.2e} s: final-state difference to python-control {diff:.2e}")
            if diff <= 1e-4 or dt < 1e-5:
                break
            dt /= 2
        if diff > 1e-4:
            print("could not reach 1e-4 agreement; the python-control ratio below is NOT at equal accuracy")

    sizes = sorted({1, 10, 100, args.runs} if args.runs >= 100 else {1, args.runs})
    floor, lawc, plant = [], [], []
    per_step = {n: [] for n in sizes}
    rate = {n: [] for n in sizes}
    cores = {n: [] for n in sizes}
    n_steps = int(round(args.duration / dt))
    for _ in range(args.reps):  # interleaved, so a burst of load on the shared machine hits all alike
        f, lw, pl = rbf_floor_and_law()
        floor.append(f)
        lawc.append(lw)
        plant.append(pl)
        for n in sizes:
            wall, cpu, _, n_steps = ours(n, dt, args.duration, reps=1)
            per_step[n].append(cpu / (n * n_steps) * 1e9 / f)  # ratio to this repetition's floor
            rate[n].append(n / wall)
            cores[n].append(cpu / wall)
    print(f"RBF floor (rbf_hidden_padded, 30 neurons): {_med(floor)} ns CPU per call")
    print(f"control law alone (control_step, ABHSMC corrected): {_med(lawc)} ns CPU per call, "
          f"{_med([a / b for a, b in zip(lawc, floor, strict=True)])}x the floor")
    print(f"one RK4 plant step (rk4): {_med(plant)} ns CPU per call; law + plant, the least a closed-loop step "
          f"costs: {_med([(a + p) / b for a, p, b in zip(lawc, plant, floor, strict=True)])}x the floor")
    # cores obtained = CPU time / wall time: below 2 the machine's other load, not the engine, sets the wall rate
    print(f"{'runs':>6} {'CPU per step / RBF floor':>34} {'runs/s (wall, 2 threads)':>36} {'cores obtained':>30}")
    for n in sizes:
        print(f"{n:>6} {_med(per_step[n]):>34} {_med(rate[n]):>36} {_med(cores[n]):>30}")
    # the parallel loop's own waste, independent of the machine's load: CPU per step on two threads (spinning
    # and idle waiting included) against one thread, same batch
    import numba

    threads = numba.get_num_threads()
    if threads > 1:
        par = []
        for _ in range(args.reps):
            numba.set_num_threads(1)
            _, c1, _, _ = ours(sizes[-1], dt, args.duration, reps=1)
            numba.set_num_threads(threads)
            _, c2, _, _ = ours(sizes[-1], dt, args.duration, reps=1)
            par.append(c2 / c1)
        print(f"batch of {sizes[-1]}: CPU per step on {threads} threads / on 1 thread: {_med(par)} "
              f"(1.0: the threads waste nothing; wall throughput then scales with the cores obtained)")
    big = float(np.median(per_step[sizes[-1]]))
    print(f"batch of {sizes[-1]}: {big:.2f}x the RBF floor per step (goal <= 2x)  {'OK' if big <= 2.0 else 'MISSED'}")
    med_rate = [float(np.median(rate[n])) for n in sizes]
    holds = all(b >= 0.9 * a for a, b in zip(med_rate, med_rate[1:], strict=False))
    print(f"throughput rises or holds (within 10 %) with batch size: {'OK' if holds else 'MISSED'}")
    if t_pc is not None:
        print(f"batch of {sizes[-1]} per-run rate vs python-control (wall): "
              f"{t_pc / (1.0 / float(np.median(rate[sizes[-1]]))):.1f}x (reference only, see the docstring)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
