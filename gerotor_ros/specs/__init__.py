"""Every node's parameter spec, importable without ROS (the CLI and the replay use them too).

One :class:`~gerotor_ros.core.params.ParamSet` per executable feeds the ROS parameter
descriptors, the YAML files in ``config/``, ``gerotor params`` and the offline replay, which
takes the very ``--params-file`` YAML files the nodes take.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from gerotor_ros.core.errors import ParameterError
from gerotor_ros.core.monitoring.config import (
    BAND_RMS_SPECS,
    DETECTOR_SPECS,
    GEAR_TRAIN_SPECS,
    RULES,
    TACH_SPECS,
    TSA_SPECS,
    MonitoringParams,
    check_detector,
    monitor_config,
    rule_config,
)
from gerotor_ros.core.params import ParamSet, load_params_file
from gerotor_ros.executables import MONITOR_NODES, NODE_NAMES
from gerotor_ros.specs.bags import PLAYER_SPECS, RECORDER_SPECS
from gerotor_ros.specs.live import FOXGLOVE_SPECS
from gerotor_ros.specs.sources import DAQ_SPECS, ENCODER_SPECS, SIM_RIG_SPECS

_SPECS: dict[str, ParamSet] = {
    'sim_rig': SIM_RIG_SPECS,
    'daq': DAQ_SPECS,
    'encoder': ENCODER_SPECS,
    'tsa': TSA_SPECS,
    'band_rms': BAND_RMS_SPECS,
    'detector': DETECTOR_SPECS,
    'recorder': RECORDER_SPECS,
    'player': PLAYER_SPECS,
    'foxglove': FOXGLOVE_SPECS,
}

NODE_SPECS: dict[str, ParamSet] = {name: _SPECS[name] for name in NODE_NAMES}
"""Executable name -> its parameter spec, in the order of
:data:`gerotor_ros.executables.EXECUTABLES` (a node without a spec is a KeyError here)."""


def node_specs(node: str) -> ParamSet:
    """Return the ParamSet of ``node``.

    Raises
    ------
    ParameterError
        If there is no such node.
    """
    try:
        return NODE_SPECS[node]
    except KeyError:
        raise ParameterError(f'unknown node {node!r}; known: {", ".join(NODE_SPECS)}') from None


def node_params(node: str, files: Sequence[str | Path] = ()) -> dict[str, Any]:
    """Return the validated parameters of ``node``: defaults, then each file's section in turn.

    A later file overrides an earlier one, as repeated ``--params-file`` do for a node.
    """
    specs = node_specs(node)
    values: dict[str, Any] = {}
    for path in files:
        values.update(load_params_file(path, node, NODE_SPECS))
    # ROS 2's standard QoS overrides are the middleware's (rclpy checks them), not ours.
    values = {k: v for k, v in values.items() if not k.startswith('qos_overrides.')}
    validated = specs.validate(values)
    check_together(node, validated)
    return validated


def check_together(node: str, values: dict[str, Any]) -> None:
    """Run the checks across parameters that the node runs when it starts.

    Raises
    ------
    ParameterError
        If values valid one by one do not fit together (a detector rule's alert level
        above its danger level, an empty speed range, ...).
    """
    if node == 'detector':
        check_detector(values)


def monitoring_params(files: Sequence[str | Path] = ()) -> MonitoringParams:
    """Read the monitors' sections of ROS 2 parameter files (``/**/tsa:`` ...).

    Sections of the other nodes are validated too, as a node reading the file would.

    Raises
    ------
    ParameterError
        If a file is unreadable or a value is invalid for its node.
    """
    return MonitoringParams(*(node_params(node, files) for node in MONITOR_NODES))


__all__ = [
    'BAND_RMS_SPECS',
    'DAQ_SPECS',
    'DETECTOR_SPECS',
    'ENCODER_SPECS',
    'FOXGLOVE_SPECS',
    'GEAR_TRAIN_SPECS',
    'MONITOR_NODES',
    'NODE_SPECS',
    'PLAYER_SPECS',
    'RECORDER_SPECS',
    'RULES',
    'SIM_RIG_SPECS',
    'TACH_SPECS',
    'TSA_SPECS',
    'MonitoringParams',
    'check_together',
    'monitoring_params',
    'monitor_config',
    'node_params',
    'node_specs',
    'rule_config',
]
