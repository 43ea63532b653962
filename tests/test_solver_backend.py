"""The NMPC's solver seam: backends by name, a new backend plugs in, typed statistics."""
import numpy as np
import pytest
from seal_controller.core import solver_backend
from seal_controller.core.nmpc import Nmpc
from seal_controller.core.solver_backend import CasadiRti, SolveStats, SolveStatus, make_backend
from seal_msgs_py.trajectory import Trajectory
from seal_msgs_py.types import State


def test_unknown_solver_is_a_value_error():
    nm = Nmpc()
    with pytest.raises(ValueError, match="unknown NMPC solver"):
        make_backend(nm.ocp, "acados")


def test_another_backend_plugs_in_and_stats_are_typed():
    """A backend is any object with args / res / solve(); Nmpc drives whatever ``backend`` it holds (a new solver
    is registered in solver_backend.BACKENDS and added to the config's ``solver`` choices)."""
    calls = []

    class Counting(CasadiRti):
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
    assert set(solver_backend.BACKENDS) == {"rti", "sqp", "ipopt"}
