"""Planner API: plans on seeded forest maps (collision-free with clearance, within limits,
continuous start), FRS-on vs FRS-off clearance, moving obstacles, honest failures, config."""
import math

import bench_planner as bp
import numpy as np
import pytest
from seal_msgs_py.params import config_from_dict, to_dict
from seal_msgs_py.types import Disturbance, Obstacle, State
from seal_msgs_py.vehicle import load_vehicle
from seal_planner.core.config import PlannerConfig, load_planner_config
from seal_planner.core.esdf import Esdf
from seal_planner.core.optimizer import Planner

VEHICLE = load_vehicle()


@pytest.fixture(scope="module")
def forests():
    """Three seeded 20 m x 10 m forests (0.1 m voxels)."""
    return {seed: bp.build_forest(size=(20.0, 10.0), density=0.09, seed=seed) for seed in (3, 4, 5)}


@pytest.fixture(scope="module")
def planner():
    return Planner(load_planner_config(overrides={"time_budget": 2.0, "astar": {"time_budget": 2.0}}), VEHICLE)


def _head(p, v=(0, 0, 0), a=(0, 0, 0)):
    return np.array([p, v, a], float)


def _verify(res, arr, cfg, start, t0, goal=None):
    """Independent checks of a successful plan against the exact obstacle geometry."""
    assert res.success, (res.status, res.message)
    tr = res.trajectory
    assert tr.t0 == t0
    # continuous start state
    for k in range(3):
        assert np.allclose(tr.derivative(t0, k), start[k], atol=1e-7)
    # ends at rest (at the goal when reached)
    assert np.allclose(tr.velocity(tr.t_end), 0.0, atol=1e-6)
    if goal is not None and res.reached_goal:
        assert np.linalg.norm(tr.position(tr.t_end) - goal) < 1e-6
    t = tr.sample_times(0.01)
    p, v, a = tr.position(t), tr.velocity(t), tr.acceleration(t)
    clear = bp.exact_clearance(arr, p)
    dq = np.interp(t - t0, cfg.delta * np.arange(res.frs_radii.size), res.frs_radii)
    assert np.all(res.frs_radii >= VEHICLE.radius - 1e-12)
    assert res.frs_radii.size >= math.ceil(tr.duration / cfg.delta)
    # collision-free with the FRS tube, and the clearance d_s kept up to the check tolerance
    # (plus half a voxel: the ESDF is the voxelised map, this check uses the exact shapes)
    assert np.all(clear > dq), float(np.min(clear - dq))
    assert np.all(clear >= dq + cfg.d_s - cfg.clearance_tolerance - 0.05), float(np.min(clear - dq - cfg.d_s))
    assert np.max(np.linalg.norm(v, axis=1)) <= cfg.v_max * (1 + cfg.limit_tolerance)
    assert np.max(np.linalg.norm(a, axis=1)) <= cfg.a_max * (1 + cfg.limit_tolerance)
    return clear


@pytest.mark.slow
@pytest.mark.parametrize("seed", [3, 4, 5])
def test_plans_on_random_forests(seed, forests, planner):
    esdf, arr, lo, hi = forests[seed]
    rng = np.random.default_rng(seed)
    cfg = planner.config
    dist = bp.wind_disturbance(VEHICLE, 5.0)
    pairs = bp.sample_pairs(esdf, 4, rng, VEHICLE.radius + cfg.d_s + 0.5, lo, hi, 6.0, 15.0)
    for i, (a, b) in enumerate(pairs):
        v0 = rng.normal(scale=0.5, size=3) * [1, 1, 0.2]
        start = _head(a, v0)
        t0 = 100.0 + i
        res = planner.plan(start, b, t0, esdf, [], dist)
        _verify(res, arr, cfg, start, t0, b)
        assert res.reached_goal
        assert res.iterations > 0 and res.evaluations >= res.iterations
        assert res.total_ms >= res.astar_ms and res.optimize_ms > 0 and res.frs_ms > 0
        assert abs(res.min_clearance - float(np.min(esdf.distance(res.trajectory.position(
            res.trajectory.sample_times(0.01)))))) < 0.02


