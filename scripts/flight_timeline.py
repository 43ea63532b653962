"""The flight's safety story against time (``timeline.png``) and the report figures of a run.

``timeline.png``: panels on one time axis (seconds since the first goal), from a
:class:`flight_record.FlightRecord`:

1. **clearance** of the vehicle sphere to the static obstacles and to the moving ones, with
   what the plan in force required of its reference (``d_q - r_ego + d_s`` static,
   ``d_q - r_ego + d_c`` moving, dashed) and the floor a vehicle inside the FRS keeps
   (``d_s``, ``d_c``, dotted); the closest approach to each moving obstacle is marked;
2. **tracking error** against the FRS error radius ``d_q - r_ego`` of the plan in force (the
   error the planner's clearance allows for); ticks outside it are shaded red and their share
   is printed (the complement of ``frs_coverage``);
3. **F_hat** per world axis (x, y, z) with the observer's band ``F_hat +- b_bar`` and the
   simulator's true disturbance force (dashed, simulator runs only); the share of samples with
   ``|F - F_hat| <= b_bar`` is printed;
4. **speed** with the planner's ``v_max``; **thrust** with the vehicle's limits; **body rates**
   p, q, r with ``+-body_rate_max``.

Every panel carries the plans (thin vertical lines, coloured by why the planner replanned) and
the run events (goal reached, collision, ... : labelled lines). A panel whose series the run did
not record says "no data" and why, and the reason is logged; plotting never raises into the run
(:func:`write_figures` reports a failure and carries on).

The map view (``flight.png``, :func:`flight_report.plot_flight`) gets from the same record the
moving obstacles where they were at the vehicle's closest approach (with time and gap), the
plans in force with their FRS tube, and the final plan.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

PANELS = ("clearance", "tracking", "force_x", "force_y", "force_z", "speed", "thrust", "rates")
AXES = "xyz"
AXIS_COLOURS = ("tab:blue", "tab:orange", "tab:green")
REPLAN_COLOURS = {"new goal": "tab:green", "period": "0.6", "collision check": "tab:red",
                  "short remaining trajectory": "tab:purple", "retry after failure": "tab:brown"}
EVENT_COLOURS = {"goal_reached": "goldenrod", "collision": "red", "time_limit": "black", "out_of_bounds": "black"}


def _log_stderr(msg: str):
    print(f"[flight report] {msg}", file=sys.stderr, flush=True)


def _has(*arrays) -> bool:
    return all(a is not None and len(a) and np.any(np.isfinite(a)) for a in arrays)


def _no_data(ax, name: str, why: str, log):
    ax.text(0.5, 0.5, f"no data: {why}", transform=ax.transAxes, ha="center", va="center", fontsize=9, color="0.4")
    ax.set_yticks([])
    log(f"timeline panel '{name}': no data ({why})")


def _replan_colour(why: str) -> str:
    for k, c in REPLAN_COLOURS.items():
        if why.startswith(k):
            return c
    return "tab:blue"


def _markers(axes, rec, top_ax, t_max: float = np.inf):
    """Plans and events as vertical lines on every panel; event names above the top panel."""
    for pl in rec.plans:
        for ax in axes:
            ax.axvline(pl["t"], color=_replan_colour(pl["why"]), lw=0.6, alpha=0.55, zorder=0)
    for ev in rec.events:
        c = EVENT_COLOURS.get(ev["type"], "tab:gray")
        for ax in axes:
            ax.axvline(ev["t"], color=c, lw=1.6, ls="-" if ev["type"] == "collision" else "--", zorder=1)
        top_ax.annotate(f"{ev['type'].replace('_', ' ')} {ev['t']:.1f} s", xy=(ev["t"], 1.0), xycoords=("data", "axes fraction"),
                        xytext=(0, 2), textcoords="offset points", ha="right" if ev["t"] > 0.9 * t_max else "center",
                        va="bottom", fontsize=8, color=c)


def _marker_legend(ax, rec):
    """Legend of the vertical markers (replan reasons, event types) below the panel's own legend."""
    from matplotlib.lines import Line2D

    seen = {}
    for pl in rec.plans:
        key = next((k for k in REPLAN_COLOURS if pl["why"].startswith(k)), pl["why"][:24] or "plan")
        seen.setdefault(f"replan: {key}", Line2D([], [], color=_replan_colour(pl["why"]), lw=1.0))
    for ev in rec.events:
        seen.setdefault(ev["type"].replace("_", " "), Line2D([], [], color=EVENT_COLOURS.get(ev["type"], "tab:gray"), lw=1.6,
                                                              ls="-" if ev["type"] == "collision" else "--"))
    if not seen:
        return None
    return ax.legend(list(seen.values()), list(seen), loc="lower left", bbox_to_anchor=(1.005, 0.0), fontsize=7,
                     framealpha=0.9, title="vertical lines (all panels)", title_fontsize=7)


