"""The time series of one flight that the report figures draw, from whatever the run recorded.

A :class:`FlightRecord` holds, on one time axis (seconds since the first goal was sent):

* the vehicle: position, speed, tracking error against the trajectory in force, the FRS error
  radius ``d_q - r_ego`` of that trajectory at that time (what the planner assumed the tracking
  error stays within), clearance to the static obstacles and to the moving ones (vehicle sphere
  to surface, the ground not counted) and the clearance the plan in force required
  (``d_q - r_ego + d_s`` static, ``d_q - r_ego + d_c`` moving: the plan's reference keeps
  ``d_q + d_s`` from the obstacles, so a vehicle within the FRS radius of it keeps ``d_s``);
* the command (collective thrust, body rates) and the limits (vehicle file, planner speed limit);
* the observer's ``F_hat`` and per-axis bound ``b_bar``, and the simulator's true disturbance
  force ``F`` where there is one;
* plans (when each took effect and why), run events, the moving obstacles at the vehicle's
  closest approach, and the FRS tube along the plans in force.

Two builders: :func:`from_closed_loop` (a ``closed_loop.fly(..., keep_trace=True)`` result) and
:func:`from_graph` (the launcher's monitor plus the run's ``flight.mcap``). Whatever a run did
not record is left empty and named in ``missing`` (panel -> reason); nothing here raises on
missing data.

Where each series comes from in the node graph: position and speed from
``/seal/sim/odom_true`` (the simulator's truth, published unless ``--headless``), else
``/seal/odom``; command from ``/seal/cmd``; ``F_hat`` from ``/seal/disturbance``, ``b_bar`` from
``/seal/disturbance/rate_bound`` (torque); true force from ``/seal/sim/disturbance_true``;
moving obstacles from ``/seal/obstacles`` (each sample predicted with its velocity to the
odometry stamps); the plans' FRS radii and clearances from the ``plan`` record of
``/seal/planner/state``; static geometry from the scenario. Without a recording
(``--no-record``) only what the monitor decoded is there (positions, plans, events).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


def _empty(*shape):
    return np.zeros((0, *shape))


@dataclass
class FlightRecord:
    """One flight's series (see the module docstring). Times [s] since the first goal; lengths [m];
    forces [N]; thrust [N]; rates [rad/s, FLU]; speed [m/s]."""

    title: str = ""
    source: str = ""  #: "headless", "graph (sim)", "graph (bridge)"
    t: np.ndarray = field(default_factory=_empty)  #: (K,) vehicle samples
    p: np.ndarray = field(default_factory=lambda: _empty(3))  #: (K, 3)
    speed: np.ndarray = field(default_factory=_empty)
    err: np.ndarray = field(default_factory=_empty)  #: (K,) |p - p_ref| against the trajectory in force
    err_radius: np.ndarray = field(default_factory=_empty)  #: (K,) d_q - r_ego in force (NaN: no FRS radius)
    clear_static: np.ndarray = field(default_factory=_empty)
    clear_moving: np.ndarray = field(default_factory=_empty)  #: (K,) to the nearest moving obstacle (inf: none)
    req_static: np.ndarray = field(default_factory=_empty)
    req_moving: np.ndarray = field(default_factory=_empty)
    t_cmd: np.ndarray = field(default_factory=_empty)
    thrust: np.ndarray = field(default_factory=_empty)
    rates: np.ndarray = field(default_factory=lambda: _empty(3))
    t_dist: np.ndarray = field(default_factory=_empty)
    F_hat: np.ndarray = field(default_factory=lambda: _empty(3))
    bound: np.ndarray = field(default_factory=lambda: _empty(3))
    t_true: np.ndarray = field(default_factory=_empty)
    F_true: np.ndarray = field(default_factory=lambda: _empty(3))
    plans: list = field(default_factory=list)  #: [{"t": effect time, "why": reason, "frs": radii known}]
    events: list = field(default_factory=list)  #: [{"t", "type", "position"}]
    limits: dict = field(default_factory=dict)  #: v_max, thrust_min/max, body_rate_max, d_s, d_c, r_ego
    closest: list = field(default_factory=list)  #: per moving obstacle: id, t, position, radius, height, clearance, vehicle
    tubes: list = field(default_factory=list)  #: [(P (n, 3), R (n,))] FRS radius d_q along the plans in force
    trajectories: list = field(default_factory=list)  #: seal_msgs_py Trajectory per plan (on the run's clock: t_origin + t)
    t_origin: float = 0.0  #: the time [s] of the first goal on the run's own clock (subtracted from every series)
    missing: dict = field(default_factory=dict)  #: panel -> why it has no data


# --------------------------------------------------------------------------- geometry
def static_clearance(P: np.ndarray, scenario, r_ego: float) -> np.ndarray:
    """Gap [m] between the vehicle sphere (radius r_ego) at each P (K, 3) and the nearest static
    obstacle of ``scenario`` (boxes and cylinders, not the ground); inf without obstacles."""
    from seal_sim.core.plant import clearance

    arr = scenario.arrays()
    if not (len(arr.boxes) or len(arr.cylinders)):
        return np.full(len(P), np.inf)
    no_mov, no_wp, tmp = np.zeros((0, 8)), np.zeros((0, 3)), np.zeros(4)
    return np.array([clearance(p[0], p[1], p[2], 0.0, arr.boxes, arr.cylinders, no_mov, no_wp, tmp)[0]
                     for p in P]) - r_ego


def cylinder_gap(P: np.ndarray, C: np.ndarray, radius, height, r_ego: float) -> np.ndarray:
    """Gap [m] from the vehicle sphere at P (K, 3) to vertical cylinders centred at C (K, 3)
    (``radius``, ``height``: scalars or (K,)): the simulator's signed cylinder distance - r_ego."""
    from seal_sim.core.plant import sd_cylinder

    radius = np.broadcast_to(np.asarray(radius, float), len(P))
    height = np.broadcast_to(np.asarray(height, float), len(P))
    return np.array([sd_cylinder(p[0], p[1], p[2], c[0], c[1], r, c[2] - h / 2.0, c[2] + h / 2.0)
                     for p, c, r, h in zip(P, C, radius, height)]) - r_ego


