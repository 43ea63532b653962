# MAVLink bridge to PX4 offboard (seal_controller.core.mavlink_bridge.BridgeConfig). SI units.
# Every key is also a ROS parameter: --ros-args -p url:=serial:/dev/ttyACM0:921600
/mavlink_bridge:
  ros__parameters:
    url: "udpin:127.0.0.1:14540"     # PX4 SITL offboard link; hardware: "serial:/dev/ttyACM0:921600"
    allow_remote: false              # refuse non-loopback hosts (binding 0.0.0.0 exposes the vehicle)
    system_id: 255                   # our MAVLink ids
    component_id: 191                # 191 = MAV_COMP_ID_ONBOARD_COMPUTER
    target_system: 0                 # 0 = first PX4 heartbeat heard
    target_component: 1
    heartbeat_type: "gcs"            # gcs | onboard_controller
    setpoint_rate_hz: 50.0           # [Hz] SET_ATTITUDE_TARGET stream (>= 50), the floor
    forward_immediately: true        # also send each new /seal/cmd at once (a 100 Hz NMPC -> 100 Hz setpoints)
    heartbeat_rate_hz: 1.0           # [Hz]
    telemetry_rate_hz: 100.0         # [Hz] requested ODOMETRY / ATTITUDE_QUATERNION / LOCAL_POSITION_NED rate (the NMPC ticks on each ODOMETRY)
    velocity_consistency_tau: 0.5    # [s] slow part of PX4's velocity pulled onto d(position)/dt (0: as sent; README_mavlink.md)
    link_timeout: 3.0                # [s] no PX4 heartbeat -> link lost
    reconnect_period: 2.0            # [s] reopen a failed transport
    cmd_timeout: 0.2                 # [s] /seal/cmd older than this is stale
    hover_hold_time: 1.0             # [s] stale: level through body rates this long, then safe_mode
    liftoff_height: 0.2              # [m] above the ground anchor + PX4 in_air = airborne (observer and NMPC start)
    max_ground_tilt_deg: 20.0        # [deg] refuse to arm a vehicle tilted more than this on the ground
    level_gain: 3.0                  # [1/s] levelling body-rate gain of the stale-command setpoint
    safe_mode: "hold"                # hold (AUTO.LOITER) | land (AUTO.LAND)
    stream_before_offboard: 1.2      # [s] setpoint streaming before requesting OFFBOARD (> 1)
    command_timeout: 1.0             # [s] COMMAND_ACK / heartbeat confirmation wait
    command_retries: 3
    takeoff_timeout: 5.0             # [s] < PX4 COM_DISARM_PRFLT (10 s): armed but still on the ground -> disarm
    idle_throttle: 0.0               # [0..1] armed on the ground without commands
    hover_throttle: -1.0             # [0..1] MPC_THR_HOVER for the thrust mapping; <= 0: PX4's MPC_THR_HOVER once read
    px4_params: ""                   # PX4 parameter set written at link-up (disarmed): sitl | hardware | a YAML file
    ground_anchor: true              # heights above the ground PX4 reports at arming (see README_mavlink.md)
    signing_key_file: ""             # MAVLink 2 signing key file (64 hex digits, 32 raw bytes, or a passphrase)
    signing_key_env: ""              # or the name of an environment variable holding it (never logged)
    signing_link_id: 0
    allow_unsigned: false
    vehicle_config: ""               # vehicle YAML (empty: seal_msgs_py/config/vehicle.yaml)
    world_offset: [0.0, 0.0, 0.0]    # [m] world ENU position of the ground point under the vehicle at arming
    auto_arm: false                  # arm in OFFBOARD and take off by itself once the link is up and /seal/cmd flows (once)
    takeoff_altitude: 1.5            # [m] above the ground at arming
    takeoff_turn: false              # turn to takeoff_yaw while climbing (false: keep the current heading)
    takeoff_yaw: 0.0                 # [rad] ENU heading of the take-off with takeoff_turn
    takeoff_via: "goal"              # goal (/goal_pose, planner) | trajectory (/seal/trajectory hold, NMPC only)
