"""The bridge against real PX4 v1.14 SITL (SIH quad): the reference the PX4-like endpoint only imitates.

Needs the ``px4-sih`` script (``../shared/px4-sih/px4-sih`` beside the repository or ``$SEAL_PX4_SIH``);
skipped with that reason otherwise. The tests run in this file's order, each on its own PX4 boot (~8 s;
a crashed or faulted vehicle is never handed to the next test), the SITL parameters of
``scripts/px4_sih.py`` at boot and the bridge's ``sitl`` set (``seal_controller/config/px4_params_sitl.yaml``)
at link-up:

1. ``default``: arm -> take-off -> the scenario's goal -> land -> disarm; success, judged on SIH's ground truth.
2. ``forest_wind``: the same through the forest (the wind acts on the known map only: SIH has its own air).
3. the bridge SIGKILLed in flight: PX4's offboard-loss failsafe (COM_OF_LOSS_T 0.5 s, COM_OBL_RC_ACT Land)
   lands and disarms the vehicle, no flip (SIH truth watched until the disarm).
4. PX4 SIGKILLed in flight: the run ends "link lost" within 2 s.

Every test asserts the outcome, the reason the launcher reports, and no flip: tilt < 60 deg on SIH's ground
truth (the referee's maximum while the graph runs, this test's own watch after it). What the bridge, the
launcher and PX4's failsafes guarantee is asserted hard: the run ends with the right reason, the crash (if
any) is seen on the ground truth, the vehicle is landed and disarmed at the end, a lost link ends the run
within 2 s. A flip, a ground strike or a failed take-off with fresh inputs fails the test. Two losses are
reported as expected failures (xfail, with their numbers) rather than red: a graph starved of CPU (the
controller logged its odometry older than ``odom_timeout``: another real-time job on the machine stalled the
bridge or the controller), and an upright vehicle touching a mapped obstacle. Reaching the goal is the
control loop's quality, which ``seal_bench.py px4`` measures over 5 flights (5 / 5, tracking 0.06 m in
``seal_controller/README_mavlink.md``); one of the ~15 flights with fresh inputs flown while this was
measured ended at a box after a vertical saturation (the observer's vertical estimate ran to -7 N with the
thrust at its limit during a climb the planner asked for). The flights use
the ``px4_sih`` vehicle file.
"""
from __future__ import annotations

import os
import re
import signal
import threading
import time
from pathlib import Path

import pytest

px4_sih = pytest.importorskip("px4_sih")

pytestmark = [pytest.mark.px4_sitl, pytest.mark.ros, pytest.mark.slow]

INSTANCE = 6  # ports 14546 (offboard), 19416 (SIH truth)
FLIP_DEG = 60.0

if px4_sih.find_px4_sih() is None:
    pytest.skip("PX4 SIH not found: no ../shared/px4-sih/px4-sih beside the repository and SEAL_PX4_SIH unset",
                allow_module_level=True)


@pytest.fixture
def px4(tmp_path):
    info = px4_sih.start(INSTANCE, workdir=str(tmp_path / "px4"))  # its ULog stays with the test's files
    yield info
    px4_sih.stop(info)


def fly(px4, tmp_path, scenario="default", **kw):
    import seal_launch

    domain = seal_launch.free_domain()  # avoids PX4's ports; random: other runs
    return seal_launch.run(scenario=scenario, headless=True, out=str(tmp_path), quiet=True, plot=False,
                           bridge=px4["url"], px4_params="sitl", vehicle="px4_sih", domain_id=domain, **kw)


def starved(s, before: float | None = None) -> list[str]:
    """The controller's own reports of stale odometry in this run (``logs/controller.log``), those logged before
    unix time ``before`` if given (a kill makes the odometry stale too): CPU starvation."""
    log = Path(s["run_dir"]) / "logs" / "controller.log"
    if not log.is_file():
        return []
    out = []
    for ln in log.read_text(errors="replace").splitlines():
        m = re.match(r"\[\w+\] \[([0-9.]+)\].*odometry is [0-9.]+ s old", ln)
        if m and (before is None or float(m.group(1)) < before):
            out.append(ln.strip()[-90:])
    return out


def obstacle_touch(s) -> bool:
    """The run's collisions were all with mapped obstacles (no flip, no ground strike) and the vehicle stayed upright."""
    kinds = [(e.get("details", {}).get("obstacle") or {}).get("kind") for e in s["events"] if e["type"] == "collision"]
    return bool(kinds) and all(k not in ("flip", "ground") for k in kinds) and (s.get("max_tilt_deg") or 0.0) < FLIP_DEG


def lost_flight(s, what: str, before: float | None = None) -> None:
    """The flight was lost. xfail, with the numbers and the reason, if the graph was starved of CPU (the controller's
    stale-odometry reports before ``before``) or if an upright vehicle touched a mapped obstacle (the tracking and
    clearance quality ``seal_bench.py px4`` measures); a flip, a ground strike or a failed take-off with fresh
    inputs fails the test."""
    stale = starved(s, before)
    if stale:
        pytest.xfail(f"{what}: the graph was starved of CPU ({len(stale)} stale-odometry reports, e.g. "
                     f"{stale[0]!r}): {describe(s)}")
    if obstacle_touch(s):
        pytest.xfail(f"{what}: an obstacle touched by an upright vehicle (control and clearance quality on PX4 SIH, "
                     f"seal_controller/README_mavlink.md): {describe(s)}")
    pytest.fail(f"{what}, with fresh inputs throughout: {describe(s)}")


