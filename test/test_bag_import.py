"""``gerotor bag import``: recordings written by independent libraries become contract bags.

The files are written by soundfile (WAV, FLAC), npTDMS, Python's csv module,
``scipy.io.savemat`` (MATLAB v5) and h5py (an HDF5 file with MATLAB's v7.3 header), not by
project code; the bags are read back by rosbags and replayed.
"""

from __future__ import annotations

import csv
import json
import subprocess

import numpy as np
import pytest
from conftest import BIN

FS = 25600.0
RPM = 1800.0
TEETH = 29  # mesh at 870 Hz


def _signal(seconds: float = 3.0):
    n = int(seconds * FS)
    theta = 2 * np.pi * RPM / 60 * np.arange(n) / FS
    accel = 0.8 * np.cos(TEETH * theta)
    mic = 0.05 * np.sin(TEETH * theta)
    return accel, mic


def _import(tmp_path, source, *args):
    bag = tmp_path / 'bag'
    done = subprocess.run([str(BIN / 'gerotor'), 'bag', 'import', str(source), '--out', str(bag), *args],
                          capture_output=True, text=True)  # fmt: skip
    return bag, done


def _replay(tmp_path, bag):
    out = tmp_path / 'rep'
    params = tmp_path / 'train.yaml'
    params.write_text('/**/tsa:\n  ros__parameters:\n    channels: [accel_x, mic]\n')
    done = subprocess.run([str(BIN / 'gerotor'), 'replay', str(bag), '--out', str(out),
                           '--model-seconds', '0', '--params-file', str(params)],
                          capture_output=True, text=True)  # fmt: skip
    assert done.returncode == 0, done.stderr
    return json.loads((out / 'report.json').read_text())


def _check(report, gain: float = 1.0):
    assert report['angle_source']['source'] == 'encoder'
    assert report['operating_point']['input_speed_rpm'] == pytest.approx(RPM, rel=2e-3)
    assert report['stream']['sample_rate_hz'] == pytest.approx(FS, rel=1e-6)
    accel = report['channels']['accel_x']
    assert accel['mesh_h1'] == pytest.approx(0.8 * gain, rel=0.02)
    assert accel['tsa']['input']['mesh_h1'] == pytest.approx(0.8 * gain, rel=0.02)


