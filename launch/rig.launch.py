"""The simulated rig and its monitors for a real ROS 2 install.

``ros2 launch gerotor_ros rig.launch.py scenario:=cavitation_onset`` starts the same graph as
``gerotor up``: sim_rig with the scenario, band_rms, tsa and detector.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch_ros.actions import Node

from gerotor_ros.executables import MONITOR_NODES


def _nodes(context):
    config = os.path.join(get_package_share_directory('gerotor_ros'), 'config')
    scenario = context.launch_configurations['scenario']
    scenario_file = os.path.join(config, 'scenarios', f'{scenario}.yaml')
    return [
        Node(
            package='gerotor_ros',
            executable=name,
            name=name,
            namespace='gerotor',
            parameters=[os.path.join(config, f'{name}.yaml'), scenario_file],
            output='screen',
        )
        for name in ('sim_rig', *MONITOR_NODES)
    ]


def generate_launch_description() -> LaunchDescription:
    """Return the rig graph with a ``scenario`` argument (config/scenarios/<name>.yaml)."""
    return LaunchDescription(
        [
            DeclareLaunchArgument('scenario', default_value='healthy_700'),
            OpaqueFunction(function=_nodes),
        ]
    )
