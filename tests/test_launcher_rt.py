"""Real-time scheduling of the control loop (seal_launch --rt-priority)."""
from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
import seal_launch  # noqa: E402
from node_process import NodeProcess  # noqa: E402


def test_rt_priority_modes():
    assert seal_launch.rt_priority("none")[0] == 0
    assert seal_launch.rt_priority(0)[0] == 0
    for bad in ("x", 0.5j, 99, -3):
        with pytest.raises(ValueError):
            seal_launch.rt_priority(bad)
    prio, note = seal_launch.rt_priority("auto")
    assert prio in (0, seal_launch.RT_PRIORITY) and note
    assert os.sched_getscheduler(0) == os.SCHED_OTHER  # the probe restored the launcher's own policy


def test_control_loop_child_runs_round_robin_where_permitted(tmp_path):
    prio, note = seal_launch.rt_priority("auto")
    if prio == 0:
        pytest.skip(f"real-time scheduling not permitted here: {note}")
    code = "import os; print(os.sched_getscheduler(0) == os.SCHED_RR, os.sched_getparam(0).sched_priority)"
    out = {}
    for name, rt in (("controller", prio), ("planner", 0)):
        p = NodeProcess(name, [sys.executable, "-c", code], tmp_path, dict(os.environ), None, rt)
        p.start()
        p.proc.wait(timeout=30)
        time.sleep(0.05)
        out[name] = (tmp_path / f"{name}.log").read_text().split()[-2:]
    assert out["controller"] == ["True", str(prio)]
    assert out["planner"] == ["False", "0"]
