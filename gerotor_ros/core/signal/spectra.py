"""Amplitude and envelope spectra, and harmonic / sideband extraction."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from scipy import signal as sps

from gerotor_ros.core.errors import SignalError
from gerotor_ros.core.signal import kernels
from gerotor_ros.core.signal.bands import window_function

FloatArray = NDArray[np.float64]


def amplitude_spectrum(x: FloatArray, fs: float) -> tuple[FloatArray, FloatArray]:
    """Return frequencies and the Hann-windowed single-sided amplitude spectrum (unit of x).

    A sine of amplitude A at a bin frequency reads A (coherent gain corrected).
    """
    x = np.asarray(x, dtype=np.float64)
    if x.size < 4:
        raise SignalError(f'spectrum needs at least 4 samples, got {x.size}')
    w = window_function('hann', x.size)
    spec = 2 * np.abs(np.fft.rfft((x - x.mean()) * w)) / w.sum()
    return np.asarray(np.fft.rfftfreq(x.size, 1 / fs), dtype=np.float64), np.asarray(spec)


def harmonic_amplitudes(x: FloatArray, fs: float, f0: float, n: int) -> FloatArray:
    """Return amplitudes of harmonics 1..n of ``f0`` by exact-frequency DFT projection.

    ``x`` is trimmed to a whole number of periods of ``f0``;
    A_k = 2 |mean(x exp(-i 2 pi k f0 t))|, summed in one compiled pass (the phasors of
    harmonic k are powers of the fundamental's).
    """
    if not f0 > 0:
        raise SignalError(f'fundamental frequency must be positive, got {f0!r} Hz')
    samples = int(math.floor(x.size * f0 / fs) * fs / f0)
    if samples < 2:
        raise SignalError('record shorter than one period of the fundamental')
    seg = np.ascontiguousarray(x[:samples] - np.mean(x[:samples]), dtype=np.float64)
    w = 2 * np.pi * f0 / fs
    return np.asarray(2 * kernels.harmonic_projection(seg, math.cos(w), -math.sin(w), n) / samples)


def sideband_amplitudes(
    x: FloatArray, fs: float, carrier_hz: float, spacing_hz: float, count: int
) -> tuple[FloatArray, FloatArray]:
    """Return amplitudes of the lower and upper sidebands carrier -+ k spacing, k = 1..count."""
    t = np.arange(x.size) / fs
    seg = x - x.mean()
    k = np.arange(1, count + 1)
    lower = (
        2 * np.abs(np.exp(-2j * np.pi * np.outer(carrier_hz - k * spacing_hz, t)) @ seg) / x.size
    )
    upper = (
        2 * np.abs(np.exp(-2j * np.pi * np.outer(carrier_hz + k * spacing_hz, t)) @ seg) / x.size
    )
    return np.asarray(lower), np.asarray(upper)


def mesh_harmonic_rms(
    freqs: FloatArray, power: FloatArray, f_mesh: float, half_width_hz: float, f_max: float
) -> float:
    """Return rms0: RMS of the bins within ``half_width_hz`` of mesh harmonics below ``f_max``."""
    centres = f_mesh * np.arange(1, int(f_max // f_mesh) + 1)
    # Bins [lo, hi) of each harmonic's window; overlapping windows count their bins once.
    lo = np.searchsorted(freqs, centres - half_width_hz, side='left')
    hi = np.searchsorted(freqs, centres + half_width_hz, side='right')
    edges = np.zeros(freqs.size + 1, dtype=np.int64)
    np.add.at(edges, lo, 1)
    np.add.at(edges, hi, -1)
    inside = np.cumsum(edges[:-1]) > 0
    return float(np.sqrt(np.sum(power[inside])))


def envelope(x: FloatArray, fs: float, band_hz: tuple[float, float] | None = None) -> FloatArray:
    """Return the Hilbert envelope |x_bp + i H{x_bp}| of ``x`` (optionally band-passed first).

    The band-pass is a zero-phase 4th-order Butterworth (sosfiltfilt).
    """
    x = np.asarray(x, dtype=np.float64)
    if band_hz is not None:
        low, high = band_hz
        if not 0 < low < high < fs / 2:
            raise SignalError(f'envelope band {band_hz} Hz must lie inside (0, {fs / 2:g}) Hz')
        sos = sps.butter(4, [low, high], 'bandpass', fs=fs, output='sos')
        x = sps.sosfiltfilt(sos, x)
    return np.asarray(np.abs(sps.hilbert(x)))


def envelope_spectrum(
    x: FloatArray, fs: float, band_hz: tuple[float, float] | None = None
) -> tuple[FloatArray, FloatArray]:
    """Return the amplitude spectrum of the (mean-removed) envelope: frequencies, amplitudes."""
    env = envelope(x, fs, band_hz)
    return amplitude_spectrum(env, fs)


def band_envelope_spectrum(
    x: FloatArray,
    fs: float,
    band_hz: tuple[float, float],
    spectrum: NDArray[np.complex128] | None = None,
) -> tuple[FloatArray, FloatArray]:
    """Return the envelope amplitude spectrum of the band ``band_hz`` of ``x``, via one FFT.

    The analytic signal of the band is formed in the frequency domain (bins outside the band
    zeroed, the band shifted to base band) and brought back by an inverse FFT just long enough
    for the band: band-pass, Hilbert transform and decimation in one step. Equivalent to
    :func:`envelope_spectrum` with an ideal (brick-wall) band-pass. ``spectrum``, if given,
    is ``np.fft.rfft(x)`` already computed by the caller (the mean only sits in bin 0, which
    no band includes).
    """
    x = np.asarray(x, dtype=np.float64)
    n = x.size
    low, high = band_hz
    if not 0 < low < high <= fs / 2:
        raise SignalError(f'envelope band {band_hz} Hz must lie inside (0, {fs / 2:g}] Hz')
    spec = np.fft.rfft(x - x.mean()) if spectrum is None else spectrum
    df = fs / n
    k0, k1 = int(math.ceil(low / df)), int(math.floor(high / df))
    width = k1 - k0 + 1
    m = 1 << int(math.ceil(math.log2(max(2 * width, 16))))
    base = np.zeros(m, dtype=np.complex128)
    base[:width] = 2 * spec[k0 : k1 + 1]  # one-sided -> analytic signal
    # Inverse FFT of length m: the complex envelope at rate m * df, scaled to the input units.
    env = np.abs(np.fft.ifft(base)) * (m / n)
    fs_env = m * df
    return amplitude_spectrum(env, fs_env)


def line_amplitude(freqs: FloatArray, spec: FloatArray, f_line: float) -> float:
    """Return the largest amplitude within 1.5 bins of ``f_line`` (0 if outside the axis)."""
    near = np.abs(freqs - f_line) <= 1.5 * (freqs[1] - freqs[0])
    return float(np.max(spec[near])) if np.any(near) else 0.0


def line_to_floor(freqs: FloatArray, spec: FloatArray, f_line: float, harmonics: int = 3,
                  floor_band_hz: tuple[float, float] = (10.0, 500.0)) -> float:  # fmt: skip
    """Return sum_k E(k f_line) / median(E over floor_band) (dimensionless).

    E(f) is the largest bin within one bin of f. Used for CI_hf (docs/model.md): envelope
    lines at the pump chamber frequency against the envelope spectrum's floor.
    """
    df = freqs[1] - freqs[0]
    total = 0.0
    for k in range(1, harmonics + 1):
        near = np.abs(freqs - k * f_line) <= 1.01 * df
        if np.any(near):
            total += float(np.max(spec[near]))
    band = (freqs >= floor_band_hz[0]) & (freqs <= floor_band_hz[1])
    floor = float(np.median(spec[band])) if np.any(band) else float(np.median(spec))
    return total / floor if floor > 0 else math.inf
