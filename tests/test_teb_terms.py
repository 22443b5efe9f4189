"""Finite-difference checks of every TEB cost term's analytic Jacobian, and the penalties."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner.teb.band import TimedElasticBand
from planner.teb.terms import acceleration, kinematics, obstacle, time_optimal, velocity, via_point
from planner.teb.terms._common import nb_below, nb_interval


def _random_band(rng: np.random.Generator, n: int = 9) -> TimedElasticBand:
    # a wiggly band with mixed forward/backward segments, turns and velocities that hit the bounds
    s = np.cumsum(rng.uniform(0.05, 0.2, n))
    poses = np.column_stack([s, 0.2 * np.sin(s * 3) + rng.normal(0, 0.03, n), rng.uniform(-3, 3, n)])
    dts = rng.uniform(0.1, 0.5, n - 1)
    return TimedElasticBand(poses, dts)


def _dense(block, size: int) -> np.ndarray:
    J = np.zeros((len(block.r), size))
    np.add.at(J, (block.rows, block.cols), block.vals)
    return J


def _fd(fun, z: np.ndarray, h: float = 1e-7) -> np.ndarray:
    r0 = fun(z)
    J = np.zeros((len(r0), len(z)))
    for j in range(len(z)):
        zp, zm = z.copy(), z.copy()
        zp[j] += h
        zm[j] -= h
        J[:, j] = (fun(zp) - fun(zm)) / (2 * h)
    return J


OBST = np.array([[0.5, 0.1], [0.9, -0.2], [1.2, 0.3]])

TERMS = {
    "velocity": lambda p, t: velocity.residuals(p, t, max_vel_x=0.4, max_vel_x_backwards=0.2, max_vel_theta=0.3,
                                                eps=0.1, weight_v=2.0, weight_w=1.0),
    "acceleration": lambda p, t: acceleration.residuals(p, t, acc_lim_x=0.5, acc_lim_theta=0.5, eps=0.1,
                                                        weight_acc_x=1.0, weight_acc_theta=1.0,
                                                        start_velocity=(0.25, 0.1), goal_velocity=(0.0, 0.0)),
    "kinematics": lambda p, t: kinematics.residuals(p, t, weight_nh=1000.0, weight_forward=1.0),
    "time_optimal": lambda p, t: time_optimal.residuals(p, t, weight=1.0),
    "obstacle": lambda p, t: obstacle.residuals(
        p, t, pose_idx=np.repeat(np.arange(1, len(p) - 1), 3), centres=np.tile(OBST, (len(p) - 2, 1)),
        radii=np.tile([0.0, 0.05, 0.1], len(p) - 2), robot_radius=0.1, min_obstacle_dist=0.2,
        inflation_dist=0.6, eps=0.1, weight_obstacle=50.0, weight_inflation=0.1),
    "via_point": lambda p, t: via_point.residuals(p, t, pose_idx=np.array([1, 3, 5]),
                                                  points=np.array([[0.3, 0.1], [0.6, 0.0], [1.0, 0.2]]), weight=1.0),
}


@pytest.mark.parametrize("name", sorted(TERMS))
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_term_jacobian_matches_finite_differences(name: str, seed: int) -> None:
    rng = np.random.default_rng(seed)
    band = _random_band(rng)
    z = band.to_vector()
    fn = TERMS[name]

    def r_of(zz):
        p, t = TimedElasticBand.split_vector(zz)
        return fn(p, t).r

    p, t = TimedElasticBand.split_vector(z)
    block = fn(p, t)
    assert len(block.r) > 0
    J = _dense(block, len(z))
    Jfd = _fd(r_of, z)
    # hinge kinks are measure-zero; random bands do not sit on them
    np.testing.assert_allclose(J, Jfd, atol=1e-5 * max(1.0, np.abs(Jfd).max()), rtol=1e-5)


def test_terms_are_active_in_the_fd_check() -> None:
    """The FD test above must exercise non-zero penalty slopes of every term, not only zeros."""
    band = _random_band(np.random.default_rng(0))
    for name, fn in TERMS.items():
        block = fn(band.poses, band.dts)
        assert np.count_nonzero(block.vals) > 0, name
        assert np.count_nonzero(block.r) > 0, name


def test_penalties_known_values() -> None:
    # the compiled hinge penalties every term uses: (value, slope) with the margin eps inside the bound
    got = [nb_interval(x, -0.2, 0.4, 0.1) for x in (-0.5, 0.0, 0.35, 0.5)]
    np.testing.assert_allclose(got, [(0.4, -1.0), (0.0, 0.0), (0.05, 1.0), (0.2, 1.0)])
    got = [nb_interval(x, -0.5, 0.5, 0.1) for x in (-1.0, 0.1, 1.0)]  # symmetric bound +-0.5
    np.testing.assert_allclose(got, [(0.6, -1.0), (0.0, 0.0), (0.6, 1.0)])
    got = [nb_below(x, 0.2, 0.1) for x in (0.0, 0.25, 0.5)]
    np.testing.assert_allclose(got, [(0.3, -1.0), (0.05, -1.0), (0.0, 0.0)])


def test_kinematics_residual_zero_on_circular_arc() -> None:
    # poses on a circle of radius 1 with tangent headings satisfy the non-holonomic constraint exactly
    phi = np.linspace(0, 1.2, 8)
    poses = np.column_stack([np.sin(phi), 1 - np.cos(phi), phi])
    block = kinematics.residuals(poses, np.full(7, 0.3), weight_nh=1000.0, weight_forward=1.0)
    np.testing.assert_allclose(block.r, 0.0, atol=1e-12)
    # driving the same arc backwards violates only the forward-drive preference
    back = poses.copy()
    back[:, 2] += np.pi
    r = kinematics.residuals(back, np.full(7, 0.3), weight_nh=0.0, weight_forward=1.0).r
    assert np.all(r > 0)


def test_banded_normal_equations_and_solve_match_dense_algebra() -> None:
    """The solver's banded JᵀJ/Jᵀr accumulation and Cholesky solve against dense numpy."""
    from planner.teb.config import TebConfig
    from planner.teb.problem import BandProblem, ObstacleSet
    from planner.teb.solver import banded_cholesky_solve, normal_equations

    rng = np.random.default_rng(5)
    band = _random_band(rng, n=12)
    prob = BandProblem(TebConfig(), (0.2, 0.0), (0.0, 0.0), ObstacleSet(OBST, np.zeros(3)),
                       via_points=np.array([[0.5, 0.0], [1.0, 0.1]]))
    prob.associate(band.poses)
    z = band.to_vector()
    r, J = prob.evaluate(z)
    Jd = J.toarray()
    A = Jd.T @ Jd
    nf = Jd.shape[1]
    ab, g = normal_equations(*prob.evaluate_triplets(z), nf, 3)
    full = np.zeros_like(A)
    for d in range(ab.shape[0]):
        idx = np.arange(nf - d)
        full[idx + d, idx] = ab[d, : nf - d]
    np.testing.assert_allclose(np.tril(full), np.tril(A), atol=1e-9)
    assert np.allclose(np.tril(A, -11), 0.0)  # half-bandwidth 10
    np.testing.assert_allclose(g, Jd.T @ r, atol=1e-9)
    lam = 1e-2
    x, ok = banded_cholesky_solve(ab, -g, lam)
    assert ok
    M = A + np.diag(lam * np.diag(A) + lam * 1e-6 + 1e-12)
    np.testing.assert_allclose(M @ x, -g, atol=1e-8 * max(1.0, np.abs(g).max()))


