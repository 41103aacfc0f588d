"""Fault catalogue, supervision: a node of ``gerotor up`` killed mid-run.

The graph runs as a user runs it (``gerotor up``, real processes over DDS); a node is
killed with SIGKILL, as the kernel's OOM killer or a crash would end it.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time

from proctools import node_pid, start_up

from gerotor_ros.bag.info import bag_info
from gerotor_ros.bag.store import bag_parts


def _up_and_kill(ros_env, tmp_path, node: str, *extra: str) -> tuple[int, str]:
    """Run healthy_700 for 8 simulated s, SIGKILL ``node`` once the rig runs; return (rc, out)."""
    proc, lines = start_up(
        ['healthy_700', '--duration', '8', '--out', str(tmp_path / 'up'),
         '--record', str(tmp_path / 'bag'), *extra],
        ros_env, until=('700 rpm',), timeout=90,
    )  # fmt: skip
    time.sleep(1.0)
    pid = node_pid(node, ros_env['ROS_DOMAIN_ID'])
    assert pid is not None, ''.join(lines)
    os.kill(pid, signal.SIGKILL)
    try:
        out, _ = proc.communicate(timeout=120)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
    return proc.returncode, ''.join(lines) + out


def test_a_killed_monitor_is_restarted_and_the_rest_go_on(ros_env, tmp_path):
    code, out = _up_and_kill(ros_env, tmp_path, 'detector')
    assert 'detector exited with code -9; restarting in 0.5 s' in out, out
    assert code == 3, out  # crashed and restarted
    for name in ('band_rms', 'tsa', 'detector', 'recorder', 'sim_rig'):
        assert f"'{name}': 0" in out, out
    info = bag_info(tmp_path / 'bag')
    assert info['topics']['/gerotor/daq/frames']['count'] == 400  # 8 s: the recorder went on
    assert len(bag_parts(tmp_path / 'bag')) == 1


def test_a_killed_recorder_goes_on_in_a_new_part_of_the_same_bag(ros_env, tmp_path):
    code, out = _up_and_kill(ros_env, tmp_path, 'recorder')
    assert 'recorder exited with code -9; restarting in 0.5 s' in out, out
    assert code == 3, out
    parts = bag_parts(tmp_path / 'bag')
    assert len(parts) == 2
    info = bag_info(tmp_path / 'bag')
    frames = info['topics']['/gerotor/daq/frames']['count']
    # Lost: what the kill cut short (the unfinished MCAP chunk) and the restart (0.5 s
    # back-off + start-up); nothing silently: every block not in the bag is in its gap.
    missing = sum(g['missing_blocks'] for g in info['gaps'])
    assert info['gaps'] and frames > 100, info
    assert frames + missing == 400, info


def test_without_restart_a_killed_node_stops_the_graph_and_the_exit_code_says_so(
    ros_env, tmp_path
):
    code, out = _up_and_kill(ros_env, tmp_path, 'tsa', '--no-restart')
    assert 'tsa exited with code -9; stopping' in out, out
    assert code == 1, out
