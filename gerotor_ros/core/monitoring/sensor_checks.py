"""Sensor checks of industrial condition monitors: flat, clipped, spiky or impossible channels.

A :class:`SensorCheck` judges each DAQ block of one channel (peak-to-peak against the
channel's typical one, samples at the block extremes, single-sample spikes no band-limited
vibration makes, levels no sensor can read) and turns the bad blocks into a sensor fault of
that channel, named ``gerotor/sensor/<channel>``.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from gerotor_ros.core.monitoring.alarms import Level

SENSOR_STATUS_PREFIX = 'gerotor/sensor/'
"""Status names of the sensor checks start with this; the channel name follows."""


def sensor_status_name(channel: str) -> str:
    """Return the status (and alert) name of ``channel``'s sensor check."""
    return SENSOR_STATUS_PREFIX + channel


def sensor_channel(name: str) -> str | None:
    """Return the channel of a sensor-check status ``name``, or None for another status."""
    return name[len(SENSOR_STATUS_PREFIX) :] if name.startswith(SENSOR_STATUS_PREFIX) else None


SPIKE_WINDOW_BLOCKS = 20
"""Blocks over which spiky blocks are counted (a single interference pulse is no fault)."""

SPIKE_SIGMAS = 6.0
"""Standard deviations from the block's mean beyond which a sample can be a spike."""

SPIKE_RATIO = 4.0
"""A spike is this many times further from the median than each of its neighbours."""

SPIKE_NEIGHBOURS = 3
"""Neighbours on each side that a spike is compared with."""


@dataclass
class SensorCheck:
    """Sensor fault detection of one channel from per-block statistics (any sensor gain).

    A block is bad when it is flat (peak-to-peak below ``flat_threshold``, or below
    ``flat_ratio`` times the channel's typical peak-to-peak: a cable off leaves only the
    converter's noise), clipped (more than ``clip_fraction`` of its samples at or beyond
    ``clip_level``, or more than ``stuck_fraction`` of its samples exactly at the block's
    extreme values: flat tops at whatever level the clipping happened), physically
    impossible (a peak above ``max_level``: a wrong unit or sensitivity), or spiky: at least
    ``spike_blocks`` of the last SPIKE_WINDOW_BLOCKS blocks held a spike (see
    :func:`block_sensor_stats`: a sample that no band-limited vibration can make).

    Parameters
    ----------
    name : str
        Channel name.
    flat_threshold : float
        Absolute peak-to-peak (channel units) below which a block is flat.
    clip_level : float
        Absolute value at or above which a sample counts as clipped.
    clip_fraction : float
        Fraction of clipped samples in a block that makes it bad.
    blocks_to_fault : int
        Consecutive bad blocks before the channel is declared faulty.
    flat_ratio : float
        Peak-to-peak relative to the channel's typical one below which a block is flat.
    stuck_fraction : float
        Fraction of samples at the block's maximum or minimum that means flat tops.
    max_level : float
        Largest physically possible absolute value (channel units).
    spike_blocks : int
        Blocks with spikes among the last SPIKE_WINDOW_BLOCKS that make the sensor spiky
        (0 = no spike check).
    """

    name: str
    flat_threshold: float = 1e-6
    clip_level: float = 1e9
    clip_fraction: float = 1e-3
    blocks_to_fault: int = 3
    flat_ratio: float = 1e-3
    stuck_fraction: float = 0.02
    max_level: float = math.inf
    spike_blocks: int = 4
    bad_blocks: int = 0
    reason: str = ''
    typical_ptp: float = math.nan
    _spiky: deque[bool] = field(default_factory=lambda: deque(maxlen=SPIKE_WINDOW_BLOCKS))

    def update(self, block: NDArray[np.floating]) -> Level:
        """Return ERROR once ``blocks_to_fault`` bad blocks in a row were seen, else OK."""
        x = np.asarray(block, dtype=np.float64).reshape(1, -1, 1)
        stats = block_sensor_stats(x, self.clip_level)
        return self.update_stats(*(float(s[0, 0]) for s in stats))

    def update_stats(
        self,
        peak_to_peak: float,
        clipped: float,
        stuck: float = 0.0,
        peak: float = 0.0,
        spikes: float = 0.0,
    ) -> Level:
        """As :meth:`update`, from a block's statistics (see :func:`block_sensor_stats`)."""
        typical = self.typical_ptp
        self._spiky.append(spikes > 0)
        spiky_blocks = sum(self._spiky)
        if peak_to_peak < self.flat_threshold or peak_to_peak < self.flat_ratio * typical:
            self.bad_blocks += 1
            self.reason = f'flat line (peak-to-peak {peak_to_peak:.3g}, typical {typical:.3g})'
        elif peak > self.max_level:
            self.bad_blocks += 1
            self.reason = (
                f'physically impossible level (peak {peak:.3g} > {self.max_level:g}): '
                'check the unit and sensitivity'
            )
        elif clipped > self.clip_fraction:
            self.bad_blocks += 1
            self.reason = f'clipping ({100 * clipped:.2g} % of samples at +-{self.clip_level:g})'
        elif stuck > self.stuck_fraction:
            self.bad_blocks += 1
            self.reason = f'clipping (flat tops: {100 * stuck:.2g} % of samples at the extremes)'
        elif self.spike_blocks > 0 and spiky_blocks >= self.spike_blocks:
            self.bad_blocks += 1
            self.reason = (
                f'spikes (single samples beyond the band-limited signal in {spiky_blocks} of '
                f'the last {len(self._spiky)} blocks: interference or a loose connector)'
            )
        else:
            self.bad_blocks = 0
            self.reason = ''
            # The typical level follows good blocks only (slowly: a run-up is not a fault).
            if math.isfinite(typical):
                self.typical_ptp = typical + 0.05 * (peak_to_peak - typical)
            else:
                self.typical_ptp = peak_to_peak
        return Level.ERROR if self.bad_blocks >= self.blocks_to_fault else Level.OK

    def mark_bad(self, reason: str) -> Level:
        """Count a block that could not be checked (NaN/inf samples) as bad."""
        self.bad_blocks += 1
        self.reason = reason
        return Level.ERROR if self.bad_blocks >= self.blocks_to_fault else Level.OK


