"""MINCO s = 3: the map (q, T) -> c, its adjoint gradients, jerk energy, the time diffeomorphism."""
import numpy as np
import pytest
from reference import planner as rp
from scipy.integrate import quad
from scipy.optimize import minimize
from seal_msgs_py.trajectory import Trajectory
from seal_planner.core import minco as mc


def _random_problem(seed, M):
    rng = np.random.default_rng(seed)
    head = rng.normal(size=(3, 3))
    tail = rng.normal(size=(3, 3))
    q = np.cumsum(rng.normal(size=(M - 1, 3)), axis=0)
    T = rng.uniform(0.3, 2.0, M)
    return head, tail, q, T


def _rel_err(a, b):
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-12))


def _central_diff(fun, x, h=1e-6):
    g = np.zeros_like(x)
    for i in range(x.size):
        e = np.zeros_like(x)
        e.flat[i] = h
        g.flat[i] = (fun(x + e) - fun(x - e)) / (2 * h)
    return g


@pytest.mark.parametrize("M", [1, 2, 5, 9])
def test_banded_solvers_agree_with_dense(M):
    head, tail, q, T = _random_problem(M, M)
    dense = np.linalg.solve(rp.minco_matrix(T), rp.minco_rhs(head, tail, q))
    ref = rp.MincoS3(head, tail).set(q, T)
    fast = mc.solve_coeffs(q, T, head, tail)
    scale = np.max(np.abs(dense))
    assert np.max(np.abs(ref - dense)) < 1e-10 * scale
    assert np.max(np.abs(fast - dense)) < 1e-10 * scale


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_map_gradient_matches_central_differences(seed):
    """A random linear functional K = <W, c(q, T)> + <w, T>: adjoint gradient vs central differences."""
    M = 6
    head, tail, q, T = _random_problem(seed, M)
    rng = np.random.default_rng(100 + seed)
    W = rng.normal(size=(6 * M, 3))
    wT = rng.normal(size=M)

    def K(q_, T_):
        return float(np.sum(W * rp.MincoS3(head, tail).set(q_, T_)) + wT @ T_)

    gq_fd = _central_diff(lambda qq: K(qq, T), q.copy())
    gT_fd = _central_diff(lambda tt: K(q, tt), T.copy())
    ref = rp.MincoS3(head, tail)
    ref.set(q, T)
    gq_ref, gT_ref = ref.propagate(W, wT)
    _, gq_nb, gT_nb = rp.propagate_gradient(q, T, head, tail, W, wT)
    for gq, gT in ((gq_ref, gT_ref), (gq_nb, gT_nb)):
        assert _rel_err(gq, gq_fd) < 1e-5
        assert _rel_err(gT, gT_fd) < 1e-5


@pytest.mark.parametrize("seed", [3, 4])
def test_energy_closed_form_and_gradient(seed):
    M = 4
    head, tail, q, T = _random_problem(seed, M)
    m = rp.MincoS3(head, tail)
    c = m.set(q, T).reshape(M, 6, 3)
    E, gc, gT = m.energy()
    # closed form == quadrature of |jerk|^2
    traj = Trajectory(durations=T, coeffs=c)
    Eq = 0.0
    for i in range(M):
        cj = c[i]
        jerk = lambda t, cj=cj: 6 * cj[3] + 24 * cj[4] * t + 60 * cj[5] * t * t  # noqa: E731
        Eq += quad(lambda t, jerk=jerk: float(np.sum(jerk(t) ** 2)), 0.0, T[i], epsabs=1e-12, epsrel=1e-12)[0]
    assert abs(E - Eq) < 1e-9 * max(1.0, abs(Eq))
    assert traj.num_pieces == M
    # partials at fixed c against central differences
    gc_fd = _central_diff(lambda cc: rp.jerk_energy(cc, T)[0], c.reshape(-1, 3).copy())
    gT_fd = _central_diff(lambda tt: rp.jerk_energy(c, tt)[0], T.copy())
    assert _rel_err(gc, gc_fd) < 1e-5
    assert _rel_err(gT, gT_fd) < 1e-5
    # total gradient through the MINCO map (both implementations)
    def Etot(q_, T_):
        mm = rp.MincoS3(head, tail)
        mm.set(q_, T_)
        return mm.energy()[0]

    gq_fd = _central_diff(lambda qq: Etot(qq, T), q.copy())
    gTt_fd = _central_diff(lambda tt: Etot(q, tt), T.copy())
    gq, gTt = m.propagate(gc, gT)
    assert _rel_err(gq, gq_fd) < 1e-5
    assert _rel_err(gTt, gTt_fd) < 1e-5
    _, gq_nb, gT_nb = rp.propagate_gradient(q, T, head, tail, gc, gT)
    assert _rel_err(gq_nb, gq_fd) < 1e-5
    assert _rel_err(gT_nb, gTt_fd) < 1e-5


def test_single_piece_is_closed_form_minimum_jerk():
    # rest to rest: p(t) = p0 + (p1 - p0)(10 s^3 - 15 s^4 + 6 s^5), s = t / T
    p0, p1, T = np.array([1.0, -2.0, 0.5]), np.array([4.0, 1.0, 2.0]), 2.5
    head = np.array([p0, np.zeros(3), np.zeros(3)])
    tail = np.array([p1, np.zeros(3), np.zeros(3)])
    c = mc.solve_coeffs(np.zeros((0, 3)), [T], head, tail).reshape(1, 6, 3)
    traj = Trajectory(durations=[T], coeffs=c)
    t = np.linspace(0, T, 17)
    s = t / T
    expect = p0 + np.outer(10 * s**3 - 15 * s**4 + 6 * s**5, p1 - p0)
    assert np.allclose(traj.position(t), expect, atol=1e-12)
    # with general boundary states the single piece is the unique quintic: the Hermite quintic
    rng = np.random.default_rng(7)
    head, tail = rng.normal(size=(3, 3)), rng.normal(size=(3, 3))
    c = mc.solve_coeffs(np.zeros((0, 3)), [1.7], head, tail).reshape(1, 6, 3)
    herm = Trajectory.from_hermite([0.0, 1.7], [head[0], tail[0]], [head[1], tail[1]], [head[2], tail[2]])
    assert np.allclose(c, herm.coeffs, atol=1e-10)


