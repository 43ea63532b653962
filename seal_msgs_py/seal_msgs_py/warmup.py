"""Compile (or load from numba's on-disk cache) every compiled kernel before it is needed.

Why: SEAL-py's hot loops are numba kernels with ``cache=True``. The first process that calls a
kernel compiles it (seconds to tens of seconds) and writes the cache next to the sources
(``__pycache__``; ``$NUMBA_CACHE_DIR`` if set). Two things go wrong without a warm-up:

* a first call inside a ROS callback stalls the node's executor for the compile time (the
  MAVLink bridge stalled 0.35-2.3 s at take-off this way);
* several processes compiling the same cold cache at once race: a caller that misses the cache
  can link a callee another process has just written, and numba's ``save_overload`` raises
  ``RuntimeError: no compiled object yet for <Library ...>``. The kernel itself did compile
  (numba adds the overload before it saves it), so calling again succeeds: :func:`run_guarded`
  retries once and says so in one line.

How: every package with kernels has a ``<pkg>/warmup.py`` whose ``warm_up()`` calls each of its
kernels through the public API with the argument types the nodes use (a test flies a headless
closed loop after :func:`warm_up_all` and checks that no kernel compiled a new signature). The
functions are registered as entry points of the group :data:`ENTRY_POINT_GROUP`, so this module
finds them without importing another package's internals, and they are called

* by ``make setup`` at its end, through the ``seal_warmup`` console script (one process, before
  anything runs concurrently);
* by the launcher before it starts the nodes, when :func:`cache_is_warm` says the cache is cold;
* by every node in its lifecycle ``configure`` (``seal_node.SealNode.WARM``), before it builds
  anything: a warm cache loads in well under a second, and a node never compiles inside a callback.

On a colcon install the cache lives next to the installed sources
(``install/<pkg>/lib/python3.11/site-packages/<pkg>/__pycache__``): run
``ros2 run seal_msgs_py seal_warmup`` once after ``colcon build``.
"""
from __future__ import annotations

import hashlib
import json
import os
import sys
import time
from collections.abc import Callable
from importlib import metadata, util
from pathlib import Path

import numpy as np

ENTRY_POINT_GROUP = "seal_py.warmup"
#: numba's message when a cold-cache caller links a callee another process has just cached
_RACE_MARKERS = ("no compiled object yet",)
_STAMP = "seal_warmup.stamp"


def warm_up() -> None:
    """seal_msgs_py's own kernels: trajectory sampling and the flatness map (vehicle)."""
    from .trajectory import Trajectory
    from .vehicle import flat_reference, load_vehicle

    vp = load_vehicle()
    traj = Trajectory.from_hermite([0.0, 1.0, 2.0], np.array([[0.0, 0.0, 1.0], [1.0, 0.5, 1.0], [2.0, 0.0, 1.0]]),
                                   np.zeros((3, 3)), np.zeros((3, 3)), yaw=[0.0, 0.1, 0.2], yaw_rate=[0.0, 0.0, 0.0])
    plain = Trajectory.hold([0.0, 0.0, 1.0], 0.0)
    for tr in (traj, plain):
        tr.sample(0.5)
        tr.sample(np.linspace(0.0, 2.0, 7), orders=(0, 1, 2), yaw_orders=(0, 1))
    (p, v, a, j), (yaw, yaw_rate) = traj.sample(np.linspace(0.0, 2.0, 11))
    force = np.array([0.5, -0.2, 0.0])
    flat_reference(v, a, j, yaw, yaw_rate, force, np.zeros(3), vp, iterations=2)  # any count compiles the kernel
    flat_reference(v[0], a[0], j[0], yaw[0], yaw_rate[0], force, np.zeros(3), vp, iterations=2)


def is_cache_race(exc: BaseException) -> bool:
    """True for numba's concurrent-cache-write failure (module docstring)."""
    return isinstance(exc, RuntimeError) and any(m in str(exc) for m in _RACE_MARKERS)


def run_guarded(fn: Callable[[], object], name: str, log: Callable[[str], None] | None = None) -> float:
    """Call ``fn()``; on numba's cache race retry once (the kernel is compiled by then). Returns seconds.

    ``log`` receives one line when a retry happens (default: stderr). Any other exception, or a
    second failure, propagates.
    """
    t = time.perf_counter()
    try:
        fn()
    except RuntimeError as e:
        if not is_cache_race(e):
            raise
        (log or _stderr)(f"{name}: numba cache written concurrently by another process ({e}); "
                         "retrying once without relying on it")
        fn()
    return time.perf_counter() - t


