"""Shaft angle from the vibration itself, when a recording has no tach and no encoder.

A known order line (by default the gear mesh: ``z1`` cycles per input revolution) is found
in each analysis window of the spectrum, whitened by its moving median so that broad housing
resonances do not outweigh narrow order lines: before the ridge is locked, the lowest line
in the allowed speed range whose 2nd to 4th harmonics are lines too (the order itself, not
one of its harmonics); afterwards the strongest harmonic sum within a few per cent of the
previous window, as MATLAB's ``rpmtrack`` follows a given order. The frequency alone would
drift in phase over many revolutions, so the angle comes from the line's phase: the
analytic signal of a narrow band around the ridge, unwrapped and stitched across windows, is
``order x input angle`` (phase demodulation; Bonnardot et al. 2005). The result is a stream
of (time, angle) knots for an :class:`~gerotor_ros.core.signal.order.AngleClock`, like
encoder readings.

Online with explicit state: windows sit at fixed stream positions, so blocks of any size
give the same knots.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import median_filter

from gerotor_ros.core.errors import SignalError

FloatArray = NDArray[np.float64]

LINE_LEVEL = 10.0
"""Whitened level (times the local median) from which a spectral peak is an order line."""

WHITENING_BINS = 65
"""Width of the moving median that the spectrum is divided by."""

CHECKED_HARMONICS = (2, 3, 4)
"""Harmonics of which one at least must be a line too for a candidate to be the order."""

CONTINUITY = 0.03
"""Once locked, the ridge is searched within this fraction of the frequency predicted from
the last two windows (their trend): less than the spacing of neighbouring order lines
(shaft sidebands, pump-chamber harmonics), so it cannot walk from one to the next."""

KNOT_SPACING_S = 0.002
"""Time between two angle knots taken from the demodulated phase."""

BAND = 0.025
"""Half width of the demodulated band around the line, relative to its frequency: narrower
than the nearest shaft-order sidebands (input shaft: 1 / z1, 2.8 % of the mesh at 36
teeth), so the phase is the carrier's, not modulated by them."""


