"""Bounded running statistics of a launcher run: what the monitor keeps instead of every sample.

The launcher watches the graph for as long as a run lasts (a soak flies for many minutes), so
nothing it keeps may grow with the run's length: keeping every odometry and command sample,
every diagnostic and every planner state grew it by ~6.5 MB/min. What it keeps instead:

* :class:`Quantiles`: percentiles of a stream. Exact (``np.percentile``, linear) over the first
  ``exact_cap`` values; beyond that every value goes into a log-spaced histogram whose bins are
  0.5 % wide, so a percentile is within ~0.5 % of the exact one. State: ``exact_cap`` floats + ~5000
  counts, allocated (and touched, so resident) up front: the process's size does not creep while
  a store fills.
* :class:`TickStats`: how many stamps fell in a window ``[lo, hi]`` and how many 10 ms ticks are
  missing between consecutive ones (``flight_report.dropped_ticks`` on the sorted stamps, the same
  integer): stamps are folded in time order through a small heap, so arrival order may be off by up
  to ``reorder`` samples.
* :class:`Decimated`: a series kept evenly over the whole run for the plots: every sample while it
  fits in ``cap`` rows, then every 2nd, 4th, ... (the stride doubles each time it fills), so it
  holds between ``cap / 2`` and ``cap`` rows whatever the length.
* :class:`RespawnLedger`: each node's deaths (exit code, when), restarts and downtime (death to the
  first message on its output topic after the restart).

Pure Python + numpy (no ROS); times are whatever clock the caller passes, in seconds.
"""
from __future__ import annotations

import heapq
import math

import numpy as np


class Quantiles:
    """Percentiles of a stream of non-negative values (non-finite ones are ignored)."""

    def __init__(self, exact_cap: int = 20000, lo: float = 1e-4, hi: float = 1e7, rel_width: float = 0.005):
        self.exact_cap = int(exact_cap)
        self._exact = np.full(self.exact_cap, np.nan)  # the first values (touched now: resident from the start)
        self._lo, self._log_r = float(lo), math.log1p(rel_width)
        self._nbins = int(math.ceil(math.log(hi / lo) / self._log_r)) + 1
        self._hist = np.zeros(self._nbins, dtype=np.int64)  # counts, used once the exact store overflows
        self._hist[:] = 0  # (np.zeros maps pages lazily: touch them now)
        self._binned = False
        self.count = 0
        self.min = math.inf
        self.max = -math.inf

    def _bin(self, v: float) -> int:
        if v <= self._lo:
            return 0
        return min(int(math.log(v / self._lo) / self._log_r), self._nbins - 1)

    def add(self, v) -> None:
        v = float(v)
        if not math.isfinite(v):
            return
        self.count += 1
        self.min, self.max = min(self.min, v), max(self.max, v)
        if not self._binned and self.count <= self.exact_cap:
            self._exact[self.count - 1] = v
            return
        if not self._binned:  # overflow: from now on everything is binned
            self._binned = True
            for x in self._exact:
                self._hist[self._bin(float(x))] += 1
        self._hist[self._bin(v)] += 1

    def extend(self, values) -> None:
        for v in values:
            self.add(v)

    @property
    def exact(self) -> bool:
        return not self._binned

    def percentile(self, q: float) -> float | None:
        """The q-th percentile (None without values): exact while ``exact``, else from the histogram
        (the bin's geometric middle, clipped to the values' range)."""
        if self.count == 0:
            return None
        if not self._binned:
            return float(np.percentile(self._exact[: self.count], q))
        rank = q / 100.0 * (self.count - 1)
        k = int(np.searchsorted(np.cumsum(self._hist), rank, side="right"))
        k = min(k, self._nbins - 1)
        mid = self._lo * math.exp((k + 0.5) * self._log_r) if k > 0 else self._lo
        return float(min(max(mid, self.min), self.max))

    def nbytes(self) -> int:
        return self._exact.nbytes + self._hist.nbytes


class TickStats:
    """Stamps [s] in a window: count and missing ``period`` ticks between consecutive stamps.

    ``lo`` / ``hi``: the window (None: open); stamps outside are not counted. Set ``hi`` with
    :meth:`end` before stamps later than it arrive (the launcher does so when the run ends)."""

    def __init__(self, period: float = 0.01, reorder: int = 64, lo: float | None = None):
        self.period, self.reorder = float(period), int(reorder)
        self.lo, self.hi = lo, None
        self._heap: list[float] = []
        self._n = 0
        self._dropped = 0
        self._last: float | None = None

    def _inside(self, t: float) -> bool:
        return (self.lo is None or t >= self.lo) and (self.hi is None or t <= self.hi)

    def add(self, t) -> None:
        t = float(t)
        if not math.isfinite(t) or not self._inside(t):
            return
        heapq.heappush(self._heap, t)
        if len(self._heap) > self.reorder:
            self._n, self._dropped, self._last = self._fold(heapq.heappop(self._heap), self._n, self._dropped, self._last)

    def _fold(self, t, n, dropped, last):
        if last is not None:
            dropped += max(int(round((t - last) / self.period)) - 1, 0)
        return n + 1, dropped, t

    def end(self, hi: float) -> None:
        """Close the window at ``hi``: later stamps are not counted (nor those still queued)."""
        self.hi = float(hi)
        self._heap = [t for t in self._heap if t <= self.hi]
        heapq.heapify(self._heap)

    def result(self) -> tuple[int, int]:
        """(stamps counted, missing ticks); the queued stamps are included, nothing is consumed."""
        n, dropped, last = self._n, self._dropped, self._last
        for t in sorted(self._heap):
            n, dropped, last = self._fold(t, n, dropped, last)
        return n, dropped


