"""L-BFGS (LBFGS-Lite algorithm): convergence on standard problems, return codes, hooks,
and agreement with scipy's L-BFGS-B on the planner objective."""
import math
import time

import numpy as np
import pytest
from reference.planner import two_loop_reference
from scipy.optimize import minimize as sp_minimize
from scipy.optimize import rosen, rosen_der
from seal_planner.core import lbfgs
from seal_planner.core import objective as ob
from seal_planner.core.esdf import Esdf


def _rosen(x):
    return rosen(x), rosen_der(x)


@pytest.mark.parametrize("n", [2, 100])
def test_rosenbrock(n):
    x0 = np.full(n, -1.2)
    x0[1::2] = 1.0
    prm = lbfgs.LbfgsParams(g_epsilon=1e-10, past=0, max_iterations=20000)
    res = lbfgs.minimize(_rosen, x0, prm)
    assert res.status == lbfgs.LBFGS_CONVERGENCE, res.message
    assert res.success
    assert np.max(np.abs(res.x - 1.0)) < 1e-8
    assert res.f < 1e-16
    assert res.evaluations >= res.iterations > 0


def test_convex_quadratic():
    rng = np.random.default_rng(0)
    n = 50
    A = rng.normal(size=(n, n))
    H = A @ A.T + np.eye(n)  # condition number ~ 200
    xs = rng.normal(size=n)

    def fun(x):
        r = x - xs
        Hr = H @ r
        return 0.5 * r @ Hr, Hr

    res = lbfgs.minimize(fun, np.zeros(n), lbfgs.LbfgsParams(g_epsilon=1e-12, past=0))
    assert res.status == lbfgs.LBFGS_CONVERGENCE, res.message
    assert np.max(np.abs(res.x - xs)) < 1e-8


def test_delta_stop_test_ends_early():
    x0 = np.array([-1.2, 1.0])
    full = lbfgs.minimize(_rosen, x0, lbfgs.LbfgsParams(g_epsilon=1e-12, past=0))
    early = lbfgs.minimize(_rosen, x0, lbfgs.LbfgsParams(g_epsilon=1e-12, past=3, delta=1e-3))
    assert early.status == lbfgs.LBFGS_STOP and early.success
    assert early.iterations < full.iterations


def test_return_codes_and_hooks():
    x0 = np.array([-1.2, 1.0])
    assert lbfgs.minimize(_rosen, x0, lbfgs.LbfgsParams(mem_size=0)).status == lbfgs.LBFGSERR_INVALID_MEMSIZE
    assert lbfgs.minimize(_rosen, x0, lbfgs.LbfgsParams(s_curv_coeff=1e-5)).status == lbfgs.LBFGSERR_INVALID_SCURVCOEFF
    assert lbfgs.minimize(_rosen, np.zeros(0)).status == lbfgs.LBFGSERR_INVALID_N
    # non-finite cost at the start
    bad = lbfgs.minimize(lambda x: (math.nan, x), x0)
    assert bad.status == lbfgs.LBFGSERR_INVALID_FUNCVAL and not bad.success
    # iteration budget
    res = lbfgs.minimize(_rosen, x0, lbfgs.LbfgsParams(max_iterations=5, past=0, g_epsilon=0.0))
    assert res.status == lbfgs.LBFGSERR_MAXIMUMITERATION and res.iterations == 5
    assert res.f < rosen(x0)
    # cancel hook
    seen = []
    res = lbfgs.minimize(_rosen, x0, callback=lambda x, f, g, k: seen.append(k) or k >= 3)
    assert res.status == lbfgs.LBFGS_CANCELED and seen == [1, 2, 3]
    # wall-clock budget
    def slow(x):
        time.sleep(0.002)
        return _rosen(x)

    t = time.perf_counter()
    res = lbfgs.minimize(slow, x0, lbfgs.LbfgsParams(time_budget=0.02, g_epsilon=0.0, past=0))
    assert res.status == lbfgs.LBFGS_TIMEOUT
    assert time.perf_counter() - t < 0.5
    assert lbfgs.status_name(res.status) == "LBFGS_TIMEOUT"
    # already optimal
    res = lbfgs.minimize(_rosen, np.ones(2))
    assert res.status == lbfgs.LBFGS_CONVERGENCE and res.iterations == 0


def test_infinite_cost_region_is_backtracked_not_fatal():
    """f = inf outside the unit ball (like an undefined trajectory): the solver stays inside."""
    c = np.array([0.6, 0.0])

    def fun(x):
        if x @ x >= 1.0:
            return math.inf, np.zeros(2)
        r = x - c
        return float(r @ r), 2 * r

    res = lbfgs.minimize(fun, np.array([-0.5, 0.5]), lbfgs.LbfgsParams(g_epsilon=1e-10, past=0))
    assert res.success and np.allclose(res.x, c, atol=1e-8)


def test_step_bound_callback_limits_steps():
    steps = []

    def fun(x):
        steps.append(x.copy())
        return float(x @ x), 2 * x

    lbfgs.minimize(fun, np.array([100.0]), lbfgs.LbfgsParams(past=0), step_bound=lambda x, d: 0.5 / np.linalg.norm(d))
    jumps = np.abs(np.diff(np.array(steps)[:, 0]))
    assert np.all(jumps[:3] <= 0.5 + 1e-12)


