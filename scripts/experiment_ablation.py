"""NMPC ablation (paper Fig. 4-5): figure-eight tracking in wind, with vs without the GPIO observer.

Reference (``figure_eight``): a lemniscate of Gerono in the horizontal plane at constant
altitude, ``p(t) = c + [a sin phi, (a/2) sin 2 phi, 0]`` with ``c = (0, 0, 2) m``,
``a = 4 m`` (an 8 m x 4 m eight), top speed ``a phi' sqrt(2) = 2.5 m/s`` (at the crossing)
once the phase rate ``phi'`` has ramped up from rest (quintic smoothstep over 3 s).
One lap takes ``2 pi / phi' = 14.2 s``.

Plant: ``seal_sim`` (the figure8 scenario: open space, air-relative linear + quadratic
drag, rate and thrust lags, RK4 at 500 Hz) with uniform mean wind along +y of 1.5, 3.0 and
5.0 m/s and Gauss-Markov turbulence of variance 1 m^2/s^2 per axis (tau 1 s). The NMPC
runs at 100 Hz on the measured state (noise-free odometry in the scenario); the observer
(``seal_observer`` GPIO, default config) gets the measured state and the commanded thrust.
Without the observer the NMPC's model disturbance is zero (baseline).

Tracking error: ``|p_true(t) - p_ref(t)|`` [m, 3-D] sampled every tick after a settling
time (the ramp plus 1 s), pooled over the seeds of a condition: ``avg_m`` is its mean,
``min_m`` / ``max_m`` its extremes; the box plot shows the pooled distribution.
Reduction per condition = ``1 - avg_with / avg_without``; ``avg_reduction_pct`` is the mean
over the conditions (the paper reports -22.9 %).

Each finished run is cached in ``OUT/runs/`` (keyed by wind, method, seed, laps, speed,
variance); a rerun after an interruption resumes from there (``--fresh`` ignores the cache).
"""
from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

import numpy as np
from seal_msgs_py.types import Trajectory

WINDS = (1.5, 3.0, 5.0)


# --------------------------------------------------------------------------- reference
def phase_profile(rate: float, cruise: float, ramp: float, dt: float):
    """Sample times (K,) and a phase phi, phi', phi'' (K,) that ramps from rest to ``rate`` [rad/s]
    (quintic smoothstep over ``ramp`` s), cruises ``cruise`` s and ramps back down to rest."""
    T = cruise + 2.0 * ramp
    ts = np.arange(0.0, T + 1e-9, dt)
    if ts[-1] < T - 1e-9:
        ts = np.append(ts, T)
    phi, dphi, ddphi = np.zeros_like(ts), np.zeros_like(ts), np.zeros_like(ts)

    def s_int(u):  # ramp * integral of the smoothstep r(u) = 10u^3 - 15u^4 + 6u^5
        return ramp * (2.5 * u**4 - 3.0 * u**5 + u**6)

    for i, t in enumerate(ts):
        if t < ramp:
            u = t / ramp
            phi[i] = rate * s_int(u)
            dphi[i] = rate * (10 * u**3 - 15 * u**4 + 6 * u**5)
            ddphi[i] = rate * (30 * u**2 - 60 * u**3 + 30 * u**4) / ramp
        elif t <= ramp + cruise:
            phi[i] = rate * (s_int(1.0) + (t - ramp))
            dphi[i] = rate
        else:  # mirror of the ramp up
            u = (T - t) / ramp
            phi[i] = rate * (2.0 * s_int(1.0) + cruise - s_int(u))
            dphi[i] = rate * (10 * u**3 - 15 * u**4 + 6 * u**5)
            ddphi[i] = -rate * (30 * u**2 - 60 * u**3 + 30 * u**4) / ramp
    return ts, phi, dphi, ddphi


