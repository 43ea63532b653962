"""Fly one scenario headless (the node graph's cores in one process, faster than real time).

``seal_experiment.py run SCENARIO [--planner seal|baseline] [--tracker nmpc|se3] [--no-observer] [--seed N]
[--plot FILE.png] [--json]`` — prints the outcome; with ``--json`` the last stdout line is
``{"success", "collision", "reached_goal", "time_s", "min_clearance_m",
"tracking_err_avg_m", "tracking_err_max_m", "frs_coverage", "replans", ...}``.
The baseline planner is the same planner with the FRS off (fixed clearance), standing in
for EGO-Planner-v2. See ``closed_loop.py`` for the loop, the latency model and the metric
definitions.

``--plot out.png`` writes the map view there and the timeline (clearance, tracking error vs the
FRS radius, F_hat vs the true force, speed, thrust, rates; ``flight_timeline.py``) to
``out_timeline.png``. A trial of another experiment is one such run: the same scenario, the
trial's ``--seed`` and its ``--overrides`` (e.g. the wind of a ``planning`` condition).
"""
from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

KEYS = ("success", "collision", "reached_goal", "time_s", "min_clearance_m", "tracking_err_avg_m", "tracking_err_max_m",
        "frs_coverage", "replans", "planner", "observer", "plan_ms_p50", "plan_ms_p99", "real_time_factor", "wall_s",
        "planner_message", "reason")


def run(scenario: str = "default", planner: str = "seal", no_observer: bool = False, seed: int | None = None,
        overrides: str | dict | None = None, plot: str | None = None, tracker: str = "nmpc", vehicle: str | None = None) -> dict:
    """Fly ``scenario``; ``overrides`` is a dict or a JSON string of scenario overrides; ``vehicle``: the flight
    stack's vehicle (a shipped name or YAML, as ``seal_launch.py --vehicle``; None: the scenario's)."""
    import closed_loop
    from seal_msgs_py.params import parse_overrides

    if isinstance(overrides, str):
        overrides = parse_overrides(overrides, "--overrides")
    progress = lambda t, T: print(f"\r[run] t = {t:5.1f} / {T:.0f} s", end="", file=sys.stderr, flush=True)  # noqa: E731
    r = closed_loop.fly(scenario, planner=planner, use_observer=not no_observer, seed=seed, overrides=overrides,
                        keep_trace=bool(plot), progress=progress, tracker=tracker, vehicle=vehicle)
    print(file=sys.stderr)
    out = {k: r[k] for k in KEYS}
    out["events"] = [{k: e[k] for k in ("type", "t") if k in e} for e in r["events"]]
    if plot:
        import flight_timeline

        title = (f"{Path(str(scenario)).stem}: {planner}{' (no observer)' if no_observer else ''}: "
                 f"{'success' if r['success'] else 'FAILED'}")
        fig = flight_timeline.headless_figures(r, plot, title=title)
        out["plot"] = fig["map"]
        out["timeline_plot"] = fig["timeline"]
        out["plot_errors"] = fig["errors"]
    return out


def add_arguments(p):
    p.add_argument("scenario", nargs="?", default="default", help="scenario file or shipped name")
    p.add_argument("--planner", choices=("seal", "baseline"), default="seal")
    p.add_argument("--tracker", choices=("nmpc", "se3"), default="nmpc", help="trajectory tracker (se3: no disturbance estimate)")
    p.add_argument("--no-observer", action="store_true", help="no disturbance estimate for planner and controller")
    p.add_argument("--vehicle", default=None, metavar="NAME|YAML",
                   help="the flight stack's vehicle (shipped name, e.g. px4_sih, or a YAML; default: the scenario's)")
    p.add_argument("--seed", type=int, default=None, help="run seed (default: the scenario's)")
    p.add_argument("--overrides", default=None, help='JSON scenario overrides, e.g. \'{"wind.mean": [0, 5, 0]}\'')
    p.add_argument("--plot", default=None, metavar="FILE.png",
                   help="save the map view to FILE.png and the timeline to FILE_timeline.png")
