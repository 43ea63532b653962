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
    land_speed_max: 0.5    # [m/s] ground contact slower than this is a landing, faster a crash
    land_tilt_max: 0.35    # [rad] largest tilt at which ground contact counts as a landing
    ground_z: 0.0          # [m] ground plane for the vehicle centre
    noise:                 # measured odometry (Simulator.step's return value)
      position: 0.0        # [m] std per axis
      velocity: 0.0        # [m/s] std per axis, world
      attitude: 0.0        # [rad] std per axis of a small body rotation
      rates: 0.0           # [rad/s] std per axis
      latency: 0.0         # [s] age of the measurement (whole simulator ticks)
