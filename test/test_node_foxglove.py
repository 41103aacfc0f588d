"""The foxglove node as a process: a WebSocket client sees the gerotor data, with numbers."""

from __future__ import annotations

import json
import socket
import struct
import time

import numpy as np
import pytest
from bagtools import info_json
from conftest import RosClient

FS = 51200.0
BLOCK = 1024
INFO = info_json(['accel_x'], FS, BLOCK)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return int(s.getsockname()[1])


class FoxgloveClient:
    """The Foxglove WebSocket protocol as a viewer speaks it: advertise, subscribe, data."""

    def __init__(self, ws) -> None:
        self.ws = ws
        self.channels: dict[str, dict] = {}
        self.topics: dict[int, str] = {}

    @staticmethod
    def connect(url: str):
        """Return the connection (a context manager), retrying while the server starts."""
        from websockets.sync.client import connect

        deadline = time.monotonic() + 30
        while True:
            try:
                return connect(url, subprotocols=['foxglove.sdk.v1', 'foxglove.websocket.v1'],
                               open_timeout=5)  # fmt: skip
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.2)

    def wait_channels(self, topics: set[str], timeout: float = 30) -> None:
        deadline = time.monotonic() + timeout
        while not topics <= set(self.channels) and time.monotonic() < deadline:
            msg = self.ws.recv(timeout=timeout)
            if isinstance(msg, str) and json.loads(msg).get('op') == 'advertise':
                for c in json.loads(msg)['channels']:
                    self.channels[c['topic']] = c
        assert topics <= set(self.channels), sorted(self.channels)

    def subscribe(self, topics: list[str]) -> None:
        subs = [{'id': k, 'channelId': self.channels[t]['id']} for k, t in enumerate(topics)]
        self.topics = dict(enumerate(topics))
        self._subscription = json.dumps({'op': 'subscribe', 'subscriptions': subs})
        self.ws.send(self._subscription)

    def receive(self, timeout: float = 30) -> tuple[str, dict]:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            msg = self.ws.recv(timeout=timeout)
            if isinstance(msg, bytes) and msg[0] == 1:  # message data
                sub, _ = struct.unpack_from('<IQ', msg, 1)
                return self.topics[sub], json.loads(msg[13:])
            if isinstance(msg, str) and 'unknown channel' in msg.lower():
                # foxglove-sdk advertises a channel a moment before a subscription to it is
                # accepted; a viewer that subscribed in that moment asks again, as the
                # Foxglove app does (docs/limitations.md).
                time.sleep(0.1)
                self.ws.send(self._subscription)
        raise TimeoutError('no message data')


def _publish_stream(client: RosClient, seconds: float) -> None:
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from sensor_msgs.msg import JointState, PointCloud2
    from std_msgs.msg import String

    from gerotor_ros.ros import qos
    from gerotor_ros.ros.frames import frames_message

    info = client.node.create_publisher(String, '/gerotor/daq/info', qos.LATCHED)
    frames = client.node.create_publisher(PointCloud2, '/gerotor/daq/frames', qos.FRAMES)
    levels = client.node.create_publisher(JointState, '/gerotor/band_rms/accel_x', qos.STREAM)
    alerts = client.node.create_publisher(DiagnosticArray, '/gerotor/alerts', qos.EVENTS)
    info.publish(String(data=INFO))
    client.spin_until(lambda: frames.get_subscription_count() > 0)
    client.spin_for(0.3)
    n = int(seconds * FS) // BLOCK * BLOCK
    t = np.arange(n) / FS
    samples = (2.0 * np.sin(2 * np.pi * 1000.0 * t)).astype(np.float32)[:, None]
    t0 = 1_700_000_000 * 10**9
    for k in range(n // BLOCK):
        stamp = t0 + round(k * BLOCK * 1e9 / FS)
        frames.publish(
            frames_message(samples[k * BLOCK : (k + 1) * BLOCK], ['accel_x'], stamp, 'x')
        )
        if k % 10 == 0:
            msg = JointState(name=['rms1_m_s2', 'rms2_m_s2'], position=[1.4142, 0.25])
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 10**9)
            levels.publish(msg)
            alerts.publish(DiagnosticArray(status=[DiagnosticStatus(
                level=DiagnosticStatus.WARN, name='gerotor/cavitation', message='test')]))  # fmt: skip
        client.spin_for(0.01)


