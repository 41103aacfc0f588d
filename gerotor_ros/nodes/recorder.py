"""``recorder`` node: record the gerotor topics into a rosbag2 bag (MCAP or sqlite3).

Subscribes (serialized, reliable, keep-all) to every topic matching ``topics`` as it appears,
writes each message with its receive time, counts what was missed (gaps in ``daq/frames``
stamps, messages the middleware reports lost), and finishes the bag on SIGINT/SIGTERM.
"""

from __future__ import annotations

import fnmatch
import struct
import sys
from pathlib import Path
from typing import Any

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from gerotor_ros.bag.errors import BagError
from gerotor_ros.bag.store import BagWriter
from gerotor_ros.core.errors import ParameterError, SignalError
from gerotor_ros.core.params import ParamSet, ParamSpec
from gerotor_ros.core.stream import StreamInfo
from gerotor_ros.ros import qos
from gerotor_ros.ros.node import GerotorNode, run_node
from gerotor_ros.topics import LATCHED_TOPICS, STANDARD_TOPICS, channel_topics

SPECS = ParamSet(
    [
        ParamSpec('output', 'bags/gerotor', '', 'Bag directory to create (must not exist)'),
        ParamSpec('storage', 'mcap', '', 'Storage format', choices=('mcap', 'sqlite3')),
        ParamSpec('topics', ['/gerotor/daq/*', '/gerotor/encoder/*', '/gerotor/sim/*', '/gerotor/monitor/*', '/gerotor/band_rms/*', '/gerotor/tsa/*', '/gerotor/alerts', '/diagnostics'], '', 'Topics to record (fnmatch patterns)'),
        ParamSpec('exclude', ['/gerotor/tsa/*/waveform', '/gerotor/tsa/*/order_spectrum'], '', 'Topics not recorded (fnmatch patterns)'),
        ParamSpec('split_size_mb', 0.0, 'MiB', 'Start a new bag part after this size (0 = never)', 0.0, 1e6),
        ParamSpec('split_duration_s', 0.0, 's', 'Start a new bag part after this duration (0 = never)', 0.0, 1e7),
        ParamSpec('discovery_period_s', 0.25, 's', 'How often new matching topics are looked for', 0.01, 60.0),
    ]
)  # fmt: skip

_STAMP = struct.Struct('<iI')  # header.stamp right after the 4-byte CDR encapsulation


class RecorderNode(GerotorNode):
    """Adapter: serialized messages -> :class:`BagWriter`."""

    SPECS = SPECS

    def __init__(self) -> None:
        super().__init__('recorder')
        p = self.params
        try:
            self.writer = BagWriter(
                Path(p['output']), p['storage'], p['split_size_mb'] * 2**20, p['split_duration_s']
            )
        except BagError as exc:
            raise ParameterError(str(exc)) from None
        self.subscribed: dict[str, str] = {}
        self.missed_frames = 0
        self.lost = 0
        self._next_stamp_ns: int | None = None
        self._block_ns: float | None = None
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
                module, _, name = msgtype.replace('/msg/', '.msg.').rpartition('.')
                msg_class = getattr(__import__(module, fromlist=[name]), name)
                self.writer.add_topic(topic, msgtype, latched=topic in LATCHED_TOPICS)
            except (ImportError, AttributeError, BagError) as exc:
                self.report_error(f'cannot record {topic} ({msgtype}): {exc}', 'unknown type')
                self.subscribed[topic] = msgtype
                continue
            profile = qos.LATCHED if topic in LATCHED_TOPICS else _RECORD_QOS
            self.create_subscription(msg_class, topic, self._callback(topic), profile, raw=True)
            self.subscribed[topic] = msgtype
            self.get_logger().info(f'recording {topic} [{msgtype}]')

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
            info = StreamInfo.from_json(bytes(data[8 : 8 + length - 1]).decode())
        except (SignalError, UnicodeDecodeError) as exc:
            self.report_error(f'daq/info not understood: {exc}', 'bad daq/info')
            return
        self._block_ns = info.block_size / info.sample_rate_hz * 1e9
        self._discover(channel_topics(info.channel_names))

    def _check_frames(self, data: bytes) -> None:
        # Contiguity from the stamps: a block that starts later than the previous one ended
        # means blocks were lost upstream or on the way.
        sec, nanosec = _STAMP.unpack_from(data, 4)
        stamp = sec * 1_000_000_000 + nanosec
        if self._next_stamp_ns is not None and self._block_ns:
            missing = round((stamp - self._next_stamp_ns) / self._block_ns)
            if missing > 0:
                self.missed_frames += missing
                self.report_error(
                    f'{missing} daq/frames block(s) missing before {stamp} ns', 'missed block'
                )
        if self._block_ns:
            self._next_stamp_ns = stamp + round(self._block_ns)

    def node_status(self) -> tuple[str, str, dict[str, Any]]:
        level, message, values = super().node_status()
        values.update(topics=len(self.subscribed), messages=sum(self.writer.counts.values()),
                      missed_frames=self.missed_frames, parts=len(self.writer.parts))  # fmt: skip
        return level, message, values

    def destroy_node(self) -> None:
        """Finish the bag (metadata.yaml) before the node goes."""
        if not hasattr(self, 'writer'):  # construction failed: nothing to finish
            super().destroy_node()
            return
        self.writer.close()
        counts = ', '.join(f'{t} {n}' for t, n in sorted(self.writer.counts.items()))
        # The ROS context may already be shut down (SIGINT): print rather than log.
        print(
            f'bag {self.writer.base} closed: {counts}; missed blocks {self.missed_frames}',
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
