"""Subscribe to ``daq/info`` + ``daq/frames`` and hand checked blocks to a callback."""

from __future__ import annotations

from collections import deque
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import String

from gerotor_ros.core.errors import SignalError
from gerotor_ros.core.stream import StreamInfo
from gerotor_ros.ros import qos
from gerotor_ros.ros.frames import frames_array, stamp_to_ns
from gerotor_ros.ros.node import GerotorNode
from gerotor_ros.topics import BLOCKS_HELD_BEFORE_INFO

BlockCallback = Callable[[int, NDArray[np.float32]], None]
"""Called with (stream index of the block's first sample, block of shape (n, channels))."""


class StreamInput:
    """Follow a DAQ stream: wait for ``daq/info``, then map each block to a stream index.

    The stream index of a block comes from its header stamp (``round((t - t0) * fs)``), so a
    lost or late block shows up as a gap, reported through ``on_gap(missing_samples)``. Blocks
    with NaN/inf, a wrong layout or channel set are reported on the node and dropped.

    Blocks that arrive before the first ``daq/info`` (the latched sample can be delivered a
    little after the first frames of a running source) are held, up to ``PENDING_LIMIT``, and
    processed as soon as it arrives; only blocks beyond that limit are dropped and reported.
    """

    PENDING_LIMIT = BLOCKS_HELD_BEFORE_INFO

    def __init__(
        self,
        node: GerotorNode,
        on_info: Callable[[StreamInfo], None],
        on_block: BlockCallback,
        on_gap: Callable[[int], None],
    ) -> None:
        self._node = node
        self._on_info = on_info
        self._on_block = on_block
        self._on_gap = on_gap
        self.info: StreamInfo | None = None
        self._t0_ns: int | None = None
        self._next_index = 0
        self.blocks = 0
        self.gaps = 0
        self.last_stamp_ns: int | None = None
        self._pending: deque[PointCloud2] = deque()
        node.create_subscription(String, 'daq/info', self._info_cb, qos.LATCHED)
        node.create_subscription(PointCloud2, 'daq/frames', self._frames_cb, qos.STREAM)

    def _info_cb(self, msg: String) -> None:
        try:
            info = StreamInfo.from_json(msg.data)
        except SignalError as exc:
            self._node.report_error(f'ignoring daq/info: {exc}')
            return
        self.info = info
        self._t0_ns = None
        self._next_index = 0
        self._on_info(info)
        while self._pending:
            self._frames_cb(self._pending.popleft())

    def _frames_cb(self, msg: PointCloud2) -> None:
        info = self.info
        if info is None:
            if len(self._pending) < self.PENDING_LIMIT:
                self._pending.append(msg)
            else:
                self._node.report_error(
                    f'daq/frames without daq/info: {self.PENDING_LIMIT} blocks held, '
                    'block dropped',
                    'block before daq/info',
                )
            return
        try:
            names, block = frames_array(msg)
            if names != info.channel_names:
                raise SignalError(
                    f'block channels {names} differ from daq/info {info.channel_names}'
                )
            if not np.all(np.isfinite(block)):
                self._node.report_error(
                    f'dropped block at {msg.header.stamp.sec}.{msg.header.stamp.nanosec:09d} s: '
                    f'{int(np.count_nonzero(~np.isfinite(block)))} NaN/inf samples',
                    'NaN/inf block',
                )
                return
        except SignalError as exc:
            self._node.report_error(f'dropped block: {exc}', 'malformed block')
            return
        stamp_ns = stamp_to_ns(msg.header.stamp)
        if self._t0_ns is None:
            self._t0_ns = stamp_ns
        index = round((stamp_ns - self._t0_ns) * info.sample_rate_hz * 1e-9)
        if index < self._next_index:
            self._node.report_error(
                f'block stamp goes back {self._next_index - index} samples; block dropped',
                'out-of-order block',
            )
            return
        if index > self._next_index:
            self.gaps += 1
            self._on_gap(index - self._next_index)
        self._next_index = index + block.shape[0]
        self.blocks += 1
        self.last_stamp_ns = stamp_ns
        self._on_block(index, block)

    def index_to_ns(self, index: int) -> int:
        """Return the stamp (ns) of stream sample ``index``."""
        assert self.info is not None and self._t0_ns is not None
        return self._t0_ns + round(index * 1e9 / self.info.sample_rate_hz)
