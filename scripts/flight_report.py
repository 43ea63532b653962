"""Flight summary metrics and the map view of a flight (``flight.png``).

Metric definitions (``summary.json``):

* ``reached_goal``: the simulator reported ``goal_reached`` for the last goal;
  ``collision``: it reported a ``collision`` event; ``success``: reached, no collision,
  no node died, no time-out.
* ``time_s``: simulated seconds from sending the first goal to the end of the run.
* ``min_clearance_m``: the simulator's exact minimum clearance (vehicle sphere to obstacle
  surfaces and ground) from its events; ``None`` if it never reported one.
* ``tracking_err_avg_m`` / ``tracking_err_max_m``: distance between the odometry position
  and the reference position of the trajectory in force at that time (the newest
  trajectory received whose start is not after the odometry stamp).
* ``replans``: trajectories received after the first one.
* ``dropped_cmd_ticks``: 100 Hz command ticks missing from ``/seal/cmd`` during the flight
  (simulated-time gaps between consecutive command stamps, rounded to whole 10 ms ticks, for
  commands stamped from the first goal to the end of the run; start-up, while processes are
  still loading and the controller holds on the ground, is not counted);
  ``dropped_cmd_ticks_run`` counts the whole run after the first command.
* ``cmd_rate_hz``: commands stamped in the flight window per simulated second of it.
* ``odom_to_cmd_ms_p50/p99``: the control loop's latency where it closes: for every command
  that answers an odometry message (same stamp), the wall time from the simulator publishing
  that odometry to the simulator taking the command (transport both ways, the controller's
  queueing and solve), measured in the simulator (``loop_latency_ms``);
  ``odom_to_cmd_source`` = ``"plant"``. Without the simulator (bridge mode) the launcher's
  monitor times it instead (``"monitor"``: arrival of the latest odometry before a command to
  the command's arrival, both seen by a third process, so its own scheduling adds noise);
  ``odom_to_cmd_ms_p99_monitor`` is always that second figure.
* ``figures``: the run's figures (``map``: ``flight.png``, ``timeline``: ``timeline.png``, None if
  one failed), ``panels_without_data`` (timeline panels the run recorded nothing for),
  ``missing`` (why) and ``errors`` (plotting failures; they never fail the run). The figures are
  drawn by ``flight_timeline.py`` from ``flight_record.py``'s series: see there.
"""
from __future__ import annotations

import numpy as np

CMD_PERIOD_S = 0.01


def percentile(values, q):
    v = [x for x in values if x is not None and np.isfinite(x)]
    return float(np.percentile(v, q)) if v else None


def tracking_errors(odom, trajectories, window=None) -> np.ndarray:
    """Per-odometry-sample distance to the reference in force; (K,) [m]. ``window = (t0, t1)`` [s]:
    only samples stamped inside it (the flight: in bridge mode the landing after the run's end is not
    tracking)."""
    if not odom or not trajectories:
        return np.zeros(0)
    errs = []
    starts = np.array([tr.t0 for tr in trajectories])
    for t, p in odom:
        if window is not None and not (window[0] <= t <= window[1]):
            continue
        idx = np.nonzero(starts <= t)[0]
        if idx.size == 0:
            continue
        tr = trajectories[idx[-1]]
        errs.append(float(np.linalg.norm(p - tr.position(t))))
    return np.asarray(errs)


def in_window(cmd_times, window=None) -> np.ndarray:
    """Mask (K,) of command stamps inside ``window = (t0, t1)`` [s, simulated] (all if None)."""
    t = np.asarray(cmd_times, dtype=float)
    if window is None:
        return np.ones(t.shape, dtype=bool)
    return (t >= window[0]) & (t <= window[1])


def dropped_ticks(cmd_times, window=None) -> int:
    """Missing 10 ms ticks between consecutive command stamps (those inside ``window``)."""
    t = np.sort(np.asarray(cmd_times, dtype=float)[in_window(cmd_times, window)])
    if t.size < 2:
        return 0
    return int(np.sum(np.maximum(np.round(np.diff(t) / CMD_PERIOD_S) - 1, 0)))


