"""The monitoring chain across processes: sim_rig -> tsa -> detector, alerts over DDS."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import CONFIG, RosClient

FS = 51200.0


class Watcher:
    """Collects alerts, diagnostics, the first frame stamp and tsa features."""

    def __init__(self, client: RosClient) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from sensor_msgs.msg import JointState, PointCloud2

        from gerotor_ros.core.stream import stamp_to_ns
        from gerotor_ros.ros import qos

        self.alerts: list = []
        self.diagnostics: list = []
        self.first_stamp_ns: int | None = None
        self.frames = 0
        self.tsa: list = []
        self.waveforms: list = []

        def on_frames(msg):
            if self.first_stamp_ns is None:
                self.first_stamp_ns = stamp_to_ns(msg.header.stamp)
            self.frames += 1

        node = client.node
        self.alert_stamps: list[int] = []

        def on_alerts(msg):
            self.alerts.extend(msg.status)
            self.alert_stamps.append(stamp_to_ns(msg.header.stamp))

        node.create_subscription(DiagnosticArray, '/gerotor/alerts', on_alerts, qos.EVENTS)
        node.create_subscription(
            DiagnosticArray,
            '/diagnostics',
            lambda m: self.diagnostics.extend(m.status),
            qos.EVENTS,
        )
        node.create_subscription(PointCloud2, '/gerotor/daq/frames', on_frames, qos.STREAM)
        node.create_subscription(
            JointState, '/gerotor/tsa/accel_x/input/features', self.tsa.append, qos.STREAM
        )
        node.create_subscription(
            PointCloud2, '/gerotor/tsa/accel_x/input/waveform', self.waveforms.append, qos.STREAM
        )

    def changes(self, name: str) -> list[tuple[str, float]]:
        """Return (level, data time relative to the first frame) of the alerts of ``name``."""
        from gerotor_ros.core.monitoring.alarms import level_name

        out = []
        for s in self.alerts:
            if s.name != name:
                continue
            kv = {k.key: k.value for k in s.values}
            t = (
                float(kv['data_time_s']) - self.first_stamp_ns * 1e-9
                if 'data_time_s' in kv
                else float('nan')
            )
            out.append((level_name(s.level), t))
        return out

    def latest(self, name: str) -> str | None:
        from gerotor_ros.core.monitoring.alarms import level_name

        levels = [level_name(s.level) for s in self.diagnostics if s.name == name]
        return levels[-1] if levels else None


def _graph(launch, scenario: str, duration: float):
    scen = str(CONFIG / 'scenarios' / f'{scenario}.yaml')
    procs = [
        launch(
            'tsa',
            '--params-file',
            scen,
            '-p',
            'channels:=[accel_x]',
            params_file=CONFIG / 'tsa.yaml',
        ),
        launch('detector', '--params-file', scen, params_file=CONFIG / 'detector.yaml'),
    ]
    return procs


def _start_source(launch, scenario: str, duration: float):
    scen = str(CONFIG / 'scenarios' / f'{scenario}.yaml')
    return launch(
        'sim_rig',
        '--params-file',
        scen,
        '-p',
        f'duration_s:={duration}',
        '-p',
        'wait_for_subscribers:=3',  # tsa, detector and the test's watcher
        params_file=CONFIG / 'sim_rig.yaml',
    )


def _spin_while_running(client, source) -> None:
    # Keep spinning: a reader that is not serviced keeps only its last `depth` frames.
    assert client.spin_until(lambda: not source.alive(), timeout=90.0)
    assert source.wait() == 0, source.stderr


def _wait_for_subscribers(client, procs):
    from gerotor_ros.ros import qos  # noqa: F401

    assert client.spin_until(
        lambda: {'/gerotor/tsa', '/gerotor/detector'} <= client.node_names(), timeout=20.0
    ), '\n'.join(p.stderr for p in procs)
    client.spin_for(0.5)


def _run_scenario(launch, client, scenario: str, duration: float, settle_s: float):
    """Start tsa + detector, then the scenario's source; return the watcher and monitors."""
    watcher = Watcher(client)
    procs = _graph(launch, scenario, duration)
    _wait_for_subscribers(client, procs)
    source = _start_source(launch, scenario, duration)
    _spin_while_running(client, source)
    client.spin_for(settle_s)
    return watcher, procs


