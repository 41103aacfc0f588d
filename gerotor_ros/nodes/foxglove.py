"""``foxglove`` node: a live view of the monitors for Foxglove (foxglove-sdk WebSocket server).

Subscribes ``daq/info`` and ``daq/frames`` (through the monitors' stream input: the same
sequencing), ``band_rms/<channel>``, ``monitor/<channel>`` and ``alerts``, and serves on a
Foxglove WebSocket server (``ws://host:port``), as JSON messages with JSON schemas:

- ``/gerotor/band_rms/<channel>`` and ``/gerotor/monitor/<channel>``: the named values as
  one object (``rms1_m_s2``, ``hf_cavitation_index``, ...): a Plot panel series is
  ``/gerotor/band_rms/accel_x.rms1_m_s2``;
- ``/gerotor/alerts``: ``{name, level, message}`` per alarm level change;
- ``/gerotor/waveform/<channel>``: the last ``update_period_s`` of samples decimated to
  ``waveform_points`` min/max pairs (``t_s``, ``value``; channel unit);
- ``/gerotor/spectrum/<channel>``: a Hann amplitude spectrum of the last
  ``spectrum_samples`` samples up to ``spectrum_max_hz`` (``frequency_hz``, ``amplitude``).

``config/foxglove/gerotor_layout.json`` is a Foxglove layout of these; PlotJuggler reads
the ROS topics themselves (``config/plotjuggler/gerotor_layout.xml``).
"""

from __future__ import annotations

from collections import deque
from typing import Any

import numpy as np

from gerotor_ros.core.errors import ParameterError
from gerotor_ros.core.monitoring.alarms import level_name
from gerotor_ros.core.monitoring.sequencer import Block, Gap
from gerotor_ros.core.signal.spectra import amplitude_spectrum
from gerotor_ros.core.stream import StreamInfo, stamp_to_ns
from gerotor_ros.ros import qos
from gerotor_ros.ros.messages import LEVELS, DiagnosticArray, JointState, feature_values
from gerotor_ros.ros.node import GerotorNode, run_node
from gerotor_ros.ros.stream_input import StreamInput
from gerotor_ros.specs.live import FOXGLOVE_SPECS

SPECS = FOXGLOVE_SPECS

NAMED_VALUES_SCHEMA = {
    'type': 'object',
    'description': 'Named values of one frame (names carry their unit)',
    'additionalProperties': {'type': 'number'},
    'properties': {'stamp_s': {'type': 'number', 'description': 'frame stamp (s)'}},
}
ALERT_SCHEMA = {
    'type': 'object',
    'properties': {
        'name': {'type': 'string'},
        'level': {'type': 'string', 'enum': list(LEVELS)},
        'message': {'type': 'string'},
    },
}


def _array_schema(x: str, y: str, unit: str) -> dict[str, Any]:
    return {
        'type': 'object',
        'properties': {
            x: {'type': 'array', 'items': {'type': 'number'}},
            y: {'type': 'array', 'items': {'type': 'number'}, 'description': unit},
            'unit': {'type': 'string'},
        },
    }


