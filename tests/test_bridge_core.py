"""MAVLink bridge core vs the PX4-like endpoint, in one process over loopback UDP, lock-stepped on a virtual clock.

A test-side hold controller (the endpoint's own, seal_sim.core.px4_control) stands in for the NMPC: it
reads the bridge's ENU/FLU odometry and gives thrust [N] + FLU rates to the bridge, which sends FRD
rates and normalised thrust to the endpoint, which converts back. A sign error anywhere in that chain
flips the vehicle, so the flight tests also test the frames end to end.
"""
import json
import math
import socket

import numpy as np
import pytest
from seal_controller.core.mavlink_bridge import (
    ATTITUDE_IGNORE,
    MavlinkBridge,
    TimeMapper,
    load_bridge_config,
    px4_mode_name,
    thrust_to_throttle,
)
from seal_controller.core.mavlink_bridge import throttle_to_thrust as bridge_inverse
from seal_msgs_py.mavlink_link import load_signing_key, mavlink2, parse_url
from seal_msgs_py.types import Command, State
from seal_msgs_py.vehicle import load_vehicle
from seal_sim.core.plant import Plant, load_plant_params
from seal_sim.core.px4_control import HoldGains, hold_command, throttle_to_thrust
from seal_sim.core.px4_endpoint import MODES, Px4Endpoint, custom_mode, load_endpoint_config, make_endpoint

from seal_msgs_py import frames

VP = load_vehicle()


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Rig:
    """Endpoint + bridge on a fresh loopback port, stepped together every 10 ms of virtual time."""

    def __init__(self, ep_over=None, br_over=None, scenario=""):
        port = free_port()
        ep_cfg = load_endpoint_config(overrides={"url": f"udpout:127.0.0.1:{port}", "rate_hz": 100.0, **(ep_over or {})})
        pp = load_plant_params()
        self.ep = make_endpoint(ep_cfg, scenario) if scenario else Px4Endpoint(ep_cfg, Plant(pp), pp.vehicle)
        self.br = MavlinkBridge(load_bridge_config(overrides={"url": f"udpin:127.0.0.1:{port}", **(br_over or {})}), VP)
        self.br.open()
        self.ep.open()
        self.t = 0.0
        self.events: list[tuple[float, str]] = []
        self.odom: State | None = None
        self.goal = None
        self.control = False
        self.link_cut = False  # True: every frame in both directions is lost (both sides keep running)

    def run(self, seconds: float, until=None) -> bool:
        for _ in range(int(round(seconds / 0.01))):
            self.t = round(self.t + 0.01, 6)
            if self.link_cut:
                self.ep.link.poll()
            self.ep.update(self.t)
            if self.link_cut:
                self.br.link.poll()
            out = self.br.update(self.t)
            self.events += [(self.t, e) for e in out.events]
            if out.odometry:
                self.odom = out.odometry[-1]
            if out.takeoff:
                self.goal = self.odom.p + np.array([0.0, 0.0, 1.5])
                self.br.takeoff_reference_sent()  # what the node does once it published the reference
            if self.control and self.goal is not None and self.odom is not None:
                self.br.set_command(hold_command(self.odom, self.goal, np.zeros(3), 0.0, VP, HoldGains(), self.t), self.t)
            if until is not None and until():
                return True
        return until is None

    def text(self) -> str:
        return "\n".join(f"{t:7.2f} {e}" for t, e in self.events)

    def close(self):
        self.br.close()
        self.ep.close()

    def fly_to_hover(self):
        assert self.run(2.0, lambda: self.br.link_ok), "no link"
        ok, msg = self.br.request_takeoff(self.t)
        assert ok, msg
        self.control = True
        assert self.run(10.0, lambda: self.br.phase == "offboard" and self.goal is not None), self.text()
        assert self.run(8.0, lambda: abs(self.ep.plant.state.p[2] - 1.5) < 0.1 and np.linalg.norm(self.ep.plant.state.v) < 0.1), \
            self.text()


@pytest.fixture
def rig_factory():
    rigs = []

    def make(**kw):
        r = Rig(**kw)
        rigs.append(r)
        return r

    yield make
    for r in rigs:
        r.close()


