"""Fault matrix: faults and bad input injected into the live graph, one launcher run per case.

Each case starts ``seal_launch.py default --headless`` in a child process (``live_graph``), waits
until the planner's first trajectory of the flight appears, then injects its fault from outside
the graph, as a crash, an operator or a hostile network would: SIGKILL / SIGSTOP of a node (with
and without ``--respawn``), malformed ``/seal/events`` and ``/diagnostics``, a NaN or a 1e6 N
disturbance estimate, a 50,000-point trajectory, a flood of goals, Ctrl-C of the launcher, and in
bridge mode (``--bridge endpoint``, seal_sim's PX4-like vehicle) a bridge kill with respawn and
UDP garbage from thousands of source ports. A probe node counts the non-finite commands on
``/seal/cmd`` throughout.

A case *passes* when the launcher wrote its ``summary.json``, nothing collided, no NaN command was
published and the launcher exited with 0 or 1 (a result, not a crash); cases whose fault the
graph is built to ride out (``expect = "success"``) must also reach the goal. ``--quick`` runs a
subset (``QUICK``). Real PX4 SIH has its own tests (``tests/test_px4_sitl.py``).

Last stdout line with ``--json``: ``{"cases": N, "passed": k, "collisions": c, "nan_commands": n,
"summaries_written": s, "failed_cases": [...], "results": {case: {...}}}``.
"""
from __future__ import annotations

import math
import os
import signal
import socket
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

FLIGHT_TIMEOUT_S = 240.0  # [s, wall] start-up + flight + shutdown of one case on a busy machine


@dataclass
class Case:
    name: str
    inject: str  #: name of an injector below
    args: list[str] = field(default_factory=list)
    expect: str = "safe"  #: "success": the goal must be reached too; "safe": no collision/NaN, a summary
    doc: str = ""


CASES = [
    Case("controller_kill_respawn", "kill:controller_node", ["--respawn"], "success", "controller SIGKILLed 2 s into the flight, respawned"),
    Case("controller_kill", "kill:controller_node", [], "safe", "controller SIGKILLed, no respawn: the simulator's failsafe holds, the run fails cleanly"),
    Case("controller_stop_2s", "stop:controller_node", [], "safe", "controller SIGSTOPped for 2 s, then continued"),
    Case("planner_kill_respawn", "kill:planner_node", ["--respawn"], "success", "planner SIGKILLed, respawned"),
    Case("observer_kill_respawn", "kill:observer_node", ["--respawn"], "success", "observer SIGKILLed, respawned"),
    Case("sim_kill_respawn", "kill:sim_node", ["--respawn"], "safe",
         "simulator SIGKILLed with --respawn: not restarted (a new episode), the run fails with that reason"),
    Case("bad_events", "bad_events", [], "success", "/seal/events: a JSON list, broken JSON, null"),
    Case("bad_diagnostics", "bad_diagnostics", [], "success", "/diagnostics with values that do not parse"),
    Case("nan_disturbance", "nan_disturbance", [], "success", "NaN force, rate and bound on the disturbance topics for 2 s"),
    Case("huge_disturbance", "huge_disturbance", [], "safe", "a 1e6 N disturbance estimate for 3 s"),
    Case("huge_trajectory", "huge_trajectory", [], "success", "a valid-looking 50,000-point trajectory"),
    Case("goal_flood", "goal_flood", [], "safe", "1000 goals per second for 5 s"),
    Case("ctrl_c", "ctrl_c", [], "safe", "SIGINT to the launcher mid-flight: it stops the graph and writes its summary"),
    Case("bridge_kill_respawn", "kill:mavlink_bridge_node", ["--bridge", "endpoint", "--respawn"], "safe",
         "bridge mode: the MAVLink bridge SIGKILLed mid-flight and respawned"),
    Case("bridge_udp_garbage", "udp_garbage", ["--bridge", "endpoint"], "success",
         "bridge mode: 1-byte UDP datagrams from 3000 source ports at the bridge's port"),
]
QUICK = ("bad_events", "nan_disturbance", "controller_stop_2s", "ctrl_c")


# ---------------------------------------------------------------------------- injectors
def _string(text):
    from std_msgs.msg import String

    return String(data=text)


def _wrench(t, f, frame="world"):
    from seal_msgs_py import convert

    m = convert.message_class("geometry_msgs/msg/WrenchStamped")()
    m.header = convert.header(t, frame)
    m.wrench.force.x, m.wrench.force.y, m.wrench.force.z = f
    m.wrench.torque.x, m.wrench.torque.y, m.wrench.torque.z = f
    return m


