"""The NMPC's compiled per-tick helpers agree with their numpy twins in Nmpc."""
import numpy as np
import pytest
from seal_controller.core import nmpc_kernels
from seal_controller.core.nmpc import Nmpc
from seal_msgs_py.vehicle import X_YAW


@pytest.fixture(scope="module")
def nm():
    return Nmpc()


@pytest.mark.parametrize("seed", range(5))
def test_shift_warm_start_matches_the_numpy_shift(nm, seed):
    rng = np.random.default_rng(seed)
    o = nm.ocp
    prev = rng.standard_normal(o.nw)
    for s in (0.0, 0.37, 1.0, 2.5, nm.N - 1.2, nm.N - 1e-9):
        nm._prev_w, nm._prev_t = prev.copy(), 10.0
        x0 = rng.standard_normal(nm.nx)
        x0[X_YAW] += 2.0 * np.pi * rng.integers(-3, 4)  # whole turns away from the guess
        X, U = nm._shifted(10.0 + s * nm.dt)
        X, U = X.copy(), U.copy()
        X[:, X_YAW] += 2.0 * np.pi * np.round((x0[X_YAW] - X[0, X_YAW]) / (2.0 * np.pi))
        X[0] = x0
        want = o.join(X, U)
        got = np.full(o.nw, np.nan)
        shift = ((10.0 + s * nm.dt) - 10.0) / nm.dt  # the shift as Nmpc computes it from the two times
        nmpc_kernels.shift_warm_start(prev, nm.N, nm.nx, o.stride, shift, x0, X_YAW, got)
        np.testing.assert_array_equal(got, want)  # bit-identical: closed loops must not change


@pytest.mark.parametrize("seed", range(5))
def test_step_ok_matches_the_numpy_check(nm, seed):
    rng = np.random.default_rng(seed)
    a, r = nm._args, nm._res
    lb, ub = a["lbx"], a["ubx"]
    base = np.clip(rng.standard_normal(nm.ocp.nw), np.maximum(lb, -1e3), np.minimum(ub, 1e3))
    cases = []
    for kind in ("ok", "nan_w", "below", "above", "gap", "nan_gap", "gap_just_ok"):
        w = base.copy()
        g = 1e-3 * rng.standard_normal(r["g"].size)
        i = int(rng.integers(nm.ocp.nw))
        if kind == "nan_w":
            w[i] = np.nan
        elif kind == "below":
            w[i] = lb[i] - 1e-3 if np.isfinite(lb[i]) else np.nan
        elif kind == "above":
            w[i] = ub[i] + 1e-3 if np.isfinite(ub[i]) else np.inf
        elif kind == "gap":
            g[int(rng.integers(nm.nx))] = 2.0 * nm.cfg.gap_tol
        elif kind == "nan_gap":
            g[0] = np.nan
        elif kind == "gap_just_ok":
            g[1] = 0.999 * nm.cfg.gap_tol
        cases.append((kind, w, g))
    for kind, w, g in cases:
        r["x"][:], r["g"][:] = w, g
        assert nm._step_ok() == nm._step_ok_numpy(), kind
        assert nm._step_ok() == (kind in ("ok", "gap_just_ok")), kind


@pytest.mark.parametrize("rate_states", [False, True])
def test_reference_grid_kernel_matches_numpy(rate_states):
    """HorizonReference's compiled node interpolation (and force prediction) against the numpy version."""
    from experiment_ablation import figure_eight
    from seal_controller.core.reference import HorizonReference, predict_disturbance
    from seal_msgs_py.types import Disturbance
    from seal_msgs_py.vehicle import load_vehicle

    vp = load_vehicle()
    traj = figure_eight(laps=0.3)
    ref = HorizonReference(20, 0.05, vp, [15.0, 15.0, 15.0], 0.5, 0.1, 0.3, 2, rate_states=rate_states)
    rng = np.random.default_rng(1)
    for t in np.linspace(0.5, traj.duration - 1.0, 25):
        d = Disturbance(force=rng.normal(0.0, 3.0, 3), force_rate=rng.normal(0.0, 20.0, 3), t=t - 0.03)
        yaw = float(rng.uniform(-10.0, 10.0))
        xr, ur, F = (a.copy() for a in ref.compute(traj, t, d, yaw_now=yaw))
        xn, un = ref.nodes_from_grid_numpy(t, yaw)
        np.testing.assert_allclose(xr, xn, rtol=0, atol=1e-12)
        np.testing.assert_allclose(ur, un, rtol=0, atol=1e-12)
        Fn, _ = predict_disturbance(d, t + ref.offsets[:20], ref.force_max, ref.rate_horizon, with_rate=False)
        np.testing.assert_allclose(F, Fn, rtol=0, atol=1e-12)
        assert abs(xr[0, X_YAW] - yaw) <= np.pi + 1e-9
