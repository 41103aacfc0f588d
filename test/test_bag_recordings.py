"""Recordings as labs make them: no tach, another gearbox, another rate, one channel."""

from __future__ import annotations

import json
import subprocess

import numpy as np
import pytest
from conftest import BIN
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

FS = 25600.0
BLOCK = 512
RPM = 2000.0
PINION = 23  # mesh line at 23 x 2000 / 60 = 766.7 Hz


def _write(path, seconds: float = 4.0, encoder: bool = True) -> None:
    """One accelerometer at 25.6 kHz, a 23-tooth pinion at 2000 rpm, no tach channel;
    the speed set-point on encoder/joint_states (100 Hz) when ``encoder``."""
    store = get_typestore(Stores.ROS2_KILTED)
    pc2, field = (
        store.types['sensor_msgs/msg/PointCloud2'],
        store.types['sensor_msgs/msg/PointField'],
    )
    header, stamp_t = (
        store.types['std_msgs/msg/Header'],
        store.types['builtin_interfaces/msg/Time'],
    )
    string, joints = store.types['std_msgs/msg/String'], store.types['sensor_msgs/msg/JointState']
    rng = np.random.default_rng(3)
    n = int(seconds * FS) // BLOCK * BLOCK
    t = np.arange(n) / FS
    theta = 2 * np.pi * RPM / 60 * t
    x = (1.5 * np.cos(PINION * theta) + 0.6 * np.cos(2 * PINION * theta + 1.0)
         + 0.3 * rng.standard_normal(n)).astype('<f4')[:, None]  # fmt: skip
    t0 = 1_780_000_000 * 10**9
    info = {'sample_rate_hz': FS, 'block_size': BLOCK, 'source': 'file',
            'channels': [{'name': 'accel_x', 'unit': 'm/s^2'}]}  # fmt: skip

    def stamp(ns):
        return stamp_t(sec=ns // 10**9, nanosec=ns % 10**9)

    with Writer(path, version=8, storage_plugin=StoragePlugin.MCAP) as writer:
        ic = writer.add_connection('/gerotor/daq/info', 'std_msgs/msg/String', typestore=store)
        fc = writer.add_connection(
            '/gerotor/daq/frames', 'sensor_msgs/msg/PointCloud2', typestore=store
        )
        ec = writer.add_connection('/gerotor/encoder/joint_states', 'sensor_msgs/msg/JointState',
                                   typestore=store) if encoder else None  # fmt: skip
        writer.write(
            ic, t0 - 1, store.serialize_cdr(string(data=json.dumps(info)), 'std_msgs/msg/String')
        )
        fields = [field(name='accel_x', offset=0, datatype=7, count=1)]
        next_reading = 0.0
        for k in range(n // BLOCK):
            ns = t0 + round(k * BLOCK * 1e9 / FS)
            block = np.ascontiguousarray(x[k * BLOCK : (k + 1) * BLOCK])
            msg = pc2(header=header(stamp=stamp(ns), frame_id='lab'), height=1, width=BLOCK,
                      fields=fields, is_bigendian=False, point_step=4, row_step=4 * BLOCK,
                      data=block.view(np.uint8).ravel(), is_dense=True)  # fmt: skip
            writer.write(fc, ns, store.serialize_cdr(msg, 'sensor_msgs/msg/PointCloud2'))
            while ec is not None and next_reading <= (k + 1) * BLOCK / FS:
                rns = t0 + round(next_reading * 1e9)
                js = joints(header=header(stamp=stamp(rns), frame_id=''), name=['input_shaft'],
                            position=np.array([2 * np.pi * RPM / 60 * next_reading]),
                            velocity=np.array([2 * np.pi * RPM / 60]), effort=np.array([], dtype=np.float64))  # fmt: skip
                writer.write(ec, rns, store.serialize_cdr(js, 'sensor_msgs/msg/JointState'))
                next_reading += 0.01


def _params(tmp_path):
    path = tmp_path / 'gearbox.yaml'
    path.write_text(
        '/**/tsa:\n  ros__parameters:\n    channels: [accel_x]\n    teeth: [23, 31, 24]\n'
    )
    return path


def _replay(tmp_path, bag, *extra):
    out = tmp_path / f'rep_{bag.name}'
    done = subprocess.run([str(BIN / 'gerotor'), 'replay', str(bag), '--out', str(out),
                           '--model-seconds', '0', '--params-file', str(_params(tmp_path)), *extra],
                          capture_output=True, text=True)  # fmt: skip
    assert done.returncode == 0, done.stderr
    return json.loads((out / 'report.json').read_text()), done.stderr


def test_a_recording_without_tach_takes_its_angle_from_the_encoder_readings(tmp_path):
    _write(tmp_path / 'enc')
    report, _ = _replay(tmp_path, tmp_path / 'enc')
    assert report['angle_source']['source'] == 'encoder'
    assert report['operating_point']['input_speed_rpm'] == pytest.approx(RPM, rel=5e-3)
    accel = report['channels']['accel_x']
    assert accel['mesh_h1'] == pytest.approx(1.5, rel=0.02)
    assert accel['tsa']['input']['mesh_h1'] == pytest.approx(1.5, rel=0.02)
    assert accel['tsa']['input']['mesh_h2'] == pytest.approx(0.6, rel=0.05)


def test_without_tach_or_encoder_a_given_constant_speed_is_used_and_said(tmp_path):
    _write(tmp_path / 'bare', encoder=False)
    report, _ = _replay(tmp_path, tmp_path / 'bare', '--speed-rpm', str(RPM))
    assert report['angle_source'] == {
        'source': 'constant',
        'speed_rpm': RPM,
        'reason': 'no tach, no encoder; speed_rpm 2000 given',
    }
    assert report['operating_point']['input_speed_rpm'] == pytest.approx(RPM, rel=1e-6)
    assert report['channels']['accel_x']['tsa']['input']['mesh_h1'] == pytest.approx(1.5, rel=0.02)


def test_without_tach_encoder_or_speed_the_mesh_line_of_the_configured_train_gives_it(tmp_path):
    _write(tmp_path / 'bare', encoder=False)
    report, _ = _replay(tmp_path, tmp_path / 'bare')
    angle = report['angle_source']
    assert angle['source'] == 'tacholess' and angle['order'] == PINION
    assert angle['channel'] == 'accel_x' and angle['tracked_fraction'] > 0.9
    assert report['operating_point']['input_speed_rpm'] == pytest.approx(RPM, rel=5e-3)
    assert report['channels']['accel_x']['tsa']['input']['mesh_h1'] == pytest.approx(1.5, rel=0.05)


def test_without_any_speed_the_replay_still_reports_and_says_what_is_missing(tmp_path):
    _write(tmp_path / 'bare', encoder=False)
    report, stderr = _replay(tmp_path, tmp_path / 'bare', '--angle-source', 'constant')
    assert report['operating_point']['input_speed_rpm'] is None
    assert report['channels']['accel_x']['rms_overall'] > 1.0  # band levels need no speed
    assert any('--speed-rpm' in p for p in report['problems'])
    assert 'Traceback' not in stderr


@pytest.mark.parametrize(
    ('fs', 'block'),
    [(25600.0, 256), (48000.0, 1000), (51200.0, 16384), (102400.0, 4096), (48000.0, 333)],
)
def test_every_rate_and_block_size_replays_a_short_bag(tmp_path, fs, block):
    from corpus import Case, write_case

    from gerotor_ros.bag.model_compare import operating_point
    from gerotor_ros.bag.replay import replay_bag

    case = Case('healthy', 1300.0, seconds=2.0, onset_s=1.0, fs=fs, block=block, seed=21)
    result, contents = replay_bag(write_case(case, tmp_path / 'bag'))
    assert operating_point(result)['input_speed_rpm'] == pytest.approx(1300.0, rel=1e-3)
    assert result.alerts == [] and result.problems == [] and contents.problems == []
    assert set(result.channels['accel_x'].tsa) == {'input', 'idle', 'output'}
    assert result.blocks == int(2.0 * fs) // block


def _rig_pipelines(scenario: str, seconds: float):
    """Run a sim_rig scenario through the pipeline twice: with its tach, and without."""
    import dataclasses

    from gerotor_ros.core.monitoring.pipeline import MonitoringPipeline
    from gerotor_ros.core.params import load_params_file
    from gerotor_ros.core.rig.config import SIM_RIG_SPECS as SPECS
    from gerotor_ros.core.rig.simulated import build_rig
    from gerotor_ros.paths import config_dir, scenario_file

    values = load_params_file(config_dir() / 'sim_rig.yaml', 'sim_rig')
    values.update(load_params_file(scenario_file(scenario), 'sim_rig'))
    rig = build_rig(SPECS.validate(values))
    info = rig.stream_info()
    keep = [i for i, c in enumerate(info.channels) if c.name != 'tach']
    bare = dataclasses.replace(info, channels=tuple(info.channels[i] for i in keep))
    with_tach, without = MonitoringPipeline(keep_frames=True), MonitoringPipeline(keep_frames=True)
    with_tach.add_info(info)
    without.add_info(bare)
    for _ in range(int(seconds * info.sample_rate_hz / info.block_size)):
        stamp = round(rig.next_index * 1e9 / info.sample_rate_hz)
        block = np.asarray(rig.next_block().samples, dtype='<f4')
        with_tach.add_block(stamp, info.channel_names, block)
        without.add_block(stamp, bare.channel_names, np.ascontiguousarray(block[:, keep]))
    return with_tach.finish(), without.finish()


def test_without_tach_the_speed_is_tracked_from_the_mesh_line_at_constant_speed():
    tach, tacholess = _rig_pipelines('healthy_700', 5.0)
    assert tacholess.angle['source'] == 'tacholess' and tacholess.angle['tracked_fraction'] == 1.0
    speeds = dict(tach.speeds)
    common = [t for t, _ in tacholess.speeds if t in speeds]
    assert len(common) >= 10
    for t, rpm in tacholess.speeds:
        if t in speeds:
            assert rpm == pytest.approx(speeds[t], rel=5e-3)
    for shaft in ('input', 'idle', 'output'):
        a, b = tach.channels['accel_x'].tsa[shaft], tacholess.channels['accel_x'].tsa[shaft]
        for key in ('mesh_h1', 'mesh_h2', 'mesh_h3'):
            assert b.values[key] == pytest.approx(a.values[key], rel=0.05), (shaft, key)


def test_without_tach_the_speed_is_tracked_through_the_run_up():
    tach, tacholess = _rig_pipelines('runup_700_3000', 12.0)
    speeds = dict(tach.speeds)
    pairs = [(rpm, speeds[t]) for t, rpm in tacholess.speeds if t in speeds]
    assert len(pairs) >= 30 and max(s for _, s in pairs) > 1300.0
    assert max(abs(a / b - 1) for a, b in pairs) < 5e-3
