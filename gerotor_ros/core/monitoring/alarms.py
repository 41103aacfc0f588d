"""Alarm logic of industrial condition monitors, independent of ROS.

A :class:`AlarmRule` turns a stream of (time, indicator value, speed) into levels OK, WARN
(alert), ERROR (danger) with hysteresis, enter and leave delays, speed gating, optional latching
and optional per-speed baseline learning. A :class:`SensorCheck` flags flat-lined, clipped or
missing channels. Time is always an argument (data time from stamps), never the wall clock.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np
from numpy.typing import NDArray

from gerotor_ros.core.errors import ParameterError


class Level(IntEnum):
    """Alarm levels, numbered as diagnostic_msgs/DiagnosticStatus."""

    OK = 0
    WARN = 1
    ERROR = 2
    STALE = 3


def level_name(level: bytes | int) -> str:
    """Return OK/WARN/ERROR/STALE of a level number (rclpy's DiagnosticStatus gives ``bytes``).

    A number outside the levels is returned as text.
    """
    value = level[0] if isinstance(level, (bytes, bytearray)) else int(level)
    try:
        return Level(value).name
    except ValueError:
        return str(value)


@dataclass(frozen=True)
class RuleConfig:
    """Settings of one alarm rule.

    Attributes
    ----------
    name : str
        Status name (``gerotor/cavitation``).
    indicator : str
        Feature the rule watches (``envelope_pump_line``, ``kurtosis``, ...).
    unit : str
        Unit of the indicator, used in the reported keys (``m_s2``, ``''``).
    alert, danger : float
        Thresholds of WARN and ERROR (indicator units, or ratios to the baseline when
        baseline learning is on).
    hysteresis : float
        A level is left only when the value falls below threshold * (1 - hysteresis).
    enter_delay_s, leave_delay_s : float
        How long a higher (lower) level must persist before it is entered (left).
    min_speed_rpm, max_speed_rpm : float
        The rule is active only inside this input-speed range; outside it is gated (OK).
    latch : bool
        Alarms stay until acknowledged.
    enabled : bool
        A disabled rule judges nothing and stays OK (gated), its value still reported.
    baseline_s : float
        If > 0, learn the indicator's mean per speed bin during the first ``baseline_s`` of data
        and judge the value as a ratio to it.
    baseline_bin_rpm : float
        Width of the speed bins of the baseline.
    baseline_alert, baseline_danger : float
        With a reference learned from healthy recordings (:meth:`AlarmRule.load_reference`),
        WARN and ERROR thresholds as ratios to the healthy level of the speed bin.
    """

    name: str
    indicator: str
    unit: str
    alert: float
    danger: float
    hysteresis: float = 0.2
    enter_delay_s: float = 0.6
    leave_delay_s: float = 2.0
    min_speed_rpm: float = 0.0
    max_speed_rpm: float = 1e5
    latch: bool = False
    enabled: bool = True
    baseline_s: float = 0.0
    baseline_bin_rpm: float = 100.0
    baseline_alert: float = 2.0
    baseline_danger: float = 4.0

    def __post_init__(self) -> None:
        if not 0 < self.alert < self.danger:
            raise ParameterError(
                f'{self.name}: thresholds need 0 < alert ({self.alert}) < danger ({self.danger})'
            )
        if not 0 < self.baseline_alert < self.baseline_danger:
            raise ParameterError(
                f'{self.name}: baseline thresholds need 0 < baseline_alert '
                f'({self.baseline_alert}) < baseline_danger ({self.baseline_danger})'
            )
        if not 0 <= self.hysteresis < 1:
            raise ParameterError(
                f'{self.name}: hysteresis must be in [0, 1), got {self.hysteresis}'
            )
        if self.enter_delay_s < 0 or self.leave_delay_s < 0:
            raise ParameterError(f'{self.name}: delays must be >= 0 s')
        if not self.min_speed_rpm < self.max_speed_rpm:
            raise ParameterError(f'{self.name}: speed range is empty')


@dataclass(frozen=True)
class Transition:
    """A change of level at data time ``time_s``."""

    name: str
    level: Level
    previous: Level
    time_s: float
    value: float
    message: str


@dataclass
class AlarmRule:
    """State machine of one rule; feed it with :meth:`update`."""

    config: RuleConfig
    level: Level = Level.OK
    value: float = math.nan
    judged: float = math.nan
    gated: bool = True
    _since: float = math.nan
    _above_since: dict[Level, float] = field(default_factory=dict)
    _below_since: float = math.nan
    _baseline: dict[int, list[float]] = field(default_factory=dict)
    _learn_until: float | None = None
    _last_t: float = -math.inf
    _reference: dict[int, float] | None = None
    relative: bool = False
    """Whether the last judged value was a ratio to the baseline (False: absolute)."""
    baseline_frames: list[int] = field(default_factory=lambda: [0, 0])
    """Frames judged against the reference file: [as ratios, absolute (speed not covered)]."""

    def load_reference(self, levels: dict[int, float]) -> None:
        """Judge against healthy levels per speed bin (``int(rpm // baseline_bin_rpm)``).

        The value is then divided by the level of its speed bin (or of a neighbouring bin)
        and compared with ``baseline_alert`` / ``baseline_danger``; at a speed far from every
        learned bin the absolute ``alert`` / ``danger`` apply (a baseline never switches
        detection off), counted in :attr:`baseline_frames`.
        """
        self._reference = {k: v for k, v in levels.items() if v > 0 and math.isfinite(v)}

    def relearn(self) -> None:
        """Forget the baseline and learn again from the next value on."""
        self._baseline.clear()
        self._learn_until = None

    def acknowledge(self) -> Transition | None:
        """Reset a latched alarm to the level the value now justifies (immediately)."""
        target = self._raw_level(self.judged) if not self.gated else Level.OK
        if target != self.level:
            return self._set(
                target, self._since if math.isfinite(self._since) else 0.0, 'acknowledged'
            )
        return None

    @property
    def learning(self) -> bool:
        """Return True while the baseline is being learned."""
        if self.config.baseline_s <= 0:
            return False
        return self._learn_until is None or self._last_t <= self._learn_until

    @property
    def thresholds(self) -> tuple[float, float]:
        """Return the (alert, danger) thresholds in force (ratios with a reference)."""
        c = self.config
        if self._reference is not None and self.relative:
            return c.baseline_alert, c.baseline_danger
        return c.alert, c.danger

    def _raw_level(self, value: float) -> Level:
        c = self.config
        if not math.isfinite(value):
            return Level.OK
        alert, danger = self.thresholds
        keep = 1 - c.hysteresis
        if value >= danger or (self.level == Level.ERROR and value >= danger * keep):
            return Level.ERROR
        if value >= alert or (self.level >= Level.WARN and value >= alert * keep):
            return Level.WARN
        return Level.OK

    def _judge(self, t: float, value: float, speed: float) -> float:
        c = self.config
        if self._reference is not None:
            if not math.isfinite(speed):
                return math.nan
            key = int(speed // c.baseline_bin_rpm)
            for k in (key, key - 1, key + 1):
                if k in self._reference:
                    self.relative = True
                    self.baseline_frames[0] += 1
                    return value / self._reference[k]
            # A speed the healthy recordings never ran at: the absolute thresholds.
            self.relative = False
            self.baseline_frames[1] += 1
            return value
        if c.baseline_s <= 0:
            return value
        key = int(speed // c.baseline_bin_rpm) if math.isfinite(speed) else -1
        if self._learn_until is None:
            self._learn_until = t + c.baseline_s
        if t <= self._learn_until:
            self._baseline.setdefault(key, []).append(value)
            return math.nan  # nothing is judged while learning
        ref = self._baseline.get(key)
        if not ref:
            return math.nan  # a speed never seen while learning cannot be judged
        mean = float(np.mean(ref))
        return value / mean if mean > 0 else math.nan

    def update(self, t: float, value: float, speed_rpm: float) -> Transition | None:
        """Add one indicator value at data time ``t`` (s) and speed; return a level change."""
        c = self.config
        self.value = value
        self._last_t = t
        self.gated = not (
            c.enabled
            and math.isfinite(speed_rpm)
            and c.min_speed_rpm <= speed_rpm <= c.max_speed_rpm
        )
        judgeable = not self.gated and math.isfinite(value)
        self.judged = self._judge(t, value, speed_rpm) if judgeable else math.nan
        if not self.gated and not math.isfinite(self.judged):
            # No evidence either way (a frame too short for the indicator, a speed with no
            # baseline): a rise must start again, the level in force stays.
            self._above_since = {k: v for k, v in self._above_since.items() if k <= self.level}
            return None
        target = Level.OK if self.gated else self._raw_level(self.judged)
        if c.latch and target < self.level:
            target = self.level
        # Each level has its own clock, as in industrial monitors: a value that swings
        # between the alert and the danger level is above the alert level all along.
        for level in (Level.WARN, Level.ERROR):
            if target >= level:
                self._above_since.setdefault(level, t)
            else:
                self._above_since.pop(level, None)
        rising = [
            level
            for level, since in self._above_since.items()
            if level > self.level and t - since >= c.enter_delay_s
        ]
        if rising:
            self._below_since = math.nan
            return self._set(max(rising), t, self._describe())
        if target >= self.level:
            self._below_since = math.nan
            return None
        if not math.isfinite(self._below_since):
            self._below_since = t
        if t - self._below_since >= c.leave_delay_s:
            return self._set(target, t, self._describe())
        return None

    def _describe(self) -> str:
        c = self.config
        if self.gated:
            if not c.enabled:
                return 'disabled (enabled: false)'
            return f'gated: speed outside [{c.min_speed_rpm:g}, {c.max_speed_rpm:g}] rpm'
        ref = ' x baseline' if c.baseline_s > 0 or self.relative else ''
        alert, danger = self.thresholds
        return f'{c.indicator} {self.judged:.4g}{ref} (alert {alert:g}, danger {danger:g})'

    def _set(self, level: Level, t: float, message: str) -> Transition:
        previous = self.level
        self.level = level
        self._since = t
        self._below_since = math.nan
        return Transition(self.config.name, level, previous, t, self.value, message)

    def status_values(self) -> dict[str, float | str]:
        """Return the KeyValues of the status: value, thresholds (units in the keys)."""
        c = self.config
        suffix = f'_{c.unit}' if c.unit else ''
        alert, danger = self.thresholds
        if self._reference is not None:
            suffix = '_ratio'
        return {
            f'{c.indicator}{suffix}': self.value,
            f'alert{suffix}': alert,
            f'danger{suffix}': danger,
            'gated': 'true' if self.gated else 'false',
            'latched': 'true' if c.latch else 'false',
        }

    def message(self) -> str:
        """Return the current status message."""
        return 'learning baseline' if self.learning else self._describe()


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