# --------------------------------------------------------------------------- pure functions
def test_thrust_mapping_is_px4_linear_model_and_clamped():
    h = VP.hover_throttle
    assert thrust_to_throttle(VP.hover_thrust, VP, h) == pytest.approx(h)
    assert thrust_to_throttle(0.5 * VP.hover_thrust, VP, h) == pytest.approx(0.5 * h)
    assert thrust_to_throttle(0.0, VP, h) == pytest.approx(VP.thrust_min * h / VP.hover_thrust)  # clamped to thrust_min
    assert thrust_to_throttle(1e3, VP, h) == 1.0
    for T in np.linspace(VP.thrust_min, VP.hover_thrust / h, 9):  # the unclamped range: both inverses agree
        u = thrust_to_throttle(T, VP, h)
        assert throttle_to_thrust(u, VP, h) == pytest.approx(T) == bridge_inverse(u, VP, h)
    with pytest.raises(ValueError):
        thrust_to_throttle(math.nan, VP, h)
    with pytest.raises(ValueError):
        thrust_to_throttle(10.0, VP, 1.2)


def test_custom_mode_decoding_matches_px4_layout():
    assert custom_mode(6) == 6 << 16 and (custom_mode(6) >> 16) & 0xFF == 6
    assert px4_mode_name(custom_mode(*MODES["AUTO.LOITER"])) == "AUTO.LOITER"
    assert px4_mode_name(custom_mode(*MODES["AUTO.LAND"])) == "AUTO.LAND"
    assert px4_mode_name(custom_mode(*MODES["OFFBOARD"])) == "OFFBOARD"
    assert px4_mode_name(393216) == "OFFBOARD"  # the value PX4 SITL really sends in OFFBOARD


def test_time_mapper_finds_the_least_delayed_offset_and_resets_on_reboot():
    rng = np.random.default_rng(3)
    tm = TimeMapper()
    offset = 1000.0
    errs = []
    for k in range(300):
        t_px4 = 0.02 * k
        mapped = tm.map(t_px4, t_px4 + offset + 0.001 + rng.exponential(0.005))
        errs.append(mapped - (t_px4 + offset))
    # within a few ms of the true offset (the leak allows up to 5 % skew: <= 1 ms rise per 20 ms sample)
    assert np.median(np.abs(errs[100:])) < 5e-3 and max(np.abs(errs[100:])) < 12e-3
    m2 = tm.map(0.1, 5000.0)  # PX4 rebooted: its clock restarted
    assert tm.resets == 1 and m2 == pytest.approx(5000.0)


@pytest.mark.parametrize("skew", [-0.03, 0.0, 0.02, 0.04])
def test_time_mapper_follows_a_skewed_remote_clock(skew):
    """PX4 SITL's clock ran 2 % slow against wall time: the mapped stamp must stay within a few ms of
    the true instant (a windowed minimum lagged by skew x window, 40 ms), and never go backwards."""
    rng = np.random.default_rng(7)
    tm = TimeMapper()
    errs, last = [], -np.inf
    for k in range(2000):  # 100 Hz for 20 s
        t_true = 0.01 * k  # local time of the measurement
        t_px4 = t_true * (1.0 - skew)  # the remote clock runs at (1 - skew)
        mapped = tm.map(t_px4, t_true + 0.001 + rng.exponential(0.004))
        assert mapped >= last
        last = mapped
        if k > 200:
            errs.append(mapped - t_true)
    errs = np.abs(errs)
    assert np.percentile(errs, 50) < 0.004 and errs.max() < 0.010


def test_url_parsing_and_localhost_default():
    assert parse_url("udpin:127.0.0.1:14540").kind == "udpin"
    u = parse_url("/dev/ttyACM0:921600")
    assert (u.kind, u.device, u.baud) == ("serial", "/dev/ttyACM0", 921600)
    assert parse_url("serial:/dev/ttyUSB1:57600").baud == 57600
    with pytest.raises(ValueError, match="loopback"):
        parse_url("udpin:0.0.0.0:14540")
    assert parse_url("udpin:0.0.0.0:14540", allow_remote=True).host == "0.0.0.0"
    for bad in ("", "udp:1.2.3", "udpin:127.0.0.1:0", "serial:/dev/x", "ftp:127.0.0.1:5"):
        with pytest.raises(ValueError):
            parse_url(bad)


def test_signing_key_sources(tmp_path, monkeypatch):
    assert load_signing_key() is None
    hexkey = "ab" * 32
    (tmp_path / "k.hex").write_text(hexkey + "\n")
    assert load_signing_key(str(tmp_path / "k.hex")) == bytes.fromhex(hexkey)
    raw = bytes(range(32))
    (tmp_path / "k.bin").write_bytes(raw)
    assert load_signing_key(str(tmp_path / "k.bin")) == raw
    monkeypatch.setenv("SEAL_TEST_KEY", "correct horse battery staple")
    k = load_signing_key(key_env="SEAL_TEST_KEY")
    assert len(k) == 32 and k == load_signing_key(key_env="SEAL_TEST_KEY")
    with pytest.raises(ValueError) as e:
        load_signing_key(key_env="SEAL_TEST_KEY_UNSET")
    assert "SEAL_TEST_KEY_UNSET" in str(e.value)
    with pytest.raises(ValueError):
        load_signing_key(str(tmp_path / "missing"))


