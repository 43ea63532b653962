"""The reachable set covers the real tracking error: the initial error propagated over the planner's
latency, a sample's radius covering the ticks within delta/2 of it, a degraded plan capped only where
its path is narrow, and a windy closed loop with >= 99 % of its ticks inside d_q - r_ego."""
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sl
from seal_msgs_py.types import Disturbance
from seal_msgs_py.vehicle import load_vehicle
from seal_planner.core.reachable_set import FrsConfig, ReachableSet, load_tracking_model

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "scripts"))
sys.path.insert(0, str(Path(__file__).resolve().parent))

VP = load_vehicle()
TRACKING = load_tracking_model()  # the controller's NMPC weights and flatness iterations
DELTA = 0.1


def _hover(K):
    z = np.zeros((K, 3))
    return z, z, z, np.zeros(K)


def test_lead_propagates_the_initial_error_over_the_latency():
    """Hovering (one Phi for every sample), a lead of one step is exactly one more sample in front."""
    K = 30
    rs = ReachableSet(FrsConfig(), VP, TRACKING)
    d = Disturbance(force=[0.0, 3.0, 0.0], bound=[0.6, 1.2, 0.4])
    plain = rs.radii(*_hover(K + 1), d, q0=0.03)
    led = rs.radii(*_hover(K), d, q0=0.03, lead=DELTA)
    np.testing.assert_allclose(led, plain[1:], rtol=1e-12)
    assert rs.radii(*_hover(K), d, q0=0.03, lead=0.0) == pytest.approx(plain[:K], rel=1e-12)
    short = rs.radii(*_hover(K), d, q0=0.03, lead=0.05)
    assert np.all(short > plain[:K]) and np.all(short < led)
    for bad in (-0.1, float("nan"), 11.0):
        with pytest.raises(ValueError, match="lead"):
            rs.radii(*_hover(K), d, lead=bad)


def test_window_radius_covers_the_half_steps_around_each_sample():
    K = 30
    d = Disturbance(force=[0.0, 3.0, 0.0], bound=[0.6, 1.2, 0.4])
    rs = ReachableSet(FrsConfig(), VP, TRACKING)
    plain = rs.radii(*_hover(K), d, q0=0.02)
    win = rs.radii(*_hover(K), d, q0=0.02, window=True)
    assert np.all(win >= plain) and win[0] > plain[0]
    # sample 0's window ends half a step later: one step of delta/2 from the initial ball
    half = ReachableSet(FrsConfig(delta=DELTA / 2), VP, TRACKING).radii(*_hover(2), d, q0=0.02)
    assert win[0] == pytest.approx(half[1], rel=1e-12)
    # in the steady state the window changes little (< 2 %)
    assert np.all(win[-5:] <= plain[-5:] * 1.02)


def test_monte_carlo_errors_stay_inside_the_windowed_radius_at_every_instant():
    """Linear error system e_dot = Phi^k e + D w, |w_i| <= b_i, from a ball of radius q0 measured ``lead``
    before sample 0: at every instant within delta/2 of sample k, |e_p| <= d_q^k - r_ego."""
    K, lead, q0 = 25, 0.05, 0.03
    t = np.arange(K) * DELTA
    vel = np.stack([2.0 + 0.3 * np.sin(t), 0.5 * np.sin(t), 0.0 * t], 1)
    acc = np.stack([0.3 * np.cos(t), 0.5 * np.cos(t), 0.0 * t], 1)
    jerk = np.stack([-0.3 * np.sin(t), -0.5 * np.sin(t), 0.0 * t], 1)
    yaw = np.zeros(K)
    rs = ReachableSet(FrsConfig(), VP, TRACKING)
    dist = Disturbance(force=[0.0, 4.0, 0.0], bound=[0.8, 1.5, 0.5])
    radii = rs.radii(vel, acc, jerk, yaw, dist, q0=q0, lead=lead, window=True) - VP.radius
    Phi, D = rs.closed_loop(vel, acc, jerk, yaw, dist)
    rng = np.random.default_rng(7)
    runs, sub = 600, 10
    h = DELTA / sub
    b = dist.bound
    e = rng.normal(size=(runs, 9))
    e *= q0 / np.linalg.norm(e, axis=1, keepdims=True)  # on the ball's surface
    const = rng.choice([-1.0, 1.0], size=(runs, 3)) * b

    def disc(P, step):
        C = np.zeros((12, 12))
        C[:9, :9], C[:9, 9:] = P, D
        F = sl.expm(C * step)
        return F[:9, :9], F[:9, 9:]

    def push(e, Ad, Bd, kind):
        w = const if kind == 0 else rng.choice([-1.0, 1.0], size=(runs, 3)) * b
        return e @ Ad.T + w @ Bd.T

    kind = 0
    Ad, Bd = disc(Phi[0], lead / 5)
    for _ in range(5):  # the latency before sample 0
        e = push(e, Ad, Bd, kind)
    worst = 0.0
    for k in range(K - 1):
        Ad, Bd = disc(Phi[k], h)
        for s in range(sub):
            tk = s * h  # time since sample k
            kk = k if tk < DELTA / 2 - 1e-12 else k + 1  # the nearest sample
            worst = max(worst, float(np.max(np.linalg.norm(e[:, :3], axis=1) / radii[kk])))
            e = push(e, Ad, Bd, kind)
            kind = 1 - kind if s % 3 == 0 else kind
    print(f"worst |e_p| / (d_q - r_ego) over the windows: {worst:.3f}")
    assert worst <= 1.0 + 1e-9
    assert worst > 0.2  # not vacuous


