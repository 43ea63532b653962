"""The PX4-like endpoint on its own: PX4's offboard rules seen by a raw pymavlink client, and a third-party
client (MAVSDK 4.x, its C++ core via ctypes) that connects, sees it healthy, arms, flies offboard rates, climbs."""
import json
import math
import socket
import subprocess
import sys
import time

import numpy as np
import pytest
from seal_msgs_py.mavlink_link import MavlinkLink
from seal_msgs_py.mavlink_link import mavlink2 as M
from seal_sim.core.plant import Plant, load_plant_params
from seal_sim.core.px4_endpoint import (
    MAIN_OFFBOARD,
    MODES,
    Px4Endpoint,
    decode_custom_mode,
    load_endpoint_config,
    make_endpoint,
)


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Client:
    """A minimal GCS on the other end of the endpoint's link, stepped with it on a virtual clock."""

    def __init__(self, scenario: str = "", **over):
        port = free_port()
        cfg = load_endpoint_config(overrides={"url": f"udpout:127.0.0.1:{port}", "rate_hz": 100.0, **over})
        if scenario:
            self.ep = make_endpoint(cfg, scenario)
        else:
            pp = load_plant_params()
            self.ep = Px4Endpoint(cfg, Plant(pp), pp.vehicle)
        self.link = MavlinkLink(f"udpin:127.0.0.1:{port}", 255, 190)
        self.link.open()
        self.ep.open()
        self.t = 0.0
        self.msgs: list = []
        self.stream = None  # (type_mask, thrust) streamed at 50 Hz while set

    def run(self, seconds, until=None):
        for k in range(int(round(seconds / 0.01))):
            self.t = round(self.t + 0.01, 6)
            self.ep.update(self.t)
            self.msgs += self.link.poll()
            if self.stream is not None and k % 2 == 0:
                self.link.send(self.link.mav.set_attitude_target_encode(int(self.t * 1000), 1, 1, self.stream[0],
                                                                         [1, 0, 0, 0], 0, 0, 0, self.stream[1]))
            if until is not None and until():
                return True
        return until is None

    def command(self, cmd, *params):
        p = list(params) + [0.0] * (7 - len(params))
        n = len(self.msgs)
        self.link.send(self.link.mav.command_long_encode(1, 1, cmd, 0, *p))
        assert self.run(0.5, lambda: any(m.get_type() == "COMMAND_ACK" and m.command == cmd for m in self.msgs[n:]))
        return next(m for m in self.msgs[n:] if m.get_type() == "COMMAND_ACK" and m.command == cmd).result

    def texts(self):
        return [m.text for m in self.msgs if m.get_type() == "STATUSTEXT"]

    def last(self, typ):
        return next(m for m in reversed(self.msgs) if m.get_type() == typ)

    def close(self):
        self.link.close()
        self.ep.close()


@pytest.fixture
def client():
    made = []

    def make(**over):
        c = Client(**over)
        made.append(c)
        return c

    yield make
    for c in made:
        c.close()


OFFBOARD = (M.MAV_CMD_DO_SET_MODE, 1, MAIN_OFFBOARD, 0)
ARM = (M.MAV_CMD_COMPONENT_ARM_DISARM, 1)


def test_px4_telemetry_set_and_heartbeat(client):
    c = client()
    c.run(2.1)
    types = {m.get_type() for m in c.msgs}
    assert {"HEARTBEAT", "SYS_STATUS", "EXTENDED_SYS_STATE", "HOME_POSITION", "ATTITUDE", "ATTITUDE_QUATERNION",
            "LOCAL_POSITION_NED", "ODOMETRY", "GLOBAL_POSITION_INT"} <= types
    hb = c.last("HEARTBEAT")
    assert hb.autopilot == M.MAV_AUTOPILOT_PX4 and hb.type == M.MAV_TYPE_QUADROTOR
    assert hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED and not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert decode_custom_mode(hb.custom_mode) == MODES["POSCTL"]
    ss = c.last("SYS_STATUS")
    assert ss.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK
    assert c.last("EXTENDED_SYS_STATE").landed_state == M.MAV_LANDED_STATE_ON_GROUND
    odo = c.last("ODOMETRY")
    assert odo.frame_id == M.MAV_FRAME_LOCAL_NED and odo.child_frame_id == M.MAV_FRAME_BODY_FRD
    n50 = sum(m.get_type() == "ATTITUDE_QUATERNION" for m in c.msgs)
    assert 90 <= n50 <= 110  # 50 Hz for 2 s
    # SET_MESSAGE_INTERVAL changes a stream's rate, as on PX4
    assert c.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, 1e5) == M.MAV_RESULT_ACCEPTED
    n0 = len(c.msgs)
    c.run(2.0)
    n10 = sum(m.get_type() == "ATTITUDE_QUATERNION" for m in c.msgs[n0:])
    assert 18 <= n10 <= 22
    assert c.command(31000) == M.MAV_RESULT_UNSUPPORTED  # an unknown command is acknowledged, not ignored


