"""Speed and angle: tach pulse detection, angle-time model, angle-domain resampling.

Computed order tracking (Fyfe & Munck 1997, docs/model.md): pulse times from a Schmitt
trigger with sub-sample interpolation, a monotone piecewise-cubic (PCHIP) model of time as a
function of the input-shaft angle, and resampling of the (anti-alias filtered) signal at equal
angle increments of any shaft of the train through the gear ratios.

Everything here works online with explicit state; feeding a signal in blocks of any size
gives the batch result. Times are in seconds on the stream's sample clock (sample ``i`` is
at ``i / fs``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import signal as sps

from gerotor_ros.core.errors import SignalError
from gerotor_ros.core.signal import kernels

FloatArray = NDArray[np.float64]


class TachDetector:
    """Rising-edge detector for a sampled pulse train (Schmitt trigger).

    Parameters
    ----------
    fs : float
        Sample rate (Hz).
    low_v, high_v : float
        Hysteresis thresholds (V): an edge is a crossing of ``high_v`` after the signal was
        below ``low_v``. The edge time is interpolated linearly at the mid threshold.
    min_period_s : float
        Edges closer than this to the previous one are rejected (debounce).
    """

    def __init__(
        self, fs: float, low_v: float = 1.5, high_v: float = 3.5, min_period_s: float = 1e-3
    ) -> None:
        if not fs > 0:
            raise SignalError(f'sample rate must be positive, got {fs!r} Hz')
        if not high_v > low_v:
            raise SignalError(
                f'tach high threshold {high_v} V must exceed low threshold {low_v} V'
            )
        self.fs = float(fs)
        self.low_v = low_v
        self.high_v = high_v
        self.level = 0.5 * (low_v + high_v)
        self.min_period_s = min_period_s
        self.reset()

    def reset(self) -> None:
        """Forget the stream: the next sample is index 0, the trigger is disarmed."""
        self._index = 0
        self._armed = False
        self._last_edge = -math.inf
        self._prev = math.nan
        self._cross = math.nan  # stream position of the last upward mid-level crossing

    def update(self, x: NDArray[np.floating]) -> FloatArray:
        """Return the times (s) of rising edges completed by the samples ``x``."""
        samples: FloatArray = np.ascontiguousarray(x, dtype=np.float64)
        if not np.isfinite(samples).all():
            raise SignalError('tach samples hold NaN/inf')
        out = np.empty(samples.size // 2 + 1)
        count, self._armed, self._prev, self._cross, self._last_edge = kernels.schmitt_edges(
            samples, self.low_v, self.high_v, self.level, self.min_period_s, self.fs,
            self._index, self._armed, self._prev, self._cross, self._last_edge, out,
        )  # fmt: skip
        self._index += samples.size
        return out[:count]


def detect_pulses(x: FloatArray, fs: float, low_v: float = 1.5, high_v: float = 3.5,
                  min_period_s: float = 1e-3) -> FloatArray:  # fmt: skip
    """Return the rising-edge times (s) of a whole tach record (batch form of TachDetector)."""
    return TachDetector(fs, low_v, high_v, min_period_s).update(x)


class AngleClock:
    """Time as a monotone function of the input-shaft angle, from angle readings.

    Knots (t_k, theta_k) come from tach pulses (theta_k = 2 pi k / ppr) or encoder readings.
    Between knots k and k+1 the model is the PCHIP cubic with slopes from knots k-1..k+2, so a
    query is answered only once knot k+2 exists (:meth:`valid_until`), and the answer never
    changes when more knots arrive: online == batch.
    """

    def __init__(self) -> None:
        self.theta = np.empty(0)
        self.t = np.empty(0)

    def add(self, t: Sequence[float] | FloatArray, theta: Sequence[float] | FloatArray) -> None:
        """Append knots; angles must increase and times must increase.

        Raises
        ------
        SignalError
            If times or angles do not increase (a speed of zero or reversal).
        """
        t = np.asarray(t, dtype=np.float64)
        theta = np.asarray(theta, dtype=np.float64)
        if t.size == 0:
            return
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(theta))):
            raise SignalError('angle readings hold NaN/inf')
        all_t = np.concatenate([self.t[-1:], t])
        all_theta = np.concatenate([self.theta[-1:], theta])
        if np.any(np.diff(all_t) <= 0):
            raise SignalError('angle readings must have increasing times (non-monotonic stamps)')
        if np.any(np.diff(all_theta) <= 0):
            raise SignalError('shaft angle does not increase: zero speed or reverse rotation')
        self.t = np.concatenate([self.t, t])
        self.theta = np.concatenate([self.theta, theta])

    def drop_before(self, theta: float) -> None:
        """Forget knots that no query at or after angle ``theta`` can need."""
        k = int(np.searchsorted(self.theta, theta, side='right')) - 3
        if k > 0:
            self.t = self.t[k:]
            self.theta = self.theta[k:]

    @property
    def valid_from(self) -> float:
        """Return the smallest angle that can be queried (rad)."""
        return float(self.theta[1]) if self.theta.size >= 4 else math.inf

    @property
    def valid_until(self) -> float:
        """Return the largest angle that can be queried with its final answer (rad).

        The last segment evaluated, between knots n-3 and n-2, has the interior slopes of
        both its knots (the slope at n-2 uses knot n-1): final up to knot n-2.
        """
        return float(self.theta[-2]) if self.theta.size >= 4 else -math.inf

    def time_at(self, theta: FloatArray) -> FloatArray:
        """Return t(theta) for angles in [valid_from, valid_until] (s)."""
        theta = np.asarray(theta, dtype=np.float64)
        if theta.size == 0:
            return theta
        if theta.min() < self.valid_from - 1e-12 or theta.max() > self.valid_until + 1e-12:
            raise SignalError(
                f'angle {theta.min():.6g}..{theta.max():.6g} rad outside the tracked range '
                f'{self.valid_from:.6g}..{self.valid_until:.6g} rad'
            )
        return np.asarray(kernels.pchip_eval(self.theta, self.t, np.ascontiguousarray(theta)))

    def speed_at(self, theta: FloatArray) -> FloatArray:
        """Return the angular speed d(theta)/dt at angles ``theta`` (rad/s), by differences."""
        eps = 1e-6
        t1 = self.time_at(np.clip(theta + eps, None, self.valid_until))
        t0 = self.time_at(np.clip(theta - eps, self.valid_from, None))
        span = np.clip(theta + eps, None, self.valid_until) - np.clip(
            theta - eps, self.valid_from, None
        )
        return np.asarray(span / (t1 - t0))


def pulse_angles(count: int, start: int, pulses_per_rev: int) -> FloatArray:
    """Return the angles 2 pi k / ppr of pulses ``start .. start + count - 1`` (rad)."""
    return 2 * np.pi * (start + np.arange(count)) / pulses_per_rev


def anti_alias_cutoff_hz(
    fs: float, shaft: ShaftSpec, samples_per_rev: int, min_speed_rpm: float
) -> float:
    """Return the resampling anti-alias cut-off 0.4 M f_shaft,min, at most 0.45 fs (Hz)."""
    return float(min(0.4 * samples_per_rev * min_speed_rpm / 60 * shaft.ratio, 0.45 * fs))


def anti_alias_fir(fs: float, cutoff_hz: float) -> FloatArray:
    """Return a linear-phase low-pass (Kaiser, ~80 dB, transition 20 % of the cut-off)."""
    if cutoff_hz >= 0.44 * fs:
        return np.array([1.0])
    taps = min(int(2.5 * fs / max(0.2 * cutoff_hz, 1.0)) | 1, 1023)
    return np.asarray(sps.firwin(taps, cutoff_hz, fs=fs, window=('kaiser', 8.0)))


class PrefilterFir:
    """A causal FIR on one channel with carried history (shared by several resamplers)."""

    def __init__(self, taps: FloatArray) -> None:
        self.taps = taps
        self.delay = (taps.size - 1) // 2
        self._history = np.zeros(taps.size - 1)

    def __call__(self, x: FloatArray) -> FloatArray:
        if self.taps.size == 1:
            return np.array(x, dtype=np.float64)  # a copy: buffers must not alias the input
        data = np.concatenate([self._history, x])
        self._history = data[-(self.taps.size - 1) :]
        # Direct convolution: for a few hundred taps and ~1k-sample blocks it is 3x faster
        # than overlap-add FFT convolution.
        return np.convolve(data, self.taps, mode='valid')


class FilteredSamples:
    """Anti-alias filtered samples of one channel, as the resamplers of its shafts read them.

    ``data[i]`` is the filtered value at stream time ``(f0 + i) / fs``: the causal FIR's
    group delay ``delay`` is taken out of the time axis by starting ``f0`` at ``-delay``.
    """

    def __init__(self, delay: int) -> None:
        self.delay = delay
        self.data = np.empty(0)
        self.f0 = -delay
        self.received = 0  # raw samples that went into the filter

    def append(self, filtered: FloatArray, raw_count: int) -> None:
        """Append the filter's output for ``raw_count`` new raw samples."""
        self.data = np.concatenate([self.data, filtered]) if self.data.size else filtered
        self.received += raw_count

    def drop_before(self, index: int) -> None:
        """Forget samples before stream index ``index`` (never past the buffered ones)."""
        k = min(index - self.f0, self.data.size)
        if k > 0:
            self.data = self.data[k:]
            self.f0 += k


