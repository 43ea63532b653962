"""seal_sim px4_pid rate loop: step response vs its design, mixer priority, per-seed plant randomisation."""
from __future__ import annotations

import math

import numpy as np
import pytest
from seal_msgs_py.types import Command, State
from seal_sim.core import plant as P
from seal_sim.core import rate_loop as rl
from seal_sim.core.scenario import load_scenario
from seal_sim.core.simulator import Simulator


def _roll_step(params, amp=1.0, dt=0.002, n=300):
    pl = P.Plant(params)
    pl.reset(State(p=[0.0, 0.0, 5.0]))
    cmd = Command(thrust=params.hover_thrust, rates=[amp, 0.0, 0.0])
    w = np.empty(n)
    for k in range(n):
        pl.step(cmd, np.zeros(3), dt)
        w[k] = pl.state.w[0]
    return w / amp, dt


# (rate_response s, motor_tau s, overshoot band): the README table
@pytest.mark.parametrize("t_r, motor_tau, os_band", [(0.04, 0.02, (0.15, 0.35)), (0.1, 0.03, (0.08, 0.25)),
                                                      (0.1, 0.05, (0.2, 0.38)), (0.15, 0.05, (0.12, 0.3))])
def test_rate_step_first_crossing_and_overshoot(t_r, motor_tau, os_band):
    params = P.load_plant_params(overrides={"rate_loop": "px4_pid", "rate_response": t_r, "motor_tau": motor_tau})
    w, dt = _roll_step(params, amp=0.5)
    k = int(np.argmax(w >= 1.0))
    assert w[k] >= 1.0
    t_cross = (k + 1) * dt
    assert t_cross == pytest.approx(t_r, rel=0.06, abs=0.004)
    os = float(w.max() - 1.0)
    assert os_band[0] <= os <= os_band[1]
    # the full plant (rigid body, mixer, rotors) behaves as the linear loop the gains were designed on
    Pk, Ik, Dk, _, _ = params.rate_gains()
    tc_lin, os_lin = rl.first_crossing(Pk[0], Ik[0], Dk[0], motor_tau, params.dgyro_cutoff, 1.0 / params.rate_hz)
    assert abs(os - os_lin) < 0.03 and abs(t_cross - tc_lin) <= 0.004
    assert abs(w[-1] - 1.0) < 0.05  # settles on the command (integrator)


def test_slower_response_and_slower_motors_are_slower():
    base = {"rate_loop": "px4_pid"}
    t = {}
    for key, ov in {"fast": {"rate_response": 0.04}, "slow": {"rate_response": 0.15}}.items():
        w, dt = _roll_step(P.load_plant_params(overrides={**base, **ov}))
        t[key] = (int(np.argmax(w >= 0.5)) + 1) * dt
    assert t["fast"] < 0.6 * t["slow"]


def test_px4_hover_and_motor_lag():
    params = P.load_plant_params(overrides={"rate_loop": "px4_pid", "motor_tau": 0.05})
    pl = P.Plant(params)
    pl.reset(State(p=[0.0, 0.0, 3.0]))
    for _ in range(200):
        pl.step(Command(thrust=params.hover_thrust), np.zeros(3), 0.01)
    np.testing.assert_allclose(pl.state.p, [0.0, 0.0, 3.0], atol=1e-9)
    np.testing.assert_allclose(pl.rotor_thrusts, params.hover_thrust / 4, rtol=1e-9)
    # a collective step: the thrust follows with the rotor lag
    T1 = params.hover_thrust + 4.0
    pl.step(Command(thrust=T1), np.zeros(3), 0.05)
    expect = T1 + (params.hover_thrust - T1) * math.exp(-1.0)
    assert pl.thrust == pytest.approx(expect, rel=2e-3)
    assert pl.thrust == pytest.approx(float(np.sum(pl.rotor_thrusts)), rel=1e-9)


def test_mixer_keeps_roll_pitch_before_yaw():
    vp = P.load_plant_params().vehicle
    d, c = vp.arm_length / math.sqrt(2.0), 0.016
    fmin, fmax = vp.thrust_min / 4, vp.thrust_max / 4
    out = np.zeros(4)
    T = vp.mass * vp.gravity
    # feasible demand: reproduced exactly
    rl.mix(T, 0.3, -0.2, 0.02, d, c, fmin, fmax, out)
    assert np.allclose(rl.body_torques(out, d, c), (0.3, -0.2, 0.02)) and sum(out) == pytest.approx(T)
    # roll near its limit plus a large yaw demand: roll kept, yaw cut, rotors in range
    rl.mix(T, 1.5, 0.0, 0.5, d, c, fmin, fmax, out)
    tx, ty, tz = rl.body_torques(out, d, c)
    assert tx == pytest.approx(1.5, rel=1e-9) and abs(ty) < 1e-9 and 0.0 <= tz < 0.5 * 0.5
    assert np.all(out >= fmin - 1e-12) and np.all(out <= fmax + 1e-12)
    # roll and pitch beyond the rotor range: scaled together (ratio kept), yaw dropped
    rl.mix(T, 4.0, 2.0, 0.3, d, c, fmin, fmax, out)
    tx, ty, tz = rl.body_torques(out, d, c)
    assert tx / ty == pytest.approx(2.0, rel=1e-9) and abs(tz) < 1e-9
    assert tx == pytest.approx(2 * d * (fmax - fmin) * 2.0 / 3.0, rel=1e-9)  # spread = the rotor range
    assert np.all(out >= fmin - 1e-12) and np.all(out <= fmax + 1e-12)


def test_plant_randomise_reproducible_per_seed_and_within_ranges():
    ranges = {"rate_response": [0.04, 0.15], "motor_tau": [0.02, 0.05], "mass_scale": [0.8, 1.2],
              "drag_scale": [0.5, 2.0], "hover_thrust_error": [-0.1, 0.1]}
    sc = load_scenario("figure8", {"plant_overrides": {"rate_loop": "px4_pid"}, "plant_randomise": ranges, "wind.sigma2": 0.0})
    a, b, c = Simulator(sc, seed=3), Simulator(sc, seed=3), Simulator(sc, seed=4)
    for k, (lo, hi) in ranges.items():
        assert getattr(a.params, k) == getattr(b.params, k)
        assert lo <= getattr(a.params, k) <= hi and lo <= getattr(c.params, k) <= hi
    assert any(getattr(a.params, k) != getattr(c.params, k) for k in ranges)
    assert sc.plant_params.mass_scale == 1.0  # the scenario's own plant stays nominal
    cmd = Command(thrust=sc.plant_params.vehicle.hover_thrust, rates=[0.2, -0.1, 0.05])
    for _ in range(50):
        a.step(cmd)
        b.step(cmd)
    np.testing.assert_array_equal(a.plant.x, b.plant.x)
    with pytest.raises(ValueError, match="plant_randomise.mass_scale"):
        load_scenario("figure8", {"plant_randomise": {"mass_scale": [1.2, 0.8]}})


def test_hover_thrust_error_and_mass_scale_change_the_plant_only():
    for ov, sign in (({"hover_thrust_error": 0.1}, -1.0), ({"mass_scale": 0.8}, 1.0)):
        params = P.load_plant_params(overrides=ov)
        pl = P.Plant(params)
        pl.reset(State(p=[0.0, 0.0, 3.0]), thrust=params.vehicle.hover_thrust)
        for _ in range(50):  # the nominal hover command
            pl.step(Command(thrust=params.vehicle.hover_thrust), np.zeros(3), 0.01)
        assert sign * pl.state.v[2] > 0.05