def test_a_viewer_gets_levels_alerts_waveform_and_spectrum_over_websocket(launch, ros_client):
    port = _free_port()
    node = launch('foxglove', '-p', f'port:={port}', '-p', 'update_period_s:=0.1')
    assert ros_client.spin_until(lambda: '/gerotor/foxglove' in ros_client.node_names()), (
        node.stderr
    )
    with FoxgloveClient.connect(f'ws://127.0.0.1:{port}') as ws:
        got = _view(FoxgloveClient(ws), ros_client)
    _check(got, node)


WANTED = ['/gerotor/band_rms/accel_x', '/gerotor/waveform/accel_x',
          '/gerotor/spectrum/accel_x', '/gerotor/alerts']  # fmt: skip


def _view(viewer: FoxgloveClient, ros_client: RosClient) -> dict[str, dict]:
    """Subscribe the viewer to WANTED while a stream is published; return the first of each."""
    wanted = WANTED
    import threading

    publisher = threading.Thread(target=_publish_stream, args=(ros_client, 3.0))
    publisher.start()
    try:
        viewer.wait_channels(set(wanted))
        viewer.subscribe(wanted)
        got: dict[str, dict] = {}
        deadline = time.monotonic() + 30
        while len(got) < len(wanted) and time.monotonic() < deadline:
            topic, data = viewer.receive()
            got.setdefault(topic, data)
    finally:
        publisher.join()
    return got


def _check(got: dict[str, dict], node) -> None:
    assert set(got) == set(WANTED), (sorted(got), node.stderr)
    assert got['/gerotor/band_rms/accel_x']['rms1_m_s2'] == pytest.approx(1.4142)
    assert got['/gerotor/alerts'] == {'name': 'gerotor/cavitation', 'level': 'WARN',
                                      'message': 'test'}  # fmt: skip
    wave = got['/gerotor/waveform/accel_x']
    # min/max decimation keeps the peaks of the 2 m/s^2 tone; the times increase.
    assert max(wave['value']) == pytest.approx(2.0, abs=0.01)
    assert min(wave['value']) == pytest.approx(-2.0, abs=0.01)
    assert np.all(np.diff(wave['t_s']) >= 0) and wave['unit'] == 'm/s^2'
    spectrum = got['/gerotor/spectrum/accel_x']
    peak = int(np.argmax(spectrum['amplitude']))
    assert spectrum['frequency_hz'][peak] == pytest.approx(1000.0, abs=FS / 8192)
    assert spectrum['amplitude'][peak] == pytest.approx(2.0, rel=0.02)
    assert max(spectrum['frequency_hz']) <= 12000.0
    node.assert_alive()


def test_the_shipped_layouts_are_generated_and_name_topics_that_exist(tmp_path):
    import xml.dom.minidom

    from gerotor_ros.paths import config_dir
    from gerotor_ros.ros.live_layouts import LAYOUTS, write

    for written in write(tmp_path):
        shipped = config_dir() / written.relative_to(tmp_path)
        assert shipped.read_text() == written.read_text(), f'regenerate {shipped}'
    layout = json.loads((config_dir() / 'foxglove/gerotor_layout.json').read_text())
    text = json.dumps(layout)
    for topic in WANTED:
        assert topic in text, topic  # what the node serves
    xml.dom.minidom.parse(str(config_dir() / 'plotjuggler/gerotor_layout.xml'))
    assert set(LAYOUTS) == {'foxglove/gerotor_layout.json', 'plotjuggler/gerotor_layout.xml'}