def _pillar_map():
    """A 12 m x 6 m box with one pillar (radius 0.4 m) next to the straight line start-goal."""
    res = 0.1
    n = (120, 60, 30)
    origin = np.array([0.05, -2.95, 0.05])
    c = origin + res * np.stack(np.meshgrid(*[np.arange(k) for k in n], indexing="ij"), axis=-1)
    occ = np.hypot(c[..., 0] - 6.0, c[..., 1] - 0.25) < 0.4
    return Esdf.from_occupancy(occ, origin, res, ground_z=None)


def test_frs_keeps_more_clearance_under_large_disturbance():
    esdf = _pillar_map()
    big = Disturbance(force=[0.0, 2.5, 0.0], bound=[1.5, 2.5, 0.5])
    start, goal = _head([1.5, 0.0, 1.5]), np.array([10.5, 0.0, 1.5])
    base = {"time_budget": 2.0, "astar": {"time_budget": 2.0}}
    on = Planner(load_planner_config(overrides={**base, "frs": True}), VEHICLE).plan(start, goal, 0.0, esdf, [], big)
    off = Planner(load_planner_config(overrides={**base, "frs": False}), VEHICLE).plan(start, goal, 0.0, esdf, [], big)
    assert on.success and off.success, (on.status, on.message, off.status, off.message)
    assert np.allclose(off.frs_radii, VEHICLE.radius)
    assert np.max(on.frs_radii) > VEHICLE.radius + 0.2  # the disturbance inflates the tube
    assert on.min_clearance > off.min_clearance + 0.15, (on.min_clearance, off.min_clearance)
    # each keeps its own required clearance (the check's tolerance)
    cfg = on_cfg = load_planner_config()
    assert off.min_clearance >= VEHICLE.radius + cfg.d_s - cfg.clearance_tolerance
    assert on.min_margin >= -on_cfg.clearance_tolerance


def test_moving_obstacle_is_avoided_at_the_sample_times():
    esdf = Esdf.from_occupancy(np.zeros((120, 60, 30), bool), [0.05, -2.95, 0.05], 0.1, ground_z=None)
    planner = Planner(load_planner_config(overrides={"time_budget": 2.0}), VEHICLE)
    start, goal = _head([1.5, 0.0, 1.5]), np.array([10.5, 0.0, 1.5])
    free = planner.plan(start, goal, 5.0, esdf, [], None)
    assert free.success
    # where the obstacle-free plan is at t0 + 2 s, put a crossing cylinder at that moment
    meet = free.trajectory.position(5.0 + 2.0)
    ob = Obstacle(id=7, position=meet - [0.0, 1.5, 0.0], velocity=[0.0, 0.75, 0.0], radius=0.4, height=3.0, t=5.0)
    res = planner.plan(start, goal, 5.0, esdf, [ob], None)
    assert res.success, (res.status, res.message)
    cfg = planner.config
    t = res.trajectory.sample_times(0.01)
    p = res.trajectory.position(t)
    c = ob.predict(t)
    d = np.hypot(p[:, 0] - c[:, 0], p[:, 1] - c[:, 1]) - ob.radius  # within the obstacle's height
    assert np.min(d) >= VEHICLE.radius + cfg.d_c - cfg.clearance_tolerance
    assert abs(res.min_dynamic_clearance - np.min(d)) < 0.02
    # the obstacle-free plan would have hit it
    pf = free.trajectory.position(t)
    assert np.min(np.hypot(pf[:, 0] - c[:, 0], pf[:, 1] - c[:, 1]) - ob.radius) < VEHICLE.radius


