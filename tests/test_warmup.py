"""numba warm-up (seal_msgs_py.warmup): retry on the concurrent-cache race, the cache stamp,
coverage of every kernel signature a flight uses, and every node starting together on an
empty cache."""
import json
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from seal_msgs_py import warmup

ROOT = Path(__file__).resolve().parent.parent
PY = sys.executable
RACE = RuntimeError("no compiled object yet for <Library 'tick_packed'>")


def test_run_guarded_retries_once_on_the_cache_race_and_says_so():
    calls, lines = [], []

    def fn():
        calls.append(1)
        if len(calls) == 1:
            raise RACE

    warmup.run_guarded(fn, "warm-up of x", log=lines.append)
    assert len(calls) == 2
    assert len(lines) == 1 and "warm-up of x" in lines[0] and "retrying once" in lines[0]


def test_run_guarded_propagates_a_second_race_and_other_errors():
    def always():
        raise RACE

    with pytest.raises(RuntimeError, match="no compiled object"):
        warmup.run_guarded(always, "x", log=lambda m: None)

    def other():
        raise RuntimeError("something else")

    calls = []
    with pytest.raises(RuntimeError, match="something else"):
        warmup.run_guarded(lambda: (calls.append(1), other()), "x", log=lambda m: None)
    assert len(calls) == 1  # no retry for anything but the race


def test_every_package_with_kernels_registers_a_warm_up():
    funcs = warmup.warm_up_functions()
    assert list(funcs)[0] == "seal_msgs_py"
    for pkg in ("seal_sim", "seal_observer", "seal_planner", "seal_controller"):
        assert pkg in funcs, f"{pkg}: no '{warmup.ENTRY_POINT_GROUP}' entry point (setup.py; re-run make setup)"
    with pytest.raises(ValueError, match="no warm-up registered"):
        warmup.warm_up_packages(("no_such_package",))


def test_cache_stamp_follows_the_sources(tmp_path, monkeypatch):
    stamp = tmp_path / "stamp"
    monkeypatch.setattr(warmup, "_stamp_path", lambda: stamp)
    assert not warmup.cache_is_warm()  # no stamp
    names = list(warmup.warm_up_functions())
    warmup._write_stamp(names)
    assert warmup.cache_is_warm()
    data = json.loads(stamp.read_text())
    stamp.write_text(json.dumps({**data, "fingerprint": "0" * 64}))  # a source changed since
    assert not warmup.cache_is_warm()
    stamp.write_text("{not json")
    assert not warmup.cache_is_warm()


COVERAGE = textwrap.dedent("""
    import json, sys, types
    sys.path.insert(0, {scripts!r})
    from seal_msgs_py import warmup
    warmup.warm_up_packages()
    from numba.core.registry import CPUDispatcher

    def dispatchers():
        out = {{}}
        for name, mod in list(sys.modules.items()):
            if not name.startswith("seal_") or not isinstance(mod, types.ModuleType):
                continue
            for attr, obj in vars(mod).items():
                if isinstance(obj, CPUDispatcher):
                    out[f"{{obj.__module__}}.{{obj.__name__}}"] = obj
        return out

    before = {{k: set(map(str, d.signatures)) for k, d in dispatchers().items()}}
    import closed_loop
    from seal_msgs_py import convert
    import numpy as np
    from seal_msgs_py.types import Trajectory
    closed_loop.fly("default", seed=0, overrides={{"time_limit": 2.5}})
    p = np.array([[0.0, 0.0, 1.0], [1.0, 0.5, 1.0], [2.0, 0.0, 1.2]])
    tr = Trajectory.from_hermite([0.0, 0.8, 1.7], p, np.ones((3, 3)), np.zeros((3, 3)))
    convert.msg_to_trajectory(convert.trajectory_to_msg(tr)).sample(0.3)
    after = {{k: set(map(str, d.signatures)) for k, d in dispatchers().items()}}
    new = {{k: sorted(after[k] - before.get(k, set())) for k in after if after[k] - before.get(k, set())}}
    print(json.dumps({{"kernels": len(after), "new": new}}))
""")


