"""One ``main()`` for every SEAL-py node: init, spin on the chosen executor, clean exit.

Why an executor choice: on this project's 2-core reference machine, rclpy's Python
``SingleThreadedExecutor`` costs ~0.35-0.6 ms of CPU per callback (it rebuilds the wait set
in Python on every wake-up); the graph runs ~300-500 callbacks per second per node, so the
four nodes alone used ~1.8 of the 2 cores and the 100 Hz command loop dropped ticks.
rclpy's C++ ``EventsExecutor`` (``rclpy.experimental``, Jazzy 7.1) runs the same callbacks
for ~2.5x less CPU (measured: 0.025 vs 0.070 CPU-s/s for a sim-time node with a 100 Hz
subscription, a 100 Hz sim-time timer and /clock). It is the default; set the environment
variable ``SEAL_EXECUTOR=single`` to fall back to the stock executor (also used when the
installed rclpy has no EventsExecutor).

Exit codes of :func:`run_node`: 0 after Ctrl-C / SIGINT / SIGTERM-driven shutdown, 2 for a
configuration error, printed as one line naming the file / parameter, no traceback: a
``ValueError`` while building the node, a ROS parameter of the wrong type (rclpy's
``ParameterException`` family) or a ``-p`` / parameter-file name the node does not declare
(a typo would otherwise be ignored silently). Any other exception while the context is still valid propagates (a
real bug); one raised after shutdown began (a callback publishing on a dead context) is a
clean exit.
"""
from __future__ import annotations

import os
import sys
from collections.abc import Callable

EXECUTORS = ("events", "single")


def executor_kind(kind: str | None = None) -> str:
    """The executor to use: ``kind``, else ``$SEAL_EXECUTOR``, else ``"events"``."""
    k = (kind or os.environ.get("SEAL_EXECUTOR") or "events").strip().lower()
    if k not in EXECUTORS:
        raise ValueError(f"SEAL_EXECUTOR must be one of {EXECUTORS}, got {k!r}")
    return k


def make_executor(kind: str | None = None, context=None):
    """A new rclpy executor of :func:`executor_kind` (``events`` falls back to ``single`` if absent)."""
    import rclpy.executors

    if executor_kind(kind) == "events":
        try:
            from rclpy.experimental import EventsExecutor
        except ImportError:
            pass
        else:
            return EventsExecutor(context=context)
    return rclpy.executors.SingleThreadedExecutor(context=context)


def freeze_heap() -> None:
    """Collect once, then move every object alive now (modules, solvers, compiled kernels) out
    of the garbage collector's reach (``gc.freeze``). Measured in the graph before this: full
    (gen 2) collections of 40-110 ms and young ones up to 20 ms stalled the 100 Hz loop; the
    frozen start-up heap is never traversed again, so collections stay short."""
    import gc

    gc.collect()
    gc.freeze()


def shutting_down(ok: Callable[[], bool], wait_s: float = 2.0) -> bool:
    """True if ``ok()`` (``rclpy.ok``) is False now or turns False within ``wait_s`` [s].

    rclpy's SIGINT handler shuts the context down from another thread; an executor spinning meanwhile can
    raise from half-destroyed entities (seen: pybind11's "Unable to convert call argument '0' to Python
    object" from ``spin_once``) while ``rclpy.ok()`` is still True. Such an error is part of the shutdown,
    not a crash: the node exits 0. An error with the context still up after ``wait_s`` is re-raised."""
    import time

    end = time.monotonic() + wait_s
    while ok():
        if time.monotonic() >= end:
            return False
        time.sleep(0.01)
    return True


def unknown_parameters(node) -> list[str]:
    """Names given to ``node`` as parameter overrides (``-p``, parameter files) that it did not declare.

    rclpy keeps the overrides in ``Node._parameter_overrides`` (no public accessor in Jazzy);
    with another rclpy this returns [] rather than guess. rclpy's own ``qos_overrides.*``
    names are left to rclpy.
    """
    overrides = getattr(node, "_parameter_overrides", None)
    declared = getattr(node, "_parameters", None)
    if not isinstance(overrides, dict) or not isinstance(declared, dict):
        return []
    return sorted(k for k in overrides if k not in declared and not k.startswith("qos_overrides."))


def check_declared(node) -> None:
    """ValueError naming the parameter overrides ``node`` did not declare (:func:`unknown_parameters`)."""
    unknown = unknown_parameters(node)
    if unknown:
        raise ValueError(f"unknown parameter{'s' if len(unknown) > 1 else ''} {', '.join(unknown)} "
                         f"(declared: {', '.join(sorted(node._parameters))})")


def run_node(factory: Callable[[], object], name: str, args=None, on_exit: Callable[[object], None] | None = None,
             executor: str | None = None, warm: tuple[str, ...] = ()) -> int:
    """Create the node with ``factory()`` and spin it until shutdown; returns the exit code.

    ``on_exit(node)`` runs before the node is destroyed (stop threads, close links).
    ``warm``: packages whose numba kernels are compiled or loaded from the cache before ``factory()``
    (:mod:`seal_msgs_py.warmup`; a concurrent first start retries instead of dying). A
    :class:`seal_msgs_py.seal_node.SealNode` needs none: it warms its ``WARM`` packages in its
    lifecycle ``configure``, before it builds anything, so no callback ever compiles.
    """
    import rclpy
    from rclpy.exceptions import ParameterException
    from rclpy.executors import ExternalShutdownException

    from .warmup import warm_up_packages

    node = None
    ex = None
    try:
        if warm:
            warm_up_packages(tuple(warm), log=lambda m: print(f"{name}: {m}", file=sys.stderr, flush=True))
        rclpy.init(args=args)
        try:
            node = factory()
            check_declared(node)
        except (ValueError, ParameterException) as e:  # configuration errors: a clear message, no traceback
            if not rclpy.ok():
                return 0  # Ctrl-C while starting up
            print(f"{name}: {' '.join(str(e).split())}", file=sys.stderr, flush=True)
            return 2
        freeze_heap()
        ex = make_executor(executor)
        ex.add_node(node)
        while rclpy.ok():
            ex.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as e:  # noqa: BLE001 - after SIGINT rclpy may raise from a callback on a dead context
        if not shutting_down(rclpy.ok):
            raise
        print(f"{name}: stopped during shutdown ({type(e).__name__}: {str(e).splitlines()[0][:120] if str(e) else ''})",
              file=sys.stderr, flush=True)
    finally:
        if node is not None:
            if on_exit is not None:
                on_exit(node)
            if ex is not None:
                ex.remove_node(node)
                ex.shutdown(timeout_sec=1.0)
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
