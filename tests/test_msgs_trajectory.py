"""Piecewise-polynomial Trajectory and its Hermite rebuild."""
import numpy as np
import pytest
from seal_msgs_py.types import Trajectory


def random_quintic(rng, M=4, t0=10.0):
    return Trajectory(durations=rng.uniform(0.5, 2.0, M), coeffs=rng.normal(size=(M, 6, 3)), t0=t0)


def test_evaluation_matches_polynomial_and_derivatives():
    rng = np.random.default_rng(0)
    tr = random_quintic(rng)
    t = tr.t0 + 0.3
    c = tr.coeffs[0]
    tau = 0.3
    p = sum(c[k] * tau**k for k in range(6))
    v = sum(k * c[k] * tau ** (k - 1) for k in range(1, 6))
    a = sum(k * (k - 1) * c[k] * tau ** (k - 2) for k in range(2, 6))
    assert np.allclose(tr.position(t), p) and np.allclose(tr.velocity(t), v) and np.allclose(tr.acceleration(t), a)
    ts = np.linspace(tr.t0, tr.t_end, 57)
    h = 1e-6
    for order in range(4):
        fd = (tr.derivative(ts[1:-1] + h, order) - tr.derivative(ts[1:-1] - h, order)) / (2 * h)
        inner = np.all(np.abs(ts[1:-1, None] - (tr.t0 + tr.knots)[None, :]) > 1e-4, axis=1)
        assert np.allclose(fd[inner], tr.derivative(ts[1:-1], order + 1)[inner], atol=1e-4)
    assert tr.derivative(ts, 0).shape == (57, 3)
    assert tr.position(t).shape == (3,)


def test_clamping_outside_the_time_range():
    rng = np.random.default_rng(1)
    tr = random_quintic(rng)
    assert np.allclose(tr.position(tr.t0 - 5), tr.position(tr.t0))
    assert np.allclose(tr.position(tr.t_end + 5), tr.position(tr.t_end))
    assert tr.is_finished(tr.t_end + 1e-3) and not tr.is_finished(tr.t0)


@pytest.mark.parametrize("kind", ["single_quintic", "c2_piecewise"])
def test_hermite_rebuild_of_polynomial_is_exact(kind):
    rng = np.random.default_rng(2)
    if kind == "single_quintic":
        tr = Trajectory(durations=[3.0], coeffs=rng.normal(size=(1, 6, 3)), t0=10.0)
    else:  # a C2 piecewise quintic (continuous p, v, a at its knots), as MINCO produces
        kt = 10.0 + np.concatenate([[0.0], np.cumsum(rng.uniform(0.5, 2.0, 3))])
        tr = Trajectory.from_hermite(kt, *(rng.normal(size=(4, 3)) for _ in range(3)))
    ts = tr.sample_times(0.05)
    assert np.all(np.isin(np.round(tr.t0 + tr.knots, 9), np.round(ts, 9)))
    rb = Trajectory.from_hermite(ts, tr.position(ts), tr.velocity(ts), tr.acceleration(ts))
    q = np.linspace(tr.t0, tr.t_end, 1001)
    for order in range(3):
        assert np.max(np.abs(rb.derivative(q, order) - tr.derivative(q, order))) < 1e-9 * max(1, np.abs(tr.derivative(q, order)).max())


def test_hermite_continuity_and_yaw():
    rng = np.random.default_rng(3)
    ts = np.cumsum(rng.uniform(0.1, 0.5, 12))
    P, V, A = rng.normal(size=(12, 3)), rng.normal(size=(12, 3)), rng.normal(size=(12, 3))
    yaw = np.linspace(3.0, 3.6, 12)
    wrapped = (yaw + np.pi) % (2 * np.pi) - np.pi
    tr = Trajectory.from_hermite(ts, P, V, A, yaw=wrapped, yaw_rate=np.full(12, 0.6 / (ts[-1] - ts[0])))
    assert np.allclose(tr.position(ts), P) and np.allclose(tr.velocity(ts), V) and np.allclose(tr.acceleration(ts), A)
    eps = 1e-12  # the jerk of random Hermite data is ~1e4 m/s^3: keep eps * jerk << atol
    for order in range(3):
        assert np.allclose(tr.derivative(ts[1:-1] - eps, order), tr.derivative(ts[1:-1] + eps, order), atol=1e-6)
    assert np.allclose(tr.yaw_at(ts), np.unwrap(wrapped))  # unwrapped: no jump through +-pi


def test_validation():
    with pytest.raises(ValueError):
        Trajectory(durations=[1.0, -1.0], coeffs=np.zeros((2, 6, 3)))
    with pytest.raises(ValueError):
        Trajectory(durations=[1.0], coeffs=np.full((1, 6, 3), np.nan))
    with pytest.raises(ValueError):
        Trajectory(durations=[1.0], coeffs=np.zeros((2, 6, 3)))
    with pytest.raises(ValueError):
        Trajectory.from_hermite([0.0, 0.0], np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((2, 3)))


def test_hold():
    tr = Trajectory.hold([1.0, 2.0, 3.0], t0=5.0, yaw=0.5)
    assert np.allclose(tr.position(100.0), [1, 2, 3]) and np.allclose(tr.velocity(6.0), 0) and tr.yaw_at(7.0) == 0.5


