#!/usr/bin/env python3
"""Where the FRS loses coverage: per phase and per error term, on headless closed-loop flights.

``frs_coverage.py [--quick] [--cases NAME,...] [--seeds 0,1,2] [--variants NAME,...] [--jobs N] [--out F.json]
[--plot F.png] [--json]``

A control tick is *uncovered* when the true tracking error ``|p - p_ref|`` [m] is larger than
the error radius the planner assumed at that tick, ``d_q^k - r_ego`` (``frs_coverage`` of
``scripts/closed_loop.py``, whose definition this script reuses: nearest FRS sample ``k`` of the
trajectory in force).

Phases (an uncovered tick can be in several; ``other`` = in none):

* ``take_off``: the first plan of the flight is in force (planned at t = 0 from the hover, before
  the observer converged);
* ``switch_over``: within one FRS sample ``delta`` after the trajectory in force started;
* ``gust``: the observer's estimate is off by more than the bound the plan in force was made with
  on some axis, ``|F_true_i - F_hat_i| > b_bar_i`` (the FRS assumption ``|w_i| <= b_bar_i`` is
  violated: a gust, a wind zone, the observer still converging);
* ``saturation``: the commanded thrust or a body rate at its limit;
* ``degraded``: the plan in force is degraded (its FRS clearance did not fit, so its radius is capped
  where the path is narrow: the radius there is what fits, not the reachable set).

Terms: counterfactual flights of the same cases (same maps, wind and noise seeds) with one source
of error switched off; the coverage gained is that term's share:

* ``as_is``: the case as configured;
* ``oracle_disturbance``: controller and planner get the simulator's true disturbance force as
  ``F_hat`` (the observer's bound ``b_bar`` unchanged): removes the **observer error**;
* ``nmpc_lag_plant``: the plant's rate loop replaced by the first-order body-rate lag the NMPC
  models (``rate_time_constant``, thrust lag 20 ms): removes the **actuator lag** the NMPC does
  not know (PX4 rate PID, rotor lag);
* ``lag_free_plant``: body rates and thrust follow the command within 5 ms: the plant is (nearly)
  the 9-state model the FRS linearises; with ``nmpc_lag_plant`` this separates the rate lag the
  NMPC knows but a 9-state FRS would not;
* ``ideal``: oracle disturbance + lag-free plant + no measurement noise: what is left is
  **linearisation** (the LQR surrogate of the NMPC along the linearised model) and
  **discretisation**;
* ``noise``: odometry noise added (position 0.01 m, velocity 0.03 m/s, attitude 0.005 rad, rates
  0.02 rad/s per axis): the shipped scenes have none, so the **measurement noise** term is zero
  there by construction; this variant measures the sensitivity.

**Discretisation** is read off every flight without a counterfactual: the uncovered ticks that
would be covered with the larger of the two FRS samples that bracket the tick (instead of the
nearest one); of the others, those of a degraded plan are the **degraded cap** (a planning
decision, not an FRS error). The remaining uncovered ticks of the ``ideal`` flights split into
**initial set and latency** (at a plan's start: take-off or switch-over) and **linearisation**
(the rest: the LQR surrogate of the NMPC on the linearised model, in steady flight).

Cases (``CASES``): ``forest_wind`` on the px4_pid plant of Table I (100 ms rate response, 50 ms
rotor lag) at 3.5 / 5 / 6.5 m/s (map seed 100 + seed), the ``default`` scene, and the windy scenes
of the suite; ``--cases robust`` adds forest_wind at 6.5 m/s on each of the 13 plants of
``seal_experiment.py robustness`` (``robust_<plant>``). The oracle and the plant swap are done by wrapping the observer and simulator
classes ``closed_loop.fly`` builds (nothing in the flight stack changes).

JSON (last stdout line with ``--json``): ``{"cases": [{case, seed, variant, coverage, ticks,
uncovered, mean_radius_m, mean_plan_radius_m, phases {take_off, switch_over, gust, saturation,
degraded, other}, discretisation, degraded_cap, start_of_plan, steady, success}], "by_variant": {variant: {coverage, uncovered, ticks,
mean_radius_m, phases, discretisation, degraded_cap, start_of_plan, steady}}, "terms": {observer_error,
actuator_lag, rate_lag_9state, measurement_noise, discretisation, degraded_cap, initial_set_latency,
linearisation}}`` (fraction of
the ticks each term costs, pooled over the cases: the coverage gained when it is switched off, or
its share of the uncovered ticks; ``measurement_noise`` is the loss of the ``noise`` variant; a
term whose variants were not flown is null).
"""
from __future__ import annotations

