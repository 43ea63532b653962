# Plant-only terms of the simulated quadrotor (seal_sim.core.plant.PlantParams).
# The vehicle parameters (mass, rotor drag D, limits, radius) come from
# seal_msgs_py/config/vehicle.yaml; a `vehicle:` key here may name another vehicle YAML
# (path relative to this file) or override single vehicle fields (a mapping).
/**:
  ros__parameters:
    quad_drag: 0.03        # [N s^2/m^2] quadratic parasitic drag c_q: F = -c_q |v_a| v_a (v_a = airspeed)
    rate_tau: 0.03         # [s] first-order body-rate response
    thrust_tau: 0.02       # [s] thrust lag
    rate_hz: 500.0         # [Hz] fixed RK4 substep rate (>= 500)
    rate_loop: first_order # first_order (rate_tau / thrust_tau lags) | px4_pid (rate PID + X mixer + rotor lag)
    rate_response: 0.1     # [s] px4_pid: first crossing of a commanded roll/pitch rate step (gains derived from it)
    rate_overshoot: 0.2    # px4_pid: design overshoot of that step (fraction)
    yaw_response_scale: 2.0  # px4_pid: yaw response time = this x rate_response
    rate_i_ratio: 1.3      # [1/s] px4_pid: I gain / P gain (PX4 MC_ROLLRATE_I / _P = 0.2 / 0.15)
    rate_int_limit: 0.3    # px4_pid: integrator limit, fraction of the torque authority (PX4 MC_RR_INT_LIM)
    rate_ff: [0.0, 0.0, 0.0]  # [1/s] px4_pid: rate feed-forward (PX4 MC_*RATE_FF default 0)
    dgyro_cutoff: 30.0     # [Hz] px4_pid: D-term low-pass (PX4 IMU_DGYRO_CUTOFF)
    motor_tau: 0.03        # [s] px4_pid: rotor thrust lag
    yaw_moment_coeff: 0.016  # [m] px4_pid: rotor drag torque per newton of thrust
    mass_scale: 1.0        # plant mass = this x vehicle mass (the flight stack keeps the nominal)
    drag_scale: 1.0        # plant rotor + quadratic drag = this x nominal
    hover_thrust_error: 0.0  # the plant makes T_cmd / (1 + e): hovering needs (1 + e) x the nominal thrust
    land_speed_max: 0.5    # [m/s] ground contact slower than this is a landing, faster a crash
    land_tilt_max: 0.35    # [rad] largest tilt at which ground contact counts as a landing
    ground_z: 0.0          # [m] ground plane for the vehicle centre
    noise:                 # measured odometry (Simulator.step's return value)
      position: 0.0        # [m] std per axis
      velocity: 0.0        # [m/s] std per axis, world
      attitude: 0.0        # [rad] std per axis of a small body rotation
      rates: 0.0           # [rad/s] std per axis
      latency: 0.0         # [s] age of the measurement (whole simulator ticks)
