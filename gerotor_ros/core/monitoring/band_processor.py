"""The band_rms monitor's processing: overall, band and A-weighted levels per channel.

The only owner of ``rms_overall``, ``rms1``, ``rms2``, ``band_*`` and ``dba``. The
``band_rms`` node wraps one; the offline replay runs the same on a bag (see
:mod:`gerotor_ros.core.monitoring` for how the processors take sequenced blocks).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gerotor_ros.core.monitoring.config import BandSettings
from gerotor_ros.core.monitoring.sequencer import Gap
from gerotor_ros.core.params import split_list
from gerotor_ros.core.signal.bands import Band, BandRmsTracker
from gerotor_ros.core.stream import StreamInfo

Params = Mapping[str, Any]


def band_list(params: Params | BandSettings) -> list[Band]:
    """Return the bands of validated ``band_rms`` parameters (rms1, rms2, extra bands)."""
    settings = BandSettings.of(params)
    split = settings.band_split_hz
    bands = [Band('rms1', 0.0, split), Band('rms2', split, math.inf)]
    for low, high in split_list(list(settings.extra_bands_hz), 2, 'extra_bands_hz'):
        bands.append(Band(f'band_{low:g}_{high:g}', low, high))
    return bands


UNIT_SUFFIXES = {'m/s^2': 'm_s2', 'Pa': 'pa', 'V': 'v'}


def unit_suffix(unit: str) -> str:
    """Return the suffix a unit gives value names (``m/s^2`` -> ``m_s2``)."""
    return UNIT_SUFFIXES.get(unit, unit.replace('/', '_'))


@dataclass(frozen=True)
class BandOutput:
    """Band levels of one channel's frame starting at stream sample ``start_index``.

    ``values`` are keyed ``rms_overall``, ``rms1``, ``rms2``, ``band_<lo>_<hi>`` (channel
    units) and ``dba``; :meth:`BandProcessor.topic_names` gives the published names.
    """

    channel: str
    start_index: int
    values: dict[str, float]


class BandProcessor:
    """Overall and band RMS, and the A-weighted level, of every analysed channel.

    Channels are analysed in two groups (A-weighted or not), one FFT call per frame each.

    Parameters
    ----------
    params : mapping or settings
        Validated ``band_rms`` parameters.
    info : StreamInfo
        The segment's stream description.
    channels : sequence of str, optional
        Analyse only these (a part of a parallel replay).
    """

    def __init__(
        self,
        params: Params | BandSettings,
        info: StreamInfo,
        channels: Sequence[str] | None = None,
    ) -> None:
        settings = BandSettings.of(params)
        fs = info.sample_rate_hz
        self.frame = max(2, round(settings.frame_duration_s * fs))
        self.hop = min(self.frame, max(1, round(settings.update_period_s * fs)))
        self.bands = band_list(settings)
        self.groups: list[tuple[BandRmsTracker, list[str], list[int]]] = []
        self.units = {c.name: c.unit for c in info.channels}
        self._keys: dict[str, list[str]] = {}
        for weighted in (False, True):
            members = [
                (column, channel.name)
                for column, channel in enumerate(info.channels)
                if channel.name not in settings.exclude_channels
                and (channels is None or channel.name in channels)
                and (channel.name in settings.a_weighted_channels) == weighted
            ]
            if not members:
                continue
            tracker = BandRmsTracker(
                fs, len(members), self.frame, self.hop, self.bands,
                window=settings.window, a_weighted=weighted,
            )  # fmt: skip
            self.groups.append((tracker, [n for _, n in members], [i for i, _ in members]))
            keys = ['rms_overall', *(b.name for b in self.bands), *(['dba'] if weighted else [])]
            for _, name in members:
                self._keys[name] = keys
        self.channels = [n for n in info.channel_names if n in self._keys]
        self._invalid_spans: dict[str, list[tuple[int, int]]] = {}

    def topic_names(self, channel: str) -> list[str]:
        """Return the published value names of ``channel``, units in the names."""
        suffix = unit_suffix(self.units[channel])
        return [k if k == 'dba' else f'{k}_{suffix}' for k in self._keys[channel]]

    def gap(self, gap: Gap) -> None:
        """Handle a gap of ``gap.missing`` samples: framing restarts after it."""
        for tracker, _, _ in self.groups:
            tracker.skip(gap.missing)

    def add_block(
        self, index: int, data: NDArray[np.floating], invalid: Sequence[str] = ()
    ) -> list[BandOutput]:
        """Process samples (n, channels) starting at stream sample ``index``.

        ``invalid`` channels had NaN/inf samples in this block (zeros in ``data``): their
        frames that overlap it are not output. Every column is analysed on its own, so the
        other channels' values do not change.

        Raises
        ------
        gerotor_ros.core.errors.SignalError
            If a group's block cannot be processed (that group's block is dropped).
        """
        for name in invalid:
            self._invalid_spans.setdefault(name, []).append((index, index + data.shape[0]))
        out: list[BandOutput] = []
        for tracker, names, columns in self.groups:
            for levels in tracker.update(data[:, columns]):
                for k, name in enumerate(names):
                    if self._overlaps_invalid(name, levels.start_index):
                        continue
                    values = {
                        key: float(v[k])
                        for key, v in zip(self._keys[name], levels.values.values())
                    }
                    out.append(BandOutput(name, levels.start_index, values))
        return out

    def _overlaps_invalid(self, name: str, start: int) -> bool:
        spans = self._invalid_spans.get(name)
        if not spans:
            return False
        # Spans that end before this frame cannot touch a later one either (frames advance).
        spans[:] = [(a, b) for a, b in spans if b > start]
        return any(a < start + self.frame for a, _ in spans)
