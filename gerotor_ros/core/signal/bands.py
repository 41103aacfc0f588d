"""Band RMS in the frequency domain, Parseval-exact for the window used.

For a block ``x`` of ``N`` samples and window ``w`` the one-sided power spectrum is
normalised so that summing every bin gives ``mean((w*x)**2) / mean(w**2)``; with the
rectangular window that is exactly the time-domain mean square. Band values are the square
root of the bins summed inside the band, so ``rms1**2 + rms2**2 == rms_overall**2`` for
bands that split the axis.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gerotor_ros.core.errors import SignalError
from gerotor_ros.core.signal.weighting import a_weighting_power

P_REF_PA = 20e-6
"""Reference sound pressure for dB SPL (Pa)."""


@dataclass(frozen=True)
class Band:
    """A frequency band ``[low_hz, high_hz)`` with the name it is published under."""

    name: str
    low_hz: float
    high_hz: float


@functools.lru_cache(maxsize=32)
def window_function(name: str, n: int) -> NDArray[np.float64]:
    """Return a periodic analysis window of ``n`` samples (``'hann'`` or ``'rect'``).

    Windows are cached (frames of a stream share their length) and returned read-only.
    """
    if name == 'rect':
        w = np.ones(n)
    elif name == 'hann':
        w = np.asarray(0.5 - 0.5 * np.cos(2.0 * np.pi * np.arange(n) / n))
    else:
        raise SignalError(f'unknown window {name!r}; use "hann" or "rect"')
    w.setflags(write=False)
    return w


@functools.lru_cache(maxsize=32)
def _power_scale(window: str, n: int) -> NDArray[np.float64]:
    """Return the per-bin factor from |rfft(w x)|^2 to Parseval-normalised power (read-only).

    One-sided: every bin but DC (and Nyquist for even n) stands for two; divided by
    n * sum(w^2). The sum is a plain one, not np.dot: a BLAS call of this size wakes
    OpenBLAS's worker threads, whose spinning doubled the chain's CPU when numpy was
    imported before gerotor_ros.
    """
    w = window_function(window, n)
    scale = np.full(n // 2 + 1, 2.0)
    scale[0] = 1.0
    if n % 2 == 0:
        scale[-1] = 1.0
    scale /= n * float(np.sum(w * w))
    scale.setflags(write=False)
    return scale


def power_spectrum(
    x: NDArray[np.floating], fs: float, window: str = 'hann'
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Return the frequencies and the Parseval-normalised one-sided power per bin.

    Parameters
    ----------
    x : ndarray, shape (n,) or (n, channels)
        Samples along axis 0, in any unit ``u``.
    fs : float
        Sample rate in Hz.
    window : str
        ``'hann'`` (default) or ``'rect'``.

    Returns
    -------
    freqs : ndarray, shape (n // 2 + 1,)
        Bin frequencies in Hz.
    power : ndarray, shape (n // 2 + 1,) or (n // 2 + 1, channels)
        Mean-square contribution of each bin in ``u**2``; ``power.sum(0)`` equals
        ``mean((w*x)**2) / mean(w**2)``.

    Raises
    ------
    SignalError
        If ``x`` is empty or holds NaN or inf, or ``fs`` is not positive.
    """
    x = np.asarray(x, dtype=np.float64)
    n = x.shape[0]
    if n < 2:
        raise SignalError(f'band RMS needs at least 2 samples, got {n}')
    if not fs > 0:
        raise SignalError(f'sample rate must be positive, got {fs!r} Hz')
    if not np.all(np.isfinite(x)):
        raise SignalError(f'{int(np.count_nonzero(~np.isfinite(x)))} samples are NaN or inf')
    w = window_function(window, n)
    wx = x * (w if x.ndim == 1 else w[:, None])
    spectrum = np.fft.rfft(wx, axis=0)
    power = np.abs(spectrum) ** 2
    scale = _power_scale(window, n)
    power *= scale if x.ndim == 1 else scale[:, None]
    return np.asarray(np.fft.rfftfreq(n, 1.0 / fs), dtype=np.float64), power


def amplitude_from_power(
    power: NDArray[np.float64], n: int, window: str = 'hann'
) -> NDArray[np.float64]:
    """Return the peak amplitude per bin of a :func:`power_spectrum` of ``n`` samples.

    The inverse of the Parseval scaling, then the window's coherent gain: a tone of amplitude
    A on a bin reads A, as :func:`~gerotor_ros.core.signal.spectra.amplitude_spectrum` does
    on the samples (an averaged power spectrum gives the RMS-averaged amplitude).
    """
    w = window_function(window, n)
    gain = 2.0 / float(np.sum(w))  # one-sided peak amplitude from |rfft(w x)|
    spectrum_abs = np.sqrt(np.asarray(power, dtype=np.float64) / _power_scale(window, n))
    amplitude = gain * spectrum_abs
    amplitude[0] /= 2.0  # DC is not folded
    if n % 2 == 0:
        amplitude[-1] /= 2.0
    return np.asarray(amplitude)


