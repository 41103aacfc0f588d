"""Sensor drivers publish best effort (SensorDataQoS): the monitors and the recorder take it,
and the standard qos_overrides parameters set the frames subscription."""

from __future__ import annotations

import numpy as np
import pytest
from bagtools import info_json
from conftest import RosClient

FS = 51200.0
BLOCK = 1024
BLOCKS = 60
INFO = info_json(['accel_x'], FS, BLOCK)


def _sensor_publishers(client: RosClient):
    from rclpy.event_handler import PublisherEventCallbacks
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import PointCloud2
    from std_msgs.msg import String

    from gerotor_ros.ros import qos

    info = client.node.create_publisher(String, '/gerotor/daq/info', qos.LATCHED)
    # Until the subscribers adapt they request an incompatible (reliable) QoS: expected here.
    quiet = PublisherEventCallbacks(incompatible_qos=lambda event: None)
    frames = client.node.create_publisher(
        PointCloud2, '/gerotor/daq/frames', qos_profile_sensor_data, event_callbacks=quiet
    )
    info.publish(String(data=INFO))
    return frames


def _publish_blocks(client: RosClient, frames) -> None:
    from gerotor_ros.ros.frames import frames_message

    t = np.arange(BLOCK * BLOCKS) / FS
    samples = (2.0 * np.sin(2 * np.pi * 1000 * t)).astype(np.float32)[:, None]
    t0 = 1_700_000_000 * 10**9
    for k in range(BLOCKS):
        block = samples[k * BLOCK : (k + 1) * BLOCK]
        frames.publish(frames_message(block, ['accel_x'], t0 + round(k * BLOCK * 1e9 / FS), 'x'))
        client.spin_for(0.01)  # paced like a DAQ: best effort loses nothing here


def test_band_rms_and_the_recorder_take_a_best_effort_sensor_stream(launch, ros_client, tmp_path):
    from sensor_msgs.msg import JointState

    from gerotor_ros.bag.replay import replay_bag
    from gerotor_ros.ros import qos

    levels: list = []
    ros_client.node.create_subscription(
        JointState, '/gerotor/band_rms/accel_x', levels.append, qos.STREAM
    )
    band = launch('band_rms')
    recorder = launch('recorder', '-p', f'output:={tmp_path / "bag"}')
    frames = _sensor_publishers(ros_client)
    # A reliable subscriber does not match a best-effort publisher: both must have adapted.
    assert ros_client.spin_until(lambda: frames.get_subscription_count() == 2, timeout=20), (
        band.stderr + recorder.stderr
    )
    ros_client.spin_for(0.3)
    _publish_blocks(ros_client, frames)
    # 60 blocks = 7.5 frames of 8192 samples: 7 band frames of 2/sqrt(2) m/s^2.
    assert ros_client.spin_until(lambda: len(levels) >= 7, timeout=20), band.stderr
    values = dict(zip(levels[0].name, levels[0].position))
    assert values['rms1_m_s2'] == pytest.approx(2.0 / np.sqrt(2), rel=1e-4)
    assert 'best-effort publisher' in band.stderr
    ros_client.spin_for(0.5)
    assert recorder.stop() == 0, recorder.stderr
    assert 'recorded best effort' in recorder.stderr
    result, contents = replay_bag(tmp_path / 'bag')
    assert contents.counts['/gerotor/daq/frames'] == BLOCKS, recorder.stderr
    assert result.gaps == []


def test_qos_overrides_set_the_frames_subscription(launch, ros_client):
    from rclpy.qos import ReliabilityPolicy

    node = launch(
        'band_rms', '-p', 'qos_overrides./gerotor/daq/frames.subscription.reliability:=best_effort',
        '-p', 'qos_overrides./gerotor/daq/frames.subscription.depth:=50',
    )  # fmt: skip

    def subscription():
        found = ros_client.node.get_subscriptions_info_by_topic('/gerotor/daq/frames')
        return [i for i in found if i.node_name == 'band_rms']

    assert ros_client.spin_until(lambda: bool(subscription()), timeout=20), node.stderr
    (info,) = subscription()
    assert info.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT
    # The graph does not carry the depth; the node's own parameter does.
    from rcl_interfaces.srv import GetParameters

    service = ros_client.node.create_client(GetParameters, '/gerotor/band_rms/get_parameters')
    assert service.wait_for_service(timeout_sec=15)
    future = service.call_async(
        GetParameters.Request(names=['qos_overrides./gerotor/daq/frames.subscription.depth'])
    )
    assert ros_client.spin_until(future.done)
    assert future.result().values[0].integer_value == 50
    node.assert_alive()


def test_a_params_file_with_qos_overrides_is_valid_for_the_tools(tmp_path):
    import subprocess

    from conftest import BIN

    path = tmp_path / 'qos.yaml'
    path.write_text(
        '/**/band_rms:\n  ros__parameters:\n    qos_overrides:\n      /gerotor/daq/frames:\n'
        '        subscription:\n          reliability: best_effort\n'
    )
    done = subprocess.run([str(BIN / 'gerotor'), 'params', 'band_rms', '--check', str(path)],
                          capture_output=True, text=True)  # fmt: skip
    assert done.returncode == 0, done.stderr
