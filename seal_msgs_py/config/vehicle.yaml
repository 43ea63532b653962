# Vehicle parameters shared by every SEAL-py node (seal_msgs_py.vehicle.VehicleParams).
# "/**" = applies to all nodes. SI units; see the dataclass for ranges.
/**:
  ros__parameters:
    mass: 1.5                       # [kg]
    drag: [0.35, 0.35, 0.12]        # [N s/m] diagonal of body-frame rotor drag D
    thrust_min: 1.0                 # [N]
    thrust_max: 32.0                # [N] (about 2.2 x hover)
    body_rate_max: [4.0, 4.0, 2.0]  # [rad/s] |p| |q| |r|, FLU
    tilt_max: 0.7                   # [rad] largest commanded roll/pitch
    arm_length: 0.17                # [m]
    radius: 0.25                    # [m] collision sphere of the vehicle
    hover_throttle: 0.5             # [0..1] PX4 MPC_THR_HOVER-style, used by the MAVLink bridge
    inertia: [0.012, 0.012, 0.022]  # [kg m^2] Jxx Jyy Jzz, body FLU (used by seal_sim's px4_pid rate loop)
    rate_time_constant: 0.045       # [s] body-rate response to a rate command, first-order fit (NMPC model)
    gravity: 9.81                   # [m/s^2]
