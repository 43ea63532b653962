"""Converters between SEAL-py types and standard ROS 2 messages (the only module here that imports messages).

None of these needs ``rclpy.init()``. Readers validate: a message holding NaN/Inf, a zero
quaternion, a wrong frame or non-increasing trajectory stamps raises ``ValueError`` with
the reason, so a node can log it and drop the message. Conventions: see
``seal_msgs_py.frames`` and ``seal_msgs_py.topics`` (the ``/seal/cmd`` and disturbance
layouts are documented there).
"""
from __future__ import annotations

import json
import math

import numpy as np
from builtin_interfaces.msg import Duration as DurationMsg
from builtin_interfaces.msg import Time as TimeMsg
from geometry_msgs.msg import (
    Point,
    Pose,
    PoseStamped,
    Quaternion,
    Transform,
    Twist,
    TwistStamped,
    Vector3,
    WrenchStamped,
)
from nav_msgs.msg import Odometry, Path
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import PointCloud2, PointField
from std_msgs.msg import ColorRGBA, Header, String
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint
from visualization_msgs.msg import Marker

from . import frames
from .topics import FRAME_BODY, FRAME_WORLD, QosSpec
from .types import Command, Disturbance, Obstacle, State, Trajectory


# --------------------------------------------------------------------------- QoS, time
def qos_profile(spec: QosSpec):
    """rclpy ``QoSProfile`` for a :class:`~seal_msgs_py.topics.QosSpec`."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=spec.depth,
        reliability=ReliabilityPolicy.RELIABLE if spec.reliability == "reliable" else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if spec.durability == "transient_local" else DurabilityPolicy.VOLATILE,
    )


def time_to_msg(t: float) -> TimeMsg:
    """``builtin_interfaces/Time`` from seconds (>= 0, finite)."""
    if not math.isfinite(t) or t < 0:
        raise ValueError(f"time must be finite and >= 0, got {t}")
    ns = int(round(t * 1e9))
    return TimeMsg(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def time_from_msg(msg) -> float:
    """Seconds from a ``builtin_interfaces/Time`` or ``Duration``."""
    return msg.sec + msg.nanosec * 1e-9


def _stamp_ns(msg) -> int:
    """A message's header stamp as integer nanoseconds (exact: used to match stamps)."""
    st = msg.header.stamp
    return int(st.sec) * 1_000_000_000 + int(st.nanosec)


def duration_to_msg(d: float) -> DurationMsg:
    if not math.isfinite(d) or d < 0:
        raise ValueError(f"duration must be finite and >= 0, got {d}")
    ns = int(round(d * 1e9))
    return DurationMsg(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def clock_to_msg(t: float) -> Clock:
    """``rosgraph_msgs/Clock`` for simulated time t [s]."""
    return Clock(clock=time_to_msg(t))


def clock_from_msg(msg: Clock) -> float:
    return time_from_msg(msg.clock)


def header(t: float, frame_id: str = FRAME_WORLD) -> Header:
    return Header(stamp=time_to_msg(t), frame_id=frame_id)


def _finite(name: str, *vals):
    for v in vals:
        if not np.all(np.isfinite(v)):
            raise ValueError(f"{name} holds NaN or Inf")


def vector3(v) -> Vector3:
    """geometry_msgs/Vector3 of a 3-vector."""
    return Vector3(x=float(v[0]), y=float(v[1]), z=float(v[2]))


def point(v) -> Point:
    """geometry_msgs/Point of a 3-vector [m]."""
    return Point(x=float(v[0]), y=float(v[1]), z=float(v[2]))


def _from_vec3(m) -> np.ndarray:
    return np.array([m.x, m.y, m.z], dtype=float)


def _quat_msg(q) -> Quaternion:
    return Quaternion(x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3]))


def _quat_from_msg(m, what: str) -> np.ndarray:
    q = np.array([m.x, m.y, m.z, m.w], dtype=float)
    _finite(what, q)
    n = np.linalg.norm(q)
    if abs(n - 1.0) > 1e-2:
        raise ValueError(f"{what} is not a unit quaternion (norm {n:.4g})")
    return frames.quat_normalize(q)


def _check_frame(got: str, want: str, what: str):
    if got not in (want, ""):
        raise ValueError(f"{what}: frame_id '{got}' is not '{want}'")


