"""Synchronous and non-synchronous parts of the high band, per pump-shaft revolution.

Cavitation and backlash impacts both excite the housing above 3 kHz, and both follow the
pump chambers on average, so band levels and envelope lines alone cannot tell them apart.
What does: bubble collapses are random in time and amplitude and never repeat, so from one
revolution of the pump (output) shaft to the next they differ, as energy modulated by the
chamber cycle, and the time-synchronous average removes them; impacts from contact loss
and re-entry repeat at the same shaft angle every torque cycle, so they survive the average
and make it impulsive. Every indicator here is a ratio or a shape: a sensor gain does not
change it.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gerotor_ros.core.signal.kernels import aligned_difference_bins
from gerotor_ros.core.signal.order import AngleClock

FloatArray = NDArray[np.float64]

SAMPLES_PER_CHAMBER = 512
"""Angle samples per chamber passage (the revolution has ``lobes`` passages)."""

PHASE_BINS = 16
"""Bins of the chamber cycle in which the residual energy is averaged."""

MIN_REVOLUTIONS = 3
"""Fewer whole output revolutions in a frame give no synchronous indicators."""

EDGE_S = 0.00125
"""Time (s) at each frame edge left out (the frequency-domain band-pass wraps around)."""

BAND_RATE_HZ = 100e3
"""The high band is resampled to the shaft angle from at least this rate: linear
interpolation of a 6 kHz ringing sampled at 25.6 kHz errs by tens of percent, and
differently every revolution, which would read as energy that does not repeat."""

MIN_CAVITATION_REVOLUTIONS = 8
"""Fewer output revolutions in the window give no cavitation index: from a handful of
passages the chamber profile of random energy is mostly the randomness."""

ALIGN_SAMPLES = 3
"""Largest shift (angle samples, SAMPLES_PER_CHAMBER per passage) between a passage and the
one a revolution earlier when their difference is taken: 20 us at 3000 rpm, the timing
scatter of an impact sampled at 25.6 kHz."""

CAVITATION_WINDOW_S = 1.0
"""Length of data (s) over which a channel monitor pools frames for the cavitation index."""

NOISE_SPREADS = 2.0
"""Spreads (standard deviations under independent noise) taken off the chamber modulation."""

IMPACT_RESIDUE_MAX = 0.1
"""Largest share of a repeating impact's energy taken to be left in the residual by its
imperfect repetition (about 0.05 for ringing at 4-6 kHz jittered by half a sample at 51.2 kHz)."""


def band_signal(
    spectrum: NDArray[np.complex128], n: int, in_band: NDArray[np.bool_], oversample: int = 1
) -> FloatArray:
    """Return a frame's band from its ``rfft`` (ideal band-pass: bins where ``in_band``).

    With ``oversample`` > 1 the band is returned at that many times the sample rate (zero
    padding of the spectrum: exact band-limited interpolation), so that resampling it to
    the shaft angle by linear interpolation adds no error of its own.
    """
    kept = np.where(in_band, spectrum, 0.0)
    if oversample > 1:
        kept = np.concatenate([kept, np.zeros(n * oversample // 2 + 1 - kept.size)])
    return np.asarray(np.fft.irfft(kept, n * oversample) * oversample, dtype=np.float64)


def band_oversampling(fs: float) -> int:
    """Return the factor that brings a sample rate ``fs`` (Hz) to at least BAND_RATE_HZ."""
    return max(1, math.ceil(BAND_RATE_HZ / fs))


def high_band_indicators(
    band: FloatArray,
    fs: float,
    t0_s: float,
    clock: AngleClock,
    output_ratio: float,
    lobes: int,
    output_teeth: int,
    final_theta: float = math.inf,
    window: deque[ChamberStats] | None = None,
) -> dict[str, float]:
    """Return the synchronous indicators of one frame's high band (empty if too short).

    Parameters
    ----------
    band : ndarray, shape (n,)
        The high band of the frame (unit ``u`` of the channel).
    fs : float
        Sample rate (Hz).
    t0_s : float
        Stream time of ``band[0]`` on the clock's time axis (s).
    clock : AngleClock
        Input-shaft angle as a function of time.
    output_ratio : float
        Speed of the output (pump) shaft over the input shaft.
    lobes : int
        Chambers per output revolution.
    output_teeth : int
        Teeth of the output gear: mesh periods per output revolution.
    final_theta : float
        Largest input angle (rad) whose time the clock already knows for good; revolutions
        beyond it are left out.
    window : deque of ChamberStats, optional
        The last frames' chamber statistics (a ``deque`` with ``maxlen``): this frame's are
        appended and the cavitation index is computed over the whole window (random energy
        needs many passages before its profile is more than its randomness).

    Returns
    -------
    dict
        ``hf_revs``: whole output revolutions analysed; ``hf_sync_fraction``: the share of
        the band's energy that repeats every revolution (0 for noise, 1 for a perfectly
        repeating signal; the noise left in an average of R revolutions is taken out);
        ``hf_sync_kurtosis``: kurtosis of the synchronous average (3 for Gaussian, ~1.5 for
        tones, large for repeating impacts); ``hf_cavitation_index`` (only with at least
        MIN_CAVITATION_REVOLUTIONS revolutions, in the frame or the ``window``): the
        modulation over the chamber cycle of the energy that differs from one revolution
        to the next, as a fraction of the band's mean energy (about 0 for noise and for
        repeating signals, large when random bursts follow the chambers);
        ``hf_impact_index``: the modulation over the chamber cycle of
        the repeating energy, as a fraction of the band's mean energy (small for steady
        mesh tones and for noise, large for impacts at a fixed phase of the cycle).
    """
    n = band.size
    edge = math.ceil(EDGE_S * fs)
    if clock.t.size < 4 or n <= 2 * edge:
        return {}
    per_rev = 2 * math.pi / output_ratio  # input-shaft angle of one output revolution
    t_first = t0_s + edge / fs
    t_last = t0_s + (n - edge - 2) / fs
    theta_first = max(float(np.interp(t_first, clock.t, clock.theta)), clock.valid_from)
    theta_last = min(
        float(np.interp(t_last, clock.t, clock.theta)), clock.valid_until, final_theta
    )
    k0 = math.ceil(theta_first / per_rev)
    k1 = math.floor(theta_last / per_rev)
    revs = k1 - k0
    if revs < MIN_REVOLUTIONS:
        return {}
    m = SAMPLES_PER_CHAMBER * lobes
    grid = (k0 + np.arange(revs * m) / m) * per_rev
    grid = np.clip(grid, clock.valid_from, clock.valid_until)
    position = (clock.time_at(grid) - t0_s) * fs
    samples = np.interp(position, np.arange(n, dtype=np.float64), band).reshape(revs, m)
    tsa = samples.mean(axis=0)
    total = float(np.mean(samples**2))
    if not total > 0:
        return {}
    sync = float(np.mean(tsa**2))
    coherent = (sync - total / revs) / (total * (1 - 1 / revs))
    centred = tsa - tsa.mean()
    variance = float(np.mean(centred**2))
    kurtosis = float(np.mean(centred**4) / variance**2) if variance > 0 else math.nan
    per_bin = SAMPLES_PER_CHAMBER // PHASE_BINS

    def fold(x: FloatArray) -> FloatArray:
        """Average per-sample energy over chamber passages into the phase bins."""
        return x.reshape(-1, PHASE_BINS, per_bin).mean(axis=(0, 2))  # type: ignore[no-any-return]

    # Repeating, chamber-locked energy: the product of the averages of even and odd
    # revolutions estimates the repeating power without the noise's. Averaged over one mesh
    # period (circularly), the beat of the mesh harmonics, which repeats every mesh period,
    # is flattened; an impact's ringing (a few ms) keeps its place in the cycle.
    coherent_power = samples[0::2].mean(axis=0) * samples[1::2].mean(axis=0)
    width = max(1, round(m / output_teeth))
    padded = np.concatenate([coherent_power[-width:], coherent_power])
    sums = np.cumsum(padded)
    smoothed = (sums[width:] - sums[:-width]) / width
    repeating = np.fft.rfft(fold(smoothed.reshape(lobes, SAMPLES_PER_CHAMBER)))
    # Without its mean and its first harmonic: a torque ripple that swells the mesh tones
    # once per chamber passage is smooth; impacts are short, so their profile is rich in
    # the higher harmonics of the cycle.
    impact = math.sqrt(2 * float(np.sum(np.abs(repeating[2:]) ** 2))) / PHASE_BINS / total
    result = {
        'hf_revs': float(revs),
        'hf_sync_fraction': float(coherent),
        'hf_sync_kurtosis': kurtosis,
        'hf_impact_index': impact,
    }
    if lobes < 2:
        return result
    # Random, chamber-locked energy: the energy profile over the chamber cycle of what
    # differs between adjacent revolutions (half the squared difference: a repeating
    # waveform cancels, noise and bursts keep their energy). Adjacent revolutions, not the
    # frame's average: during a speed change the housing's ringing, at fixed frequencies,
    # slides along the shaft angle, and over a whole frame even a perfectly repeating
    # impact would stop repeating. Each passage is compared with the one a revolution
    # earlier at the best of a few small angle shifts: an impact that comes some
    # microseconds early or late still repeats; a random burst matches at no shift.
    per_bin_energy = aligned_difference_bins(samples, lobes, PHASE_BINS, ALIGN_SAMPLES)
    first = per_bin_energy[:, 0::2].reshape(-1, PHASE_BINS)
    second = per_bin_energy[:, 1::2].reshape(-1, PHASE_BINS)
    locked = fold(np.maximum(coherent_power, 0.0).reshape(lobes, SAMPLES_PER_CHAMBER))
    stats = ChamberStats(
        revs=revs,
        total=total * revs,
        locked=locked * revs,
        sums=(first.sum(axis=0), second.sum(axis=0)),
        squares=(np.sum(first**2, axis=0), np.sum(second**2, axis=0)),
        rows=(first.shape[0], second.shape[0]),
    )
    if window is not None:
        window.append(stats)
        stats = ChamberStats.combined(window)
    cavitation = stats.cavitation_index()
    if math.isfinite(cavitation):
        result['hf_cavitation_index'] = cavitation
    return result


@dataclass(frozen=True)
class ChamberStats:
    """Sums over a frame (or a window of frames) of the chamber-cycle energy profiles.

    ``sums``/``squares``/``rows`` are the per-bin sums, sums of squares and row counts of the
    passages at even and at odd places of the revolution (revolution-to-revolution
    differences); ``locked`` and ``total`` are the repeating profile and the band's mean
    energy, each times ``revs``, so that frames add.
    """

    revs: int
    total: float
    locked: FloatArray
    sums: tuple[FloatArray, FloatArray]
    squares: tuple[FloatArray, FloatArray]
    rows: tuple[int, int]

    @staticmethod
    def combined(frames: Iterable[ChamberStats]) -> ChamberStats:
        """Return the statistics of several frames together."""
        frames = list(frames)

        def added(part: str, k: int) -> FloatArray:
            return np.sum([getattr(f, part)[k] for f in frames], axis=0)  # type: ignore[no-any-return]

        return ChamberStats(
            revs=sum(f.revs for f in frames),
            total=sum(f.total for f in frames),
            locked=np.sum([f.locked for f in frames], axis=0),
            sums=(added('sums', 0), added('sums', 1)),
            squares=(added('squares', 0), added('squares', 1)),
            rows=(sum(f.rows[0] for f in frames), sum(f.rows[1] for f in frames)),
        )

    def cavitation_index(self) -> float:
        """Return the chamber-locked modulation of the random energy over the band's mean.

        The profiles of the passages at even and at odd places use disjoint samples; the
        modulation they agree on is kept, less NOISE_SPREADS times its spread under
        independent noise (so few passages do not read noise as modulation). NaN with fewer
        than MIN_CAVITATION_REVOLUTIONS revolutions.
        """
        if self.revs < MIN_CAVITATION_REVOLUTIONS or min(self.rows) < 2 or not self.total > 0:
            return math.nan
        total = self.total / self.revs
        means, spreads = [], []
        for k in (0, 1):
            n = self.rows[k]
            mean = self.sums[k] / n
            variance = np.maximum(self.squares[k] / n - mean**2, 0.0) * n / (n - 1)
            means.append(mean - mean.mean())
            spreads.append(float(np.mean(variance)) / n)
        even, odd = means
        # A repeating impact never repeats exactly (timing jitter of a fraction of a carrier
        # period, amplitude scatter, the resampling of a few-kHz ringing): it leaves a
        # residue with the impact's own profile. That part, up to IMPACT_RESIDUE_MAX of the
        # repeating energy, is not cavitation and is taken out.
        locked = self.locked / self.revs
        locked = locked - locked.mean()
        norm = float(np.dot(locked, locked))
        if norm > 0:
            share = (float(np.dot(even, locked)) + float(np.dot(odd, locked))) / (2 * norm)
            share = min(max(share, 0.0), IMPACT_RESIDUE_MAX)
            even, odd = even - share * locked, odd - share * locked
        spread = math.sqrt(spreads[0] * spreads[1] / PHASE_BINS)
        agreement = float(np.mean(even * odd)) - NOISE_SPREADS * spread
        return math.sqrt(max(agreement, 0.0)) / total
