#!/usr/bin/env python3
"""Start the SEAL-py node graph, fly a scenario, record it, and report.

``seal_launch.py [SCENARIO] [--real-time-factor R] [--headless] [--no-record] [--out DIR]
[--bridge URL|endpoint] [--bridge-param NAME:=VALUE]... [--px4-params sitl|hardware|FILE] [--truth auto|none|URL]
[--domain-id N] [--respawn]``

Starts one OS process per node — the same executables as ``ros2 run`` — with
``use_sim_time`` and each node's YAML: ``sim_node`` (or, with ``--bridge``, the MAVLink
bridge and the scenario's map publisher), ``observer_node``, ``controller_node``,
``planner_node``, each with ``autostart:=false``: the launcher drives their lifecycle (configure all,
activate the flight stack, then the vehicle; :func:`bring_up`) and waits until every node is ``active``
and odometry and commands flow, then sends the scenario's
goals on ``/goal_pose`` one after the other, and ends on the last goal reached, a
collision, the scenario's time limit, a node that died, the planner's proof that the goal is
unreachable (``reason`` "no_path: ..." in ``summary.json``), or Ctrl-C. Every child is stopped
with SIGINT, then SIGTERM after a grace period (process groups: no orphans).

Writes ``<out>/<timestamp>/``: ``flight.mcap`` (every topic, ROS 2 CDR + schemas),
``summary.json``, ``flight.png`` and ``logs/<node>.log``; prints a short summary. Exit
code 0 only if the flight succeeded.

ROS domain: ``--domain-id``, else ``$ROS_DOMAIN_ID``, else a random id in 1..101 (printed,
so RViz/Foxglove can join with ``export ROS_DOMAIN_ID=<id>``); discovery is limited to this
host. Two runs on one machine therefore do not see each other.
"""
from __future__ import annotations

import argparse
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

EXIT_GRACE_S = 5.0
# DDS domain d takes UDP ports 7400 + 250 d ... + 250: domains 28, 44 and 48 hold PX4 SITL's ports (offboard
# 14540+N / 14580+N, GCS 18570+N, SIH display 19410+N / 19450+N), so a random domain avoids them
FREE_DOMAINS = [d for d in range(1, 102) if d not in (28, 44, 48)]


def free_domain() -> int:
    """A random ROS domain id from :data:`FREE_DOMAINS` (``random.SystemRandom``: independent of any seed)."""
    return random.SystemRandom().choice(FREE_DOMAINS)


def _executable(name: str) -> str:
    exe = shutil.which(name, path=f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}")
    if exe is None:
        raise RuntimeError(f"executable '{name}' not found: run `make setup` (or source your colcon install)")
    return exe


def _ros_list(v) -> str:
    return "[" + ", ".join(f"{float(x)!r}" for x in v) + "]"


def free_udp_port() -> int:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def node_commands(scenario_path: str, sc, rtf: float, headless: bool, bridge: str | None, bridge_params=(),
                  px4_params: str | None = None, truth: str = "auto", vehicle: str | None = None,
                  node_params=()) -> dict[str, list[str]]:
    """name -> argv of every node of the graph (each node's own YAML plus these overrides).

    Simulator mode: ``sim_node`` owns ``/clock`` and every other node runs with ``use_sim_time``.
    Bridge mode: the nodes run on the wall clock (PX4 has no /clock); ``mavlink_bridge_node``
    talks to PX4 (or, with ``bridge == "endpoint"``, to seal_sim's PX4-like endpoint started
    here on a free loopback port), ``map_publisher_node`` publishes the scenario's map and
    moving obstacles (and judges the flight on ``/seal/events``), the bridge maps PX4's local
    origin to the scenario's start on the ground (``world_offset``) and takes off to the start
    height through the NMPC.

    Scenario clock in bridge mode: the take-off handshake (``clock_start: takeoff`` of the map
    publisher and the endpoint, see ``seal_sim.core.px4_known_map``): both start scenario time on
    the same odometry message, the first 0.3 m above the ground, so the graph's start-up time (a
    cold numba cache: ~40 s) is never charged to the scenario (what ``restart_episode`` does in
    simulator mode) and PX4 SITL/hardware need no start signal. A fixed origin (e.g. launch + 20 s)
    would race the start-up; ``px4_endpoint --time-origin`` and the map publisher's ``time_origin``
    offer one for scripted use.

    Bridge extras: ``bridge_params`` ("name:=value" strings) go to the bridge after the launcher's own
    (so they win); ``px4_params`` (a shipped set name or a YAML file) makes the bridge write those PX4
    parameters at link-up; ``truth`` gives the referee ground truth: ``auto`` = PX4 SIH's display link
    when the bridge URL is SIH's offboard port (``udpin:127.0.0.1:14540+N`` -> ``19410+N``), ``none``,
    or a URL.

    Vehicle: ``vehicle`` (a shipped name such as ``px4_sih`` or a YAML path, see
    ``seal_msgs_py.vehicle.vehicle_file``; None: the scenario's ``vehicle`` field, else the default
    ``vehicle.yaml``) is given as ``vehicle_config`` to every node of the flight stack (observer,
    controller, planner, bridge), so all of them model the same vehicle. The simulator's plant keeps
    its own parameters (the scenario's plant file).

    ``node_params``: "NODE:NAME:=VALUE" strings, each a ROS parameter for that node after the
    launcher's own (``controller:nmpc.force_rate_horizon:=0.2``); a node not in this graph or a
    malformed string is a ValueError.
    """
    from seal_msgs_py.vehicle import vehicle_file

    viz = str(not headless).lower()
    vfile = vehicle_file(vehicle) if vehicle else _scenario_vehicle(sc)
    vparam = ["-p", f"vehicle_config:={vfile}"] if vfile else []
    if bridge:
        cmds = _bridge_commands(scenario_path, sc, viz, bridge, bridge_params, px4_params, truth, vparam)
        timed: list[str] = []
    else:
        cmds = {"sim": [_executable("sim_node"), "--ros-args", "-p", f"scenario:={scenario_path}",
                        "-p", f"real_time_factor:={rtf}", "-p", f"publish_viz:={viz}", "-p", f"publish_truth:={viz}"]}
        timed = ["-p", "use_sim_time:=true"]
    cmds.update(_flight_stack_commands(sc, viz, timed, vparam))
    for k in cmds:  # the launcher drives the lifecycle (bring_up); a respawned node starts itself (respawn_argv)
        if k in NODE_NAMES:
            cmds[k] += ["-p", f"{AUTOSTART}false"]
    _add_node_params(cmds, node_params)
    return cmds


def _bridge_commands(scenario_path: str, sc, viz: str, bridge: str, bridge_params, px4_params: str | None, truth: str,
                     vparam: list[str]) -> dict[str, list[str]]:
    """Bridge mode's vehicle side (see :func:`node_commands`): the PX4-like endpoint (``bridge == "endpoint"``, on a
    free loopback port), the MAVLink bridge and the scenario's map publisher (the referee)."""
    cmds: dict[str, list[str]] = {}
    url = bridge
    if bridge == "endpoint":
        port = free_udp_port()
        url = f"udpin:127.0.0.1:{port}"
        cmds["endpoint"] = [_executable("px4_endpoint"), "--scenario", scenario_path, "--url", f"udpout:127.0.0.1:{port}",
                            "--quiet"]
    sx, sy, sz = (float(v) for v in sc.start.position)
    gz = float(sc.plant_params.ground_z)  # PX4 boots on the ground: its local origin is the start on the ground
    cmds["bridge"] = [_executable("mavlink_bridge_node"), "--ros-args", "-p", f"url:={url}", "-p", "takeoff_via:=trajectory",
                      "-p", f"takeoff_altitude:={sz - gz!r}", "-p", f"world_offset:={_ros_list([sx, sy, gz])}",
                      "-p", "takeoff_turn:=true", "-p", f"takeoff_yaw:={float(sc.start.yaw)!r}", *vparam]
    if px4_params:
        cmds["bridge"] += ["-p", f"px4_params:={px4_params}"]
    for kv in bridge_params:
        if ":=" not in kv or not kv.split(":=", 1)[0].strip():
            raise ValueError(f"--bridge-param wants NAME:=VALUE, got {kv!r}")
        cmds["bridge"] += ["-p", kv]
    from seal_sim.core.sih_truth import sih_truth_url

    truth_url = (sih_truth_url(url) if truth == "auto" and bridge != "endpoint" else None) if truth in ("auto", "none") else truth
    cmds["map_publisher"] = [_executable("map_publisher_node"), "--ros-args", "-p", f"scenario:={scenario_path}",
                             "-p", f"publish_viz:={viz}", "-p", "clock_start:=takeoff", "-p", "time_origin:=0.0"]
    if truth_url:  # (an empty "-p name:=" is refused by rcl)
        cmds["map_publisher"] += ["-p", f"truth_url:={truth_url}"]
    return cmds


