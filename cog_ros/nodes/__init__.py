"""rclpy nodes, the node framework, replay and bag I/O (the ROS layer)."""

from cog_ros._threads import limit_blas_threads

limit_blas_threads()  # before any node module imports numpy (see cog_ros/_threads.py)
