"""``fleet.html``: pumps ranked by how far they moved from their own first hours, trends.

The drift of a pump compares its latest windows with its first ones, per feature:

- band levels (``rms_overall``, ``rms1``, ``rms2``) and ``dba``: the change of the median in
  dB, scored in units of :data:`LEVEL_STEP_DB` (6 dB: the vibration doubled);
- the detector's indicators (``<rule>_index``): the rise of the median, scored in units of
  the rule's alert threshold.

The first windows are those within ``baseline_hours`` of the pump's first one, at most half
of its windows; the latest are as many at the end. A pump's drift is its largest feature
score (1 = a doubling, or a rise by the alert threshold); *since* is the start of the last
run of windows whose score (a median of three neighbours) stays at or above
:data:`SINCE_SCORE`.
"""

from __future__ import annotations

import base64
import html
import io
import math
import os
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from gerotor_ros.core.monitoring.config import RULES

if TYPE_CHECKING:
    from gerotor_ros.fleet.settings import FleetSettings

LEVEL_FEATURES = ('rms_overall', 'rms1', 'rms2', 'dba')
LEVEL_STEP_DB = 6.0
SINCE_SCORE = 0.5
BASELINE_HOURS = 1.0


def _series(rows: Sequence[dict[str, Any]], key: str) -> np.ndarray:
    return np.array([np.nan if r.get(key) is None else float(r[key]) for r in rows])


def _scores(
    rows: Sequence[dict[str, Any]], key: str, base: np.ndarray, alert: float
) -> np.ndarray:
    """Return the per-window score of ``key`` against the baseline windows' median."""
    values = _series(rows, key)
    reference = float(np.nanmedian(values[base])) if np.isfinite(values[base]).any() else math.nan
    if not math.isfinite(reference):
        return np.full(values.size, np.nan)
    if key in LEVEL_FEATURES:
        if key == 'dba':
            return np.abs(values - reference) / LEVEL_STEP_DB
        if reference <= 0:
            return np.full(values.size, np.nan)
        with np.errstate(divide='ignore', invalid='ignore'):
            scores: np.ndarray = np.abs(20 * np.log10(values / reference)) / LEVEL_STEP_DB
        return scores
    return np.maximum(values - reference, 0.0) / alert


def pump_drift(
    rows: Sequence[dict[str, Any]],
    alerts: dict[str, float],
    baseline_hours: float = BASELINE_HOURS,
) -> dict[str, Any]:
    """Return the drift of one pump from its rows (sorted by time here).

    Parameters
    ----------
    rows : sequence of dict
        The pump's table rows (any order).
    alerts : dict
        ``<rule>_index`` -> the rule's alert threshold.
    baseline_hours : float
        Length of the pump's first hours (h).
    """
    rows = sorted(rows, key=lambda r: r['start_time'])
    n = len(rows)
    out: dict[str, Any] = {
        'pump_id': rows[0]['pump_id'] if rows else '',
        'windows': n,
        'bags': len({r['bag'] for r in rows}),
        'first_ns': rows[0]['start_time'] if rows else None,
        'last_ns': rows[-1]['start_time'] if rows else None,
        'drift': None,
        'feature': None,
        'change': None,
        'since_ns': None,
        'alerts': sum(r['alerts'] for r in rows),
    }
    if n < 2:
        return out
    with warnings.catch_warnings():  # features missing in every window: NaN, no score
        warnings.simplefilter('ignore', RuntimeWarning)
        return _drift(rows, alerts, baseline_hours, out)


