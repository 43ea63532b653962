"""Pacing of the simulator node: simulated time vs wall time, and publish-rate gates (pure Python)."""
from __future__ import annotations

import math


class Pacer:
    """Runs simulated time at ``real_time_factor`` x wall time in ticks of ``dt``.

    :meth:`steps_due` says how many ticks to run now so that simulated time catches up with
    ``sim_t0 + (wall - wall0) * real_time_factor``; at most ``max_steps``. When even that is
    not enough (the machine is too slow for the factor), the pacer re-anchors at the present
    instead of accumulating an ever-growing backlog: the run is then as fast as it can be.
    """

    def __init__(self, real_time_factor: float, dt: float, max_steps: int = 200):
        if not (real_time_factor > 0 and dt > 0 and max_steps > 0):
            raise ValueError(f"need real_time_factor > 0, dt > 0, max_steps > 0 (got {real_time_factor}, {dt}, {max_steps})")
        self.rtf, self.dt, self.max_steps = float(real_time_factor), float(dt), int(max_steps)
        self.restart(0.0, 0.0)

    def restart(self, sim_t: float, wall: float) -> None:
        self.sim_t0, self.wall0 = float(sim_t), float(wall)

    def skip(self, dt: float) -> None:
        """A tick of ``dt`` [s] spent without advancing simulated time (the plant held): it counts as done."""
        self.sim_t0 -= float(dt)

    def steps_due(self, sim_t: float, wall: float) -> int:
        target = self.sim_t0 + (wall - self.wall0) * self.rtf
        n = int(math.floor((target - sim_t) / self.dt + 1e-9))
        if n > self.max_steps:
            self.restart(sim_t + self.max_steps * self.dt, wall)
            return self.max_steps
        return max(n, 0)


class RateGate:
    """True about ``rate`` times per simulated second (first call at once); never bursts after a pause."""

    def __init__(self, rate: float):
        if not rate > 0:
            raise ValueError(f"rate must be > 0, got {rate}")
        self.period = 1.0 / rate
        self.reset()

    def reset(self) -> None:
        self.next = -math.inf

    def due(self, t: float) -> bool:
        if t + 1e-9 >= self.next:
            self.next = max(self.next + self.period, t) if math.isfinite(self.next) else t + self.period
            return True
        return False
