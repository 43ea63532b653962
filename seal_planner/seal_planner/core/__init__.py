"""ROS-free core of seal_planner: numpy/scipy/casadi only, never rclpy or message packages."""