def test_prearm_failure_clears_the_bit_and_refuses_arming(client):
    c = client(prearm_failure="Gyro #0 not calibrated")
    c.run(1.0)
    assert not c.last("SYS_STATUS").onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK
    assert c.command(*ARM) == M.MAV_RESULT_TEMPORARILY_REJECTED
    assert any("Preflight Fail: Gyro #0" in t for t in c.texts()) and not c.ep.armed


def test_offboard_needs_a_setpoint_stream(client):
    c = client()
    c.run(0.5)
    assert c.command(*OFFBOARD) == M.MAV_RESULT_DENIED
    assert any("Offboard is currently not available" in t for t in c.texts())
    c.stream = (128, 0.0)
    c.run(0.5)
    assert c.command(*OFFBOARD) == M.MAV_RESULT_ACCEPTED
    c.run(1.1)
    assert decode_custom_mode(c.last("HEARTBEAT").custom_mode)[0] == MAIN_OFFBOARD
    c.stream = None
    c.run(1.5)  # offboard lost on the ground: Hold, and arming in OFFBOARD would be refused anyway
    assert c.ep.mode == MODES["AUTO.LOITER"]


def test_offboard_loss_failsafe_to_hold_in_the_air(client):
    c = client(offboard_loss_timeout=0.5)
    c.stream = (128, 0.62)
    c.run(0.3)
    assert c.command(*OFFBOARD) == M.MAV_RESULT_ACCEPTED
    assert c.command(*ARM) == M.MAV_RESULT_ACCEPTED
    assert c.run(5.0, lambda: c.ep.plant.state.p[2] > 3.0)
    c.stream = None  # the offboard client dies
    assert c.run(1.0, lambda: c.ep.mode == MODES["AUTO.LOITER"])
    assert any("offboard signal lost" in t for t in c.texts())
    c.run(4.0)
    s = c.ep.plant.state
    assert c.ep.armed and s.p[2] > 2.5 and np.linalg.norm(s.v) < 0.3  # holding, not falling


def test_auto_disarm_without_takeoff(client):
    c = client(disarm_preflight=2.0)
    c.run(0.3)
    assert c.command(*ARM) == M.MAV_RESULT_ACCEPTED
    assert c.ep.armed
    assert c.run(3.0, lambda: not c.ep.armed)
    assert any("no takeoff" in t for t in c.texts())


def test_takeoff_hold_disarm_denied_in_air_land_and_auto_disarm(client):
    c = client(takeoff_altitude=2.0, disarm_land=1.0)
    c.run(0.3)
    assert c.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, math.nan) \
        == M.MAV_RESULT_TEMPORARILY_REJECTED  # disarmed
    assert c.command(*ARM) == M.MAV_RESULT_ACCEPTED
    assert c.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, math.nan) == M.MAV_RESULT_ACCEPTED
    assert c.run(8.0, lambda: c.ep.mode == MODES["AUTO.LOITER"])
    assert abs(c.ep.plant.state.p[2] - 2.0) < 0.15
    assert c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0) == M.MAV_RESULT_DENIED and c.ep.armed
    assert c.command(M.MAV_CMD_NAV_LAND) == M.MAV_RESULT_ACCEPTED
    assert c.run(15.0, lambda: not c.ep.armed)
    assert c.ep.plant.state.p[2] < 0.05 and not c.ep.plant.crashed
    assert any("Landing detected" in t for t in c.texts())


def test_parameters_and_hover_throttle_mapping(client):
    c = client()
    c.run(0.1)  # a udpin peer can answer only once it has heard from the vehicle
    c.link.send(c.link.mav.param_request_read_encode(1, 1, b"MPC_THR_HOVER", -1))
    assert c.run(0.3, lambda: any(m.get_type() == "PARAM_VALUE" for m in c.msgs))
    assert c.last("PARAM_VALUE").param_value == pytest.approx(0.5)
    c.link.send(c.link.mav.param_set_encode(1, 1, b"MPC_THR_HOVER", 0.4, M.MAV_PARAM_TYPE_REAL32))
    c.run(0.2)
    assert c.ep.hover_throttle == pytest.approx(0.4)
    # with MPC_THR_HOVER = 0.4 a throttle of 0.4 hovers: the vehicle neither climbs nor sinks much
    c.stream = (128, 0.4)
    c.run(0.3)
    c.command(*OFFBOARD)
    c.command(*ARM)
    c.ep.plant.reset(c.ep.plant.state.__class__(p=[0, 0, 5.0]))
    c.ep.took_off = True
    c.run(1.0)
    assert abs(c.ep.plant.state.v[2]) < 0.1