def figure_eight(a: float = 4.0, vmax: float = 2.5, laps: float = 2.0, ramp: float = 3.0, center=(0.0, 0.0, 2.0),
                 t0: float = 0.0, dt: float = 0.05) -> Trajectory:
    """Lemniscate-of-Gerono reference (module docstring); starts and ends at rest at the centre.

    a [m] half-length along x; vmax [m/s] top speed after the ramp; laps: laps at the top
    phase rate (plus the ramp-up and a matching ramp-down); ramp [s] smoothstep duration.
    Returns a quintic-Hermite :class:`Trajectory` sampled every ``dt`` s (p, v, a exact at samples).
    """
    w = vmax / (a * math.sqrt(2.0))
    ts, phi, dphi, ddphi = phase_profile(w, laps * 2.0 * math.pi / w, ramp, dt)
    c = np.asarray(center, float)
    P = np.stack([c[0] + a * np.sin(phi), c[1] + 0.5 * a * np.sin(2 * phi), np.full_like(phi, c[2])], axis=1)
    V = np.stack([a * np.cos(phi) * dphi, a * np.cos(2 * phi) * dphi, np.zeros_like(phi)], axis=1)
    A = np.stack([-a * np.sin(phi) * dphi**2 + a * np.cos(phi) * ddphi,
                  -2 * a * np.sin(2 * phi) * dphi**2 + a * np.cos(2 * phi) * ddphi, np.zeros_like(phi)], axis=1)
    return Trajectory.from_hermite(t0 + ts, P, V, A)


def circle(radius: float = 3.0, speed: float = 2.0, laps: float = 1.0, ramp: float = 2.0, center=(0.0, 0.0, 2.0),
           t0: float = 0.0, dt: float = 0.05) -> Trajectory:
    """Horizontal circle through the start point ``center - (radius, 0, 0)`` at ``speed`` [m/s] after a ramp."""
    w = speed / radius
    ts, phi, dphi, ddphi = phase_profile(w, laps * 2.0 * math.pi / w, ramp, dt)
    c = np.asarray(center, float)
    P = np.stack([c[0] - radius * np.cos(phi), c[1] - radius * np.sin(phi), np.full_like(phi, c[2])], axis=1)
    V = np.stack([radius * np.sin(phi) * dphi, -radius * np.cos(phi) * dphi, np.zeros_like(phi)], axis=1)
    A = np.stack([radius * (np.cos(phi) * dphi**2 + np.sin(phi) * ddphi),
                  radius * (np.sin(phi) * dphi**2 - np.cos(phi) * ddphi), np.zeros_like(phi)], axis=1)
    return Trajectory.from_hermite(t0 + ts, P, V, A)


def straight_line(start=(0.0, 0.0, 2.0), end=(8.0, 4.0, 2.0), duration: float = 6.0, t0: float = 0.0,
                  dt: float = 0.05) -> Trajectory:
    """Rest-to-rest minimum-jerk straight line (quintic time scaling) from ``start`` to ``end`` [m] in ``duration`` s."""
    ts = np.arange(0.0, duration + 1e-9, dt)
    u = ts / duration
    s = 10 * u**3 - 15 * u**4 + 6 * u**5
    ds = (30 * u**2 - 60 * u**3 + 30 * u**4) / duration
    dds = (60 * u - 180 * u**2 + 120 * u**3) / duration**2
    d = np.asarray(end, float) - np.asarray(start, float)
    return Trajectory.from_hermite(t0 + ts, np.asarray(start, float) + np.outer(s, d), np.outer(ds, d), np.outer(dds, d))


# --------------------------------------------------------------------------- closed loop
def make_observer(vehicle):
    """The seal_observer GPIO with its default config; returns ``(update(state, thrust), disturbance())``."""
    from seal_observer.core import gpio as gpio_mod
    from seal_observer.core.config import load_observer_config

    cfg = load_observer_config()
    if hasattr(gpio_mod, "GpioObserver"):
        obs = gpio_mod.GpioObserver(cfg, vehicle)
    else:
        obs = gpio_mod.Gpio(cfg, vehicle)

    def update(state, thrust):
        if hasattr(obs, "update_state"):
            obs.update_state(state, thrust)
        else:
            obs.update(state, thrust)

    def disturbance():
        if hasattr(obs, "initialised") and not obs.initialised:
            return None
        return obs.disturbance() if callable(getattr(obs, "disturbance", None)) else obs.disturbance

    return update, disturbance