# --------------------------------------------------------------------------- frames over the wire
def test_odometry_frames_round_trip_over_mavlink(rig_factory):
    """Random ENU/FLU states -> endpoint (NED/FRD ODOMETRY) -> bridge -> the same ENU/FLU state."""
    r = rig_factory(br_over={"telemetry_rate_hz": 0.0, "ground_anchor": False})
    assert r.run(2.0, lambda: r.br.link_ok)
    rng = np.random.default_rng(7)
    for src in ("odometry", "local_position_ned"):
        for _ in range(5):
            s = State.from_euler(rng.uniform(-5, 5, 3) + [0, 0, 10], rng.uniform(-2, 2, 3),
                                 rng.uniform([-0.6, -0.6, -3], [0.6, 0.6, 3]), w=rng.uniform(-1, 1, 3))
            r.ep.plant.reset(s)
            r.ep._send("attitude_quaternion")
            r.ep._send(src)
            r.br._last_odom_rx = -math.inf  # let LOCAL_POSITION_NED through right after ODOMETRY
            out = r.br.update(r.t)
            assert out.odometry, src
            got = out.odometry[-1]
            assert np.allclose(got.p, s.p, atol=1e-5) and np.allclose(got.v, s.v, atol=1e-5), src
            assert np.allclose(got.w, s.w, atol=1e-6) and abs(abs(got.q @ s.q) - 1) < 1e-6, src


