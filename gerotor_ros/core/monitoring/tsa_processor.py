"""The tsa monitor's processing: shaft angle, order tracking, TSA per shaft, frame features.

The ``tsa`` node wraps one; the offline replay runs the same on a bag (see
:mod:`gerotor_ros.core.monitoring` for how the processors take sequenced blocks).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from gerotor_ros.core.errors import SignalError
from gerotor_ros.core.monitoring.config import TsaSettings, monitor_config
from gerotor_ros.core.monitoring.sequencer import Gap
from gerotor_ros.core.stream import StreamInfo

if TYPE_CHECKING:  # the compiled kernels load only where the tsa processor is built
    from gerotor_ros.core.monitoring.chain import AngleSource, ChannelMonitor, TsaFeatures

Params = Mapping[str, Any]

ANGLE_SILENCE_S = 2.0
"""With ``angle_source: auto``: an encoder that gives no reading, or a tach channel that
gives no pulse, for this long of data is passed over for the next source that can give the
angle (the stream's data decide, not which topics exist)."""

AUTO_ORDER = ('tach', 'encoder', 'constant', 'tacholess')
"""The order in which ``auto`` tries the angle sources."""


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
    params : mapping or settings
        Validated ``tsa`` parameters.
    info : StreamInfo
        The segment's stream description.
    channels : sequence of str, optional
        Monitor only these (a part of a parallel replay); default: the configured channels
        present in ``info``.
    """

    def __init__(
        self,
        params: Params | TsaSettings,
        info: StreamInfo,
        channels: Sequence[str] | None = None,
        encoder_available: bool = False,
    ) -> None:
        self.settings = settings = TsaSettings.of(params)
        self.info = info
        self.fs = info.sample_rate_hz
        self.config = monitor_config(settings, info)
        self.columns = {name: i for i, name in enumerate(info.channel_names)}
        wanted = [n for n in settings.channels if n in self.columns]
        self.channels = [n for n in wanted if channels is None or n in channels]
        self.problems: list[str] = []
        self.source = resolve_angle_source(settings, info, encoder_available)
        self.auto = settings.angle_source == 'auto'
        self.reason = _first_reason(self.source, settings) if self.auto else 'configured'
        self.notes: list[str] = []  # angle-source changes since the caller last took them
        self._passed_over: set[str] = set()
        self._wanted = wanted
        self._encoder_available = encoder_available
        self._last_angle_index: int | None = None  # stream sample of the source's last knot
        self._tach_column: int | None = None
        self._line_column: int | None = None
        self._pick_columns()
        self._origin: int | None = None  # stream index of the monitors' sample 0
        self.suspended: set[str] = set()  # channels left out while their samples are NaN
        self._build()

    def _pick_columns(self) -> None:
        """Set the columns the angle source reads (tach, or the tracked line)."""
        info, settings, wanted = self.info, self.settings, self._wanted
        self._tach_column = None
        self._line_column = None
        if self.source == 'tach':
            if settings.tach_channel in self.columns:
                self._tach_column = self.columns[settings.tach_channel]
            else:
                self.problems.append(
                    f'no tach channel {settings.tach_channel!r} in daq/info '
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
        elif self.source == 'constant' and not settings.speed_rpm > 0:
            self.problems.append(
                'angle_source constant needs speed_rpm > 0: no shaft speed '
                '(gerotor replay --speed-rpm, or the tsa parameter speed_rpm)'
            )

    def _fall_back(self, index: int) -> None:
        """Pass over a silent angle source for the next one ``auto`` can use; restart."""
        silent = self.source
        self._passed_over.add(silent)
        candidates = [
            s for s in AUTO_ORDER[AUTO_ORDER.index(silent) + 1 :]
            if s not in self._passed_over
            and (s != 'encoder' or self._encoder_available)
            and (s != 'constant' or self.settings.speed_rpm > 0)
            and (s != 'tacholess' or self._wanted)
        ]  # fmt: skip
        if not candidates:
            return
        what = 'reading' if silent == 'encoder' else 'pulse'
        self.source = candidates[0]
        self.reason = (
            f'{silent} gave no {what} for {ANGLE_SILENCE_S:g} s of data '
            f'(from {index / self.fs:.1f} s of the stream)'
        )
        self.notes.append(f'angle source {silent} -> {self.source}: {self.reason}')
        self._pick_columns()
        self.restart()

    def take_notes(self) -> list[str]:
        """Return the angle-source changes since the last call (for logs and reports)."""
        notes, self.notes = self.notes, []
        return notes

    def _build(self) -> None:
        from gerotor_ros.core.monitoring.chain import AngleSource, ChannelMonitor
        from gerotor_ros.core.signal.tacholess import TachlessTracker

        p = self.settings
        self.angle: AngleSource = AngleSource(
            self.fs, p.pulses_per_rev, low_v=p.tach_low_v, high_v=p.tach_high_v
        )
        self.monitors: dict[str, ChannelMonitor] = {
            n: ChannelMonitor(self.fs, self.config, self.angle) for n in self.channels
        }
        self.tracker: TachlessTracker | None = None
        if self._line_column is not None:
            order = p.tacholess_order or float(self.config.teeth[0])
            self.tracker = TachlessTracker(self.fs, order, p.min_speed_rpm, p.max_speed_rpm)
        self._samples = 0  # samples since the (re)start, for the constant-speed knots
        if self.source == 'constant' and p.speed_rpm > 0:
            self.angle.add_encoder(np.array([0.0]), np.array([0.0]))

    def angle_quality(self) -> dict[str, Any]:
        """Return where the angle comes from and how well it is known (for reports)."""
        quality: dict[str, Any] = {'source': self.source, 'reason': self.reason}
        if self.source == 'tach':
            quality['channel'] = self.settings.tach_channel
            quality['pulses'] = self.angle.pulses
        if self.tracker is not None:
            quality['channel'] = self.line_channel
            quality['order'] = self.tracker.order
            quality['tracked_fraction'] = self.tracker.tracked_fraction
        if self.source == 'constant':
            quality['speed_rpm'] = self.settings.speed_rpm
        return quality

    @property
    def started(self) -> bool:
        """Return True once the monitors have taken samples since the last (re)start."""
        return self._origin is not None

    def restart(self) -> None:
        """Forget the angle, the averages and the frames: tracking starts at the next block."""
        self._origin = None
        self._last_angle_index = None  # a source's silence counts from the restart (a gap)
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
        self._last_angle_index = self._origin + round(t * self.fs)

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
            self.settings.tach_channel if self._tach_column is not None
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
        if self._last_angle_index is None:
            self._last_angle_index = index  # the source's silence counts from here
        if self._tach_column is not None:
            if self.angle.add_tach(data[:, self._tach_column]):
                self._last_angle_index = index + data.shape[0]
        elif self.tracker is not None and self._line_column is not None:
            t, theta = self.tracker.add(data[:, self._line_column])
            if t.size:
                self.angle.add_encoder(t, theta)
        elif self.source == 'constant' and self.settings.speed_rpm > 0:
            self._samples += data.shape[0]
            t_end = self._samples / self.fs
            self.angle.add_encoder(
                np.array([t_end]), np.array([2 * math.pi * self.settings.speed_rpm / 60 * t_end])
            )
        if (
            self.auto
            and self.source in ('tach', 'encoder')
            and (self.source == 'encoder' or self.angle.pulses == 0)
            and index + data.shape[0] - self._last_angle_index > ANGLE_SILENCE_S * self.fs
        ):
            # A tach that stops mid-run may be a stopped pump; one that never gave a pulse,
            # and an encoder that falls silent, give no angle: the next source takes over.
            self._fall_back(index + data.shape[0])
            return [], []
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


def _first_reason(source: str, settings: TsaSettings) -> str:
    """Return why ``auto`` took ``source`` first."""
    return {
        'tach': f'the stream has the tach channel {settings.tach_channel!r}',
        'encoder': 'encoder/joint_states is published (no tach channel)',
        'constant': f'no tach, no encoder; speed_rpm {settings.speed_rpm:g} given',
        'tacholess': 'no tach, no encoder, no speed_rpm: the mesh line of the vibration',
    }[source]


def resolve_angle_source(
    params: Params | TsaSettings, info: StreamInfo, encoder_available: bool
) -> str:
    """Return the angle source in force (``auto``: the first that the stream offers).

    The order for ``auto``: the tach channel, encoder readings, a given constant
    ``speed_rpm``, the tacholess estimate from the vibration.
    """
    settings = TsaSettings.of(params)
    source = settings.angle_source
    if source != 'auto':
        return source
    if settings.tach_channel in info.channel_names:
        return 'tach'
    if encoder_available:
        return 'encoder'
    if settings.speed_rpm > 0:
        return 'constant'
    return 'tacholess'
