"""Ctrl-C while a node's module is still importing (rclpy, numba, scipy: seconds on a busy machine)
ends the node cleanly (exit 0) instead of with a ``KeyboardInterrupt`` traceback.

Usage, at the top of a node module::

    from seal_msgs_py.sigint_guard import hold_sigint

    _SIGINT = hold_sigint()  # before the slow imports
    import ...                # the slow imports
    _SIGINT.release()         # rclpy's own handling from here on

    def main(args=None):
        if _SIGINT.interrupted:
            return 0
        ...
"""
from __future__ import annotations

import signal


class SigintGuard:
    """Notes SIGINT instead of raising until :meth:`release` restores the previous handler."""

    def __init__(self):
        self.signals: list[int] = []
        try:
            self._prev = signal.signal(signal.SIGINT, self._note)
        except ValueError:  # imported from a non-main thread: nothing to guard
            self._prev = None

    def _note(self, signum, frame):
        self.signals.append(signum)

    @property
    def interrupted(self) -> bool:
        """Whether SIGINT arrived while the guard held it."""
        return bool(self.signals)

    def release(self) -> None:
        if self._prev is not None:
            signal.signal(signal.SIGINT, self._prev)
            self._prev = None


def hold_sigint() -> SigintGuard:
    """Hold SIGINT until the returned guard is released."""
    return SigintGuard()
