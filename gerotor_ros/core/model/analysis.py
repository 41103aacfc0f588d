"""The study's analyses on the model: one operating point, and sweeps of speed, lambda, backlash.

Protocol of the study (docs/model.md): simulate 500 mesh periods from static equilibrium and
analyse the last 200 (the first 300 are discarded as transient).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gerotor_ros.core.errors import ParameterError
from gerotor_ros.core.model.params import ModelParams
from gerotor_ros.core.model.profile import SpeedProfile
from gerotor_ros.core.model.simulator import SimulationResult, Simulator
from gerotor_ros.core.model.train import GearTrain, build_gear_train
from gerotor_ros.core.signal.bands import band_rms_from_power, power_spectrum
from gerotor_ros.core.signal.spectra import harmonic_amplitudes, mesh_harmonic_rms

FloatArray = NDArray[np.float64]
HARMONICS = 10
"""Mesh harmonics reported for the DTE."""


@dataclass(frozen=True)
class Protocol:
    """How a run is simulated and analysed.

    Attributes
    ----------
    mesh_periods, discard_periods : int
        Simulated and discarded mesh periods (500 and 300 in the study).
    sample_rate_hz : float
        Output sample rate (Hz).
    substeps : int
        RK4 steps per output sample.
    band_split_hz : float
        rms1 below, rms2 above (Hz).
    band_low_hz, band_high_hz : float
        Limits of rms1 and rms2 (Hz); DC and drift below ``band_low_hz`` are excluded.
    sidebands : int
        Pump-frequency sidebands on each side of a mesh harmonic included in rms0.
    """

    mesh_periods: int = 500
    discard_periods: int = 300
    sample_rate_hz: float = 51200.0
    substeps: int = 4
    band_split_hz: float = 3000.0
    band_low_hz: float = 10.0
    band_high_hz: float = 0.45 * 51200.0
    sidebands: int = 0

    def __post_init__(self) -> None:
        if not 0 <= self.discard_periods < self.mesh_periods:
            raise ParameterError(
                f'discard_periods ({self.discard_periods}) must be in '
                f'[0, mesh_periods={self.mesh_periods})'
            )


def impact_regime(contact_loss_ratio: float, back_contact_ratio: float) -> str:
    """Return ``none``, ``single_sided`` or ``double_sided`` (Kahraman & Singh 1990)."""
    if back_contact_ratio > 0:
        return 'double_sided'
    if contact_loss_ratio > 0:
        return 'single_sided'
    return 'none'


@dataclass
class RunAnalysis:
    """One operating point: ``summary`` (JSON-ready) and ``record`` (analysed samples)."""

    summary: dict[str, Any]
    record: SimulationResult
    train: GearTrain


def simulate_operating_point(
    params: ModelParams,
    speed_rpm: float,
    protocol: Protocol = Protocol(),
    train: GearTrain | None = None,
) -> tuple[SimulationResult, GearTrain]:
    """Simulate the protocol's mesh periods at a constant input speed; return the kept record."""
    train = train if train is not None else build_gear_train(params)
    f_mesh = train.mesh_frequency_hz(speed_rpm)
    fs = protocol.sample_rate_hz
    sim = Simulator(params, SpeedProfile(speed_rpm), fs, protocol.substeps, train)
    discard = int(round(protocol.discard_periods / f_mesh * fs))
    keep = int(round((protocol.mesh_periods - protocol.discard_periods) / f_mesh * fs))
    sim.run(discard)
    return sim.run(keep), train


