"""Channel maps: which column of a source is which channel, in which unit, how calibrated.

The ``channel_map`` syntax of the ``daq`` node and ``gerotor bag import`` is one entry per
channel, ``name:unit:source[:scale[:sensitivity_mv]]``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from gerotor_ros.core.errors import GerotorError
from gerotor_ros.core.stream import ChannelInfo, StreamInfo, check_channel_name
from gerotor_ros.sources.base import FloatArray
from gerotor_ros.sources.errors import SourceError


@dataclass(frozen=True)
class ChannelSpec:
    """One channel of a source: where it comes from and how to calibrate it.

    Attributes
    ----------
    name : str
        Published channel name (``accel_x``, ``mic``, ``tach``, ...).
    unit : str
        Unit after calibration (``m/s^2``, ``Pa``, ``V``).
    source : str
        Where it comes from: a column index (WAV, sound card, CSV without header), a CSV
        column name, a TDMS ``group/channel`` path, a MATLAB ``variable[/column]``, or a
        DAQ physical channel (``Dev1/ai0``).
    scale : float
        Multiplier from the raw value to ``unit`` (units per full scale for WAV and sound
        cards, where raw samples are in [-1, 1]; units per volt for DAQ voltages).
    sensitivity_mv : float
        Sensor sensitivity (mV per unit) for IEPE inputs and the channel info; 0 if unknown.
    """

    name: str
    unit: str
    source: str
    scale: float = 1.0
    sensitivity_mv: float = 0.0


def parse_channel_map(entries: Sequence[str]) -> list[ChannelSpec]:
    """Parse ``name:unit:source[:scale[:sensitivity_mv]]`` entries (one per channel).

    Parameters
    ----------
    entries : sequence of str
        One entry per channel; empty ``scale`` or ``sensitivity_mv`` fields mean 1 and 0.

    Returns
    -------
    list of ChannelSpec
        In the order of ``entries``.

    Raises
    ------
    SourceError
        Naming the malformed entry.
    """
    out = []
    for entry in entries:
        parts = entry.split(':')
        if len(parts) < 3:
            raise SourceError(
                f'channel map entry {entry!r}: expected name:unit:source[:scale[:sensitivity_mv]]'
            )
        try:
            scale = float(parts[3]) if len(parts) > 3 and parts[3] else 1.0
            sens = float(parts[4]) if len(parts) > 4 and parts[4] else 0.0
        except ValueError:
            raise SourceError(
                f'channel map entry {entry!r}: scale and sensitivity must be numbers'
            ) from None
        if not (math.isfinite(scale) and scale != 0 and math.isfinite(sens) and sens >= 0):
            raise SourceError(
                f'channel map entry {entry!r}: scale must be a finite number other than 0 '
                f'and sensitivity a finite number >= 0 mV, got {scale!r} and {sens!r}'
            )
        try:
            check_channel_name(parts[0])
        except GerotorError as exc:
            raise SourceError(f'channel map entry {entry!r}: {exc}') from None
        out.append(ChannelSpec(parts[0], parts[1], parts[2], scale, sens))
    names = [c.name for c in out]
    if not out or len(set(names)) != len(names):
        raise SourceError(f'channel map needs distinct channel names, got {names}')
    return out


def stream_info(
    channels: Sequence[ChannelSpec], fs: float, block: int, source: str, **extra: Any
) -> StreamInfo:
    """Return the ``daq/info`` description of a source.

    Parameters
    ----------
    channels : sequence of ChannelSpec
        The published channels.
    fs : float
        Sample rate (Hz).
    block : int
        Samples per block.
    source : str
        Kind of source (``file``, ``nidaqmx``, ``sounddevice``).
    **extra
        Further ``daq/info`` fields (``file``, ``gear_teeth``, ...).
    """
    infos = tuple(
        ChannelInfo(
            c.name, c.unit, c.sensitivity_mv or None, f'mV/{c.unit}' if c.sensitivity_mv else None
        )
        for c in channels
    )
    return StreamInfo(float(fs), int(block), infos, source, dict(extra))


def column_index(spec: ChannelSpec, width: int, what: str) -> int:
    """Return the column that ``spec.source`` numbers, checked against ``width`` columns.

    Raises
    ------
    SourceError
        If the source is not a number or not a column of the ``what`` (``sound file``, ...).
    """
    try:
        index = int(spec.source)
    except ValueError:
        raise SourceError(
            f'channel {spec.name}: {what} channels are numbered, got {spec.source!r}'
        ) from None
    if not 0 <= index < width:
        raise SourceError(
            f'channel {spec.name}: column {index} does not exist ({width} in the {what})'
        )
    return index


def scales(channels: Sequence[ChannelSpec]) -> FloatArray:
    """Return the calibration multipliers of ``channels``: a row to multiply blocks by."""
    return np.array([c.scale for c in channels], dtype=np.float64)