def _closest(t, P, tracks, r_ego):
    """Per moving obstacle (``tracks``: id -> (C (K, 3), radius, height), aligned with t):
    the gap series and the closest approach. Returns (min gap (K,), [closest dicts])."""
    gaps, closest = [], []
    for oid, (C, radius, height) in tracks.items():
        g = cylinder_gap(P, C, radius, height, r_ego)
        ok = np.isfinite(g)
        if not np.any(ok):
            continue
        i = int(np.nanargmin(np.where(ok, g, np.nan)))
        closest.append({"id": int(oid), "t": float(t[i]), "position": C[i].tolist(), "radius": float(np.atleast_1d(radius)[0]),
                        "height": float(np.atleast_1d(height)[0]), "clearance": float(g[i]), "vehicle": P[i].tolist()})
        gaps.append(np.where(ok, g, np.inf))
    return (np.min(gaps, axis=0) if gaps else np.full(len(t), np.inf)), closest


def _in_force(t: np.ndarray, trajectories, plan_radii, limits) -> tuple[np.ndarray, np.ndarray, np.ndarray, list]:
    """For sample times t (absolute, the trajectories' clock): reference position (K, 3), the FRS
    radius d_q in force (K,) (NaN without), the index of the trajectory in force (K,) (-1: none),
    and the FRS tube segments [(P, R)] of each plan while it was in force (none with the FRS off:
    the radii are then the bare vehicle radius)."""
    K = len(t)
    ref, dq, idx = np.full((K, 3), np.nan), np.full(K, np.nan), np.full(K, -1)
    if not trajectories or not K:
        return ref, dq, idx, []
    starts = np.array([tr.t0 for tr in trajectories])
    idx = np.searchsorted(starts, t, side="right") - 1
    delta = float(limits.get("delta", 0.1))
    for i, tr in enumerate(trajectories):
        sel = idx == i
        if np.any(sel):
            ref[sel] = tr.position(t[sel])
            radii = plan_radii[i] if i < len(plan_radii) else None
            if radii is not None and len(radii):
                k = np.round((t[sel] - tr.t0) / delta).astype(int)
                r = np.full(k.shape, np.nan)
                okk = (k >= 0) & (k < len(radii))
                r[okk] = np.asarray(radii, float)[k[okk]]
                dq[sel] = r
    tubes = []
    for i, tr in enumerate(trajectories if limits.get("frs", True) else []):
        radii = plan_radii[i] if i < len(plan_radii) else None
        if radii is None or not len(radii):
            continue
        t_next = trajectories[i + 1].t0 if i + 1 < len(trajectories) else tr.t_end
        ts = tr.t0 + delta * np.arange(len(radii))
        keep = ts <= min(t_next, tr.t_end) + 1e-9
        if np.count_nonzero(keep) >= 2:
            tubes.append((tr.position(ts[keep]), np.asarray(radii, float)[keep]))
    return ref, dq, idx, tubes


