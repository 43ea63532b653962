"""MAVLink bridge to PX4 offboard rate control: state machine + pymavlink I/O (no ROS).

The bridge turns the controller's commands (collective thrust [N] + body rates [rad/s, FLU]) into
PX4 ``SET_ATTITUDE_TARGET`` setpoints and PX4's telemetry into ENU/FLU :class:`State` samples.
The ROS node (``mavlink_bridge_node``) only converts messages and calls :class:`MavlinkBridge`.
Conventions and the full behaviour: ``seal_controller/README_mavlink.md``.

Setpoints (streamed at ``setpoint_rate_hz`` >= 50 Hz once PX4's first heartbeat was heard; nothing
is sent before: the bridge does not know yet whether the vehicle flies)
    * the vehicle is *active* (:attr:`MavlinkBridge.active`: armed, in OFFBOARD, and airborne or in
      the take-off the bridge started) and the command is fresh: ``type_mask = 128``
      (ATTITUDE_IGNORE), body rates FRD = ``flu_to_frd(rates)`` = (p, -q, -r), normalised thrust
      :func:`thrust_to_throttle`;
    * flying (armed, landed state not ``on_ground``; an unknown landed state counts as flying) but
      no fresh command (none for ``cmd_timeout``) or not active: a *levelling* body-rate setpoint
      (:func:`level_rates`: rates toward roll = pitch = 0 at the current heading, thrust = hover
      throttle / cos(tilt)). It stays in body-rate mode: PX4 v1.14 switching from rate to attitude
      setpoints stops taking the rates at once but enables its attitude controller only 0.35-0.45 s
      later, executing the last rate setpoint meanwhile. After ``hover_hold_time`` of stale commands
      in OFFBOARD the bridge asks PX4 for ``safe_mode`` (Hold = AUTO.LOITER, or Land) and reports it;
    * on the ground or disarmed: idle thrust ``idle_throttle``, zero rates.

Vehicle status (:meth:`MavlinkBridge.vehicle_status`, published by the node for the controller and
the observer, ``seal_msgs_py.vehicle_status``): armed, landed state (EXTENDED_SYS_STATE) and
``active``; while not active the controller sends idle commands and neither the NMPC nor the observer
integrates (a grounded vehicle cannot follow them: the estimates wind up).

Heights (``ground_anchor``, default on): PX4's local origin is where its estimator started, and its
height estimate on the ground is off by tens of centimetres and drifts. The bridge keeps the *ground
anchor* = the local position of the vehicle standing on the ground: while disarmed and landed, the
current estimate; from arming on, frozen. A bridge started with the vehicle already armed takes PX4's
HOME_POSITION. Published positions
are ``local - anchor + world_offset``: ``world_offset`` is the world ENU position of the ground point
the vehicle stands on before take-off, so heights are above the ground PX4 reported at arming. Take-off
goes to ``world_offset z + takeoff_altitude``. (PX4 v1.14 sets home when its estimator starts, not at
every arming, so the estimate at arming is the better ground; home serves only a bridge that starts
after arming, e.g. a respawned one.)

Thrust mapping (PX4's linear thrust model through ``MPC_THR_HOVER``)
    ``u = clamp(T * hover_throttle / (m g), 0, 1)``, T first clamped to the vehicle's
    [thrust_min, thrust_max]. With hover_throttle 0.5 and m g = 14.7 N, u = 1 is 29.4 N.

Offboard sequence (:meth:`MavlinkBridge.request_arm` / :meth:`request_takeoff`)
    wait for a PX4 HEARTBEAT -> stream setpoints for ``stream_before_offboard`` (> 1 s) ->
    ``DO_SET_MODE`` OFFBOARD, confirmed by COMMAND_ACK *and* the heartbeat's
    ``(custom_mode >> 16) & 0xFF == 6`` -> ``COMPONENT_ARM_DISARM`` confirmed by ACK and the
    heartbeat's SAFETY_ARMED flag -> "offboard": commands are forwarded. After a take-off request
    the vehicle must leave the ground within ``takeoff_timeout`` (below PX4's COM_DISARM_PRFLT),
    otherwise the bridge disarms and says why. :meth:`MavlinkBridge.request_land` asks for
    AUTO.LAND (``MAV_CMD_NAV_LAND``); PX4 disarms by itself after touch-down (``COM_DISARM_LAND``). Every refusal (ACK result != ACCEPTED, no ACK after
    ``command_retries``, heartbeat not confirming) is an event with the ACK result name and the
    STATUSTEXTs PX4 sent around it (e.g. "Preflight Fail: ..."); the sequence stops cleanly.

Telemetry
    ODOMETRY (preferred; velocity read in its ``child_frame_id``: BODY_FRD or LOCAL_NED) or
    LOCAL_POSITION_NED + the latest ATTITUDE_QUATERNION, converted with ``seal_msgs_py.frames``
    (NED->ENU, FRD->FLU). PX4 times (``time_usec``/``time_boot_ms``) are mapped to the caller's
    clock by :class:`TimeMapper` (offset = leaky minimum of the samples' offsets: follows clock skew).

Link supervision
    no PX4 heartbeat for ``link_timeout`` -> "link_lost": pending mode/arm commands are dropped and
    no new ones are sent (setpoints and our heartbeat continue, so PX4 sees us again at once);
    when heartbeats return, the phase is re-derived from the heartbeat. A transport error closes
    the link, which is reopened every ``reconnect_period``. Malformed frames (garbage, bad CRC,
    bad signature), messages from other systems, and non-finite telemetry are counted and ignored.

Parameters (``MPC_THR_HOVER``, ``px4_params``)
    With ``hover_throttle`` <= 0 (the default) the thrust mapping uses vehicle.yaml's value until PX4's
    ``MPC_THR_HOVER`` arrives (read at link-up), then PX4's. An explicit ``hover_throttle`` wins and a
    mismatch is reported. ``px4_params`` (a YAML file or a shipped set name, ``sitl`` / ``hardware``,
    in ``seal_controller/config/px4_params_<name>.yaml``) is written to PX4 with PARAM_SET at link-up
    (disarmed only) and each value is confirmed by PX4's PARAM_VALUE echo (an event per parameter).
"""
from __future__ import annotations

import math
import struct
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from seal_msgs_py.mavlink_link import MavlinkLink, load_signing_key
from seal_msgs_py.mavlink_link import mavlink2 as M
from seal_msgs_py.params import load_config, package_config, param
from seal_msgs_py.trajectory import Trajectory
from seal_msgs_py.types import Command, State
from seal_msgs_py.vehicle import VehicleParams
from seal_msgs_py.vehicle_status import VehicleStatus

from seal_msgs_py import frames

from .velocity_consistency import ConsistentVelocity

MAIN_AUTO, MAIN_OFFBOARD = 4, 6
SUB_LOITER, SUB_LAND = 3, 6
ATTITUDE_IGNORE = 128
MAIN_NAMES = {1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", 4: "AUTO", 5: "ACRO", 6: "OFFBOARD", 7: "STABILIZED",
              8: "RATTITUDE"}
AUTO_NAMES = {1: "READY", 2: "TAKEOFF", 3: "LOITER", 4: "MISSION", 5: "RTL", 6: "LAND", 7: "RTGS",
              8: "FOLLOW_TARGET", 9: "PRECLAND"}
RESULT_NAMES = {0: "ACCEPTED", 1: "TEMPORARILY_REJECTED", 2: "DENIED", 3: "UNSUPPORTED", 4: "FAILED",
                5: "IN_PROGRESS", 6: "CANCELLED"}
