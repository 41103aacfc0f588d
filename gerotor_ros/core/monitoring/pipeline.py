"""The monitors' processing on a recorded stream, with running summaries (offline replay).

:class:`MonitoringPipeline` takes the messages of a bag in log order (``daq/info``,
``daq/frames``, encoder readings), sequences them with the
:class:`~gerotor_ros.core.monitoring.sequencer.BlockSequencer` the live nodes use and runs
the same processors (:mod:`~gerotor_ros.core.monitoring.tsa_processor`,
:mod:`~gerotor_ros.core.monitoring.band_processor`,
:mod:`~gerotor_ros.core.monitoring.alarm_processor`). What the live nodes publish per frame is
summed into :class:`ChannelSummary` objects (memory independent of the length of
the stream), and alarm level changes are collected as the ``alerts`` of the report.

Why this module is long (~510 lines): the dispatcher of a bag's messages and the summaries
of what the live nodes publish belong together (a summary for each published value).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from gerotor_ros.core.errors import SignalError
from gerotor_ros.core.monitoring.alarm_processor import AlarmProcessor
from gerotor_ros.core.monitoring.alarms import Level
from gerotor_ros.core.monitoring.band_processor import BandProcessor
from gerotor_ros.core.monitoring.config import MonitoringParams
from gerotor_ros.core.monitoring.sensor_checks import sensor_channel, sensor_status_name
from gerotor_ros.core.monitoring.sequencer import (
    Block,
    BlockSequencer,
    Event,
    EventHandlers,
    Gap,
    Rejected,
    Segment,
)
from gerotor_ros.core.monitoring.tsa_processor import FrameOutput, TsaProcessor
from gerotor_ros.core.signal.bands import power_spectrum
from gerotor_ros.core.stream import StreamInfo

if TYPE_CHECKING:  # the compiled kernels load only where the tsa processor is built
    from gerotor_ros.core.monitoring.chain import TsaFeatures

FloatArray = NDArray[np.float64]

SPECTRUM_SAMPLES = 16384
"""Samples per spectrum averaged into the report's spectra (0.32 s at 51.2 kHz)."""

BATCH_SAMPLES = 8192
"""Contiguous samples joined into one processor call: every processor gives the same
results for any block size (tested), and longer blocks cost less per sample."""

MAX_PROBLEMS_PER_KIND = 20
"""Rejected messages described one by one per kind; beyond that they are only counted."""

RMS_VALUES = ('rms_overall', 'rms0', 'rms1', 'rms2')
"""Summarised as the root of the mean square over the frames (power average)."""

MEAN_VALUES = ('mesh_h1', 'mesh_h2', 'mesh_h3', 'kurtosis', 'envelope_pump_line')
"""Summarised as the mean over the frames."""


@dataclass
class ChannelSummary:
    """Accumulates one channel's results over a whole run.

    Running sums per value (sum, sum of squares, count and largest of the finite values),
    the averaged power spectrum and the last TSA record per shaft: memory does not grow with
    the run.
    """

    name: str
    unit: str
    frames: int = 0
    band_frames: int = 0
    sums: dict[str, list[float]] = field(default_factory=dict)
    power: FloatArray | None = None
    freqs: FloatArray | None = None
    spectra: int = 0
    tsa: dict[str, TsaFeatures] = field(default_factory=dict)
    dba_energy: float = 0.0
    dba_frames: int = 0

    def add_power(self, x: FloatArray, fs: float) -> None:
        """Add one chunk's Hann power spectrum to the average (same length chunks only)."""
        freqs, power = power_spectrum(x, fs, 'hann')
        if self.power is None:
            self.freqs, self.power = freqs, power.copy()
        elif power.shape == self.power.shape:
            self.power += power
        else:
            return
        self.spectra += 1

    def _add(self, values: dict[str, float]) -> None:
        for key, value in values.items():
            if math.isfinite(value):
                acc = self.sums.setdefault(key, [0.0, 0.0, 0, value])
                acc[0] += value
                acc[1] += value * value
                acc[2] += 1
                acc[3] = max(acc[3], value)

    def add_frame(self, values: dict[str, float]) -> None:
        """Accumulate one tsa frame's feature values."""
        self.frames += 1
        self._add(values)

    def add_band_frame(self, values: dict[str, float]) -> None:
        """Accumulate one band frame's levels (``dba`` as energy)."""
        self.band_frames += 1
        dba = values.get('dba')
        if dba is not None and math.isfinite(dba):
            self.dba_energy += 10 ** (dba / 10)
            self.dba_frames += 1
        self._add({k: v for k, v in values.items() if k != 'dba'})

    def summary(self) -> dict[str, Any]:
        """Return the channel block of report.json."""
        out: dict[str, Any] = {'unit': self.unit, 'frames': self.frames}
        for key in RMS_VALUES:
            acc = self.sums.get(key)
            out[key] = math.sqrt(acc[1] / acc[2]) if acc else None
        for key in MEAN_VALUES:
            acc = self.sums.get(key)
            out[key] = acc[0] / acc[2] if acc else None
        if self.dba_frames:
            out['dba'] = float(10 * np.log10(self.dba_energy / self.dba_frames))
        out['tsa'] = {
            shaft: {'n_averages': r.n_averages, **r.values} for shaft, r in self.tsa.items()
        }
        return out


