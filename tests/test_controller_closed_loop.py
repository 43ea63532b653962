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
