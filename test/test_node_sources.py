"""Real sources: the daq node on lab files, the hardware back ends without hardware, encoder."""

from __future__ import annotations

import inspect
import json
import math
import os

import numpy as np
import pytest

FS = 51200.0


def _signal(seconds=2.0, rpm=1200.0):
    n = int(seconds * FS)
    theta = 2 * np.pi * rpm / 60 * np.arange(n) / FS
    accel = 0.4 * np.cos(36 * theta) + 0.1 * np.sin(2 * np.pi * 5000 * np.arange(n) / FS)
    tach = np.where(np.mod(theta / (2 * np.pi), 1.0) < 0.04, 0.5, 0.0)  # 5 V / 10 V full scale
    return np.column_stack([accel, tach])


def _collect(client):
    from sensor_msgs.msg import PointCloud2
    from std_msgs.msg import String

    from gerotor_ros.ros import qos

    frames, infos = [], []
    client.node.create_subscription(PointCloud2, '/gerotor/daq/frames', frames.append, qos.STREAM)
    client.node.create_subscription(String, '/gerotor/daq/info', infos.append, qos.LATCHED)
    return frames, infos


def _write(kind, path, data):
    if kind == 'wav':
        import soundfile

        soundfile.write(path, data.astype(np.float32), int(FS), subtype='FLOAT')
    elif kind == 'tdms':
        from nptdms import ChannelObject, TdmsWriter

        with TdmsWriter(path) as writer:
            writer.write_segment([
                ChannelObject('rig', 'vib', data[:, 0] * 500.0, properties={'wf_increment': 1 / FS}),
                ChannelObject('rig', 'tach', data[:, 1] * 10.0, properties={'wf_increment': 1 / FS}),
            ])  # fmt: skip
    else:
        t = np.arange(data.shape[0]) / FS
        np.savetxt(path, np.column_stack([t, data[:, 0] * 500.0, data[:, 1] * 10.0]), delimiter=',',
                   header='time_s,vib,tach', comments='', fmt='%.10g')  # fmt: skip


# WAV holds samples per full scale (calibrate: 500 m/s^2 and 10 V per full scale); TDMS and
# CSV hold physical values (scale 1).
CASES = {
    'wav': ['accel_x:m/s^2:0:500', 'tach:V:1:10'],
    'tdms': ['accel_x:m/s^2:rig/vib', 'tach:V:rig/tach'],
    'csv': ['accel_x:m/s^2:vib', 'tach:V:tach'],
}


@pytest.mark.parametrize('kind', sorted(CASES))
def test_file_back_ends_publish_the_file_samples_with_contiguous_stamps(
    kind, launch, ros_client, tmp_path
):
    from gerotor_ros.ros.frames import frames_array, stamp_to_ns

    data = _signal(1.0)
    path = tmp_path / f'rec.{kind}'
    _write(kind, path, data)
    frames, infos = _collect(ros_client)
    cmap = '[' + ','.join(f"'{c}'" for c in CASES[kind]) + ']'
    node = launch('daq', '-p', f'file:={path}', '-p', f'channel_map:={cmap}', '-p', 'rate_factor:=4.0',
                  '-p', 'wait_for_subscribers:=1', '-p', 'sample_rate_hz:=0.0')  # fmt: skip
    assert ros_client.spin_until(lambda: not node.alive(), timeout=30.0), node.stderr
    assert node.wait() == 0, node.stderr
    ros_client.spin_for(0.3)
    info = json.loads(infos[-1].data)
    assert info['source'] == 'file' and info['sample_rate_hz'] == pytest.approx(FS)
    assert [(c['name'], c['unit']) for c in info['channels']] == [
        ('accel_x', 'm/s^2'),
        ('tach', 'V'),
    ]
    got = np.vstack([frames_array(m)[1] for m in frames])
    expected = np.column_stack([data[:, 0] * 500.0, data[:, 1] * 10.0])
    assert got.shape == expected.shape
    assert np.allclose(got, expected, rtol=1e-6, atol=1e-4)
    stamps = np.array([stamp_to_ns(m.header.stamp) for m in frames])
    assert np.all(np.abs(np.diff(stamps) - 1024 * 1e9 / FS) <= 1)