def _inject(kind: str, run, probe, clock) -> str:
    """Apply the fault; returns what was done (one line)."""
    if kind.startswith("kill:"):
        node = kind.split(":", 1)[1]
        return f"SIGKILL {node}: {run.signal_node(node, signal.SIGKILL)} process(es)"
    if kind.startswith("stop:"):
        return _pause_node(run, kind.split(":", 1)[1])
    if kind in ("nan_disturbance", "huge_disturbance"):
        return _bad_disturbance(probe, clock, nan=kind == "nan_disturbance")
    if kind == "ctrl_c":
        run.proc.send_signal(signal.SIGINT)
        return "SIGINT to the launcher"
    if kind == "udp_garbage":
        return _udp_garbage(run)
    injectors = {"bad_events": _bad_events, "bad_diagnostics": _bad_diagnostics, "huge_trajectory": _huge_trajectory,
                 "goal_flood": _goal_flood}
    if kind not in injectors:
        raise ValueError(f"unknown injector {kind!r}")
    return injectors[kind](probe, clock)


def _pause_node(run, node: str) -> str:
    """SIGSTOP the node's processes for 2 s, then SIGCONT."""
    n = run.signal_node(node, signal.SIGSTOP)
    time.sleep(2.0)
    run.signal_node(node, signal.SIGCONT)
    return f"SIGSTOP {node} for 2 s: {n} process(es)"


def _bad_events(probe, clock) -> str:
    """Malformed /seal/events: a JSON list, broken JSON, null, a bare string."""
    from seal_msgs_py import topics

    for text in ("[1, 2]", "{not json", "null", '"text"'):
        probe.publish(topics.EVENTS, _string(text))
    return "4 malformed events"


def _bad_diagnostics(probe, clock) -> str:
    """/diagnostics arrays whose latency batch, window and solve time do not parse (5 of them)."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    from seal_msgs_py import topics

    st = [DiagnosticStatus(name="seal_sim: command loop", message="x",
                           values=[KeyValue(key="latency_us", value="abc,1e99"), KeyValue(key="t_first", value="x")]),
          DiagnosticStatus(name="controller", message="x", values=[KeyValue(key="solve_ms", value="fast")])]
    for _ in range(5):
        probe.publish(topics.DIAGNOSTICS, DiagnosticArray(status=st))
    return "5 malformed diagnostics arrays"


def _bad_disturbance(probe, clock, nan: bool) -> str:
    """A NaN (2 s) or 1e6 N (3 s) force, rate and bound on both disturbance topics at 50 Hz."""
    from seal_msgs_py import topics

    val = (math.nan,) * 3 if nan else (1e6, -1e6, 1e6)
    dur = 2.0 if nan else 3.0
    end = time.monotonic() + dur
    n = 0
    while time.monotonic() < end:
        t = clock()
        probe.publish(topics.DISTURBANCE, _wrench(t, val))
        probe.publish(topics.DISTURBANCE_RATE_BOUND, _wrench(t, val))
        n += 1
        time.sleep(0.02)
    return f"{n} disturbance pairs of {val[0]:g} N over {dur:g} s"


def _huge_trajectory(probe, clock) -> str:
    """One valid-looking trajectory message of 50,000 points (a hold, its points repeated)."""
    from seal_msgs_py.types import Trajectory

    from seal_msgs_py import convert, topics

    tr = Trajectory.hold([12.0, 0.0, 1.2], clock(), duration=2499.0)
    m = convert.trajectory_to_msg(tr, dt=0.05)
    m.points = (list(m.points) * 2)[:50_000] if len(m.points) < 50_000 else list(m.points)[:50_000]
    probe.publish(topics.TRAJECTORY, m)
    return f"one trajectory of {len(m.points)} points"


def _goal_flood(probe, clock) -> str:
    """Goals as fast as the probe publishes them (1 ms apart) for 5 s."""
    from seal_msgs_py import convert, topics

    end, n = time.monotonic() + 5.0, 0
    while time.monotonic() < end:
        probe.publish(topics.GOAL, convert.pose_stamped([22.5, 0.0, 1.2], clock()))
        n += 1
        time.sleep(0.001)
    return f"{n} goals in 5 s"


def _udp_garbage(run) -> str:
    """3000 1-byte datagrams at the bridge's UDP port, each from a new source port."""
    port = _bridge_port(run)
    if port is None:
        return "bridge port not found: nothing sent"
    n = 0
    for _ in range(3000):
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:  # a new source port each time
            s.sendto(b"\xfd", ("127.0.0.1", port))
            n += 1
    return f"{n} 1-byte datagrams from {n} source ports to udp {port}"


