"""The launcher's memory is bounded whatever the run's length, and its running statistics give the
summary's numbers as the full record did (flight_report's definitions on every sample); respawn
accounting (deaths, restarts, downtime, exit codes, CPU across processes) is honest."""
import json
import math
import sys
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "scripts"))

import flight_report as fr  # noqa: E402
from run_stats import Decimated, Quantiles, RespawnLedger, TickStats  # noqa: E402


# ----------------------------------------------------------------------------- run_stats (no ROS)
def _stamps(n=3000, seed=0):
    """Command stamps on the 10 ms grid with gaps of 1-3 ticks, delivered slightly out of order."""
    rng = np.random.default_rng(seed)
    t = 0.01 * np.arange(n) + 100.0
    t = t[rng.random(n) > 0.03]  # ~3 % of the ticks missing
    order = np.argsort(np.arange(len(t)) + rng.integers(0, 8, len(t)))  # local reordering (<= 8 samples)
    return t, t[order]


def test_tick_stats_equal_dropped_ticks_of_the_sorted_stamps_in_a_window():
    t, arrived = _stamps()
    lo, hi = 105.0, 120.0
    run, win = TickStats(), TickStats(lo=lo)
    for x in arrived:
        run.add(x)
        if x >= 119.0 and win.hi is None:  # the end of the run is decided while stamps still arrive
            win.end(hi)
        win.add(x)
    assert run.result() == (len(t), fr.dropped_ticks(t))
    assert win.result() == (int(np.sum(fr.in_window(t, (lo, hi)))), fr.dropped_ticks(t, (lo, hi)))
    assert fr.dropped_ticks(t, (lo, hi)) > 0  # the case has gaps to count
    assert len(run._heap) <= run.reorder  # bounded


def test_quantiles_exact_then_binned_within_half_a_percent():
    rng = np.random.default_rng(1)
    v = rng.lognormal(1.0, 0.6, 50000)
    q = Quantiles(exact_cap=1000)
    q.extend(v[:800])
    assert q.exact and q.percentile(99) == pytest.approx(np.percentile(v[:800], 99), rel=1e-12)
    q.extend(v[800:])
    q.add(float("nan"))
    assert not q.exact and q.count == len(v)
    for pct in (50, 99):
        assert q.percentile(pct) == pytest.approx(np.percentile(v, pct), rel=0.006)
    assert q.nbytes() < 64 * 1024  # no longer grows with the values
    assert Quantiles().percentile(50) is None


def test_decimated_series_stays_bounded_and_spans_the_whole_run():
    d = Decimated(2, cap=1000)
    for k in range(100000):
        d.add((0.01 * k, float(k)))
    a = d.array()
    assert 500 <= len(a) <= 1000
    assert a[0, 1] == 0 and a[-1, 1] >= 100000 - d.stride  # from the start to (nearly) the end
    assert np.all(np.diff(a[:, 1]) == d.stride)  # evenly thinned
    small = Decimated(2, cap=1000)
    for k in range(700):
        small.add((k, k))
    assert len(small) == 700 and small.stride == 1  # short runs keep every sample


def test_respawn_ledger_counts_deaths_restarts_downtime_and_exit_codes():
    led = RespawnLedger()
    led.died("controller", -9, 10.0)
    led.restarted("controller", 10.1)
    led.output("controller", 9.9)  # a command from before the restart: not back yet
    led.output("controller", 12.5)  # the first command of the new process
    led.output("controller", 13.0)
    led.died("controller", 1, 20.0)
    led.restarted("controller", 20.1)  # never back before the end
    led.died("planner", -15, 30.0)  # not respawned
    s = led.summary("controller", t_end=25.0, t_origin=5.0)
    assert s["restarts"] == 2 and s["death_exit_codes"] == [-9, 1]
    assert s["downtime_s"] == pytest.approx(2.5 + 5.0)
    assert [d["back"] for d in s["death_log"]] == [True, False]
    assert [d["t"] for d in s["death_log"]] == [5.0, 15.0]
    p = led.summary("planner", t_end=40.0)
    assert p["restarts"] == 0 and p["downtime_s"] == pytest.approx(10.0) and p["death_exit_codes"] == [-15]
    assert led.summary("observer", 40.0) == {"deaths": 0, "restarts": 0, "downtime_s": 0.0, "death_exit_codes": [],
                                             "death_log": []}


