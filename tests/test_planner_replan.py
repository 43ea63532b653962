"""Replanning state machine, collision-check trigger and braking fallback (seal_planner.core.replan)."""
from dataclasses import dataclass

import numpy as np
import pytest
from seal_msgs_py.types import Obstacle, State, Trajectory
from seal_planner.core.esdf import Esdf
from seal_planner.core.replan import Mode, ReplanConfig, Replanner, braking_trajectory, collision_check

RES = 0.1


def open_map(with_pillar=False):
    """10 x 10 x 4 m map; optionally a 1 m square pillar at x in [6, 7], y in [4.5, 5.5]."""
    occ = np.zeros((100, 100, 40), bool)
    if with_pillar:
        occ[60:70, 45:55, :] = True
    return Esdf.from_occupancy(occ, np.full(3, RES / 2), RES)


@dataclass
class Result:
    success: bool
    trajectory: Trajectory | None
    frs_radii: np.ndarray | None
    status: str = "success"
    message: str = ""


class LinePlanner:
    """Straight quintic from the start state to the goal at ~1.5 m/s (a stand-in with known output)."""

    class config:  # noqa: N801 - mimics PlannerConfig.delta
        delta = 0.1

    def __init__(self, fail=False):
        self.fail = fail
        self.starts = []

    def plan(self, start, goal, t0, esdf, obstacles, disturbance, initial_error=0.0):
        self.starts.append((t0, np.array(start)))
        if self.fail:
            return Result(False, None, None, "no_path", "forced failure")
        p0, v0, a0 = start
        T = max(np.linalg.norm(goal - p0) / 1.5, 1.0)
        tr = Trajectory.from_hermite([t0, t0 + T], [p0, goal], [v0, np.zeros(3)], [a0, np.zeros(3)])
        return Result(True, tr, np.full(int(T / 0.1) + 2, 0.35))


def straight_traj(t0=0.0):
    return Trajectory.from_hermite([t0, t0 + 6.0], [[1, 5, 1.5], [9, 5, 1.5]], np.zeros((2, 3)), np.zeros((2, 3)))


def test_collision_check_fires_for_crossing_obstacle_not_for_one_moving_away():
    esdf = open_map()
    tr = straight_traj()
    # the trajectory passes x = 5 at t = 3 s; an obstacle that will be at (5, 5) at t = 3 s
    crossing = Obstacle(id=1, position=[5.0, 2.0, 1.0], velocity=[0.0, 1.0, 0.0], radius=0.4, height=2.5, t=0.0)
    away = Obstacle(id=2, position=[5.0, 3.5, 1.0], velocity=[0.0, -1.0, 0.0], radius=0.4, height=2.5, t=0.0)
    radii = np.full(61, 0.35)
    hit = collision_check(tr, radii, 0.1, 0.0, 5.0, 0.05, esdf, [crossing], 0.0, 0.1, 0.25)
    assert not hit.ok and hit.kind == "obstacle 1" and abs(hit.t - 3.0) < 0.3
    clear = collision_check(tr, radii, 0.1, 0.0, 5.0, 0.05, esdf, [away], 0.0, 0.1, 0.25)
    assert clear.ok and clear.margin > 0.5
    # a static pillar on the path fires the static check
    static = collision_check(tr, radii, 0.1, 0.0, 5.0, 0.05, open_map(True), [], 0.0, 0.1, 0.25)
    assert not static.ok and static.kind == "static"


def test_braking_fallback_stops_within_limits():
    for v in ([3.0, 0.0, 0.0], [1.0, -2.0, 0.5], [0.0, 0.0, 0.0]):
        tr = braking_trajectory([0, 0, 1], v, [0.5, 0, 0], 2.0, a_brake=4.0)
        ts = np.linspace(tr.t0, tr.t_end, 400)
        assert np.max(np.linalg.norm(tr.acceleration(ts), axis=1)) <= 4.0 * 1.001
        assert np.allclose(tr.velocity(tr.t_end), 0, atol=1e-9) and np.allclose(tr.velocity(tr.t0), v)
        assert np.allclose(tr.acceleration(tr.t0), [0.5, 0, 0])


def test_replan_keeps_reference_continuous():
    esdf = open_map()
    planner = LinePlanner()
    rp = Replanner(ReplanConfig(period=0.5, latency=0.05), planner, r_ego=0.25, d_s=0.2)
    ok, _ = rp.set_goal([9.0, 5.0, 1.5], esdf)
    assert ok
    s = State(p=[1, 5, 1.5])
    tr1 = rp.update(0.0, s, esdf, [], None)
    assert tr1 is not None and rp.mode == Mode.EXECUTE
    assert rp.update(0.2, s, esdf, [], None) is None  # nothing due yet
    # move the goal: the next plan starts from the reference at t_now + latency
    rp.set_goal([8.0, 7.0, 2.0], esdf)
    tr2 = rp.update(1.0, State(p=tr1.position(1.0) + 0.2), esdf, [], None)
    t0 = 1.05
    assert tr2.t0 == pytest.approx(t0)
    for order in range(3):
        assert np.allclose(tr2.derivative(t0, order), tr1.derivative(t0, order), atol=1e-9)