def _finish(rec: FlightRecord, t_abs, P, trajectories, plan_radii, scenario, tracks):
    """Fill the derived vehicle series (error, radii, clearances, closest approach, tubes)."""
    lim = rec.limits
    r_ego = float(lim.get("r_ego", 0.0))
    ref, dq, idx, rec.tubes = _in_force(t_abs, trajectories, plan_radii, lim)
    rec.err = np.linalg.norm(P - ref, axis=1) if len(P) else _empty()
    rec.err_radius = dq - r_ego
    rec.clear_static = static_clearance(P, scenario, r_ego) if scenario is not None and len(P) else np.full(len(P), np.nan)
    rec.clear_moving, rec.closest = _closest(rec.t, P, tracks, r_ego) if tracks else (np.full(len(P), np.inf), [])
    rec.req_static = rec.err_radius + float(lim.get("d_s", np.nan))
    rec.req_moving = rec.err_radius + float(lim.get("d_c", np.nan))
    if not len(P):
        rec.missing["vehicle"] = "no odometry recorded"
    elif not np.any(np.isfinite(rec.err)):
        rec.missing["tracking"] = "no trajectory received"
    if len(P) and not np.any(np.isfinite(rec.err_radius)):
        rec.missing["frs"] = "no FRS radius in force (FRS off, braking, or the planner did not report its radii)"
    if scenario is not None and not scenario.obstacles.moving and not tracks:
        rec.missing["moving"] = "the scenario has no moving obstacles"


# --------------------------------------------------------------------------- headless closed loop
def from_closed_loop(result: dict, title: str = "") -> FlightRecord:
    """Record of a ``closed_loop.fly(..., keep_trace=True)`` result (times: scenario time, the goal at 0)."""
    from seal_sim.core.obstacles import moving_state

    tr = result["trace"]
    sc = result["scenario"]
    rec = FlightRecord(title=title, source="headless", limits=dict(result.get("limits") or {}))
    t = np.asarray(tr["t"], float)
    P = np.asarray(tr["p"], float).reshape(-1, 3)
    rec.t, rec.p = t, P
    if "v" in tr:
        rec.speed = np.linalg.norm(np.asarray(tr["v"], float).reshape(-1, 3), axis=1)
    if "thrust" in tr:
        rec.t_cmd, rec.thrust, rec.rates = t, np.asarray(tr["thrust"], float), np.asarray(tr["rates"], float).reshape(-1, 3)
    if "F_hat" in tr:
        rec.t_dist, rec.F_hat, rec.bound = t, np.asarray(tr["F_hat"], float), np.asarray(tr["bound"], float)
        if not np.any(np.isfinite(rec.F_hat)):
            rec.missing["observer"] = "flown without the observer"
    if "F_true" in tr:
        rec.t_true, rec.F_true = t, np.asarray(tr["F_true"], float)
    plans = result.get("plans") or []
    trajectories = list(result.get("trajectories") or [])
    rec.trajectories = trajectories
    rec.plans = [{"t": float(p["t0"]), "why": _reason(p.get("message", "")), "frs": p.get("frs_radii") is not None}
                 for p in plans]
    radii = [p.get("frs_radii") for p in plans]
    rec.events = [{"t": float(e["t"]), "type": e["type"], "position": e.get("position")} for e in result.get("events", [])]
    arr = sc.arrays()
    tracks = {}
    if arr.moving.shape[0] and len(t):
        st = np.array([moving_state(arr, ti) for ti in t])  # (K, nm, 4)
        for k, oid in enumerate(arr.moving_ids):
            r, zlo, zhi = arr.moving[k, 0:3]
            C = np.column_stack([st[:, k, 0], st[:, k, 1], np.full(len(t), 0.5 * (zlo + zhi))])
            tracks[oid] = (C, r, zhi - zlo)
    _finish(rec, t, P, trajectories, radii, sc, tracks)
    if "radius" in tr and len(tr["radius"]) == len(t):  # the loop's own radius in force: the share inside = frs_coverage
        rec.err = np.linalg.norm(P - np.asarray(tr["p_ref"], float).reshape(-1, 3), axis=1)
        rec.err_radius = np.asarray(tr["radius"], float) - float(rec.limits.get("r_ego", 0.0))
        rec.req_static = rec.err_radius + float(rec.limits.get("d_s", np.nan))
        rec.req_moving = rec.err_radius + float(rec.limits.get("d_c", np.nan))
    return rec


