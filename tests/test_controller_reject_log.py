"""The nodes' rejected-input log (seal_msgs_py.node_log, used by the controller) is rate-limited: a stream of bad odometry gives at most one line
per kind per second (the first at once), and every rejection is counted in some line."""
import re

from seal_msgs_py.node_log import RejectLog


class FakeClock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def _counts(lines):
    return sum(int(m.group(1)) if (m := re.match(r"rejected (\d+) ", ln)) else 1 for ln in lines)


def test_a_flood_of_bad_odometry_is_summarised_once_per_second():
    lines, clock = [], FakeClock()
    log = RejectLog(lines.append, period_s=1.0, clock=clock)
    n = 0
    for k in range(400):  # 4 s at 100 Hz, bad odometry interleaved with good (the fault that logged 382 lines)
        clock.t = 0.01 * k
        if k % 20 != 7:
            log.reject("odometry", ValueError(f"position holds NaN ({k})"))
            n += 1
        if log.pending:
            log.flush()  # the node's timer
    clock.t = 5.0
    log.flush()
    assert lines[0].startswith("rejected odometry: position holds NaN (0)")  # the first at once, as it is
    assert 4 <= len(lines) <= 6, lines  # one per second, not one per message
    assert _counts(lines) == n  # nothing lost: every rejection is in some line
    assert not log.pending
    assert "latest: position holds NaN (399)" in lines[-1]


def test_kinds_are_limited_separately_and_a_lone_rejection_after_a_quiet_spell_is_logged_as_it_is():
    lines, clock = [], FakeClock()
    log = RejectLog(lines.append, clock=clock)
    log.reject("odometry", "a")
    log.reject("disturbance", "b")
    log.reject("odometry", "c")  # suppressed (same second)
    assert lines == ["rejected odometry: a", "rejected disturbance: b"]
    clock.t = 0.5
    log.flush()
    assert len(lines) == 2  # the period has not passed yet
    clock.t = 1.2
    log.flush()
    assert lines[-1] == "rejected 1 odometry message(s) in the last 1.2 s; latest: c"
    clock.t = 30.0
    log.reject("odometry", "d")
    assert lines[-1] == "rejected odometry: d"
