"""The one interface of every source: :class:`Source`, on the ``daq/frames`` contract.

A file and a DAQ differ in one thing only: a file ends, a DAQ does not. Both therefore
deliver their samples through ``blocks()``, an iterator of calibrated blocks that a file
ends at its last sample and a DAQ ends only when it is closed. ``blocks()`` called again
starts a file from its first sample (``loop``) and goes on with a DAQ's live stream (after
a read error, say).
"""

from __future__ import annotations

from collections.abc import Iterator
from types import TracebackType
from typing import Protocol, TypeVar, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from gerotor_ros.core.stream import StreamInfo

FloatArray = NDArray[np.float64]
"""A calibrated block: shape (samples, channels), in the units of the channel map."""

_S = TypeVar('_S', bound='SourceBase')


@runtime_checkable
class Source(Protocol):
    """What the ``daq`` node and ``gerotor bag import`` need from a source.

    Attributes
    ----------
    info : StreamInfo
        The ``daq/info`` description of the stream: sample rate (Hz), block size
        (samples), channels with their units, the kind of source.
    """

    @property
    def info(self) -> StreamInfo:
        """The ``daq/info`` description of the stream."""
        ...

    def start(self) -> None:
        """Start the acquisition (hardware clocks run from here); a second call does nothing.

        Raises
        ------
        SourceError
            If the device cannot start, naming what is wrong.
        """
        ...

    def blocks(self) -> Iterator[FloatArray]:
        """Yield calibrated blocks of shape (``info.block_size``, channels).

        Starts the source if :meth:`start` was not called. A file's iterator ends after its
        last block, which may be shorter; a device's ends when the source is closed.

        Raises
        ------
        SourceError
            If a file turns out unreadable part way (a non-numeric CSV line, ...).
        """
        ...

    def close(self) -> None:
        """Release the file or the device; a second call does nothing."""
        ...

    def __enter__(self) -> Source:
        """Start the source and return it."""
        ...

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        """Close the source."""
        ...


class SourceBase:
    """The context manager and the idempotent start/close that every source shares.

    Subclasses set ``info`` and implement ``blocks()``; ``_start()`` and ``_close()`` hold
    what the device needs (nothing for a file).
    """

    info: StreamInfo
    _started: bool = False
    _closed: bool = False

    def start(self) -> None:
        """Start the acquisition; a second call does nothing."""
        if not self._started:
            self._start()
            self._started = True

    def close(self) -> None:
        """Release the file or the device; a second call does nothing."""
        if not self._closed:
            self._closed = True
            self._close()

    def _start(self) -> None:
        """Start the device (a file has nothing to start)."""

    def _close(self) -> None:
        """Release the device (a file reader opens its file per ``blocks()`` call)."""

    def __enter__(self: _S) -> _S:
        """Start the source and return it."""
        self.start()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        """Close the source."""
        self.close()
