# sim_node parameters (seal_sim.core.node_config.SimNodeConfig); each is also a ROS
# parameter: ros2 run seal_sim sim_node --ros-args -p scenario:=forest_wind -p real_time_factor:=5.0
/sim_node:
  ros__parameters:
    scenario: default          # shipped name or path to a scenario YAML
    overrides: ""              # JSON scenario overrides, e.g. '{"wind.mean": [0, 5.0, 0]}'
    seed: -1                   # run seed (-1: the scenario's)
    real_time_factor: 1.0      # simulated s per wall s
    odom_rate: 100.0           # [Hz] simulated time
    obstacles_rate: 20.0       # [Hz]
    markers_rate: 5.0          # [Hz]
    map_resolution: 0.1        # [m] voxel size of /seal/map/cloud
    cmd_timeout: 0.1           # [s] simulated: then the PX4-like failsafe (warned once per episode)
    failsafe_hold_s: 15.0      # [s] failsafe: level and hold the position this long, then land
    failsafe_land_speed: 0.7   # [m/s] failsafe landing descent rate
    publish_viz: true          # markers on /seal/viz/obstacles and /seal/viz/wind_zones
    publish_truth: true        # /seal/sim/odom_true, /seal/sim/wind, /seal/sim/disturbance_true
    max_steps_per_callback: 200