# --------------------------------------------------------------------------- sample(): compiled kernel vs numpy reference
def _random_trajectory(rng, M, n1, with_yaw):
    yc = rng.normal(size=(M, int(rng.integers(1, 5)))) if with_yaw else None
    return Trajectory(durations=rng.uniform(0.05, 1.5, M), coeffs=rng.normal(size=(M, n1, 3)) * 3.0,
                      t0=float(rng.uniform(-50, 50)), yaw=float(rng.normal()), yaw_coeffs=yc)


def _polyval_derivative(tr, t, order, yaw=False):
    """Independent reference: numpy.polynomial on the located piece (np.searchsorted, explicit clamp)."""
    P = np.polynomial.polynomial
    rel = min(max(t - tr.t0, 0.0), tr.duration)
    i = min(int(np.searchsorted(tr.knots, rel, side="right")) - 1, tr.num_pieces - 1)
    c = tr.yaw_coeffs[i] if yaw else tr.coeffs[i]
    return P.polyval(rel - tr.knots[i], P.polyder(c, order, axis=0) if order < c.shape[0] else np.zeros((1,) + c.shape[1:]))


@pytest.mark.parametrize("seed", range(6))
def test_sample_kernel_matches_numpy_reference(seed):
    rng = np.random.default_rng(100 + seed)
    M = int(rng.integers(1, 40))
    tr = _random_trajectory(rng, M, n1=int(rng.integers(1, 9)), with_yaw=seed % 3 != 2)
    knots = tr.t0 + tr.knots
    inside = rng.uniform(tr.t0, tr.t_end, 150)
    t = np.concatenate([inside, np.sort(inside), knots, knots - 1e-12, knots + 1e-12,  # unsorted, sorted, at and next to knots
                        [tr.t0 - 3.0, tr.t_end + 3.0, -np.inf, np.inf]])  # clamped before the start / after the end
    orders, yaw_orders = (0, 1, 2, 3, 4), (0, 1, 2, 3, 4)
    pos, yaw = tr.sample(t, orders, yaw_orders)
    pos_np, yaw_np = tr.sample(t, orders, yaw_orders, backend="numpy")
    assert pos.shape == (5, t.size, 3) and yaw.shape == (5, t.size)
    scale = max(1.0, np.abs(pos_np).max(), np.abs(yaw_np).max())
    assert np.max(np.abs(pos - pos_np)) <= 1e-12 * scale and np.max(np.abs(yaw - yaw_np)) <= 1e-12 * scale
    for l, order in enumerate(orders):  # the named accessors give the same numbers
        assert np.array_equal(tr.derivative(t, order), pos[l]) and np.array_equal(tr.yaw_at(t, order), yaw[l])
    for k in rng.integers(0, t.size, 12):  # scalar t: shapes as before, values as the array call
        p1, y1 = tr.sample(t[k], orders, yaw_orders)
        assert p1.shape == (5, 3) and y1.shape == (5,)
        assert np.array_equal(p1, pos[:, k]) and np.array_equal(y1, yaw[:, k])
        assert tr.derivative(t[k], 2).shape == (3,) and isinstance(tr.yaw_at(t[k], 1), float)
        for order in orders:
            assert np.allclose(_polyval_derivative(tr, t[k], order), pos[order, k], rtol=1e-12, atol=1e-12 * scale)
            if tr.yaw_coeffs is not None:
                assert np.isclose(_polyval_derivative(tr, t[k], order, yaw=True), yaw[order, k], rtol=1e-12, atol=1e-12 * scale)
    for backend in ("numba", "numpy"):  # a NaN time is an error, not NaN samples
        with pytest.raises(ValueError, match="NaN"):
            tr.sample(np.nan, orders, yaw_orders, backend=backend)
    # clamping: before t0 the start state, after t_end the end state
    assert np.array_equal(tr.sample(tr.t0 - 7.0)[0], tr.sample(tr.t0)[0])
    assert np.array_equal(tr.sample(tr.t_end + 7.0)[0], tr.sample(tr.t_end)[0])


def test_sample_orders_shapes_and_validation():
    rng = np.random.default_rng(7)
    tr = random_quintic(rng, M=5)
    t = np.linspace(tr.t0 - 1, tr.t_end + 1, 33)
    (p, v, a, j), (psi, psi_dot) = tr.sample(t)  # default: p, v, a, jerk; yaw, yaw rate
    assert np.array_equal(p, tr.position(t)) and np.array_equal(j, tr.jerk(t)) and p.flags.c_contiguous
    assert np.all(psi == tr.yaw) and np.all(psi_dot == 0.0)  # constant yaw
    pos, yaw = tr.sample(t, (3, 0, 6, 9), ())  # any order, above the degree: zero
    assert pos.shape == (4, 33, 3) and yaw.shape == (0, 33)
    assert np.array_equal(pos[1], p) and np.all(pos[2:] == 0.0)
    assert tr.sample(np.zeros(0))[0].shape == (4, 0, 3)
    assert np.array_equal(tr.sample(list(t[:3]))[0], tr.sample(t[:3])[0])
    assert np.array_equal(tr.sample(t[::2])[0], tr.sample(t[::2].copy())[0])  # strided t
    ro = t.copy()
    ro.flags.writeable = False
    assert np.array_equal(tr.sample(ro)[0], tr.sample(t)[0])
    for bad in ((-1,), (1.5,)):
        with pytest.raises(ValueError):
            tr.sample(t, bad)
    with pytest.raises(ValueError):
        tr.sample(t.reshape(3, 11))
    with pytest.raises(ValueError):
        tr.sample(t, backend="fortran")
