"""Simulator speed: simulated seconds per wall second (plant + wind + collision checks, no ROS).

Runs ``Simulator.step`` (10 ms ticks, RK4 substeps at the plant rate, exact geometric checks
after every substep against every obstacle, wind field + turbulence, odometry model) on a
forest scenario with about ``--cylinders`` static cylinders and the scenario's moving
obstacles, with a slowly varying command, and also times the compiled tick kernel alone.

Last stdout line (``--json``): ``{"plant_hz", "real_time_factor", "steps_per_s", ...}``.
"""
from __future__ import annotations

import os
import sys
import time

import numpy as np


def add_arguments(parser):
    parser.add_argument("--scenario", default="forest_wind", help="scenario name or path")
    parser.add_argument("--seconds", type=float, default=60.0, help="simulated seconds per repetition")
    parser.add_argument("--repeats", type=int, default=3, help="repetitions (the best is reported)")
    parser.add_argument("--cylinders", type=int, default=60, help="static cylinders to generate (0: the scenario's own map)")
    parser.add_argument("--dt", type=float, default=0.01, help="simulator tick [s]")
    parser.add_argument("--plot", default="", help="write a top view of the scenario (its own map) to this PNG")
    parser.add_argument("--rate-loop", default="first_order", choices=("first_order", "px4_pid"),
                        help="plant rate loop (px4_pid: rate PID + mixer + motor lag)")