def test_hand_worked_frames_north_facing_vehicle(rig_factory):
    """ENU yaw +90 deg (nose north) is PX4 yaw 0; FLU rates (p, q, r) go out as FRD (p, -q, -r)."""
    R_nf = frames.rot_enu_flu_to_ned_frd(State.from_euler([1.0, 2.0, 3.0], [0.0, 1.0, 0.0], [0.0, 0.0, math.pi / 2]).R)
    e = frames.rot_to_euler(R_nf)
    assert np.allclose(e, [0, 0, 0], atol=1e-9)  # level, heading north
    assert np.allclose(frames.enu_to_ned([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0])
    r = rig_factory()
    r.fly_to_hover()  # commands reach PX4 only while the vehicle is active (armed in offboard, airborne)
    r.control = False
    r.br.set_command(Command(thrust=VP.hover_thrust, rates=[0.1, 0.2, 0.3]), r.t)
    r.run(0.05)
    sp = r.ep.setpoint
    assert sp["type_mask"] == ATTITUDE_IGNORE and np.allclose(sp["rates_frd"], [0.1, -0.2, -0.3])
    assert sp["thrust"] == pytest.approx(VP.hover_throttle)


# --------------------------------------------------------------------------- offboard sequence and failsafes
def test_takeoff_sequence_streams_first_then_offboard_then_arm_and_hovers(rig_factory):
    r = rig_factory()
    r.fly_to_hover()
    ev = r.text()
    i_off, i_arm, i_to = ev.index("OFFBOARD confirmed"), ev.index("armed in OFFBOARD"), ev.index("take-off:")
    assert i_off < i_arm < i_to, ev
    assert r.ep.mode == MODES["OFFBOARD"] and r.ep.armed and r.br.phase == "offboard"
    # the OFFBOARD request came after > 1 s of streaming (the endpoint saw >= 1.2 s * 50 Hz setpoints first)
    t_off = next(t for t, e in r.events if "OFFBOARD confirmed" in e)
    assert t_off >= 1.2
    n0 = r.ep.setpoint_count
    r.run(2.0)
    assert 195 <= r.ep.setpoint_count - n0 <= 205  # every 100 Hz command forwarded at once (forward_immediately)
    st = r.br.status(r.t)
    json.dumps(st)
    assert st["link"] == "ok" and st["armed"] and st["mode"] == "OFFBOARD" and st["landed_state"] == "in_air"
    assert abs(r.odom.p[2] - r.ep.plant.state.p[2]) < 0.05  # the bridge's odometry is the vehicle's


def test_stale_commands_level_through_rates_then_request_hold(rig_factory):
    """The controller dies with the vehicle banked 20 deg and its last command rolling on: the bridge stays in
    body-rate mode (PX4 v1.14 would run the last rate setpoint for ~0.4 s while switching to attitude setpoints)
    and levels it through rates at hover / cos(tilt) thrust, then asks for Hold."""
    r = rig_factory(br_over={"hover_hold_time": 1.0, "safe_mode": "hold"})
    r.fly_to_hover()
    z0 = r.ep.plant.state.p[2]
    r.control = False  # the controller dies after a last command: roll right at 1 rad/s
    s = r.ep.plant.state
    r.ep.plant.reset(State.from_euler(s.p, s.v, [math.radians(20.0), 0.0, 0.3]))
    r.br.set_command(Command(thrust=VP.hover_thrust, rates=[1.0, 0.0, 0.0]), r.t)
    n0 = r.ep.setpoint_count
    assert r.run(0.6, lambda: "levelling through body rates" in r.text()), r.text()
    n1 = r.ep.setpoint_count
    r.run(0.4)
    assert 19 <= r.ep.setpoint_count - n1 <= 21 and r.ep.setpoint_count - n0 >= 25  # the 50 Hz stream goes on
    sp = r.ep.setpoint
    assert sp["type_mask"] == ATTITUDE_IGNORE and r.ep.mode == MODES["OFFBOARD"]  # still body rates
    assert sp["thrust"] >= VP.hover_throttle - 1e-6
    r.run(0.5)
    assert np.all(np.abs(frames.quat_to_euler(r.ep.plant.state.q)[:2]) < math.radians(5.0))  # level ~1 s after the stop
    assert r.run(4.0, lambda: r.ep.mode == MODES["AUTO.LOITER"]), r.text()
    assert "requesting safe mode (hold)" in r.text() and r.br.phase == "safe_mode"
    r.run(2.0)
    assert r.ep.armed and abs(r.ep.plant.state.p[2] - z0) < 0.5  # held, not dropped


def test_stale_commands_with_land_safe_mode_lands_and_disarms(rig_factory):
    r = rig_factory(br_over={"safe_mode": "land"}, ep_over={"disarm_land": 1.0})
    r.fly_to_hover()
    r.control = False
    assert r.run(4.0, lambda: r.ep.mode == MODES["AUTO.LAND"]), r.text()
    assert r.run(8.0, lambda: not r.ep.armed), r.text()
    assert r.run(1.5, lambda: not r.br.armed)  # the next heartbeat tells the bridge
    assert r.br.phase == "idle" and not r.ep.plant.crashed and "vehicle disarmed" in r.text()


def test_heartbeat_loss_link_lost_no_commands_then_recovery(rig_factory):
    r = rig_factory(br_over={"link_timeout": 1.5})
    r.fly_to_hover()
    n_cmd = r.br.counters["commands"]
    r.link_cut = True
    assert r.run(2.5, lambda: r.br.status(r.t)["link"] == "lost")
    assert r.br.phase == "link_lost" and "link lost" in r.text()
    ok, msg = r.br.request_arm(r.t)
    assert not ok and "no link" in msg
    r.run(2.0)
    assert r.br.counters["commands"] == n_cmd  # no arm/mode commands while the link is down
    assert r.br.counters["setpoints"] > 0
    r.link_cut = False
    assert r.run(3.0, lambda: r.br.link_ok)
    # the outage outlasted COM_OF_LOSS_T: PX4 (the endpoint) went to Hold; the bridge re-derives its phase
    # from the heartbeat instead of assuming it is still in control
    assert r.run(2.0, lambda: r.br.mode_name == "AUTO.LOITER")
    assert r.br.phase == "idle" and r.br.armed and r.br.counters["link_losses"] == 1
    ok, msg = r.br.request_arm(r.t)  # the operator takes control again: OFFBOARD re-entry, already armed
    assert ok, msg
    assert r.run(5.0, lambda: r.br.phase == "offboard"), r.text()
    assert r.ep.mode == MODES["OFFBOARD"] and abs(r.ep.plant.state.p[2] - 1.5) < 0.3


def test_arm_refused_by_prearm_check_is_a_clear_error(rig_factory):
    r = rig_factory(ep_over={"prearm_failure": "Accel #0 uncalibrated"}, br_over={"busy_retry_window": 3.0})
    assert r.run(3.0, lambda: r.br.link_ok and r.br.prearm_ok is not None)
    assert r.br.prearm_ok is False
    ok, _ = r.br.request_arm(r.t)
    assert ok
    t_req = r.t
    assert r.run(8.0, lambda: "arm refused" in r.text()), r.text()
    assert r.t - t_req >= 2.0  # retried while PX4 said "temporarily" (window 3 s), then refused
    assert "PX4 busy" in r.text()
    assert "warning: PX4 reports failing pre-arm checks" in r.text()  # said before trying
    line = next(e for _, e in r.events if "arm refused" in e)
    assert "arm refused: TEMPORARILY_REJECTED" in line and "Preflight Fail: Accel #0 uncalibrated" in line
    assert not r.ep.armed and not r.br.armed and r.br.phase == "idle" and r.br.pending is None
    assert "Accel #0" in r.br.status(r.t)["last_error"]


def test_takeoff_not_started_before_auto_disarm_makes_the_bridge_disarm(rig_factory):
    r = rig_factory(br_over={"takeoff_timeout": 2.0})
    assert r.run(2.0, lambda: r.br.link_ok)
    r.br.request_takeoff(r.t)  # but no controller sends /seal/cmd
    assert r.run(8.0, lambda: r.br.phase == "offboard")
    assert r.run(5.0, lambda: not r.ep.armed), r.text()
    assert "take-off did not start" in r.text()


def _frame(msg_builder) -> bytes:
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    return bytes(msg_builder(mav).pack(mav))


def test_garbage_bad_crc_and_nan_telemetry_are_counted_and_ignored(rig_factory):
    r = rig_factory()
    r.fly_to_hover()
    port = r.br.link.url.port
    rng = np.random.default_rng(1)
    hb = _frame(lambda m: m.heartbeat_encode(2, 12, 129, custom_mode(*MODES["AUTO.LAND"]), 4))
    bad_crc = bytearray(hb)
    bad_crc[-1] ^= 0xFF
    nan_odom = _frame(lambda m: m.odometry_encode(0, 1, 12, math.nan, 0, 0, [1, 0, 0, 0], 0, 0, 0, 0, 0, 0,
                                                  [math.nan] * 21, [math.nan] * 21))
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:  # a stranger's port: dropped unparsed
        for _ in range(20):
            s.sendto(rng.integers(0, 256, int(rng.integers(1, 300)), dtype=np.uint8).tobytes(), ("127.0.0.1", port))
            s.sendto(bytes(bad_crc), ("127.0.0.1", port))
            s.sendto(nan_odom, ("127.0.0.1", port))
            r.run(0.05)
    assert r.br.link.rx_foreign >= 60 and r.br.link.peer_changes == 0
    for _ in range(20):  # the same from the vehicle's own address: parsed, counted, ignored
        r.ep.link.send_raw(rng.integers(0, 256, int(rng.integers(1, 300)), dtype=np.uint8).tobytes())
        r.ep.link.send_raw(bytes(bad_crc))
        r.ep.link.send_raw(nan_odom)
        r.run(0.05)
    st = r.br.status(r.t)
    assert st["counters"]["rx_bad_data"] >= 20 and st["counters"]["invalid"] >= 20
    assert r.br.mode_name == "OFFBOARD"  # the corrupted AUTO.LAND heartbeat was not believed
    assert np.all(np.isfinite(r.odom.p)) and st["link"] == "ok"
    # the endpoint ignores garbage too
    r.br.link.send_raw(rng.integers(0, 256, 200, dtype=np.uint8).tobytes())
    r.run(1.0)
    assert r.ep.counters["bad_data"] >= 1 and r.ep.mode == MODES["OFFBOARD"]
    assert abs(r.ep.plant.state.p[2] - 1.5) < 0.2


def test_udp_link_locks_onto_the_vehicle_and_ignores_many_source_ports(rig_factory):
    """1-byte datagrams and valid heartbeats from 300 other source ports (3000 datagrams in 1 s): the bridge keeps one peer (the vehicle),
    sends nothing to the strangers and its setpoint stream keeps its rate (pymavlink's UDP server would have
    kept every address and sent every frame to all of them)."""
    r = rig_factory()
    r.fly_to_hover()
    port = r.br.link.url.port
    hb = _frame(lambda m: m.heartbeat_encode(2, 12, 129, custom_mode(*MODES["AUTO.LAND"]), 4))
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(300)]
    try:
        for sk in socks:
            sk.setblocking(False)
        n0, tx0 = r.ep.setpoint_count, r.br.link.tx_messages
        for k in range(100):  # 1 s: 30 strangers per 10 ms tick, each from a new port (300 sockets x 10 rounds)
            for sk in socks[(k % 10) * 30:(k % 10) * 30 + 30]:
                sk.sendto(b"\x00" if k % 2 else hb, ("127.0.0.1", port))
            r.run(0.01)
        got = 0
        for sk in socks:  # nothing came back to any stranger
            try:
                while sk.recv(4096):
                    got += 1
            except BlockingIOError:
                pass
        assert got == 0
        assert r.br.link.peer_changes == 0 and r.br.link.rx_foreign >= 3000
        assert r.ep.setpoint_count - n0 >= 95  # the 100 Hz command stream was not thinned
        assert r.br.link.tx_messages - tx0 < 200 and r.br.mode_name == "OFFBOARD"
        assert abs(r.ep.plant.state.p[2] - 1.5) < 0.2
    finally:
        for sk in socks:
            sk.close()