def closed_loop(traj: Trajectory, *, wind=(0.0, 0.0, 0.0), sigma2: float = 0.0, seed: int = 0, with_observer: bool = True,
                duration: float | None = None, nmpc=None, nmpc_overrides: dict | None = None, settle: float = 0.0,
                record: bool = True, scenario: str = "figure8", start=None, timer=None, plant: dict | None = None,
                plant_randomise: dict | None = None, diverge=None):
    """Fly ``traj`` on the seal_sim plant with the NMPC at 100 Hz; returns a dict of arrays and stats.

    wind (3,) [m/s] mean wind (world); sigma2 [m^2/s^2] turbulence variance; seed: run seed;
    with_observer: feed the GPIO estimate to the NMPC (else the baseline, ``None``);
    settle [s]: errors before this time are excluded from the statistics; start (3,): initial
    position (default: the reference's start). ``timer(ms)`` is called with each solve time.
    nmpc: any tracker with the Nmpc interface (``solve``, ``reset``, ``last_stats``), e.g. ``Se3Tracker``.
    plant: scenario ``plant_overrides`` (e.g. ``{"rate_loop": "px4_pid", "motor_tau": 0.05}``);
    plant_randomise: the scenario's per-seed ranges; ``diverge(sim, cmd) -> str | None``: a reason ends
    the run early (``out["diverged"]``).
    Keys: ``t (K,)``, ``p (K, 3)`` true positions, ``p_ref (K, 3)``, ``err (K,)`` [m],
    ``force_true (K, 3)`` [N] and ``force_hat (K, 3)`` [N] (the disturbance the plant applied
    relative to the nominal model, and the estimate), ``solve_ms (K,)``, ``status`` counts.
    """
    from seal_controller.core.nmpc import Nmpc, load_nmpc_config
    from seal_msgs_py.vehicle import load_vehicle
    from seal_observer.core.applied_thrust import AppliedThrust

    vp = load_vehicle()
    p0 = traj.position(traj.t0) if start is None else np.asarray(start, float)
    sim = _plant_sim(scenario, wind, sigma2, seed, p0, plant, plant_randomise)
    if nmpc is None:
        nmpc = Nmpc(load_nmpc_config(overrides=nmpc_overrides), vp)
    nmpc.reset()
    update, disturbance = make_observer(vp) if with_observer else (None, None)
    # the thrust acting at each odometry stamp (the vehicle's dead time, as observer_node pairs them)
    applied = AppliedThrust(getattr(nmpc, "vp", vp).rate_delay)
    dt = 0.01
    out = _buffers(int(round((traj.duration if duration is None else duration) / dt)))
    status: dict[str, int] = {}
    s = sim.reset()
    for k in range(len(out["t"])):
        t = s.t  # the measurement time of the odometry (= sim.t without odometry latency), as controller_node ticks
        d = disturbance() if with_observer else None
        cmd = nmpc.solve(s, traj, t, d)
        applied.add(cmd.t, cmd.thrust)
        _count_solve(out, k, status, nmpc.last_stats, timer)
        s = sim.step(cmd, dt)
        if with_observer:
            update(s, applied.at(s.t))
        if record:
            _record_tick(out, k, sim, traj, d, vp)
        why = diverge(sim, cmd) if diverge is not None else None
        if why is not None:
            out["diverged"] = {"t": float(sim.t), "reason": why}
        if sim.done or why is not None:
            out = {name: (v[:k + 1] if isinstance(v, np.ndarray) else v) for name, v in out.items()}  # ticks flown
            break
    _finish(out, settle, status, sim.events)
    return out


