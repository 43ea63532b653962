# seal_controller parameters (seal_controller.core.config.ControllerConfig). SI units.
# Vehicle parameters (mass, drag, thrust and body-rate limits, tilt bound) come from
# seal_msgs_py/config/vehicle.yaml; this file holds the NMPC and node settings only.
/controller_node:
  ros__parameters:
    tracker: nmpc                  # nmpc (disturbance-aware NMPC) | se3 (geometric SE(3) tracker, no estimate)
    rate_hz: 100.0                 # [Hz] command timer (node clock: simulated time works)
    odom_timeout: 0.1              # [s] older odometry -> level hover command + warning
    disturbance_timeout: 0.2       # [s] older disturbance estimate -> dropped (baseline NMPC)
    trajectory_frame: world        # trajectories in another frame are rejected
    horizon_viz_every: 5           # publish the predicted horizon every n-th tick while subscribed (0: never)
    nmpc:
      horizon_steps: 20            # N shooting intervals
      dt: 0.05                     # [s] shooting interval (horizon N*dt = 1 s)
      model: rate_lag              # rate_lag (body rates lag the command, vehicle rate_time_constant) | euler_rates (paper)
      integrator: rk4              # rk4 | euler (per shooting interval)
      substeps: 1                  # integrator steps per interval (rk4 + rate_lag: at least dt / (2 tau))
      codegen: cached              # none (CasADi VM) | jit (CasADi JIT per start) | cached (gcc once, ~/.cache/seal_py/casadi)
      solver: rti                  # rti (1 SQP iteration, hpipm) | sqp (converged, hpipm) | ipopt (converged)
      hpipm_mode: speed_abs        # hpipm IPM preset: speed_abs | speed | balance | robust
      hpipm_tol: 0.0               # hpipm residual tolerances res_{g,b,d,m}_max; 0 = the preset's
      hpipm_iter_max: 30           # IPM iterations per QP
      sqp_max_iter: 50             # SQP iterations of the converged 'sqp' solver
      rate_bounds: euler_box       # euler_box (Euler-rate box implied by body-rate limits) | body_exact
      reference_refresh: 0.1       # [s] largest age of the cached flatness reference (0: every call)
      flatness_iterations: 2       # drag fixed-point iterations of flat_reference (2: within 1e-6 rad of converged)
      reference_force_tol: 0.3     # [N] recompute the reference when F_hat moved more than this
      force_max: [15.0, 15.0, 15.0]  # [N] clip of the predicted disturbance F_hat + tau F_hat_dot per axis
      force_rate_horizon: 0.5      # [s] the rate F_hat_dot is extrapolated over at most this long
      gap_tol: 1.0                 # largest dynamics residual of an accepted step (failed QPs leave large gaps)
      fallback_ticks: 10           # ticks of shifted previous solution after a failure, then level hover
      level_gain: 2.0              # [1/s] roll/pitch -> body-rate gain of the level hover command
      weights:
        position: [60.0, 60.0, 80.0]   # [1/m^2] G_p, position block
        velocity: [6.0, 6.0, 8.0]      # [s^2/m^2] G_p, velocity block
        attitude: [1.0, 1.0, 2.0]      # [1/rad^2] G_p, Euler angles phi theta psi
        thrust: 0.02                   # [1/N^2] G_u, collective thrust
        rates: [0.4, 0.4, 0.4]         # [s^2/rad^2] G_u, Euler-angle rates
        terminal_scale: 4.0            # G_N = terminal_scale * G_p
    se3:                           # geometric SE(3) tracker (tracker: se3)
      position_gain: [6.0, 6.0, 8.0]   # [1/s^2] K_p
      velocity_gain: [4.0, 4.0, 5.0]   # [1/s] K_v
      attitude_gain: [8.0, 8.0, 3.0]   # [1/s] K_R (attitude error -> body rate)