LANDED_NAMES = {0: "undefined", 1: "on_ground", 2: "in_air", 3: "takeoff", 4: "landing"}


def px4_mode_name(custom_mode: int) -> str:
    """'OFFBOARD', 'AUTO.LOITER', ... from a PX4 custom_mode word (main = byte 2, sub = byte 3)."""
    main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
    name = MAIN_NAMES.get(main, f"MAIN{main}")
    return f"{name}.{AUTO_NAMES.get(sub, sub)}" if main == MAIN_AUTO else name


def thrust_to_throttle(thrust: float, vp: VehicleParams, hover_throttle: float) -> float:
    """Normalised thrust 0..1 for PX4 from collective thrust [N] (see the module doc)."""
    if not math.isfinite(thrust):
        raise ValueError(f"thrust is not finite: {thrust}")
    if not 0.0 < hover_throttle < 1.0:
        raise ValueError(f"hover throttle must be in (0, 1), got {hover_throttle}")
    T = min(max(thrust, vp.thrust_min), vp.thrust_max)
    return float(min(max(T * hover_throttle / vp.hover_thrust, 0.0), 1.0))


def throttle_to_thrust(u: float, vp: VehicleParams, hover_throttle: float) -> float:
    """Inverse of :func:`thrust_to_throttle` on its unclamped range: T = u m g / hover_throttle [N]."""
    return float(u) * vp.hover_thrust / hover_throttle


def level_rates(q_enu_flu, gain: float = 3.0, rate_max: float = 1.5) -> np.ndarray:
    """Body rates [rad/s, FLU] (3,) that turn attitude ``q_enu_flu`` (x y z w) toward level at its heading.

    rates = 2 gain sign(w_e) vec(q_e), q_e = q^-1 * q_level (the error in the body frame), yaw rate 0,
    clipped to +-``rate_max``: a first-order return to level with time constant 1/gain [s].
    """
    q = frames.quat_normalize(np.asarray(q_enu_flu, float))
    yaw = float(frames.quat_to_euler(q)[2])
    qe = frames.quat_multiply(frames.quat_conjugate(q), frames.yaw_to_quat(yaw))
    w = 2.0 * gain * (1.0 if qe[3] >= 0.0 else -1.0) * qe[:3]
    w[2] = 0.0
    return np.clip(w, -rate_max, rate_max)


def level_throttle(q_enu_flu, hover_throttle: float, max_tilt_comp: float = 1.4) -> float:
    """Normalised thrust that holds height at attitude ``q_enu_flu``: hover / cos(tilt), at most x``max_tilt_comp``."""
    R = frames.quat_to_rot(np.asarray(q_enu_flu, float))
    c = float(R[2, 2])  # cos(tilt): body z . world z
    return float(min(hover_throttle / max(c, 1.0 / max_tilt_comp), 1.0))


def load_px4_params(spec: str) -> dict[str, int | float]:
    """PX4 parameters to write: ``spec`` is a shipped set name (``sitl``, ``hardware``:
    ``seal_controller/config/px4_params_<name>.yaml``) or a YAML file path ``{NAME: value}`` (an int
    value is sent as INT32, a float as REAL32). ValueError naming the file on anything else."""
    import yaml

    if "/" in spec or spec.endswith((".yaml", ".yml")):
        path = Path(spec)
        if not path.is_file():
            raise ValueError(f"px4_params: {path} is not a file")
    else:
        try:
            path = package_config("seal_controller", f"px4_params_{spec}.yaml")
        except ValueError:
            raise ValueError(f"px4_params: no shipped parameter set '{spec}' (sitl, hardware) and not a YAML file") from None
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except (OSError, yaml.YAMLError) as e:
        raise ValueError(f"px4_params: {path}: {e}") from None
    if not isinstance(data, dict):
        raise ValueError(f"px4_params: {path} must map PX4 parameter names to numbers")
    out: dict[str, int | float] = {}
    for k, v in data.items():
        if not isinstance(k, str) or not 0 < len(k) <= 16 or not k.replace("_", "").isalnum():
            raise ValueError(f"px4_params: {path}: {k!r} is not a PX4 parameter name (<= 16 characters)")
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ValueError(f"px4_params: {path}: {k} must be a finite number, got {v!r}")
        if isinstance(v, int) and not -2**31 <= v < 2**31:
            raise ValueError(f"px4_params: {path}: {k} = {v} does not fit an INT32")
        out[k.upper()] = v
    return out


def param_wire_value(v: int | float) -> tuple[float, int]:
    """(param_value, MAV_PARAM_TYPE) for PARAM_SET: PX4 encodes INT32 bytewise in the float field."""
    if isinstance(v, int):
        return struct.unpack("<f", struct.pack("<i", v))[0], M.MAV_PARAM_TYPE_INT32
    return float(v), M.MAV_PARAM_TYPE_REAL32


def param_from_wire(value: float, ptype: int) -> int | float:
    """Inverse of :func:`param_wire_value` for a PARAM_VALUE."""
    if ptype == M.MAV_PARAM_TYPE_INT32:
        return struct.unpack("<i", struct.pack("<f", value))[0]
    return float(value)


def takeoff_reference(s: State, height: float, now: float, climb_rate: float = 0.75, from_velocity: bool = False,
                      yaw: float | None = None):
    """Take-off reference ``height`` [m] above state s: (goal (3,) world ENU, Trajectory).

    The trajectory is a minimum-jerk climb (peak rate ``climb_rate`` [m/s], at least 2 s) at the
    current heading, then a 5 s hold at the goal, starting at ``now`` [s]. ``from_velocity``: start
    with the vehicle's vertical velocity (the re-timed reference at lift-off, when the vehicle is
    already climbing), else at rest. ``yaw`` [rad, ENU]: turn to this heading during the 5 s hold after
    the climb (the scenario's start heading, so the first plan does not begin with a large yaw turn;
    climbing and turning at once coupled into roll against real PX4), else keep the current one.
    """
    goal = s.p + np.array([0.0, 0.0, float(height)])
    yaw0 = float(s.euler[2])
    yaw1 = yaw0 if yaw is None or not math.isfinite(yaw) else yaw0 + math.remainder(float(yaw) - yaw0, 2 * math.pi)
    T = max(2.0, 1.875 * abs(height) / climb_rate)  # a quintic's peak rate is 1.875 h / T
    v = np.zeros((3, 3))
    if from_velocity:
        v[0, 2] = float(np.clip(s.v[2], -climb_rate, 2.0 * climb_rate))
    traj = Trajectory.from_hermite([now, now + T, now + T + 5.0], [s.p, goal, goal], v, np.zeros((3, 3)),
                                   yaw=[yaw0, yaw0, yaw1], yaw_rate=[0.0] * 3)
    return goal, traj


def diagnostic_summary(st: dict) -> tuple[int, str, dict]:
    """(level 0 OK / 1 WARN / 2 ERROR, message, flat str->str fields) of a :meth:`MavlinkBridge.status` dict."""
    level = 0 if st["link"] == "ok" else 2
    if level == 0 and (st["last_error"] or st["prearm_ok"] is False):
        level = 1
    msg = f"link {st['link']}, {st['phase']}, {st['mode']}, {'armed' if st['armed'] else 'disarmed'}"
    flat = {k: v for k, v in st.items() if k != "counters"} | st["counters"]
    return level, msg, {k: str(v) for k, v in flat.items()}


