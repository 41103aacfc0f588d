"""``tsa`` node: order tracking and time-synchronous averaging per shaft, and frame features.

Subscribes ``daq/info``, ``daq/frames`` and (with ``angle_source: encoder``)
``encoder/joint_states``; publishes per channel the frame features on ``monitor/<channel>``
and per channel and shaft the TSA waveform, its order spectrum and indicators.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray
from sensor_msgs.msg import JointState, PointCloud2

from gerotor_ros.core.errors import SignalError
from gerotor_ros.core.monitor import (
    AngleSource,
    ChannelMonitor,
    FrameFeatures,
    TsaFeatures,
)
from gerotor_ros.core.stream import StreamInfo
from gerotor_ros.ros import qos
from gerotor_ros.ros.frames import frames_message, ns_to_stamp, stamp_to_ns
from gerotor_ros.ros.node import GerotorNode, run_node
from gerotor_ros.ros.stream_input import StreamInput
from gerotor_ros.specs import TSA_SPECS, monitor_config

SPECS = TSA_SPECS
SHAFTS = ('input', 'idle', 'output')


def named_values(values: dict[str, float], stamp_ns: int, frame_id: str) -> JointState:
    """Return a JointState carrying named floats (the project's stamped feature vector)."""
    msg = JointState()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame_id
    msg.name = list(values)
    msg.position = [float(v) for v in values.values()]
    return msg


class TsaNode(GerotorNode):
    """Adapter: daq/frames (+ encoder) -> :class:`ChannelMonitor` per channel -> features."""

    SPECS = TSA_SPECS

    def __init__(self) -> None:
        super().__init__('tsa')
        self.monitors: dict[str, ChannelMonitor] = {}
        self.columns: dict[str, int] = {}
        self.angle: AngleSource | None = None
        self.t0_ns: int | None = None
        self.origin = 0
        self.pubs: dict[str, Any] = {}
        self.records = 0
        self.frames_out = 0
        self.last_speed = float('nan')
        self.input = StreamInput(self, self._on_info, self._on_block, self._on_gap)
        if self.params['angle_source'] == 'encoder':
            self.create_subscription(
                JointState, 'encoder/joint_states', self._on_encoder, qos.STREAM
            )

    def _pub(self, topic: str, kind: type) -> Any:
        if topic not in self.pubs:
            self.pubs[topic] = self.create_publisher(kind, topic, qos.STREAM)
        return self.pubs[topic]

    def _on_info(self, info: StreamInfo) -> None:
        self._restart(info)

    def _restart(self, info: StreamInfo) -> None:
        p = self.params
        config = monitor_config(p, info)
        fs = info.sample_rate_hz
        self.angle = AngleSource(
            fs, p['pulses_per_rev'], low_v=p['tach_low_v'], high_v=p['tach_high_v']
        )
        names = info.channel_names
        self.columns = {n: i for i, n in enumerate(names)}
        self.monitors = {
            n: ChannelMonitor(fs, config, self.angle) for n in p['channels'] if n in self.columns
        }
        if p['angle_source'] == 'tach' and p['tach_channel'] not in self.columns:
            self.report_error(
                f'no tach channel {p["tach_channel"]!r} in daq/info {names}; no speed'
            )
        self.t0_ns = None
        self.config = config
        self.get_logger().info(
            f'monitoring {list(self.monitors)} by {p["angle_source"]} at {fs:g} Hz'
        )

    def _on_gap(self, missing: int) -> None:
        self.report_error(f'gap of {missing} samples: order tracking and averages restart', 'gap')
        if self.input.info is not None:
            self._restart(self.input.info)

    def _on_encoder(self, msg: JointState) -> None:
        if self.angle is None or self.t0_ns is None or 'input_shaft' not in msg.name:
            return
        theta = msg.position[msg.name.index('input_shaft')]
        t = (stamp_to_ns(msg.header.stamp) - self.t0_ns) * 1e-9
        try:
            self.angle.add_encoder(np.array([t]), np.array([theta]))
        except SignalError as exc:
            self.report_error(f'encoder reading dropped: {exc}')

    def _on_block(self, index: int, block: NDArray[np.float32]) -> None:
        if self.angle is None:
            return
        if self.t0_ns is None:
            # Monitors count samples from their (re)start: remember where that is in the stream.
            self.origin = index
            self.t0_ns = self.input.index_to_ns(index)
        try:
            tach = self.params['tach_channel']
            if self.params['angle_source'] == 'tach' and tach in self.columns:
                self.angle.add_tach(block[:, self.columns[tach]])
            for name, monitor in self.monitors.items():
                monitor.add_samples(block[:, self.columns[name]])
                for record in monitor.tsa_records():
                    self._publish_tsa(name, record)
                for frame in monitor.frames():
                    self._publish_frame(name, frame)
        except SignalError as exc:
            self.report_error(f'block at index {index} dropped, tracking restarts: {exc}')
            assert self.input.info is not None
            self._restart(self.input.info)

    def _publish_frame(self, channel: str, frame: FrameFeatures) -> None:
        stamp = self.input.index_to_ns(self.origin + frame.start_index)
        values = {'speed_rpm': frame.speed_rpm, **frame.values}
        self._pub(f'monitor/{channel}', JointState).publish(named_values(values, stamp, channel))
        self.frames_out += 1
        self.last_speed = frame.speed_rpm

    def _publish_tsa(self, channel: str, record: TsaFeatures) -> None:
        assert self.t0_ns is not None
        stamp = self.t0_ns + round(record.end_time_s * 1e9)
        base = f'tsa/{channel}/{record.shaft}'
        values = {
            'n_averages': float(record.n_averages),
            'speed_rpm': record.speed_rpm,
            **record.values,
        }
        self._pub(f'{base}/features', JointState).publish(named_values(values, stamp, channel))
        if self.params['publish_waveforms']:
            m = record.tsa.size
            wave = np.column_stack([2 * np.pi * np.arange(m) / m, record.tsa])
            self._pub(f'{base}/waveform', PointCloud2).publish(
                frames_message(wave, ['angle_rad', 'value'], stamp, channel)
            )
            orders = np.column_stack([np.arange(record.orders.size), record.orders])
            self._pub(f'{base}/order_spectrum', PointCloud2).publish(
                frames_message(orders, ['order', 'amplitude'], stamp, channel)
            )
        self.records += 1

    def node_status(self) -> tuple[str, str, dict[str, Any]]:
        level, message, values = super().node_status()
        if self.input.info is None:
            return 'STALE', 'waiting for daq/info', values
        values.update(tsa_records=self.records, frames=self.frames_out, speed_rpm=self.last_speed)
        if self.angle is not None and self.angle.clock.t.size < 2 and self.input.blocks > 200:
            return 'WARN', 'no shaft angle: check the tach channel or the encoder', values
        return level, message, values


def main(args: list[str] | None = None) -> int:
    """Run the tsa node (console script)."""
    return run_node(TsaNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
