"""Monitors only (for a real DAQ source): ``ros2 launch gerotor_ros monitor.launch.py``.

Without ``ros2 launch`` (PyPI wheels), start the same executables with their config files.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch_ros.actions import Node


def generate_launch_description() -> LaunchDescription:
    """Return the monitoring nodes, each with its ``config/<node>.yaml``."""
    config = os.path.join(get_package_share_directory('gerotor_ros'), 'config')
    nodes = ['band_rms', 'tsa', 'detector']
    return LaunchDescription(
        [
            Node(
                package='gerotor_ros',
                executable=name,
                name=name,
                namespace='gerotor',
                parameters=[os.path.join(config, f'{name}.yaml')],
                output='screen',
            )
            for name in nodes
        ]
    )
