"""The flight report's timeline and map figures: every panel has data after a short headless flight,
missing series give "no data" panels (never an exception), a plotting failure is reported, and the
node-graph record reads the plan records, the MCAP log and the monitor."""
from types import SimpleNamespace

import numpy as np
import pytest

SHORT = {"time_limit": 3.5}  # the default scenario for 3.5 s: wind zone not reached, moving obstacle far


@pytest.fixture(scope="module")
def short_flight():
    import closed_loop

    return closed_loop.fly("default", overrides=SHORT, keep_trace=True)


def _png(path) -> bool:
    with open(path, "rb") as f:
        return f.read(8) == b"\x89PNG\r\n\x1a\n"


def test_every_panel_has_data_after_a_short_headless_flight(short_flight, tmp_path):
    import flight_record
    import flight_timeline

    r = short_flight
    rec = flight_record.from_closed_loop(r, title="short")
    logged = []
    has = flight_timeline.plot_timeline(tmp_path / "t.png", rec, log=logged.append)
    assert set(has) == set(flight_timeline.PANELS)
    assert all(has.values()), (has, logged)
    assert _png(tmp_path / "t.png") and (tmp_path / "t.png").stat().st_size > 30_000
    # the series behind the panels
    K = len(rec.t)
    assert K == len(r["trace"]["t"]) and K > 300
    assert np.all(np.isfinite(rec.clear_static)) and np.min(rec.clear_static) > 0.0
    assert abs(min(np.min(rec.clear_static), np.min(rec.clear_moving)) - r["min_clearance_m"]) < 0.02  # the simulator's min
    assert rec.closest and rec.closest[0]["id"] == 1 and np.isfinite(rec.closest[0]["clearance"])
    r_ego = rec.limits["r_ego"]
    radius = rec.err_radius[np.isfinite(rec.err_radius)]
    assert radius.size > K // 2 and np.all(radius >= -1e-9)
    ok = np.isfinite(rec.err_radius)
    assert np.mean(rec.err[ok] <= rec.err_radius[ok] + 1e-9) == pytest.approx(r["frs_coverage"])
    assert np.allclose(rec.req_static[ok], rec.err_radius[ok] + rec.limits["d_s"])
    assert rec.tubes and all(np.all(R >= r_ego - 1e-9) for _P, R in rec.tubes)
    assert np.nanmax(rec.speed) <= rec.limits["v_max"] * 1.2
    assert np.all((rec.thrust >= rec.limits["thrust_min"] - 1e-6) & (rec.thrust <= rec.limits["thrust_max"] + 1e-6))
    assert np.isfinite(rec.F_hat[-1]).all() and np.all(rec.bound[-1] > 0) and np.isfinite(rec.F_true).all()
    assert rec.plans[0]["why"] == "new goal" and len(rec.plans) == len(r["trajectories"])
    assert [e["type"] for e in rec.events] == ["time_limit"]


def test_headless_figures_write_the_map_and_the_timeline(short_flight, tmp_path):
    import flight_timeline

    out = flight_timeline.headless_figures(short_flight, tmp_path / "run.png", title="short")
    assert out["errors"] == [] and out["panels_without_data"] == []
    assert out["timeline"].endswith("run_timeline.png")
    for p in (tmp_path / "run.png", tmp_path / "run_timeline.png"):
        assert _png(p) and p.stat().st_size > 30_000


def test_missing_series_give_no_data_panels_not_errors(tmp_path):
    import flight_record
    import flight_timeline

    logged = []
    has = flight_timeline.plot_timeline(tmp_path / "empty.png", flight_record.FlightRecord(title="nothing"),
                                        log=logged.append)
    assert not any(has.values()) and _png(tmp_path / "empty.png")
    assert len([m for m in logged if "no data" in m]) == len(flight_timeline.PANELS)
    out = flight_timeline.write_figures(flight_record.FlightRecord(), None, tmp_path / "m.png", tmp_path / "t.png",
                                        log=logged.append)
    assert out["errors"] == [] and set(out["panels_without_data"]) == set(flight_timeline.PANELS)
    assert _png(tmp_path / "m.png")


def test_a_plotting_failure_is_reported_and_the_other_figure_still_written(short_flight, tmp_path, monkeypatch):
    import flight_timeline

    def broken(*a, **k):
        raise RuntimeError("disk full")

    monkeypatch.setattr(flight_timeline, "plot_timeline", broken)
    logged = []
    out = flight_timeline.headless_figures(short_flight, tmp_path / "run.png", log=logged.append)
    assert out["timeline"] is None and out["errors"] == ["timeline: RuntimeError: disk full"]
    assert out["map"] and _png(tmp_path / "run.png")
    assert any("disk full" in m for m in logged)


def _fake_monitor(r, t_off: float):
    """What the launcher's monitor holds for the headless flight ``r``, on a clock offset by t_off
    (as the node graph's /clock runs on across an episode restart); plan records as the planner
    node publishes them."""
    import dataclasses

    lim = r["limits"]
    trajs, states = [], []
    for p, tr in zip(r["plans"], r["trajectories"]):
        shifted = dataclasses.replace(tr, t0=tr.t0 + t_off)
        trajs.append(shifted)
        states.append({"mode": "execute", "message": p["message"], "t": p["t"] + t_off,
                       "plan": {"t0": shifted.t0, "delta": lim["delta"], "frs": True, "d_s": lim["d_s"], "d_c": lim["d_c"],
                                "r_ego": lim["r_ego"], "v_max": lim["v_max"],
                                "frs_radii": None if p["frs_radii"] is None else [float(x) for x in p["frs_radii"]]}})
    odom = [(t + t_off, p) for t, p in zip(r["trace"]["t"], r["trace"]["p"])]
    events = [dict(e, stamp=e["t"] + t_off) for e in r["events"]]
    return SimpleNamespace(odom=odom, trajectories=trajs, planner_states=states, events=events)


