"""Real sources: the daq node on lab files, the hardware back ends without hardware, encoder."""

from __future__ import annotations

import inspect
import json
import math
import os
import sys
import types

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


def _write_mat(path, data):
    from scipy import io as sio

    sio.savemat(path, {'vib': data[:, 0] * 500.0, 'tach': data[:, 1] * 10.0, 'fs': FS})


MAT_CASE = ['accel_x:m/s^2:vib', 'tach:V:tach']


@pytest.mark.parametrize('kind', [*sorted(CASES), 'mat'])
def test_every_file_reader_implements_the_source_protocol_and_restarts(kind, tmp_path):
    from gerotor_ros.sources import FileSource, Source, open_file, parse_channel_map

    data = _signal(0.1)
    path = tmp_path / f'rec.{kind}'
    if kind == 'mat':
        _write_mat(path, data)
    else:
        _write(kind, path, data)
    chans = parse_channel_map(MAT_CASE if kind == 'mat' else CASES[kind])
    expected = np.column_stack([data[:, 0] * 500.0, data[:, 1] * 10.0])
    with open_file(path, chans, 1000) as source:
        assert isinstance(source, Source) and isinstance(source, FileSource)
        assert source.info.sample_rate_hz == pytest.approx(FS)
        assert source.info.block_size == 1000 and source.info.source == 'file'
        assert source.info.channel_names == ['accel_x', 'tach']
        for _ in range(2):  # a second pass (loop) starts again from the first sample
            blocks = list(source.blocks())
            assert [b.shape for b in blocks[:-1]] == [(1000, 2)] * (len(blocks) - 1)
            assert np.allclose(np.vstack(blocks), expected, rtol=1e-6, atol=1e-4)
    source.close()  # closing twice does nothing


def test_file_errors_are_one_line_source_errors(tmp_path):
    from gerotor_ros.sources import SourceError, open_file, parse_channel_map

    chans = parse_channel_map(['accel_x:m/s^2:0'])
    with pytest.raises(SourceError, match='no recording at'):
        open_file(tmp_path / 'none.wav', chans, 1024)
    (tmp_path / 'rec.xyz').write_text('1\n')
    with pytest.raises(SourceError, match="unknown recording type '.xyz'"):
        open_file(tmp_path / 'rec.xyz', chans, 1024)
    (tmp_path / 'rec.csv').write_text('1,2\n3,x\n')
    second = parse_channel_map(['accel_x:m/s^2:1'])  # the column with the 'x'
    source = open_file(tmp_path / 'rec.csv', second, 1024, sample_rate_hz=FS)
    with pytest.raises(SourceError, match='line 2 is not numeric'):
        list(source.blocks())


def _has_protocol_members(cls):
    # Without hardware there is no instance for isinstance(): check the class instead.
    methods = ['start', 'blocks', 'close', '__enter__', '__exit__']
    declared = [k for k in cls.__mro__ if 'info' in vars(k).get('__annotations__', {})]
    return all(callable(getattr(cls, m, None)) for m in methods) and bool(declared)


def test_the_hardware_back_ends_implement_the_protocol_and_name_the_missing_driver():
    from gerotor_ros.sources import NidaqmxSource, SoundCardSource, SourceError, parse_channel_map

    assert _has_protocol_members(NidaqmxSource) and _has_protocol_members(SoundCardSource)
    with pytest.raises(SourceError, match='NI-DAQmx driver not found: install it from ni.com'):
        NidaqmxSource(parse_channel_map(['tach:V:Dev1/ai0']), FS, 1024)
    with pytest.raises(SourceError, match='PortAudio'):
        SoundCardSource(parse_channel_map(['mic:Pa:0']), FS, 1024)


def test_without_the_libraries_the_hardware_back_ends_say_what_to_install(monkeypatch):
    from gerotor_ros.sources import NidaqmxSource, SoundCardSource, SourceError, parse_channel_map

    monkeypatch.setitem(sys.modules, 'nidaqmx', None)  # None in sys.modules: ImportError
    monkeypatch.setitem(sys.modules, 'sounddevice', None)
    with pytest.raises(SourceError, match='pip install nidaqmx'):
        NidaqmxSource(parse_channel_map(['tach:V:Dev1/ai0']), FS, 1024)
    with pytest.raises(SourceError, match='pip install sounddevice'):
        SoundCardSource(parse_channel_map(['mic:Pa:0']), FS, 1024)


class _FakeChannels:
    def __init__(self):
        self.added = []

    def __getattr__(self, method):
        return lambda physical, **kwargs: self.added.append((method, physical))


