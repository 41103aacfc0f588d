"""The reference input speed of a model run: constant, a linear ramp, or a measured profile."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gerotor_ros.core.errors import ParameterError

FloatArray = NDArray[np.float64]
_TWO_PI = 2.0 * math.pi
_RPM = 60.0 / _TWO_PI


@dataclass(frozen=True)
class SpeedProfile:
    """Reference input speed: constant, a linear ramp between two speeds, or tabulated.

    Parameters
    ----------
    start_rpm : float
        Input speed before the ramp (rpm).
    end_rpm : float, optional
        Input speed after the ramp (rpm); ``None`` for a constant speed.
    ramp_start_s, ramp_duration_s : float
        When the ramp starts and how long it lasts (s).
    knots_rpm : tuple of float
        A measured profile instead: speeds at t = k ``knot_interval_s`` (rpm), linear in
        between, the last one held (see :meth:`tabulated`); empty for the analytic forms.
    knot_interval_s : float
        Spacing of ``knots_rpm`` (s).
    """

    start_rpm: float
    end_rpm: float | None = None
    ramp_start_s: float = 0.0
    ramp_duration_s: float = 0.0
    knots_rpm: tuple[float, ...] = ()
    knot_interval_s: float = 0.0

    @classmethod
    def tabulated(cls, times_s: FloatArray, rpm: FloatArray, interval_s: float) -> SpeedProfile:
        """Return a profile through measured (time, speed) points, resampled every interval.

        Times are from the start of the simulation; before the first point its speed holds.
        """
        times_s, rpm = np.asarray(times_s, dtype=float), np.asarray(rpm, dtype=float)
        if times_s.size < 2 or not interval_s > 0:
            raise ParameterError('a tabulated profile needs two points and a positive interval')
        grid = np.arange(0.0, float(times_s.max()) + interval_s, interval_s)
        knots = tuple(float(v) for v in np.interp(grid, times_s, rpm))
        return cls(knots[0], knots_rpm=knots, knot_interval_s=float(interval_s))

    def __post_init__(self) -> None:
        if self.knots_rpm:
            if len(self.knots_rpm) < 2 or not self.knot_interval_s > 0:
                raise ParameterError(
                    'a tabulated profile needs two speeds and a positive interval'
                )
            bad = [v for v in self.knots_rpm if not (math.isfinite(v) and 0 < v <= 20000)]
            if bad:
                raise ParameterError(f'input speed must be in (0, 20000] rpm, got {bad[0]!r}')
        for value in (self.start_rpm, self.end_rpm):
            if value is not None and not (math.isfinite(value) and 0 < value <= 20000):
                raise ParameterError(f'input speed must be in (0, 20000] rpm, got {value!r}')
        if self.end_rpm is not None and not self.ramp_duration_s > 0:
            raise ParameterError(
                f'a ramp needs a positive duration, got {self.ramp_duration_s!r} s'
            )
        if self.ramp_start_s < 0:
            raise ParameterError(f'ramp start must be >= 0 s, got {self.ramp_start_s!r}')

    def packed(self) -> tuple[float, float, float, float]:
        """Return (omega0, omega1, t_start, duration) for the kernel (rad/s, s)."""
        w0 = self.start_rpm / _RPM
        if self.end_rpm is None:
            return w0, w0, 1e300, 1.0
        return w0, self.end_rpm / _RPM, self.ramp_start_s, self.ramp_duration_s

    def table(self) -> FloatArray:
        """Return the tabulated profile for the kernel: speeds (rad/s), then angles (rad)."""
        if not self.knots_rpm:
            return np.zeros(0)
        w = np.asarray(self.knots_rpm) / _RPM
        angle = np.concatenate([[0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) * self.knot_interval_s)])
        return np.concatenate([w, angle])

    def speed_rpm(self, t: FloatArray | float) -> FloatArray:
        """Return the reference input speed at times ``t`` (rpm)."""
        if self.knots_rpm:
            grid = np.arange(len(self.knots_rpm)) * self.knot_interval_s
            return np.asarray(np.interp(np.asarray(t, dtype=np.float64), grid, self.knots_rpm))
        w0, w1, ts, dt = self.packed()
        frac = np.clip((np.asarray(t, dtype=np.float64) - ts) / dt, 0.0, 1.0)
        return np.asarray((w0 + (w1 - w0) * frac) * _RPM)
