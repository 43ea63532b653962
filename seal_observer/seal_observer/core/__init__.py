"""ROS-free core of seal_observer: numpy/scipy/casadi only, never rclpy or message packages."""
