"""seal_sim plant: kernel vs numpy reference, hover, free fall, wind drag, lags, saturation, ground."""
from __future__ import annotations

import math

import numpy as np
import pytest
from seal_msgs_py.types import Command, State
from seal_sim.core import plant as P

from seal_msgs_py import frames


@pytest.fixture(scope="module")
def params():
    return P.load_plant_params()


def _ideal(params, **kw):
    """Drag-free plant variant (for closed-form checks)."""
    veh = {"drag": [0.0, 0.0, 0.0], "thrust_min": 0.0}
    veh.update(kw.pop("vehicle", {}))
    ov = {"quad_drag": 0.0, "vehicle": veh, **kw}
    return P.load_plant_params(overrides=ov)


def test_kernel_matches_numpy_reference(params):
    rng = np.random.default_rng(3)
    prm = params.vector()
    for _ in range(50):
        q = rng.normal(size=4)
        x = np.r_[rng.normal(size=3), rng.normal(size=3) * 3, q / np.linalg.norm(q), rng.normal(size=3), rng.uniform(1, 30),
                  rng.uniform(0, 8, size=4)]
        cmd = np.r_[rng.uniform(-5, 40), rng.normal(size=3) * 5]
        wind = rng.normal(size=3) * 4
        ref = P.plant_rhs_numpy(x, cmd, wind, params)
        out = np.zeros(P.NX)
        vp = params.vehicle
        wc = np.clip(cmd[1:], -np.asarray(vp.body_rate_max), vp.body_rate_max)
        P._rhs(x, float(np.clip(cmd[0], vp.thrust_min, vp.thrust_max)), wc, wind, prm, out, np.zeros(4))
        np.testing.assert_allclose(out, ref, rtol=1e-12, atol=1e-12)
        f = np.zeros(3)
        P.aero_force(x, wind, prm, f)
        R = frames.quat_to_rot(x[6:10])
        va = x[3:6] - wind
        np.testing.assert_allclose(f, -R @ np.diag(vp.drag) @ R.T @ va - params.quad_drag * np.linalg.norm(va) * va, atol=1e-12)


def test_hover_equilibrium(params):
    pl = P.Plant(params)
    pl.reset(State(p=[1.0, 2.0, 3.0]))
    hover = Command(thrust=params.vehicle.hover_thrust)
    for _ in range(500):
        pl.step(hover, np.zeros(3), 0.01)
    s = pl.state
    assert s.t == pytest.approx(5.0, abs=1e-12)
    np.testing.assert_allclose(s.p, [1.0, 2.0, 3.0], atol=1e-9)
    np.testing.assert_allclose(s.v, 0.0, atol=1e-9)
    np.testing.assert_allclose(s.q, [0, 0, 0, 1], atol=1e-12)
    assert pl.thrust == pytest.approx(params.vehicle.hover_thrust)


def test_free_fall_matches_g(params):
    pp = _ideal(params)
    pl = P.Plant(pp)
    pl.reset(State(p=[0.0, 0.0, 50.0], v=[1.0, 0.0, 0.0]), thrust=0.0)
    for _ in range(100):
        pl.step(Command(thrust=0.0), np.zeros(3), 0.01)
    s = pl.state
    g = pp.vehicle.gravity
    assert s.p[2] == pytest.approx(50.0 - 0.5 * g * 1.0, abs=1e-9)
    assert s.v[2] == pytest.approx(-g, abs=1e-9)
    assert s.p[0] == pytest.approx(1.0, abs=1e-9)


