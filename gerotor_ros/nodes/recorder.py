"""``recorder`` node: record the gerotor topics into a rosbag2 bag (MCAP or sqlite3).

Subscribes (serialized, reliable, keep-all) to every topic matching ``topics`` as it appears,
writes each message with its receive time, counts what was missed (gaps in ``daq/frames``
stamps, messages the middleware reports lost), and finishes the bag on SIGINT/SIGTERM.
"""

from __future__ import annotations

import fnmatch
import struct
import sys
import time
from pathlib import Path
from typing import Any

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from gerotor_ros.bag.errors import BagError
from gerotor_ros.bag.store import RETRY_S, BagWriter, frames_stamp_and_width
from gerotor_ros.core.errors import ParameterError
from gerotor_ros.core.monitoring.sequencer import BlockSequencer, Gap, Rejected, Segment
from gerotor_ros.ros import qos
from gerotor_ros.ros.messages import message_class
from gerotor_ros.ros.node import GerotorNode, run_node
from gerotor_ros.specs.bags import RECORDER_SPECS
from gerotor_ros.topics import LATCHED_TOPICS, STANDARD_TOPICS, channel_topics

SPECS = RECORDER_SPECS


class RecorderNode(GerotorNode):
    """Adapter: serialized messages -> :class:`BagWriter`."""

    SPECS = SPECS

    def __init__(self) -> None:
        super().__init__('recorder')
        p = self.params
        try:
            self.writer = BagWriter(
                Path(p['output']),
                p['storage'],
                p['split_size_mb'] * 2**20,
                p['split_duration_s'],
                append=p['append'],
                custom_data={k: p[k] for k in ('pump_id', 'rig_id') if p[k]},
            )
        except BagError as exc:
            raise ParameterError(str(exc)) from None
        self.subscribed: dict[str, str] = {}
        self._recording_subs: dict[str, Any] = {}
        self._next_match = 0.0
        self.best_effort: set[str] = set()
        """Topics recorded best effort because their publisher offers nothing else."""
        self.missed_frames = 0
        self.lost = 0
        # The nodes' sequencer, fed stamps and lengths only: the same gaps as the monitors.
        self.sequencer = BlockSequencer()
        self.create_timer(p['discovery_period_s'], self._discover)
        self._discover()
        self.get_logger().info(f'recording into {self.writer.base} ({p["storage"]})')

    def _wanted(self, topic: str) -> bool:
        p = self.params
        return any(fnmatch.fnmatchcase(topic, pat) for pat in p['topics']) and not any(
            fnmatch.fnmatchcase(topic, pat) for pat in p['exclude']
        )

    def _discover(self, known: dict[str, str] | None = None) -> None:
        # The contract's topics (and, once daq/info names the channels, the per-channel
        # feature topics) are subscribed before their publishers exist, so no first message
        # is missed; others when discovery shows them.
        found = [(t, types) for t, types in self.get_topic_names_and_types() if types]
        found += [(t, [m]) for t, m in {**STANDARD_TOPICS, **(known or {})}.items()]
        for topic, types in found:
            if topic in self.subscribed or not self._wanted(topic):
                continue
            msgtype = types[0]
            try:
                msg_class = message_class(msgtype)
                self.writer.add_topic(topic, msgtype, latched=topic in LATCHED_TOPICS)
            except (ImportError, AttributeError, BagError) as exc:
                self.report_error(f'cannot record {topic} ({msgtype}): {exc}', 'unknown type')
                self.subscribed[topic] = msgtype
                continue
            profile = qos.LATCHED if topic in LATCHED_TOPICS else _RECORD_QOS
            self._recording_subs[topic] = self.create_subscription(
                msg_class, topic, self._callback(topic), profile, raw=True
            )
            self.subscribed[topic] = msgtype
            self.get_logger().info(f'recording {topic} [{msgtype}]')
        self._match_publishers()

    def _match_publishers(self) -> None:
        """Record best effort what only a best-effort publisher offers (as rosbag2 does).

        A reliable subscription would record nothing of it; blocks lost on the way are
        counted as missed blocks, and the node's status says which topics are best effort.
        """
        now = time.monotonic()
        if now < self._next_match:
            return
        self._next_match = now + qos.ADAPT_PERIOD_S
        for topic, sub in list(self._recording_subs.items()):
            if topic in self.best_effort or not qos.offers_best_effort(self, topic):
                continue
            profile = qos.best_effort(sub.qos_profile)
            self.destroy_subscription(sub)
            self._recording_subs[topic] = self.create_subscription(
                sub.msg_type, topic, self._callback(topic), profile, raw=True
            )
            self.best_effort.add(topic)
            self.get_logger().warning(
                f'{topic} has a best-effort publisher: recorded best effort (losses on the '
                'way are counted as missed blocks)'
            )

    def _callback(self, topic: str) -> Any:
        frames = topic.endswith('/daq/frames')
        info = topic.endswith('/daq/info')

        def write(data: bytes) -> None:
            now = self.get_clock().now().nanoseconds
            self.writer.write(topic, now, data)
            if frames:
                self._check_frames(data)
            elif info:
                self._read_info(data)

        return write

    def _read_info(self, data: bytes) -> None:
        # std_msgs/String in CDR: encapsulation (4), length (4), characters + NUL.
        (length,) = struct.unpack_from('<I', data, 4)
        try:
            text = bytes(data[8 : 8 + length - 1]).decode()
        except UnicodeDecodeError as exc:
            self.report_error(f'daq/info not understood: {exc}', 'bad daq/info')
            return
        for event in self.sequencer.add_info_json(text):
            if isinstance(event, Segment):
                self._discover(channel_topics(event.info.channel_names))
            elif isinstance(event, Rejected):
                self.report_error(event.reason, event.kind)

    def _check_frames(self, data: bytes) -> None:
        # Contiguity from the stamps: a block that starts later than the previous one ended
        # means blocks were lost upstream or on the way.
        try:
            stamp, width = frames_stamp_and_width(data)
        except BagError as exc:
            self.report_error(str(exc), 'malformed block')
            return
        info = self.sequencer.info
        for event in self.sequencer.place(stamp, width):
            if isinstance(event, Gap) and info is not None:
                missing = max(1, round(event.missing / info.block_size))
                self.missed_frames += missing
                self.report_error(
                    f'{missing} daq/frames block(s) missing before {stamp} ns', 'missed block'
                )
            elif isinstance(event, Rejected):
                self.report_error(event.reason, event.kind)

    def node_status(self) -> tuple[str, str, dict[str, Any]]:
        level, message, values = super().node_status()
        values.update(topics=len(self.subscribed), messages=sum(self.writer.counts.values()),
                      missed_frames=self.missed_frames, parts=len(self.writer.parts))  # fmt: skip
        if self.best_effort:
            values['best_effort_topics'] = ' '.join(sorted(self.best_effort))
        unwritten = sum(self.writer.unwritten.values())
        values['unwritten'] = unwritten
        if self.writer.failed:
            # Disk full or the medium gone: said loudly, and counted, never silent.
            return (
                'ERROR',
                (
                    f'not recording: {self.writer.failed}; {unwritten} messages not written '
                    f'(a new part is tried every {RETRY_S:g} s)'
                ),
                values,
            )
        if unwritten:
            return (
                'WARN',
                (
                    f'recording again (part {len(self.writer.parts)}) after a storage error: '
                    f'{unwritten} messages were not written'
                ),
                values,
            )
        return level, message, values

    def destroy_node(self) -> None:
        """Finish the bag (metadata.yaml) before the node goes."""
        if not hasattr(self, 'writer'):  # construction failed: nothing to finish
            super().destroy_node()
            return
        self.writer.close()
        counts = ', '.join(f'{t} {n}' for t, n in sorted(self.writer.counts.items()))
        # The ROS context may already be shut down (SIGINT): print rather than log.
        unwritten = ', '.join(f'{t} {n}' for t, n in sorted(self.writer.unwritten.items()))
        print(
            f'bag {self.writer.base} closed: {counts}; missed blocks {self.missed_frames}'
            + (f'; NOT WRITTEN (storage error): {unwritten}' if unwritten else '')
            + (f'; storage error: {self.writer.failed}' if self.writer.failed else ''),
            file=sys.stderr,
        )
        super().destroy_node()


_RECORD_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_ALL,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
"""Reliable keep-all: the middleware holds every sample until the recorder has taken it."""


def main(args: list[str] | None = None) -> int:
    """Run the recorder node (console script)."""
    return run_node(RecorderNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
