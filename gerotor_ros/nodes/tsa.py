"""``tsa`` node: order tracking and time-synchronous averaging per shaft, and frame features.

Subscribes ``daq/info``, ``daq/frames`` and (with ``angle_source`` ``encoder`` or ``auto``)
``encoder/joint_states``; publishes per channel the frame features on ``monitor/<channel>``
and per channel and shaft the TSA waveform, its order spectrum and indicators.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from gerotor_ros.core.errors import SignalError
from gerotor_ros.core.monitoring.config import TSA_SPECS
from gerotor_ros.core.monitoring.sequencer import Block, Gap
from gerotor_ros.core.monitoring.tsa_processor import FrameOutput, TsaOutput, TsaProcessor
from gerotor_ros.core.monitoring.warmup import warm_up
from gerotor_ros.core.stream import StreamInfo, stamp_to_ns
from gerotor_ros.ros import qos
from gerotor_ros.ros.frames import frames_message
from gerotor_ros.ros.messages import JointState, PointCloud2, feature_vector
from gerotor_ros.ros.node import GerotorNode, run_node
from gerotor_ros.ros.stream_input import StreamInput

SPECS = TSA_SPECS


class TsaNode(GerotorNode):
    """Adapter: daq/frames (+ encoder) -> :class:`TsaProcessor` -> features on topics."""

    SPECS = TSA_SPECS

    def __init__(self) -> None:
        super().__init__('tsa')
        # Compile the kernels before subscribing: a first block that waits for numba would
        # hold the executor for seconds while the stream goes on.
        warm_up()
        self.processor: TsaProcessor | None = None
        self.pubs: dict[str, Any] = {}
        self.records = 0
        self.frames_out = 0
        self.last_speed = float('nan')
        self.input = StreamInput(self, self._on_segment, self._on_block, self._on_gap)
        self._encoder_sub: Any = None
        if self.params['angle_source'] == 'encoder':
            self._subscribe_encoder(True)

    def _pub(self, topic: str, kind: type) -> Any:
        if topic not in self.pubs:
            self.pubs[topic] = self.create_publisher(kind, topic, qos.STREAM)
        return self.pubs[topic]

    def _subscribe_encoder(self, wanted: bool) -> None:
        # Subscribed only while the encoder is the angle source: a simulator publishes 500
        # readings a second, which would cost this node CPU for nothing.
        if wanted and self._encoder_sub is None:
            self._encoder_sub = self.create_subscription(
                JointState, 'encoder/joint_states', self._on_encoder, qos.STREAM
            )
        elif not wanted and self._encoder_sub is not None:
            self.destroy_subscription(self._encoder_sub)
            self._encoder_sub = None

    def _on_segment(self, info: StreamInfo) -> None:
        # auto takes the encoder only when a source publishes it (and there is no tach).
        encoders = self.count_publishers('encoder/joint_states') > 0  # expanded in the ns
        self.processor = TsaProcessor(self.params, info, encoder_available=encoders)
        self._subscribe_encoder(self.processor.source == 'encoder')
        for problem in self.processor.problems:
            self.report_error(problem, 'configuration')
        self.get_logger().info(
            f'monitoring {self.processor.channels} by {self.processor.source} '
            f'at {info.sample_rate_hz:g} Hz'
        )

    def _on_gap(self, gap: Gap) -> None:
        if self.processor is not None:
            self.processor.gap(gap)

    def _on_encoder(self, msg: JointState) -> None:
        clock = self.input.sequencer.clock
        if self.processor is None or clock is None or clock.t0_ns is None:
            return
        if 'input_shaft' not in msg.name:
            return
        theta = msg.position[msg.name.index('input_shaft')]
        try:
            self.processor.add_encoder((stamp_to_ns(msg.header.stamp) - clock.t0_ns) * 1e-9, theta)
        except SignalError as exc:
            self.report_error(f'encoder reading dropped: {exc}', 'encoder reading')

    def _on_block(self, block: Block) -> None:
        processor = self.processor
        if processor is None:
            return
        try:
            frames, records = processor.add_block(block.index, block.data, block.invalid)
        except SignalError as exc:
            self.report_error(f'block at {block.stamp_ns} ns dropped, tracking restarts: {exc}')
            processor.restart()
            return
        for note in processor.take_notes():  # auto passed over a silent angle source
            self.report_error(note, 'angle source')
            self._subscribe_encoder(processor.source == 'encoder')
        for record in records:
            self._publish_tsa(record)
        for frame in frames:
            self._publish_frame(frame)

    def _publish_frame(self, frame: FrameOutput) -> None:
        stamp = self.input.index_to_ns(frame.start_index)
        values = {'speed_rpm': frame.speed_rpm, **frame.values}
        self._pub(f'monitor/{frame.channel}', JointState).publish(
            feature_vector(list(values), values.values(), stamp, frame.channel)
        )
        self.frames_out += 1
        self.last_speed = frame.speed_rpm

    def _publish_tsa(self, output: TsaOutput) -> None:
        record, channel = output.record, output.channel
        stamp = self.input.index_to_ns(0) + round(record.end_time_s * 1e9)
        base = f'tsa/{channel}/{record.shaft}'
        values = {
            'n_averages': float(record.n_averages),
            'speed_rpm': record.speed_rpm,
            **record.values,
        }
        self._pub(f'{base}/features', JointState).publish(
            feature_vector(list(values), values.values(), stamp, channel)
        )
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
            return 'STALE', self.input.waiting_message, values
        values.update(
            tsa_records=self.records,
            frames=self.frames_out,
            speed_rpm=self.last_speed,
            blocks=self.input.blocks,
            gaps=self.input.gaps,
            missing_samples=self.input.sequencer.missing_samples,
        )
        processor = self.processor
        if processor is not None:
            values.update(angle_source=processor.source, angle_source_reason=processor.reason)
        if processor is not None and not processor.has_angle() and self.input.blocks > 200:
            return 'WARN', 'no shaft angle: check the tach channel or the encoder', values
        return level, message, values


def main(args: list[str] | None = None) -> int:
    """Run the tsa node (console script)."""
    return run_node(TsaNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
