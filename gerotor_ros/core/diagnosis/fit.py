"""The fit (diagnosis step 3): chi-square of a bin's features against the model grid.

Profiled over ste_scale; the 90 % interval is where the profile lies within the threshold of
its minimum, scaled up by the reduced chi-square when the model does not fit to within the
allowances.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gerotor_ros.core.diagnosis.features import (
    INTERVAL_CHI2,
    LAMBDA_GRID,
    MODEL_ERROR,
    STE_GRID,
    SpeedBin,
    feature_values,
)
from gerotor_ros.core.errors import DiagnosisError

FloatArray = NDArray[np.float64]


FINE_LAMBDA = np.round(np.arange(0.0, LAMBDA_GRID[-1] + 1e-9, 0.02), 6)
"""Fluctuation factors the chi-square is evaluated at (between grid points: linear)."""

FINE_STE_PER_STEP = 4
"""Points per ste_scale grid step (linear in log ste_scale)."""


@dataclass
class Fit:
    """The fitted fluctuation factor of one speed bin (see :func:`fit_bin`)."""

    estimate: float
    low: float
    high: float
    ste_scale: float
    ste_low: float
    ste_high: float
    chi2_min: float
    dof: int
    features: dict[str, dict[str, float]]
    profile: tuple[FloatArray, FloatArray]
    curves: dict[str, dict[float, FloatArray]]


def _fine_ste() -> FloatArray:
    logs = np.log(np.asarray(STE_GRID))
    out = [logs[0]]
    for a, b in zip(logs, logs[1:]):
        out.extend(a + (b - a) * np.arange(1, FINE_STE_PER_STEP + 1) / FINE_STE_PER_STEP)
    return np.asarray(np.exp(np.asarray(out)), dtype=np.float64)


def _refine(coarse: FloatArray, fine_s: FloatArray) -> FloatArray:
    """Interpolate a (ste, lambda) grid array onto (fine_s, FINE_LAMBDA).

    Linear in lambda on each coarse ste row, then linear in log ste between the rows.
    """
    rows = np.array([np.interp(FINE_LAMBDA, LAMBDA_GRID, row) for row in coarse])
    log_grid = np.log(np.asarray(STE_GRID))
    out = np.empty((fine_s.size, FINE_LAMBDA.size))
    for j in range(FINE_LAMBDA.size):
        out[:, j] = np.interp(np.log(fine_s), log_grid, rows[:, j])
    return out


def fit_bin(measured: SpeedBin, points: list[dict[str, Any]]) -> Fit:
    """Fit lambda (and ste_scale) of one bin to the model grid; profile chi-square interval.

    Raises
    ------
    DiagnosisError
        If the bin has no usable feature.
    """
    values, errors, floors = feature_values(measured)
    names = sorted(values)
    if not names:
        raise DiagnosisError('no feature could be measured in this speed bin')
    lam_grid = np.asarray(LAMBDA_GRID)
    ste_grid = np.asarray(STE_GRID)
    # model[f][i_ste, i_lambda] on the coarse grid
    model = {f: np.full((ste_grid.size, lam_grid.size), np.nan) for f in names}
    model_err = {f: np.zeros((ste_grid.size, lam_grid.size)) for f in names}
    by_point = {(p['ste_scale'], p['fluctuation_factor']): p for p in points}
    for i, s in enumerate(STE_GRID):
        for j, lam in enumerate(LAMBDA_GRID):
            v, e, _ = feature_values(by_point[(s, lam)]['bin'], floors)
            for f in names:
                model[f][i, j] = v.get(f, np.nan)
                model_err[f][i, j] = e.get(f, 0.0)
    names = [f for f in names if np.all(np.isfinite(model[f]))]
    if not names:
        raise DiagnosisError('the model grid gives none of the measured features')
    fine_s = _fine_ste()
    chi2 = np.zeros((fine_s.size, FINE_LAMBDA.size))
    fine_model: dict[str, FloatArray] = {}
    for f in names:
        fine = _refine(model[f], fine_s)
        fine_model[f] = fine
        # The model's own scatter (chaotic rattle does not average out in a few seconds).
        sigma2 = errors[f] ** 2 + _refine(model_err[f], fine_s) ** 2 + MODEL_ERROR[f] ** 2
        chi2 += (values[f] - fine) ** 2 / sigma2
    profile = chi2.min(axis=0)
    best = np.unravel_index(int(np.argmin(chi2)), chi2.shape)
    chi2_min = float(chi2[best])
    dof = max(1, len(names) - 2)
    threshold = chi2_min + INTERVAL_CHI2 * max(1.0, chi2_min / dof)
    inside = FINE_LAMBDA[profile <= threshold]
    ste_inside = fine_s[chi2.min(axis=1) <= threshold]
    s_best = float(fine_s[best[0]])
    features = {}
    for f in names:
        fitted = float(fine_model[f][best])
        features[f] = {
            'measured': values[f],
            'model': fitted,
            'error': errors[f],
            'allowance': MODEL_ERROR[f],
            'residual': (values[f] - fitted) / math.sqrt(errors[f] ** 2 + MODEL_ERROR[f] ** 2),
        }
    curves = {f: {float(s): model[f][i] for i, s in enumerate(STE_GRID)} for f in names}
    return Fit(
        float(FINE_LAMBDA[best[1]]), float(inside.min()), float(inside.max()), s_best,
        float(ste_inside.min()), float(ste_inside.max()), chi2_min, dof, features,
        (FINE_LAMBDA.copy(), profile), curves,
    )  # fmt: skip
