"""Planning comparison (paper Table I): SEAL vs two fixed-clearance baselines in wind, on a PX4-like plant.

Three methods fly the same trials (same map, same wind realisation, same noise):

* ``seal``: the FRS planner (clearance from the reachable set of the tracking error under the
  estimated disturbance) + the NMPC + the GPIO observer;
* ``paper_baseline``: fixed clearance ``r_ego + d_s`` (the rule EGO-Planner-v2 uses; the same
  planner with ``frs: false``, EGO-Planner-v2 itself is C++/ROS 1 and not run) + the geometric
  SE(3) tracker without any disturbance estimate (``tracker: se3``), a conventional position
  controller;
* ``fixed_clearance_nmpc``: the ablation, fixed clearance + the NMPC + the observer (the set-up
  the paper's text describes for its baseline: both planners flew with the NMPC and the observer).

Plant: seal_sim ``rate_loop: px4_pid`` (PX4-style body-rate PID + mixer + rotor saturation)
with a 100 ms rate response and 50 ms rotor lag, the centre plant of ``seal_experiment.py
robustness`` (``BASE_PX4`` there); the flight stack keeps its nominal vehicle model.

Set-up (fixed from first principles, not tuned toward the paper's numbers): the
``forest_wind`` scenario of seal_sim (30 m x 16 m, seeded random boxes and cylinders, start
and goal 27 m apart, 60 s limit), a wind field over the whole map along +y with mean 3.5,
5 and 6.5 m/s and per-axis turbulence variance 1 m^2/s^2 (Gauss-Markov, tau 1 s). Trial i
of every condition uses map seed 100 + i and run seed i (turbulence, odometry noise), so
all methods meet the same maps and the same wind realisations. Success = goal reached
without collision within the time limit; a timeout is a run that neither collided nor
arrived. Per method and condition: success / collision rate, flight time and average speed
(path length / flight time) over the successful trials, 5th percentile of the per-trial
minimum clearance, mean tracking error, mean ``frs_coverage`` (for the fixed-clearance methods
the planner's radius is the bare ``r_ego``, so any tracking error counts as uncovered) and
``zero_bound_plans``: planner runs after the observer settled that got an all-zero
disturbance bound (``scripts/closed_loop.py``; null for ``paper_baseline``, which has no
observer).

Each finished trial is appended to ``<out>/planning_trials.jsonl``; a rerun with the same
``--out`` skips the trials already there (resume after an interruption; records of another
plant or of unknown methods are ignored). ``--methods M ...`` flies only those methods (the others
are reported from the trials already in ``--out``). ``--jobs N`` runs trials in N processes; ``--backend
ray [--address ADDR]`` runs them as Ray tasks (Ray is an optional extra: ``pip install
'ray[default]'``). ``--quick`` (CI): 2 trials at 6.5 m/s. Prints the table; ``--json`` prints
the summary object last; writes ``planning.json`` and ``planning.png`` (success bars + one
6.5 m/s flight of SEAL and of the paper baseline in XY, like the paper's Fig. 7).
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

WINDS = (3.5, 5.0, 6.5)
#: method -> closed_loop.fly options (planner seal = FRS on, baseline = fixed clearance r_ego + d_s)
METHODS = {
    "seal": {"planner": "seal", "tracker": "nmpc", "use_observer": True},
    "paper_baseline": {"planner": "baseline", "tracker": "se3", "use_observer": False},
    "fixed_clearance_nmpc": {"planner": "baseline", "tracker": "nmpc", "use_observer": True},
}
LABELS = {"seal": "SEAL (FRS + NMPC + observer)", "paper_baseline": "fixed clearance + SE3 (paper kind)",
          "fixed_clearance_nmpc": "fixed clearance + NMPC + observer"}
PLANT_NAME = "px4_r100_m50"
TRIAL_KEYS = ("success", "collision", "reached_goal", "time_s", "min_clearance_m", "tracking_err_avg_m", "frs_coverage",
              "replans", "path_length_m", "plans_after_settled", "zero_bound_plans", "reason")


def plant_overrides() -> dict:
    """seal_sim plant fields of the comparison: the robustness experiment's centre px4_pid plant."""
    from experiment_robustness import BASE_PX4

    return dict(BASE_PX4)


