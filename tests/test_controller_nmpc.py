"""Unit tests of the NMPC core (seal_controller.core): solver, reference, bounds, fallback."""
from __future__ import annotations

import numpy as np
import pytest
from seal_controller.core.config import load_controller_config, load_nmpc_config
from seal_controller.core.nmpc import Nmpc
from seal_controller.core.ocp import euler_rate_box
from seal_controller.core.reference import HorizonReference
from seal_msgs_py.frames import body_rates_to_euler_rates, euler_rates_matrix
from seal_msgs_py.types import Disturbance, State, Trajectory
from seal_msgs_py.vehicle import load_vehicle, nominal_dynamics, rate_lag_dynamics

VP = load_vehicle()


def line(t0=0.0, p0=(0.0, 0.0, 1.0), vel=(1.0, 0.5, 0.0), T=6.0):
    ts = t0 + np.linspace(0.0, T, 61)
    p = np.asarray(p0) + np.outer(ts - t0, vel)
    v = np.tile(vel, (61, 1))
    return Trajectory.from_hermite(ts, p, v, np.zeros((61, 3)))


@pytest.fixture(scope="module")
def rti():
    return Nmpc(load_nmpc_config(), VP)


def simulate_nominal(nmpc, traj, x0, T, force=(0.0, 0.0, 0.0), dist=None, dt=0.01):
    """Closed loop on the NMPC's own model: the rate-lag model (body rates lag the command, 12 states) or,
    for ``model: euler_rates``, the paper's model (Euler rates recovered from the body-rate command)."""
    lag = nmpc.ocp.rate_states
    x = np.zeros(12 if lag else 9)
    x[:len(x0)] = x0
    nmpc.reset()
    xs = []
    for k in range(int(round(T / dt))):
        t = k * dt
        s = State.from_euler(x[:3], x[3:6], x[6:9], w=x[9:12] if lag else (0.0, 0.0, 0.0), t=t)
        c = nmpc.solve(s, traj, t, dist)
        assert np.isfinite(c.thrust) and np.all(np.isfinite(c.rates))
        if lag:
            u = np.r_[c.thrust, c.rates]
            for _ in range(10):
                x = x + dt / 10 * rate_lag_dynamics(x, u, force, VP)
        else:
            u = np.r_[c.thrust, body_rates_to_euler_rates(x[6:9], c.rates)]
            for _ in range(5):
                x = x + dt / 5 * nominal_dynamics(x, u, force, VP)
        xs.append(x.copy())
    return np.array(xs)


EULER_MODEL = {"model": "euler_rates", "integrator": "euler"}


def test_config_loads_and_rejects_bad_values(tmp_path):
    cfg = load_nmpc_config()
    assert cfg.horizon_steps == 20 and cfg.dt == pytest.approx(0.05) and cfg.solver == "rti"
    assert load_controller_config().rate_hz == pytest.approx(100.0)
    with pytest.raises(ValueError, match="nmpc.dt"):
        load_nmpc_config(overrides={"dt": -0.1})
    with pytest.raises(ValueError, match="nmpc.solver"):
        load_nmpc_config(overrides={"solver": "acado"})
    with pytest.raises(ValueError, match="weights.position"):
        load_nmpc_config(overrides={"weights.position": [1.0, 2.0]})


def test_hover_with_zero_error_gives_hover_thrust(rti):
    traj = Trajectory.hold([1.0, -2.0, 3.0], 0.0, yaw=0.3)
    s = State.from_euler([1.0, -2.0, 3.0], [0, 0, 0], [0, 0, 0.3], t=0.0)
    rti.reset()
    for k in range(5):
        c = rti.solve(s, traj, 0.01 * k)
    assert rti.last_stats["status"] == "ok"
    assert c.thrust == pytest.approx(VP.mass * VP.gravity, rel=1e-6)
    assert np.max(np.abs(c.rates)) < 1e-6
    X, U = rti.last_prediction
    assert rti.ocp.nx == 12 and X.shape == (21, 12) and U.shape == (20, 4)
    assert np.max(np.abs(X[:, :3] - [1.0, -2.0, 3.0])) < 1e-6