def plot_scene(scenario: str, path: str) -> str:
    """Top view of a scenario: obstacles, moving-obstacle paths, wind zones and mean wind, start, goals."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, Rectangle
    from seal_sim.core.obstacles import moving_state
    from seal_sim.core.scenario import load_scenario

    sc = load_scenario(scenario)
    lo, hi = sc.bounds
    fig, ax = plt.subplots(figsize=(10, 10 * (hi[1] - lo[1]) / (hi[0] - lo[0]) + 1.0))
    for z in sc.wind.zones:
        ax.add_patch(Rectangle(z.min[:2], z.max[0] - z.min[0], z.max[1] - z.min[1], color="tab:blue", alpha=0.15))
        c = 0.5 * (np.asarray(z.min) + np.asarray(z.max))
        ax.arrow(c[0], c[1], z.velocity[0] * 0.5, z.velocity[1] * 0.5, width=0.08, color="tab:blue", zorder=5)
    for b in sc.static_boxes:
        ax.add_patch(Rectangle(b.min[:2], b.max[0] - b.min[0], b.max[1] - b.min[1], color="0.5"))
    for c in sc.static_cylinders:
        ax.add_patch(Circle(c.center, c.radius, color="0.5"))
    st0 = moving_state(sc.arrays(), 0.0)
    for m, s0 in zip(sc.obstacles.moving, st0):
        w = np.asarray(m.waypoints)
        ax.plot(w[:, 0], w[:, 1], "r--", lw=1)
        ax.add_patch(Circle(s0[:2], m.radius, color="tab:red", alpha=0.6))  # at t = 0
    if np.linalg.norm(sc.wind.mean) > 0:
        c = 0.5 * (lo + hi)
        ax.arrow(c[0], c[1], sc.wind.mean[0] * 0.5, sc.wind.mean[1] * 0.5, width=0.1, color="tab:cyan")
    ax.plot(*sc.start.position[:2], "g^", ms=10, label="start")
    for g in sc.goals:
        ax.plot(*g[:2], "k*", ms=12, label="goal")
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xlabel("x [m] (east)")
    ax.set_ylabel("y [m] (north)")
    ax.set_title(f"{sc.name}: {sc.description}", fontsize=9)
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _numpy_reference_rtf(params, arrays, seconds: float, dt: float) -> float:
    """Simulated s per wall s of the same tick written in numpy: RK4 with ``plant_rhs_numpy`` and
    the reference distance to every obstacle after each substep (the path the kernel replaces)."""
    from seal_sim.core.obstacles import signed_distance
    from seal_sim.core.plant import plant_rhs_numpy

    x = np.r_[0.0, 0.0, 1.5, 0.5, 0.2, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, params.vehicle.hover_thrust]
    cmd, wind = np.array([params.vehicle.hover_thrust, 0.1, -0.1, 0.0]), np.array([0.0, 3.0, 0.0])
    n_sub = max(1, int(np.ceil(dt * params.rate_hz - 1e-9)))
    h = dt / n_sub
    n = max(1, int(round(seconds / dt)))
    t0 = time.perf_counter()
    for k in range(n):
        for s in range(n_sub):
            k1 = plant_rhs_numpy(x, cmd, wind, params)
            k2 = plant_rhs_numpy(x + 0.5 * h * k1, cmd, wind, params)
            k3 = plant_rhs_numpy(x + 0.5 * h * k2, cmd, wind, params)
            k4 = plant_rhs_numpy(x + h * k3, cmd, wind, params)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            x[6:10] /= np.linalg.norm(x[6:10])
            signed_distance(x[0:3], arrays, k * dt + s * h)
    return n * dt / (time.perf_counter() - t0)


def run(scenario: str = "forest_wind", seconds: float = 60.0, repeats: int = 3, cylinders: int = 60,
        dt: float = 0.01, plot: str = "", rate_loop: str = "first_order", **_) -> dict:
    from seal_sim.core.scenario import load_scenario
    from seal_sim.core.simulator import Simulator

    ov = _overrides(cylinders, rate_loop)
    sc = load_scenario(scenario, ov)
    t0 = time.perf_counter()
    sim = Simulator(sc, seed=1)
    n_steps = int(round(seconds / dt))
    cmds = _commands(sc.plant_params.vehicle, n_steps)
    sim.step(cmds[0], dt)  # first call (compiled code loaded from cache or compiled)
    first_call = time.perf_counter() - t0
    best, best_cpu = _best_of(sim, cmds, dt, repeats, seconds)
    p, a = sim.plant, sim.arrays
    kernel = _kernel_seconds(sim, cmds, dt)
    numpy_rtf = _numpy_reference_rtf(load_scenario(scenario, {**ov, "plant_overrides": {}}).plant_params, a,
                                     min(seconds, 2.0), dt)
    n_obs = a.boxes.shape[0] + a.cylinders.shape[0] + a.moving.shape[0]
    extra = {"plot": plot_scene(scenario, plot)} if plot else {}
    return {**extra,
        "plant_hz": float(sc.plant_params.rate_hz),
        "real_time_factor": round(seconds / best, 1),
        "steps_per_s": round(n_steps / best, 1),
        "substeps_per_tick": p.substeps(dt),
        "us_per_tick": round(best / n_steps * 1e6, 2),
        "cpu_real_time_factor": round(seconds / max(best_cpu, 1e-9), 1),  # per CPU second of this process
        "kernel_real_time_factor": round(seconds / kernel, 1),
        # the same tick with the plain numpy/Python reference implementations (why the compiled kernel)
        "numpy_reference_real_time_factor": round(numpy_rtf, 2),
        "load_avg_1min": round(os.getloadavg()[0], 2),
        "n_obstacles": int(n_obs),
        "first_call_s": round(first_call, 3),
        "simulated_s": seconds,
        "scenario": sc.name,
        "rate_loop": rate_loop,
        "note": "wall time on a shared 2-core machine (see load_avg_1min); best of the repeats",
    }


def _overrides(cylinders: int, rate_loop: str) -> dict:
    """Scenario overrides of the benchmark: no episode end, the rate loop, and with ``cylinders`` > 0 a
    100 m map with that many random cylinders (seeded) in the middle 16 m x 16 m around the start."""
    ov = {"stop_on_collision": False, "stop_at_goal": False, "time_limit": 1e5, "plant_overrides": {"rate_loop": rate_loop}}
    if cylinders > 0:
        ov.update({"map.min": [-50.0, -50.0, 0.0], "map.max": [50.0, 50.0, 10.0],
                   "obstacles.random": {"seed": 5, "region_min": [-8.0, -8.0], "region_max": [8.0, 8.0],
                                        "density": cylinders / 256.0, "box_fraction": 0.0, "min_gap": 0.3,
                                        "radius": [0.2, 0.4], "keep_clear": 0.6},
                   "start.position": [0.0, 0.0, 1.5], "goals": []})
    return ov


def _commands(vp, n_steps: int) -> list:
    """A gentle, varying command per tick so the vehicle moves about (precomputed: no cost inside the loop)."""
    from seal_msgs_py.types import Command

    k = np.arange(n_steps)
    return [Command(thrust=vp.hover_thrust * (1.0 + 0.02 * np.sin(0.01 * i)),
                    rates=[0.3 * np.sin(0.013 * i), 0.3 * np.cos(0.011 * i), 0.1]) for i in k]


def _best_of(sim, cmds, dt: float, repeats: int, seconds: float) -> tuple[float, float]:
    """Best wall and process-CPU time [s] over ``repeats`` runs of the whole simulator step from reset."""
    best = best_cpu = np.inf
    for r in range(repeats):
        sim.reset()
        t, tc = time.perf_counter(), time.process_time()
        for c in cmds:
            sim.step(c, dt)
        el = time.perf_counter() - t
        best, best_cpu = min(best, el), min(best_cpu, time.process_time() - tc)
        print(f"repeat {r + 1}/{repeats}: {seconds / el:.0f}x real time", file=sys.stderr)
    return best, best_cpu


def _kernel_seconds(sim, cmds, dt: float) -> float:
    """Wall time [s] of the compiled tick alone (plant + geometry, no wind/odometry/event bookkeeping)."""
    p, a = sim.plant, sim.arrays
    wind = np.array([0.0, 3.0, 0.0])
    bounds = np.r_[sim.bounds[0], sim.bounds[1]]
    geo = a.packed()
    sim.reset()
    t = time.perf_counter()
    for c in cmds:
        p.step_checked(c, wind, dt, geo, bounds)
    return time.perf_counter() - t
