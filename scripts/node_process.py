"""Child processes of the launcher: one OS process per node, stopped cleanly, never orphaned.

Each child runs in its own process group (``start_new_session``) with stdout and stderr
appended to ``<log_dir>/<name>.log``. :meth:`NodeProcess.stop` sends SIGINT (what Ctrl-C
sends; rclpy nodes shut down cleanly), then SIGTERM after a grace period, then SIGKILL, to
the whole group, so nothing a node started survives. CPU time is read from
``/proc/<pid>/stat`` while the process is alive (Linux) and kept for the summary; ``cpu_s`` is the
sum over every process the node ran as (a respawn adds to it, so differences never go negative;
a process that dies loses the CPU since its last sample).

Profiling: with ``SEAL_PROFILE_DIR`` set in the environment, every child runs under
``python -m cProfile -o $SEAL_PROFILE_DIR/<name>.prof`` (the stats are written when the node
exits cleanly; read them with ``python -m pstats``).
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections import deque
from pathlib import Path


class NodeProcess:
    """One node as a child process. ``argv[0]`` is an executable (a console script on PATH)."""

    def __init__(self, name: str, argv: list[str], log_dir: Path, env: dict[str, str], cpus: set[int] | None = None,
                 rt_priority: int = 0):
        self.name = name
        self.cpus = set(cpus) if cpus else None
        self.rt_priority = int(rt_priority)  # SCHED_RR priority of the child (0: the normal scheduler)
        self.argv = list(argv)
        prof = os.environ.get("SEAL_PROFILE_DIR")
        if prof:
            self.argv = [sys.executable, "-m", "cProfile", "-o", str(Path(prof) / f"{name}.prof"), *self.argv]
        self.log_path = Path(log_dir) / f"{name}.log"
        self.env = env
        self.proc: subprocess.Popen | None = None
        self._cpu_done = 0.0  # CPU seconds of the node's earlier processes (respawns)
        self._cpu_now = 0.0  # of the current one, at its last sample
        self.cpu_at_goal: float | None = None  # cpu_s when the first goal was sent / the run ended (launcher)
        self.cpu_at_end = 0.0
        self.starts = 0
        self.stopped_by_us = False

    def start(self):
        log = open(self.log_path, "ab")
        log.write(f"\n=== start {time.strftime('%H:%M:%S')}: {' '.join(self.argv)}\n".encode())
        log.flush()
        cpus = self.cpus
        if self.proc is not None:  # a respawn: the dead process's CPU stays counted
            self._cpu_done += self._cpu_now
            self._cpu_now = 0.0

        rt = self.rt_priority

        def pin():  # in the child before exec: every thread it starts inherits the CPU set and the policy
            if cpus:
                try:
                    os.sched_setaffinity(0, cpus)
                except OSError:  # a CPU that is not there / not allowed: run anywhere
                    pass
            if rt > 0:
                try:
                    os.sched_setscheduler(0, os.SCHED_RR, os.sched_param(rt))
                except OSError:  # not permitted (the launcher checked before): normal priority
                    pass

        self.proc = subprocess.Popen(self.argv, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                     env=self.env, start_new_session=True, preexec_fn=pin if (cpus or rt > 0) else None)
        log.close()
        self.starts += 1
        self.stopped_by_us = False

    @property
    def cpu_s(self) -> float:
        """CPU seconds (user + system) of every process of this node so far, as last sampled."""
        return self._cpu_done + self._cpu_now

    @property
    def pid(self) -> int | None:
        return self.proc.pid if self.proc else None

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    @property
    def exit_code(self) -> int | None:
        return None if self.proc is None else self.proc.poll()

    def sample_cpu(self):
        """Remember the child's CPU time (user + system, s) while it is alive."""
        if not self.alive():
            return
        try:
            fields = Path(f"/proc/{self.proc.pid}/stat").read_text().rsplit(")", 1)[1].split()
            ticks = os.sysconf("SC_CLK_TCK")
            self._cpu_now = (int(fields[11]) + int(fields[12])) / ticks
        except (OSError, IndexError, ValueError):
            pass

    def tail(self, n: int = 20) -> list[str]:
        """Last ``n`` lines of the child's log."""
        try:
            with open(self.log_path, "rb") as f:
                return [ln.decode(errors="replace").rstrip() for ln in deque(f, maxlen=n)]
        except OSError:
            return []

    def _signal_group(self, sig):
        try:
            os.killpg(self.proc.pid, sig)
        except (ProcessLookupError, PermissionError):
            pass

    def stop(self, grace_s: float = 5.0) -> int | None:
        """SIGINT, then SIGTERM after ``grace_s``, then SIGKILL; returns the exit code."""
        if self.proc is None:
            return None
        self.sample_cpu()
        self.stopped_by_us = True
        for sig, wait in ((signal.SIGINT, grace_s), (signal.SIGTERM, 2.0), (signal.SIGKILL, 2.0)):
            if self.proc.poll() is not None:
                break
            self._signal_group(sig)
            try:
                self.proc.wait(timeout=wait)
            except subprocess.TimeoutExpired:
                continue
        self._signal_group(signal.SIGKILL)  # anything the node itself left in its group
        return self.proc.poll()
