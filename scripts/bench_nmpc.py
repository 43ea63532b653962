"""NMPC solve-time benchmark: RTI (one Gauss-Newton step + hpipm) in closed loop vs do-mpc + IPOPT on the same problem.

Closed loop on the seal_sim plant over the figure-eight of the ablation (``experiment_ablation.
figure_eight``: 8 m x 4 m, 2 m altitude, 2.5 m/s top speed) in 3 m/s mean wind with
turbulence (variance 1 m^2/s^2), NMPC at 100 Hz with the GPIO observer. Every
``Nmpc.solve`` call is timed (``time.perf_counter`` around the whole call: flatness
reference, warm start, solver, command conversion), thousands of samples.

Peer: the same optimal control problem -- the NMPC's own discrete model (``Ocp.step_fn``: the
shared rate-lag model with RK4 by default), N = 20, dt = 0.05 s, the same diagonal weights
(eq. 25), thrust/rate/tilt bounds and the per-stage disturbance -- written as users commonly
write it in do-mpc 5.1.2 (a discrete
``do_mpc.model.Model``, references and F as time-varying parameters, ``lterm``/``mterm``,
``bounds``) and solved by do-mpc's default IPOPT set-up (its default options; printing off),
in its own closed loop on the same plant and wind. Only ``make_step`` is timed for the
peer (its reference is prepared outside the timer), which favours the peer.
The machine is shared (2 cores, other jobs running): wall-clock numbers are measured under
load; ``cpu_time`` repeats them as thread CPU time per call (``time.thread_time``), which
excludes the time the process sat preempted, and ``load_average_1min`` says how busy the
machine was.
"""
from __future__ import annotations

import os
import sys
import time

import numpy as np

TARGETS = {"solve_ms_p50": 0.7, "solve_ms_p99": 2.0, "speedup_p50": 10.0}


def add_arguments(parser):
    parser.add_argument("--quick", action="store_true", help="short run (about 1,000 RTI samples, 100 peer samples)")
    parser.add_argument("--laps", type=float, default=2.0, help="figure-eight laps for the RTI timing")
    parser.add_argument("--peer-ticks", type=int, default=400, help="closed-loop ticks solved by the do-mpc peer")
    parser.add_argument("--wind", type=float, default=3.0, help="mean wind [m/s] along +y")


def build_peer(nmpc):
    """do-mpc MPC of the same problem as ``nmpc`` (model, horizon, weights, bounds); returns (mpc, tvp buffer)."""
    import casadi as cs
    import do_mpc

    cfg, vp, ocp = nmpc.cfg, nmpc.vp, nmpc.ocp
    nx = ocp.nx
    model = do_mpc.model.Model("discrete", "SX")
    x = model.set_variable("_x", "x", (nx, 1))
    u = model.set_variable("_u", "u", (4, 1))
    xr = model.set_variable("_tvp", "xr", (nx, 1))
    ur = model.set_variable("_tvp", "ur", (4, 1))
    F = model.set_variable("_tvp", "F", (3, 1))
    model.set_rhs("x", ocp.step_fn(x, u, F))
    q = np.asarray(cfg.weights.state_diag(ocp.rate_states))
    r = np.asarray(cfg.weights.input_diag())
    ex, eu = x - xr, u - ur
    model.set_expression("lterm", 0.5 * cs.dot(q * ex, ex) + 0.5 * cs.dot(r * eu, eu))
    model.set_expression("mterm", 0.5 * cfg.weights.terminal_scale * cs.dot(q * ex, ex))
    model.setup()
    mpc = do_mpc.controller.MPC(model)
    mpc.settings.n_horizon = cfg.horizon_steps
    mpc.settings.t_step = cfg.dt
    mpc.settings.store_full_solution = False
    mpc.settings.supress_ipopt_output()
    mpc.set_objective(lterm=model.aux["lterm"], mterm=model.aux["mterm"])
    mpc.set_rterm(u=np.zeros((4, 1)))
    box = nmpc.ocp.rate_box
    mpc.bounds["lower", "_u", "u"] = np.r_[vp.thrust_min, -box].reshape(4, 1)
    mpc.bounds["upper", "_u", "u"] = np.r_[vp.thrust_max, box].reshape(4, 1)
    big = 1e20
    xl = np.full((nx, 1), -big)
    xu = np.full((nx, 1), big)
    xl[6:8], xu[6:8] = -vp.tilt_max, vp.tilt_max
    mpc.bounds["lower", "_x", "x"] = xl
    mpc.bounds["upper", "_x", "x"] = xu
    tvp = mpc.get_tvp_template()
    mpc.set_tvp_fun(lambda t_now: tvp)
    mpc.setup()
    return mpc, tvp