def test_constant_wind_drag_accelerates_toward_wind_speed(params):
    """No thrust, level attitude: the horizontal velocity approaches the wind speed, drag-limited."""
    wind = np.array([4.0, -2.0, 0.0])
    lin = _ideal(params, vehicle={"drag": [0.35, 0.35, 0.12]}, ground_z=-1e6)  # linear drag only
    pl = P.Plant(lin)
    pl.reset(State(p=[0, 0, 0]), thrust=0.0)
    m, D = lin.vehicle.mass, lin.vehicle.drag[0]
    for k in range(1, 301):
        pl.step(Command(thrust=0.0), wind, 0.01)
        # exact solution of v' = D (w - v) / m for the level body (horizontal decoupled from the fall)
        expect = wind[:2] * (1 - math.exp(-D * k * 0.01 / m))
        np.testing.assert_allclose(pl.state.v[:2], expect, atol=1e-8)
    # with the quadratic drag the approach is faster, still monotone and never overshoots
    full = P.load_plant_params(overrides={"vehicle.thrust_min": 0.0, "ground_z": -1e6})
    pq = P.Plant(full)
    pq.reset(State(p=[0, 0, 0]), thrust=0.0)
    prev = 0.0
    for _ in range(300):
        pq.step(Command(thrust=0.0), wind, 0.01)
        vx = pq.state.v[0]
        assert prev <= vx < wind[0]
        prev = vx
    assert vx > wind[0] * (1 - math.exp(-D * 3.0 / m))
    assert pq.aero_force[0] > 0  # the air pushes along +x while the body is slower than the wind


def test_rate_response_thrust_lag_and_saturation(params):
    pl = P.Plant(params)
    pl.reset(State(p=[0, 0, 10.0]))
    tau, ttau = params.rate_tau, params.thrust_tau
    T0 = params.vehicle.hover_thrust
    cmd = Command(thrust=20.0, rates=[1.0, -0.5, 100.0])  # r beyond its 2 rad/s limit
    pl.step(cmd, np.zeros(3), 0.05)
    w = pl.state.w
    a = 1 - math.exp(-0.05 / tau)
    np.testing.assert_allclose(w[:2], np.array([1.0, -0.5]) * a, rtol=1e-6)
    assert w[2] == pytest.approx(params.vehicle.body_rate_max[2] * a, rel=1e-6)
    assert pl.thrust == pytest.approx(20.0 + (T0 - 20.0) * math.exp(-0.05 / ttau), rel=1e-7)
    pl.step(Command(thrust=1e3), np.zeros(3), 1.0)
    assert pl.thrust == pytest.approx(params.vehicle.thrust_max, rel=1e-9)
    assert pl.thrust <= params.vehicle.thrust_max


def test_attitude_on_quaternions_passes_through_90_degrees_pitch(params):
    pp = _ideal(params, vehicle={"body_rate_max": [4.0, 4.0, 2.0]}, ground_z=-1e6)
    pl = P.Plant(pp)
    pl.reset(State(p=[0, 0, 0]), thrust=0.0)
    wc, tau = 2.0, pp.rate_tau
    for _ in range(100):
        pl.step(Command(thrust=0.0, rates=[0.0, wc, 0.0]), np.zeros(3), 0.01)
    t = 1.0
    angle = wc * (t - tau * (1 - math.exp(-t / tau)))  # integral of the first-order rate
    assert angle > math.pi / 2
    q = pl.state.q
    assert np.linalg.norm(q) == pytest.approx(1.0, abs=1e-12)
    expect = frames.quat_normalize(np.array([0.0, math.sin(angle / 2), 0.0, math.cos(angle / 2)]))
    np.testing.assert_allclose(q, expect, atol=1e-7)


def test_ground_contact_landing_and_crash(params):
    pl = P.Plant(params)
    # slow: a gentle descent settles on the ground and can take off again
    pl.reset(State(p=[0, 0, 0.05], v=[0, 0, -0.3]))
    pl.step(Command(thrust=params.vehicle.hover_thrust * 0.98), np.zeros(3), 0.5)
    assert pl.landed and not pl.crashed
    assert pl.state.p[2] == params.ground_z
    np.testing.assert_allclose(pl.state.v, 0.0)
    for _ in range(50):
        pl.step(Command(thrust=20.0), np.zeros(3), 0.01)
    assert not pl.landed and pl.state.p[2] > 0.1
    # fast: a drop from 3 m is a crash
    pl.reset(State(p=[0, 0, 3.0]), thrust=1.0)
    res = None
    for _ in range(200):
        res = pl.step_checked(Command(thrust=0.0), np.zeros(3), 0.01)
        if pl.crashed:
            break
    assert pl.crashed
    assert res[P.R_CRASH_SPEED] > 5.0
    assert pl.state.p[2] == params.ground_z


