"""The block sequencer: the one place that turns stamped DAQ blocks into a sample stream.

Live nodes and the offline replay both hand every ``daq/info`` and ``daq/frames`` message to
a :class:`BlockSequencer` and act on the events it returns. It alone decides

- which stream sample a block starts at (``round((stamp - t0) * fs)``, t0 = the segment's
  first block),
- what is a gap (a block that starts after the previous one ended), an out-of-order or
  duplicate block (starts before), a block with NaN/inf samples or the wrong channels,
- what happens to blocks that arrive before the first stream description (held, up to a
  limit, and released in order once it comes),
- when a new segment starts (a ``daq/info`` that differs from the current one).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gerotor_ros.core.errors import SignalError
from gerotor_ros.core.stream import StreamInfo

BLOCKS_HELD_BEFORE_INFO = 256
"""Blocks held while waiting for the first ``daq/info`` (~5 s at 1024 / 51.2 kHz).

The latched ``daq/info`` can reach a new subscriber a little after the first frames of a
running source (live), or be logged after them (a bag).
"""


@dataclass(frozen=True)
class Segment:
    """A new stream description is in force; sample indices restart at 0 with it."""

    info: StreamInfo
    number: int


@dataclass(frozen=True)
class Gap:
    """``missing`` samples are absent before stream sample ``index + missing``."""

    index: int
    missing: int


@dataclass(frozen=True)
class Block:
    """A checked block: ``data`` (n, channels) starts at stream sample ``index``.

    ``invalid`` names channels whose samples in this block were NaN/inf (set to 0 in
    ``data``): their sensors are faulty there and nothing is computed from them.
    """

    index: int
    stamp_ns: int
    data: NDArray[np.float32]
    invalid: tuple[str, ...] = ()


@dataclass(frozen=True)
class Rejected:
    """A message that was not used, with the kind (a short counter name) and why.

    ``channels`` names the channels at fault when only some are (NaN/inf samples).
    """

    kind: str
    reason: str
    channels: tuple[str, ...] = ()


Event = Segment | Gap | Block | Rejected


@dataclass(frozen=True)
class EventHandlers:
    """What a consumer of the sequencer does with each kind of event.

    The live nodes' stream input and the offline pipeline both hand the sequencer's events
    to :meth:`dispatch`, so they take them apart alike.
    """

    segment: Callable[[Segment], None]
    block: Callable[[Block], None]
    gap: Callable[[Gap], None]
    rejected: Callable[[Rejected], None]

    def dispatch(self, events: Iterable[Event]) -> None:
        """Call the handler of each event's kind, in the order of ``events``."""
        for event in events:
            if isinstance(event, Block):  # first: nearly every event is one
                self.block(event)
            elif isinstance(event, Gap):
                self.gap(event)
            elif isinstance(event, Segment):
                self.segment(event)
            elif isinstance(event, Rejected):
                self.rejected(event)


JUMP_S = 1.0
"""A block stamped this much away from where the stream should be is held until confirmed."""

CONFIRM_BLOCKS = 3
"""Contiguous blocks after a stamp jump that make it the new clock."""


def _length(data: NDArray[np.float32] | int) -> int:
    return data if isinstance(data, int) else int(data.shape[0])


class StreamClock:
    """Stamp <-> sample index of one segment, and where the next block should start.

    Parameters
    ----------
    fs : float
        Sample rate of the segment (Hz).
    """

    def __init__(self, fs: float) -> None:
        self.fs = fs
        self.t0_ns: int | None = None
        self.next_index = 0

    def index_of(self, stamp_ns: int) -> int:
        """Return the stream sample at ``stamp_ns`` (the first stamp seen is sample 0)."""
        if self.t0_ns is None:
            self.t0_ns = stamp_ns
        return round((stamp_ns - self.t0_ns) * self.fs * 1e-9)

    def index_to_ns(self, index: int) -> int:
        """Return the stamp (ns) of stream sample ``index``."""
        if self.t0_ns is None:
            raise SignalError('the stream has no samples yet: no stamp to convert')
        return self.t0_ns + round(index * 1e9 / self.fs)


