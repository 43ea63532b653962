# GPIO wind-force observer (seal_observer.core.config.ObserverConfig). SI units.
# Every key is also a ROS parameter of observer_node (--ros-args -p bandwidth:=8.0).
/observer_node:
  ros__parameters:
    bandwidth: 6.0            # [rad/s] lambda, triple pole of the error dynamics
    input_hold: foh           # foh | zoh: input interpolation in the exact discretisation
    initial_force: [0.0, 0.0, 0.0]   # [N] F_hat after a full reset (world ENU)
    timeout: 0.25             # [s] sample gap that re-initialises the velocity estimate
    force_limit: 15.0         # [N] clamp on |F_hat_i|
    force_rate_limit: 200.0   # [N/s] clamp on |F_hat_dot_i|
    innovation_limit: 3.0     # [m/s] innovation that counts as divergence ...
    divergence_samples: 5     # ... for this many consecutive samples -> full reset
    stats_window: 2.0         # [s] residual statistics window
    stats_max_samples: 1024   # ring-buffer capacity of the statistics
    bound_floor: 0.05         # [N] b_bar >= this
    bound_fraction: 0.2       # [-] b_bar includes this fraction of |F_hat_i|
    bound_sigma: 3.0          # [-] standard deviations of estimate noise in b_bar
    bound_cap: 10.0           # [N] b_bar <= this
    bound_warmup: 2.0         # [N] b_bar >= this until settled after a reset
    settle_tolerance: 0.02    # [-] settled = force-step error below 2 % (t = 7.89 / lambda)
    vehicle_config: ""        # vehicle YAML ("" = seal_msgs_py/config/vehicle.yaml)
    odom_timeout: 0.2         # [s] node: stale odometry
    cmd_timeout: 0.2          # [s] node: stale command
    status_period: 0.1        # [s] node: staleness check period
