"""Scenario suite: every scene of ``seal_sim/config/scenarios/suite/`` x SEAL / baseline x seeds, headless.

``seal_experiment.py suite [--quick] [--jobs N] [--seeds K] [--out DIR] [--scenes a,b] [--no-plot] [--json]``

Each scene is a family of hard cases (long wall, U-trap, narrow slots at the clearance limit in
calm air and in strong wind, a dense forest with Dryden gusts, crossing / head-on / overtaking
movers, a multi-goal zig-zag, a fly-over, a goal near a wall in wind, an unreachable goal, a goal
outside the map); ``suite/expected.yaml`` says what each must give, for both planners and every
seed:

* ``success``: every goal reached without collision;
* ``fail_clean``: no collision, the episode ended by the planner's ``reason`` (``no_path``)
  within ``max_time_s`` of simulated time;
* ``load_error``: the scenario file is rejected with a ``ValueError`` before anything flies.

Every run is ``closed_loop.fly`` (lockstep, deterministic budgets: the same result on any
machine) with run seed ``0 .. seeds-1`` (turbulence and odometry noise). Per run: outcome,
``as_expected``, success, collision, time_s, min_clearance_m, replans, frs_coverage, reason.
Records are appended to ``<out>/suite_runs.jsonl`` (a rerun with the same ``--out`` skips the
runs already there); ``<out>/suite.json`` holds the summary and the records, ``<out>/suite.png``
an overview (one XY map per scene, both planners' flights of seed 0, the outcome in the title).
``--quick``: seed 0 only (CI). The last stdout line with ``--json``:

``{"scenes", "runs", "as_expected", "collisions", "seal_success_feasible", "baseline_success_feasible",
"seal_time_ratio_to_baseline_p50"}``: collisions over all runs; ``*_success_feasible`` the success
rate of that planner on the scenes expected to succeed; the time ratio is the median over
(scene, seed) pairs where both planners succeeded of SEAL's flight time over the baseline's.
The baseline is the same planner with the FRS off (fixed clearance), standing in for
EGO-Planner-v2.
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
SUITE_DIR = HERE.parent / "seal_sim" / "config" / "scenarios" / "suite"
METHODS = ("seal", "baseline")
OUTCOMES = ("success", "fail_clean", "load_error")
RUN_KEYS = ("success", "collision", "time_s", "min_clearance_m", "replans", "frs_coverage", "reason", "tracking_err_avg_m")


def load_expected(suite_dir: Path = SUITE_DIR) -> dict:
    """``{scene: {"expect", "reason"?, "max_time_s"?}}`` from ``expected.yaml``; every scene file needs an entry."""
    import yaml

    exp = yaml.safe_load((suite_dir / "expected.yaml").read_text())
    files = {p.stem for p in suite_dir.glob("*.yaml")} - {"expected"}
    if set(exp) != files:
        raise ValueError(f"{suite_dir / 'expected.yaml'}: scenes {sorted(files ^ set(exp))} are in only one of the "
                         "expectation list and the folder")
    for name, e in exp.items():
        if e.get("expect") not in OUTCOMES:
            raise ValueError(f"{suite_dir / 'expected.yaml'}: {name}: expect must be one of {OUTCOMES}, got {e.get('expect')!r}")
    return exp


def classify(rec: dict, expect: dict) -> tuple[str, bool]:
    """(outcome, as_expected) of one run record."""
    if rec.get("load_error"):
        outcome = "load_error"
    elif rec["success"]:
        outcome = "success"
    elif rec["collision"]:
        outcome = "collision"
    elif rec["reason"] == "no_path":
        outcome = "fail_clean"
    else:
        outcome = "timeout" if rec["reason"].startswith("time_limit") else "failed"
    ok = outcome == expect["expect"]
    if ok and outcome == "fail_clean":
        ok = rec["reason"] == expect.get("reason", rec["reason"]) and rec["time_s"] <= expect.get("max_time_s", np.inf)
    return outcome, bool(ok)


def run_one(spec: dict) -> dict:
    """One run; ``spec`` = {scene, method, seed, expect}. Returns a JSON-able record."""
    sys.path.insert(0, str(HERE))
    import closed_loop

    rec = {k: spec[k] for k in ("scene", "method", "seed")}
    path = SUITE_DIR / f"{spec['scene']}.yaml"
    t0 = time.time()
    try:
        from seal_sim.core.scenario import load_scenario

        load_scenario(path)
    except ValueError as e:
        rec.update(load_error=str(e), success=False, collision=False, time_s=0.0, min_clearance_m=None, replans=0,
                   frs_coverage=None, reason="load_error", tracking_err_avg_m=None)
    else:
        r = closed_loop.fly(path, planner=spec["method"], seed=spec["seed"], keep_trace=spec["seed"] == 0)
        rec.update({k: r[k] for k in RUN_KEYS})
        if "trace" in r:  # seed 0 keeps a decimated XY path for the overview
            rec["path_xy"] = np.round(np.asarray(r["trace"]["p"]).reshape(-1, 3)[::10, :2], 2).tolist()
    rec["outcome"], rec["as_expected"] = classify(rec, spec["expect"])
    rec["expected"] = spec["expect"]["expect"]
    rec["wall_s"] = round(time.time() - t0, 2)
    return rec


def _key(rec) -> tuple:
    return rec["scene"], rec["method"], int(rec["seed"])


def _execute(specs, jobs: int):
    if jobs > 1:
        import concurrent.futures as cf
        import multiprocessing as mp

        with cf.ProcessPoolExecutor(max_workers=jobs, mp_context=mp.get_context("spawn")) as ex:
            for f in cf.as_completed([ex.submit(run_one, s) for s in specs]):
                yield f.result()
    else:
        for s in specs:
            yield run_one(s)


def summarize(records: list[dict], expected: dict) -> dict:
    feasible = {s for s, e in expected.items() if e["expect"] == "success"}

    def rate(method):
        rs = [r for r in records if r["method"] == method and r["scene"] in feasible]
        return round(sum(r["success"] for r in rs) / len(rs), 4) if rs else None

    by = {_key(r): r for r in records}
    ratios = [by[(s, "seal", sd)]["time_s"] / by[(s, "baseline", sd)]["time_s"]
              for (s, m, sd) in by if m == "seal" and (s, "baseline", sd) in by
              and by[(s, "seal", sd)]["success"] and by[(s, "baseline", sd)]["success"]]
    return {"scenes": len({r["scene"] for r in records}), "runs": len(records),
            "as_expected": sum(r["as_expected"] for r in records),
            "collisions": sum(bool(r["collision"]) for r in records),
            "seal_success_feasible": rate("seal"), "baseline_success_feasible": rate("baseline"),
            "seal_time_ratio_to_baseline_p50": round(float(np.median(ratios)), 4) if ratios else None}


def print_table(records: list[dict], expected: dict, out=sys.stdout):
    f = lambda v, spec: "   -" if v is None else format(v, spec)  # noqa: E731
    print(f"\n{'scene':<20} {'expected':<10} {'method':<8} {'ok':>5} {'outcome':<10} {'time s':>7} {'clear m':>7} "
          f"{'replans':>7} {'FRS cov':>7}  reason", file=out)
    for scene in expected:
        for m in METHODS:
            rs = sorted((r for r in records if r["scene"] == scene and r["method"] == m), key=lambda r: r["seed"])
            if not rs:
                continue
            ok = sum(r["as_expected"] for r in rs)
            outcomes = ",".join(sorted({r["outcome"] for r in rs}))
            times = [r["time_s"] for r in rs]
            clear = [r["min_clearance_m"] for r in rs if r["min_clearance_m"] is not None]
            cov = [r["frs_coverage"] for r in rs if r["frs_coverage"] is not None]
            reason = "; ".join(sorted({r["reason"] for r in rs}))
            print(f"{scene:<20} {expected[scene]['expect']:<10} {m:<8} {ok:>2}/{len(rs):<2} {outcomes:<10} "
                  f"{f(float(np.median(times)), '7.2f')} {f(min(clear) if clear else None, '7.3f')} "
                  f"{f(float(np.median([r['replans'] for r in rs])), '7.0f')} {f(float(np.mean(cov)) if cov else None, '7.2f')}"
                  f"  {reason[:60]}", file=out)


def plot_overview(records: list[dict], expected: dict, path: Path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, Rectangle
    from seal_sim.core.scenario import load_scenario

    scenes = list(expected)
    ncol = 4
    nrow = int(np.ceil(len(scenes) / ncol))
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, 2.6 * nrow), squeeze=False)
    by = {_key(r): r for r in records}
    colors = {"seal": "tab:green", "baseline": "tab:purple"}
    for ax, scene in zip(axes.ravel(), scenes):
        rs = [r for r in records if r["scene"] == scene]
        n_ok = sum(r["as_expected"] for r in rs)
        ax.set_title(f"{scene}: {n_ok}/{len(rs)} as expected ({expected[scene]['expect']})", fontsize=8,
                     color="k" if n_ok == len(rs) else "tab:red")
        ax.set_aspect("equal")
        ax.tick_params(labelsize=6)
        try:
            sc = load_scenario(SUITE_DIR / f"{scene}.yaml")
        except ValueError as e:
            ax.text(0.5, 0.5, "load error:\n" + str(e).split(": ", 1)[-1][:80], ha="center", va="center", fontsize=6,
                    wrap=True, transform=ax.transAxes)
            ax.set_xticks([])
            ax.set_yticks([])
            continue
        for b in sc.static_boxes:
            lo, hi = np.asarray(b.min, float), np.asarray(b.max, float)
            ax.add_patch(Rectangle(lo[:2], *(hi - lo)[:2], color="0.45" if lo[2] <= 0.0 and hi[2] >= 3.5 else "0.75"))
        for c in sc.static_cylinders:
            ax.add_patch(Circle(c.center, c.radius, color="0.45"))
        for mv in sc.obstacles.moving:
            w = np.asarray(mv.waypoints, float)
            ax.plot(w[:, 0], w[:, 1], "--", color="tab:red", lw=0.8)
        lo, hi = sc.bounds
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.plot(*sc.start.position[:2], "ko", ms=3)
        for g in sc.goals:
            ax.plot(g[0], g[1], "*", color="tab:orange", ms=7)
        for m in METHODS:
            r = by.get((scene, m, 0))
            if r and r.get("path_xy"):
                P = np.asarray(r["path_xy"])
                ax.plot(P[:, 0], P[:, 1], "-", color=colors[m], lw=1.1,
                        label=f"{m}: {r['outcome']} {r['time_s']:.1f} s")
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=6, loc="lower right")
    for ax in axes.ravel()[len(scenes):]:
        ax.axis("off")
    fig.suptitle("SEAL-py scenario suite (seed 0 flights; grey: full-height obstacles, light: low ones, red dashed: "
                 "mover routes)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def run(quick: bool = False, jobs: int = 1, seeds: int = 3, out: str = "runs/suite", scenes: str | None = None,
        no_plot: bool = False) -> dict:
    """Run (or resume) the suite; returns the summary (the keys of the module docstring)."""
    expected = load_expected()
    if scenes:
        names = [s.strip() for s in scenes.split(",") if s.strip()]
        unknown = sorted(set(names) - set(expected))
        if unknown:
            raise ValueError(f"unknown scenes {unknown}; the suite has {sorted(expected)}")
        expected = {k: expected[k] for k in names}
    n_seeds = 1 if quick else int(seeds)
    if n_seeds < 1:
        raise ValueError("seeds must be >= 1")
    outp = Path(out)
    outp.mkdir(parents=True, exist_ok=True)
    jsonl = outp / "suite_runs.jsonl"
    done = {}
    if jsonl.is_file():
        for line in jsonl.read_text().splitlines():
            try:
                rec = json.loads(line)
                done[_key(rec)] = rec
            except (json.JSONDecodeError, KeyError):
                continue  # a line cut by an interruption: that run goes again
    specs = [{"scene": s, "method": m, "seed": sd, "expect": expected[s]}
             for s in expected for sd in range(n_seeds) for m in METHODS]
    todo = [s for s in specs if _key(s) not in done]
    t0 = time.time()
    print(f"[suite] {len(specs)} runs ({len(expected)} scenes x {len(METHODS)} planners x {n_seeds} seeds), "
          f"{len(specs) - len(todo)} already in {jsonl}, jobs={jobs}", file=sys.stderr, flush=True)
    n = len(specs) - len(todo)
    with open(jsonl, "a") as f:
        for rec in _execute(todo, jobs):
            f.write(json.dumps(rec) + "\n")
            f.flush()
            done[_key(rec)] = rec
            n += 1
            print(f"[suite] {n}/{len(specs)} {rec['scene']:<20} {rec['method']:<8} seed {rec['seed']}: {rec['outcome']:<10} "
                  f"{'ok' if rec['as_expected'] else 'NOT AS EXPECTED'} ({rec['reason'][:50]}) {time.time() - t0:.0f} s",
                  file=sys.stderr, flush=True)
    records = [done[_key(s)] for s in specs]
    summary = summarize(records, expected)
    (outp / "suite.json").write_text(json.dumps({"summary": summary, "runs": [
        {k: v for k, v in r.items() if k != "path_xy"} for r in records]}, indent=1))
    print_table(records, expected)
    if not no_plot:
        try:
            plot_overview(records, expected, outp / "suite.png")
            print(f"plot: {outp / 'suite.png'}")
        except Exception as e:  # noqa: BLE001 - the numbers stand without the picture
            print(f"[suite] plot failed: {e}", file=sys.stderr)
    return summary


def add_arguments(p):
    p.add_argument("--quick", action="store_true", help="seed 0 only (CI)")
    p.add_argument("--jobs", type=int, default=1, help="parallel processes")
    p.add_argument("--seeds", type=int, default=3, help="run seeds 0 .. K-1 per scene and planner")
    p.add_argument("--out", default="runs/suite", help="folder for the JSONL, JSON and plot")
    p.add_argument("--scenes", default=None, help="comma-separated subset of scenes")
    p.add_argument("--no-plot", action="store_true")
