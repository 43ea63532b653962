"""A launcher run in a child process, and a probe node beside it: what the soak and fault
benchmarks use to watch and disturb the live graph from outside, as a user or a fault would.

* :class:`LauncherRun` starts ``seal_launch.py`` (its own process group, a private ROS domain,
  logs to a file), finds its node processes by name (``/proc``), waits for it and reads the
  run's ``summary.json``.
* :class:`Probe` is an rclpy node in its own context on the same domain, spun on a thread:
  subscribe with a callback, publish any standard message (publishers are created on first use
  with the topic's QoS from ``seal_msgs_py.topics``).
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from seal_launch import free_domain

HERE = Path(__file__).resolve().parent

def rss_kb(pid: int) -> int | None:
    """Resident set size [kB] of a process (VmRSS), None if it is gone."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except (OSError, ValueError, IndexError):
        return None
    return None


def process_tree(root: int) -> dict[int, str]:
    """``{pid: name}`` of ``root`` and all its descendants (name = the script's or executable's base name)."""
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


class LauncherRun:
    """``seal_launch.py SCENARIO --headless --no-record --quiet`` + ``args`` in a child process."""

    def __init__(self, scenario: str, folder: Path, args=(), domain_id: int | None = None):
        self.folder = Path(folder)
        self.domain_id = free_domain() if domain_id is None else int(domain_id)
        env = dict(os.environ, PYTHONUNBUFFERED="1", ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
        cmd = [sys.executable, str(HERE / "seal_launch.py"), str(scenario), "--headless", "--no-record", "--quiet",
               "--out", str(self.folder / "runs"), "--domain-id", str(self.domain_id), *args]
        self.log_path = self.folder / "launcher.log"
        self._log = open(self.log_path, "w")
        self.proc = subprocess.Popen(cmd, stdout=self._log, stderr=subprocess.STDOUT, env=env, start_new_session=True)
        self.t0 = time.monotonic()

    @property
    def pid(self) -> int:
        return self.proc.pid

    def alive(self) -> bool:
        return self.proc.poll() is None

    def node_pids(self, name: str) -> list[int]:
        """Pids of the launcher's descendants whose executable is ``name`` (e.g. ``controller_node``)."""
        return [p for p, n in process_tree(self.pid).items() if n == name and p != self.pid]

    def signal_node(self, name: str, sig: int) -> int:
        """Send ``sig`` to every process of node ``name``; returns how many got it."""
        n = 0
        for p in self.node_pids(name):
            try:
                os.kill(p, sig)
                n += 1
            except ProcessLookupError:
                pass
        return n

    def wait(self, timeout: float) -> int | None:
        """Wait for the launcher; past ``timeout`` it gets SIGINT, then (60 s later) its group SIGKILL."""
        try:
            return self.proc.wait(timeout=max(timeout, 0.0))
        except subprocess.TimeoutExpired:
            self.proc.send_signal(signal.SIGINT)
        try:
            return self.proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(self.pid, signal.SIGKILL)
            self.proc.wait()
            return None
        finally:
            self._log.close()

    def summary(self) -> dict | None:
        found = sorted((self.folder / "runs").glob("*/summary.json"))
        try:
            return json.loads(found[-1].read_text()) if found else None
        except (OSError, ValueError):
            return None

    def log_tail(self, n: int = 12) -> list[str]:
        try:
            return self.log_path.read_text(errors="replace").splitlines()[-n:]
        except OSError:
            return []


class Probe:
    """An rclpy node in its own context on ``domain_id``, spun on a background thread."""

    def __init__(self, domain_id: int, name: str = "seal_probe"):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=int(domain_id))
        self.node = rclpy.create_node(name, context=self.ctx)
        self._pubs = {}
        self._lock = threading.RLock()
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        while not self._stop.is_set() and self.ctx.ok():
            with self._lock:
                self.ex.spin_once(timeout_sec=0.05)

    def subscribe(self, topic: str, callback, raw: bool = False):
        from seal_msgs_py import convert, topics

        typ, spec, _ = topics.TOPICS[topic]
        with self._lock:
            return self.node.create_subscription(convert.message_class(typ), topic, callback, convert.qos_profile(spec), raw=raw)

    def publish(self, topic: str, msg) -> None:
        from seal_msgs_py import convert, topics

        pub = self._pubs.get(topic)
        if pub is None:
            _typ, spec, _ = topics.TOPICS[topic]
            with self._lock:
                pub = self._pubs[topic] = self.node.create_publisher(type(msg), topic, convert.qos_profile(spec))
        pub.publish(msg)

    def close(self):
        import rclpy

        self._stop.set()
        self._thread.join(timeout=5)
        self.ex.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.ctx)