def _flight_stack_commands(sc, viz: str, timed: list[str], vparam: list[str]) -> dict[str, list[str]]:
    """The observer's, controller's and planner's argv: ``timed`` (use_sim_time or nothing), the vehicle file
    (``vparam``) and the planner's map bounds from the scenario."""
    lo, hi = sc.bounds
    return {"observer": [_executable("observer_node"), "--ros-args", *timed, *vparam],
            "controller": [_executable("controller_node"), "--ros-args", *timed, *vparam],
            "planner": [_executable("planner_node"), "--ros-args", *timed, *vparam, "-p", f"publish_viz:={viz}",
                        "-p", f"map_min:={_ros_list(lo)}", "-p", f"map_max:={_ros_list(hi)}"]}


def _add_node_params(cmds: dict[str, list[str]], node_params) -> None:
    """Append each "NODE:NAME:=VALUE" of ``node_params`` to that node's argv; ValueError for a malformed string or a
    node not in ``cmds``."""
    for spec in node_params:
        node, sep, kv = str(spec).partition(":")
        if not sep or ":=" not in kv or not kv.split(":=", 1)[0].strip():
            raise ValueError(f"--param wants NODE:NAME:=VALUE, got {spec!r}")
        if node not in cmds:
            raise ValueError(f"--param {spec!r}: no node {node!r} in this graph (nodes: {', '.join(sorted(cmds))})")
        cmds[node] += ["-p", kv]


#: graph name -> ROS node name of every lifecycle node the launcher starts (the endpoint is no ROS node)
NODE_NAMES = {"sim": "sim_node", "bridge": "mavlink_bridge", "map_publisher": "map_publisher", "observer": "observer_node",
              "controller": "controller_node", "planner": "planner_node"}
AUTOSTART = "autostart:="
LAST_ACTIVE = ("sim", "bridge")  # the vehicle (simulator or PX4 link) is activated once the flight stack listens


def respawn_argv(argv: list[str]) -> list[str]:
    """The argv a respawned node starts with: ``autostart:=true``, so it configures and activates itself."""
    return [f"{AUTOSTART}true" if a == f"{AUTOSTART}false" else a for a in argv]


def _lifecycle_call(wait, group, clients, request, what: str, resend_s: float | None = None) -> dict:
    """``request`` to every node of ``group`` at once (``wait(what, ready)`` spins until ``ready()``); the
    responses. ``resend_s``: an idempotent request unanswered for that long [s, wall] is sent again (DDS
    can lose a response while a new client's endpoints are still being matched on a loaded machine)."""
    for k in group:
        wait(f"{k}'s lifecycle services", clients[k].service_is_ready)
    futs = {k: clients[k].call_async(request) for k in group}
    sent = dict.fromkeys(group, time.time())

    def answered() -> bool:
        for k, f in futs.items():
            if resend_s is not None and not f.done() and time.time() - sent[k] > resend_s:
                clients[k].remove_pending_request(f)
                futs[k], sent[k] = clients[k].call_async(request), time.time()
        return all(f.done() for f in futs.values())

    wait(what, answered)
    return {k: f.result() for k, f in futs.items()}


def bring_up(monitor, procs: dict, deadline: float) -> None:
    """Drive every lifecycle node of ``procs`` (started with ``autostart:=false``) to ``active``.

    Waits for each node's ``/<node>/change_state`` service, configures all of them at once (each warms
    its kernels up and builds its core; in parallel, so the start-up costs the slowest node's), then
    activates the flight stack and after it the simulator or the bridge, and checks
    ``/<node>/get_state`` says ``active`` for every node. RuntimeError naming the node if one exits,
    refuses a transition or is not done by wall time ``deadline``.
    """
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState, GetState

    nodes = [k for k in procs if k in NODE_NAMES]
    change = {k: monitor.create_client(ChangeState, f"/{NODE_NAMES[k]}/change_state") for k in nodes}
    get = {k: monitor.create_client(GetState, f"/{NODE_NAMES[k]}/get_state") for k in nodes}

    def wait(what: str, ready) -> None:
        while not ready():
            dead = [k for k, p in procs.items() if not p.alive()]
            if dead:
                raise RuntimeError(f"node(s) {dead} exited during start-up ({what})")
            if time.time() > deadline:
                raise RuntimeError(f"graph not up: {what} not done after the start-up timeout")
            monitor.spin_for(0.1)

    try:
        first = [k for k in nodes if k not in LAST_ACTIVE]
        for group, tid, what in ((nodes, Transition.TRANSITION_CONFIGURE, "configure"),
                                 (first, Transition.TRANSITION_ACTIVATE, "activate"),
                                 ([k for k in nodes if k in LAST_ACTIVE], Transition.TRANSITION_ACTIVATE, "activate")):
            res = _lifecycle_call(wait, group, change, ChangeState.Request(transition=Transition(id=tid)), what)
            failed = sorted(k for k, r in res.items() if not r.success)
            if failed:  # the node logged why: its last lines
                why = "; ".join(f"{k}: {' '.join(procs[k].tail(1)) or 'no log'}" for k in failed)
                raise RuntimeError(f"node(s) {failed} refused to {what} ({why})")
        states = {k: r.current_state.label for k, r in _lifecycle_call(wait, nodes, get, GetState.Request(), "get_state", 2.0).items()}
        if any(v != "active" for v in states.values()):
            raise RuntimeError(f"graph not up: lifecycle states {states}")
    finally:
        for c in [*change.values(), *get.values()]:
            monitor.destroy_client(c)


def wait_graph_up(monitor, procs: dict, startup_timeout: float, quiet: bool, wall0: float) -> None:
    """Configure and activate every node (:func:`bring_up`), then wait until odometry, commands and the
    planner's state flow; RuntimeError saying what is missing after ``startup_timeout`` [s, wall]."""
    from seal_msgs_py import topics

    expected = {NODE_NAMES[k] for k in procs if k in NODE_NAMES}
    deadline = time.time() + startup_timeout
    bring_up(monitor, procs, deadline)
    _progress(f"every node active after {time.time() - wall0:.1f} s wall", quiet)
    while time.time() < deadline:
        monitor.spin_for(0.2)
        dead = [k for k, p in procs.items() if not p.alive()]
        if dead:
            raise RuntimeError(f"node(s) {dead} exited during start-up")
        names = set(monitor.get_node_names())
        if expected <= names and monitor.odom and {topics.CMD, topics.PLANNER_STATE} <= set(monitor.first_seen):
            break  # nodes discovered, odometry and commands flow, the planner has loaded its kernels
    else:
        names = set(monitor.get_node_names())
        raise RuntimeError(f"graph not up after {startup_timeout:.0f} s: missing nodes {sorted(expected - names)}, "
                           f"odometry {'ok' if monitor.odom else 'missing'}, commands "
                           f"{'ok' if topics.CMD in monitor.first_seen else 'missing'}, planner state "
                           f"{'ok' if topics.PLANNER_STATE in monitor.first_seen else 'missing'}")
    _progress(f"graph up after {time.time() - wall0:.1f} s wall", quiet)


