"""A PX4-like MAVLink endpoint driving the seal_sim plant (no ROS, nothing of the flight stack).

It speaks the subset of PX4's MAVLink behaviour that offboard clients (MAVSDK, MAVROS, the SEAL
bridge) rely on, so the bridge can be tried and tested without PX4:

Outgoing (rates configurable, changeable with ``MAV_CMD_SET_MESSAGE_INTERVAL``)
    HEARTBEAT (type QUADROTOR, autopilot PX4, base_mode with CUSTOM_MODE_ENABLED / SAFETY_ARMED,
    custom_mode = ``main_mode << 16 | sub_mode << 24`` as PX4), SYS_STATUS (gyro, accel, mag,
    baro, GPS present/enabled/healthy; the PRE-ARM CHECK bit healthy only when pre-arm checks
    pass; battery), EXTENDED_SYS_STATE (landed state), HOME_POSITION, ATTITUDE,
    ATTITUDE_QUATERNION, LOCAL_POSITION_NED, ODOMETRY (frame LOCAL_NED, child BODY_FRD, velocity
    in the body frame as PX4 sends it), GLOBAL_POSITION_INT (flat earth around home),
    COMMAND_ACK, STATUSTEXT, PARAM_VALUE, AUTOPILOT_VERSION.

Commands (COMMAND_LONG and COMMAND_INT)
    DO_SET_MODE (MANUAL, POSCTL, OFFBOARD, AUTO.LOITER, AUTO.TAKEOFF, AUTO.LAND; also the SET_MODE
    message), COMPONENT_ARM_DISARM (force = 21196), NAV_TAKEOFF (param7 AMSL altitude, NaN: the
    MIS_TAKEOFF_ALT above home), NAV_LAND, REQUEST_MESSAGE, SET_MESSAGE_INTERVAL,
    REQUEST_AUTOPILOT_CAPABILITIES; anything else is acknowledged UNSUPPORTED. Parameters:
    PARAM_REQUEST_LIST / _READ / PARAM_SET for the few PX4 parameters below.

Offboard rules (as PX4's commander)
    * switching to OFFBOARD is denied unless an offboard setpoint (SET_ATTITUDE_TARGET) arrived
      within COM_OF_LOSS_T;
    * arming is denied while pre-arm checks fail (``prearm_failure`` set: COMMAND_ACK
      TEMPORARILY_REJECTED and STATUSTEXT "Preflight Fail: <reason>"), in OFFBOARD without a live
      setpoint stream, and in AUTO.LAND;
    * offboard loss: in OFFBOARD with no setpoint for COM_OF_LOSS_T the vehicle switches to
      COM_OBL_RC_ACT (Hold = AUTO.LOITER, or Land) and says so in a STATUSTEXT;
    * auto-disarm: armed without taking off for COM_DISARM_PRFLT, and COM_DISARM_LAND after
      landing (a landing in any mode); AUTO.LAND descends at MPC_LAND_SPEED, then MPC_LAND_CRWL below
      MPC_LAND_ALT3;
    * disarming in the air is denied unless forced.

Setpoints: SET_ATTITUDE_TARGET. With ATTITUDE_IGNORE (type_mask bit 128) the body rates
(FRD, rad/s) are followed directly (converted to FLU with ``seal_msgs_py.frames``); otherwise the
attitude quaternion (w, x, y, z, FRD->NED) is tracked with the rates as feed-forward. ``thrust``
(0..1) maps to Newton through MPC_THR_HOVER (:func:`seal_sim.core.px4_control.throttle_to_thrust`).
Other offboard setpoint types (position, velocity) are not supported: counted and ignored.

Time: :meth:`Px4Endpoint.update(now)` advances the plant in fixed steps to ``now`` [s since
boot]; ``time_boot_ms``/``time_usec`` are that clock. The CLI drives it in real time; tests drive
it in lock-step with a virtual clock.

Scenario clock (with ``--scenario``: the moving obstacles and the scenario events' ``t``): it is not
the boot clock. With ``clock_start: takeoff`` (default) scenario time is held at 0 (moving obstacles
parked at their start positions) until the take-off, then runs with the boot clock:
:attr:`Px4Endpoint.scenario_time`. Take-off is the first ODOMETRY message sent (LOCAL_POSITION_NED
when the ODOMETRY stream is off) whose height above home, as the float32 on the wire, is at least
``clock_start_height``; that message's ``time_usec`` is scenario time 0. ``map_publisher_node`` (the
planner's obstacles and the bridge-mode referee) applies the same rule to the same message on
``/seal/odom`` (:class:`seal_sim.core.px4_known_map.ScenarioClock`), so both clocks share one origin
without any extra message or signal, however long the ROS graph takes to start, and a standalone
endpoint needs nothing: its scenario begins when someone flies it. ``clock_start: boot``: scenario
time = boot time (``px4_endpoint --time-origin T`` boots at unix time T for a fixed shared origin).

Imperfections of real PX4 (``realism: px4_sih``; ``ideal``, the default, has none), measured on PX4 v1.14
SIH, the ones that hid bridge bugs (:data:`PX4_SIH_IMPERFECTIONS`):
    * the position estimate is offset from the truth at boot and drifts while the vehicle stands on the
      ground, and its velocity estimate reads a few tenths of m/s there; in flight the height estimate is off
      by a constant error;
    * switching from body-rate to attitude setpoints, PX4 stops taking rates at once but runs its attitude
      controller only 0.35-0.45 s later: the last rate setpoint goes on meanwhile (``rate_to_attitude_delay``);
    * the land detector reports in_air as soon as the armed vehicle's thrust passes ~0.65 of hover, while it
      still stands on the ground;
    * offboard loss: the last setpoint is executed for COM_OF_LOSS_T before the failsafe (also in ``ideal``).
The scenario clock then starts on the *estimate's* height above the estimate at arming (what the bridge's
ground anchor publishes).

Not modelled: RC, GPS loss, geofence, missions, RTL, estimator resets, battery failsafe. MANUAL and
POSCTL act like a position hold (no sticks are simulated).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from seal_msgs_py.mavlink_link import MavlinkLink, load_signing_key
from seal_msgs_py.mavlink_link import mavlink2 as M
from seal_msgs_py.params import load_config, package_config, param
from seal_msgs_py.types import Command, State
from seal_msgs_py.vehicle import VehicleParams

from seal_msgs_py import frames

from .px4_control import HoldGains, attitude_command, hold_command, throttle_to_thrust

# PX4 custom modes: custom_mode = main << 16 | sub << 24
MAIN_MANUAL, MAIN_ALTCTL, MAIN_POSCTL, MAIN_AUTO, MAIN_ACRO, MAIN_OFFBOARD = 1, 2, 3, 4, 5, 6
SUB_TAKEOFF, SUB_LOITER, SUB_MISSION, SUB_RTL, SUB_LAND = 2, 3, 4, 5, 6
MODES = {
    "MANUAL": (MAIN_MANUAL, 0),
    "POSCTL": (MAIN_POSCTL, 0),
    "OFFBOARD": (MAIN_OFFBOARD, 0),
    "AUTO.TAKEOFF": (MAIN_AUTO, SUB_TAKEOFF),
    "AUTO.LOITER": (MAIN_AUTO, SUB_LOITER),
    "AUTO.LAND": (MAIN_AUTO, SUB_LAND),
}
MODE_NAMES = {v: k for k, v in MODES.items()}
FORCE_MAGIC = 21196
ATTITUDE_IGNORE, THROTTLE_IGNORE = 128, 64

SENSORS = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL | M.MAV_SYS_STATUS_SENSOR_3D_MAG
           | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE | M.MAV_SYS_STATUS_SENSOR_GPS | M.MAV_SYS_STATUS_AHRS
           | M.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL | M.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
           | M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL | M.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
           | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | M.MAV_SYS_STATUS_SENSOR_BATTERY | M.MAV_SYS_STATUS_PREARM_CHECK)


#: PX4 v1.14 SIH's imperfections (module doc), measured with the range-finder height source (EKF2_HGT_REF=2):
#: estimate offset at boot [m, ENU], its drift on the ground [m/s], velocity estimate on the ground [m/s],
#: height error in flight [m], rate -> attitude setpoint switch [s], in_air reported above this share of hover thrust
PX4_SIH_IMPERFECTIONS = dict(estimate_offset=(-0.6, 0.3, 0.1), ground_drift=(0.02, -0.01, 0.01),
                             ground_velocity=(-0.25, 0.15, 0.05), air_height_error=0.1, rate_to_attitude_delay=0.4,
                             early_in_air_thrust=0.65)
IDEAL = dict(estimate_offset=(0.0, 0.0, 0.0), ground_drift=(0.0, 0.0, 0.0), ground_velocity=(0.0, 0.0, 0.0),
             air_height_error=0.0, rate_to_attitude_delay=0.0, early_in_air_thrust=0.0)


def custom_mode(main: int, sub: int = 0) -> int:
    """PX4 custom_mode word for a main/sub mode pair."""
    return (int(main) << 16) | (int(sub) << 24)


def decode_custom_mode(cm: int) -> tuple[int, int]:
    """(main, sub) from a PX4 custom_mode word: main = (cm >> 16) & 0xFF, sub = (cm >> 24) & 0xFF."""
    return (int(cm) >> 16) & 0xFF, (int(cm) >> 24) & 0xFF


@dataclass(kw_only=True)
class StreamRates:
    """Telemetry rates [Hz] (0 = off); PX4's onboard-link defaults are similar."""

    heartbeat: float = param(1.0, unit="Hz", lo=0.0, hi=50.0, doc="HEARTBEAT")
    sys_status: float = param(2.0, unit="Hz", lo=0.0, hi=50.0, doc="SYS_STATUS")
    extended_sys_state: float = param(5.0, unit="Hz", lo=0.0, hi=50.0, doc="EXTENDED_SYS_STATE")
    home_position: float = param(0.5, unit="Hz", lo=0.0, hi=50.0, doc="HOME_POSITION")
    attitude: float = param(50.0, unit="Hz", lo=0.0, hi=250.0, doc="ATTITUDE")
    attitude_quaternion: float = param(50.0, unit="Hz", lo=0.0, hi=250.0, doc="ATTITUDE_QUATERNION")
    local_position_ned: float = param(50.0, unit="Hz", lo=0.0, hi=250.0, doc="LOCAL_POSITION_NED")
    odometry: float = param(50.0, unit="Hz", lo=0.0, hi=250.0, doc="ODOMETRY")
    global_position_int: float = param(10.0, unit="Hz", lo=0.0, hi=250.0, doc="GLOBAL_POSITION_INT")