def test_state_input_yaw_and_failures():
    esdf = _pillar_map()
    planner = Planner(load_planner_config(overrides={"time_budget": 2.0}), VEHICLE)
    st = State.from_euler([1.5, 0.0, 1.5], [0.5, 0.0, 0.0], [0.0, 0.0, 0.7])
    res = planner.plan(st, [10.5, -1.0, 1.5], 2.0, esdf)
    assert res.success and abs(res.trajectory.yaw - 0.7) < 1e-12
    assert np.allclose(res.trajectory.velocity(2.0), [0.5, 0.0, 0.0])
    # bad input never raises
    assert planner.plan(_head([np.nan, 0, 1.5]), [10.5, 0, 1.5], 0.0, esdf).status == "invalid_input"
    assert planner.plan(_head([1.5, 0, 1.5]), [10.5, 0], 0.0, esdf).status == "invalid_input"
    assert planner.plan(_head([1.5, 0, 1.5]), [10.5, 0, 1.5], 0.0, None).status == "invalid_input"
    nan_ob = Obstacle(position=[5.0, 1.0, np.nan], velocity=[0, 0, 0])
    assert planner.plan(_head([1.5, 0, 1.5]), [10.5, 0, 1.5], 0.0, esdf, [nan_ob]).status == "invalid_input"
    assert planner.plan(_head([1.5, 0, 1.5]), [10.5, 0, 1.5], 0.0, esdf, [], "wind").status == "invalid_input"
    assert planner.plan(_head([1.5, 0, 1.5]), [10.5, 0, 1.5], math.inf, esdf).status == "invalid_input"
    # front-end failures come back with A*'s status, no trajectory
    r = planner.plan(_head([6.0, 0.25, 1.5]), [10.5, 0, 1.5], 0.0, esdf)
    assert r.status == "start_in_collision" and not r.success and r.trajectory is None
    r = planner.plan(_head([1.5, 0, 1.5]), [6.0, 0.25, 1.5], 0.0, esdf)
    assert r.status == "goal_in_collision" and r.trajectory is None


def test_a_trajectory_failing_the_check_is_not_returned():
    """A seed straight through the pillar, penalties too weak to fix it, no retry: honest failure."""
    esdf = _pillar_map()
    cfg = load_planner_config(overrides={"lambda_s": 1e-3, "max_retries": 0, "time_budget": 2.0})
    planner = Planner(cfg, VEHICLE)
    path = np.linspace([1.5, 0.0, 1.5], [10.5, 0.0, 1.5], 20)
    times = np.linspace(0.0, 6.0, 20)
    res = planner.optimize_path(_head(path[0]), path, times, 0.0, esdf, [], Disturbance())
    assert not res.success and res.trajectory is None
    assert res.status == "clearance_violated" and "static clearance" in res.message
    assert res.candidate is not None and res.min_clearance < VEHICLE.radius
    # with the default weights and a retry the same seed is repaired
    res2 = Planner(load_planner_config(overrides={"time_budget": 2.0}), VEHICLE).optimize_path(
        _head(path[0]), path, times, 0.0, esdf, [], Disturbance())
    assert res2.success, (res2.status, res2.message)
    assert res2.min_clearance >= VEHICLE.radius + cfg.d_s - cfg.clearance_tolerance


def test_config_loading_and_validation(tmp_path):
    cfg = load_planner_config()
    assert cfg.frs and cfg.delta == 0.1 and cfg.astar.horizon == math.inf
    fc = config_from_dict(PlannerConfig, {**to_dict(cfg), "frs": False, "delta": 0.05})
    assert fc.frs_config().enabled is False and fc.frs_config().delta == 0.05
    with pytest.raises(ValueError, match="time_map"):
        load_planner_config(overrides={"time_map": "linear"})
    with pytest.raises(ValueError, match="d_s"):
        load_planner_config(overrides={"d_s": -0.1})
    with pytest.raises(ValueError, match="map_max"):
        load_planner_config(overrides={"map_max": [1.0, -9.0, 1.0]})
    with pytest.raises(ValueError, match="astar.v_max"):
        load_planner_config(overrides={"astar.v_max": 0.0})
    bad = tmp_path / "p.yaml"
    bad.write_text("/planner_node:\n  ros__parameters:\n    rho: .nan\n")
    with pytest.raises(ValueError, match="rho"):
        load_planner_config(bad)


