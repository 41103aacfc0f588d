"""Monitors only (for a real DAQ source): ``ros2 launch gerotor_ros monitor.launch.py``.

``composed:=true`` runs the three monitors in one process (the ``monitors`` executable),
which needs less CPU. Without ``ros2 launch`` (PyPI wheels), start the same executables with
their config files.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition, UnlessCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from gerotor_ros.executables import MONITOR_NODES


def generate_launch_description() -> LaunchDescription:
    """Return the monitoring nodes, each with its ``config/<node>.yaml``."""
    config = os.path.join(get_package_share_directory('gerotor_ros'), 'config')
    nodes = MONITOR_NODES
    composed = LaunchConfiguration('composed')
    separate = [
        Node(
            package='gerotor_ros',
            executable=name,
            name=name,
            namespace='gerotor',
            parameters=[os.path.join(config, f'{name}.yaml')],
            output='screen',
            # A crashed monitor comes back on its own; the others never stopped.
            respawn=True,
            respawn_delay=1.0,
            condition=UnlessCondition(composed),
        )
        for name in nodes
    ]
    # No ``name=`` here: it would give all three nodes of the process the same name.
    together = Node(
        package='gerotor_ros',
        executable='monitors',
        namespace='gerotor',
        parameters=[os.path.join(config, f'{name}.yaml') for name in nodes],
        output='screen',
        respawn=True,
        respawn_delay=1.0,
        condition=IfCondition(composed),
    )
    argument = DeclareLaunchArgument(
        'composed', default_value='false', description='run the monitors in one process'
    )
    return LaunchDescription([argument, *separate, together])
