"""Tracking robustness over vehicle dynamics: SEAL NMPC (+ observer), NMPC without observer, SE3, on a grid of plants.

Reference (``robust_figure_eight``): the lemniscate of ``experiment_ablation.figure_eight`` scaled to
a 6 m x 3 m eight at 1.5 m altitude (``a = 3 m``), 2.0 m/s top speed (one lap 13.3 s), 3 s
smoothstep ramps, ``laps`` laps at top speed (1 by default, 19.3 s of flight); the errors count
after the ramp plus 1 s (4 s).

Wind: mean 0 / 3 / 5 / 6.5 m/s along +y, Gauss-Markov turbulence of variance 1 m^2/s^2 per axis
(tau 1 s); seeds 0, 1, 2 (turbulence realisation), the same for every controller and plant.

Plants (seal_sim ``plant_overrides``; the flight stack always keeps the nominal vehicle YAML):

* ``first_order``: the default plant (30 ms rate lag, 20 ms thrust lag);
* ``px4_r{40,100,150}_m{20,50}``: ``rate_loop: px4_pid`` with a rate response (first crossing of a
  rate step) of 40 / 100 / 150 ms and rotor lag 20 / 50 ms;
* around the PX4-default-like plant ``px4_r100_m50``: mass x0.8 / x1.2 (``mass_scale``), drag
  x0.5 / x2 (``drag_scale``, rotor and quadratic drag), hover-thrust error -10 % / +10 %
  (``hover_thrust_error``): one parameter at a time (13 plants in all; the full factorial grid
  would be 3 x 2 x 2 x 2 x 2 x 2 = 96 plants).

Controllers: ``seal`` (NMPC + GPIO observer), ``seal_no_observer`` (the same NMPC, ``F = 0``),
``se3`` (``seal_controller.core.se3``, no disturbance estimate). One cell = plant x wind; per
cell and controller the errors of the seeds are pooled: ``avg_m``, ``max_m`` (3-D position error
per 10 ms tick) and ``diverged`` (seeds that diverged: position error > 1 m, tilt > 80 deg or a
non-finite command / plant state; the run stops there).

Last stdout line (``--json``): ``{"cells", "seal": {"diverged", "avg_err_m_max_at_5",
"avg_err_m_at_0_max"}, "se3": {...}, "seal_no_observer": {...}, "seal_better_than_se3_windy_cells",
"windy_cells"}`` (``diverged`` counts cells with at least one diverged seed;
``avg_err_m_max_at_5`` is the largest cell average at 5 m/s, ``avg_err_m_at_0_max`` the largest at
0 m/s; a windy cell counts for SEAL when its average is below SE3's and it did not diverge).
Every flight is appended to ``<out>/robustness_runs.jsonl`` (a rerun with the same ``--out``
resumes); ``robustness.png`` is a heat map of the average error per cell and controller.
``--variation-seeds K`` flies the six mass/drag/hover variations with K seeds only (a stated
subset when the whole grid does not fit the time). ``--quick`` (CI): plants ``first_order`` and ``px4_r150_m50``, winds 0 and 5 m/s, 1 seed, a third
of a lap after 2 s ramps.
"""
from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from run_records import execute, load_records  # noqa: E402

WINDS = (0.0, 3.0, 5.0, 6.5)
CONTROLLERS = ("seal", "seal_no_observer", "se3")
BASE_PX4 = {"rate_loop": "px4_pid", "rate_response": 0.1, "motor_tau": 0.05}


def plant_grid() -> dict[str, dict]:
    """Plant name -> seal_sim plant overrides (module docstring)."""
    plants: dict[str, dict] = {"first_order": {}}
    for r in (40, 100, 150):
        for m in (20, 50):
            plants[f"px4_r{r}_m{m}"] = {"rate_loop": "px4_pid", "rate_response": r / 1000.0, "motor_tau": m / 1000.0}
    for key, vals in (("mass_scale", (0.8, 1.2)), ("drag_scale", (0.5, 2.0)), ("hover_thrust_error", (-0.1, 0.1))):
        for v in vals:
            plants[f"px4_r100_m50_{key}_{v:g}"] = {**BASE_PX4, key: v}
    return plants


QUICK_PLANTS = ("first_order", "px4_r150_m50")


