"""GPIO observer update cost: ``seal_bench.py observer [--json] [--samples N] [--jitter F] [--plot PATH]``.

Times :meth:`seal_observer.core.gpio.Gpio.update` -- the whole per-sample work: input checks,
model acceleration, exact discretisation (closed form, reused while dt repeats), propagation,
clamping, windowed residual statistics and the bound b_bar -- on pre-generated 100 Hz
odometry-like samples (velocity of a drifting vehicle with noise, small random attitudes,
thrust near hover). ``--jitter`` makes the sample period irregular (every sample then
recomputes the discretisation). Also times building the ``Disturbance`` the node publishes, and the CPU (process) time per update,
which excludes preemption on a loaded machine (the wall-clock mean does not).
Last stdout line (``--json``): ``{"update_us_p50": ..., "update_us_p99": ..., ...}``.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np


def add_arguments(parser):
    parser.add_argument("--samples", type=int, default=20000, help="timed updates (default 20000)")
    parser.add_argument("--dt", type=float, default=0.01, help="nominal sample period [s] (default 0.01)")
    parser.add_argument("--jitter", type=float, default=0.0,
                        help="relative uniform jitter of the sample period, e.g. 0.1 (default 0: regular)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--plot", default="runs/bench_observer.png", help="histogram PNG ('' for none)")


def _inputs(n: int, dt: float, jitter: float, seed: int):
    from seal_msgs_py.frames import euler_to_rot

    rng = np.random.default_rng(seed)
    periods = dt * (1.0 + jitter * rng.uniform(-1.0, 1.0, n)) if jitter > 0 else np.full(n, dt)
    t = 10.0 + np.cumsum(periods)
    v = np.cumsum(rng.normal(0.0, 0.02, (n, 3)), axis=0) + rng.normal(0.0, 0.02, (n, 3))
    R = euler_to_rot(np.column_stack([rng.normal(0, 0.1, n), rng.normal(0, 0.1, n), rng.uniform(-3, 3, n)]))
    T = 14.7 + rng.normal(0.0, 0.5, n)
    return t, np.ascontiguousarray(v), np.ascontiguousarray(R), T


def run(samples: int = 20000, dt: float = 0.01, jitter: float = 0.0, seed: int = 0,
        plot: str | None = "runs/bench_observer.png") -> dict:
    from seal_msgs_py.vehicle import load_vehicle
    from seal_observer.core.config import load_observer_config
    from seal_observer.core.gpio import Gpio

    if samples < 10:
        raise ValueError("samples must be >= 10")
    obs = Gpio(load_observer_config(), load_vehicle())
    warm = 2000
    t, v, R, T = _inputs(samples + warm, dt, jitter, seed)
    print(f"observer bench: {samples} updates at dt = {dt} s, jitter {jitter}", file=sys.stderr)
    for k in range(warm):  # compiles / loads the numba kernels, fills the statistics window
        obs.update(t[k], v[k], R[k], T[k])
    upd, dist = _timed_updates(obs, (t, v, R, T), warm, samples)
    # CPU time of the updates alone (a fresh observer, same samples): on a loaded machine the
    # wall-clock mean includes preemption; process time does not
    obs2 = Gpio(load_observer_config(), load_vehicle())
    for k in range(warm):
        obs2.update(t[k], v[k], R[k], T[k])
    c0 = time.process_time()
    for k in range(warm, warm + samples):
        obs2.update(t[k], v[k], R[k], T[k])
    cpu_us = (time.process_time() - c0) / samples * 1e6
    result = {
        "update_us_p50": round(float(np.percentile(upd, 50)), 3),
        "update_us_p99": round(float(np.percentile(upd, 99)), 3),
        "update_us_mean": round(float(upd.mean()), 3),
        "update_cpu_us_mean": round(cpu_us, 3),
        "disturbance_us_p50": round(float(np.percentile(dist, 50)), 3),
        "samples": samples,
        "dt": dt,
        "jitter": jitter,
        "bandwidth": obs.lam,
    }
    if plot:
        result["plot"] = _plot(Path(plot), upd, samples, dt, jitter)
        print(f"wrote {result['plot']}", file=sys.stderr)
    return result


def _timed_updates(obs, inputs, warm: int, samples: int):
    """Wall time [us] of each ``update`` and of the ``disturbance()`` after it, for samples
    ``warm .. warm + samples - 1`` of ``inputs = (t, v, R, T)``; any non-OK update is a RuntimeError."""
    t, v, R, T = inputs
    clock = time.perf_counter_ns
    upd = np.empty(samples)
    dist = np.empty(samples)
    codes = np.empty(samples, dtype=int)
    for i in range(samples):
        k = warm + i
        a = clock()
        codes[i] = obs.update(t[k], v[k], R[k], T[k])
        b = clock()
        obs.disturbance()
        c = clock()
        upd[i] = (b - a) * 1e-3
        dist[i] = (c - b) * 1e-3
    if np.any(codes != 0):
        raise RuntimeError(f"unexpected non-OK updates: {np.unique(codes)}")
    return upd, dist


def _plot(path: Path, upd: np.ndarray, samples: int, dt: float, jitter: float) -> str:
    """Histogram of the update times [us] (clipped at p99.9, p50 / p99 marked) written to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path.parent.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(6, 3.5))
    hi = np.percentile(upd, 99.9)
    ax.hist(np.clip(upd, 0, hi), bins=100, color="tab:blue")
    for q, ls in ((50, "-"), (99, "--")):
        ax.axvline(np.percentile(upd, q), color="k", ls=ls, label=f"p{q} {np.percentile(upd, q):.1f} us")
    ax.set_xlabel("Gpio.update [us] (clipped at p99.9)")
    ax.set_ylabel("samples")
    ax.set_title(f"GPIO update, {samples} samples, dt {dt} s, jitter {jitter}")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return str(path)