def odom_to_cmd_ms(odom_wall, cmd_wall, cmd_times=None, window=None) -> np.ndarray:
    """For every command (stamped inside ``window`` if given; ``cmd_times`` aligned with
    ``cmd_wall``), wall time [ms] since the latest odometry message arrived, both seen by the
    same third process (the monitor): transport both ways + the controller's work. [ns] in."""
    o = np.sort(np.asarray(odom_wall, dtype=np.int64))
    c = np.asarray(cmd_wall, dtype=np.int64)
    if window is not None and cmd_times is not None:
        c = c[in_window(cmd_times, window)[: c.size]]
    if o.size == 0 or c.size == 0:
        return np.zeros(0)
    i = np.searchsorted(o, c, side="right") - 1
    ok = i >= 0
    return (c[ok] - o[i[ok]]) * 1e-6


LOOP_DIAGNOSTIC = "seal_sim: command loop"


def loop_latency_ms(diagnostics, window=None) -> np.ndarray:
    """The simulator's own odometry -> command latencies [ms] (``seal_sim.core.loop_latency``: a
    command is paired with the odometry whose stamp it carries, both timed in the simulator),
    from its 1 Hz ``/diagnostics`` batches that overlap ``window = (t0, t1)`` [s, simulated]."""
    out = []
    for d in diagnostics:
        if d.get("name") != LOOP_DIAGNOSTIC or not d.get("latency_us"):
            continue
        try:  # a batch that does not parse is skipped (diagnostics are text from another process)
            if window is not None and d.get("t_first") and (float(d["t_last"]) < window[0] or float(d["t_first"]) > window[1]):
                continue
            vals = [int(x) * 1e-3 for x in d["latency_us"].split(",")]
        except (KeyError, TypeError, ValueError):
            continue
        out.extend(v for v in vals if 0.0 <= v < 1e6)
    return np.asarray(out, dtype=float)


def diagnostic_values(diagnostics, key: str) -> list[float]:
    """The finite numbers under ``key`` in ``/diagnostics`` key-values (text that does not parse is skipped)."""
    out = []
    for d in diagnostics:
        try:
            v = float(d[key])
        except (KeyError, TypeError, ValueError):
            continue
        if np.isfinite(v):
            out.append(v)
    return out


def event_of(events, kind):
    return [e for e in events if e.get("type") == kind]


def min_clearance(events):
    vals = [e.get("min_clearance") for e in events if e.get("min_clearance") is not None]
    return float(min(vals)) if vals else None


def _tube_polygon(P: np.ndarray, R: np.ndarray, dims=(0, 1)) -> np.ndarray:
    """Outline (M, 2) of the band of half-width R (K,) around the path P (K, 3) projected on ``dims``."""
    Q = P[:, list(dims)]
    d = np.gradient(Q, axis=0)
    n = np.stack([-d[:, 1], d[:, 0]], axis=1)
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-9)
    return np.vstack([Q + n * R[:, None], (Q - n * R[:, None])[::-1]])