def trial_overrides(wind: float, sigma2: float, i: int) -> dict:
    return {"wind.mean": [0.0, float(wind), 0.0], "wind.sigma2": float(sigma2), "obstacles.random.seed": 100 + i,
            "plant_overrides": plant_overrides()}


def run_trial(spec: dict) -> dict:
    """One flight; ``spec`` = {scenario, wind, sigma2, method, trial}. Returns a JSON-able record."""
    sys.path.insert(0, str(HERE))
    import closed_loop

    r = closed_loop.fly(spec["scenario"], seed=spec["trial"], overrides=trial_overrides(spec["wind"], spec["sigma2"], spec["trial"]),
                        **METHODS[spec["method"]])
    rec = {k: spec[k] for k in ("scenario", "plant", "wind", "sigma2", "method", "trial")}
    rec.update({k: r[k] for k in TRIAL_KEYS})
    rec["timeout"] = not r["collision"] and not r["reached_goal"]
    rec["wall_s"] = r["wall_s"]
    rec["plan_ms_p99"] = r["plan_ms_p99"]
    return rec


def _key(rec) -> tuple:
    return (rec["scenario"], rec["plant"], float(rec["wind"]), float(rec["sigma2"]), rec["method"], int(rec["trial"]))


def load_done(path: Path) -> dict:
    """{key: record} of the trials in ``path`` (a line cut by an interruption, or a record of another
    plant or of an earlier method set, is left out: that trial runs again)."""
    from run_records import load_records

    return load_records(path, _key)


def _execute(specs, jobs: int, backend: str, address: str | None):
    """Yield trial records as they finish."""
    if backend == "ray":
        try:
            import ray
        except ImportError:
            raise RuntimeError("--backend ray needs Ray: pip install 'ray[default]'") from None
        started_here = not ray.is_initialized()
        if started_here:
            ray.init(address=address, num_cpus=None if address else max(jobs, 1), include_dashboard=False,
                     runtime_env={"env_vars": {"PYTHONPATH": str(HERE)}} if address is None else None,
                     ignore_reinit_error=True)
        remote = ray.remote(run_trial)
        pending = [remote.remote(s) for s in specs]
        try:
            while pending:
                ready, pending = ray.wait(pending, num_returns=1)
                yield ray.get(ready[0])
        finally:
            if started_here:
                ray.shutdown()
    else:
        from run_records import execute

        yield from execute(run_trial, specs, jobs)


def _method_stats(rs: list[dict]) -> dict:
    n = len(rs)
    ok = [r for r in rs if r["success"]]
    clear = [r["min_clearance_m"] for r in rs if r["min_clearance_m"] is not None]
    trk = [r["tracking_err_avg_m"] for r in rs if r["tracking_err_avg_m"] is not None]
    cov = [r["frs_coverage"] for r in rs if r["frs_coverage"] is not None]
    zb = [r["zero_bound_plans"] for r in rs if r.get("zero_bound_plans") is not None]
    return {
        "trials": n,
        "success_rate": (len(ok) / n) if n else None,
        "collision_rate": (sum(r["collision"] for r in rs) / n) if n else None,
        "collisions": sum(r["collision"] for r in rs),
        "timeouts": sum(r["timeout"] for r in rs),
        "time_s_avg": float(np.mean([r["time_s"] for r in ok])) if ok else None,
        "speed_mps_avg": float(np.mean([r["path_length_m"] / r["time_s"] for r in ok])) if ok else None,
        "min_clearance_m_p5": float(np.percentile(clear, 5)) if clear else None,
        "tracking_err_avg_m": float(np.mean(trk)) if trk else None,
        "frs_coverage": float(np.mean(cov)) if cov else None,
        "zero_bound_plans": int(sum(zb)) if zb else None,
        "plans_after_settled": int(sum(r["plans_after_settled"] for r in rs if r.get("plans_after_settled") is not None))
        if zb else None,
    }


