"""seal_observer core without a plant: discretisation, model, sample handling, statistics, bound, theory.

Signals with a known force come from the nominal model integrated finely (RK4 at 0.5 ms)
and sampled at the observer's (irregular) rate.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from reference.observer import discretize_expm, disturbance_bound, step_reference, window_stats_reference
from seal_msgs_py.frames import euler_to_rot
from seal_msgs_py.types import Disturbance
from seal_msgs_py.vehicle import load_vehicle, nominal_dynamics
from seal_observer.core.config import ObserverConfig, load_observer_config
from seal_observer.core.discretization import continuous_matrices, discretize
from seal_observer.core.gpio import Gpio, Update, model_input_into
from seal_observer.core.residuals import ResidualStats
from seal_observer.core.theory import (
    LAG_L1,
    STEP_OVERSHOOT,
    force_transfer,
    noise_gains,
    settling_time,
    step_error,
)

VP = load_vehicle()
G = np.array([0.0, 0.0, VP.gravity])


def cfg(**over) -> ObserverConfig:
    return load_observer_config(overrides=over or None)


# --------------------------------------------------------------------------- helpers
def simulate_nominal(force_fn, t_samples, vp=VP, v0=(0.0, 0.0, 0.0), thrust=None, h=2e-3, noise=0.0, seed=0):
    """Integrate the nominal model, level attitude (R = I), constant thrust, force F(t) [N], with RK4.

    Level attitude makes ``v_dot = (T e3 - D v + F(t)) / m - g e3`` (the nominal model; the
    general attitude case is tied to ``nominal_dynamics`` by test_model_acceleration...).
    Returns (v (n, 3) sampled at t_samples [+ white noise], R (n, 3, 3), thrust (n,), F (n, 3)).
    """
    T = vp.hover_thrust if thrust is None else thrust
    d = np.asarray(vp.drag, float)
    c = np.array([0.0, 0.0, T]) / vp.mass - G

    def f(t, v):
        return c + (force_fn(t) - d * v) / vp.mass

    rng = np.random.default_rng(seed)
    v = np.array(v0, float)
    t = float(t_samples[0])
    out_v, out_F = [], []
    for ts in t_samples:
        while t < ts - 1e-12:
            hh = min(h, ts - t)
            k1 = f(t, v)
            k2 = f(t + hh / 2, v + hh / 2 * k1)
            k3 = f(t + hh / 2, v + hh / 2 * k2)
            k4 = f(t + hh, v + hh * k3)
            v = v + hh / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            t += hh
        out_v.append(v + noise * rng.standard_normal(3))
        out_F.append(force_fn(ts))
    n = len(t_samples)
    return np.array(out_v), np.broadcast_to(np.eye(3), (n, 3, 3)), np.full(n, T), np.array(out_F)


def run_observer(obs, t, v, R, T):
    F, Fd, B, codes = [], [], [], []
    for k in range(len(t)):
        codes.append(obs.update(t[k], v[k], R[k], T[k]))
        F.append(obs.force)
        Fd.append(obs.force_rate)
        B.append(obs.bound)
    return np.array(F), np.array(Fd), np.array(B), codes


# --------------------------------------------------------------------------- config
def test_config_loads_and_validates():
    c = load_observer_config()
    assert c.bandwidth == 6.0 and c.input_hold == "foh"
    for bad, field in [({"bandwidth": -1.0}, "bandwidth"), ({"input_hold": "euler"}, "input_hold"),
                       ({"timeout": 0.0}, "timeout"), ({"initial_force": [1.0, 2.0]}, "initial_force"),
                       ({"bogus": 1}, "bogus")]:
        with pytest.raises(ValueError, match=field):
            load_observer_config(overrides=bad)
    with pytest.raises(ValueError, match="bound_cap"):
        load_observer_config(overrides={"bound_cap": 0.01, "bound_floor": 0.1})


# --------------------------------------------------------------------------- discretisation
@pytest.mark.parametrize("lam", [0.3, 6.0, 60.0])
@pytest.mark.parametrize("h", [1e-7, 1e-4, 0.01, 0.1, 0.5, 2.0])
def test_closed_form_matches_matrix_exponential(lam, h):
    A, B = continuous_matrices(lam, VP.mass)
    ref = discretize_expm(A, B, h)
    got = discretize(lam, VP.mass, h)
    for r, g in zip(ref, got):
        scale = max(1.0, np.abs(r).max())
        assert np.abs(r - g).max() <= 1e-10 * scale


def test_error_dynamics_are_a_triple_pole_and_discrete_stable():
    for lam in (1.0, 6.0, 40.0):
        A, _ = continuous_matrices(lam, VP.mass)
        assert np.allclose(np.poly(A), [1.0, 3 * lam, 3 * lam ** 2, lam ** 3], rtol=1e-9)
        for h in (1e-3, 0.01, 0.1, 1.0, 10.0):
            Phi, _, _ = discretize(lam, VP.mass, h)
            # Phi - e^{-lam h} I is nilpotent: all eigenvalues are e^{-lam h} < 1
            N = Phi - math.exp(-lam * h) * np.eye(3)
            assert np.abs(np.linalg.matrix_power(N, 3)).max() <= 1e-9 * max(1.0, np.abs(Phi).max()) ** 3
    with pytest.raises(ValueError):
        discretize(6.0, 1.5, 0.0)


def test_model_acceleration_is_the_nominal_model():
    rng = np.random.default_rng(1)
    u = np.zeros((2, 3))
    for _ in range(50):
        e = rng.uniform([-0.8, -0.8, -np.pi], [0.8, 0.8, np.pi])
        v = rng.normal(0, 3, 3)
        T = rng.uniform(1, 30)
        model_input_into(v, euler_to_rot(e), T, np.asarray(VP.drag), VP.mass, VP.gravity, u)
        ref = nominal_dynamics(np.r_[np.zeros(3), v, e], np.array([T, 0, 0, 0]), np.zeros(3), VP)[3:6]
        assert np.allclose(u[0], ref, atol=1e-12)
        assert np.array_equal(u[1], v)


@pytest.mark.parametrize("hold", ["foh", "zoh"])
def test_kernel_matches_numpy_reference_on_irregular_samples(hold):
    c = cfg(input_hold=hold, innovation_limit=1e6)
    obs = Gpio(c, VP)
    rng = np.random.default_rng(2)
    t = 10.0
    v = rng.normal(0, 1, 3)
    R = euler_to_rot(rng.uniform(-0.5, 0.5, 3))
    obs.update(t, v, R, 14.0)
    X = np.stack([obs.velocity, obs.force, obs.force_rate])
    u_prev = np.stack([nominal_dynamics(np.r_[np.zeros(3), v, rng.uniform(0, 0, 3) + 0], [0, 0, 0, 0], np.zeros(3), VP)[3:6], v])
    u_prev = np.zeros((2, 3))
    model_input_into(v, R, 14.0, np.asarray(VP.drag), VP.mass, VP.gravity, u_prev)
    for _ in range(200):
        t_new = t + rng.uniform(0.002, 0.05)
        v = v + rng.normal(0, 0.05, 3)
        R = euler_to_rot(rng.uniform(-0.5, 0.5, 3))
        T = rng.uniform(5, 25)
        X, u_prev = step_reference(X, u_prev, t, t_new, v, R, T, VP, c)
        assert obs.update(t_new, v, R, T) == Update.OK
        t = t_new
        assert np.allclose(np.stack([obs.velocity, obs.force, obs.force_rate]), X, rtol=1e-9, atol=1e-9)


# --------------------------------------------------------------------------- accuracy against the nominal model
def test_constant_and_ramp_forces_have_zero_steady_error_at_irregular_dt():
    rng = np.random.default_rng(3)
    t = np.cumsum(rng.uniform(0.005, 0.02, 600))
    for force_fn, name in [(lambda s: np.array([1.0, -0.7, 0.4]), "constant"),
                           (lambda s: np.array([0.3 * s, -0.2 * s, 0.1]), "ramp")]:
        v, R, T, F = simulate_nominal(force_fn, t)
        obs = Gpio(cfg(), VP)
        Fh, Fd, _, codes = run_observer(obs, t, v, R, T)
        assert all(c >= 0 for c in codes)
        late = t > t[0] + 3 * obs.settle_time
        assert np.abs(Fh[late] - F[late]).max() < 2e-3, name
        if name == "ramp":
            assert np.allclose(Fd[late], [0.3, -0.2, 0.0], atol=5e-3)


def test_step_response_follows_theory_and_settles_in_the_stated_time():
    lam = 6.0
    t = np.arange(0.0, 3.0, 0.002)
    step = np.array([2.0, -1.0, 0.5])
    v, R, T, F = simulate_nominal(lambda s: step * (s >= 0.5), t)
    obs = Gpio(cfg(bandwidth=lam), VP)
    Fh, _, _, _ = run_observer(obs, t, v, R, T)
    after = t >= 0.5
    e_meas = (F[after] - Fh[after]) / step
    e_theory = step_error(t[after] - 0.5, lam)
    assert np.abs(e_meas - e_theory[:, None]).max() < 0.02  # sampling at 500 Hz vs continuous theory
    ts = settling_time(lam, 0.02)
    assert ts == pytest.approx(7.89 / lam, rel=0.01)
    late = t >= 0.5 + ts + 0.01
    assert np.abs((F[late] - Fh[late]) / step).max() < 0.02
    assert (-(F[after] - Fh[after]) / step).max() == pytest.approx(STEP_OVERSHOOT, abs=0.01)


@pytest.mark.parametrize("ratio,band", [(0.1, "below"), (5.0, "above")])
def test_frequency_response_tracks_below_and_attenuates_above_the_bandwidth(ratio, band):
    lam = 6.0
    w = ratio * lam
    dt = 0.005
    periods = 6 if band == "below" else 40
    t = np.arange(0.0, 3.0 + periods * 2 * np.pi / w, dt)
    amp = np.array([1.0, 0.5, 0.8])
    v, R, T, F = simulate_nominal(lambda s: amp * np.sin(w * s), t)
    obs = Gpio(cfg(bandwidth=lam), VP)
    Fh, _, _, _ = run_observer(obs, t, v, R, T)
    keep = t >= 3.0
    basis = np.stack([np.sin(w * t[keep]), np.cos(w * t[keep])], 1)
    coef, *_ = np.linalg.lstsq(basis, Fh[keep], rcond=None)
    gain = np.hypot(coef[0], coef[1]) / amp
    phase = np.arctan2(coef[1], coef[0])
    H = force_transfer(w, lam)
    assert np.allclose(gain, abs(H), rtol=0.03)
    assert np.allclose(phase, np.angle(H), atol=0.03)
    if band == "below":
        assert np.all((gain > 0.97) & (gain < 1.08))
    else:
        assert np.all(gain < 0.15)


def test_stable_at_large_lambda_dt_where_forward_euler_diverges():
    lam, dt = 100.0, 0.05  # lam dt = 5
    t = np.arange(0.0, 3.0, dt)
    v, R, T, F = simulate_nominal(lambda s: np.array([1.0, 0.0, -0.5]), t)
    obs = Gpio(cfg(bandwidth=lam, force_limit=1e9, force_rate_limit=1e12, innovation_limit=1e9), VP)
    Fh, _, _, _ = run_observer(obs, t, v, R, T)
    # the residue is the FOH interpolation of the drag term over 50 ms while the vehicle accelerates
    assert np.abs(Fh[-10:] - F[-10:]).max() < 5e-3
    # forward Euler of the same error dynamics: spectral radius of I + A dt is far above 1
    A, _ = continuous_matrices(lam, VP.mass)
    assert np.abs(np.linalg.eigvals(np.eye(3) + A * dt)).max() > 3.0  # = |1 - lam dt| = 4


def test_bounded_rate_force_error_stays_within_the_lag_bound():
    lam = 6.0
    t = np.arange(0.0, 12.0, 0.005)
    # smooth random force: sum of sinusoids, rate bounded analytically
    rng = np.random.default_rng(4)
    freqs, amps, ph = rng.uniform(0.5, 15.0, (3, 8)), rng.uniform(0.0, 0.3, (3, 8)), rng.uniform(0, 6.3, (3, 8))

    def force(s):
        return np.sum(amps * np.sin(freqs * s + ph), axis=1)

    rate_bound = np.sum(amps * freqs, axis=1)
    v, R, T, F = simulate_nominal(force, t)
    obs = Gpio(cfg(bandwidth=lam), VP)
    Fh, Fd, _, _ = run_observer(obs, t, v, R, T)
    late = t > 3.0
    err = np.abs(F[late] - Fh[late]).max(0)
    assert np.all(err <= LAG_L1 / lam * rate_bound)
    assert np.all(np.abs(Fd[late]).max(0) <= rate_bound * 1.01)  # F_hat_dot never exceeds sup|F_dot|


def test_white_velocity_noise_gives_the_predicted_estimate_variance():
    dt, sigma = 0.01, 0.05
    t = np.arange(0.0, 60.0, dt)
    v, R, T, F = simulate_nominal(lambda s: np.zeros(3), t, noise=sigma, seed=5)
    obs = Gpio(cfg(), VP)
    Fh, Fd, _, _ = run_observer(obs, t, v, R, T)
    g = noise_gains(6.0, VP.mass, dt)
    keep = t > 2.0
    std_f = Fh[keep].std(0)
    assert np.allclose(std_f, g["force"] * sigma, rtol=0.12)
    assert np.allclose(Fd[keep].std(0), g["rate"] * sigma, rtol=0.12)
    assert np.allclose(obs.noise_ratio, g["force"] / g["innovation"], rtol=0.05)


# --------------------------------------------------------------------------- sample handling
def _hover_obs(**over):
    obs = Gpio(cfg(**over), VP)
    R = np.eye(3)
    for k in range(300):
        assert obs.update(k * 0.01, np.zeros(3), R, VP.hover_thrust + 0.6) >= 0
    return obs, R


def test_bad_samples_are_rejected_without_changing_state():
    obs, R = _hover_obs()
    before = (obs.force, obs.force_rate, obs.velocity, obs.t_last)
    bad = [(3.0 + 0.01, [np.nan, 0, 0], R, 14.0), (3.01, [0, 0, 0], np.full((3, 3), np.inf), 14.0), (3.01, [0, 0, 0], R, np.nan),
           (np.inf, [0, 0, 0], R, 14.0), (3.01, [0, 0, 0], R, -1.0)]
    for args in bad:
        assert obs.update(*args) == Update.REJECTED_NONFINITE
    assert obs.update(2.99, np.zeros(3), R, 14.0) == Update.STALE  # equal / earlier stamp
    assert obs.update(2.95, np.zeros(3), R, 14.0) == Update.STALE
    after = (obs.force, obs.force_rate, obs.velocity, obs.t_last)
    for a, b in zip(before, after):
        assert np.array_equal(a, b)
    assert obs.n_rejected == len(bad) + 2
    with pytest.raises(ValueError):
        obs.update(3.02, np.zeros(2), R, 14.0)


def test_gap_resets_velocity_and_keeps_force():
    obs, R = _hover_obs()
    f = obs.force
    assert f[2] == pytest.approx(-0.6, abs=0.02)
    assert obs.update(2.99 + 0.5, np.array([1.0, 0, 0]), R, VP.hover_thrust) == Update.RESET_GAP
    assert np.array_equal(obs.force, f) and np.array_equal(obs.force_rate, np.zeros(3))
    assert np.array_equal(obs.velocity, [1.0, 0, 0])
    assert not obs.settled and np.all(obs.bound >= obs.cfg.bound_warmup)


def test_clock_jump_back_resets_fully():
    obs, R = _hover_obs()
    assert obs.update(0.2, np.zeros(3), R, VP.hover_thrust) == Update.RESET_CLOCK
    assert np.array_equal(obs.force, obs.cfg.initial_force) and obs.t_last == 0.2
    assert obs.update(0.21, np.zeros(3), R, VP.hover_thrust) == Update.OK


def test_divergence_resets_and_force_is_clamped():
    obs, R = _hover_obs(divergence_samples=3, force_limit=5.0)
    codes = [obs.update(3.0 + 0.01 * k, np.array([20.0, 0, 0]), R, VP.hover_thrust) for k in range(1, 4)]
    assert codes == [Update.OK, Update.OK, Update.RESET_DIVERGED]
    assert np.array_equal(obs.force, [0.0, 0.0, 0.0]) and obs.n_resets == 1
    # a force far beyond the physical bound: the estimate saturates at force_limit
    obs2, _ = _hover_obs(force_limit=5.0)
    for k in range(300):
        obs2.update(3.0 + 0.01 * k, np.zeros(3), R, VP.thrust_max)  # 17 N unexplained upward thrust
        assert np.all(np.abs(obs2.force) <= 5.0)
    assert obs2.force[2] == -5.0


def test_fuzzed_inputs_never_produce_nan():
    rng = np.random.default_rng(6)
    obs = Gpio(cfg(), VP)
    t = 0.0
    choices = [0.0, 1e300, -1e300, np.inf, np.nan, 1e-300]
    for _ in range(3000):
        t = t + rng.choice([0.01, 0.0, -0.05, 1.0, 1e-7, -10.0]) if rng.random() < 0.2 else t + 0.01
        v = rng.normal(0, 5, 3)
        R = euler_to_rot(rng.uniform(-3, 3, 3))
        T = rng.uniform(0, 40)
        if rng.random() < 0.1:
            v[rng.integers(3)] = rng.choice(choices)
        if rng.random() < 0.05:
            T = rng.choice(choices)
        obs.update(t, v, R, T)
        d = obs.disturbance() if obs.initialised else None
        assert np.all(np.isfinite(obs.force)) and np.all(np.isfinite(obs.force_rate)) and np.all(np.isfinite(obs.bound))
        assert np.all(obs.bound >= 0)
        if d is not None:
            assert isinstance(d, Disturbance) and d.is_finite()


# --------------------------------------------------------------------------- statistics and bound
def test_window_stats_match_numpy_reference():
    rng = np.random.default_rng(7)
    for cap in (16, 1024):
        st = ResidualStats(window=0.5, capacity=cap)
        t = np.cumsum(rng.uniform(0.001, 0.03, 400))
        e = rng.normal(0, 1, (400, 3))
        r = rng.normal(0, 3, (400, 3))
        for k in range(400):
            got = st.push(t[k], e[k], r[k]).copy()
            ref = window_stats_reference(t[:k + 1], e[:k + 1], r[:k + 1], 0.5, capacity=cap)
            assert np.allclose(got, ref, rtol=1e-12, atol=1e-12)


def test_bound_rule_kernel_matches_reference_and_is_sane():
    obs, R = _hover_obs(bound_fraction=0.2)
    assert obs.settled
    ref = disturbance_bound(obs.force, obs.stats.stats, lam=obs.lam, mass=obs.mass, noise_ratio=obs.noise_ratio,
                            floor=obs.cfg.bound_floor, fraction=0.2, sigma=obs.cfg.bound_sigma, cap=obs.cfg.bound_cap,
                            warmup=None)
    assert np.allclose(obs.bound, ref, rtol=1e-12)
    b = obs.bound
    assert np.all(b >= obs.cfg.bound_floor)
    assert b[2] >= 0.2 * 0.6  # grows with |F_hat|
    big = disturbance_bound([100.0, 0, 0], obs.stats.stats, lam=6, mass=1.5, noise_ratio=1.0, floor=0.05,
                            fraction=0.2, sigma=3.0, cap=10.0, warmup=2.0)
    assert big[0] == 10.0 and big[1] == pytest.approx(2.0)  # capped; warm-up floor
    fresh = Gpio(cfg(), VP)
    assert np.all(fresh.bound == fresh.cfg.bound_warmup)


def test_theory_constants():
    s = np.linspace(0, 60, 600001)
    g = np.exp(-s) * (1 + s - s * s)
    assert LAG_L1 == pytest.approx(np.trapezoid(np.abs(g), s), rel=1e-5)
    tau = s[np.nonzero(np.abs(g) > 0.02)[0][-1]]
    assert settling_time(1.0, 0.02) == pytest.approx(tau, abs=1e-3)
    w = np.linspace(0, 20, 200001)
    Hm = np.abs(force_transfer(w, 1.0))
    assert Hm.max() == pytest.approx(math.sqrt(27 / 16), rel=1e-6) and w[Hm.argmax()] == pytest.approx(1 / math.sqrt(3), abs=1e-3)
    assert np.abs(force_transfer(0.0, 6.0)) == pytest.approx(1.0)


def test_disturbance_output_is_the_shared_type():
    obs, _ = _hover_obs()
    d = obs.disturbance()
    assert isinstance(d, Disturbance) and d.t == pytest.approx(2.99)
    assert np.array_equal(d.force, obs.force) and np.array_equal(d.bound, obs.bound)
    assert dataclasses.is_dataclass(obs.cfg)
