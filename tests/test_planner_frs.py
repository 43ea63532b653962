"""Forward reachable set: exact channel sets, containment (Monte Carlo), growth with the bound, zero bound."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sl
from reference.planner import expm_taylor
from seal_msgs_py.params import config_from_dict
from seal_msgs_py.types import Disturbance
from seal_msgs_py.vehicle import load_vehicle, nominal_jacobians
from seal_planner.core.reachable_set import FrsConfig, ReachableSet, TrackingWeights, channel_shapes, load_tracking_model

VP = load_vehicle()
TRACKING = load_tracking_model()  # the controller's NMPC weights and flatness iterations
DELTA = 0.1


def flight(K=40, speed=2.0, seed=0):
    """Samples of a curving, accelerating flight (vel, acc, jerk, yaw) spaced DELTA."""
    t = np.arange(K) * DELTA
    w = 0.8
    vel = np.stack([speed + 0.5 * np.sin(w * t), 1.5 * np.sin(w * t), 0.3 * np.cos(w * t)], 1)
    acc = np.stack([0.5 * w * np.cos(w * t), 1.5 * w * np.cos(w * t), -0.3 * w * np.sin(w * t)], 1)
    jerk = np.stack([-0.5 * w * w * np.sin(w * t), -1.5 * w * w * np.sin(w * t), -0.3 * w * w * np.cos(w * t)], 1)
    yaw = 0.4 * t + 0.2
    return vel, acc, jerk, yaw


def van_loan_X(Phi, N, delta):
    """X = int_0^delta e^{-Phi s} N e^{-Phi^T s} ds by Van Loan's block exponential (reference)."""
    n = Phi.shape[0]
    C = np.zeros((2 * n, 2 * n))
    C[:n, :n] = Phi
    C[:n, n:] = N
    C[n:, n:] = -Phi.T
    F = sl.expm(C * delta)
    return F[n:, n:].T @ F[:n, n:]


def test_channel_sets_solve_eq5_and_match_van_loan():
    rs = ReachableSet(FrsConfig(delta=DELTA), VP, TRACKING)
    d = Disturbance(force=[2.0, -1.0, 0.5], bound=[1.0, 0.7, 0.4])
    Phi, D = rs.closed_loop(*flight(), d)
    assert np.all(np.linalg.eigvals(Phi).real < 0)
    for k in (0, 13, 39):
        Q, E = channel_shapes(Phi[k], D, d.bound, DELTA, 0.0)
        np.testing.assert_allclose(E, sl.expm(Phi[k] * DELTA), rtol=0, atol=1e-12)
        Em = sl.expm(-Phi[k] * DELTA)
        for i in range(3):
            N = DELTA * d.bound[i] ** 2 * np.outer(D[:, i], D[:, i])
            X = van_loan_X(Phi[k], N, DELTA)
            assert np.abs(Q[i] - X).max() <= 1e-9 * np.abs(X).max()
            residual = Phi[k] @ Q[i] + Q[i] @ Phi[k].T - (N - Em @ N @ Em.T)  # eq. 5 with epsilon = 0
            assert np.abs(residual).max() <= 1e-9 * np.abs(N).max()
    # the epsilon term: Q_i = X_i + epsilon delta^2 I on active channels only
    Qe, _ = channel_shapes(Phi[0], D, [1.0, 0.0, 0.4], DELTA, 0.5)
    Q0, _ = channel_shapes(Phi[0], D, [1.0, 0.0, 0.4], DELTA, 0.0)
    np.testing.assert_allclose(Qe[0] - Q0[0], 0.5 * DELTA**2 * np.eye(9), atol=1e-15)
    assert np.all(Qe[1] == 0.0)


@pytest.mark.parametrize("delta", [0.2, 0.5])
def test_long_or_stiff_steps_stay_exact(delta):
    """|Phi delta| up to 8 uses the quadrature; beyond, the Van Loan fallback: both match the reference."""
    rs = ReachableSet(FrsConfig(delta=delta), VP, TRACKING)
    d = Disturbance(force=[1.0, 0.0, 0.0], bound=[1.0, 0.5, 0.3])
    Phi, D = rs.closed_loop(*flight(10), d)
    Q, E = channel_shapes(Phi[3], D, d.bound, delta, 1e-4)
    np.testing.assert_allclose(E, sl.expm(Phi[3] * delta), atol=1e-11)
    for i in range(3):
        X = van_loan_X(Phi[3], delta * d.bound[i] ** 2 * np.outer(D[:, i], D[:, i]), delta) + 1e-4 * delta**2 * np.eye(9)
        assert np.abs(Q[i] - X).max() <= 1e-8 * np.abs(X).max()


