"""Condition indicators for gears and cavitation (formulas and sources in each docstring)."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from gerotor_ros.core.errors import SignalError
from gerotor_ros.core.signal import kernels

FloatArray = NDArray[np.float64]


def _moments(x: FloatArray) -> tuple[int, float, float, float]:
    """Return (N, sum d^2, sum d^4, max |d|) of d = x - mean(x)."""
    x = np.ascontiguousarray(x, dtype=np.float64)
    if x.size == 0:
        raise SignalError('indicator of an empty record')
    s2, s4, peak = kernels.central_moments(x)
    return x.size, float(s2), float(s4), float(peak)


def kurtosis(x: FloatArray) -> float:
    """Return the kurtosis N sum (x - mean)^4 / (sum (x - mean)^2)^2 (3 for Gaussian noise)."""
    n, s2, s4, _ = _moments(x)
    if s2 == 0:
        raise SignalError('kurtosis of a constant signal is undefined')
    return n * s4 / s2**2


def crest_factor(x: FloatArray) -> float:
    """Return max|x - mean| / RMS(x - mean) (sqrt 2 for a sine)."""
    n, s2, _, peak = _moments(x)
    if s2 == 0:
        raise SignalError('crest factor of a constant signal is undefined')
    return peak / math.sqrt(s2 / n)


def kurtosis_and_crest_factor(x: FloatArray) -> tuple[float, float]:
    """Return :func:`kurtosis` and :func:`crest_factor` of ``x`` from one pass over it."""
    n, s2, s4, peak = _moments(x)
    if s2 == 0:
        raise SignalError('kurtosis and crest factor of a constant signal are undefined')
    return n * s4 / s2**2, peak / math.sqrt(s2 / n)


def fm0(tsa: FloatArray, mesh_amplitudes: FloatArray) -> float:
    """Return FM0 = peak-to-peak(TSA) / sum of mesh-harmonic amplitudes (Stewart 1977)."""
    total = float(np.sum(mesh_amplitudes))
    if total == 0:
        raise SignalError('FM0 needs non-zero mesh harmonics')
    return float((np.max(tsa) - np.min(tsa)) / total)


def fm4(difference: FloatArray) -> float:
    """Return FM4 = kurtosis of the difference signal (Stewart 1977); about 3 when healthy."""
    return kurtosis(difference)


class Na4:
    """NA4 (Zakrajsek, Townsend & Decker 1993) of successive records.

    The residual kurtosis normalised by the running mean of the residual variance over the
    records of the run.

    NA4(M) = N sum_i (r_iM - mean r_M)^4 / [ (1/M) sum_j sum_i (r_ij - mean r_j)^2 / N ]^2 / N^2
    (written here as m4_M / (mean_j m2_j)^2 with central moments m_k).
    """

    def __init__(self) -> None:
        self._variances: list[float] = []

    def update(self, residual: FloatArray) -> float:
        """Add the residual of a new record and return its NA4."""
        r = np.asarray(residual, dtype=np.float64)
        d = r - r.mean()
        m2 = float(np.mean(d * d))
        if m2 == 0:
            raise SignalError('NA4 of a constant residual is undefined')
        self._variances.append(m2)
        mean_var = float(np.mean(self._variances))
        return float(np.mean(d**4) / mean_var**2)

    @property
    def records(self) -> int:
        """Return the number of records seen."""
        return len(self._variances)


def harmonic_ratios(amplitudes: FloatArray) -> tuple[float, float]:
    """Return HR2 = A2/A1 and HR3 = A3/A1 of mesh-harmonic amplitudes (docs/model.md)."""
    if amplitudes.size < 3 or amplitudes[0] == 0:
        raise SignalError('harmonic ratios need three mesh harmonics with A1 > 0')
    return float(amplitudes[1] / amplitudes[0]), float(amplitudes[2] / amplitudes[0])