def test_step_rejects_bad_input_and_keeps_state(params):
    pl = P.Plant(params)
    pl.reset(State(p=[0, 0, 2.0]))
    x0 = pl.x
    with pytest.raises(ValueError, match="not finite"):
        pl.step(Command(thrust=float("nan")), np.zeros(3), 0.01)
    with pytest.raises(ValueError, match="wind"):
        pl.step(Command(thrust=10.0), [0.0, float("inf"), 0.0], 0.01)
    with pytest.raises(ValueError, match="dt"):
        pl.step(Command(thrust=10.0), np.zeros(3), 0.0)
    with pytest.raises(FloatingPointError, match="undone"):  # finite input, overflowing dynamics
        pl.step(Command(thrust=10.0), np.array([1e200, 0.0, 0.0]), 0.01)
    np.testing.assert_array_equal(pl.x, x0)
    assert pl.t == 0.0
    pl.step(Command(thrust=10.0), np.zeros(3), 0.01)  # still usable
    assert pl.t == 0.01 and np.all(np.isfinite(pl.x))


def test_substeps_respect_rate_hz(params):
    pl = P.Plant(params)
    assert pl.substeps(0.01) == 5
    assert pl.substeps(0.0101) == 6
    assert pl.substeps(0.001) == 1


def test_load_plant_params_validates(tmp_path, params):
    assert params.rate_hz >= 500 and params.vehicle.mass == 1.5
    bad = tmp_path / "plant.yaml"
    bad.write_text("/**:\n  ros__parameters:\n    rate_tau: -0.1\n")
    with pytest.raises(ValueError, match="rate_tau"):
        P.load_plant_params(bad)
    bad.write_text("/**:\n  ros__parameters:\n    rate_hz: 100.0\n")
    with pytest.raises(ValueError, match="rate_hz"):
        P.load_plant_params(bad)
    bad.write_text("/**:\n  ros__parameters:\n    bogus: 1.0\n")
    with pytest.raises(ValueError, match="bogus"):
        P.load_plant_params(bad)
    ok = tmp_path / "ok.yaml"
    ok.write_text("/**:\n  ros__parameters:\n    quad_drag: 0.0\n    vehicle: {mass: 2.0}\n")
    pp = P.load_plant_params(ok, overrides={"noise.position": 0.01})
    assert pp.vehicle.mass == 2.0 and pp.quad_drag == 0.0 and pp.noise.position == 0.01
    assert pp.vehicle.drag == params.vehicle.drag


def test_plant_agrees_with_the_nominal_model_up_to_the_disturbance_force(params):
    """Frames/conventions check: plant accel = nominal accel (actual T, F = aero + R D R^T v) and
    the quaternion kinematics match the Euler-rate kinematics of seal_msgs_py."""
    from seal_msgs_py.vehicle import nominal_dynamics

    rng = np.random.default_rng(7)
    prm = params.vector()
    vp = params.vehicle
    for _ in range(30):
        euler = rng.uniform([-0.6, -0.6, -3], [0.6, 0.6, 3])
        q = frames.euler_to_quat(euler)
        w_body = rng.normal(size=3)
        x = np.r_[rng.normal(size=3), rng.normal(size=3) * 2, q, w_body, rng.uniform(5, 25), np.zeros(4)]
        wind = rng.normal(size=3) * 3
        xdot = np.zeros(P.NX)
        P._rhs(x, x[13], w_body, wind, prm, xdot, np.zeros(4))  # rates already at their command: w_dot = 0
        f_aero = np.zeros(3)
        P.aero_force(x, wind, prm, f_aero)
        R = frames.quat_to_rot(q)
        F = f_aero + R @ np.diag(vp.drag) @ R.T @ x[3:6]
        euler_dot = frames.body_rates_to_euler_rates(euler, w_body)
        nom = nominal_dynamics(np.r_[x[0:6], euler], np.r_[x[13], euler_dot], F, vp)
        np.testing.assert_allclose(xdot[3:6], nom[3:6], atol=1e-12)
        # quaternion rate -> Euler rate by a finite difference through the shared conversions
        h = 1e-7
        e2 = frames.quat_to_euler(frames.quat_normalize(q + h * xdot[6:10]))
        np.testing.assert_allclose((e2 - euler) / h, euler_dot, atol=1e-5)