# --------------------------------------------------------------------------- third-party client
MAVSDK_CLIENT = r"""
import json, sys, time
from mavsdk import ComponentType, Configuration, Mavsdk
from mavsdk.plugins.action import Action
from mavsdk.plugins.offboard import AttitudeRate, Offboard
from mavsdk.plugins.telemetry import Telemetry

port = int(sys.argv[1])
out = {}
m = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
m.add_any_connection(f"udpin://127.0.0.1:{port}")
system = m.first_autopilot(15.0)
out["found"] = system is not None
tel, act, off = Telemetry(system), Action(system), Offboard(system)
end = time.time() + 15
while not tel.health_all_ok() and time.time() < end:
    time.sleep(0.2)
h = tel.health()
out["health_all_ok"] = tel.health_all_ok()
out["armable"] = h.is_armable
out["z0"] = tel.position_velocity_ned().position.down_m
act.arm()
end = time.time() + 5
while not tel.armed() and time.time() < end:
    time.sleep(0.1)
out["armed"] = tel.armed()
off.set_attitude_rate(AttitudeRate(0.0, 0.0, 0.0, 0.3))
off.start()
out["offboard_active"] = off.is_active()
end = time.time() + 2.5
while time.time() < end:
    off.set_attitude_rate(AttitudeRate(0.0, 0.0, 0.0, 0.6))
    time.sleep(0.05)
out["flight_mode"] = tel.flight_mode().name
out["z1"] = tel.position_velocity_ned().position.down_m
out["in_air"] = tel.in_air()
off.stop()
m.destroy()
print(json.dumps(out))
"""