def _label(ax, ylabel: str, **legend) -> bool:
    """The panel's y label and its legend outside on the right; True (the panel has data)."""
    ax.set_ylabel(ylabel)
    ax.legend(loc="upper left", bbox_to_anchor=(1.005, 1.0), fontsize=7, framealpha=0.9, **legend)
    return True


def _panel_clearance(ax, rec, log):
    ok_s, ok_m = _has(rec.t, rec.clear_static), _has(rec.t, np.where(np.isfinite(rec.clear_moving), rec.clear_moving, np.nan))
    if not (ok_s or ok_m):
        return _no_data(ax, "clearance", rec.missing.get("vehicle", "no vehicle positions"), log) or False
    lim = rec.limits
    top = []
    if ok_s:
        ax.plot(rec.t, rec.clear_static, color="k", lw=1.3, label="static obstacles")
        ax.plot(rec.t, rec.req_static, color="0.35", lw=1.0, ls="--", drawstyle="steps-post",
                label="required by plan: d_q - r_ego + d_s")
        top.append(np.nanmax(rec.req_static) if _has(rec.req_static) else 0.0)
    if ok_m:
        cm = np.where(np.isfinite(rec.clear_moving), rec.clear_moving, np.nan)
        ax.plot(rec.t, cm, color="tab:red", lw=1.3, label="moving obstacles")
        ax.plot(rec.t, rec.req_moving, color="tab:red", lw=1.0, ls="--", alpha=0.7, drawstyle="steps-post",
                label="required by plan: d_q - r_ego + d_c")
        top.append(np.nanmax(rec.req_moving) if _has(rec.req_moving) else 0.0)
    elif "moving" in rec.missing:
        ax.annotate(f"moving: {rec.missing['moving']}", xy=(0.01, 0.04), xycoords="axes fraction", fontsize=7, color="0.4")
    if "d_s" in lim:
        ax.axhline(lim["d_s"], color="0.35", lw=0.8, ls=":", label="d_s (kept inside the FRS)")
    if "d_c" in lim and ok_m:
        ax.axhline(lim["d_c"], color="tab:red", lw=0.8, ls=":", alpha=0.7, label="d_c")
    ax.axhline(0.0, color="red", lw=0.8)
    for c in rec.closest:
        ax.plot(c["t"], c["clearance"], "o", color="tab:red", ms=5, mec="k")
        ax.annotate(f"closest to obstacle {c['id']}: {c['clearance']:.2f} m at {c['t']:.1f} s", xy=(c["t"], c["clearance"]),
                    xytext=(8, 4), textcoords="offset points", fontsize=7.5, color="darkred",
                    bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.8})
    vals = np.concatenate([v[np.isfinite(v)] for v in (rec.clear_static, rec.clear_moving) if len(v)])
    req = max(top or [0.0])
    if vals.size:  # the range where the margins are, and at least the closest approach and 0.5 m above it
        hi = min(max(2.5, 2.0 * req, float(np.min(vals)) + 0.5), max(float(np.max(vals)), req) + 0.2)
        ax.set_ylim(min(-0.1, float(np.min(vals)) - 0.1), hi)
    return _label(ax, "clearance [m]")


