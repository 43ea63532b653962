# PX4 v1.14 parameters for flying the bridge against SITL (SIH quad or Gazebo), written by the bridge at
# link-up with `px4_params: sitl` (seal_launch.py --px4-params sitl). Integers go out as INT32, floats as REAL32.
# Boot-time parameters (set before PX4 starts, e.g. `px4-sih start -p EKF2_HGT_REF=2 -p EKF2_RNG_CTRL=2`):
#   EKF2_HGT_REF: 2 and EKF2_RNG_CTRL: 2 - height from the range finder: within ~0.1 m instead of the GNSS
#   height's 0.3-1 m error (the estimator reads them at start; writing them at run time does not switch it).
COM_OF_LOSS_T: 0.5      # [s] offboard setpoints lost this long -> failsafe (default 1.0: a dead bridge's last
                        #     rate setpoint runs for a whole second)
COM_OBL_RC_ACT: 4       # offboard loss action: 4 = Land (default 0 = Position mode, which without RC falls
                        #     through to NAV_RCL_ACT = Return: a climb to the return altitude)
COM_FAIL_ACT_T: 1.0     # [s] Hold before the failsafe action (default 5)
COM_DISARM_LAND: 2.0    # [s] auto-disarm after landing (the launcher waits for the disarm)
COM_DISARM_PRFLT: 10.0  # [s] auto-disarm when armed but not taking off (the bridge's takeoff_timeout is 5 s)
MC_ROLLRATE_P: 0.3      # rate-loop P twice PX4's generic 0.15: with 0.15 the SIH quad answers a body-rate step
MC_PITCHRATE_P: 0.3     #     ~140 ms late, far from the NMPC's 45 ms rate model (the flights oscillated and flipped)