def test_rti_converges_to_the_converged_solution():
    """Repeated RTI steps at a fixed time and state are Gauss-Newton SQP iterations on the lagged model:
    they reach the ipopt optimum (linear convergence: ~1e-7 after 15 steps from a cold start)."""
    traj = line()
    s = State.from_euler([0.3, -0.2, 1.2], [0.5, 0.2, -0.1], [0.05, -0.05, 0.1], w=[0.2, -0.1, 0.05], t=0.7)
    rti = Nmpc(load_nmpc_config(), VP)
    assert rti.ocp.rate_states
    for _ in range(15):
        c_rti = rti.solve(s, traj, 0.7)
    ref = Nmpc(load_nmpc_config(overrides={"solver": "ipopt"}), VP)
    c_ref = ref.solve(s, traj, 0.7)
    assert ref.last_stats["solver_status"] == "Solve_Succeeded"
    Xr, Ur = rti.last_prediction
    Xi, Ui = ref.last_prediction
    assert np.max(np.abs(Xr - Xi)) < 1e-5
    assert np.max(np.abs(Ur - Ui)) < 1e-3  # [N], [rad/s]: interior-point tolerances of hpipm/ipopt
    assert c_rti.thrust == pytest.approx(c_ref.thrust, abs=1e-4)
    np.testing.assert_allclose(c_rti.rates, c_ref.rates, atol=1e-4)
    # the converged sqpmethod+hpipm solver agrees too
    sqp = Nmpc(load_nmpc_config(overrides={"solver": "sqp"}), VP)
    sqp.solve(s, traj, 0.7)
    assert np.max(np.abs(sqp.last_prediction[1] - Ui)) < 1e-3


def test_first_rti_step_is_close_to_optimum_on_a_good_warm_start(rti):
    """On a feasible tracking situation a single RTI step from the shifted solution is near optimal."""
    traj = line()
    x = simulate_nominal(rti, traj, [0, 0, 1, 1.0, 0.5, 0, 0, 0, 0], 1.0)[-1]
    s = State.from_euler(x[:3], x[3:6], x[6:9], t=1.0)
    c1 = rti.solve(s, traj, 1.0)
    ref = Nmpc(load_nmpc_config(overrides={"solver": "ipopt"}), VP)
    c2 = ref.solve(s, traj, 1.0)
    assert abs(c1.thrust - c2.thrust) < 0.05
    assert np.max(np.abs(c1.rates - c2.rates)) < 0.02


def test_command_rates_are_W_times_euler_rates_in_the_euler_model():
    nmpc = Nmpc(load_nmpc_config(overrides=EULER_MODEL), VP)
    traj = line()
    e0 = np.array([0.2, -0.15, 0.4])
    s = State.from_euler([0, 0, 1], [1, 0.5, 0], e0, t=0.0)
    c = nmpc.solve(s, traj, 0.0)
    X, U = nmpc.last_prediction
    assert X.shape == (21, 9)
    np.testing.assert_allclose(c.rates, euler_rates_matrix(e0[0], e0[1]) @ U[0, 1:], atol=1e-9)


