"""A sound card as a source, through sounddevice (PortAudio).

Samples arrive in [-1, 1] of full scale; each channel's ``scale`` is its units per full
scale. Columns of the channel map number the card's input channels from 0.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence

import numpy as np

from gerotor_ros.sources.base import FloatArray, SourceBase
from gerotor_ros.sources.channels import ChannelSpec, column_index, scales, stream_info
from gerotor_ros.sources.errors import SourceError

MAX_CHANNELS = 64
"""The highest channel count a sound card is asked for (a column beyond is a map error)."""


class SoundCardSource(SourceBase):
    """A sound card through sounddevice (PortAudio), samples calibrated per full scale.

    The input stream is opened here (so a missing PortAudio or device shows at once) and
    started by :meth:`start`.

    Parameters
    ----------
    channels : sequence of ChannelSpec
        ``source`` is the input channel number; ``scale`` the units per full scale.
    fs : float
        Sample rate (Hz).
    block_size : int
        Samples per block.
    device : str
        sounddevice device name or number; empty = the default input.

    Raises
    ------
    SourceError
        If sounddevice or PortAudio is missing, there is no input device, or the stream
        cannot be opened.
    """

    def __init__(
        self, channels: Sequence[ChannelSpec], fs: float, block_size: int, device: str = ''
    ) -> None:
        try:
            import sounddevice
        except ImportError:
            raise SourceError(
                'the sounddevice back end needs the sounddevice package: pip install sounddevice'
            ) from None
        except OSError as exc:
            raise SourceError(
                f'sounddevice: {exc}: install PortAudio (Debian/Ubuntu: apt install libportaudio2)'
            ) from None
        inputs = [d for d in sounddevice.query_devices() if d['max_input_channels'] > 0]
        if not inputs:
            raise SourceError(
                'no sound card input device found (sounddevice.query_devices() lists none)'
            )
        self.channels = list(channels)
        width = max(column_index(c, MAX_CHANNELS, 'sound card') for c in self.channels) + 1
        self._columns = [int(c.source) for c in self.channels]
        try:
            self.stream = sounddevice.InputStream(
                samplerate=fs,
                blocksize=block_size,
                channels=width,
                dtype='float32',
                device=device or None,
            )
        except Exception as exc:  # PortAudio errors
            raise SourceError(f'sound card could not start: {exc}') from None
        self.fs = fs
        self.block_size = block_size
        self.info = stream_info(self.channels, fs, block_size, 'sounddevice')
        self._scales = scales(self.channels)

    def _start(self) -> None:
        try:
            self.stream.start()
        except Exception as exc:  # PortAudio errors
            self.stream.close()
            self._closed = True  # released: close() has nothing left to do
            raise SourceError(f'sound card could not start: {exc}') from None

    def read(self) -> FloatArray:
        """Block until the next block; return it calibrated (block_size, channels)."""
        data, _overflow = self.stream.read(self.block_size)
        calibrated: FloatArray = (
            np.asarray(data[:, self._columns], dtype=np.float64) * self._scales
        )
        return calibrated

    def blocks(self) -> Iterator[FloatArray]:
        """Yield the live stream block by block until the source is closed."""
        self.start()
        while not self._closed:
            yield self.read()

    def _close(self) -> None:
        self.stream.close()
