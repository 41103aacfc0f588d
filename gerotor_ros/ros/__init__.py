"""ROS 2 adapters: the only place that knows message types, QoS and parameter declaration.

Importing this package prepares the process environment for the ROS 2 wheels before any
``rclpy`` import happens (see :func:`gerotor_ros.ros.runtime.prepare_environment`).
"""

from gerotor_ros.ros.runtime import prepare_environment

prepare_environment()
