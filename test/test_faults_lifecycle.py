"""Fault catalogue, process lifecycle: stopping a node that is busy publishing."""

from __future__ import annotations

import signal

import pytest


@pytest.mark.parametrize('round_', range(6))
def test_sim_rig_stopped_by_sigint_while_publishing_to_a_subscriber_exits_cleanly(
    launch, ros_client, round_
):
    from sensor_msgs.msg import PointCloud2

    from gerotor_ros.ros import qos

    received: list = []
    ros_client.node.create_subscription(
        PointCloud2, '/gerotor/daq/frames', received.append, qos.FRAMES
    )
    node = launch('sim_rig', '-p', 'rate_factor:=4.0')
    assert ros_client.spin_until(lambda: len(received) > 20, timeout=30.0), node.stderr
    # A different moment of the publishing cycle each round.
    ros_client.spin_for(0.013 * round_)
    code = node.stop(signal.SIGINT)
    assert code == 0, node.stderr
    assert 'Traceback' not in node.stderr and 'RCLError' not in node.stderr, node.stderr


def _before_the_package_ran(stderr: str) -> bool:
    """Return whether a SIGINT landed before the first line of gerotor_ros ran.

    On a busy machine 50 ms can still be inside CPython's start-up (its site import: "Fatal
    Python error: init_import_site") or the console script's import of the package (a
    KeyboardInterrupt whose traceback has no frame in the package): no code of the node
    has run to handle it, so the test tries a little later until it lands in the loading.
    """
    if 'init_import_site' in stderr:
        return True
    return 'KeyboardInterrupt' in stderr and '/gerotor_ros/' not in stderr


@pytest.mark.parametrize('delay_s', [0.05, 0.2, 0.4, 0.7, 1.0, 1.5])
def test_a_node_interrupted_while_it_loads_exits_as_interrupted_without_a_traceback(
    launch, delay_s
):
    import time

    # band_rms loads rclpy and the compiled kernels: a different moment of that each time
    # (gerotor up's Ctrl-C during start-up once caught rclpy's import: exit code 1).
    for _ in range(5):
        node = launch('band_rms')
        time.sleep(delay_s)
        code = node.stop(signal.SIGINT)
        if not _before_the_package_ran(node.stderr):
            break
        delay_s += 0.05
    assert code in (0, 130), node.stderr
    assert 'Traceback' not in node.stderr and 'Error' not in node.stderr, node.stderr


def test_a_task_half_built_at_ctrl_c_prints_no_traceback_and_other_errors_still_do():
    """rclpy's Future.__del__ fails on a Task that a KeyboardInterrupt cut short in __init__
    (seen once at SIGINT in CI); the nodes' unraisable hook drops exactly that one."""
    import contextlib
    import gc
    import io
    import sys

    from rclpy.task import Task

    from gerotor_ros.ros.node import _quiet_half_built_tasks

    class Broken:
        def __del__(self):
            raise ValueError('a real error')

    before = sys.unraisablehook
    sys.unraisablehook = _quiet_half_built_tasks
    stderr = io.StringIO()
    try:
        with contextlib.redirect_stderr(stderr):
            half_built = Task.__new__(Task)  # no _exception: as after an interrupted __init__
            del half_built
            gc.collect()
            assert stderr.getvalue() == ''
            broken = Broken()
            del broken
            gc.collect()
    finally:
        sys.unraisablehook = before
    assert 'ValueError: a real error' in stderr.getvalue()


def test_a_middleware_teardown_that_hangs_is_ended_by_the_watchdog_and_told_apart(tmp_path):
    """Fast DDS can deadlock destroying a node's entities (eProsima/Fast-DDS#6502): the
    C-level watchdog ends the process, and gerotor up reads its dump as a hung teardown."""
    import subprocess
    import sys

    from gerotor_ros.ros.bringup import _teardown_hung

    script = (
        'import time\n'
        'import gerotor_ros.ros.node as n\n'
        'n.TEARDOWN_WATCHDOG_S = 0.5\n'
        'def destroy_node():\n'
        '    n.arm_teardown_watchdog()\n'
        '    time.sleep(30)  # stands for the deadlocked middleware call\n'
        'destroy_node()\n'
    )
    done = subprocess.run(
        [sys.executable, '-c', script], capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 1
    assert done.stderr.startswith('Timeout (0:00:00.5')
    hung = tmp_path / 'detector.log'
    hung.write_text('[INFO] end of stream\n' + done.stderr)
    assert _teardown_hung(hung)
    crashed = tmp_path / 'tsa.log'
    crashed.write_text('Traceback (most recent call last):\n  File "x", in spin\nValueError\n')
    assert not _teardown_hung(crashed)
    assert not _teardown_hung(tmp_path / 'missing.log')