def plot_flight(path, scenario, odom, trajectories, obstacle_tracks, events, title="", closest=None, tubes=None,
                t_origin: float = 0.0, dpi: int = 110):
    """XY and XZ views: static obstacles, wind zones, planned vs flown path, moving-obstacle
    routes (and tracks as seen), collisions marked. ``scenario`` is a seal_sim Scenario (or None).

    Plans: the replans faint, the final plan bold (its start marked with its time), the FRS as a
    tube of half-width d_q along each plan while it was in force (``tubes``: ``[(P (n, 3), R (n,))]``). ``closest``:
    per moving obstacle, where it was at the vehicle's closest approach (``id``, ``t`` [s since the
    first goal], ``position``, ``radius``, ``clearance``, ``vehicle``). Trajectory times are on the
    run's clock, ``t_origin`` + the report's time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_xy, ax_xz) = plt.subplots(2, 1, figsize=(11, 9), gridspec_kw={"height_ratios": [2, 1]})
    flown = np.array([p for _, p in odom]) if odom else np.zeros((0, 3))
    if scenario is not None:
        _draw_scene(ax_xy, ax_xz, scenario, flown)
    for track in (obstacle_tracks or {}).values():
        tr = np.asarray(track)
        if len(tr):
            ax_xy.plot(tr[:, 0], tr[:, 1], ":", color="tab:red", lw=1.5, label="moving obstacle (seen)")
    _draw_tubes(ax_xy, ax_xz, tubes or [])
    for i, tr in enumerate(trajectories[:-1]):
        P = tr.position(np.linspace(tr.t0, tr.t_end, 200))
        ax_xy.plot(P[:, 0], P[:, 1], "-", color="tab:blue", lw=0.7, alpha=0.4, label="planned (replans)" if i == 0 else None)
        ax_xz.plot(P[:, 0], P[:, 2], "-", color="tab:blue", lw=0.7, alpha=0.4)
    if len(flown):
        ax_xy.plot(flown[:, 0], flown[:, 1], "-", color="tab:green", lw=1.4, label="flown")
        ax_xz.plot(flown[:, 0], flown[:, 2], "-", color="tab:green", lw=1.4)
        ax_xy.plot(*flown[0, :2], "o", color="k", label="start")
    if trajectories:
        _draw_final_plan(ax_xy, ax_xz, trajectories[-1], t_origin)
    _draw_closest(ax_xy, ax_xz, closest or [])
    _draw_collisions_and_goals(ax_xy, ax_xz, events, scenario.goals if scenario is not None else [])
    _label_axes(ax_xy, ax_xz, title)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)


def _draw_scene(ax_xy, ax_xz, scenario, flown: np.ndarray) -> None:
    """The scenario's static obstacles, moving-obstacle routes, wind and bounds (``plot_flight``)."""
    _draw_static(ax_xy, ax_xz, scenario, flown)
    for mv in scenario.obstacles.moving:
        w = np.asarray(mv.waypoints, float)
        ax_xy.plot(w[:, 0], w[:, 1], "--", color="tab:red", lw=0.8, alpha=0.6, label="moving obstacle route")
    _draw_wind(ax_xy, scenario.wind)
    lo, hi = scenario.bounds
    ax_xy.set_xlim(lo[0], hi[0])
    ax_xy.set_ylim(lo[1], hi[1])
    ax_xz.set_xlim(lo[0], hi[0])
    ax_xz.set_ylim(min(lo[2], 0.0), hi[2])


def _draw_static(ax_xy, ax_xz, scenario, flown: np.ndarray) -> None:
    """Static boxes and cylinders: all in the top view; in the side view only those near the flown path
    (flown (K, 3) [m]), within 1.5 m of its y range (walls along the path would hide it)."""
    from matplotlib.patches import Circle, Rectangle

    y_lo, y_hi = ((float(flown[:, 1].min()) - 1.5, float(flown[:, 1].max()) + 1.5) if len(flown) else (-np.inf, np.inf))
    for box in scenario.static_boxes:
        lo, hi = np.asarray(box.min, float), np.asarray(box.max, float)
        ax_xy.add_patch(Rectangle(lo[:2], *(hi - lo)[:2], color="0.45"))
        if hi[1] >= y_lo and lo[1] <= y_hi:
            ax_xz.add_patch(Rectangle(lo[[0, 2]], *(hi - lo)[[0, 2]], color="0.45", alpha=0.25))
    for cyl in scenario.static_cylinders:
        c = np.asarray(cyl.center, float)
        ax_xy.add_patch(Circle(c, cyl.radius, color="0.45"))
        if c[1] + cyl.radius >= y_lo and c[1] - cyl.radius <= y_hi:
            ax_xz.add_patch(Rectangle((c[0] - cyl.radius, cyl.z_min), 2 * cyl.radius, cyl.z_max - cyl.z_min,
                                      color="0.45", alpha=0.25))


def _draw_wind(ax_xy, wind) -> None:
    """Wind zones (box and an arrow along the zone's wind) and the mean wind's speed (top view)."""
    from matplotlib.patches import Rectangle

    for z in wind.zones:
        lo, hi = np.asarray(z.min, float), np.asarray(z.max, float)
        ax_xy.add_patch(Rectangle(lo[:2], *(hi - lo)[:2], color="tab:cyan", alpha=0.15, label="wind zone"))
        vel = np.asarray(z.velocity, float)
        ax_xy.arrow(*((lo[:2] + hi[:2]) / 2), *(vel[:2] * 0.3), width=0.06, color="tab:cyan")
    mean = np.asarray(wind.mean, float)
    if np.linalg.norm(mean[:2]) > 0:
        ax_xy.annotate(f"mean wind {np.linalg.norm(mean):.1f} m/s", xy=(0.99, 0.02), xycoords="axes fraction",
                       ha="right", fontsize=8, color="tab:cyan")


