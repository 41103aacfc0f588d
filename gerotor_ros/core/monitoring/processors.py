"""The monitors' processing, built from (parameters, StreamInfo) and fed sequenced blocks.

One processor per monitor; the ``tsa``, ``band_rms`` and ``detector`` nodes wrap one each,
and the offline replay runs the same three on a bag. Each takes the events of a
:class:`~gerotor_ros.core.monitoring.sequencer.BlockSequencer` (blocks with their stream
index, gaps) and returns what became complete, with stream indices; the caller turns
indices into stamps with the sequencer and publishes or accumulates.

- :class:`TsaProcessor`: shaft angle (tach or encoder), order tracking, TSA per shaft and
  the order/envelope frame features of every monitored channel.
- :class:`BandProcessor`: overall, band and A-weighted levels of every analysed channel
  (the only owner of ``rms_overall``, ``rms1``, ``rms2``, ``band_*`` and ``dba``).
- :class:`AlarmProcessor`: the alarm rules on one channel's frame features and the sensor
  checks on every channel's blocks.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from gerotor_ros.core.detect import (
    AlarmRule,
    Level,
    SensorCheck,
    Transition,
    block_sensor_stats,
)
from gerotor_ros.core.errors import ParameterError, SignalError
from gerotor_ros.core.monitoring.baseline import load_baseline
from gerotor_ros.core.monitoring.sequencer import Gap
from gerotor_ros.core.params import split_list
from gerotor_ros.core.signal.bands import Band, BandRmsTracker
from gerotor_ros.core.stream import StreamInfo
from gerotor_ros.specs import RULES, monitor_config, rule_config

if TYPE_CHECKING:  # the compiled kernels load only where the tsa processor is built
    from gerotor_ros.core.monitor import AngleSource, ChannelMonitor, TsaFeatures

Params = Mapping[str, Any]


@dataclass(frozen=True)
class FrameOutput:
    """Frame features of one channel: the frame starts at stream sample ``start_index``."""

    channel: str
    start_index: int
    speed_rpm: float
    values: dict[str, float]


@dataclass(frozen=True)
class TsaOutput:
    """One completed TSA record of one channel (``record.end_time_s`` in stream seconds)."""

    channel: str
    record: TsaFeatures


class TsaProcessor:
    """Order tracking and TSA of the monitored channels, sharing one shaft angle.

    Parameters
    ----------
    params : mapping
        Validated ``tsa`` parameters.
    info : StreamInfo
        The segment's stream description.
    channels : sequence of str, optional
        Monitor only these (a part of a parallel replay); default: the configured channels
        present in ``info``.
    """

    def __init__(
        self,
        params: Params,
        info: StreamInfo,
        channels: Sequence[str] | None = None,
        encoder_available: bool = False,
    ) -> None:
        self.params = params
        self.info = info
        self.fs = info.sample_rate_hz
        self.config = monitor_config(dict(params), info)
        self.columns = {name: i for i, name in enumerate(info.channel_names)}
        wanted = [n for n in params['channels'] if n in self.columns]
        self.channels = [n for n in wanted if channels is None or n in channels]
        self.problems: list[str] = []
        self.source = resolve_angle_source(params, info, encoder_available)
        self._tach_column: int | None = None
        self._line_column: int | None = None
        if self.source == 'tach':
            if params['tach_channel'] in self.columns:
                self._tach_column = self.columns[params['tach_channel']]
            else:
                self.problems.append(
                    f'no tach channel {params["tach_channel"]!r} in daq/info '
                    f'{info.channel_names}: no shaft speed'
                )
        elif self.source == 'tacholess':
            # The line is tracked on the first configured channel the stream has (every
            # part of a parallel replay tracks the same one, so they share one angle).
            if wanted:
                self._line_column = self.columns[wanted[0]]
                self.line_channel = wanted[0]
            else:
                self.problems.append('no monitored channel to track the shaft speed on')
        elif self.source == 'constant' and not params['speed_rpm'] > 0:
            self.problems.append(
                'angle_source constant needs speed_rpm > 0: no shaft speed '
                '(gerotor replay --speed-rpm, or the tsa parameter speed_rpm)'
            )
        self._origin: int | None = None  # stream index of the monitors' sample 0
        self.suspended: set[str] = set()  # channels left out while their samples are NaN
        self._build()

    def _build(self) -> None:
        from gerotor_ros.core.monitor import AngleSource, ChannelMonitor
        from gerotor_ros.core.signal.tacholess import TachlessTracker

        p = self.params
        self.angle: AngleSource = AngleSource(
            self.fs, p['pulses_per_rev'], low_v=p['tach_low_v'], high_v=p['tach_high_v']
        )
        self.monitors: dict[str, ChannelMonitor] = {
            n: ChannelMonitor(self.fs, self.config, self.angle) for n in self.channels
        }
        self.tracker: TachlessTracker | None = None
        if self._line_column is not None:
            order = p['tacholess_order'] or float(self.config.teeth[0])
            self.tracker = TachlessTracker(self.fs, order, p['min_speed_rpm'], p['max_speed_rpm'])
        self._samples = 0  # samples since the (re)start, for the constant-speed knots
        if self.source == 'constant' and p['speed_rpm'] > 0:
            self.angle.add_encoder(np.array([0.0]), np.array([0.0]))

    def angle_quality(self) -> dict[str, Any]:
        """Return where the angle comes from and how well it is known (for reports)."""
        quality: dict[str, Any] = {'source': self.source}
        if self.source == 'tach':
            quality['channel'] = self.params['tach_channel']
            quality['pulses'] = self.angle.pulses
        if self.tracker is not None:
            quality['channel'] = self.line_channel
            quality['order'] = self.tracker.order
            quality['tracked_fraction'] = self.tracker.tracked_fraction
        if self.source == 'constant':
            quality['speed_rpm'] = self.params['speed_rpm']
        return quality

    @property
    def started(self) -> bool:
        """Return True once the monitors have taken samples since the last (re)start."""
        return self._origin is not None

    def restart(self) -> None:
        """Forget the angle, the averages and the frames: tracking starts at the next block."""
        self._origin = None
        self._build()

    def gap(self, gap: Gap) -> None:
        """Handle a gap: pulses and samples are missing, so tracking restarts after it."""
        self.restart()

    def begin(self, index: int) -> None:
        """Set the time origin at stream sample ``index`` unless tracking already runs.

        Call it when a block arrives, before feeding encoder readings that follow it.
        """
        if self._origin is None:
            self._origin = index

    def add_encoder(self, t_s: float, theta_rad: float) -> None:
        """Feed one encoder reading: stream time (s from sample 0) and unwrapped angle (rad).

        Readings before the first block after a (re)start are ignored (no time origin yet).

        Raises
        ------
        gerotor_ros.core.errors.SignalError
            If the reading is not after the previous one.
        """
        if self._origin is None or self.source != 'encoder':
            return
        t = t_s - self._origin / self.fs
        self.angle.add_encoder(np.array([t]), np.array([theta_rad]))

    def add_block(
        self, index: int, data: NDArray[np.floating], invalid: Sequence[str] = ()
    ) -> tuple[list[FrameOutput], list[TsaOutput]]:
        """Process samples (n, channels) starting at stream sample ``index``.

        ``invalid`` channels had NaN/inf samples in this block: a monitored one is left out
        (the others go on) until its samples are valid again, when tracking restarts with it.

        Raises
        ------
        gerotor_ros.core.errors.SignalError
            If the block cannot be processed (the angle's channel is invalid); call
            :meth:`restart` and go on.
        """
        angle_channel = (
            self.params['tach_channel'] if self._tach_column is not None
            else self.line_channel if self._line_column is not None else None
        )  # fmt: skip
        if angle_channel is not None and angle_channel in invalid:
            raise SignalError(f'{angle_channel} has NaN/inf samples: no shaft angle here')
        if self.suspended - set(invalid):
            self.suspended &= set(invalid)
            self.restart()  # a channel came back: every monitor starts afresh with it
        for name in invalid:
            if self.monitors.pop(name, None) is not None:
                self.suspended.add(name)
        self.begin(index)
        origin = index if self._origin is None else self._origin
        if self._tach_column is not None:
            self.angle.add_tach(data[:, self._tach_column])
        elif self.tracker is not None and self._line_column is not None:
            t, theta = self.tracker.add(data[:, self._line_column])
            if t.size:
                self.angle.add_encoder(t, theta)
        elif self.source == 'constant' and self.params['speed_rpm'] > 0:
            self._samples += data.shape[0]
            t_end = self._samples / self.fs
            self.angle.add_encoder(
                np.array([t_end]), np.array([2 * math.pi * self.params['speed_rpm'] / 60 * t_end])
            )
        frames: list[FrameOutput] = []
        records: list[TsaOutput] = []
        shift = origin / self.fs
        for name, monitor in self.monitors.items():
            monitor.add_samples(data[:, self.columns[name]])
            for record in monitor.tsa_records():
                moved = dataclasses.replace(record, end_time_s=record.end_time_s + shift)
                records.append(TsaOutput(name, moved))
            for frame in monitor.frames():
                frames.append(
                    FrameOutput(name, origin + frame.start_index, frame.speed_rpm, frame.values)
                )
        return frames, records

    def has_angle(self) -> bool:
        """Return True when the shaft angle is known (at least two angle knots)."""
        return bool(self.angle.clock.t.size >= 2)


def resolve_angle_source(params: Params, info: StreamInfo, encoder_available: bool) -> str:
    """Return the angle source in force (``auto``: the first that the stream offers).

    The order for ``auto``: the tach channel, encoder readings, a given constant
    ``speed_rpm``, the tacholess estimate from the vibration.
    """
    source = str(params['angle_source'])
    if source != 'auto':
        return source
    if params['tach_channel'] in info.channel_names:
        return 'tach'
    if encoder_available:
        return 'encoder'
    if params['speed_rpm'] > 0:
        return 'constant'
    return 'tacholess'


def band_list(params: Params) -> list[Band]:
    """Return the bands of validated ``band_rms`` parameters (rms1, rms2, extra bands)."""
    split = params['band_split_hz']
    bands = [Band('rms1', 0.0, split), Band('rms2', split, math.inf)]
    for low, high in split_list(params['extra_bands_hz'], 2, 'extra_bands_hz'):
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
    params : mapping
        Validated ``band_rms`` parameters.
    info : StreamInfo
        The segment's stream description.
    channels : sequence of str, optional
        Analyse only these (a part of a parallel replay).
    """

    def __init__(
        self, params: Params, info: StreamInfo, channels: Sequence[str] | None = None
    ) -> None:
        fs = info.sample_rate_hz
        self.frame = max(2, round(params['frame_duration_s'] * fs))
        self.hop = min(self.frame, max(1, round(params['update_period_s'] * fs)))
        self.bands = band_list(params)
        self.groups: list[tuple[BandRmsTracker, list[str], list[int]]] = []
        self.units = {c.name: c.unit for c in info.channels}
        self._keys: dict[str, list[str]] = {}
        for weighted in (False, True):
            members = [
                (column, channel.name)
                for column, channel in enumerate(info.channels)
                if channel.name not in params['exclude_channels']
                and (channels is None or channel.name in channels)
                and (channel.name in params['a_weighted_channels']) == weighted
            ]
            if not members:
                continue
            tracker = BandRmsTracker(
                fs, len(members), self.frame, self.hop, self.bands,
                window=params['window'], a_weighted=weighted,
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


def max_level(params: Params, unit: str) -> float:
    """Return the largest physically possible value of a channel in ``unit``."""
    if unit == 'm/s^2':
        return float(params['max_accel_m_s2'])
    if unit == 'Pa':
        return float(params['max_sound_pa'])
    return math.inf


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
    params : mapping
        Validated ``detector`` parameters.
    info : StreamInfo, optional
        The stream description (see :meth:`set_stream`); the rules need none.
    """

    def __init__(self, params: Params, info: StreamInfo | None = None) -> None:
        self.params = params
        self.channel: str = params['channel']
        self.rules = {r: AlarmRule(rule_config(r, dict(params))) for r in RULES}
        if params.get('baseline_file'):
            baseline = load_baseline(params['baseline_file'])
            if baseline.channel != self.channel:
                raise ParameterError(
                    f'baseline file {params["baseline_file"]} was learned on channel '
                    f'{baseline.channel!r}, the detector watches {self.channel!r}'
                )
            for rule in self.rules.values():
                levels = baseline.levels.get(rule.config.indicator)
                if levels is None:
                    raise ParameterError(
                        f'baseline file {params["baseline_file"]} has no indicator '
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
        p = self.params
        self.sensors = {
            c.name: SensorCheck(
                c.name,
                p['flat_threshold'],
                p['clip_level'],
                blocks_to_fault=p['fault_blocks'],
                flat_ratio=p['flat_ratio'],
                stuck_fraction=p['stuck_fraction'],
                max_level=max_level(p, c.unit),
                spike_blocks=p['spike_blocks'],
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
        ptp, clipped, stuck, peak, spikes = block_sensor_stats(shaped, self.params['clip_level'])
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


__all__ = [
    'AlarmProcessor',
    'BandOutput',
    'BandProcessor',
    'FrameOutput',
    'SensorChange',
    'TsaOutput',
    'TsaProcessor',
    'band_list',
    'unit_suffix',
]
