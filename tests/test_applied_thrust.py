"""The observer's thrust pairing (seal_observer.core.applied_thrust) and the closed loop it fixes."""
from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np
import pytest
from seal_observer.core.applied_thrust import AppliedThrust

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))


def test_thrust_at_a_stamp_is_the_command_sent_one_delay_before():
    a = AppliedThrust(0.05)
    assert a.at(1.0) is None
    for k in range(100):
        a.add(0.01 * k, float(k))
    assert a.at(0.9905) == pytest.approx(94.0)  # newest stamped <= 0.9405
    assert a.at(0.505) == pytest.approx(45.0)
    assert a.at(-3.0) == a.at(0.0)  # before the history: the oldest known
    assert len(a) < 100  # bounded: only delay + horizon is kept
    a.add(0.0, 7.0)  # the clock went back (sim reset): history restarts
    assert len(a) == 1 and a.at(5.0) == 7.0


def test_without_delay_the_newest_command_whatever_its_stamp():
    a = AppliedThrust(0.0)
    a.add(1.0, 3.0)
    a.add(1.01, 4.0)
    assert a.at(0.5) == 4.0 and a.at(2.0) == 4.0
    with pytest.raises(ValueError):
        AppliedThrust(float("nan"))
    with pytest.raises(ValueError):
        AppliedThrust(-0.1)


@pytest.mark.slow
def test_dead_time_on_a_px4_like_plant_no_longer_diverges():
    """px4_pid plant (100 ms rate response, 50 ms motor lag), odometry 50 ms old, 5 m/s mean wind: the
    NMPC + observer with a zero dead-time model diverges within 5 s (the observer pairs each sample with a
    thrust 50 ms too new, the NMPC treats the old state as current); with the vehicle's rate_delay both
    are consistent and it tracks to a few cm."""
    from experiment_ablation import closed_loop
    from experiment_robustness import divergence_check, robust_figure_eight
    from seal_controller.core.nmpc import Nmpc, load_nmpc_config
    from seal_msgs_py.vehicle import load_vehicle

    plant = {"rate_loop": "px4_pid", "rate_response": 0.1, "motor_tau": 0.05, "noise.latency": 0.05}
    traj = robust_figure_eight(0.5, 2.0)
    vp = load_vehicle()
    res = {}
    for delay in (0.0, 0.05):
        nmpc = Nmpc(load_nmpc_config(), dataclasses.replace(vp, rate_delay=delay))
        r = closed_loop(traj, wind=(0.0, 5.0, 0.0), sigma2=1.0, seed=0, with_observer=True, nmpc=nmpc, settle=3.0,
                        plant=plant, diverge=divergence_check(traj))
        e = r["err"][r["t"] >= 3.0]
        res[delay] = (r["diverged"], float(np.mean(e)) if e.size else None)
    assert res[0.0][0] is not None, res  # the uncompensated loop diverges (the reason for rate_delay)
    assert res[0.05][0] is None and res[0.05][1] < 0.05, res
