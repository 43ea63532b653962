"""Closed loop NMPC + seal_sim plant (not the nominal model): a straight line and a circle, calm and windy.

Stated errors (3-D position error |p_true - p_ref| after the first second):
calm air, baseline NMPC: average < 4 cm, maximum < 8 cm; 5 m/s mean wind + turbulence
(variance 1 m^2/s^2) with the GPIO observer: average < 5 cm, maximum < 10 cm; the same wind
without the observer stays bounded (average < 35 cm) but is at least twice as large.
"""
from __future__ import annotations

import numpy as np
import pytest
from experiment_ablation import circle, closed_loop, straight_line
from seal_controller.core.nmpc import Nmpc, load_nmpc_config


@pytest.fixture(scope="module")
def nmpc():
    return Nmpc(load_nmpc_config())


@pytest.mark.slow
@pytest.mark.parametrize("shape", ["line", "circle"])
def test_closed_loop_tracking(nmpc, shape):
    traj = straight_line() if shape == "line" else circle(laps=0.75)
    T = traj.duration + 1.0
    calm = closed_loop(traj, with_observer=False, nmpc=nmpc, settle=1.0, duration=T)
    windy = closed_loop(traj, wind=(0.0, 5.0, 0.0), sigma2=1.0, seed=1, with_observer=True, nmpc=nmpc, settle=1.0, duration=T)
    base = closed_loop(traj, wind=(0.0, 5.0, 0.0), sigma2=1.0, seed=1, with_observer=False, nmpc=nmpc, settle=1.0, duration=T)
    for r in (calm, windy, base):
        assert r["events"] == [] and set(r["status"]) == {"ok"}
        assert r["t"][-1] == pytest.approx(T, abs=0.02)
        assert np.all(np.isfinite(r["p"]))
    assert calm["stats"]["avg_m"] < 0.04 and calm["stats"]["max_m"] < 0.08, calm["stats"]
    assert windy["stats"]["avg_m"] < 0.05 and windy["stats"]["max_m"] < 0.10, windy["stats"]
    assert base["stats"]["avg_m"] < 0.35, base["stats"]
    assert base["stats"]["avg_m"] > 2.0 * windy["stats"]["avg_m"]
    # the observer's estimate follows the force the nominal model misses (mean over the run)
    k = windy["t"] > 2.0
    np.testing.assert_allclose(windy["force_hat"][k].mean(0), windy["force_true"][k].mean(0), atol=0.25)


SLOWEST_PX4 = {"rate_loop": "px4_pid", "rate_response": 0.15, "motor_tau": 0.05}


def _diverged(traj):
    def check(sim, cmd):
        s = sim.true_state
        if np.linalg.norm(s.p - traj.position(sim.t)) > 1.0 or s.R[2, 2] < np.cos(np.radians(80.0)):
            return "diverged"
        return None
    return check


@pytest.mark.slow
def test_rate_aware_nmpc_on_the_slowest_px4_plant_in_5_mps_wind(nmpc):
    """30 s of the figure-eight on the px4_pid plant with a 150 ms rate response and 50 ms rotors in 5 m/s
    mean wind + turbulence: no divergence, average error < 5 cm, maximum < 12 cm (measured ~1.6 cm avg)."""
    from experiment_ablation import figure_eight

    traj = figure_eight(laps=2.0)
    r = closed_loop(traj, wind=(0.0, 5.0, 0.0), sigma2=1.0, seed=0, with_observer=True, nmpc=nmpc, settle=4.0,
                    duration=30.0, plant=SLOWEST_PX4, diverge=_diverged(traj))
    assert r["diverged"] is None and r["events"] == []
    assert r["t"][-1] == pytest.approx(30.0, abs=0.02)
    assert set(r["status"]) == {"ok"}
    assert r["stats"]["avg_m"] < 0.05 and r["stats"]["max_m"] < 0.12, r["stats"]


@pytest.mark.parametrize("plant", [{}, SLOWEST_PX4], ids=["first_order", "px4_slowest"])
def test_se3_tracks_a_circle(plant):
    """The geometric SE(3) peer on a 3 m circle at 2 m/s in calm air: average < 3 cm, maximum < 5 cm
    (measured 1.3 cm / 1.4 cm on the first-order plant)."""
    from seal_controller.core.config import load_controller_config
    from seal_controller.core.se3 import make_tracker
    from seal_msgs_py.vehicle import load_vehicle

    traj = circle(laps=0.75)
    se3 = make_tracker(load_controller_config(overrides={"tracker": "se3"}), load_vehicle())
    r = closed_loop(traj, with_observer=False, nmpc=se3, settle=1.0, duration=traj.duration + 1.0,
                    plant=plant, diverge=_diverged(traj))
    assert r["diverged"] is None and r["events"] == [] and set(r["status"]) == {"ok"}
    assert r["stats"]["avg_m"] < 0.03 and r["stats"]["max_m"] < 0.05, r["stats"]


def test_tracker_choice_and_supervisor_with_se3():
    from seal_controller.core.config import load_controller_config
    from seal_controller.core.se3 import Se3Tracker, make_tracker
    from seal_controller.core.supervisor import Supervisor
    from seal_msgs_py.types import State
    from seal_msgs_py.vehicle import load_vehicle

    vp = load_vehicle()
    cfg = load_controller_config(overrides={"tracker": "se3"})
    tr = make_tracker(cfg, vp)
    assert isinstance(tr, Se3Tracker) and isinstance(make_tracker(load_controller_config(), vp), Nmpc)
    with pytest.raises(ValueError, match="tracker"):
        load_controller_config(overrides={"tracker": "pid"})
    sup = Supervisor(cfg, vp, nmpc=tr)
    sup.on_odometry(State.from_euler([0.0, 0.0, 1.0], [0.0, 0.0, 0.0], [0.05, 0.0, 0.0]), 0.0)
    r = sup.tick(0.0)
    assert r.mode == "hold" and r.command.is_finite()
    assert abs(r.command.thrust - vp.hover_thrust) < 0.5 and r.command.rates[0] < 0.0  # levels the roll
