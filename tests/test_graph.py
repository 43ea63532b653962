"""The real multi-process node graph: a flight of the default scenario, and fault cases."""
import os

import pytest

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def _gone(pid) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


#: the graph tests fly at half real time: each 10 ms control tick gets 20 ms of wall time, so a busy
#: machine (another CPU-bound process beside the suite) does not turn them into timing failures;
#: the real-time figures are the graph benchmark's (seal_bench.py graph, real-time factor 1)
RTF = 0.5


@pytest.fixture
def launch(ros_env, tmp_path):
    import seal_launch

    def go(**kw):
        return seal_launch.run(scenario="default", out=str(tmp_path), quiet=True, **kw)

    return go


def test_default_scenario_flies_and_records(launch):
    from mcap_log import read_log

    s = launch(real_time_factor=RTF)
    assert s["success"], s
    assert s["reached_goal"] and not s["collision"]
    for key in ("success", "reached_goal", "collision", "time_s", "min_clearance_m", "tracking_err_avg_m", "replans",
                "dropped_cmd_ticks", "nodes", "solve_ms_p99"):
        assert key in s
    assert s["tracking_err_avg_m"] < 0.3
    # the command stream flows on the 10 ms odometry ticks; the bound is loose on purpose (a loaded machine drops
    # ticks: 84 Hz was seen at load 15 with RTF 0.5); 100 Hz with no drops is the graph benchmark's target
    assert s["cmd_rate_hz"] >= 50.0, s
    assert s["odom_to_cmd_source"] == "plant" and s["odom_to_cmd_ms_p50"] is not None, s  # the simulator timed the loop
    for name, n in s["nodes"].items():
        assert n["exit_code"] == 0, (name, n)
        assert _gone(n["pid"]), f"{name} survived the launcher"
    topics = {}
    for topic, _msg, _t in read_log(os.path.join(s["run_dir"], "flight.mcap")):
        topics[topic] = topics.get(topic, 0) + 1
    for t in ("/seal/odom", "/seal/cmd", "/seal/trajectory", "/seal/disturbance"):
        assert topics.get(t, 0) > 0, (t, topics)
    assert os.path.getsize(os.path.join(s["run_dir"], "flight.png")) > 10_000
    # the timeline beside it: every panel drawn from the run's log (the simulator's truth included)
    assert s["figures"]["errors"] == [] and s["figures"]["panels_without_data"] == [], s["figures"]
    assert os.path.getsize(os.path.join(s["run_dir"], "timeline.png")) > 30_000


def test_planner_killed_mid_flight(launch):
    s = launch(real_time_factor=RTF, kill_after={"planner": 3.0})
    assert not s["success"] and "planner" in s["reason"]
    assert s["nodes"]["planner"]["died"]
    # the controller kept tracking the last trajectory: commands kept flowing after the death (loose bound, as above)
    assert s["nodes"]["controller"]["exit_code"] == 0
    assert s["cmd_count"] >= 0.5 * 100 * s["time_s"]
    assert all(_gone(n["pid"]) for n in s["nodes"].values())


def test_controller_killed_sim_holds_and_run_fails(launch):
    s = launch(real_time_factor=RTF, kill_after={"controller": 2.0})
    assert not s["success"] and "controller" in s["reason"]
    assert not s["collision"], s["events"]  # the simulator's failsafe levels and holds instead of drifting into a box
    assert s["nodes"]["controller"]["died"]
    assert s["nodes"]["sim"]["exit_code"] == 0
    with open(os.path.join(s["run_dir"], "logs", "sim.log")) as f:
        assert "command lost" in f.read()
    assert all(_gone(n["pid"]) for n in s["nodes"].values())


def test_cpu_layout_gives_the_control_loop_its_own_cpu(monkeypatch):
    import seal_launch

    monkeypatch.setattr(seal_launch.os, "sched_getaffinity", lambda pid: {0, 1, 2, 3})
    lay = seal_launch.cpu_layout(["sim", "observer", "controller", "planner"])
    assert lay["sim"] == lay["controller"] == {3}
    assert lay["observer"] == lay["planner"] == lay["launcher"] == {0, 1, 2}
    assert seal_launch.cpu_layout(["bridge", "controller", "map_publisher", "endpoint"])["bridge"] == {3}
    assert seal_launch.cpu_layout(["sim"], "none") == {}
    monkeypatch.setattr(seal_launch.os, "sched_getaffinity", lambda pid: {5})
    assert seal_launch.cpu_layout(["sim", "controller"]) == {}  # one CPU: nothing to separate
    with pytest.raises(ValueError, match="cpu layout"):
        seal_launch.cpu_layout(["sim"], "fastest")


def test_wait_settled_waits_for_a_fresh_settled_report():
    import seal_launch

    class FakeMonitor:
        def __init__(self):
            self.diagnostics = [{"name": seal_launch.OBSERVER_STATUS, "message": "settled"}]  # before the restart: ignored
            self.spins = 0

        def spin_for(self, seconds):
            self.spins += 1
            msg = "settled" if self.spins >= 3 else "settling"
            self.diagnostics.append({"name": seal_launch.OBSERVER_STATUS, "message": msg})

    m = FakeMonitor()
    assert seal_launch.wait_settled(m, quiet=True, timeout=5.0) and m.spins == 3
    m = FakeMonitor()
    m.spin_for = lambda seconds: None  # never settles
    assert not seal_launch.wait_settled(m, quiet=True, timeout=0.3)
