"""``player`` node: republish a bag with its original timing.

Publishes every recorded topic (serialized, no decoding) at the pace of the bag's receive
timestamps times ``rate``, from ``start_offset_s``, optionally looping, and optionally
``/clock`` so that ``use_sim_time`` nodes run on bag time.
"""

from __future__ import annotations

import fnmatch
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from rclpy.clock import Clock, ClockType  # type: ignore[attr-defined]

from gerotor_ros.bag.errors import BagError
from gerotor_ros.bag.store import RawMessage, read_messages, topic_types
from gerotor_ros.core.errors import ParameterError
from gerotor_ros.ros import qos
from gerotor_ros.ros.errors import NodeFinishedError
from gerotor_ros.ros.messages import Clock as ClockMsg
from gerotor_ros.ros.messages import clock_message, message_class
from gerotor_ros.ros.node import GerotorNode, run_node
from gerotor_ros.specs.bags import PLAYER_SPECS
from gerotor_ros.topics import LATCHED_TOPICS

SPECS = PLAYER_SPECS


PLAYER_PATIENCE_S = 30.0
"""How long the player waits for a subscriber that does not keep up before it drops."""


class PlayerNode(GerotorNode):
    """Adapter: :func:`read_messages` -> serialized publish, paced on the steady clock."""

    SPECS = SPECS

    def __init__(self) -> None:
        super().__init__('player')
        path = Path(self.params['bag'])
        if not path.exists():
            raise ParameterError(f'parameter bag: no bag at {path}')
        self.path = path
        self.pubs: dict[str, Any] = {}
        self.clock_pub = (
            self.create_publisher(ClockMsg, '/clock', 10) if self.params['publish_clock'] else None
        )
        self.played = 0
        self.loops = 0
        # Publishers for every recorded topic up front, so subscribers can match before the
        # first message goes out (a volatile message sent before matching is lost).
        for topic, msgtype in topic_types(path).items():
            self._publisher(RawMessage(topic, msgtype, 0, b''))
        self._waiting_since: float | None = None
        self._restart()
        self.create_timer(0.002, self._tick, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _restart(self) -> None:
        patterns = self.params['topics']
        self._stream: Iterator[RawMessage] = (
            m
            for m in read_messages(self.path)
            if any(fnmatch.fnmatchcase(m.topic, p) for p in patterns)
        )
        self._pending: RawMessage | None = None
        self._bag_t0: int | None = None
        self._wall_t0 = 0.0

    def _publisher(self, msg: RawMessage) -> Any:
        if msg.topic not in self.pubs:
            msg_class = message_class(msg.msgtype)
            if msg.topic in LATCHED_TOPICS:
                profile = qos.LATCHED
            elif msg.topic.endswith('/daq/frames'):
                profile = qos.FRAMES
            else:
                profile = qos.STREAM
            self.pubs[msg.topic] = self.create_publisher(msg_class, msg.topic, profile)
        return self.pubs[msg.topic]

    def _next(self) -> RawMessage | None:
        try:
            return next(self._stream)
        except StopIteration:
            return None
        except BagError as exc:
            self.report_error(f'bag unreadable: {exc}', 'bad bag')
            return None

    def _ready(self) -> bool:
        want = self.params['wait_for_subscribers']
        if not want:
            return True
        if self._waiting_since is None:
            self._waiting_since = time.monotonic()
        frames = self.pubs.get('/gerotor/daq/frames')
        count = frames.get_subscription_count() if frames is not None else 0
        if count >= want or time.monotonic() - self._waiting_since > 30.0:
            self.params['wait_for_subscribers'] = 0
            return True
        return False

    def _tick(self) -> None:
        if not self._ready():
            return
        offset_ns = self.params['start_offset_s'] * 1e9
        for _ in range(500):
            msg = self._pending or self._next()
            self._pending = None
            if msg is None:
                if self.params['loop'] and self.played:
                    self.loops += 1
                    self._restart()
                    return
                raise NodeFinishedError(f'played {self.played} messages from {self.path}')
            if self._bag_t0 is None:
                self._bag_t0 = msg.timestamp_ns
                self._wall_t0 = time.monotonic()
            rel = msg.timestamp_ns - self._bag_t0 - offset_ns
            if rel < 0 and msg.topic not in LATCHED_TOPICS:
                continue  # before the start offset (latched descriptions are always sent)
            due = max(rel, 0) * 1e-9 / self.params['rate']
            if time.monotonic() - self._wall_t0 < due:
                self._pending = msg
                return
            # A bag can wait for a subscriber that lags; nothing of it is dropped.
            self.publish_paced(
                self._publisher(msg), bytes(msg.data), f'{msg.topic} message', PLAYER_PATIENCE_S
            )
            self.played += 1
            if self.clock_pub is not None:
                self.clock_pub.publish(clock_message(msg.timestamp_ns))

    def node_status(self) -> tuple[str, str, dict[str, Any]]:
        level, message, values = super().node_status()
        values.update(played=self.played, loops=self.loops)
        return level, message, values


def main(args: list[str] | None = None) -> int:
    """Run the player node (console script)."""
    return run_node(PlayerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
