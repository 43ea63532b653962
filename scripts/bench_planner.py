"""Planner benchmark: full plans (A* + FRS + MINCO/L-BFGS + check) on a seeded forest with wind.

Map: ``size`` (default 40 m x 20 m, 4 m high, 0.1 m voxels) of random cylinders and boxes
from ``seal_sim.core.obstacles.generate_forest`` (seeded), the ESDF built once. A moving
cylinder crosses the map (constant velocity, its state given to the planner at ``t0``).
Wind: a ``wind`` m/s estimate along +y, i.e. a disturbance force ``F_hat = drag_y * wind``
(the vehicle's rotor drag at that airspeed, hover attitude) with bound
``b_bar = bound_fraction * |F_hat| + bound_floor`` per axis.
Pairs: ``plans`` seeded random start/goal pairs at 1.5 m height, straight-line distance in
``[min_distance, max_distance]``, both at least ``r_ego + d_s + 0.5`` m from obstacles.

Every plan is timed end to end (``PlanResult.total_ms``: A* + FRS + optimisation + check);
the first ``warmup`` plans (different seeds) run before timing so the numba compilation and
caches are excluded. Clearance is reported from the exact geometry (``signed_distance`` of
the obstacle set, not the ESDF) on a 0.01 s sampling of every successful trajectory.
``plan_ms_*`` are wall-clock times; ``plan_cpu_ms_*`` the process CPU time of the same plans
(less sensitive to other jobs on a shared machine). Timings on a shared machine are noisy;
the JSON says so in ``measured_under``.
"""
from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np


def add_arguments(p):
    p.add_argument("--plans", type=int, default=100, help="number of timed plans")
    p.add_argument("--seed", type=int, default=0, help="seed of the map and of the start/goal pairs")
    p.add_argument("--density", type=float, default=0.08, help="obstacles per square metre")
    p.add_argument("--wind", type=float, default=5.0, help="wind estimate along +y [m/s]")
    p.add_argument("--frs", type=int, default=1, help="1 = SEAL (FRS clearance), 0 = fixed-clearance baseline")
    p.add_argument("--min-distance", type=float, default=8.0, help="smallest start-goal distance [m]")
    p.add_argument("--max-distance", type=float, default=20.0, help="largest start-goal distance [m]")
    p.add_argument("--astar-budget", type=float, default=0.0,
                   help="override the front end's wall-clock budget [s] (0 = planner.yaml's); on a loaded machine "
                        "the default budget fails searches that need ~30-45 ms of CPU")
    p.add_argument("--time-map", default="", help="override time_map ('bounded' or 'rational'; '' = planner.yaml's)")
    p.add_argument("--size", type=float, nargs=2, default=[40.0, 20.0], help="map size x y [m]")
    p.add_argument("--quick", action="store_true", help="20 plans, for CI")
    p.add_argument("--plot", default="", help="PNG path for a plot of the map and some plans ('' = none)")


def build_forest(size=(40.0, 20.0), height=4.0, resolution=0.1, density=0.08, seed=0, keep_points=()):
    """Seeded forest map: returns (esdf, obstacle arrays (seal_sim), bounds_min, bounds_max)."""
    from seal_planner.core.esdf import Esdf
    from seal_sim.core import obstacles as so

    lo = np.array([0.0, -size[1] / 2, 0.0])
    hi = np.array([size[0], size[1] / 2, height])
    boxes, cyls = so.generate_forest((size[0] - 2.0, size[1] - 2.0), density, seed=seed, origin=(1.0, lo[1] + 1.0),
                                     height=[height, height], keep_points=keep_points, min_gap=1.0)
    arr = so.pack(boxes, cyls, [])
    occ, origin = so.occupancy(arr, lo, hi, resolution)
    esdf = Esdf.from_occupancy(occ, origin + 0.5 * resolution, resolution)
    return esdf, arr, lo, hi


def exact_clearance(arr, points) -> np.ndarray:
    """Exact signed distance (K,) [m] from points (K, 3) to the static boxes and cylinders (vectorised)."""
    p = np.asarray(points, float)
    best = np.full(p.shape[0], np.inf)
    for b in arr.boxes:
        d = p - np.clip(p, b[:3], b[3:])
        out = np.linalg.norm(d, axis=1)
        inside = np.max(np.maximum(b[None, :3] - p, p - b[None, 3:]), axis=1)
        best = np.minimum(best, np.where(out > 0, out, inside))
    for cx, cy, r, zlo, zhi in arr.cylinders:
        dr = np.hypot(p[:, 0] - cx, p[:, 1] - cy) - r
        dz = np.maximum(zlo - p[:, 2], p[:, 2] - zhi)
        out = np.hypot(np.maximum(dr, 0), np.maximum(dz, 0))
        best = np.minimum(best, np.where((dr > 0) | (dz > 0), out, np.maximum(dr, dz)))
    return best


