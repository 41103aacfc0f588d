"""Subscribe to ``daq/info`` + ``daq/frames`` and hand sequenced blocks to a node.

The messages go through a :class:`~gerotor_ros.core.monitoring.sequencer.BlockSequencer`,
the same one the offline replay uses, so live nodes and the replay agree on every stream
index, gap, held frame and rejected block. Rejected messages are counted and reported on
the node (``/diagnostics``), and the node keeps running.
"""

from __future__ import annotations

from collections.abc import Callable

from rclpy.qos import ReliabilityPolicy
from rclpy.qos_overriding_options import QoSOverridingOptions

from gerotor_ros.core.errors import SignalError
from gerotor_ros.core.monitoring.sequencer import (
    Block,
    BlockSequencer,
    EventHandlers,
    Gap,
    Rejected,
    Segment,
)
from gerotor_ros.core.stream import StreamInfo, stamp_to_ns
from gerotor_ros.ros import qos
from gerotor_ros.ros.frames import frames_array
from gerotor_ros.ros.messages import PointCloud2, String
from gerotor_ros.ros.node import GerotorNode


class StreamInput:
    """Follow a DAQ stream for ``node`` and call it back per sequencer event.

    Parameters
    ----------
    node : GerotorNode
        The node that subscribes; rejected messages are reported on it.
    on_segment : callable
        Called with the :class:`StreamInfo` of every new segment (the first ``daq/info``
        and every changed one), before the segment's first block.
    on_block : callable
        Called with each :class:`Block` (stream index, stamp, samples).
    on_gap : callable
        Called with each :class:`Gap` before the block after it.
    on_rejected : callable, optional
        Called with each :class:`Rejected` message after it was reported on the node.
    """

    def __init__(
        self,
        node: GerotorNode,
        on_segment: Callable[[StreamInfo], None],
        on_block: Callable[[Block], None],
        on_gap: Callable[[Gap], None],
        on_rejected: Callable[[Rejected], None] | None = None,
    ) -> None:
        self._node = node
        self._on_rejected = on_rejected
        self._on_segment = on_segment
        self._on_block = on_block
        self._on_gap = on_gap
        self.sequencer = BlockSequencer()
        self._events = EventHandlers(
            segment=self._segment, block=self._block, gap=self._gap, rejected=self._rejected
        )
        self.last_stamp_ns: int | None = None
        self.rejected_info = ''
        """Why the last daq/info was refused (empty once a valid one is in force)."""
        node.create_subscription(String, 'daq/info', self._info_cb, qos.LATCHED)
        # Reliable by default; qos_overrides./gerotor/daq/frames.subscription.* parameters
        # (reliability, history, depth) change that, as for any ROS 2 node.
        self._frames_sub = node.create_subscription(
            PointCloud2, 'daq/frames', self._frames_cb, qos.FRAMES,
            qos_overriding_options=QoSOverridingOptions.with_default_policies(),
        )  # fmt: skip
        self._qos_timer = node.create_timer(qos.ADAPT_PERIOD_S, self._match_publishers)

    def _match_publishers(self) -> None:
        """Subscribe best effort once a best-effort publisher appears (as rosbag2 does).

        A reliable subscription would receive nothing from it. Blocks lost on the way are
        found by the sequencer like any other and reported as gaps.
        """
        profile = self._frames_sub.qos_profile
        if profile.reliability == ReliabilityPolicy.BEST_EFFORT:
            self._qos_timer.cancel()
            return
        if not qos.offers_best_effort(self._node, self.frames_topic):
            return
        self._node.destroy_subscription(self._frames_sub)
        self._frames_sub = self._node.create_subscription(
            PointCloud2, 'daq/frames', self._frames_cb, qos.best_effort(profile)
        )
        self._qos_timer.cancel()
        self._node.get_logger().warning(
            f'{self.frames_topic} has a best-effort publisher: subscribed best effort '
            '(blocks lost on the way are reported as gaps)'
        )

    @property
    def frames_topic(self) -> str:
        """Return the resolved name of the frames topic (remappings applied)."""
        return str(self._frames_sub.topic_name)

    @property
    def info(self) -> StreamInfo | None:
        """Return the stream description in force."""
        return self.sequencer.info

    @property
    def blocks(self) -> int:
        """Return the blocks passed on so far."""
        return self.sequencer.blocks

    @property
    def gaps(self) -> int:
        """Return the gaps found so far."""
        return self.sequencer.gaps

    @property
    def waiting_message(self) -> str:
        """Return the status message while no valid ``daq/info`` is in force."""
        if self.rejected_info:
            return f'waiting for a valid daq/info: {self.rejected_info}'
        return 'waiting for daq/info'

    def index_to_ns(self, index: int) -> int:
        """Return the stamp (ns) of stream sample ``index`` of the current segment."""
        return self.sequencer.index_to_ns(index)

    def _info_cb(self, msg: String) -> None:
        self._events.dispatch(self.sequencer.add_info_json(msg.data))

    def _frames_cb(self, msg: PointCloud2) -> None:
        if not self._qos_timer.is_canceled():
            # Data flows: the publishers match; no more graph queries every second.
            self._qos_timer.cancel()
        stamp_ns = stamp_to_ns(msg.header.stamp)
        try:
            names, block = frames_array(msg)
        except SignalError as exc:
            self._node.report_error(f'dropped block at {stamp_ns} ns: {exc}', 'malformed block')
            return
        self._events.dispatch(self.sequencer.add_block(stamp_ns, names, block))

    def _block(self, block: Block) -> None:
        self.last_stamp_ns = block.stamp_ns
        self._on_block(block)

    def _gap(self, gap: Gap) -> None:
        self._node.report_error(
            f'gap of {gap.missing} samples before sample {gap.index + gap.missing}', 'gap'
        )
        self._on_gap(gap)

    def _segment(self, segment: Segment) -> None:
        self.rejected_info = ''
        self._on_segment(segment.info)

    def _rejected(self, rejected: Rejected) -> None:
        if rejected.kind == 'bad daq/info':
            self.rejected_info = rejected.reason
        self._node.report_error(rejected.reason, rejected.kind)
        if self._on_rejected is not None:
            self._on_rejected(rejected)