FrameRecord = tuple[str, int, dict[str, float]]
"""(channel, stamp of the frame's first sample in ns, values) of a kept frame."""


@dataclass
class PipelineResult:
    """Everything the replay of one stream (bag or model) produced.

    Times (``speeds``, ``alerts``, ``gaps``) are seconds from the first sample of the stream.
    """

    info: StreamInfo
    channels: dict[str, ChannelSummary]
    speeds: list[tuple[float, float]]
    alerts: list[dict[str, Any]]
    gaps: list[dict[str, float]]
    frames: list[FrameRecord]
    band_frames: list[FrameRecord]
    duration_s: float
    blocks: int
    t0_ns: int
    problems: list[str] = field(default_factory=list)
    rejected: dict[str, int] = field(default_factory=dict)
    segments: int = 1
    angle: dict[str, Any] = field(default_factory=dict)
    windows: dict[int, dict[str, ChannelSummary]] = field(default_factory=dict)
    """With ``window_s``: window number (from the first sample) -> channel -> the summary
    of the frames that start in it (no spectra, no TSA)."""
    window_s: float = 0.0
    baseline: dict[str, Any] | None = None
    """With a detector baseline file: what it covered
    (:meth:`~gerotor_ros.core.monitoring.alarm_processor.AlarmProcessor.baseline_summary`)."""


def part_channels(channels: list[str], detector_channel: str, part: tuple[int, int]) -> list[str]:
    """Return the channels that part ``k`` of ``n`` of a parallel replay analyses.

    The detector's channel (whose frames drive the alarms and the speed profile) goes to
    part 0; the others are dealt out in turn. Every channel is in exactly one part.
    """
    k, n = part
    ordered = sorted(channels, key=lambda c: c != detector_channel)  # stable: others keep order
    return [c for i, c in enumerate(ordered) if i % n == k]


def analysed_channels(params: MonitoringParams, info: StreamInfo) -> list[str]:
    """Return the channels of ``info`` that tsa or band_rms analyse, in column order."""
    tsa = set(params.tsa['channels'])
    excluded = set(params.band_rms['exclude_channels'])
    return [n for n in info.channel_names if n in tsa or n not in excluded]