@pytest.mark.parametrize('suffix', ['wav', 'flac'])
def test_a_sound_file_is_imported_with_its_calibration_and_a_constant_speed(tmp_path, suffix):
    import soundfile

    accel, mic = _signal()
    path = tmp_path / f'rec.{suffix}'
    soundfile.write(str(path), np.column_stack([accel, mic]) / 2.0, int(FS), subtype='PCM_24')
    bag, done = _import(tmp_path, path, '--channel-map', 'accel_x:m/s^2:0:2.0', 'mic:Pa:1:2.0',
                        '--speed-rpm', str(RPM), '--teeth', str(TEETH), '31', '24')  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert '3.00 s at 25600 Hz' in done.stdout
    from rosbags.highlevel import AnyReader

    with AnyReader([bag]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        info = next(json.loads(reader.deserialize(raw, c.msgtype).data)
                    for c, _, raw in reader.messages([c for c in reader.connections
                                                      if c.topic == '/gerotor/daq/info']))  # fmt: skip
    assert counts['/gerotor/daq/frames'] == -(-int(3.0 * FS) // 1024)
    assert counts['/gerotor/encoder/joint_states'] == pytest.approx(300, abs=1)
    assert info['gear_teeth'] == [TEETH, 31, 24] and info['source'] == 'file'
    _check(_replay(tmp_path, bag))


def test_several_files_are_joined_into_one_continuous_stream(tmp_path):
    import soundfile

    accel, mic = _signal(4.0)
    half = accel.size // 2
    first, second = tmp_path / 'a.wav', tmp_path / 'b.wav'
    soundfile.write(str(first), accel[:half] / 2.0, int(FS), subtype='FLOAT')
    soundfile.write(str(second), accel[half:] / 2.0, int(FS), subtype='FLOAT')
    bag = tmp_path / 'bag'
    done = subprocess.run([str(BIN / 'gerotor'), 'bag', 'import', str(first), str(second),
                           '--out', str(bag), '--channel-map', 'accel_x:m/s^2:0:2.0',
                           '--speed-rpm', str(RPM), '--teeth', str(TEETH), '31', '24'],
                          capture_output=True, text=True)  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert '4.00 s at 25600 Hz' in done.stdout
    from gerotor_ros.bag.info import bag_info

    assert bag_info(bag)['gaps'] == []
    _check(_replay(tmp_path, bag))


def test_a_tdms_file_with_its_own_rate_is_imported(tmp_path):
    from nptdms import ChannelObject, TdmsWriter

    accel, mic = _signal()
    path = tmp_path / 'rec.tdms'
    props = {'wf_increment': 1.0 / FS}
    with TdmsWriter(str(path)) as writer:
        writer.write_segment([ChannelObject('rig', 'acc', accel, properties=props),
                              ChannelObject('rig', 'mic', mic, properties=props)])  # fmt: skip
    bag, done = _import(tmp_path, path, '--channel-map', 'accel_x:m/s^2:rig/acc', 'mic:Pa:rig/mic',
                        '--speed-rpm', str(RPM), '--teeth', str(TEETH), '31', '24')  # fmt: skip
    assert done.returncode == 0, done.stderr
    _check(_replay(tmp_path, bag))


def test_a_csv_with_a_speed_column_gives_the_angle_from_that_speed(tmp_path):
    accel, mic = _signal(2.0)
    path = tmp_path / 'rec.csv'
    with path.open('w', newline='') as handle:
        out = csv.writer(handle)
        out.writerow(['time_s', 'acc', 'rpm'])
        for k in range(accel.size):
            out.writerow([f'{k / FS:.9f}', f'{accel[k]:.7g}', RPM])
    bag, done = _import(tmp_path, path, '--channel-map', 'accel_x:m/s^2:acc', 'speed:rpm:rpm',
                        '--speed-channel', 'speed', '--teeth', str(TEETH), '31', '24')  # fmt: skip
    assert done.returncode == 0, done.stderr
    report = _replay(tmp_path, bag)
    assert [c['name'] for c in report['stream']['channels']] == ['accel_x']
    _check(report)


def test_matlab_v5_and_v73_files_are_imported(tmp_path):
    import h5py
    from scipy.io import savemat

    accel, mic = _signal()
    v5 = tmp_path / 'v5.mat'
    savemat(str(v5), {'fs': FS, 'data': np.column_stack([accel, mic])})
    bag, done = _import(tmp_path, v5, '--channel-map', 'accel_x:m/s^2:data/0', 'mic:Pa:data/1',
                        '--speed-rpm', str(RPM), '--teeth', str(TEETH), '31', '24')  # fmt: skip
    assert done.returncode == 0, done.stderr
    _check(_replay(tmp_path, bag))
    # v7.3 is HDF5 behind a 512-byte MATLAB header; MATLAB stores arrays column-major.
    v73 = tmp_path / 'v73.mat'
    with h5py.File(str(v73), 'w', userblock_size=512) as handle:
        handle['fs'] = np.array([[FS]])
        handle['acc'] = accel[None, :] * 3.0
    header = (
        b'MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: Tue Dec 15 2026 HDF5 schema 1.00 .'
    )
    with v73.open('r+b') as raw:
        raw.write(header.ljust(116) + b'\0' * 8 + b'\x00\x02' + b'IM')
    (tmp_path / 'bag').rename(tmp_path / 'bag_v5')
    (tmp_path / 'rep').rename(tmp_path / 'rep_v5')
    bag, done = _import(tmp_path, v73, '--channel-map', 'accel_x:m/s^2:acc',
                        '--speed-rpm', str(RPM), '--teeth', str(TEETH), '31', '24')  # fmt: skip
    assert done.returncode == 0, done.stderr
    _check(_replay(tmp_path, bag), gain=3.0)


def test_bad_imports_are_one_line_errors(tmp_path):
    accel, _ = _signal(0.5)
    from scipy.io import savemat

    path = tmp_path / 'x.mat'
    savemat(str(path), {'data': accel})
    cases = [
        (tmp_path / 'missing.wav', ['--channel-map', 'accel_x:m/s^2:0'], 'no recording'),
        (path, ['--channel-map', 'accel_x:m/s^2:data'], 'no fs variable'),
        (
            path,
            ['--channel-map', 'accel_x:m/s^2:nope', '--sample-rate-hz', '1000'],
            "no variable 'nope'",
        ),
        (path, ['--channel-map', 'accel_x'], 'expected name:unit:source'),
    ]
    for source, args, message in cases:
        bag, done = _import(tmp_path, source, *args)
        assert done.returncode == 2 and message in done.stderr, done.stderr
        assert 'Traceback' not in done.stderr and not bag.exists()