def _scenario_vehicle(sc) -> str:
    """The scenario's own vehicle file for the flight stack ("" = the default vehicle.yaml)."""
    from seal_sim.core.scenario import vehicle_file as scenario_vehicle_file

    return scenario_vehicle_file(sc)


def wait_for_service(monitor, cli, deadline: float, poll: float = 0.1) -> bool:
    """Spin the monitor until the service of client ``cli`` is ready or wall time ``deadline`` [s, time.time()] passes."""
    while not cli.service_is_ready() and time.time() < deadline:
        monitor.spin_for(poll)
    return cli.service_is_ready()


def call_service(monitor, cli, request, deadline: float, what: str, poll: float = 0.1):
    """Call the service of client ``cli`` once it is ready and wait for the answer, spinning the monitor, until wall
    time ``deadline``: the response, or None if none came in time; RuntimeError naming ``what`` if it never appeared."""
    if not wait_for_service(monitor, cli, deadline, poll):
        raise RuntimeError(f"{what} service {cli.srv_name} did not appear")
    fut = cli.call_async(request)
    while not fut.done() and time.time() < deadline:
        monitor.spin_for(poll)
    return fut.result() if fut.done() else None


def restart_episode(monitor, timeout: float = 20.0):
    """Simulator mode: restart the scenario (``/seal/sim/reset``) once the graph is up, so start-up
    time (first-run numba compilation can take a minute) is not charged to the scenario's time
    limit and the moving obstacles start where the scenario says. /clock stays monotonic."""
    from std_srvs.srv import Trigger

    from seal_msgs_py import topics

    res = call_service(monitor, monitor.create_client(Trigger, topics.SIM_RESET), Trigger.Request(), time.time() + timeout,
                       "the simulator's", poll=0.05)
    if res is None or not res.success:
        raise RuntimeError("the simulator did not restart the episode")
    monitor.spin_for(0.3)  # odometry of the new episode
    monitor.reset_flight()  # events and odometry of the start-up phase (e.g. a time limit) are not the flight's


OBSERVER_STATUS = "seal_observer: gpio"


def wait_settled(monitor, quiet: bool, timeout: float = 10.0) -> bool:
    """Wait (at most ``timeout`` wall seconds) until the observer reports its estimate settled
    after the episode (re)start: before that its bound b_bar is the warm-up value, the planner's
    reachable set is wide and a first goal near obstacles or the ground is refused."""
    def total() -> int:  # statuses received so far (the monitor keeps only the recent ones)
        return getattr(monitor, "diagnostics_total", len(monitor.diagnostics))

    n0 = total()
    end = time.time() + timeout
    while time.time() < end:
        new = total() - n0
        if new > 0 and any(d["name"] == OBSERVER_STATUS and d["message"] == "settled" for d in list(monitor.diagnostics)[-new:]):
            return True
        monitor.spin_for(0.1)
    _progress(f"the observer did not report 'settled' within {timeout:.0f} s: sending the goal anyway", quiet)
    return False


def _takeoff_events(monitor) -> None:
    """A crash or leaving the map during the take-off ends it (RuntimeError with what the referee saw), and so does
    the vehicle's odometry stopping (the link-loss rule of the flight holds from the take-off on)."""
    if monitor.odom_wall and odometry_age(monitor) > ODOM_LOSS_S:
        raise RuntimeError(f"link lost: no odometry from the vehicle for {odometry_age(monitor):.1f} s (during the take-off)")
    for ev in monitor.events:
        if ev.get("type") in ("collision", "out_of_bounds"):
            what = "left the map" if ev["type"] == "out_of_bounds" else f"collision ({ev.get('details', {}).get('obstacle')})"
            raise RuntimeError(f"take-off failed: {what} at {ev.get('position')}")


def take_off(monitor, sc, timeout: float = 40.0):
    """Bridge mode: ask the bridge to take off (NMPC climb) and wait until near the start height."""
    from std_srvs.srv import Trigger

    cli = monitor.create_client(Trigger, "/mavlink_bridge/takeoff")
    end = time.time() + timeout
    while True:  # "busy: ..." (e.g. PX4 parameters being written) is retried until the timeout
        res = call_service(monitor, cli, Trigger.Request(), end, "the bridge's")
        if res is not None and res.success:
            break
        msg = res.message if res is not None else "no answer"
        if not msg.startswith("busy") or time.time() > end:
            raise RuntimeError(f"take-off refused: {msg}")
        monitor.spin_for(1.0)
    z_need = float(sc.start.position[2]) - 0.2
    while time.time() < end:
        monitor.spin_for(0.1)
        _takeoff_events(monitor)
        if monitor.odom and monitor.odom[-1][1][2] > z_need:
            break
    else:
        raise RuntimeError(f"take-off: not above {z_need:.2f} m after {timeout:.0f} s")
    # the climb (and its turn to the start heading) ends in a hold: the first plan starts from a calm vehicle
    import numpy as np

    t_up = time.time()
    calm_end = t_up + 12.0
    while time.time() < calm_end:
        monitor.spin_for(0.1)
        _takeoff_events(monitor)
        (t0, p0), (t1, p1) = monitor.odom[max(0, len(monitor.odom) - 20)], monitor.odom[-1]
        speed = float(np.linalg.norm(p1 - p0) / max(t1 - t0, 1e-3))
        # >= 5 s up: the bridge's take-off reference turns to the start heading in its 5 s hold
        if time.time() - t_up >= 5.0 and t1 - t0 > 0.1 and speed < 0.25 and abs(p1[2] - float(sc.start.position[2])) < 0.15:
            return


ODOM_LOSS_S = 1.5  # bridge mode: no odometry for this long (wall) ends the run ("link lost")


def odometry_age(monitor) -> float:
    """Wall seconds since the last /seal/odom (inf before the first)."""
    return (time.perf_counter_ns() - monitor.odom_wall[-1]) * 1e-9 if monitor.odom_wall else float("inf")


def land_and_wait(monitor, quiet: bool, timeout: float = 45.0) -> tuple[bool, str]:
    """Bridge mode, end of a run: ask the bridge to land (AUTO.LAND, ``MAV_CMD_NAV_LAND``) and wait until
    PX4 reports the vehicle disarmed (it disarms itself after touch-down, ``COM_DISARM_LAND``).
    Returns (landed and disarmed, what happened). Nothing is stopped before this returns."""
    from std_srvs.srv import Trigger

    vs = monitor.vehicle_status
    if vs is None or time.time() - monitor.vehicle_status_wall > 2.0:
        return False, "no vehicle status from the bridge: not landed by the launcher"
    if not vs["armed"]:
        return True, "already disarmed"
    cli = monitor.create_client(Trigger, "/mavlink_bridge/land")
    t0 = end = time.time()
    end += timeout
    wait_for_service(monitor, cli, t0 + 5.0)
    sent = False
    while time.time() < end:
        if not sent and cli.service_is_ready():
            fut = cli.call_async(Trigger.Request())
            sent = True
            _progress("end of run: landing (AUTO.LAND), waiting for PX4 to disarm", quiet)
        monitor.spin_for(0.2)
        vs = monitor.vehicle_status
        if vs is not None and not vs["armed"]:
            return True, f"landed and disarmed {time.time() - t0:.1f} s after the land request"
        if odometry_age(monitor) > ODOM_LOSS_S:
            return False, "link lost while landing"
        if sent and fut.done() and not fut.result().success:
            return False, f"land refused: {fut.result().message}"
    return False, f"not disarmed {timeout:.0f} s after the land request"


