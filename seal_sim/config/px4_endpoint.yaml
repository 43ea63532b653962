# PX4-like MAVLink endpoint (seal_sim.core.px4_endpoint.EndpointConfig). SI units.
# PX4 parameter names in brackets; the endpoint also serves them over the MAVLink parameter protocol.
/px4_endpoint:
  ros__parameters:
    url: "udpout:127.0.0.1:14540"   # like PX4 SITL's offboard link (the bridge listens with udpin:127.0.0.1:14540)
    allow_remote: false             # refuse non-loopback hosts
    system_id: 1
    component_id: 1
    rate_hz: 250.0                  # [Hz] control + physics step
    streams:                        # [Hz] telemetry rates (MAV_CMD_SET_MESSAGE_INTERVAL changes them)
      heartbeat: 1.0
      sys_status: 2.0
      extended_sys_state: 5.0
      home_position: 0.5
      attitude: 50.0
      attitude_quaternion: 50.0
      local_position_ned: 50.0
      odometry: 50.0
      global_position_int: 10.0
    hover_throttle: -1.0            # [MPC_THR_HOVER] <= 0: vehicle.yaml hover_throttle
    offboard_loss_timeout: 1.0      # [s] [COM_OF_LOSS_T]
    offboard_loss_action: "hold"    # [COM_OBL_RC_ACT] hold | land
    disarm_preflight: 10.0          # [s] [COM_DISARM_PRFLT] auto-disarm if armed without take-off
    disarm_land: 2.0                # [s] [COM_DISARM_LAND]
    takeoff_altitude: 2.5           # [m] [MIS_TAKEOFF_ALT]
    land_speed: 0.7                 # [m/s] [MPC_LAND_SPEED]
    land_crawl_speed: 0.3           # [m/s] [MPC_LAND_CRWL] below land_crawl_altitude
    land_crawl_altitude: 1.0        # [m] [MPC_LAND_ALT3]
    prearm_failure: ""              # non-empty: pre-arm checks fail with this reason
    home_lat: 47.397742             # [deg] PX4 SITL default home
    home_lon: 8.545594              # [deg]
    home_alt: 488.0                 # [m] AMSL
    start: [0.0, 0.0, 0.0]          # [m] world ENU, on the ground
    start_yaw: 0.0                  # [rad]
    local_origin_at_start: true     # local NED origin at the start (as PX4 at boot); false: at the world origin
    wind: [0.0, 0.0, 0.0]           # [m/s] constant wind, world ENU
    battery_voltage: 16.2           # [V]
    battery_drain: 0.02             # [%/s] while armed
    signing_key_file: ""            # MAVLink 2 signing key (file); never logged
    signing_key_env: ""             # or: name of an environment variable holding it
    allow_unsigned: false
    clock_start: takeoff            # scenario time 0 (--scenario): takeoff (first ODOMETRY clock_start_height above home;
                                    # map_publisher_node starts on the same message) | boot
    clock_start_height: 0.3         # [m] must equal map_publisher_node's clock_start_height
    gains:                          # the endpoint's stand-in for PX4's hold/takeoff/land controller
      kp: 2.5
      kv: 3.0
      k_att: 8.0
      v_max_xy: 2.0
      v_max_up: 1.5
      v_max_down: 1.0
