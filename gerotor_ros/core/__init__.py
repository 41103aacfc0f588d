"""Pure numpy/scipy core: parameters, gears, model, sensors, signal processing, detection.

Nothing under ``gerotor_ros.core`` imports ROS; ``test/test_core_no_ros.py`` proves it.
"""
