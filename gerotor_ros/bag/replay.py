"""Offline replay: the live pipeline on a bag, the model at the same operating point, a report.

``gerotor replay BAG --out DIR`` needs no ROS graph: it streams the bag (never loads it whole),
feeds ``daq/frames`` through the same core objects the ``tsa``, ``band_rms`` and ``detector``
nodes use, with the same configuration files, estimates the operating point, simulates the
model there and compares the two in ``report.json``, ``report.html`` and PNG figures.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gerotor_ros.bag.errors import BagError
from gerotor_ros.bag.store import BagContents, deserialize, read_messages, typestore
from gerotor_ros.core.detect import AlarmRule, Level
from gerotor_ros.core.errors import SignalError
from gerotor_ros.core.model import SpeedProfile
from gerotor_ros.core.model_params import ModelParams
from gerotor_ros.core.monitor import AngleSource, ChannelMonitor, FrameFeatures, TsaFeatures
from gerotor_ros.core.params import load_params_file
from gerotor_ros.core.rig import SimulatedRig
from gerotor_ros.core.sensors import SensorParams
from gerotor_ros.core.signal.bands import Band, BandRmsTracker, power_spectrum
from gerotor_ros.core.stream import StreamInfo
from gerotor_ros.paths import config_dir
from gerotor_ros.specs import (
    BAND_RMS_SPECS,
    DETECTOR_SPECS,
    RULES,
    TSA_SPECS,
    monitor_config,
    rule_config,
)
from gerotor_ros.topics import BLOCKS_HELD_BEFORE_INFO
from gerotor_ros.topics import ENCODER_TOPIC as ENCODER
from gerotor_ros.topics import FRAMES_TOPIC as FRAMES
from gerotor_ros.topics import INFO_TOPIC as INFO

FloatArray = NDArray[np.float64]


def node_values(node: str) -> dict[str, Any]:
    """Return the validated parameters of ``node`` from its shipped config file."""
    specs = {'tsa': TSA_SPECS, 'detector': DETECTOR_SPECS, 'band_rms': BAND_RMS_SPECS}[node]
    return specs.validate(load_params_file(config_dir() / f'{node}.yaml', node))


def frames_of(msg: Any) -> tuple[list[str], NDArray[np.float32], int]:
    """Return channel names, samples (n, channels) and stamp (ns) of a deserialized block."""
    names = [f.name for f in msg.fields]
    data = np.frombuffer(msg.data, '<f4').reshape(msg.width, len(names))
    return names, data, int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


@dataclass
class ChannelSummary:
    """Accumulates one channel's results over a whole run."""

    name: str
    unit: str
    frames: int = 0
    # Running sums over the frames of each value (finite ones): its sum, sum of squares and
    # count. The report needs only these, so memory does not grow with the bag's length.
    sums: dict[str, list[float]] = field(default_factory=dict)
    power: FloatArray | None = None
    freqs: FloatArray | None = None
    spectra: int = 0
    tsa: dict[str, TsaFeatures] = field(default_factory=dict)
    dba: list[float] = field(default_factory=list)

    def add_power(self, x: FloatArray, fs: float) -> None:
        freqs, power = power_spectrum(x, fs, 'hann')
        if self.power is None:
            self.freqs, self.power = freqs, power.copy()
        elif power.shape == self.power.shape:
            self.power += power
        else:
            return
        self.spectra += 1

    def add_frame(self, values: dict[str, float]) -> None:
        """Accumulate one frame's feature values."""
        self.frames += 1
        for key, value in values.items():
            if math.isfinite(value):
                acc = self.sums.setdefault(key, [0.0, 0.0, 0])
                acc[0] += value
                acc[1] += value * value
                acc[2] += 1

    def summary(self) -> dict[str, Any]:
        """Return the channel block of report.json (power-averaged over the frames)."""
        out: dict[str, Any] = {'unit': self.unit, 'frames': self.frames}
        for key, name in (
            ('rms', 'rms_overall'),
            ('rms0', 'rms0'),
            ('rms1', 'rms1'),
            ('rms2', 'rms2'),
        ):
            acc = self.sums.get(key)
            out[name] = math.sqrt(acc[1] / acc[2]) if acc else None
        for key in ('mesh_h1', 'mesh_h2', 'mesh_h3', 'kurtosis', 'envelope_pump_line'):
            acc = self.sums.get(key)
            out[key] = acc[0] / acc[2] if acc else None
        if self.dba:
            out['dba'] = float(10 * np.log10(np.mean(10 ** (np.asarray(self.dba) / 10))))
        out['tsa'] = {
            shaft: {'n_averages': r.n_averages, **r.values} for shaft, r in self.tsa.items()
        }
        return out