def _plant_sim(scenario: str, wind, sigma2: float, seed: int, p0, plant: dict | None, plant_randomise: dict | None):
    """The seal_sim ``Simulator`` of shipped scenario ``scenario`` with this wind, seed, start position p0 (3,) [m]
    and plant overrides / per-seed ranges (``closed_loop``); no time limit of its own (3600 s)."""
    from seal_sim.core.scenario import load_scenario, scenario_path
    from seal_sim.core.simulator import Simulator

    over = {"wind.mean": [float(x) for x in wind], "wind.sigma2": float(sigma2), "seed": int(seed),
            "start.position": [float(x) for x in p0], "time_limit": 3600.0}
    if plant:
        over["plant_overrides"] = dict(plant)
    if plant_randomise:
        over["plant_randomise"] = dict(plant_randomise)
    return Simulator(load_scenario(scenario_path(scenario), overrides=over))


def _buffers(K: int) -> dict:
    """The per-tick arrays ``closed_loop`` fills (K ticks; zeros where ``record`` is off) and ``diverged``."""
    out = {k: np.zeros((K, 3)) for k in ("p", "p_ref", "force_true", "force_hat")}
    out["t"] = np.zeros(K)
    out["solve_ms"] = np.zeros(K)
    out["solve_cpu_ms"] = np.zeros(K)
    out["diverged"] = None
    return out


def _count_solve(out: dict, k: int, status: dict, st: dict, timer) -> None:
    """Tick k's solve statistics ``st`` (the tracker's ``last_stats``): times into ``out``, status counted."""
    out["solve_ms"][k] = st["solve_ms"]
    out["solve_cpu_ms"][k] = st.get("solve_cpu_ms", np.nan)
    if timer is not None:
        timer(st["solve_ms"])
    status[st["status"]] = status.get(st["status"], 0) + 1


def _record_tick(out: dict, k: int, sim, traj: Trajectory, d, vp) -> None:
    """Tick k after the plant step: time, true and reference position, the estimate d (None: none) and the
    disturbance the nominal model misses."""
    ts = sim.true_state
    out["t"][k] = sim.t
    out["p"][k] = ts.p
    out["p_ref"][k] = traj.position(sim.t)
    if d is not None:
        out["force_hat"][k] = d.force
    out["force_true"][k] = _model_disturbance(sim, vp)


def _finish(out: dict, settle: float, status: dict, events) -> None:
    """Add the tracking error, its statistics after ``settle`` s (all ticks if none is that late), the
    solve-status counts and the simulator's events (without the scenario's own time limit)."""
    out["err"] = np.linalg.norm(out["p"] - out["p_ref"], axis=1)
    mask = out["t"] >= settle
    e = out["err"][mask] if np.any(mask) else out["err"]
    out["stats"] = {"avg_m": float(np.mean(e)), "min_m": float(np.min(e)), "max_m": float(np.max(e)),
                    "rmse_m": float(np.sqrt(np.mean(e**2)))}
    out["status"] = status
    out["events"] = [ev for ev in events if ev["type"] != "time_limit"]


def _model_disturbance(sim, vp):
    """What the nominal model misses at the true state: plant aero force + R D R^T v [N, world]."""
    try:
        Fa = np.asarray(sim.plant.aero_force, float)
    except Exception:  # noqa: BLE001 - optional diagnostics
        return np.full(3, np.nan)
    ts = sim.true_state
    R = ts.R
    return Fa + R @ np.diag(vp.drag) @ R.T @ ts.v