def test_monitors_downstream_of_a_file_see_the_right_speed(launch, ros_client, tmp_path):
    from sensor_msgs.msg import JointState

    from gerotor_ros.ros import qos

    path = tmp_path / 'rec.wav'
    _write('wav', path, _signal(4.0, rpm=1200.0))
    features = []
    ros_client.node.create_subscription(
        JointState, '/gerotor/monitor/accel_x', features.append, qos.STREAM
    )
    tsa = launch(
        'tsa', '-p', 'channels:=[accel_x]', '-p', 'tach_low_v:=1.0', '-p', 'tach_high_v:=4.0'
    )
    assert ros_client.spin_until(
        lambda: '/gerotor/tsa' in ros_client.node_names(), timeout=20.0
    ), tsa.stderr
    daq = launch('daq', '-p', f'file:={path}', '-p', "channel_map:=['accel_x:m/s^2:0:500','tach:V:1:10']",
                 '-p', 'rate_factor:=4.0', '-p', 'wait_for_subscribers:=1')  # fmt: skip
    assert ros_client.spin_until(lambda: len(features) >= 8, timeout=30.0), daq.stderr + tsa.stderr
    values = dict(zip(features[3].name, features[3].position))
    assert values['speed_rpm'] == pytest.approx(1200.0, rel=1e-3)
    assert values['mesh_h1'] == pytest.approx(0.4 * 500.0, rel=0.01)


@pytest.mark.parametrize(
    ('args', 'expected'),
    [
        (('-p', 'backend:=nidaqmx'), 'NI-DAQmx driver not found'),
        (('-p', 'backend:=sounddevice'), 'PortAudio'),
        (('-p', 'file:=/nonexistent/rec.wav'), 'no recording at /nonexistent/rec.wav'),
        (('-p', "channel_map:=['accel_x']"), 'expected name:unit:source'),
    ],
)
def test_a_missing_device_library_or_file_stops_the_node_with_a_clear_message(
    launch, args, expected
):
    node = launch('daq', *args)
    assert node.wait() == 2, node.stderr
    assert expected in node.stderr and 'Traceback' not in node.stderr


def test_the_nidaqmx_channel_plan_fits_the_library_api():
    from nidaqmx.task.collections._ai_channel_collection import AIChannelCollection

    from gerotor_ros.core.sources import SourceError, nidaqmx_plan, parse_channel_map

    chans = parse_channel_map(
        ['accel_x:m/s^2:Dev1/ai0:1:10.2', 'mic:Pa:Dev1/ai1:1:50', 'tach:V:Dev1/ai2']
    )
    plan = nidaqmx_plan(chans, FS)
    assert [p['method'] for p in plan] == [
        'add_ai_accel_chan',
        'add_ai_microphone_chan',
        'add_ai_voltage_chan',
    ]
    for entry in plan:
        signature = inspect.signature(getattr(AIChannelCollection, entry['method']))
        signature.bind(
            None, entry['physical_channel'], **entry['kwargs']
        )  # raises on a wrong name
    accel = plan[0]['kwargs']
    assert accel['sensitivity'] == pytest.approx(10.2 * 9.80665)  # mV/(m/s^2) -> mV/g
    assert accel['max_val'] == pytest.approx(5000 / 10.2)
    with pytest.raises(SourceError, match='needs its sensitivity'):
        nidaqmx_plan(parse_channel_map(['accel_x:m/s^2:Dev1/ai0']), FS)


def test_the_nidaqmx_encoder_plan_fits_the_library_api(launch):
    from nidaqmx.task._timing import Timing
    from nidaqmx.task.collections._ci_channel_collection import CIChannelCollection

    from gerotor_ros.core.sources import nidaqmx_encoder_plan

    plan = nidaqmx_encoder_plan('Dev1/ctr0', 1024, 1000.0, '/Dev1/ai/SampleClock')
    inspect.signature(CIChannelCollection.add_ci_ang_encoder_chan).bind(None, **plan['channel'])
    inspect.signature(Timing.cfg_samp_clk_timing).bind(None, **plan['timing'])
    node = launch('encoder', '-p', 'source:=nidaqmx')
    assert node.wait() == 2 and 'NI-DAQmx driver not found' in node.stderr


