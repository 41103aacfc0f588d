"""Real DAQ sources on the ``daq/frames`` contract: lab files and hardware back ends.

File readers stream blocks (never the whole file): WAV/FLAC (soundfile), TDMS (npTDMS),
CSV; MATLAB files (scipy.io for v5, h5py for v7.3) are loaded whole, as MATLAB does.
Hardware back ends (NI-DAQmx, sound cards) are opened through their own libraries; a
missing library, driver or device is a :class:`SourceError` that names what is missing and
how to install it.
"""

from __future__ import annotations

import csv
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gerotor_ros.core.errors import GerotorError
from gerotor_ros.core.stream import ChannelInfo, StreamInfo, check_channel_name

FloatArray = NDArray[np.float64]


class SourceError(GerotorError):
    """A source cannot be opened or read; the message says what to do."""


@dataclass(frozen=True)
class ChannelSpec:
    """One channel of a source: where it comes from and how to calibrate it.

    Attributes
    ----------
    name : str
        Published channel name (``accel_x``, ``mic``, ``tach``, ...).
    unit : str
        Unit after calibration (``m/s^2``, ``Pa``, ``V``).
    source : str
        Where it comes from: a column index (WAV, sound card, CSV without header), a CSV
        column name, a TDMS ``group/channel`` path, or a DAQ physical channel (``Dev1/ai0``).
    scale : float
        Multiplier from the raw value to ``unit`` (units per full scale for WAV and sound
        cards, where raw samples are in [-1, 1]; units per volt for DAQ voltages).
    sensitivity_mv : float
        Sensor sensitivity (mV per unit) for IEPE inputs and the channel info; 0 if unknown.
    """

    name: str
    unit: str
    source: str
    scale: float = 1.0
    sensitivity_mv: float = 0.0


def parse_channel_map(entries: Sequence[str]) -> list[ChannelSpec]:
    """Parse ``name:unit:source[:scale[:sensitivity_mv]]`` entries (one per channel).

    Raises
    ------
    SourceError
        Naming the malformed entry.
    """
    out = []
    for entry in entries:
        parts = entry.split(':')
        if len(parts) < 3:
            raise SourceError(
                f'channel map entry {entry!r}: expected name:unit:source[:scale[:sensitivity_mv]]'
            )
        try:
            scale = float(parts[3]) if len(parts) > 3 and parts[3] else 1.0
            sens = float(parts[4]) if len(parts) > 4 and parts[4] else 0.0
        except ValueError:
            raise SourceError(
                f'channel map entry {entry!r}: scale and sensitivity must be numbers'
            ) from None
        try:
            check_channel_name(parts[0])
        except GerotorError as exc:
            raise SourceError(f'channel map entry {entry!r}: {exc}') from None
        out.append(ChannelSpec(parts[0], parts[1], parts[2], scale, sens))
    names = [c.name for c in out]
    if not out or len(set(names)) != len(names):
        raise SourceError(f'channel map needs distinct channel names, got {names}')
    return out


def stream_info(
    channels: Sequence[ChannelSpec], fs: float, block: int, source: str, **extra: Any
) -> StreamInfo:
    """Return the ``daq/info`` description of a source."""
    infos = tuple(
        ChannelInfo(
            c.name, c.unit, c.sensitivity_mv or None, f'mV/{c.unit}' if c.sensitivity_mv else None
        )
        for c in channels
    )
    return StreamInfo(float(fs), int(block), infos, source, dict(extra))


def _column(spec: ChannelSpec, width: int, what: str) -> int:
    try:
        index = int(spec.source)
    except ValueError:
        raise SourceError(
            f'channel {spec.name}: {what} channels are numbered, got {spec.source!r}'
        ) from None
    if not 0 <= index < width:
        raise SourceError(
            f'channel {spec.name}: column {index} does not exist ({width} in the {what})'
        )
    return index


