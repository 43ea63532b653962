"""ROS-free core of seal_controller: numpy/scipy/casadi only, never rclpy or message packages."""
