"""Compiled inner loops of the order-tracking chain (numba).

The online chain handles a revolution or a tach edge at a time; in numpy each of those is a
dozen small array operations whose fixed cost (~1-2 us each) dominated the chain. These
kernels do the same arithmetic in one compiled call. They are pure functions of their
arguments (state goes in and comes out explicitly), so online and batch use stay identical.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


@numba.njit(cache=True, error_model='numpy', inline='always')
def _pchip_slope(theta: FloatArray, t: FloatArray, k: int) -> float:
    """Fritsch-Carlson slope dt/dtheta at knot ``k`` (0 at the two end knots)."""
    n = theta.size
    if k <= 0 or k >= n - 1:
        return 0.0
    h0 = theta[k] - theta[k - 1]
    h1 = theta[k + 1] - theta[k]
    d0 = (t[k] - t[k - 1]) / h0
    d1 = (t[k + 1] - t[k]) / h1
    if d0 * d1 <= 0.0:
        return 0.0
    w1 = 2.0 * h1 + h0
    w2 = h1 + 2.0 * h0
    return float((w1 + w2) / (w1 / d0 + w2 / d1))


@numba.njit(cache=True, error_model='numpy', inline='always')
def _segment(
    theta: FloatArray, t: FloatArray, k: int
) -> tuple[float, float, float, float, float, float]:
    """Return the PCHIP cubic between knots ``k`` and ``k + 1`` in powers of s.

    ``(x0, 1/h, c0, c1, c2, c3)`` with ``t = c0 + s (c1 + s (c2 + s c3))`` and
    ``s = (theta - x0) / h``: the Hermite form with the Fritsch-Carlson end slopes, computed
    once per segment (knots change about once a revolution, queries every 1/m of one).
    """
    x0 = theta[k]
    hh = theta[k + 1] - x0
    y0 = t[k]
    y1 = t[k + 1]
    m0 = hh * _pchip_slope(theta, t, k)
    m1 = hh * _pchip_slope(theta, t, k + 1)
    return x0, 1.0 / hh, y0, m0, 3.0 * (y1 - y0) - 2.0 * m0 - m1, 2.0 * (y0 - y1) + m0 + m1


@numba.njit(cache=True, error_model='numpy', inline='always')
def _cubic(seg: tuple[float, float, float, float, float, float], q: float) -> float:
    """Evaluate a :func:`_segment` cubic at angle ``q``."""
    x0, inv_h, c0, c1, c2, c3 = seg
    s = (q - x0) * inv_h
    return c0 + s * (c1 + s * (c2 + s * c3))


@numba.njit(cache=True, error_model='numpy')
def pchip_eval(theta: FloatArray, t: FloatArray, query: FloatArray) -> FloatArray:
    """Return the PCHIP t(query) of knots (theta, t); segments clipped to knots 1..n-3.

    ``query`` must be sorted for the fast forward search; unsorted queries are still
    answered (the search restarts), just slower.
    """
    n = theta.size
    out = np.empty(query.size)
    k = 1
    seg = _segment(theta, t, k)
    for i in range(query.size):
        q = query[i]
        moved = False
        if k > 1 and q < theta[k]:
            k = 1
            moved = True
        while k < n - 3 and theta[k + 1] <= q:
            k += 1
            moved = True
        if moved:
            seg = _segment(theta, t, k)
        out[i] = _cubic(seg, q)
    return out


@numba.njit(cache=True, error_model='numpy')
def resample_revolutions(
    theta: FloatArray,
    t: FloatArray,
    filtered: FloatArray,
    f0: float,
    fs: float,
    per_rev: float,
    first_rev: int,
    m: int,
    theta_limit: float,
    last_raw: float,
    out: FloatArray,
) -> tuple[int, bool]:
    """Resample whole revolutions of a shaft from the filtered samples.

    Revolution ``r`` covers input angles ``[r, r + 1) * per_rev``; its ``m`` samples are
    placed at the times the PCHIP clock gives and read from ``filtered`` (whose element 0
    is stream sample ``f0``) by Catmull-Rom cubic interpolation.

    Returns
    -------
    count : int
        Revolutions written to ``out[:count]`` (rows of ``m``).
    gap : bool
        True if the next revolution starts before the buffered samples (a stream gap).
    """
    n = theta.size
    count = 0
    k = 1
    seg = _segment(theta, t, k)
    while count < out.shape[0]:
        r = first_rev + count
        if (r + 1) * per_rev > theta_limit:
            break
        # Is the last sample of this revolution buffered (with 2 samples ahead)?
        q_last = (r + (m - 1) / m) * per_rev
        k_last = k
        while k_last < n - 3 and theta[k_last + 1] <= q_last:
            k_last += 1
        if _cubic(_segment(theta, t, k_last), q_last) * fs > last_raw:
            break
        for j in range(m):
            q = (r + j / m) * per_rev
            if theta[k + 1] <= q and k < n - 3:
                while k < n - 3 and theta[k + 1] <= q:
                    k += 1
                seg = _segment(theta, t, k)
            pos = _cubic(seg, q) * fs - f0
            if j == 0 and pos < 1.0:
                return count, True
            i = int(math.floor(pos))
            f = pos - i
            xm1 = filtered[i - 1]
            xi0 = filtered[i]
            x1 = filtered[i + 1]
            x2 = filtered[i + 2]
            out[count, j] = xi0 + 0.5 * f * (
                x1
                - xm1
                + f * (2.0 * xm1 - 5.0 * xi0 + 4.0 * x1 - x2 + f * (3.0 * (xi0 - x1) + x2 - xm1))
            )
        count += 1
    return count, False


@numba.njit(cache=True, error_model='numpy')
def schmitt_edges(
    x: FloatArray,
    low: float,
    high: float,
    level: float,
    min_period: float,
    fs: float,
    base: int,
    armed: bool,
    prev: float,
    cross: float,
    last_edge: float,
    out: FloatArray,
) -> tuple[int, bool, float, float, float]:
    """Rising edges of a pulse train through a Schmitt trigger.

    An edge is armed by a sample ``<= low`` and fires at the next sample ``>= high``; its
    time is the last upward crossing of ``level`` (linear interpolation, carried across
    blocks in ``cross`` as a stream sample position). Edges closer than ``min_period`` (s)
    to the previous accepted one are dropped.

    Returns
    -------
    count, armed, prev, cross, last_edge
        Edge times (s) are in ``out[:count]``; the rest is the trigger state to carry.
    """
    count = 0
    for i in range(x.size):
        v = x[i]
        # NaN ``prev`` (stream start) compares False: no crossing before the first sample.
        if prev < level <= v:
            cross = base + i - 1 + (level - prev) / (v - prev)
        if v <= low:
            armed = True
        elif v >= high and armed:
            armed = False
            edge = cross / fs
            if edge - last_edge >= min_period:
                out[count] = edge
                count += 1
                last_edge = edge
        prev = v
    return count, armed, prev, cross, last_edge


@numba.njit(cache=True, error_model='numpy', fastmath=True)
def harmonic_projection(x: FloatArray, step_re: float, step_im: float, n: int) -> FloatArray:
    """Return |sum_i x_i exp(-i k w i)| for k = 1..n, with ``exp(-i w) = step``.

    The fundamental's phasor advances by one complex multiplication per sample (relative
    drift ~ samples * 1e-16) and harmonic k uses its k-th power.
    """
    acc_re = np.zeros(n)
    acc_im = np.zeros(n)
    p_re = 1.0
    p_im = 0.0
    for i in range(x.size):
        v = x[i]
        q_re = 1.0
        q_im = 0.0
        for k in range(n):
            # q <- q * p: the phasor of harmonic k + 1 at sample i.
            q_re, q_im = q_re * p_re - q_im * p_im, q_re * p_im + q_im * p_re
            acc_re[k] += v * q_re
            acc_im[k] += v * q_im
        p_re, p_im = p_re * step_re - p_im * step_im, p_re * step_im + p_im * step_re
    return np.sqrt(acc_re * acc_re + acc_im * acc_im)


# Sums may be reassociated (vectorised): they are statistics, not a bit-exact recurrence.
@numba.njit(cache=True, error_model='numpy', fastmath=True)
def central_moments(x: FloatArray) -> tuple[float, float, float]:
    """Return (sum d^2, sum d^4, max |d|) of the deviations d = x - mean(x), in two passes."""
    total = 0.0
    for i in range(x.size):
        total += x[i]
    mean = total / x.size
    s2 = 0.0
    s4 = 0.0
    peak = 0.0
    for i in range(x.size):
        d = x[i] - mean
        d2 = d * d
        s2 += d2
        s4 += d2 * d2
        peak = max(peak, abs(d))
    return s2, s4, peak


@numba.njit(cache=True, error_model='numpy')
def aligned_difference_bins(samples: FloatArray, lobes: int, bins: int, align: int) -> FloatArray:
    """Return the energy profile of revolution-to-revolution differences, best-aligned.

    ``samples`` (revs, m) holds ``lobes`` chamber passages per revolution. Each passage of
    revolution r + 1 is compared with the same passage of revolution r shifted by
    -align..align samples (the flattened signal, zeros outside it); at the shift with the
    least difference energy, half the squared difference is averaged into ``bins`` phase
    bins. Returns shape (revs - 1, lobes, bins).
    """
    revs, m = samples.shape
    per_passage = m // lobes
    per_bin = per_passage // bins
    flat = samples.ravel()
    total = flat.size
    out = np.zeros((revs - 1, lobes, bins))
    for r in range(revs - 1):
        for j in range(lobes):
            start = (r + 1) * m + j * per_passage  # the later passage's first sample
            best_lag = 0
            best = math.inf
            for lag in range(-align, align + 1):
                energy = 0.0
                for i in range(per_passage):
                    k = start - m + i + lag
                    earlier = flat[k] if 0 <= k < total else 0.0
                    d = flat[start + i] - earlier
                    energy += d * d
                if energy < best:
                    best = energy
                    best_lag = lag
            for i in range(per_passage):
                k = start - m + i + best_lag
                earlier = flat[k] if 0 <= k < total else 0.0
                d = flat[start + i] - earlier
                out[r, j, i // per_bin] += 0.5 * d * d
            for b in range(bins):
                out[r, j, b] /= per_bin
    return out
