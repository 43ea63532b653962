"""Planner on hard scenes, one test per failure mode: head-on mover (front end sees movers, stop
steps aside), goal near a wall in wind (shared goal rule, degraded clearance), a 1.2 m slot
(occupancy rounding, A* retry), an unreachable goal (proved at once, episode ends with no_path),
deterministic budgets, the FRS clearance that does not fit (degrade, reported), and a plan that
never raises on an absurd disturbance estimate."""
import math
from pathlib import Path

import numpy as np
import pytest
from seal_msgs_py.types import Disturbance, Obstacle, State
from seal_msgs_py.vehicle import load_vehicle
from seal_planner.core.config import load_planner_config
from seal_planner.core.esdf import Esdf
from seal_planner.core.kinodynamic_astar import AstarConfig, KinodynamicAstar
from seal_planner.core.optimizer import Planner
from seal_planner.core.replan import Mode, Replanner, evasive_stop
from seal_sim.core import obstacles as so

SUITE = Path(__file__).resolve().parents[1] / "seal_sim" / "config" / "scenarios" / "suite"
VEHICLE = load_vehicle()
R_EGO = VEHICLE.radius
LO, HI = np.array([0.0, -6.0, 0.0]), np.array([24.0, 6.0, 4.0])


def box_map(boxes, lo=LO, hi=HI, res=0.1) -> Esdf:
    """ESDF of axis-aligned boxes [(min, max)] through seal_sim's occupancy (as the simulator publishes it)."""
    arr = so.pack([so.BoxSpec(min=list(a), max=list(b)) for a, b in boxes], [], [])
    occ, origin = so.occupancy(arr, lo, hi, res)
    return Esdf.from_points(so.voxel_centres(occ, origin, res), lo, hi, res)


def head(p, v=(0, 0, 0)):
    return np.array([p, v, (0, 0, 0)], float)


def wind(force_y: float) -> Disturbance:
    return Disturbance(force=np.array([0.0, force_y, 0.0]), bound=np.full(3, 0.3 * abs(force_y) + 0.1))


@pytest.fixture(scope="module")
def planner():
    return Planner(load_planner_config(overrides={"deterministic": True}), VEHICLE)


@pytest.fixture(scope="module")
def open_map():
    return box_map([])


# --------------------------------------------------------------------------- head-on mover
HEAD_ON = Obstacle(id=1, position=[12.0, 0.0, 2.0], velocity=[-1.0, 0.0, 0.0], radius=0.4, height=4.0, t=0.0)


def test_front_end_passes_a_head_on_mover_on_one_side(open_map):
    """The column comes down the straight line: with the movers the seed keeps the dynamic clearance at
    its own timing (and so leaves the axis); without, it flies straight through the column's sweep."""
    astar = KinodynamicAstar(AstarConfig(v_max=2.5, a_max=3.0, time_budget=math.inf))
    movers = (np.array([[12.0, 0.0, 2.0, -1.0, 0.0, 0.0, 0.4, 2.0]]), np.array([4.0]))
    start, goal = np.array([2.0, 0.0, 1.5]), np.array([20.0, 0.0, 1.5])
    blind = astar.search(start, np.zeros(3), np.zeros(3), goal, open_map, 0.55)
    seen = astar.search(start, np.zeros(3), np.zeros(3), goal, open_map, 0.55, movers, 0.75)
    assert blind.success and seen.success

    def closest(res):
        c = np.array([12.0, 0.0]) + np.minimum(res.times, 4.0)[:, None] * np.array([-1.0, 0.0])
        inside = res.times <= 4.0
        return float(np.min(np.linalg.norm(res.positions[inside, :2] - c[inside], axis=1)) - 0.4)

    assert closest(blind) < 0.1
    assert closest(seen) >= 0.75 - 0.05
    assert np.max(np.abs(seen.positions[:, 1])) > 0.9  # stepped aside


def test_plan_around_a_head_on_mover_keeps_the_dynamic_clearance(planner, open_map):
    res = planner.plan(head([2.0, 0.0, 1.5]), [20.0, 0.0, 1.5], 0.0, open_map, [HEAD_ON])
    assert res.success, (res.status, res.message)
    cfg = planner.config
    assert res.min_dynamic_clearance >= R_EGO + cfg.d_c - cfg.clearance_tolerance


def test_stop_steps_out_of_a_movers_sweep(open_map):
    """Hovering on the column's line: the straight stop stays in its way, the evasive stop leaves it."""
    mover = Obstacle(id=1, position=[8.0, 0.0, 2.0], velocity=[-1.0, 0.0, 0.0], radius=0.4, height=4.0, t=0.0)
    p0 = np.array([4.0, 0.0, 1.5])
    tr = evasive_stop(p0, np.zeros(3), np.zeros(3), 0.0, 4.0, open_map, [mover], 0.55, 0.55)
    end = tr.position(tr.t_end)
    assert abs(end[1]) >= 1.0  # sideways, perpendicular to the mover's velocity
    ts = np.arange(0.0, 4.0, 0.05)
    P = tr.position(np.minimum(ts, tr.t_end))
    gap = np.linalg.norm(P[:, :2] - (mover.position[:2] + ts[:, None] * mover.velocity[:2]), axis=1) - mover.radius
    assert gap.min() >= 0.5
    assert np.max(np.linalg.norm(tr.acceleration(np.linspace(0, tr.t_end, 200)), axis=1)) <= 4.0 * 1.001