def test_degraded_plan_is_capped_only_near_the_narrow_part_of_its_path():
    from seal_planner.core.backend import local_radius_cap

    P = np.stack([np.linspace(0.0, 10.0, 101), np.zeros(101), np.full(101, 1.5)], 1)
    clearance = np.where(np.abs(P[:, 0] - 5.0) < 0.3, 0.62, 2.0)  # a slot at x = 5
    X = np.stack([np.linspace(0.0, 10.0, 21), np.full(21, 0.1), np.full(21, 1.5)], 1)
    cap = local_radius_cap(X, (P, clearance), d_s=0.3, window=1.0)
    near = np.abs(X[:, 0] - 5.0) <= 1.3 + 1e-9
    np.testing.assert_allclose(cap[near], 0.32)
    np.testing.assert_allclose(cap[~near], 1.7)


@pytest.mark.slow
def test_windy_closed_loop_frs_covers_the_true_tracking_error():
    """forest_wind at 6.5 m/s on the px4_pid plant of Table I (lockstep, deterministic): >= 99 % of the
    control ticks have the true tracking error inside d_q - r_ego; the breakdown script reports where
    the rest are and what an ideal plant + oracle estimate would leave."""
    import frs_coverage

    res = frs_coverage.run(cases="forest_px4_6.5", seeds="0", variants="as_is,ideal")
    by = res["by_variant"]
    for v in ("as_is", "ideal"):
        assert by[v]["success"] == 1, by[v]
        assert by[v]["coverage"] >= 0.99, (v, by[v])
        assert sum(by[v]["phases"].values()) >= by[v]["uncovered"]  # every uncovered tick is in some phase
    assert set(res["terms"]) == {"observer_error", "actuator_lag", "rate_lag_9state", "measurement_noise",
                                 "discretisation", "degraded_cap", "initial_set_latency", "linearisation"}
    for r in res["cases"]:  # each uncovered tick counted once in the term split
        assert r["discretisation"] + r["degraded_cap"] + r["start_of_plan"] + r["steady"] == r["uncovered"]


def test_replan_when_the_observer_bound_grows_past_the_planned_one():
    """A wind zone: the bound the trajectory in force was planned with no longer holds -> replan at once
    (not at the next period); a small growth, a shrinking bound or the fixed-clearance planner do not."""
    from seal_msgs_py.types import State
    from seal_planner.core.replan import ReplanConfig, Replanner
    from test_planner_replan import LinePlanner, open_map

    esdf = open_map()
    for frs, expect in ((True, True), (False, False)):
        pl = LinePlanner()
        pl.config = type("C", (), {"delta": 0.1, "frs": frs})
        rp = Replanner(ReplanConfig(), pl, r_ego=0.25, d_s=0.3)
        rp.set_goal(np.array([9.0, 5.0, 1.5]), esdf)
        s = State(p=[1.0, 5.0, 1.5])
        assert rp.update(0.0, s, esdf, [], Disturbance(bound=[0.2, 0.2, 0.1])) is not None
        assert rp.update(0.1, s, esdf, [], Disturbance(bound=[0.35, 0.35, 0.2])) is None  # < 1.5 b + 0.1 N
        assert rp.update(0.2, s, esdf, [], Disturbance(bound=[0.1, 0.1, 0.05])) is None  # shrinking
        new = rp.update(0.3, s, esdf, [], Disturbance(bound=[0.2, 0.9, 0.1]))
        assert (new is not None) == expect, rp.message
        if expect:
            assert "disturbance bound grew" in rp.message and np.allclose(rp.plan_bound, [0.2, 0.9, 0.1])
            assert rp.update(0.4, s, esdf, [], Disturbance(bound=[0.2, 0.9, 0.1])) is None  # the new plan holds
