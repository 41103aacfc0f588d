"""The model grid (diagnosis step 2): the recording's features from the simulated rig.

The same :class:`~gerotor_ros.core.diagnosis.features.FeatureRecorder` is fed by the simulated
rig at a bin's speed for every (lambda, ste_scale) of the grid. Points run in parallel
processes; a grid is kept in memory and, through a :class:`GridStore` the caller hands in
(the disk cache of :mod:`gerotor_ros.cache`), across runs. The store's key covers the
setup and the source of every module the points depend on.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from gerotor_ros.core.diagnosis.features import (
    LAMBDA_GRID,
    MODEL_SECONDS,
    MODEL_SETTLE_S,
    STE_GRID,
    FeatureRecorder,
    Orders,
)
from gerotor_ros.core.errors import DiagnosisError
from gerotor_ros.core.model.params import ModelParams
from gerotor_ros.core.model.profile import SpeedProfile
from gerotor_ros.core.rig.sensors import DAQ_RATES_HZ, SensorParams
from gerotor_ros.core.rig.simulated import SimulatedRig

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class GridSetup:
    """What the model grid must imitate of the recording (see :func:`grid_setup`)."""

    params: dict[str, Any]
    speed_rpm: float
    channel: str
    sample_rate_hz: float
    encoder_lines: int
    encoder_step: int
    seconds: float = MODEL_SECONDS


MODEL_UNKNOWNS = {'fluctuation_factor': 0.0, 'ste_scale': 1.0, 'cavitation_onset_rpm': 0.0}
"""Model parameters a recording cannot tell (set per grid point or switched off)."""


def unknowns_removed(params: ModelParams) -> ModelParams:
    """Return the user's model with what the diagnosis estimates reset (never read)."""
    return params.replace(**MODEL_UNKNOWNS)


def grid_setup(recorder: FeatureRecorder, params: ModelParams, speed_rpm: float) -> GridSetup:
    """Return the model-grid settings that imitate ``recorder``'s stream at one speed."""
    info = recorder.info
    if info is None or recorder.channel is None:
        raise DiagnosisError('no stream description or vibration channel')
    fs = info.sample_rate_hz
    rate = fs if fs in DAQ_RATES_HZ else 51200.0
    channel = recorder.channel
    if channel not in ('accel_x', 'accel_y', 'accel_z', 'mic'):
        channel = 'mic' if channel.startswith('mic') else 'accel_x'
    count = recorder.encoder_resolution_rad()
    lines = min(1 << 20, max(1, round(2 * np.pi / count / 4))) if count else 1024
    interval = recorder.encoder_interval_s()
    step = max(1, round(interval * rate)) if interval else round(rate / 500.0)
    return GridSetup(
        unknowns_removed(params).as_dict(), round(float(speed_rpm), 1), channel, rate,
        int(lines), int(step),
    )  # fmt: skip


def record_rig(
    rig: SimulatedRig, seconds: float, settle_s: float, encoder_step: int
) -> tuple[FeatureRecorder, dict[str, float]]:
    """Feed ``seconds`` of a simulated rig to a new :class:`FeatureRecorder`, as a bag would.

    The first ``settle_s`` are dropped; an encoder reading (the rig's quantised input-shaft
    angle) every ``encoder_step`` samples (none for 0), stamped on the DAQ clock as the
    sim_rig node stamps it. Also returns the model's contact-loss and back-side-contact fractions.
    """
    info = rig.stream_info()
    recorder = FeatureRecorder(info.channel_names[0] if len(info.channel_names) == 1 else None)
    recorder.add_info(info)
    fs, block = info.sample_rate_hz, rig.block_size
    settle = int(round(settle_s * fs / block))
    total = settle + max(1, int(round(seconds * fs / block)))
    loss = back = kept = 0
    for k in range(total):
        index = rig.next_index
        out = rig.next_block()
        if k < settle:
            continue
        stamp = round(index * 1e9 / fs)
        recorder.add_block(stamp, info.channel_names, out.samples.astype(np.float32))
        if encoder_step > 0:
            for j in range(-index % encoder_step, block, encoder_step):
                t_ns = stamp + round(j * 1e9 / fs)
                recorder.add_encoder(t_ns, float(out.truth['encoder_rad'][j]))
        c12, c23 = out.truth['contact12'], out.truth['contact23']
        loss += int(np.count_nonzero((c12 == 0) | (c23 == 0)))
        back += int(np.count_nonzero((c12 < 0) | (c23 < 0)))
        kept += c12.size
    contact = {
        'contact_loss_ratio': loss / max(kept, 1),
        'back_contact_ratio': back / max(kept, 1),
    }
    return recorder, contact


