"""Synchronous and non-synchronous parts of the high band, per pump-shaft revolution.

Cavitation and backlash impacts both excite the housing above 3 kHz, and both follow the
pump chambers on average, so band levels and envelope lines alone cannot tell them apart.
What does: bubble collapses are random in time and amplitude and never repeat, so the
time-synchronous average over revolutions of the pump (output) shaft removes them and they
stay in the residual, as energy modulated by the chamber cycle; impacts from contact loss
and re-entry repeat at the same shaft angle every torque cycle, so they survive the average
and make it impulsive. Every indicator here is a ratio or a shape: a sensor gain does not
change it.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from gerotor_ros.core.signal.order import AngleClock

FloatArray = NDArray[np.float64]

SAMPLES_PER_CHAMBER = 512
"""Angle samples per chamber passage (the revolution has ``lobes`` passages)."""

PHASE_BINS = 16
"""Bins of the chamber cycle in which the residual energy is averaged."""

MIN_REVOLUTIONS = 3
"""Fewer whole output revolutions in a frame give no synchronous indicators."""

EDGE_SAMPLES = 64
"""Samples at each frame edge left out (the frequency-domain band-pass wraps around)."""


def band_signal(
    spectrum: NDArray[np.complex128], n: int, in_band: NDArray[np.bool_]
) -> FloatArray:
    """Return a frame's band from its ``rfft`` (ideal band-pass: bins where ``in_band``)."""
    return np.asarray(np.fft.irfft(np.where(in_band, spectrum, 0.0), n), dtype=np.float64)


def high_band_indicators(
    band: FloatArray,
    fs: float,
    t0_s: float,
    clock: AngleClock,
    output_ratio: float,
    lobes: int,
    output_teeth: int,
    final_theta: float = math.inf,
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

    Returns
    -------
    dict
        ``hf_revs``: whole output revolutions analysed; ``hf_sync_fraction``: the share of
        the band's energy that repeats every revolution (0 for noise, 1 for a perfectly
        repeating signal; the noise left in an average of R revolutions is taken out);
        ``hf_sync_kurtosis``: kurtosis of the synchronous average (3 for Gaussian, ~1.5 for
        tones, large for repeating impacts); ``hf_cavitation_index``: the modulation over the
        chamber cycle of the residual (non-repeating) energy, as a fraction of the band's
        mean energy (about 0 for noise and for repeating signals, large when random bursts
        follow the chambers); ``hf_impact_index``: the modulation over the chamber cycle of
        the repeating energy, as a fraction of the band's mean energy (small for steady
        mesh tones and for noise, large for impacts at a fixed phase of the cycle).
    """
    n = band.size
    if clock.t.size < 4 or n <= 2 * EDGE_SAMPLES:
        return {}
    per_rev = 2 * math.pi / output_ratio  # input-shaft angle of one output revolution
    t_first = t0_s + EDGE_SAMPLES / fs
    t_last = t0_s + (n - EDGE_SAMPLES - 2) / fs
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
    # Random, chamber-locked energy: the residual's energy profile over the chamber cycle,
    # the part of its modulation that even and odd passages agree on (noise averages out).
    residual = ((samples - tsa) ** 2).reshape(revs * lobes, SAMPLES_PER_CHAMBER)
    even, odd = fold(residual[0::2]), fold(residual[1::2])
    agreement = float(np.mean((even - even.mean()) * (odd - odd.mean())))
    cavitation = math.sqrt(max(agreement, 0.0)) / total
    return {
        'hf_revs': float(revs),
        'hf_sync_fraction': float(coherent),
        'hf_sync_kurtosis': kurtosis,
        'hf_cavitation_index': cavitation,
        'hf_impact_index': impact,
    }
