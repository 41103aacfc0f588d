"""band_rms as a separate process, driven over DDS by the test process."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import CONFIG, RosClient

FS = 51200.0
BLOCK = 1024


def _info_json(channels: list[tuple[str, str]]) -> str:
    return json.dumps(
        {
            'sample_rate_hz': FS,
            'block_size': BLOCK,
            'channels': [{'name': n, 'unit': u} for n, u in channels],
            'source': 'file',
        }
    )


def _publishers(client: RosClient):
    from sensor_msgs.msg import PointCloud2
    from std_msgs.msg import String

    from gerotor_ros.ros import qos

    info = client.node.create_publisher(String, '/gerotor/daq/info', qos.LATCHED)
    frames = client.node.create_publisher(PointCloud2, '/gerotor/daq/frames', qos.STREAM)
    return info, frames


def _collect(client: RosClient, topic: str, sink: list):
    from sensor_msgs.msg import JointState

    from gerotor_ros.ros import qos

    return client.node.create_subscription(JointState, topic, sink.append, qos.STREAM)


def _signal(n: int) -> np.ndarray:
    """accel_x: 2.0 at 1 kHz + 1.0 at 5 kHz (m/s^2); mic: 0.2 Pa at 1 kHz; tach: square."""
    t = np.arange(n) / FS
    accel = 2.0 * np.sin(2 * np.pi * 1000 * t) + 1.0 * np.sin(2 * np.pi * 5000 * t)
    mic = 0.2 * np.sqrt(2) * np.sin(2 * np.pi * 1000 * t)
    tach = (np.sin(2 * np.pi * 11.0 * t) > 0.95) * 5.0
    return np.column_stack([accel, mic, tach]).astype(np.float32)


def test_node_with_params_file_is_seen_and_computes_band_rms(launch, ros_client):
    from std_msgs.msg import String

    from gerotor_ros.ros.frames import frames_message

    node = launch('band_rms', params_file=CONFIG / 'band_rms.yaml')
    assert ros_client.spin_until(lambda: '/gerotor/band_rms' in ros_client.node_names()), (
        f'band_rms not discovered; stderr:\n{node.stderr}'
    )
    accel_values: list = []
    mic_values: list = []
    _collect(ros_client, '/gerotor/band_rms/accel_x', accel_values)
    _collect(ros_client, '/gerotor/band_rms/mic', mic_values)
    info_pub, frames_pub = _publishers(ros_client)
    info_pub.publish(String(data=_info_json([('accel_x', 'm/s^2'), ('mic', 'Pa'), ('tach', 'V')])))
    assert ros_client.spin_until(lambda: frames_pub.get_subscription_count() > 0)
    ros_client.spin_for(0.3)  # let the latched daq/info arrive first

    samples = _signal(BLOCK * 40)  # 0.8 s: five 0.16 s frames
    t0_ns = 1_700_000_000 * 10**9
    for k in range(40):
        stamp = t0_ns + round(k * BLOCK * 1e9 / FS)
        frames_pub.publish(
            frames_message(
                samples[k * BLOCK : (k + 1) * BLOCK], ['accel_x', 'mic', 'tach'], stamp, 'pump'
            )
        )
        ros_client.spin_for(0.005)
    assert ros_client.spin_until(lambda: len(accel_values) >= 5 and len(mic_values) >= 5)
    node.assert_alive()

    first = accel_values[0]
    values = dict(zip(first.name, first.position))
    # Tones at exact bin frequencies of a 8192-sample Hann frame: Parseval gives A/sqrt(2).
    assert values['rms1_m_s2'] == pytest.approx(2.0 / np.sqrt(2), rel=1e-4)
    assert values['rms2_m_s2'] == pytest.approx(1.0 / np.sqrt(2), rel=1e-4)
    assert values['rms_overall_m_s2'] == pytest.approx(np.sqrt(2.5), rel=1e-4)
    assert values['band_3000_8000_m_s2'] == pytest.approx(1.0 / np.sqrt(2), rel=1e-4)
    # Frame stamps are the data's time: frame k starts k * 8192 samples after t0.
    stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in accel_values[:5]]
    assert np.allclose(np.diff(stamps), 8192 / FS * 1e9, atol=2)
    assert stamps[0] == t0_ns
    mic = dict(zip(mic_values[0].name, mic_values[0].position))
    # 0.2 Pa RMS = 80.0 dB SPL, A-weighting is 0 dB at 1 kHz.
    assert mic['dba'] == pytest.approx(80.0, abs=0.01)


def test_a_nan_channel_is_reported_its_frame_skipped_and_the_node_keeps_running(
    launch, ros_client
):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from std_msgs.msg import String

    from gerotor_ros.ros import qos
    from gerotor_ros.ros.frames import frames_message

    node = launch('band_rms', '-p', 'frame_duration_s:=0.02', '-p', 'update_period_s:=0.02')
    statuses: list = []
    ros_client.node.create_subscription(
        DiagnosticArray, '/diagnostics', lambda m: statuses.extend(m.status), qos.EVENTS
    )
    values: list = []
    mic: list = []
    _collect(ros_client, '/gerotor/band_rms/accel_x', values)
    _collect(ros_client, '/gerotor/band_rms/mic', mic)
    info_pub, frames_pub = _publishers(ros_client)
    info_pub.publish(String(data=_info_json([('accel_x', 'm/s^2'), ('mic', 'Pa'), ('tach', 'V')])))
    assert ros_client.spin_until(lambda: frames_pub.get_subscription_count() > 0), node.stderr
    ros_client.spin_for(0.3)
    samples = _signal(BLOCK * 6)
    bad = samples[:BLOCK].copy()
    bad[10, 0] = np.nan
    names = ['accel_x', 'mic', 'tach']
    frames_pub.publish(frames_message(bad, names, 0, 'pump'))
    for k in range(1, 6):
        frames_pub.publish(
            frames_message(
                samples[k * BLOCK : (k + 1) * BLOCK], names, round(k * BLOCK * 1e9 / FS), 'pump'
            )
        )
    assert ros_client.spin_until(lambda: len(values) >= 5 and len(mic) >= 6)
    # One frame per block: accel_x's frame of the NaN block is left out, mic's is not.
    assert [m.header.stamp.nanosec for m in values][0] > 0
    assert [m.header.stamp.nanosec for m in mic][0] == 0

    def warned() -> bool:
        return any(
            s.name == 'gerotor/band_rms' and s.level == DiagnosticStatus.WARN for s in statuses
        )

    assert ros_client.spin_until(warned, timeout=5.0)
    status = [s for s in statuses if s.name == 'gerotor/band_rms'][-1]
    assert '1 NaN/inf channel' in status.message
    values = {kv.key: kv.value for kv in status.values}
    assert values['NaN_inf_channel'] == '1'
    node.assert_alive()


@pytest.mark.parametrize(
    ('override', 'expected'),
    [
        ('band_split_hz:=-5.0', "'band_split_hz': value -5.0 Hz is outside the allowed range"),
        ('window:=kaiser', "'window': value 'kaiser' is not one of 'hann', 'rect'"),
        ('frame_duration_s:=fast', "parameter 'frame_duration_s'"),
    ],
)
def test_bad_parameter_fails_at_start_with_a_clear_message(launch, override, expected):
    node = launch('band_rms', '-p', override)
    assert node.wait() == 2
    assert expected in node.stderr
    assert 'Traceback' not in node.stderr


def test_frames_that_arrive_before_daq_info_are_held_and_analysed_once_it_arrives(
    launch, ros_client
):
    from std_msgs.msg import String

    from gerotor_ros.ros.frames import frames_message

    launch('band_rms', '-p', 'frame_duration_s:=0.02', '-p', 'update_period_s:=0.02')
    values: list = []
    _collect(ros_client, '/gerotor/band_rms/accel_x', values)
    info_pub, frames_pub = _publishers(ros_client)
    assert ros_client.spin_until(lambda: frames_pub.get_subscription_count() > 0)
    samples = _signal(BLOCK * 5)
    names = ['accel_x', 'mic', 'tach']
    for k in range(5):
        block = samples[k * BLOCK : (k + 1) * BLOCK]
        frames_pub.publish(frames_message(block, names, round(k * BLOCK * 1e9 / FS), 'pump'))
    ros_client.spin_for(0.5)
    assert values == []  # nothing can be analysed without the stream description
    info_pub.publish(String(data=_info_json([('accel_x', 'm/s^2'), ('mic', 'Pa'), ('tach', 'V')])))
    # One 1024-sample frame per block: all five blocks held and analysed, the first one too.
    assert ros_client.spin_until(lambda: len(values) >= 5)
    assert values[0].header.stamp.sec == 0 and values[0].header.stamp.nanosec == 0
