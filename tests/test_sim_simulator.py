"""seal_sim simulator: reproducibility, events, disturbance force, odometry noise/latency, a flight of the default scene."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq
from seal_msgs_py.types import Command
from seal_sim.core.scenario import load_scenario
from seal_sim.core.simulator import Simulator


def _sim(name="default", seed=None, **ov):
    return Simulator(load_scenario(name, ov or None), seed=seed)


def _track(sim, p_ref, v_ref, a_ref):
    """A small geometric position controller (test helper, not the SEAL controller)."""
    s = sim.true_state
    vp = sim.params.vehicle
    a_des = a_ref + 4.0 * (p_ref - s.p) + 3.5 * (v_ref - s.v)
    R = s.R
    f = vp.mass * (a_des + [0, 0, vp.gravity]) + R @ np.diag(vp.drag) @ R.T @ s.v
    z_des = f / np.linalg.norm(f)
    err = R.T @ np.cross(R[:, 2], z_des)
    yaw = math.atan2(R[1, 0], R[0, 0])
    return Command(thrust=float(f @ R[:, 2]), rates=[8.0 * err[0], 8.0 * err[1], -2.0 * yaw])


def _straight_line(p0, p1, v_max=2.0, a_max=2.0):
    d = np.subtract(p1, p0)
    L = float(np.linalg.norm(d))
    u = d / L
    ta = v_max / a_max
    tc = (L - v_max * ta) / v_max

    def ref(t):
        if t < ta:
            s, v, a = 0.5 * a_max * t * t, a_max * t, a_max
        elif t < ta + tc:
            s, v, a = 0.5 * v_max * ta + v_max * (t - ta), v_max, 0.0
        elif t < 2 * ta + tc:
            r = 2 * ta + tc - t
            s, v, a = L - 0.5 * a_max * r * r, a_max * r, -a_max
        else:
            s, v, a = L, 0.0, 0.0
        return np.asarray(p0) + u * s, u * v, u * a

    return ref, 2 * ta + tc


def test_default_scene_is_flyable_at_2_m_s():
    """Without the moving column, a 2 m/s straight flight through the fan zone reaches the goal in 10-20 s."""
    sim = _sim(**{"obstacles.moving": []})
    ref, T = _straight_line(sim.start.p, sim.goals[0])
    while not sim.done:
        sim.step(_track(sim, *ref(sim.t)))
    kinds = [e["type"] for e in sim.events]
    assert kinds == ["goal_reached"], sim.events
    assert 10.0 <= sim.events[0]["t"] <= 20.0
    assert sim.success and 0.1 < sim.min_clearance < 2.0


def test_default_scene_column_crosses_the_straight_path():
    """With the moving column, the same blind straight flight is hit by it (the scene needs replanning)."""
    sim = _sim()
    ref, _ = _straight_line(sim.start.p, sim.goals[0])
    while not sim.done:
        sim.step(_track(sim, *ref(sim.t)))
    ev = sim.events[-1]
    assert ev["type"] == "collision" and ev["details"]["obstacle"]["kind"] == "moving_cylinder"
    assert 6.0 < ev["t"] < 10.0


def test_moving_column_hits_a_vehicle_waiting_on_its_path():
    sim = _sim()
    mv = sim.scenario.obstacles.moving[0]
    p = np.array([mv.waypoints[0][0], 0.0, 1.2])
    while not sim.done and sim.t < 20:
        sim.step(_track(sim, p, np.zeros(3), np.zeros(3)))
    col = [e for e in sim.events if e["type"] == "collision"]
    assert col and col[0]["details"]["obstacle"]["kind"] == "moving_cylinder"
    assert col[0]["details"]["obstacle"]["id"] == mv.id
    assert sim.done and sim.frozen and sim.min_clearance < 0
    # the column was where its waypoints say at the time of the hit
    t_hit = col[0]["t"]
    ob = sim.moving_obstacles(t_hit)[0]
    assert np.hypot(*(ob.position[:2] - col[0]["position"][:2])) < mv.radius + sim.radius + 1e-6


def _trace(sim, n=300):
    out = []
    rng = np.random.default_rng(0)
    for _ in range(n):
        m = sim.step(Command(thrust=14.0 + rng.normal(), rates=rng.normal(size=3) * 0.2))
        out.append(np.r_[m.p, m.v, m.q, m.w, m.t, sim.wind_velocity, sim.true_state.p])
    return np.array(out)


def test_seeded_runs_reproduce_bit_for_bit():
    ov = {"wind.sigma2": 1.0, "plant_overrides": {"noise": {"position": 0.01, "velocity": 0.02, "attitude": 0.01}}}
    a = _trace(_sim("figure8", seed=3, **ov))
    b = _trace(_sim("figure8", seed=3, **ov))
    np.testing.assert_array_equal(a, b)
    c = _trace(_sim("figure8", seed=4, **ov))
    assert not np.array_equal(a, c)
    sim = _sim("figure8", seed=3, **ov)
    _trace(sim, 50)
    sim.reset()
    np.testing.assert_array_equal(_trace(sim), a)


def test_disturbance_force_is_what_the_nominal_model_misses():
    # no wind, no quadratic drag: the nominal model explains everything
    sim = _sim("figure8", **{"wind.mean": [0, 0, 0], "wind.sigma2": 0.0, "plant_overrides": {"quad_drag": 0.0}})
    rng = np.random.default_rng(2)
    for _ in range(100):
        sim.step(Command(thrust=15.0, rates=rng.normal(size=3)))
        np.testing.assert_allclose(sim.disturbance_force, 0.0, atol=1e-9)
    # a vehicle at rest, level, in a steady wind w feels D w + c_q |w| w
    sim = _sim("figure8", **{"wind.mean": [3.0, -1.0, 0.0], "wind.sigma2": 0.0})
    sim.plant.reset(sim.start)
    sim.step(Command(thrust=sim.params.vehicle.hover_thrust), dt=1e-6)
    w = np.array([3.0, -1.0, 0.0])
    expect = np.diag(sim.params.vehicle.drag) @ w + sim.params.quad_drag * np.linalg.norm(w) * w
    np.testing.assert_allclose(sim.disturbance_force, expect, rtol=1e-4)
    np.testing.assert_allclose(sim.wind_velocity, w)


def test_events_out_of_bounds_time_limit_and_ground_crash():
    sim = _sim("figure8", **{"wind.mean": [0, 0, 0], "wind.sigma2": 0.0, "time_limit": 0.5})
    while not sim.done:
        sim.step(Command(thrust=sim.params.vehicle.hover_thrust))
    assert [e["type"] for e in sim.events] == ["time_limit"] and sim.t == pytest.approx(0.5)
    sim = _sim("figure8", **{"wind.mean": [0, 0, 0], "wind.sigma2": 0.0})
    while not sim.done:
        sim.step(Command(thrust=30.0))  # climbs out of the 8 m ceiling
    assert sim.events[-1]["type"] == "out_of_bounds" and sim.events[-1]["position"][2] > 8.0
    ideal = {"quad_drag": 0.0, "vehicle": {"thrust_min": 0.0, "drag": [0.0, 0.0, 0.0]}}
    sim = _sim("figure8", **{"wind.mean": [0, 0, 0], "wind.sigma2": 0.0, "plant_overrides": ideal})
    while not sim.done:
        sim.step(Command(thrust=0.0))  # drops from 2 m
    ev = sim.events[-1]
    assert ev["type"] == "collision" and ev["details"]["obstacle"]["kind"] == "ground"
    # counted when the centre comes within the vehicle radius of the ground, falling fast
    assert ev["details"]["distance"] < sim.radius and ev["details"]["speed"] > 5.0
    g, tau, r = 9.81, sim.params.thrust_tau, sim.radius  # the hover thrust decays with the thrust lag

    def z(t):
        return 2.0 - g * t * t / 2 + g * tau * t - g * tau * tau * (1 - math.exp(-t / tau)) - r

    assert ev["t"] == pytest.approx(brentq(z, 0.1, 2.0), abs=0.0021)  # at the 2 ms substep
    assert sim.frozen


def test_goals_in_order_and_success():
    sim = _sim("figure8", **{"wind.mean": [0, 0, 0], "wind.sigma2": 0.0, "goals": [[0, 0, 2.3], [0, 0, 2.0]],
                             "goal_tolerance": 0.1})
    for p in ([0, 0, 2.3], [0, 0, 2.0]):
        for _ in range(300):
            sim.step(_track(sim, np.array(p, float), np.zeros(3), np.zeros(3)))
    assert [e["details"]["index"] for e in sim.events if e["type"] == "goal_reached"] == [0, 1]
    assert sim.success


def test_odometry_noise_and_latency():
    ov = {"wind.mean": [0, 0, 0], "wind.sigma2": 0.0,
          "plant_overrides": {"noise": {"position": 0.02, "velocity": 0.05, "attitude": 0.01, "rates": 0.03}}}
    sim = _sim("figure8", seed=1, **ov)
    err = []
    for _ in range(2000):
        m = sim.step(Command(thrust=sim.params.vehicle.hover_thrust))
        s = sim.true_state
        rot = np.linalg.norm(m.q - s.q) * 2  # small-angle rotation size
        err.append(np.r_[m.p - s.p, m.v - s.v, m.w - s.w, rot])
    e = np.array(err)
    np.testing.assert_allclose(e[:, 0:3].std(0), 0.02, rtol=0.1)
    np.testing.assert_allclose(e[:, 3:6].std(0), 0.05, rtol=0.1)
    np.testing.assert_allclose(e[:, 6:9].std(0), 0.03, rtol=0.1)
    assert np.mean(e[:, 9] ** 2) == pytest.approx(3 * 0.01 ** 2, rel=0.15)
    sim = _sim("figure8", **{"wind.mean": [0, 0, 0], "wind.sigma2": 0.0, "plant_overrides": {"noise.latency": 0.05}})
    truth = []
    for _ in range(20):
        m = sim.step(Command(thrust=20.0))
        truth.append(sim.true_state)
        if len(truth) > 5:
            assert m.t == pytest.approx(truth[-6].t) and np.array_equal(m.p, truth[-6].p)


def test_bad_command_is_rejected_without_change():
    sim = _sim("figure8")
    sim.step(Command(thrust=14.0))
    x, t = sim.plant.x, sim.t
    with pytest.raises(ValueError, match="not finite"):
        sim.step(Command(thrust=14.0, rates=[0, float("nan"), 0]))
    with pytest.raises(ValueError, match="dt"):
        sim.step(Command(thrust=14.0), dt=float("inf"))
    np.testing.assert_array_equal(sim.plant.x, x)
    assert sim.t == t


def test_views_occupancy_and_moving_obstacles():
    sim = _sim()
    occ, origin = sim.occupancy(0.2)
    lo, hi = sim.bounds
    np.testing.assert_array_equal(origin, lo)
    assert occ.shape == tuple(np.ceil((hi - lo) / 0.2 - 1e-9).astype(int))
    pts = sim.occupied_points(0.2)
    assert len(pts) == occ.sum() and np.all(pts >= lo) and np.all(pts <= hi)
    ob = sim.moving_obstacles(0.0)
    assert len(ob) == 1 and abs(np.linalg.norm(ob[0].velocity) - 0.8) < 1e-12
    assert sim.start.p.tolist() == sim.scenario.start.position
    assert sim.summary()["done"] is False


def test_collision_freezes_the_vehicle_where_it_hit():
    from seal_sim.core.obstacles import signed_distance

    sim = _sim("figure8", **{"wind.mean": [0, 0, 0], "wind.sigma2": 0.0,
                             "obstacles.boxes": [{"min": [3.0, -1.0, 0.0], "max": [4.0, 1.0, 4.0]}]})
    target = np.array([6.0, 0.0, 2.0])
    while not sim.done:
        sim.step(_track(sim, target, np.zeros(3), np.zeros(3)))
    ev = sim.events[-1]
    assert ev["type"] == "collision" and ev["details"]["obstacle"]["kind"] == "box"
    p = sim.true_state.p
    np.testing.assert_array_equal(ev["position"], p)  # frozen at the hit substep
    d = signed_distance(p, sim.arrays)[0]
    speed = ev["details"]["speed"]
    assert sim.radius - speed * 0.002 - 1e-9 <= d < sim.radius  # within one 2 ms substep of first contact
    for _ in range(10):
        sim.step(Command(thrust=30.0))
    np.testing.assert_array_equal(sim.true_state.p, p)


def test_loop_latency_pairs_commands_with_the_odometry_they_answer():
    from seal_sim.core.loop_latency import LoopLatency

    ll = LoopLatency(keep=3)
    for k in range(5):
        ll.published(100.0 + 0.01 * k, wall=10.0 + 0.01 * k)
    assert ll.received(100.01, wall=10.02) is None  # forgotten (only the last 3 kept): counted, not timed
    assert ll.received(100.04, wall=10.0415) == pytest.approx(0.0015)
    assert ll.received(100.04, wall=10.05) is None  # each odometry answers once
    assert ll.received(100.02 + 1e-10, wall=10.023) == pytest.approx(0.003)  # float round trip of the stamp
    lat, rng = ll.take_batch()
    assert lat == pytest.approx([0.0015, 0.003]) and rng == pytest.approx((100.02, 100.04))
    assert (ll.answered, ll.unmatched) == (2, 2)
    assert ll.take_batch() == ([], None)
