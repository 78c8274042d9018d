"""ROS-free algorithm library: numpy, scipy and OpenCV only (no rclpy, no message types)."""