@dataclass(kw_only=True)
class EndpointConfig:
    """Configuration of the PX4-like endpoint (``seal_sim/config/px4_endpoint.yaml``)."""

    url: str = param("udpout:127.0.0.1:14540", doc="MAVLink link (PX4 SITL sends its offboard link to udp 14540)")
    allow_remote: bool = param(False, doc="allow a non-loopback host in url")
    system_id: int = param(1, lo=1, hi=255, doc="MAVLink system id of the vehicle")
    component_id: int = param(1, lo=1, hi=255, doc="MAVLink component id (1 = autopilot)")
    rate_hz: float = param(250.0, unit="Hz", lo=50.0, hi=2000.0, doc="control/physics step rate")
    streams: StreamRates = field(default_factory=StreamRates, metadata=dict(doc="telemetry rates"))
    hover_throttle: float = param(-1.0, unit="", lt=1.0, lo=-1.0, doc="MPC_THR_HOVER; <= 0: the vehicle YAML's hover_throttle")
    offboard_loss_timeout: float = param(1.0, unit="s", gt=0.0, hi=60.0, doc="COM_OF_LOSS_T")
    offboard_loss_action: str = param("hold", choices=("hold", "land"), doc="COM_OBL_RC_ACT: Hold or Land")
    disarm_preflight: float = param(10.0, unit="s", gt=0.0, hi=3600.0, doc="COM_DISARM_PRFLT: auto-disarm if no take-off")
    disarm_land: float = param(2.0, unit="s", gt=0.0, hi=3600.0, doc="COM_DISARM_LAND: auto-disarm after landing")
    takeoff_altitude: float = param(2.5, unit="m", gt=0.0, hi=1000.0, doc="MIS_TAKEOFF_ALT above home")
    land_speed: float = param(0.7, unit="m/s", gt=0.0, hi=10.0, doc="MPC_LAND_SPEED")
    land_crawl_speed: float = param(0.3, unit="m/s", gt=0.0, hi=10.0, doc="MPC_LAND_CRWL: descent rate near the ground")
    land_crawl_altitude: float = param(1.0, unit="m", lo=0.0, hi=100.0, doc="MPC_LAND_ALT3: below this height descend at the crawl speed")
    prearm_failure: str = param("", doc="non-empty: pre-arm checks fail with this reason (arming is refused)")
    home_lat: float = param(47.397742, unit="deg", lo=-90.0, hi=90.0, doc="home latitude (PX4 SITL default)")
    home_lon: float = param(8.545594, unit="deg", lo=-180.0, hi=180.0, doc="home longitude")
    home_alt: float = param(488.0, unit="m", lo=-500.0, hi=9000.0, doc="home altitude AMSL")
    start: list[float] = param([0.0, 0.0, 0.0], unit="m", length=3, lo=-1e4, hi=1e4, doc="start position, world ENU (on the ground)")
    start_yaw: float = param(0.0, unit="rad", lo=-6.2832, hi=6.2832, doc="start heading (ENU yaw)")
    local_origin_at_start: bool = param(True, doc="local NED origin at the start (PX4 at boot); false: at the world origin")
    wind: list[float] = param([0.0, 0.0, 0.0], unit="m/s", length=3, lo=-50.0, hi=50.0, doc="constant wind, world ENU")
    battery_voltage: float = param(16.2, unit="V", gt=0.0, hi=100.0, doc="reported battery voltage")
    battery_drain: float = param(0.02, unit="%/s", lo=0.0, hi=100.0, doc="battery percentage used per second armed")
    signing_key_file: str = param("", doc="MAVLink 2 signing key file (empty: signing off)")
    signing_key_env: str = param("", doc="environment variable holding the signing key")
    allow_unsigned: bool = param(False, doc="with signing on, still accept unsigned frames")
    gains: HoldGains = field(default_factory=HoldGains, metadata=dict(doc="hold controller gains"))
    realism: str = param("ideal", choices=("ideal", "px4_sih"),
                         doc="ideal: exact estimate and mode switches; px4_sih: PX4 v1.14 SIH's imperfections (module doc)")
    clock_start: str = param("takeoff", choices=("takeoff", "boot"),
                             doc="scenario time 0: the take-off (handshake with map_publisher_node) or boot")
    clock_start_height: float = param(0.3, unit="m", gt=0.0, hi=10.0,
                                      doc="take-off: height above home (= map_publisher_node's clock_start_height)")