@dataclass(kw_only=True)
class BridgeConfig:
    """Configuration of the MAVLink bridge (``seal_controller/config/mavlink_bridge.yaml``)."""

    url: str = param("udpin:127.0.0.1:14540", doc="MAVLink connection URL (udpin/udpout/tcp/serial)")
    allow_remote: bool = param(False, doc="allow a non-loopback host in url")
    system_id: int = param(255, lo=1, hi=255, doc="our MAVLink system id")
    component_id: int = param(191, lo=0, hi=255, doc="our component id (191 = onboard computer)")
    target_system: int = param(0, lo=0, hi=255, doc="vehicle system id; 0 = the first PX4 heartbeat heard")
    target_component: int = param(1, lo=0, hi=255, doc="vehicle component id (1 = autopilot)")
    heartbeat_type: str = param("gcs", choices=("gcs", "onboard_controller"), doc="MAV_TYPE of our heartbeat")
    setpoint_rate_hz: float = param(50.0, unit="Hz", lo=50.0, hi=500.0, doc="SET_ATTITUDE_TARGET stream rate (floor)")
    forward_immediately: bool = param(True, doc="also send each new /seal/cmd at once (no extra hold of up to 1/rate)")
    heartbeat_rate_hz: float = param(1.0, unit="Hz", gt=0.0, hi=10.0, doc="our heartbeat rate")
    telemetry_rate_hz: float = param(100.0, unit="Hz", lo=0.0, hi=250.0,
                                     doc="rate requested for ODOMETRY/ATTITUDE_QUATERNION/LOCAL_POSITION_NED (0: leave PX4's); "
                                         "the NMPC ticks on each ODOMETRY, so this is its rate (50 Hz or less on a radio link)")
    velocity_consistency_tau: float = param(0.5, unit="s", lo=0.0, hi=10.0,
                                            doc="time constant that pulls the reported velocity's slow part onto the "
                                                "derivative of the reported position (0: PX4's velocity as sent; "
                                                "seal_controller.core.velocity_consistency)")
    link_timeout: float = param(3.0, unit="s", gt=0.0, hi=60.0, doc="no PX4 heartbeat for this long = link lost")
    reconnect_period: float = param(2.0, unit="s", gt=0.0, hi=60.0, doc="retry period for reopening a failed transport")
    cmd_timeout: float = param(0.2, unit="s", gt=0.0, hi=2.0, doc="/seal/cmd older than this is stale")
    hover_hold_time: float = param(1.0, unit="s", gt=0.0, hi=10.0, doc="stale command: level hover this long, then safe mode")
    liftoff_height: float = param(0.2, unit="m", gt=0.0, hi=2.0,
                                  doc="height above the ground anchor that, with PX4's in_air, counts as airborne")
    max_ground_tilt_deg: float = param(20.0, unit="deg", gt=0.0, hi=60.0, doc="refuse to arm a vehicle tilted more than this on the ground")
    level_gain: float = param(3.0, unit="1/s", gt=0.0, hi=10.0, doc="levelling body-rate gain of the stale-command setpoint")
    safe_mode: str = param("hold", choices=("hold", "land"), doc="mode requested after the hover hold")
    stream_before_offboard: float = param(1.2, unit="s", gt=1.0, hi=10.0, doc="setpoint streaming before the OFFBOARD request")
    command_timeout: float = param(1.0, unit="s", gt=0.0, hi=60.0, doc="wait for COMMAND_ACK / heartbeat confirmation")
    command_retries: int = param(3, lo=1, hi=10, doc="attempts per command before giving up")
    busy_retry_window: float = param(20.0, unit="s", lo=0.0, hi=120.0,
                                     doc="a command PX4 answers TEMPORARILY_REJECTED (e.g. arming while its estimator "
                                         "settles: 'Preflight Fail: horizontal velocity unstable') is retried every "
                                         "busy_retry_period for this long before it counts as refused")
    busy_retry_period: float = param(1.0, unit="s", gt=0.0, hi=10.0, doc="retry period after TEMPORARILY_REJECTED")
    takeoff_timeout: float = param(5.0, unit="s", gt=0.0, hi=600.0, doc="armed for take-off but still on the ground -> disarm")
    idle_throttle: float = param(0.0, unit="", lo=0.0, hi=0.3, doc="normalised thrust while armed on the ground without commands")
    hover_throttle: float = param(-1.0, unit="", lt=1.0,
                                  lo=-1.0, doc="MPC_THR_HOVER used for the mapping; <= 0: PX4's MPC_THR_HOVER once read (vehicle.yaml's before)")
    px4_params: str = param("", doc="PX4 parameter set written at link-up (PARAM_SET, disarmed only): 'sitl', 'hardware' or a YAML file; empty: none")
    ground_anchor: bool = param(True, doc="heights above the ground PX4 reports at arming (module doc); false: PX4's local origin + world_offset")
    signing_key_file: str = param("", doc="MAVLink 2 signing key file (never logged)")
    signing_key_env: str = param("", doc="environment variable holding the signing key")
    signing_link_id: int = param(0, lo=0, hi=255, doc="MAVLink 2 signing link id")
    allow_unsigned: bool = param(False, doc="with signing on, still accept unsigned frames")
    vehicle_config: str = param("", doc="vehicle YAML (empty: seal_msgs_py/config/vehicle.yaml)")
    world_offset: list[float] = param([0.0, 0.0, 0.0], unit="m", length=3,
                                      lo=-1e4, hi=1e4, doc="world ENU position of the ground point under the vehicle at arming (ground_anchor), "
                                          "else of PX4's local origin")
    auto_arm: bool = param(False, doc="run the offboard + arm + take-off sequence once the link is up and /seal/cmd flows")
    takeoff_altitude: float = param(1.5, unit="m", gt=0.0, hi=100.0,
                                    doc="take-off height above the ground at arming (ground_anchor), else above the current position")
    takeoff_turn: bool = param(False, doc="turn to takeoff_yaw during the take-off climb (false: keep the current heading)")
    takeoff_yaw: float = param(0.0, unit="rad", lo=-6.2832, hi=6.2832, doc="heading (ENU) of the take-off with takeoff_turn")
    takeoff_via: str = param("goal", choices=("goal", "trajectory"),
                             doc="take-off reference: a /goal_pose for the planner, or a /seal/trajectory hold for the NMPC")


def load_bridge_config(path=None, overrides: dict | None = None) -> BridgeConfig:
    return load_config(BridgeConfig, path or package_config("seal_controller", "mavlink_bridge.yaml"),
                       node_name="mavlink_bridge", overrides=overrides)