def test_signing_right_key_works_wrong_key_and_unsigned_are_rejected(rig_factory, tmp_path, monkeypatch):
    key_file = tmp_path / "key"
    key_file.write_text("11" * 32)
    monkeypatch.setenv("SEAL_WRONG_KEY", "a different passphrase")
    good = rig_factory(ep_over={"signing_key_file": str(key_file)}, br_over={"signing_key_file": str(key_file)})
    assert good.run(2.0, lambda: good.br.link_ok)
    good.run(0.5)
    assert good.ep.setpoint_count > 0 and good.ep.link.rx_bad_signature == 0 and good.br.link.rx_bad_signature == 0
    st = json.dumps(good.br.status(good.t))
    assert '"signing": true' in st and "11" * 8 not in st  # the key never shows in the status

    wrong = rig_factory(ep_over={"signing_key_file": str(key_file)}, br_over={"signing_key_env": "SEAL_WRONG_KEY"})
    assert not wrong.run(3.0, lambda: wrong.br.link_ok)
    assert wrong.br.link.rx_bad_signature > 0
    assert wrong.br.link.peer is None  # no authenticated frame: no peer, nothing sent to the stranger
    assert wrong.ep.setpoint_count == 0 and not wrong.br.request_arm(wrong.t)[0]

    unsigned = rig_factory(br_over={"signing_key_file": str(key_file)})
    assert not unsigned.run(2.0, lambda: unsigned.br.link_ok)
    assert unsigned.br.link.rx_bad_signature > 0