def wind_disturbance(vehicle, wind: float, bound_fraction: float = 0.3, bound_floor: float = 0.1):
    """Disturbance estimate for a steady wind along +y [m/s]: F_hat = D_y * wind (hover attitude)."""
    from seal_msgs_py.types import Disturbance

    f = np.array([0.0, vehicle.drag[1] * wind, 0.0])
    return Disturbance(force=f, bound=bound_fraction * np.abs(f) + bound_floor)


def sample_pairs(esdf, n, rng, clearance, lo, hi, min_distance, max_distance, z=1.5):
    """n (start, goal) pairs (3,), each at least ``clearance`` from obstacles, distance in range."""
    pairs = []
    tries = 0
    while len(pairs) < n and tries < 100000:
        tries += 1
        a = np.array([rng.uniform(lo[0] + 1, hi[0] - 1), rng.uniform(lo[1] + 1, hi[1] - 1), z])
        b = np.array([rng.uniform(lo[0] + 1, hi[0] - 1), rng.uniform(lo[1] + 1, hi[1] - 1), z])
        if not (min_distance <= np.linalg.norm(b - a) <= max_distance):
            continue
        if np.min(esdf.distance(np.stack([a, b]))) < clearance:
            continue
        pairs.append((a, b))
    return pairs


def run(plans=100, seed=0, density=0.08, wind=5.0, frs=1, min_distance=8.0, max_distance=20.0, size=(40.0, 20.0),
        astar_budget=0.0, time_map="", quick=False, plot=""):
    from seal_msgs_py.vehicle import load_vehicle
    from seal_planner.core.optimizer import Planner

    if quick:
        plans = min(plans, 20)
    t_build = time.perf_counter()
    vehicle = load_vehicle()
    cfg = _planner_config(frs, astar_budget, time_map)
    esdf, arr, lo, hi = build_forest(size=tuple(size), density=density, seed=seed)
    print(f"map {esdf.shape.tolist()} voxels, {len(arr.cylinders)} cylinders, {len(arr.boxes)} boxes, "
          f"built in {time.perf_counter() - t_build:.1f} s", file=sys.stderr)
    planner = Planner(cfg, vehicle)
    dist = wind_disturbance(vehicle, wind)
    rng = np.random.default_rng(seed + 1)
    warm = 3
    pairs = sample_pairs(esdf, plans + warm, rng, vehicle.radius + cfg.d_s + 0.5, lo, hi, min_distance, max_distance)
    for i in range(warm):
        a, b = pairs[i]
        planner.plan(np.array([a, np.zeros(3), np.zeros(3)]), b, 0.0, esdf, [_moving_obstacle(a, b, 0.0)], dist)
    rows, trajs = [], []
    for i, (a, b) in enumerate(pairs[warm:]):
        row, res = _timed_plan(planner, a, b, 10.0 * i, esdf, arr, dist)
        rows.append(row)
        if res.success:
            trajs.append((res.trajectory, res))
        print(f"plan {i + 1}/{len(pairs) - warm}: {res.status} {res.total_ms:.1f} ms "
              f"(A* {res.astar_ms:.1f}, FRS {res.frs_ms:.1f}, opt {res.optimize_ms:.1f}, {res.iterations} it, "
              f"{res.evaluations} ev) clearance {row['exact_clearance']:.3f} m", file=sys.stderr)
    out = {
        **_statistics(rows),
        "frs": bool(frs),
        "astar_time_budget_ms": 1e3 * cfg.astar.time_budget,
        "time_map": cfg.time_map,
        "map_size_m": [float(size[0]), float(size[1])],
        "wind_m_s": wind,
        "vehicle_radius_m": vehicle.radius,
        "warmup_plans_excluded": warm,
        "measured_under": "shared 2-core machine (other jobs running)",
    }
    if plot:
        _plot(plot, esdf, arr, trajs[:12], lo, hi)
        out["plot"] = plot
    return out