@pytest.mark.slow
def test_warm_up_covers_every_kernel_signature_of_a_flight():
    """After the warm-up, a headless flight (sim, observer, planner, NMPC reference, trajectory
    messages) compiles nothing new: no node ever compiles inside a callback."""
    code = COVERAGE.format(scripts=str(ROOT / "scripts"))
    r = subprocess.run([PY, "-c", code], capture_output=True, text=True, timeout=900, cwd=ROOT)
    assert r.returncode == 0, r.stderr[-3000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["kernels"] >= 20
    assert out["new"] == {}, f"kernels compiled after the warm-up: {out['new']}"


#: executable -> ROS node name
NODES = {"sim_node": "sim_node", "observer_node": "observer_node", "controller_node": "controller_node",
         "planner_node": "planner_node", "map_publisher_node": "map_publisher", "mavlink_bridge_node": "mavlink_bridge"}


@pytest.mark.slow
@pytest.mark.ros
def test_every_node_starts_together_on_an_empty_cache(tmp_path, ros_env):
    """All nodes started at once with an empty numba cache (a fresh install): none dies; each
    compiles what it needs in its lifecycle configure, before it builds anything (the concurrent-cache
    race is retried), and reaches ``active`` (standalone: autostart)."""
    env = {**ros_env, "NUMBA_CACHE_DIR": str(tmp_path / "numba_cache")}
    bridge_args = ["--ros-args", "-p", "url:=udpin:127.0.0.1:14631"]
    procs = {n: subprocess.Popen([str(Path(PY).parent / n)] + (bridge_args if n == "mavlink_bridge_node" else []),
                                 env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=tmp_path)
             for n in NODES}
    import rclpy
    from lifecycle_msgs.srv import GetState
    from rclpy.node import Node

    rclpy.init(args=["--ros-args", "-r", "__node:=warmup_probe"], domain_id=int(env["ROS_DOMAIN_ID"]))
    probe = Node("warmup_probe")
    clients = {n: probe.create_client(GetState, f"/{n}/get_state") for n in NODES.values()}
    states: dict[str, str] = {}
    try:
        deadline = time.monotonic() + 600.0  # a cold compile of every kernel on a busy 2-core machine
        pending = {}  # node -> (future, spins since sent)
        while time.monotonic() < deadline:
            rclpy.spin_once(probe, timeout_sec=0.5)
            for n, cli in clients.items():  # the lifecycle state: 'active' once configured (warmed) and activated
                if states.get(n) != "active" and n not in pending and cli.service_is_ready():
                    pending[n] = (cli.call_async(GetState.Request()), 0)
            for n, (fut, spins) in list(pending.items()):
                if fut.done():
                    states[n] = fut.result().current_state.label
                    del pending[n]
                elif spins >= 20:  # no answer after 20 spins: DDS can lose a response while the endpoints still
                    clients[n].remove_pending_request(fut)  # match on a loaded machine; ask again
                    del pending[n]
                else:
                    pending[n] = (fut, spins + 1)
            if all(states.get(n) == "active" for n in NODES.values()) or any(p.poll() is not None for p in procs.values()):
                break
        dead = {n: p.returncode for n, p in procs.items() if p.poll() is not None}
        missing = [exe for exe, n in NODES.items() if states.get(n) != "active"]
    finally:
        probe.destroy_node()
        rclpy.shutdown()
        for p in procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        outs = {}
        for n, p in procs.items():
            try:
                outs[n] = p.communicate(timeout=30)[0]
            except subprocess.TimeoutExpired:
                p.kill()
                outs[n] = p.communicate()[0]
    assert not dead, {n: (code, outs[n][-2000:]) for n, code in dead.items()}
    assert not missing, ({n: outs[n][-2000:] for n in missing}, states)
    for n, p in procs.items():
        assert p.returncode == 0, f"{n} exited {p.returncode}:\n{outs[n][-2000:]}"
        assert "Traceback" not in outs[n], outs[n][-2000:]
