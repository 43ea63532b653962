"""controller_node's per-tick logic without ROS (seal_controller.core.supervisor)."""
from __future__ import annotations

import numpy as np
import pytest
from seal_controller.core.config import load_controller_config
from seal_controller.core.supervisor import Supervisor
from seal_msgs_py.types import Disturbance, State, Trajectory
from seal_msgs_py.vehicle import load_vehicle

VP = load_vehicle()


@pytest.fixture(scope="module")
def shared_nmpc():
    from seal_controller.core.nmpc import Nmpc

    return Nmpc(load_controller_config().nmpc, VP)


@pytest.fixture
def sup(shared_nmpc):
    shared_nmpc.reset()
    return Supervisor(load_controller_config(), VP, nmpc=shared_nmpc)


def state_at(t, p=(1.0, 2.0, 3.0), yaw=0.4):
    return State.from_euler(p, [0, 0, 0], [0, 0, yaw], t=t)


def test_no_odometry_publishes_nothing(sup):
    r = sup.tick(0.0)
    assert r.command is None and r.mode == "no_odometry"


def test_hold_without_trajectory_then_track(sup):
    sup.on_odometry(state_at(0.0), 0.0)
    r = sup.tick(0.01)
    assert r.mode == "hold" and r.command.thrust == pytest.approx(VP.hover_thrust, abs=1e-3)
    assert np.allclose(sup.hold.position(5.0), [1.0, 2.0, 3.0]) and sup.hold.yaw == pytest.approx(0.4)
    traj = Trajectory.hold([2.0, 2.0, 3.0], 0.0)
    sup.on_trajectory(traj, "world")
    r = sup.tick(0.02)
    assert r.mode == "track" and sup.hold is None
    assert r.command.rates[1] > 0.05  # pitches towards +x


def test_wrong_frame_is_rejected_and_previous_kept(sup):
    good = Trajectory.hold([0.0, 0.0, 1.0], 0.0)
    sup.on_trajectory(good, "world")
    with pytest.raises(ValueError, match="frame"):
        sup.on_trajectory(Trajectory.hold([5.0, 0.0, 1.0], 0.0), "map")
    assert sup.trajectory is good


def test_stale_odometry_level_hover_and_recovery(sup):
    sup.on_odometry(state_at(0.0), 0.0)
    assert sup.tick(0.05).mode == "hold"
    r = sup.tick(0.2)
    assert r.mode == "stale_odometry" and any("level hover" in w for w in r.warnings)
    assert r.command.thrust == pytest.approx(VP.hover_thrust) and np.all(r.command.rates == 0.0)
    assert sup.tick(0.21).warnings == []  # warned once
    sup.on_odometry(state_at(0.25), 0.25)
    r = sup.tick(0.26)
    assert r.mode == "hold" and any("fresh again" in w for w in r.warnings)


def test_stale_disturbance_is_dropped(sup):
    sup.on_odometry(state_at(0.0), 0.0)
    sup.on_disturbance(Disturbance(force=[1.0, 0.0, 0.0], t=0.0), 0.0)
    assert sup.tick(0.05).using_disturbance
    sup.on_odometry(state_at(0.3), 0.3)
    r = sup.tick(0.3)
    assert not r.using_disturbance and sup.disturbance is None
    assert any("dropped" in w for w in r.warnings)
    assert not any("dropped" in w for w in sup.tick(0.31).warnings)


def test_nan_inputs_rejected_at_the_boundary(sup):
    bad = state_at(0.0)
    bad.v[1] = np.nan
    with pytest.raises(ValueError):
        sup.on_odometry(bad, 0.0)
    d = Disturbance(force=[1.0, 0.0, 0.0])
    d.force_rate[0] = np.inf
    with pytest.raises(ValueError):
        sup.on_disturbance(d, 0.0)
    assert sup.state is None and sup.disturbance is None


def test_measurement_time_uses_the_odometry_stamp_only_when_it_agrees_with_the_clock(sup):
    tol = sup.cfg.odom_timeout
    assert sup.measurement_time(10.0, 10.0 + 0.5 * tol) == 10.0  # /clock ahead of the odometry: its stamp
    assert sup.measurement_time(10.0, 10.0 - 0.5 * tol) == 10.0  # /clock not yet there: still the stamp
    assert sup.measurement_time(10.0, 10.0 + 2.0 * tol) == 10.0 + 2.0 * tol  # foreign time base: node clock
    assert sup.measurement_time(10.0, 0.0) == 0.0