def robust_figure_eight(laps: float = 1.0, ramp: float = 3.0):
    """The 6 m x 3 m eight at 1.5 m, 2 m/s top speed (module docstring)."""
    from experiment_ablation import figure_eight

    return figure_eight(a=3.0, vmax=2.0, laps=laps, ramp=ramp, center=(0.0, 0.0, 1.5))


_TRACKERS: dict = {}


def _tracker(name: str):
    """One controller object per process and kind (the NMPC's solver is built once)."""
    kind = "se3" if name == "se3" else "nmpc"
    if kind not in _TRACKERS:
        from seal_controller.core.config import load_controller_config
        from seal_controller.core.se3 import make_tracker
        from seal_msgs_py.vehicle import load_vehicle

        _TRACKERS[kind] = make_tracker(load_controller_config(overrides={"tracker": kind}), load_vehicle())
    return _TRACKERS[kind]


def divergence_check(traj):
    """``check(sim, cmd) -> reason | None``: position error > 1 m, tilt > 80 deg or a non-finite command."""
    cos80 = math.cos(math.radians(80.0))

    def check(sim, cmd):
        if not (math.isfinite(cmd.thrust) and np.all(np.isfinite(cmd.rates))):
            return "non-finite command"
        s = sim.true_state
        if float(np.linalg.norm(s.p - traj.position(sim.t))) > 1.0:
            return "position error > 1 m"
        if s.R[2, 2] < cos80:
            return "tilt > 80 deg"
        return None
    return check


def run_flight(spec: dict) -> dict:
    """One flight; ``spec`` = {plant, overrides, wind, controller, seed, laps, ramp}. Returns a JSON-able record."""
    sys.path.insert(0, str(HERE))
    from experiment_ablation import closed_loop

    traj = robust_figure_eight(spec["laps"], spec["ramp"])
    settle = spec["ramp"] + 1.0
    rec = {k: spec[k] for k in ("plant", "wind", "controller", "seed", "laps")}
    t0 = time.time()
    try:
        r = closed_loop(traj, wind=(0.0, spec["wind"], 0.0), sigma2=1.0, seed=spec["seed"],
                        with_observer=spec["controller"] == "seal", nmpc=_tracker(spec["controller"]), settle=settle,
                        plant=spec["overrides"], diverge=divergence_check(traj))
        div = r["diverged"]
        if r["events"] and div is None:
            div = {"t": float(r["events"][0]["t"]), "reason": r["events"][0]["type"]}
        e = r["err"][r["t"] >= settle]
        rec.update(avg_m=float(np.mean(e)) if e.size else None, max_m=float(np.max(e)) if e.size else None,
                   diverged=div is not None, diverged_at=None if div is None else div["t"],
                   reason=None if div is None else div["reason"],
                   fallback_ticks=int(sum(v for k, v in r["status"].items() if k != "ok")))
    except (FloatingPointError, ValueError) as err:  # the plant state or a command became non-finite
        rec.update(avg_m=None, max_m=None, diverged=True, diverged_at=None, reason=f"non-finite: {err}"[:200],
                   fallback_ticks=0)
    rec["wall_s"] = round(time.time() - t0, 2)
    return rec


def _key(rec) -> tuple:
    return (rec["plant"], float(rec["wind"]), rec["controller"], int(rec["seed"]), float(rec["laps"]))


def cells(records: list[dict]) -> list[dict]:
    """Per (plant, wind, controller): pooled over the seeds (``avg_m`` is the mean of the seeds' averages)."""
    groups: dict[tuple, list[dict]] = {}
    for r in records:
        groups.setdefault((r["plant"], float(r["wind"]), r["controller"]), []).append(r)
    out = []
    for (plant, wind, ctrl), rs in groups.items():
        avgs = [r["avg_m"] for r in rs if r["avg_m"] is not None]
        maxs = [r["max_m"] for r in rs if r["max_m"] is not None]
        out.append({"plant": plant, "wind": wind, "controller": ctrl, "seeds": len(rs),
                    "diverged": sum(bool(r["diverged"]) for r in rs),
                    "avg_m": float(np.mean(avgs)) if avgs else None, "max_m": float(np.max(maxs)) if maxs else None})
    return out


