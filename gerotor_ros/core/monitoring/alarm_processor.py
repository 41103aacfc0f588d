"""The detector's processing: alarm rules on one channel's frame features, sensor checks.

The ``detector`` node wraps one; the offline replay runs the same on a bag (see
:mod:`gerotor_ros.core.monitoring` for how the processors take sequenced blocks).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gerotor_ros.core.errors import ParameterError
from gerotor_ros.core.monitoring.alarms import AlarmRule, Level, Transition
from gerotor_ros.core.monitoring.baseline import Baseline, load_baseline
from gerotor_ros.core.monitoring.config import DetectorSettings
from gerotor_ros.core.monitoring.sensor_checks import SensorCheck, block_sensor_stats
from gerotor_ros.core.stream import StreamInfo

Params = Mapping[str, Any]


@dataclass(frozen=True)
class SensorChange:
    """A channel's sensor check changed level (``reason`` says why)."""

    channel: str
    level: Level
    reason: str
    bad_blocks: int


class AlarmProcessor:
    """The alarm rules on one channel's frame features and the per-channel sensor checks.

    Parameters
    ----------
    params : mapping or DetectorSettings
        ``detector`` parameters (validated again).
    info : StreamInfo, optional
        The stream description (see :meth:`set_stream`); the rules need none.
    """

    def __init__(self, params: Params | DetectorSettings, info: StreamInfo | None = None) -> None:
        self.settings = settings = DetectorSettings.of(params)
        self.channel: str = settings.channel
        self.rules = {r: AlarmRule(config) for r, config in settings.rules.items()}
        self.baseline: Baseline | None = None
        if settings.baseline_file:
            self.baseline = baseline = load_baseline(settings.baseline_file)
            if baseline.channel != self.channel:
                raise ParameterError(
                    f'baseline file {settings.baseline_file} was learned on channel '
                    f'{baseline.channel!r}, the detector watches {self.channel!r}'
                )
            for rule in self.rules.values():
                levels = baseline.levels.get(rule.config.indicator)
                if levels is None:
                    raise ParameterError(
                        f'baseline file {settings.baseline_file} has no indicator '
                        f'{rule.config.indicator!r}'
                    )
                if rule.config.baseline_bin_rpm != baseline.bin_rpm:
                    levels = {
                        int(k * baseline.bin_rpm // rule.config.baseline_bin_rpm): v
                        for k, v in levels.items()
                    }
                rule.load_reference(levels)
        self.sensors: dict[str, SensorCheck] = {}
        self.sensor_level: dict[str, Level] = {}
        self._columns: list[int] = []
        self.speed_rpm = math.nan
        self.problems: list[str] = []
        if info is not None:
            self.set_stream(info)

    def set_stream(self, info: StreamInfo) -> None:
        """Check the channels of a (new) stream segment; the rules keep their state."""
        p = self.settings
        self.sensors = {
            c.name: SensorCheck(
                c.name,
                p.flat_threshold,
                p.clip_level,
                blocks_to_fault=p.fault_blocks,
                flat_ratio=p.flat_ratio,
                stuck_fraction=p.stuck_fraction,
                max_level=p.max_level(c.unit),
                spike_blocks=p.spike_blocks,
            )
            for c in info.channels
            if c.name != 'tach'
        }
        self.sensor_level = {n: Level.OK for n in self.sensors}
        self._columns = [info.channel_names.index(n) for n in self.sensors]
        self.problems = []
        if self.channel not in info.channel_names:
            self.problems.append(
                f'detector channel {self.channel!r} is not in daq/info {info.channel_names}: '
                'no process alarms'
            )

    def baseline_summary(self) -> dict[str, Any] | None:
        """Return what the baseline file covered, or None without a baseline file.

        Its speed ranges, and per rule the frames judged as ratios to it and those judged
        against the absolute thresholds (at speeds it does not cover).
        """
        if self.baseline is None:
            return None
        b = self.baseline
        keys = sorted({k for levels in b.levels.values() for k in levels})
        ranges: list[list[float]] = []
        for k in keys:  # contiguous bins as one range
            if ranges and abs(ranges[-1][1] - k * b.bin_rpm) < 1e-9:
                ranges[-1][1] = (k + 1) * b.bin_rpm
            else:
                ranges.append([k * b.bin_rpm, (k + 1) * b.bin_rpm])
        return {
            'file': self.settings.baseline_file,
            'channel': b.channel,
            'bin_rpm': b.bin_rpm,
            'speeds_rpm': ranges,
            'frames': {
                name: {'relative': rule.baseline_frames[0], 'absolute': rule.baseline_frames[1]}
                for name, rule in self.rules.items()
            },
        }

    def rule(self, name: str) -> AlarmRule:
        """Return the rule of a status name (``gerotor/cavitation``) or a rule name."""
        return self.rules[name.split('/', 1)[-1]]

    def configure_rule(self, rule: str, settings: Mapping[str, Any]) -> None:
        """Change settings of rule ``rule`` (RuleConfig field names); its state stays.

        Raises
        ------
        ParameterError
            If the settings do not fit together (the detector checked them before).
        """
        target = self.rules[rule]
        target.config = dataclasses.replace(target.config, **settings)

    def add_frame(self, stamp_ns: int, values: Mapping[str, float]) -> list[Transition]:
        """Judge one frame of the detector channel's features (``speed_rpm`` among them).

        ``stamp_ns`` is the stamp of the frame's first sample; rules run on data time.
        """
        self.speed_rpm = float(values.get('speed_rpm', math.nan))
        if self.channel_fault is not None:
            return []  # features of a faulty sensor judge nothing (the statuses say STALE)
        t = stamp_ns * 1e-9
        changes = []
        for rule in self.rules.values():
            # A frame without the indicator (too few revolutions for it) is no evidence.
            value = values.get(rule.config.indicator, math.nan)
            change = rule.update(t, float(value), self.speed_rpm)
            if change is not None:
                changes.append(change)
        return changes

    def add_block(
        self, data: NDArray[np.floating], invalid: Sequence[str] = ()
    ) -> list[SensorChange]:
        """Check one DAQ block (n, channels) of every channel; return level changes."""
        return [change for _, change in self.add_blocks(data, data.shape[0], invalid)]

    def add_blocks(
        self, data: NDArray[np.floating], block_size: int, invalid: Sequence[str] = ()
    ) -> list[tuple[int, SensorChange]]:
        """Check consecutive DAQ blocks of ``block_size`` samples joined in ``data``.

        The same decisions as :meth:`add_block` on each block in turn (a fault needs
        ``fault_blocks`` bad DAQ blocks in a row), with the statistics of all blocks in
        one array operation. Returns (block number within ``data``, change) pairs.
        """
        columns = data[:, self._columns]
        blocks = columns.shape[0] // block_size
        if blocks * block_size != columns.shape[0]:
            raise ValueError(f'{columns.shape[0]} samples are not whole blocks of {block_size}')
        shaped = columns.reshape(blocks, block_size, len(self._columns))
        ptp, clipped, stuck, peak, spikes = block_sensor_stats(shaped, self.settings.clip_level)
        changes = []
        checks = list(self.sensors.items())
        for b in range(blocks):
            for k, (name, check) in enumerate(checks):
                if name in invalid:
                    continue  # counted as a bad block by add_bad_block (NaN/inf samples)
                level = check.update_stats(
                    float(ptp[b, k]),
                    float(clipped[b, k]),
                    float(stuck[b, k]),
                    float(peak[b, k]),
                    float(spikes[b, k]),
                )
                change = self._changed(name, level)
                if change is not None:
                    changes.append((b, change))
        return changes

    def add_bad_block(self, channels: Sequence[str], reason: str) -> list[SensorChange]:
        """Count a block of ``channels`` that was dropped unchecked (NaN/inf samples)."""
        changes = []
        for name in channels:
            if name in self.sensors:
                change = self._changed(name, self.sensors[name].mark_bad(reason))
                if change is not None:
                    changes.append(change)
        return changes

    def _changed(self, name: str, level: Level) -> SensorChange | None:
        if level == self.sensor_level[name]:
            return None
        self.sensor_level[name] = level
        check = self.sensors[name]
        return SensorChange(name, level, check.reason, check.bad_blocks)

    @property
    def channel_fault(self) -> str | None:
        """Return why the detector channel's sensor is faulty, or None when it is fine."""
        if self.sensor_level.get(self.channel, Level.OK) >= Level.ERROR:
            return f'sensor fault on {self.channel}: {self.sensors[self.channel].reason}'
        return None

    def acknowledge(self) -> list[Transition]:
        """Reset latched alarms to what the values now justify."""
        return [c for c in (r.acknowledge() for r in self.rules.values()) if c is not None]

    def relearn(self) -> list[str]:
        """Start baseline learning again; return the rules that learn a baseline."""
        for rule in self.rules.values():
            rule.relearn()
        return [r.config.name for r in self.rules.values() if r.config.baseline_s > 0]