def load_endpoint_config(path=None, overrides: dict | None = None) -> EndpointConfig:
    """EndpointConfig from the YAML (default ``seal_sim/config/px4_endpoint.yaml``), validated."""
    return load_config(EndpointConfig, path or package_config("seal_sim", "px4_endpoint.yaml"),
                       node_name="px4_endpoint", overrides=overrides)


# message ids of the streams, for SET_MESSAGE_INTERVAL / REQUEST_MESSAGE
STREAM_IDS = {
    M.MAVLINK_MSG_ID_HEARTBEAT: "heartbeat", M.MAVLINK_MSG_ID_SYS_STATUS: "sys_status",
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: "extended_sys_state", M.MAVLINK_MSG_ID_HOME_POSITION: "home_position",
    M.MAVLINK_MSG_ID_ATTITUDE: "attitude", M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: "attitude_quaternion",
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: "local_position_ned", M.MAVLINK_MSG_ID_ODOMETRY: "odometry",
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: "global_position_int",
}
EARTH_RADIUS = 6_378_137.0


class Px4Endpoint:
    """The endpoint: a plant (``step(cmd, wind, dt)``, ``state``, ``landed``, ``crashed``) + a MAVLink link.

    plant: a :class:`seal_sim.core.plant.Plant` (or anything with its interface); vehicle: its
    VehicleParams. link: a :class:`MavlinkLink` (default: built from ``cfg.url``). Events worth a
    log line are appended to :attr:`events` (list of str) and sent as STATUSTEXT.
    """

    def __init__(self, cfg: EndpointConfig, plant, vehicle: VehicleParams, link: MavlinkLink | None = None):
        self.cfg, self.plant, self.vp = cfg, plant, vehicle
        key = load_signing_key(cfg.signing_key_file, cfg.signing_key_env)
        self.link = link or MavlinkLink(cfg.url, cfg.system_id, cfg.component_id, allow_remote=cfg.allow_remote,
                                        signing_key=key, allow_unsigned=cfg.allow_unsigned)
        self.dt = 1.0 / cfg.rate_hz
        #: [s] a starved process integrates everything it missed up to this much (keeps scenario time and the
        #: moving obstacles in step with the wall clock); beyond it the time is skipped
        self.max_catch_up = 5.0
        self.t = 0.0
        self._rx_t = 0.0
        self._state: State | None = None
        self.params = {
            "MPC_THR_HOVER": cfg.hover_throttle if cfg.hover_throttle > 0 else vehicle.hover_throttle,
            "COM_OF_LOSS_T": cfg.offboard_loss_timeout,
            "COM_OBL_RC_ACT": 1.0 if cfg.offboard_loss_action == "hold" else 2.0,  # PX4: 1 Hold, 2 Land
            "COM_DISARM_PRFLT": cfg.disarm_preflight,
            "COM_DISARM_LAND": cfg.disarm_land,
            "MIS_TAKEOFF_ALT": cfg.takeoff_altitude,
            "MPC_LAND_SPEED": cfg.land_speed,
        }
        self.rates = {k: float(getattr(cfg.streams, k)) for k in STREAM_IDS.values()}
        self._next = {k: 0.0 for k in self.rates}
        self.mode = MODES["POSCTL"]
        self.armed = False
        self.armed_t = 0.0
        self.took_off = False
        self.landed_since: float | None = None
        self.setpoint: dict | None = None
        self.setpoint_t = -math.inf
        self.setpoint_count = 0
        self.hold_p = np.asarray(cfg.start, float).copy()
        self.hold_yaw = cfg.start_yaw
        self.takeoff_z = 0.0
        self.home = np.asarray(cfg.start, float).copy()
        #: world ENU position of the local (EKF) origin: PX4 puts it where it boots, unless told otherwise
        self.local_origin = self.home.copy() if cfg.local_origin_at_start else np.zeros(3)
        self.battery = 100.0
        self.events: list[str] = []
        self.counters = {"commands": 0, "setpoints": 0, "unsupported": 0, "invalid": 0, "bad_data": 0}
        self._wind = np.asarray(cfg.wind, float)
        self._cmd = Command(thrust=vehicle.thrust_min)
        #: boot time [s] of scenario time 0 (None: held at 0 until the take-off); see the module docstring
        self.clock_origin: float | None = 0.0 if cfg.clock_start == "boot" else None
        self._set_clock = getattr(plant, "set_clock", None)  # a scenario plant follows the scenario clock
        self.plant.reset(State.from_euler(self.home, [0, 0, 0], [0.0, 0.0, cfg.start_yaw]), thrust=vehicle.thrust_min)
        self.imperfect = dict(PX4_SIH_IMPERFECTIONS if cfg.realism == "px4_sih" else IDEAL)
        self._est_err = np.asarray(self.imperfect["estimate_offset"], float).copy()  # [m, ENU] estimate - truth
        self._est_at_arm: float | None = None  # estimated height [m] above the local origin at arming
        self._rate_hold: tuple | None = None  # (until [s], the last rate setpoint) during a rate -> attitude switch

    # ------------------------------------------------------------------ helpers
    @property
    def mode_name(self) -> str:
        return MODE_NAMES.get(self.mode, f"{self.mode}")

    @property
    def prearm_ok(self) -> bool:
        return not self.cfg.prearm_failure

    @property
    def hover_throttle(self) -> float:
        return float(self.params["MPC_THR_HOVER"])

    @property
    def scenario_time(self) -> float:
        """Scenario time [s]: 0 until the clock started, then boot time since the origin."""
        return 0.0 if self.clock_origin is None else max(0.0, round(self.t - self.clock_origin, 9))

    def _check_clock_start(self, p_ned) -> None:
        """Take-off rule on a position message about to be sent (its float32 z, as the bridge reads it): height
        above home, or with an imperfect estimate above the estimate at arming (the bridge's ground anchor)."""
        if self.cfg.realism != "ideal":
            if self._est_at_arm is None:
                return
            h = -float(np.float32(p_ned[2])) - self._est_at_arm
        else:
            h = -float(np.float32(p_ned[2])) + float(self.local_origin[2] - self.home[2])
        if h >= self.cfg.clock_start_height:
            self.clock_origin = self.t
            if self._set_clock is not None:
                self.events.append(f"scenario clock started: take-off, {h:.3f} m above home at boot time {self.t:.3f} s")

    def offboard_alive(self, now: float | None = None) -> bool:
        """True when an offboard setpoint arrived within COM_OF_LOSS_T."""
        now = self.t if now is None else now
        return now - self.setpoint_t <= self.params["COM_OF_LOSS_T"]

    @property
    def state(self) -> State:
        """The vehicle state (cached per control step: building a State costs more than a plant step)."""
        if self._state is None:
            self._state = self.plant.state
        return self._state

    @property
    def landed(self) -> bool:
        s = self.state
        return bool(self.plant.landed or (s.p[2] - self.home[2] < 0.05 and abs(s.v[2]) < 0.1 and not self.took_off))

    def landed_state(self) -> int:
        early = self.imperfect["early_in_air_thrust"]
        if (early > 0 and self.armed and self.mode == MODES["OFFBOARD"]
                and self._cmd.thrust > early * self.vp.hover_thrust):
            return M.MAV_LANDED_STATE_IN_AIR  # PX4's land detector: in_air while the vehicle still stands
        if self.landed:
            return M.MAV_LANDED_STATE_ON_GROUND
        if self.mode == MODES["AUTO.LAND"]:
            return M.MAV_LANDED_STATE_LANDING
        if self.mode == MODES["AUTO.TAKEOFF"]:
            return M.MAV_LANDED_STATE_TAKEOFF
        return M.MAV_LANDED_STATE_IN_AIR

    def statustext(self, severity: int, text: str) -> None:
        self.events.append(text)
        if self.link.is_open:
            self.link.send(self.link.mav.statustext_encode(severity, text[:50].encode()))

    def _set_mode(self, name: str, why: str = "") -> None:
        if MODES[name] == self.mode:
            return
        s = self.plant.state
        if name in ("AUTO.LOITER", "POSCTL", "MANUAL", "AUTO.LAND"):
            self.hold_p = s.p.copy()
            self.hold_yaw = float(s.euler[2])
        self.mode = MODES[name]
        if why:
            self.statustext(M.MAV_SEVERITY_WARNING, why)

    def _disarm(self, why: str) -> None:
        if self.armed:
            self.armed = False
            self.took_off = False
            self.landed_since = None
            self.statustext(M.MAV_SEVERITY_INFO, why)
            if self.mode == MODES["AUTO.LAND"] or self.mode == MODES["AUTO.TAKEOFF"]:
                self.mode = MODES["AUTO.LOITER"]

    # ------------------------------------------------------------------ main loop
    def open(self) -> None:
        self.link.open()

    def close(self) -> None:
        self.link.close()

    def update(self, now: float) -> None:
        """Handle incoming messages, advance the plant to ``now`` [s since boot], apply the rules, stream."""
        if not self.link.is_open:
            try:
                self.link.open()
            except (OSError, ValueError) as e:  # ValueError: e.g. a serial URL without pyserial installed
                self.events.append(f"link open failed: {e}")
        if now - self.t > self.max_catch_up:  # paused (e.g. SIGSTOP): skip rather than replay it
            self.events.append(f"fell {now - self.t:.1f} s behind real time: skipped")
            self.t = round(now - self.max_catch_up, 9)
        self._state = None  # the plant may have been reset from outside
        self._rx_t = now  # messages read now arrived at some time <= now: stamp them with now
        for m in self.link.poll():
            try:
                self._handle(m)
            except Exception as e:  # noqa: BLE001 - a malformed message never stops the vehicle
                self.counters["invalid"] += 1
                self.events.append(f"ignored {m.get_type()}: {e}")
        steps = int(math.floor((now - self.t) / self.dt + 1e-9))
        sync = self._set_clock or (lambda _t: None)
        sync(self.scenario_time)  # the simulator's time is scenario time: held at 0 before the take-off, follows skips
        for _ in range(max(steps, 0)):
            self._rules()
            self._cmd = self._control()
            self.plant.step(self._cmd, self._wind, self.dt)
            self._state = None
            if self.landed:
                self._est_err += np.asarray(self.imperfect["ground_drift"], float) * self.dt
            self.t = round(self.t + self.dt, 9)
            sync(self.scenario_time)
            if self.armed:
                self.battery = max(self.battery - self.cfg.battery_drain * self.dt, 0.0)
        self._streams()

    # ------------------------------------------------------------------ rules and control
    def _rules(self) -> None:
        t = self.t
        landed = self.landed
        if self.armed and not landed:
            self.took_off = True
        if self.mode == MODES["OFFBOARD"] and not self.offboard_alive(t):
            action = "AUTO.LOITER" if self.params["COM_OBL_RC_ACT"] < 1.5 else "AUTO.LAND"
            self._set_mode(action, f"Failsafe: offboard signal lost, {'Hold' if action == 'AUTO.LOITER' else 'Land'}")
        if self.armed and not self.took_off and t - self.armed_t > self.params["COM_DISARM_PRFLT"] \
                and self.mode != MODES["AUTO.TAKEOFF"]:
            self._disarm("Disarmed: no takeoff (auto disarm)")
        if self.armed and self.took_off and landed:
            if self.landed_since is None:
                self.landed_since = t
            elif t - self.landed_since > self.params["COM_DISARM_LAND"]:
                self._disarm("Landing detected, disarmed")
        else:
            self.landed_since = None
        if self.mode == MODES["AUTO.TAKEOFF"] and self.armed:
            if self.state.p[2] >= self.takeoff_z - 0.1:
                self.hold_p[2] = self.takeoff_z
                self.mode = MODES["AUTO.LOITER"]
                self.statustext(M.MAV_SEVERITY_INFO, "Takeoff complete, holding")

    def _control(self) -> Command:
        vp, g, s = self.vp, self.cfg.gains, self.state
        idle = Command(thrust=vp.thrust_min, t=self.t)
        if not self.armed:
            return idle
        if self.mode == MODES["OFFBOARD"] and self.setpoint is not None:
            sp = self.setpoint
            if self._rate_hold is not None and self.t < self._rate_hold[0] and not sp["type_mask"] & ATTITUDE_IGNORE:
                sp = self._rate_hold[1]
            thrust = self._cmd.thrust if sp["type_mask"] & THROTTLE_IGNORE else \
                throttle_to_thrust(sp["thrust"], vp, self.hover_throttle)
            rates_flu = frames.frd_to_flu(sp["rates_frd"])
            if sp["type_mask"] & ATTITUDE_IGNORE:
                return Command(thrust=thrust, rates=rates_flu, t=self.t)
            return attitude_command(s, sp["q_flu_enu"], thrust, vp, g, rates_ff=rates_flu, t=self.t)
        if self.mode == MODES["AUTO.TAKEOFF"]:
            return hold_command(s, [self.hold_p[0], self.hold_p[1], self.takeoff_z], np.zeros(3), self.hold_yaw,
                                vp, g, self.t)
        if self.landed and self.mode != MODES["OFFBOARD"]:
            return idle  # armed on the ground, sticks centred: motors at idle
        if self.mode == MODES["AUTO.LAND"]:
            ref = np.array([self.hold_p[0], self.hold_p[1], s.p[2]])
            crawl = s.p[2] - self.home[2] < self.cfg.land_crawl_altitude
            v_down = self.cfg.land_crawl_speed if crawl else self.params["MPC_LAND_SPEED"]
            return hold_command(s, ref, [0.0, 0.0, -v_down], self.hold_yaw, vp, g, self.t)
        return hold_command(s, self.hold_p, np.zeros(3), self.hold_yaw, vp, g, self.t)

    # ------------------------------------------------------------------ incoming
    def _for_me(self, m, ts_field="target_system", tc_field="target_component") -> bool:
        ts = getattr(m, ts_field, 0)
        tc = getattr(m, tc_field, 0)
        return ts in (0, self.cfg.system_id) and tc in (0, self.cfg.component_id)

    def _handle(self, m) -> None:
        typ = m.get_type()
        if typ == "BAD_DATA":
            self.counters["bad_data"] += 1
            return
        if m.get_srcSystem() == self.cfg.system_id and m.get_srcComponent() == self.cfg.component_id:
            return  # our own echo
        if typ == "SET_ATTITUDE_TARGET":
            if self._for_me(m):
                self._on_attitude_target(m)
        elif typ in ("COMMAND_LONG", "COMMAND_INT"):
            if self._for_me(m):
                self._on_command(m)
        elif typ == "SET_MODE":
            if m.target_system == self.cfg.system_id:
                ok, reason = self._request_mode(*decode_custom_mode(m.custom_mode))
                if not ok:
                    self.statustext(M.MAV_SEVERITY_CRITICAL, reason)
        elif typ in ("PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"):
            if self._for_me(m):
                self._on_param(m)
        elif typ in ("SET_POSITION_TARGET_LOCAL_NED", "SET_POSITION_TARGET_GLOBAL_INT", "SET_ACTUATOR_CONTROL_TARGET"):
            self.counters["unsupported"] += 1

    def _on_attitude_target(self, m) -> None:
        vals = [m.thrust, m.body_roll_rate, m.body_pitch_rate, m.body_yaw_rate]
        if not np.all(np.isfinite(vals)):
            self.counters["invalid"] += 1
            return
        q_wxyz = np.asarray(m.q, float)
        if not m.type_mask & ATTITUDE_IGNORE:
            if not np.all(np.isfinite(q_wxyz)) or abs(np.linalg.norm(q_wxyz) - 1.0) > 0.05:
                self.counters["invalid"] += 1
                return
            q_flu_enu = frames.quat_ned_frd_to_enu_flu(np.r_[q_wxyz[1:], q_wxyz[0]])
        else:
            q_flu_enu = np.array([0.0, 0.0, 0.0, 1.0])
        new = dict(type_mask=int(m.type_mask), thrust=float(m.thrust), q_flu_enu=q_flu_enu, rates_frd=np.array(vals[1:], float))
        old = self.setpoint
        delay = self.imperfect["rate_to_attitude_delay"]
        if (delay > 0 and old is not None and old["type_mask"] & ATTITUDE_IGNORE and not new["type_mask"] & ATTITUDE_IGNORE
                and (self._rate_hold is None or self.t >= self._rate_hold[0])):
            self._rate_hold = (self.t + delay, old)  # PX4 v1.14: the old rate setpoint runs until attitude control is up
        self.setpoint = new
        self.setpoint_t = max(self._rx_t, self.t)
        self.setpoint_count += 1
        self.counters["setpoints"] += 1

    def _ack(self, m, command: int, result: int) -> None:
        self.link.send(self.link.mav.command_ack_encode(command, result, 0, 0, m.get_srcSystem(), m.get_srcComponent()))

    def _request_mode(self, main: int, sub: int) -> tuple[bool, str]:
        name = MODE_NAMES.get((main, sub if main == MAIN_AUTO else 0))
        if name is None:
            return False, f"Mode {main}/{sub} not supported"
        if name == "OFFBOARD" and not self.offboard_alive():
            return False, "Switching to Offboard is currently not available"
        if name == "AUTO.TAKEOFF":
            if not self.armed:
                return False, "Takeoff denied: disarmed"
            self.takeoff_z = self.home[2] + self.params["MIS_TAKEOFF_ALT"]
            self.hold_p = self.plant.state.p.copy()
        self._set_mode(name)
        return True, ""

    def _on_command(self, m) -> None:
        """COMMAND_LONG / COMMAND_INT: the supported commands (each acknowledged by its handler), others UNSUPPORTED."""
        self.counters["commands"] += 1
        cmd = m.command
        p = [x if math.isfinite(x) else 0.0 for x in (m.param1, m.param2, m.param3, m.param4)]  # NaN = unused
        p7 = m.z if m.get_type() == "COMMAND_INT" else m.param7
        handler = {M.MAV_CMD_DO_SET_MODE: self._cmd_set_mode, M.MAV_CMD_COMPONENT_ARM_DISARM: self._cmd_arm_disarm,
                   M.MAV_CMD_NAV_TAKEOFF: self._cmd_takeoff, M.MAV_CMD_NAV_LAND: self._cmd_land,
                   M.MAV_CMD_SET_MESSAGE_INTERVAL: self._cmd_message_interval,
                   M.MAV_CMD_REQUEST_MESSAGE: self._cmd_request_message,
                   M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: self._cmd_request_message}.get(cmd)
        if handler is None:
            self.counters["unsupported"] += 1
            self._ack(m, cmd, M.MAV_RESULT_UNSUPPORTED)
            return
        handler(m, cmd, p, p7)

    def _cmd_set_mode(self, m, cmd, p, p7) -> None:
        if not int(p[0]) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            self._ack(m, cmd, M.MAV_RESULT_DENIED)
            return
        ok, reason = self._request_mode(int(p[1]), int(p[2]))
        if not ok:
            self.statustext(M.MAV_SEVERITY_CRITICAL, reason)
        self._ack(m, cmd, M.MAV_RESULT_ACCEPTED if ok else M.MAV_RESULT_DENIED)

    def _cmd_arm_disarm(self, m, cmd, p, p7) -> None:
        force = int(round(p[1])) == FORCE_MAGIC
        if p[0] > 0.5:
            reason = self._arm_check() if not force else ""
            if reason:
                self.statustext(M.MAV_SEVERITY_CRITICAL, reason)
                self._ack(m, cmd, M.MAV_RESULT_TEMPORARILY_REJECTED)
                return
            if not self.armed:
                self.armed, self.armed_t, self.took_off = True, self.t, False
                self._est_at_arm = float((self.state.p + self._est_err - self.local_origin)[2])  # the bridge's ground anchor
                self.hold_p = self.plant.state.p.copy()
                self.statustext(M.MAV_SEVERITY_INFO, "Armed by external command")
            self._ack(m, cmd, M.MAV_RESULT_ACCEPTED)
            return
        if self.armed and not self.landed and not force:
            self.statustext(M.MAV_SEVERITY_CRITICAL, "Disarming denied: not landed")
            self._ack(m, cmd, M.MAV_RESULT_DENIED)
            return
        self._disarm("Disarmed by external command")
        self._ack(m, cmd, M.MAV_RESULT_ACCEPTED)

    def _cmd_takeoff(self, m, cmd, p, p7) -> None:
        if not self.armed:
            self.statustext(M.MAV_SEVERITY_CRITICAL, "Takeoff denied: disarmed")
            self._ack(m, cmd, M.MAV_RESULT_TEMPORARILY_REJECTED)
            return
        alt = (p7 - self.cfg.home_alt) if math.isfinite(p7) else self.params["MIS_TAKEOFF_ALT"]
        if not alt > 0.5:
            self._ack(m, cmd, M.MAV_RESULT_DENIED)
            return
        self.hold_p = self.plant.state.p.copy()
        self.takeoff_z = self.home[2] + alt
        self.mode = MODES["AUTO.TAKEOFF"]
        self._ack(m, cmd, M.MAV_RESULT_ACCEPTED)

    def _cmd_land(self, m, cmd, p, p7) -> None:
        self._set_mode("AUTO.LAND")
        self._ack(m, cmd, M.MAV_RESULT_ACCEPTED)

    def _cmd_message_interval(self, m, cmd, p, p7) -> None:
        name = STREAM_IDS.get(int(p[0]))
        if name is None:
            self._ack(m, cmd, M.MAV_RESULT_UNSUPPORTED)
            return
        iv = p[1]
        if iv == 0:
            self.rates[name] = float(getattr(self.cfg.streams, name))
        else:
            self.rates[name] = 0.0 if iv < 0 else min(1e6 / iv, self.cfg.rate_hz)
        self._ack(m, cmd, M.MAV_RESULT_ACCEPTED)

    def _cmd_request_message(self, m, cmd, p, p7) -> None:
        msg_id = M.MAVLINK_MSG_ID_AUTOPILOT_VERSION if cmd != M.MAV_CMD_REQUEST_MESSAGE else int(p[0])
        if msg_id == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            self._ack(m, cmd, M.MAV_RESULT_ACCEPTED)
            self._send_autopilot_version()
        elif msg_id in STREAM_IDS:
            self._ack(m, cmd, M.MAV_RESULT_ACCEPTED)
            self._send(STREAM_IDS[msg_id])
        else:
            self._ack(m, cmd, M.MAV_RESULT_UNSUPPORTED)

    def _arm_check(self) -> str:
        if not self.prearm_ok:
            return f"Preflight Fail: {self.cfg.prearm_failure}"
        if self.mode == MODES["OFFBOARD"] and not self.offboard_alive():
            return "Arming denied: offboard signal lost"
        if self.mode == MODES["AUTO.LAND"]:
            return "Arming denied: Land mode"
        if self.plant.crashed:
            return "Arming denied: vehicle crashed"
        return ""

    def _on_param(self, m) -> None:
        names = list(self.params)
        typ = m.get_type()
        if typ == "PARAM_REQUEST_LIST":
            for i, n in enumerate(names):
                self._param_value(n, i)
            return
        pid = m.param_id.decode(errors="ignore") if isinstance(m.param_id, bytes) else str(m.param_id)
        pid = pid.rstrip("\x00")
        if typ == "PARAM_REQUEST_READ" and m.param_index >= 0:
            if m.param_index < len(names):
                self._param_value(names[m.param_index], m.param_index)
            return
        if pid not in self.params:
            return  # PX4 stays silent for unknown parameters
        if typ == "PARAM_SET":
            val = float(m.param_value)
            if pid == "MPC_THR_HOVER" and not 0.0 < val < 1.0 or not math.isfinite(val):
                self.statustext(M.MAV_SEVERITY_WARNING, f"{pid}: value {val} rejected")
            else:
                self.params[pid] = val
        self._param_value(pid, names.index(pid))

    def _param_value(self, name: str, index: int) -> None:
        self.link.send(self.link.mav.param_value_encode(name.encode(), float(self.params[name]),
                                                         M.MAV_PARAM_TYPE_REAL32, len(self.params), index))

    # ------------------------------------------------------------------ outgoing
    def _streams(self) -> None:
        snap = None
        for name, rate in self.rates.items():
            if rate <= 0 or self.t < self._next[name]:
                continue
            self._next[name] = max(self._next[name] + 1.0 / rate, self.t)
            snap = snap or self._snapshot()
            self._send(name, snap)

    def _snapshot(self) -> tuple:
        """The state in PX4's frames: (R FRD->NED, q (w, x, y, z), rates FRD, p NED from home, v NED)."""
        s = self.state
        R_nf = frames.rot_enu_flu_to_ned_frd(s.R)
        q_nf = frames.rot_to_quat(R_nf)  # (x, y, z, w)
        q_wxyz = [float(q_nf[3]), float(q_nf[0]), float(q_nf[1]), float(q_nf[2])]
        p, v = s.p + self._est_err, s.v
        if self.landed:
            v = v + np.asarray(self.imperfect["ground_velocity"], float)
        else:
            p = p + np.array([0.0, 0.0, self.imperfect["air_height_error"]])
        return R_nf, q_wxyz, frames.flu_to_frd(s.w), frames.enu_to_ned(p - self.local_origin), frames.enu_to_ned(v)

    def _send(self, name: str, snap: tuple | None = None) -> None:
        mav = self.link.mav
        if mav is None:
            return
        ms, us = int(self.t * 1000) & 0xFFFFFFFF, int(self.t * 1e6)
        if snap is None:  # a one-off message (REQUEST_MESSAGE): from the current plant state
            self._state = None
            snap = self._snapshot()
        R_nf, q_wxyz, w_frd, p_ned, v_ned = snap
        if self.clock_origin is None and (name == "odometry" or name == "local_position_ned"
                                          and self.rates["odometry"] <= 0):
            self._check_clock_start(p_ned)
        if name == "heartbeat":
            base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
            if self.mode[0] in (MAIN_POSCTL, MAIN_AUTO, MAIN_OFFBOARD):
                base |= M.MAV_MODE_FLAG_GUIDED_ENABLED
            if self.mode[0] == MAIN_AUTO:
                base |= M.MAV_MODE_FLAG_AUTO_ENABLED
            if self.armed:
                base |= M.MAV_MODE_FLAG_SAFETY_ARMED
            status = M.MAV_STATE_ACTIVE if self.armed else M.MAV_STATE_STANDBY
            self.link.send(mav.heartbeat_encode(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, base,
                                                custom_mode(*self.mode), status, 3))
        elif name == "sys_status":
            health = SENSORS if self.prearm_ok else SENSORS & ~M.MAV_SYS_STATUS_PREARM_CHECK
            self.link.send(mav.sys_status_encode(SENSORS, SENSORS, health, 200, int(self.cfg.battery_voltage * 1000),
                                                 -1, int(round(self.battery)), 0, 0, 0, 0, 0, 0))
        elif name == "extended_sys_state":
            self.link.send(mav.extended_sys_state_encode(M.MAV_VTOL_STATE_UNDEFINED, self.landed_state()))
        elif name == "home_position":
            h = frames.enu_to_ned(self.home - self.local_origin)  # home in the local frame
            self.link.send(mav.home_position_encode(int(self.cfg.home_lat * 1e7), int(self.cfg.home_lon * 1e7),
                                                    int(self.cfg.home_alt * 1000), *map(float, h), [1.0, 0.0, 0.0, 0.0],
                                                    0.0, 0.0, 0.0, us))
        elif name == "attitude":
            e = frames.rot_to_euler(R_nf)
            self.link.send(mav.attitude_encode(ms, *map(float, e), *map(float, w_frd)))
        elif name == "attitude_quaternion":
            self.link.send(mav.attitude_quaternion_encode(ms, *q_wxyz, *map(float, w_frd)))
        elif name == "local_position_ned":
            self.link.send(mav.local_position_ned_encode(ms, *map(float, p_ned), *map(float, v_ned)))
        elif name == "odometry":
            v_frd = R_nf.T @ v_ned  # PX4 sends the velocity in the child (body FRD) frame
            nan21 = [math.nan] + [0.0] * 20
            self.link.send(mav.odometry_encode(us, M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_BODY_FRD, *map(float, p_ned),
                                               q_wxyz, *map(float, v_frd), *map(float, w_frd), nan21, nan21, 0,
                                               M.MAV_ESTIMATOR_TYPE_NAIVE, 100))
        elif name == "global_position_int":
            p_ned = p_ned - frames.enu_to_ned(self.home - self.local_origin)  # from home
            lat0 = math.radians(self.cfg.home_lat)
            lat = self.cfg.home_lat + math.degrees(p_ned[0] / EARTH_RADIUS)
            lon = self.cfg.home_lon + math.degrees(p_ned[1] / (EARTH_RADIUS * math.cos(lat0)))
            hdg = int(round(math.degrees(frames.rot_to_euler(R_nf)[2]) % 360 * 100)) % 36000
            self.link.send(mav.global_position_int_encode(
                ms, int(lat * 1e7), int(lon * 1e7), int((self.cfg.home_alt - p_ned[2]) * 1000), int(-p_ned[2] * 1000),
                int(v_ned[0] * 100), int(v_ned[1] * 100), int(v_ned[2] * 100), hdg))

    def _send_autopilot_version(self) -> None:
        caps = (M.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT)
        self.link.send(self.link.mav.autopilot_version_encode(caps, (1 << 24) | (15 << 16), 0, 0, 0, [0] * 8, [0] * 8,
                                                              [0] * 8, 0, 0, 0x5EA1))

    def status(self) -> dict:
        """A snapshot for logs and tests."""
        s = self.plant.state
        return dict(t=self.t, scenario_time=self.scenario_time, clock_origin=self.clock_origin, mode=self.mode_name,
                    armed=self.armed, landed=self.landed, position=s.p.tolist(),
                    offboard_alive=self.offboard_alive(), setpoints=self.setpoint_count, counters=dict(self.counters),
                    link=dict(rx=self.link.rx_messages, bad_data=self.link.rx_bad_data,
                              bad_signature=self.link.rx_bad_signature))