def test_collision_trigger_replans_around_a_new_obstacle():
    esdf = open_map()
    rp = Replanner(ReplanConfig(period=100.0), LinePlanner(), r_ego=0.25, d_s=0.2)
    rp.set_goal([9.0, 5.0, 1.5], esdf)
    tr = rp.update(0.0, State(p=[1, 5, 1.5]), esdf, [], None)
    obstacle = Obstacle(id=5, position=[4.0, 5.0, 1.0], velocity=[0, 0, 0], radius=0.4, height=3.0, t=0.0)
    new = rp.update(0.5, State(p=tr.position(0.5)), esdf, [obstacle], None)
    assert new is not None and "collision check" in rp.message


def test_goal_outside_map_rejected_and_in_obstacle_moved():
    esdf = open_map(True)
    rp = Replanner(ReplanConfig(), LinePlanner(), r_ego=0.25, d_s=0.2)
    ok, why = rp.set_goal([20.0, 5.0, 1.5], esdf)
    assert not ok and "outside the map" in why and rp.mode == Mode.WAIT_GOAL
    ok, why = rp.set_goal([6.5, 5.0, 1.5], esdf)  # centre of the pillar
    assert ok and "moved" in why
    assert esdf.distance(rp.goal[None])[0] >= 0.45 and np.linalg.norm(rp.goal - [6.5, 5.0, 1.5]) < 1.2
    rp2 = Replanner(ReplanConfig(goal_search_radius=0.2), LinePlanner(), r_ego=0.25, d_s=0.2)
    ok, why = rp2.set_goal([6.5, 5.0, 1.5], esdf)
    assert not ok and "inside an obstacle" in why


def test_consecutive_failures_brake_then_emergency_stop():
    esdf = open_map()
    good = LinePlanner()
    rp = Replanner(ReplanConfig(period=0.2, max_failures=3), good, r_ego=0.25, d_s=0.2)
    rp.set_goal([9.0, 5.0, 1.5], esdf)
    tr = rp.update(0.0, State(p=[1, 5, 1.5]), esdf, [], None)
    good.fail = True
    # an obstacle appears on the path: the plan fails, the current trajectory is unsafe -> brake
    obstacle = Obstacle(id=5, position=[4.0, 5.0, 1.0], velocity=[0, 0, 0], radius=0.4, height=3.0, t=0.0)
    brake = rp.update(1.0, State(p=tr.position(1.0)), esdf, [obstacle], None)
    assert brake is not None and rp.braking
    assert np.allclose(brake.velocity(brake.t_end), 0)
    t = 1.0
    for _ in range(10):
        t += 0.6
        rp.update(t, State(p=brake.position(t)), esdf, [obstacle], None)
    assert rp.mode == Mode.EMERGENCY_STOP and "emergency stop after 3 failed plans" in rp.message
    # a new goal (and a working planner) leaves the emergency stop
    good.fail = False
    rp.set_goal([2.0, 8.0, 1.5], esdf)
    assert rp.update(t + 0.1, State(p=brake.position(t)), esdf, [obstacle], None) is not None
    assert rp.mode == Mode.EXECUTE


def test_goal_reached():
    esdf = open_map()
    rp = Replanner(ReplanConfig(period=100.0), LinePlanner(), r_ego=0.25, d_s=0.2)
    rp.set_goal([3.0, 5.0, 1.5], esdf)
    tr = rp.update(0.0, State(p=[1, 5, 1.5]), esdf, [], None)
    assert rp.update(tr.t_end + 0.1, State(p=[3.0, 5.05, 1.5]), esdf, [], None) is None
    assert rp.mode == Mode.GOAL_REACHED


def test_stale_obstacles_are_frozen_and_grown():
    from seal_planner.core.replan import conservative_obstacles

    fresh = Obstacle(id=1, position=[0, 0, 1], velocity=[1, 0, 0], radius=0.3, height=2.0, t=9.5)
    stale = Obstacle(id=2, position=[0, 0, 1], velocity=[0, 2, 0], radius=0.3, height=2.0, t=7.0)
    a, b = conservative_obstacles([fresh, stale], 10.0, 1.0)
    assert a is fresh
    assert np.allclose(b.position, [0, 2, 1]) and np.allclose(b.velocity, 0) and b.radius == pytest.approx(0.3 + 2 * 2.0)
