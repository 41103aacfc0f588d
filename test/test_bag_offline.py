"""Replay and bag info on bags written by rosbags alone: numbers, and bad bags."""

from __future__ import annotations

import json
import os
import subprocess

import numpy as np
import pytest
from bagtools import synthetic_stream, write_bag
from conftest import BIN

from gerotor_ros.bag.errors import BagError
from gerotor_ros.bag.info import bag_info
from gerotor_ros.bag.model_compare import operating_point
from gerotor_ros.bag.replay import replay_bag


def _gerotor(*args, cwd):
    return subprocess.run([str(BIN / 'gerotor'), *args], capture_output=True, text=True, cwd=cwd)


def _replay(tmp_path, model_seconds):
    """Run ``gerotor replay`` on tmp_path/bag into tmp_path/rep."""
    out = tmp_path / 'rep'
    return _gerotor(
        'replay',
        str(tmp_path / 'bag'),
        '--out',
        str(out),
        '--model-seconds',
        str(model_seconds),
        cwd=tmp_path,
    )


def test_a_rosbags_only_bag_is_replayed_with_the_right_speed_and_levels(tmp_path):
    names, samples = synthetic_stream(6.0, 1200.0, amplitude=2.0)
    write_bag(tmp_path / 'bag', names, samples)
    done = _replay(tmp_path, 2)
    assert done.returncode == 0, done.stderr
    report = json.loads((tmp_path / 'rep' / 'report.json').read_text())
    assert report['operating_point']['input_speed_rpm'] == pytest.approx(1200.0, rel=1e-3)
    assert report['operating_point']['profile'] == 'constant'
    accel = report['channels']['accel_x']
    assert accel['mesh_h1'] == pytest.approx(2.0, rel=0.01)
    assert accel['rms_overall'] == pytest.approx(2.0 / 2**0.5, rel=0.02)
    assert accel['rms1'] == pytest.approx(2.0 / 2**0.5, rel=0.02)  # 720 Hz tone: all below 3 kHz
    assert accel['tsa']['input']['mesh_h1'] == pytest.approx(2.0, rel=0.01)
    assert report['comparison']['accel_x']['rms_overall']['model'] > 0
    assert report['alerts'] == [] and report['gaps'] == [] and report['problems'] == []
    page = (tmp_path / 'rep' / 'report.html').read_text()
    assert page.count('data:image/png;base64,') == 3
    # Every value with its unit, the alarm colours explained.
    assert '<th>unit</th>' in page and '<td>rms1</td><td>m/s^2</td>' in page
    assert 'WARN</span> = alert level' in page and 'ERROR</span> = danger level' in page


def test_a_bag_without_daq_info_is_refused_with_a_clear_message(tmp_path):
    names, samples = synthetic_stream(1.0, 1000.0)
    write_bag(tmp_path / 'bag', names, samples, info=False)
    done = _gerotor('replay', str(tmp_path / 'bag'), '--out', str(tmp_path / 'rep'), cwd=tmp_path)
    assert done.returncode == 2
    assert 'has no /gerotor/daq/info' in done.stderr and 'Traceback' not in done.stderr
    info = bag_info(tmp_path / 'bag')
    assert any('no /gerotor/daq/info' in p for p in info['problems'])


def test_frames_logged_before_daq_info_are_held_and_analysed_like_the_live_nodes(tmp_path):
    names, samples = synthetic_stream(3.0, 1200.0)
    write_bag(tmp_path / 'late', names, samples)
    write_bag(tmp_path / 'early', names, samples, info_after_blocks=20)
    late, _ = replay_bag(tmp_path / 'late', keep_frames=True)
    early, contents = replay_bag(tmp_path / 'early', keep_frames=True)
    assert contents.problems == []
    assert early.blocks == late.blocks == samples.shape[0] // 1024
    assert early.frames == late.frames
    a, b = early.channels['accel_x'], late.channels['accel_x']
    assert a.summary() == b.summary() and np.array_equal(a.power, b.power)
    assert np.array_equal(a.tsa['input'].tsa, b.tsa['input'].tsa)


def test_a_gap_is_found_and_the_replay_restarts_after_it(tmp_path):
    names, samples = synthetic_stream(5.0, 1000.0)
    write_bag(tmp_path / 'bag', names, samples, drop_blocks=(100, 101))
    info = bag_info(tmp_path / 'bag')
    assert len(info['gaps']) == 1 and info['gaps'][0]['missing_blocks'] == 2
    result, _ = replay_bag(tmp_path / 'bag', keep_frames=True)
    assert len(result.gaps) == 1
    assert result.gaps[0]['missing_s'] == pytest.approx(2 * 1024 / 51200)
    assert operating_point(result)['input_speed_rpm'] == pytest.approx(1000.0, rel=1e-3)
    # Frames after the gap are analysed again.
    t0 = 1_700_000_000 * 10**9
    assert max(stamp for _, stamp, _ in result.frames) > t0 + 102 * 1024 / 51200 * 1e9


def test_a_truncated_bag_gives_partial_results_and_says_so(tmp_path):
    names, samples = synthetic_stream(12.0, 1000.0)  # several MCAP chunks of ~1 MiB
    write_bag(tmp_path / 'bag', names, samples)
    mcap = next((tmp_path / 'bag').glob('*.mcap'))
    os.truncate(mcap, int(mcap.stat().st_size * 0.7))
    done = _replay(tmp_path, 0)
    assert done.returncode == 0, done.stderr
    assert 'recovering what is readable' in done.stderr
    report = json.loads((tmp_path / 'rep' / 'report.json').read_text())
    assert 3.0 < report['duration_s'] < 9.0
    assert report['operating_point']['input_speed_rpm'] == pytest.approx(1000.0, rel=1e-3)