class SimulatorPlant:
    """Adapter giving a :class:`seal_sim.core.simulator.Simulator` the plant interface the endpoint drives.

    The scenario's wind, obstacles and events apply (the endpoint's own ``wind`` is ignored); the
    state PX4 would report is the simulator's *measured* odometry (noise/latency as configured).
    New simulator events (collision, goal_reached, ...) are collected in :attr:`new_events`.
    :meth:`set_clock` sets the simulator's scenario time before a step (the endpoint holds it at 0
    until the take-off: the simulator's time is its scenario time, which drives the moving obstacles).
    """

    def __init__(self, sim):
        self.sim = sim
        self.new_events: list[dict] = []
        self._n = len(sim.events)

    def reset(self, state: State, thrust: float | None = None) -> None:
        self.sim.reset()
        self.sim.plant.reset(state, thrust)
        self.sim._measured = self.sim.plant.state  # the measured state starts where the plant now is
        self._n = len(self.sim.events)

    def set_clock(self, t: float) -> None:
        """Scenario time [s] of the next step (the simulator's clock; its plant state is untouched)."""
        self.sim.plant._t = round(float(t), 9)

    def step(self, cmd: Command, wind, dt: float) -> None:
        self.sim.step(cmd, dt)
        if len(self.sim.events) > self._n:
            self.new_events.extend(self.sim.events[self._n:])
            self._n = len(self.sim.events)

    @property
    def state(self) -> State:
        return self.sim.measured_state

    @property
    def landed(self) -> bool:
        return self.sim.plant.landed

    @property
    def crashed(self) -> bool:
        return self.sim.plant.crashed or any(e["type"] == "collision" for e in self.sim.events)