class MonitoringPipeline:
    """The live monitors' processing on a recorded stream, without ROS.

    Parameters
    ----------
    params : MonitoringParams
        The monitors' parameters (as the live nodes read them from their files).
    keep_frames : bool
        Keep every frame's features in ``frames`` and ``band_frames`` (memory grows with the
        stream; tests compare them with the live nodes'); otherwise they are only summed.
    part : (int, int)
        Analyse part ``k`` of ``n`` of the channels (:func:`part_channels`); part 0 runs the
        alarms and the speed profile.
    encoder_available : bool
        The stream has ``encoder/joint_states`` readings (``angle_source: auto`` uses them
        when there is no tach channel).
    window_s : float
        Also summarise the frames per window of this length (s, from the first sample;
        0 = not): ``result.windows``, the rows of ``gerotor fleet``'s table. Memory grows
        with the number of windows only.
    """

    def __init__(
        self,
        params: MonitoringParams | None = None,
        keep_frames: bool = False,
        part: tuple[int, int] = (0, 1),
        encoder_available: bool = False,
        window_s: float = 0.0,
    ) -> None:
        self.params = params if params is not None else MonitoringParams()
        if not (window_s >= 0 and math.isfinite(window_s)):
            raise SignalError(f'window_s must be a finite number >= 0, got {window_s}')
        self.window_s = window_s
        self.windows: dict[int, dict[str, ChannelSummary]] = {}
        self.encoder_available = encoder_available
        self.keep_frames = keep_frames
        self.part = part
        self.sequencer = BlockSequencer()
        self.channels: dict[str, ChannelSummary] = {}
        self.speeds: list[tuple[float, float]] = []
        self.alerts: list[dict[str, Any]] = []
        self._open_alerts: dict[str, dict[str, Any]] = {}
        self.gaps: list[dict[str, float]] = []
        self.frames: list[FrameRecord] = []
        self.band_frames: list[FrameRecord] = []
        self.problems: list[str] = []
        self._problem_counts: dict[str, int] = {}
        self.first_info: StreamInfo | None = None
        self.t0_ns: int | None = None
        self.end_ns: int | None = None
        self.tsa: TsaProcessor | None = None
        self.bands: BandProcessor | None = None
        self.alarms: AlarmProcessor | None = None
        self._part_channels: list[str] = []
        self._batch: list[Block] = []
        self._batch_samples = 0
        self._spectrum: dict[str, list[NDArray[np.floating]]] = {}
        self._spectrum_samples = 0
        self._events = EventHandlers(
            segment=self._segment, block=self._block, gap=self._gap, rejected=self._rejected
        )

    # -- input ------------------------------------------------------------------------------
    @property
    def started(self) -> bool:
        """Return True once a stream description is in force."""
        return self.sequencer.info is not None

    @property
    def processed_s(self) -> float:
        """Return the seconds of stream sequenced so far."""
        if self.t0_ns is None or self.end_ns is None:
            return 0.0
        return (self.end_ns - self.t0_ns) * 1e-9

    def add_info(self, info: StreamInfo) -> None:
        """Apply a ``daq/info`` (a changed one starts a new segment)."""
        self._handle(self.sequencer.add_info(info))

    def add_block(self, stamp_ns: int, names: list[str], data: NDArray[np.float32]) -> None:
        """Add one ``daq/frames`` block (n, channels) with its channel names and stamp."""
        self._handle(self.sequencer.add_block(stamp_ns, names, data))

    def add_encoder(self, stamp_ns: int, theta_rad: float) -> None:
        """Add one ``encoder/joint_states`` reading of the input shaft."""
        clock = self.sequencer.clock
        if self.tsa is None or clock is None or clock.t0_ns is None:
            return
        # Batched samples may still wait for the processors: knots ahead of the samples are
        # fine (frames wait until the angle covers them), so the batch is not cut here.
        try:
            self.tsa.add_encoder((stamp_ns - clock.t0_ns) * 1e-9, theta_rad)
        except SignalError as exc:
            self._problem('encoder', f'encoder reading at {stamp_ns} ns dropped: {exc}')

    def add_problem(self, kind: str, text: str) -> None:
        """Record a problem of the input found by the reader (counted per kind)."""
        self._problem(kind, text)

    # -- events -----------------------------------------------------------------------------
    def _handle(self, events: list[Event]) -> None:
        self._events.dispatch(events)

    def _rejected(self, event: Rejected) -> None:
        self._problem(event.kind, event.reason)
        if event.channels and self.alarms is not None and self.end_ns is not None:
            self._flush()
            for change in self.alarms.add_bad_block(event.channels, 'NaN/inf samples'):
                self._alert(sensor_status_name(change.channel), change.level, self.end_ns)

    def _segment(self, segment: Segment) -> None:
        self._flush()  # the batch belongs to the segment before
        info = segment.info
        p = self.params
        if self.first_info is None:
            self.first_info = info
        else:
            self._problem(
                'segment',
                f'daq/info changed: segment {self.sequencer.segments} at '
                f'{info.sample_rate_hz:g} Hz, channels {info.channel_names}',
            )
        self._part_channels = part_channels(
            analysed_channels(p, info), p.detector['channel'], self.part
        )
        units = {c.name: c.unit for c in info.channels}
        for name in self._part_channels:
            self.channels.setdefault(name, ChannelSummary(name, units[name]))
        self.tsa = TsaProcessor(p.tsa, info, self._part_channels, self.encoder_available)
        self.bands = BandProcessor(p.band_rms, info, self._part_channels)
        if self.part[0] == 0:
            # One alarm state over the whole stream, as the detector node keeps it.
            if self.alarms is None:
                self.alarms = AlarmProcessor(p.detector)
            self.alarms.set_stream(info)
        for problem in self.tsa.problems + (self.alarms.problems if self.alarms else []):
            self._problem('configuration', problem)
        self._spectrum = {n: [] for n in self.tsa.channels}
        self._spectrum_samples = 0

    def _gap(self, gap: Gap) -> None:
        self._flush()  # the batch is contiguous samples: it ends before the gap
        assert self.tsa is not None and self.bands is not None
        self.gaps.append(
            {'start_s': self._rel_s(self.sequencer.index_to_ns(gap.index)),
             'missing_s': gap.missing / self.tsa.fs}
        )  # fmt: skip
        self.tsa.gap(gap)
        self.bands.gap(gap)
        self._spectrum = {n: [] for n in self._spectrum}
        self._spectrum_samples = 0

    def _block(self, block: Block) -> None:
        if self.t0_ns is None:
            self.t0_ns = block.stamp_ns
        assert self.tsa is not None
        self.tsa.begin(block.index)  # encoder readings after this block need the origin
        self.end_ns = block.stamp_ns + round(block.data.shape[0] * 1e9 / self.tsa.fs)
        if self._batch and (
            block.data.shape[0] != self._batch[0].data.shape[0]
            or block.invalid != self._batch[0].invalid
        ):
            # A batch holds blocks of one size (the sensor checks count blocks) and the
            # same invalid channels (the processors leave those out).
            self._flush()
        self._batch.append(block)
        self._batch_samples += block.data.shape[0]
        if self._batch_samples >= BATCH_SAMPLES:
            self._flush()

    def _flush(self) -> None:
        """Run the processors on the contiguous blocks collected so far."""
        if not self._batch:
            return
        assert self.tsa is not None and self.bands is not None
        batch = self._batch
        self._batch, self._batch_samples = [], 0
        index = batch[0].index
        data = batch[0].data if len(batch) == 1 else np.concatenate([b.data for b in batch])
        if self.alarms is not None:
            invalid = batch[0].invalid
            for number, change in self.alarms.add_blocks(data, batch[0].data.shape[0], invalid):
                name = sensor_status_name(change.channel)
                self._alert(name, change.level, batch[number].stamp_ns)
        try:
            frames, records = self.tsa.add_block(index, data, batch[0].invalid)
        except SignalError as exc:
            self._problem('tsa', f'block at {batch[0].stamp_ns} ns: {exc}; tracking restarts')
            self.tsa.restart()
            frames, records = [], []
        for note in self.tsa.take_notes():
            self._problem('angle source', note)
        for rec in records:
            self.channels[rec.channel].tsa[rec.record.shaft] = rec.record
        for frame in frames:
            self._frame(frame)
        try:
            band_outputs = self.bands.add_block(index, data, batch[0].invalid)
        except SignalError as exc:
            self._problem('band_rms', f'block at {batch[0].stamp_ns} ns: {exc}')
            band_outputs = []
        for out in band_outputs:
            self.channels[out.channel].add_band_frame(out.values)
            if self.keep_frames or self.window_s:
                stamp = self.sequencer.index_to_ns(out.start_index)
            if self.keep_frames:
                self.band_frames.append((out.channel, stamp, out.values))
            if self.window_s:
                self._window(out.channel, stamp).add_band_frame(out.values)
        if batch[0].invalid:
            # Zeroed samples would enter the averaged spectra: they start afresh after it.
            self._spectrum = {n: [] for n in self._spectrum}
            self._spectrum_samples = 0
        else:
            self._add_spectra(data)

    def _frame(self, frame: FrameOutput) -> None:
        self.channels[frame.channel].add_frame(frame.values)
        stamp = self.sequencer.index_to_ns(frame.start_index)
        values = {'speed_rpm': frame.speed_rpm, **frame.values}
        if self.keep_frames:
            self.frames.append((frame.channel, stamp, values))
        if self.window_s:
            self._window(frame.channel, stamp).add_frame(values)
        if self.alarms is None or frame.channel != self.alarms.channel:
            return
        if math.isfinite(frame.speed_rpm):
            self.speeds.append((self._rel_s(stamp), frame.speed_rpm))
        for change in self.alarms.add_frame(stamp, values):
            self._alert(change.name, change.level, round(change.time_s * 1e9))

    def _alert(self, name: str, level: Level, stamp_ns: int) -> None:
        t = self._rel_s(stamp_ns)
        channel = sensor_channel(name)
        if channel is not None and level >= Level.ERROR and self.alarms:
            self._problem(
                'sensor fault',
                f'sensor fault on {channel} from {t:.2f} s: {self.alarms.sensors[channel].reason}',
            )
        open_alert = self._open_alerts.pop(name, None)
        if open_alert is not None:
            open_alert['end_s'] = t
        if level in (Level.WARN, Level.ERROR):
            entry = {'name': name, 'level': level.name, 'start_s': t, 'end_s': None}
            self.alerts.append(entry)
            self._open_alerts[name] = entry

    def _add_spectra(self, data: NDArray[np.floating]) -> None:
        assert self.tsa is not None
        for name in self._spectrum:
            self._spectrum[name].append(data[:, self.tsa.columns[name]])
        self._spectrum_samples += data.shape[0]
        if self._spectrum_samples < SPECTRUM_SAMPLES:
            return
        n = SPECTRUM_SAMPLES
        for name, parts in self._spectrum.items():
            joined = np.concatenate(parts)
            for k in range(0, joined.size - n + 1, n):
                self.channels[name].add_power(joined[k : k + n].astype(np.float64), self.tsa.fs)
        self._spectrum = {n: [] for n in self._spectrum}
        self._spectrum_samples = 0

    def _window(self, channel: str, stamp_ns: int) -> ChannelSummary:
        """Return the summary of ``channel`` in the window holding ``stamp_ns``."""
        k = max(0, math.floor(self._rel_s(stamp_ns) / self.window_s))
        per_channel = self.windows.setdefault(k, {})
        summary = per_channel.get(channel)
        if summary is None:
            summary = per_channel[channel] = ChannelSummary(channel, self.channels[channel].unit)
        return summary

    def _rel_s(self, stamp_ns: int) -> float:
        return (stamp_ns - (self.t0_ns if self.t0_ns is not None else stamp_ns)) * 1e-9

    def _problem(self, kind: str, text: str) -> None:
        count = self._problem_counts.get(kind, 0) + 1
        self._problem_counts[kind] = count
        if count <= MAX_PROBLEMS_PER_KIND:
            self.problems.append(text)

    # -- output -----------------------------------------------------------------------------
    def finish(self) -> PipelineResult:
        """Process what is buffered and return the results.

        Raises
        ------
        SignalError
            If no stream description was ever applied.
        """
        self._handle(self.sequencer.finish())
        self._flush()
        if self.first_info is None:
            raise SignalError('no daq/info: the frames cannot be interpreted')
        duration = self.processed_s
        for entry in self._open_alerts.values():
            entry['end_s'] = duration
        for kind, count in sorted(self._problem_counts.items()):
            if count > MAX_PROBLEMS_PER_KIND:
                self.problems.append(f'{count - MAX_PROBLEMS_PER_KIND} more of kind {kind!r}')
        return PipelineResult(
            info=self.first_info,
            channels=self.channels,
            speeds=self.speeds,
            alerts=sorted(self.alerts, key=lambda a: a['start_s']),
            gaps=self.gaps,
            frames=self.frames,
            band_frames=self.band_frames,
            duration_s=duration,
            blocks=self.sequencer.blocks,
            t0_ns=self.t0_ns if self.t0_ns is not None else 0,
            problems=self.problems,
            rejected=dict(self.sequencer.rejected),
            segments=self.sequencer.segments,
            angle=self.tsa.angle_quality() if self.tsa is not None else {},
            windows=self.windows,
            window_s=self.window_s,
            baseline=self.alarms.baseline_summary() if self.alarms is not None else None,
        )


def run_stream(
    info: StreamInfo,
    blocks: Iterable[tuple[int, NDArray[np.floating]]],
    params: MonitoringParams | None = None,
) -> PipelineResult:
    """Feed an iterable of (stamp_ns, block) of stream ``info`` through the pipeline."""
    pipe = MonitoringPipeline(params)
    pipe.add_info(info)
    names = info.channel_names
    for stamp_ns, block in blocks:
        pipe.add_block(stamp_ns, names, block)
    return pipe.finish()
