"""Soak benchmark: the node graph flying back and forth for ``--minutes`` of wall time.

The launcher (``seal_launch.py``, headless, nothing recorded) runs in a child process on a
private ROS domain and flies the ``default`` corridor between its start and goal, over and over
(a temporary scenario with the legs as its goals; its moving column is left out so a rare
collision does not end the run early: this measures resources, not planning). Every
``--sample-s`` seconds of wall time the benchmark reads the resident set size (RSS, VmRSS of
``/proc``) of the launcher and of every node process; it also subscribes to ``/diagnostics``
itself and collects the simulator's loop-latency batches (odometry published -> command taken,
timed in the simulator). The scenario's time limit (``--minutes`` of simulated time) ends the
run; the launcher then writes its ``summary.json`` (dropped 10 ms command ticks, node exit codes),
which the benchmark reads.

Last stdout line with ``--json``: ``{"minutes": M, "rss_growth_mb_per_min_max": .., "latency_p99_ms_max":
.., "dropped_ticks": .., "deaths": 0, ...}`` where ``rss_growth_mb_per_min`` per process is the
least-squares slope of RSS over time after the first minute (start-up, caches and the first
compilation excluded), ``latency_p99_ms_per_min`` the loop latency p99 of each wall minute, and
``deaths`` the node processes that exited before the end. Targets (10 min): every process <= 0.1
MB/min, no death, 0 dropped ticks at load <= 2.
"""
from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
LEG_S = 9.0  # [s] about one corridor leg (flight + goal acceptance) at 2 m/s


def _soak_scenario(minutes: float, folder: Path) -> Path:
    """The default scenario with its start and goal as alternating goals for ``minutes`` (written to folder)."""
    import yaml
    from seal_sim.core.scenario import scenario_path

    base = yaml.safe_load(scenario_path("default").read_text())
    start, goal = list(base["start"]["position"]), list(base["goals"][-1])
    legs = max(2, int(math.ceil(minutes * 60.0 / LEG_S)) + 2)
    base["goals"] = [goal if k % 2 == 0 else start for k in range(legs)]
    base["time_limit"] = float(minutes * 60.0)  # the run ends on its own (reason "time limit") and writes its summary
    base["obstacles"]["moving"] = []
    base["name"] = "soak"
    base["description"] = "default corridor, start <-> goal legs, no moving column (seal_bench soak)"
    path = folder / "soak.yaml"
    path.write_text(yaml.safe_dump(base, sort_keys=False))
    return path


def _rss_kb(pid: int) -> int | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except (OSError, ValueError, IndexError):
        return None
    return None


def _process_tree(root: int) -> dict[int, str]:
    """``{pid: name}`` of ``root`` and all its descendants (name = the executable's base name)."""
    children: dict[int, list[int]] = {}
    names: dict[int, str] = {}
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
            ppid = int(stat[stat.rindex(")") + 2:].split()[1])
            cmd = (d / "cmdline").read_bytes().split(b"\0")
        except (OSError, ValueError, IndexError):
            continue
        children.setdefault(ppid, []).append(int(d.name))
        exe = next((Path(a.decode(errors="replace")).name for a in cmd[1:2] if a), "") or Path(cmd[0].decode(errors="replace")).name
        names[int(d.name)] = exe.removesuffix(".py")
    out, todo = {}, [root]
    while todo:
        p = todo.pop()
        out[p] = names.get(p, str(p))
        todo.extend(children.get(p, []))
    return out


def _slope_mb_per_min(samples: list[tuple[float, float]], skip_s: float) -> float | None:
    pts = [(t, kb) for t, kb in samples if t >= skip_s]
    if len(pts) < 2:
        return None
    t = np.array([p[0] for p in pts]) / 60.0
    mb = np.array([p[1] for p in pts]) / 1024.0
    if np.ptp(t) <= 0:
        return None
    return float(np.polyfit(t, mb, 1)[0])


class _LatencyListener:
    """Collects the simulator's loop-latency batches from /diagnostics (own rclpy context)."""

    def __init__(self, domain_id: int):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray

        from seal_msgs_py import convert, topics

        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=domain_id)
        self.node = rclpy.create_node("seal_bench_soak", context=self.ctx)
        self.batches: list[tuple[float, list[float]]] = []  # (wall s since start, latencies ms)
        self.t0 = time.monotonic()
        self.node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, self._on, convert.qos_profile(topics.RELIABLE))
        from rclpy.executors import SingleThreadedExecutor

        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _on(self, msg):
        import flight_report as fr

        for st in msg.status:
            d = {"name": st.name, **{kv.key: kv.value for kv in st.values}}
            lat = fr.loop_latency_ms([d])
            if lat.size:
                self.batches.append((time.monotonic() - self.t0, lat.tolist()))

    def _spin(self):
        while not self.stop.is_set() and self.ctx.ok():
            self.ex.spin_once(timeout_sec=0.2)

    def close(self):
        import rclpy

        self.stop.set()
        self.thread.join(timeout=5)
        self.ex.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.ctx)