def _panel_tracking(ax, rec, log):
    if not _has(rec.t, rec.err):
        return _no_data(ax, "tracking", rec.missing.get("tracking", rec.missing.get("vehicle", "no tracking error")), log) or False
    ax.plot(rec.t, rec.err, color="tab:green", lw=1.1, label="tracking error |p - p_ref|")
    r = rec.err_radius
    if _has(r):
        ax.plot(rec.t, r, color="tab:orange", lw=1.2, drawstyle="steps-post", label="FRS error radius d_q - r_ego (plan in force)")
        ax.fill_between(rec.t, 0, np.where(np.isfinite(r), r, np.nan), color="tab:orange", alpha=0.12, step="post")
        out = np.isfinite(r) & (rec.err > r)
        n = np.count_nonzero(np.isfinite(r) & np.isfinite(rec.err))
        if np.any(out):
            ax.fill_between(rec.t, 0, 1, where=out, transform=ax.get_xaxis_transform(), color="red", alpha=0.18, lw=0,
                            label="outside the FRS radius")
        if n:
            off = " (FRS off: the plan assumes no tracking error)" if rec.limits.get("frs") is False else ""
            ax.annotate(f"inside the FRS radius: {100.0 * (1 - np.count_nonzero(out) / n):.1f} % of {n} ticks{off}",
                        xy=(0.99, 0.95), xycoords="axes fraction", ha="right", va="top", fontsize=8)
        ax.set_ylim(0, max(float(np.nanmax(rec.err)), float(np.nanmax(r))) * 1.25 + 1e-3)
    else:
        why = rec.missing.get("frs", "no FRS radius")
        ax.annotate(f"FRS radius: {why}", xy=(0.99, 0.95), xycoords="axes fraction", ha="right", va="top", fontsize=7, color="0.4")
        log(f"timeline panel 'tracking': {why}")
        ax.set_ylim(0, float(np.nanmax(rec.err)) * 1.25 + 1e-3)
    return _label(ax, "error [m]")


def _panel_force(ax, rec, i, log):
    name = f"force_{AXES[i]}"
    has_hat = _has(rec.t_dist, rec.F_hat[:, i] if len(rec.F_hat) else rec.F_hat)
    has_true = _has(rec.t_true, rec.F_true[:, i] if len(rec.F_true) else rec.F_true)
    if not (has_hat or has_true):
        why = rec.missing.get("observer", rec.missing.get("log", "no disturbance estimate recorded"))
        return _no_data(ax, name, why, log) or False
    c = AXIS_COLOURS[i]
    if has_hat:
        F, b = rec.F_hat[:, i], rec.bound[:, i]
        ax.plot(rec.t_dist, F, color=c, lw=1.2, label=f"F_hat {AXES[i]}")
        if _has(b):
            ax.fill_between(rec.t_dist, F - b, F + b, color=c, alpha=0.18, lw=0, label="F_hat +- b_bar")
    if has_true:
        ax.plot(rec.t_true, rec.F_true[:, i], color="k", lw=0.8, ls="--", label=f"true F {AXES[i]} (simulator)")
    elif i == 0:
        why = rec.missing.get("truth", "no true disturbance")
        ax.annotate(why, xy=(0.01, 0.06), xycoords="axes fraction", fontsize=7, color="0.4")
        log(f"timeline panels 'force': {why}")
    if has_hat and has_true and _has(rec.bound[:, i]):
        ok = np.isfinite(rec.F_hat[:, i]) & np.isfinite(rec.bound[:, i])
        Ft = np.interp(rec.t_dist[ok], rec.t_true, rec.F_true[:, i])
        inside = np.abs(Ft - rec.F_hat[ok, i]) <= rec.bound[ok, i]
        if inside.size:
            ax.annotate(f"|F - F_hat| <= b_bar: {100.0 * np.mean(inside):.1f} %", xy=(0.99, 0.92), xycoords="axes fraction",
                        ha="right", va="top", fontsize=7.5)
    return _label(ax, f"F{AXES[i]} [N]")


