"""Dead-time compensation of the NMPC (vehicle ``rate_delay``): the predictor and the closed loop."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from seal_controller.core.config import load_nmpc_config
from seal_controller.core.nmpc import Nmpc
from seal_msgs_py.types import State, Trajectory
from seal_msgs_py.vehicle import load_vehicle, rate_lag_dynamics

VP0 = load_vehicle()
DELAY = 0.06


def circle(radius=2.0, speed=2.5, T=12.0, z=1.5):
    ts = np.linspace(0.0, T, 241)
    w = speed / radius
    p = np.stack([radius * np.cos(w * ts), radius * np.sin(w * ts), np.full_like(ts, z)], 1)
    v = np.stack([-radius * w * np.sin(w * ts), radius * w * np.cos(w * ts), np.zeros_like(ts)], 1)
    a = np.stack([-radius * w * w * np.cos(w * ts), -radius * w * w * np.sin(w * ts), np.zeros_like(ts)], 1)
    return Trajectory.from_hermite(ts, p, v, a)


def fly(nmpc: Nmpc, plant_delay: float, T=8.0, dt=0.01, seed=0):
    """Closed loop on the rate-lag model whose body rates follow the command ``plant_delay`` late; returns
    the mean position error [m] after the first 2 s."""
    traj = circle()
    rng = np.random.default_rng(seed)
    x = np.zeros(12)
    x[:3] = traj.position(0.0)
    x[3:6] = traj.velocity(0.0)
    nmpc.reset()
    lag = int(round(plant_delay / dt))
    queue = [np.r_[VP0.hover_thrust, 0.0, 0.0, 0.0]] * lag
    errs = []
    for k in range(int(round(T / dt))):
        t = k * dt
        s = State.from_euler(x[:3], x[3:6], x[6:9], w=x[9:12], t=t)
        c = nmpc.solve(s, traj, t, None)
        queue.append(np.r_[c.thrust, c.rates])
        u = queue.pop(0)
        for _ in range(10):
            x = x + dt / 10 * rate_lag_dynamics(x, u, np.zeros(3), VP0)
        x[9:12] += rng.normal(0.0, 0.01, 3)
        assert np.all(np.isfinite(x)) and np.linalg.norm(x[6:8]) < 1.2, f"diverged at t={t:.2f}"
        if t >= 2.0:
            errs.append(np.linalg.norm(x[:3] - traj.position(t + dt)))
    return float(np.mean(errs))


def test_delay_predictor_matches_integrating_the_held_commands():
    vp = dataclasses.replace(VP0, rate_delay=DELAY)
    nmpc = Nmpc(load_nmpc_config(), vp)
    assert nmpc.ocp.delay_fn is not None and nmpc.ocp.delay_steps >= 6
    rng = np.random.default_rng(1)
    x0 = np.r_[0.0, 0.0, 1.0, 1.0, -0.5, 0.2, 0.1, -0.05, 0.3, 0.4, -0.2, 0.1]
    t = 5.0
    stamps = t - 0.1 + 0.01 * np.arange(10)  # commands sent over the last 0.1 s, one per 10 ms
    cmds = [np.r_[VP0.hover_thrust + rng.normal(0, 1), rng.normal(0, 1, 3)] for _ in stamps]
    nmpc._sent.extend(zip(stamps, cmds))
    got = nmpc._predict_delay(x0.copy(), t, None)
    # reference: fine Euler steps, the command with the latest stamp <= tau - DELAY acting at tau
    x, h = x0.copy(), 1e-4
    for k in range(int(round(DELAY / h))):
        tau = t + (k + 0.5) * h
        j = np.searchsorted(stamps, tau - DELAY, side="right") - 1
        x = x + h * rate_lag_dynamics(x, cmds[j], np.zeros(3), vp)
    np.testing.assert_allclose(got, x, atol=2e-3)


@pytest.mark.slow
def test_compensating_the_dead_time_tracks_better_on_a_delayed_plant():
    """100 ms of dead time: without compensation the NMPC lags the circle by ~0.5 m (it diverges at 4 m/s);
    with it, a few mm as without dead time."""
    cfg, d = load_nmpc_config(), 0.1
    comp = fly(Nmpc(cfg, dataclasses.replace(VP0, rate_delay=d)), d)
    plain = fly(Nmpc(cfg, VP0), d)
    assert comp < 0.02, comp
    assert comp < 0.2 * plain, (comp, plain)
    # no dead time in the plant: nothing lost by the model without one
    assert fly(Nmpc(cfg, VP0), 0.0) < 0.05