import argparse
import contextlib
import json
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

SUITE = HERE.parent / "seal_sim" / "config" / "scenarios" / "suite"
PX4 = {"rate_loop": "px4_pid", "rate_response": 0.1, "motor_tau": 0.05}
#: case name -> (scenario, overrides builder (seed -> dict))
CASES = {
    **{f"forest_px4_{w:g}": ("forest_wind", (lambda s, w=w: {"wind.mean": [0.0, w, 0.0], "wind.sigma2": 1.0,
                                                              "obstacles.random.seed": 100 + s, "plant_overrides": PX4}))
       for w in (3.5, 5.0, 6.5)},
    "default": ("default", lambda s: {}),
    "default_px4": ("default", lambda s: {"plant_overrides": PX4}),
    **{f"suite_{n}": (str(SUITE / f"{n}.yaml"), lambda s: {}) for n in ("slot_wind", "forest_dryden", "goal_near_wall_wind")},
}


def _robust_cases() -> dict:
    """``robust_<plant>``: forest_wind at 6.5 m/s on each plant of ``seal_experiment.py robustness``."""
    from experiment_robustness import plant_grid

    return {f"robust_{n}": ("forest_wind", (lambda s, po=po: {"wind.mean": [0.0, 6.5, 0.0], "wind.sigma2": 1.0,
                                                               "obstacles.random.seed": 100 + s, "plant_overrides": po}))
            for n, po in plant_grid().items()}


CASES.update(_robust_cases())
#: the cases flown without --cases (the robustness plants are asked for by name or with --cases robust)
DEFAULT_CASES = tuple(c for c in CASES if not c.startswith("robust_"))
VARIANTS = ("as_is", "oracle_disturbance", "nmpc_lag_plant", "lag_free_plant", "ideal", "noise")
NOISE = {"position": 0.01, "velocity": 0.03, "attitude": 0.005, "rates": 0.02}
PHASES = ("take_off", "switch_over", "gust", "saturation", "degraded", "other")


def _merge(a: dict, b: dict) -> dict:
    out = dict(a)
    for k, v in b.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def variant_overrides(variant: str, base: dict, rate_time_constant: float) -> dict:
    """Scenario overrides of one variant on top of the case's ``base``."""
    po = dict(base.get("plant_overrides", {}))
    if variant in ("nmpc_lag_plant",):
        po = {**{k: v for k, v in po.items() if k not in PX4}, "rate_loop": "first_order",
              "rate_tau": rate_time_constant, "thrust_tau": 0.02}
    if variant in ("lag_free_plant", "ideal"):
        po = {**{k: v for k, v in po.items() if k not in PX4}, "rate_loop": "first_order", "rate_tau": 0.005,
              "thrust_tau": 0.005}
    if variant == "ideal":
        po["noise"] = {k: 0.0 for k in NOISE}
    if variant == "noise":
        po["noise"] = dict(NOISE)
    return {**base, "plant_overrides": po} if po else dict(base)


@contextlib.contextmanager
def _oracle():
    """Within the block, ``closed_loop.fly``'s observer reports the simulator's true disturbance force."""
    import seal_observer.core.gpio as gmod
    import seal_sim.core.simulator as smod

    Sim, Gpio = smod.Simulator, gmod.Gpio
    holder = {}

    class RecordingSim(Sim):
        def __init__(self, *a, **k):
            super().__init__(*a, **k)
            holder["sim"] = self

    class OracleGpio(Gpio):
        def disturbance(self):
            holder["calls"] = holder.get("calls", 0) + 1
            d = super().disturbance()
            d.force = np.asarray(holder["sim"].disturbance_force, float).copy()
            d.force_rate = np.zeros(3)
            return d

    smod.Simulator, gmod.Gpio = RecordingSim, OracleGpio
    try:
        yield
    finally:
        smod.Simulator, gmod.Gpio = Sim, Gpio
    if not holder.get("calls"):
        raise RuntimeError("oracle disturbance not applied: closed_loop.fly no longer builds seal_observer's Gpio "
                           "and seal_sim's Simulator at call time")