def test_cavitation_alert_rises_within_3_s_of_onset_and_never_before(launch, ros_client):
    watcher, procs = _run_scenario(launch, ros_client, 'cavitation_onset', 11.0, settle_s=2.0)
    for p in procs:
        p.assert_alive()
    onset_s = 7.5  # the ramp 2000 -> 3000 rpm from 5 s to 10 s passes 2500 rpm at 7.5 s
    cavitation = watcher.changes('gerotor/cavitation')
    raised = [t for level, t in cavitation if level in ('WARN', 'ERROR')]
    assert raised, f'no cavitation alert: {cavitation}'
    assert onset_s <= raised[0] <= onset_s + 3.0, cavitation
    assert 'ERROR' in [level for level, _ in cavitation]
    # The detector's log names the levels (it printed rclpy's bytes, b'\\x01', once).
    detector = next(p for p in procs if p.name.startswith('detector'))
    assert 'gerotor/cavitation: WARN - hf_cavitation_index' in detector.stderr
    assert "b'\\x" not in detector.stderr


def test_backlash_impacts_raise_their_alert_and_the_end_of_the_stream_is_no_alarm(
    launch, ros_client
):
    watcher, procs = _run_scenario(launch, ros_client, 'backlash_impacts', 4.0, settle_s=1.0)
    backlash = watcher.changes('gerotor/backlash_impact')
    assert any(level in ('WARN', 'ERROR') for level, _ in backlash), backlash
    assert all(level == 'OK' for level, _ in watcher.changes('gerotor/cavitation'))
    # TSA of the input shaft: 16 revolutions at 700 rpm, 1024 samples per revolution.
    assert watcher.tsa, 'no TSA record'
    values = dict(zip(watcher.tsa[0].name, watcher.tsa[0].position))
    assert values['n_averages'] == 16
    assert values['speed_rpm'] == pytest.approx(700.0, rel=1e-3)
    assert watcher.waveforms[0].width == 1024
    # The source has stopped and left the graph: the end of the stream is said once on
    # alerts by the detector, not as STALE alarms or sensor faults.
    assert ros_client.spin_until(
        lambda: any(s.name == 'gerotor/detector' for s in watcher.alerts), timeout=5.0
    )
    ros_client.spin_for(1.5)
    ends = [s for s in watcher.alerts if s.name == 'gerotor/detector']
    assert len(ends) == 1 and ends[0].message == 'end of stream'
    assert ends[0].level == b'\x00'  # OK
    assert not [s for s in watcher.alerts if s.level == b'\x03'], 'STALE alert at the end'
    assert ends[0].name and watcher.alert_stamps and min(watcher.alert_stamps) > 0
    latest = watcher.latest('gerotor/sensor/accel_x')
    assert latest == 'STALE'  # on /diagnostics: no data, and why
    ended = [s for s in watcher.diagnostics if s.name == 'gerotor/sensor/accel_x'][-1]
    assert ended.message == 'end of stream'
    for p in procs:
        p.assert_alive()