# --------------------------------------------------------------------------- odometry, pose
def state_to_odometry(s: State, frame_id: str = FRAME_WORLD, child_frame_id: str = FRAME_BODY) -> Odometry:
    """``nav_msgs/Odometry``: pose in ``frame_id`` (world), twist in ``child_frame_id`` (body FLU)."""
    s.check_finite()
    m = Odometry()
    m.header = header(s.t, frame_id)
    m.child_frame_id = child_frame_id
    m.pose.pose = Pose(position=Point(x=float(s.p[0]), y=float(s.p[1]), z=float(s.p[2])), orientation=_quat_msg(s.q))
    m.twist.twist = Twist(linear=vector3(s.v_body), angular=vector3(s.w))
    return m


def odometry_to_state(m: Odometry) -> State:
    """:class:`State` from ``nav_msgs/Odometry`` (twist read as body FLU, rotated to world)."""
    _check_frame(m.header.frame_id, FRAME_WORLD, "odometry")
    p = _from_vec3(m.pose.pose.position)
    q = _quat_from_msg(m.pose.pose.orientation, "odometry orientation")
    vb = _from_vec3(m.twist.twist.linear)
    w = _from_vec3(m.twist.twist.angular)
    _finite("odometry", p, vb, w)
    with np.errstate(over="ignore", invalid="ignore"):
        v = frames.quat_rotate(q, vb)
    _finite("odometry velocity (rotated to world)", v)  # a huge body velocity can overflow
    return State(p=p, v=v, q=q, w=w, t=time_from_msg(m.header.stamp))


def pose_stamped(p, t: float, yaw: float = 0.0, frame_id: str = FRAME_WORLD) -> PoseStamped:
    """``geometry_msgs/PoseStamped`` at position p (3,) [m] with heading yaw [rad]."""
    _finite("pose", np.asarray(p, float), yaw)
    q = frames.yaw_to_quat(yaw)
    return PoseStamped(header=header(t, frame_id),
                       pose=Pose(position=Point(x=float(p[0]), y=float(p[1]), z=float(p[2])), orientation=_quat_msg(q)))


def pose_stamped_to_goal(m: PoseStamped):
    """``(position (3,) [m], yaw [rad], t [s])`` from a goal pose (a zero quaternion means yaw 0)."""
    _check_frame(m.header.frame_id, FRAME_WORLD, "goal pose")
    p = _from_vec3(m.pose.position)
    _finite("goal pose position", p)
    o = m.pose.orientation
    if o.x == o.y == o.z == o.w == 0.0:
        yaw = 0.0
    else:
        yaw = float(frames.quat_to_euler(_quat_from_msg(o, "goal pose orientation"))[2])
    return p, yaw, time_from_msg(m.header.stamp)


# --------------------------------------------------------------------------- command
def command_to_msg(c: Command) -> TwistStamped:
    """``/seal/cmd`` layout: twist.linear.z = thrust [N], twist.angular = body rates [rad/s, FLU]."""
    c.check_finite()
    m = TwistStamped()
    m.header = header(c.t, FRAME_BODY)
    m.twist.linear = Vector3(x=0.0, y=0.0, z=float(c.thrust))
    m.twist.angular = vector3(c.rates)
    return m


def msg_to_command(m: TwistStamped) -> Command:
    _check_frame(m.header.frame_id, FRAME_BODY, "command")
    thrust = float(m.twist.linear.z)
    rates = _from_vec3(m.twist.angular)
    _finite("command", thrust, rates)
    if thrust < 0:
        raise ValueError(f"command thrust {thrust} N is negative")
    return Command(thrust=thrust, rates=rates, t=time_from_msg(m.header.stamp))


# --------------------------------------------------------------------------- disturbance
def disturbance_to_msgs(d: Disturbance):
    """``(WrenchStamped F_hat, WrenchStamped rate/bound)`` with the same stamp (see topics)."""
    d.check_finite()
    w = WrenchStamped(header=header(d.t, FRAME_WORLD))
    w.wrench.force = vector3(d.force)
    rb = WrenchStamped(header=header(d.t, FRAME_WORLD))
    rb.wrench.force = vector3(d.force_rate)
    rb.wrench.torque = vector3(d.bound)
    return w, rb


