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


def _two_channel_stream(seconds: float = 6.0, rpm: float = 1500.0):
    """accel_x (mesh tone), accel_y (its second harmonic), a 1/rev tach: (info, blocks)."""
    import numpy as np

    from gerotor_ros.core.stream import ChannelInfo, StreamInfo

    fs, block = 51200.0, 1024
    rng = np.random.default_rng(3)
    n = int(seconds * fs) // block * block
    theta = 2 * np.pi * rpm / 60 * np.arange(n) / fs
    accel_x = 2.0 * np.cos(36 * theta) + 0.05 * rng.standard_normal(n)
    accel_y = 1.0 * np.cos(72 * theta) + 0.05 * rng.standard_normal(n)
    tach = np.where(np.mod(theta / (2 * np.pi), 1.0) < 0.04, 5.0, 0.0)
    samples = np.column_stack([accel_x, accel_y, tach]).astype('<f4')
    info = StreamInfo(
        fs, block,
        (ChannelInfo('accel_x', 'm/s^2'), ChannelInfo('accel_y', 'm/s^2'), ChannelInfo('tach', 'V')),
        'file',
    )  # fmt: skip
    blocks = [
        (round(k * block * 1e9 / fs), samples[k * block : (k + 1) * block])
        for k in range(n // block)
    ]
    return info, blocks


def _run(info, blocks):
    from gerotor_ros.core.monitoring.config import MonitoringParams
    from gerotor_ros.core.monitoring.pipeline import MonitoringPipeline

    params = MonitoringParams().with_tsa(channels=['accel_x', 'accel_y'])
    pipe = MonitoringPipeline(params, keep_frames=True)
    pipe.add_info(info)
    for stamp_ns, block in blocks:
        pipe.add_block(stamp_ns, info.channel_names, block)
    return pipe.finish()


def _of(frames, channel):
    return [(stamp, values) for ch, stamp, values in frames if ch == channel]


def test_a_dead_nan_channel_is_a_sensor_fault_of_its_own_and_the_others_are_analysed_as_before():
    import numpy as np

    info, blocks = _two_channel_stream()
    clean = _run(info, blocks)
    dead = [(s, b.copy()) for s, b in blocks]
    for _, block in dead[100:]:
        block[:, 1] = np.nan  # accel_y's cable came off, its DAQ channel reads NaN
    result = _run(info, dead)
    # accel_x: every tsa and band frame exactly as without the fault; no gap.
    assert result.gaps == []
    assert _of(result.frames, 'accel_x') == _of(clean.frames, 'accel_x')
    assert _of(result.band_frames, 'accel_x') == _of(clean.band_frames, 'accel_x')
    # accel_y: its frames up to the fault only, and its own sensor fault.
    t_fault = blocks[100][0]
    assert _of(result.frames, 'accel_y')
    assert all(stamp < t_fault for stamp, _ in _of(result.frames, 'accel_y'))
    assert all(stamp < t_fault for stamp, _ in _of(result.band_frames, 'accel_y'))
    sensor = [a for a in result.alerts if a['name'] == 'gerotor/sensor/accel_y']
    assert sensor and sensor[0]['level'] == 'ERROR'
    assert not [a for a in result.alerts if a['name'] == 'gerotor/sensor/accel_x']
    assert any('NaN/inf samples in accel_y' in p for p in result.problems), result.problems


def test_a_channel_that_comes_back_is_analysed_again_and_the_band_levels_of_the_others_never_stop():
    import numpy as np

    info, blocks = _two_channel_stream()
    clean = _run(info, blocks)
    spell = [(s, b.copy()) for s, b in blocks]
    for _, block in spell[100:150]:  # 2.0-3.0 s
        block[5:50, 1] = np.inf
    result = _run(info, spell)
    assert _of(result.band_frames, 'accel_x') == _of(clean.band_frames, 'accel_x')
    t_back = blocks[150][0]
    assert any(stamp >= t_back for stamp, _ in _of(result.frames, 'accel_y'))
    assert any(stamp >= t_back for stamp, _ in _of(result.band_frames, 'accel_y'))
    # accel_x's tsa frames: the same as without the spell while accel_y was out (nothing
    # stops for it); when accel_y comes back every monitor restarts together, which costs
    # accel_x the frame in progress, and tracking goes on.
    frame_ns = round(0.32e9)
    done = [f for f in _of(clean.frames, 'accel_x') if f[0] + frame_ns <= t_back]
    assert [f for f in _of(result.frames, 'accel_x') if f[0] + frame_ns <= t_back] == done
    assert len(done) == 9  # three of them (1.92-2.88 s) completed during the spell
    assert any(stamp >= t_back for stamp, _ in _of(result.frames, 'accel_x'))


def test_one_absurd_stamp_live_is_an_outlier_and_every_later_block_is_analysed(launch, ros_client):
    import numpy as np
    from sensor_msgs.msg import JointState, PointCloud2
    from std_msgs.msg import String

    from gerotor_ros.ros import qos
    from gerotor_ros.ros.frames import frames_message

    node = launch('band_rms', '-p', 'frame_duration_s:=0.02', '-p', 'update_period_s:=0.02')
    values: list = []
    ros_client.node.create_subscription(
        JointState, '/gerotor/band_rms/accel_x', values.append, qos.STREAM
    )
    info_pub = ros_client.node.create_publisher(String, '/gerotor/daq/info', qos.LATCHED)
    frames_pub = ros_client.node.create_publisher(PointCloud2, '/gerotor/daq/frames', qos.FRAMES)
    info_pub.publish(String(data=_info(51200.0)))
    assert ros_client.spin_until(lambda: frames_pub.get_subscription_count() > 0), node.stderr
    ros_client.spin_for(0.3)
    rng = np.random.default_rng(0)
    t0 = 1_700_000_000 * 10**9
    period = round(1024 * 1e9 / 51200.0)
    stamps = [t0 + k * period for k in range(10)]
    stamps += [(2**31 - 1) * 10**9]  # one block from a driver whose clock glitched
    stamps += [t0 + k * period for k in range(10, 20)]
    for stamp in stamps:
        block = rng.standard_normal((1024, 2)).astype(np.float32)
        frames_pub.publish(frames_message(block, ['accel_x', 'tach'], stamp, 'daq'))
        ros_client.spin_for(0.005)
    # One frame per block: all 20 good blocks analysed, the outlier alone dropped.
    assert ros_client.spin_until(lambda: len(values) >= 20, timeout=10.0), node.stderr
    ros_client.spin_for(0.3)
    assert len(values) == 20
    node.assert_alive()


def _doc(**change):
    doc = json.loads(_info(51200.0))
    for key, value in change.items():
        if value is None:
            doc.pop(key)
        else:
            doc[key] = value
    return json.dumps(doc)


BAD_INFOS = [
    pytest.param(_doc(sample_rate_hz=0), 'sample_rate_hz must be a number', id='rate-zero'),
    pytest.param(_doc(sample_rate_hz=-51200), 'sample_rate_hz must be a number', id='rate-negative'),
    pytest.param(_doc(sample_rate_hz='51200'), 'sample_rate_hz must be a number', id='rate-string'),
    pytest.param(_doc(sample_rate_hz=True), 'sample_rate_hz must be a number', id='rate-bool'),
    pytest.param(_doc(block_size=0), 'block_size must be an integer', id='block-zero'),
    pytest.param(_doc(block_size=2**21), 'block_size must be an integer', id='block-huge'),
    pytest.param(_doc(block_size=1024.5), 'block_size must be an integer', id='block-float'),
    pytest.param(_doc(channels=[]), 'channels must be a non-empty list', id='no-channels'),
    pytest.param(_doc(channels=[{'name': 'a'}]), 'needs name and unit', id='channel-no-unit'),
    pytest.param(
        _doc(channels=[{'name': 'a', 'unit': 'V'}, {'name': 'a', 'unit': 'V'}]), 'repeat',
        id='channel-twice',
    ),
    pytest.param(_doc(channels=[{'name': 'a b', 'unit': 'V'}]), "'a b'", id='channel-space'),
    pytest.param(_doc(source='teleport'), 'source', id='unknown-source'),
    pytest.param(_doc(source=None), 'lacks source', id='no-source'),
    pytest.param('{"sample_rate_hz": 51200', 'not valid JSON', id='not-json'),
    pytest.param('[51200, 1024]', 'must be a JSON object', id='json-array'),
]  # fmt: skip


@pytest.mark.parametrize(('text', 'reason'), BAD_INFOS)
def test_an_invalid_stream_description_is_refused_whole_with_its_reason(text, reason):
    from gerotor_ros.core.monitoring.sequencer import BlockSequencer, Rejected

    seq = BlockSequencer()
    (event,) = seq.add_info_json(text)
    assert isinstance(event, Rejected) and event.kind == 'bad daq/info'
    assert reason in event.reason, event.reason
    assert seq.info is None  # nothing of it is used