def _panel_speed(ax, rec, log):
    if not _has(rec.t, rec.speed):
        return _no_data(ax, "speed", rec.missing.get("vehicle", "no velocity"), log) or False
    ax.plot(rec.t, rec.speed, color="tab:blue", lw=1.2, label="speed")
    if "v_max" in rec.limits:
        ax.axhline(rec.limits["v_max"], color="red", lw=0.9, ls="--", label="v_max (planner)")
    ax.set_ylim(0, max(float(np.nanmax(rec.speed)), rec.limits.get("v_max", 0.0)) * 1.15 + 0.05)
    return _label(ax, "speed [m/s]")


def _panel_thrust(ax, rec, log):
    if not _has(rec.t_cmd, rec.thrust):
        return _no_data(ax, "thrust", rec.missing.get("log", "no commands recorded"), log) or False
    ax.plot(rec.t_cmd, rec.thrust, color="tab:purple", lw=1.0, label="commanded thrust")
    lo, hi = rec.limits.get("thrust_min"), rec.limits.get("thrust_max")
    for v in (lo, hi):
        if v is not None:
            ax.axhline(v, color="red", lw=0.9, ls="--", label="thrust limits" if v == lo else None)
    if lo is not None and hi is not None:
        ax.set_ylim(lo - 0.06 * (hi - lo), hi + 0.06 * (hi - lo))
    return _label(ax, "thrust [N]")


def _panel_rates(ax, rec, log):
    if not _has(rec.t_cmd, rec.rates):
        return _no_data(ax, "rates", rec.missing.get("log", "no commands recorded"), log) or False
    lim = rec.limits.get("body_rate_max")
    for i, n in enumerate("pqr"):
        ax.plot(rec.t_cmd, rec.rates[:, i], color=AXIS_COLOURS[i], lw=0.9, label=f"{n} (body {AXES[i]})")
        if lim is not None:
            for s in (1, -1):
                ax.axhline(s * lim[i], color=AXIS_COLOURS[i], lw=0.8, ls="--", alpha=0.8)
    return _label(ax, "rates [rad/s]", title="commanded (dashed: limits)", title_fontsize=7)


def headline(rec) -> str:
    """One line of the figure's numbers: smallest clearances, tracking error, share inside the FRS radius."""
    def fin(a):
        a = np.asarray(a, float)
        return a[np.isfinite(a)]

    parts = []
    for name, a in (("static", rec.clear_static), ("moving", rec.clear_moving)):
        if fin(a).size:
            parts.append(f"min clearance {name} {fin(a).min():.2f} m")
    if fin(rec.err).size:
        parts.append(f"tracking error avg {fin(rec.err).mean():.3f} / max {fin(rec.err).max():.3f} m")
    ok = np.isfinite(rec.err_radius) & np.isfinite(rec.err) if len(rec.err_radius) == len(rec.err) else np.zeros(0, bool)
    if np.any(ok):
        parts.append(f"inside the FRS radius {100.0 * np.mean(rec.err[ok] <= rec.err_radius[ok]):.0f} % of ticks")
    parts.append(f"{len(rec.plans)} plans")
    return ";  ".join(parts)