def msgs_to_disturbance(w: WrenchStamped, rate_bound: WrenchStamped | None = None) -> Disturbance:
    """:class:`Disturbance` from the force message and (optionally) its rate/bound companion.

    Without the companion (or with one of another stamp) rate and bound are zero.
    """
    _check_frame(w.header.frame_id, FRAME_WORLD, "disturbance")
    f = _from_vec3(w.wrench.force)
    _finite("disturbance force", f)
    t = time_from_msg(w.header.stamp)
    rate = np.zeros(3)
    bound = np.zeros(3)
    if rate_bound is not None and abs(time_from_msg(rate_bound.header.stamp) - t) < 1e-9:
        rate = _from_vec3(rate_bound.wrench.force)
        bound = _from_vec3(rate_bound.wrench.torque)
        _finite("disturbance rate/bound", rate, bound)
        if np.any(bound < 0):
            raise ValueError("disturbance bound must be >= 0")
    return Disturbance(force=f, force_rate=rate, bound=bound, t=t)


class DisturbanceJoiner:
    """Joins ``/seal/disturbance`` and ``/seal/disturbance/rate_bound`` into one consistent estimate.

    The observer publishes the force ``F_hat`` and its companion (rate and bound) as two
    messages of one stamp; a subscriber may see them in either order, interleaved with the
    halves of neighbouring stamps, or miss one (best-effort QoS). An estimate is *complete*
    when both halves of one stamp are in; only complete estimates are handed out, so a
    consumer never mixes the force of one stamp with the bound of another and never sees a
    zero bound standing in for a companion that has not arrived yet.

    Feed every message to :meth:`force` / :meth:`rate_bound`. Each half is validated on
    arrival (frame, NaN/Inf, bound >= 0) and a bad one raises ``ValueError`` and is not
    stored, so it changes nothing. Each call returns the :class:`Disturbance` the message
    completed if that is now the newest complete estimate, else None. :meth:`latest` returns
    the newest complete estimate (by stamp; None before the first one) and never raises;
    :attr:`complete` says whether there is one.

    Unmatched halves wait in a small buffer (``pending`` per topic, newest kept); halves
    older than the newest complete estimate are dropped (they can never become the newest).
    A half stamped more than ``reset_s`` seconds before the newest complete estimate means
    the clock went back (a simulator episode restart): the joiner forgets everything and
    starts over from that message.
    """

    def __init__(self, pending: int = 8, reset_s: float = 1.0):
        if pending < 1 or not reset_s > 0:
            raise ValueError("DisturbanceJoiner: pending must be >= 1 and reset_s > 0")
        self._n, self._reset_ns = int(pending), int(reset_s * 1e9)
        self._forces: dict[int, np.ndarray] = {}  # stamp [ns] -> force (3,) [N], validated
        self._rates: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # stamp [ns] -> (rate, bound), validated
        self._latest: Disturbance | None = None
        self._latest_ns = -1

    @property
    def complete(self) -> bool:
        """True once a complete estimate (force, rate and bound of one stamp) has arrived."""
        return self._latest is not None

    def latest(self) -> Disturbance | None:
        """The newest complete estimate (None before the first one)."""
        return self._latest

    def reset(self) -> None:
        """Forget every half and the latest estimate."""
        self._forces.clear()
        self._rates.clear()
        self._latest, self._latest_ns = None, -1

    def force(self, msg: WrenchStamped) -> Disturbance | None:
        """Take a ``/seal/disturbance`` message; see the class doc."""
        _check_frame(msg.header.frame_id, FRAME_WORLD, "disturbance")
        f = _from_vec3(msg.wrench.force)
        _finite("disturbance force", f)
        return self._add(self._forces, _stamp_ns(msg), f)

    def rate_bound(self, msg: WrenchStamped) -> Disturbance | None:
        """Take a ``/seal/disturbance/rate_bound`` message; see the class doc."""
        _check_frame(msg.header.frame_id, FRAME_WORLD, "disturbance rate/bound")
        rate, bound = _from_vec3(msg.wrench.force), _from_vec3(msg.wrench.torque)
        _finite("disturbance rate/bound", rate, bound)
        if np.any(bound < 0):
            raise ValueError("disturbance bound must be >= 0")
        return self._add(self._rates, _stamp_ns(msg), (rate, bound))

    def _add(self, store: dict, ns: int, value) -> Disturbance | None:
        if self._latest is not None and ns < self._latest_ns - self._reset_ns:
            self.reset()  # the clock went back
        if ns <= self._latest_ns:
            return None  # not newer than the estimate in hand
        store[ns] = value
        if len(store) > self._n:
            del store[min(store)]
        if ns not in self._forces or ns not in self._rates:
            return None
        rate, bound = self._rates[ns]
        d = Disturbance(force=self._forces[ns], force_rate=rate, bound=bound, t=ns * 1e-9)
        self._latest, self._latest_ns = d, ns
        for s in (self._forces, self._rates):
            for k in [k for k in s if k <= ns]:
                del s[k]
        return d


