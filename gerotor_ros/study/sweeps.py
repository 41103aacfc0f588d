"""``gerotor model run`` and ``gerotor model sweep``: JSON, CSV and PNG figures of the study.

JSON schema (stable, documented in docs/model.md): ``run.json`` holds the summary of one
operating point plus ``parameters`` and ``protocol``; ``sweep.json`` holds ``kind``,
``points`` (one summary per grid point), ``parameters``, ``protocol`` and ``findings``.
"""

from __future__ import annotations

import csv
import json
import sys
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from gerotor_ros.core.model.analysis import (
    HARMONICS,
    Protocol,
    RunAnalysis,
    analyse_operating_point,
    linear_fit,
    run_sweep,
)
from gerotor_ros.core.model.gears import fourier_series
from gerotor_ros.core.model.params import ModelParams
from gerotor_ros.core.signal.bands import power_spectrum

SCHEMA_VERSION = 1
SCALAR_KEYS = (
    'input_speed_rpm', 'fluctuation_factor', 'half_backlash_mm', 'mesh_frequency_hz',
    'pump_frequency_hz', 'acc_rms_m_s2', 'acc23_rms_m_s2', 'rms0', 'rms1', 'rms2',
    'contact_loss_ratio', 'back_contact_ratio', 'contact_loss_ratio_23', 'back_contact_ratio_23',
    'impact_regime', 'impact_regime_23', 'impacts_per_s', 'impact_velocity_rms_m_s',
    'dynamic_factor', 'dynamic_factor_23', 'mean_mesh_force_n',
)  # fmt: skip


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    return plt


def _write_json(path: Path, document: dict[str, Any]) -> None:
    path.write_text(json.dumps(document, indent=2, sort_keys=False) + '\n')


def _write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    keys = list(SCALAR_KEYS) + [f'dte_h{k}_m' for k in range(1, HARMONICS + 1)]
    with path.open('w', newline='') as handle:
        writer = csv.writer(handle)
        writer.writerow(keys)
        for row in rows:
            writer.writerow([row[k] for k in SCALAR_KEYS] + row['dte_harmonics_m'])


