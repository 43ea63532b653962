"""Kinodynamic A*: closed-form pieces, seeded random forests (clearance, limits), horizon, failures."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import minimize_scalar
from seal_planner.core.astar_guide import guide_distance
from seal_planner.core.astar_heuristic import heuristic, shot_coefficients
from seal_planner.core.esdf import Esdf
from seal_planner.core.kinodynamic_astar import AstarConfig, KinodynamicAstar, acceleration_grid
from seal_planner.core.quartic import quartic_real_roots

RES = 0.1
CLEAR = 0.6
LIMITS = dict(v_max=3.0, a_max=6.0)  # the search's limits these tests were written for (the planner seeds slower)


def forest(seed, size=(20.0, 10.0, 3.0), trees=25, res=RES):
    """Seeded random forest of vertical cylinders (trunks radius 0.2-0.5 m) on a map box from the ground up."""
    rng = np.random.default_rng(seed)
    shape = tuple(int(round(s / res)) for s in size)
    occ = np.zeros(shape, bool)
    X, Y = np.meshgrid((np.arange(shape[0]) + 0.5) * res, (np.arange(shape[1]) + 0.5) * res, indexing="ij")
    for _ in range(trees):
        cx, cy, r = rng.uniform(3, size[0] - 3), rng.uniform(0.5, size[1] - 0.5), rng.uniform(0.2, 0.5)
        occ[(X - cx) ** 2 + (Y - cy) ** 2 <= r * r, :] = True
    return Esdf.from_occupancy(occ, [res / 2] * 3, res)


def dense(result, dt=0.01):
    """Exact path samples (p, v, a) every dt from the result's pieces."""
    knots = np.concatenate([[0.0], np.cumsum(result.durations)])
    t = np.append(np.arange(0.0, knots[-1], dt), knots[-1])
    i = np.clip(np.searchsorted(knots, t, side="right") - 1, 0, len(result.durations) - 1)
    tau = (t - knots[i])[:, None]
    c = result.coeffs[i]
    p = c[:, 0] + tau * (c[:, 1] + tau * (c[:, 2] + tau * c[:, 3]))
    v = c[:, 1] + tau * (2 * c[:, 2] + 3 * tau * c[:, 3])
    a = 2 * c[:, 2] + 6 * tau * c[:, 3]
    return p, v, a


def assert_valid_path(res, esdf, start, start_v, cfg, clearance=CLEAR, floor=None):
    assert res.status == "success", res.message
    p, v, a = dense(res)
    np.testing.assert_allclose(p[0], start, atol=1e-12)
    np.testing.assert_allclose(v[0], start_v, atol=1e-12)
    # pieces join continuously in position and velocity
    knots = np.cumsum(res.durations)[:-1]
    for k, T in enumerate(res.durations[:-1]):
        c, c1 = res.coeffs[k], res.coeffs[k + 1]
        end_p = c[0] + T * (c[1] + T * (c[2] + T * c[3]))
        end_v = c[1] + T * (2 * c[2] + 3 * T * c[3])
        np.testing.assert_allclose(end_p, c1[0], atol=1e-9)
        np.testing.assert_allclose(end_v, c1[1], atol=1e-9)
    assert knots.size == len(res.durations) - 1
    assert np.all(esdf.is_inside_map(p))
    d = esdf.distance(p)
    # checked at samples at most check_step apart: between them the field may dip by <= sqrt(3) check_step / 2
    tol = math.sqrt(3) * cfg.check_step / 2
    assert d.min() >= (clearance if floor is None else floor) - tol, d.min()
    assert np.linalg.norm(v, axis=1).max() <= max(cfg.v_max, np.linalg.norm(start_v)) * 1.01
    assert np.linalg.norm(a, axis=1).max() <= cfg.a_max * (1 + 1e-9)
    # the sampled output is the same path
    np.testing.assert_allclose(res.times[-1], res.duration)
    assert np.all(np.diff(res.times) > 0)
    traj = res.trajectory(t0=5.0)
    np.testing.assert_allclose(traj.position(5.0 + res.times), res.positions, atol=1e-9)
    return d


# --------------------------------------------------------------------------- closed-form pieces
def test_quartic_roots_match_numpy():
    rng = np.random.default_rng(0)
    for _ in range(300):
        p, q, r = rng.normal(size=3) * rng.choice([0.1, 1.0, 30.0], 3)
        if rng.random() < 0.2:
            q = 0.0
        ours = quartic_real_roots(p, q, r)
        ref = np.roots([1.0, 0.0, p, q, r])
        ref = np.sort(ref[np.abs(ref.imag) < 1e-7 * max(1, np.abs(ref).max())].real)
        if ours.size != ref.size:  # only near-double roots may be counted differently
            vals = np.polyval([1.0, 0.0, p, q, r], ours)
            assert np.all(np.abs(vals) < 1e-6 * max(1.0, abs(r)))
            continue
        np.testing.assert_allclose(ours, ref, rtol=1e-6, atol=1e-8)


