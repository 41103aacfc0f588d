"""``gerotor up`` as a user runs it: the whole graph, a bag, alerts, and Ctrl-C."""

from __future__ import annotations

import signal
import subprocess
import time

import pytest
from conftest import BIN
from proctools import domain_processes, start_up


@pytest.mark.parametrize('composed', [False, True], ids=['processes', 'composed'])
def test_up_runs_a_scenario_records_it_and_reports_the_alerts(ros_env, tmp_path, composed):
    bag = tmp_path / 'bag'
    done = subprocess.run(
        [str(BIN / 'gerotor'), 'up', 'backlash_impacts', '--duration', '3', '--out', str(tmp_path / 'up'),
         '--record', str(bag), *(['--composed'] if composed else [])],
        capture_output=True, text=True, env=ros_env, timeout=120,
    )  # fmt: skip
    assert done.returncode == 0, done.stdout + done.stderr
    # The monitors ran as one process or as three, and every one exited cleanly.
    expected = {'monitors'} if composed else {'band_rms', 'tsa', 'detector'}
    for name in expected | {'recorder'}:
        assert f"'{name}': 0" in done.stdout, done.stdout
    assert (
        'ALERT gerotor/backlash_impact: ERROR' in done.stdout
        or 'ALERT gerotor/backlash_impact: WARN' in done.stdout
    )
    assert "'sim_rig': 0" in done.stdout
    from gerotor_ros.bag.info import bag_info

    info = bag_info(bag)
    assert info['topics']['/gerotor/daq/frames']['count'] == 150  # 3 s, nothing lost
    assert info['gaps'] == []
    assert info['topics']['/gerotor/alerts']['count'] >= 1


def test_ctrl_c_stops_every_node_cleanly(ros_env, tmp_path):
    proc, lines = start_up(
        ['healthy_700', '--out', str(tmp_path / 'up')], ros_env, until=('700 rpm', 'OK'),
        timeout=60,
    )  # fmt: skip
    proc.send_signal(signal.SIGINT)
    out = _finish(proc, lines)
    text = ''.join(lines) + out
    assert proc.returncode == 0, text
    assert 'stopped: exit codes' in text and 'nodes failed' not in text
    assert _processes_in_domain(ros_env['ROS_DOMAIN_ID']) == []


def _finish(proc: subprocess.Popen, lines: list[str]) -> str:
    """Wait for ``gerotor up`` to stop after its SIGINT; on a hang, fail with what it said."""
    try:
        out, _ = proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
        raise AssertionError(
            'gerotor up did not stop within 60 s of SIGINT:\n' + ''.join(lines) + out
        ) from None
    return out


def _processes_in_domain(domain: str) -> list[str]:
    """Return the command lines of live node processes started with this test's domain."""
    return [
        b' '.join(argv).decode(errors='replace')
        for _, argv in domain_processes(domain)
        if any(b'/bin/' in a for a in argv[:2])
    ]


def test_ctrl_c_during_start_up_stops_everything_too(ros_env, tmp_path):
    proc = subprocess.Popen(
        [str(BIN / 'gerotor'), 'up', 'healthy_700', '--out', str(tmp_path / 'up')],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=ros_env,
    )  # fmt: skip
    # Interrupt once the monitors are being started (their logs exist), before the source.
    logs = tmp_path / 'up' / 'logs'
    deadline = time.monotonic() + 60
    while not (logs / 'detector.log').exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(0.3)
    proc.send_signal(signal.SIGINT)
    out = _finish(proc, [])
    assert proc.returncode == 0, out
    time.sleep(0.5)
    assert _processes_in_domain(ros_env['ROS_DOMAIN_ID']) == []


def test_the_composed_monitors_refuse_a_bad_parameter_and_name_its_node(ros_env):
    done = subprocess.run(
        [str(BIN / 'monitors'), '--ros-args', '-p', 'samples_per_rev:=3'],
        capture_output=True, text=True, env=ros_env, timeout=60,
    )  # fmt: skip
    assert done.returncode == 2
    assert "error in TsaNode: parameter 'samples_per_rev': value 3 is outside" in done.stderr
    assert 'Traceback' not in done.stderr


def test_a_first_run_with_an_empty_numba_cache_loses_no_block_in_any_monitor(ros_env, tmp_path):
    # A fresh clone's first run: nothing compiled yet (a private, empty numba cache).
    env = {**ros_env, 'NUMBA_CACHE_DIR': str(tmp_path / 'numba-cache')}
    bag = tmp_path / 'bag'
    done = subprocess.run(
        [str(BIN / 'gerotor'), 'up', 'healthy_700', '--duration', '4', '--out', str(tmp_path / 'up'),
         '--record', str(bag)],
        capture_output=True, text=True, env=env, timeout=180,
    )  # fmt: skip
    assert done.returncode == 0, done.stdout + done.stderr
    assert list((tmp_path / 'numba-cache').iterdir()), 'the kernels were not compiled afresh'
    logs = {p.stem: p.read_text() for p in (tmp_path / 'up' / 'logs').glob('*.log')}
    for node in ('tsa', 'band_rms', 'detector'):
        assert 'gap' not in logs[node], logs[node]
    from gerotor_ros.bag.store import deserialize, read_messages

    # The monitors' own counts on /diagnostics: every block taken, no gap, nothing dropped.
    last: dict[str, dict[str, str]] = {}
    for msg in read_messages(bag, topics=['/diagnostics']):
        for s in deserialize(msg).status:
            if s.name in ('gerotor/tsa', 'gerotor/band_rms'):
                last[s.name] = {k.key: k.value for k in s.values}
    for name in ('gerotor/tsa', 'gerotor/band_rms'):
        assert last[name]['blocks'] == '200' and last[name]['gaps'] == '0', last
        assert 'dropped_inputs' not in last[name], last
    counts = {}
    for msg in read_messages(
        bag, topics=['/gerotor/monitor/accel_x', '/gerotor/band_rms/accel_x']
    ):
        counts[msg.topic] = counts.get(msg.topic, 0) + 1
    # 4 s in frames of 0.32 s (tsa) and 0.16 s (band_rms): all of them, as in the replay.
    assert counts['/gerotor/band_rms/accel_x'] == 25
    assert counts['/gerotor/monitor/accel_x'] == 12
    from gerotor_ros.bag.replay import replay_bag

    replayed, _ = replay_bag(bag, keep_frames=True)
    assert sum(1 for c, _, _ in replayed.frames if c == 'accel_x') == 12
