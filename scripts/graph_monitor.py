"""The launcher's own ROS node: records every topic of the graph, watches it, sends goals.

* Subscribes to every topic of ``seal_msgs_py.topics.TOPICS`` and, as they appear, every
  ``/seal/viz/*`` topic, as *raw* subscriptions: the serialized CDR bytes go to the MCAP log
  unchanged (log time = receive time on the wall clock, publish time = the simulated time at
  receipt; only the topics below are deserialized, to keep the recorder cheap).
* Decodes what the launcher needs: run events, odometry (flown path, tracking error), trajectories
  (replans), commands (command rate, gaps, the monitor's loop latency), planner state and
  diagnostics (loop latency, solve and planning times, the observer's and referee's status).
* Publishes goals on ``/goal_pose``.

Bounded memory, whatever the run's length: the full record is the MCAP log; the monitor keeps
running statistics (``run_stats``: percentiles, tick counts, tracking error sums) and bounded
series: the recent odometry (``odom``, the last :data:`ODOM_RECENT` samples) and the whole run's
odometry thinned evenly to at most :data:`ODOM_PLOT_CAP` samples (``odom_series``, the plots'
path without a recording), the last :data:`MAX_PLANS` trajectories and the planner states that
carried their plan records, the first :data:`MAX_EVENTS` events (all counted per type), the last
:data:`RECENT_DIAGNOSTICS` diagnostic statuses and the latest of each name. :meth:`truncated`
says whether any of these dropped something; the launcher then draws its figures from the MCAP.

Statistics window: :meth:`start_window` (the first goal) and :meth:`end_window` (the end of the
run) bound the stamps [s] the flight's figures count (commands, dropped ticks, latencies);
``cmd_run`` counts the whole run. Tracking error: each odometry sample against the newest
trajectory received whose start is not after its stamp, for the samples stamped in the window,
evaluated :data:`ODOM_DELAY` samples later (a trajectory that arrives just after the sample it
applies to is still used). A ``/seal/odom`` stamp more than :data:`CLOCK_BACK_S` before the
previous one is remembered in ``clock_back`` (the simulator restarted: a new episode).

It runs with ``use_sim_time`` so its clock is the simulator's ``/clock``.
"""
from __future__ import annotations

import json
import time
from collections import deque

import flight_report as fr
import numpy as np
import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message
from run_stats import Decimated, Quantiles, TickStats
from seal_msgs_py.node_runner import make_executor
from seal_msgs_py.vehicle_status import VehicleStatus

from seal_msgs_py import convert, topics

DECODED = {topics.EVENTS, topics.ODOM, topics.TRAJECTORY, topics.CMD, topics.PLANNER_STATE, topics.DIAGNOSTICS,
           topics.VEHICLE_STATUS}
WATCHED = DECODED | {topics.DISTURBANCE}  #: subscribed even without a log (the observer's output: --respawn downtime)
ODOM_RECENT = 512  #: recent odometry samples kept as (t, p) (take-off checks, speed)
ODOM_PLOT_CAP = 16384  #: odometry samples kept for the plots (thinned evenly beyond; 164 s at 100 Hz in full)
ODOM_DELAY = 300  #: odometry samples between receipt and the tracking-error evaluation (3 s at 100 Hz)
MAX_PLANS = 32  #: trajectories and plan records kept (all counted; a plan of 10 s is ~10 KB with its record)
MAX_EVENTS = 200  #: events kept in order (all counted per type; the minimum clearance over all; 1.6 KB each)
RECENT_DIAGNOSTICS = 256  #: diagnostic statuses kept in arrival order (the latest of each name always)
MAX_STATUS_NAMES = 64
QUANTILE_EXACT = 10000  #: values per statistic kept for exact percentiles (then binned, run_stats.Quantiles)
CLOCK_BACK_S = 0.5  #: an odometry stamp this much before the previous one: the clock went back


def _recorder_qos(spec: topics.QosSpec) -> topics.QosSpec:
    """The publisher's QoS with a deep queue (latched topics keep their depth: only the last matters)."""
    if spec.durability == "transient_local":
        return spec
    return topics.QosSpec(spec.reliability, spec.durability, max(spec.depth, topics.RECORDER_DEPTH))


