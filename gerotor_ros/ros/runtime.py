"""Process environment for ROS 2 from the PyPI wheels.

The wheels install their ament resource index under ``sys.prefix/share``; ``rclpy`` finds
the RMW implementation and message type support through ``AMENT_PREFIX_PATH``. A real ROS
install sets that variable by sourcing ``setup.bash``; inside our virtual environment the
project sets it, so users never have to.
"""

from __future__ import annotations

import os
import sys
import warnings
from pathlib import Path

FAST_DISCOVERY_PROFILE = Path(__file__).with_name('fastdds_fast_discovery.xml')
"""Fast DDS profile with short announcement periods (used by tests and ``gerotor up``)."""


def prepare_environment() -> None:
    """Add this interpreter's prefix to ``AMENT_PREFIX_PATH`` if it holds the ROS wheels.

    Idempotent; a prefix already on the path (a sourced ROS install) is left alone.
    """
    prefix = sys.prefix
    marker = Path(prefix, 'share', 'ament_index', 'resource_index', 'packages', 'rclpy')
    if marker.exists():
        current = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
        if prefix not in current:
            os.environ['AMENT_PREFIX_PATH'] = os.pathsep.join([prefix, *current])
    os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    # lark (pulled in by rosidl) imports the deprecated sre_parse module.
    warnings.filterwarnings('ignore', category=DeprecationWarning, module='lark.*')
    warnings.filterwarnings('ignore', message=".*module 'sre_parse' is deprecated")
    warnings.filterwarnings('ignore', message=".*module 'sre_constants' is deprecated")