def _planner_problem(seed):
    """A 5-piece trajectory through a small cylinder forest with a moving obstacle."""
    rng = np.random.default_rng(seed)
    occ = np.zeros((70, 40, 25), bool)
    X, Y = np.meshgrid(np.arange(70), np.arange(40), indexing="ij")
    for _ in range(6):
        cx, cy, r = rng.integers(15, 55), rng.integers(5, 35), rng.integers(2, 5)
        occ[(X - cx) ** 2 + (Y - cy) ** 2 < r * r, :] = True
    esdf = Esdf.from_occupancy(occ, [0.05, 0.05, 0.05], 0.1, ground_z=None)
    M = 5
    head = np.array([[0.6, 2.0, 1.2], [0.5, 0.0, 0.0], [0.0, 0.0, 0.0]])
    tail = np.array([[6.4, 2.0, 1.2], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    q = np.linspace(head[0], tail[0], M + 1)[1:-1] + rng.normal(scale=0.1, size=(M - 1, 3))
    T = np.full(M, 0.9)
    pb = ob.ObjectiveProblem(head=head, tail=tail, num_pieces=M, delta=0.1, dq=np.full(80, 0.35),
                             grid=esdf.grid, origin=esdf.origin, resolution=esdf.resolution,
                             obstacles=np.array([[3.5, 0.5, 1.2, 0.0, 0.6, 0.0, 0.3, 1.0]]),
                             obstacle_tmax=np.array([5.0]), d_s=0.3, d_c=0.5, v_max=2.5, a_max=3.0, rho=20.0,
                             lambda_s=1e3, lambda_d=1e3, lambda_f=1e3)
    return pb, pb.pack(q, T)


@pytest.mark.parametrize("seed", [0, 1])
def test_agrees_with_scipy_lbfgsb_on_smooth_planner_objective(seed):
    """Without the ESDF term the cost is C^2 (cubic penalties): both solvers find the same optimum."""
    pb, x0 = _planner_problem(seed)
    pb.grid = None  # moving obstacle, limits, energy and time only
    obj = ob.Objective(pb)
    ours = lbfgs.minimize(obj, x0, lbfgs.LbfgsParams(g_epsilon=1e-8, past=0, max_iterations=6000))
    ref = sp_minimize(obj, x0, jac=True, method="L-BFGS-B",
                      options={"maxiter": 6000, "ftol": 1e-15, "gtol": 1e-8, "maxcor": 8})
    assert abs(ours.f - ref.fun) <= 1e-6 * abs(ref.fun)
    q1, T1 = pb.unpack(ours.x)
    q2, T2 = pb.unpack(ref.x)
    # the optimum sits in a flat valley (waypoints slide along the path): compare loosely
    assert np.max(np.abs(q1 - q2)) < 0.3 and np.max(np.abs(T1 - T2)) < 0.1


@pytest.mark.parametrize("seed", [0, 1])
def test_agrees_with_scipy_lbfgsb_on_planner_objective(seed):
    """With the piecewise-trilinear ESDF the cost has kinks: same start, optimum costs within 1 %."""
    pb, x0 = _planner_problem(seed)
    obj = ob.Objective(pb)
    f0 = obj(x0)[0]
    ours = lbfgs.minimize(obj, x0, lbfgs.LbfgsParams(g_epsilon=1e-6, past=3, delta=1e-9, max_iterations=2000))
    ref = sp_minimize(obj, x0, jac=True, method="L-BFGS-B",
                      options={"maxiter": 2000, "ftol": 1e-12, "gtol": 1e-6, "maxcor": 8})
    assert ours.f < 0.5 * f0 and ref.fun < 0.5 * f0
    assert abs(ours.f - ref.fun) <= 1e-2 * abs(ref.fun)


def test_compiled_two_loop_matches_numpy_reference():
    rng = np.random.default_rng(3)
    n, m = 7, 4
    S, Y, YS, alpha = np.zeros((m, n)), np.zeros((m, n)), np.zeros(m), np.zeros(m)
    state = np.zeros(4)
    pairs = []
    x = rng.normal(size=n)
    g = rng.normal(size=n)
    A = rng.normal(size=(n, n))
    H = A @ A.T + np.eye(n)
    d = np.zeros(n)
    for _ in range(6):  # more pairs than memory: the oldest are dropped
        xn = x + rng.normal(size=n)
        gn = g + H @ (xn - x)
        assert lbfgs._nb_update_direction(xn, x, gn, g, S, Y, YS, alpha, state, 1e-6, d)
        pairs.append((xn - x, gn - g))
        x, g = xn, gn
        assert np.allclose(d, two_loop_reference(g, pairs[-m:]), rtol=1e-12, atol=1e-12)
    # a pair with negative curvature fails the cautious test and is skipped
    xn = x + 1e-3 * g
    gn = g - g
    stored = lbfgs._nb_update_direction(xn, x, gn + 0.0, g, S, Y, YS, alpha, state, 1e-6, d)
    assert not stored
