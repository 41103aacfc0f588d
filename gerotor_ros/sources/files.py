"""Lab recordings as sources: WAV/FLAC, TDMS, CSV and MATLAB files.

File readers stream blocks (never the whole file): WAV/FLAC (soundfile), TDMS (npTDMS),
CSV; MATLAB files (scipy.io for v5, h5py for v7.3) are loaded whole, as MATLAB does.
:func:`open_file` picks the reader from the extension. A missing library is a
:class:`SourceError` that says what to install.
"""

from __future__ import annotations

import csv
import math
import warnings
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gerotor_ros.sources.base import FloatArray, SourceBase
from gerotor_ros.sources.channels import ChannelSpec, column_index, scales, stream_info
from gerotor_ros.sources.errors import SourceError


class FileSource(SourceBase):
    """Base of the file readers: a lab recording streamed as calibrated blocks.

    Parameters
    ----------
    path : Path
        The recording.
    channels : sequence of ChannelSpec
        Which columns/channels to publish, with their calibration.
    block_size : int
        Samples per block.
    sample_rate_hz : float
        Sample rate (Hz) for files that do not carry it (0 = from the file); a file's own
        rate is overridden when given.

    Attributes
    ----------
    fs : float
        Sample rate of the recording (Hz).
    notes : list of str
        What the reader noticed that the user should know (a file shorter than its header).
    info : StreamInfo
        ``daq/info`` of the stream, source ``file``.

    Raises
    ------
    SourceError
        If the file does not exist, cannot be read, or lacks a mapped channel.
    """

    def __init__(
        self,
        path: Path,
        channels: Sequence[ChannelSpec],
        block_size: int,
        sample_rate_hz: float = 0.0,
    ) -> None:
        self.path = Path(path)
        if not self.path.exists():
            raise SourceError(f'no recording at {self.path}')
        self.channels = list(channels)
        self.block_size = block_size
        self._scales = scales(self.channels)
        self.notes: list[str] = []  # what the reader noticed, for the user (a cut-off file)
        self.fs = self._open(sample_rate_hz)
        self.info = stream_info(self.channels, self.fs, block_size, 'file', file=str(self.path))

    def _open(self, fs: float) -> float:
        """Check the file against the channel map; return its sample rate (Hz)."""
        raise NotImplementedError

    def _read(self) -> Iterator[FloatArray]:
        """Yield the file's blocks from its first sample, calibrated."""
        raise NotImplementedError

    def blocks(self) -> Iterator[FloatArray]:
        """Yield calibrated blocks of shape (block_size, channels); the last may be shorter.

        Each call starts again from the first sample.
        """
        self.start()
        return self._read()


class SoundFileSource(FileSource):
    """A WAV or FLAC file through soundfile; samples in [-1, 1] times ``scale``."""

    def _open(self, fs: float) -> float:
        try:
            import soundfile
        except ImportError:
            raise SourceError('WAV files need soundfile: pip install soundfile') from None
        try:
            meta = soundfile.info(str(self.path))
        except RuntimeError as exc:
            raise SourceError(f'{self.path}: not a readable sound file: {exc}') from None
        self._columns = [column_index(c, meta.channels, 'sound file') for c in self.channels]
        self._soundfile = soundfile
        self._frames = int(meta.frames)
        declared = _wav_declared_frames(self.path)
        if declared is not None and declared > self._frames:
            # libsndfile reads a cut-off WAV up to its end without a word.
            self.notes.append(
                f'{self.path}: holds {self._frames} of the {declared} samples its header '
                f'announces ({self._frames / meta.samplerate:.3f} of '
                f'{declared / meta.samplerate:.3f} s): the file was cut off'
            )
        if fs and fs != meta.samplerate:
            self.notes.append(
                f'{self.path}: the header says {meta.samplerate:g} Hz; the given '
                f'{fs:g} Hz is not used'
            )
        # The header's rate is what the samples were taken at: sample_rate_hz is not used.
        return float(meta.samplerate)

    def _read(self) -> Iterator[FloatArray]:
        read = 0
        try:
            for raw in self._soundfile.blocks(
                str(self.path), blocksize=self.block_size, dtype='float64', always_2d=True
            ):
                read += raw.shape[0]
                yield raw[:, self._columns] * self._scales
        except RuntimeError as exc:  # libsndfile on a damaged or cut-off FLAC
            raise SourceError(
                f'{self.path}: damaged or cut off after {read} of {self._frames} samples ({exc})'
            ) from None