# --------------------------------------------------------------------------- point clouds
_F32, _U32 = PointField.FLOAT32, PointField.UINT32


def _make_cloud(arr: np.ndarray, names, dtypes, t: float, frame_id: str) -> PointCloud2:
    m = PointCloud2()
    m.header = header(t, frame_id)
    m.height = 1
    m.width = int(arr.shape[0])
    offset = 0
    for n, dt in zip(names, dtypes):
        m.fields.append(PointField(name=n, offset=offset, datatype=_F32 if dt == "f4" else _U32, count=1))
        offset += 4
    m.is_bigendian = False
    m.point_step = offset
    m.row_step = offset * m.width
    m.is_dense = True
    m.data = arr.tobytes()
    return m


def _read_cloud(m: PointCloud2, names) -> np.ndarray:
    fields = {f.name: f for f in m.fields}
    missing = [n for n in names if n not in fields]
    if missing:
        raise ValueError(f"point cloud lacks fields {missing}")
    if m.is_bigendian:
        raise ValueError("big-endian point clouds are not supported")
    n = m.width * m.height
    if len(m.data) < n * m.point_step:
        raise ValueError("point cloud data is shorter than width*height*point_step")
    kinds = {PointField.FLOAT32: "<f4", PointField.FLOAT64: "<f8", PointField.UINT32: "<u4", PointField.INT32: "<i4"}
    dtype = {"names": [], "formats": [], "offsets": [], "itemsize": m.point_step}
    for name in names:
        f = fields[name]
        if f.datatype not in kinds:
            raise ValueError(f"point cloud field {name} has unsupported datatype {f.datatype}")
        dtype["names"].append(name)
        dtype["formats"].append(kinds[f.datatype])
        dtype["offsets"].append(f.offset)
    raw = np.frombuffer(bytes(m.data[: n * m.point_step]), dtype=np.dtype(dtype), count=n)
    return raw


def points_to_cloud(points, t: float, frame_id: str = FRAME_WORLD) -> PointCloud2:
    """``PointCloud2`` with float32 fields x y z from points (N, 3) [m] (e.g. occupied voxel centres)."""
    pts = np.asarray(points, dtype=np.float32).reshape(-1, 3)
    _finite("point cloud", pts)
    return _make_cloud(np.ascontiguousarray(pts), ("x", "y", "z"), ("f4",) * 3, t, frame_id)


def cloud_to_points(m: PointCloud2) -> np.ndarray:
    """Points (N, 3) float64 [m] from a cloud with x y z fields; non-finite points are dropped."""
    _check_frame(m.header.frame_id, FRAME_WORLD, "point cloud")
    raw = _read_cloud(m, ("x", "y", "z"))
    pts = np.stack([raw["x"], raw["y"], raw["z"]], axis=1).astype(float)
    return pts[np.all(np.isfinite(pts), axis=1)]


OBSTACLE_FIELDS = ("x", "y", "z", "vx", "vy", "vz", "radius", "height", "id")


def obstacles_to_cloud(obstacles, t: float, frame_id: str = FRAME_WORLD) -> PointCloud2:
    """Moving obstacles as a ``PointCloud2`` with fields x y z vx vy vz radius height (float32) id (uint32).

    Positions are predicted to ``t`` (the stamp) with each obstacle's constant velocity.
    """
    dt = np.dtype({"names": list(OBSTACLE_FIELDS), "formats": ["<f4"] * 8 + ["<u4"]})
    arr = np.zeros(len(obstacles), dtype=dt)
    for i, o in enumerate(obstacles):
        o.check_finite()
        p = o.predict(t)
        arr[i] = (p[0], p[1], p[2], o.velocity[0], o.velocity[1], o.velocity[2], o.radius, o.height, o.id)
    return _make_cloud(arr, OBSTACLE_FIELDS, ["f4"] * 8 + ["u4"], t, frame_id)