def test_graph_record_without_a_log_uses_the_monitor_and_names_what_is_missing(short_flight, tmp_path):
    import flight_record
    import flight_timeline

    t_off = 57.3
    mon = _fake_monitor(short_flight, t_off)
    rec = flight_record.from_graph(short_flight["scenario"], mon, t0=t_off, mcap_path=tmp_path / "none.mcap")
    assert rec.t[0] == pytest.approx(0.0) and rec.t_origin == t_off
    assert np.isfinite(rec.err_radius).mean() > 0.5  # radii from the planner's plan records
    assert rec.limits["d_c"] == short_flight["limits"]["d_c"] and rec.plans[0]["why"] == "new goal"
    assert rec.events[0]["t"] == pytest.approx(short_flight["events"][0]["t"])
    assert "no-record" in rec.missing["log"]
    has = flight_timeline.plot_timeline(tmp_path / "t.png", rec, log=lambda m: None)
    assert has["clearance"] and has["tracking"] and has["speed"]
    assert not (has["thrust"] or has["rates"] or has["force_y"])


def test_graph_record_reads_the_mcap_log(short_flight, tmp_path):
    """A log written as the launcher writes it (CDR + schemas): odometry, commands, disturbance
    estimate + bound, true force and moving obstacles come back on the flight's time axis."""
    pytest.importorskip("rclpy")
    import flight_record
    import flight_timeline
    from geometry_msgs.msg import TwistStamped, WrenchStamped
    from mcap_log import McapLog
    from rclpy.serialization import serialize_message
    from seal_msgs_py.types import Disturbance, Obstacle, State

    from seal_msgs_py import convert

    r, t_off = short_flight, 20.0
    tr = r["trace"]
    log = McapLog(tmp_path / "flight.mcap", metadata={"scenario": "default"})
    arr = r["scenario"].arrays()
    from seal_sim.core.obstacles import moving_obstacles

    for k, t in enumerate(tr["t"]):
        ts, ns = t + t_off, int((t + t_off) * 1e9)
        s = State(p=tr["p"][k], v=tr["v"][k], t=ts)
        log.write("/seal/sim/odom_true", "nav_msgs/msg/Odometry", serialize_message(convert.state_to_odometry(s)), ns, ns)
        c = TwistStamped(header=convert.header(ts, "base_link"))
        c.twist.linear.z, (c.twist.angular.x, c.twist.angular.y, c.twist.angular.z) = float(tr["thrust"][k]), tr["rates"][k]
        log.write("/seal/cmd", "geometry_msgs/msg/TwistStamped", serialize_message(c), ns, ns)
        if np.isfinite(tr["F_hat"][k]).all():
            f, rb = convert.disturbance_to_msgs(Disturbance(force=tr["F_hat"][k], bound=tr["bound"][k], t=ts))
            log.write("/seal/disturbance", "geometry_msgs/msg/WrenchStamped", serialize_message(f), ns, ns)
            log.write("/seal/disturbance/rate_bound", "geometry_msgs/msg/WrenchStamped", serialize_message(rb), ns, ns)
        w = WrenchStamped(header=convert.header(ts))
        w.wrench.force.x, w.wrench.force.y, w.wrench.force.z = (float(v) for v in tr["F_true"][k])
        log.write("/seal/sim/disturbance_true", "geometry_msgs/msg/WrenchStamped", serialize_message(w), ns, ns)
        if k % 5 == 0:
            obs = [Obstacle(id=o.id, position=o.position, velocity=o.velocity, radius=o.radius, height=o.height, t=ts)
                   for o in moving_obstacles(arr, t)]
            log.write("/seal/obstacles", "sensor_msgs/msg/PointCloud2", serialize_message(convert.obstacles_to_cloud(obs, ts)),
                      ns, ns)
    log.close()
    rec = flight_record.from_graph(r["scenario"], _fake_monitor(r, t_off), t0=t_off, mcap_path=tmp_path / "flight.mcap")
    assert not rec.missing, rec.missing
    assert len(rec.t_cmd) == len(tr["t"]) and np.allclose(rec.thrust, tr["thrust"])
    assert np.allclose(rec.speed, np.linalg.norm(tr["v"], axis=1), atol=1e-6)
    ok = np.isfinite(tr["F_hat"]).all(axis=1)
    assert np.allclose(rec.F_hat, tr["F_hat"][ok]) and np.allclose(rec.bound, tr["bound"][ok])
    assert rec.closest and rec.closest[0]["clearance"] == pytest.approx(
        flight_record.from_closed_loop(r).closest[0]["clearance"], abs=0.05)
    has = flight_timeline.plot_timeline(tmp_path / "t.png", rec, log=lambda m: None)
    assert all(has.values()), has


def test_no_frs_tube_when_the_frs_is_off(short_flight):
    import flight_record

    rec = flight_record.from_closed_loop(dict(short_flight, limits={**short_flight["limits"], "frs": False}))
    assert rec.tubes == [] and flight_record.from_closed_loop(short_flight).tubes
