"""Alarm logic of industrial condition monitors, independent of ROS.

A :class:`AlarmRule` turns a stream of (time, indicator value, speed) into levels OK, WARN
(alert), ERROR (danger) with hysteresis, enter and leave delays, speed gating, optional latching
and optional per-speed baseline learning; the sensor checks are in
:mod:`~gerotor_ros.core.monitoring.sensor_checks`. Time is always an argument (data time from
stamps), never the wall clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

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
