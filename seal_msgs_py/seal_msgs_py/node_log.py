"""Bounded logging of repeated conditions for the nodes (plain Python, no ROS imports).

A node sees the same problem at its input rate (bad odometry at 100 Hz, a stale command every
tick); these keep the log readable without hiding anything:

* :class:`OnceLog`: a condition is logged the first time it is seen (``say``) and again only after
  it was cleared (``clear``, optionally with a line saying it is gone), e.g. "no command within
  0.2 s" ... "commands fresh again".
* :class:`RejectLog`: rejected input, rate-limited per kind with counts, so a flood of bad
  messages gives at most one line per kind per ``period_s`` and every rejection is counted.

Both take the logging functions to call, so a node keeps one call site per severity (rclpy
refuses one call site logging at two severities).
"""
from __future__ import annotations

import time
from collections.abc import Callable


class OnceLog:
    """Keyed conditions logged once until cleared.

    ``warn`` / ``info``: the functions that write a line at that severity (a node passes its
    logger's ``warning`` and ``info``).
    """

    def __init__(self, warn: Callable[[str], object], info: Callable[[str], object]):
        self._warn, self._info = warn, info
        self.active: set[str] = set()

    def say(self, key: str, text: str, warn: bool = True) -> bool:
        """Log ``text`` (warning, or info with ``warn=False``) unless ``key`` is already active; True if logged."""
        if key in self.active:
            return False
        self.active.add(key)
        if warn:
            self._warn(text)
        else:
            self._info(text)
        return True

    def clear(self, key: str, text: str | None = None) -> bool:
        """Mark ``key`` gone; if it was active and ``text`` is given, log ``text`` (info). True if it was active."""
        if key not in self.active:
            return False
        self.active.discard(key)
        if text:
            self._info(text)
        return True

    def any(self, *keys: str) -> bool:
        """Whether any of ``keys`` is active."""
        return not self.active.isdisjoint(keys)


class RejectLog:
    """Rate-limited log of rejected input (a stream of bad odometry must not flood the log at 100 Hz).

    The first rejection of a kind is logged at once; later ones of that kind at most once per
    ``period_s`` [s, monotonic wall clock], as one line that counts the rejections since the last line
    and gives the latest reason. :meth:`flush` writes the pending counts whose period has passed (the
    node calls it from a timer), so no rejection goes unreported."""

    def __init__(self, log: Callable[[str], object], period_s: float = 1.0, clock: Callable[[], float] = time.monotonic):
        self._log, self.period_s, self._clock = log, float(period_s), clock
        self._last: dict[str, float] = {}  # kind -> time of its last line
        self._pending: dict[str, tuple[int, str]] = {}  # kind -> (rejections not yet logged, latest reason)

    @property
    def pending(self) -> bool:
        return bool(self._pending)

    def reject(self, kind: str, err) -> None:
        now = self._clock()
        n = self._pending.get(kind, (0, ""))[0] + 1
        last = self._last.get(kind)
        if last is None or (n == 1 and now - last >= self.period_s):  # the first after a quiet period: as it is
            self._log(f"rejected {kind}: {err}")
            self._last[kind] = now
        elif now - last >= self.period_s:
            self._write(kind, n, str(err), now)
        else:
            self._pending[kind] = (n, str(err))

    def flush(self) -> None:
        now = self._clock()
        for kind, (n, err) in list(self._pending.items()):
            if now - self._last[kind] >= self.period_s:
                self._write(kind, n, err, now)

    def _write(self, kind: str, n: int, err: str, now: float) -> None:
        self._log(f"rejected {n} {kind} message(s) in the last {now - self._last[kind]:.1f} s; latest: {err}")
        self._last[kind] = now
        self._pending.pop(kind, None)