def test_matrix_exponential_kernel():
    rng = np.random.default_rng(0)
    for scale in (0.01, 1.0, 8.0):
        M = rng.normal(size=(9, 9)) * scale
        np.testing.assert_allclose(expm_taylor(M), sl.expm(M), rtol=1e-10, atol=1e-12 * np.abs(sl.expm(M)).max())


def test_yaw_rotated_gain_is_the_lqr_gain_at_that_yaw():
    rs = ReachableSet(FrsConfig(), VP, TRACKING)
    w = TRACKING.nmpc.weights
    Qw = np.diag(w.position + w.velocity + w.attitude)
    Rw = np.diag([w.thrust, *w.rates])
    for psi in (0.0, 0.7, -2.5):
        x = np.zeros(9)
        x[8] = psi
        A, B, _ = nominal_jacobians(x, np.array([VP.hover_thrust, 0, 0, 0]), VP)
        P = sl.solve_continuous_are(A, B, Qw, Rw)
        K = -np.linalg.solve(Rw, B.T @ P)
        np.testing.assert_allclose(rs.gains(np.array([psi]))[0], K, atol=1e-6 * np.abs(K).max())


def test_zero_bound_gives_exactly_r_ego():
    vel, acc, jerk, yaw = flight()
    for eps in (0.0, 1e-3):
        rs = ReachableSet(FrsConfig(epsilon=eps, q0=0.0), VP, TRACKING)
        r = rs.radii(vel, acc, jerk, yaw, Disturbance(force=[3.0, 0.0, 0.0], bound=[0.0, 0.0, 0.0]))
        assert r.shape == (40,)
        assert np.all(r == VP.radius)
        assert np.all(rs.last_shapes == 0.0)
    off = ReachableSet(FrsConfig(enabled=False), VP, TRACKING)
    assert np.all(off.radii(vel, acc, jerk, yaw, Disturbance(bound=[5.0, 5.0, 5.0])) == VP.radius)
    assert ReachableSet(FrsConfig(), VP, TRACKING).radii(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0),
                                                Disturbance()).shape == (0,)


def test_radius_grows_with_the_bound_and_scales_linearly_without_epsilon():
    vel, acc, jerk, yaw = flight()
    rs = ReachableSet(FrsConfig(epsilon=1e-4), VP, TRACKING)
    prev = None
    for b in (0.25, 0.5, 1.0, 2.0, 4.0):
        r = rs.radii(vel, acc, jerk, yaw, Disturbance(force=[1.0, 0.0, 0.0], bound=[b, b, 0.5 * b]))
        assert r[0] == pytest.approx(VP.radius)  # the start: q0 = 0
        assert np.all(np.diff(r[:10]) > 0)  # the set grows from the start ...
        if prev is not None:
            assert np.all(r[1:] > prev[1:])  # ... and with the bound
        prev = r
    # epsilon = 0, q0 = 0: the set is linear in b_bar, the radius above r_ego proportional to it
    rs0 = ReachableSet(FrsConfig(epsilon=0.0), VP, TRACKING)
    r1 = rs0.radii(vel, acc, jerk, yaw, Disturbance(bound=[1.0, 0.6, 0.3])) - VP.radius
    r3 = rs0.radii(vel, acc, jerk, yaw, Disturbance(bound=[3.0, 1.8, 0.9])) - VP.radius
    np.testing.assert_allclose(r3, 3.0 * r1, rtol=1e-9, atol=1e-15)
    # one channel only: the set stretches along that axis
    rs0.radii(vel, acc, jerk, np.zeros(40), Disturbance(bound=[0.0, 1.0, 0.0]))
    Q = rs0.last_shapes[-1]
    assert Q[1, 1] > 5 * Q[0, 0] and Q[1, 1] > 5 * Q[2, 2]


def test_linearisation_sees_the_wind():
    """F_hat enters the flat states (tilt, thrust), so the same bound gives a different set.

    An updraft unloads the rotors (less thrust, so a tilt error moves the vehicle less and the
    fixed surrogate gain corrects position errors more slowly): the set grows. A downdraft does
    the opposite. (A horizontal wind raises the thrust too, and at a fixed bound shrinks the set
    slightly; the planner's margin grows with the wind through b_bar, which the observer scales
    with |F_hat|.)
    """
    vel, acc, jerk, yaw = flight()
    rs = ReachableSet(FrsConfig(), VP, TRACKING)
    b = [1.0, 1.0, 0.5]
    calm = rs.radii(vel, acc, jerk, yaw, Disturbance(force=[0, 0, 0], bound=b))
    Phi_calm, _ = rs.closed_loop(vel, acc, jerk, yaw, Disturbance(force=[0, 0, 0], bound=b))
    up = rs.radii(vel, acc, jerk, yaw, Disturbance(force=[0, 0, 6.0], bound=b))
    down = rs.radii(vel, acc, jerk, yaw, Disturbance(force=[0, 0, -6.0], bound=b))
    Phi_side, _ = rs.closed_loop(vel, acc, jerk, yaw, Disturbance(force=[5.0, 0, 0], bound=b))
    assert np.abs(Phi_side - Phi_calm).max() > 0.1  # the wind tilts the linearisation
    assert np.all(up[5:] > calm[5:] * 1.02)
    assert np.all(down[5:] < calm[5:])
    # stronger updraft, larger set
    up2 = rs.radii(vel, acc, jerk, yaw, Disturbance(force=[0, 0, 9.0], bound=b))
    assert np.all(up2[5:] > up[5:])