def test_an_unknown_topic_type_is_ignored_with_a_warning(tmp_path):
    names, samples = synthetic_stream(2.0, 1000.0)
    write_bag(tmp_path / 'bag', names, samples, extra_type=True)
    result, contents = replay_bag(tmp_path / 'bag')
    assert result.blocks == 100
    assert any('pump_lab/msg/Level' in p for p in contents.problems)


def test_not_a_bag_is_a_clear_error(tmp_path):
    with pytest.raises(BagError, match='no bag at'):
        replay_bag(tmp_path / 'missing')
    (tmp_path / 'empty').mkdir()
    done = _gerotor('bag', 'info', str(tmp_path / 'empty'), cwd=tmp_path)
    assert done.returncode == 2 and 'not a bag' in done.stderr


def test_replay_batches_give_the_results_of_block_by_block_processing(tmp_path, monkeypatch):
    import gerotor_ros.core.monitoring.pipeline as pipeline

    names, samples = synthetic_stream(4.0, 1100.0)
    write_bag(tmp_path / 'bag', names, samples, drop_blocks=(100,))  # with a gap
    batched, _ = replay_bag(tmp_path / 'bag', keep_frames=True)
    monkeypatch.setattr(pipeline, 'BATCH_SAMPLES', 1)  # every bag block on its own
    single, _ = replay_bag(tmp_path / 'bag', keep_frames=True)
    assert batched.blocks == single.blocks == samples.shape[0] // 1024 - 1
    assert batched.gaps == single.gaps and len(batched.gaps) == 1
    assert len(batched.frames) == len(single.frames) > 0
    assert len(batched.band_frames) == len(single.band_frames) > 0
    for kept in ('frames', 'band_frames'):
        for (ch_a, start_a, va), (ch_b, start_b, vb) in zip(
            getattr(batched, kept), getattr(single, kept)
        ):
            assert (ch_a, start_a) == (ch_b, start_b)
            assert va == pytest.approx(vb, rel=1e-9, abs=1e-12, nan_ok=True)
    a, b = batched.channels['accel_x'], single.channels['accel_x']
    assert np.allclose(a.tsa['input'].tsa, b.tsa['input'].tsa, rtol=1e-9, atol=1e-12)


def test_a_parallel_replay_gives_the_results_of_one_process(tmp_path):
    # Three monitored channels (tsa defaults: accel_x, accel_y, mic) over two processes.
    names, samples = synthetic_stream(3.0, 1300.0)
    names = ['accel_x', 'accel_y', 'mic', 'tach']
    samples = np.column_stack([samples[:, 0], 0.5 * samples[:, 0], 0.1 * samples[:, 0],
                               samples[:, 1]]).astype('<f4')  # fmt: skip
    write_bag(tmp_path / 'bag', names, samples, drop_blocks=(60,))
    one, _ = replay_bag(tmp_path / 'bag', keep_frames=True)
    two, contents = replay_bag(tmp_path / 'bag', keep_frames=True, jobs=2)
    assert contents.problems == []
    assert list(two.channels) == list(one.channels) == ['accel_x', 'accel_y', 'mic']
    for name in one.channels:
        assert two.channels[name].summary() == one.channels[name].summary()
        assert np.array_equal(two.channels[name].power, one.channels[name].power)
    assert two.speeds == one.speeds and two.alerts == one.alerts and two.gaps == one.gaps
    key = lambda f: (f[1], f[0])  # noqa: E731
    assert sorted(two.frames, key=key) == sorted(one.frames, key=key)
    assert (two.blocks, two.duration_s) == (one.blocks, one.duration_s)


def test_replay_takes_the_nodes_parameter_files_and_they_change_the_analysis(tmp_path):
    names, samples = synthetic_stream(4.0, 1200.0)
    write_bag(tmp_path / 'bag', names, samples)
    # The nodes' own YAML layout; the sim_rig section is someone else's and is left alone.
    rig = tmp_path / 'rig.yaml'
    rig.write_text(
        '/**/detector:\n  ros__parameters:\n'
        '    backlash_impact: {indicator: kurtosis, alert: 1.0, danger: 1.2, enter_delay_s: 0.0}\n'
        '/**/band_rms:\n  ros__parameters:\n    band_split_hz: 500.0\n'
        '/**/sim_rig:\n  ros__parameters:\n    input_speed_rpm: 900.0\n'
    )
    done = _gerotor('replay', str(tmp_path / 'bag'), '--out', str(tmp_path / 'rep'),
                    '--model-seconds', '0', '--params-file', str(rig), cwd=tmp_path)  # fmt: skip
    assert done.returncode == 0, done.stderr
    report = json.loads((tmp_path / 'rep' / 'report.json').read_text())
    # A pure mesh tone has kurtosis 1.5: above the file's thresholds, the rule fires.
    assert [(a['name'], a['level']) for a in report['alerts']] == [
        ('gerotor/backlash_impact', 'ERROR')
    ]
    assert report['alerts'][0]['start_s'] < 0.7
    # The 720 Hz mesh line is now above the split: all of it in rms2.
    accel = report['channels']['accel_x']
    assert accel['rms2'] == pytest.approx(2.0 / 2**0.5, rel=0.02)
    assert accel['rms1'] < 0.05
    bad = tmp_path / 'bad.yaml'
    bad.write_text('/**/detector:\n  ros__parameters:\n    channel: 5\n')
    done = _gerotor('replay', str(tmp_path / 'bag'), '--out', str(tmp_path / 'rep2'),
                    '--params-file', str(bad), cwd=tmp_path)  # fmt: skip
    assert done.returncode == 2 and "'channel'" in done.stderr and 'Traceback' not in done.stderr
