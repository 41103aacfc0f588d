"""``band_rms`` node: overall and band RMS and the A-weighted level of every DAQ channel.

Subscribes ``daq/info`` and ``daq/frames``; publishes one ``sensor_msgs/JointState`` per
channel on ``band_rms/<channel>`` (names = value names with units, positions = values,
stamp = time of the analysis frame's first sample) and its status on ``/diagnostics``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray
from sensor_msgs.msg import JointState

from gerotor_ros.core.errors import SignalError
from gerotor_ros.core.params import split_list
from gerotor_ros.core.signal.bands import Band, BandLevels, BandRmsTracker
from gerotor_ros.core.stream import StreamInfo
from gerotor_ros.ros import qos
from gerotor_ros.ros.frames import ns_to_stamp
from gerotor_ros.ros.node import GerotorNode, run_node
from gerotor_ros.ros.stream_input import StreamInput
from gerotor_ros.specs import BAND_RMS_SPECS

SPECS = BAND_RMS_SPECS


def value_names(bands: Sequence[Band], unit: str, a_weighted: bool) -> list[str]:
    """Return the JointState names of one channel, units in the names (``rms2_m_s2``)."""
    suffix = {'m/s^2': 'm_s2', 'Pa': 'pa', 'V': 'v'}.get(unit, unit.replace('/', '_'))
    names = [f'rms_overall_{suffix}'] + [f'{b.name}_{suffix}' for b in bands]
    return names + (['dba'] if a_weighted else [])


class BandRmsNode(GerotorNode):
    """Adapter: daq/frames -> :class:`BandRmsTracker` per channel group -> JointState."""

    SPECS = SPECS

    def __init__(self) -> None:
        super().__init__('band_rms')
        self.bands = self._bands(self.params)
        # Channels analysed together: one tracker for the A-weighted ones, one for the rest
        # (one FFT call per frame for all columns instead of one per channel).
        self.groups: list[tuple[BandRmsTracker, list[str], list[int]]] = []
        self.publishers_: dict[str, Any] = {}
        self.names: dict[str, list[str]] = {}  # JointState names per channel, fixed per stream
        self.frames_published = 0
        self.input = StreamInput(self, self._on_info, self._on_block, self._on_gap)

    @staticmethod
    def _bands(params: dict[str, Any]) -> list[Band]:
        split = params['band_split_hz']
        bands = [Band('rms1', 0.0, split), Band('rms2', split, float('inf'))]
        for low, high in split_list(params['extra_bands_hz'], 2, 'extra_bands_hz'):
            bands.append(Band(f'band_{low:g}_{high:g}', low, high))
        return bands

    def _on_info(self, info: StreamInfo) -> None:
        fs = info.sample_rate_hz
        frame = max(2, round(self.params['frame_duration_s'] * fs))
        hop = min(frame, max(1, round(self.params['update_period_s'] * fs)))
        self.groups = []
        analysed = []
        for weighted in (False, True):
            members = [
                (column, channel)
                for column, channel in enumerate(info.channels)
                if channel.name not in self.params['exclude_channels']
                and (channel.name in self.params['a_weighted_channels']) == weighted
            ]
            if not members:
                continue
            tracker = BandRmsTracker(
                fs, len(members), frame, hop, self.bands,
                window=self.params['window'], a_weighted=weighted,
            )  # fmt: skip
            self.groups.append((tracker, [c.name for _, c in members], [i for i, _ in members]))
            for _, channel in members:
                analysed.append(channel.name)
                self.names[channel.name] = value_names(self.bands, channel.unit, weighted)
                if channel.name not in self.publishers_:
                    self.publishers_[channel.name] = self.create_publisher(
                        JointState, f'band_rms/{channel.name}', qos.STREAM
                    )
        analysed.sort(key=info.channel_names.index)
        self.get_logger().info(
            f'analysing {analysed} at {fs:g} Hz, frame {frame} / hop {hop} samples'
        )

    def _on_gap(self, missing: int) -> None:
        self.report_error(f'gap of {missing} samples in daq/frames; framing restarts', 'gap')
        for tracker, _, _ in self.groups:
            tracker.skip(missing)

    def _on_block(self, index: int, block: NDArray[np.float32]) -> None:
        for tracker, names, columns in self.groups:
            try:
                results = tracker.update(block[:, columns])
            except SignalError as exc:
                self.report_error(f'{", ".join(names)}: {exc}')
                continue
            for levels in results:
                for k, name in enumerate(names):
                    self._publish(name, levels, k)

    def _publish(self, channel: str, levels: BandLevels, column: int) -> None:
        msg = JointState()
        msg.header.stamp = ns_to_stamp(self.input.index_to_ns(levels.start_index))
        msg.header.frame_id = channel
        msg.name = self.names[channel]
        msg.position = [float(v[column]) for v in levels.values.values()]
        self.publishers_[channel].publish(msg)
        self.frames_published += 1

    def node_status(self) -> tuple[str, str, dict[str, Any]]:
        level, message, values = super().node_status()
        if self.input.info is None:
            return 'STALE', 'waiting for daq/info', values
        values.update(blocks=self.input.blocks, gaps=self.input.gaps, frames=self.frames_published)
        return level, message, values


def main(args: list[str] | None = None) -> int:
    """Run the band_rms node (console script)."""
    return run_node(BandRmsNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