@dataclass(frozen=True)
class ShaftSpec:
    """A shaft of the train: its name and its speed ratio to the input shaft (z1 / z_shaft)."""

    name: str
    ratio: float


def train_shafts(teeth: Sequence[int] = (36, 31, 24)) -> list[ShaftSpec]:
    """Return the input, idle and output shafts of an input -> idle -> output gear train."""
    z1, z2, z3 = teeth
    return [ShaftSpec('input', 1.0), ShaftSpec('idle', z1 / z2), ShaftSpec('output', z1 / z3)]


class OrderResampler:
    """Resample a signal at ``samples_per_rev`` equal angle steps per revolution of one shaft.

    Parameters
    ----------
    fs : float
        Sample rate (Hz).
    shaft : ShaftSpec
        The tracked shaft (ratio to the input shaft).
    samples_per_rev : int
        Samples per revolution of the tracked shaft (power of two recommended).
    min_speed_rpm : float
        Lowest input speed expected; sets the anti-alias cut-off 0.4 * M * f_shaft,min.

    Notes
    -----
    The anti-alias filter is a linear-phase FIR applied causally; its group delay is taken
    out of the time axis, so the resampled signal is not shifted. Revolutions are numbered
    from the first whole revolution the angle clock covers; :meth:`update` returns every
    revolution that became complete, each as a row of shape (samples_per_rev,).
    """

    def __init__(
        self,
        fs: float,
        shaft: ShaftSpec,
        samples_per_rev: int,
        min_speed_rpm: float = 300.0,
        shared: FilteredSamples | None = None,
    ) -> None:
        if samples_per_rev < 8:
            raise SignalError(f'samples_per_rev must be >= 8, got {samples_per_rev}')
        if not min_speed_rpm > 0:
            raise SignalError(f'min_speed_rpm must be positive, got {min_speed_rpm}')
        self.fs = float(fs)
        self.shaft = shaft
        self.m = samples_per_rev
        self.cutoff_hz = anti_alias_cutoff_hz(fs, shaft, samples_per_rev, min_speed_rpm)
        # With ``shared`` the caller low-passes the samples once (one FIR for the shafts of a
        # channel) into a buffer that every shaft's resampler reads and the caller trims.
        self._fir: PrefilterFir | None = None
        if shared is None:
            self._fir = PrefilterFir(anti_alias_fir(fs, self.cutoff_hz))
            shared = FilteredSamples(self._fir.delay)
        self.samples = shared
        self.keep_from: int | None = None  # first stream index a later revolution can need
        self.next_rev: int | None = None

    @property
    def delay_s(self) -> float:
        """Return the anti-alias filter's group delay (s), compensated internally."""
        return float(self.samples.delay / self.fs)

    def add_samples(self, x: FloatArray) -> None:
        """Append raw samples (stream order); only for a resampler with its own filter."""
        if self._fir is None:
            raise SignalError('this resampler reads a shared buffer: append samples to it')
        x = np.asarray(x, dtype=np.float64)
        self.samples.append(self._fir(x), x.size)

    def revolutions(self, clock: AngleClock) -> tuple[FloatArray, FloatArray]:
        """Return (revolution numbers, resampled rows) completed so far; consumes them."""
        if clock.theta.size < 4:
            return np.empty(0), np.empty((0, self.m))
        per_rev = 2 * np.pi / self.shaft.ratio  # input-shaft angle of one tracked revolution
        if self.next_rev is None:
            self.next_rev = int(math.ceil(clock.valid_from / per_rev))
        buf = self.samples
        last_raw = buf.received - 1 - buf.delay - 2  # interpolation needs 2 samples ahead
        theta_limit = clock.valid_until
        # Rounding may make this one too many; the kernel checks each revolution exactly.
        room = int(math.floor(theta_limit / per_rev)) - self.next_rev + 1
        if room <= 0:
            return np.empty(0), np.empty((0, self.m))
        rows = np.empty((room, self.m))
        first = self.next_rev
        count, gap = kernels.resample_revolutions(
            clock.theta, clock.t, buf.data, float(buf.f0), self.fs, per_rev,
            first, self.m, theta_limit, float(last_raw), rows,
        )  # fmt: skip
        if gap:
            raise SignalError('revolution starts before the buffered samples (gap in the stream)')
        self.next_rev = first + count
        # Only samples from a few before the next revolution are still needed; that start
        # moved only if a revolution was consumed.
        if count and clock.valid_from < math.inf:
            theta_next = max(self.next_rev * per_rev, clock.valid_from)
            if theta_next <= clock.valid_until:
                self.keep_from = int(clock.time_at(np.array([theta_next]))[0] * self.fs) - 4
                if self._fir is not None:
                    buf.drop_before(self.keep_from)
        return np.arange(first, first + count, dtype=np.float64), rows[:count]