class GraphMonitor(Node):
    def __init__(self, log=None, use_sim_time: bool = True):
        super().__init__("seal_launcher", parameter_overrides=[Parameter("use_sim_time", value=use_sim_time)])
        self.log = log
        self._executor = None
        self.subs = {}
        self.types = {}
        self.msg_classes = {}
        self.events: list[dict] = []  # the first MAX_EVENTS since reset_flight, in arrival order
        self.event_counts: dict[str, int] = {}  # type -> events seen since reset_flight
        self.events_dropped = 0
        self.min_clearance: float | None = None  # the smallest 'min_clearance' any event reported
        self.odom: deque = deque(maxlen=ODOM_RECENT)  # (t, p (3,)) recent samples
        self.odom_series = Decimated(4, ODOM_PLOT_CAP)  # (t, x, y, z) since reset_flight, thinned evenly
        self.odom_wall: deque = deque(maxlen=2)  # receipt times [ns, perf_counter] of the latest odometry
        self.last_odom_stamp: float | None = None
        self.clock_back: dict | None = None  # the first time /seal/odom stamps went back: {"from", "to"} [s]
        self.trajectories: deque = deque(maxlen=MAX_PLANS)  # seal_msgs_py Trajectory, in arrival order
        self.trajectory_count = 0
        self.planner_state: dict = {}  # the latest /seal/planner/state
        self.planner_states: deque = deque(maxlen=MAX_PLANS)  # the states that carried a plan record
        self.diagnostics: deque = deque(maxlen=RECENT_DIAGNOSTICS)  # recent statuses as flat dicts
        self.diagnostics_total = 0
        self.last_status: dict[str, dict] = {}  # status name -> its latest dict
        # statistics (run_stats); receive times [ns, perf_counter] of odometry and commands give the
        # monitor's own loop latency. (DDS sample timestamps would exclude the monitor's scheduling, but
        # rclpy 7.1.6 fails on callbacks that take the MessageInfo: "SystemError: null argument to
        # internal routine", with either executor.)
        self.cmd_run = TickStats()  # every command stamp of the run
        self.cmd_window: TickStats | None = None  # those from the first goal to the end of the run
        self.window: tuple[float, float] | None = None
        self.lat_monitor = Quantiles(QUANTILE_EXACT)  # [ms] latest odometry arrival -> command arrival, window
        self.lat_loop = Quantiles(QUANTILE_EXACT)  # [ms] the simulator's own loop latency batches, window
        self._loop_batches: deque = deque(maxlen=4)  # recent batches, for the window's start
        self.solve_ms = Quantiles(QUANTILE_EXACT)  # [ms] the controller's solve_ms reports, whole run
        self.plan_ms = Quantiles(QUANTILE_EXACT)  # [ms] each new plan_ms of the planner state, whole run
        self._last_plan_ms = None
        self._odom_pending: deque = deque()  # (t, p) waiting ODOM_DELAY samples for their tracking error
        self._err = [0, 0.0, 0.0]  # tracking error: samples, sum, max [m]
        self.last_rx: dict[str, float] = {}  # topic -> time.monotonic() of its latest message
        self.vehicle_status: dict | None = None  # bridge mode: the last /seal/vehicle_status (armed, landed_state, active, mode)
        self.vehicle_status_wall = 0.0  # time.time() of its receipt
        self.first_seen: dict[str, float] = {}
        self.interrupted = False  #: set by the launcher's signal handler; spin_for then raises KeyboardInterrupt
        self.bad_messages = 0  #: messages that could not be decoded or made no sense (counted, never fatal)
        self.bad_message_examples: dict[str, str] = {}  # topic -> the first error seen on it
        self.goal_pub = self.create_publisher(convert.message_class("geometry_msgs/msg/PoseStamped"), topics.GOAL,
                                              convert.qos_profile(topics.RELIABLE))
        for name, (typ, spec, _flow) in topics.TOPICS.items():
            if log is not None or name in WATCHED:  # without a log only what the launcher reads
                self._subscribe(name, typ, spec)
        if log is not None:  # the simulator's ground truth too (absent in bridge mode)
            for name, typ in ((topics.SIM_ODOM_TRUE, "nav_msgs/msg/Odometry"), (topics.SIM_WIND, "geometry_msgs/msg/Vector3Stamped"),
                              (topics.SIM_DISTURBANCE_TRUE, "geometry_msgs/msg/WrenchStamped")):
                self._subscribe(name, typ, topics.SENSOR)
            self.create_timer(1.0, self._discover, clock=self._wall_clock())

    def _wall_clock(self):
        from rclpy.clock import Clock, ClockType

        return Clock(clock_type=ClockType.STEADY_TIME)

    def sim_time(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _subscribe(self, name: str, typ: str, spec):
        if name in self.subs:
            return
        cls = convert.message_class(typ)
        self.msg_classes[name] = cls
        self.types[name] = typ
        self.subs[name] = self.create_subscription(cls, name, lambda data, n=name: self._on_raw(n, data),
                                                   convert.qos_profile(_recorder_qos(spec)), raw=True)

    def _discover(self):
        for name, types in self.get_topic_names_and_types():
            if name.startswith(topics.VIZ_PREFIX) and types:
                self._subscribe(name, types[0], topics.RELIABLE)

    def _on_raw(self, name: str, data: bytes):
        now_wall = time.time_ns()
        t_sim = self.sim_time()
        self.last_rx[name] = time.monotonic()
        if name not in self.first_seen:
            self.first_seen[name] = time.time()
        stamp_ns = int(t_sim * 1e9)
        msg = None
        if name in DECODED:
            try:
                msg = deserialize_message(data, self.msg_classes[name])
            except Exception as e:  # noqa: BLE001 - a bad message is counted, never fatal
                self._bad(name, e)
                return
        if self.log is not None:
            self.log.write(name, self.types[name], data, now_wall, stamp_ns)
        if name in DECODED:
            try:
                self._decode(name, msg, t_sim)
            except Exception as e:  # noqa: BLE001 - every handler is total: one odd message must not end the run
                self._bad(name, e)

    def _bad(self, name: str, e: Exception):
        self.bad_messages += 1
        self.bad_message_examples.setdefault(name, f"{type(e).__name__}: {e}"[:200])

    def _decode(self, name, msg, t_sim):
        if name == topics.ODOM:  # only stamp and position (100 Hz: the full conversion is not needed here)
            self.odom_wall.append(time.perf_counter_ns())
            q = msg.pose.pose.position
            p = np.array((q.x, q.y, q.z))
            if not np.all(np.isfinite(p)):
                raise ValueError("odometry position holds NaN or Inf")
            self._on_odom(convert.time_from_msg(msg.header.stamp), p)
        elif name == topics.CMD:
            now = time.perf_counter_ns()
            t = convert.time_from_msg(msg.header.stamp)
            self.cmd_run.add(t)
            if self.cmd_window is not None:
                self.cmd_window.add(t)
                if self.odom_wall and self._in_window(t):
                    self.lat_monitor.add((now - self.odom_wall[-1]) * 1e-6)
        elif name == topics.EVENTS:
            ev = json.loads(msg.data)
            if not isinstance(ev, dict):
                raise ValueError("event is not a JSON object")
            ev.setdefault("t", t_sim)
            self._on_event(ev)
        elif name == topics.TRAJECTORY:
            self.trajectories.append(convert.msg_to_trajectory(msg))
            self.trajectory_count += 1
        elif name == topics.PLANNER_STATE:
            st = json.loads(msg.data)
            if not isinstance(st, dict):
                raise ValueError("planner state is not a JSON object")
            st.setdefault("t", t_sim)
            self.planner_state = st
            if isinstance(st.get("plan"), dict):
                self.planner_states.append(st)
            v = st.get("plan_ms")
            if v is not None and v != self._last_plan_ms:  # the state repeats the last plan's time until the next
                self._last_plan_ms = v
                self.plan_ms.add(float(v))
        elif name == topics.VEHICLE_STATUS:
            self.vehicle_status = VehicleStatus.from_json(msg.data).__dict__.copy()
            self.vehicle_status_wall = time.time()
        elif name == topics.DIAGNOSTICS:
            for status in msg.status:
                self._on_status({"name": status.name, "level": int.from_bytes(status.level, "little")
                                 if isinstance(status.level, bytes) else int(status.level),
                                 "message": status.message, **{kv.key: kv.value for kv in status.values}})

    def _on_odom(self, t: float, p: np.ndarray):
        if self.last_odom_stamp is not None and t < self.last_odom_stamp - CLOCK_BACK_S and self.clock_back is None:
            self.clock_back = {"from": self.last_odom_stamp, "to": t}
        self.last_odom_stamp = t
        self.odom.append((t, p))
        self.odom_series.add((t, p[0], p[1], p[2]))
        self._odom_pending.append((t, p))
        if len(self._odom_pending) > ODOM_DELAY:
            e = self._tracking_error(*self._odom_pending.popleft())  # (None outside the window)
            if e is not None:
                self._err[0] += 1
                self._err[1] += e
                self._err[2] = max(self._err[2], e)

    def _tracking_error(self, t: float, p: np.ndarray) -> float | None:
        if not self._in_window(t):  # the flight only (in bridge mode the landing after the end is not tracking)
            return None
        for tr in reversed(self.trajectories):  # the newest received whose start is not after t
            if tr.t0 <= t:
                return float(np.linalg.norm(p - tr.position(t)))
        return None

    def _on_event(self, ev: dict):
        kind = str(ev.get("type"))
        self.event_counts[kind] = self.event_counts.get(kind, 0) + 1
        c = ev.get("min_clearance")
        if c is not None:
            c = float(c)
            self.min_clearance = c if self.min_clearance is None else min(self.min_clearance, c)
        if len(self.events) < MAX_EVENTS:
            self.events.append(ev)
        else:
            self.events_dropped += 1

    def _on_status(self, d: dict):
        self.diagnostics.append(d)
        self.diagnostics_total += 1
        if d["name"] in self.last_status or len(self.last_status) < MAX_STATUS_NAMES:
            self.last_status[d["name"]] = d
        if "solve_ms" in d:
            self.solve_ms.extend(fr.diagnostic_values([d], "solve_ms"))
        if d["name"] == fr.LOOP_DIAGNOSTIC:
            self._loop_batches.append(d)
            if self.window is not None:
                self.lat_loop.extend(fr.loop_latency_ms([d], self.window))

    # ------------------------------------------------------------------ run phases and results
    def _in_window(self, t: float) -> bool:
        return self.window is not None and self.window[0] <= t <= self.window[1]

    def reset_flight(self):
        """Forget the events and the odometry so far (the episode restarted)."""
        self.events.clear()
        self.event_counts.clear()
        self.events_dropped = 0
        self.min_clearance = None
        self.odom.clear()
        self.odom_series.clear()
        self._odom_pending.clear()
        self._err = [0, 0.0, 0.0]

    def start_window(self, t0: float):
        """The flight's statistics count stamps from ``t0`` [s] on (the first goal)."""
        self.window = (float(t0), float("inf"))
        self.cmd_window = TickStats(lo=float(t0))
        self.lat_monitor, self.lat_loop = Quantiles(QUANTILE_EXACT), Quantiles(QUANTILE_EXACT)
        for d in self._loop_batches:  # batches that arrived just before the window opened may overlap it
            self.lat_loop.extend(fr.loop_latency_ms([d], self.window))

    def end_window(self, t1: float):
        """... up to ``t1`` [s] (the end of the run): later stamps do not count."""
        if self.window is not None:
            self.window = (self.window[0], float(t1))
            self.cmd_window.end(t1)

    def count(self, event_type: str) -> int:
        """Events of ``event_type`` since the last :meth:`reset_flight`."""
        return self.event_counts.get(event_type, 0)

    def tracking_error(self) -> tuple[int, float | None, float | None]:
        """(samples, mean [m], max [m]) of the tracking error in the window (queued samples included)."""
        n, total, mx = self._err
        for t, p in self._odom_pending:
            e = self._tracking_error(t, p)
            if e is not None:
                n, total, mx = n + 1, total + e, max(mx, e)
        return n, (total / n if n else None), (mx if n else None)

    def truncated(self) -> bool:
        """True if a bounded record dropped something (plans, plan records, events or odometry samples)."""
        return (self.trajectory_count > len(self.trajectories) or self.events_dropped > 0
                or self.odom_series.stride > 1 or len(self.planner_states) == self.planner_states.maxlen)

    def send_goal(self, p, yaw: float = 0.0):
        self.goal_pub.publish(convert.pose_stamped(p, max(self.sim_time(), 0.0), yaw))

    def spin_for(self, seconds: float):
        """Process callbacks for ``seconds`` of wall time (on the nodes' executor, see node_runner)."""
        if self._executor is None:
            self._executor = make_executor()
            self._executor.add_node(self)
        end = time.time() + seconds
        while time.time() < end and rclpy.ok():
            self._executor.spin_once(timeout_sec=min(0.05, max(end - time.time(), 0.0)))
            if self.interrupted:  # Ctrl-C / SIGTERM arrived while a callback ran (the executor may swallow it)
                raise KeyboardInterrupt("stop requested")

    def close(self):
        """Detach from the executor and destroy the node."""
        if self._executor is not None:
            self._executor.remove_node(self)
            self._executor.shutdown(timeout_sec=1.0)
            self._executor = None
        self.destroy_node()