@dataclass
class PipelineResult:
    """Everything the replay of one stream (bag or model) produced."""

    info: StreamInfo
    channels: dict[str, ChannelSummary]
    speeds: list[tuple[float, float]]
    alerts: list[dict[str, Any]]
    gaps: list[dict[str, float]]
    frames: list[tuple[str, int, dict[str, float]]]
    duration_s: float
    blocks: int


def part_channels(channels: list[str], detector_channel: str, part: tuple[int, int]) -> list[str]:
    """Return the channels that part ``k`` of ``n`` of a parallel replay analyses.

    The detector's channel (whose frames drive the alarms and the speed profile) goes to
    part 0; the others are dealt out in turn. Every channel is in exactly one part.
    """
    k, n = part
    ordered = sorted(channels, key=lambda c: c != detector_channel)  # stable: others keep order
    return [c for i, c in enumerate(ordered) if i % n == k]


class Pipeline:
    """The live nodes' processing on a stream of blocks, without ROS.

    ``tsa`` -> one :class:`ChannelMonitor` per channel sharing an :class:`AngleSource`;
    ``band_rms`` -> :class:`BandRmsTracker` for the A-weighted level; ``detector`` ->
    :class:`AlarmRule` per rule on the detector channel's frame features.
    """

    def __init__(
        self, info: StreamInfo, keep_frames: bool = False, part: tuple[int, int] = (0, 1)
    ) -> None:
        self.info = info
        self.fs = info.sample_rate_hz
        # Every frame's features, kept only on request (tests compare them with the live
        # nodes'): the report needs none of them, and a long bag has millions.
        self.keep_frames = keep_frames
        self.tsa_params = node_values('tsa')
        self.det_params = node_values('detector')
        self.band_params = node_values('band_rms')
        self.rules = {r: AlarmRule(rule_config(r, self.det_params)) for r in RULES}
        self.channels: dict[str, ChannelSummary] = {}
        self.columns = {c.name: i for i, c in enumerate(info.channels)}
        units = {c.name: c.unit for c in info.channels}
        for name in part_channels(
            [n for n in self.tsa_params['channels'] if n in self.columns],
            self.det_params['channel'],
            part,
        ):
            self.channels[name] = ChannelSummary(name, units[name])
        self.speeds: list[tuple[float, float]] = []
        self.alerts: list[dict[str, Any]] = []
        self.open_alerts: dict[str, dict[str, Any]] = {}
        self.gaps: list[dict[str, float]] = []
        self.frames: list[tuple[str, int, dict[str, float]]] = []
        self.blocks = 0
        self.t0_ns: int | None = None
        self.next_index = 0
        self._restart(0)

    def _restart(self, origin: int) -> None:
        p = self.tsa_params
        config = monitor_config(p, self.info)
        self.origin = origin
        self.angle = AngleSource(
            self.fs, p['pulses_per_rev'], low_v=p['tach_low_v'], high_v=p['tach_high_v']
        )
        self.monitors = {n: ChannelMonitor(self.fs, config, self.angle) for n in self.channels}
        frame = max(2, round(self.band_params['frame_duration_s'] * self.fs))
        hop = min(frame, max(1, round(self.band_params['update_period_s'] * self.fs)))
        self.dba = {
            n: BandRmsTracker(
                self.fs, 1, frame, hop, [Band('all', 0.0, math.inf)], a_weighted=True
            )
            for n in self.channels
            if n in self.band_params['a_weighted_channels']
        }

    def add_encoder(self, stamp_ns: int, theta: float) -> None:
        """Feed one encoder reading (used when the tsa config says ``angle_source: encoder``)."""
        if self.t0_ns is None or self.tsa_params['angle_source'] != 'encoder':
            return
        t = (stamp_ns - self.t0_ns) * 1e-9 - self.origin / self.fs
        try:
            self.angle.add_encoder(np.array([t]), np.array([theta]))
        except SignalError:
            pass

    def add_block(self, stamp_ns: int, block: NDArray[np.floating], blocks: int = 1) -> None:
        """Process one block as the nodes would (gaps restart the tracking).

        ``block`` may join ``blocks`` contiguous DAQ blocks: every stage gives the same
        results for any block size, and longer blocks cost less per sample.
        """
        if self.t0_ns is None:
            self.t0_ns = stamp_ns
        index = round((stamp_ns - self.t0_ns) * self.fs * 1e-9)
        if index < self.next_index:
            return  # out of order or duplicate, dropped like the nodes do
        if index > self.next_index:
            self.gaps.append(
                {
                    'start_s': self.next_index / self.fs,
                    'missing_s': (index - self.next_index) / self.fs,
                }
            )
            self._restart(index)
        self.next_index = index + block.shape[0]
        self.blocks += blocks
        if not np.all(np.isfinite(block)):
            self.gaps.append({'start_s': index / self.fs, 'missing_s': block.shape[0] / self.fs})
            self.next_index = index  # the block is dropped: the next one opens a gap
            return
        tach = self.tsa_params['tach_channel']
        if self.tsa_params['angle_source'] == 'tach' and tach in self.columns:
            self.angle.add_tach(block[:, self.columns[tach]])
        for name, monitor in self.monitors.items():
            x = block[:, self.columns[name]]
            monitor.add_samples(x)
            for record in monitor.tsa_records():
                self.channels[name].tsa[record.shaft] = record
            for frame in monitor.frames():
                self._frame(name, frame)
            if name in self.dba:
                for level in self.dba[name].update(x[:, None].astype(np.float64)):
                    self.channels[name].dba.append(float(level.values['dba'][0]))

    def _frame(self, channel: str, frame: FrameFeatures) -> None:
        summary = self.channels[channel]
        summary.add_frame(frame.values)
        start = self.origin + frame.start_index
        t = start / self.fs
        if self.keep_frames:
            self.frames.append((channel, start, {'speed_rpm': frame.speed_rpm, **frame.values}))
        if channel == self.det_params['channel']:
            if math.isfinite(frame.speed_rpm):
                self.speeds.append((t, frame.speed_rpm))
            stamp_s = (self.t0_ns or 0) * 1e-9 + t
            for rule in self.rules.values():
                value = frame.values.get(rule.config.indicator)
                if value is None:
                    continue
                change = rule.update(stamp_s, float(value), frame.speed_rpm)
                if change is not None:
                    self._alert(
                        change.name, change.level, change.time_s - (self.t0_ns or 0) * 1e-9
                    )

    def _alert(self, name: str, level: Level, t: float) -> None:
        open_alert = self.open_alerts.pop(name, None)
        if open_alert is not None:
            open_alert['end_s'] = t
        if level in (Level.WARN, Level.ERROR):
            entry = {'name': name, 'level': level.name, 'start_s': t, 'end_s': None}
            self.alerts.append(entry)
            self.open_alerts[name] = entry

    def add_power(self, block_buffer: dict[str, list[NDArray[np.floating]]], n: int) -> None:
        """Average the amplitude spectra of ``n``-sample chunks per channel."""
        for name, parts in block_buffer.items():
            data = np.concatenate(parts)
            for k in range(0, data.size - n + 1, n):
                self.channels[name].add_power(data[k : k + n].astype(np.float64), self.fs)

    def result(self) -> PipelineResult:
        """Return the accumulated results."""
        duration = self.next_index / self.fs
        for entry in self.open_alerts.values():
            entry['end_s'] = duration
        return PipelineResult(
            self.info,
            self.channels,
            self.speeds,
            self.alerts,
            self.gaps,
            self.frames,
            duration,
            self.blocks,
        )