def aggregate(records: list[dict], winds, sigma2: float, trials: int) -> dict:
    conds = []
    for w in winds:
        c = {"wind_mps": float(w), "sigma2": float(sigma2)}
        for m in METHODS:
            c[m] = _method_stats([r for r in records if float(r["wind"]) == float(w) and r["method"] == m])
        conds.append(c)
    return {"trials_per_condition": trials, "scenario": records[0]["scenario"] if records else None,
            "plant": {"name": PLANT_NAME, **plant_overrides()},
            "methods": {m: LABELS[m] for m in METHODS},
            "baseline_note": "fixed clearance = the same planner with the FRS off (r_ego + d_s, the EGO-Planner-v2 rule; "
            "EGO-Planner-v2 itself is C++/ROS 1 and not run here)", "conditions": conds}


def print_table(summary: dict):
    p = summary["plant"]
    print(f"\nPlanning comparison (paper Table I columns), plant {p['name']} (rate_loop {p['rate_loop']}, rate response "
          f"{p['rate_response'] * 1e3:.0f} ms, rotor lag {p['motor_tau'] * 1e3:.0f} ms), {summary['trials_per_condition']} trials")
    print(f"{'wind m/s':>8} {'method':>20} {'n':>3} {'succ':>5} {'coll':>5} {'tout':>4} {'time s':>6} {'speed':>5} "
          f"{'clear p5 m':>10} {'track m':>7} {'FRS cov':>7} {'zero-b':>6}")
    f = lambda v, spec: format("n/a", ">" + spec.split(".")[0].rstrip("d")) if v is None else format(v, spec)  # noqa: E731
    for c in summary["conditions"]:
        for m in METHODS:
            r = c[m]
            print(f"{c['wind_mps']:>8.1f} {m:>20} {r['trials']:>3} {f(r['success_rate'], '5.2f')} {f(r['collision_rate'], '5.2f')} "
                  f"{r['timeouts']:>4} {f(r['time_s_avg'], '6.1f')} {f(r['speed_mps_avg'], '5.2f')} "
                  f"{f(r['min_clearance_m_p5'], '10.3f')} {f(r['tracking_err_avg_m'], '7.3f')} {f(r['frs_coverage'], '7.2f')} "
                  f"{f(r['zero_bound_plans'], '6d')}")


def plot(summary: dict, out: Path, scenario: str, sigma2: float, wind_plot: float):
    import matplotlib

    matplotlib.use("Agg")
    import closed_loop
    import flight_report
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(17, 5), gridspec_kw={"width_ratios": [1, 1.4, 1.4]})
    winds = [c["wind_mps"] for c in summary["conditions"]]
    x = np.arange(len(winds))
    for j, m in enumerate(METHODS):
        vals = [c[m]["success_rate"] or 0.0 for c in summary["conditions"]]
        axes[0].bar(x + (j - 1) * 0.27, vals, 0.27, label=LABELS[m])
    axes[0].set_xticks(x, [f"{w:g} m/s" for w in winds])
    axes[0].set_ylim(0, 1.05)
    axes[0].set_ylabel("success rate")
    axes[0].legend(fontsize=7, loc="lower left")
    axes[0].set_title(f"success, sigma^2 = {sigma2:g} m^2/s^2")
    for ax, m in zip(axes[1:], ("seal", "paper_baseline")):
        r = closed_loop.fly(scenario, seed=0, overrides=trial_overrides(wind_plot, sigma2, 0), keep_trace=True, **METHODS[m])
        path = out / f"_flight_{m}.png"
        flight_report.plot_flight(path, r["scenario"], list(zip(r["trace"]["t"], r["trace"]["p"])), r["trajectories"][-1:],
                                  {}, r["events"])
        img = plt.imread(path)
        path.unlink()
        ax.imshow(img)
        ax.axis("off")
        ax.set_title(f"{m}: {wind_plot:g} m/s, trial 0: {'success' if r['success'] else 'FAILED'}")
    fig.tight_layout()
    fig.savefig(out / "planning.png", dpi=110)
    plt.close(fig)


