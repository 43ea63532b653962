"""Graph benchmark: the real multi-process node graph on the default scenario.

Runs ``seal_launch.run`` (sim, observer, controller, planner as separate processes, the
launcher's monitor recording nothing) for ``--duration`` simulated seconds from the goal on
(the flight, ~8 s, then holding at the goal: the graph keeps running) and reports, as the last stdout line with
``--json``: ``odom_to_cmd_ms_p50/p99`` (the loop latency measured where it closes, in the
simulator: odometry published -> the command carrying its stamp taken; the monitor's third-party
figure is ``odom_to_cmd_ms_p99_monitor``), ``cmd_rate_hz`` (commands stamped in the flight per
simulated second), ``dropped_cmd_ticks`` (missing 10 ms ticks in the flight), ``planner_replan_ms_p50``
(the planner's own plan time), ``real_time_factor`` (simulated / wall seconds of flight), and the
nodes' CPU load in flight (``nodes_cpu_load``, CPU-seconds per wall second). Metric definitions:
``scripts/flight_report.py``. Flight window = from the first goal to the end of the run.
Targets: 100 Hz with no dropped ticks at real-time factor 1, odom-to-command p99 <= 5 ms.
"""
from __future__ import annotations

import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))


def run(scenario: str = "default", duration: float = 20.0, real_time_factor: float = 1.0, quick: bool = False) -> dict:
    import seal_launch

    if quick:
        duration = min(duration, 6.0)
    with tempfile.TemporaryDirectory() as d:
        s = seal_launch.run(scenario=scenario, real_time_factor=real_time_factor, headless=True, record=False, out=d,
                            quiet=True, plot=False, max_sim_time=duration, hold_after_goal=True)
    sim_s = s["window_s"] or 0.0
    rtf = s.get("real_time_factor")
    wall = sim_s / rtf if rtf else None  # wall seconds of the window
    return {
        "odom_to_cmd_ms_p50": s["odom_to_cmd_ms_p50"],
        "odom_to_cmd_ms_p99": s["odom_to_cmd_ms_p99"],
        "odom_to_cmd_source": s["odom_to_cmd_source"],
        "odom_to_cmd_ms_p99_monitor": s["odom_to_cmd_ms_p99_monitor"],
        "cmd_rate_hz": s["cmd_rate_hz"],
        "dropped_cmd_ticks": s["dropped_cmd_ticks"],
        "planner_replan_ms_p50": s["planner_replan_ms_p50"],
        "real_time_factor": s.get("real_time_factor"),
        "sim_time_s": sim_s,
        "flight_time_s": s["time_s"],
        "flight_success": s["success"],
        "reason": s["reason"],
        "solve_ms_p99": s["solve_ms_p99"],
        "nodes_cpu_s": {k: v["cpu_s"] for k, v in s["nodes"].items()},
        "nodes_cpu_load": {**{k: round(v["cpu_flight_s"] / wall, 3) for k, v in s["nodes"].items() if v["cpu_flight_s"] is not None},
                           **({"launcher": round(s["launcher_cpu_flight_s"] / wall, 3)} if s.get("launcher_cpu_flight_s") is not None else {})}
        if wall else {},
    }


def add_arguments(p):
    p.add_argument("--scenario", default="default")
    p.add_argument("--duration", type=float, default=20.0, help="simulated seconds from the goal on (flight, then holding at the goal)")
    p.add_argument("--real-time-factor", type=float, default=1.0)
    p.add_argument("--quick", action="store_true", help="6 s of flight")
