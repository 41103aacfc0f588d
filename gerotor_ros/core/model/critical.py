"""Critical fluctuation factors of the model: where the idle gear set starts to rattle.

The study's central result: above a critical drag-torque fluctuation factor lambda
(peak-to-peak over mean) the meshes lose contact (single-sided impacts), and further up the
teeth hit their back flanks (double-sided). :func:`critical_fluctuation_factors` finds both
at one input speed by a grid over lambda refined by bisection, each point a run of the
study's protocol (:func:`~gerotor_ros.core.model.analysis.analyse_operating_point`).

Quasi-statically the mesh force T_d (1 + lambda/2 g) / r_b reverses at lambda = 2, so
contact loss can come no later than that without dynamics; the mesh and shaft dynamics and
the gear error bring it earlier at most speeds.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from gerotor_ros.core.errors import ParameterError
from gerotor_ros.core.model.analysis import Protocol, analyse_operating_point
from gerotor_ros.core.model.params import ModelParams
from gerotor_ros.core.model.train import GearTrain, build_gear_train

LAMBDA_GRID = tuple(float(x) for x in np.arange(0.0, 8.01, 0.5))
"""Fluctuation factors run first (pp/mean); the crossings are then bisected."""


@dataclass(frozen=True)
class CriticalFactors:
    """The critical fluctuation factors at one speed (lambda as peak-to-peak / mean).

    ``contact_loss`` and ``back_side`` are None when the grid's largest lambda does not reach
    them; ``resolution`` is the width of the bisection bracket left (same unit).
    """

    speed_rpm: float
    contact_loss: float | None
    back_side: float | None
    resolution: float
    runs: int

    def as_dict(self) -> dict[str, Any]:
        """Return the JSON-ready form."""
        return dataclasses.asdict(self)


def _regime(params: ModelParams, speed_rpm: float, protocol: Protocol, train: GearTrain) -> int:
    """Return 0 (contact kept), 1 (contact loss) or 2 (back-side contact) on either mesh."""
    s = analyse_operating_point(params, speed_rpm, protocol, train).summary
    if s['back_contact_ratio'] > 0 or s['back_contact_ratio_23'] > 0:
        return 2
    if s['contact_loss_ratio'] > 0 or s['contact_loss_ratio_23'] > 0:
        return 1
    return 0


def critical_fluctuation_factors(
    params: ModelParams,
    speed_rpm: float,
    protocol: Protocol | None = None,
    grid: tuple[float, ...] = LAMBDA_GRID,
    resolution: float = 0.05,
    progress: Callable[[int], None] | None = None,
) -> CriticalFactors:
    """Return the first lambda with contact loss and the first with back-side contact.

    ``protocol``: how each point is simulated (default: the study's 500/300 mesh periods).

    "First" is the smallest lambda of ``grid`` at which the regime is reached, bisected
    against the grid point below it down to ``resolution``: the regime need not be
    monotone in lambda (the study's backlash sweep has windows), the grid sets which
    crossing is reported.

    Raises
    ------
    ParameterError
        For a speed that is not positive, a grid that does not start at 0 or is not
        increasing, or a resolution that is not positive.
    """
    if not (speed_rpm > 0 and math.isfinite(speed_rpm)):
        raise ParameterError(f'speed must be a positive number of rpm, got {speed_rpm!r}')
    if not grid or grid[0] != 0.0 or any(b <= a for a, b in zip(grid, grid[1:])):
        raise ParameterError('the lambda grid must start at 0 and increase')
    if not resolution > 0:
        raise ParameterError(f'resolution must be positive, got {resolution!r}')
    protocol = protocol if protocol is not None else Protocol()
    train = build_gear_train(params)
    cache: dict[float, int] = {}

    def regime(lam: float) -> int:
        if lam not in cache:
            point = dataclasses.replace(train, params=params.replace(fluctuation_factor=lam))
            cache[lam] = _regime(point.params, speed_rpm, protocol, point)
            if progress:
                progress(len(cache))
        return cache[lam]

    found: dict[int, float | None] = {1: None, 2: None}
    previous = grid[0]
    for lam in grid:
        level = regime(lam)
        for wanted in (1, 2):
            if found[wanted] is None and level >= wanted:
                low, high = previous, lam
                while high - low > resolution:
                    mid = 0.5 * (low + high)
                    if regime(mid) >= wanted:
                        high = mid
                    else:
                        low = mid
                found[wanted] = high
        if found[2] is not None:
            break
        previous = lam
    return CriticalFactors(float(speed_rpm), found[1], found[2], resolution, len(cache))