class TimeMapper:
    """Maps a remote clock (PX4 boot time, s) to the local clock (s), following clock skew.

    The offset (local receive time - remote time) of a sample is the true clock offset plus its
    transport delay, so the least-delayed samples bound the offset best. The estimate is a *leaky
    minimum*: each sample pulls it down to its own offset, and between samples it rises at
    ``max_skew`` seconds per second. A remote clock that runs slow (PX4 SITL under load ran 2 %
    slow: +20 ms of offset per second) is followed within about ``max_skew`` x sample period of
    the lower envelope; a plain minimum over a window of samples lagged it by skew x window
    (40 ms at 2 % over 2 s), which made every odometry stamp 40 ms too old. A remote clock that
    jumps back by more than ``reset_jump`` (reboot) restarts the estimate. Mapped times never go
    backwards (a late sample gets the last mapped time).
    """

    def __init__(self, max_skew: float = 0.05, reset_jump: float = 0.5):
        if not (0.0 < max_skew < 1.0):
            raise ValueError(f"max_skew must be in (0, 1), got {max_skew}")
        self.max_skew = float(max_skew)
        self.reset_jump = reset_jump
        self._offset: float | None = None
        self._last_local: float | None = None
        self._last_remote: float | None = None
        self._last_mapped = -math.inf
        self.resets = 0

    def map(self, t_remote: float, t_local_rx: float) -> float:
        if self._last_remote is not None and t_remote < self._last_remote - self.reset_jump:
            self._offset = None
            self._last_mapped = -math.inf
            self.resets += 1
        sample = t_local_rx - t_remote
        if self._offset is None:
            self._offset = sample
        else:
            leak = self.max_skew * max(0.0, t_local_rx - self._last_local)
            self._offset = min(self._offset + leak, sample)
        self._last_remote, self._last_local = t_remote, t_local_rx
        self._last_mapped = max(self._last_mapped, t_remote + self._offset)
        return self._last_mapped


@dataclass
class _Pending:
    name: str
    command: int
    params: list
    confirm: object  # callable() -> bool: the heartbeat shows the effect
    sent_t: float = -math.inf
    tries: int = 0
    acked: bool = False
    acked_t: float = 0.0
    first_t: float | None = None  # first send [s]
    retry_at: float | None = None  # TEMPORARILY_REJECTED: send again at this time [s]


@dataclass
class BridgeOutput:
    """What one :meth:`MavlinkBridge.update` produced: new odometry samples, log events, a take-off trigger."""

    odometry: list = field(default_factory=list)
    events: list = field(default_factory=list)
    takeoff: bool = False
    liftoff: bool = False  # airborne after this bridge's take-off: re-time the reference from the airborne state