def analyse_record(
    record: SimulationResult, train: GearTrain, speed_rpm: float, protocol: Protocol
) -> dict[str, Any]:
    """Return the JSON-ready indicators of a steady-state record (mesh 1-2 unless named)."""
    fs = protocol.sample_rate_hz
    f_mesh = train.mesh_frequency_hz(speed_rpm)
    f_pump = train.pump_frequency_hz(speed_rpm)
    a12 = record['a12_m_s2']
    a23 = record['a23_m_s2']
    freqs, power = power_spectrum(a12, fs, 'hann')
    high = min(protocol.band_high_hz, fs / 2)
    s12 = record['contact12']
    s23 = record['contact23']
    w_static = train.static_mesh_force_n
    impacts12 = record['impact12_m_s']
    hits = impacts12[impacts12 != 0]
    duration = record.t.size / fs
    clr12, bcr12 = float(np.mean(s12 == 0)), float(np.mean(s12 == -1))
    clr23, bcr23 = float(np.mean(s23 == 0)), float(np.mean(s23 == -1))
    return {
        'input_speed_rpm': float(speed_rpm),
        'fluctuation_factor': train.params.fluctuation_factor,
        'half_backlash_mm': train.params.half_backlash_12_m * 1e3,
        'mesh_frequency_hz': f_mesh,
        'pump_frequency_hz': f_pump,
        'dte_harmonics_m': harmonic_amplitudes(record['dte12_m'], fs, f_mesh, HARMONICS).tolist(),
        'kte_harmonics_m': harmonic_amplitudes(record['kte12_m'], fs, f_mesh, HARMONICS).tolist(),
        'dte23_harmonics_m': harmonic_amplitudes(
            record['dte23_m'], fs, f_mesh, HARMONICS
        ).tolist(),
        'acc_harmonics_m_s2': harmonic_amplitudes(a12, fs, f_mesh, HARMONICS).tolist(),
        'acc_rms_m_s2': float(np.sqrt(np.mean((a12 - a12.mean()) ** 2))),
        'acc23_rms_m_s2': float(np.sqrt(np.mean((a23 - a23.mean()) ** 2))),
        'rms0': mesh_harmonic_rms(freqs, power, f_mesh, (protocol.sidebands + 0.5) * f_pump, high),
        'rms1': float(
            band_rms_from_power(freqs, power, protocol.band_low_hz, protocol.band_split_hz)
        ),
        'rms2': float(band_rms_from_power(freqs, power, protocol.band_split_hz, high)),
        'contact_loss_ratio': clr12,
        'back_contact_ratio': bcr12,
        'contact_loss_ratio_23': clr23,
        'back_contact_ratio_23': bcr23,
        'impact_regime': impact_regime(clr12, bcr12),
        'impact_regime_23': impact_regime(clr23, bcr23),
        'impacts_per_s': float(hits.size / duration),
        'impact_velocity_rms_m_s': float(np.sqrt(np.mean(hits**2))) if hits.size else 0.0,
        'dynamic_factor': float(np.max(record['w12_n']) / w_static)
        if w_static > 0
        else float('nan'),
        'dynamic_factor_23': float(np.max(record['w23_n']) / w_static)
        if w_static > 0
        else float('nan'),
        'mean_mesh_force_n': float(np.mean(record['w12_n'])),
    }


def analyse_operating_point(
    params: ModelParams,
    speed_rpm: float,
    protocol: Protocol = Protocol(),
    train: GearTrain | None = None,
) -> RunAnalysis:
    """Simulate and analyse one constant-speed operating point."""
    record, train = simulate_operating_point(params, speed_rpm, protocol, train)
    return RunAnalysis(analyse_record(record, train, speed_rpm, protocol), record, train)


SWEEP_KINDS = ('speed', 'fluctuation', 'backlash', 'speed_fluctuation')
SPEED_FLUCTUATION_LAMBDAS = (0.0, 1.0, 2.0, 3.0, 4.0)
"""Fluctuation factors of the combined sweep (one RMS-against-speed curve each)."""


