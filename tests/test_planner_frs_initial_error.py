"""The reachable set of a new trajectory starts from the tracking error the vehicle already has
(a replan does not reset the error to zero): radii, the replanner's error, and the coverage it
buys in a windy closed loop."""
import sys
from pathlib import Path

import numpy as np
import pytest
from seal_msgs_py.types import Disturbance, State, Trajectory
from seal_msgs_py.vehicle import load_vehicle
from seal_planner.core.config import load_planner_config
from seal_planner.core.reachable_set import ReachableSet, load_tracking_model

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "scripts"))


def _frs():
    return ReachableSet(load_planner_config().frs_config(), load_vehicle(), load_tracking_model())


def test_radii_start_from_the_given_initial_error_and_never_below_the_configured_one():
    frs, K = _frs(), 40
    z = np.zeros((K, 3))
    d = Disturbance(bound=np.array([0.5, 0.5, 0.2]))
    r0 = frs.radii(z, z, z, np.zeros(K), d)
    r1 = frs.radii(z, z, z, np.zeros(K), d, q0=0.1)
    r_ego = frs.vehicle.radius
    assert r0[0] == pytest.approx(r_ego, abs=1e-9) and r1[0] == pytest.approx(r_ego + 0.1, rel=1e-6)
    assert np.all(r1 >= r0 - 1e-12)  # a larger initial set never shrinks the later ones
    assert np.allclose(frs.radii(z, z, z, np.zeros(K), d, q0=0.0), r0)
    with pytest.raises(ValueError, match="q0"):
        frs.radii(z, z, z, np.zeros(K), d, q0=float("nan"))


def test_replanner_tracking_error_is_against_the_trajectory_in_force():
    from seal_planner.core.optimizer import Planner
    from seal_planner.core.replan import Replanner

    cfg = load_planner_config()
    rp = Replanner(cfg.replan, Planner(cfg, load_vehicle()), r_ego=0.25, d_s=cfg.d_s)
    s = State(p=[1.0, 0.05, 1.0], v=[0.3, 0.0, 0.0])
    assert rp.tracking_error(0.0, s) == 0.0  # no trajectory yet: the plan starts from the vehicle itself
    rp.trajectory = Trajectory.hold([1.0, 0.0, 1.0], 0.0, duration=2.0)
    assert rp.tracking_error(1.0, s) == pytest.approx(0.3)  # max(|dp| = 0.05 m, |dv| = 0.3 m/s)
    rp.cfg.frs_from_tracking_error = False
    assert rp.tracking_error(1.0, s) == 0.0


@pytest.mark.slow
def test_windy_closed_loop_tracking_error_stays_inside_the_frs_radius():
    """forest_wind at 5 m/s mean wind: with the FRS started from the current error the true error is
    inside d_q - r_ego on >= 97 % of the ticks (0.987-0.990 measured over seeds 0-2; 0.80-0.85 when
    every plan's FRS started from zero)."""
    import closed_loop

    r = closed_loop.fly("forest_wind", seed=0, overrides={"wind.mean": [0.0, 5.0, 0.0]})
    assert r["success"] and not r["collision"]
    assert r["frs_coverage"] >= 0.97, r["frs_coverage"]