SPECTRUM_SAMPLES = 16384
"""Samples per spectrum averaged into the report's spectra (0.32 s at 51.2 kHz)."""


BATCH_SAMPLES = 8192
"""Contiguous samples joined into one :meth:`Pipeline.add_block` call by the replay."""


class SpectrumFeeder:
    """Feed blocks to a :class:`Pipeline` and average spectra of 16384-sample chunks.

    Contiguous finite blocks are joined into batches of about ``BATCH_SAMPLES`` first: the
    pipeline's results do not depend on the block size (tested), its cost per sample does.
    A gap, an out-of-order block or a block with NaN/inf ends the batch and is handled by
    the pipeline on its own, as the live nodes handle it. Call :meth:`flush` at the end.
    """

    def __init__(self, pipe: Pipeline) -> None:
        self.pipe = pipe
        self._buffer: dict[str, list[NDArray[np.floating]]] = {n: [] for n in pipe.channels}
        self._buffered = 0
        self._batch: list[NDArray[np.floating]] = []
        self._batch_stamp = 0  # stamp (ns) of the batch's first sample
        self._batch_start = self._batch_end = 0  # stream indices of the batch

    def add(self, stamp_ns: int, block: NDArray[np.floating]) -> None:
        pipe = self.pipe
        if pipe.t0_ns is None:
            pipe.t0_ns = stamp_ns  # as add_block would: encoder readings need it at once
        index = round((stamp_ns - pipe.t0_ns) * pipe.fs * 1e-9)
        finite = bool(np.isfinite(block).all())
        if self._batch and (index != self._batch_end or not finite):
            self.flush()
        if not finite:
            pipe.add_block(stamp_ns, block)
            return
        if not self._batch:
            self._batch_stamp = stamp_ns
            self._batch_start = self._batch_end = index
        self._batch.append(block)
        self._batch_end += block.shape[0]
        if self._batch_end - self._batch_start >= BATCH_SAMPLES:
            self.flush()

    def flush(self) -> None:
        """Process the batch collected so far."""
        if not self._batch:
            return
        pipe = self.pipe
        block = self._batch[0] if len(self._batch) == 1 else np.concatenate(self._batch)
        count = len(self._batch)
        self._batch = []
        pipe.add_block(self._batch_stamp, block, count)
        for name in pipe.channels:
            self._buffer[name].append(block[:, pipe.columns[name]])
        self._buffered += block.shape[0]
        if self._buffered >= SPECTRUM_SAMPLES:
            pipe.add_power(self._buffer, SPECTRUM_SAMPLES)
            self._buffer = {n: [] for n in pipe.channels}
            self._buffered = 0