@contextlib.contextmanager
def _degraded_plans(out: set):
    """Within the block, the start time t0 of every degraded plan (``PlanResult.degraded``) is added to ``out``."""
    import seal_planner.core.optimizer as omod

    plan = omod.Planner.plan

    def recording(self, start, goal, t0, *a, **k):
        res = plan(self, start, goal, t0, *a, **k)
        if res.success and getattr(res, "degraded", False):
            out.add(round(float(t0), 6))
        return res

    omod.Planner.plan = recording
    try:
        yield
    finally:
        omod.Planner.plan = plan


def analyse(r: dict, degraded: set | None = None) -> dict:
    """Coverage, phase breakdown and discretisation share of one ``closed_loop.fly(keep_trace=True)`` result."""
    tr, lim = r["trace"], r["limits"]
    r_ego, delta = lim["r_ego"], lim["delta"]
    t = tr["t"]
    e = np.linalg.norm(tr["p"] - tr["p_ref"], axis=1)
    has = np.isfinite(tr["radius"])
    rad = tr["radius"] - r_ego
    out = has & (e > rad + 1e-9)
    plans = [p for p in r["plans"] if p["frs_radii"] is not None]
    t0s = np.array([p["t0"] for p in r["plans"]]) if r["plans"] else np.zeros(0)
    idx = np.searchsorted(t0s, t + 1e-9) - 1 if len(t0s) else np.full(len(t), -1)
    since = np.where(idx >= 0, t - t0s[np.maximum(idx, 0)], np.inf)
    # the bound each plan was made with (the trace's bound at the tick it was planned)
    plan_bound = np.array([tr["bound"][min(np.searchsorted(t, p["t"] - 1e-9), len(t) - 1)] for p in r["plans"]]) \
        if r["plans"] else np.zeros((0, 3))
    b_plan = plan_bound[np.maximum(idx, 0)] if len(plan_bound) else np.full((len(t), 3), np.nan)
    F_err = np.abs(tr["F_true"] - tr["F_hat"])
    gust = np.any(F_err > b_plan, axis=1) & np.all(np.isfinite(b_plan), axis=1) & (idx >= 0)
    rmax = np.asarray(lim["body_rate_max"], float)
    sat = (tr["thrust"] <= lim["thrust_min"] + 1e-6) | (tr["thrust"] >= lim["thrust_max"] - 1e-6) | \
        np.any(np.abs(tr["rates"]) >= rmax - 1e-6, axis=1)
    deg_t0 = {round(float(p["t0"]), 6) for p in r["plans"]} & (degraded or set())
    deg = np.array([idx[i] >= 0 and round(float(t0s[idx[i]]), 6) in deg_t0 for i in range(len(t))], bool)
    flags = {"take_off": idx == 0, "switch_over": since < delta - 1e-9, "gust": gust, "saturation": sat, "degraded": deg}
    flags["other"] = ~np.any(np.stack(list(flags.values())), axis=0)
    # each uncovered tick once: discretisation (covered by the larger of the two bracketing samples of the
    # plan in force), else start of a plan (take-off or switch-over: the initial set and the latency), else steady
    disc = start = capped = 0
    for i in np.where(out)[0]:
        p = r["plans"][idx[i]]
        fr = p["frs_radii"]
        s = (t[i] - p["t0"]) / delta
        lo_k, hi_k = int(np.floor(s)), min(int(np.ceil(s)), len(fr) - 1)
        if 0 <= lo_k < len(fr) and e[i] <= max(fr[lo_k], fr[hi_k]) - r_ego + 1e-9:
            disc += 1
        elif deg[i]:
            capped += 1
        elif flags["take_off"][i] or flags["switch_over"][i]:
            start += 1
    return {"ticks": int(has.sum()), "uncovered": int(out.sum()),
            "coverage": float(1.0 - out.sum() / has.sum()) if has.any() else None,
            "mean_radius_m": float(np.mean(tr["radius"][has])) if has.any() else None,
            "mean_plan_radius_m": float(np.mean(np.concatenate([p["frs_radii"] for p in plans]))) if plans else None,
            "phases": {k: int((out & v).sum()) for k, v in flags.items()}, "discretisation": disc,
            "degraded_cap": capped, "start_of_plan": start, "steady": int(out.sum()) - disc - capped - start,
            "excess_max_m": float(np.max(e[out] - rad[out])) if out.any() else 0.0}