def write_run(result: RunAnalysis, protocol: Protocol, out: Path) -> Path:
    """Write ``run.json``, ``run.csv``, ``spectra.csv`` and the run figures into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    summary = result.summary
    record = result.record
    fs = protocol.sample_rate_hz
    freqs, p_acc = power_spectrum(record['a12_m_s2'], fs, 'hann')
    # Amplitude spectra (Hann, coherent-gain corrected) for the figures and spectra.csv.
    n = record.t.size
    window = 0.5 - 0.5 * np.cos(2 * np.pi * np.arange(n) / n)
    amp_dte = (
        2
        * np.abs(np.fft.rfft((record['dte12_m'] - record['dte12_m'].mean()) * window))
        / window.sum()
    )
    amp_acc = 2 * np.abs(np.fft.rfft(record['a12_m_s2'] * window)) / window.sum()
    curve = result.train.stiffness_curves[0]
    series = fourier_series(curve, result.train.params.stiffness_harmonics)
    document = {
        'schema_version': SCHEMA_VERSION,
        **summary,
        'stiffness': {
            'mean_n_m': list(result.train.mean_stiffness),
            'contact_ratio': list(result.train.contact_ratios),
            'mesh12_fourier_ratios': series.ratios.tolist(),
            'mesh12_fourier_phases_rad': series.phase_rad.tolist(),
        },
        'ste_amplitudes_m': [a.tolist() for a in result.train.ste_amplitudes_m],
        'parameters': result.train.params.as_dict(),
        'protocol': asdict(protocol),
    }
    path = out / 'run.json'
    _write_json(path, document)
    _write_csv(out / 'run.csv', [summary])
    with (out / 'spectra.csv').open('w', newline='') as handle:
        writer = csv.writer(handle)
        writer.writerow(
            ['frequency_hz', 'dte12_amplitude_m', 'a12_amplitude_m_s2', 'a12_power_m2_s4']
        )
        for row in zip(freqs, amp_dte, amp_acc, p_acc):
            writer.writerow([f'{v:.6g}' for v in row])
    plt = _pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5))
    tau = curve.tau
    axes[0, 0].plot(tau, curve.stiffness_n_m / 1e8, label='PE method')
    axes[0, 0].plot(
        tau, series.evaluate(tau) / 1e8, '--', label=f'{series.amplitude.size}-term Fourier'
    )
    axes[0, 0].set(xlabel='mesh cycle', ylabel='k12 (1e8 N/m)', title='Mesh stiffness 1-2')
    axes[0, 0].legend()
    f_m = summary['mesh_frequency_hz']
    periods = 6
    shown = int(periods / f_m * fs)
    t_ms = (record.t[:shown] - record.t[0]) * 1e3
    axes[0, 1].plot(t_ms, record['dte12_m'][:shown] * 1e6, label='DTE 1-2')
    axes[0, 1].plot(t_ms, record['kte12_m'][:shown] * 1e6, label='KTE 1-2')
    axes[0, 1].set(xlabel='time (ms)', ylabel='um', title=f'{periods} mesh periods')
    axes[0, 1].legend()
    axes[1, 0].semilogy(freqs / f_m, amp_dte * 1e6)
    axes[1, 0].set(
        xlim=(0, 12), xlabel='mesh order', ylabel='DTE amplitude (um)', title='DTE spectrum'
    )
    axes[1, 1].plot(freqs / 1e3, amp_acc)
    axes[1, 1].set(
        xlim=(0, 12), xlabel='frequency (kHz)', ylabel='m/s^2', title='LOA acceleration a12'
    )
    fig.suptitle(
        f'{summary["input_speed_rpm"]:.0f} rpm, lambda {summary["fluctuation_factor"]:g}, '
        f'b {summary["half_backlash_mm"]:g} mm: RMS {summary["acc_rms_m_s2"]:.0f} m/s^2, '
        f'CLR {summary["contact_loss_ratio"]:.2f} ({summary["impact_regime"]})'
    )
    fig.tight_layout()
    fig.savefig(out / 'run.png', dpi=110)
    plt.close(fig)
    return path


def _findings(kind: str, points: list[dict[str, Any]]) -> dict[str, Any]:
    """Return the numbers behind the study's findings for this sweep."""
    if kind == 'speed':
        speeds = [p['input_speed_rpm'] for p in points]
        first_impact = next(
            (p['input_speed_rpm'] for p in points if p['impact_regime'] != 'none'), None
        )
        return {
            'acc_rms_vs_speed': linear_fit(speeds, [p['acc_rms_m_s2'] for p in points]),
            'rms0_vs_speed': linear_fit(speeds, [p['rms0'] for p in points]),
            'rms1_vs_speed': linear_fit(speeds, [p['rms1'] for p in points]),
            'rms2_vs_speed': linear_fit(speeds, [p['rms2'] for p in points]),
            'first_impact_speed_rpm': first_impact,
            'back_side_contact_anywhere': any(p['back_contact_ratio'] > 0 for p in points),
        }
    if kind == 'speed_fluctuation':
        curves: dict[float, list[dict[str, Any]]] = {}
        for p in points:
            curves.setdefault(p['fluctuation_factor'], []).append(p)
        return {
            'acc_rms_vs_speed_by_lambda': {
                f'{lam:g}': linear_fit(
                    [p['input_speed_rpm'] for p in group], [p['acc_rms_m_s2'] for p in group]
                )
                for lam, group in curves.items()
            },
            'first_impact_speed_rpm_by_lambda': {
                f'{lam:g}': next(
                    (p['input_speed_rpm'] for p in group if p['impact_regime'] != 'none'), None
                )
                for lam, group in curves.items()
            },
        }
    if kind == 'fluctuation':
        return {
            'first_contact_loss_lambda': next(
                (p['fluctuation_factor'] for p in points if p['contact_loss_ratio'] > 0), None
            ),
            'first_double_sided_lambda': next(
                (p['fluctuation_factor'] for p in points if p['impact_regime'] == 'double_sided'),
                None,
            ),
        }
    by_lambda: dict[float, list[dict[str, Any]]] = {}
    for p in points:
        by_lambda.setdefault(p['fluctuation_factor'], []).append(p)
    variation = {}
    for lam, group in by_lambda.items():
        rms = [p['acc_rms_m_s2'] for p in group]
        peak = group[int(np.argmax(rms))]['half_backlash_mm']
        variation[f'{lam:g}'] = {
            'max_over_min': float(max(rms) / min(rms)),
            'relative_span': float((max(rms) - min(rms)) / np.mean(rms)),
            'peak_half_backlash_mm': peak,
        }
    return {'acc_rms_variation_by_lambda': variation}


