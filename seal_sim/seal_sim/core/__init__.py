"""ROS-free core of seal_sim: numpy/scipy/casadi only, never rclpy or message packages."""