def hann_power_from_rfft(spectrum: NDArray[np.complex128], n: int) -> NDArray[np.float64]:
    """Return ``power_spectrum(x, fs, 'hann')[1]`` from ``rfft(x)`` of the unwindowed x.

    The periodic Hann window is 0.5 - 0.25 e^{+j} - 0.25 e^{-j} in the DFT domain, so its
    spectrum is a 3-tap circular convolution of the plain one: a frame whose plain spectrum
    is needed anyway (envelope) gets its Hann band levels without a second FFT.

    Parameters
    ----------
    spectrum : ndarray, shape (n // 2 + 1,)
        ``np.fft.rfft(x)`` of the n samples.
    n : int
        Number of samples (even or odd).
    """
    spec = np.asarray(spectrum, dtype=np.complex128)
    m = spec.size
    # Neighbours with the conjugate-symmetric bins beyond both ends of the one-sided axis.
    below = np.empty_like(spec)
    below[1:] = spec[:-1]
    below[0] = np.conj(spec[1]) if m > 1 else spec[0]
    above = np.empty_like(spec)
    above[:-1] = spec[1:]
    above[-1] = np.conj(spec[-2] if n % 2 == 0 else spec[-1]) if m > 1 else spec[0]
    windowed = 0.5 * spec - 0.25 * (below + above)
    power = windowed.real**2 + windowed.imag**2
    power *= _power_scale('hann', n)
    return power


def band_rms_from_power(
    freqs: NDArray[np.float64], power: NDArray[np.float64], low_hz: float, high_hz: float
) -> NDArray[np.float64]:
    """Return the RMS of the bins with ``low_hz <= f < high_hz`` (unit of the samples)."""
    if not high_hz > low_hz:
        raise SignalError(f'band upper edge {high_hz} Hz must exceed lower edge {low_hz} Hz')
    inside = (freqs >= low_hz) & (freqs < high_hz)
    return np.asarray(np.sqrt(power[inside].sum(axis=0)))