# --------------------------------------------------------------------------- experiment
def add_arguments(parser):
    parser.add_argument("--quick", action="store_true", help="CI-sized run: 1 seed, half a lap per condition")
    parser.add_argument("--seeds", type=int, default=3, help="seeds per condition")
    parser.add_argument("--laps", type=float, default=2.0, help="laps of the figure-eight at top speed")
    parser.add_argument("--winds", type=float, nargs="+", default=list(WINDS), help="mean wind speeds [m/s] along +y")
    parser.add_argument("--sigma2", type=float, default=1.0, help="turbulence variance [m^2/s^2]")
    parser.add_argument("--vmax", type=float, default=2.5, help="top reference speed [m/s]")
    parser.add_argument("--out", type=str, default="runs/ablation", help="output folder (JSON, PNG, per-run cache)")
    parser.add_argument("--fresh", dest="resume", action="store_false",
                        help="ignore finished runs cached in OUT/runs (default: resume an interrupted experiment)")


def run(quick: bool = False, seeds: int = 3, laps: float = 2.0, winds=WINDS, sigma2: float = 1.0, vmax: float = 2.5,
        out: str = "runs/ablation", plot: bool = True, resume: bool = True) -> dict:
    if quick:
        seeds, laps = 1, min(laps, 0.5)
    winds = [float(w) for w in winds]
    outdir = Path(out)
    outdir.mkdir(parents=True, exist_ok=True)
    rundir = outdir / "runs"
    rundir.mkdir(exist_ok=True)
    ramp = 3.0
    traj = figure_eight(vmax=vmax, laps=laps, ramp=ramp)
    settle = ramp + 1.0
    from seal_controller.core.nmpc import Nmpc, load_nmpc_config

    nmpc = Nmpc(load_nmpc_config())
    conditions, pooled, xy = [], {}, {}
    n_runs = len(winds) * 2 * seeds
    i_run = 0
    tic = time.perf_counter()
    for wind in winds:
        cond = {"wind_mps": wind}
        for with_obs in (True, False):
            errs, fails = [], 0
            for seed in range(seeds):
                i_run += 1
                tag = f"w{wind:.2f}_{'obs' if with_obs else 'base'}_s{seed}_laps{laps:g}_v{vmax:g}_sig{sigma2:g}"
                err, p_xy, pref_xy, nfail, resumed = _flight(traj, wind, with_obs, seed, sigma2=sigma2, nmpc=nmpc,
                                                             settle=settle, cache=rundir / f"{tag}.npz", resume=resume)
                errs.append(err)
                fails += nfail
                if seed == 0:
                    xy[(wind, with_obs)] = (p_xy, pref_xy)
                print(f"[ablation {i_run}/{n_runs}] wind {wind:.1f} m/s {'with' if with_obs else 'without'} observer "
                      f"seed {seed}: avg {np.mean(err):.3f} m max {np.max(err):.3f} m "
                      f"({'resumed' if resumed else f'{time.perf_counter() - tic:.0f} s'})", file=sys.stderr, flush=True)
            e = np.concatenate(errs)
            cond["with_observer" if with_obs else "without_observer"] = {
                "avg_m": float(np.mean(e)), "min_m": float(np.min(e)), "max_m": float(np.max(e)),
                "fallback_ticks": int(fails)}
            pooled[(wind, with_obs)] = e
        cond["reduction_pct"] = 100.0 * (1.0 - cond["with_observer"]["avg_m"] / cond["without_observer"]["avg_m"])
        conditions.append(cond)
    avg_red = float(np.mean([c["reduction_pct"] for c in conditions]))
    result = {"conditions": conditions, "avg_reduction_pct": avg_red,
              "reference": {"shape": "lemniscate of Gerono", "size_m": [8.0, 4.0], "altitude_m": 2.0, "vmax_mps": vmax,
                            "laps": laps}, "sigma2": sigma2, "seeds": seeds}
    _print_table(conditions, avg_red)
    (outdir / "ablation.json").write_text(json.dumps(result, indent=2))
    if plot:
        result["plots"] = _plots(outdir, winds, xy, pooled)
    return result