class BlockSequencer:
    """Map ``daq/info`` + ``daq/frames`` messages to :data:`Event` lists (see module doc).

    Parameters
    ----------
    hold_limit : int
        Blocks held before the first ``daq/info``; later ones are rejected.

    Attributes
    ----------
    info : StreamInfo or None
        The description in force.
    blocks, gaps, missing_samples : int
        Blocks passed on, gaps found and samples lost in them, over all segments.
    rejected : dict
        Count of rejected messages per kind.
    """

    def __init__(self, hold_limit: int = BLOCKS_HELD_BEFORE_INFO) -> None:
        self.hold_limit = hold_limit
        self.info: StreamInfo | None = None
        self.clock: StreamClock | None = None
        self.segments = 0
        self.blocks = 0
        self.gaps = 0
        self.missing_samples = 0
        self.rejected: dict[str, int] = {}
        self.last_rejection = ''
        self._held: deque[tuple[int, list[str], NDArray[np.float32]]] = deque()
        self._suspects: list[tuple[int, NDArray[np.float32] | int]] = []
        self._invalid: dict[int, tuple[str, ...]] = {}  # stamp -> NaN channels of a block

    def add_info_json(self, text: str) -> list[Event]:
        """Parse a ``daq/info`` JSON text and apply it (see :meth:`add_info`)."""
        try:
            info = StreamInfo.from_json(text)
        except SignalError as exc:
            return [self._reject('bad daq/info', f'daq/info ignored: {exc}')]
        return self.add_info(info)

    def add_info(self, info: StreamInfo) -> list[Event]:
        """Apply a stream description; a changed one starts a new segment.

        The same description again (a latched topic re-delivered, a bag with it twice)
        changes nothing. Blocks held before the first description are released after it.
        """
        if info == self.info:
            return []
        self.info = info
        self.clock = StreamClock(info.sample_rate_hz)
        self._suspects = []
        self.segments += 1
        events: list[Event] = [Segment(info, self.segments)]
        held, self._held = self._held, deque()
        for stamp_ns, names, data in held:
            events += self.add_block(stamp_ns, names, data)
        return events

    def add_block(self, stamp_ns: int, names: list[str], data: NDArray[np.float32]) -> list[Event]:
        """Place one block of samples (n, channels) with its channel names and stamp (ns)."""
        if self.info is None or self.clock is None:
            if len(self._held) < self.hold_limit:
                self._held.append((stamp_ns, names, data))
                return []
            return [
                self._reject(
                    'block before daq/info',
                    f'daq/frames without daq/info: {self.hold_limit} blocks held, block dropped',
                )
            ]
        if names != self.info.channel_names:
            return [
                self._reject(
                    'malformed block',
                    f'block channels {names} differ from daq/info {self.info.channel_names}',
                )
            ]
        if data.ndim != 2 or data.shape[0] == 0:
            return [self._reject('malformed block', f'block of shape {data.shape} has no samples')]
        if not np.isfinite(data).all():
            finite = np.isfinite(data)
            bad = int(np.count_nonzero(~finite))
            column_ok = np.asarray(finite.all(axis=0))
            channels = tuple(n for n, ok in zip(names, column_ok.tolist()) if not ok)
            if not column_ok.any():
                # Dropped whole: the next block then opens a gap, and tracking restarts there.
                return [
                    self._reject(
                        'NaN/inf block',
                        f'block at {stamp_ns} ns dropped: {bad} NaN/inf samples in every channel',
                        channels,
                    )
                ]
            # One bad channel must not blind the others: its column is zeroed and named.
            cleaned = data.copy()
            cleaned[:, ~column_ok] = 0.0
            self._invalid[stamp_ns] = channels
            notice = self._reject(
                'NaN/inf channel',
                f'block at {stamp_ns} ns: {bad} NaN/inf samples in {", ".join(channels)} '
                '(not analysed there; the other channels are)',
                channels,
            )
            return [notice, *self.place(stamp_ns, cleaned)]
        return self.place(stamp_ns, data)

    def place(self, stamp_ns: int, data: NDArray[np.float32] | int) -> list[Event]:
        """Place a checked block, or just a block length (samples), in the stream.

        Tools that only count (the recorder, ``bag info``) pass the length: they get the
        same gaps and rejections as the nodes, without decoding samples. A block whose
        stamp jumps more than ``JUMP_S`` from where the stream should be is held: if the
        stream goes on where it was, the block was a stamp outlier and is rejected; if
        ``CONFIRM_BLOCKS`` blocks follow it contiguously, the clock really jumped: forward
        is a gap, backward starts a new segment (nothing is dropped).
        """
        clock = self.clock
        if clock is None:
            return []
        if clock.t0_ns is None:
            return self._accept(stamp_ns, data)
        index = clock.index_of(stamp_ns)
        if self._suspects:
            last_stamp, last_data = self._suspects[-1]
            last_end = clock.index_of(last_stamp) + _length(last_data)
            if index == last_end:
                self._suspects.append((stamp_ns, data))
                if len(self._suspects) >= CONFIRM_BLOCKS:
                    return self._confirm_jump()
                return []
            events = self._drop_suspects()
            return events + self.place(stamp_ns, data)
        if abs(index - clock.next_index) > JUMP_S * clock.fs:
            self._suspects = [(stamp_ns, data)]
            return []
        return self._accept(stamp_ns, data)

    def finish(self) -> list[Event]:
        """Return what is still held at the end of the stream (unconfirmed jumps: rejected)."""
        return self._drop_suspects()

    def _accept(self, stamp_ns: int, data: NDArray[np.float32] | int) -> list[Event]:
        clock = self.clock
        assert clock is not None
        index = clock.index_of(stamp_ns)
        if index < clock.next_index:
            self._invalid.pop(stamp_ns, None)
            return [
                self._reject(
                    'out-of-order block',
                    f'block at {stamp_ns} ns starts {clock.next_index - index} samples before '
                    'the end of the previous one: dropped',
                )
            ]
        events: list[Event] = []
        if index > clock.next_index:
            self.gaps += 1
            self.missing_samples += index - clock.next_index
            events.append(Gap(clock.next_index, index - clock.next_index))
        clock.next_index = index + _length(data)
        self.blocks += 1
        if not isinstance(data, int):
            events.append(Block(index, stamp_ns, data, self._invalid.pop(stamp_ns, ())))
        return events

    def _confirm_jump(self) -> list[Event]:
        clock = self.clock
        assert clock is not None and self.info is not None
        held, self._suspects = self._suspects, []
        events: list[Event] = []
        if clock.index_of(held[0][0]) < clock.next_index:
            # The source clock stepped back: a new segment, its samples counted afresh.
            self.clock = StreamClock(self.info.sample_rate_hz)
            self.segments += 1
            events.append(Segment(self.info, self.segments))
        for stamp_ns, data in held:
            events += self._accept(stamp_ns, data)
        return events

    def _drop_suspects(self) -> list[Event]:
        held, self._suspects = self._suspects, []
        for stamp_ns, _ in held:
            self._invalid.pop(stamp_ns, None)
        return [
            self._reject(
                'outlier stamp',
                f'block stamped {stamp_ns} ns is off the stream clock by more than '
                f'{JUMP_S:g} s and the stream did not follow it: dropped',
            )
            for stamp_ns, _ in held
        ]

    def index_to_ns(self, index: int) -> int:
        """Return the stamp (ns) of sample ``index`` of the current segment."""
        if self.clock is None:
            raise SignalError('no daq/info yet: no stamp to convert')
        return self.clock.index_to_ns(index)

    def _reject(self, kind: str, reason: str, channels: tuple[str, ...] = ()) -> Rejected:
        self.rejected[kind] = self.rejected.get(kind, 0) + 1
        self.last_rejection = reason
        return Rejected(kind, reason, channels)