@pytest.mark.parametrize("weights", [{}, {"weight_viapoint": 0.0, "weight_inflation": 0.0, "weight_optimaltime": 0.0}])
def test_fused_evaluation_equals_per_term_builder(weights) -> None:
    """The solver's single-call evaluation must equal the builder's per-term evaluation."""
    from planner.teb.config import TebConfig
    from planner.teb.fused import evaluate, pack_params
    from planner.teb.problem import BandProblem, ObstacleSet

    band = _random_band(np.random.default_rng(7), n=15)
    prob = BandProblem(TebConfig(**weights), (0.3, -0.1), (0.0, 0.0), ObstacleSet(OBST, np.array([0.0, 0.05, 0.1])),
                       via_points=np.array([[0.5, 0.0], [1.0, 0.1]]))
    prob.associate(band.poses)
    z = band.to_vector()
    ref = prob.evaluate_triplets(z)
    prm, hs, hg = pack_params(prob)
    got = evaluate(z, prm, hs, hg, *prob.associations())
    np.testing.assert_allclose(got[0], ref[0], atol=1e-12)
    np.testing.assert_allclose(_dense_coo(got, len(z)), _dense_coo(ref, len(z)), atol=1e-12)
    assert np.all(np.diff(got[1]) >= 0)  # row-major, as the normal-equation kernel requires