def plot_timeline(path, rec, log=_log_stderr, dpi: int = 90) -> dict[str, bool]:
    """Write the timeline figure of ``rec`` to ``path``; returns panel -> whether it had data."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    heights = (2.3, 1.6, 1.05, 1.05, 1.05, 1.0, 1.0, 1.3)
    fig, axes = plt.subplots(len(PANELS), 1, figsize=(13, sum(heights) + 1.3), sharex=True, layout="constrained",
                             gridspec_kw={"height_ratios": heights})
    has = {}
    has["clearance"] = _panel_clearance(axes[0], rec, log)
    has["tracking"] = _panel_tracking(axes[1], rec, log)
    for i in range(3):
        has[f"force_{AXES[i]}"] = _panel_force(axes[2 + i], rec, i, log)
    has["speed"] = _panel_speed(axes[5], rec, log)
    has["thrust"] = _panel_thrust(axes[6], rec, log)
    has["rates"] = _panel_rates(axes[7], rec, log)
    t_all = [a for a in (rec.t, rec.t_cmd, rec.t_dist) if len(a)]
    t_max = max(float(np.max(a)) for a in t_all) if t_all else np.inf
    _markers(axes, rec, axes[0], t_max)
    first = axes[0].get_legend()
    if _marker_legend(axes[0], rec) is not None and first is not None:
        axes[0].add_artist(first)  # keep the clearance legend above the markers' legend
    if t_all:
        axes[-1].set_xlim(min(0.0, min(float(np.min(a)) for a in t_all)), t_max)
    for ax in axes:
        ax.grid(True, lw=0.3, alpha=0.5)
        ax.tick_params(labelsize=8)
    axes[-1].set_xlabel("time since the first goal [s]")
    fig.suptitle((f"{rec.title}  [{rec.source}]" if rec.title else rec.source) + "\n" + headline(rec), fontsize=10)
    fig.align_ylabels(axes)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return has


def plot_map(path, rec, scenario, dpi: int = 110):
    """The map view (``flight.png``) of ``rec`` (see :func:`flight_report.plot_flight`)."""
    import flight_report

    odom = list(zip(rec.t, rec.p))
    flight_report.plot_flight(path, scenario, odom, rec.trajectories, {}, [dict(e, t=e["t"]) for e in rec.events],
                              title=rec.title, closest=rec.closest, tubes=rec.tubes, t_origin=rec.t_origin, dpi=dpi)


def write_figures(rec, scenario, map_path, timeline_path, log=_log_stderr) -> dict:
    """Both figures; never raises. Returns ``{"map": path|None, "timeline": path|None,
    "panels_without_data": [...], "errors": [...]}``."""
    out = {"map": None, "timeline": None, "panels_without_data": [], "errors": []}
    for key, fn in (("map", lambda: plot_map(map_path, rec, scenario)),
                    ("timeline", lambda: plot_timeline(timeline_path, rec, log=log))):
        try:
            has = fn()
            out[key] = str(map_path if key == "map" else timeline_path)
            if isinstance(has, dict):
                out["panels_without_data"] = [k for k, v in has.items() if not v]
        except Exception as e:  # noqa: BLE001 - a figure problem must not hide the run's result
            out["errors"].append(f"{key}: {type(e).__name__}: {e}")
            log(f"{key} figure failed: {type(e).__name__}: {e}")
    return out


def run_figures(run_dir, scenario, monitor, t0, t_end=None, bridge: bool = False, title: str = "", log=_log_stderr) -> dict:
    """The launcher's figures: ``flight.png`` and ``timeline.png`` in ``run_dir`` from its monitor and
    ``flight.mcap`` over ``[t0, t_end]`` (first goal to the end of the run, the run's clock [s]); never
    raises (a record that cannot be built leaves empty panels)."""
    import flight_record

    run_dir = Path(run_dir)
    try:
        rec = flight_record.from_graph(scenario, monitor, t0, run_dir / "flight.mcap", bridge=bridge, title=title, t_end=t_end)
    except Exception as e:  # noqa: BLE001
        log(f"flight record failed ({type(e).__name__}: {e}): figures without data")
        rec = flight_record.FlightRecord(title=title, source="graph", missing={"vehicle": f"record failed: {e}"})
    out = write_figures(rec, scenario, run_dir / "flight.png", run_dir / "timeline.png", log=log)
    for k, why in rec.missing.items():
        out.setdefault("missing", {})[k] = why
    return out


def timeline_path_for(plot_path) -> Path:
    """``out.png`` -> ``out_timeline.png`` (the experiments' ``--plot``)."""
    p = Path(plot_path)
    return p.with_name(f"{p.stem}_timeline{p.suffix or '.png'}")


def headless_figures(result: dict, plot_path, title: str = "", log=_log_stderr) -> dict:
    """Figures of a ``closed_loop.fly(..., keep_trace=True)`` result: the map at ``plot_path``, the
    timeline beside it (:func:`timeline_path_for`); never raises."""
    import flight_record

    try:
        rec = flight_record.from_closed_loop(result, title=title)
    except Exception as e:  # noqa: BLE001
        log(f"flight record failed ({type(e).__name__}: {e}): figures without data")
        rec = flight_record.FlightRecord(title=title, source="headless", missing={"vehicle": f"record failed: {e}"})
    return write_figures(rec, result.get("scenario"), plot_path, timeline_path_for(plot_path), log=log)


def redraw_run(run_dir, timeline_out=None, dpi: int = 90, palette: bool = False, log=_log_stderr) -> dict:
    """Re-draw ``flight.png`` and ``timeline.png`` of a past launcher run from its folder alone
    (``flight.mcap`` + ``summary.json``): the flight window starts at the first goal on
    ``/goal_pose`` and lasts the summary's ``window_s``. With ``timeline_out`` only the timeline
    is drawn, to that file, at ``dpi`` (e.g. a small copy for a document; ``palette``: stored with
    255 colours, about a quarter of the size)."""
    import json

    import flight_record
    from seal_sim.core.scenario import load_scenario

    run_dir = Path(run_dir)
    log_path = run_dir / "flight.mcap"
    if not log_path.is_file():
        raise ValueError(f"{run_dir}: no flight.mcap to draw from")
    summary = json.loads((run_dir / "summary.json").read_text()) if (run_dir / "summary.json").is_file() else {}
    meta = flight_record.mcap_metadata(log_path)
    if "scenario" not in meta:
        raise ValueError(f"{log_path}: no scenario in the log's metadata")
    sc = load_scenario(meta["scenario"])
    mon = flight_record.monitor_from_mcap(log_path)
    t0 = mon.goal_times[0] if mon.goal_times else None
    t_end = t0 + summary["window_s"] if t0 is not None and summary.get("window_s") else None
    bridge = "bridge" in summary.get("nodes", {})
    title = f"{Path(meta['scenario']).stem}: {'SUCCESS' if summary.get('success') else 'FAILED'} ({summary.get('reason', '?')})"
    if timeline_out is not None:
        rec = flight_record.from_graph(sc, mon, t0, log_path, bridge=bridge, title=title, t_end=t_end)
        has = plot_timeline(timeline_out, rec, log=log, dpi=dpi)
        if palette:
            from PIL import Image  # matplotlib's own image library

            with Image.open(timeline_out) as im:
                small = im.convert("RGB").quantize(colors=255, method=Image.Quantize.FASTOCTREE)
            small.save(timeline_out, optimize=True)
        return {"timeline": str(timeline_out), "panels_without_data": [k for k, v in has.items() if not v]}
    return run_figures(run_dir, sc, mon, t0, t_end, bridge=bridge, title=title, log=log)


if __name__ == "__main__":
    import argparse
    import json

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    ap = argparse.ArgumentParser(description="Re-draw flight.png and timeline.png of a launcher run folder.")
    ap.add_argument("run_dir")
    ap.add_argument("--timeline-out", default=None, help="draw only the timeline, to this file")
    ap.add_argument("--dpi", type=int, default=90, help="resolution of --timeline-out")
    ap.add_argument("--palette", action="store_true", help="store --timeline-out with 255 colours (smaller file)")
    a = ap.parse_args()
    print(json.dumps(redraw_run(a.run_dir, a.timeline_out, a.dpi, a.palette)))