def test_node_process_cpu_adds_up_over_respawns_and_exit_codes_are_kept(tmp_path):
    import os
    import signal
    import time

    from node_process import NodeProcess

    burn = "import time\nx = sum(range(3_000_000))\ntime.sleep(60)\n"
    p = NodeProcess("burner", [sys.executable, "-c", burn], tmp_path, dict(os.environ))
    seen = []
    for _ in range(2):
        p.start()
        deadline = time.monotonic() + 60.0
        while p.cpu_s <= (seen[-1] if seen else 0.0) and time.monotonic() < deadline:  # until this process used CPU
            time.sleep(0.05)
            p.sample_cpu()
        seen.append(p.cpu_s)
        os.killpg(p.pid, signal.SIGKILL)
        p.proc.wait()
        assert p.exit_code == -9
        p.sample_cpu()  # dead: the last sample stays
        assert p.cpu_s == seen[-1]
    assert p.starts == 2
    assert seen[1] > seen[0] > 0.0  # the second process's CPU adds to the first's: differences never go negative


# ----------------------------------------------------------------------------- the monitor (ROS messages)
def _traj(t0, y=0.0, length=30.0):
    from seal_msgs_py.trajectory import Trajectory

    times = t0 + np.array([0.0, 0.1, 0.2, 1.0]) * length
    p = np.column_stack([np.linspace(0.0, 12.0, 4), np.full(4, y), np.full(4, 1.5)])
    return Trajectory.from_hermite(times, p, np.zeros((4, 3)), np.zeros((4, 3)))


def _feed(mon, msgs):
    from rclpy.serialization import serialize_message

    for topic, m in msgs:
        mon._on_raw(topic, serialize_message(m))


def _odom(t, p):
    from seal_msgs_py.types import State

    from seal_msgs_py import convert

    m = convert.state_to_odometry(State(p=p, t=t))
    m.header.stamp = convert.time_to_msg(t)
    return m


def _cmd(t):
    from seal_msgs_py.types import Command

    from seal_msgs_py import convert

    m = convert.command_to_msg(Command(thrust=9.0, rates=np.zeros(3), t=t))
    m.header.stamp = convert.time_to_msg(t)
    return m


def _string(text):
    from std_msgs.msg import String

    return String(data=text)


def _loop_batch(t0, t1, lat_us):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    vals = [KeyValue(key="latency_us", value=",".join(str(int(x)) for x in lat_us)),
            KeyValue(key="t_first", value=str(t0)), KeyValue(key="t_last", value=str(t1))]
    return DiagnosticArray(status=[DiagnosticStatus(name=fr.LOOP_DIAGNOSTIC, message="ok", values=vals),
                                   DiagnosticStatus(name="controller", message="track",
                                                    values=[KeyValue(key="solve_ms", value=f"{0.5 + 0.01 * t0:.3f}")])])


def _flight(t_from, t_to, trajs, rng):
    """Odometry near the trajectory in force and commands (some ticks missing), in arrival order."""
    from seal_msgs_py import convert, topics

    out = []
    for k, t in enumerate(np.arange(t_from, t_to, 0.01)):
        tr = [x for x in trajs if x.t0 <= t]
        p = (tr[-1].position(t) if tr else np.array([0.0, 0.0, 1.5])) + rng.normal(0, 0.02, 3)
        out.append((topics.ODOM, _odom(float(t), p)))
        if rng.random() > 0.02:
            out.append((topics.CMD, _cmd(float(t))))
        for x in trajs:
            if abs(x.t0 - 0.05 - t) < 0.005:  # a plan arrives 50 ms after its start
                out.append((topics.TRAJECTORY, convert.trajectory_to_msg(x)))
        if k % 100 == 99:
            out.append((topics.DIAGNOSTICS, _loop_batch(t - 0.99, t, rng.uniform(800, 4000, 100))))
            out.append((topics.PLANNER_STATE, _string(f'{{"state": "tracking", "plan_ms": {5 + k % 7}}}')))
    return out


@pytest.fixture
def monitor():
    import rclpy
    from graph_monitor import GraphMonitor

    rclpy.init()
    mon = GraphMonitor(log=None)
    yield mon
    mon.close()
    rclpy.shutdown()


