"""The collective thrust acting on the vehicle at a measurement instant, from the commands sent.

The observer compares the measured acceleration with the model driven by the thrust. A command is
stamped with the measurement time of the odometry it was computed from (``controller_node``), and it
acts on the vehicle the vehicle's ``rate_delay`` D later (telemetry, transport, the autopilot's
mixer and motors; ``seal_msgs_py.vehicle``). The thrust acting at a measurement stamped ``t`` is
therefore the newest command stamped at or before ``t - D`` (zero-order hold). Pairing the
odometry with the newest command instead (right for D = 0) feeds the observer a thrust that is D
too early: with real PX4 (D ~ 50 ms) and in lockstep runs with odometry latency that false force
fed a roll oscillation through the NMPC. With D = 0 :meth:`AppliedThrust.at` returns the newest
command whatever its stamp (the pairing ``observer_node`` always had).
"""
from __future__ import annotations

import math
from collections import deque


class AppliedThrust:
    """History of ``(stamp [s], thrust [N])`` of the commands received, newest last.

    ``delay`` [s] >= 0: the vehicle's ``rate_delay``; ``horizon`` [s]: how much history is kept
    beyond ``delay`` (bounded memory: at most ``maxlen`` entries).
    """

    def __init__(self, delay: float = 0.0, horizon: float = 0.5, maxlen: int = 512):
        if not (math.isfinite(delay) and delay >= 0.0):
            raise ValueError(f"AppliedThrust: delay must be a finite number >= 0, got {delay!r}")
        self.delay = float(delay)
        self.horizon = float(horizon)
        self._h: deque = deque(maxlen=maxlen)

    def clear(self) -> None:
        self._h.clear()

    def __len__(self) -> int:
        return len(self._h)

    def add(self, stamp: float, thrust: float) -> None:
        """One command; a stamp older than the newest one restarts the history (a clock reset)."""
        if self._h and stamp < self._h[-1][0]:
            self._h.clear()
        self._h.append((float(stamp), float(thrust)))
        cut = stamp - self.delay - self.horizon
        while len(self._h) > 1 and self._h[1][0] <= cut:  # keep the newest entry at or before the cut
            self._h.popleft()

    def at(self, t: float) -> float | None:
        """Thrust [N] acting at measurement time ``t`` [s] (None before any command). Before the first
        command old enough, the oldest one known."""
        if not self._h:
            return None
        if self.delay == 0.0:
            return self._h[-1][1]
        ts = t - self.delay
        for stamp, thrust in reversed(self._h):
            if stamp <= ts:
                return thrust
        return self._h[0][1]