def _reason(message: str) -> str:
    """Short replan reason from the planner's status message ("planned (period)" -> "period")."""
    m = str(message or "")
    if "(" in m:
        m = m[m.index("(") + 1:]
        m = m.split("(")[0].rstrip(") ,")
    return m.strip() or "plan"


# --------------------------------------------------------------------------- node graph
MCAP_TOPICS = ("/seal/odom", "/seal/sim/odom_true", "/seal/cmd", "/seal/disturbance", "/seal/disturbance/rate_bound",
               "/seal/sim/disturbance_true", "/seal/obstacles")


MAX_SERIES = 20000  #: samples per topic the figures read back (a longer log is thinned evenly, by stamp)


def _thinning(reader, max_samples: int) -> dict[str, float]:
    """topic -> stamp bucket [s] keeping at most ~``max_samples`` messages of it (0: keep all), from the
    log's statistics (message counts and time span)."""
    try:
        summary = reader.get_summary()
        st = summary.statistics if summary is not None else None
    except Exception:  # noqa: BLE001 - an unfinished log has no summary: read everything
        return {}
    if st is None:
        return {}
    span_s = max((st.message_end_time - st.message_start_time) * 1e-9, 1e-9)
    out = {}
    for cid, n in st.channel_message_counts.items():
        ch = summary.channels.get(cid)
        if ch is not None and n > max_samples:
            out[ch.topic] = span_s / max_samples
    return out


