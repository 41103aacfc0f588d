"""The replay report's figures: spectra, TSA, timeline of speed and alerts, the diagnosis fit."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from gerotor_ros.core.monitoring.pipeline import PipelineResult
from gerotor_ros.core.signal.bands import amplitude_from_power

ALARM_LEGEND = {'WARN': ('tab:orange', 'alert level'), 'ERROR': ('tab:red', 'danger level')}
ALARM_COLOURS = {level: colour for level, (colour, _) in ALARM_LEGEND.items()}


def diagnosis_figure(diagnosis: dict[str, Any], out: Path) -> Path | None:
    """Plot the fit of the worst speed bin: chi-square profile and the model's ripple curves."""
    fit = diagnosis.get('fit')
    if not fit:
        return None
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    ff = diagnosis['fluctuation_factor']
    critical = diagnosis['critical_fluctuation_factor']
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
    ax = axes[0]
    ax.plot(fit['profile']['fluctuation_factor'], fit['profile']['chi2'], 'k-')
    ax.axvspan(ff['low'], ff['high'], color='tab:blue', alpha=0.2, label='interval (90 %)')
    ax.axvline(ff['estimate'], color='tab:blue', label=f'estimate {ff["estimate"]:.2f}')
    for key, colour in (('contact_loss', 'tab:orange'), ('back_side', 'tab:red')):
        if critical.get(key) is not None:
            ax.axvline(critical[key], color=colour, ls='--',
                       label=f'critical, {key.replace("_", " ")} {critical[key]:.2f}')  # fmt: skip
    ax.set(xlabel='fluctuation factor lambda (pp / mean)', ylabel='chi-square (-)', yscale='log',
           title=f'fit at {diagnosis["speed_rpm"]:.0f} rpm (profiled over ste_scale)')  # fmt: skip
    ax.legend(fontsize=7)
    ax = axes[1]
    grid = fit['grid']
    feature = next((f for f in ('encoder_chamber_1', 'vibration_chamber_over_mesh')
                    if f in grid['curves']), None)  # fmt: skip
    if feature is not None:
        for ste, curve in grid['curves'][feature].items():
            ax.plot(
                grid['fluctuation_factor'], np.exp(curve), '.-', label=f'model, ste_scale {ste}'
            )
        ax.axhline(math.exp(fit['features'][feature]['measured']), color='k', label='bag')
        unit = 'rad' if feature.startswith('encoder') else '-'
        ax.set(xlabel='fluctuation factor lambda (pp / mean)', ylabel=f'{feature} ({unit})',
               yscale='log', title='model sweep and the measured value')  # fmt: skip
        ax.legend(fontsize=7)
    fig.tight_layout()
    path = out / 'diagnosis.png'
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def report_figures(
    measured: PipelineResult, model: PipelineResult | None, out: Path
) -> list[Path]:
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    paths = []
    names = list(measured.channels)
    units = {c.name: c.unit for c in measured.info.channels}
    # A stream without a vibration or sound channel (a tach alone) has no spectra and no
    # TSA: the report keeps the timeline and says what it could not analyse.
    if names:
        # One amplitude spectrum per analysed channel, bag and model on the same axes.
        fig, axes = plt.subplots(
            len(names), 1, figsize=(10, 2.6 * len(names) + 0.6), squeeze=False
        )
        top = 0.45 * measured.info.sample_rate_hz / 1e3
        for ax, channel in zip(axes[:, 0], names):
            summary = measured.channels[channel]
            if summary.power is not None and summary.freqs is not None:
                amplitude = amplitude_from_power(
                    summary.power / max(summary.spectra, 1), 2 * (summary.freqs.size - 1)
                )
                ax.semilogy(summary.freqs / 1e3, amplitude, label='measured (bag)')
            sim = model.channels.get(channel) if model else None
            if sim is not None and sim.power is not None and sim.freqs is not None:
                amplitude = amplitude_from_power(
                    sim.power / max(sim.spectra, 1), 2 * (sim.freqs.size - 1)
                )
                ax.semilogy(sim.freqs / 1e3, amplitude, label='model', alpha=0.7)
            ax.set(ylabel=f'{channel} ({units.get(channel, "")})', xlim=(0, min(12.0, top)))
            ax.set_title(f'{channel}: amplitude spectrum, bag vs model', fontsize=10)
            ax.legend(fontsize=8, loc='upper right')
        axes[-1, 0].set_xlabel('frequency (kHz)')
        fig.tight_layout()
        paths.append(out / 'spectra.png')
        fig.savefig(paths[-1], dpi=100)
        plt.close(fig)

        name = next((n for n in names if units.get(n) != 'Pa'), names[0])
        m = measured.channels[name]
        fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
        for ax, shaft in zip(axes, ('input', 'idle', 'output')):
            rec = m.tsa.get(shaft)
            if rec is not None:
                ax.plot(
                    np.linspace(0, 360, rec.tsa.size, endpoint=False),
                    rec.tsa,
                    label=f'bag (N={rec.n_averages})',
                )
            if model and name in model.channels and shaft in model.channels[name].tsa:
                srec = model.channels[name].tsa[shaft]
                ax.plot(
                    np.linspace(0, 360, srec.tsa.size, endpoint=False),
                    srec.tsa,
                    label='model',
                    alpha=0.7,
                )
            ax.set(xlabel=f'{shaft} shaft angle (deg)', ylabel=f'{name} ({units.get(name, "")})',
                   title=f'TSA of {name}, {shaft} shaft')  # fmt: skip
            ax.legend(fontsize=8)
        fig.tight_layout()
        paths.append(out / 'tsa.png')
        fig.savefig(paths[-1], dpi=100)
        plt.close(fig)

    fig, axes = plt.subplots(2, 1, figsize=(10, 5), sharex=True)
    if measured.speeds:
        axes[0].plot([s[0] for s in measured.speeds], [s[1] for s in measured.speeds])
    axes[0].set(ylabel='input speed (rpm)', title='operating point and alerts (bag time)')
    rows = sorted({a['name'] for a in measured.alerts}) or [
        'gerotor/cavitation',
        'gerotor/backlash_impact',
    ]
    for a in measured.alerts:
        axes[1].barh(
            rows.index(a['name']),
            (a['end_s'] or measured.duration_s) - a['start_s'],
            left=a['start_s'],
            color=ALARM_COLOURS[a['level']],
        )
    for g in measured.gaps:
        axes[1].axvspan(g['start_s'], g['start_s'] + g['missing_s'], color='grey', alpha=0.4)
    from matplotlib.patches import Patch

    legend = [Patch(color=c, label=f'{level} ({meaning})')
              for level, (c, meaning) in ALARM_LEGEND.items()]  # fmt: skip
    legend.append(Patch(color='grey', alpha=0.4, label='gap (samples lost)'))
    axes[1].legend(handles=legend, fontsize=8, loc='upper left', ncol=3)
    axes[1].set(
        yticks=range(len(rows)),
        yticklabels=rows,
        ylim=(-0.6, len(rows) + 0.4),
        xlabel='time from the first sample (s)',
        xlim=(0, max(measured.duration_s, 1e-3)),
    )
    fig.tight_layout()
    paths.append(out / 'timeline.png')
    fig.savefig(paths[-1], dpi=100)
    plt.close(fig)
    return paths