class Decimated:
    """Rows of ``width`` floats thinned evenly to at most ``cap`` rows (module docstring)."""

    def __init__(self, width: int, cap: int = 16384):
        if cap < 2 or cap % 2:
            raise ValueError(f"cap must be even and >= 2, got {cap}")
        self._a = np.full((cap, width), np.nan)  # touched now: resident from the start
        self._n = 0
        self.stride = 1
        self.seen = 0  #: rows offered since the last clear

    def add(self, row) -> None:
        if self.seen % self.stride == 0:
            if self._n == len(self._a):  # full: keep every other row, double the stride
                half = self._a[0::2].copy()
                self._n = len(half)
                self._a[: self._n] = half
                self.stride *= 2
            if self.seen % self.stride == 0:
                self._a[self._n] = row
                self._n += 1
        self.seen += 1

    def clear(self) -> None:
        self._n, self.stride, self.seen = 0, 1, 0

    def array(self) -> np.ndarray:
        """The kept rows (a copy), oldest first."""
        return self._a[: self._n].copy()

    def __len__(self) -> int:
        return self._n


class RespawnLedger:
    """Deaths, restarts and downtime per node (times: seconds on one clock the caller chooses).

    ``died`` when the death is seen, ``restarted`` when a new process was started, ``back`` when its
    output flows again (the first message on its output topic after the restart); downtime of a death
    = ``back`` - ``died``, or ``t_end`` - ``died`` if it never came back. At most ``keep`` deaths per
    node are itemised (all are counted)."""

    def __init__(self, keep: int = 50):
        self.keep = int(keep)
        self._nodes: dict[str, dict] = {}

    def _node(self, name: str) -> dict:
        return self._nodes.setdefault(name, {"deaths": 0, "restarts": 0, "downtime_s": 0.0, "log": [], "open": None})

    def died(self, name: str, exit_code, t: float) -> None:
        n = self._node(name)
        self._close(n, t)  # a node that dies again before it came back: that outage ends here
        d = {"exit_code": exit_code, "t": float(t), "respawned": False, "back": False, "downtime_s": None}
        n["deaths"] += 1
        n["open"] = d
        if len(n["log"]) < self.keep:
            n["log"].append(d)

    def restarted(self, name: str, t: float) -> None:
        n = self._node(name)
        n["restarts"] += 1
        if n["open"] is not None:
            n["open"]["respawned"] = True
            n["open"]["t_restart"] = float(t)

    def output(self, name: str, t: float | None) -> float | None:
        """``name``'s output topic last had a message at ``t`` (None: never): if that is after the
        restart of an open outage, the node is back (at ``t``); returns that outage's downtime [s], else None."""
        n = self._nodes.get(name)
        d = n["open"] if n is not None else None
        if t is not None and d is not None and d["respawned"] and t >= d["t_restart"]:
            return self.back(name, t)
        return None

    def back(self, name: str, t: float) -> float | None:
        """The node is back at ``t``: closes its open outage and returns the downtime [s] (None if none was open)."""
        n = self._node(name)
        if n["open"] is None:
            return None
        n["open"]["back"] = True
        d = n["open"]
        self._close(n, t)
        return d["downtime_s"]

    def _close(self, n: dict, t: float) -> None:
        d = n["open"]
        if d is not None:
            d["downtime_s"] = round(max(float(t) - d["t"], 0.0), 3)
            n["downtime_s"] += d["downtime_s"]
            n["open"] = None

    def summary(self, name: str, t_end: float, t_origin: float = 0.0) -> dict:
        """``{"deaths", "restarts", "downtime_s", "death_exit_codes", "death_log"}`` of ``name`` at ``t_end``
        (an outage still open counts up to ``t_end``; ``death_log`` times relative to ``t_origin``)."""
        n = self._nodes.get(name)
        if n is None:
            return {"deaths": 0, "restarts": 0, "downtime_s": 0.0, "death_exit_codes": [], "death_log": []}
        open_s = max(float(t_end) - n["open"]["t"], 0.0) if n["open"] is not None else 0.0
        log = [{"exit_code": d["exit_code"], "t": round(d["t"] - t_origin, 3), "respawned": d["respawned"], "back": d["back"],
                "downtime_s": d["downtime_s"] if d["downtime_s"] is not None else round(max(t_end - d["t"], 0.0), 3)}
               for d in n["log"]]
        return {"deaths": n["deaths"], "restarts": n["restarts"], "downtime_s": round(n["downtime_s"] + open_s, 3),
                "death_exit_codes": [d["exit_code"] for d in n["log"]], "death_log": log}
