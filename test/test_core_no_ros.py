"""gerotor_ros.core must load without any ROS module (habit 1 of STYLE.md)."""

from __future__ import annotations

import json
import subprocess
import sys

PROBE = r"""
import importlib, json, pkgutil, sys
import gerotor_ros.bag as bag
import gerotor_ros.core as core
names = [m.name for m in pkgutil.walk_packages(core.__path__, 'gerotor_ros.core.')]
names += [m.name for m in pkgutil.walk_packages(bag.__path__, 'gerotor_ros.bag.')]
names += ['gerotor_ros.specs', 'gerotor_ros.topics', 'gerotor_ros.paths', 'gerotor_ros.study.sweeps']
for name in names:
    importlib.import_module(name)
ros = sorted(m for m in sys.modules
             if m.split('.')[0] in {'rclpy', 'rosidl_runtime_py', 'rosidl_parser', 'rmw',
                                    'builtin_interfaces', 'ament_index_python'}
             or m.split('.')[0].endswith('_msgs') or m.split('.')[0].endswith('_srvs'))
print(json.dumps({'modules': names, 'ros': ros}))
"""


def test_importing_the_core_and_the_offline_bag_tools_loads_no_ros_module():
    out = subprocess.run(
        [sys.executable, '-c', PROBE], capture_output=True, text=True, check=True
    ).stdout
    result = json.loads(out)
    assert 'gerotor_ros.core.params' in result['modules']
    assert 'gerotor_ros.bag.replay' in result['modules']
    assert result['ros'] == []