def run_stream(info: StreamInfo, blocks: Any) -> PipelineResult:
    """Feed an iterable of (stamp_ns, block) through a :class:`Pipeline`."""
    feeder = SpectrumFeeder(Pipeline(info))
    for stamp_ns, block in blocks:
        feeder.add(stamp_ns, block)
    feeder.flush()
    return feeder.pipe.result()


def replay_bag(
    bag: Path,
    progress: Callable[[float, float], None] | None = None,
    keep_frames: bool = False,
    jobs: int = 1,
) -> tuple[PipelineResult, BagContents]:
    """Run the live pipeline on a bag; return its result and what the bag held.

    ``keep_frames`` keeps every frame's features in ``result.frames`` (memory grows with
    the bag); without it they are only summed into the channel summaries. ``jobs > 1``
    analyses the channels in that many processes (each reads the bag and tracks the shaft
    angle itself; the channels are independent given it): the same results, sooner.

    Raises
    ------
    BagError
        If the bag has no ``daq/info`` before its frames, or no frames at all.
    """
    # No more processes than configured channels (a part without channels only reads).
    jobs = min(jobs, max(1, len(node_values('tsa')['channels'])))
    if jobs > 1:
        return _replay_parallel(bag, progress, keep_frames, jobs)
    return _replay_part(bag, progress, keep_frames, (0, 1))


def _replay_part(
    bag: Path,
    progress: Callable[[float, float], None] | None,
    keep_frames: bool,
    part: tuple[int, int],
) -> tuple[PipelineResult, BagContents]:
    """Replay the channels of ``part`` (see :func:`part_channels`)."""
    store = typestore()
    contents = BagContents()
    feeder: SpectrumFeeder | None = None
    # Frames logged before daq/info are held (as the live nodes do) up to the same limit.
    held: list[Any] = []
    early = 0
    reported = 0  # blocks at the last progress report

    def add_frame(msg: Any, feeder: SpectrumFeeder) -> None:
        nonlocal reported
        pipe = feeder.pipe
        try:
            names, block, stamp = frames_of(deserialize(msg, store))
        except (BagError, ValueError) as exc:
            contents.problems.append(f'frame at {msg.timestamp_ns} ns skipped: {exc}')
            return
        if names != pipe.info.channel_names:
            contents.problems.append(
                f'frame at {stamp} ns has channels {names}, not {pipe.info.channel_names}: skipped'
            )
            return
        feeder.add(stamp, block)
        if progress is not None and pipe.blocks - reported >= 500:
            reported = pipe.blocks
            progress(pipe.next_index / pipe.fs, contents.duration_s)

    for msg in read_messages(bag, contents=contents):
        if msg.topic == INFO and feeder is None:
            try:
                info = StreamInfo.from_json(deserialize(msg, store).data)
            except SignalError as exc:
                raise BagError(f'{bag}: daq/info is not usable: {exc}') from None
            feeder = SpectrumFeeder(Pipeline(info, keep_frames, part))
            for early_msg in held:
                add_frame(early_msg, feeder)
            held.clear()
        elif msg.topic == FRAMES:
            if feeder is not None:
                add_frame(msg, feeder)
            elif len(held) < BLOCKS_HELD_BEFORE_INFO:
                held.append(msg)
            else:
                early += 1
        elif msg.topic == ENCODER and feeder is not None:
            js = deserialize(msg, store)
            if 'input_shaft' in js.name:
                stamp = int(js.header.stamp.sec) * 10**9 + int(js.header.stamp.nanosec)
                feeder.pipe.add_encoder(
                    stamp, float(js.position[list(js.name).index('input_shaft')])
                )
        elif msg.msgtype not in store.types and not any(msg.topic in p for p in contents.problems):
            contents.problems.append(f'topic {msg.topic}: unknown type {msg.msgtype}, ignored')
    if feeder is not None:
        feeder.flush()
    if feeder is None:
        raise BagError(
            f'{bag} has no {INFO}: its {contents.counts.get(FRAMES, 0)} frames '
            'cannot be interpreted'
        )
    if early:
        contents.problems.append(
            f'{early} frame(s) beyond the first {BLOCKS_HELD_BEFORE_INFO} logged before '
            'daq/info were skipped'
        )
    if feeder.pipe.blocks == 0:
        raise BagError(f'{bag} has no {FRAMES} messages')
    return feeder.pipe.result(), contents