def read_mcap_series(path, t_from: float | None = None, max_samples: int = MAX_SERIES) -> dict:
    """Decode the report's topics of a run's ``flight.mcap`` (rclpy's CDR deserializer, no ROS
    context needed). Returns topic -> list of (stamp [s], message); messages received more than
    1 s before ``t_from`` [s, the run's clock] are skipped undecoded. A topic with more than
    ``max_samples`` messages in the log keeps the first message of each stamp bucket of
    ``span / max_samples`` (pairs published with one stamp, force and rate/bound, stay paired), so
    reading a long run back costs the same as a short one."""
    from mcap.reader import make_reader
    from rclpy.serialization import deserialize_message

    from seal_msgs_py import convert

    out: dict[str, list] = {k: [] for k in MCAP_TOPICS}
    classes = {}
    skip_ns = None if t_from is None else int((t_from - 1.0) * 1e9)
    with open(path, "rb") as f:
        reader = make_reader(f)
        bucket = _thinning(reader, max_samples)
        last: dict[str, int] = {}
        for schema, channel, message in reader.iter_messages(topics=list(MCAP_TOPICS)):
            if skip_ns is not None and message.publish_time < skip_ns:
                continue
            cls = classes.get(schema.name)
            if cls is None:
                cls = classes[schema.name] = convert.message_class(schema.name)
            msg = deserialize_message(message.data, cls)
            t = convert.time_from_msg(msg.header.stamp)
            width = bucket.get(channel.topic)
            if width:
                k = int(t // width)
                if last.get(channel.topic) == k:
                    continue
                last[channel.topic] = k
            out[channel.topic].append((t, msg))
    return out


def _v3(m) -> list[float]:
    return [m.x, m.y, m.z]


def from_graph(scenario, monitor, t0: float | None, mcap_path=None, bridge: bool = False, title: str = "",
               t_end: float | None = None) -> FlightRecord:
    """Record of a launcher run: ``monitor`` is its ``GraphMonitor`` (events, trajectories, planner
    states, odometry), ``mcap_path`` the run's ``flight.mcap`` (None or absent: the monitor only),
    ``t0`` the time the first goal was sent and ``t_end`` the end of the run (the run's clock; None:
    the first / last odometry); what was recorded while the nodes shut down is left out."""
    rec = FlightRecord(title=title, source="graph (bridge)" if bridge else "graph (sim)")
    plan_states = [st for st in getattr(monitor, "planner_states", []) if isinstance(st.get("plan"), dict)]
    _graph_limits(rec, scenario, [st["plan"] for st in plan_states])
    series = _read_log(rec, mcap_path, t0)
    T, P, V = _odometry(series, monitor)
    if t0 is None:
        t0 = float(T[0]) if len(T) else 0.0
    rec.t_origin = float(t0)
    t_end = np.inf if t_end is None else float(t_end)
    keep = (T >= t0) & (T <= t_end)
    T, P = T[keep], P[keep]
    rec.t, rec.p = T - t0, P
    if V is not None:
        rec.speed = np.linalg.norm(V[keep], axis=1)
    elif len(T) > 1:
        rec.speed = np.r_[0.0, np.linalg.norm(np.diff(P, axis=0), axis=1) / np.maximum(np.diff(T), 1e-6)]
    _logged_series(rec, series, t0, t_end, bridge)
    trajectories = [tr for tr in getattr(monitor, "trajectories", [])]
    radii = _graph_plans(rec, trajectories, plan_states, t0, t_end)
    for e in getattr(monitor, "events", []):
        ts = e.get("stamp", e.get("t"))
        if ts is not None:
            rec.events.append({"t": float(ts) - t0, "type": e.get("type", "?"), "position": e.get("position")})
    tracks = _obstacle_tracks(series.get("/seal/obstacles", []), T)
    _finish(rec, T, P, trajectories, radii, scenario, tracks)
    if not series.get("/seal/obstacles") and scenario is not None and scenario.obstacles.moving:
        rec.missing["moving"] = "no /seal/obstacles recorded"
    return rec


def _graph_limits(rec: FlightRecord, scenario, plans: list[dict]) -> None:
    """``rec.limits`` from the scenario's vehicle, then from the newest of the planner's plan records."""
    vp = getattr(scenario, "plant_params", None)
    vp = vp.vehicle if vp is not None else None
    if vp is not None:
        rec.limits.update({"r_ego": vp.radius, "thrust_min": vp.thrust_min, "thrust_max": vp.thrust_max,
                           "body_rate_max": list(vp.body_rate_max)})
    if plans:
        last = plans[-1]
        rec.limits.update({k: last[k] for k in ("d_s", "d_c", "delta", "frs", "v_max") if k in last})
        rec.limits["r_ego"] = last.get("r_ego", rec.limits.get("r_ego"))


def _read_log(rec: FlightRecord, mcap_path, t0: float | None) -> dict:
    """The run's logged series (``read_mcap_series`` from t0); {} with the reason in ``rec.missing`` when
    there is no readable log."""
    if mcap_path is not None and Path(mcap_path).is_file():
        try:
            return read_mcap_series(mcap_path, t0)
        except Exception as e:  # noqa: BLE001 - a damaged log leaves the monitor's records
            rec.missing["log"] = f"flight.mcap not readable: {e}"
    else:
        rec.missing["log"] = "no flight.mcap (run with --no-record): command and disturbance panels need it"
    return {}


def _odometry(series: dict, monitor):
    """``(T (K,) [s, run clock], P (K, 3) [m], V (K, 3) body-frame velocity [m/s] or None)``: from the log's
    odometry (true, else estimated), else from the monitor's."""
    odom = series.get("/seal/sim/odom_true") or series.get("/seal/odom")
    if odom:
        T = np.array([s for s, _ in odom])
        P = np.array([[m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z] for _, m in odom])
        V = np.array([_v3(m.twist.twist.linear) for _, m in odom])  # body frame: its norm is the speed
        return T, P, V
    if hasattr(monitor, "odom_series"):  # the launcher's monitor: the whole flight, thinned evenly past 16k samples
        a = monitor.odom_series.array()
        return a[:, 0], a[:, 1:4], None
    T = np.array([s for s, _ in getattr(monitor, "odom", [])], float)
    P = np.array([p for _, p in getattr(monitor, "odom", [])], float).reshape(-1, 3)
    return T, P, None


def _logged_series(rec: FlightRecord, series: dict, t0: float, t_end: float, bridge: bool) -> None:
    """Commands, the disturbance estimate with its bound and the true disturbance within [t0, t_end] into
    ``rec`` (times since t0); a missing true disturbance named in ``rec.missing``."""
    def inside(topic):
        return [(s, m) for s, m in series.get(topic, []) if t0 <= s <= t_end]

    cmd = inside("/seal/cmd")
    if cmd:
        rec.t_cmd = np.array([s for s, _ in cmd]) - t0
        rec.thrust = np.array([m.twist.linear.z for _, m in cmd])
        rec.rates = np.array([_v3(m.twist.angular) for _, m in cmd])
    dist = inside("/seal/disturbance")
    if dist:
        rec.t_dist = np.array([s for s, _ in dist]) - t0
        rec.F_hat = np.array([_v3(m.wrench.force) for _, m in dist])
        rb = {round(s, 6): _v3(m.wrench.torque) for s, m in series.get("/seal/disturbance/rate_bound", [])}
        rec.bound = np.array([rb.get(round(s, 6), [np.nan] * 3) for s, _ in dist])
    true = inside("/seal/sim/disturbance_true")
    if true:
        rec.t_true = np.array([s for s, _ in true]) - t0
        rec.F_true = np.array([_v3(m.wrench.force) for _, m in true])
    elif series:
        rec.missing["truth"] = ("no true disturbance in bridge mode" if bridge else
                                "no true disturbance (the simulator publishes it unless --headless)")


def _graph_plans(rec: FlightRecord, trajectories, plan_states: list[dict], t0: float, t_end: float) -> list:
    """Match each trajectory to the planner's plan record by its start t0: ``rec.plans`` / ``rec.trajectories``
    set; returns the FRS radii (n,) [m] per trajectory (None: no record or no FRS)."""
    reasons = {round(float(st["plan"]["t0"]), 4): _reason(st.get("message", "")) for st in plan_states}
    by_t0 = {round(float(st["plan"]["t0"]), 4): st["plan"] for st in plan_states}
    radii = []
    for tr in trajectories:
        p = by_t0.get(round(float(tr.t0), 4))
        radii.append(None if p is None or p.get("frs_radii") is None else np.asarray(p["frs_radii"], float))
    rec.plans = [{"t": float(tr.t0) - t0, "why": reasons.get(round(float(tr.t0), 4), "not from the planner"),
                  "frs": r is not None and bool(rec.limits.get("frs", True))}
                 for tr, r in zip(trajectories, radii) if t0 <= tr.t0 <= t_end]  # (bridge mode: the take-off is before)
    rec.trajectories = trajectories
    return radii


def _obstacle_tracks(samples, T) -> dict:
    """id -> (centres (K, 3) at the times T [s], radius, height): each obstacle's latest sample at or
    before each time, predicted with its velocity (NaN before its first sample)."""
    from seal_msgs_py import convert

    by_id: dict[int, list] = {}
    for _s, m in samples:
        try:
            obs = convert.cloud_to_obstacles(m)
        except ValueError:
            continue
        for o in obs:
            by_id.setdefault(o.id, []).append(o)
    tracks = {}
    for oid, lst in by_id.items():
        lst.sort(key=lambda o: o.t)
        ts = np.array([o.t for o in lst])
        i = np.searchsorted(ts, T, side="right") - 1
        C = np.full((len(T), 3), np.nan)
        ok = i >= 0
        for k in np.nonzero(ok)[0]:
            C[k] = lst[i[k]].predict(T[k])
        tracks[oid] = (C, lst[-1].radius, lst[-1].height)
    return tracks


def monitor_from_mcap(path):
    """What the launcher's monitor keeps, rebuilt from a run's ``flight.mcap`` (to re-draw a past
    run): ``events``, ``trajectories``, ``planner_states``, ``odom`` and ``goal_times`` (stamps [s]
    of the goals sent on ``/goal_pose``)."""
    import json
    from types import SimpleNamespace

    from mcap.reader import make_reader
    from rclpy.serialization import deserialize_message

    from seal_msgs_py import convert

    m = SimpleNamespace(events=[], trajectories=[], planner_states=[], odom=[], goal_times=[])
    classes = {}
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages(
                topics=["/seal/events", "/seal/trajectory", "/seal/planner/state", "/goal_pose"]):
            cls = classes.get(schema.name) or classes.setdefault(schema.name, convert.message_class(schema.name))
            msg = deserialize_message(message.data, cls)
            t_rx = message.publish_time * 1e-9  # the simulated time at receipt
            if channel.topic == "/seal/trajectory":
                m.trajectories.append(convert.msg_to_trajectory(msg))
            elif channel.topic == "/goal_pose":
                m.goal_times.append(convert.time_from_msg(msg.header.stamp))
            else:
                d = json.loads(msg.data)
                d.setdefault("t", t_rx)
                (m.events if channel.topic == "/seal/events" else m.planner_states).append(d)
    return m


def mcap_metadata(path) -> dict:
    """The ``seal_run`` metadata record of a run's log (scenario path, domain id)."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        for rec in make_reader(f).iter_metadata():
            if rec.name == "seal_run":
                return dict(rec.metadata)
    return {}
