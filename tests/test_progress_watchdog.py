"""The no-progress watchdog (nav.fallback.Fallback.watch_progress): a robot turning towards a path behind
it makes progress, a blocked robot or one turning back and forth does not, and a replanned path keeps the
progress made since the watchdog's reference."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path as FsPath

import numpy as np
import pytest

from nav.config import NavigatorConfig
from nav.fallback import Fallback, heading_error_to_path, remaining_length_m
from nav.follower import PathFollowerPlanner
from planner.types import Path

WORLD = FsPath(__file__).resolve().parents[1] / "examples" / "worlds" / "paper_experiment.yaml"


def straight_path(x0: float, x1: float, y: float = 0.0, n: int = 51) -> Path:
    xs = np.linspace(x0, x1, n)
    return Path(poses=np.column_stack([xs, np.full(n, y), np.zeros(n)]))


def watchdog(cfg: NavigatorConfig | None = None) -> tuple[Fallback, list[tuple[float, str, dict]]]:
    cfg = cfg or NavigatorConfig()
    events: list[tuple[float, str, dict]] = []
    fb = Fallback(cfg, PathFollowerPlanner(cfg), surroundings=None,
                  event=lambda t_s, kind, **detail: events.append((t_s, kind, detail)))
    return fb, events


def drive(fb: Fallback, path: Path, poses, dt_s: float = 0.1) -> None:
    for i, pose in enumerate(poses):
        fb.watch_progress(i * dt_s, np.array([*pose, 0.0, 0.0]), path)


def test_remaining_length_and_heading_error_on_a_straight_path():
    path = straight_path(0.0, 5.0)
    assert remaining_length_m(path, [1.5, 0.3, 0.0]) == pytest.approx(3.5)
    # facing away from the path ahead: pi; facing it: 0; at a right angle to a point 3 m ahead of (1, 0)
    assert heading_error_to_path(path, [1.0, 0.0, math.pi], 3.0) == pytest.approx(math.pi)
    assert heading_error_to_path(path, [1.0, 0.0, 0.0], 3.0) == pytest.approx(0.0)
    assert heading_error_to_path(path, [1.0, -3.0, 0.0], 3.0) == pytest.approx(math.pi / 4)


def test_a_blocked_robot_reports_no_progress_after_the_timeout():
    cfg = NavigatorConfig()
    fb, events = watchdog(cfg)
    path = straight_path(0.0, 5.7)
    drive(fb, path, [(0.0, 0.0, 0.0)] * 60)  # 6 s standing still, facing the path
    kinds = [(round(t, 1), k) for t, k, _ in events]
    assert kinds == [(4.1, "no_progress")]  # the first cycle past progress_timeout_s (4 s)
    assert events[0][2]["remaining_m"] == pytest.approx(5.7)


def test_turning_back_and_forth_is_no_progress():
    fb, events = watchdog()
    path = straight_path(0.0, 5.0)
    # a robot oscillating in place between 0.2 rad and 1.2 rad off the path: after the first swing towards
    # it, the error never falls 0.5 rad below its best again
    headings = 0.7 + 0.5 * np.cos(np.arange(60) * 0.1 * 2 * math.pi / 2.0)
    drive(fb, path, [(0.0, 0.0, h) for h in headings])
    assert [k for _, k, _ in events] == ["no_progress"]


def test_turning_in_place_towards_a_path_behind_is_progress():
    fb, events = watchdog()
    path = straight_path(0.0, -5.0)  # the path runs behind the robot, which faces +x
    # a half turn at 0.5 rad/s (6.3 s, longer than the 4 s timeout), then driving at 0.2 m/s
    turn = [(0.0, 0.0, 0.05 * i) for i in range(int(math.pi / 0.05) + 1)]
    run = [(-0.02 * i, 0.0, math.pi) for i in range(40)]
    drive(fb, path, turn + run)
    assert events == []
    # the same turn without the heading rule (the length alone) is reported as a stall
    fb, events = watchdog(replace(NavigatorConfig(), progress_min_turn_rad=10.0))  # more than any error
    drive(fb, path, turn + run)
    assert [k for _, k, _ in events] == ["no_progress"]


def test_a_replanned_path_keeps_the_progress_made_since_the_reference():
    fb, events = watchdog()
    old = straight_path(0.0, 5.0)
    fb.watch_progress(0.0, np.array([0.0, 0.0, 0.0, 0.0, 0.0]), old)
    x = np.array([0.08, 0.0, 0.0, 0.2, 0.0])  # 0.08 m done: less than progress_min_gain_m
    fb.watch_progress(0.4, x, old)
    new = straight_path(0.08, 5.2)  # replanned from the robot: 0.2 m longer to go
    fb.path_replaced(new, x, old)
    assert fb._progress_ref[1] == pytest.approx(5.0 + 0.2)  # the reference moved by the difference only
    # 0.03 m further: 0.11 m since the reference, progress (measuring again at x would call it 0.03 m)
    fb.watch_progress(0.6, np.array([0.11, 0.0, 0.0, 0.2, 0.0]), new)
    assert fb._progress_ref[0] == pytest.approx(0.6)
    assert events == []


@pytest.mark.slow
def test_a_goal_behind_the_robot_is_reached_without_a_false_alarm():
    """The demo's back-and-forth goals: from rest, a goal 4.39 m behind the robot."""
    from nav.navigator import NavState
    from nav.navsim import NavSimulation
    from nav.world import load_world

    world = load_world(WORLD)
    world = replace(world, robot=replace(world.robot, start=(1.115, 4.975, 0.0), initial_velocity=(0.0, 0.0)),
                    obstacles=())
    sim = NavSimulation(world, controller_id="abhsmc", seed=0)
    sim.set_goal(-3.275, 4.975)
    events = []
    while sim.t_s < 40 and sim.navigator.state not in (NavState.GOAL_REACHED, NavState.FAILED):
        sim.step()
        events.extend(sim.drain_events())
    assert sim.navigator.state is NavState.GOAL_REACHED
    kinds = [e["kind"] for e in events]
    assert "no_progress" not in kinds and "local_plan_fallback" not in kinds