# --------------------------------------------------------------------------- bridge mode: the vehicle's armed/landed state
def test_vehicle_not_active_holds_then_takeoff_ramp_then_nmpc_from_a_fresh_start(sup):
    """Disarmed on the ground the NMPC must not run (it winds up against a vehicle that cannot move); armed for
    take-off but not airborne: a level thrust ramp; airborne: the NMPC, reset (no warm start from the ground)."""
    from seal_msgs_py.vehicle_status import STALE_S, VehicleStatus

    ground = state_at(0.0, p=(1.0, 2.0, 0.0))
    ground.v = np.array([-0.3, 0.2, 0.0])  # PX4's velocity estimate drifts on the ground
    sup.on_trajectory(Trajectory.hold([1.0, 2.0, 1.5], 0.0), "world")
    sup.on_vehicle_status(VehicleStatus(armed=False, landed_state="on_ground", active=False, mode="AUTO.LOITER"), 0.0)

    def no_solve(*_a, **_k):
        raise AssertionError("the NMPC ran while the vehicle could not act")

    solve, sup.nmpc.solve = sup.nmpc.solve, no_solve
    for k in range(50):  # 0.5 s disarmed: idle, no solve
        sup.on_odometry(ground, 0.01 * k)
        r = sup.tick(0.01 * k)
        assert r.mode == "held" and r.command.thrust == pytest.approx(VP.thrust_min) and np.allclose(r.command.rates, 0.0)
    assert not sup.tick(0.5).warnings  # said once, on entry
    sup.on_vehicle_status(VehicleStatus(armed=True, landed_state="on_ground", active=True, mode="OFFBOARD"), 0.5)
    thrusts = []
    for k in range(50, 250):  # 2 s active on the ground: the ramp, levelling rates only
        sup.on_odometry(ground, 0.01 * k)
        r = sup.tick(0.01 * k)
        assert r.mode == "takeoff" and np.allclose(r.command.rates, 0.0, atol=1e-9)
        thrusts.append(r.command.thrust)
    assert thrusts[0] == pytest.approx(0.6 * VP.hover_thrust, rel=0.02) and thrusts[-1] == pytest.approx(1.2 * VP.hover_thrust)
    assert np.all(np.diff(thrusts) >= -1e-9)
    sup.nmpc.solve = solve
    sup.on_vehicle_status(VehicleStatus(armed=True, landed_state="in_air", active=True, airborne=True, mode="OFFBOARD"), 2.5)
    air = state_at(2.5, p=(1.0, 2.0, 0.3))
    air.v = np.array([0.0, 0.0, 0.8])
    sup.on_odometry(air, 2.5)
    r = sup.tick(2.5)
    assert r.mode == "track" and any("NMPC running" in w for w in r.warnings)
    assert VP.thrust_min < r.command.thrust < VP.thrust_max
    # a status older than STALE_S is ignored: the vehicle's state is unknown, the controller flies (never holds blind)
    sup.on_vehicle_status(VehicleStatus(armed=False, landed_state="on_ground", active=False), 2.5)
    sup.on_odometry(air, 2.5 + STALE_S + 0.1)
    assert sup.tick(2.5 + STALE_S + 0.1).mode == "track"


def test_vehicle_status_json_round_trip_and_rejects():
    from seal_msgs_py.vehicle_status import VehicleStatus, is_held

    vs = VehicleStatus(armed=True, landed_state="in_air", active=True, airborne=True, mode="OFFBOARD", t=12.5)
    assert VehicleStatus.from_json(vs.to_json()) == vs
    for bad in ("[1]", "nope", '{"armed": 1, "landed_state": "in_air", "active": true}',
                '{"armed": true, "landed_state": "flying", "active": true}', '{"armed": true, "landed_state": "in_air"}'):
        with pytest.raises(ValueError):
            VehicleStatus.from_json(bad)
    ground = VehicleStatus(armed=True, landed_state="on_ground", active=True)
    assert not is_held(None, 0.0, 1.0) and not is_held(ground, 0.0, 1.0)
    assert is_held(ground, 0.0, 1.0, need_airborne=True) and not is_held(vs, 0.0, 1.0, need_airborne=True)
    assert not is_held(VehicleStatus(armed=False, landed_state="on_ground", active=False), 0.0, 10.0)  # stale
