"""One moving-obstacle geometry (seal_planner.core.moving_obstacle) behind the cost kernel, the
post-optimisation check, the front end and the replanner's collision check: on random obstacles
and points they all measure the same distance."""
import math

import numpy as np
import pytest
from seal_msgs_py.trajectory import Trajectory
from seal_msgs_py.types import Obstacle
from seal_planner.core import moving_obstacle as mo
from seal_planner.core.backend import check_trajectory
from seal_planner.core.esdf import Esdf
from seal_planner.core.objective import Objective, ObjectiveProblem
from seal_planner.core.optimizer import Planner
from seal_planner.core.replan import collision_check

T0 = 2.0  # [s] absolute start time of the trajectories
DURATION = 1.3  # [s]


def _random_case(rng):
    """A random obstacle (measured at a time before T0) and a point near it: beside, above, below, inside."""
    radius = rng.uniform(0.2, 1.0)
    height = rng.uniform(0.6, 4.0)
    o = Obstacle(id=int(rng.integers(100)), position=rng.uniform([3.0, 3.0, 1.0], [7.0, 7.0, 3.0]),
                 velocity=rng.uniform(-1.5, 1.5, 3) * [1.0, 1.0, 0.3], radius=radius, height=height,
                 t=T0 - rng.uniform(0.0, 0.5))
    centre = o.predict(T0 + 0.5 * DURATION)
    p = centre + rng.uniform([-3.0, -3.0, -0.5 * height - 1.5], [3.0, 3.0, 0.5 * height + 1.5])
    return o, p


def _cylinder_distance(P, C, radius, half_height):
    """Exact signed distance to the vertical cylinder (the simulator's geometry), for the containment check."""
    dr = np.linalg.norm(P[:, :2] - C[:, :2], axis=1) - radius
    dz = np.abs(P[:, 2] - C[:, 2]) - half_height
    outside = np.hypot(np.maximum(dr, 0.0), np.maximum(dz, 0.0))
    return np.where((dr > 0) | (dz > 0), outside, np.maximum(dr, dz))


def _kernel_dynamic_term(o, p, dq, cfg):
    """J^d of the cost kernel for a vehicle standing at p for DURATION s (one piece, at rest)."""
    head = np.array([p, np.zeros(3), np.zeros(3)])
    obs, tmax = mo.pack([o], T0, 100.0)
    pb = ObjectiveProblem(head=head, tail=head.copy(), num_pieces=1, delta=cfg.delta, dq=np.array([dq]),
                          d_s=cfg.d_s, d_c=cfg.d_c, v_max=cfg.v_max, a_max=cfg.a_max, rho=cfg.rho, lambda_s=cfg.lambda_s,
                          lambda_d=cfg.lambda_d, lambda_f=cfg.lambda_f, obstacles=obs, obstacle_tmax=tmax)
    return Objective(pb).terms(pb.pack(np.zeros((0, 3)), [DURATION]))["dynamic"]


def _expected_dynamic_term(o, p, dq, cfg):
    """J^d from the module's distance at the kernel's sample times and trapezoid weights (objective docstring)."""
    delta = cfg.delta
    kappa = int(math.floor(DURATION / delta))
    partial = 0.5 * (DURATION - kappa * delta)
    times = np.append(np.arange(kappa + 1) * delta, (kappa + 1) * delta)
    w = np.full(kappa + 2, delta)
    w[0], w[kappa], w[-1] = 0.5 * delta, 0.5 * delta + partial, partial
    if kappa == 0:
        w[0] = partial
    d = mo.obstacle_distance(np.tile(p, (times.size, 1)), T0 + times, o)
    R = dq + cfg.d_c + o.radius
    psi = np.maximum(R * R - (d + o.radius) ** 2, 0.0)
    return float(np.sum(w * psi**3))


@pytest.fixture(scope="module")
def planner():
    return Planner()