def test_rate_lag_model_starts_from_the_measured_rates_and_commands_rates(rti):
    traj = line()
    w0 = np.array([0.4, -0.3, 0.1])
    s = State.from_euler([0, 0, 1], [1, 0.5, 0], [0.05, 0.0, 0.0], w=w0, t=0.0)
    rti.reset()
    c = rti.solve(s, traj, 0.0)
    X, U = rti.last_prediction
    np.testing.assert_allclose(X[0, 9:12], w0, atol=1e-9)
    np.testing.assert_allclose(c.rates, U[0, 1:], atol=1e-9)
    # the prediction obeys the lag: w_1 is between w_0 and the command
    tau = VP.rate_time_constant
    ww = w0 + (U[0, 1:] - w0) * (1.0 - np.exp(-rti.dt / tau))
    np.testing.assert_allclose(X[1, 9:12], ww, atol=0.05 * np.max(np.abs(U[0, 1:] - w0)) + 1e-6)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_bounded_outputs_under_huge_errors(rti, seed):
    rng = np.random.default_rng(seed)
    traj = line()
    rmax = np.asarray(VP.body_rate_max)
    rti.reset()
    for k in range(30):
        p = rng.uniform(-50, 50, 3)
        v = rng.uniform(-20, 20, 3)
        e = np.r_[rng.uniform(-1.3, 1.3, 2), rng.uniform(-3, 3)]
        s = State.from_euler(p, v, e, t=0.01 * k)
        c = rti.solve(s, traj, 0.01 * k)
        assert np.isfinite(c.thrust) and np.all(np.isfinite(c.rates))
        assert VP.thrust_min - 1e-9 <= c.thrust <= VP.thrust_max + 1e-9
        assert np.all(np.abs(c.rates) <= rmax + 1e-9)
        assert rti.last_stats["status"] in ("ok", "fallback_shifted", "fallback_hover")


def test_huge_tilt_is_brought_back_feasibly(rti):
    """A measured tilt beyond tilt_max must not make the QP infeasible (bounds are relaxed)."""
    traj = Trajectory.hold([0, 0, 2], 0.0)
    x = simulate_nominal(rti, traj, [0, 0, 2, 0, 0, 0, 1.2, -1.0, 0], 4.0)
    assert np.all(np.isfinite(x))
    assert np.max(np.abs(x[-1, 6:8])) < 0.05
    assert np.linalg.norm(x[-1, :3] - [0, 0, 2]) < 0.3


def test_injected_solver_failure_uses_shifted_solution_then_hover(monkeypatch):
    nmpc = Nmpc(load_nmpc_config(overrides={"fallback_ticks": 3}), VP)
    traj = line()
    s = State.from_euler([0, 0, 1], [1, 0.5, 0], [0.1, 0, 0], t=0.0)
    nmpc.solve(s, traj, 0.0)
    assert nmpc.last_stats["status"] == "ok"
    U_prev = nmpc.last_prediction[1].copy()

    def boom():
        raise RuntimeError("injected failure")

    monkeypatch.setattr(nmpc.backend, "solve", boom)
    statuses = []
    for k in range(1, 7):
        c = nmpc.solve(s, traj, 0.01 * k)
        statuses.append(nmpc.last_stats["status"])
        assert np.isfinite(c.thrust) and np.all(np.isfinite(c.rates))
        if k == 1:  # shifted previous solution, 0.2 intervals in: between U[0] and U[1]
            u = 0.8 * U_prev[0] + 0.2 * U_prev[1]
            assert c.thrust == pytest.approx(u[0])
    assert statuses == ["fallback_shifted"] * 3 + ["fallback_hover"] * 3
    assert "injected failure" in nmpc.last_stats["solver_status"]
    assert c.thrust == pytest.approx(VP.hover_thrust)
    assert c.rates[0] == pytest.approx(-nmpc.cfg.level_gain * 0.1)  # levels the roll
    # NaN from the solver is a failure too; recovery after the fault clears
    monkeypatch.setattr(nmpc.backend, "solve", lambda: (nmpc.backend.res["x"].fill(np.nan), ("rti_step", 1))[1])
    c = nmpc.solve(s, traj, 0.1)
    assert nmpc.last_stats["status"] == "fallback_hover" and np.isfinite(c.thrust)
    monkeypatch.undo()
    nmpc.solve(s, traj, 0.11)
    assert nmpc.last_stats["status"] == "ok" and nmpc.last_stats["failures"] == 0