def test_heuristic_is_the_minimum_energy_time_optimum_and_the_shot_realises_it():
    rng = np.random.default_rng(1)
    rho, v_max = 10.0, 3.0
    for _ in range(40):
        p = rng.uniform(-5, 5, 3)
        v = rng.uniform(-2, 2, 3)
        goal = rng.uniform(-5, 5, 3)
        h, T = heuristic(p, v, goal, rho, v_max)
        dp = goal - p
        t_min = np.linalg.norm(dp) / v_max

        def J(t, dp=dp, v=v):
            return 12 * dp @ dp / t**3 - 12 * v @ dp / t**2 + 4 * v @ v / t + rho * t

        ref = minimize_scalar(J, bounds=(max(t_min, 1e-3), 100.0), method="bounded", options={"xatol": 1e-10})
        assert T >= t_min - 1e-12
        assert h == pytest.approx(J(T), rel=1e-9)
        assert h <= ref.fun * (1 + 1e-7) + 1e-9
        # the cubic shot in time T: boundary conditions and energy J(T) - rho T
        c = shot_coefficients(p, v, goal, T)
        np.testing.assert_allclose(c[0], p)
        np.testing.assert_allclose(c[1], v)
        np.testing.assert_allclose(c[0] + T * c[1] + T**2 * c[2] + T**3 * c[3], goal, atol=1e-9)
        np.testing.assert_allclose(c[1] + 2 * T * c[2] + 3 * T**2 * c[3], 0.0, atol=1e-9)
        ts = np.linspace(0, T, 20001)
        acc = 2 * c[2] + 6 * ts[:, None] * c[3]
        energy = np.trapezoid(np.sum(acc**2, axis=1), ts)
        assert energy + rho * T == pytest.approx(h, rel=1e-6)
    assert heuristic([1, 2, 3], [0, 0, 0], [1, 2, 3], rho, v_max)[0] == 0.0


def test_acceleration_grid_respects_the_norm_limit():
    g = acceleration_grid(6.0, 5)
    assert np.all(np.linalg.norm(g, axis=1) <= 6.0 + 1e-9)
    assert len(g) == 33 and any(np.allclose(x, 0) for x in g)


# --------------------------------------------------------------------------- searches
@pytest.fixture(scope="module")
def forests():
    return [forest(s) for s in range(3)]


def test_random_forests_collision_free_within_limits(forests):
    cfg = AstarConfig(**LIMITS, time_budget=math.inf)  # correctness here; speed is the benchmark's business
    astar = KinodynamicAstar(cfg)
    rng = np.random.default_rng(5)
    n_ok = 0
    n = 0
    for esdf in forests:
        for _ in range(6):
            start = np.array([rng.uniform(0.8, 2.0), rng.uniform(1.0, 9.0), rng.uniform(0.8, 2.2)])
            goal = np.array([rng.uniform(18.0, 19.2), rng.uniform(1.0, 9.0), rng.uniform(0.8, 2.2)])
            if esdf.distance(goal[None])[0] < CLEAR or esdf.distance(start[None])[0] < CLEAR:
                continue
            v0 = rng.uniform(-1, 1, 3) * np.array([1.0, 1.0, 0.3])
            res = astar.search(start, v0, [0, 0, 0], goal, esdf, CLEAR)
            n += 1
            if res.status != "success":
                continue
            n_ok += 1
            assert res.reached_goal
            assert_valid_path(res, esdf, start, v0, cfg)
            p, v, _ = dense(res)
            np.testing.assert_allclose(p[-1], goal, atol=1e-9)
            np.testing.assert_allclose(v[-1], 0.0, atol=1e-9)
            assert res.expanded >= 1 and res.elapsed_ms > 0
    assert n >= 12 and n_ok == n  # every query in these open forests is solvable


def test_local_horizon_stops_short_with_a_valid_partial_path(forests):
    cfg = AstarConfig(**LIMITS, horizon=5.0, shot_distance=3.0, time_budget=math.inf)
    res = KinodynamicAstar(cfg).search([1.0, 5.0, 1.5], [0, 0, 0], [0, 0, 0], [19.0, 5.0, 1.5], forests[0], CLEAR)
    assert res.status == "success" and not res.reached_goal
    assert np.linalg.norm(res.positions[-1] - [1.0, 5.0, 1.5]) >= 5.0
    assert np.linalg.norm(res.positions[-1] - [19.0, 5.0, 1.5]) < 18.0 - 3.0  # it went toward the goal
    assert_valid_path(res, forests[0], [1.0, 5.0, 1.5], [0, 0, 0], cfg)