def test_takeoff_reference_climbs_smoothly_and_holds():
    from seal_controller.core.mavlink_bridge import takeoff_reference

    s = State.from_euler([1.0, -2.0, 0.1], [0, 0, 0], [0.0, 0.0, 0.7])
    goal, traj = takeoff_reference(s, 1.5, 100.0)
    assert np.allclose(goal, [1.0, -2.0, 1.6])
    ts = np.linspace(100.0, traj.t_end, 400)
    v = traj.velocity(ts)
    assert np.allclose(traj.position(100.0), s.p) and np.allclose(traj.position(traj.t_end), goal)
    assert v[:, 2].max() <= 0.75 + 1e-6 and v[:, 2].min() >= -1e-9 and np.allclose(v[:, :2], 0.0)
    assert np.allclose(traj.yaw_at(ts), 0.7)


def test_diagnostic_summary_levels():
    from seal_controller.core.mavlink_bridge import diagnostic_summary

    br = MavlinkBridge(load_bridge_config(overrides={"url": f"udpin:127.0.0.1:{free_port()}"}), VP)
    lvl, msg, fields = diagnostic_summary(br.status(0.0))
    assert lvl == 2 and "link none" in msg and all(isinstance(v, str) for v in fields.values())
    br.link_ok, br.prearm_ok = True, False
    assert diagnostic_summary(br.status(0.0))[0] == 1


def test_world_offset_puts_px4_local_positions_into_the_map_frame(rig_factory):
    """PX4 (and the endpoint) put the local origin where the vehicle boots; world_offset = that point in the map."""
    r = rig_factory(scenario="default", br_over={"world_offset": [1.5, 0.0, 0.0]})  # the default scenario's start
    assert r.run(2.0, lambda: r.br.link_ok and r.odom is not None)
    assert np.allclose(r.odom.p, [1.5, 0.0, 0.0], atol=0.02)
    assert np.allclose(r.ep.plant.state.p, [1.5, 0.0, 0.0], atol=0.02)  # the simulator's world position
    r2 = rig_factory(ep_over={"local_origin_at_start": False, "start": [2.0, 1.0, 0.0]}, br_over={"ground_anchor": False})
    assert r2.run(2.0, lambda: r2.br.link_ok and r2.odom is not None)
    assert np.allclose(r2.odom.p, [2.0, 1.0, 0.0], atol=0.02)  # local origin at the world origin: no offset