def summarize(cell_list: list[dict], winds) -> dict:
    """The summary object of the experiment (keys: module docstring)."""
    by = {(c["plant"], c["wind"], c["controller"]): c for c in cell_list}
    pw = sorted({(c["plant"], c["wind"]) for c in cell_list})
    res: dict = {"cells": len(pw)}

    def worst(ctrl, wind):
        vals = [by[(p, w, ctrl)] for p, w in pw if w == wind and (p, w, ctrl) in by]
        if not vals:
            return None
        if any(c["diverged"] or c["avg_m"] is None for c in vals):
            return float("inf")
        return max(c["avg_m"] for c in vals)

    for ctrl in ("seal", "se3", "seal_no_observer"):
        res[ctrl] = {"diverged": sum(1 for p, w in pw if (p, w, ctrl) in by and by[(p, w, ctrl)]["diverged"] > 0),
                     "avg_err_m_max_at_5": worst(ctrl, 5.0), "avg_err_m_at_0_max": worst(ctrl, 0.0)}
    windy = [(p, w) for p, w in pw if w > 0.0 and (p, w, "seal") in by and (p, w, "se3") in by]
    better = 0
    for p, w in windy:
        s, e = by[(p, w, "seal")], by[(p, w, "se3")]
        if s["diverged"] == 0 and s["avg_m"] is not None and (e["diverged"] > 0 or e["avg_m"] is None or s["avg_m"] < e["avg_m"]):
            better += 1
    res["seal_better_than_se3_windy_cells"] = better
    res["windy_cells"] = len(windy)
    return res


def _json_safe(x):
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    return x


def print_table(cell_list: list[dict], plants, winds, out=sys.stdout):
    by = {(c["plant"], c["wind"], c["controller"]): c for c in cell_list}
    head = " | ".join(f"{w:>4.1f} m/s seal / no-obs / se3" for w in winds)
    print(f"{'plant':<34} | {head}", file=out)
    for p in plants:
        row = []
        for w in winds:
            vals = []
            for ctrl in CONTROLLERS:
                c = by.get((p, w, ctrl))
                vals.append("  -  " if c is None else ("DIV" if c["diverged"] else f"{c['avg_m']:.3f}"))
            row.append(" / ".join(f"{v:>5}" for v in vals).rjust(27))
        print(f"{p:<34} | " + " | ".join(row), file=out)