@pytest.mark.ros
def test_monitor_statistics_equal_the_full_record(monitor):
    """The summary's numbers from the bounded monitor = flight_report on every sample (what it kept before)."""
    from seal_msgs_py import topics

    rng = np.random.default_rng(3)
    trajs = [_traj(10.0), _traj(14.0, y=0.3), _traj(19.0, y=-0.2)]
    msgs = _flight(8.0, 26.0, trajs, rng)
    events = [{"type": "goal_reached", "t": 12.0, "min_clearance": 0.8}, {"type": "collision", "t": 20.0, "min_clearance": 0.4},
              {"type": "goal_reached", "t": 25.0, "min_clearance": 0.35}]
    msgs[500:500] = [(topics.EVENTS, _string(json.dumps(e))) for e in events]
    t0, t1 = 10.0, 24.0
    opened = False
    for topic, m in msgs:  # the window opens at the first goal and closes at the end of the run
        stamp = m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 if hasattr(m, "header") else None
        if not opened and stamp is not None and stamp >= t0:
            monitor.start_window(t0)
            opened = True
        if stamp is not None and stamp > t1 and monitor.window[1] == math.inf:
            monitor.end_window(t1)  # (the launcher: t1 = its clock when it decides the end)
        _feed(monitor, [(topic, m)])
    # the full record, as the launcher kept it before
    odom = [(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9, np.array([m.pose.pose.position.x, m.pose.pose.position.y,
                                                                             m.pose.pose.position.z])) for tp, m in msgs if tp == topics.ODOM]
    cmd_t = [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for tp, m in msgs if tp == topics.CMD]
    diags = [{"name": s.name, **{kv.key: kv.value for kv in s.values}} for tp, m in msgs if tp == topics.DIAGNOSTICS for s in m.status]
    errs = fr.tracking_errors(odom, trajs, (t0, t1))
    n, avg, mx = monitor.tracking_error()
    assert n == errs.size > 1000 and avg == pytest.approx(float(np.mean(errs)), rel=1e-9) and mx == pytest.approx(float(np.max(errs)))
    assert monitor.cmd_window.result() == (int(np.sum(fr.in_window(cmd_t, (t0, t1)))), fr.dropped_ticks(cmd_t, (t0, t1)))
    assert monitor.cmd_run.result() == (len(cmd_t), fr.dropped_ticks(cmd_t))
    loop = fr.loop_latency_ms(diags, (t0, t1))
    assert monitor.lat_loop.count == loop.size and monitor.lat_loop.percentile(99) == pytest.approx(np.percentile(loop, 99))
    assert monitor.solve_ms.percentile(99) == pytest.approx(fr.percentile(fr.diagnostic_values(diags, "solve_ms"), 99))
    assert monitor.plan_ms.count > 0
    assert monitor.count("goal_reached") == 2 and monitor.count("collision") == 1
    assert monitor.min_clearance == fr.min_clearance(events) == 0.35
    assert monitor.trajectory_count == 3 and monitor.clock_back is None and not monitor.truncated()
    assert monitor.lat_monitor.count == monitor.cmd_window.result()[0]  # one latency per command in the window


@pytest.fixture
def small_monitor(monkeypatch):
    """A monitor whose bounded stores are small, so a short replay fills them all (the logic is the same)."""
    import graph_monitor as gm
    import rclpy

    for name, v in (("ODOM_RECENT", 64), ("ODOM_PLOT_CAP", 512), ("MAX_PLANS", 4), ("MAX_EVENTS", 20),
                    ("RECENT_DIAGNOSTICS", 16), ("QUANTILE_EXACT", 500), ("ODOM_DELAY", 50)):
        monkeypatch.setattr(gm, name, v)
    rclpy.init()
    mon = gm.GraphMonitor(log=None)
    yield mon
    mon.close()
    rclpy.shutdown()