def test_auto_arm_once_commands_flow(rig_factory):
    r = rig_factory(br_over={"auto_arm": True})
    assert r.run(2.0, lambda: r.br.link_ok)
    r.run(1.0)
    assert r.br.phase == "idle"  # no commands yet: no arming
    r.goal = r.odom.p + np.array([0.0, 0.0, 1.0])
    r.control = True
    assert r.run(6.0, lambda: r.br.phase == "offboard" and r.ep.armed), r.text()
    assert "auto_arm" in r.text()
    assert r.run(6.0, lambda: r.ep.plant.state.p[2] > 0.9)


def test_transport_error_closes_the_link_and_it_is_reopened(rig_factory):
    r = rig_factory(br_over={"reconnect_period": 0.5})
    assert r.run(2.0, lambda: r.br.link_ok)

    class Broken:  # a transport whose reads fail, like an unplugged USB serial port
        def recv(self, n):
            raise OSError(5, "Input/output error")

        def close(self):
            pass

    r.br.link.conn.close()
    r.br.link.conn = Broken()
    r.run(0.05)
    assert not r.br.link.is_open and "transport error" in r.text()
    assert r.run(2.0, lambda: r.br.link.is_open) and "link open" in r.text().split("transport error")[-1]
    assert r.run(3.0, lambda: r.br.link_ok and r.br.status(r.t)["heartbeat_age"] < 1.5)


def test_takeoff_check_never_disarms_without_a_landed_state(rig_factory):
    """A vehicle that sends no EXTENDED_SYS_STATE: the bridge cannot tell ground from air, so it must not disarm."""
    r = rig_factory(br_over={"takeoff_timeout": 1.0})
    send = r.ep._send
    r.ep._send = lambda name, snap=None: None if name == "extended_sys_state" else send(name, snap)
    assert r.run(2.0, lambda: r.br.link_ok)
    assert r.br.landed_state == 0
    r.br.request_takeoff(r.t)
    assert r.run(8.0, lambda: r.br.phase == "offboard")
    r.run(3.0)
    assert r.ep.armed and "take-off check skipped" in r.text() and "disarming" not in r.text()


def test_takeoff_request_while_already_armed_in_offboard_signals_takeoff(rig_factory):
    """Requests come from ROS callbacks between updates: their events and the take-off signal must not be lost."""
    r = rig_factory()
    r.fly_to_hover()
    r.goal = None
    ok, msg = r.br.request_takeoff(r.t)
    assert ok and "already armed" in msg
    r.run(0.02)
    assert r.goal is not None  # the take-off signal reached the node side


def test_px4_sih_imperfections_ground_anchor_early_in_air_and_rate_mode_fallback(rig_factory):
    """The endpoint with PX4 v1.14 SIH's imperfections (estimate offset and drift on the ground, velocity estimate
    reading 0.3 m/s on the ground, in_air reported while standing, 0.4 s rate -> attitude switch): the bridge's
    odometry starts at world_offset, it does not call a standing vehicle airborne, and its stale-command fallback
    stays in body-rate mode (the switch PX4 would fly blind through never happens)."""
    from seal_sim.core.px4_endpoint import PX4_SIH_IMPERFECTIONS

    r = rig_factory(ep_over={"realism": "px4_sih"}, br_over={"world_offset": [1.0, 2.0, 0.0]})
    assert r.run(3.0, lambda: r.br.link_ok and r.odom is not None), r.text()
    r.run(1.0)
    assert np.allclose(r.odom.p, [1.0, 2.0, 0.0], atol=0.01)  # PX4's estimate is 0.7 m off; the anchor hides it
    # ... and the 0.3 m/s velocity PX4 reports while standing is pulled onto the standing position's derivative
    assert np.linalg.norm(r.odom.v) < 0.1 and np.linalg.norm(r.br._vel.bias) > 0.2
    assert r.ep.setpoint["thrust"] == 0.0 and np.allclose(r.ep.setpoint["rates_frd"], 0.0)  # idle while disarmed
    assert r.br.vehicle_status(r.t).active is False
    assert r.br.request_takeoff(r.t)[0]
    assert r.run(6.0, lambda: r.br.phase == "offboard" and r.goal is not None), r.text()
    assert r.br.active and not r.br.airborne
    for _ in range(30):  # 0.3 s at 0.8 m g: the vehicle stands, PX4 says in_air
        r.br.set_command(Command(thrust=0.8 * VP.hover_thrust), r.t)
        r.run(0.01)
    assert r.ep.plant.landed and r.br.landed_state == mavlink2.MAV_LANDED_STATE_IN_AIR
    assert not r.br.airborne and not r.br.vehicle_status(r.t).airborne  # not until it rose liftoff_height
    r.control = True
    assert r.run(8.0, lambda: r.ep.plant.state.p[2] > 1.3), r.text()
    assert r.br.airborne and r.br.vehicle_status(r.t).airborne
    assert abs(r.odom.p[2] - r.ep.plant.state.p[2] - PX4_SIH_IMPERFECTIONS["air_height_error"]) < 0.05
    r.control = False  # the controller stops: levelling in body-rate mode, no attitude setpoint ever
    assert r.run(1.0, lambda: "levelling through body rates" in r.text())
    r.run(0.5)
    assert r.ep.setpoint["type_mask"] & ATTITUDE_IGNORE and r.ep._rate_hold is None