class TachlessTracker:
    """Input-shaft angle knots from one vibration channel.

    Parameters
    ----------
    fs : float
        Sample rate (Hz).
    order : float
        Cycles of the tracked line per input revolution (mesh: teeth of the input gear).
    min_rpm, max_rpm : float
        Input speeds the line may have (bounds of the ridge search).
    window_s, hop_s : float
        Analysis window and hop (s); the knots of each window come from its central hop.
    """

    def __init__(
        self,
        fs: float,
        order: float,
        min_rpm: float,
        max_rpm: float,
        window_s: float = 0.64,
        hop_s: float = 0.16,
    ) -> None:
        max_rpm = min(max_rpm, 0.4 * fs / order * 60)  # the line stays below the AA edge
        if not 0 < min_rpm < max_rpm:
            raise SignalError(f'speed range [{min_rpm}, {max_rpm}] rpm is empty')
        self.fs = fs
        self.order = order
        self.min_rpm = min_rpm
        self.max_rpm = max_rpm
        self.window = 1 << int(round(math.log2(window_s * fs)))
        self.hop = max(1, min(int(round(hop_s * fs)), self.window // 2))
        self._hann = np.hanning(self.window)
        self._short = 1 << int(round(math.log2(max(hop_s, 0.04) * fs)))  # samples
        self._freqs = np.fft.fftfreq(self.window, 1 / fs)
        self._buffer = np.empty(0)
        self._buffer_start = 0  # stream index of _buffer[0]
        self._next_window = 0  # stream index where the next window starts
        self._freq_hz: float | None = None
        self._last: tuple[float, float] | None = None  # (time s, phase rad) of the last knot
        self._clear = True
        self.windows = 0
        self.locked_windows = 0

    @property
    def tracked_fraction(self) -> float:
        """Return the share of windows in which the line stood out clearly."""
        return self.locked_windows / self.windows if self.windows else math.nan

    def add(self, x: NDArray[np.floating]) -> tuple[FloatArray, FloatArray]:
        """Append samples; return the new knots: times (s) and input angles (rad)."""
        self._buffer = np.concatenate([self._buffer, np.asarray(x, dtype=np.float64)])
        times: list[FloatArray] = []
        angles: list[FloatArray] = []
        while self._next_window + self.window <= self._buffer_start + self._buffer.size:
            offset = self._next_window - self._buffer_start
            t, theta = self._analyse(self._buffer[offset : offset + self.window])
            times.append(t)
            angles.append(theta)
            self._next_window += self.hop
            drop = self._next_window - self._buffer_start
            if drop > 0:
                self._buffer = self._buffer[drop:]
                self._buffer_start += drop
        if not times:
            return np.empty(0), np.empty(0)
        return np.concatenate(times), np.concatenate(angles)

    def _ridge(self, spectrum: FloatArray) -> float | None:
        """Return the line's frequency (Hz) in this window, or None if it was not found."""
        df = self.fs / self.window
        floor = median_filter(spectrum, size=WHITENING_BINS, mode='nearest')
        white = spectrum / np.maximum(floor, 1e-300)
        top = white.size - 1

        def level(b: int) -> float:
            return float(white[max(b - 1, 0) : min(b + 2, top)].max()) if b < top else 0.0

        if self._freq_hz is None:
            df = self.fs / self.window
            lo = int(self.order * self.min_rpm / 60 / df)
            hi = int(self.order * self.max_rpm / 60 / df) + 1
            peaks = [
                b
                for b in range(max(lo, 1), min(hi, top - 1))
                if white[b] >= LINE_LEVEL and white[b] >= white[b - 1] and white[b] >= white[b + 1]
            ]
            for b in peaks:  # lowest first: the order before its harmonics
                hits = sum(level(h * b) >= LINE_LEVEL for h in CHECKED_HARMONICS if h * b < top)
                if hits >= 1:
                    return self._refine(spectrum, b)
            return None
        predicted = self._freq_hz
        if self._previous_hz is not None:
            predicted += self._freq_hz - self._previous_hz  # the trend of a run-up
        lo = max(1, int(predicted * (1 - CONTINUITY) / df))
        hi = min(top - 1, int(predicted * (1 + CONTINUITY) / df) + 1)
        bins = np.arange(lo, hi + 1)
        score = white[bins].copy()
        for h in (2, 3):
            score += white[np.minimum(bins * h, top)]
        b = int(bins[int(np.argmax(score))])
        # Once locked the ridge follows the maximum, as rpmtrack does; a line smeared by a
        # fast run-up or buried by bursts is still the best guess, only counted as unclear.
        self._clear = bool(white[b] >= LINE_LEVEL)
        return self._refine(spectrum, b)

    def _refine(self, spectrum: FloatArray, b: int) -> float:
        """Parabolic interpolation of the log magnitude around peak bin ``b`` (Hz)."""
        a, c, e = (math.log(max(spectrum[i], 1e-300)) for i in (b - 1, b, b + 1))
        denom = a - 2 * c + e
        shift = 0.5 * (a - e) / denom if denom < 0 else 0.0
        return (b + max(-0.5, min(0.5, shift))) * self.fs / self.window

    def _analyse(self, data: FloatArray) -> tuple[FloatArray, FloatArray]:
        start_s = self._next_window / self.fs
        centred = data - data.mean()
        self._clear = True
        if self._freq_hz is None:
            # Not locked: look at a short stretch only, where a run-up smears no line.
            half = self._short // 2
            short = centred[self.window // 2 - half : self.window // 2 + half]
            spectrum = np.abs(np.fft.rfft(short * np.hanning(short.size), self.window))
        else:
            spectrum = np.abs(np.fft.rfft(centred * self._hann))
        freq = self._ridge(spectrum)
        self.windows += 1
        if freq is None:
            return np.empty(0), np.empty(0)  # not locked yet: no angle
        self.locked_windows += int(self._clear)
        self._previous_hz = self._freq_hz
        self._freq_hz = freq
        # Analytic signal of a band around the line: its phase is order x input angle.
        full = np.fft.fft(centred)
        band = (self._freqs >= freq * (1 - BAND)) & (self._freqs <= freq * (1 + BAND))
        phase = np.unwrap(np.angle(np.fft.ifft(np.where(band, 2 * full, 0))))
        # Knots from the central hop only (the band-pass wraps at the window edges).
        first = self.window // 2 - self.hop // 2
        step = max(1, int(round(KNOT_SPACING_S * self.fs)))
        idx = np.arange(first, first + self.hop, step)
        t = start_s + idx / self.fs
        phi = phase[idx]
        if self._last is not None:
            # Stitch: continue the previous window's phase by whole cycles.
            t_prev, phi_prev = self._last
            predicted = phi_prev + 2 * math.pi * freq * (t[0] - t_prev)
            phi = phi + 2 * math.pi * round((predicted - phi[0]) / (2 * math.pi))
        # The angle never goes backwards: keep the knots that advance.
        floor = self._last[1] if self._last is not None else -math.inf
        keep = np.zeros(phi.size, dtype=bool)
        for i, value in enumerate(phi):
            if value > floor:
                keep[i] = True
                floor = value
        t, phi = t[keep], phi[keep]
        if phi.size:
            self._last = (float(t[-1]), float(phi[-1]))
        return t, phi / self.order
