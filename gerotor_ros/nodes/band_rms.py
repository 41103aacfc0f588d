"""``band_rms`` node: overall and band RMS and the A-weighted level of every DAQ channel.

Subscribes ``daq/info`` and ``daq/frames``; publishes one ``sensor_msgs/JointState`` per
channel on ``band_rms/<channel>`` (names = value names with units, positions = values,
stamp = time of the analysis frame's first sample) and its status on ``/diagnostics``.
"""

from __future__ import annotations

from typing import Any

from gerotor_ros.core.errors import SignalError
from gerotor_ros.core.monitoring.band_processor import BandOutput, BandProcessor, band_list
from gerotor_ros.core.monitoring.config import BAND_RMS_SPECS
from gerotor_ros.core.monitoring.sequencer import Block, Gap
from gerotor_ros.core.stream import StreamInfo
from gerotor_ros.ros import qos
from gerotor_ros.ros.messages import JointState, feature_vector
from gerotor_ros.ros.node import GerotorNode, run_node
from gerotor_ros.ros.stream_input import StreamInput

SPECS = BAND_RMS_SPECS


class BandRmsNode(GerotorNode):
    """Adapter: daq/frames -> :class:`BandProcessor` -> one JointState per channel."""

    SPECS = SPECS

    def __init__(self) -> None:
        super().__init__('band_rms')
        band_list(self.params)  # a bad extra_bands_hz list is refused at start-up
        self.processor: BandProcessor | None = None
        self.publishers_: dict[str, Any] = {}
        self.names: dict[str, list[str]] = {}  # JointState names per channel, fixed per segment
        self.frames_published = 0
        self.input = StreamInput(self, self._on_segment, self._on_block, self._on_gap)

    def _on_segment(self, info: StreamInfo) -> None:
        processor = BandProcessor(self.params, info)
        self.processor = processor
        for channel in processor.channels:
            self.names[channel] = processor.topic_names(channel)
            if channel not in self.publishers_:
                self.publishers_[channel] = self.create_publisher(
                    JointState, f'band_rms/{channel}', qos.STREAM
                )
        self.get_logger().info(
            f'analysing {processor.channels} at {info.sample_rate_hz:g} Hz, '
            f'frame {processor.frame} / hop {processor.hop} samples'
        )

    def _on_gap(self, gap: Gap) -> None:
        if self.processor is not None:
            self.processor.gap(gap)

    def _on_block(self, block: Block) -> None:
        if self.processor is None:
            return
        try:
            outputs = self.processor.add_block(block.index, block.data, block.invalid)
        except SignalError as exc:
            self.report_error(f'block at {block.stamp_ns} ns: {exc}')
            return
        for output in outputs:
            self._publish(output)

    def _publish(self, output: BandOutput) -> None:
        channel = output.channel
        stamp = self.input.index_to_ns(output.start_index)
        msg = feature_vector(self.names[channel], output.values.values(), stamp, channel)
        self.publishers_[channel].publish(msg)
        self.frames_published += 1

    def node_status(self) -> tuple[str, str, dict[str, Any]]:
        level, message, values = super().node_status()
        if self.input.info is None:
            return 'STALE', self.input.waiting_message, values
        values.update(blocks=self.input.blocks, gaps=self.input.gaps, frames=self.frames_published)
        return level, message, values


def main(args: list[str] | None = None) -> int:
    """Run the band_rms node (console script)."""
    return run_node(BandRmsNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
