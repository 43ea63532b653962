"""``/diagnostics`` message of the simulator's command-loop timing (ROS side of ``core.loop_latency``).

Status ``seal_sim: command loop``; values: ``latency_us`` (comma-separated odometry -> command
latencies [us] of the commands received since the previous report), ``t_first`` / ``t_last``
(their stamps [s], ROS time), ``answered`` / ``unmatched`` (episode counters). The launcher
(``scripts/flight_report.py``) collects the batches.
"""
from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from seal_msgs_py.convert import header

from .core.loop_latency import LoopLatency

NAME = "seal_sim: command loop"


def loop_report(loop: LoopLatency, t: float) -> DiagnosticArray:
    """Take the loop's batch and wrap it, stamped ``t`` [s]."""
    lat, rng = loop.take_batch()
    vals = {"latency_us": ",".join(str(int(x * 1e6)) for x in lat), "t_first": rng[0] if rng else "",
            "t_last": rng[1] if rng else "", "answered": loop.answered, "unmatched": loop.unmatched}
    status = DiagnosticStatus(name=NAME, hardware_id="seal_sim", message=f"{len(lat)} commands answered odometry",
                              values=[KeyValue(key=k, value=str(v)) for k, v in vals.items()])
    return DiagnosticArray(header=header(t, ""), status=[status])