def run(minutes: float = 10.0, sample_s: float = 60.0, real_time_factor: float = 1.0, progress: bool = True) -> dict:
    if not (0 < minutes <= 24 * 60 and math.isfinite(minutes)):
        raise ValueError(f"--minutes must be in (0, 1440], got {minutes}")
    if not (1.0 <= sample_s <= 600.0):
        raise ValueError(f"--sample-s must be in [1, 600], got {sample_s}")
    sys.path.insert(0, str(HERE))
    import random

    domain = random.choice([d for d in range(1, 101) if d not in (28, 44, 48)])
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        scen = _soak_scenario(minutes, tmp)
        env = dict(os.environ, PYTHONUNBUFFERED="1", ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
        cmd = [sys.executable, str(HERE / "seal_launch.py"), str(scen), "--headless", "--no-record", "--out", str(tmp / "runs"),
               "--domain-id", str(domain), "--real-time-factor", str(real_time_factor), "--quiet"]
        log = open(tmp / "launcher.log", "w")
        launcher = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True)
        listener = _LatencyListener(domain)
        rss: dict[str, list[tuple[float, float]]] = {}
        seen: dict[int, str] = {}
        t0 = time.monotonic()
        hard_end = t0 + minutes * 60.0 / real_time_factor + 600.0  # start-up, the last leg, shutdown
        next_sample = t0
        try:
            while time.monotonic() < hard_end and launcher.poll() is None:
                now = time.monotonic()
                if now >= next_sample:
                    for pid, name in _process_tree(launcher.pid).items():
                        kb = _rss_kb(pid)
                        if kb is None or name in ("bash", "sh"):
                            continue
                        key = "launcher" if pid == launcher.pid else name
                        seen[pid] = key
                        rss.setdefault(key, []).append((now - t0, float(kb)))
                    if progress:
                        cur = {k: round(v[-1][1] / 1024, 1) for k, v in rss.items()}
                        print(f"[soak {int((now - t0) // 60)}:{int((now - t0) % 60):02d}] RSS MB {cur}", file=sys.stderr, flush=True)
                    next_sample += sample_s
                time.sleep(min(1.0, max(0.05, next_sample - time.monotonic())))
            overran = launcher.poll() is None
            if overran:
                launcher.send_signal(signal.SIGINT)  # past its time limit: stop it like Ctrl-C
            try:
                launcher.wait(timeout=120)
            except subprocess.TimeoutExpired:
                os.killpg(launcher.pid, signal.SIGKILL)
                launcher.wait()
        finally:
            listener.close()
            log.close()
        wall_s = time.monotonic() - t0
        summaries = sorted((tmp / "runs").glob("*/summary.json"))
        summary = json.loads(summaries[-1].read_text()) if summaries else None
        tail = (tmp / "launcher.log").read_text().splitlines()[-12:]
    per_min: dict[int, list[float]] = {}
    for t, lat in listener.batches:
        per_min.setdefault(int(t // 60.0), []).extend(lat)
    p99 = [round(float(np.percentile(v, 99)), 3) for _, v in sorted(per_min.items()) if v]
    growth = {k: _slope_mb_per_min(v, skip_s=60.0 if minutes > 2 else 0.0) for k, v in rss.items()}
    growth = {k: (round(v, 4) if v is not None else None) for k, v in growth.items()}
    nodes = (summary or {}).get("nodes", {})
    deaths = sum(1 for v in nodes.values() if v.get("died"))
    known = [v for v in growth.values() if v is not None]
    return {
        "minutes": minutes,
        "wall_s": round(wall_s, 1),
        "rss_growth_mb_per_min_max": max(known) if known else None,
        "rss_growth_mb_per_min": growth,
        "rss_mb_last": {k: round(v[-1][1] / 1024.0, 1) for k, v in rss.items()},
        "latency_p99_ms_max": max(p99) if p99 else None,
        "latency_p99_ms_per_min": p99,
        "dropped_ticks": (summary or {}).get("dropped_cmd_ticks"),
        "cmd_rate_hz": (summary or {}).get("cmd_rate_hz"),
        "deaths": deaths,
        "goals_reached": sum(1 for e in (summary or {}).get("events", []) if e.get("type") == "goal_reached"),
        "reason": (summary or {}).get("reason"),
        "summary_written": summary is not None,
        "overran": overran,
        "load_avg_1min_end": round(os.getloadavg()[0], 2),
        **({} if summary is not None else {"launcher_log_tail": tail}),
    }


def add_arguments(p):
    p.add_argument("--minutes", type=float, default=10.0, help="wall minutes to fly")
    p.add_argument("--sample-s", type=float, default=60.0, help="RSS sample period [s, wall]")
    p.add_argument("--real-time-factor", type=float, default=1.0)