def test_encoder_from_the_tach_channel_gives_angle_and_speed(launch, ros_client):
    from sensor_msgs.msg import JointState, PointCloud2
    from std_msgs.msg import String

    from gerotor_ros.ros import qos
    from gerotor_ros.ros.frames import frames_message, stamp_to_ns

    node = launch('encoder', '-p', 'source:=tach')
    readings = []
    ros_client.node.create_subscription(
        JointState, '/gerotor/encoder/joint_states', readings.append, qos.STREAM
    )
    info = ros_client.node.create_publisher(String, '/gerotor/daq/info', qos.LATCHED)
    frames = ros_client.node.create_publisher(PointCloud2, '/gerotor/daq/frames', qos.STREAM)
    info.publish(String(data=json.dumps({'sample_rate_hz': FS, 'block_size': 1024, 'source': 'file', 'channels': [
        {'name': 'accel_x', 'unit': 'm/s^2'}, {'name': 'tach', 'unit': 'V'}]})))  # fmt: skip
    assert ros_client.spin_until(lambda: frames.get_subscription_count() > 0), node.stderr
    ros_client.spin_for(0.3)
    data = _signal(2.0, rpm=900.0) * np.array([1.0, 10.0])
    t0 = 1_700_000_000 * 10**9
    for k in range(data.shape[0] // 1024):
        block = data[k * 1024 : (k + 1) * 1024].astype(np.float32)
        frames.publish(
            frames_message(block, ['accel_x', 'tach'], t0 + round(k * 1024 * 1e9 / FS), 'rig')
        )
        ros_client.spin_for(0.005)
    assert ros_client.spin_until(lambda: len(readings) >= 28, timeout=10.0), node.stderr
    theta = np.array([m.position[0] for m in readings])
    assert np.allclose(np.diff(theta), 2 * np.pi)
    rpm = np.array([m.velocity[0] for m in readings[1:]]) * 60 / (2 * np.pi)
    # A step tach puts each edge somewhere inside one sample interval: +-1 sample per rev.
    assert rpm == pytest.approx(np.full(rpm.size, 900.0), rel=1.5 * 900 / 60 / FS * 1.01)
    # The k-th reading is stamped at the k-th revolution of the signal.
    stamps = (np.array([stamp_to_ns(m.header.stamp) for m in readings]) - t0) * 1e-9
    assert stamps[1:] - stamps[0] == pytest.approx(np.arange(1, stamps.size) / 15.0, abs=1.0 / FS)


def test_encoder_from_a_serial_counter(launch, ros_client):
    from sensor_msgs.msg import JointState

    from gerotor_ros.ros import qos

    master, slave = os.openpty()
    readings = []
    ros_client.node.create_subscription(
        JointState, '/gerotor/encoder/joint_states', readings.append, qos.STREAM
    )
    node = launch(
        'encoder',
        '-p',
        'source:=serial',
        '-p',
        f'serial_port:={os.ttyname(slave)}',
        '-p',
        'counts_per_rev:=4096',
    )
    assert ros_client.spin_until(
        lambda: '/gerotor/encoder' in ros_client.node_names(), timeout=20.0
    ), node.stderr
    ros_client.spin_for(0.5)
    # 1200 rpm: 20 rev/s = 81920 counts/s; one line per millisecond.
    lines = ''.join(f'{1000 * k},{81920 * k // 1000}\n' for k in range(200))
    os.write(master, lines.encode() + b'garbage\n')
    assert ros_client.spin_until(lambda: len(readings) >= 200, timeout=10.0), node.stderr
    theta = np.array([m.position[0] for m in readings[:200]])
    assert theta[-1] == pytest.approx(2 * math.pi * (81920 * 199 // 1000) / 4096)
    rpm = np.median([m.velocity[0] for m in readings[1:200]]) * 60 / (2 * math.pi)
    assert rpm == pytest.approx(1200.0, rel=0.01)
    stamps = np.array(
        [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in readings[:200]]
    )
    assert np.allclose(np.diff(stamps), 1e6, atol=1)
    node.assert_alive()
    os.close(master)
    os.close(slave)
