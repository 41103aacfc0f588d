"""Recording across processes, reading the bag without project code, replay == live, player."""

from __future__ import annotations

import signal

import numpy as np
import pytest
from conftest import CONFIG

FS = 51200.0


def _run_source(ros_client, launch, seconds, subscribers):
    # The source waits until the recorder (and monitors) have matched: none misses block 0.
    source = launch(
        'sim_rig', '-p', f'duration_s:={seconds}', '-p', f'wait_for_subscribers:={subscribers}',
        params_file=CONFIG / 'sim_rig.yaml',
    )  # fmt: skip
    assert ros_client.spin_until(lambda: not source.alive(), timeout=90.0)
    assert source.wait() == 0, source.stderr
    return source


def _wait_nodes(ros_client, names, procs):
    assert ros_client.spin_until(lambda: set(names) <= ros_client.node_names(), timeout=20.0), (
        '\n'.join(p.stderr for p in procs)
    )
    ros_client.spin_for(0.5)


def test_a_recorded_run_holds_every_message_reads_without_project_code_and_replays_like_live(
    launch, ros_client, tmp_path
):
    bag = tmp_path / 'run'
    recorder = launch('recorder', '-p', f'output:={bag}', params_file=CONFIG / 'recorder.yaml')
    tsa = launch('tsa', '-p', 'channels:=[accel_x]', params_file=CONFIG / 'tsa.yaml')
    _wait_nodes(ros_client, {'/gerotor/recorder', '/gerotor/tsa'}, [recorder, tsa])
    _run_source(ros_client, launch, 3.0, subscribers=2)
    ros_client.spin_for(2.5)  # the last features of the monitors
    assert recorder.stop(signal.SIGINT) == 0, recorder.stderr
    assert (bag / 'metadata.yaml').exists()

    # rosbags alone: counts equal what sim_rig published (50 blocks/s, encoder at ~500 Hz).
    from rosbags.highlevel import AnyReader

    with AnyReader([bag]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert counts['/gerotor/daq/frames'] == 150
    assert counts['/gerotor/sim/truth'] == 150
    # One reading every round(51200 / 500) = 102 samples of the 150 x 1024 published.
    assert counts['/gerotor/encoder/joint_states'] == -(-150 * 1024 // 102)
    assert counts['/gerotor/daq/info'] == 1
    assert counts['/gerotor/monitor/accel_x'] >= 7

    # mcap + mcap-ros2-support alone.
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with next(bag.glob('*.mcap')).open('rb') as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        for _schema, _channel, _message, decoded in reader.iter_decoded_messages(
            topics=['/gerotor/daq/frames']
        ):
            assert decoded.width == 1024 and [f.name for f in decoded.fields] == [
                'accel_x',
                'accel_y',
                'mic',
                'tach',
            ]
            break

    from gerotor_ros.bag.info import bag_info
    from gerotor_ros.bag.replay import replay_bag
    from gerotor_ros.bag.store import deserialize, read_messages

    assert bag_info(bag)['gaps'] == []
    result, contents = replay_bag(bag, keep_frames=True)
    assert contents.problems == []
    replay = {stamp: values for channel, stamp, values in result.frames if channel == 'accel_x'}
    live = []
    for msg in read_messages(bag, topics=['/gerotor/monitor/accel_x']):
        m = deserialize(msg)
        stamp = m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
        live.append((stamp, dict(zip(m.name, m.position))))
    assert len(live) >= 7
    for stamp, values in live:
        assert stamp in replay
        for key, value in values.items():
            assert replay[stamp][key] == pytest.approx(value, rel=1e-9, abs=1e-12), key


def _record(launch, ros_client, bag, seconds, *params):
    """Record ``seconds`` of sim_rig into ``bag`` with recorder ``params``; stop it cleanly."""
    recorder = launch('recorder', '-p', f'output:={bag}', *params)
    _wait_nodes(ros_client, {'/gerotor/recorder'}, [recorder])
    _run_source(ros_client, launch, seconds, subscribers=1)
    ros_client.spin_for(0.5)
    assert recorder.stop(signal.SIGINT) == 0, recorder.stderr


def test_sqlite3_storage_works_too(launch, ros_client, tmp_path):
    bag = tmp_path / 'sq'
    _record(launch, ros_client, bag, 1.0, '-p', 'storage:=sqlite3')
    assert list(bag.glob('*.db3'))
    from gerotor_ros.bag.info import bag_info

    info = bag_info(bag)
    assert info['topics']['/gerotor/daq/frames']['count'] == 50
    assert info['gaps'] == [] and info['stream']['source'] == 'sim'


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_after_a_hard_kill_the_written_chunks_are_still_readable(
    launch, ros_client, tmp_path, storage
):
    bag = tmp_path / 'killed'
    recorder = launch('recorder', '-p', f'output:={bag}', '-p', f'storage:={storage}')
    _wait_nodes(ros_client, {'/gerotor/recorder'}, [recorder])
    source = launch(
        'sim_rig',
        '-p',
        'duration_s:=6.0',
        '-p',
        'wait_for_subscribers:=1',
        params_file=CONFIG / 'sim_rig.yaml',
    )
    from sensor_msgs.msg import PointCloud2

    from gerotor_ros.ros import qos

    # Kill after 3 s of published data (not after a wall time: a loaded machine starts slow).
    seen: list = []
    ros_client.node.create_subscription(
        PointCloud2, '/gerotor/daq/frames', seen.append, qos.FRAMES
    )
    assert ros_client.spin_until(lambda: len(seen) >= 150, timeout=60.0), source.stderr
    recorder.proc.kill()  # SIGKILL: no chance to finish the bag
    recorder.wait()
    source.stop()
    assert not (bag / 'metadata.yaml').exists()
    from gerotor_ros.bag.info import bag_info

    info = bag_info(bag)
    assert info['topics']['/gerotor/daq/frames']['count'] >= 50
    assert any('no metadata.yaml' in p for p in info['problems'])
    assert info['gaps'] == []
    # What was recovered is usable: the replay runs on it.
    from gerotor_ros.bag.replay import replay_bag

    result, _ = replay_bag(bag)
    assert result.blocks == info['topics']['/gerotor/daq/frames']['count']


def test_the_player_republishes_a_bag_with_its_timing_and_clock(launch, ros_client, tmp_path):
    from bagtools import synthetic_stream, write_bag

    bag = tmp_path / 'lab'
    names, samples = synthetic_stream(1.0, 1000.0)
    write_bag(bag, names, samples)
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import PointCloud2
    from std_msgs.msg import String

    from gerotor_ros.ros import qos
    from gerotor_ros.ros.frames import frames_array

    frames, infos, clocks = [], [], []
    node = ros_client.node
    node.create_subscription(PointCloud2, '/gerotor/daq/frames', frames.append, qos.STREAM)
    node.create_subscription(String, '/gerotor/daq/info', infos.append, qos.LATCHED)
    node.create_subscription(Clock, '/clock', clocks.append, 10)
    player = launch(
        'player', '-p', f'bag:={bag}', '-p', 'publish_clock:=true', '-p', 'rate:=2.0',
        '-p', 'wait_for_subscribers:=1',
    )  # fmt: skip
    assert ros_client.spin_until(lambda: not player.alive(), timeout=30.0), player.stderr
    ros_client.spin_for(0.3)
    assert player.wait() == 0, player.stderr
    assert len(frames) == 50 and len(infos) == 1
    block = frames_array(frames[7])[1]
    assert np.array_equal(block, samples[7 * 1024 : 8 * 1024])
    assert len(clocks) >= 50
    stamps = [c.clock.sec * 10**9 + c.clock.nanosec for c in clocks]
    assert stamps == sorted(stamps)


def test_a_split_recording_is_one_bag_that_rosbags_reads_whole(launch, ros_client, tmp_path):
    from rosbags.rosbag2 import Reader

    from gerotor_ros.bag.info import bag_info

    bag = tmp_path / 'split'
    _record(launch, ros_client, bag, 3.0, '-p', 'split_duration_s:=1.0')
    # One directory, as rosbag2 writes a split bag: several storage files, one metadata.yaml.
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith('split')] == ['split']
    files = sorted(p.name for p in bag.glob('*.mcap'))
    assert len(files) >= 3 and not (bag / '.writing').exists(), files
    import yaml

    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert sorted(meta['relative_file_paths']) == files
    with Reader(bag) as reader:  # rosbags alone, pointed at the bag
        frames = sum(1 for c, _, _ in reader.messages() if c.topic == '/gerotor/daq/frames')
        listed = sum(c.msgcount for c in reader.connections if c.topic == '/gerotor/daq/frames')
    assert frames == listed == 150  # 3 s at 50 blocks/s
    info = bag_info(bag)
    assert info['topics']['/gerotor/daq/frames']['count'] == 150
    assert info['gaps'] == [] and info['problems'] == []
