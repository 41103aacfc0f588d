"""The verdict of the diagnosis: a recording's fluctuation factor and its margin to rattle.

The study's threshold (above a critical drag-torque fluctuation factor lambda the idle gear
set loses contact and impacts) becomes a number for one recording in three steps:

1. **Features that no unknown gain touches**, per speed bin of the recording, from the
   order-domain (angle-synchronous) Fourier coefficients of one-second windows:

   - the input shaft's torsional ripple at the chamber order o_c = lobes z1 / z3 and its
     second harmonic, from the input-shaft encoder (rad: the encoder is its own
     calibration). The drag-torque ripple winds up the input drive (coupling and shaft),
     so this ripple grows with lambda and, while the teeth stay in contact, does not
     depend on the gear error;
   - ratios of the vibration channel's order amplitudes: chamber order over mesh order
     (z1), the chamber sidebands of the mesh order over the mesh order, second mesh
     harmonic over the first. A housing transfer gain cancels; the gear error does not,
     which is how the fit sees it.

2. **A model grid**: the same recorder fed by the simulated rig (model and sensor chain,
   without cavitation bursts) at the bin's speed for lambda on :data:`LAMBDA_GRID` and the
   tooth-error scale ``ste_scale`` (rho_a) on :data:`STE_GRID`; the unknowns of the
   recording (lambda, ste_scale, a speed-dependent lambda) are replaced, everything else
   is the user's model of the rig. Points run in parallel processes and are cached per
   speed.

3. **A fit**: chi-square over the features (measured standard errors plus a model-error
   allowance per feature), profiled over ste_scale; the interval is where the profile is
   within a 90 % threshold of its minimum (scaled up by the reduced chi-square when the
   model does not fit to within the allowances). The critical factors come from
   :func:`~gerotor_ros.core.model.critical.critical_fluctuation_factors` at the fitted ste_scale,
   and the margin is critical minus estimate.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gerotor_ros.core.diagnosis.features import (
    LAMBDA_GRID,
    MIN_WINDOWS,
    STE_GRID,
    VIBRATION_MAX_HZ,
    WINDOW_S,
    FeatureRecorder,
    Orders,
    SpeedBin,
)
from gerotor_ros.core.diagnosis.fit import fit_bin
from gerotor_ros.core.diagnosis.grid import (
    MODEL_UNKNOWNS,
    GridStore,
    grid_setup,
    model_grid,
    unknowns_removed,
)
from gerotor_ros.core.errors import DiagnosisError
from gerotor_ros.core.model.critical import critical_fluctuation_factors
from gerotor_ros.core.model.params import ModelParams

FloatArray = NDArray[np.float64]


def _regime(estimate: float, contact_loss: float | None, back_side: float | None) -> str:
    if back_side is not None and estimate >= back_side:
        return 'double_sided'
    if contact_loss is not None and estimate >= contact_loss:
        return 'single_sided'
    return 'none'


def diagnose_bin(
    recorder: FeatureRecorder,
    measured: SpeedBin,
    params: ModelParams,
    jobs: int = 1,
    progress: Callable[[str], None] | None = None,
    store: GridStore | None = None,
) -> dict[str, Any]:
    """Return the JSON-ready diagnosis of one speed bin (see :func:`diagnose`)."""
    setup = grid_setup(recorder, params, measured.speed_rpm)
    if progress:
        progress(f'model grid at {setup.speed_rpm:.0f} rpm '
                 f'({len(LAMBDA_GRID) * len(STE_GRID)} points)')  # fmt: skip
    points = model_grid(setup, jobs, store=store)
    fit = fit_bin(measured, points)
    model = ModelParams.from_mapping(setup.params, ste_scale=fit.ste_scale)
    critical = critical_fluctuation_factors(model, setup.speed_rpm)
    loss, back = critical.contact_loss, critical.back_side
    # More tooth error brings contact loss earlier: the margin's low end takes the largest
    # ste_scale the fit allows (one more search when the data leave ste_scale open).
    loss_worst = loss
    if fit.ste_high > 1.05 * fit.ste_scale and loss is not None:
        worst = ModelParams.from_mapping(setup.params, ste_scale=fit.ste_high)
        found = critical_fluctuation_factors(worst, setup.speed_rpm).contact_loss
        loss_worst = loss if found is None else min(loss, found)

    def margin(x: float, critical: float | None = loss) -> float | None:
        return None if critical is None else float(critical - x)

    return {
        'speed_rpm': measured.speed_rpm,
        'windows': measured.windows,
        'start_s': measured.start_s,
        'end_s': measured.end_s,
        'fluctuation_factor': {'estimate': fit.estimate, 'low': fit.low, 'high': fit.high},
        'ste_scale': fit.ste_scale,
        'ste_scale_interval': [fit.ste_low, fit.ste_high],
        'critical_fluctuation_factor': {
            'contact_loss': loss,
            'back_side': back,
            'contact_loss_at_ste_high': loss_worst,
        },
        'margin': {
            'estimate': margin(fit.estimate),
            'low': margin(fit.high, loss_worst),
            'high': margin(fit.low),
        },
        'impact_regime_predicted': _regime(fit.estimate, loss, back),
        'fit': {
            'features': fit.features,
            'residual': fit.chi2_min,
            'dof': fit.dof,
            'profile': {
                'fluctuation_factor': fit.profile[0][::5].tolist(),
                'chi2': fit.profile[1][::5].tolist(),
            },
            'grid': {
                'fluctuation_factor': list(LAMBDA_GRID),
                'ste_scale': list(STE_GRID),
                'curves': {
                    f: {str(s): c.tolist() for s, c in v.items()} for f, v in fit.curves.items()
                },  # fmt: skip
                'contact_loss_ratio': {
                    str(s): [p['contact_loss_ratio'] for p in points if p['ste_scale'] == s]
                    for s in STE_GRID
                },
            },
        },
    }


def diagnose(
    recorder: FeatureRecorder,
    params: ModelParams,
    jobs: int = 1,
    progress: Callable[[str], None] | None = None,
    store: GridStore | None = None,
) -> dict[str, Any]:
    """Diagnose a recorded stream against the model: report.json's ``diagnosis``.

    Parameters
    ----------
    recorder : FeatureRecorder
        Fed with the whole recording.
    params : ModelParams
        The user's model of the rig (the recording's unknowns, :data:`MODEL_UNKNOWNS`,
        are replaced before use).
    jobs : int
        Processes running the model grid.
    progress : callable, optional
        Called with a line of text before each speed bin's model grid runs.
    store : GridStore, optional
        Model grids kept across runs (:func:`gerotor_ros.cache.grid_store`).

    Returns
    -------
    dict
        The bin with the smallest margin to contact loss at the top level
        (``fluctuation_factor``, ``critical_fluctuation_factor``, ``margin``,
        ``impact_regime_predicted``, ``speed_rpm``, ``fit``) and every bin in ``bins``.

    Raises
    ------
    DiagnosisError
        If the recording has no vibration channel, no shaft angle or too little data.
    """
    orders = Orders.of(params)
    bins = recorder.bins(orders)
    if not bins:
        raise DiagnosisError(
            f'no speed held for {MIN_WINDOWS} windows of {WINDOW_S:g} s: nothing to diagnose'
        )
    results = [diagnose_bin(recorder, b, params, jobs, progress, store) for b in bins]

    def worst(r: dict[str, Any]) -> float:
        m = r['margin']['estimate']
        return math.inf if m is None else float(m)

    best = min(results, key=worst)
    top: dict[str, Any] = {**best}
    top['bins'] = results
    top['channel'] = recorder.channel
    top['angle_source'] = 'encoder' if recorder.has_encoder else 'tach'
    used = set(top['fit']['features'])
    notes = []
    if not any(f.startswith('encoder_') for f in used):
        interval = recorder.encoder_interval_s()
        if interval:
            chamber_hz = Orders.of(params).chamber * top['speed_rpm'] / 60.0
            notes.append(
                f'encoder readings every {interval * 1e3:.1f} ms cannot resolve the chamber '
                f'order ({chamber_hz:.0f} Hz aliases near 0 Hz or their Nyquist frequency): '
                'lambda from vibration ratios only'
            )
        else:
            notes.append('no input-shaft encoder readings: lambda from vibration ratios only')
    if not any(f.startswith('vibration_') for f in used):
        notes.append(
            f'no vibration ratio used (channel {recorder.channel} dead, or its orders above '
            f'{VIBRATION_MAX_HZ:g} Hz): the tooth-error scale is barely observed, so the '
            "margin's low end uses the largest one the fit allows"
        )
    top['notes'] = notes
    top['model_parameters'] = {k: v for k, v in unknowns_removed(params).as_dict().items()
                               if k not in MODEL_UNKNOWNS}  # fmt: skip
    return top