def plot_heatmap(cell_list: list[dict], plants, winds, path: Path) -> str:
    """Heat map of the average error [m] (log colour scale) per cell, one panel per controller; X = diverged."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm

    by = {(c["plant"], c["wind"], c["controller"]): c for c in cell_list}
    fig, axs = plt.subplots(1, len(CONTROLLERS), figsize=(4.2 * len(CONTROLLERS) + 1.5, 0.42 * len(plants) + 2.0),
                            sharey=True)
    norm = LogNorm(vmin=0.005, vmax=0.5)
    for ax, ctrl in zip(axs, CONTROLLERS):
        M = np.full((len(plants), len(winds)), np.nan)
        for i, p in enumerate(plants):
            for j, w in enumerate(winds):
                c = by.get((p, w, ctrl))
                if c is not None and c["avg_m"] is not None:
                    M[i, j] = max(c["avg_m"], 1e-4)
        im = ax.imshow(M, norm=norm, cmap="viridis", aspect="auto")
        for i, p in enumerate(plants):
            for j, w in enumerate(winds):
                c = by.get((p, w, ctrl))
                if c is None:
                    continue
                txt = "X" if c["diverged"] else f"{c['avg_m'] * 100:.1f}"
                ax.text(j, i, txt, ha="center", va="center", fontsize=7, color="red" if c["diverged"] else "white")
        ax.set_xticks(range(len(winds)))
        ax.set_xticklabels([f"{w:g}" for w in winds])
        ax.set_xlabel("mean wind along +y [m/s]")
        ax.set_title(ctrl.replace("_", " "))
    axs[0].set_yticks(range(len(plants)))
    axs[0].set_yticklabels(plants, fontsize=8)
    fig.colorbar(im, ax=axs, shrink=0.8, label="average tracking error [m] (cell text: cm; X = diverged)")
    fig.suptitle("Figure-eight tracking over plants and wind (sigma^2 = 1 m^2/s^2)", fontsize=10)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return str(path)


def run(quick: bool = False, jobs: int = 1, seeds: int = 3, laps: float = 1.0, winds=WINDS, plants: str | None = None,
        out: str = "runs/robustness", no_plot: bool = False, variation_seeds: int | None = None) -> dict:
    """Run (or resume) the grid; returns the summary (keys of the module docstring)."""
    grid = plant_grid()
    ramp = 3.0
    if quick:
        names, winds, seeds, laps, ramp = list(QUICK_PLANTS), (0.0, 5.0), 1, 1.0 / 3.0, 2.0
    else:
        names = list(grid) if not plants else [p.strip() for p in plants.split(",") if p.strip()]
    unknown = [p for p in names if p not in grid]
    if unknown:
        raise ValueError(f"unknown plant(s) {unknown} (known: {', '.join(grid)})")
    winds = tuple(float(w) for w in winds)
    outp = Path(out)
    outp.mkdir(parents=True, exist_ok=True)
    jsonl = outp / "robustness_runs.jsonl"
    done = load_records(jsonl, _key)
    def n_seeds(p):  # the one-at-a-time mass/drag/hover variations may fly fewer seeds (a stated subset)
        return seeds if variation_seeds is None or not p.startswith("px4_r100_m50_") else variation_seeds

    specs = [{"plant": p, "overrides": grid[p], "wind": w, "controller": c, "seed": s, "laps": float(laps), "ramp": ramp}
             for p in names for w in winds for s in range(n_seeds(p)) for c in CONTROLLERS]
    todo = [s for s in specs if _key(s) not in done]
    n_total, n_done = len(specs), len(specs) - len(todo)
    print(f"[robustness] {n_total} flights ({len(names)} plants x {len(winds)} winds x {seeds} seeds"
          f"{'' if variation_seeds is None else f' ({variation_seeds} for the variations)'} x "
          f"{len(CONTROLLERS)} controllers), {n_done} already in {jsonl}, jobs={jobs}", file=sys.stderr, flush=True)
    t0 = time.time()
    with open(jsonl, "a") as f:
        for rec in execute(run_flight, todo, jobs):
            f.write(json.dumps(rec) + "\n")
            f.flush()
            done[_key(rec)] = rec
            n_done += 1
            state = "DIVERGED " + str(rec["reason"]) if rec["diverged"] else f"avg {rec['avg_m']:.3f} m"
            print(f"[robustness {n_done}/{n_total}] {rec['plant']} wind {rec['wind']:.1f} {rec['controller']} seed "
                  f"{rec['seed']}: {state} ({time.time() - t0:.0f} s)", file=sys.stderr, flush=True)
    cell_list = cells([done[_key(s)] for s in specs])
    summary = summarize(cell_list, winds)
    print_table(cell_list, names, winds)
    (outp / "robustness.json").write_text(json.dumps({"summary": _json_safe(summary), "cells": cell_list,
                                                      "plants": {p: grid[p] for p in names}, "winds": list(winds),
                                                      "seeds": seeds, "variation_seeds": variation_seeds, "laps": laps},
                                                     indent=2))
    if not no_plot:
        try:
            summary_plot = plot_heatmap(cell_list, names, winds, outp / "robustness.png")
            print(f"plot: {summary_plot}")
        except Exception as e:  # noqa: BLE001 - the numbers stand without the picture
            print(f"[robustness] plot failed: {e}", file=sys.stderr)
    return _json_safe(summary)


def add_arguments(p):
    p.add_argument("--quick", action="store_true", help="CI-sized: 2 plants, winds 0 and 5 m/s, 1 seed, a third of a lap")
    p.add_argument("--jobs", type=int, default=1, help="parallel processes")
    p.add_argument("--seeds", type=int, default=3, help="turbulence seeds per cell")
    p.add_argument("--laps", type=float, default=1.0, help="laps of the figure-eight at top speed")
    p.add_argument("--winds", type=float, nargs="+", default=list(WINDS), help="mean wind speeds along +y [m/s]")
    p.add_argument("--plants", default=None, help="comma-separated subset of the plant grid (default: all 13)")
    p.add_argument("--variation-seeds", type=int, default=None,
                   help="seeds of the mass/drag/hover-thrust variation plants (default: --seeds)")
    p.add_argument("--out", default="runs/robustness", help="folder for the JSONL, JSON and heat map")
    p.add_argument("--no-plot", action="store_true")