def test_tsa_node_reports_a_nan_block_skips_it_and_keeps_running(launch, ros_client):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from sensor_msgs.msg import JointState, PointCloud2
    from std_msgs.msg import String

    from gerotor_ros.ros import qos
    from gerotor_ros.ros.frames import frames_message

    node = launch('tsa', '-p', 'channels:=[accel_x]', '-p', 'frame_s:=0.05')
    statuses, features = [], []
    ros_client.node.create_subscription(
        DiagnosticArray, '/diagnostics', lambda m: statuses.extend(m.status), qos.EVENTS
    )
    ros_client.node.create_subscription(
        JointState, '/gerotor/monitor/accel_x', features.append, qos.STREAM
    )
    info = ros_client.node.create_publisher(String, '/gerotor/daq/info', qos.LATCHED)
    frames = ros_client.node.create_publisher(PointCloud2, '/gerotor/daq/frames', qos.STREAM)
    info.publish(String(data=json.dumps({
        'sample_rate_hz': FS, 'block_size': 1024, 'source': 'file',
        'channels': [{'name': 'accel_x', 'unit': 'm/s^2'}, {'name': 'tach', 'unit': 'V'}],
    })))  # fmt: skip
    assert ros_client.spin_until(lambda: frames.get_subscription_count() > 0), node.stderr
    ros_client.spin_for(0.3)
    n = 1024 * 60
    t = np.arange(n) / FS
    theta = 2 * np.pi * 1000 / 60 * t
    data = np.column_stack(
        [np.cos(36 * theta), np.where(np.mod(theta / (2 * np.pi), 1) < 0.05, 5.0, 0.0)]
    )
    for k in range(60):
        block = data[k * 1024 : (k + 1) * 1024].astype(np.float32)
        if k == 30:
            block[5, 0] = np.nan
        frames.publish(
            frames_message(block, ['accel_x', 'tach'], round(k * 1024 * 1e9 / FS), 'rig')
        )
        ros_client.spin_for(0.01)

    def warned():
        return any(
            s.name == 'gerotor/tsa' and s.level == DiagnosticStatus.WARN and 'NaN' in s.message
            for s in statuses
        )

    assert ros_client.spin_until(warned, timeout=5.0), node.stderr
    node.assert_alive()
    speeds = [dict(zip(m.name, m.position))['speed_rpm'] for m in features]
    assert len(speeds) >= 10
    assert speeds[2] == pytest.approx(1000.0, rel=1e-3)
    assert speeds[-1] == pytest.approx(1000.0, rel=1e-3)  # tracking resumed after the NaN block


def test_detector_services_acknowledge_a_latched_alarm_and_relearn(launch, ros_client):
    from sensor_msgs.msg import JointState
    from std_srvs.srv import Trigger

    from gerotor_ros.ros import qos
    from gerotor_ros.ros.frames import ns_to_stamp

    node = launch(
        'detector', '-p', 'backlash_impact.latch:=true', '-p', 'backlash_impact.enter_delay_s:=0.0'
    )
    watcher = Watcher(ros_client)
    features = ros_client.node.create_publisher(JointState, '/gerotor/monitor/accel_x', qos.STREAM)
    from sensor_msgs.msg import PointCloud2
    from std_msgs.msg import String

    from gerotor_ros.ros.frames import frames_message

    info = ros_client.node.create_publisher(String, '/gerotor/daq/info', qos.LATCHED)
    frames = ros_client.node.create_publisher(PointCloud2, '/gerotor/daq/frames', qos.STREAM)
    info.publish(String(data=json.dumps({'sample_rate_hz': FS, 'block_size': 1024, 'source': 'file',
                                         'channels': [{'name': 'accel_x', 'unit': 'm/s^2'}]})))  # fmt: skip
    noise = np.random.default_rng(0).standard_normal((1024, 1)).astype(np.float32)
    ack = ros_client.node.create_client(Trigger, '/gerotor/detector/acknowledge')
    relearn = ros_client.node.create_client(Trigger, '/gerotor/detector/relearn_baseline')
    assert ros_client.spin_until(
        lambda: (
            ack.service_is_ready()
            and features.get_subscription_count() > 0
            and frames.get_subscription_count() > 0
        )
    ), node.stderr
    ros_client.spin_for(0.3)
    watcher.first_stamp_ns = 0

    def send(t, kurtosis):
        # Frames keep the detector's data fresh (not STALE); the features drive the rule.
        frames.publish(frames_message(noise, ['accel_x'], round(t * 1e9), 'rig'))
        msg = JointState(name=['speed_rpm', 'hf_impact_index'], position=[700.0, kurtosis])
        msg.header.stamp = ns_to_stamp(round(t * 1e9))
        features.publish(msg)
        ros_client.spin_for(0.05)

    for k in range(3):  # data flowing before the first features, as in a running rig
        frames.publish(frames_message(noise, ['accel_x'], round(k * 1024 * 1e9 / FS), 'rig'))
    ros_client.spin_for(0.3)
    send(0.0, 1.2)
    send(0.3, 1.2)
    assert ros_client.spin_until(
        lambda: 'ERROR' in [lv for lv, _ in watcher.changes('gerotor/backlash_impact')]
    )
    for k in range(10):
        send(1.0 + 0.3 * k, 0.01)  # back to normal: the latched alarm stays
    assert [lv for lv, _ in watcher.changes('gerotor/backlash_impact')][-1] == 'ERROR'
    future = ack.call_async(Trigger.Request())
    assert ros_client.spin_until(future.done)
    assert future.result().success and '1 alarm(s) reset' in future.result().message
    assert ros_client.spin_until(
        lambda: watcher.changes('gerotor/backlash_impact')[-1][0] in ('OK', 'STALE')
    )
    future = relearn.call_async(Trigger.Request())
    assert ros_client.spin_until(future.done)
    assert not future.result().success and 'baseline_s = 0' in future.result().message
    node.assert_alive()