def decimate(samples: np.ndarray, points: int) -> tuple[np.ndarray, np.ndarray]:
    """Return (index, value) of min/max pairs over ``points // 2`` equal slices.

    Keeps every peak a plot of all samples would show (an impact of one sample included),
    unlike taking every n-th sample.
    """
    n = samples.size
    pairs = max(1, points // 2)
    if n <= points:
        return np.arange(n, dtype=float), samples.astype(float)
    edges = np.linspace(0, n, pairs + 1).astype(int)
    index = np.empty(2 * pairs)
    value = np.empty(2 * pairs)
    for k in range(pairs):
        part = samples[edges[k] : edges[k + 1]]
        lo, hi = int(np.argmin(part)), int(np.argmax(part))
        first, second = sorted((lo, hi))
        index[2 * k], index[2 * k + 1] = edges[k] + first, edges[k] + second
        value[2 * k], value[2 * k + 1] = part[first], part[second]
    return index, value


class FoxgloveNode(GerotorNode):
    """Adapter: the gerotor topics -> a Foxglove WebSocket server."""

    SPECS = SPECS

    def __init__(self) -> None:
        super().__init__('foxglove')
        try:
            import foxglove
        except ImportError:
            raise ParameterError(
                'the foxglove node needs foxglove-sdk: pip install foxglove-sdk'
            ) from None
        self._fox = foxglove
        p = self.params
        try:
            self.server = foxglove.start_server(name='gerotor', host=p['host'], port=p['port'])
        except Exception as exc:  # the SDK raises its own error types (port in use, ...)
            raise ParameterError(f'cannot serve on {p["host"]}:{p["port"]}: {exc}') from None
        self.get_logger().info(f'Foxglove WebSocket server on ws://{p["host"]}:{self.server.port}')
        self.channels: dict[str, Any] = {}
        self.info: StreamInfo | None = None
        self.history: dict[str, deque[np.ndarray]] = {}
        self.pending_samples = 0
        self.sent = 0
        self._named_prefixes = ('band_rms', 'monitor')
        self._alerts = self._channel('/gerotor/alerts', ALERT_SCHEMA)
        self.create_subscription(DiagnosticArray, 'alerts', self._on_alerts, qos.EVENTS)
        self.input = StreamInput(self, self._on_segment, self._on_block, self._on_gap)

    def _channel(self, topic: str, schema: dict[str, Any]) -> Any:
        if topic not in self.channels:
            self.channels[topic] = self._fox.Channel(topic, schema=schema)
        return self.channels[topic]

    def _on_segment(self, info: StreamInfo) -> None:
        # The per-channel topics exist once the stream names its channels.
        self.info = info
        self.history = {c.name: deque() for c in info.channels}
        self.pending_samples = 0
        for c in info.channels:
            for prefix in self._named_prefixes:
                topic = f'/gerotor/{prefix}/{c.name}'
                if topic in self.channels:
                    continue
                self._channel(topic, NAMED_VALUES_SCHEMA)
                self.create_subscription(
                    JointState, f'{prefix}/{c.name}', self._forward(topic), qos.STREAM
                )
            self._channel(f'/gerotor/waveform/{c.name}', _array_schema('t_s', 'value', c.unit))
            self._channel(
                f'/gerotor/spectrum/{c.name}', _array_schema('frequency_hz', 'amplitude', c.unit)
            )

    def _forward(self, topic: str) -> Any:
        def send(msg: JointState) -> None:
            stamp = stamp_to_ns(msg.header.stamp)
            values = feature_values(msg)
            values['stamp_s'] = stamp * 1e-9
            self.channels[topic].log(values, log_time=stamp)
            self.sent += 1

        return send

    def _on_alerts(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            self._alerts.log(
                {'name': status.name, 'level': level_name(status.level), 'message': status.message}
            )
            self.sent += 1

    def _on_gap(self, gap: Gap) -> None:
        for history in self.history.values():
            history.clear()
        self.pending_samples = 0

    def _on_block(self, block: Block) -> None:
        info = self.info
        if info is None:
            return
        p = self.params
        keep = max(p['spectrum_samples'], round(p['update_period_s'] * info.sample_rate_hz))
        for column, c in enumerate(info.channels):
            history = self.history[c.name]
            history.append(np.asarray(block.data[:, column], dtype=np.float64))
            while sum(h.size for h in history) - history[0].size >= keep:
                history.popleft()
        self.pending_samples += block.data.shape[0]
        if self.pending_samples < p['update_period_s'] * info.sample_rate_hz:
            return
        self.pending_samples = 0
        self._send_views(block.stamp_ns + round(block.data.shape[0] * 1e9 / info.sample_rate_hz))

    def _send_views(self, end_ns: int) -> None:
        info = self.info
        assert info is not None
        p = self.params
        fs = info.sample_rate_hz
        period = round(p['update_period_s'] * fs)
        for c in info.channels:
            if self.history[c.name]:
                samples = np.concatenate(self.history[c.name])
                recent = samples[-period:]
                index, value = decimate(recent, p['waveform_points'])
                t0 = end_ns * 1e-9 - recent.size / fs
                self.channels[f'/gerotor/waveform/{c.name}'].log(
                    {'t_s': (t0 + index / fs).tolist(), 'value': value.tolist(), 'unit': c.unit},
                    log_time=end_ns,
                )
                n = p['spectrum_samples']
                if samples.size >= n:
                    freqs, amplitude = amplitude_spectrum(samples[-n:], fs)
                    keep = freqs <= p['spectrum_max_hz']
                    self.channels[f'/gerotor/spectrum/{c.name}'].log(
                        {'frequency_hz': freqs[keep].tolist(),
                         'amplitude': amplitude[keep].tolist(), 'unit': c.unit},
                        log_time=end_ns,
                    )  # fmt: skip
                self.sent += 1

    def node_status(self) -> tuple[str, str, dict[str, Any]]:
        level, message, values = super().node_status()
        values.update(port=self.server.port, channels=len(self.channels), messages_sent=self.sent)
        return level, message, values

    def destroy_node(self) -> None:
        """Stop the WebSocket server with the node."""
        if hasattr(self, 'server'):
            self.server.stop()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Run the foxglove node (console script)."""
    return run_node(FoxgloveNode, args)