def _bridge_port(run) -> int | None:
    for pid in run.node_pids("mavlink_bridge_node"):
        try:
            args = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        for a in args:
            s = a.decode(errors="replace")
            if s.startswith("url:=udpin:"):
                return int(s.rsplit(":", 1)[1])
    return None


# ---------------------------------------------------------------------------- one case
def run_case(case: Case, inject_after_s: float = 2.0) -> dict:
    from live_graph import LauncherRun, Probe

    from seal_msgs_py import topics

    with tempfile.TemporaryDirectory() as tmp:
        run = LauncherRun("default", Path(tmp), case.args)
        probe = Probe(run.domain_id, "seal_bench_faults")
        seen = {"traj": 0, "cmd": 0, "nan_cmd": 0, "t_sim": 0.0}

        def on_cmd(m):
            seen["cmd"] += 1
            vals = (m.twist.linear.z, m.twist.angular.x, m.twist.angular.y, m.twist.angular.z)
            if not all(math.isfinite(v) for v in vals):
                seen["nan_cmd"] += 1
            seen["t_sim"] = m.header.stamp.sec + m.header.stamp.nanosec * 1e-9

        probe.subscribe(topics.TRAJECTORY, lambda m: seen.__setitem__("traj", seen["traj"] + 1))
        probe.subscribe(topics.CMD, on_cmd)
        did, t0 = "not injected (the flight never started)", time.monotonic()
        try:
            while run.alive() and seen["traj"] == 0 and time.monotonic() - t0 < FLIGHT_TIMEOUT_S:
                time.sleep(0.1)
            if run.alive() and seen["traj"]:
                time.sleep(inject_after_s)
                if run.alive():
                    did = _inject(case.inject, run, probe, lambda: seen["t_sim"])
            code = run.wait(max(FLIGHT_TIMEOUT_S - (time.monotonic() - t0), 30.0))
        finally:
            probe.close()
        s = run.summary()
        tail = run.log_tail(8)
    collision = bool(s and s.get("collision"))
    ok = (s is not None and not collision and seen["nan_cmd"] == 0 and code in (0, 1)
          and (case.expect != "success" or bool(s.get("success"))))
    return {"passed": bool(ok), "expect": case.expect, "injected": did, "exit_code": code,
            "summary_written": s is not None, "success": bool(s and s.get("success")), "collision": collision,
            "reason": (s or {}).get("reason"), "nan_commands": seen["nan_cmd"], "commands": seen["cmd"],
            "min_clearance_m": (s or {}).get("min_clearance_m"), "bad_messages": (s or {}).get("bad_messages"),
            "deaths": {k: {"restarts": v.get("restarts"), "downtime_s": v.get("downtime_s"), "exit_codes": v.get("death_exit_codes")}
                       for k, v in (s or {}).get("nodes", {}).items() if v.get("deaths")},
            **({} if ok else {"launcher_log_tail": tail})}


def run(quick: bool = False, cases: str = "", progress: bool = True) -> dict:
    names = [c.name for c in CASES]
    chosen = [c for c in CASES if (c.name in QUICK if quick else True)]
    if cases:
        want = [x.strip() for x in cases.split(",") if x.strip()]
        unknown = [x for x in want if x not in names]
        if unknown:
            raise ValueError(f"--cases: unknown case(s) {unknown}; known: {names}")
        chosen = [c for c in CASES if c.name in want]
    results = {}
    for i, c in enumerate(chosen):
        if progress:
            print(f"[faults {i + 1}/{len(chosen)}] {c.name}: {c.doc}", file=sys.stderr, flush=True)
        r = results[c.name] = run_case(c)
        if progress:
            print(f"[faults {i + 1}/{len(chosen)}] {c.name}: {'passed' if r['passed'] else 'FAILED'} ({r['reason']}; "
                  f"{r['injected']})", file=sys.stderr, flush=True)
    return {
        "cases": len(results),
        "passed": sum(r["passed"] for r in results.values()),
        "collisions": sum(r["collision"] for r in results.values()),
        "nan_commands": sum(r["nan_commands"] for r in results.values()),
        "summaries_written": sum(r["summary_written"] for r in results.values()),
        "failed_cases": [k for k, r in results.items() if not r["passed"]],
        "load_avg_1min_end": round(os.getloadavg()[0], 2),
        "results": results,
    }


def add_arguments(p):
    p.add_argument("--quick", action="store_true", help=f"only {', '.join(QUICK)}")
    p.add_argument("--cases", default="", help="comma-separated case names (default: all)")
