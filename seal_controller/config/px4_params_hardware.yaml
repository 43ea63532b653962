# PX4 v1.14 parameters for a first real flight with the bridge (review every value for your airframe before use;
# `px4_params: hardware`, seal_launch.py --px4-params hardware). The bridge writes them only while disarmed.
# Not written here, set them in QGroundControl for your vehicle: MPC_THR_HOVER (measure it in a position-mode
# hover; the bridge reads it for its thrust mapping), the geofence (GF_*), battery failsafes (BAT_*), RC
# kill switch and mode switch, and the height source (EKF2_HGT_REF: range finder or vision indoors).
COM_OF_LOSS_T: 0.5      # [s] offboard setpoints lost this long -> failsafe
COM_OBL_RC_ACT: 5       # offboard loss with RC available: 5 = Hold (the pilot takes over in Position mode)
COM_FAIL_ACT_T: 3.0     # [s] Hold before a failsafe action (time for the pilot to react)
COM_DISARM_LAND: 2.0    # [s] auto-disarm after landing
COM_DISARM_PRFLT: 10.0  # [s] auto-disarm when armed but not taking off
COM_RC_OVERRIDE: 3      # sticks moved -> Position mode, in auto modes and in offboard (pilot override)