def _planner_config(frs, astar_budget: float, time_map: str):
    """The shipped planner config with ``frs`` (1: SEAL, 0: fixed clearance), an A* wall-clock budget [s]
    (0: the shipped one) and a time map ('': the shipped one)."""
    from seal_planner.core.config import load_planner_config

    over = {"frs": bool(frs)}
    if astar_budget > 0:
        over["astar.time_budget"] = float(astar_budget)
    if time_map:
        over["time_map"] = time_map
    return load_planner_config(overrides=over)


def _moving_obstacle(a, b, t0: float):
    """A cylinder crossing the straight line start a - goal b (3,) [m] at its middle, 2 s after t0, at 1 m/s."""
    from seal_msgs_py.types import Obstacle

    mid = 0.5 * (a + b)
    n = np.array([-(b - a)[1], (b - a)[0], 0.0])
    n /= max(np.linalg.norm(n), 1e-9)
    v = 1.0 * n
    return Obstacle(id=1, position=mid - 2.0 * v + [0, 0, 0.5], velocity=v, radius=0.4, height=3.0, t=t0)


def _timed_plan(planner, a, b, t0: float, esdf, arr, dist):
    """One plan from rest at a to b at t0 with the crossing obstacle; returns ``(row, PlanResult)``: the row has
    the result's timings and counts, its process CPU time and the exact clearance [m] (NaN when it failed)."""
    c0 = time.process_time()
    res = planner.plan(np.array([a, np.zeros(3), np.zeros(3)]), b, t0, esdf, [_moving_obstacle(a, b, t0)], dist)
    cpu_ms = 1e3 * (time.process_time() - c0)
    exact = math.nan
    if res.success:
        tr = res.trajectory
        exact = float(np.min(exact_clearance(arr, tr.position(tr.sample_times(0.01)))))
    row = dict(success=res.success, status=res.status, total_ms=res.total_ms, cpu_ms=cpu_ms, astar_ms=res.astar_ms,
               optimize_ms=res.optimize_ms, frs_ms=res.frs_ms, iterations=res.iterations,
               evaluations=res.evaluations, exact_clearance=exact, reached_goal=res.reached_goal,
               min_margin=res.min_margin)
    return row, res


def _statistics(rows: list[dict]) -> dict:
    """The JSON's per-plan statistics (percentiles of the timings and counts, success, clearance, statuses)."""
    ok = [r for r in rows if r["success"]]
    col = lambda key, rs=rows: np.array([r[key] for r in rs], float)  # noqa: E731
    statuses = {}
    for r in rows:
        statuses[r["status"]] = statuses.get(r["status"], 0) + 1
    return {
        "plans": len(rows),
        "success_rate": len(ok) / max(len(rows), 1),
        "plan_ms_p50": float(np.percentile(col("total_ms"), 50)),
        "plan_ms_p99": float(np.percentile(col("total_ms"), 99)),
        "astar_ms_p50": float(np.percentile(col("astar_ms"), 50)),
        "optimize_ms_p50": float(np.percentile(col("optimize_ms"), 50)),
        "frs_ms_p50": float(np.percentile(col("frs_ms"), 50)),
        "lbfgs_iters_p50": float(np.percentile(col("iterations"), 50)),
        "objective_evals_p50": float(np.percentile(col("evaluations"), 50)),
        "min_clearance_m": float(np.min(col("exact_clearance", ok))) if ok else math.nan,
        "plan_cpu_ms_p50": float(np.percentile(col("cpu_ms"), 50)),
        "plan_cpu_ms_p99": float(np.percentile(col("cpu_ms"), 99)),
        "statuses": statuses,
    }


def _plot(path, esdf, arr, trajs, lo, hi):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, Rectangle

    fig, ax = plt.subplots(figsize=(12, 6.5))
    for cx, cy, r, _, _ in arr.cylinders:
        ax.add_patch(Circle((cx, cy), r, color="0.4"))
    for b in arr.boxes:
        ax.add_patch(Rectangle((b[0], b[1]), b[3] - b[0], b[4] - b[1], color="0.4"))
    for tr, res in trajs:
        p = tr.position(tr.sample_times(0.05))
        ax.plot(p[:, 0], p[:, 1], lw=1.5)
        if res.astar_positions is not None:
            ax.plot(res.astar_positions[:, 0], res.astar_positions[:, 1], "k:", lw=0.6)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("SEAL planner: MINCO trajectories (solid) and A* seeds (dotted)")
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)