def _drift(
    rows: list[dict[str, Any]],
    alerts: dict[str, float],
    baseline_hours: float,
    out: dict[str, Any],
) -> dict[str, Any]:
    n = len(rows)
    starts = np.array([r['start_time'] for r in rows], dtype=np.int64)
    in_hours = int(np.sum(starts < starts[0] + baseline_hours * 3.6e12))
    count = max(1, min(in_hours, n // 2))
    base = np.zeros(n, bool)
    base[:count] = True
    late = np.zeros(n, bool)
    late[n - count :] = True
    best: tuple[float, str, np.ndarray] | None = None
    features = [*LEVEL_FEATURES, *alerts]
    for key in features:
        scores = _scores(rows, key, base, alerts.get(key, 1.0))
        if not np.isfinite(scores[late]).any():
            continue
        score = float(np.nanmedian(scores[late]))
        if best is None or score > best[0]:
            best = (score, key, scores)
    if best is None:
        return out
    score, key, scores = best
    values = _series(rows, key)
    first, last = float(np.nanmedian(values[base])), float(np.nanmedian(values[late]))
    if key in LEVEL_FEATURES and key != 'dba':
        change = f'{20 * math.log10(last / first):+.1f} dB' if first > 0 and last > 0 else ''
    elif key == 'dba':
        change = f'{last - first:+.1f} dB'
    else:
        change = f'{first:.3g} -> {last:.3g}'
    out.update(drift=score, feature=key, change=change)
    # A median of three against single odd windows; at the ends the lower of two, so that
    # a step is dated at its first window.
    near = [scores[max(0, i - 1) : i + 2] for i in range(n)]
    smooth = np.array([np.nanmedian(v) if v.size == 3 else np.nanmin(v) for v in near])
    above = np.nan_to_num(smooth, nan=0.0) >= SINCE_SCORE
    if above[-1]:
        i = n - 1
        while i > 0 and above[i - 1]:
            i -= 1
        out['since_ns'] = int(starts[i])
    return out


def _time_text(ns: int | None) -> str:
    if ns is None:
        return ''
    return np.datetime_as_string(np.datetime64(int(ns), 'ns'), unit='s').replace('T', ' ')


def _trend_png(pump: str, rows: Sequence[dict[str, Any]], thresholds: dict[str, Any]) -> str:
    """Return a base64 PNG of one pump's trends (levels, indicators with their thresholds)."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    rows = sorted(rows, key=lambda r: r['start_time'])
    times = np.array([r['start_time'] for r in rows], dtype='datetime64[ns]')
    fig, axes = plt.subplots(1 + len(RULES), 1, figsize=(10, 2.2 * (1 + len(RULES))), sharex=True)
    unit = thresholds.get('unit', '')
    for key in ('rms_overall', 'rms1', 'rms2'):
        axes[0].plot(times, _series(rows, key), '.-', label=key, markersize=3)
    axes[0].set(ylabel=f'level ({unit})', yscale='log', title=f'pump {pump}')
    axes[0].legend(fontsize=8, loc='upper left')
    colours = {'OK': 'tab:green', 'WARN': 'tab:orange', 'ERROR': 'tab:red'}
    for ax, rule in zip(axes[1:], RULES):
        values = _series(rows, f'{rule}_index')
        ax.plot(times, values, '-', color='0.6', linewidth=0.8)
        for level, colour in colours.items():
            mask = np.array([r[f'{rule}_level'] == level for r in rows])
            if mask.any():
                ax.plot(times[mask], values[mask], 'o', color=colour, markersize=3, label=level)
        ax.axhline(thresholds[rule]['alert'], color='tab:orange', linestyle='--', label='alert')
        ax.axhline(thresholds[rule]['danger'], color='tab:red', linestyle='--', label='danger')
        ax.set(ylabel=f'{rule} index (-)')
        ax.legend(fontsize=7, loc='upper left', ncol=5)
    axes[-1].set(xlabel='window start (UTC)')
    fig.autofmt_xdate()
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format='png', dpi=90)
    plt.close(fig)
    return base64.b64encode(buffer.getvalue()).decode()


def _ranking_row(p: dict[str, Any]) -> str:
    pump = html.escape(p['pump_id'])
    drift = '' if p['drift'] is None else f'{p["drift"]:.2f}'
    cells = [
        f'<a href="#pump-{pump}">{pump}</a>', p['bags'], p['windows'],
        _time_text(p['first_ns']), _time_text(p['last_ns']), drift,
        html.escape(p['feature'] or ''), html.escape(p['change'] or ''),
        _time_text(p['since_ns']), p['alerts'],
    ]  # fmt: skip
    return '<tr>' + ''.join(f'<td>{c}</td>' for c in cells) + '</tr>'


def write_page(
    rows: Sequence[dict[str, Any]],
    outcomes: Sequence[dict[str, Any]],
    settings: FleetSettings,
    out: Path,
) -> tuple[Path, list[dict[str, Any]]]:
    """Write ``fleet.html``; return its path and the pumps' ranking (largest drift first)."""
    detector = settings.params.detector
    thresholds: dict[str, Any] = {
        rule: {'alert': detector[f'{rule}.alert'], 'danger': detector[f'{rule}.danger']}
        for rule in RULES
    }
    alerts = {f'{rule}_index': max(thresholds[rule]['alert'], 1e-12) for rule in RULES}
    by_pump: dict[str, list[dict[str, Any]]] = {}
    for row in rows:
        by_pump.setdefault(row['pump_id'], []).append(row)
    ranking = [pump_drift(pump_rows, alerts) for pump_rows in by_pump.values()]
    ranking.sort(key=lambda p: (-(p['drift'] if p['drift'] is not None else -1), p['pump_id']))
    ranked = ''.join(_ranking_row(p) for p in ranking)
    trends = []
    for p in ranking:
        pump = p['pump_id']
        pump_rows = by_pump[pump]
        links = []
        for bag in sorted({r['bag'] for r in pump_rows}):
            outcome = next((o for o in outcomes if o['bag'] == bag), None)
            if outcome is None or not outcome.get('report'):
                continue
            target = os.path.relpath(Path(outcome['report']) / 'report.html', out)
            links.append(f'<li><a href="{html.escape(target)}">{html.escape(bag)}</a></li>')
        image = _trend_png(pump, pump_rows, {**thresholds, 'unit': pump_rows[0]['unit']})
        trends.append(
            f'<h3 id="pump-{html.escape(pump)}">{html.escape(pump)}</h3>'
            f'<img alt="trends of {html.escape(pump)}" src="data:image/png;base64,{image}">'
            f'<ul>{"".join(links)}</ul>'
        )
    failed = ''.join(
        f'<tr><td>{html.escape(o["bag"])}</td><td>{html.escape(o["error"])}</td></tr>'
        for o in outcomes
        if o['status'] == 'failed'
    )
    done = sum(1 for o in outcomes if o['status'] == 'done')
    current = sum(1 for o in outcomes if o['status'] == 'current')
    page = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>gerotor fleet</title>
<style>body{{font-family:sans-serif;max-width:1100px;margin:auto}}table{{border-collapse:collapse}}
td,th{{border:1px solid #ccc;padding:3px 8px}}img{{max-width:100%}}</style></head><body>
<h1>Fleet: {len(by_pump)} pumps, {len(outcomes)} bags,
{len(rows)} windows of {settings.window_s:g} s</h1>
<p>{done} bags replayed, {current} current from an earlier run, {len(outcomes) - done - current}
failed. Table: <a href="fleet.parquet">fleet.parquet</a>, <a href="fleet.csv">fleet.csv</a>.</p>
<h2>Pumps by drift from their first hours</h2>
<p>Drift: the largest change of a feature between a pump's first windows (its first
{BASELINE_HOURS:g} h, at most half) and as many latest ones; 1 = a band level doubled
({LEVEL_STEP_DB:g} dB) or an indicator rose by its alert threshold. Since: start of the
last run of windows at or above {SINCE_SCORE:g}.</p>
<table><tr><th>pump</th><th>bags</th><th>windows</th><th>first (UTC)</th><th>last (UTC)</th>
<th>drift (-)</th><th>feature</th><th>change</th><th>since (UTC)</th><th>alerts</th></tr>
{ranked}</table>
<h2>Failed bags</h2><table><tr><th>bag</th><th>error</th></tr>
{failed or '<tr><td colspan="2">none</td></tr>'}</table>
<h2>Trends per pump</h2>
<p>Alarm colours: green OK, orange WARN (alert), red ERROR (danger); dashed lines are the
detector's alert and danger thresholds.</p>
{''.join(trends)}
</body></html>
"""
    path = out / 'fleet.html'
    path.with_suffix('.html.tmp').write_text(page)
    path.with_suffix('.html.tmp').replace(path)
    return path, ranking