def _stderr(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def warm_up_functions() -> dict[str, Callable[[], object]]:
    """``{package: warm_up}`` of every installed SEAL-py package, seal_msgs_py first.

    Found through the :data:`ENTRY_POINT_GROUP` entry points; seal_msgs_py's own function is
    used directly when its distribution metadata is missing (a bare source checkout).
    """
    found: dict[str, Callable[[], object]] = {"seal_msgs_py": warm_up}
    for ep in sorted(metadata.entry_points(group=ENTRY_POINT_GROUP), key=lambda e: e.name):
        if ep.name != "seal_msgs_py":
            found[ep.name] = ep.load()
    return found


def warm_up_packages(names=None, log: Callable[[str], None] | None = None) -> dict[str, float]:
    """Warm up the named packages (all installed ones for None, seal_msgs_py always first).

    Returns ``{package: seconds}``. Unknown names are a ValueError. Writes the cache stamp
    of :func:`cache_is_warm` after a complete (``names is None``) warm-up.
    """
    funcs = warm_up_functions()
    wanted = list(funcs) if names is None else ["seal_msgs_py"] + [n for n in names if n != "seal_msgs_py"]
    unknown = [n for n in wanted if n not in funcs]
    if unknown:
        raise ValueError(f"no warm-up registered for {unknown} (entry point group {ENTRY_POINT_GROUP!r}; "
                         f"known: {sorted(funcs)})")
    times = {n: run_guarded(funcs[n], f"warm-up of {n}", log) for n in wanted}
    if names is None:
        _write_stamp(list(funcs))
    return times


def _package_dir(name: str) -> Path | None:
    spec = util.find_spec(name)
    if spec is None or not spec.submodule_search_locations:
        return None
    return Path(next(iter(spec.submodule_search_locations)))


def cache_fingerprint(names) -> str:
    """A hash of every source file of the packages ``names`` (path, size, mtime), numba's version,
    Python's and ``$NUMBA_CACHE_DIR`` (another cache directory is another cache).

    numba keys its cache on the same file stamps, so an unchanged fingerprint means the cache
    written by the last complete warm-up is still valid. Reads file metadata only (no imports).
    """
    h = hashlib.sha256()
    h.update(os.environ.get("NUMBA_CACHE_DIR", "").encode())
    try:
        h.update(metadata.version("numba").encode())
    except metadata.PackageNotFoundError:
        pass
    h.update(sys.version.encode())
    for name in sorted(names):
        d = _package_dir(name)
        if d is None:
            continue
        for f in sorted(d.rglob("*.py")):
            st = f.stat()
            h.update(f"{f}:{st.st_size}:{st.st_mtime_ns}".encode())
    return h.hexdigest()


def _stamp_path() -> Path | None:
    d = _package_dir("seal_msgs_py")
    return None if d is None else d / "__pycache__" / _STAMP


def _write_stamp(names) -> None:
    path = _stamp_path()
    if path is None:
        return
    try:
        path.parent.mkdir(exist_ok=True)
        path.write_text(json.dumps({"packages": sorted(names), "fingerprint": cache_fingerprint(names)}))
    except OSError:
        pass  # a read-only install: the launcher just warms up every time


def cache_is_warm() -> bool:
    """True when the last complete warm-up's stamp matches the installed sources (no imports)."""
    path = _stamp_path()
    try:
        stamp = json.loads(path.read_text()) if path is not None else None
    except (OSError, ValueError):
        return False
    if not isinstance(stamp, dict) or not isinstance(stamp.get("packages"), list):
        return False
    names = [ep.name for ep in metadata.entry_points(group=ENTRY_POINT_GROUP)]
    if sorted(set(names) | {"seal_msgs_py"}) != sorted(stamp["packages"]):
        return False
    return stamp.get("fingerprint") == cache_fingerprint(stamp["packages"])


def main(argv=None) -> int:
    """``seal_warmup [--if-cold]``: compile every kernel of every installed package, one process."""
    import argparse

    ap = argparse.ArgumentParser(prog="seal_warmup", description=main.__doc__)
    ap.add_argument("--if-cold", action="store_true", help="do nothing when the cache stamp is current")
    args = ap.parse_args(argv)
    if args.if_cold and cache_is_warm():
        print("seal_warmup: numba cache is warm")
        return 0
    t = time.perf_counter()
    try:
        times = warm_up_packages()
    except KeyboardInterrupt:
        print("seal_warmup: interrupted (the kernels compiled so far are cached)", file=sys.stderr)
        return 130
    parts = ", ".join(f"{k} {v:.1f} s" for k, v in times.items())
    print(f"seal_warmup: every compiled kernel ready in {time.perf_counter() - t:.1f} s ({parts})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