def test_non_finite_inputs_raise_and_change_nothing(rti):
    traj = line()
    s = State.from_euler([0, 0, 1], [1, 0.5, 0], [0, 0, 0], t=0.0)
    rti.reset()
    rti.solve(s, traj, 0.0)
    before = rti.last_prediction[1].copy()
    bad = State.from_euler([0, 0, 1], [1, 0.5, 0], [0, 0, 0], t=0.0)
    bad.p[0] = np.nan
    with pytest.raises(ValueError, match="State.p"):
        rti.solve(bad, traj, 0.01)
    with pytest.raises(ValueError, match="time"):
        rti.solve(s, traj, float("inf"))
    d = Disturbance(force=[1, 0, 0])
    d.force[1] = np.inf
    with pytest.raises(ValueError, match="Disturbance.force"):
        rti.solve(s, traj, 0.01, d)
    np.testing.assert_array_equal(rti.last_prediction[1], before)


def test_disturbance_compensation_removes_steady_offset():
    """Constant 3 N side force on the nominal model: with F_hat the hover point is held, without it is not."""
    nmpc = Nmpc(load_nmpc_config(), VP)
    traj = Trajectory.hold([0, 0, 2], 0.0)
    F = np.array([3.0, -1.5, 0.0])
    x_comp = simulate_nominal(nmpc, traj, [0, 0, 2, 0, 0, 0, 0, 0, 0], 5.0, force=F,
                              dist=Disturbance(force=F, t=0.0))[-1]
    x_base = simulate_nominal(nmpc, traj, [0, 0, 2, 0, 0, 0, 0, 0, 0], 5.0, force=F, dist=None)[-1]
    err_comp = np.linalg.norm(x_comp[:3] - [0, 0, 2])
    err_base = np.linalg.norm(x_base[:3] - [0, 0, 2])
    assert err_comp < 1e-3
    assert err_base > 0.02
    # the tilt of the compensated hover matches the flatness map: tan(theta) ~ F_x / (m g)
    assert x_comp[7] == pytest.approx(np.arctan2(-F[0], VP.hover_thrust), abs=0.02)


def test_disturbance_prediction_uses_rate_and_clip():
    ref = HorizonReference(20, 0.05, VP, [4.0, 4.0, 4.0], rate_horizon=0.5, refresh=0.0, force_tol=0.3, iterations=3)
    traj = Trajectory.hold([0, 0, 1], 0.0)
    d = Disturbance(force=[1.0, 3.5, 0.0], force_rate=[2.0, 2.0, 0.0], t=1.0)
    _, _, F = ref.compute(traj, 1.0, d)
    k = np.arange(20) * 0.05
    np.testing.assert_allclose(F[:, 0], 1.0 + 2.0 * np.minimum(k, 0.5))
    np.testing.assert_allclose(F[:, 1], np.minimum(3.5 + 2.0 * np.minimum(k, 0.5), 4.0))
    _, _, F0 = ref.compute(traj, 1.0, None)
    assert np.all(F0 == 0.0)


def test_cached_reference_matches_exact_reference():
    from experiment_ablation import figure_eight

    traj = figure_eight(laps=0.5)
    exact = HorizonReference(20, 0.05, VP, [15.0] * 3, 0.5, refresh=0.0, force_tol=0.3, iterations=3)
    cached = HorizonReference(20, 0.05, VP, [15.0] * 3, 0.5, refresh=0.05, force_tol=0.3, iterations=3)
    d = Disturbance(force=[0.5, 2.0, 0.1], force_rate=[0.0, 0.3, 0.0], t=4.0)
    worst = np.zeros(2)
    for k in range(60):
        t = 4.0 + 0.01 * k
        xe, ue, Fe = (a.copy() for a in exact.compute(traj, t, d))
        xc, uc, Fc = cached.compute(traj, t, d)
        np.testing.assert_allclose(Fc, Fe)
        worst = np.maximum(worst, [np.max(np.abs(xc - xe)), np.max(np.abs(uc - ue))])
    assert cached.recomputed <= 13
    assert worst[0] < 2e-3 and worst[1] < 2e-2, worst


