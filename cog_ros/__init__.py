"""cog_ros: 3D scene understanding after Z. Ren's thesis (Brown 2018), packaged for ROS 2.

Layers (imports flow one way): ``cog_ros.core`` (ROS-free algorithms, numpy/scipy/OpenCV)
<- ``msg_adapters`` (ROS message <-> numpy) <- ``cog_ros.nodes`` (rclpy nodes, replay)
<- ``cog_ros.tools`` (the ``cog-ros`` command line).
"""

__version__ = '0.1.0'
