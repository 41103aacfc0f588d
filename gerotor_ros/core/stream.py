"""The DAQ stream description carried on ``daq/info`` (JSON) and its validation."""

from __future__ import annotations

import json
import math
import re
from dataclasses import asdict, dataclass, field
from typing import Any, Protocol

from gerotor_ros.core.errors import SignalError

SOURCES = ('sim', 'nidaqmx', 'sounddevice', 'file')
"""Allowed values of :attr:`StreamInfo.source`."""

SAMPLE_RATE_RANGE_HZ = (100.0, 1e7)
"""Sample rates a DAQ stream may have: below, no monitor has a frame; above, no DAQ."""

MAX_BLOCK_SIZE = 1 << 20
"""Largest block a stream may announce (samples)."""

CHANNEL_NAME = re.compile(r'[A-Za-z][A-Za-z0-9_]{0,62}')
"""A channel name becomes a topic name token (``band_rms/<channel>``): letters, digits,
underscores, starting with a letter."""


def check_channel_name(name: str) -> None:
    """Raise :class:`SignalError` unless ``name`` can be a channel (and topic) name."""
    if not isinstance(name, str) or not CHANNEL_NAME.fullmatch(name):
        raise SignalError(
            f'channel name {name!r} is not valid: use letters, digits and underscores, '
            'starting with a letter (it becomes part of topic names)'
        )


class Stamp(Protocol):
    """A message time: ``builtin_interfaces/Time`` live, or the same read from a bag."""

    @property
    def sec(self) -> int: ...

    @property
    def nanosec(self) -> int: ...


def stamp_to_ns(stamp: Stamp) -> int:
    """Return a message stamp (``sec`` s + ``nanosec`` ns) as integer nanoseconds.

    Only reads the two attributes: rclpy messages and the ones rosbags deserialises both
    have them, and this module stays free of ROS.
    """
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


@dataclass(frozen=True)
class ChannelInfo:
    """One DAQ channel: name (``accel_x``, ``mic``, ``tach``, ...), unit, sensitivity."""

    name: str
    unit: str
    sensitivity: float | None = None
    sensitivity_unit: str | None = None


@dataclass(frozen=True)
class StreamInfo:
    """Description of a ``daq/frames`` stream.

    Attributes
    ----------
    sample_rate_hz : float
        Sample rate of every channel, Hz.
    block_size : int
        Samples per published block.
    channels : tuple of ChannelInfo
        Channels in the column order of each block.
    source : str
        One of :data:`SOURCES`.
    extra : dict
        Everything else the source reports (model parameters and operating point for
        ``sim``, device names for hardware), passed through untouched.
    """

    sample_rate_hz: float
    block_size: int
    channels: tuple[ChannelInfo, ...]
    source: str
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def channel_names(self) -> list[str]:
        """Return the channel names in column order."""
        return [c.name for c in self.channels]

    def to_json(self) -> str:
        """Return the JSON text published on ``daq/info``."""
        document: dict[str, Any] = dict(self.extra)
        document.update(
            sample_rate_hz=self.sample_rate_hz,
            block_size=self.block_size,
            channels=[
                {k: v for k, v in asdict(c).items() if v is not None} for c in self.channels
            ],
            source=self.source,
        )
        return json.dumps(document, sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> StreamInfo:
        """Parse and validate ``daq/info`` JSON.

        Raises
        ------
        SignalError
            Naming the missing or invalid field.
        """
        try:
            document = json.loads(text)
        except json.JSONDecodeError as exc:
            raise SignalError(f'daq/info is not valid JSON: {exc}') from None
        if not isinstance(document, dict):
            raise SignalError('daq/info must be a JSON object')
        missing = [
            k for k in ('sample_rate_hz', 'block_size', 'channels', 'source') if k not in document
        ]
        if missing:
            raise SignalError(f'daq/info lacks {", ".join(missing)}')
        fs = document.pop('sample_rate_hz')
        low, high = SAMPLE_RATE_RANGE_HZ
        if (
            isinstance(fs, bool)
            or not isinstance(fs, (int, float))
            or not math.isfinite(fs)
            or not low <= fs <= high
        ):
            raise SignalError(
                f'daq/info sample_rate_hz must be a number in [{low:g}, {high:g}] Hz, got {fs!r}'
            )
        block = document.pop('block_size')
        if (
            isinstance(block, bool)
            or not isinstance(block, int)
            or not 0 < block <= MAX_BLOCK_SIZE
        ):
            raise SignalError(
                f'daq/info block_size must be an integer in [1, {MAX_BLOCK_SIZE}], got {block!r}'
            )
        raw_channels = document.pop('channels')
        if not isinstance(raw_channels, list) or not raw_channels:
            raise SignalError('daq/info channels must be a non-empty list')
        channels = []
        for entry in raw_channels:
            if not isinstance(entry, dict) or 'name' not in entry or 'unit' not in entry:
                raise SignalError(f'daq/info channel entry needs name and unit, got {entry!r}')
            check_channel_name(entry['name'])
            channels.append(
                ChannelInfo(
                    str(entry['name']),
                    str(entry['unit']),
                    entry.get('sensitivity'),
                    entry.get('sensitivity_unit'),
                )
            )
        names = [c.name for c in channels]
        if len(set(names)) != len(names):
            raise SignalError(f'daq/info channel names repeat: {names}')
        source = document.pop('source')
        if source not in SOURCES:
            raise SignalError(f'daq/info source {source!r} is not one of {", ".join(SOURCES)}')
        return cls(float(fs), block, tuple(channels), source, document)