def test_euler_rate_box_guarantees_body_rate_limits():
    b = euler_rate_box(VP)
    w = np.asarray(VP.body_rate_max)
    assert np.all(b >= w / 4 - 1e-9) and np.all(b <= w)
    rng = np.random.default_rng(0)
    ang = rng.uniform(-VP.tilt_max, VP.tilt_max, (5000, 2))
    ed = rng.choice([-1.0, 1.0], (5000, 3)) * b  # box corners are the worst case
    W = euler_rates_matrix(ang[:, 0], ang[:, 1])
    wb = np.einsum("kij,kj->ki", W, ed)
    assert np.all(np.abs(wb) <= w + 1e-9)


def test_yaw_wraps_the_short_way(rti):
    traj = Trajectory.hold([0, 0, 1], 0.0, yaw=-np.pi + 0.05)
    s = State.from_euler([0, 0, 1], [0, 0, 0], [0, 0, np.pi - 0.05], t=0.0)
    rti.reset()
    for k in range(3):
        c = rti.solve(s, traj, 0.01 * k)
    # the error is 0.1 rad through +pi: turn positive, gently
    assert 0.0 < c.rates[2] < 1.0


def test_exact_body_rate_constraints_variant():
    """rate_bounds = body_exact: the command respects the body-rate limits, the converged solution the whole horizon."""
    traj = line()
    rmax = np.asarray(VP.body_rate_max)
    s = State.from_euler([5, -5, 3], [-3, 3, 1], [0.5, -0.4, 1.0], t=0.0)
    nmpc = Nmpc(load_nmpc_config(overrides={"rate_bounds": "body_exact", **EULER_MODEL}), VP)
    for k in range(5):
        c = nmpc.solve(s, traj, 0.01 * k)
        assert nmpc.last_stats["status"] == "ok"
        assert np.all(np.abs(c.rates) <= rmax + 1e-6)
    conv = Nmpc(load_nmpc_config(overrides={"rate_bounds": "body_exact", "solver": "ipopt", **EULER_MODEL}), VP)
    conv.solve(s, traj, 0.0)
    X, U = conv.last_prediction
    W = euler_rates_matrix(X[:-1, 6], X[:-1, 7])
    wb = np.abs(np.einsum("kij,kj->ki", W, U[:, 1:]))
    assert np.all(wb <= rmax + 1e-6)
    assert np.any(wb > 0.999 * rmax)  # the limit is active somewhere: the test exercises it


def test_rate_reference_columns_are_body_rates_and_lead_commands():
    from experiment_ablation import figure_eight

    traj = figure_eight(laps=0.5)
    ref = HorizonReference(20, 0.05, VP, [15.0] * 3, 0.5, refresh=0.1, force_tol=0.3, iterations=3, rate_states=True)
    plain = HorizonReference(20, 0.05, VP, [15.0] * 3, 0.5, refresh=0.1, force_tol=0.3, iterations=3)
    xr, ur, _ = (a.copy() for a in ref.compute(traj, 5.0, None))
    xp, up, _ = plain.compute(traj, 5.0, None)
    np.testing.assert_allclose(xr[:, :9], xp)
    w = np.einsum("kij,kj->ki", euler_rates_matrix(xp[:-1, 6], xp[:-1, 7]), up[:, 1:])
    np.testing.assert_allclose(xr[:-1, 9:12], w, atol=1e-9)
    # the commands lead the rates by the lag: w_cmd - w ~ tau dw/dt
    dw = np.gradient(xr[:, 9:12], 0.05, axis=0)[:-1]
    np.testing.assert_allclose(ur[:, 1:] - xr[:-1, 9:12], VP.rate_time_constant * dw, atol=0.02)
    np.testing.assert_allclose(ur[:, 0], up[:, 0])
