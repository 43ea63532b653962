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