def test_braking_replanner_dodges_a_mover_instead_of_waiting(open_map):
    """While braking with failing plans, a mover that threatens the stop makes the replanner step aside."""
    class Failing:
        config = load_planner_config()

        def plan(self, *a, **k):
            from seal_planner.core.optimizer import PlanResult
            return PlanResult(None, "dynamic_clearance_violated", False, message="test")

    rp = Replanner(load_planner_config().replan, Failing(), R_EGO, 0.3)
    assert rp.set_goal([20.0, 0.0, 1.5], open_map)[0]
    st = State(p=np.array([4.0, 0.0, 1.5]))
    mover = Obstacle(id=1, position=[7.0, 0.0, 2.0], velocity=[-1.0, 0.0, 0.0], radius=0.4, height=4.0, t=0.0)
    tr = rp.update(0.0, st, open_map, [mover], None)  # first plan fails: brake (evasively)
    assert rp.braking and tr is not None
    assert abs(tr.position(tr.t_end)[1]) >= 1.0


# --------------------------------------------------------------------------- goal near a wall in wind
WALL = [((5.0, 3.0, 0.0), (22.0, 6.0, 4.0))]


def test_goal_near_a_wall_in_wind_is_accepted_by_both_and_flown_degraded(planner):
    esdf = box_map(WALL)
    goal = np.array([18.0, 2.38, 1.5])  # 0.62 m from the wall; the FRS clearance in this wind is larger
    rp = Replanner(planner.config.replan, planner, R_EGO, planner.config.d_s)
    ok, why = rp.set_goal(goal, esdf)
    assert ok and "accepted" in why
    rp.update(0.0, State(p=np.array([2.0, 0.0, 1.5])), esdf, [], wind(2.5))  # the node's state reports it
    st = rp.status()
    assert rp.mode == Mode.EXECUTE and st["degraded"] and st["clearance_cap"] == pytest.approx(0.62, abs=0.02)
    res = planner.plan(head([2.0, 0.0, 1.5]), goal, 0.0, esdf, [], wind(2.5))
    assert res.success, (res.status, res.message)
    assert res.frs_clearance > 0.65  # more than the goal has
    assert res.degraded and res.clearance_cap == pytest.approx(0.62, abs=0.02)
    assert "largest clearance that fits" in res.message
    # capped where the path is narrow (within 1 m of the goal), the full FRS radius elsewhere
    tk = res.trajectory.t0 + planner.config.delta * np.arange(res.frs_radii.size)
    near_goal = np.linalg.norm(res.trajectory.position(np.minimum(tk, res.trajectory.t_end)) - goal, axis=1) < 1.0
    assert np.any(near_goal) and np.all(res.frs_radii[near_goal] + planner.config.d_s <= res.clearance_cap + 1e-9)
    assert np.max(res.frs_radii) + planner.config.d_s > res.clearance_cap + 0.02
    assert res.reached_goal
    # the same rule rejects a goal closer than r_ego + d_s in both (the replanner moves it away)
    near = np.array([18.0, 2.5, 1.5])
    assert planner.plan(head([2.0, 0.0, 1.5]), near, 0.0, esdf, [], wind(2.5)).status == "goal_in_collision"
    ok, why = rp.set_goal(near, esdf)
    assert ok and "moved" in why


# --------------------------------------------------------------------------- narrow slots
def slot(width: float):
    return [((10.0, -6.0, 0.0), (10.6, 0.9, 4.0)), ((10.0, 0.9 + width, 0.0), (10.6, 6.0, 4.0))]


def test_slot_at_the_clearance_limit_keeps_its_width_and_is_planned_through(planner):
    esdf = box_map(slot(1.2))
    # 1.2 m wide in the map: the voxel centres either side of the middle are 0.55 m from the faces
    # (one voxel lost to rounding would leave 0.45 m on one side: "the clearance on a single line")
    band = np.array([[10.3, y, 1.5] for y in (1.45, 1.5, 1.55)])
    np.testing.assert_allclose(esdf.distance(band), 0.55, atol=1e-9)
    base = Planner(load_planner_config(overrides={"deterministic": True, "frs": False}), VEHICLE)
    res = base.plan(head([2.0, 0.0, 1.5]), [20.0, 0.0, 1.5], 0.0, esdf)
    assert res.success, (res.status, res.message)
    p = res.trajectory.position(res.trajectory.sample_times(0.01))
    through = np.abs(p[:, 0] - 10.3) < 0.3
    assert np.all((p[through, 1] > 0.9 + R_EGO) & (p[through, 1] < 2.1 - R_EGO))