def _plot_sweep(kind: str, points: list[dict[str, Any]], out: Path) -> None:
    plt = _pyplot()
    colors = {'none': 'tab:green', 'single_sided': 'tab:orange', 'double_sided': 'tab:red'}
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    if kind == 'speed_fluctuation':
        by_lambda: dict[float, list[dict[str, Any]]] = {}
        for p in points:
            by_lambda.setdefault(p['fluctuation_factor'], []).append(p)
        for lam, group in by_lambda.items():
            n = [p['input_speed_rpm'] for p in group]
            axes[0].plot(n, [p['acc_rms_m_s2'] for p in group], 'o-', label=f'lambda {lam:g}')
            clr = [p['contact_loss_ratio'] for p in group]
            axes[1].plot(n, clr, 'o-', label=f'lambda {lam:g}')
        axes[0].set(xlabel='input speed (rpm)', ylabel='RMS a12 (m/s^2)',
                    title='RMS against speed per fluctuation factor')  # fmt: skip
        axes[1].set(xlabel='input speed (rpm)', ylabel='contact loss ratio 1-2')
        axes[0].legend()
        axes[1].legend()
    elif kind == 'backlash':
        groups: dict[float, list[dict[str, Any]]] = {}
        for p in points:
            groups.setdefault(p['fluctuation_factor'], []).append(p)
        for lam, group in groups.items():
            b = [p['half_backlash_mm'] for p in group]
            axes[0].plot(b, [p['acc_rms_m_s2'] for p in group], 'o-', label=f'lambda {lam:g}')
            axes[1].plot(
                b, [p['back_contact_ratio'] for p in group], 'o-', label=f'lambda {lam:g}'
            )
        axes[0].set(
            xlabel='half backlash (mm)', ylabel='RMS a12 (m/s^2)', title='Backlash sweep, 700 rpm'
        )
        axes[1].set(xlabel='half backlash (mm)', ylabel='back-side contact ratio')
        axes[0].legend()
    else:
        key = 'input_speed_rpm' if kind == 'speed' else 'fluctuation_factor'
        label = 'input speed (rpm)' if kind == 'speed' else 'fluctuation factor lambda'
        x = [p[key] for p in points]
        axes[0].plot(x, [p['acc_rms_m_s2'] for p in points], 'k-', label='RMS')
        for band in ('rms0', 'rms1', 'rms2'):
            axes[0].plot(x, [p[band] for p in points], '--', label=band)
        axes[0].scatter(
            x,
            [p['acc_rms_m_s2'] for p in points],
            c=[colors[p['impact_regime']] for p in points],
            zorder=3,
        )
        axes[0].set(
            xlabel=label, ylabel='a12 (m/s^2)', title=f'{kind} sweep (dots: impact regime)'
        )
        axes[0].legend()
        axes[1].plot(x, [p['contact_loss_ratio'] for p in points], 'o-', label='CLR 1-2')
        axes[1].plot(x, [p['back_contact_ratio'] for p in points], 's-', label='BCR 1-2')
        axes[1].plot(x, [p['contact_loss_ratio_23'] for p in points], 'o--', label='CLR 2-3')
        axes[1].set(xlabel=label, ylabel='ratio', title='contact loss / back-side contact')
        axes[1].legend()
    fig.tight_layout()
    fig.savefig(out / 'sweep.png', dpi=110)
    plt.close(fig)


def write_sweep(
    kind: str, base: ModelParams, protocol: Protocol, out: Path, jobs: int = 2, quick: bool = False
) -> Path:
    """Run a sweep (progress on stderr); write ``sweep.json``, ``sweep.csv``, ``sweep.png``."""
    out.mkdir(parents=True, exist_ok=True)
    start = time.monotonic()

    def progress(done: int, total: int) -> None:
        elapsed = time.monotonic() - start
        print(
            f'\r{kind} sweep: {done}/{total} points, {elapsed:.0f} s',
            end='',
            file=sys.stderr,
            flush=True,
        )

    points = run_sweep(kind, base, protocol, jobs=jobs, quick=quick, progress=progress)
    print(file=sys.stderr)
    document = {
        'schema_version': SCHEMA_VERSION,
        'kind': kind,
        'points': points,
        'findings': _findings(kind, points),
        'parameters': base.as_dict(),
        'protocol': asdict(protocol),
        'wall_time_s': time.monotonic() - start,
    }
    path = out / 'sweep.json'
    _write_json(path, document)
    _write_csv(out / 'sweep.csv', points)
    _plot_sweep(kind, points, out)
    return path


def run_point(params: ModelParams, speed_rpm: float, protocol: Protocol, out: Path) -> Path:
    """Analyse one operating point and write its files; return the JSON path."""
    return write_run(analyse_operating_point(params, speed_rpm, protocol), protocol, out)
