# PX4 v1.14 SIH quadrotor (airframe 10040 sihsim_quadx) as the flight stack should model it: give this file
# to every node when flying the bridge against PX4 SIH (seal_launch.py --vehicle px4_sih). SI units.
# From PX4's SIH parameters: SIH_MASS 1.0, SIH_IXX/IYY 0.025, SIH_IZZ 0.030, SIH_T_MAX 5 N per rotor,
# SIH_L_ROLL 0.2 m, SIH_KDV 1.0 N s/m (isotropic linear drag); MPC_THR_HOVER 0.5; MC_ROLLRATE_MAX 220 deg/s.
# Rate response (MC_ROLLRATE_P/MC_PITCHRATE_P 0.3 as in px4_params_sitl.yaml): body rates in the odometry
# against the commands of flights through the bridge fit a dead time of 40-60 ms (odometry stamp -> the
# rates moving: telemetry, transport, PX4's gyro filter, mixer and SIH's 50 ms motors) and then 10-20 ms of
# first order. Flights of `default` (2 each, machine load 7-14): 20 ms + 50 ms dead time 0.156 / 0.108 m
# tracking, a plain 45 ms lag without dead time 0.155 / 0.166 m.
/**:
  ros__parameters:
    mass: 1.0                       # [kg] SIH_MASS
    drag: [1.0, 1.0, 1.0]           # [N s/m] SIH_KDV (SIH applies it to the world velocity: isotropic)
    thrust_min: 0.5                 # [N]
    thrust_max: 16.0                # [N] 80 % of 4 x SIH_T_MAX = 20 N: the rest is the mixer's room for roll/pitch (at 19 N,
                                    #     all four rotors saturated in a vertical oscillation and the vehicle flipped)
    body_rate_max: [3.8, 3.8, 2.0]  # [rad/s] MC_ROLLRATE_MAX / MC_PITCHRATE_MAX 220 deg/s; yaw kept slow
    tilt_max: 0.7                   # [rad]
    arm_length: 0.2                 # [m] SIH_L_ROLL
    radius: 0.25                    # [m] collision sphere (SIH has no geometry: the same envelope as vehicle.yaml)
    hover_throttle: 0.5             # [0..1] MPC_THR_HOVER
    inertia: [0.025, 0.025, 0.030]  # [kg m^2] SIH_IXX, SIH_IYY, SIH_IZZ
    rate_time_constant: 0.02        # [s] first-order part of the rate response (fitted, see the header)
    rate_delay: 0.05                # [s] dead time before it: the NMPC predicts across it, the observer pairs thrust with it
    gravity: 9.81                   # [m/s^2]
