# map_publisher_node (seal_sim.core.px4_known_map.KnownMapConfig): the scenario's map as known prior in
# bridge mode (PX4 SITL / hardware perceive no obstacles). Each key is also a ROS parameter.
/map_publisher:
  ros__parameters:
    scenario: default        # shipped name or path to a scenario YAML
    overrides: ""            # JSON scenario overrides
    map_resolution: 0.1      # [m] voxel size of /seal/map/cloud (as sim_node)
    obstacles_rate: 20.0     # [Hz] /seal/obstacles (node clock)
    markers_rate: 5.0        # [Hz]
    # scenario clock (moving obstacles, time limit): held at 0 until the take-off = the first /seal/odom sample
    # clock_start_height above the scenario's ground; px4_endpoint starts its clock on the same ODOMETRY message
    clock_start: takeoff     # takeoff | node_start
    clock_start_height: 0.3  # [m] must equal px4_endpoint's clock_start_height
    time_origin: 0.0         # [s] > 0: fixed node-clock time of scenario time 0 instead (px4_endpoint --time-origin)
    publish_map: true        # false when a mapping stack publishes /seal/map/cloud
    publish_moving: true     # false when a tracker publishes /seal/obstacles
    publish_viz: true
    publish_events: true     # goal_reached / collision / out_of_bounds / time_limit from /seal/odom on /seal/events
    truth_url: ""            # PX4 SIH ground truth (HIL_STATE_QUATERNION), udpin:127.0.0.1:<19410+N>: judge on it while it flows
    truth_timeout: 0.5       # [s] older truth: judge on /seal/odom
    flip_tilt_deg: 60.0      # [deg] tilt beyond this after take-off = crash (collision, obstacle kind "flip")
    impact_speed: 1.0        # [m/s] reaching the ground faster than this = crash (collision, obstacle kind "ground")