def _dense_coo(t, size):
    r, rows, cols, vals = t
    J = np.zeros((len(r), size))
    np.add.at(J, (rows, cols), vals)
    return J


def test_builder_skips_zero_weight_terms() -> None:
    from planner.teb.config import TebConfig
    from planner.teb.problem import BandProblem, ObstacleSet

    band = _random_band(np.random.default_rng(1), n=10)
    obs = ObstacleSet(OBST, np.zeros(3))
    via = np.array([[0.5, 0.0]])
    full = BandProblem(TebConfig(), (0.0, 0.0), (0.0, 0.0), obs, via)
    full.associate(band.poses)
    assert set(full.term_functions()) == {"velocity", "acceleration", "kinematics", "time_optimal", "obstacle",
                                          "via_point"}
    cfg = TebConfig(weight_viapoint=0.0, weight_optimaltime=0.0, weight_max_vel_x=0.0, weight_max_vel_theta=0.0,
                    weight_obstacle=0.0, weight_inflation=0.0)
    some = BandProblem(cfg, (0.0, 0.0), (0.0, 0.0), obs, via)
    some.associate(band.poses)
    assert set(some.term_functions()) == {"acceleration", "kinematics"}
    # residual count drops accordingly (no rows of skipped terms)
    assert len(some.evaluate(band.to_vector())[0]) < len(full.evaluate(band.to_vector())[0])


@pytest.mark.parametrize("radii", [[0.1, -0.05, 0.0], [0.1, float("nan"), 0.0]])
def test_obstacle_set_refuses_negative_or_nan_radii(radii) -> None:
    from planner.teb.problem import ObstacleSet

    with pytest.raises(ValueError, match="radii must be finite and >= 0"):
        ObstacleSet(OBST, np.array(radii))


def test_close_pairs_equal_the_thresholded_clearance_matrix() -> None:
    rng = np.random.default_rng(11)
    for trial in range(300):
        n, m = int(rng.integers(1, 60)), int(rng.integers(1, 150))
        poses = rng.uniform(-2, 2, (n, 2))
        centres = rng.uniform(-3, 3, (m, 2))
        if trial % 2:  # costmap cells and poses on a grid: exact ties in |Δx|, |Δy|
            poses, centres = np.round(poses / 0.05) * 0.05, np.round(centres / 0.05) * 0.05
        radii = np.zeros(m) if trial % 3 == 0 else rng.uniform(0, 0.3, m)
        robot, cutoff = float(rng.choice([0.0, 0.22])), float(rng.choice([0.1, 1.0, 0.30000000000000004]))
        want = np.nonzero(obstacle.clearance(poses, centres, radii, robot) < cutoff)
        got = obstacle.close_pairs(poses, centres, radii, robot, cutoff)
        assert np.array_equal(got[0], want[0]) and np.array_equal(got[1], want[1])


