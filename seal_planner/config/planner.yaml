# SEAL planner (seal_planner.core.config.PlannerConfig; nested sections: AstarConfig,
# FrsConfig, ReplanConfig). SI units. Fields left out take the dataclass defaults.
# Every scalar/list is also a ROS parameter of planner_node (dotted names for sections):
#   ros2 run seal_planner planner_node --ros-args -p frs:=false -p astar.horizon:=10.0
/planner_node:
  ros__parameters:
    # constraint samples and clearances (paper eqs. 12-23)
    delta: 0.1                  # [s] sample period of the penalties and of the FRS
    d_s: 0.3                    # [m] static clearance beyond the FRS radius d_q (d_a = d_q + d_s)
    d_c: 0.5                    # [m] moving-obstacle clearance beyond d_q (d_r = d_q + d_c)
    frs: true                   # false = fixed radius r_ego: the baseline (stands in for EGO-Planner-v2)
    v_max: 3.0                  # [m/s]
    a_max: 4.0                  # [m/s^2]
    # cost weights (eq. 11): jerk energy has weight 1
    rho: 40.0                   # cost per second of trajectory duration
    lambda_s: 100000.0          # static-obstacle penalty weight
    lambda_d: 100000.0          # moving-obstacle penalty weight
    lambda_f: 10000.0           # velocity/acceleration-limit penalty weight
    prediction_horizon: 4.0     # [s] constant-velocity prediction of moving obstacles
    # seed from the front end
    segment_length: 1.5         # [m] path arc length per MINCO piece
    max_pieces: 40
    min_piece_duration: 0.05    # [s]
    time_map: bounded           # durations bounded to [0.3, 3] x the seed's (or: rational, T > 0)
    time_lower_ratio: 0.3
    time_upper_ratio: 3.0
    # L-BFGS
    mem_size: 16
    max_iterations: 300         # per optimisation round
    g_epsilon: 1.0e-5
    past: 3
    rel_decrease: 1.0e-3        # stop when the cost fell by < 0.1 % over `past` iterations
    time_budget: 0.08           # [s] all optimisation rounds of one plan
    # FRS update, retries, the check of the result
    frs_tolerance: 0.05         # [m] re-optimise once if d_q moved by more on the optimised trajectory
    max_retries: 1              # re-optimisations with heavier penalties if the check fails
    retry_weight_gain: 10.0
    check_dt: 0.01              # [s]
    clearance_tolerance: 0.1    # [m] accepted shortfall below d_q + d_s (d_q + d_c)
    limit_tolerance: 0.1        # accepted overshoot of v_max, a_max (fraction)
    astar:
      v_max: 2.5                # [m/s] the seed stays below the optimiser's limits
      a_max: 3.0                # [m/s^2]
      horizon: .inf             # [m] search the whole known map (replanner: no local-horizon deadlocks)
      time_budget: 0.1          # [s] wall clock; the expansion budget is the deterministic limit
    reachable_set:              # enabled and delta are taken from frs and delta above
      epsilon: 1.0e-4
      q0: 0.0
    replan:
      period: 1.0               # [s]
      latency: 0.05             # [s]
    # node inputs
    map_min: [0.0, -8.0, 0.0]   # [m] ESDF box (from /seal/map/cloud)
    map_max: [30.0, 8.0, 4.0]
    map_resolution: 0.1         # [m]
    update_rate: 20.0           # [Hz]
    odom_timeout: 0.5           # [s]
    obstacle_timeout: 1.0       # [s]
    disturbance_timeout: 1.0    # [s]
    goal_min_interval: 0.2      # [s] goal-rate limit: one new goal per 0.2 s at most, the newest waiting one wins
    vehicle_config: ""          # vehicle YAML ("" = seal_msgs_py/config/vehicle.yaml)
    controller_config: ""       # the controller's YAML: the FRS uses its NMPC weights ("" = seal_controller/config/controller.yaml)
    publish_viz: true
