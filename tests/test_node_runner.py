"""seal_msgs_py.node_runner: exit codes and shutdown of a node on both executors (subprocess)."""
from __future__ import annotations

import subprocess
import sys
import textwrap
import time

import pytest

pytestmark = pytest.mark.ros

CHILD = textwrap.dedent('''
    import os, signal, sys
    from rclpy.node import Node
    from seal_msgs_py.node_runner import run_node

    mode = sys.argv[1]

    class N(Node):
        def __init__(self):
            super().__init__("runner_probe")
            if mode == "config":
                raise ValueError("bad field 'x' in probe.yaml")
            self.n = 0
            self.create_timer(0.01, self.cb)

        def cb(self):
            self.n += 1
            if self.n == 10:
                if mode == "raise":
                    raise RuntimeError("boom in a callback")
                os.kill(os.getpid(), {"sigint": signal.SIGINT, "sigterm": signal.SIGTERM}[mode])

    code = run_node(N, "probe", on_exit=lambda n: print("on_exit after", n.n, "ticks", flush=True))
    print("exit code", code, flush=True)
    sys.exit(code)
''')


@pytest.mark.parametrize("executor", ["events", "single"])
@pytest.mark.parametrize("mode, code, text", [("sigint", 0, "on_exit after 10 ticks"), ("sigterm", 0, "on_exit after 10 ticks"),
                                              ("config", 2, "probe: bad field 'x' in probe.yaml"),
                                              ("raise", 1, "boom in a callback")])
def test_run_node_exits_cleanly_with_the_right_code(ros_env, executor, mode, code, text):
    env = dict(ros_env, SEAL_EXECUTOR=executor)
    t = time.monotonic()
    # a callback's exception must end the process (the C++ EventsExecutor busy-loops in spin() instead; the
    # runner spins with spin_once, which raises): the timeout catches a hang
    p = subprocess.run([sys.executable, "-c", CHILD, mode], env=env, capture_output=True, text=True, timeout=60)
    out = p.stdout + p.stderr
    assert p.returncode == code, out
    assert text in out, out
    assert time.monotonic() - t < 30.0
    if mode == "raise":
        assert "on_exit after 10 ticks" in out, out  # clean-up ran even so


def test_executor_kind_rejects_unknown_names(monkeypatch):
    from seal_msgs_py.node_runner import executor_kind

    monkeypatch.setenv("SEAL_EXECUTOR", "multi")
    with pytest.raises(ValueError, match="SEAL_EXECUTOR"):
        executor_kind()
    assert executor_kind("single") == "single"


def test_an_error_while_the_context_goes_down_is_part_of_the_shutdown():
    """``shutting_down``: a spin error counts as shutdown only if ``rclpy.ok()`` is (or turns) False."""
    from seal_msgs_py.node_runner import shutting_down

    calls = []

    def ok_until_third():
        calls.append(1)
        return len(calls) < 3  # the context finishes shutting down on the third look

    assert shutting_down(ok_until_third, wait_s=5.0) and len(calls) == 3
    assert shutting_down(lambda: False, wait_s=0.0)
    assert not shutting_down(lambda: True, wait_s=0.05)  # still up: a real error, re-raised by run_node