class MavlinkBridge:
    """ROS-free bridge core. Call :meth:`update(now)` periodically (>= setpoint rate) with the local clock [s]."""

    def __init__(self, cfg: BridgeConfig, vehicle: VehicleParams, link: MavlinkLink | None = None):
        self.cfg, self.vp = cfg, vehicle
        key = load_signing_key(cfg.signing_key_file, cfg.signing_key_env)
        self.link = link or MavlinkLink(cfg.url, cfg.system_id, cfg.component_id, allow_remote=cfg.allow_remote,
                                        signing_key=key, allow_unsigned=cfg.allow_unsigned,
                                        link_id=cfg.signing_link_id)
        self.hover_throttle = cfg.hover_throttle if cfg.hover_throttle > 0 else vehicle.hover_throttle
        self.px4_params = load_px4_params(cfg.px4_params) if cfg.px4_params else {}
        self.params_written: dict[str, int | float] = {}  # confirmed by PARAM_VALUE
        self._params_sent = False
        self.anchor: np.ndarray | None = None  # local ENU position of the ground under the vehicle (module doc)
        self.anchor_source = ""
        self._q: np.ndarray | None = None  # latest attitude ENU/FLU (x y z w)
        self.home: np.ndarray | None = None
        self.target = cfg.target_system
        self.phase = "no_link"
        self.link_ok = False
        self.last_hb = -math.inf
        self.armed = False
        self.custom_mode = 0
        self.system_status = 0
        self.landed_state = 0
        self.prearm_ok: bool | None = None
        self.battery_v = math.nan
        self.battery_pct = -1
        self.vehicle_hover_throttle: float | None = None
        self.cmd: Command | None = None
        self.cmd_rx = -math.inf
        self.stale_since: float | None = None
        self.safe_mode_requested = False
        self.stream_start: float | None = None
        self.pending: _Pending | None = None
        self.after_arm_takeoff = False
        self.takeoff_t: float | None = None
        self.takeoff_ref_sent = False
        self._airborne = False
        self.last_error = ""
        self.statustexts: deque = deque(maxlen=20)
        self.counters = dict(setpoints=0, commands=0, other_system=0, invalid=0, ignored=0, link_losses=0,
                             odometry_before_anchor=0)
        self._next_sp = -math.inf
        self._next_hb = -math.inf
        self._next_open = -math.inf
        self._att: tuple | None = None  # (t_local, q_flu_enu, w_flu)
        self._last_odom_rx = -math.inf
        self._tm = TimeMapper()
        self._vel = ConsistentVelocity(cfg.velocity_consistency_tau)
        self._yaw = 0.0
        self._events: list[str] = []  # collected between updates (requests come from other callbacks)
        self._takeoff_signal = False
        self._liftoff_signal = False
        self._offset = np.asarray(cfg.world_offset, float)
        self._auto_armed = False
        self._out = BridgeOutput()
        self._next_params = math.inf
        self._param_tries = 0

    # ------------------------------------------------------------------ vehicle state
    @property
    def main_mode(self) -> int:
        return (self.custom_mode >> 16) & 0xFF

    @property
    def sub_mode(self) -> int:
        return (self.custom_mode >> 24) & 0xFF

    @property
    def mode_name(self) -> str:
        return px4_mode_name(self.custom_mode) if self.link_ok or self.last_hb > -math.inf else "unknown"

    @property
    def in_offboard(self) -> bool:
        return self.main_mode == MAIN_OFFBOARD

    @property
    def flying(self) -> bool:
        """Armed and not reported on the ground (an unknown landed state counts as flying: hover beats idle)."""
        return self.armed and self.landed_state != M.MAV_LANDED_STATE_ON_GROUND

    @property
    def active(self) -> bool:
        """The vehicle executes our commands: armed in OFFBOARD and airborne (or landed state unknown), or in the
        take-off this bridge started (PX4 still reports on_ground until its land detector sees the climb)."""
        if not (self.armed and self.in_offboard and self.link_ok):
            return False
        if self.takeoff_t is not None:
            return self.takeoff_ref_sent  # the controller has the take-off reference before it is told to fly
        return self.landed_state != M.MAV_LANDED_STATE_ON_GROUND

    def vehicle_status(self, now: float) -> VehicleStatus:
        """armed / landed state / active for the controller and the observer (``seal_msgs_py.vehicle_status``)."""
        return VehicleStatus(armed=self.armed, landed_state=LANDED_NAMES.get(self.landed_state, "undefined"),
                             active=self.active, airborne=self.airborne, mode=self.mode_name, t=float(now))

    @property
    def airborne(self) -> bool:
        """Off the ground: PX4's land detector says in_air (or landing) *and*, with a ground anchor, the vehicle
        was seen ``liftoff_height`` above the ground since. Latched until PX4 reports on_ground or disarmed: PX4 v1.14
        on SIH reported in_air at 0.65 m g with the vehicle still standing (its estimate's vertical velocity drifts)."""
        return self._airborne

    def _update_airborne(self, height: float | None) -> None:
        if not self.armed or self.landed_state == M.MAV_LANDED_STATE_ON_GROUND:
            self._airborne = False
        elif (not self._airborne and self.landed_state in (M.MAV_LANDED_STATE_IN_AIR, M.MAV_LANDED_STATE_LANDING)
              and (height is None or height >= self.cfg.liftoff_height)):
            self._airborne = True
            if self.takeoff_ref_sent and self.phase == "offboard":
                self._liftoff_signal = True  # the node re-times the take-off reference from the airborne state

    @property
    def ground_z(self) -> float | None:
        """World z [m] of the ground under the vehicle at arming (None without a ground anchor)."""
        return float(self._offset[2]) if (self.cfg.ground_anchor and self.anchor is not None) else None

    def takeoff_height(self, s: State, altitude: float) -> float:
        """Climb [m] from state s to ``altitude`` above the ground at arming (above s without an anchor)."""
        gz = self.ground_z
        return float(altitude) if gz is None else float(gz + altitude - s.p[2])

    def _world(self, p_local_enu: np.ndarray) -> np.ndarray:
        if self.cfg.ground_anchor and self.anchor is not None:
            return p_local_enu - self.anchor + self._offset
        return p_local_enu + self._offset

    def _waiting_for_anchor(self) -> bool:
        """A bridge started with the vehicle armed publishes no odometry until PX4's home gives the ground anchor
        (requested at link-up; published positions would jump by the anchor otherwise). Counted."""
        if self.cfg.ground_anchor and self.anchor is None and self.armed:
            self.counters["odometry_before_anchor"] += 1
            return True
        return False

    def _update_anchor(self, p_local_enu: np.ndarray | None = None, home: np.ndarray | None = None) -> None:
        """Ground anchor rules (module doc): the estimate while disarmed on the ground, frozen at arming;
        HOME_POSITION only when the bridge starts with the vehicle armed (no estimate on the ground seen)."""
        if not self.cfg.ground_anchor:
            return
        if p_local_enu is not None and not self.armed and self.landed_state in (M.MAV_LANDED_STATE_UNDEFINED,
                                                                                   M.MAV_LANDED_STATE_ON_GROUND):
            if self.anchor_source != "ground estimate":
                self._event(f"ground anchor: PX4's estimate on the ground, local ENU {np.round(p_local_enu, 3).tolist()}")
            self.anchor, self.anchor_source = p_local_enu.copy(), "ground estimate"
        elif home is not None and self.armed and self.anchor is None:
            self._event(f"ground anchor: PX4's home, local ENU {np.round(home, 3).tolist()} (bridge started with the vehicle armed)")
            self.anchor, self.anchor_source = home.copy(), "home"

    # ------------------------------------------------------------------ requests
    def set_command(self, cmd: Command, now: float) -> None:
        """New controller command (thrust N, rates FLU). Raises ValueError on NaN/Inf or negative thrust."""
        cmd.check_finite()
        if cmd.thrust < 0:
            raise ValueError(f"command thrust {cmd.thrust} N is negative")
        self.cmd, self.cmd_rx = cmd, now
        if self.stale_since is not None:
            self._event(f"commands resumed after {now - self.stale_since:.2f} s")
        self.stale_since = None
        if self.link.is_open and self.cfg.forward_immediately:  # no extra hold: the stream fills the gaps
            self._send_setpoint(now)
            self._next_sp = now + 1.0 / self.cfg.setpoint_rate_hz

    def request_arm(self, now: float, takeoff: bool = False) -> tuple[bool, str]:
        """Start the offboard sequence (stream -> OFFBOARD -> arm). Returns (accepted, message)."""
        if not self.link_ok:
            return False, "no link to the vehicle (no PX4 heartbeat)"
        if self.pending is not None or self.phase in ("starting",):
            return False, f"busy: {self.phase}"
        if not self.armed and self._q is not None and self.landed_state != M.MAV_LANDED_STATE_IN_AIR:
            tilt = math.degrees(math.acos(min(1.0, max(-1.0, float(frames.quat_to_rot(self._q)[2, 2])))))
            if tilt > self.cfg.max_ground_tilt_deg:
                return False, (f"the vehicle stands {tilt:.0f} deg tilted on the ground (> {self.cfg.max_ground_tilt_deg:.0f} deg): "
                               "not arming (upright it first)")
        if len(self.params_written) < len(self.px4_params) and not self.armed:
            return False, (f"busy: PX4 parameter set '{self.cfg.px4_params}' not confirmed yet "
                           f"({len(self.params_written)}/{len(self.px4_params)})")
        if self.armed and self.in_offboard:
            self.phase = "offboard"
            if takeoff:
                self._start_takeoff(now)
            return True, "already armed in offboard"
        if self.prearm_ok is False:
            self._event("warning: PX4 reports failing pre-arm checks; arming will likely be refused")
        self.after_arm_takeoff = takeoff
        self.phase = "starting"
        self.stream_start = now
        return True, f"streaming setpoints for {self.cfg.stream_before_offboard:.1f} s, then OFFBOARD and arm"

    def request_takeoff(self, now: float) -> tuple[bool, str]:
        """Arm in offboard (if needed), then signal a take-off (``BridgeOutput.takeoff``) for the node."""
        return self.request_arm(now, takeoff=True)

    def request_disarm(self, now: float) -> tuple[bool, str]:
        if not self.link_ok:
            return False, "no link to the vehicle"
        self.after_arm_takeoff = False
        self.takeoff_t = None
        self._send_cmd(_Pending("disarm", M.MAV_CMD_COMPONENT_ARM_DISARM, [0, 0, 0, 0, 0, 0, 0],
                                lambda: not self.armed), now)
        return True, "disarm requested"

    def request_land(self, now: float) -> tuple[bool, str]:
        if not self.link_ok:
            return False, "no link to the vehicle"
        self.takeoff_t = None
        self._send_cmd(_Pending("land", M.MAV_CMD_NAV_LAND, [0, 0, 0, math.nan, math.nan, math.nan, math.nan],
                                lambda: self.main_mode == MAIN_AUTO and self.sub_mode == SUB_LAND), now)
        return True, "landing requested (AUTO.LAND)"

    def request_safe_mode(self, now: float, why: str) -> None:
        if self.cfg.safe_mode == "land":
            p = _Pending("safe mode (land)", M.MAV_CMD_NAV_LAND, [0, 0, 0, math.nan, math.nan, math.nan, math.nan],
                         lambda: self.main_mode == MAIN_AUTO and self.sub_mode == SUB_LAND)
        else:
            p = _Pending("safe mode (hold)", M.MAV_CMD_DO_SET_MODE,
                         [M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MAIN_AUTO, SUB_LOITER, 0, 0, 0, 0],
                         lambda: self.main_mode == MAIN_AUTO and self.sub_mode == SUB_LOITER)
        self._event(f"{why}: requesting {p.name}")
        self.pending = None
        self._send_cmd(p, now)
        self.phase = "safe_mode"

    # ------------------------------------------------------------------ main loop
    def open(self) -> None:
        self.link.open()

    def close(self) -> None:
        self.link.close()

    def update(self, now: float) -> BridgeOutput:
        """Poll the link, run the state machine, stream setpoints/heartbeat. Never raises on link trouble."""
        if not self.link.is_open and now >= self._next_open:
            self._next_open = now + self.cfg.reconnect_period
            try:
                self.link.open()
                self._event(f"link open: {self.link.url}" + (" (signed)" if self.link.signing else ""))
            except (OSError, ValueError) as e:
                if str(e) != self.last_error:
                    self._event(f"cannot open {self.link.url}: {e}")
                self.last_error = str(e)
        if self.link.is_open:
            for m in self.link.poll():
                try:
                    self._handle(m, now)
                except (ValueError, TypeError, AttributeError, IndexError) as e:
                    self.counters["invalid"] += 1
                    self.last_error = f"{m.get_type()}: {e}"
            if not self.link.is_open:
                self._next_open = now + self.cfg.reconnect_period
                self._event(f"transport error, reconnecting in {self.cfg.reconnect_period:.1f} s: {self.link.last_error}")
        self._supervise(now)
        if (self.cfg.auto_arm and not self._auto_armed and self.link_ok and self.phase == "idle"
                and now - self.cmd_rx <= self.cfg.cmd_timeout and self.prearm_ok is not False):
            self._auto_armed = True  # once: a refusal or a later disarm is not retried behind the user's back
            self._event("auto_arm: link up and commands flowing: " + self.request_takeoff(now)[1])
        self._sequence(now)
        if self.link.is_open:
            if now >= self._next_hb:
                self._next_hb = max(self._next_hb + 1.0 / self.cfg.heartbeat_rate_hz, now)
                typ = M.MAV_TYPE_GCS if self.cfg.heartbeat_type == "gcs" else M.MAV_TYPE_ONBOARD_CONTROLLER
                self.link.send(self.link.mav.heartbeat_encode(typ, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE))
            if now >= self._next_sp:
                self._next_sp = max(self._next_sp + 1.0 / self.cfg.setpoint_rate_hz, now)
                self._send_setpoint(now)
        out, self._out = self._out, BridgeOutput()
        out.events, self._events = self._events, []
        out.takeoff, self._takeoff_signal = self._takeoff_signal, False
        out.liftoff, self._liftoff_signal = self._liftoff_signal, False
        return out

    # ------------------------------------------------------------------ incoming
    def _event(self, text: str) -> None:
        self._events.append(text)

    def _handle(self, m, now: float) -> None:
        """One received message: HEARTBEAT picks and supervises the vehicle; the rest of the target's messages
        go to their handler in :attr:`_HANDLERS` (the others are counted)."""
        typ = m.get_type()
        if typ == "BAD_DATA" or typ.startswith("UNKNOWN"):
            return  # counted by the link
        if typ == "HEARTBEAT":
            self._on_heartbeat(m, now)
            return
        if m.get_srcSystem() != self.target:
            self.counters["other_system"] += 1
            return
        handler = self._HANDLERS.get(typ)
        if handler is None:
            self.counters["ignored"] += 1
            return
        handler(self, m, now)

    def _on_heartbeat(self, m, now: float) -> None:
        src = m.get_srcSystem()
        if m.autopilot != M.MAV_AUTOPILOT_PX4 or m.type in (M.MAV_TYPE_GCS, M.MAV_TYPE_ONBOARD_CONTROLLER):
            if src != self.target:
                self.counters["other_system"] += 1
            return
        if self.target == 0:
            self.target = src
            self._event(f"vehicle found: system {src} (PX4)")
        if src != self.target or m.get_srcComponent() != self.cfg.target_component:
            self.counters["other_system"] += 1
            return
        was_armed, old_mode = self.armed, self.custom_mode
        self.last_hb = now
        self.armed = bool(m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
        self.custom_mode = int(m.custom_mode)
        self.system_status = int(m.system_status)
        if not self.link_ok:
            self._link_up(now)
        if old_mode != self.custom_mode:
            self._event(f"vehicle mode {px4_mode_name(old_mode)} -> {self.mode_name}")
        if was_armed != self.armed:
            self._event("vehicle armed" if self.armed else "vehicle disarmed" + self._recent_text(now, 3.0))

    def _on_statustext(self, m, now: float) -> None:
        text = m.text.decode(errors="replace") if isinstance(m.text, bytes) else str(m.text)
        text = text.rstrip("\x00")
        self.statustexts.append((now, int(m.severity), text))
        self._event(f"PX4: {text}")

    def _on_sys_status(self, m, now: float) -> None:
        self.prearm_ok = bool(m.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK) \
            if m.onboard_control_sensors_present & M.MAV_SYS_STATUS_PREARM_CHECK else None
        self.battery_v = m.voltage_battery / 1000.0 if m.voltage_battery != 0xFFFF else math.nan
        self.battery_pct = int(m.battery_remaining)

    def _on_extended_sys_state(self, m, now: float) -> None:
        if m.landed_state != self.landed_state:
            self._event(f"landed state: {LANDED_NAMES.get(m.landed_state, m.landed_state)}")
        self.landed_state = int(m.landed_state)

    def _on_attitude(self, m, now: float) -> None:
        q = np.array([m.q2, m.q3, m.q4, m.q1], float)
        w = np.array([m.rollspeed, m.pitchspeed, m.yawspeed], float)
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(w))) or abs(np.linalg.norm(q) - 1) > 0.05:
            self.counters["invalid"] += 1
            return
        q_enu = frames.quat_ned_frd_to_enu_flu(q)
        self._att = (now, q_enu, frames.frd_to_flu(w))
        self._q = q_enu
        self._yaw = float(frames.quat_to_euler(q_enu)[2])

    def _on_local_position(self, m, now: float) -> None:
        """LOCAL_POSITION_NED + the latest attitude: the odometry when PX4 sends no ODOMETRY."""
        if now - self._last_odom_rx < 0.5 or self._att is None or now - self._att[0] > 0.2:
            return
        p = np.array([m.x, m.y, m.z], float)
        v = np.array([m.vx, m.vy, m.vz], float)
        if not (np.all(np.isfinite(p)) and np.all(np.isfinite(v))):
            self.counters["invalid"] += 1
            return
        self._emit_odometry(frames.ned_to_enu(p), frames.ned_to_enu(v), self._att[1], self._att[2],
                            self._tm.map(m.time_boot_ms * 1e-3, now))

    def _on_home(self, m, now: float) -> None:
        h = np.array([m.x, m.y, m.z], float)
        if np.all(np.isfinite(h)):
            self.home = frames.ned_to_enu(h)
            self._update_anchor(home=self.home)

    def _on_param_value(self, m, now: float) -> None:
        """PARAM_VALUE: confirms the parameter set written at link-up; reads MPC_THR_HOVER."""
        pid = (m.param_id.decode(errors="ignore") if isinstance(m.param_id, bytes) else str(m.param_id)).rstrip("\x00")
        if pid in self.px4_params and pid not in self.params_written:
            got, want = param_from_wire(m.param_value, m.param_type), self.px4_params[pid]
            if (got == want) if isinstance(want, int) else abs(float(got) - want) <= 1e-6 * max(1.0, abs(want)):
                self.params_written[pid] = got
                self._event(f"PX4 parameter {pid} = {got} confirmed")
                if len(self.params_written) == len(self.px4_params):
                    self._event(f"PX4 parameter set '{self.cfg.px4_params}' written ({len(self.px4_params)} parameters)")
        if pid == "MPC_THR_HOVER" and 0.0 < m.param_value < 1.0 and self.vehicle_hover_throttle is None:
            self.vehicle_hover_throttle = float(m.param_value)
            if self.cfg.hover_throttle <= 0.0:
                self._event(f"hover throttle: PX4's MPC_THR_HOVER = {self.vehicle_hover_throttle:.3f}")
                self.hover_throttle = self.vehicle_hover_throttle
            elif abs(self.vehicle_hover_throttle - self.hover_throttle) > 0.02:
                self._event(f"warning: vehicle MPC_THR_HOVER = {self.vehicle_hover_throttle:.3f} differs from "
                            f"the bridge's hover_throttle {self.hover_throttle:.3f}")

    def _on_odometry(self, m, now: float) -> None:
        q_wxyz = np.asarray(m.q, float)
        p = np.array([m.x, m.y, m.z], float)
        v = np.array([m.vx, m.vy, m.vz], float)
        w = np.array([m.rollspeed, m.pitchspeed, m.yawspeed], float)
        if not all(np.all(np.isfinite(a)) for a in (q_wxyz, p, v, w)) or abs(np.linalg.norm(q_wxyz) - 1) > 0.05:
            self.counters["invalid"] += 1
            return
        if m.frame_id not in (M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_FRD):
            self.counters["invalid"] += 1
            return
        q_enu = frames.quat_ned_frd_to_enu_flu(np.r_[q_wxyz[1:], q_wxyz[0]])
        if m.child_frame_id in (M.MAV_FRAME_BODY_FRD, M.MAV_FRAME_BODY_NED):  # PX4: velocity in the body frame
            v_enu = frames.quat_rotate(q_enu, frames.frd_to_flu(v))
        elif m.child_frame_id == M.MAV_FRAME_LOCAL_NED:
            v_enu = frames.ned_to_enu(v)
        else:
            self.counters["invalid"] += 1
            return
        self._last_odom_rx = now
        self._q = q_enu
        self._yaw = float(frames.quat_to_euler(q_enu)[2])
        self._emit_odometry(frames.ned_to_enu(p), v_enu, q_enu, frames.frd_to_flu(w), self._tm.map(m.time_usec * 1e-6, now))

    def _emit_odometry(self, p_local, v, q, w, t: float) -> None:
        """One odometry sample (local ENU position) -> ground anchor, airborne latch, world position, out."""
        self._update_anchor(p_local)
        if self._waiting_for_anchor():
            return
        p_world = self._world(p_local)
        self._update_airborne(None if self.ground_z is None else float(p_world[2] - self.ground_z))
        v = self._vel.update(t, p_world, v)
        self._out.odometry.append(State(p=p_world, v=v, q=q, w=w, t=t))

    def _recent_text(self, now: float, window: float) -> str:
        txt = [t for (ts, _sev, t) in self.statustexts if now - ts <= window]
        return f" (PX4: {'; '.join(txt[-3:])})" if txt else ""

    def _on_ack(self, m, now: float) -> None:
        p = self.pending
        if p is None or m.command != p.command:
            return
        if m.result == M.MAV_RESULT_IN_PROGRESS:
            return
        if (m.result == M.MAV_RESULT_TEMPORARILY_REJECTED and p.first_t is not None
                and now - p.first_t + self.cfg.busy_retry_period <= self.cfg.busy_retry_window):
            if p.retry_at is None:
                self._event(f"{p.name}: PX4 busy (TEMPORARILY_REJECTED{self._recent_text(now, 2.0)}), retrying every "
                            f"{self.cfg.busy_retry_period:.1f} s for up to {self.cfg.busy_retry_window:.0f} s")
            p.retry_at = now + self.cfg.busy_retry_period
            return
        if m.result != M.MAV_RESULT_ACCEPTED:
            self._fail(f"{p.name} refused: {RESULT_NAMES.get(m.result, m.result)}" + self._recent_text(now, 2.0))
            return
        p.acked, p.acked_t = True, now

    # ------------------------------------------------------------------ supervision and sequence
    def _link_up(self, now: float) -> None:
        self.link_ok = True
        self._event(f"link ok: PX4 system {self.target}, mode {self.mode_name}, {'armed' if self.armed else 'disarmed'}")
        self.phase = "offboard" if (self.armed and self.in_offboard) else "idle"
        mav = self.link.mav
        if self.cfg.telemetry_rate_hz > 0:
            us = 1e6 / self.cfg.telemetry_rate_hz
            for mid, interval in ((M.MAVLINK_MSG_ID_ODOMETRY, us), (M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, us),
                                  (M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, us), (M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 1e5),
                                  (M.MAVLINK_MSG_ID_HOME_POSITION, 1e6)):
                self.link.send(mav.command_long_encode(self.target, self.cfg.target_component,
                                                       M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, mid, interval, 0, 0, 0, 0, 0))
        self.link.send(mav.param_request_read_encode(self.target, self.cfg.target_component, b"MPC_THR_HOVER", -1))
        self.link.send(mav.command_long_encode(self.target, self.cfg.target_component, M.MAV_CMD_REQUEST_MESSAGE, 0,
                                               M.MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0))
        self._write_params(now)

    def _write_params(self, now: float) -> None:
        """PARAM_SET every parameter of ``px4_params`` not yet confirmed (disarmed only: never change a flying vehicle)."""
        todo = {k: v for k, v in self.px4_params.items() if k not in self.params_written}
        if not todo or not self.link_ok:
            return
        if self.armed:
            if not self._params_sent:
                self._event(f"PX4 parameter set '{self.cfg.px4_params}' not written: the vehicle is armed")
                self._params_sent = True
            return
        self._params_sent = True
        self._next_params = now + self.cfg.command_timeout
        for k, v in todo.items():
            val, typ = param_wire_value(v)
            self.link.send(self.link.mav.param_set_encode(self.target, self.cfg.target_component, k.encode(), val, typ))

    def _supervise(self, now: float) -> None:
        if self.link_ok and now - self.last_hb > self.cfg.link_timeout:
            self.link_ok = False
            self.counters["link_losses"] += 1
            if self.pending is not None:
                self._event(f"{self.pending.name} abandoned: link lost")
                self.pending = None
            self.phase = "link_lost"
            self.after_arm_takeoff = False
            self._event(f"link lost: no PX4 heartbeat for {now - self.last_hb:.1f} s; "
                        "arm/mode commands suspended, still trying")

    def _fail(self, why: str) -> None:
        self._event(why)
        self.last_error = why
        self.pending = None
        self.after_arm_takeoff = False
        self.phase = "offboard" if (self.armed and self.in_offboard) else "idle"

    def _send_cmd(self, p: _Pending, now: float) -> None:
        if not self.link_ok:
            return
        self.pending = p
        p.tries += 1
        p.sent_t = now
        p.acked = False
        p.retry_at = None
        if p.first_t is None:
            p.first_t = now
        self.counters["commands"] += 1
        self.link.send(self.link.mav.command_long_encode(self.target, self.cfg.target_component, p.command,
                                                         p.tries - 1, *[float(x) for x in p.params]))

    def takeoff_reference_sent(self) -> None:
        """The node published the take-off reference: the vehicle may be reported active now."""
        self.takeoff_ref_sent = True

    def _start_takeoff(self, now: float) -> None:
        self.takeoff_t = now
        self.takeoff_ref_sent = False
        self._takeoff_signal = True
        self._event("take-off: reference above the current position handed to the controller")

    def _sequence(self, now: float) -> None:
        if not self.link_ok:
            return
        if now >= self._next_params and len(self.params_written) < len(self.px4_params):
            self._param_tries += 1
            if self._param_tries > self.cfg.command_retries:
                missing = sorted(set(self.px4_params) - set(self.params_written))
                self._next_params = math.inf
                self._fail(f"PX4 parameters not confirmed after {self.cfg.command_retries} attempts: {', '.join(missing)}")
                return
            self._write_params(now)
        p = self.pending
        if p is not None:
            if p.retry_at is not None:  # PX4 was busy: wait, then send again (the try count starts afresh)
                if now >= p.retry_at:
                    p.tries = 0
                    self._send_cmd(p, now)
                return
            if p.acked and p.confirm():
                self.pending = None
                self._on_done(p, now)
            elif p.acked and now - p.acked_t > 2 * self.cfg.command_timeout:
                self._fail(f"{p.name}: ACK accepted but the heartbeat shows mode {self.mode_name}, "
                           f"{'armed' if self.armed else 'disarmed'}" + self._recent_text(now, 3.0))
            elif not p.acked and now - p.sent_t > self.cfg.command_timeout:
                if p.tries >= self.cfg.command_retries:
                    self._fail(f"{p.name}: no COMMAND_ACK after {p.tries} attempts")
                else:
                    self._send_cmd(p, now)
            return
        if self.phase == "starting" and now - self.stream_start >= self.cfg.stream_before_offboard:
            if self.in_offboard:
                self._on_done(_Pending("offboard", 0, [], None), now)
            else:
                self.phase = "set_offboard"
                self._send_cmd(_Pending("offboard switch", M.MAV_CMD_DO_SET_MODE,
                                        [M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MAIN_OFFBOARD, 0, 0, 0, 0, 0],
                                        lambda: self.in_offboard), now)
        elif self.phase in ("offboard", "safe_mode"):
            if self.phase == "offboard" and not self.in_offboard:
                self._event(f"vehicle left offboard: now {self.mode_name}" + self._recent_text(now, 3.0))
                self.phase = "idle"
            elif self.phase == "offboard" and not self.armed:
                self.phase = "idle"
            elif self.phase == "safe_mode" and not self.armed:
                self.phase = "idle"
        if self.takeoff_t is not None:
            if self.landed_state not in (M.MAV_LANDED_STATE_UNDEFINED, M.MAV_LANDED_STATE_ON_GROUND):
                self.takeoff_t = None  # airborne
            elif now - self.takeoff_t > self.cfg.takeoff_timeout:
                self.takeoff_t = None
                if self.landed_state == M.MAV_LANDED_STATE_UNDEFINED:  # never disarm on a guess
                    self._event("take-off check skipped: the vehicle reports no landed state (EXTENDED_SYS_STATE)")
                elif self.armed:
                    self._event(f"take-off did not start within {self.cfg.takeoff_timeout:.1f} s "
                                "(is the controller publishing /seal/cmd?): disarming")
                    self.request_disarm(now)

    def _on_done(self, p: _Pending, now: float) -> None:
        if p.name in ("offboard switch", "offboard"):
            self._event("OFFBOARD confirmed (ACK + heartbeat)" if p.command else "already in OFFBOARD")
            if self.armed:
                self._armed_in_offboard(now)
            else:
                self.phase = "arming"
                self._send_cmd(_Pending("arm", M.MAV_CMD_COMPONENT_ARM_DISARM, [1, 0, 0, 0, 0, 0, 0],
                                        lambda: self.armed), now)
        elif p.name == "arm":
            self._event("armed in OFFBOARD (ACK + heartbeat)")
            self._armed_in_offboard(now)
        elif p.name == "disarm":
            self._event("disarmed (ACK + heartbeat)")
            self.phase = "idle"
        elif p.name == "land":
            self._event("AUTO.LAND confirmed")
            self.phase = "landing"
        else:
            self._event(f"{p.name} confirmed")

    def _armed_in_offboard(self, now: float) -> None:
        self.phase = "offboard"
        self.safe_mode_requested = False
        if self.after_arm_takeoff:
            self.after_arm_takeoff = False
            self._start_takeoff(now)

    # ------------------------------------------------------------------ setpoints
    def setpoint(self, now: float) -> tuple[str, float, np.ndarray]:
        """What goes to PX4 now: (kind 'command' | 'level' | 'idle', normalised thrust, body rates FRD (3,))."""
        fresh = self.cmd is not None and now - self.cmd_rx <= self.cfg.cmd_timeout
        if fresh and self.active:
            return "command", thrust_to_throttle(self.cmd.thrust, self.vp, self.hover_throttle), frames.flu_to_frd(self.cmd.rates)
        if self.flying:
            if self._q is None:
                return "level", float(self.hover_throttle), np.zeros(3)
            w = level_rates(self._q, self.cfg.level_gain)
            return "level", level_throttle(self._q, self.hover_throttle), frames.flu_to_frd(w)
        return "idle", float(self.cfg.idle_throttle), np.zeros(3)

    def _send_setpoint(self, now: float) -> None:
        if self.last_hb == -math.inf:
            return  # no PX4 heard yet: its state (flying or not) is unknown, send nothing
        mav = self.link.mav
        ms = int(now * 1000) & 0xFFFFFFFF
        tgt, tc = self.target, self.cfg.target_component
        kind, u, r = self.setpoint(now)
        if kind == "level" and self.active:  # active but no fresh command: the controller stopped
            if self.stale_since is None:
                self.stale_since = now
                self._event(f"/seal/cmd stale (> {self.cfg.cmd_timeout:.2f} s): levelling through body rates")
            if (now - self.stale_since > self.cfg.hover_hold_time and not self.safe_mode_requested
                    and self.in_offboard and self.phase == "offboard"):
                self.safe_mode_requested = True
                self.request_safe_mode(now, f"no command for {now - self.cmd_rx:.1f} s")
        if kind != "idle":
            msg = mav.set_attitude_target_encode(ms, tgt, tc, ATTITUDE_IGNORE, [1.0, 0.0, 0.0, 0.0],
                                                 float(r[0]), float(r[1]), float(r[2]), float(u))
        else:
            msg = mav.set_attitude_target_encode(ms, tgt, tc, ATTITUDE_IGNORE, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
                                                 float(self.cfg.idle_throttle))
        if self.link.send(msg):
            self.counters["setpoints"] += 1

    # ------------------------------------------------------------------ status
    def status(self, now: float) -> dict:
        """Status for the status topic and /diagnostics (never contains the signing key)."""
        return dict(
            link="ok" if self.link_ok else ("lost" if self.phase == "link_lost" else "none"),
            phase=self.phase, url=str(self.link.url), signing=self.link.signing, target_system=self.target,
            armed=self.armed, mode=self.mode_name, landed_state=LANDED_NAMES.get(self.landed_state, "undefined"),
            prearm_ok=self.prearm_ok, battery_voltage=None if math.isnan(self.battery_v) else self.battery_v,
            battery_remaining=self.battery_pct, hover_throttle=self.hover_throttle,
            vehicle_hover_throttle=self.vehicle_hover_throttle,
            heartbeat_age=None if self.last_hb == -math.inf else round(now - self.last_hb, 3),
            cmd_age=None if self.cmd_rx == -math.inf else round(now - self.cmd_rx, 3),
            pending=self.pending.name if self.pending else None, last_error=self.last_error, active=self.active,
            ground_anchor=self.anchor_source or None,
            params_written=f"{len(self.params_written)}/{len(self.px4_params)}" if self.px4_params else None,
            counters=dict(self.counters, rx=self.link.rx_messages, rx_bad_data=self.link.rx_bad_data,
                          rx_bad_signature=self.link.rx_bad_signature, tx=self.link.tx_messages,
                          time_resets=self._tm.resets),
        )

    #: message type -> handler of the target vehicle's messages (HEARTBEAT is handled before the target check)
    _HANDLERS = {"COMMAND_ACK": _on_ack, "STATUSTEXT": _on_statustext, "SYS_STATUS": _on_sys_status,
                 "EXTENDED_SYS_STATE": _on_extended_sys_state, "ODOMETRY": _on_odometry, "ATTITUDE_QUATERNION": _on_attitude,
                 "LOCAL_POSITION_NED": _on_local_position, "HOME_POSITION": _on_home, "PARAM_VALUE": _on_param_value}