def wall_map(u_trap=False):
    """A 20 x 12 x 3 m map with a long wall across the direct line, open only at y < 2.5 m.

    With ``u_trap`` two arms (x = 6..10.5 at y = 2.5..3 and y = 11.5..12) make a U opening toward -x.
    """
    occ = np.zeros((200, 120, 30), bool)
    occ[100:105, 25:120, :] = True  # wall at x = 10..10.5, y = 2.5..12 (touching the map's side)
    if u_trap:
        occ[60:105, 25:30, :] = True
        occ[60:105, 115:120, :] = True
    return Esdf.from_occupancy(occ, [RES / 2] * 3, RES)


@pytest.mark.parametrize("u_trap", [False, True])
def test_whole_map_search_gets_around_long_walls_and_u_traps(u_trap):
    esdf = wall_map(u_trap)
    cfg = AstarConfig(**LIMITS, time_budget=math.inf, max_expansions=200000)
    start, goal = np.array([8.0, 6.0, 1.5]), np.array([14.0, 6.0, 1.5])
    res = KinodynamicAstar(cfg).search(start, [0, 0, 0], [0, 0, 0], goal, esdf, CLEAR)
    assert res.reached_goal, res.message
    assert_valid_path(res, esdf, start, [0, 0, 0], cfg)
    p, _, _ = dense(res)
    assert p[:, 1].min() < 2.5 - CLEAR + 0.1  # it went round the end of the wall
    if u_trap:
        assert p[:, 0].min() < 6.0  # out of the U first


def test_start_inside_the_clearance_escapes_without_getting_closer():
    occ = np.zeros((100, 60, 30), bool)
    occ[48:52, 28:32, :] = True  # a post at x, y = 4.8..5.2, 2.8..3.2
    esdf = Esdf.from_occupancy(occ, [RES / 2] * 3, RES)
    start = np.array([4.55, 3.0, 1.5])  # 0.25 m from the post, clearance 0.6
    d0 = esdf.distance(start[None])[0]
    assert 0.2 < d0 < CLEAR
    cfg = AstarConfig(**LIMITS, time_budget=math.inf)
    res = KinodynamicAstar(cfg).search(start, [0, 0, 0], [0, 0, 0], [1.0, 3.0, 1.5], esdf, CLEAR)
    assert res.reached_goal, res.message
    d = assert_valid_path(res, esdf, start, [0, 0, 0], cfg, floor=d0)
    assert d[-1] >= CLEAR