@pytest.mark.ros
def test_monitor_memory_stays_bounded_over_a_long_run(small_monitor):
    """Replays of a 10 s flight (odometry, commands, plans, events, diagnostics, planner states): once the
    bounded stores are full, what the monitor keeps stops growing (keeping every sample would grow ~6.5 MB/min)."""
    import graph_monitor as gm
    from rclpy.serialization import serialize_message

    from seal_msgs_py import topics

    mon = small_monitor
    rng = np.random.default_rng(4)
    trajs = [_traj(10.0 + 3.0 * k, y=0.1 * k, length=4.0) for k in range(3)]
    flight = _flight(9.0, 19.0, trajs, rng)
    flight += [(topics.EVENTS, _string('{"type": "goal_reached", "min_clearance": 0.5}'))] * 10
    flight += [(topics.PLANNER_STATE, _string(f'{{"plan_ms": {k}, "plan": {{"t0": {10.0 + k}, "frs_radii": [0.1, 0.2]}}}}'))
               for k in range(3)]
    data = [(tp, serialize_message(m)) for tp, m in flight]
    mon.start_window(9.0)

    def replay(n):
        for _ in range(n):
            for tp, d in data:
                mon._on_raw(tp, d)

    replay(3)  # every store fills (and the statistics switch to their histograms)
    assert not mon.lat_loop.exact and mon.odom_series.stride > 1 and mon.events_dropped > 0
    tracemalloc.start(8)
    replay(1)  # the bounded stores now hold traced objects only (what they held before is replaced)
    only = [tracemalloc.Filter(True, "*graph_monitor.py", all_frames=True)]  # what the monitor allocated, no other thread
    before = tracemalloc.take_snapshot().filter_traces(only)
    replay(3)  # 30 s more: ~3,000 odometry and ~2,900 command samples, 9 plans, 30 events, 120 statuses
    after = tracemalloc.take_snapshot().filter_traces(only)
    tracemalloc.stop()
    growth = sum(s.size_diff for s in after.compare_to(before, "filename"))
    assert growth < 150_000, f"the monitor grew by {growth / 1e3:.0f} kB over 30 s of messages"
    assert len(mon.odom) == gm.ODOM_RECENT and len(mon.odom_series) <= gm.ODOM_PLOT_CAP
    assert len(mon.trajectories) == gm.MAX_PLANS and len(mon.planner_states) == gm.MAX_PLANS
    assert len(mon.events) == gm.MAX_EVENTS and len(mon.diagnostics) == gm.RECENT_DIAGNOSTICS
    assert mon.trajectory_count == 7 * 3 and mon.count("goal_reached") == 7 * 10  # everything still counted
    assert mon.events_dropped == 7 * 10 - gm.MAX_EVENTS and mon.truncated()
    assert mon.odom_series.seen == 7 * 1000 and mon.lat_loop.count == 7 * 10 * 100
    n, _, _ = mon.tracking_error()
    assert n == 7 * 1000 - 7 * 100  # every odometry sample in force of a plan (the first second has none)


@pytest.mark.ros
def test_monitor_sees_the_clock_go_back(monitor):
    """A respawned simulator starts a new episode: /seal/odom stamps restart near 0."""
    from seal_msgs_py import topics

    _feed(monitor, [(topics.ODOM, _odom(t, np.zeros(3))) for t in (50.0, 50.01, 50.005, 50.02)])  # jitter is fine
    assert monitor.clock_back is None
    _feed(monitor, [(topics.ODOM, _odom(t, np.zeros(3))) for t in (0.0, 0.01)])
    assert monitor.clock_back == {"from": 50.02, "to": 0.0}


def test_figures_read_a_long_log_back_thinned_evenly_and_pairs_stay_paired(tmp_path):
    """flight.mcap of a long run: the figures' series are read back at most ~max_samples per topic
    (force and rate/bound still paired by stamp); a short log is read whole."""
    import flight_record
    from mcap_log import McapLog
    from rclpy.serialization import serialize_message
    from seal_msgs_py.types import Disturbance

    from seal_msgs_py import convert

    log = McapLog(tmp_path / "flight.mcap")
    n = 3000
    for k in range(n):  # 30 s at 100 Hz
        t = 10.0 + 0.01 * k
        f, rb = convert.disturbance_to_msgs(Disturbance(force=np.array([0.1, 0.0, 0.0]), force_rate=np.zeros(3),
                                                         bound=np.full(3, 0.05 + 1e-5 * k), t=t))
        ns = int(t * 1e9)
        log.write("/seal/odom", "nav_msgs/msg/Odometry", serialize_message(_odom(t, np.array([t, 0.0, 1.0]))), ns, ns)
        log.write("/seal/disturbance", "geometry_msgs/msg/WrenchStamped", serialize_message(f), ns, ns)
        log.write("/seal/disturbance/rate_bound", "geometry_msgs/msg/WrenchStamped", serialize_message(rb), ns + 1000, ns + 1000)
    log.close()
    thin = flight_record.read_mcap_series(tmp_path / "flight.mcap", max_samples=500)
    for topic in ("/seal/odom", "/seal/disturbance", "/seal/disturbance/rate_bound"):
        ts = np.array([s for s, _ in thin[topic]])
        assert 400 <= len(ts) <= 520, (topic, len(ts))
        assert ts[0] == pytest.approx(10.0) and ts[-1] > 39.8  # the whole span
        assert np.max(np.diff(ts)) < 0.075  # evenly: one sample per 60 ms bucket (30 s / 500)
    assert [s for s, _ in thin["/seal/disturbance"]] == [s for s, _ in thin["/seal/disturbance/rate_bound"]]
    full = flight_record.read_mcap_series(tmp_path / "flight.mcap")
    assert len(full["/seal/odom"]) == n