def test_endpoint_runs_the_last_rate_setpoint_through_a_rate_to_attitude_switch():
    """PX4 v1.14: a switch from body-rate to attitude setpoints leaves the last rate setpoint in force ~0.4 s."""
    cfg = load_endpoint_config(overrides={"url": f"udpout:127.0.0.1:{free_port()}", "realism": "px4_sih"})
    pp = load_plant_params()
    ep = Px4Endpoint(cfg, Plant(pp), pp.vehicle)
    ep.mode, ep.armed = MODES["OFFBOARD"], True
    mav = mavlink2.MAVLink(None, 1, 191)
    ep._on_attitude_target(mav.set_attitude_target_encode(0, 1, 1, ATTITUDE_IGNORE, [1, 0, 0, 0], 2.0, 0.0, 0.0, 0.5))
    assert ep._control().rates[0] == pytest.approx(2.0)
    ep._on_attitude_target(mav.set_attitude_target_encode(0, 1, 1, 0, [1, 0, 0, 0], 0.0, 0.0, 0.0, 0.5))
    assert ep._control().rates[0] == pytest.approx(2.0)  # still the old rate setpoint
    ep.t += 0.41
    assert ep._control().rates[0] != pytest.approx(2.0)  # attitude control from now on
    ep.close()


def test_a_restarted_bridge_never_sends_low_thrust_to_a_flying_vehicle(rig_factory):
    """The bridge process dies in flight and a new one starts (``--respawn``): it sends nothing before PX4's first
    heartbeat, then treats the armed vehicle of unknown landed state as flying (level setpoints at hover thrust or
    the controller's commands), waits for PX4's home before publishing odometry, and the vehicle keeps its height."""
    r = rig_factory()
    r.fly_to_hover()
    z0 = r.ep.plant.state.p[2]
    cfg = r.br.cfg
    r.br.close()
    r.br = MavlinkBridge(cfg, VP)
    r.br.open()
    r.odom = None  # the test's hold controller only acts on the new bridge's odometry
    thrusts, n, zmin = [], r.ep.setpoint_count, z0
    for _ in range(300):
        r.run(0.01)
        if r.ep.setpoint_count != n:
            n = r.ep.setpoint_count
            thrusts.append(r.ep.setpoint["thrust"])
        zmin = min(zmin, r.ep.plant.state.p[2])
    assert r.br.link_ok and r.br.anchor_source == "home" and r.odom is not None, r.text()
    assert thrusts and min(thrusts) >= 0.8 * VP.hover_throttle, min(thrusts)  # never idle / zero thrust in the air
    assert z0 - zmin < 0.3 and not r.ep.plant.crashed
    assert abs(r.odom.p[2] - r.ep.plant.state.p[2]) < 0.2  # heights from PX4's home: still above the same ground


def test_arm_rejected_while_px4_settles_is_retried_until_it_arms(rig_factory):
    """Real PX4 SIH answered the first arm of a flight TEMPORARILY_REJECTED ('Preflight Fail: horizontal
    velocity unstable' while EKF2 settled): the bridge retries instead of failing the flight."""
    r = rig_factory(ep_over={"prearm_failure": "horizontal velocity unstable"})
    assert r.run(3.0, lambda: r.br.link_ok)
    ok, _ = r.br.request_arm(r.t)
    assert ok
    assert r.run(2.5, lambda: "PX4 busy" in r.text()), r.text()
    r.ep.cfg.prearm_failure = ""  # the estimator settled
    assert r.run(5.0, lambda: r.br.armed), r.text()
    assert "arm refused" not in r.text() and r.ep.armed