def block_sensor_stats(
    blocks: NDArray[np.floating], clip_level: float
) -> tuple[
    NDArray[np.float64],
    NDArray[np.float64],
    NDArray[np.float64],
    NDArray[np.float64],
    NDArray[np.float64],
]:
    """Return per block and column of ``blocks`` (B, n, channels) the sensor statistics.

    Returns
    -------
    ptp, clipped, stuck, peak, spikes : ndarray, shape (B, channels)
        Peak-to-peak; fraction of samples with ``|x| >= clip_level``; fraction of samples
        exactly at the block's maximum or minimum (flat tops; 2/n for a normal signal);
        largest absolute value; samples that are spikes. A spike is what no vibration seen
        through a sensor makes: one sample, away from the block's mean by more than
        SPIKE_SIGMAS standard deviations (from the mean absolute deviation), and by more
        than SPIKE_RATIO times each of its SPIKE_NEIGHBOURS neighbours on either side (a
        housing ringing, even at a quarter of the sample rate, has neighbours as large as
        its peak). An empty block reads as flat.
    """
    x = np.asarray(blocks)
    b, n, c = x.shape
    if n == 0:
        zero = np.zeros((b, c))
        return zero, zero, zero, zero, zero
    high = x.max(axis=1)
    low = x.min(axis=1)
    ptp = np.asarray(high - low, dtype=np.float64)
    clipped = np.count_nonzero(np.abs(x) >= clip_level, axis=1) / n
    at_extreme = np.count_nonzero(x == high[:, None, :], axis=1) + np.count_nonzero(
        x == low[:, None, :], axis=1
    )
    peak = np.maximum(np.abs(high), np.abs(low)).astype(np.float64)
    spikes = np.zeros((b, c))
    if n >= 2 * SPIKE_NEIGHBOURS + 1:
        # Candidates first (far from the block's level: almost never), then their
        # neighbours. The spread is the mean absolute deviation (x 1.2533 for a Gaussian):
        # a few spikes among a block's samples hardly move it.
        xf = x.astype(np.float64)
        deviation = np.abs(xf - xf.mean(axis=1, keepdims=True))
        scale = 1.2533 * deviation.mean(axis=1)
        w = SPIKE_NEIGHBOURS
        blk, idx, col = np.nonzero(deviation > SPIKE_SIGMAS * scale[:, None, :])
        inside = (idx >= w) & (idx < n - w)
        blk, idx, col = blk[inside], idx[inside], col[inside]
        if idx.size:
            offsets = np.array([k for k in range(-w, w + 1) if k != 0])
            neighbours = deviation[blk[:, None], idx[:, None] + offsets, col[:, None]].max(axis=1)
            isolated = deviation[blk, idx, col] > SPIKE_RATIO * neighbours
            np.add.at(spikes, (blk[isolated], col[isolated]), 1.0)
    return (
        ptp,
        np.asarray(clipped, dtype=np.float64),
        np.asarray(at_extreme / n, dtype=np.float64),
        peak,
        spikes,
    )
