"""Command watchdog of the simulator node: a lost command becomes hover-level thrust and zero rates.

A command is *lost* when the newest one is older than ``timeout`` [s] of simulated time (or
none has arrived yet). The plant then gets ``Command(thrust=hover_thrust, rates=0)`` - it
holds its attitude and roughly its height, but drifts with the wind, as a real vehicle in
a failsafe hover would. The warning is raised once per episode (after :meth:`reset`).
Before the first command of an episode (:attr:`started` False) ``sim_node`` does not run the
plant at all: the vehicle is held at its start pose (a test stand) and the scenario clock
waits, so a flight stack that needs a minute to start (first-run compilation) finds the
scenario as it was defined instead of a vehicle that drifted into the ground.
"""
from __future__ import annotations

import math

from seal_msgs_py.types import Command


class CommandHold:
    def __init__(self, hover_thrust: float, timeout: float = 0.1):
        if not (timeout > 0 and math.isfinite(timeout)):
            raise ValueError(f"cmd_timeout must be finite and > 0, got {timeout}")
        self.hover = Command(thrust=float(hover_thrust))
        self.timeout = float(timeout)
        self.reset()

    def reset(self) -> None:
        """New episode: forget the last command and re-arm the warning."""
        self._cmd: Command | None = None
        self._t = -math.inf
        self._warned = False
        self.lost_count = 0  #: ticks flown on the fallback in this episode

    @property
    def started(self) -> bool:
        """True once a command has arrived in this episode."""
        return self._cmd is not None

    def update(self, cmd: Command, t: float) -> None:
        """A command received at simulated time t [s] (must be finite: check before)."""
        self._cmd = cmd
        self._t = float(t)

    def select(self, t: float) -> tuple[Command, str | None]:
        """The command for the plant at time t, and a warning text the first time it is lost in this episode."""
        if self._cmd is not None and t - self._t <= self.timeout + 1e-9:
            return self._cmd, None
        self.lost_count += 1
        if self._warned:
            return self.hover, None
        self._warned = True
        why = "no command received yet" if self._cmd is None else f"last command is {t - self._t:.3f} s old"
        return self.hover, (f"command lost ({why}, timeout {self.timeout} s simulated): "
                            f"hover-level thrust {self.hover.thrust:.2f} N and zero rates (warned once per episode)")