def run(trials: int = 30, winds=WINDS, sigma2: float = 1.0, scenario: str = "forest_wind", out: str = "runs/planning",
        jobs: int = 1, backend: str = "local", address: str | None = None, quick: bool = False, no_plot: bool = False,
        methods=tuple(METHODS)) -> dict:
    """Run (or resume) the comparison; returns the summary (keys: module docstring)."""
    if quick:
        trials, winds = min(trials, 2), (6.5,)
    winds = tuple(float(w) for w in winds)
    methods = tuple(methods)
    if not methods or any(m not in METHODS for m in methods):
        raise ValueError(f"methods must be a non-empty subset of {list(METHODS)}, got {list(methods)}")
    if backend not in ("local", "ray"):
        raise ValueError("backend must be 'local' or 'ray'")
    outp = Path(out)
    outp.mkdir(parents=True, exist_ok=True)
    jsonl = outp / "planning_trials.jsonl"
    done = load_done(jsonl)
    specs = [{"scenario": scenario, "plant": PLANT_NAME, "wind": w, "sigma2": float(sigma2), "method": m, "trial": i}
             for w in winds for i in range(trials) for m in METHODS if m in methods]
    todo = [s for s in specs if _key(s) not in done]
    t0 = time.time()
    n_total, n_done = len(specs), len(specs) - len(todo)
    print(f"[planning] {n_total} trials, {n_done} already in {jsonl}, {len(todo)} to run "
          f"({backend}, jobs={jobs})", file=sys.stderr, flush=True)
    with open(jsonl, "a") as f:
        for rec in _execute(todo, jobs, backend, address):
            f.write(json.dumps(rec) + "\n")
            f.flush()
            done[_key(rec)] = rec
            n_done += 1
            el = time.time() - t0
            bar = "#" * int(30 * n_done / n_total)
            print(f"\r[planning] [{bar:<30}] {n_done}/{n_total}  {rec['method']:>20} wind {rec['wind']:.1f} trial {rec['trial']:>2}: "
                  f"{'ok ' if rec['success'] else 'FAIL'}  {el:.0f} s", end="", file=sys.stderr, flush=True)
    print(file=sys.stderr)
    every = [{**s, "method": m} for s in specs if s["method"] == methods[0] for m in METHODS]
    records = [done[_key(s)] for s in every if _key(s) in done]
    summary = aggregate(records, winds, sigma2, trials)
    (outp / "planning.json").write_text(json.dumps(summary, indent=2))
    print_table(summary)
    if not no_plot:
        try:
            plot(summary, outp, scenario, sigma2, max(winds))
            print(f"plot: {outp / 'planning.png'}")
        except Exception as e:  # noqa: BLE001 - the numbers stand without the picture
            print(f"[planning] plot failed: {e}", file=sys.stderr)
    return summary


def add_arguments(p):
    p.add_argument("--trials", type=int, default=30, help="trials per condition and method")
    p.add_argument("--winds", type=float, nargs="+", default=list(WINDS), help="mean wind speeds along +y [m/s]")
    p.add_argument("--sigma2", type=float, default=1.0, help="turbulence variance per axis [m^2/s^2]")
    p.add_argument("--scenario", default="forest_wind")
    p.add_argument("--out", default="runs/planning", help="folder for the JSONL, JSON and plot")
    p.add_argument("--jobs", type=int, default=1, help="parallel processes")
    p.add_argument("--backend", choices=("local", "ray"), default="local")
    p.add_argument("--address", default=None, help="Ray cluster address (with --backend ray)")
    p.add_argument("--quick", action="store_true", help="CI-sized: 2 trials at 6.5 m/s")
    p.add_argument("--no-plot", action="store_true")
    p.add_argument("--methods", nargs="+", choices=tuple(METHODS), default=list(METHODS),
                   help="fly only these methods (the others are reported from the trials already in --out, if any)")