def test_monte_carlo_bounded_disturbances_stay_inside_the_ellipsoids():
    """>= 1000 seeded runs of the linearised closed-loop error system e_dot = Phi^k e + D w, |w_i| <= b_i."""
    K = 40
    vel, acc, jerk, yaw = flight(K)
    q0 = 0.02
    rs = ReachableSet(FrsConfig(epsilon=1e-4, q0=q0), VP, TRACKING)
    dist = Disturbance(force=[3.0, -2.0, 0.0], bound=[1.2, 0.8, 0.5])
    radii = rs.radii(vel, acc, jerk, yaw, dist)
    Q = rs.last_full
    Phi, D = rs.closed_loop(vel, acc, jerk, yaw, dist)
    rng = np.random.default_rng(2024)
    runs, sub = 1200, 8
    h = DELTA / sub
    b = dist.bound
    # initial errors inside the ball of radius q0 (Q(0) = q0^2 I), some on its surface
    e = rng.normal(size=(runs, 9))
    e *= (q0 * rng.uniform(0, 1, (runs, 1)) ** (1 / 9)) / np.linalg.norm(e, axis=1, keepdims=True)
    e[:100] *= q0 / np.linalg.norm(e[:100], axis=1, keepdims=True)
    # disturbance families: constant corners of the box, bang-bang switching, uniform noise
    kind = np.arange(runs) % 3
    const = rng.choice([-1.0, 1.0], size=(runs, 3)) * b
    worst = 0.0
    pos_ratio = 0.0
    for k in range(K):
        Qinv = np.linalg.inv(Q[k])
        m = np.einsum("ri,ij,rj->r", e, Qinv, e)
        worst = max(worst, m.max())
        pos_ratio = max(pos_ratio, (np.linalg.norm(e[:, :3], axis=1) / (radii[k] - VP.radius)).max())
        if k == K - 1:
            break
        C = np.zeros((12, 12))
        C[:9, :9] = Phi[k]
        C[:9, 9:] = D
        F = sl.expm(C * h)  # exact discretisation for a disturbance held over each sub-step
        Ad, Bd = F[:9, :9], F[:9, 9:]
        for _ in range(sub):
            w = np.where(kind[:, None] == 0, const, 0.0)
            w = np.where(kind[:, None] == 1, rng.choice([-1.0, 1.0], size=(runs, 3)) * b, w)
            w = np.where(kind[:, None] == 2, rng.uniform(-1, 1, (runs, 3)) * b, w)
            e = e @ Ad.T + w @ Bd.T
    print(f"MC worst e^T Q^-1 e = {worst:.3f}, worst |e_p| / (d_q - r_ego) = {pos_ratio:.3f}")
    assert worst <= 1.0 + 1e-9, f"an error left its ellipsoid: max e^T Q^-1 e = {worst}"
    assert pos_ratio <= 1.0 + 1e-9
    # and the bound is not vacuous: the worst sampled position error uses a fair part of d_q - r_ego
    assert pos_ratio > 0.2, pos_ratio


def test_bad_input_and_config_are_rejected():
    rs = ReachableSet(FrsConfig(), VP, TRACKING)
    vel, acc, jerk, yaw = flight(10)
    bad = vel.copy()
    bad[3, 1] = np.nan
    with pytest.raises(ValueError, match="vel"):
        rs.radii(bad, acc, jerk, yaw, Disturbance(bound=[1, 1, 1]))
    with pytest.raises(ValueError, match="shape"):
        rs.radii(vel[:5], acc, jerk, yaw, Disturbance(bound=[1, 1, 1]))
    with pytest.raises(ValueError, match="finite"):
        rs.radii(vel, acc, jerk, yaw, Disturbance(force=[np.inf, 0, 0], bound=[1, 1, 1]))
    with pytest.raises(ValueError, match="position"):
        TrackingWeights(position=[1.0, 2.0, 3.0], velocity=[1.0, 1.0, 1.0], attitude=[1.0, 1.0, 1.0], thrust=0.1,
                        rates=[1.0, 1.0, 1.0])
    with pytest.raises(ValueError, match="delta"):
        config_from_dict(FrsConfig, {"delta": -0.1})
    cfg = config_from_dict(FrsConfig, {"delta": 0.05, "epsilon": 0.0, "enabled": True})
    assert cfg.delta == 0.05