def _wav_declared_frames(path: Path) -> int | None:
    """Return the sample frames a WAV file's ``data`` chunk header declares (None: no WAV)."""
    try:
        with path.open('rb') as f:
            head = f.read(12)
            if len(head) < 12 or head[:4] != b'RIFF' or head[8:12] != b'WAVE':
                return None
            block_align = 0
            while chunk := f.read(8):
                if len(chunk) < 8:
                    return None
                size = int.from_bytes(chunk[4:], 'little')
                if chunk[:4] == b'fmt ':
                    fmt = f.read(size + size % 2)
                    block_align = int.from_bytes(fmt[12:14], 'little')
                elif chunk[:4] == b'data':
                    return size // block_align if block_align else None
                else:
                    f.seek(size + size % 2, 1)
    except OSError:
        return None
    return None


class TdmsSource(FileSource):
    """A TDMS file through npTDMS; channels named ``group/channel``."""

    def _open(self, fs: float) -> float:
        try:
            from nptdms import TdmsFile
        except ImportError:
            raise SourceError('TDMS files need npTDMS: pip install npTDMS') from None
        try:
            self._handle = TdmsFile.open(str(self.path))
        except Exception as exc:  # npTDMS raises several kinds on a bad file
            raise SourceError(f'{self.path}: not a readable TDMS file: {exc}') from None
        self._tdms = []
        for c in self.channels:
            group, _, name = c.source.partition('/')
            try:
                self._tdms.append(self._handle[group][name])
            except KeyError:
                known = [
                    f'{g.name}/{ch.name}' for g in self._handle.groups() for ch in g.channels()
                ]
                self._handle.close()
                raise SourceError(
                    f'channel {c.name}: no TDMS channel {c.source!r}; the file has {known}'
                ) from None
        increment = self._tdms[0].properties.get('wf_increment')
        rate = float(fs) if fs else (1.0 / float(increment) if increment else 0.0)
        if not rate > 0:
            self._handle.close()
            raise SourceError(f'{self.path}: no wf_increment property: give sample_rate_hz')
        self._n = min(len(ch) for ch in self._tdms)
        return rate

    def _read(self) -> Iterator[FloatArray]:
        for start in range(0, self._n, self.block_size):
            stop = min(start + self.block_size, self._n)
            yield (
                np.column_stack([ch[start:stop] for ch in self._tdms]).astype(np.float64)
                * self._scales
            )

    def _close(self) -> None:
        # The streaming reader keeps the file open: a second pass (loop) reads it again.
        self._handle.close()


class CsvSource(FileSource):
    """A CSV file: columns by header name or number; the rate from ``time_s`` if present."""

    def _open(self, fs: float) -> float:
        with self.path.open(newline='') as handle:
            header = next(csv.reader(handle), None)
        if header is None:
            raise SourceError(f'{self.path}: empty CSV file')
        self._has_header = any(not _is_number(h) for h in header)
        if self._has_header:
            names = [h.strip() for h in header]
        else:
            names = [str(i) for i in range(len(header))]
        cols = []
        for c in self.channels:
            if c.source in names:
                cols.append(names.index(c.source))
            else:
                cols.append(column_index(c, len(names), 'CSV file'))
        self._columns = cols
        time_col = names.index('time_s') if 'time_s' in names else None
        self._time_col = time_col
        if fs:
            return float(fs)
        if time_col is None:
            raise SourceError(f'{self.path}: no time_s column: give sample_rate_hz')
        try:
            with warnings.catch_warnings():  # an empty file is said below, not warned of
                warnings.simplefilter('ignore', UserWarning)
                t = np.atleast_1d(np.loadtxt(
                    self.path, delimiter=',', skiprows=1 if self._has_header else 0,
                    usecols=[time_col], max_rows=1000,
                ))  # fmt: skip
        except ValueError:
            raise SourceError(f'{self.path}: time_s is not numeric in its first rows') from None
        if t.size < 2:
            raise SourceError(f'{self.path}: {t.size} row(s) of samples: nothing to import')
        if np.any(np.diff(t) <= 0):
            raise SourceError(f'{self.path}: time_s must increase')
        # Over the whole span: times printed with few decimals round every step.
        return float((t.size - 1) / float(t[-1] - t[0]))

    def _read(self) -> Iterator[FloatArray]:
        with self.path.open(newline='') as handle:
            reader = csv.reader(handle)
            if self._has_header:
                next(reader)
            rows: list[list[float]] = []
            last_t = -math.inf
            for line, row in enumerate(reader, start=2 if self._has_header else 1):
                try:
                    rows.append([float(row[i]) for i in self._columns])
                    t = float(row[self._time_col]) if self._time_col is not None else math.inf
                except (ValueError, IndexError):
                    raise SourceError(
                        f'{self.path}: line {line} is not numeric in the mapped columns'
                    ) from None
                if self._time_col is not None:
                    if not t > last_t:  # a recording that steps back is two recordings
                        raise SourceError(
                            f'{self.path}: line {line}: time_s {t:g} does not increase '
                            f'(previous {last_t:g}); split the file where its clock restarts'
                        )
                    last_t = t
                if len(rows) == self.block_size:
                    yield np.asarray(rows) * self._scales
                    rows = []
            if rows:
                yield np.asarray(rows) * self._scales