@pytest.mark.parametrize("weights", [{}, {"weight_viapoint": 0.0, "weight_inflation": 0.0, "weight_optimaltime": 0.0},
                                     {"weight_max_vel_x": 0.0, "weight_max_vel_theta": 0.0, "weight_obstacle": 0.0}])
def test_cost_breakdown_is_exactly_the_per_term_sum_of_squares(weights) -> None:
    from planner.teb.config import TebConfig
    from planner.teb.problem import BandProblem, ObstacleSet

    band = _random_band(np.random.default_rng(13), n=15)
    for goal_velocity in [(0.0, 0.0), None]:
        prob = BandProblem(TebConfig(**weights), (0.3, -0.1), goal_velocity,
                           ObstacleSet(OBST, np.array([0.0, 0.05, 0.1])), via_points=np.array([[0.5, 0.0], [1.0, 0.1]]))
        prob.associate(band.poses)
        want = {name: float(np.sum(f(band.poses, band.dts).r ** 2)) for name, f in prob.term_functions().items()}
        assert prob.cost_breakdown(band.poses, band.dts) == want


def _column_banded_cholesky_solve(ab, b, lam):
    """Reference: the banded Cholesky solve on column-wise storage ``L[i − j, j]``, in plain Python floats."""
    bw, n = ab.shape[0] - 1, ab.shape[1]
    L = ab.tolist()
    for j in range(n):
        L[0][j] += lam * ab[0, j] + lam * 1e-6 + 1e-12
    for j in range(n):
        s = L[0][j]
        for k in range(max(0, j - bw), j):
            s -= L[j - k][k] * L[j - k][k]
        d = math.sqrt(s)
        L[0][j] = d
        for i in range(j + 1, min(j + bw + 1, n)):
            s = L[i - j][j]
            for k in range(max(0, i - bw), j):
                s -= L[i - k][k] * L[j - k][k]
            L[i - j][j] = s / d
    y = [0.0] * n
    for i in range(n):
        s = float(b[i])
        for k in range(max(0, i - bw), i):
            s -= L[i - k][k] * y[k]
        y[i] = s / L[0][i]
    x = [0.0] * n
    for i in range(n - 1, -1, -1):
        s = y[i]
        for k in range(i + 1, min(i + bw + 1, n)):
            s -= L[k - i][i] * x[k]
        x[i] = s / L[0][i]
    return np.array(x)


def test_banded_cholesky_solve_is_bit_identical_to_column_storage() -> None:
    """The row-wise factor storage of the solver must not change a single bit of the step."""
    from planner.teb.config import TebConfig
    from planner.teb.problem import BandProblem, ObstacleSet
    from planner.teb.solver import banded_cholesky_solve, normal_equations

    for seed in range(4):
        band = _random_band(np.random.default_rng(seed), n=14)
        prob = BandProblem(TebConfig(), (0.2, 0.0), (0.0, 0.0), ObstacleSet(OBST, np.zeros(3)),
                           via_points=np.array([[0.5, 0.0]]))
        prob.associate(band.poses)
        z = band.to_vector()
        ab, g = normal_equations(*prob.evaluate_triplets(z), 4 * band.n - 7, 3)
        for lam in (1e-9, 1e-2, 10.0):
            x, ok = banded_cholesky_solve(ab, -g, lam)
            assert ok and x.tobytes() == _column_banded_cholesky_solve(ab, -g, lam).tobytes()


def test_segment_speeds_are_the_velocities_of_segment_velocities() -> None:
    from planner.teb.terms._common import segment_speeds, segment_velocities

    for seed in range(20):
        band = _random_band(np.random.default_rng(seed), n=int(3 + seed))
        band.poses[seed % band.n, :2] = band.poses[(seed + 1) % band.n, :2]  # a zero-length segment too
        v, w = segment_speeds(band.poses, band.dts)
        sv = segment_velocities(band.poses, band.dts)
        assert v.tobytes() == sv.v.tobytes() and w.tobytes() == sv.w.tobytes()