def fly_case(spec: dict) -> dict:
    """One flight of ``spec`` = {case, seed, variant}; returns the record of :func:`analyse` + identity."""
    import closed_loop
    from seal_msgs_py.vehicle import load_vehicle

    scen, ov = CASES[spec["case"]]
    over = variant_overrides(spec["variant"], ov(spec["seed"]), load_vehicle().rate_time_constant)
    ctx = _oracle() if spec["variant"] in ("oracle_disturbance", "ideal") else contextlib.nullcontext()
    degraded: set = set()
    with ctx, _degraded_plans(degraded):
        r = closed_loop.fly(scen, seed=spec["seed"], overrides=over, keep_trace=True)
    rec = {k: spec[k] for k in ("case", "seed", "variant")}
    rec.update(analyse(r, degraded))
    rec["success"] = bool(r["success"])
    return rec


def _pool(recs: list[dict]) -> dict:
    ticks = sum(r["ticks"] for r in recs)
    unc = sum(r["uncovered"] for r in recs)
    w = [(r["mean_radius_m"], r["ticks"]) for r in recs if r["mean_radius_m"] is not None]
    return {"coverage": 1.0 - unc / ticks if ticks else None, "uncovered": unc, "ticks": ticks,
            "mean_radius_m": sum(a * b for a, b in w) / sum(b for _, b in w) if w else None,
            "phases": {k: sum(r["phases"][k] for r in recs) for k in PHASES},
            "discretisation": sum(r["discretisation"] for r in recs), "degraded_cap": sum(r["degraded_cap"] for r in recs),
            "start_of_plan": sum(r["start_of_plan"] for r in recs),
            "steady": sum(r["steady"] for r in recs), "flights": len(recs),
            "success": sum(r["success"] for r in recs)}