def test_astar_retries_at_half_resolution_when_the_first_share_is_spent():
    """A budget the coarse search cannot finish in: the half-resolution retry gets the rest."""
    esdf = box_map(slot(1.2))
    cfg = AstarConfig(v_max=2.5, a_max=3.0, time_budget=math.inf, max_expansions=400, first_search_share=0.05)
    res = KinodynamicAstar(cfg).search([2.0, 0.0, 1.5], np.zeros(3), np.zeros(3), [20.0, 0.0, 1.5], esdf, 0.55)
    assert res.expanded > 0.05 * 400  # the retry ran after the first share was used up
    one = KinodynamicAstar(AstarConfig(v_max=2.5, a_max=3.0, time_budget=math.inf, max_expansions=20,
                                       first_search_share=1.0))
    assert one.search([2.0, 0.0, 1.5], np.zeros(3), np.zeros(3), [20.0, 0.0, 1.5], esdf, 0.55).status == "budget_exhausted"
    assert res.success, (res.status, res.message)


def test_frs_clearance_that_does_not_fit_a_slot_degrades_instead_of_failing(planner):
    esdf = box_map(slot(1.3))
    res = planner.plan(head([2.0, 0.0, 1.5]), [20.0, 0.0, 1.5], 0.0, esdf, [], wind(3.0))
    assert res.success, (res.status, res.message)
    assert res.frs_clearance > 0.65  # more than half the slot: it cannot fit
    assert res.degraded and 0.55 - 1e-9 <= res.clearance_cap < res.frs_clearance
    assert "degraded" in res.message


# --------------------------------------------------------------------------- unreachable goal
ROOM = [((17.0, -3.0, 0.0), (23.0, -2.7, 4.0)), ((17.0, 2.7, 0.0), (23.0, 3.0, 4.0)),
        ((17.0, -3.0, 0.0), (17.3, 3.0, 4.0)), ((22.7, -3.0, 0.0), (23.0, 3.0, 4.0))]


def test_unreachable_goal_is_proved_at_once_and_stops_the_replanner(planner):
    esdf = box_map(ROOM)
    res = planner.plan(head([2.0, 0.0, 1.5]), [20.0, 0.0, 1.5], 0.0, esdf)
    assert res.status == "no_path" and res.unreachable
    assert "unreachable" in res.message
    rp = Replanner(planner.config.replan, planner, R_EGO, planner.config.d_s)
    assert rp.set_goal([20.0, 0.0, 1.5], esdf)[0]
    rp.update(0.0, State(p=np.array([2.0, 0.0, 1.5])), esdf, [], None)
    assert rp.mode == Mode.EMERGENCY_STOP and rp.stop_code == "no_path"
    assert rp.status()["stop_code"] == "no_path"


def test_unreachable_episode_ends_with_no_path_within_2_s():
    import closed_loop

    r = closed_loop.fly(SUITE / "unreachable.yaml", planner="seal", seed=0)
    assert r["reason"] == "no_path" and not r["success"] and not r["collision"]
    assert r["time_s"] <= 2.0


# --------------------------------------------------------------------------- determinism, robustness
def test_deterministic_budgets_ignore_the_wall_clock():
    """Absurdly small wall-clock budgets: with deterministic the plans are unaffected and identical."""
    esdf = box_map(slot(1.2) + WALL)
    cfg = load_planner_config(overrides={"deterministic": True, "time_budget": 1e-9, "astar": {"time_budget": 1e-12}})
    a, b = Planner(cfg, VEHICLE), Planner(cfg, VEHICLE)
    ra = a.plan(head([2.0, 0.0, 1.5]), [20.0, 0.0, 1.5], 0.0, esdf, [HEAD_ON], wind(1.0))
    rb = b.plan(head([2.0, 0.0, 1.5]), [20.0, 0.0, 1.5], 0.0, esdf, [HEAD_ON], wind(1.0))
    assert ra.success, (ra.status, ra.message)
    assert ra.iterations == rb.iterations and ra.evaluations == rb.evaluations
    np.testing.assert_array_equal(ra.trajectory.coeffs, rb.trajectory.coeffs)
    live = Planner(load_planner_config(overrides={"astar": {"time_budget": 1e-12}}), VEHICLE)
    assert live.plan(head([2.0, 0.0, 1.5]), [20.0, 0.0, 1.5], 0.0, esdf).status == "budget_exhausted"


def test_plan_never_raises_on_an_absurd_disturbance(planner, open_map, monkeypatch):
    huge = Disturbance(force=np.array([1e300, -1e300, 1e300]), bound=np.full(3, 1e300))
    res = planner.plan(head([2.0, 0.0, 1.5]), [10.0, 0.0, 1.5], 0.0, open_map, [], huge)
    assert res.disturbance_clipped and "plausibility" in res.message
    assert res.status in ("success", "clearance_violated", "no_path", "budget_exhausted", "limits_violated")

    def boom(*a, **k):
        raise np.linalg.LinAlgError("singular")

    p2 = Planner(load_planner_config(overrides={"deterministic": True}), VEHICLE)
    monkeypatch.setattr(p2.frs, "radii", boom)
    res = p2.plan(head([2.0, 0.0, 1.5]), [10.0, 0.0, 1.5], 0.0, open_map, [], wind(1.0))
    assert res.status == "planner_error" and "LinAlgError" in res.message and not res.success
