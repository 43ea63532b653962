# map_publisher_node (seal_sim.core.px4_known_map.KnownMapConfig): the scenario's map as known prior in
# bridge mode (PX4 SITL / hardware perceive no obstacles). Each key is also a ROS parameter.
/map_publisher:
  ros__parameters:
    scenario: default        # shipped name or path to a scenario YAML
    overrides: ""            # JSON scenario overrides
    map_resolution: 0.1      # [m] voxel size of /seal/map/cloud (as sim_node)
    obstacles_rate: 20.0     # [Hz] /seal/obstacles (node clock)
    markers_rate: 5.0        # [Hz]
    time_origin: 0.0         # [s] node-clock time of scenario time 0 (0: node start); share it with px4_endpoint --time-origin
    publish_map: true        # false when a mapping stack publishes /seal/map/cloud
    publish_moving: true     # false when a tracker publishes /seal/obstacles
    publish_viz: true
    publish_events: true     # goal_reached / collision / out_of_bounds / time_limit from /seal/odom on /seal/events