def _flight(traj: Trajectory, wind: float, with_obs: bool, seed: int, *, sigma2: float, nmpc, settle: float,
            cache: Path, resume: bool):
    """One ablation flight (wind [m/s] along +y), or with ``resume`` its result cached in ``cache`` by an
    interrupted experiment with the same parameters. Returns ``(err after settle (K,) [m], p_xy (K, 2),
    pref_xy (K, 2), fallback ticks, resumed)``."""
    if resume and cache.is_file():
        z = np.load(cache)
        return z["err"], z["p_xy"], z["pref_xy"], int(z["fails"]), True
    r = closed_loop(traj, wind=(0.0, wind, 0.0), sigma2=sigma2, seed=seed, with_observer=with_obs, nmpc=nmpc,
                    settle=settle)
    err = r["err"][r["t"] >= settle]
    p_xy, pref_xy = r["p"][:, :2], r["p_ref"][:, :2]
    nfail = sum(v for k, v in r["status"].items() if k != "ok")
    np.savez(cache, err=err, p_xy=p_xy, pref_xy=pref_xy, fails=nfail)
    return err, p_xy, pref_xy, nfail, False


def _print_table(conditions, avg_red):
    print(f"{'wind m/s':>8} | {'with observer  min/max/avg [m]':>32} | {'without observer  min/max/avg [m]':>34} | reduction")
    for c in conditions:
        w, wo = c["with_observer"], c["without_observer"]
        print(f"{c['wind_mps']:8.1f} | {w['min_m']:10.3f} {w['max_m']:10.3f} {w['avg_m']:10.3f} | "
              f"{wo['min_m']:11.3f} {wo['max_m']:11.3f} {wo['avg_m']:10.3f} | {c['reduction_pct']:8.1f} %")
    print(f"average reduction of the tracking error with the observer: {avg_red:.1f} % (paper: 22.9 %)")


def _plots(outdir: Path, winds, xy, pooled):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    wmax = max(winds)
    fig, axs = plt.subplots(1, 2, figsize=(11, 4.5), sharey=True)
    for ax, with_obs, title in ((axs[0], True, "(a) NMPC w/ the disturbance observer"),
                                (axs[1], False, "(b) NMPC w/o the disturbance observer")):
        p, pr = xy[(wmax, with_obs)]
        ax.plot(pr[:, 0], pr[:, 1], "k--", lw=1.2, label="reference")
        ax.plot(p[:, 0], p[:, 1], color="tab:green" if with_obs else "tab:purple", lw=1.0, label="flown")
        ax.set_title(title)
        ax.set_xlabel("x [m]")
        ax.set_aspect("equal")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right")
    axs[0].set_ylabel("y [m]")
    fig.suptitle(f"Quadrotor trajectory in the X-Y plane, mean wind {wmax:.1f} m/s (+y), variance 1 m^2/s^2")
    fig.tight_layout()
    f4 = outdir / "fig4_xy.png"
    fig.savefig(f4, dpi=120)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(7, 4.5))
    data, pos, colors = [], [], []
    for i, w in enumerate(winds):
        for j, with_obs in enumerate((True, False)):
            data.append(pooled[(w, with_obs)])
            pos.append(3 * i + j)
            colors.append("tab:green" if with_obs else "tab:purple")
    bp = ax.boxplot(data, positions=pos, widths=0.8, patch_artist=True, showfliers=False, whis=(0, 100))
    for patch, c in zip(bp["boxes"], colors):
        patch.set_facecolor(c)
        patch.set_alpha(0.6)
    for k, d in zip(pos, data):
        ax.plot(k, np.mean(d), "k^", ms=5)
    ax.set_xticks([3 * i + 0.5 for i in range(len(winds))])
    ax.set_xticklabels([f"{w:.1f} m/s" for w in winds])
    ax.set_ylabel("tracking error [m]")
    ax.set_title("Tracking error: green w/ observer, purple w/o\n(box quartiles, whiskers min/max, triangle mean)", fontsize=10)
    ax.grid(True, axis="y", alpha=0.3)
    fig.tight_layout()
    f5 = outdir / "fig5_box.png"
    fig.savefig(f5, dpi=120)
    plt.close(fig)
    return {"fig4": str(f4), "fig5": str(f5)}
