"""Closed-loop validation of the GPIO on seal_sim's plant (not the nominal model).

The vehicle holds a position (or flies a straight line) with a simple PD + attitude
controller written here; the observer gets what the node gets: the measured odometry and
the *commanded* thrust of the previous tick (the plant lags it by 20 ms, so that is model
error the observer sees). The truth is the simulator's ``disturbance_force``
(``aero_force + R D R^T v``: the force the nominal model does not explain).

Tolerances follow from lambda (default 6 rad/s) through ``seal_observer.core.theory``:
settling time t_s = 7.89/lambda = 1.31 s to 2 % of a force step, overshoot 24.9 %,
error transfer ``1 - H(s)`` for turbulence, noise gain from the discrete Lyapunov equation.
Run with ``-s`` to see the per-axis error table.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from seal_msgs_py.frames import euler_rates_to_body_rates
from seal_msgs_py.types import Command, State
from seal_msgs_py.vehicle import load_vehicle
from seal_observer.core.config import load_observer_config
from seal_observer.core.gpio import Gpio
from seal_observer.core.theory import STEP_OVERSHOOT, equivalent_force, force_transfer, noise_gains, settling_time

sim_plant = pytest.importorskip("seal_sim.core.plant")
sim_scenario = pytest.importorskip("seal_sim.core.scenario")
sim_simulator = pytest.importorskip("seal_sim.core.simulator")

VP = load_vehicle()
LAM = load_observer_config().bandwidth
TS = settling_time(LAM, 0.02)


def control(s: State, p_ref, v_ref=(0.0, 0.0, 0.0), kp=4.0, kd=3.2, katt=8.0) -> Command:
    """PD on position -> thrust vector (the flatness map of seal_msgs_py.vehicle without F_hat) -> roll/pitch
    (yaw 0) -> Euler-rate P loop -> body rates."""
    R = s.R
    acc = kp * (np.asarray(p_ref) - s.p) + kd * (np.asarray(v_ref) - s.v)
    tvec = VP.mass * (acc + np.array([0.0, 0.0, VP.gravity])) + R @ (np.asarray(VP.drag) * (R.T @ s.v))
    zb = tvec / np.linalg.norm(tvec)
    e = s.euler
    err = np.array([np.arctan2(-zb[1], np.hypot(zb[0], zb[2])) - e[0], np.arctan2(zb[0], zb[2]) - e[1],
                    (-e[2] + np.pi) % (2 * np.pi) - np.pi])
    w = np.clip(euler_rates_to_body_rates(e, katt * err), -np.asarray(VP.body_rate_max), VP.body_rate_max)
    return Command(thrust=float(np.clip(tvec @ R[:, 2], VP.thrust_min, VP.thrust_max)), rates=w, t=s.t)


def fly_plant(wind_fn, duration, observer_vehicle=VP, v_ref=(0.0, 0.0, 0.0), dt=0.01):
    """Plant + controller + observer; returns dict of arrays t, F_hat, F_true, bound, v, acc (true)."""
    plant = sim_plant.Plant(sim_plant.load_plant_params())
    plant.reset(State(p=[0.0, 0.0, 2.0]))
    obs = Gpio(load_observer_config(), observer_vehicle)
    s, cmd = plant.state, Command(thrust=VP.hover_thrust)
    D = np.diag(VP.drag)
    out = {k: [] for k in ("t", "F_hat", "F_true", "bound", "v", "R")}
    for _ in range(int(round(duration / dt))):
        assert obs.update_state(s, cmd.thrust) >= 0
        R = s.R
        for k, val in (("t", s.t), ("F_hat", obs.force), ("F_true", plant.aero_force + R @ D @ R.T @ s.v),
                       ("bound", obs.bound), ("v", s.v), ("R", R)):
            out[k].append(val)
        cmd = control(s, np.array([0.0, 0.0, 2.0]) + np.asarray(v_ref) * s.t, v_ref)
        plant.step(cmd, wind_fn(s.t), dt)
        s = plant.state
    res = {k: np.array(v) for k, v in out.items()}
    res["acc"] = np.gradient(res["v"], res["t"], axis=0)
    return res


def fly_sim(overrides, duration, seed=0):
    """Simulator (scenario figure8: open space, Gauss-Markov turbulence) + controller + observer."""
    sc = sim_scenario.load_scenario("figure8", overrides=overrides)
    sim = sim_simulator.Simulator(sc, seed=seed)
    s = sim.reset()
    obs = Gpio(load_observer_config(), VP)
    cmd = Command(thrust=VP.hover_thrust)
    p_ref = np.asarray(sc.start.position, float)
    t, Fh, Ft, B = [], [], [], []
    while sim.t < duration - 1e-9:
        assert obs.update_state(s, cmd.thrust) >= 0
        t.append(s.t)
        Fh.append(obs.force)
        Ft.append(sim.disturbance_force)
        B.append(obs.bound)
        cmd = control(s, p_ref)
        s = sim.step(cmd, sc.dt)
    return np.array(t), np.array(Fh), np.array(Ft), np.array(B)


def report(name, err, extra=""):
    rms = np.sqrt((err ** 2).mean(0))
    print(f"\n{name}: error per axis x y z  rms {np.round(rms, 4)} N  max {np.round(np.abs(err).max(0), 4)} N {extra}")


# --------------------------------------------------------------------------- constant wind and a step
def test_constant_wind_converges_within_the_settling_time():
    wind = np.array([3.0, -2.0, 0.0])
    r = fly_plant(lambda t: wind, 8.0)
    t, err = r["t"], r["F_hat"] - r["F_true"]
    f0 = np.abs(r["F_true"][1])  # the wind acts from t = 0: a force step the observer starts from zero
    assert np.all(f0[:2] > 0.8)
    after = t >= TS + 0.5
    report("constant wind [3, -2, 0] m/s, t >= t_s + 0.5 s", err[after])
    # step-error envelope after t_s: 2 % of the initial force step, plus 0.02 N for the slowly varying force
    assert np.all(np.abs(err[after]) <= 0.02 * f0 + 0.02)
    late = t >= 5.0
    assert np.abs(err[late]).max() < 1e-3


def test_wind_step_settles_as_theory_says():
    t_step = 3.0
    r = fly_plant(lambda t: np.array([4.0, 0.0, 0.0]) * (t >= t_step), 8.0)
    t, err = r["t"], r["F_hat"] - r["F_true"]
    i0 = np.searchsorted(t, t_step)
    jump = r["F_true"][i0 + 1, 0] - r["F_true"][i0 - 1, 0]
    assert jump > 1.5
    settled = t >= t_step + TS + 0.1  # + one tick of command hold and the 20 ms thrust lag
    report(f"wind step 0 -> 4 m/s (dF = {jump:.2f} N), t >= t_step + t_s", err[settled])
    assert np.all(np.abs(err[settled]) <= 0.02 * jump + 0.02)
    overshoot = err[t > t_step + 0.1, 0].max() / jump
    assert overshoot == pytest.approx(STEP_OVERSHOOT, abs=0.06)
    before = (t > 2.0) & (t < t_step)
    assert np.abs(err[before]).max() < 1e-6


@pytest.mark.parametrize("ratio", [0.1, 5.0], ids=["below_bandwidth", "above_bandwidth"])
def test_sinusoidal_gust_frequency_response_on_the_plant(ratio):
    w = ratio * LAM
    periods = 2 if ratio < 1 else 30
    t_fit0 = 3.0
    duration = t_fit0 + periods * 2 * np.pi / w
    r = fly_plant(lambda t: np.array([2.0 + 1.0 * np.sin(w * t), 0.0, 0.0]), duration)
    keep = r["t"] >= t_fit0
    basis = np.column_stack([np.sin(w * r["t"][keep]), np.cos(w * r["t"][keep]), np.ones(keep.sum())])
    ch, *_ = np.linalg.lstsq(basis, r["F_hat"][keep, 0], rcond=None)
    ct, *_ = np.linalg.lstsq(basis, r["F_true"][keep, 0], rcond=None)
    gain = complex(ch[0], ch[1]) / complex(ct[0], ct[1])  # fundamental of F_hat over that of the true force
    H = force_transfer(w, LAM)
    print(f"\ngust at {ratio} lambda = {w:.2f} rad/s: |F_hat|/|F| = {abs(gain):.3f} (theory {abs(H):.3f}), "
          f"phase {np.angle(gain):.3f} rad (theory {np.angle(H):.3f})")
    assert np.hypot(ct[0], ct[1]) > 0.2  # the gust is a real force oscillation
    assert abs(gain) == pytest.approx(abs(H), rel=0.05)
    # the simulator holds the wind over each 10 ms tick: the force the observer integrates lags the
    # end-of-tick truth by half a tick, a phase of w dt / 2 (0.15 rad at 30 rad/s)
    assert np.angle(gain) == pytest.approx(np.angle(H), abs=0.05 + w * 0.01 / 2)
    if ratio < 1:
        assert 0.97 < abs(gain) < 1.08
    else:
        assert abs(gain) < 0.15


# --------------------------------------------------------------------------- turbulence
@pytest.mark.slow
def test_gauss_markov_turbulence_error_matches_the_error_transfer_and_bound_covers():
    tau = 1.0
    t, Fh, Ft, B = fly_sim({"wind.mean": [0.0, 3.0, 0.0], "wind.sigma2": 1.0, "wind.tau": tau}, 40.0)
    keep = t > 3.0
    err = Fh[keep] - Ft[keep]
    ratio = np.sqrt((err ** 2).mean(0)) / Ft[keep].std(0)
    # a first-order Gauss-Markov force (PSD ~ 1/(1 + w^2 tau^2)) through 1 - H(jw)
    w = np.linspace(0.0, 3000.0, 3_000_001)
    S = 1.0 / (1.0 + (w * tau) ** 2)
    theory = np.sqrt(np.trapezoid(np.abs(1 - force_transfer(w, LAM)) ** 2 * S, w) / np.trapezoid(S, w))
    coverage = (np.abs(err) <= B[keep]).mean(0)
    report("Gauss-Markov turbulence sigma^2 = 1, tau = 1 s, mean [0, 3, 0] m/s", err,
           f"\n  rms error / std(F) {np.round(ratio, 3)} (theory {theory:.3f}); "
           f"|F - F_hat| <= b_bar for {np.round(coverage, 3)} of samples, mean b_bar {np.round(B[keep].mean(0), 3)} N")
    assert np.all(Ft[keep].std(0) > 0.1)
    # x, y follow the theory closely; z adds the thrust-lag model error (commanded vs actual thrust)
    assert np.all(ratio <= 1.3 * theory) and np.all(ratio >= 0.8 * theory)
    assert np.all(coverage >= 0.95)


# --------------------------------------------------------------------------- model error
@pytest.mark.parametrize("mass_factor,drag_factor", [(1.2, 0.7), (0.8, 1.3)])
def test_mass_and_drag_error_converge_to_the_equivalent_force(mass_factor, drag_factor):
    wrong = dataclasses.replace(VP, mass=VP.mass * mass_factor, drag=[d * drag_factor for d in VP.drag])
    wind = np.array([0.0, 3.0, 0.0])
    r = fly_plant(lambda t: wind, 10.0, observer_vehicle=wrong, v_ref=np.array([1.5, 0.0, 0.0]))
    t = r["t"]
    F_eq = equivalent_force(r["F_true"], r["acc"], r["v"], r["R"], wrong.mass, VP.mass, wrong.drag, VP.drag)
    late = t >= 5.0
    bias = (r["F_hat"] - r["F_true"])[late]
    predicted = (F_eq - r["F_true"])[late]
    report(f"mass x{mass_factor}, drag x{drag_factor}: F_hat - F_eq", 1e3 * (r["F_hat"] - F_eq)[late],
           f"(x 1e-3)\n  bias F_hat - F_true mean {np.round(bias.mean(0), 4)} N, theory {np.round(predicted.mean(0), 4)} N")
    assert abs(predicted[:, 2].mean()) > 2.0  # the mass error is a large z bias (m_n - m_t) g ...
    assert abs(predicted[:, 0].mean()) > 0.1  # ... and the drag error one along the flight direction
    assert np.abs(r["F_hat"] - F_eq)[late].max() < 0.03  # converges to the equivalent force
    assert np.all(np.abs(bias.mean(0) - predicted.mean(0)) < 0.01)


# --------------------------------------------------------------------------- odometry noise
def test_odometry_noise_gives_bounded_estimate_variance():
    sig_v = 0.02
    noise = {"velocity": sig_v, "attitude": 0.005, "position": 0.01}
    t, Fh, Ft, B = fly_sim({"wind.mean": [0.0, 0.0, 0.0], "wind.sigma2": 0.0, "plant_overrides": {"noise": noise}}, 30.0)
    keep = t > 3.0
    err = Fh[keep] - Ft[keep]
    predicted = noise_gains(LAM, VP.mass, 0.01)["force"] * sig_v  # velocity noise alone
    std = Fh[keep].std(0)
    report(f"odometry noise (v {sig_v} m/s, attitude 0.005 rad), calm air", err,
           f"\n  std F_hat {np.round(std, 4)} N, predicted from velocity noise {predicted:.4f} N")
    assert np.all(std >= 0.85 * predicted) and np.all(std <= 1.3 * predicted)
    assert np.all(np.abs(err.mean(0)) < 0.02)
    assert np.abs(err).max() < 6 * 1.3 * predicted
    assert np.all(np.abs(err) <= B[keep])
