"""Real PX4 v1.14 SITL with SIH for tests and benchmarks: find it, boot it, stop it, watch its ground truth.

The ``px4-sih`` script (shipped beside this project in ``../shared/px4-sih/``, or named by ``$SEAL_PX4_SIH``)
boots PX4 with its built-in simulator SIH (airframe 10040 ``sihsim_quadx``): instance N takes the offboard
link ``udpin:127.0.0.1:<14540+N>`` and sends ground truth (``HIL_STATE_QUATERNION``, plus heartbeats) to UDP
``19410+N``. :data:`BOOT_PARAMS` are the boot-time parameters bridge mode wants (see
``seal_controller/README_mavlink.md``): the range-finder height source (``EKF2_HGT_REF=2``,
``EKF2_RNG_CTRL=2``; PX4's default GNSS height was up to 1 m off) and rate-loop gains twice PX4's generic
defaults (``MC_ROLLRATE_P`` / ``MC_PITCHRATE_P`` 0.3: with 0.15 the SIH quad answers a rate step ~140 ms
late, which the NMPC's 45 ms rate model does not expect).
"""
from __future__ import annotations

import json
import math
import os
import subprocess
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BOOT_PARAMS = {"EKF2_HGT_REF": 2, "EKF2_RNG_CTRL": 2, "MC_ROLLRATE_P": 0.3, "MC_PITCHRATE_P": 0.3}


def find_px4_sih() -> Path | None:
    """The px4-sih script: ``$SEAL_PX4_SIH``, else ``../shared/px4-sih/px4-sih`` beside the repository; None if neither."""
    env = os.environ.get("SEAL_PX4_SIH")
    for cand in ([Path(env)] if env else []) + [ROOT.parent / "shared" / "px4-sih" / "px4-sih"]:
        if cand.is_file() and os.access(cand, os.X_OK):
            return cand
    return None


#: SCHED_RR priority given to every thread of a booted PX4 where permitted (above the launcher's control loop,
#: 10): PX4 on a flight controller runs on an RTOS; as a normal process on a loaded machine its simulator,
#: estimator and rate loop wait behind other jobs and the vehicle it flies degrades with the machine's load
RT_PRIORITY = 20


def _make_realtime(pid: int, priority: int) -> bool:
    """SCHED_RR ``priority`` for every thread of process ``pid``; False where not permitted."""
    try:
        tids = [int(t) for t in os.listdir(f"/proc/{pid}/task")]
        for tid in tids:
            os.sched_setscheduler(tid, os.SCHED_RR, os.sched_param(priority))
        return True
    except (AttributeError, OSError, ValueError):
        return False


def start(instance: int, params: dict | None = None, workdir: str | None = None, timeout: float = 90.0,
          rt_priority: int | None = RT_PRIORITY) -> dict:
    """Boot instance ``instance``; returns the script's JSON (pid, url, workdir, log, ``realtime``: whether
    PX4's threads got SCHED_RR ``rt_priority``; None: leave PX4 at normal priority). RuntimeError if it fails."""
    script = find_px4_sih()
    if script is None:
        raise RuntimeError("PX4 SIH not found: set SEAL_PX4_SIH or provide ../shared/px4-sih/px4-sih")
    argv = [str(script), "start", "-i", str(instance), "-t", str(int(timeout))]
    if workdir:
        argv += ["-w", workdir]
    for k, v in {**BOOT_PARAMS, **(params or {})}.items():
        argv += ["-p", f"{k}={v}"]
    r = subprocess.run(argv, capture_output=True, text=True, timeout=timeout + 60)
    if r.returncode != 0:
        raise RuntimeError(f"px4-sih start failed: {r.stderr.strip()[-500:]}")
    info = json.loads(r.stdout.strip().splitlines()[-1])
    info["realtime"] = bool(rt_priority) and _make_realtime(int(info["pid"]), int(rt_priority))
    return info


def stop(info: dict) -> None:
    """Stop the instance started by :func:`start` (the script's SIGINT, then SIGKILL)."""
    script = find_px4_sih()
    if script is not None and info.get("workdir"):
        subprocess.run([str(script), "stop", info["workdir"]], capture_output=True, text=True, timeout=30)


def truth_url(instance: int) -> str:
    return f"udpin:127.0.0.1:{19410 + instance}"


def watch_truth(instance: int, seconds: float, until=None) -> dict:
    """Listen to the SIH display link for up to ``seconds``: max tilt [deg], last height [m] above the first
    sample, last armed flag (from PX4's heartbeats there), samples. ``until(state)`` may end it early."""
    from seal_sim.core.sih_truth import SihTruth

    tr = SihTruth(truth_url(instance), [0.0, 0.0, 0.0])
    tr.open()
    st = {"max_tilt_deg": 0.0, "z": math.nan, "armed": None, "samples": 0}
    try:
        end = time.time() + seconds
        while time.time() < end:
            for m in tr.link.poll():
                if m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1:
                    st["armed"] = bool(m.base_mode & 128)
                elif m.get_type() == "HIL_STATE_QUATERNION":
                    s = tr.convert(m, time.time())
                    if s is not None:
                        st["samples"] += 1
                        st["max_tilt_deg"] = max(st["max_tilt_deg"], s.tilt_deg)
                        st["z"] = float(s.p[2])
            if until is not None and until(st):
                break
            time.sleep(0.01)
    finally:
        tr.close()
    return st
