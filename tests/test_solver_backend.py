"""The NMPC's solver seam: backends by name, a new backend plugs in, typed statistics."""
import numpy as np
import pytest
from seal_controller.core import solver_backend
from seal_controller.core.nmpc import Nmpc
from seal_controller.core.solver_backend import GaussNewtonRti, SolveStats, SolveStatus, make_backend
from seal_msgs_py.trajectory import Trajectory
from seal_msgs_py.types import Disturbance, State


def test_unknown_solver_is_a_value_error():
    nm = Nmpc()
    with pytest.raises(ValueError, match="unknown NMPC solver"):
        make_backend(nm.ocp, "acados")


def test_another_backend_plugs_in_and_stats_are_typed():
    """A backend is any object with args / res / solve(); Nmpc drives whatever ``backend`` it holds (a new solver
    is registered in solver_backend.BACKENDS and added to the config's ``solver`` choices)."""
    calls = []

    class Counting(GaussNewtonRti):
        def solve(self):
            calls.append(1)
            return super().solve()

    nm = Nmpc()
    assert nm.last_stats.get("status") is None and nm.last_stats.get("solve_ms", -1.0) == -1.0  # before any solve
    nm.backend = Counting(nm.ocp)
    s = State.from_euler([0.0, 0.0, 1.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], t=0.0)
    cmd = nm.solve(s, Trajectory.hold(np.array([0.5, 0.0, 1.2]), 0.0), 0.0)
    assert calls == [1] and np.isfinite(cmd.thrust)
    st = nm.last_stats
    assert isinstance(st, SolveStats) and st.status is SolveStatus.OK and st["status"] == "ok"
    assert st.get("iterations") == 1 and st.get("missing", 7) == 7 and set(st.as_dict()) >= {"solve_ms", "cost"}
    assert set(solver_backend.BACKENDS) == {"rti", "rti_sqpmethod", "sqp", "ipopt"}


def _fly_both(seed: int):
    """The same ticks through the hand-run Gauss-Newton step and sqpmethod's: returns per-tick (w_a, w_b, g_a, g_b)."""
    rng = np.random.default_rng(seed)
    a, b = Nmpc(), Nmpc()
    b.backend = make_backend(b.ocp, "rti_sqpmethod")
    traj = Trajectory.hold(np.array([0.5, -0.3, 1.2]), 0.0)
    out, ok = [], 0
    p, v, e = rng.normal(0.0, 0.3, 3) + [0.0, 0.0, 1.0], rng.normal(0.0, 0.3, 3), rng.normal(0.0, 0.15, 3)
    for k in range(6):
        t = 0.02 * k
        s = State.from_euler(p + v * t + rng.normal(0.0, 0.01, 3), v + rng.normal(0.0, 0.02, 3),
                             e + rng.normal(0.0, 0.01, 3), t=t)
        dist = Disturbance(force=rng.normal(0.0, 1.0, 3), force_rate=rng.normal(0.0, 0.5, 3), t=t)
        ca, cb = a.solve(s, traj, s.t, dist), b.solve(s, traj, s.t, dist)
        assert a.last_stats.solver_status == b.last_stats.solver_status, (k, a.last_stats, b.last_stats)
        assert a.last_stats.status is b.last_stats.status
        ok += a.last_stats.status is SolveStatus.OK
        assert np.allclose([ca.thrust, *ca.rates], [cb.thrust, *cb.rates], atol=1e-7)
        out.append((a.backend.res["x"].copy(), b.backend.res["x"].copy(), a.backend.res["g"].copy(),
                    b.backend.res["g"].copy(), a.backend.res["f"][0], b.backend.res["f"][0]))
    assert ok >= 2  # the first ticks are usable steps (later ones may be rejected: the states do not follow the commands)
    return out


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_gauss_newton_rti_is_sqpmethods_step(seed):
    """``rti`` (one Jacobian per call) returns sqpmethod's RTI iterate, its nonlinear gaps and its cost to
    rounding, on random states, velocities, attitudes and disturbances (warm started from the previous tick)."""
    for wa, wb, ga, gb, fa, fb in _fly_both(seed):
        assert np.max(np.abs(wa - wb)) < 1e-8
        assert np.max(np.abs(ga - gb)) < 1e-8
        assert abs(fa - fb) <= 1e-8 * max(1.0, abs(fb))