@pytest.mark.slow
def test_benchmark_runs_headless(tmp_path):
    out = bp.run(plans=3, size=(16.0, 10.0), min_distance=5.0, max_distance=12.0, plot=str(tmp_path / "p.png"))
    for key in ("plans", "success_rate", "plan_ms_p50", "plan_ms_p99", "astar_ms_p50", "optimize_ms_p50", "frs_ms_p50",
                "lbfgs_iters_p50", "objective_evals_p50", "min_clearance_m"):
        assert key in out and np.isfinite(out[key]), key
    assert out["plans"] == 3 and (tmp_path / "p.png").stat().st_size > 0


def test_start_beyond_the_limits_is_accepted_but_never_exceeded():
    """A start faster than v_max (a gust, a measured state) keeps its own speed as the limit."""
    esdf = _pillar_map()
    planner = Planner(load_planner_config(overrides={"time_budget": 2.0}), VEHICLE)
    cfg = planner.config
    start = _head([1.5, 0.0, 1.5], [3.6, 0.0, 0.0], [0.0, 4.5, 0.0])
    res = planner.plan(start, [10.5, 0.0, 1.5], 0.0, esdf)
    assert res.success, (res.status, res.message)
    t = res.trajectory.sample_times(0.01)
    v = np.linalg.norm(res.trajectory.velocity(t), axis=1)
    a = np.linalg.norm(res.trajectory.acceleration(t), axis=1)
    assert np.max(v) <= 3.6 * (1 + 1e-6) and np.max(a) <= 4.5 * (1 + 1e-6)
    # away from the start the limits hold (with the check's tolerance)
    late = t - t[0] > 1.5
    assert np.max(v[late]) <= cfg.v_max * (1 + cfg.limit_tolerance)
    assert np.max(a[late]) <= cfg.a_max * (1 + cfg.limit_tolerance)


def test_frs_rounds_and_budget():
    """Radii recomputed on the optimised trajectory trigger a second round only if they moved
    by more than frs_tolerance; the wall-clock budget stops L-BFGS."""
    esdf = _pillar_map()
    big = Disturbance(force=[0.0, 2.5, 0.0], bound=[1.5, 2.5, 0.5])
    start, goal = _head([1.5, 0.0, 1.5]), np.array([10.5, 0.0, 1.5])
    rounds = {}
    for tol in (1e-9, 10.0):
        p = Planner(load_planner_config(overrides={"time_budget": 2.0, "frs_tolerance": tol}), VEHICLE)
        r = p.plan(start, goal, 0.0, esdf, [], big)
        assert r.success, (r.status, r.message)
        rounds[tol] = r.rounds
        # the reported radii are the FRS of the trajectory they were computed on: recompute them
        # on the result and compare (within the tolerance when no second round ran)
        tr = r.trajectory
        tk = tr.t0 + 0.1 * np.arange(r.frs_radii.size)
        again = p.frs.radii(tr.derivative(tk, 1), tr.derivative(tk, 2), tr.derivative(tk, 3), np.zeros(tk.size), big)
        assert np.all(np.abs(again - r.frs_radii) < 0.1)
    assert rounds[1e-9] == 2 and rounds[10.0] == 1
    fast = Planner(load_planner_config(overrides={"time_budget": 1e-5, "max_retries": 0}), VEHICLE)
    r = fast.plan(start, goal, 0.0, esdf, [], big)
    assert r.lbfgs_status == "LBFGS_TIMEOUT" and r.iterations <= 2