class _FakeTask:
    def __init__(self):
        self.ai_channels = _FakeChannels()
        self.timing = types.SimpleNamespace(cfg_samp_clk_timing=lambda fs, **kw: None)
        self.in_stream = None
        self.started = self.closed = False

    def start(self):
        self.started = True

    def close(self):
        self.closed = True


class _FakeReader:
    def __init__(self, stream):
        pass

    def read_many_sample(self, buffer, number_of_samples_per_channel, timeout):
        buffer[:] = np.arange(buffer.shape[0])[:, None] + 1.0  # channel k reads k + 1


def test_an_nidaqmx_source_streams_calibrated_blocks_until_closed(monkeypatch):
    import nidaqmx
    import nidaqmx.stream_readers

    from gerotor_ros.sources import NidaqmxSource, Source, parse_channel_map

    monkeypatch.setattr(nidaqmx, 'Task', _FakeTask)
    monkeypatch.setattr(nidaqmx.stream_readers, 'AnalogMultiChannelReader', _FakeReader)
    chans = parse_channel_map(['accel_x:m/s^2:Dev1/ai0:2:10.2', 'tach:V:Dev1/ai1:3'])
    source = NidaqmxSource(chans, FS, 256)
    assert isinstance(source, Source) and source.info.source == 'nidaqmx'
    assert [m for m, _ in source.task.ai_channels.added] == [
        'add_ai_accel_chan',
        'add_ai_voltage_chan',
    ]
    assert not source.task.started  # the clock runs from start()
    with source:
        assert source.task.started
        blocks = source.blocks()
        block = next(blocks)
        assert block.shape == (256, 2) and np.all(block == np.array([2.0, 6.0]))
    assert source.task.closed and next(blocks, None) is None


def test_a_sound_card_source_streams_calibrated_blocks_until_closed(monkeypatch):
    from gerotor_ros.sources import SoundCardSource, Source, SourceError, parse_channel_map

    class Stream:
        def __init__(self, samplerate, blocksize, channels, dtype, device):
            self.width, self.started, self.closed = channels, False, False

        def start(self):
            self.started = True

        def read(self, n):
            return np.tile(np.arange(self.width, dtype=np.float32) / 10, (n, 1)), False

        def close(self):
            self.closed = True

    fake = types.SimpleNamespace(
        query_devices=lambda: [{'max_input_channels': 2}], InputStream=Stream
    )
    monkeypatch.setitem(sys.modules, 'sounddevice', fake)
    with pytest.raises(SourceError, match='column 64 does not exist'):
        SoundCardSource(parse_channel_map(['mic:Pa:64']), FS, 128)
    source = SoundCardSource(parse_channel_map(['mic:Pa:1:100', 'tach:V:0']), FS, 128)
    assert isinstance(source, Source) and source.info.source == 'sounddevice'
    with source:
        block = next(source.blocks())
    assert block.shape == (128, 2) and np.allclose(block, [10.0, 0.0])
    assert source.stream.closed
    fake.query_devices = list
    with pytest.raises(SourceError, match='no sound card input device found'):
        SoundCardSource(parse_channel_map(['mic:Pa:0']), FS, 128)


@pytest.mark.parametrize('kind', sorted(CASES))
def test_file_back_ends_publish_the_file_samples_with_contiguous_stamps(
    kind, launch, ros_client, tmp_path
):
    from gerotor_ros.core.stream import stamp_to_ns
    from gerotor_ros.ros.frames import frames_array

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

    from gerotor_ros.sources import SourceError, nidaqmx_plan, parse_channel_map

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

    from gerotor_ros.sources import nidaqmx_encoder_plan

    plan = nidaqmx_encoder_plan('Dev1/ctr0', 1024, 1000.0, '/Dev1/ai/SampleClock')
    inspect.signature(CIChannelCollection.add_ci_ang_encoder_chan).bind(None, **plan['channel'])
    inspect.signature(Timing.cfg_samp_clk_timing).bind(None, **plan['timing'])
    node = launch('encoder', '-p', 'source:=nidaqmx')
    assert node.wait() == 2 and 'NI-DAQmx driver not found' in node.stderr


def test_encoder_from_the_tach_channel_gives_angle_and_speed(launch, ros_client):
    from sensor_msgs.msg import JointState, PointCloud2
    from std_msgs.msg import String

    from gerotor_ros.core.stream import stamp_to_ns
    from gerotor_ros.ros import qos
    from gerotor_ros.ros.frames import frames_message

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