def sweep_points(
    kind: str, base: ModelParams, quick: bool = False
) -> list[tuple[ModelParams, float]]:
    """Return the (params, speed) grid of a sweep (docs/model.md, "Solver and outputs" grids).

    ``speed``: 700-3000 rpm in 100 rpm steps at the base lambda; ``fluctuation``: lambda 0-6 at
    700 rpm; ``backlash``: half backlash 0.02-0.25 mm at 700 rpm for lambda 0, 2, 3, 4;
    ``speed_fluctuation``: the speed grid for each lambda of
    :data:`SPEED_FLUCTUATION_LAMBDAS` (the study's RMS-against-speed curve per lambda).
    ``quick`` thins every grid (for smoke runs and the tests).
    """
    speeds = np.arange(700, 3001, 500 if quick else 100)
    if kind == 'speed':
        return [(base, float(n)) for n in speeds]
    if kind == 'speed_fluctuation':
        curves = (0.0, 3.0) if quick else SPEED_FLUCTUATION_LAMBDAS
        return [(base.replace(fluctuation_factor=lam), float(n)) for lam in curves for n in speeds]
    if kind == 'fluctuation':
        lambdas = (
            [0.0, 2.0, 4.0] if quick else [0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 5.0, 6.0]
        )
        return [(base.replace(fluctuation_factor=lam), 700.0) for lam in lambdas]
    if kind == 'backlash':
        backlash_mm = (
            [0.02, 0.135, 0.25] if quick else [0.02, 0.05, 0.08, 0.11, 0.135, 0.16, 0.2, 0.25]
        )
        lambdas = [0.0, 3.0] if quick else [0.0, 2.0, 3.0, 4.0]
        return [
            (
                base.replace(
                    fluctuation_factor=lam,
                    half_backlash_12_m=b * 1e-3,
                    half_backlash_23_m=b * 1e-3,
                ),
                700.0,
            )
            for lam in lambdas
            for b in backlash_mm
        ]
    raise ParameterError(f'unknown sweep kind {kind!r}; use one of {", ".join(SWEEP_KINDS)}')


_WORKER_TRAIN: GearTrain | None = None


def _init_worker(params: ModelParams) -> None:
    global _WORKER_TRAIN
    _WORKER_TRAIN = build_gear_train(params)


def _sweep_task(task: tuple[ModelParams, float, Protocol]) -> dict[str, Any]:
    params, speed, protocol = task
    # Lambda and backlash do not change the derived gear train: share the worker's copy.
    assert _WORKER_TRAIN is not None
    train = dataclasses.replace(_WORKER_TRAIN, params=params)
    return analyse_operating_point(params, speed, protocol, train).summary


def run_sweep(
    kind: str,
    base: ModelParams,
    protocol: Protocol = Protocol(),
    jobs: int = 2,
    quick: bool = False,
    progress: Callable[[int, int], None] | None = None,
) -> list[dict[str, Any]]:
    """Run a sweep on ``jobs`` processes; return one summary per point, in grid order."""
    points = sweep_points(kind, base, quick)
    tasks = [(p, n, protocol) for p, n in points]
    results: list[dict[str, Any]] = []
    if jobs <= 1:
        _init_worker(base)
        for i, task in enumerate(tasks):
            results.append(_sweep_task(task))
            if progress:
                progress(i + 1, len(tasks))
        return results
    import multiprocessing

    ctx = multiprocessing.get_context('spawn')  # no fork of a process that may hold threads
    with ctx.Pool(jobs, initializer=_init_worker, initargs=(base,)) as pool:
        for i, summary in enumerate(pool.imap(_sweep_task, tasks)):
            results.append(summary)
            if progress:
                progress(i + 1, len(tasks))
    return results


def linear_fit(x: Sequence[float], y: Sequence[float]) -> dict[str, float]:
    """Return slope, intercept, R^2 and Spearman rho of y against x."""
    xa, ya = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    slope, intercept = np.polyfit(xa, ya, 1)
    residual = ya - (slope * xa + intercept)
    r2 = 1 - float(np.sum(residual**2) / np.sum((ya - ya.mean()) ** 2))
    rx = np.argsort(np.argsort(xa))
    ry = np.argsort(np.argsort(ya))
    rho = float(np.corrcoef(rx, ry)[0, 1])
    return {
        'slope': float(slope),
        'intercept': float(intercept),
        'r_squared': r2,
        'spearman_rho': rho,
    }