def test_start_velocity_and_acceleration_are_continued(forests):
    cfg = AstarConfig(**LIMITS, time_budget=math.inf)
    v0, a0 = np.array([2.0, 0.5, 0.0]), np.array([1.5, 0.0, 0.0])
    res = KinodynamicAstar(cfg).search([1.0, 5.0, 1.5], v0, a0, [19.0, 5.0, 1.5], forests[1], CLEAR)
    assert_valid_path(res, forests[1], [1.0, 5.0, 1.5], v0, cfg)
    # too fast a start: any decelerating primitive is accepted
    fast = np.array([4.0, 0.0, 0.0])
    res = KinodynamicAstar(cfg).search([1.0, 5.0, 1.5], fast, [0, 0, 0], [19.0, 5.0, 1.5], forests[1], CLEAR)
    assert res.reached_goal
    _, v, _ = dense(res)
    assert np.linalg.norm(v, axis=1).max() <= 4.0 + 1e-9
    assert np.linalg.norm(v[len(v) // 2:], axis=1).max() <= cfg.v_max * 1.01


def test_failure_statuses_are_results_not_exceptions(forests):
    esdf = forests[0]
    astar = KinodynamicAstar(AstarConfig(**LIMITS, time_budget=math.inf))
    occ = esdf.occupancy
    tree = np.argwhere(occ[:, :, 15])[0]
    inside = esdf.voxel_centers(np.array([[tree[0], tree[1], 15]]))[0]
    ok = np.array([1.0, 5.0, 1.5])
    assert astar.search(inside, [0, 0, 0], [0, 0, 0], [19, 5, 1.5], esdf, CLEAR).status == "start_in_collision"
    assert astar.search([-3.0, 5, 1.5], [0, 0, 0], [0, 0, 0], [19, 5, 1.5], esdf, CLEAR).status == "start_in_collision"
    r = astar.search(ok, [0, 0, 0], [0, 0, 0], inside, esdf, CLEAR)
    assert r.status == "goal_in_collision" and "clearance" in r.message and r.positions.shape == (0, 3)
    assert astar.search(ok, [0, 0, 0], [0, 0, 0], [19.0, 5.0, 0.3], esdf, CLEAR).status == "goal_in_collision"  # ground
    assert astar.search(ok, [0, 0, 0], [0, 0, 0], [25.0, 5.0, 1.5], esdf, CLEAR).status == "goal_outside_map"
    # an enclosed goal: the reachable region runs out
    box = np.zeros((60, 40, 30), bool)
    box[30:50, 10:30, 2:28] = True
    box[33:47, 13:27, 5:25] = False  # hollow inside
    small = Esdf.from_occupancy(box, [RES / 2] * 3, RES)
    r = KinodynamicAstar(AstarConfig(**LIMITS, max_expansions=100000, time_budget=math.inf)).search(
        [1.0, 2.0, 1.5], [0, 0, 0], [0, 0, 0], [4.0, 2.0, 1.5], small, CLEAR)
    assert r.status == "no_path" and not r.reached_goal and r.expanded > 10
    # budgets
    wall = wall_map(True)
    r = KinodynamicAstar(AstarConfig(**LIMITS, max_expansions=5)).search([8.0, 6.0, 1.5], [0, 0, 0], [0, 0, 0],
                                                                [14.0, 6.0, 1.5], wall, CLEAR)
    assert r.status == "budget_exhausted" and r.expanded == 5 and "expansion" in r.message
    r = KinodynamicAstar(AstarConfig(**LIMITS, time_budget=1e-5)).search([8.0, 6.0, 1.5], [0, 0, 0], [0, 0, 0],
                                                                    [14.0, 6.0, 1.5], wall, CLEAR)
    assert r.status == "budget_exhausted" and "time" in r.message
    r = KinodynamicAstar(AstarConfig(**LIMITS, max_nodes=50)).search([8.0, 6.0, 1.5], [0, 0, 0], [0, 0, 0],
                                                            [14.0, 6.0, 1.5], wall, CLEAR)
    assert r.status == "budget_exhausted" and "storage" in r.message
    # already there
    r = astar.search(ok, [0, 0, 0], [0, 0, 0], ok, esdf, CLEAR)
    assert r.reached_goal and r.positions.shape == (1, 3)


def test_bad_input_raises_value_error(forests):
    astar = KinodynamicAstar(AstarConfig(**LIMITS))
    with pytest.raises(ValueError, match="start_p"):
        astar.search([np.nan, 0, 0], [0, 0, 0], [0, 0, 0], [1, 1, 1], forests[0], CLEAR)
    with pytest.raises(ValueError, match="goal_p"):
        astar.search([1, 1, 1], [0, 0, 0], [0, 0, 0], [1, 1], forests[0], CLEAR)
    with pytest.raises(ValueError, match="clearance"):
        astar.search([1, 1, 1], [0, 0, 0], [0, 0, 0], [2, 2, 2], forests[0], -1.0)
    with pytest.raises(ValueError, match="esdf"):
        astar.search([1, 1, 1], [0, 0, 0], [0, 0, 0], [2, 2, 2], None, CLEAR)


def test_guide_distance_and_its_effect_on_a_u_trap():
    free = np.ones((12, 8, 3), bool)
    free[6, 0:7, :] = False  # a wall with a gap at j = 7
    d = guide_distance(free, np.array([9, 2, 1]), 0.5)
    assert d[9, 2, 1] == 0.0 and np.isinf(d[6, 3, 1])
    # Chebyshev steps: around the wall end (j = 7) from (3, 2): 5 steps up-and-over, then 5 down
    assert d[3, 2, 1] == pytest.approx(0.5 * 10)
    assert d[3, 2, 1] > 0.5 * 6  # longer than the straight line (6 cells) through the wall
    # the same U-trap query with and without the guide: the guide cuts the flooding of the U
    esdf = wall_map(True)
    start, goal = np.array([8.0, 6.0, 1.5]), np.array([14.0, 6.0, 1.5])
    runs = {}
    for after in (0, 10**9):
        cfg = AstarConfig(**LIMITS, time_budget=math.inf, max_expansions=200000, guide_after_expansions=after)
        res = KinodynamicAstar(cfg).search(start, [0, 0, 0], [0, 0, 0], goal, esdf, CLEAR)
        assert res.reached_goal
        assert_valid_path(res, esdf, start, [0, 0, 0], cfg)
        runs[after] = res.expanded
    assert runs[0] < 0.7 * runs[10**9], runs