def _replay_parallel(
    bag: Path,
    progress: Callable[[float, float], None] | None,
    keep_frames: bool,
    jobs: int,
) -> tuple[PipelineResult, BagContents]:
    """Replay part 0 here (with the progress) and parts 1.. in worker processes; merge."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    # spawn: a clean interpreter per worker (no state forked from the caller).
    context = multiprocessing.get_context('spawn')
    with ProcessPoolExecutor(jobs - 1, mp_context=context) as pool:
        others = [
            pool.submit(_replay_part, bag, None, keep_frames, (k, jobs)) for k in range(1, jobs)
        ]
        result, contents = _replay_part(bag, progress, keep_frames, (0, jobs))
        parts = [f.result() for f in others]
    order = result.info.channel_names
    channels = dict(result.channels)
    frames = list(result.frames)
    for other, _ in parts:
        channels.update(other.channels)
        frames.extend(other.frames)
    result.channels = {n: channels[n] for n in order if n in channels}
    # Frames in stream order, channels in daq/info order within a frame start.
    result.frames = sorted(frames, key=lambda f: (f[1], order.index(f[0])))
    return result, contents


def operating_point(result: PipelineResult) -> dict[str, Any]:
    """Return the estimated operating point: median speed and the speed profile."""
    if not result.speeds:
        raise BagError('no shaft speed could be measured (no tach pulses or encoder readings)')
    t = np.array([s[0] for s in result.speeds])
    rpm = np.array([s[1] for s in result.speeds])
    spread = float((np.percentile(rpm, 95) - np.percentile(rpm, 5)) / np.median(rpm))
    step = max(1, len(t) // 200)
    return {
        'input_speed_rpm': float(np.median(rpm)),
        'min_speed_rpm': float(rpm.min()),
        'max_speed_rpm': float(rpm.max()),
        'profile': 'constant' if spread < 0.02 else 'varying',
        'speed_profile': [
            {'t_s': float(a), 'rpm': float(b)} for a, b in zip(t[::step], rpm[::step])
        ],
    }


def simulate(info: StreamInfo, speed_rpm: float, seconds: float) -> PipelineResult:
    """Run the model at ``speed_rpm`` with the bag's model parameters and the same pipeline."""
    model = info.extra.get('model')
    params = (
        ModelParams.from_mapping(model) if isinstance(model, dict) else ModelParams.from_mapping()
    )
    fs = info.sample_rate_hz
    rate = fs if fs in (25600.0, 51200.0, 102400.0) else 51200.0
    cavitation = bool(info.extra.get('cavitation_enabled', False))
    sensors = SensorParams(sample_rate_hz=rate, cavitation_enabled=cavitation)
    names = [
        n for n in info.channel_names if n in ('accel_x', 'accel_y', 'accel_z', 'mic', 'tach')
    ]
    if 'accel_x' not in names:
        names = ['accel_x', *names]
    if 'tach' not in names:
        names.append('tach')
    rig = SimulatedRig(params, sensors, SpeedProfile(speed_rpm), names, info.block_size, seed=1)
    sim_info = rig.stream_info()
    blocks = (
        (round(rig.next_index * 1e9 / fs), rig.next_block().samples)
        for _ in range(int(seconds * fs / info.block_size))
    )
    return run_stream(sim_info, blocks)