CONTROL_LOOP = ("sim", "bridge", "controller")  # the processes the 100 Hz loop runs through
#: the processes at real-time priority (``rt_priority``): the loop and what feeds it every tick (the observer's
#: estimate is dropped by the controller after 0.2 s; the endpoint is the vehicle in endpoint mode)
RT_NODES = CONTROL_LOOP + ("observer", "endpoint")
# --respawn: a restarted node is back (its downtime ends) at the first message on its output topic after
# the restart; a node not listed here is back when its new process starts
NODE_OUTPUT = {"bridge": "/seal/odom", "controller": "/seal/cmd", "observer": "/seal/disturbance",
               "planner": "/seal/planner/state"}
# never respawned: a new simulator (or PX4-like endpoint) is a new episode, the vehicle back at the start
VEHICLE_SIMS = {"sim": "the simulator", "endpoint": "the PX4-like endpoint (the simulated vehicle)"}


def cpu_layout(names: list[str], mode: str = "auto") -> dict[str, set[int]]:
    """CPU sets for the children and the launcher (``"launcher"``); empty = no pinning.

    ``auto`` with two or more usable CPUs: the control loop (simulator or bridge, and the
    controller) gets the last CPU to itself, everything else (observer, planner, map publisher,
    endpoint, the launcher's monitor) the others, so the odometry -> command path never waits
    behind a planner burst or the other nodes' wake-ups on the same odometry message (what
    real-time stacks do with ``isolcpus``/``taskset``). Measured on 2 cores, default scenario,
    ``seal_bench.py graph``: loop latency p50 2.1 ms / p99 3.9-5.0 ms pinned vs 2.9 / 6.9-9.1 ms
    unpinned. ``none``: the scheduler places everything.
    """
    if mode not in ("auto", "none"):
        raise ValueError(f"cpu layout must be 'auto' or 'none', got {mode!r}")
    try:
        cpus = sorted(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # not Linux
        return {}
    if mode == "none" or len(cpus) < 2:
        return {}
    control, rest = {cpus[-1]}, set(cpus[:-1])
    out = {n: (control if n in CONTROL_LOOP else rest) for n in names}
    out["launcher"] = rest
    return out


RT_PRIORITY = 10  #: SCHED_RR priority of the control loop with ``--rt-priority auto`` (PX4's own tasks use far more)


def rt_priority(mode="auto") -> tuple[int, str]:
    """``(priority, note)`` the control-loop processes (``RT_NODES``) run at: SCHED_RR ``priority``
    (1-98) or 0 for the normal scheduler.

    A Python control loop on a busy machine waits behind every other runnable process: against real
    PX4 SIH with the machine at load ~12 (other jobs on 2 cores) odometry reached the controller
    70 ms (p50) to 285 ms (p90) late, every take-off of 6 failed; the same load with the control loop at
    SCHED_RR: 99 commands/s, odometry -> command p50 2 ms, tracking 0.086 m. ``auto``: ``RT_PRIORITY`` when the
    launcher may use real-time scheduling (root, CAP_SYS_NICE, or an ``rtprio`` limit in
    /etc/security/limits.conf), else 0 with a note saying why; ``none`` or 0: never; an integer:
    that priority, a ValueError if not permitted. The kernel's RT throttling
    (/proc/sys/kernel/sched_rt_runtime_us, 95 % by default) leaves the rest of the machine running
    even if a node spun; the loop is pinned to its own CPU anyway (``cpu_layout``)."""
    if mode in (None, "none", 0, "0"):
        return 0, "normal scheduler (--rt-priority none)"
    want = RT_PRIORITY if mode == "auto" else mode
    try:
        want = int(want)
    except (TypeError, ValueError):
        raise ValueError(f"--rt-priority must be auto, none or an integer 1-98, got {mode!r}") from None
    if not 1 <= want <= 98:
        raise ValueError(f"--rt-priority must be 1-98, got {want}")
    try:  # probe on this process, then restore its policy
        old_policy, old_param = os.sched_getscheduler(0), os.sched_getparam(0)
        os.sched_setscheduler(0, os.SCHED_RR, os.sched_param(want))
        os.sched_setscheduler(0, old_policy, old_param)
    except (AttributeError, OSError) as e:
        why = (f"real-time priority not permitted ({e.__class__.__name__}): the control loop runs at normal priority "
               "(allow it with an rtprio limit in /etc/security/limits.conf or CAP_SYS_NICE)")
        if mode != "auto":
            raise ValueError(why) from None
        return 0, why
    return want, f"control loop ({', '.join(RT_NODES)}) at SCHED_RR priority {want}"


def _self_cpu_s() -> float:
    """CPU seconds (user + system) of this process so far: the monitor's cost."""
    import resource

    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def _progress(msg: str, quiet: bool):
    if not quiet:
        print(f"[seal_launch] {msg}", file=sys.stderr, flush=True)


def warm_numba_cache(quiet: bool = False) -> None:
    """Compile every numba kernel in one process before the nodes start, if the cache is cold.

    Nodes started together on a cold cache would each compile the same kernels at once (slower on
    few cores, and racing on the cache files; ``seal_msgs_py.warmup``). A warm cache is detected
    from file stamps alone, so this costs nothing on later runs. A failure is reported and the
    launch goes on: every node warms up its own kernels again at start and reports what fails.
    """
    from seal_msgs_py import warmup

    if warmup.cache_is_warm():
        return
    _progress("numba cache is cold (first run or changed sources): compiling every kernel once "
              "before the nodes start (about a minute on 2 cores)", quiet)
    r = subprocess.run([sys.executable, "-m", "seal_msgs_py.warmup"], capture_output=True, text=True)
    if r.returncode != 0:
        tail = "\n    ".join((r.stderr or r.stdout).strip().splitlines()[-6:])
        _progress(f"warm-up failed (exit {r.returncode}); the nodes will compile their own kernels:\n    {tail}", quiet)
    else:
        _progress(r.stdout.strip().splitlines()[-1] if r.stdout.strip() else "numba kernels ready", quiet)


MAX_DOMAIN_ID = 232  # largest ROS_DOMAIN_ID on Linux (DDS port arithmetic); 0..101 avoids ephemeral ports


def check_options(real_time_factor: float, out, domain_id: int | None, startup_timeout: float) -> None:
    """ValueError (one line, naming the option) for launcher options that cannot work; checked
    before anything starts, so a typo never leaves a half-started graph or a stray run folder."""
    if not isinstance(real_time_factor, (int, float)) or not 0.0 < real_time_factor <= 1000.0:  # (NaN fails too)
        raise ValueError(f"--real-time-factor must be > 0 and <= 1000, got {real_time_factor}")
    if not isinstance(startup_timeout, (int, float)) or not 0.0 < startup_timeout <= 3600.0:
        raise ValueError(f"--startup-timeout must be > 0 and <= 3600 s, got {startup_timeout}")
    if domain_id is None and os.environ.get("ROS_DOMAIN_ID"):
        try:
            domain_id = int(os.environ["ROS_DOMAIN_ID"])
        except ValueError:
            raise ValueError(f"$ROS_DOMAIN_ID must be an integer, got {os.environ['ROS_DOMAIN_ID']!r}") from None
        what = "$ROS_DOMAIN_ID"
    else:
        what = "--domain-id"
    if domain_id is not None and not 0 <= domain_id <= MAX_DOMAIN_ID:
        raise ValueError(f"{what} must be in 0..{MAX_DOMAIN_ID}, got {domain_id}")
    p = Path(out)
    if p.exists() and not p.is_dir():
        raise ValueError(f"--out {out}: not a folder (the run folder is created inside it)")


@dataclass
class _RunState:
    """What one launcher run shares between its phases: the graph, the flight's progress and how it ended."""

    monitor: Any
    procs: dict
    sc: Any
    quiet: bool
    ledger: Any  # run_stats.RespawnLedger: deaths, restarts and downtime per node (time.monotonic())
    wall0: float
    mono0: float
    outcome: str = "failed"
    reason: str = ""
    died: list = field(default_factory=list)
    landed_disarmed: bool | None = None
    landing: str = ""
    t_goal_sent: float | None = None  # sim time of the first goal (start of the metric window)
    t_goal_done: float | None = None  # sim time the last goal was reached while holding (hold_after_goal)
    wall_goal: float | None = None
    cpu_goal: float | None = None
    goal_idx: int = 0
    last_send: float = 0.0
    reached: int = 0
    n_traj_at_goal: int = 0
    killed: set = field(default_factory=set)
    killed_unix: dict = field(default_factory=dict)  # fault injection (kill_after): wall time of each kill
    t_end: float = 0.0
    wall_end: float = 0.0
    mono_end: float = 0.0
    cpu_end: float = 0.0


def run(scenario: str = "default", real_time_factor: float = 1.0, headless: bool = False, record: bool = True,
        out: str = "runs", bridge: str | None = None, domain_id: int | None = None, respawn: bool = False,
        startup_timeout: float = 180.0, cpu_layout_mode: str = "auto", quiet: bool = False, plot: bool = True, kill_after: dict | None = None,
        max_sim_time: float | None = None, hold_after_goal: bool = False, bridge_params=(), px4_params: str | None = None,
        truth: str = "auto", land: bool = True, vehicle: str | None = None, rt_priority_mode="auto",
        node_params=()) -> dict:
    """Fly ``scenario`` through the node graph; returns the summary dict (also written to summary.json).

    kill_after: ``{"planner": 6.0}`` kills that node (SIGKILL) after so many simulated seconds
    of flight — the fault-injection hook the graph tests use. max_sim_time: end the run after
    so many simulated seconds of flight (the graph benchmark; the run then counts as failed
    unless the goal was reached before). hold_after_goal (with max_sim_time): after the last goal
    keep the graph running, holding there, until max_sim_time (the benchmark's fixed duration).

    ``vehicle``, ``node_params``: see :func:`node_commands`; ``rt_priority_mode``: the
    control loop's scheduling, see :func:`rt_priority`.
    Bridge mode: ``bridge_params``, ``px4_params``, ``truth`` see :func:`node_commands`. The run also ends
    within ``ODOM_LOSS_S`` of the vehicle's odometry stopping (reason "link lost: ..."); at the end
    (``land``, default) the launcher lands the vehicle through the bridge and waits for PX4's disarm
    before it stops any node (``landed_disarmed`` and ``landing`` in the summary).
    """
    path, sc = _checked_scenario(scenario, real_time_factor, out, domain_id, startup_timeout)
    run_dir = _new_run_dir(out)
    domain_id, env = _ros_environment(domain_id)
    _progress(f"scenario {path}; run folder {run_dir}; ROS_DOMAIN_ID={domain_id}", quiet)
    log, monitor, prev_handlers = _start_monitor(run_dir, path, domain_id, record, bridge)
    from rclpy.executors import ExternalShutdownException
    from run_stats import RespawnLedger

    commands = node_commands(path, sc, real_time_factor, headless, bridge, bridge_params, px4_params, truth, vehicle,
                             node_params)
    procs, layout, own_cpus, rt = _node_processes(commands, run_dir, env, cpu_layout_mode, rt_priority_mode, quiet)
    st = _RunState(monitor, procs, sc, quiet, RespawnLedger(), wall0=time.time(), mono0=time.monotonic())
    try:
        _bring_up_and_settle(st, startup_timeout, bridge)
        _fly_goals(st, bridge, real_time_factor, respawn, kill_after, max_sim_time, hold_after_goal)
    except (KeyboardInterrupt, ExternalShutdownException):
        st.reason = "interrupted (Ctrl-C or SIGTERM)"
        monitor.interrupted = False  # the landing and stopping below spin the monitor again
    except RuntimeError as e:
        st.reason = str(e)
        print(f"[seal_launch] {e}", file=sys.stderr)
    finally:
        _end_flight(st)
        if bridge and land and "bridge" in procs and procs["bridge"].alive():
            _land(st)
        _stop_graph(st, prev_handlers, own_cpus, log)
    summary = _run_summary(st, run_dir, domain_id, bridge, layout, rt)
    _write_report(st, summary, run_dir, path, bridge, plot, log)
    # the ROS side goes last: rclpy's EventsExecutor can crash while a node is destroyed (a segfault in
    # destroy_node was seen once at the end of a run), and by now the summary, plots and MCAP are written
    _close_ros(monitor)
    return summary


def _checked_scenario(scenario: str, real_time_factor: float, out, domain_id: int | None, startup_timeout: float):
    """``(path, scenario)`` of the scenario name or file; ValueError for a scenario without goals or bad launcher
    options (:func:`check_options`), before anything starts."""
    from seal_sim.core.scenario import load_scenario, scenario_path

    path = str(scenario_path(scenario))
    sc = load_scenario(path)
    if not sc.goals:
        raise ValueError(f"{path}: the scenario has no goals to fly to")
    check_options(real_time_factor, out, domain_id, startup_timeout)
    return path, sc


def _new_run_dir(out) -> Path:
    """A new ``<out>/<timestamp>[-n]/`` with its ``logs/`` folder."""
    run_dir = Path(out) / time.strftime("%Y%m%d-%H%M%S")
    n = 1
    while run_dir.exists():
        run_dir = Path(out) / (time.strftime("%Y%m%d-%H%M%S") + f"-{n}")
        n += 1
    (run_dir / "logs").mkdir(parents=True)
    return run_dir


def _ros_environment(domain_id: int | None) -> tuple[int, dict]:
    """Set this process's ROS domain (``domain_id``, else $ROS_DOMAIN_ID, else a random free one) and host-only
    discovery; returns ``(domain_id, env)``, the children's environment."""
    if domain_id is None:
        domain_id = int(os.environ["ROS_DOMAIN_ID"]) if os.environ.get("ROS_DOMAIN_ID") else free_domain()
    os.environ["ROS_DOMAIN_ID"] = str(domain_id)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    return domain_id, env


def _start_monitor(run_dir: Path, path: str, domain_id: int, record: bool, bridge: str | None):
    """rclpy, the MCAP log (None without ``record``) and the graph monitor; the launcher's SIGINT/SIGTERM handlers.
    Returns ``(log, monitor, previous signal handlers)``."""
    import rclpy
    from graph_monitor import GraphMonitor
    from mcap_log import McapLog
    from rclpy.signals import SignalHandlerOptions

    # the launcher owns SIGINT/SIGTERM (no rclpy handler: it would shut the context down under the
    # monitor and lose the run): both raise KeyboardInterrupt, and the run ends through the normal
    # path, landing (bridge mode), stopping every node and writing summary.json, plot and MCAP
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    log = McapLog(run_dir / "flight.mcap", metadata={"scenario": path, "domain_id": domain_id}) if record else None
    monitor = GraphMonitor(log=log, use_sim_time=not bridge)

    def on_signal(signum, frame):  # also remembered on the monitor: an interrupt raised inside a callback is re-raised
        monitor.interrupted = True
        raise KeyboardInterrupt(f"signal {signum}")

    prev_handlers = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    return log, monitor, prev_handlers


def _node_processes(commands: dict, run_dir: Path, env: dict, cpu_layout_mode: str, rt_priority_mode, quiet: bool):
    """The (not yet started) NodeProcess of every command, placed on CPUs (:func:`cpu_layout`; the launcher's own
    affinity is set here and restored when the run ends) and at real-time priority (:func:`rt_priority`); warms
    the numba cache first. Returns ``(procs, layout, the launcher's previous CPUs or None, priority)``."""
    from node_process import NodeProcess

    layout = cpu_layout(list(commands), cpu_layout_mode)
    own_cpus = os.sched_getaffinity(0) if layout else None
    if layout.get("launcher"):
        os.sched_setaffinity(0, layout["launcher"])
    warm_numba_cache(quiet)
    rt, rt_note = rt_priority(rt_priority_mode)
    _progress(rt_note, quiet)
    procs = {name: NodeProcess(name, argv, run_dir / "logs", env, layout.get(name), rt if name in RT_NODES else 0)
             for name, argv in commands.items()}
    return procs, layout, own_cpus, rt


def _bring_up_and_settle(st: _RunState, startup_timeout: float, bridge: str | None) -> None:
    """Start every node, bring the graph up, start the scenario (take-off in bridge mode, else a new episode) and
    wait for the observer to settle."""
    monitor = st.monitor
    for p in st.procs.values():
        p.start()
    _progress(f"started {', '.join(f'{k} (pid {p.pid})' for k, p in st.procs.items())}", st.quiet)
    wait_graph_up(monitor, st.procs, startup_timeout, st.quiet, st.wall0)
    if bridge:  # the scenario clock (endpoint, map publisher/referee) starts at the take-off: nothing to restart
        take_off(monitor, st.sc)
        _progress("took off through the bridge; the scenario clock started at the take-off", st.quiet)
    else:
        restart_episode(monitor)
    wait_settled(monitor, st.quiet)


def _fly_goals(st: _RunState, bridge: str | None, real_time_factor: float, respawn: bool, kill_after: dict | None,
               max_sim_time: float | None, hold_after_goal: bool) -> None:
    """Send the scenario's goals in order and watch the graph until an end condition (``st.reason``)."""
    monitor = st.monitor
    st.t_goal_sent = monitor.sim_time()
    monitor.start_window(st.t_goal_sent)
    st.wall_goal = time.time()
    for p in st.procs.values():
        p.sample_cpu()
        p.cpu_at_goal = p.cpu_s
    st.cpu_goal = _self_cpu_s()
    st.n_traj_at_goal = monitor.trajectory_count
    wall_limit = time.time() + st.sc.time_limit / max(real_time_factor, 1e-3) * 2.0 + 60.0
    while True:
        now = time.time()
        _send_goal_when_due(st, now)
        monitor.spin_for(0.1)
        for p in st.procs.values():
            p.sample_cpu()
        _inject_faults(st, kill_after)
        _handle_deaths(st, respawn)
        _report_back(st)
        if (_graph_broken(st, respawn, kill_after) or _flight_ended(st, max_sim_time, hold_after_goal)
                or (bridge and _vehicle_lost(st)) or _limits_reached(st, now, wall_limit, max_sim_time, kill_after)):
            break


def _send_goal_when_due(st: _RunState, now: float) -> None:
    """(Re)send the current goal once a second until the planner answers it with a new trajectory."""
    m = st.monitor
    if st.goal_idx < len(st.sc.goals) and m.trajectory_count == st.n_traj_at_goal and now - st.last_send > 1.0:
        m.send_goal(st.sc.goals[st.goal_idx])
        st.last_send = now


def _inject_faults(st: _RunState, kill_after: dict | None) -> None:
    """Fault injection: SIGKILL each node of ``kill_after`` once its simulated seconds of flight have passed."""
    for name, t_kill in (kill_after or {}).items():
        if name not in st.killed and st.monitor.sim_time() - st.t_goal_sent >= t_kill:
            _progress(f"fault injection: killing {name}", st.quiet)
            os.killpg(st.procs[name].pid, 9)
            st.killed.add(name)
            st.killed_unix[name] = time.time()


def _record_death(st: _RunState, k: str) -> None:
    """Count node ``k`` as dead and print its exit code and last log lines."""
    p = st.procs[k]
    st.died.append(k)
    st.ledger.died(k, p.exit_code, time.monotonic())
    tail = "\n    ".join(p.tail(15))
    print(f"[seal_launch] node '{k}' died (exit {p.exit_code}); last log lines:\n    {tail}", file=sys.stderr)


def _handle_deaths(st: _RunState, respawn: bool) -> None:
    """Record every node that died since the last look; with ``respawn`` restart it (``autostart:=true``) unless it
    was killed on purpose or is the vehicle's simulator (``VEHICLE_SIMS``)."""
    for k in [k for k, p in st.procs.items() if not p.alive() and k not in st.died]:
        _record_death(st, k)
        if respawn and k not in st.killed and k not in VEHICLE_SIMS:
            p = st.procs[k]
            p.argv = respawn_argv(p.argv)
            p.start()
            st.ledger.restarted(k, time.monotonic())
            if k not in NODE_OUTPUT:
                st.ledger.back(k, time.monotonic())
            st.died.remove(k)
            _progress(f"respawned {k}", st.quiet)


def _report_back(st: _RunState) -> None:
    """Say when a respawned node's output topic (``NODE_OUTPUT``) is back, and after how long."""
    for k in st.procs:
        down = st.ledger.output(k, st.monitor.last_rx.get(NODE_OUTPUT.get(k, "")))
        if down is not None:
            print(f"[seal_launch] node '{k}' back ({NODE_OUTPUT[k]} again) after {down:.2f} s", file=sys.stderr)


def _graph_broken(st: _RunState, respawn: bool, kill_after: dict | None) -> bool:
    """End conditions of the graph itself: the vehicle's simulator died (with ``respawn``), the clock went back
    (a new episode), or a node died (without ``respawn`` or fault injection)."""
    gone = [k for k in VEHICLE_SIMS if k in st.died]
    if respawn and gone:
        st.reason = (f"{VEHICLE_SIMS[gone[0]]} died (exit {st.procs[gone[0]].exit_code}) and is not respawned: a new one "
                     "starts a new episode (the clock back to 0, the vehicle back at the start), so the flight cannot go on")
        return True
    cb = st.monitor.clock_back
    if cb is not None:
        st.reason = (f"the clock went back from {cb['from']:.3f} s to {cb['to']:.3f} s (/seal/odom stamps): the "
                     "simulator restarted and began a new episode, so the flight cannot go on")
        return True
    if st.died and not respawn and not kill_after:
        st.reason = f"node(s) {st.died} died"
        return True
    return False


def _flight_ended(st: _RunState, max_sim_time: float | None, hold_after_goal: bool) -> bool:
    """End conditions of the flight: a collision (if the scenario stops on one), the planner's proof that the goal
    is unreachable, the last goal reached, the scenario's time limit, leaving the map."""
    m = st.monitor
    if m.count("collision"):
        st.reason = "collision"
        if st.sc.stop_on_collision:
            return True
    planner_st = m.planner_state
    if planner_st.get("stop_code") == "no_path" and st.t_goal_done is None:
        st.reason = "no_path: " + str(planner_st.get("message", "")).removeprefix("no_path: ")  # proved unreachable
        return True
    if _goal_reached(st, max_sim_time, hold_after_goal):
        return True
    if st.t_goal_done is not None and m.count("collision"):
        st.outcome = "failed"
    if m.count("time_limit"):
        if st.t_goal_done is None:
            st.reason = "time limit"
        return True
    if m.count("out_of_bounds"):
        st.reason = "left the map"
        return True
    return False


def _goal_reached(st: _RunState, max_sim_time: float | None, hold_after_goal: bool) -> bool:
    """Move on to the next goal when one is reached; True once the last is (unless the run holds there until
    ``max_sim_time``, ``hold_after_goal``)."""
    m, goals = st.monitor, st.sc.goals
    n_reached = m.count("goal_reached")
    if n_reached <= st.reached:
        return False
    st.reached = n_reached
    st.goal_idx = min(st.reached, len(goals))
    st.n_traj_at_goal = m.trajectory_count
    _progress(f"goal {st.reached}/{len(goals)} reached {m.sim_time() - st.t_goal_sent:.1f} s after the first goal", st.quiet)
    if st.reached >= len(goals):
        st.outcome = "success" if not m.count("collision") else "failed"
        st.reason = st.reason or "last goal reached"
        if not hold_after_goal or max_sim_time is None:
            return True
        st.t_goal_done = m.sim_time()  # keep the graph running (holding at the goal) until max_sim_time
    return False


def _vehicle_lost(st: _RunState) -> bool:
    """Bridge mode's end conditions: PX4 says the vehicle is back on the ground, or its odometry stopped for
    ``ODOM_LOSS_S`` (the bridge died, or the link is lost)."""
    m = st.monitor
    vs = m.vehicle_status
    if vs is not None and vs["landed_state"] == "on_ground" and time.time() - m.vehicle_status_wall < 2.0:
        st.reason = f"back on the ground before the goal (PX4 landed state on_ground, {vs['mode']})"
        return True
    if odometry_age(m) > ODOM_LOSS_S:
        if "bridge" in st.procs and not st.procs["bridge"].alive():
            st.reason = f"node(s) {st.died or ['bridge']} died"
        else:
            st.reason = f"link lost: no odometry from the vehicle for {odometry_age(m):.1f} s"
        return True
    return False


def _limits_reached(st: _RunState, now: float, wall_limit: float, max_sim_time: float | None,
                    kill_after: dict | None) -> bool:
    """The run's limits: the wall-clock guard, ``max_sim_time``, and the end of a fault-injection run some
    simulated seconds after the last kill."""
    m = st.monitor
    if now > wall_limit:
        st.reason = "wall-clock guard (simulation too slow)"
        return True
    if max_sim_time is not None and m.sim_time() - st.t_goal_sent >= max_sim_time:
        if st.t_goal_done is None:
            st.reason = f"max_sim_time {max_sim_time} s reached"
        return True
    if kill_after and st.died and now - st.wall0 > 0 and m.sim_time() - st.t_goal_sent > max(kill_after.values()) + 8.0:
        st.reason = f"node(s) {st.died} died"
        return True
    return False


def _end_flight(st: _RunState) -> None:
    """Close the flight: its end time (where the clock went back, if it did), the monitor's metric window, nodes
    that exited on their own, the CPU seconds at the end."""
    monitor = st.monitor
    st.t_end = monitor.sim_time()
    if monitor.clock_back is not None:  # a new episode began: the flight ended where the clock went back
        st.t_end = min(st.t_end, monitor.clock_back["from"])
    st.wall_end = time.time()
    monitor.end_window(st.t_end)  # what arrives while landing and stopping is not the flight's
    for k, p in st.procs.items():  # a node that exited on its own before the end (e.g. crashed at the goal)
        if p.starts and not p.alive() and k not in st.died:
            _record_death(st, k)
    for p in st.procs.values():
        p.sample_cpu()
        p.cpu_at_end = p.cpu_s
    st.cpu_end = _self_cpu_s()


def _land(st: _RunState) -> None:
    """Bridge mode: land through the bridge and wait for PX4's disarm (:func:`land_and_wait`), never raising."""
    try:
        st.landed_disarmed, st.landing = land_and_wait(st.monitor, st.quiet)
    except Exception as e:  # noqa: BLE001 - stopping the graph must still happen
        st.landed_disarmed, st.landing = False, f"landing failed: {e!r}"
    _progress(f"end of run: {st.landing}", st.quiet)


def _stop_graph(st: _RunState, prev_handlers: dict, own_cpus, log) -> None:
    """Stop every node (last started first), shut ROS down if an exception is ending the run, and restore the
    signal handlers, the launcher's CPUs and close the MCAP log."""
    st.mono_end = time.monotonic()
    for name in reversed(list(st.procs)):
        st.procs[name].stop(EXIT_GRACE_S)
    st.monitor.spin_for(0.2)
    if sys.exc_info()[0] is not None:  # an unexpected exception is ending the run: no summary follows
        _close_ros(st.monitor)
    for sig, h in prev_handlers.items():
        signal.signal(sig, h)
    if own_cpus:
        os.sched_setaffinity(0, own_cpus)
    if log is not None:
        log.close()


def _close_ros(monitor) -> None:
    import rclpy

    monitor.close()
    rclpy.try_shutdown()


def _run_summary(st: _RunState, run_dir: Path, domain_id: int, bridge: str | None, layout: dict, rt: int) -> dict:
    """summary.json's content: :func:`summarize`'s metrics, the respawn accounting and the run's facts."""
    import flight_report as fr

    if st.died:
        st.outcome = "failed"
        if "died" not in st.reason:
            st.reason += f"; node(s) {st.died} died"
    monitor = st.monitor
    summary = summarize(monitor, st.sc, st.procs, st.outcome == "success", st.reason, st.t_goal_sent, st.t_end, st.died,
                        st.t_goal_done)
    for k, node in summary["nodes"].items():  # respawn accounting (RespawnLedger; times from the launch)
        acc = st.ledger.summary(k, st.mono_end, st.mono0)
        node.update(deaths=acc["deaths"], restarts=acc["restarts"], downtime_s=acc["downtime_s"],
                    death_exit_codes=acc["death_exit_codes"], death_log=acc["death_log"])
        node["died"] = node["died"] or acc["deaths"] > 0  # respawned or not
    summary["run_dir"] = str(run_dir)
    if st.wall_goal is not None and summary["window_s"]:  # simulated / wall seconds from the first goal to the end
        summary["real_time_factor"] = summary["window_s"] / max(st.wall_end - st.wall_goal, 1e-9)
    summary["domain_id"] = domain_id
    summary["ended_unix"] = st.wall_end  # wall time the run's end was decided (before landing and stopping the nodes)
    summary["killed_unix"] = st.killed_unix  # fault injection (kill_after): wall time of each kill
    if bridge:
        summary["landed_disarmed"] = st.landed_disarmed
        summary["landing"] = st.landing
        ref = [monitor.last_status["seal_sim: referee"]] if "seal_sim: referee" in monitor.last_status else []
        summary["judged_on"] = ref[-1].get("judged_on") if ref else None
        tilt = fr.diagnostic_values(ref[-1:], "max_tilt_deg")
        summary["max_tilt_deg"] = tilt[0] if tilt else None
    summary["cpu_layout"] = {k: sorted(v) for k, v in layout.items()}
    summary["rt_priority"] = rt
    summary["launcher_cpu_flight_s"] = round(st.cpu_end - st.cpu_goal, 3) if st.cpu_goal is not None else None
    return summary


def _write_report(st: _RunState, summary: dict, run_dir: Path, path: str, bridge: str | None, plot: bool, log) -> None:
    """Write summary.json, the figures (``plot``; their paths go into the summary) and print the short summary."""
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    if plot:  # flight.png (map) + timeline.png from the monitor and flight.mcap; never raises, problems are logged
        import flight_timeline

        title = f"{Path(path).stem}: {'SUCCESS' if summary['success'] else 'FAILED'} ({st.reason})"
        summary["figures"] = flight_timeline.run_figures(run_dir, st.sc, _plot_source(st.monitor, run_dir, log),
                                                         st.t_goal_sent, st.t_end, bridge=bool(bridge), title=title)
        (run_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    if not st.quiet:
        print_summary(summary)


def _plot_source(monitor, run_dir, log):
    """What the figures draw from: the monitor, unless its bounded record dropped something and the
    run was recorded; then the plans, planner states and events are read back from flight.mcap."""
    if log is None or not monitor.truncated():
        return monitor
    import flight_record

    try:
        return flight_record.monitor_from_mcap(Path(run_dir) / "flight.mcap")
    except Exception as e:  # noqa: BLE001 - the monitor's bounded record still draws
        print(f"[seal_launch] flight.mcap not readable for the figures ({e}): drawing the monitor's record", file=sys.stderr)
        return monitor


def summarize(monitor, sc, procs, success: bool, reason: str, t_goal_sent, t_end, died, t_goal_done=None) -> dict:
    """The run's metrics (flight_report's definitions); the metric window is first goal -> end of the run,
    ``time_s`` the flight (-> the last goal if the run went on holding there, ``hold_after_goal``)."""
    window = (t_goal_sent, t_end) if t_goal_sent is not None else None
    _, err_avg, err_max = monitor.tracking_error()
    n_cmd, dropped = (monitor.cmd_window or monitor.cmd_run).result()
    _, dropped_run = monitor.cmd_run.result()
    lat, loop = monitor.lat_monitor, monitor.lat_loop
    return {
        "success": bool(success),
        "reason": reason,
        "reached_goal": monitor.count("goal_reached") >= len(sc.goals),
        "collision": monitor.count("collision") > 0,
        "time_s": float((t_goal_done or t_end) - t_goal_sent) if t_goal_sent is not None else None,
        "window_s": float(t_end - t_goal_sent) if t_goal_sent is not None else None,
        "min_clearance_m": monitor.min_clearance,
        "tracking_err_avg_m": err_avg,
        "tracking_err_max_m": err_max,
        "replans": max(monitor.trajectory_count - 1, 0),
        "dropped_cmd_ticks": dropped,
        "dropped_cmd_ticks_run": dropped_run,
        "cmd_rate_hz": n_cmd / (t_end - t_goal_sent) if window is not None and t_end > t_goal_sent else None,
        "solve_ms_p99": monitor.solve_ms.percentile(99),
        "odom_to_cmd_ms_p50": (loop if loop.count else lat).percentile(50),
        "odom_to_cmd_ms_p99": (loop if loop.count else lat).percentile(99),
        "odom_to_cmd_source": "plant" if loop.count else "monitor",
        "odom_to_cmd_ms_p99_monitor": lat.percentile(99),
        "cmd_count": n_cmd,
        "planner_replan_ms_p50": monitor.plan_ms.percentile(50),
        # planner runs, and those given no disturbance estimate or an all-zero bound (the FRS then shrinks to the fixed
        # clearance); the planner only runs once it has a goal, which is sent after the observer settled
        "plans": monitor.planner_state.get("plans"),
        "zero_bound_plans": monitor.planner_state.get("plans_zero_bound"),
        "events": monitor.events,
        "events_dropped": monitor.events_dropped,  # beyond the first graph_monitor.MAX_EVENTS (all counted)
        "monitor_truncated": monitor.truncated(),  # the monitor's bounded record dropped something (figures: flight.mcap)
        "nodes": {k: {"cpu_s": round(p.cpu_s, 3), "exit_code": p.exit_code, "died": k in died, "pid": p.pid,
                      "cpu_flight_s": round(p.cpu_at_end - p.cpu_at_goal, 3) if p.cpu_at_goal is not None else None}
                  for k, p in procs.items()},
        "messages": {k: v for k, v in (monitor.log.counts.items() if monitor.log else [])},
        "bad_messages": monitor.bad_messages,
    }


def print_summary(s: dict):
    ok = "SUCCESS" if s["success"] else "FAILED"
    fmt = lambda v, unit="": "n/a" if v is None else (f"{v:.{1 if 'Hz' in unit else 3}f}{unit}" if isinstance(v, float) else f"{v}{unit}")  # noqa: E731
    print(f"\n=== SEAL-py flight: {ok} ({s['reason']})")
    print(f"    time {fmt(s['time_s'], ' s')}, min clearance {fmt(s['min_clearance_m'], ' m')}, "
          f"tracking error avg {fmt(s['tracking_err_avg_m'], ' m')} / max {fmt(s['tracking_err_max_m'], ' m')}")
    print(f"    replans {s['replans']}, NMPC solve p99 {fmt(s['solve_ms_p99'], ' ms')}; commands {fmt(s['cmd_rate_hz'], ' Hz')}, "
          f"dropped ticks {s['dropped_cmd_ticks']}, loop latency p50 {fmt(s['odom_to_cmd_ms_p50'], ' ms')} / p99 "
          f"{fmt(s['odom_to_cmd_ms_p99'], ' ms')}")
    print("    nodes: " + ", ".join(f"{k} cpu {v['cpu_s']:.1f} s exit {v['exit_code']}" + (
        f" (died {v['deaths']}x, restarted {v['restarts']}x, down {v['downtime_s']:.1f} s)" if v.get("deaths") else "")
        for k, v in s["nodes"].items()))
    print(f"    log:  {s['run_dir']}/flight.mcap   plot: {s['run_dir']}/flight.png   summary: {s['run_dir']}/summary.json")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scenario", nargs="?", default="default", help="scenario file or shipped name (default: default)")
    ap.add_argument("--real-time-factor", type=float, default=1.0, help="simulated seconds per wall second")
    ap.add_argument("--headless", action="store_true", help="no visualisation topics")
    ap.add_argument("--no-record", dest="record", action="store_false", help="do not write flight.mcap")
    ap.add_argument("--out", default="runs", help="parent folder of the run folder")
    ap.add_argument("--bridge", metavar="URL", default=None,
                    help="fly through the MAVLink bridge instead of sim_node: a PX4 URL (udpin:127.0.0.1:14540 for SITL, "
                         "serial:/dev/ttyACM0:921600), or 'endpoint' for seal_sim's PX4-like endpoint")
    ap.add_argument("--bridge-param", action="append", default=[], metavar="NAME:=VALUE",
                    help="a mavlink_bridge_node parameter (repeatable), e.g. hover_throttle:=0.49")
    ap.add_argument("--px4-params", default=None, metavar="SET",
                    help="PX4 parameters the bridge writes at link-up (disarmed): sitl, hardware or a YAML file "
                         "(seal_controller/config/px4_params_*.yaml)")
    ap.add_argument("--param", dest="node_params", action="append", default=[], metavar="NODE:NAME:=VALUE",
                    help="a ROS parameter of one node (repeatable), e.g. controller:nmpc.force_rate_horizon:=0.2")
    ap.add_argument("--vehicle", default=None, metavar="NAME|YAML",
                    help="vehicle file every flight-stack node models: a shipped name (default, px4_sih) or a YAML path "
                         "(default: the scenario's, else seal_msgs_py/config/vehicle.yaml); PX4 SIH: px4_sih")
    ap.add_argument("--truth", default="auto", metavar="auto|none|URL",
                    help="ground truth for the referee: auto = PX4 SIH's display link for an SIH offboard URL")
    ap.add_argument("--no-land", dest="land", action="store_false",
                    help="bridge mode: do not land and wait for the disarm at the end of the run")
    ap.add_argument("--domain-id", type=int, default=None, help="ROS_DOMAIN_ID for this run")
    ap.add_argument("--respawn", action="store_true", help="restart a node that dies instead of failing the run")
    ap.add_argument("--startup-timeout", type=float, default=180.0,
                    help="wall seconds to wait for the graph (a first run compiles numba kernels: ~40-70 s on 2 cores)")
    ap.add_argument("--rt-priority", default="auto", metavar="auto|none|N",
                    help=f"SCHED_RR priority of the control loop (sim/bridge, controller, observer, endpoint): auto = {RT_PRIORITY} "
                         "where permitted (default), none, or 1-98")
    ap.add_argument("--cpu-layout", choices=("auto", "none"), default="auto",
                    help="auto: the control loop (sim/bridge + controller) on a CPU of its own (default); none: no pinning")
    ap.add_argument("--quiet", action="store_true")
    a = ap.parse_args(argv)
    try:
        s = run(scenario=a.scenario, real_time_factor=a.real_time_factor, headless=a.headless, record=a.record,
                out=a.out, bridge=a.bridge, domain_id=a.domain_id, respawn=a.respawn, quiet=a.quiet,
                startup_timeout=a.startup_timeout, cpu_layout_mode=a.cpu_layout, bridge_params=a.bridge_param,
                px4_params=a.px4_params, truth=a.truth, land=a.land, vehicle=a.vehicle, rt_priority_mode=a.rt_priority,
                node_params=a.node_params)
    except (ValueError, RuntimeError) as e:
        print(f"seal_launch: {e}", file=sys.stderr)
        return 2
    return 0 if s["success"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