def _draw_tubes(ax_xy, ax_xz, tubes) -> None:
    """The FRS tubes ``[(P (n, 3), R (n,))]``: a band of half-width R around P in both views."""
    from matplotlib.patches import Polygon

    for i, (P, R) in enumerate(tubes):
        P, R = np.asarray(P, float), np.asarray(R, float)
        lab = "FRS tube d_q (plans in force)" if i == 0 else None
        ax_xy.add_patch(Polygon(_tube_polygon(P, R, (0, 1)), closed=True, color="tab:orange", alpha=0.3, lw=0, label=lab))
        ax_xz.add_patch(Polygon(np.vstack([P[:, [0, 2]] + [0, 1] * R[:, None], (P[:, [0, 2]] - [0, 1] * R[:, None])[::-1]]),
                                closed=True, color="tab:orange", alpha=0.3, lw=0))


def _draw_final_plan(ax_xy, ax_xz, tr, t_origin: float) -> None:
    """The final plan on top: bold, dashed, outlined, its start marked (label: its start time after t_origin)."""
    import matplotlib.patheffects as pe

    P = tr.position(np.linspace(tr.t0, tr.t_end, 200))
    halo = [pe.Stroke(linewidth=4.5, foreground="white"), pe.Normal()]
    lab = f"final plan (from t = {tr.t0 - t_origin:.1f} s)"
    ax_xy.plot(P[:, 0], P[:, 1], "--", color="navy", lw=2.4, path_effects=halo, label=lab, zorder=5)
    ax_xz.plot(P[:, 0], P[:, 2], "--", color="navy", lw=2.4, path_effects=halo, zorder=5)
    ax_xy.plot(*P[0, :2], "s", color="navy", ms=7, mec="white", zorder=6)
    ax_xz.plot(P[0, 0], P[0, 2], "s", color="navy", ms=7, mec="white", zorder=6)


def _draw_closest(ax_xy, ax_xz, closest) -> None:
    """Each moving obstacle where it was at the vehicle's closest approach, joined to the vehicle, with the gap."""
    from matplotlib.patches import Circle, Rectangle

    for i, c in enumerate(closest):
        o, v = np.asarray(c["position"], float), np.asarray(c["vehicle"], float)
        ax_xy.add_patch(Circle(o[:2], c["radius"], color="tab:red", alpha=0.55, zorder=4,
                               label="moving obstacle at closest approach" if i == 0 else None))
        ax_xy.plot([o[0], v[0]], [o[1], v[1]], "-", color="tab:red", lw=0.9, zorder=4)
        ax_xy.plot(*v[:2], "o", color="tab:red", mec="k", ms=5, zorder=6)
        ax_xy.annotate(f"obstacle {c['id']} at t = {c['t']:.1f} s\ngap {c['clearance']:.2f} m", xy=o[:2],
                       xytext=(10, 10), textcoords="offset points", fontsize=8, color="darkred", zorder=7,
                       bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": "tab:red", "alpha": 0.85})
        h = c.get("height")
        if h:
            ax_xz.add_patch(Rectangle((o[0] - c["radius"], o[2] - h / 2), 2 * c["radius"], h, color="tab:red", alpha=0.35))


def _draw_collisions_and_goals(ax_xy, ax_xz, events, goals) -> None:
    """A red cross at each collision event's position (both views), a star at each goal (top view)."""
    for e in events:
        if e.get("type") == "collision" and e.get("position") is not None:
            p = np.asarray(e["position"], float)
            ax_xy.plot(p[0], p[1], "x", color="red", ms=14, mew=3, label="collision", zorder=8)
            ax_xz.plot(p[0], p[2], "x", color="red", ms=14, mew=3, zorder=8)
    for g in goals:
        g = np.asarray(g, float)
        ax_xy.plot(g[0], g[1], "*", color="gold", ms=16, mec="k", label="goal", zorder=7)


def _label_axes(ax_xy, ax_xz, title: str) -> None:
    """Axis labels, the side view's note, one legend entry per label (top view) and the title."""
    ax_xy.set_aspect("equal")
    ax_xy.set_xlabel("x [m] (east)")
    ax_xy.set_ylabel("y [m] (north)")
    ax_xz.set_xlabel("x [m]")
    ax_xz.set_ylabel("z [m]")
    ax_xz.set_title("side view (obstacles within 1.5 m of the flown y range)", fontsize=8)
    h, lab = ax_xy.get_legend_handles_labels()
    uniq = dict(zip(lab, h))
    ax_xy.legend(uniq.values(), uniq.keys(), loc="upper left", fontsize=7.5, framealpha=0.85)
    ax_xy.set_title(title)
