"""Frequency weightings of IEC 61672-1:2013 (sound level meters)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

# Pole frequencies of IEC 61672-1:2013, eq. (E.1)-(E.6), in Hz.
_F1 = 20.598997
_F2 = 107.65265
_F3 = 737.86223
_F4 = 12194.217
# Normalisation so that the weighting is exactly 0 dB at 1 kHz (A_1000 = -2.000 dB).
_A1000_DB = -2.000


def a_weighting_db(frequency_hz: ArrayLike) -> NDArray[np.float64]:
    """Return the A-weighting in dB at ``frequency_hz``.

    Parameters
    ----------
    frequency_hz : array_like
        Frequencies in Hz (>= 0). At 0 Hz the result is ``-inf``.

    Returns
    -------
    ndarray
        A(f) in dB, 0 dB at 1 kHz (IEC 61672-1:2013, Annex E, eq. E.6).
    """
    f2 = np.asarray(frequency_hz, dtype=np.float64) ** 2
    with np.errstate(divide='ignore'):
        gain = (_F4**2 * f2**2) / (
            (f2 + _F1**2) * np.sqrt((f2 + _F2**2) * (f2 + _F3**2)) * (f2 + _F4**2)
        )
        return np.asarray(20.0 * np.log10(gain) - _A1000_DB, dtype=np.float64)


def a_weighting_power(frequency_hz: ArrayLike) -> NDArray[np.float64]:
    """Return the A-weighting as a power gain |H_A(f)|^2 (dimensionless)."""
    return np.asarray(10.0 ** (a_weighting_db(frequency_hz) / 10.0), dtype=np.float64)