def cloud_to_obstacles(m: PointCloud2) -> list[Obstacle]:
    """Obstacles from the ``/seal/obstacles`` layout (``height`` optional, default 2 m)."""
    _check_frame(m.header.frame_id, FRAME_WORLD, "obstacles")
    has_h = any(f.name == "height" for f in m.fields)
    names = OBSTACLE_FIELDS if has_h else tuple(n for n in OBSTACLE_FIELDS if n != "height")
    raw = _read_cloud(m, names)
    t = time_from_msg(m.header.stamp)
    out = []
    for r in raw:
        vals = np.array([r[n] for n in names if n != "id"], dtype=float)
        _finite("obstacle", vals)
        out.append(Obstacle(id=int(r["id"]), position=vals[0:3], velocity=vals[3:6], radius=float(r["radius"]),
                            height=float(r["height"]) if has_h else 2.0, t=t))
    return out


# --------------------------------------------------------------------------- trajectory
def trajectory_to_msg(traj: Trajectory, dt: float = 0.05, joint_name: str = FRAME_BODY) -> MultiDOFJointTrajectory:
    """Sampled ``MultiDOFJointTrajectory``: stamp = start, every ``dt`` [s] and at every knot.

    Each point: transform = position + yaw quaternion, velocity.linear = v,
    velocity.angular.z = yaw rate, acceleration.linear = a, time_from_start.
    """
    ts = traj.sample_times(dt)
    (P, V, A), (Y, YR) = traj.sample(ts, orders=(0, 1, 2), yaw_orders=(0, 1))
    m = MultiDOFJointTrajectory()
    m.header = header(traj.t0, traj.frame_id)
    m.joint_names = [joint_name]
    for k, t in enumerate(ts):
        pt = MultiDOFJointTrajectoryPoint()
        pt.transforms = [Transform(translation=vector3(P[k]), rotation=_quat_msg(frames.yaw_to_quat(Y[k])))]
        pt.velocities = [Twist(linear=vector3(V[k]), angular=Vector3(x=0.0, y=0.0, z=float(YR[k])))]
        pt.accelerations = [Twist(linear=vector3(A[k]))]
        pt.time_from_start = duration_to_msg(t - traj.t0)
        m.points.append(pt)
    return m


#: plausibility limits of a received trajectory (a quadrotor's plan, not any polynomial): at most this many
#: points (the planner sends one per 0.05 s: 5000 points = 250 s; converting 50,000 stalled a controller tick for
#: ~4 s), at least this spacing [s] between points, at most this long [s], speeds and accelerations below these.
TRAJECTORY_MAX_POINTS = 5000
TRAJECTORY_MIN_SPACING = 1e-3
TRAJECTORY_MAX_DURATION = 3600.0
TRAJECTORY_MAX_SPEED = 100.0  # [m/s]
TRAJECTORY_MAX_ACCEL = 200.0  # [m/s^2]


def msg_to_trajectory(m: MultiDOFJointTrajectory) -> Trajectory:
    """Rebuild a :class:`Trajectory` by quintic Hermite interpolation (p, v, a continuous).

    Raises ValueError for a trajectory outside the plausibility limits ``TRAJECTORY_*`` (checked
    before any per-point work), non-finite values, times that do not increase or a bad frame.
    """
    _check_frame(m.header.frame_id, FRAME_WORLD, "trajectory")
    K = len(m.points)
    if K < 2:
        raise ValueError(f"trajectory needs >= 2 points, got {K}")
    if K > TRAJECTORY_MAX_POINTS:
        raise ValueError(f"trajectory has {K} points, more than the {TRAJECTORY_MAX_POINTS} a plan can have")
    t0 = time_from_msg(m.header.stamp)
    # one pass of plain attribute reads, then array maths: the controller converts every replan
    # (~100 points) between two 10 ms ticks (~1 ms this way; per-point numpy calls take ~8 ms)
    rows = []
    for k, pt in enumerate(m.points):
        if not pt.transforms:
            raise ValueError(f"trajectory point {k} has no transform")
        tr, rot, d = pt.time_from_start, pt.transforms[0].rotation, pt.transforms[0].translation
        vel = pt.velocities[0] if pt.velocities else None
        acc = pt.accelerations[0].linear if pt.accelerations else None
        rows.append((tr.sec + tr.nanosec * 1e-9, d.x, d.y, d.z, rot.x, rot.y, rot.z, rot.w,
                     *((vel.linear.x, vel.linear.y, vel.linear.z, vel.angular.z) if vel is not None else (0.0,) * 4),
                     *((acc.x, acc.y, acc.z) if acc is not None else (0.0,) * 3)))
    R = np.array(rows, dtype=float)
    ts, P, Q, V, YR, A = t0 + R[:, 0], R[:, 1:4], R[:, 4:8], R[:, 8:11], R[:, 11], R[:, 12:15]
    _finite("trajectory", R)
    Y = np.zeros(K)
    given = np.any(Q != 0.0, axis=1)  # an all-zero rotation means "no yaw given"
    if np.any(given):
        n = np.linalg.norm(Q[given], axis=1)
        bad = np.nonzero(np.abs(n - 1.0) > 1e-2)[0]
        if bad.size:
            k = int(np.nonzero(given)[0][bad[0]])
            raise ValueError(f"trajectory point {k} rotation is not a unit quaternion (norm {n[bad[0]]:.4g})")
        Y[given] = frames.quat_to_euler(Q[given] / n[:, None])[:, 2]
    gaps = np.diff(R[:, 0])
    if np.any(gaps <= 0):
        raise ValueError("trajectory time_from_start must be strictly increasing")
    if gaps.min() < TRAJECTORY_MIN_SPACING:
        raise ValueError(f"trajectory points {gaps.min():.3g} s apart (< {TRAJECTORY_MIN_SPACING} s)")
    if R[-1, 0] - R[0, 0] > TRAJECTORY_MAX_DURATION:
        raise ValueError(f"trajectory lasts {R[-1, 0] - R[0, 0]:.4g} s (> {TRAJECTORY_MAX_DURATION} s)")
    vmax, amax = float(np.max(np.linalg.norm(V, axis=1))), float(np.max(np.linalg.norm(A, axis=1)))
    if vmax > TRAJECTORY_MAX_SPEED or amax > TRAJECTORY_MAX_ACCEL:
        raise ValueError(f"trajectory speed {vmax:.4g} m/s / acceleration {amax:.4g} m/s^2 beyond what a quadrotor flies "
                         f"(limits {TRAJECTORY_MAX_SPEED} m/s, {TRAJECTORY_MAX_ACCEL} m/s^2)")
    return Trajectory.from_hermite(ts, P, V, A, yaw=Y, yaw_rate=YR)