@pytest.mark.slow
def test_mavsdk_connects_sees_healthy_arms_offboard_rates_and_climbs(tmp_path):
    pytest.importorskip("mavsdk")
    port = free_port()
    ep = subprocess.Popen([sys.executable, "-m", "seal_sim.px4_endpoint", "--url", f"udpout:127.0.0.1:{port}",
                           "--duration", "60"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        time.sleep(0.3)
        r = subprocess.run([sys.executable, "-c", MAVSDK_CLIENT, str(port)], capture_output=True, text=True, timeout=90)
        assert r.returncode == 0, r.stderr[-3000:]
        out = json.loads(r.stdout.strip().splitlines()[-1])
    finally:
        ep.terminate()
        ep_out, ep_err = ep.communicate(timeout=20)
    assert ep.returncode == 0, ep_err[-2000:]
    assert out["found"] and out["health_all_ok"] and out["armable"], out
    assert out["armed"] and out["offboard_active"] and "OFFBOARD" in out["flight_mode"].upper(), out
    assert out["z0"] > -0.1 and out["z1"] < out["z0"] - 1.0 and out["in_air"], out  # NED: climbing = more negative
    final = json.loads(ep_out.strip().splitlines()[-1])
    assert final["counters"]["setpoints"] > 20 and "Armed by external command" in ep_err


# --------------------------------------------------------------------------- bridge-mode known map
def test_known_map_referee_reports_goal_collision_and_bounds_like_the_simulator():
    from seal_sim.core.px4_known_map import KnownMap, KnownMapConfig, Referee

    km = KnownMap(KnownMapConfig())
    sc = km.scenario
    r = Referee(km, 0.25)
    origin = 1000.0
    assert r.update(sc.start.position, origin + 1.0, origin) == []
    col = km.moving_at(origin + 5.0, origin)[0]  # fly into the moving column where it is at scenario t = 5 s
    evs = r.update(col.position, origin + 5.0, origin)
    assert [e["type"] for e in evs] == ["collision"] and evs[0]["details"]["obstacle"]["id"] == col.id
    assert r.done == sc.stop_on_collision
    r2 = Referee(km, 0.25)
    g = np.asarray(sc.goals[0])
    evs = r2.update(g + [0.3, 0.0, 0.0], origin + 12.0, origin)
    assert [e["type"] for e in evs] == ["goal_reached"] and evs[0]["details"]["index"] == 0
    assert set(evs[0]) == {"type", "t", "position", "details"} and r2.done
    r3 = Referee(km, 0.25)
    lo, _ = sc.bounds
    assert [e["type"] for e in r3.update(lo - 1.0, origin + 2.0, origin)] == ["out_of_bounds"]
    r4 = Referee(km, 0.25)
    assert [e["type"] for e in r4.update(sc.start.position, origin + sc.time_limit + 0.1, origin)] == ["time_limit"]


# --------------------------------------------------------------------------- scenario clock: the take-off handshake
def test_scenario_clock_waits_for_the_takeoff_and_shares_its_origin_with_the_map_publisher(client):
    """The endpoint holds scenario time at 0 (moving column parked) while the vehicle sits armed on the ground
    however long that takes, and starts it on the first ODOMETRY message 0.3 m above home; the map publisher's
    ScenarioClock, fed the same messages as the bridge converts them, picks exactly that message."""
    from seal_sim.core.px4_known_map import KnownMap, KnownMapConfig, ScenarioClock

    c = client(scenario="default")
    sim = c.ep.plant.sim
    parked = sim.moving_obstacles(0.0)[0].position
    c.run(1.0)
    assert c.command(*ARM) == M.MAV_RESULT_ACCEPTED
    c.run(4.0)  # a slow start-up: 5 s of boot time on the ground
    assert c.ep.clock_origin is None and c.ep.scenario_time == 0.0 and sim.t == 0.0
    assert np.allclose(sim.moving_obstacles()[0].position, parked)  # the column has not moved
    assert c.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, math.nan) == M.MAV_RESULT_ACCEPTED
    assert c.run(10.0, lambda: c.ep.mode == MODES["AUTO.LOITER"])
    origin = c.ep.clock_origin
    assert origin is not None and origin > 5.0
    assert c.ep.scenario_time == pytest.approx(c.ep.t - origin) and sim.t == c.ep.scenario_time
    assert any(e.startswith("scenario clock started: take-off") for e in c.ep.events)
    assert not np.allclose(sim.moving_obstacles()[0].position, parked)  # it moves now
    # the map publisher's side: world z = -z_ned (world_offset z = ground = 0), stamps = PX4 sample times
    km = KnownMap(KnownMapConfig())
    clock = ScenarioClock(KnownMapConfig(), km.scenario.plant_params.ground_z)
    odo = [m for m in c.msgs if m.get_type() == "ODOMETRY"]
    started = [m for m in odo if clock.on_odometry(-float(m.z), m.time_usec * 1e-6)]
    assert len(started) == 1 and started[0].time_usec == int(origin * 1e6) and clock.origin == pytest.approx(origin, abs=1e-6)
    assert all(-m.z < 0.3 for m in odo if m.time_usec < started[0].time_usec)
    assert c.ep.status()["scenario_time"] == c.ep.scenario_time


def test_scenario_clock_boot_mode_and_the_bare_plant():
    cfg = load_endpoint_config(overrides={"url": f"udpout:127.0.0.1:{free_port()}", "clock_start": "boot"})
    ep = make_endpoint(cfg, "default")
    ep.update(1.0)
    assert ep.clock_origin == 0.0 and ep.scenario_time == pytest.approx(1.0) and ep.plant.sim.t == pytest.approx(1.0, abs=0.005)
    ep.close()


def test_known_map_clock_holds_obstacles_and_time_limit_until_the_takeoff():
    from seal_sim.core.px4_known_map import KnownMap, KnownMapConfig, Referee, ScenarioClock

    km = KnownMap(KnownMapConfig())
    sc = km.scenario
    clock = ScenarioClock(KnownMapConfig(), 0.0)
    assert clock.mode == "takeoff" and not clock.started and clock.tau(1e9) == 0.0
    held = km.moving_at(500.0, clock.origin)[0]
    at0 = km.moving_at(0.0, 0.0)[0]
    assert np.allclose(held.position, at0.position) and np.allclose(held.velocity, 0.0) and held.t == 500.0
    assert np.allclose(km.moving_state(500.0, None)[:, 2:], 0.0)
    r = Referee(km, 0.25)
    assert r.update(sc.start.position, 500.0 + 10 * sc.time_limit, clock.origin) == []  # no time limit before take-off
    assert not clock.on_tick(600.0) and not clock.on_odometry(0.29, 600.0)  # the ground, node ticks: nothing
    assert clock.on_odometry(0.31, 601.0) and clock.origin == 601.0
    assert not clock.on_odometry(2.0, 605.0) and clock.origin == 601.0  # once
    assert clock.tau(603.5) == pytest.approx(2.5) and clock.tau(600.0) == 0.0
    moving = km.moving_at(603.5, clock.origin)[0]
    assert np.allclose(moving.position, km.moving_at(2.5, 0.0)[0].position) and np.linalg.norm(moving.velocity) > 0.1
    evs = r.update(sc.start.position, 601.0 + sc.time_limit + 0.1, clock.origin)
    assert [e["type"] for e in evs] == ["time_limit"] and evs[0]["t"] == pytest.approx(sc.time_limit + 0.1)  # scenario time
    ns = ScenarioClock(KnownMapConfig(clock_start="node_start"), 0.0)
    assert ns.on_tick(42.0) and ns.origin == 42.0 and not ns.on_odometry(1.0, 50.0)
    fixed = ScenarioClock(KnownMapConfig(time_origin=1234.0), 0.0)
    assert fixed.mode == "fixed" and fixed.origin == 1234.0 and not fixed.on_odometry(1.0, 50.0)


def test_referee_sees_flips_and_ground_strikes_and_ignores_the_ground_phase():
    """Bridge-mode crashes are events: a tilt past 60 deg (flip) or reaching the ground faster than 1 m/s; before
    the take-off (scenario clock not started) nothing is judged, not even a position below the ground."""
    from seal_sim.core.px4_known_map import KnownMap, KnownMapConfig, Referee

    km = KnownMap(KnownMapConfig())
    sc = km.scenario
    start = np.asarray(sc.start.position, float)
    r = Referee(km, 0.25, ground_z=0.0)
    assert r.update(start - [0.0, 0.0, 0.8], 10.0, None, v=[0, 0, -3.0], tilt_deg=90.0) == []  # on the ground, not started
    origin = 20.0
    assert r.update(start, origin + 1.0, origin, v=[0, 0, 0], tilt_deg=10.0, source="truth") == []
    evs = r.update(start, origin + 1.1, origin, v=[0, 0, 0], tilt_deg=75.0, source="truth")
    assert [e["type"] for e in evs] == ["collision"] and evs[0]["details"]["obstacle"]["kind"] == "flip"
    assert evs[0]["details"]["judged_on"] == "truth" and r.max_tilt_deg == 75.0
    r2 = Referee(km, 0.25, ground_z=0.0)
    ground = np.array([start[0], start[1], 0.01])
    assert r2.update(ground, origin + 1.0, origin, v=[0, 0, -0.5], tilt_deg=3.0) == []  # a landing is no crash
    assert r2.update(ground - [0, 0, 0.03], origin + 1.2, origin, v=[0, 0, 0.0], tilt_deg=3.0) == []  # nor resting on it
    evs = r2.update(ground, origin + 1.5, origin, v=[0, 0, -2.0], tilt_deg=3.0)
    assert [e["type"] for e in evs] == ["collision"] and evs[0]["details"]["obstacle"]["kind"] == "ground"
    assert evs[0]["details"]["judged_on"] == "estimate"


def test_sih_truth_places_the_first_sample_at_the_start_and_converts_frames():
    from seal_sim.core.sih_truth import SihTruth, sih_truth_url

    assert sih_truth_url("udpin:127.0.0.1:14543") == "udpin:127.0.0.1:19413"
    assert sih_truth_url("udpin:127.0.0.1:15000") is None and sih_truth_url("serial:/dev/ttyACM0:921600") is None
    tr = SihTruth("udpin:127.0.0.1:19419", [1.5, 0.0, 0.0])  # not opened: conversion only
    mav = M.MAVLink(None, 1, 1)
    lat0, lon0 = 454671160, -737578370
    m0 = mav.hil_state_quaternion_encode(0, [1, 0, 0, 0], 0, 0, 0, lat0, lon0, 32339, 0, 0, 0, 0, 0, 0, 0, 0)
    s0 = tr.convert(m0, 0.0)
    assert np.allclose(s0.p, [1.5, 0.0, 0.0]) and s0.tilt_deg == pytest.approx(0.0)
    # 1 m north (ENU +y), 2 m up, moving east at 1 m/s, rolled 90 deg about the body x axis
    dlat = int(round(math.degrees(1.0 / 6_371_000.0) * 1e7))
    q_roll = [math.cos(math.pi / 4), math.sin(math.pi / 4), 0.0, 0.0]
    m1 = mav.hil_state_quaternion_encode(0, q_roll, 0, 0, 0, lat0 + dlat, lon0, 32339 + 2000, 0, 100, 0, 0, 0, 0, 0, 0)
    s1 = tr.convert(m1, 1.0)
    assert np.allclose(s1.p, [1.5, 1.0, 2.0], atol=0.02) and np.allclose(s1.v, [1.0, 0.0, 0.0])
    assert s1.tilt_deg == pytest.approx(90.0, abs=1e-6)
