"""Time-synchronous averaging per shaft and the signals gear metrics use.

TSA (Braun 1975; McFadden 1987, docs/model.md): the mean of N angle-resampled revolutions.
Components synchronous with the shaft pass unchanged; a component at order o is multiplied by
the comb response H(o) = sin(pi N o) / (N sin(pi o)) (phase aside); incoherent noise falls as
1/sqrt(N).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gerotor_ros.core.errors import SignalError

FloatArray = NDArray[np.float64]


def comb_response(order: float | FloatArray, n_revs: int) -> FloatArray:
    """Return |H(o)| of an N-revolution synchronous average at (fractional) orders ``o``."""
    o = np.asarray(order, dtype=np.float64)
    num = np.sin(np.pi * n_revs * o)
    den = n_revs * np.sin(np.pi * o)
    with np.errstate(divide='ignore', invalid='ignore'):
        out = np.where(np.abs(den) < 1e-12, 1.0, np.abs(num / den))
    return np.asarray(out)


def synchronous_average(revs: FloatArray) -> FloatArray:
    """Return the TSA (mean over axis 0) of revolutions of shape (N, M)."""
    revs = np.asarray(revs, dtype=np.float64)
    if revs.ndim != 2 or revs.shape[0] == 0:
        raise SignalError(f'need revolutions of shape (N >= 1, M), got {revs.shape}')
    return np.asarray(revs.mean(axis=0), dtype=np.float64)


class SynchronousAverager:
    """Online TSA of one shaft.

    Parameters
    ----------
    samples_per_rev : int
        Samples per revolution M.
    mode : str
        ``'block'``: average ``n_revs`` revolutions, publish, start again (independent records);
        ``'running'``: cumulative mean of every revolution so far;
        ``'exponential'``: y <- y + (x - y) / n_revs once n_revs revolutions have been seen
        (a cumulative mean before that, so the start is not biased).
    n_revs : int
        Revolutions per record (block) or the effective memory (exponential).
    """

    def __init__(self, samples_per_rev: int, mode: str = 'block', n_revs: int = 64) -> None:
        if mode not in ('block', 'running', 'exponential'):
            raise SignalError(f'unknown TSA mode {mode!r}; use block, running or exponential')
        if n_revs < 1:
            raise SignalError(f'n_revs must be >= 1, got {n_revs}')
        self.m = samples_per_rev
        self.mode = mode
        self.n_revs = n_revs
        self.reset()

    def reset(self) -> None:
        """Start a new average."""
        self._sum = np.zeros(self.m)
        self._mean = np.zeros(self.m)
        self.count = 0

    def add(self, revs: FloatArray) -> list[tuple[FloatArray, int]]:
        """Add revolutions (shape (n, M)); return the averages completed, with their N.

        ``block`` returns one (average, N = n_revs) per completed record; ``running`` and
        ``exponential`` return the current average after the last added revolution.
        """
        revs = np.atleast_2d(np.asarray(revs, dtype=np.float64))
        if revs.shape[1] != self.m:
            raise SignalError(f'revolutions must have {self.m} samples, got {revs.shape[1]}')
        out: list[tuple[FloatArray, int]] = []
        for rev in revs:
            self.count += 1
            if self.mode == 'exponential' and self.count > self.n_revs:
                self._mean += (rev - self._mean) / self.n_revs
            else:
                self._mean += (rev - self._mean) / self.count
            if self.mode == 'block' and self.count == self.n_revs:
                out.append((self._mean.copy(), self.count))
                self.reset()
        if self.mode != 'block' and revs.shape[0]:
            out.append(
                (
                    self._mean.copy(),
                    min(self.count, self.n_revs) if self.mode == 'exponential' else self.count,
                )
            )
        return out

    @property
    def current(self) -> FloatArray:
        """Return the average so far (the record in progress for ``block``)."""
        return np.array(self._mean, dtype=np.float64)


@dataclass(frozen=True)
class GearSignals:
    """Signals derived from a TSA (McFadden; Stewart 1977; Zakrajsek et al. 1993).

    Attributes
    ----------
    tsa : ndarray
        The average y.
    regular : ndarray
        Shaft orders 1..2, mesh harmonics n z and their first-order sidebands n z +- 1.
    residual : ndarray
        y minus shaft orders 1..2 and mesh harmonics.
    difference : ndarray
        y minus the regular signal.
    mesh_amplitudes : ndarray
        Amplitudes of mesh harmonics 1..H (unit of y).
    """

    tsa: FloatArray
    regular: FloatArray
    residual: FloatArray
    difference: FloatArray
    mesh_amplitudes: FloatArray


def order_spectrum(tsa: FloatArray) -> FloatArray:
    """Return the single-sided amplitude order spectrum of one-revolution TSA (orders 0..M/2)."""
    m = tsa.size
    spec = np.abs(np.fft.rfft(tsa)) * 2 / m
    spec[0] /= 2
    if m % 2 == 0:
        spec[-1] /= 2
    return np.asarray(spec)


def gear_signals(tsa: FloatArray, teeth: int, harmonics: int = 3) -> GearSignals:
    """Split a one-revolution TSA of a gear with ``teeth`` teeth into regular/residual/difference.

    Raises
    ------
    SignalError
        If the TSA is too short to hold the requested mesh harmonics.
    """
    tsa = np.asarray(tsa, dtype=np.float64)
    m = tsa.size
    top = harmonics * teeth + 1
    if top >= m // 2:
        raise SignalError(
            f'{m} samples per revolution cannot hold mesh harmonic {harmonics} of {teeth} teeth'
        )
    spec = np.fft.rfft(tsa)
    orders = np.arange(spec.size)
    mesh = np.zeros(spec.size, bool)
    for n in range(1, harmonics + 1):
        mesh[n * teeth] = True
    shaft = (orders >= 1) & (orders <= 2)
    sidebands = np.zeros(spec.size, bool)
    for n in range(1, harmonics + 1):
        sidebands[[n * teeth - 1, n * teeth + 1]] = True
    keep_reg = shaft | mesh | sidebands
    keep_res = shaft | mesh
    regular = np.fft.irfft(np.where(keep_reg, spec, 0), n=m)
    residual = tsa - np.fft.irfft(np.where(keep_res, spec, 0), n=m)
    difference = tsa - regular
    amplitudes = 2 * np.abs(spec[[n * teeth for n in range(1, harmonics + 1)]]) / m
    return GearSignals(tsa, regular, residual, difference, amplitudes)
