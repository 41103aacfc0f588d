"""Fault catalogue, recorder: the storage fails mid-recording and comes back.

A full disk is made with a file size limit on the recorder process (``RLIMIT_FSIZE``, the
kernel then fails writes with EFBIG as it fails them with ENOSPC on a full disk); raising
the limit from outside (``prlimit``) is the space coming back.
"""

from __future__ import annotations

import resource
import signal
import subprocess

from conftest import BIN, CONFIG

from gerotor_ros.bag.info import bag_info
from gerotor_ros.bag.store import bag_parts

LIMIT_BYTES = 3_000_000  # about 3.5 s of the rig's 4-channel stream


def _limited() -> None:
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a failed write, not a killed process
    # Soft limit only: raising it back later needs no privilege.
    resource.setrlimit(resource.RLIMIT_FSIZE, (LIMIT_BYTES, resource.RLIM_INFINITY))


def test_a_full_disk_stops_writing_loudly_keeps_the_node_and_recording_resumes_in_a_new_part(
    launch, ros_client, ros_env, tmp_path
):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

    from gerotor_ros.ros import qos

    statuses: list = []
    ros_client.node.create_subscription(
        DiagnosticArray, '/diagnostics', lambda m: statuses.extend(m.status), qos.EVENTS
    )
    bag = tmp_path / 'bag'
    stderr = tmp_path / 'recorder.stderr'
    with stderr.open('wb') as err:
        recorder = subprocess.Popen(
            [str(BIN / 'recorder'), '--ros-args', '-p', f'output:={bag}'],
            env=ros_env, stdout=subprocess.DEVNULL, stderr=err, preexec_fn=_limited,
        )  # fmt: skip
        try:
            assert ros_client.spin_until(
                lambda: '/gerotor/recorder' in ros_client.node_names(), timeout=20.0
            )
            source = launch('sim_rig', '-p', 'duration_s:=9.0', '-p', 'wait_for_subscribers:=1',
                            params_file=CONFIG / 'sim_rig.yaml')  # fmt: skip

            def recorder_says(level: bytes, text: str) -> bool:
                return any(
                    s.name == 'gerotor/recorder' and s.level == level and text in s.message
                    for s in statuses
                )

            assert ros_client.spin_until(
                lambda: recorder_says(DiagnosticStatus.ERROR, 'not recording: File too large'),
                timeout=40.0,
            ), stderr.read_text()
            assert recorder.poll() is None  # the node lives
            resource.prlimit(
                recorder.pid, resource.RLIMIT_FSIZE,
                (resource.RLIM_INFINITY, resource.RLIM_INFINITY),
            )  # fmt: skip
            assert ros_client.spin_until(
                lambda: recorder_says(DiagnosticStatus.WARN, 'recording again (part 2)'),
                timeout=20.0,
            ), stderr.read_text()
            source.wait(timeout=60.0)
            ros_client.spin_for(0.5)
        finally:
            recorder.send_signal(signal.SIGINT)
            code = recorder.wait(timeout=20.0)
    text = stderr.read_text()
    assert code == 0, text
    assert 'Traceback' not in text, text
    assert 'NOT WRITTEN (storage error): ' in text and '/gerotor/daq/frames' in text, text
    # One bag of two parts: the one cut short (read as after a kill) and the resumed one.
    assert len(bag_parts(bag)) == 2
    info = bag_info(bag)
    frames = info['topics']['/gerotor/daq/frames']['count']
    # 9 s at 50 blocks/s: what is not in the bag (the outage, the cut part's unfinished
    # chunk) is its gap, never silently joined.
    missing = sum(g['missing_blocks'] for g in info['gaps'])
    assert info['gaps'] and frames > 50, info
    assert frames + missing == 450, info
    assert info['stream'] is not None  # the new part starts with daq/info again
