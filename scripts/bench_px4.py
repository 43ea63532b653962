"""PX4 benchmark: N flights of a scenario through the MAVLink bridge against real PX4 v1.14 SITL (SIH).

Each flight boots a fresh PX4 SIH instance (``scripts/px4_sih.py``: range-finder height, rate gains 0.3),
runs ``seal_launch.run`` in bridge mode with the ``sitl`` PX4 parameter set and the ``px4_sih`` vehicle file
(arm, take-off, the scenario's
goal, land, wait for the disarm) and stops PX4. Needs the ``px4-sih`` script (``$SEAL_PX4_SIH`` or
``../shared/px4-sih/px4-sih``).

Per flight, from ``summary.json`` and ``flight.mcap``: success (goal reached, no collision or crash on SIH's
ground truth), landed and disarmed at the end, max tilt [deg] (SIH truth, the referee's), commands per
second over the flight, the share of commands at a limit (thrust at ``thrust_min`` / ``thrust_max`` or a
body rate at ``body_rate_max``, within 1 %), and the tracking error [m]: |odometry - the planner's
trajectory in force| from the first goal on (the take-off reference excluded), both while the vehicle is
active and airborne (``/seal/vehicle_status``; a vehicle that fell stands on the ground with idle commands), and
the longest gap [s] between the stamps of two odometry messages recorded while active and airborne (from the
take-off on; ``odom_gap_max_s``: PX4 or the bridge starved of CPU, or messages the recorder lost; 0.01 s at
100 Hz when nothing is). Last stdout line with
``--json``: ``{"flights": N, "succeeded": k, "tracking_err_avg_m": .., "cmd_rate_hz_p50": ..,
"commands_at_limit_pct": .., "landed_disarmed": k, "max_tilt_deg": ..}`` (``per_flight`` follows in the
same object). Targets: 5/5, tracking <= 0.10 m, >= 90 commands/s, < 5 % at a limit, tilt < 35 deg.
"""
from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))


def flight_metrics(run_dir: Path, t_end: float | None = None) -> dict:
    """Tracking error and command statistics of one bridge-mode flight from its ``flight.mcap``, from the first
    goal to ``t_end`` (unix time the run's end was decided: the landing after it is not the flight)."""
    from mcap.reader import make_reader
    from rclpy.serialization import deserialize_message
    from seal_msgs_py.vehicle import load_vehicle, vehicle_file

    from seal_msgs_py import convert

    types = {"/goal_pose": "geometry_msgs/msg/PoseStamped", "/seal/trajectory": "trajectory_msgs/msg/MultiDOFJointTrajectory",
             "/seal/odom": "nav_msgs/msg/Odometry", "/seal/cmd": "geometry_msgs/msg/TwistStamped",
             "/seal/vehicle_status": "std_msgs/msg/String"}
    rows = []
    with open(run_dir / "flight.mcap", "rb") as f:
        for _s, ch, msg in make_reader(f).iter_messages(topics=list(types)):
            rows.append((msg.log_time * 1e-9, ch.topic, deserialize_message(msg.data, convert.message_class(types[ch.topic]))))
    rows.sort(key=lambda r: r[0])
    t_goal = next((t for t, top, _m in rows if top == "/goal_pose"), None)
    vp = load_vehicle(vehicle_file("px4_sih"))  # the limits the flight stack flew with
    rmax = np.asarray(vp.body_rate_max, float)
    errs, cmds, traj, flying = [], [], None, False
    odom_t, gap = None, 0.0
    for t, top, m in rows:
        if top == "/seal/vehicle_status":  # only what the NMPC flew counts (not idle commands on the ground)
            vs = json.loads(m.data)
            flying = bool(vs.get("active")) and bool(vs.get("airborne"))
        if top == "/seal/odom" and flying and (t_end is None or t <= t_end):  # the take-off and its hover included
            stamp = m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec
            if odom_t is not None:
                gap = max(gap, stamp - odom_t)
            odom_t = stamp
        if t_goal is None or t < t_goal or (t_end is not None and t > t_end) or not flying:
            continue
        if top == "/seal/trajectory":
            traj = convert.msg_to_trajectory(m)
        elif top == "/seal/odom" and traj is not None:
            s = convert.odometry_to_state(m)
            if traj.t0 <= s.t <= traj.t_end:
                errs.append(float(np.linalg.norm(s.p - traj.position(s.t))))
        elif top == "/seal/cmd":
            c = convert.msg_to_command(m)
            at = (c.thrust >= 0.99 * vp.thrust_max or c.thrust <= 1.01 * vp.thrust_min
                  or bool(np.any(np.abs(c.rates) >= 0.99 * rmax)))
            cmds.append(at)
    return {"tracking_err_avg_m": float(np.mean(errs)) if errs else None,
            "commands_at_limit_pct": 100.0 * float(np.mean(cmds)) if cmds else None, "commands": len(cmds),
            "odom_gap_max_s": gap}


def run(flights: int = 5, scenario: str = "default", instance: int = 7, quick: bool = False) -> dict:
    import px4_sih
    import seal_launch

    if px4_sih.find_px4_sih() is None:
        raise ValueError("PX4 SIH not found: set SEAL_PX4_SIH or provide ../shared/px4-sih/px4-sih")
    if quick:
        flights = min(flights, 1)
    per = []
    for k in range(flights):
        with tempfile.TemporaryDirectory() as d:
            info = px4_sih.start(instance, workdir=str(Path(d) / "px4"))
            try:
                s = seal_launch.run(scenario=scenario, headless=True, out=d, quiet=True, plot=False,
                                    bridge=info["url"], px4_params="sitl", vehicle="px4_sih",
                                    domain_id=seal_launch.free_domain())
                m = flight_metrics(Path(s["run_dir"]), s.get("ended_unix"))
            finally:
                px4_sih.stop(info)
        row = {"success": s["success"], "reason": s["reason"], "landed_disarmed": bool(s.get("landed_disarmed")),
               "max_tilt_deg": s.get("max_tilt_deg"), "judged_on": s.get("judged_on"), "cmd_rate_hz": s["cmd_rate_hz"],
               "time_s": s["time_s"], **m}
        print(f"[bench px4] flight {k + 1}/{flights}: {json.dumps(row)}", file=sys.stderr, flush=True)
        per.append(row)

    def vals(key):
        return [r[key] for r in per if r[key] is not None]

    return {"flights": flights, "succeeded": sum(r["success"] for r in per),
            "tracking_err_avg_m": float(np.mean(vals("tracking_err_avg_m"))) if vals("tracking_err_avg_m") else None,
            "cmd_rate_hz_p50": float(np.median(vals("cmd_rate_hz"))) if vals("cmd_rate_hz") else None,
            "commands_at_limit_pct": float(np.mean(vals("commands_at_limit_pct"))) if vals("commands_at_limit_pct") else None,
            "landed_disarmed": sum(r["landed_disarmed"] for r in per),
            "max_tilt_deg": float(max(vals("max_tilt_deg"))) if vals("max_tilt_deg") else None}


def add_arguments(p):
    p.add_argument("--flights", type=int, default=5, help="number of flights (a fresh PX4 boot each)")
    p.add_argument("--scenario", default="default")
    p.add_argument("--instance", type=int, default=7, help="PX4 SIH instance (ports 14540+N, 19410+N)")
    p.add_argument("--quick", action="store_true", help="one flight")
