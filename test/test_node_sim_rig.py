"""sim_rig as a process: frames, info, encoder and truth over DDS."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import CONFIG

FS = 51200.0


def _subscribe(client, frames, infos, encoder, truth):
    from sensor_msgs.msg import JointState, PointCloud2
    from std_msgs.msg import String

    from gerotor_ros.ros import qos

    node = client.node
    node.create_subscription(PointCloud2, '/gerotor/daq/frames', frames.append, qos.STREAM)
    node.create_subscription(String, '/gerotor/daq/info', infos.append, qos.LATCHED)
    node.create_subscription(
        JointState, '/gerotor/encoder/joint_states', encoder.append, qos.STREAM
    )
    node.create_subscription(PointCloud2, '/gerotor/sim/truth', truth.append, qos.STREAM)


def test_frames_arrive_contiguous_with_the_described_channels(launch, ros_client):
    from gerotor_ros.core.stream import stamp_to_ns
    from gerotor_ros.ros.frames import frames_array

    frames, infos, encoder, truth = [], [], [], []
    _subscribe(ros_client, frames, infos, encoder, truth)
    node = launch(
        'sim_rig',
        '-p',
        'duration_s:=1.0',
        '-p',
        'wait_for_subscribers:=1',
        params_file=CONFIG / 'sim_rig.yaml',
    )
    assert ros_client.spin_until(lambda: len(frames) >= 50, timeout=20.0), node.stderr
    assert node.wait(timeout=20.0) == 0, node.stderr
    ros_client.spin_for(0.3)
    info = json.loads(infos[-1].data)
    assert info['sample_rate_hz'] == FS and info['block_size'] == 1024 and info['source'] == 'sim'
    assert [(c['name'], c['unit']) for c in info['channels']] == [
        ('accel_x', 'm/s^2'), ('accel_y', 'm/s^2'), ('mic', 'Pa'), ('tach', 'V')
    ]  # fmt: skip
    assert info['operating_point']['input_speed_rpm'] == 700.0
    assert info['model']['teeth_input'] == 36
    # Every block of the 1 s run arrived, stamps exactly one block apart.
    assert len(frames) == 50
    stamps = np.array([stamp_to_ns(m.header.stamp) for m in frames])
    assert np.all(np.abs(np.diff(stamps) - 1024 * 1e9 / FS) <= 1)
    names, block = frames_array(frames[10])
    assert names == ['accel_x', 'accel_y', 'mic', 'tach'] and block.shape == (1024, 4)
    # Tach pulses give the simulated speed.
    tach = np.concatenate([frames_array(m)[1][:, 3] for m in frames])
    rising = np.flatnonzero((tach[1:] > 2.5) & (tach[:-1] <= 2.5))
    assert 60 * FS / np.mean(np.diff(rising)) == pytest.approx(700.0, rel=2e-3)
    # Encoder readings at 500 Hz, velocity = 700 rpm, stamps on the frame time base.
    assert len(encoder) == pytest.approx(500, abs=2)
    # Instantaneous speed carries the torsional vibration; its mean is the set speed.
    velocity = np.array([m.velocity[0] for m in encoder])
    assert np.mean(velocity) == pytest.approx(700 * 2 * np.pi / 60, rel=2e-3)
    enc_stamps = np.array([stamp_to_ns(m.header.stamp) for m in encoder])
    assert np.all(np.abs(np.diff(enc_stamps) - 102 * 1e9 / FS) <= 1)  # every 102nd sample
    angle = np.array([m.position[0] for m in encoder])
    assert np.all(np.diff(angle) > 0)
    assert len(truth) == 50 and [f.name for f in truth[0].fields][0] == 'dte12_m'


def test_same_seed_gives_identical_frames_and_another_seed_does_not(launch, ros_client):
    runs = {}
    for label, seed in (('a', 7), ('b', 7), ('c', 8)):
        frames, infos, encoder, truth = [], [], [], []
        sub_client = ros_client
        _subscribe(sub_client, frames, infos, encoder, truth)
        node = launch(
            'sim_rig', '-p', f'seed:={seed}', '-p', 'duration_s:=0.2', '-p', 'rate_factor:=2.0',
            '-p', 'wait_for_subscribers:=1',
        )  # fmt: skip
        assert sub_client.spin_until(lambda f=frames: len(f) >= 10, timeout=20.0), node.stderr
        node.wait(timeout=20.0)
        sub_client.spin_for(0.2)
        runs[label] = [bytes(m.data) for m in frames[:10]]
        for sub in list(sub_client.node.subscriptions):
            sub_client.node.destroy_subscription(sub)
    assert runs['a'] == runs['b']
    assert runs['a'] != runs['c']


def test_a_scenario_params_file_sets_the_operating_point(launch, ros_client):
    frames, infos, encoder, truth = [], [], [], []
    _subscribe(ros_client, frames, infos, encoder, truth)
    node = launch(
        'sim_rig',
        '--params-file', str(CONFIG / 'scenarios' / 'cavitation_onset.yaml'),
        # A 0.1 s run can be over before a slow discovery (Jazzy's, once in CI) has matched
        # this client: the source waits for it, as gerotor up's source does.
        '-p', 'duration_s:=0.1', '-p', 'wait_for_subscribers:=1',
        params_file=CONFIG / 'sim_rig.yaml',
    )  # fmt: skip
    assert ros_client.spin_until(lambda: len(infos) >= 1, timeout=20.0), node.stderr
    info = json.loads(infos[-1].data)
    assert info['operating_point']['input_speed_rpm'] == 2000.0
    assert info['operating_point']['ramp_end_rpm'] == 3000.0
    assert info['cavitation_enabled'] is True
    assert info['model']['ste_scale'] == 0.5 and info['model']['fluctuation_factor'] == 0.5
    node.wait(timeout=20.0)


def test_a_wrong_sample_rate_stops_the_node_with_a_clear_message(launch):
    node = launch('sim_rig', '-p', 'sample_rate_hz:=48000.0')
    assert node.wait() == 2
    assert 'DAQ sample rate 48000 Hz is not one of 25600, 51200, 102400' in node.stderr