def test_multi_piece_is_the_minimum_jerk_interpolant():
    """With fixed waypoints and times, the free inner velocities/accelerations of MINCO minimise the energy."""
    M = 4
    head, tail, q, T = _random_problem(11, M)
    c = mc.solve_coeffs(q, T, head, tail).reshape(M, 6, 3)
    times = np.concatenate([[0.0], np.cumsum(T)])
    P = np.vstack([head[0], q, tail[0]])

    def energy_of_inner(z):
        va = z.reshape(2, M - 1, 3)
        V = np.vstack([head[1], va[0], tail[1]])
        A = np.vstack([head[2], va[1], tail[2]])
        tr = Trajectory.from_hermite(times, P, V, A)
        return rp.jerk_energy(tr.coeffs, T)[0]

    tr = Trajectory(durations=T, coeffs=c)
    z_minco = np.concatenate([tr.velocity(times[1:-1]).ravel(), tr.acceleration(times[1:-1]).ravel()])
    res = minimize(energy_of_inner, np.zeros_like(z_minco), method="BFGS", options={"gtol": 1e-10})
    assert energy_of_inner(z_minco) <= res.fun * (1 + 1e-9) + 1e-12
    assert np.allclose(z_minco, res.x, atol=1e-4 * max(1.0, np.max(np.abs(z_minco))))


def test_continuity_up_to_snap_at_inner_waypoints():
    M = 7
    head, tail, q, T = _random_problem(5, M)
    c = mc.solve_coeffs(q, T, head, tail).reshape(M, 6, 3)
    tr = Trajectory(durations=T, coeffs=c)
    knots = tr.knots
    for i in range(1, M):
        left = tr.t0 + knots[i] - 1e-9
        right = tr.t0 + knots[i] + 1e-9
        for order in range(5):
            scale = max(1.0, float(np.max(np.abs(tr.derivative(right, order)))))
            assert np.max(np.abs(tr.derivative(left, order) - tr.derivative(right, order))) < 1e-6 * scale, order
        assert np.allclose(tr.position(tr.t0 + knots[i]), q[i - 1], atol=1e-9)
    # boundary states
    for order in range(3):
        assert np.allclose(tr.derivative(tr.t0, order), head[order], atol=1e-9)
        assert np.allclose(tr.derivative(tr.t_end, order), tail[order], atol=1e-8)


@pytest.mark.parametrize("mode", ["rational", "bounded"])
def test_time_map_gradient_inverse_and_range(mode):
    tau = np.linspace(-4, 4, 41)
    lo = np.full_like(tau, 0.2)
    hi = np.full_like(tau, 3.0)
    T = mc.time_from_tau(tau, mode, lo, hi)
    assert np.all(T > 0)
    if mode == "bounded":
        assert np.all((T > 0.2) & (T < 3.0))
    assert np.allclose(mc.tau_from_time(T, mode, lo, hi), tau, atol=1e-9)
    h = 1e-6
    fd = (mc.time_from_tau(tau + h, mode, lo, hi) - mc.time_from_tau(tau - h, mode, lo, hi)) / (2 * h)
    assert _rel_err(mc.dtime_dtau(tau, mode, lo, hi), fd) < 1e-5
    # the compiled map agrees
    Tn, dTn = np.zeros_like(tau), np.zeros_like(tau)
    mc._nb_time_map(tau, 0 if mode == "rational" else 1, lo, hi, Tn, dTn)
    assert np.allclose(Tn, T) and np.allclose(dTn, mc.dtime_dtau(tau, mode, lo, hi))


def test_rational_time_map_is_c2_at_zero():
    e = 1e-5
    f = lambda t: mc.time_from_tau(np.array([t]))[0]  # noqa: E731
    # value and first two one-sided derivatives match across tau = 0 (all equal 1)
    for side in (-1.0, 1.0):
        t0 = side * 2 * e
        d1 = (f(t0 + e) - f(t0 - e)) / (2 * e)
        d2 = (f(t0 + e) - 2 * f(t0) + f(t0 - e)) / (e * e)
        assert abs(f(t0) - 1.0) < 1e-4 and abs(d1 - 1.0) < 1e-4 and abs(d2 - 1.0) < 1e-3


def test_bad_input_is_rejected():
    head, tail, q, T = _random_problem(0, 3)
    m = rp.MincoS3(head, tail)
    with pytest.raises(ValueError):
        m.set(q, np.array([1.0, -1.0, 1.0]))
    with pytest.raises(ValueError):
        m.set(q[:1], T)
    with pytest.raises(ValueError):
        m.set(np.full_like(q, np.nan), T)
    with pytest.raises(ValueError):
        mc.tau_from_time([0.0])
    with pytest.raises(ValueError):
        mc.time_from_tau([0.0], mode="nope")
    with pytest.raises(ValueError):
        mc.tau_from_time([5.0], "bounded", [0.1], [3.0])
