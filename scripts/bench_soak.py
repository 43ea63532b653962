"""Soak benchmark: the node graph flying back and forth for ``--minutes`` of wall time.

The launcher (``seal_launch.py``, headless, nothing recorded) runs in a child process on a
private ROS domain and flies the ``default`` corridor between its start and goal, over and over
(a temporary scenario with the legs as its goals; its moving column is left out and a collision
does not end the run (``stop_on_collision: false``; counted in ``collisions``): this measures
resources, not planning, and on a loaded machine one late tick can brush an obstacle). Every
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

import math
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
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
    base["stop_on_collision"] = False  # a brush with an obstacle must not end a resource measurement
    base["name"] = "soak"
    base["description"] = "default corridor, start <-> goal legs, no moving column (seal_bench soak)"
    path = folder / "soak.yaml"
    path.write_text(yaml.safe_dump(base, sort_keys=False))
    return path


def _slope_mb_per_min(samples: list[tuple[float, float]], skip_s: float) -> float | None:
    pts = [(t, kb) for t, kb in samples if t >= skip_s]
    if len(pts) < 2:
        return None
    t = np.array([p[0] for p in pts]) / 60.0
    mb = np.array([p[1] for p in pts]) / 1024.0
    if np.ptp(t) <= 0:
        return None
    return float(np.polyfit(t, mb, 1)[0])


def run(minutes: float = 10.0, sample_s: float = 60.0, real_time_factor: float = 1.0, progress: bool = True) -> dict:
    if not (0 < minutes <= 24 * 60 and math.isfinite(minutes)):
        raise ValueError(f"--minutes must be in (0, 1440], got {minutes}")
    if not (1.0 <= sample_s <= 600.0):
        raise ValueError(f"--sample-s must be in [1, 600], got {sample_s}")
    from live_graph import LauncherRun, Probe

    from seal_msgs_py import topics

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        run_ = LauncherRun(_soak_scenario(minutes, tmp), tmp, ["--real-time-factor", str(real_time_factor)])
        probe = Probe(run_.domain_id, "seal_bench_soak")
        batches: list[tuple[float, list[float]]] = []  # (wall s since start, loop latencies [ms])
        probe.subscribe(topics.DIAGNOSTICS, _latency_collector(batches, run_.t0))
        rss: dict[str, list[tuple[float, float]]] = {}
        hard_end = run_.t0 + minutes * 60.0 / real_time_factor + 600.0  # start-up, the last leg, shutdown
        try:
            overran = _sample_until_done(run_, rss, hard_end, sample_s, progress)
        finally:
            probe.close()
        wall_s = time.monotonic() - run_.t0
        summary = run_.summary()
        tail = run_.log_tail()
    return _soak_result(minutes, wall_s, batches, rss, summary, tail, overran)


def _latency_collector(batches: list, t0: float):
    """A /diagnostics callback appending ``(s since t0, the command loop's latencies [ms])`` to ``batches``."""
    import flight_report as fr

    def on_diag(msg):
        for st in msg.status:
            lat = fr.loop_latency_ms([{"name": st.name, **{kv.key: kv.value for kv in st.values}}])
            if lat.size:
                batches.append((time.monotonic() - t0, lat.tolist()))

    return on_diag


def _sample_until_done(run_, rss: dict, hard_end: float, sample_s: float, progress: bool) -> bool:
    """Sample the run's RSS every ``sample_s`` s until it ends or ``hard_end`` (monotonic clock), then wait for
    it (stopped like Ctrl-C if still running). Returns whether it overran."""
    t0 = run_.t0
    next_sample = t0
    while time.monotonic() < hard_end and run_.alive():
        now = time.monotonic()
        if now >= next_sample:
            _sample_rss(run_.pid, rss, now - t0)
            if progress:
                cur = {k: round(v[-1][1] / 1024, 1) for k, v in rss.items()}
                print(f"[soak {int((now - t0) // 60)}:{int((now - t0) % 60):02d}] RSS MB {cur}", file=sys.stderr, flush=True)
            next_sample += sample_s
        time.sleep(min(1.0, max(0.05, next_sample - time.monotonic())))
    overran = run_.alive()
    run_.wait(0.0 if overran else 120.0)  # past its time limit: stopped like Ctrl-C
    return overran


def _sample_rss(launcher_pid: int, rss: dict, t: float) -> None:
    """Append ``(t [s], RSS [kB])`` per process of the launcher's tree (shells left out) to ``rss[name]``."""
    from live_graph import process_tree, rss_kb

    for pid, name in process_tree(launcher_pid).items():
        kb = rss_kb(pid)
        if kb is None or name in ("bash", "sh"):
            continue
        rss.setdefault("launcher" if pid == launcher_pid else name, []).append((t, float(kb)))


def _soak_result(minutes: float, wall_s: float, batches: list, rss: dict, summary: dict | None, tail,
                 overran: bool) -> dict:
    """The JSON object (module docstring) from the latency batches, the RSS samples and the launcher's summary."""
    per_min: dict[int, list[float]] = {}
    for t, lat in batches:
        per_min.setdefault(int(t // 60.0), []).extend(lat)
    p99 = [round(float(np.percentile(v, 99)), 3) for _, v in sorted(per_min.items()) if v]
    growth = {k: _slope_mb_per_min(v, skip_s=60.0 if minutes > 2 else 0.0) for k, v in rss.items()}
    growth = {k: (round(v, 4) if v is not None else None) for k, v in growth.items()}
    nodes = (summary or {}).get("nodes", {})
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
        "deaths": sum(v.get("deaths", int(bool(v.get("died")))) for v in nodes.values()),  # respawned or not
        "goals_reached": sum(1 for e in (summary or {}).get("events", []) if e.get("type") == "goal_reached"),
        "collisions": sum(1 for e in (summary or {}).get("events", []) if e.get("type") == "collision"),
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
