"""The plant's view of the control loop: odometry out -> command back (pure Python).

The simulator publishes odometry stamped ``t``; an odometry-triggered controller answers with a
command stamped with the same ``t`` (the measurement time it computed the command for). This
pairs the two exactly and times the whole loop where it closes: transport both ways, the
controller's queueing and solve, and the simulator's own wait to take the command. A command
whose stamp matches no recent odometry (a watchdog tick, a foreign controller) is counted, not
timed. All times are wall-clock seconds of one process (``time.perf_counter``).
"""
from __future__ import annotations

from collections import OrderedDict


def stamp_key(t: float) -> int:
    """Integer key of a stamp [s]: microseconds (robust to the float round trip through messages)."""
    return int(round(t * 1e6))


class LoopLatency:
    """Pairs published odometry with the commands that answer it; batches latencies for reports.

    ``published(t, wall)`` after each odometry publication, ``received(t, wall)`` for each
    command; ``take_batch()`` returns and clears the latencies [s] since the last call with the
    stamp range they cover. ``keep`` odometry stamps are remembered (1 s at 100 Hz).
    """

    def __init__(self, keep: int = 100):
        if keep < 1:
            raise ValueError(f"keep must be >= 1, got {keep}")
        self.keep = int(keep)
        self.reset()

    def reset(self) -> None:
        self._sent: OrderedDict[int, float] = OrderedDict()
        self._batch: list[float] = []
        self._t_range: list[float] = []
        self.answered = 0
        self.unmatched = 0

    def published(self, t: float, wall: float) -> None:
        self._sent[stamp_key(t)] = wall
        while len(self._sent) > self.keep:
            self._sent.popitem(last=False)

    def received(self, t: float, wall: float) -> float | None:
        """Latency [s] of the command stamped ``t`` (None if it answers no remembered odometry)."""
        sent = self._sent.pop(stamp_key(t), None)
        if sent is None:
            self.unmatched += 1
            return None
        self.answered += 1
        lat = wall - sent
        self._batch.append(lat)
        self._t_range = [t, t] if not self._t_range else [min(self._t_range[0], t), max(self._t_range[1], t)]
        return lat

    def take_batch(self) -> tuple[list[float], tuple[float, float] | None]:
        batch, rng = self._batch, (tuple(self._t_range) if self._t_range else None)
        self._batch, self._t_range = [], []
        return batch, rng