def _peer_loop(nmpc, traj, ticks, wind, seed=0):
    """The do-mpc peer flying the figure-eight on seal_sim; returns (solve times [ms], errors [m])."""
    from experiment_ablation import make_observer
    from seal_msgs_py.frames import euler_rates_to_body_rates
    from seal_msgs_py.types import Command
    from seal_sim.core.scenario import load_scenario, scenario_path
    from seal_sim.core.simulator import Simulator

    mpc, tvp = build_peer(nmpc)
    vp = nmpc.vp
    over = {"wind.mean": [0.0, wind, 0.0], "wind.sigma2": 1.0, "seed": seed,
            "start.position": [float(v) for v in traj.position(traj.t0)], "time_limit": 3600.0}
    sim = Simulator(load_scenario(scenario_path("figure8"), overrides=over))
    update, disturbance = make_observer(vp)
    s = sim.reset()
    ref = nmpc.reference
    ref.invalidate()
    times, cpu, errs = [], [], []
    N = nmpc.N
    first = True
    for k in range(ticks):
        t = sim.t
        e0 = s.euler
        lag = nmpc.ocp.rate_states
        x0 = (np.r_[s.p, s.v, e0, s.w] if lag else np.r_[s.p, s.v, e0]).reshape(-1, 1)
        xref, uref, force = ref.compute(traj, t, disturbance(), yaw_now=float(e0[2]))
        for j in range(N + 1):
            tvp["_tvp", j, "xr"] = xref[j]
            tvp["_tvp", j, "ur"] = uref[min(j, N - 1)]
            tvp["_tvp", j, "F"] = force[min(j, N - 1)]
        if first:
            mpc.x0 = x0
            mpc.set_initial_guess()
            first = False
        tic, tic_cpu = time.perf_counter(), time.thread_time()
        u0 = np.asarray(mpc.make_step(x0), float).ravel()
        times.append((time.perf_counter() - tic) * 1e3)
        cpu.append((time.thread_time() - tic_cpu) * 1e3)
        rates = np.clip(u0[1:] if lag else euler_rates_to_body_rates(e0, u0[1:]), -np.asarray(vp.body_rate_max),
                        vp.body_rate_max)
        cmd = Command(thrust=float(np.clip(u0[0], vp.thrust_min, vp.thrust_max)), rates=rates, t=t)
        s = sim.step(cmd, 0.01)
        update(s, cmd.thrust)
        errs.append(float(np.linalg.norm(sim.true_state.p - traj.position(sim.t))))
        if k % 100 == 0:
            print(f"[bench nmpc] peer tick {k}/{ticks}: {np.median(times):.2f} ms median", file=sys.stderr, flush=True)
    return np.array(times), np.array(cpu), np.array(errs)


#: NMPC config ``solver`` -> what the ``solver`` field of the result says
_SOLVER_TEXT = {"rti": "1 Gauss-Newton SQP iteration (RTI) as one CasADi Function",
                "rti_sqpmethod": "casadi sqpmethod (1 Gauss-Newton SQP iteration, RTI)"}


def run(quick: bool = False, laps: float = 2.0, peer_ticks: int = 400, wind: float = 3.0) -> dict:
    from experiment_ablation import closed_loop, figure_eight
    from seal_controller.core.nmpc import Nmpc, load_nmpc_config

    if quick:
        laps, peer_ticks = 0.25, min(peer_ticks, 100)
    traj = figure_eight(laps=laps)
    nmpc = Nmpc(load_nmpc_config())
    print(f"[bench nmpc] RTI closed loop: {traj.duration:.1f} s of flight at 100 Hz ...", file=sys.stderr, flush=True)
    r = closed_loop(traj, wind=(0.0, wind, 0.0), sigma2=1.0, seed=0, with_observer=True, nmpc=nmpc, settle=4.0)
    ts = r["solve_ms"][5:]  # the first calls include one-off allocations
    print(f"[bench nmpc] RTI: {ts.size} solves, median {np.median(ts):.3f} ms; peer: {peer_ticks} ticks ...",
          file=sys.stderr, flush=True)
    pt, pcpu, perr = _peer_loop(nmpc, traj, peer_ticks, wind)
    pt, pcpu = pt[2:], pcpu[2:]
    tc = r["solve_cpu_ms"][5:]
    n_peer = min(len(perr), peer_ticks)
    res = {
        "solver": f"{_SOLVER_TEXT.get(nmpc.cfg.solver, nmpc.cfg.solver)} + hpipm ({nmpc.cfg.hpipm_mode}), "
                  f"model {nmpc.cfg.model}, {nmpc.cfg.integrator} x{nmpc.ocp.substeps}, codegen {nmpc.cfg.codegen}",
        "horizon": nmpc.N, "dt": nmpc.dt,
        "solve_ms_p50": float(np.percentile(ts, 50)), "solve_ms_p99": float(np.percentile(ts, 99)),
        "solve_ms_max": float(np.max(ts)), "solve_ms_mean": float(np.mean(ts)), "samples": int(ts.size),
        "status_counts": r["status"], "tracking_avg_m": r["stats"]["avg_m"],
        "peer": {"name": "do-mpc 5.1.2 MPC (discrete model, default IPOPT/MUMPS set-up)",
                 "solve_ms_p50": float(np.percentile(pt, 50)), "solve_ms_p99": float(np.percentile(pt, 99)),
                 "solve_ms_max": float(np.max(pt)), "samples": int(pt.size),
                 "tracking_avg_m_first_ticks": float(np.mean(perr[min(400, n_peer // 2):])) if n_peer > 10 else None,
                 "rti_tracking_avg_m_same_ticks": float(np.mean(r["err"][min(400, n_peer // 2):n_peer])) if n_peer > 10 else None},
        "wind_mps": wind, "measured_under_load": True,
    }
    res["speedup_p50"] = res["peer"]["solve_ms_p50"] / res["solve_ms_p50"]
    # thread CPU time per call: the same calls without the time this process sat preempted by other jobs
    res["cpu_time"] = {"solve_ms_p50": float(np.percentile(tc, 50)), "solve_ms_p99": float(np.percentile(tc, 99)),
                       "peer_solve_ms_p50": float(np.percentile(pcpu, 50)), "peer_solve_ms_p99": float(np.percentile(pcpu, 99)),
                       "speedup_p50": float(np.percentile(pcpu, 50) / np.percentile(tc, 50))}
    res["load_average_1min"] = float(os.getloadavg()[0])
    res["targets"] = TARGETS
    res["targets_met"] = {"solve_ms_p50": res["solve_ms_p50"] <= TARGETS["solve_ms_p50"],
                          "solve_ms_p99": res["solve_ms_p99"] <= TARGETS["solve_ms_p99"],
                          "speedup_p50": res["speedup_p50"] >= TARGETS["speedup_p50"]}
    return res