def trajectory_to_path(traj: Trajectory, dt: float = 0.1) -> Path:
    """``nav_msgs/Path`` of the trajectory for RViz/Foxglove (poses every ``dt`` s)."""
    ts = traj.sample_times(dt)
    P, Y = traj.position(ts), traj.yaw_at(ts)
    m = Path(header=header(traj.t0, traj.frame_id))
    for k, t in enumerate(ts):
        m.poses.append(pose_stamped(P[k], float(t), float(Y[k]), traj.frame_id))
    return m


# --------------------------------------------------------------------------- type lookup
def message_class(type_name: str):
    """The Python class of a ROS message type ``pkg/msg/Type`` (or ``pkg/Type``)."""
    import importlib

    parts = type_name.split("/")
    if len(parts) == 3 and parts[1] == "msg":
        pkg, name = parts[0], parts[2]
    elif len(parts) == 2:
        pkg, name = parts
    else:
        raise ValueError(f"expected pkg/msg/Type, got {type_name!r}")
    try:
        return getattr(importlib.import_module(f"{pkg}.msg"), name)
    except (ImportError, AttributeError):
        raise ValueError(f"unknown message type {type_name!r}") from None


# --------------------------------------------------------------------------- events, markers
def event_to_msg(event: dict, stamp: float, min_clearance: float) -> String:
    """A scenario event (``seal_sim``'s dict: ``type``, ``t`` [s, scenario time], ``details``, ...) as the JSON
    on ``/seal/events``, with ``stamp`` [s, node / ROS time] and the run's ``min_clearance`` so far [m]."""
    return String(data=json.dumps({**event, "stamp": round(float(stamp), 9), "min_clearance": float(min_clearance)}))


def marker(ns: str, mid: int, kind: int, t: float, color, centre=None, scale=None, frame_id: str = FRAME_WORLD) -> Marker:
    """A visualization_msgs/Marker (``Marker.ADD``, identity orientation) stamped ``t`` [s]: ``kind`` a Marker type,
    ``color`` a ColorRGBA or (r, g, b, a), ``centre`` its position [m] and ``scale`` its size [m] if given."""
    c = color if isinstance(color, ColorRGBA) else ColorRGBA(r=float(color[0]), g=float(color[1]), b=float(color[2]),
                                                             a=float(color[3]))
    m = Marker(header=header(t, frame_id), ns=ns, id=int(mid), type=kind, action=Marker.ADD, color=c)
    m.pose.orientation.w = 1.0
    if centre is not None:
        m.pose.position = point(centre)
    if scale is not None:
        m.scale = vector3(scale)
    return m
