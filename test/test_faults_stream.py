"""Fault catalogue, streams: stream descriptions that no node may use, said on /diagnostics."""

from __future__ import annotations

import json

import pytest


def _info(fs: float, channels=(('accel_x', 'm/s^2'), ('tach', 'V'))) -> str:
    return json.dumps(
        {
            'sample_rate_hz': fs,
            'block_size': 1024,
            'channels': [{'name': n, 'unit': u} for n, u in channels],
            'source': 'file',
        }
    )


@pytest.mark.parametrize(
    ('node', 'info', 'reason'),
    [
        ('band_rms', _info(1e-300), 'sample_rate_hz must be a number in'),
        ('tsa', _info(1e300), 'sample_rate_hz must be a number in'),
        ('band_rms', _info(51200.0, (('accel-x', 'm/s^2'),)), "'accel-x'"),
        ('detector', _info(51200.0, (('../etc', 'm/s^2'),)), "'../etc'"),
        ('tsa', '{"sample_rate_hz": true}', 'lacks'),
    ],
)
def test_the_only_daq_info_being_invalid_is_said_with_its_reason_and_the_node_lives(
    launch, ros_client, node, info, reason
):
    from diagnostic_msgs.msg import DiagnosticArray
    from std_msgs.msg import String

    from gerotor_ros.ros import qos

    process = launch(node)
    statuses: list = []
    ros_client.node.create_subscription(
        DiagnosticArray, '/diagnostics', lambda m: statuses.extend(m.status), qos.EVENTS
    )
    publisher = ros_client.node.create_publisher(String, '/gerotor/daq/info', qos.LATCHED)
    publisher.publish(String(data=info))

    def said() -> bool:
        return any(
            s.name == f'gerotor/{node}' and 'waiting for a valid daq/info' in s.message
            for s in statuses
        )

    assert ros_client.spin_until(said, timeout=20.0), [s.message for s in statuses][-5:]
    message = next(s.message for s in statuses if 'waiting for a valid daq/info' in s.message)
    assert reason in message
    process.assert_alive()