def weighted_rms_from_power(
    freqs: NDArray[np.float64], power: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Return the A-weighted RMS (unit of the samples) from a power spectrum."""
    gain = a_weighting_power(freqs)
    weighted = gain * power if power.ndim == 1 else gain[:, None] * power
    return np.asarray(np.sqrt(weighted.sum(axis=0)))  # no BLAS call (see hann_power_from_rfft)


def spl_db(rms_pa: float | NDArray[np.float64]) -> NDArray[np.float64]:
    """Return the sound pressure level in dB re 20 uPa of an RMS pressure in Pa."""
    with np.errstate(divide='ignore'):
        return np.asarray(20.0 * np.log10(np.asarray(rms_pa) / P_REF_PA))


@dataclass(frozen=True)
class BandLevels:
    """Band values of one analysis frame.

    Attributes
    ----------
    start_index : int
        Index of the frame's first sample in the stream.
    values : dict of str to ndarray
        Band name to per-channel RMS, shape (channels,). ``overall`` is always present,
        ``dba`` (dB re 20 uPa, A-weighted) when requested.
    """

    start_index: int
    values: dict[str, NDArray[np.float64]]


@dataclass(frozen=True)
class _BandPlan:
    """Bin ranges of the bands and the A-weighting power gain for one frame length."""

    slices: tuple[tuple[int, int], ...]
    a_gain: NDArray[np.float64] | None


@functools.lru_cache(maxsize=64)
def _band_plan(n: int, fs: float, bands: tuple[Band, ...], a_weighted: bool) -> _BandPlan:
    """Return the cached plan of a frame length: bins ``low <= f < high`` per band."""
    freqs = np.fft.rfftfreq(n, 1.0 / fs)
    slices = []
    for band in bands:
        if not band.high_hz > band.low_hz:
            raise SignalError(
                f'band upper edge {band.high_hz} Hz must exceed lower edge {band.low_hz} Hz'
            )
        lo = int(np.searchsorted(freqs, band.low_hz, side='left'))
        hi = int(np.searchsorted(freqs, band.high_hz, side='left'))
        slices.append((lo, hi))
    gain = a_weighting_power(freqs) if a_weighted else None
    if gain is not None:
        gain.setflags(write=False)
    return _BandPlan(tuple(slices), gain)


def band_levels(
    x: NDArray[np.floating],
    fs: float,
    bands: Sequence[Band],
    *,
    window: str = 'hann',
    a_weighted: bool = False,
    start_index: int = 0,
) -> BandLevels:
    """Compute overall and band RMS (and optionally the A-weighted level) of one frame.

    Parameters
    ----------
    x : ndarray, shape (n, channels)
        One analysis frame.
    fs : float
        Sample rate in Hz.
    bands : sequence of Band
        Bands to evaluate.
    window : str
        Analysis window (``'hann'`` or ``'rect'``).
    a_weighted : bool
        Also compute ``dba``: A-weighted level in dB re 20 uPa (samples in Pa).
    start_index : int
        Stream index of the first sample, carried into the result.
    """
    frame = np.atleast_2d(np.asarray(x).T).T
    plan = _band_plan(frame.shape[0], float(fs), tuple(bands), a_weighted)
    names = ['overall', *(b.name for b in bands), *(['dba'] if a_weighted else [])]
    values = {name: np.empty(frame.shape[1]) for name in names}
    # One contiguous column at a time: a channel's levels are then the same numbers
    # whichever other channels share the frame (a 2-D FFT or sum reorders the arithmetic).
    for k in range(frame.shape[1]):
        _, power = power_spectrum(np.ascontiguousarray(frame[:, k]), fs, window)
        values['overall'][k] = np.sqrt(power.sum())
        for band, (lo, hi) in zip(bands, plan.slices):
            values[band.name][k] = np.sqrt(power[lo:hi].sum())
        if plan.a_gain is not None:
            values['dba'][k] = spl_db(np.sqrt((plan.a_gain * power).sum()))
    return BandLevels(start_index, values)


class BandRmsTracker:
    """Online band RMS over frames of ``frame_length`` samples advanced by ``hop_length``.

    Feed blocks of any size with :meth:`update`; the frames returned are exactly those
    :func:`band_levels` gives on the concatenated stream at indices ``0, hop, 2*hop, ...``.

    Parameters
    ----------
    fs : float
        Sample rate in Hz.
    channels : int
        Number of channels (columns of each block).
    frame_length : int
        Samples per analysis frame.
    hop_length : int
        Samples between frame starts (``<= frame_length``; equal means no overlap).
    bands, window, a_weighted
        As in :func:`band_levels`.
    """

    def __init__(
        self,
        fs: float,
        channels: int,
        frame_length: int,
        hop_length: int,
        bands: Sequence[Band],
        *,
        window: str = 'hann',
        a_weighted: bool = False,
    ) -> None:
        if frame_length < 2:
            raise SignalError(f'frame_length must be at least 2 samples, got {frame_length}')
        if not 0 < hop_length <= frame_length:
            raise SignalError(
                f'hop_length must be in [1, frame_length={frame_length}], got {hop_length}'
            )
        window_function(window, 2)  # reject unknown names now, not at the first frame
        self.fs = float(fs)
        self.channels = channels
        self.frame_length = frame_length
        self.hop_length = hop_length
        self.bands = tuple(bands)
        self.window = window
        self.a_weighted = a_weighted
        self.reset()

    def reset(self) -> None:
        """Forget buffered samples; the next sample gets stream index 0."""
        self._buffer = np.empty((0, self.channels))
        self._buffer_start = 0

    @property
    def next_index(self) -> int:
        """Return the stream index of the next sample :meth:`update` expects."""
        return self._buffer_start + self._buffer.shape[0]

    def update(self, block: NDArray[np.floating]) -> list[BandLevels]:
        """Append ``block`` (shape (n, channels)) and return every frame it completes.

        Raises
        ------
        SignalError
            If the block has the wrong number of channels or holds NaN/inf; the tracker's
            state is left unchanged so the caller can drop the block and go on.
        """
        block = np.asarray(block, dtype=np.float64)
        if block.ndim != 2 or block.shape[1] != self.channels:
            raise SignalError(f'expected a block of shape (n, {self.channels}), got {block.shape}')
        if not np.all(np.isfinite(block)):
            raise SignalError(
                f'block holds {int(np.count_nonzero(~np.isfinite(block)))} NaN/inf samples'
            )
        self._buffer = np.concatenate([self._buffer, block])
        frames = []
        offset = 0
        while self._buffer.shape[0] - offset >= self.frame_length:
            frame = self._buffer[offset : offset + self.frame_length]
            frames.append(
                band_levels(
                    frame,
                    self.fs,
                    self.bands,
                    window=self.window,
                    a_weighted=self.a_weighted,
                    start_index=self._buffer_start + offset,
                )
            )
            offset += self.hop_length
        self._buffer = self._buffer[offset:]
        self._buffer_start += offset
        return frames

    def skip(self, n_samples: int) -> None:
        """Account for ``n_samples`` dropped samples: restart framing after the gap."""
        self._buffer_start = self.next_index + n_samples
        self._buffer = np.empty((0, self.channels))