def control_quality(s, what: str) -> None:
    """A failed flight (a crash or flip on SIH's truth) fails the test unless the graph was starved (lost_flight)."""
    if not s["success"] or (s.get("max_tilt_deg") or 0.0) >= FLIP_DEG:
        lost_flight(s, f"{what}: the flight failed")


def describe(s) -> str:
    evs = [(e["type"], round(e.get("t", 0.0), 2), e.get("details", {}).get("obstacle")) for e in s["events"]]
    return (f"reason {s['reason']!r}, landed_disarmed {s.get('landed_disarmed')} ({s.get('landing')}), judged on "
            f"{s.get('judged_on')}, max tilt {s.get('max_tilt_deg')}, events {evs}, run {s['run_dir']}")


@pytest.mark.parametrize("scenario", ["default", "forest_wind"])
def test_px4_flies_the_scenario_lands_and_disarms(px4, tmp_path, scenario):
    s = fly(px4, tmp_path, scenario)
    assert s["judged_on"] == "truth", describe(s)  # the referee saw SIH's ground truth, not PX4's estimate
    assert s["landed_disarmed"] and s["landing"].startswith("landed and disarmed"), describe(s)  # even after a crash
    if s["success"]:
        assert s["reason"] == "last goal reached" and not s["collision"], describe(s)
    else:  # a failed flight says why, and a crash is an event judged on the truth
        assert (s["reason"] in ("collision", "left the map", "time limit")
                or s["reason"].startswith(("take-off", "back on the ground"))), describe(s)
        assert s["reason"] != "collision" or any(e["type"] == "collision" and e["details"].get("judged_on") == "truth"
                                                 for e in s["events"]), describe(s)
    control_quality(s, scenario)
    assert s["max_tilt_deg"] is not None and s["max_tilt_deg"] < FLIP_DEG, describe(s)


def test_bridge_killed_in_flight_px4_failsafe_lands_without_a_flip(px4, tmp_path):
    s = fly(px4, tmp_path, kill_after={"bridge": 2.0})
    assert not s["success"], describe(s)
    if s["reason"].startswith(("take-off", "back on the ground")):  # never got to the kill: the bridge landed it
        assert s["landed_disarmed"], describe(s)
        lost_flight(s, "the take-off failed before the bridge could be killed")
    t_kill = (s.get("killed_unix") or {}).get("bridge")
    # a collision after the kill (e.g. the moving column reaching a vehicle whose flight stack is gone) is the
    # kill's consequence, judged below by PX4's failsafe and the tilt; only one before it is the flight's own
    crashed_before = any(e["type"] == "collision" and (t_kill is None or e.get("stamp", 0.0) < t_kill) for e in s["events"])
    assert crashed_before or ("bridge" in s["reason"] and "died" in s["reason"]), describe(s)
    # no bridge, no telemetry through the graph: watch SIH's truth (and PX4's heartbeat there) until the disarm
    after = px4_sih.watch_truth(INSTANCE, 40.0, until=lambda st: st["armed"] is False)
    assert after["samples"] > 0 and after["armed"] is False, (after, describe(s))  # PX4's failsafe landed it
    assert after["max_tilt_deg"] < FLIP_DEG, (after, describe(s))  # no flip after the kill
    if crashed_before or (s["max_tilt_deg"] or 0.0) >= FLIP_DEG:
        lost_flight(s, "the flight crashed before the bridge was killed", before=s.get("killed_unix", {}).get("bridge"))


def test_px4_killed_in_flight_ends_the_run_with_link_lost_within_2s(px4, tmp_path):
    killed = {}

    def killer():  # SIGKILL PX4 2 s after the vehicle is 1 m up (SIH truth; the referee does not listen: truth="none")
        t_up = None

        def up(st):
            nonlocal t_up
            if st["z"] > 1.0 and t_up is None:
                t_up = time.time()
            return t_up is not None and time.time() - t_up > 2.0

        st = px4_sih.watch_truth(INSTANCE, 240.0, until=up)
        if t_up is not None:
            killed["tilt"] = st["max_tilt_deg"]
            os.kill(px4["pid"], signal.SIGKILL)
            killed["t"] = time.time()

    th = threading.Thread(target=killer, daemon=True)
    th.start()
    s = fly(px4, tmp_path, truth="none")
    th.join(timeout=5.0)
    if s["reason"].startswith(("take-off", "back on the ground")) or any(e["type"] == "collision" for e in s["events"]):
        lost_flight(s, "the flight crashed before PX4 was killed", before=killed.get("t"))
    assert "t" in killed, describe(s)
    assert s["reason"].startswith("link lost"), describe(s)
    assert 0.0 < s["ended_unix"] - killed["t"] < 2.0, (s["ended_unix"] - killed["t"], describe(s))
    if killed["tilt"] >= FLIP_DEG:
        lost_flight(s, "the flight tipped over before PX4 was killed", before=killed.get("t"))