def make_endpoint(cfg: EndpointConfig, scenario: str = "", seed: int | None = None) -> Px4Endpoint:
    """An endpoint on a bare plant (``seal_sim/config/plant.yaml``) or on a scenario's simulator.

    With a scenario the vehicle starts on the ground below the scenario's start position, with
    its heading, and the scenario's wind/obstacles/events apply. As on PX4 the local (EKF) origin is
    where the vehicle boots (unless ``local_origin_at_start`` is false): the bridge's ``world_offset``
    (= the start on the ground) puts the telemetry into the map's frame, as it must for PX4 SITL.
    The scenario's ``time_limit`` is not applied (a launcher or ``map_publisher_node``'s referee
    limits runs); the scenario clock starts at the take-off (``clock_start``, module docstring).
    """
    from .plant import Plant, load_plant_params

    if not scenario:
        pp = load_plant_params()
        return Px4Endpoint(cfg, Plant(pp, seed=seed or 0), pp.vehicle)
    from .scenario import load_scenario, scenario_path
    from .simulator import Simulator

    # no time limit: the referee/launcher limits runs (with clock_start: boot the start-up would count too)
    sc = load_scenario(scenario_path(scenario), overrides={"time_limit": 1e9})
    sim = Simulator(sc, seed=seed)
    ground = sc.plant_params.ground_z
    start = [float(sc.start.position[0]), float(sc.start.position[1]), float(ground)]
    cfg = EndpointConfig(**{**{f: getattr(cfg, f) for f in cfg.__dataclass_fields__}, "start": start,
                            "start_yaw": float(sc.start.yaw)})
    return Px4Endpoint(cfg, SimulatorPlant(sim), sc.plant_params.vehicle)