def model_point(setup: GridSetup, fluctuation: float, ste_scale: float) -> dict[str, Any]:
    """Run the simulated rig at one grid point through a :class:`FeatureRecorder`.

    Returns the speed bin (its coefficients), the contact-loss and back-side-contact
    fractions of the analysed time.
    """
    params = ModelParams.from_mapping(
        setup.params, fluctuation_factor=fluctuation, ste_scale=ste_scale
    )
    sensors = SensorParams(sample_rate_hz=setup.sample_rate_hz, encoder_lines=setup.encoder_lines)
    block = 2048
    rig = SimulatedRig(params, sensors, SpeedProfile(setup.speed_rpm), [setup.channel], block, 0)
    recorder, contact = record_rig(rig, setup.seconds, MODEL_SETTLE_S, setup.encoder_step)
    bins = recorder.bins(Orders.of(params), min_windows=1)
    if not bins:
        raise DiagnosisError('the model run gave no speed bin (too short?)')
    b = max(bins, key=lambda b: b.windows)
    return {
        'fluctuation_factor': fluctuation,
        'ste_scale': ste_scale,
        'bin': b,
        **contact,
    }


def _point_task(task: tuple[GridSetup, float, float]) -> dict[str, Any]:
    return model_point(*task)


_GRID_CACHE: dict[tuple[Any, ...], list[dict[str, Any]]] = {}


def _cache_key(setup: GridSetup) -> tuple[Any, ...]:
    return (repr(sorted(setup.params.items())), setup.speed_rpm, setup.channel,
            setup.sample_rate_hz, setup.encoder_lines, setup.encoder_step, setup.seconds,
            LAMBDA_GRID, STE_GRID)  # fmt: skip


def model_grid(
    setup: GridSetup,
    jobs: int = 1,
    progress: Callable[[int, int], None] | None = None,
    store: GridStore | None = None,
) -> list[dict[str, Any]]:
    """Return the model points of the (lambda, ste_scale) grid at one speed.

    Parameters
    ----------
    setup : GridSetup
        What the grid imitates of the recording.
    jobs : int
        Processes running the points.
    progress : callable, optional
        Called with (points done, points in all).
    store : GridStore, optional
        Grids kept across runs (read first, written after a computation).
    """
    key = _cache_key(setup)
    if key in _GRID_CACHE:
        return _GRID_CACHE[key]
    stored = store.load(store_key(setup)) if store is not None else None
    if stored is not None:
        _GRID_CACHE[key] = stored
        return stored
    tasks = [(setup, lam, s) for s in STE_GRID for lam in LAMBDA_GRID]
    points: list[dict[str, Any]] = []
    if jobs <= 1:
        for task in tasks:
            points.append(_point_task(task))
            if progress:
                progress(len(points), len(tasks))
    else:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        context = multiprocessing.get_context('spawn')
        with ProcessPoolExecutor(jobs, mp_context=context) as pool:
            for point in pool.map(_point_task, tasks, chunksize=4):
                points.append(point)
                if progress:
                    progress(len(points), len(tasks))
    _GRID_CACHE[key] = points
    if store is not None:
        store.save(store_key(setup), points)
    return points


class GridStore(Protocol):
    """Where computed grids are kept between runs (keys are hex digests)."""

    def load(self, key: str) -> list[dict[str, Any]] | None:
        """Return the grid stored under ``key``, or None (missing or unreadable)."""
        ...

    def save(self, key: str, points: list[dict[str, Any]]) -> None:
        """Keep ``points`` under ``key``; a store that cannot write only costs a rerun."""
        ...


_CODE_DIRS = ('model', 'rig', 'diagnosis')
"""Sub-packages of core whose source invalidates stored grids when it changes."""


def store_key(setup: GridSetup) -> str:
    """Return the key of a grid: its setup and the source of the code that computes it."""
    digest = hashlib.sha1(repr(_cache_key(setup)).encode())
    core = Path(__file__).resolve().parents[1]
    for name in _CODE_DIRS:
        for path in sorted((core / name).glob('*.py')):
            digest.update(path.read_bytes())
    return digest.hexdigest()[:20]
