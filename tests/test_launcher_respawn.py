"""--respawn through the real launcher: a respawned node's death, restart, downtime and exit code are in
summary.json, CPU never goes negative, and a simulator death fails the run with a clear reason (a new
sim_node would start a new episode). One launcher run (about a minute): the unit tests of the accounting
are in test_launcher_bounded.py; this checks the launcher's wiring of it end to end."""
import signal
import time

import pytest


@pytest.mark.ros
@pytest.mark.slow
def test_respawn_accounting_and_a_simulator_death_end_the_run(tmp_path, ros_env):
    import bench_soak
    from live_graph import LauncherRun, Probe

    from seal_msgs_py import topics

    scenario = bench_soak._soak_scenario(3.0, tmp_path)  # corridor legs for 3 min: the goals never run out first
    run = LauncherRun(scenario, tmp_path, ["--respawn", "--real-time-factor", "0.5"])
    probe = Probe(run.domain_id, "respawn_probe")
    seen = {"traj": 0, "cmd": 0, "dist": 0}
    probe.subscribe(topics.TRAJECTORY, lambda m: seen.__setitem__("traj", seen["traj"] + 1))
    probe.subscribe(topics.CMD, lambda m: seen.__setitem__("cmd", seen["cmd"] + 1))
    probe.subscribe(topics.DISTURBANCE, lambda m: seen.__setitem__("dist", seen["dist"] + 1))

    def wait_for(cond, what, timeout=300.0):
        deadline = time.monotonic() + timeout
        while run.alive() and not cond() and time.monotonic() < deadline:
            time.sleep(0.1)
        assert cond(), f"{what}:\n" + "\n".join(run.log_tail())

    try:
        wait_for(lambda: seen["traj"] > 0, "the flight never started")
        time.sleep(1.0)
        assert run.signal_node("controller_node", signal.SIGKILL) >= 1
        time.sleep(0.5)
        n_dead = seen["cmd"]
        wait_for(lambda: seen["cmd"] > n_dead + 50, "the respawned controller sent no commands")
        wait_for(lambda: any("node 'controller' back" in ln for ln in run.log_tail(100_000)), "the launcher never saw the controller back")
        assert run.signal_node("observer_node", signal.SIGKILL) >= 1
        time.sleep(0.5)
        n_dead = seen["dist"]
        wait_for(lambda: seen["dist"] > n_dead + 50, "the respawned observer published no estimate")
        # the launcher's monitor has counted it back too (its own subscription may lag this probe's on a busy machine)
        wait_for(lambda: any("node 'observer' back" in ln for ln in run.log_tail(100_000)), "the launcher never saw the observer back")
        assert run.signal_node("sim_node", signal.SIGKILL) >= 1
        code = run.wait(120)
    finally:
        probe.close()
    s = run.summary()
    assert s is not None, "\n".join(run.log_tail())
    assert code == 1 and not s["success"]
    assert "the simulator died" in s["reason"] and "new episode" in s["reason"], s["reason"]
    ctl, obs, sim = s["nodes"]["controller"], s["nodes"]["observer"], s["nodes"]["sim"]
    assert ctl["died"] and ctl["restarts"] == 1 and ctl["death_exit_codes"] == [-9], ctl
    assert ctl["deaths"] == 1 and ctl["death_log"][0]["respawned"] and ctl["death_log"][0]["back"] and ctl["downtime_s"] > 0.0, ctl
    assert obs["restarts"] == 1 and obs["death_log"][0]["back"] and obs["downtime_s"] > 0.0, obs  # /seal/disturbance again
    assert sim["died"] and sim["restarts"] == 0 and sim["death_exit_codes"] == [-9], sim
    for name, node in s["nodes"].items():
        assert node["cpu_flight_s"] is None or node["cpu_flight_s"] >= 0.0, (name, node)