class FileSource:
    """Stream a lab recording (WAV, TDMS or CSV) as calibrated blocks.

    Parameters
    ----------
    path : Path
        The recording; the kind comes from the extension (``.wav``, ``.flac``, ``.tdms``,
        ``.csv``).
    channels : sequence of ChannelSpec
        Which columns/channels to publish, with their calibration.
    block_size : int
        Samples per block.
    sample_rate_hz : float
        Needed for CSV files without a time column (0 = from the file).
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
        kind = self.path.suffix.lower()
        if kind in ('.wav', '.flac'):
            self._open_sound()
        elif kind == '.tdms':
            self._open_tdms(sample_rate_hz)
        elif kind == '.csv':
            self._open_csv(sample_rate_hz)
        elif kind == '.mat':
            self._open_mat(sample_rate_hz)
        else:
            raise SourceError(
                f'{self.path}: unknown recording type {kind!r} '
                '(use .wav, .flac, .tdms, .csv or .mat)'
            )
        self.info = stream_info(self.channels, self.fs, block_size, 'file', file=str(self.path))

    def _open_sound(self) -> None:
        try:
            import soundfile
        except ImportError:
            raise SourceError('WAV files need soundfile: pip install soundfile') from None
        try:
            meta = soundfile.info(str(self.path))
        except RuntimeError as exc:
            raise SourceError(f'{self.path}: not a readable sound file: {exc}') from None
        self.fs = float(meta.samplerate)
        self._columns = [_column(c, meta.channels, 'sound file') for c in self.channels]

        def blocks() -> Iterator[FloatArray]:
            for raw in soundfile.blocks(
                str(self.path), blocksize=self.block_size, dtype='float64', always_2d=True
            ):
                yield raw[:, self._columns] * self._scales

        self._blocks = blocks

    def _open_tdms(self, fs: float) -> None:
        try:
            from nptdms import TdmsFile
        except ImportError:
            raise SourceError('TDMS files need npTDMS: pip install npTDMS') from None
        try:
            handle = TdmsFile.open(str(self.path))
        except Exception as exc:  # npTDMS raises several kinds on a bad file
            raise SourceError(f'{self.path}: not a readable TDMS file: {exc}') from None
        tdms = []
        for c in self.channels:
            group, _, name = c.source.partition('/')
            try:
                tdms.append(handle[group][name])
            except KeyError:
                known = [f'{g.name}/{ch.name}' for g in handle.groups() for ch in g.channels()]
                raise SourceError(
                    f'channel {c.name}: no TDMS channel {c.source!r}; the file has {known}'
                ) from None
        increment = tdms[0].properties.get('wf_increment')
        self.fs = float(fs) if fs else (1.0 / float(increment) if increment else 0.0)
        if not self.fs > 0:
            raise SourceError(f'{self.path}: no wf_increment property: give sample_rate_hz')
        lengths = {len(ch) for ch in tdms}
        n = min(lengths)

        def blocks() -> Iterator[FloatArray]:
            for start in range(0, n, self.block_size):
                stop = min(start + self.block_size, n)
                yield (
                    np.column_stack([ch[start:stop] for ch in tdms]).astype(np.float64)
                    * self._scales
                )
            handle.close()

        self._blocks = blocks

    def _open_csv(self, fs: float) -> None:
        with self.path.open(newline='') as handle:
            header = next(csv.reader(handle), None)
        if header is None:
            raise SourceError(f'{self.path}: empty CSV file')
        has_header = any(not _is_number(h) for h in header)
        names = [h.strip() for h in header] if has_header else [str(i) for i in range(len(header))]
        cols = []
        for c in self.channels:
            if c.source in names:
                cols.append(names.index(c.source))
            else:
                cols.append(_column(c, len(names), 'CSV file'))
        self._columns = cols
        time_col = names.index('time_s') if 'time_s' in names else None
        if fs:
            self.fs = float(fs)
        elif time_col is not None:
            t = np.loadtxt(
                self.path,
                delimiter=',',
                skiprows=1 if has_header else 0,
                usecols=[time_col],
                max_rows=1000,
            )
            steps = np.diff(t)
            if t.size < 2 or np.any(steps <= 0):
                raise SourceError(f'{self.path}: time_s must increase')
            # Over the whole span: times printed with few decimals round every step.
            self.fs = (t.size - 1) / float(t[-1] - t[0])
        else:
            raise SourceError(f'{self.path}: no time_s column: give sample_rate_hz')

        def blocks() -> Iterator[FloatArray]:
            with self.path.open(newline='') as handle:
                reader = csv.reader(handle)
                if has_header:
                    next(reader)
                rows: list[list[float]] = []
                for line, row in enumerate(reader, start=2 if has_header else 1):
                    try:
                        rows.append([float(row[i]) for i in cols])
                    except (ValueError, IndexError):
                        raise SourceError(
                            f'{self.path}: line {line} is not numeric in the mapped columns'
                        ) from None
                    if len(rows) == self.block_size:
                        yield np.asarray(rows) * self._scales
                        rows = []
                if rows:
                    yield np.asarray(rows) * self._scales

        self._blocks = blocks

    def _open_mat(self, fs: float) -> None:
        variables = _mat_variables(self.path)
        columns = []
        for c in self.channels:
            name, _, col = c.source.partition('/')
            if name not in variables:
                known = sorted(k for k, v in variables.items() if np.asarray(v).size > 1)
                raise SourceError(
                    f'channel {c.name}: no variable {name!r} in {self.path}; it has {known}'
                )
            data = np.asarray(variables[name], dtype=np.float64)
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
        self.fs = rate
        n = min(c.size for c in columns)
        table = np.column_stack([c[:n] for c in columns])

        def blocks() -> Iterator[FloatArray]:
            for start in range(0, n, self.block_size):
                yield table[start : start + self.block_size] * self._scales

        self._blocks = blocks

    @property
    def _scales(self) -> FloatArray:
        return np.array([c.scale for c in self.channels])

    def blocks(self) -> Iterator[FloatArray]:
        """Yield calibrated blocks of shape (block_size, channels); the last may be shorter."""
        return self._blocks()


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


# ---- hardware back ends ---------------------------------------------------------------


def nidaqmx_plan(
    channels: Sequence[ChannelSpec], fs: float, iepe_current_a: float = 0.004
) -> list[dict[str, Any]]:
    """Return the NI-DAQmx channel configuration of ``channels`` (no driver needed).

    Accelerometers (unit m/s^2) are IEPE accelerometer channels with internal current
    excitation and their sensitivity; microphones (Pa) are IEPE microphone channels; anything
    else (the tach) is a plain voltage input. Each entry names the nidaqmx ``add_ai_*``
    method and its keyword arguments.
    """
    import nidaqmx.constants as c

    plan = []
    for ch in channels:
        if ch.unit == 'm/s^2':
            if not ch.sensitivity_mv > 0:
                raise SourceError(
                    f'channel {ch.name}: an IEPE accelerometer needs its sensitivity '
                    '(mV per m/s^2)'
                )
            full_scale = 5000.0 / ch.sensitivity_mv  # +-5 V input range, in m/s^2
            kwargs = dict(
                name_to_assign_to_channel=ch.name,
                min_val=-full_scale,
                max_val=full_scale,
                units=c.AccelUnits.METERS_PER_SECOND_SQUARED,
                sensitivity=ch.sensitivity_mv * 9.80665,  # DAQmx takes mV/g
                sensitivity_units=c.AccelSensitivityUnits.MILLIVOLTS_PER_G,
                current_excit_source=c.ExcitationSource.INTERNAL,
                current_excit_val=iepe_current_a,
            )
            plan.append(
                {'method': 'add_ai_accel_chan', 'physical_channel': ch.source, 'kwargs': kwargs}
            )
        elif ch.unit == 'Pa':
            kwargs = dict(
                name_to_assign_to_channel=ch.name,
                units=c.SoundPressureUnits.PA,
                mic_sensitivity=ch.sensitivity_mv or 50.0,
                max_snd_press_level=140.0,
                current_excit_source=c.ExcitationSource.INTERNAL,
                current_excit_val=iepe_current_a,
            )
            plan.append(
                {
                    'method': 'add_ai_microphone_chan',
                    'physical_channel': ch.source,
                    'kwargs': kwargs,
                }
            )
        else:
            kwargs = dict(name_to_assign_to_channel=ch.name, min_val=-10.0, max_val=10.0)
            plan.append(
                {'method': 'add_ai_voltage_chan', 'physical_channel': ch.source, 'kwargs': kwargs}
            )
    return plan


def nidaqmx_encoder_plan(
    counter: str, lines: int, rate_hz: float, clock_source: str
) -> dict[str, Any]:
    """Return the NI-DAQmx configuration of an angular encoder on ``counter`` (no driver needed).

    x4 quadrature decoding in radians, sampled by ``clock_source`` (a counter input needs an
    external sample clock, e.g. ``/Dev1/ai/SampleClock`` of a running AI task) at ``rate_hz``.
    """
    import nidaqmx.constants as c

    if lines < 1:
        raise SourceError(f'encoder lines must be >= 1, got {lines}')
    return {
        'channel': dict(
            counter=counter,
            decoding_type=c.EncoderType.X_4,
            units=c.AngleUnits.RADIANS,
            pulses_per_rev=lines,
            initial_angle=0.0,
        ),
        'timing': dict(
            rate=rate_hz,
            source=clock_source,
            sample_mode=c.AcquisitionType.CONTINUOUS,
            samps_per_chan=max(int(rate_hz), 1000),
        ),
    }


class NidaqmxSource:
    """Hardware-timed continuous acquisition on an NI-DAQmx device."""

    def __init__(self, channels: Sequence[ChannelSpec], fs: float, block_size: int) -> None:
        try:
            import nidaqmx
            from nidaqmx.constants import AcquisitionType
            from nidaqmx.errors import DaqError, DaqNotFoundError
            from nidaqmx.stream_readers import AnalogMultiChannelReader
        except ImportError:
            raise SourceError(
                'the nidaqmx back end needs the nidaqmx package: pip install nidaqmx'
            ) from None
        self.channels = list(channels)
        try:
            # The driver first: without it nothing else matters.
            self.task = nidaqmx.Task()
        except DaqNotFoundError:
            raise SourceError(
                'NI-DAQmx driver not found: install it from ni.com '
                '(Linux: python -m nidaqmx installdriver)'
            ) from None
        try:
            plan = nidaqmx_plan(self.channels, fs)
        except SourceError:
            self.task.close()
            raise
        try:
            for entry in plan:
                getattr(self.task.ai_channels, entry['method'])(
                    entry['physical_channel'], **entry['kwargs']
                )
            self.task.timing.cfg_samp_clk_timing(
                fs, sample_mode=AcquisitionType.CONTINUOUS, samps_per_chan=8 * block_size
            )
            self.reader = AnalogMultiChannelReader(self.task.in_stream)
            self.task.start()
        except DaqError as exc:
            self.task.close()
            raise SourceError(f'NI-DAQmx could not start the acquisition: {exc}') from None
        self.fs = fs
        self.block_size = block_size
        self.info = stream_info(self.channels, fs, block_size, 'nidaqmx')
        self._buffer = np.empty((len(self.channels), block_size))

    def read(self) -> FloatArray:
        """Block until the next block is acquired; return it (block_size, channels)."""
        self.reader.read_many_sample(
            self._buffer, number_of_samples_per_channel=self.block_size, timeout=10.0
        )
        return np.asarray(self._buffer.T * np.array([c.scale for c in self.channels]))

    def close(self) -> None:
        """Stop the task."""
        self.task.close()


class SoundCardSource:
    """A sound card through sounddevice (PortAudio), samples calibrated per full scale."""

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
        width = max(_column(c, 64, 'sound card') for c in self.channels) + 1
        self._columns = [int(c.source) for c in self.channels]
        try:
            self.stream = sounddevice.InputStream(
                samplerate=fs,
                blocksize=block_size,
                channels=width,
                dtype='float32',
                device=device or None,
            )
            self.stream.start()
        except Exception as exc:  # PortAudio errors
            raise SourceError(f'sound card could not start: {exc}') from None
        self.fs = fs
        self.block_size = block_size
        self.info = stream_info(self.channels, fs, block_size, 'sounddevice')

    def read(self) -> FloatArray:
        """Block until the next block; return it calibrated (block_size, channels)."""
        data, _overflow = self.stream.read(self.block_size)
        scales = np.array([c.scale for c in self.channels])
        calibrated: FloatArray = np.asarray(data[:, self._columns], dtype=np.float64) * scales
        return calibrated

    def close(self) -> None:
        """Stop the stream."""
        self.stream.close()
