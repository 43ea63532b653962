"""seal_msgs_py: the shared interface of SEAL-py.

Modules: ``frames`` (attitude and frame conventions), ``vehicle`` (parameters and the
nominal model), ``types`` (State, Command, Disturbance, Obstacle, Trajectory), ``topics``
(names and QoS), ``params`` (YAML -> validated config dataclasses) and ``convert``
(ROS messages; the only module that imports message packages) and ``mavlink_link`` (the
MAVLink 2 transport the bridge and the PX4-like endpoint share; needs pymavlink).
"""
__version__ = "0.1.0"
