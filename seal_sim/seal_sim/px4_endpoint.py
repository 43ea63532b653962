"""``px4_endpoint``: a PX4-like MAVLink vehicle on the seal_sim plant, in real time (no ROS needed).

    px4_endpoint                                   # udpout:127.0.0.1:14540, like PX4 SITL
    px4_endpoint --scenario default                # the scenario's wind, obstacles and events
    px4_endpoint --url udpout:127.0.0.1:14550 --set prearm_failure="GPS not ready" --duration 30

Events (mode changes, failsafes, refusals, scenario collisions/goals) go to stderr; on exit one
JSON line with the final status goes to stdout. Behaviour: ``seal_sim.core.px4_endpoint``.

Scenario clock: by default scenario time 0 (the moving obstacles start moving) is the take-off, the
first ODOMETRY message at least ``clock_start_height`` (0.3 m) above home; ``map_publisher_node``
starts its clock on the same message as it arrives on ``/seal/odom``, so no start time has to be
agreed and a slow ROS start-up costs the scenario nothing. Standalone (``--duration 30``, no
launcher) the same holds: the scenario begins when a client flies the vehicle. ``--set
clock_start=boot``: scenario time = time since start. ``--time-origin T`` (unix seconds, a fixed
handshake for scripted tests): wait until wall time T, then boot with scenario time = boot time (give the map
publisher ``time_origin:=T``).
"""
from __future__ import annotations

import argparse
import json
import signal
import sys
import time

import yaml
from seal_msgs_py.warmup import warm_up_packages

from .core.px4_endpoint import load_endpoint_config, make_endpoint


def _overrides(pairs) -> dict:
    out = {}
    for p in pairs or ():
        key, sep, val = p.partition("=")
        if not sep:
            raise ValueError(f"--set expects key=value, got {p!r}")
        out[key.strip()] = yaml.safe_load(val)
    return out


def run(config: str = "", url: str = "", scenario: str = "", seed: int | None = None, duration: float = 0.0,
        time_origin: float = 0.0, set_values=None, quiet: bool = False) -> dict:
    """Run the endpoint in real time until ``duration`` [s] (0: forever) or SIGINT/SIGTERM; returns the status."""
    if not 0.0 <= duration < float("inf"):  # NaN fails too (it would never compare >= now: run forever)
        raise ValueError(f"--duration must be a finite number of seconds >= 0, got {duration}")
    if not 0.0 <= time_origin < float("inf"):
        raise ValueError(f"--time-origin must be a finite unix time >= 0, got {time_origin}")
    over = _overrides(set_values)
    if url:
        over["url"] = url
    if time_origin > 0:
        over["clock_start"] = "boot"  # a fixed origin: scenario time 0 = boot = wall time time_origin
    cfg = load_endpoint_config(config or None, overrides=over)
    ep = make_endpoint(cfg, scenario, seed)
    stop = {"flag": False}
    # SIGINT and SIGTERM only set a flag: the loop ends at its next step and the status is always printed
    # (a KeyboardInterrupt raised somewhere inside a step of a starved process had left it running past 15 s)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.update(flag=True))
    if time_origin > 0:
        while time.time() < time_origin and not stop["flag"]:
            time.sleep(min(0.05, time_origin - time.time()))
    ep.open()
    say = (lambda s: None) if quiet else (lambda s: print(f"[px4_endpoint {ep.t:8.2f}] {s}", file=sys.stderr, flush=True))
    say(f"vehicle on {ep.link.url} (system {cfg.system_id}, signing {'on' if ep.link.signing else 'off'})")
    t0, wall0 = time.monotonic(), time.time()  # boot time 0 on the wall clock (for the scenario clock's origin)
    try:
        while not stop["flag"]:
            now = time.monotonic() - t0
            if duration and now >= duration:
                break
            ep.update(now)
            for e in ep.events:
                say(e)
            ep.events.clear()
            for e in getattr(ep.plant, "new_events", []):
                say(f"scenario event: {e['type']} at t={e['t']:.2f} s {e['details']}")
            if hasattr(ep.plant, "new_events"):
                ep.plant.new_events.clear()
            time.sleep(max(0.0, ep.dt - (time.monotonic() - t0 - now)))
    except KeyboardInterrupt:
        pass
    finally:
        ep.close()
    st = ep.status()
    st["clock_origin_unix"] = None if ep.clock_origin is None else wall0 + ep.clock_origin
    if hasattr(ep.plant, "sim"):
        st["scenario"] = ep.plant.sim.summary()
    return st


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="px4_endpoint", description=__doc__.split("\n")[0])
    ap.add_argument("--config", default="", help="endpoint YAML (default seal_sim/config/px4_endpoint.yaml)")
    ap.add_argument("--url", default="", help="MAVLink URL, e.g. udpout:127.0.0.1:14540")
    ap.add_argument("--scenario", default="", help="scenario name or file (default: bare plant, no obstacles)")
    ap.add_argument("--seed", type=int, default=None)
    ap.add_argument("--duration", type=float, default=0.0, help="stop after this many seconds (0: run until Ctrl-C)")
    ap.add_argument("--time-origin", type=float, default=0.0,
                    help="fixed unix time of scenario time 0 (waits for it; default: the take-off starts the scenario clock)")
    ap.add_argument("--set", dest="set_values", action="append", metavar="KEY=VALUE", help="override a config field")
    ap.add_argument("--quiet", action="store_true")
    a = ap.parse_args(argv)
    try:
        warm_up_packages(("seal_sim",))  # before the link opens: no compile inside its loop
    except KeyboardInterrupt:
        return 0  # Ctrl-C while the kernels load: nothing has started yet
    try:
        st = run(a.config, a.url, a.scenario, a.seed, a.duration, a.time_origin, a.set_values, a.quiet)
    except ValueError as e:
        print(f"px4_endpoint: {e}", file=sys.stderr)
        return 2
    print(json.dumps(st, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