def test_tsa_node_passes_over_an_encoder_that_never_publishes(launch, ros_client):
    """An encoder topic with a publisher and no reading, no tach: tacholess takes over live,
    as in the replay (tsa_processor.ANGLE_SILENCE_S of data), and /diagnostics says why."""
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import JointState, PointCloud2
    from std_msgs.msg import String

    from gerotor_ros.ros import qos
    from gerotor_ros.ros.frames import frames_message

    statuses, features = [], []
    ros_client.node.create_subscription(
        DiagnosticArray, '/diagnostics', lambda m: statuses.extend(m.status), qos.EVENTS
    )
    ros_client.node.create_subscription(
        JointState, '/gerotor/monitor/accel_x', features.append, qos.STREAM
    )
    silent = ros_client.node.create_publisher(  # noqa: F841 (its existence is the point)
        JointState, '/gerotor/encoder/joint_states', qos.STREAM
    )
    info = ros_client.node.create_publisher(String, '/gerotor/daq/info', qos.LATCHED)
    frames = ros_client.node.create_publisher(PointCloud2, '/gerotor/daq/frames', qos.STREAM)
    node = launch('tsa', '-p', 'channels:=[accel_x]', '-p', 'frame_s:=0.2')
    assert ros_client.spin_until(lambda: frames.get_subscription_count() > 0), node.stderr
    ros_client.spin_for(0.5)  # the tsa node sees the encoder publisher
    info.publish(String(data=json.dumps({
        'sample_rate_hz': FS, 'block_size': 1024, 'source': 'file',
        'channels': [{'name': 'accel_x', 'unit': 'm/s^2'}],
    })))  # fmt: skip
    ros_client.spin_for(0.3)
    rng = np.random.default_rng(7)
    blocks = 300  # 6 s
    t = np.arange(1024 * blocks) / FS
    theta = 2 * np.pi * 1500 / 60 * t
    data = (np.cos(36 * theta) + 0.4 * np.cos(72 * theta + 0.3)
            + 0.2 * rng.standard_normal(t.size))[:, None]  # fmt: skip
    for k in range(blocks):
        block = data[k * 1024 : (k + 1) * 1024].astype(np.float32)
        frames.publish(frames_message(block, ['accel_x'], round(k * 1024 * 1e9 / FS), 'rig'))
        ros_client.spin_for(0.01)

    def told():
        return any(
            s.name == 'gerotor/tsa'
            and dict((v.key, v.value) for v in s.values).get('angle_source') == 'tacholess'
            for s in statuses
        )

    assert ros_client.spin_until(told, timeout=10.0), node.stderr
    assert 'angle source encoder -> tacholess' in node.stderr
    speeds = [dict(zip(m.name, m.position))['speed_rpm'] for m in features]
    assert speeds and speeds[-1] == pytest.approx(1500.0, rel=0.01)