class MatSource(FileSource):
    """A MATLAB file, loaded whole; channels named ``variable`` or ``variable/column``."""

    def _open(self, fs: float) -> float:
        variables = _mat_variables(self.path)
        columns = []
        for c in self.channels:
            name, _, col = c.source.partition('/')
            if name not in variables:
                known = sorted(k for k, v in variables.items() if np.asarray(v).size > 1)
                raise SourceError(
                    f'channel {c.name}: no variable {name!r} in {self.path}; it has {known}'
                )
            try:
                data = np.asarray(variables[name], dtype=np.float64)
            except (TypeError, ValueError):
                raise SourceError(
                    f'channel {c.name}: variable {name!r} of {self.path} is not numeric'
                ) from None
            if data.ndim == 1 or 1 in data.shape:
                columns.append(data.reshape(-1))
                continue
            # A matrix: samples along its longer axis; the column index after the slash.
            matrix = data if data.shape[0] >= data.shape[1] else data.T
            try:
                columns.append(matrix[:, int(col or 0)])
            except (ValueError, IndexError):
                raise SourceError(
                    f'channel {c.name}: {name!r} is a {matrix.shape[0]} x {matrix.shape[1]} '
                    f'matrix; name a column: {name}/0 .. {name}/{matrix.shape[1] - 1}'
                ) from None
        rate = float(fs) if fs else 0.0
        if not rate:
            for key in ('fs', 'Fs', 'FS', 'sample_rate', 'sample_rate_hz', 'SampleRate'):
                if key in variables and np.asarray(variables[key]).size == 1:
                    rate = float(np.asarray(variables[key]).reshape(-1)[0])
                    break
        if not rate > 0:
            raise SourceError(f'{self.path}: no fs variable: give sample_rate_hz')
        n = min(c.size for c in columns)
        self._table = np.column_stack([c[:n] for c in columns])
        return rate

    def _read(self) -> Iterator[FloatArray]:
        for start in range(0, self._table.shape[0], self.block_size):
            yield self._table[start : start + self.block_size] * self._scales


FILE_KINDS: dict[str, Callable[[Path, Sequence[ChannelSpec], int, float], FileSource]] = {
    '.wav': SoundFileSource,
    '.flac': SoundFileSource,
    '.tdms': TdmsSource,
    '.csv': CsvSource,
    '.mat': MatSource,
}
"""The reader of each extension (lower case)."""


def open_file(
    path: Path, channels: Sequence[ChannelSpec], block_size: int, sample_rate_hz: float = 0.0
) -> FileSource:
    """Open the recording at ``path`` with the reader of its extension.

    Parameters
    ----------
    path : Path
        ``.wav``, ``.flac``, ``.tdms``, ``.csv`` or ``.mat`` file.
    channels : sequence of ChannelSpec
        Which columns/channels to publish, with their calibration.
    block_size : int
        Samples per block.
    sample_rate_hz : float
        Sample rate (Hz) for CSV files without ``time_s``, TDMS files without
        ``wf_increment`` and MATLAB files without ``fs`` (0 = from the file).

    Raises
    ------
    SourceError
        If there is no file, its kind is unknown, or it cannot be read with that map.
    """
    path = Path(path)
    if not path.exists():
        raise SourceError(f'no recording at {path}')
    kind = path.suffix.lower()
    if kind not in FILE_KINDS:
        raise SourceError(
            f'{path}: unknown recording type {kind!r} (use .wav, .flac, .tdms, .csv or .mat)'
        )
    return FILE_KINDS[kind](path, channels, block_size, sample_rate_hz)


def _mat_variables(path: Path) -> dict[str, Any]:
    """Return the variables of a MATLAB file: v4-v7 through scipy.io, v7.3 through h5py."""
    from scipy import io as sio

    try:
        return {k: v for k, v in sio.loadmat(str(path)).items() if not k.startswith('__')}
    except NotImplementedError:
        pass  # v7.3: an HDF5 file
    except (ValueError, OSError) as exc:
        raise SourceError(f'{path}: not a readable MATLAB file: {exc}') from None
    try:
        import h5py
    except ImportError:
        raise SourceError(f'{path} is a MATLAB v7.3 file: pip install h5py') from None
    out: dict[str, Any] = {}
    with h5py.File(str(path), 'r') as handle:
        for key, item in handle.items():
            if isinstance(item, h5py.Dataset) and not key.startswith('#'):
                # MATLAB writes arrays column-major: h5py sees them transposed.
                out[key] = np.asarray(item[()]).T
    return out


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True
