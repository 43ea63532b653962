"""The launcher never dies on what other processes publish: every GraphMonitor handler is total
(bad messages are counted with an example), and the report's parsers skip diagnostics that do
not parse."""
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "scripts"))

import flight_report as fr  # noqa: E402


def test_report_parsers_skip_diagnostics_that_do_not_parse():
    diags = [{"name": fr.LOOP_DIAGNOSTIC, "latency_us": "1500,2500", "t_first": "0.0", "t_last": "1.0"},
             {"name": fr.LOOP_DIAGNOSTIC, "latency_us": "12,abc", "t_first": "0", "t_last": "1"},
             {"name": fr.LOOP_DIAGNOSTIC, "latency_us": "100", "t_first": "x", "t_last": "1"},
             {"name": fr.LOOP_DIAGNOSTIC, "latency_us": "-5,99999999999"},
             {"name": "controller", "solve_ms": "0.8"}, {"name": "controller", "solve_ms": "nan"},
             {"name": "controller", "solve_ms": "fast"}, {"name": "controller", "solve_ms": None}]
    assert list(fr.loop_latency_ms(diags, window=(0.0, 2.0))) == [1.5, 2.5]
    assert fr.diagnostic_values(diags, "solve_ms") == [0.8]


@pytest.mark.ros
def test_graph_monitor_counts_bad_messages_and_keeps_going():
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from graph_monitor import GraphMonitor
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String

    from seal_msgs_py import topics

    rclpy.init()
    try:
        mon = GraphMonitor(log=None)
        for text in ("[1, 2]", "{not json", '"a string"', "null", "\udcff".encode("utf-8", "surrogatepass").decode("latin-1")):
            mon._on_raw(topics.EVENTS, serialize_message(String(data=text)))
            mon._on_raw(topics.PLANNER_STATE, serialize_message(String(data=text)))
            mon._on_raw(topics.VEHICLE_STATUS, serialize_message(String(data=text)))
        mon._on_raw(topics.EVENTS, b"\x00\x01garbage")  # not CDR at all
        st = DiagnosticStatus(name="x", message="m", values=[KeyValue(key="solve_ms", value="fast")])
        mon._on_raw(topics.DIAGNOSTICS, serialize_message(DiagnosticArray(status=[st])))
        mon._on_raw(topics.EVENTS, serialize_message(String(data='{"type": "goal_reached"}')))
        assert [e["type"] for e in mon.events] == ["goal_reached"]  # the good one still counts
        assert mon.bad_messages >= 16
        assert topics.EVENTS in mon.bad_message_examples
        mon.close()
    finally:
        rclpy.shutdown()


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_launcher_interrupted_mid_flight_still_writes_its_summary(tmp_path, ros_env, sig):
    """Ctrl-C or SIGTERM during the flight: the launcher stops every node and writes summary.json
    (left to rclpy's own SIGINT handler, the context shuts down under the monitor: traceback, no summary)."""
    import signal
    import time

    from live_graph import LauncherRun, Probe

    from seal_msgs_py import topics

    run = LauncherRun("default", tmp_path, ["--real-time-factor", "0.5"])
    probe = Probe(run.domain_id, "interrupt_probe")
    seen = []
    probe.subscribe(topics.TRAJECTORY, lambda m: seen.append(1))
    try:
        deadline = time.monotonic() + 300
        while run.alive() and not seen and time.monotonic() < deadline:
            time.sleep(0.1)
        assert seen, "the flight never started:\n" + "\n".join(run.log_tail())
        time.sleep(1.0)
        run.proc.send_signal(getattr(signal, sig))
        code = run.wait(120)
    finally:
        probe.close()
    s = run.summary()
    assert s is not None, "no summary.json:\n" + "\n".join(run.log_tail())
    assert "interrupted" in s["reason"] and code == 1
    assert all(not n["died"] for n in s["nodes"].values())
    assert (Path(s["run_dir"]) / "flight.png").is_file()