def test_scalar_and_vectorised_distances_agree_and_contain_the_cylinder():
    rng = np.random.default_rng(7)
    n = 500
    P = rng.uniform(-3.0, 3.0, (n, 3))
    C = rng.uniform(-1.0, 1.0, (n, 3))
    radius, hh = 0.4, 0.8
    vec = mo.surface_distances(P, C, radius, hh)
    scal = np.array([mo.surface_distance(*P[i], *C[i], radius, hh) for i in range(n)])
    assert np.array_equal(vec, scal)
    cyl = _cylinder_distance(P, C, radius, hh)
    assert np.all(vec <= cyl + 1e-12)  # the capsule contains the cylinder
    side = np.abs(P[:, 2] - C[:, 2]) <= hh
    assert side.sum() > 50 and np.allclose(vec[side], cyl[side])  # beside it they are the same
    above = P[:, 2] - C[:, 2] > hh
    assert np.all(cyl[above] - vec[above] <= radius + 1e-12)  # the rounded end reaches at most r further
    assert np.any(cyl[above] - vec[above] > 0.1)


@pytest.mark.parametrize("seed", range(4))
def test_kernel_check_front_end_and_replanner_agree_on_random_obstacles(seed, planner):
    cfg = planner.config
    rng = np.random.default_rng(seed)
    occ = np.zeros((20, 20, 10), bool)
    esdf = Esdf.from_occupancy(occ, [-100.0, -100.0, -100.0], 10.0, ground_z=None)  # far from everything
    r_default = planner.vehicle.radius
    for _ in range(25):
        o, p = _random_case(rng)
        traj = Trajectory.from_hermite([T0, T0 + DURATION], [p, p], np.zeros((2, 3)), np.zeros((2, 3)))
        rel = np.append(np.arange(0.0, traj.duration, cfg.check_dt), traj.duration)
        P = traj.position(T0 + rel)
        truth = mo.obstacle_distance(P, T0 + rel, o)  # the replanner's (vectorised) distance
        # post-optimisation check of the planner
        obs, tmax = mo.pack([o], T0, 100.0)
        rep = check_trajectory(cfg, r_default, traj, np.array([r_default]), None, (obs, tmax), T0)
        assert rep.min_dynamic_clearance == pytest.approx(float(truth.min()), abs=1e-9)
        # the front end's compiled distance at the same times
        front = np.array([mo.min_surface_distance(obs, tmax, *P[i], rel[i]) for i in range(rel.size)])
        np.testing.assert_allclose(front, truth, atol=1e-9)
        # the replanner's collision check (static clearance far away, so the mover decides)
        chk = collision_check(traj, None, cfg.delta, T0, DURATION, cfg.check_dt, esdf, [o], -1e9, 0.0, r_default)
        assert chk.kind == f"obstacle {o.id}"
        ts = np.arange(T0, T0 + DURATION + 1e-9, cfg.check_dt)
        assert chk.margin == pytest.approx(float(np.min(mo.obstacle_distance(traj.position(ts), ts, o))) - r_default,
                                           abs=1e-9)
        # the cost kernel's penalty
        dq = rng.uniform(r_default, 0.8)
        want = _expected_dynamic_term(o, p, dq, cfg)
        got = _kernel_dynamic_term(o, p, dq, cfg)
        assert got == pytest.approx(want, rel=1e-9, abs=1e-12)


def test_the_cases_cover_every_region():
    """The random cases of the agreement test reach beside, above/below and inside the obstacles, and the
    kernel's penalty is active in some of them (so the comparison is not between zeros)."""
    rng = np.random.default_rng(0)
    where = set()
    for _ in range(100):
        o, p = _random_case(rng)
        c = o.predict(T0)
        dz = abs(p[2] - c[2]) - 0.5 * o.height
        d = float(mo.obstacle_distance(p[None], np.array([T0]), o)[0])
        where.add("inside" if d < 0 else ("end" if dz > 0 else "side"))
        if d < 1.0:
            where.add("penalised")
    assert where == {"inside", "end", "side", "penalised"}


def test_pack_rejects_what_is_not_an_obstacle():
    with pytest.raises(ValueError, match="Obstacle instances"):
        mo.pack([np.zeros(8)], 0.0, 4.0)
    obs, tmax = mo.pack([], 0.0, 4.0)
    assert obs.shape == (0, mo.OBS_COLUMNS) and tmax.shape == (0,)
