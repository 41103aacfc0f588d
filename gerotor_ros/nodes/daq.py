"""``daq`` node: real sources on the ``daq/frames`` contract (NI-DAQmx, sound card, files).

Publishes ``daq/frames`` and the latched ``daq/info`` exactly like ``sim_rig``. The ``file``
back end streams a WAV/FLAC, TDMS or CSV recording paced at ``rate_factor`` times real time;
the hardware back ends read hardware-timed blocks in a thread. A missing library, driver or
device stops the node at start-up with one line saying what to install (exit code 2).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
from rclpy.clock import Clock, ClockType  # type: ignore[attr-defined]

from gerotor_ros.core.errors import ParameterError
from gerotor_ros.ros import qos
from gerotor_ros.ros.errors import NodeFinishedError
from gerotor_ros.ros.frames import frames_message, info_message
from gerotor_ros.ros.messages import PointCloud2, String
from gerotor_ros.ros.node import GerotorNode, run_node
from gerotor_ros.sources import (
    NidaqmxSource,
    SoundCardSource,
    Source,
    SourceError,
    open_file,
    parse_channel_map,
)
from gerotor_ros.specs.sources import DAQ_SPECS

SPECS = DAQ_SPECS


DAQ_PATIENCE_S = 0.5
"""How long the DAQ node waits for subscribers that do not keep up before it drops a block."""


class DaqNode(GerotorNode):
    """Adapter: a source's blocks -> daq/frames."""

    SPECS = SPECS

    def __init__(self) -> None:
        super().__init__('daq')
        p = self.params
        try:
            self.channels = parse_channel_map(p['channel_map'])
            self.source = self._open(p)
            # Started here: a device that refuses to start stops the node at start-up.
            self.source.start()
        except SourceError as exc:
            raise ParameterError(str(exc)) from None
        self.info = self.source.info
        self.fs = self.info.sample_rate_hz
        self.frames_pub = self.create_publisher(PointCloud2, 'daq/frames', qos.FRAMES)
        self.info_pub = self.create_publisher(String, 'daq/info', qos.LATCHED)
        self.info_pub.publish(info_message(self.info))
        self.names = [c.name for c in self.channels]
        self.index = 0
        self.t0_ns = self.get_clock().now().nanoseconds
        self.get_logger().info(
            f'{p["backend"]}: {self.names} at {self.fs:g} Hz, blocks of {p["block_size"]}'
        )
        self._blocks: Iterator[np.ndarray] = self.source.blocks()
        if p['backend'] == 'file':
            self._start: float | None = None
            self._wait_since: float | None = None
            period = max(p['block_size'] / self.fs / p['rate_factor'] / 4, 1e-3)
            self.create_timer(period, self._tick, clock=Clock(clock_type=ClockType.STEADY_TIME))
        else:
            self._stop = threading.Event()
            self._thread = threading.Thread(target=self._acquire, daemon=True)
            self._thread.start()

    def _open(self, p: dict[str, Any]) -> Source:
        if p['backend'] == 'file':
            return open_file(Path(p['file']), self.channels, p['block_size'], p['sample_rate_hz'])
        if not p['sample_rate_hz'] > 0:
            raise SourceError('hardware back ends need sample_rate_hz > 0')
        if p['backend'] == 'nidaqmx':
            return NidaqmxSource(self.channels, p['sample_rate_hz'], p['block_size'])
        return SoundCardSource(self.channels, p['sample_rate_hz'], p['block_size'], p['device'])

    def _publish(self, block: np.ndarray) -> None:
        stamp = self.t0_ns + round(self.index * 1e9 / self.fs)
        # A DAQ cannot wait long (its own buffer fills): a block that no subscriber can take
        # within DAQ_PATIENCE_S is dropped, counted and reported, and the stream goes on.
        self.publish_paced(
            self.frames_pub,
            frames_message(block, self.names, stamp, self.params['frame_id']),
            f'block at {stamp} ns',
            DAQ_PATIENCE_S,
        )
        self.index += block.shape[0]

    def _tick(self) -> None:
        now = time.monotonic()
        p = self.params
        if self._start is None:
            want = p['wait_for_subscribers']
            if want and self.frames_pub.get_subscription_count() < want:
                self._wait_since = self._wait_since or now
                if now - self._wait_since < 30.0:
                    return
            self._start = now
            self.t0_ns = self.get_clock().now().nanoseconds
        due = (now - self._start) * p['rate_factor'] * self.fs
        for _ in range(8):
            if self.index > due:
                return
            block = next(self._blocks, None)
            if block is None:
                if not p['loop']:
                    raise NodeFinishedError(f'published {self.index} samples of {p["file"]}')
                self._blocks = self.source.blocks()
                block = next(self._blocks)
            self._publish(block)  # the file's last block may be shorter: width says so

    def _acquire(self) -> None:
        self.t0_ns = self.get_clock().now().nanoseconds
        while not self._stop.is_set():
            try:
                self._publish(next(self._blocks))
            except StopIteration:  # closed under us: the node is going
                return
            except Exception as exc:  # a device that stops is reported, the node stays up
                self.report_error(f'acquisition failed: {exc}', 'acquisition error')
                # A generator that raised is finished: go on with a fresh one (live data).
                self._blocks = self.source.blocks()
                time.sleep(1.0)

    def destroy_node(self) -> None:
        """Stop the acquisition before the node goes."""
        # A node whose construction failed (no device) is destroyed too: check what exists.
        if hasattr(self, '_stop'):
            self._stop.set()
        if hasattr(self, 'source'):
            self.source.close()  # a file reader may hold its file open (TDMS)
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Run the daq node (console script)."""
    return run_node(DaqNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