def plot(res: dict, path) -> None:
    """Coverage per case and variant (left) and the uncovered ticks of each variant by term (right)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    recs = res["cases"]
    cases = list(dict.fromkeys(r["case"] for r in recs))
    vars_ = list(res["by_variant"])
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(13, 4.8), gridspec_kw={"width_ratios": [2, 1]})
    w = 0.8 / max(len(vars_), 1)
    lowest = 1.0
    for j, v in enumerate(vars_):
        cov = []
        for c in cases:
            rs = [r for r in recs if r["case"] == c and r["variant"] == v]
            ticks = sum(r["ticks"] for r in rs)
            cov.append(1.0 - sum(r["uncovered"] for r in rs) / ticks if ticks else np.nan)
        a1.bar(np.arange(len(cases)) + (j - (len(vars_) - 1) / 2) * w, cov, w, label=v)
        lowest = min(lowest, float(np.nanmin(cov)) if np.any(np.isfinite(cov)) else 1.0)
    a1.axhline(0.99, color="k", ls="--", lw=0.8)
    a1.set_xticks(np.arange(len(cases)), cases, rotation=30, ha="right", fontsize=7)
    a1.set_ylim(max(0.0, min(0.95, lowest - 0.02)), 1.005)
    a1.set_ylabel("frs_coverage (pooled over seeds)")
    a1.legend(fontsize=7, loc="lower left")
    parts = ("discretisation", "degraded_cap", "start_of_plan", "steady")
    bottom = np.zeros(len(vars_))
    for part in parts:
        n = np.array([res["by_variant"][v][part] for v in vars_], float)
        a2.bar(np.arange(len(vars_)), n, 0.6, bottom=bottom, label=part)
        bottom += n
    a2.set_xticks(np.arange(len(vars_)), vars_, rotation=30, ha="right", fontsize=7)
    a2.set_ylabel("uncovered control ticks")
    a2.legend(fontsize=7)
    fig.suptitle("FRS coverage: true tracking error inside d_q - r_ego (scripts/frs_coverage.py)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def run(quick: bool = False, cases: str | None = None, seeds: str = "0,1,2", variants: str | None = None,
        jobs: int = 1, out: str | None = None, plot_path: str | None = None) -> dict:
    """Fly every case x seed x variant; returns the breakdown (module docstring)."""
    specs, vars_ = _specs(quick, cases, seeds, variants)
    recs = _fly_all(specs, jobs)
    by = {v: _pool([r for r in recs if r["variant"] == v]) for v in vars_}
    res = {"cases": recs, "by_variant": by, "terms": _terms(by)}
    if out:
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        Path(out).write_text(json.dumps(res, indent=1))
    if plot_path:
        try:
            plot(res, plot_path)
            print(f"plot: {plot_path}", file=sys.stderr)
        except Exception as e:  # noqa: BLE001 - the numbers stand without the picture
            print(f"[frs_coverage] plot failed: {e}", file=sys.stderr)
    for v, b in by.items():
        print(f"{v:<20} coverage {b['coverage']:.4f}  uncovered {b['uncovered']:>5}/{b['ticks']:<6} mean radius "
              f"{b['mean_radius_m']:.3f} m  phases {b['phases']}  discretisation {b['discretisation']}", file=sys.stderr)
    return res


def _specs(quick: bool, cases: str | None, seeds: str, variants: str | None) -> tuple[list[dict], list[str]]:
    """The runs ``[{case, seed, variant}]`` (case-major) and the variants, from the comma-separated options
    (``robust``: every robustness plant; ``quick``: forest_px4_6.5, as_is + ideal, seed 0 unless given)."""
    names = list(DEFAULT_CASES) if not cases else [c.strip() for c in cases.split(",") if c.strip()]
    if "robust" in names:  # shorthand: every robustness plant
        names = [c for c in names if c != "robust"] + [c for c in CASES if c.startswith("robust_")]
    vars_ = list(VARIANTS) if not variants else [v.strip() for v in variants.split(",") if v.strip()]
    if quick:
        names, vars_, seeds = (names if cases else ["forest_px4_6.5"]), (vars_ if variants else ["as_is", "ideal"]), "0"
    bad = [c for c in names if c not in CASES] + [v for v in vars_ if v not in VARIANTS]
    if bad:
        raise ValueError(f"unknown case/variant {bad}; cases {list(CASES)}, variants {list(VARIANTS)}")
    seed_list = [int(s) for s in str(seeds).split(",") if s.strip()]
    return [{"case": c, "seed": s, "variant": v} for c in names for s in seed_list for v in vars_], vars_


def _fly_all(specs: list[dict], jobs: int) -> list[dict]:
    """``fly_case`` of every spec, in order (``jobs`` > 1: in that many processes), progress on stderr."""
    recs = []

    def done(rec):
        recs.append(rec)
        print(f"[frs_coverage] {len(recs)}/{len(specs)} {rec['case']} s{rec['seed']} {rec['variant']}: "
              f"{rec['coverage']}", file=sys.stderr, flush=True)

    if jobs > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(jobs) as ex:
            for rec in ex.map(fly_case, specs):
                done(rec)
    else:
        for sp in specs:
            done(fly_case(sp))
    return recs


def _terms(by: dict) -> dict:
    """The coverage breakdown (module docstring) from the pooled variants ``by``: coverage gained between
    variant pairs, and the uncovered fractions by cause (None where a variant was not flown)."""
    def gain(a, b):
        return None if a not in by or b not in by or by[a]["coverage"] is None or by[b]["coverage"] is None \
            else by[a]["coverage"] - by[b]["coverage"]

    base = by.get("as_is")
    terms = {"observer_error": gain("oracle_disturbance", "as_is"),
             "actuator_lag": gain("nmpc_lag_plant", "as_is"),
             "rate_lag_9state": gain("lag_free_plant", "nmpc_lag_plant"),
             "measurement_noise": gain("as_is", "noise"),
             "discretisation": (base["discretisation"] / base["ticks"]) if base and base["ticks"] else None}
    terms["degraded_cap"] = (base["degraded_cap"] / base["ticks"]) if base and base["ticks"] else None
    ideal = by.get("ideal")
    terms["initial_set_latency"] = ideal["start_of_plan"] / ideal["ticks"] if ideal and ideal["ticks"] else None
    terms["linearisation"] = ideal["steady"] / ideal["ticks"] if ideal and ideal["ticks"] else None
    return terms


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--json", action="store_true", help="print the result as one JSON object on the last line")
    p.add_argument("--quick", action="store_true", help="forest_px4_6.5, seed 0, as_is + ideal")
    p.add_argument("--cases", default=None, help=f"comma-separated subset of {', '.join(DEFAULT_CASES)}, robust_<plant> "
                   "or robust (all robustness plants)")
    p.add_argument("--seeds", default="0,1,2", help="comma-separated run seeds")
    p.add_argument("--variants", default=None, help=f"comma-separated subset of {', '.join(VARIANTS)}")
    p.add_argument("--jobs", type=int, default=1)
    p.add_argument("--out", default=None, help="also write the result to this JSON file")
    p.add_argument("--plot", dest="plot_path", default=None, help="draw coverage per case and the uncovered ticks "
                   "per term into this PNG")
    a = vars(p.parse_args(argv))
    as_json = a.pop("json")
    try:
        res = run(**a)
    except ValueError as e:
        print(f"frs_coverage: error: {e}", file=sys.stderr)
        return 2
    if as_json:
        print(json.dumps(res))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
