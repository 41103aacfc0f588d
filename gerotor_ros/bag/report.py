"""The replay report: report.json (stable schema), PNG figures and a self-contained HTML page."""

from __future__ import annotations

import base64
import html
import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from gerotor_ros.bag.figures import ALARM_LEGEND, diagnosis_figure, report_figures
from gerotor_ros.bag.model_compare import followed_profile, operating_point, simulate
from gerotor_ros.bag.replay import ProgressCallback, replay_bag
from gerotor_ros.bag.store import BagContents
from gerotor_ros.cache import grid_store
from gerotor_ros.core.diagnosis.features import FeatureRecorder
from gerotor_ros.core.diagnosis.verdict import diagnose as diagnose_recording
from gerotor_ros.core.errors import DiagnosisError, ParameterError
from gerotor_ros.core.model.params import ModelParams
from gerotor_ros.core.monitoring.config import MonitoringParams
from gerotor_ros.core.monitoring.pipeline import PipelineResult

SCHEMA_VERSION = 1
COMPARED = ('rms_overall', 'rms0', 'rms1', 'rms2', 'mesh_h1', 'mesh_h2', 'mesh_h3', 'dba')

_CSS = {'WARN': '#ff7f0e', 'ERROR': '#d62728'}  # matplotlib's tab:orange and tab:red


def _clean(value: Any) -> Any:
    """Return ``value`` with NaN/inf replaced by None (valid JSON)."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if isinstance(value, np.floating):
        return _clean(float(value))
    if isinstance(value, np.integer):
        return int(value)
    return value


def _operating_text(op: dict[str, Any], model: dict[str, Any]) -> str:
    """Return the report's sentence on the operating point and the model run."""
    if op['input_speed_rpm'] is None:
        return 'Operating point: no shaft speed could be measured; no model comparison.'
    text = (
        f'Operating point: median input speed {op["input_speed_rpm"]:.0f} rpm ({op["profile"]}, '
        f'{op["min_speed_rpm"]:.0f}-{op["max_speed_rpm"]:.0f} rpm).'
    )
    if model['seconds'] and model['channels']:
        if op.get('model_speed') == 'measured profile':
            text += f' Model simulated {model["seconds"]:.1f} s along the measured speed profile.'
        else:
            text += (
                f' Model simulated {model["seconds"]:g} s at {model["input_speed_rpm"]:.0f} rpm.'
            )
    return text


def build_report(bag: Path, measured: PipelineResult, contents: BagContents, op: dict[str, Any],
                 model: PipelineResult | None, model_seconds: float) -> dict[str, Any]:  # fmt: skip
    """Return the report.json document."""
    channels = {name: ch.summary() for name, ch in measured.channels.items()}
    model_channels = {name: ch.summary() for name, ch in model.channels.items()} if model else {}
    comparison: dict[str, Any] = {}
    for name, values in channels.items():
        sim = model_channels.get(name)
        if not sim:
            continue
        comparison[name] = {}
        for key in COMPARED:
            a, b = values.get(key), sim.get(key)
            if a is None or b is None:
                continue
            ratio = a / b if key != 'dba' and b else None
            comparison[name][key] = {'measured': a, 'model': b, 'measured_over_model': ratio}
    document = {
        'schema_version': SCHEMA_VERSION,
        'bag': str(bag),
        'duration_s': measured.duration_s,
        'stream': {
            'sample_rate_hz': measured.info.sample_rate_hz,
            'block_size': measured.info.block_size,
            'channels': [{'name': c.name, 'unit': c.unit} for c in measured.info.channels],
            'source': measured.info.source,
            'blocks': measured.blocks,
        },
        'topics': contents.counts,
        'operating_point': op,
        'angle_source': measured.angle,
        'channels': channels,
        'model': {
            'seconds': model_seconds,
            'input_speed_rpm': op['input_speed_rpm'],
            'parameters': measured.info.extra.get('model'),
            'speed': op.get('model_speed'),
            'operating_point': operating_point(model) if model else None,
            'channels': model_channels,
        },
        'comparison': comparison,
        'alerts': measured.alerts,
        'gaps': measured.gaps,
        'problems': contents.problems
        + measured.problems
        + _unanalysed(measured)
        + _baseline_problems(measured.baseline),
    }
    if measured.baseline is not None:
        document['baseline'] = measured.baseline
    return _clean(document)  # type: ignore[no-any-return]


def _fmt(value: float | None, digits: str = '.2f') -> str:
    return '-' if value is None else format(value, digits)


def _diagnosis_html(diagnosis: dict[str, Any] | None) -> str:
    """Return the report's diagnosis section (empty when the diagnosis was not asked for)."""
    if diagnosis is None:
        return ''
    if 'error' in diagnosis:
        return f'<h2>Diagnosis</h2><p>Not possible: {html.escape(diagnosis["error"])}</p>'
    rows = ''.join(
        f'<tr><td>{b["speed_rpm"]:.0f}</td><td>{b["start_s"]:.1f}-{b["end_s"]:.1f}</td>'
        f'<td>{b["fluctuation_factor"]["estimate"]:.2f} [{b["fluctuation_factor"]["low"]:.2f}, '
        f'{b["fluctuation_factor"]["high"]:.2f}]</td><td>{b["ste_scale"]:.2f} '
        f'[{b["ste_scale_interval"][0]:.2f}, {b["ste_scale_interval"][1]:.2f}]</td>'
        f'<td>{_fmt(b["critical_fluctuation_factor"]["contact_loss"])}</td>'
        f'<td>{_fmt(b["critical_fluctuation_factor"]["back_side"])}</td>'
        f'<td>{_fmt(b["margin"]["estimate"])} [{_fmt(b["margin"]["low"])}, '
        f'{_fmt(b["margin"]["high"])}]</td><td>{b["impact_regime_predicted"]}</td></tr>'
        for b in diagnosis['bins']
    )
    features = ''.join(
        f'<tr><td>{name}</td><td>{v["measured"]:.3f}</td><td>{v["model"]:.3f}</td>'
        f'<td>{v["error"]:.3f}</td><td>{v["allowance"]:.2f}</td><td>{v["residual"]:.2f}</td></tr>'
        for name, v in diagnosis['fit']['features'].items()
    )
    notes = ''.join(f'<li>{html.escape(n)}</li>' for n in diagnosis.get('notes', []))
    notes = f'<ul>{notes}</ul>' if notes else ''
    return f"""<h2>Diagnosis: margin to rattle</h2>
<p>Fluctuation factor lambda (drag torque peak-to-peak / mean) fitted to the model from
features no housing gain changes (channel {html.escape(str(diagnosis['channel']))}, angle from
the {diagnosis['angle_source']}); the critical factors are the model's at the fitted tooth-error
scale. Margin = critical (contact loss) - lambda; intervals 90 %; the margin's low end takes
the largest tooth-error scale the fit allows.</p>{notes}
<table><tr><th>speed (rpm)</th><th>bag time (s)</th><th>lambda (-)</th><th>ste_scale (-)</th>
<th>critical, contact loss (-)</th><th>critical, back side (-)</th><th>margin (-)</th>
<th>impacts predicted</th></tr>{rows}</table>
<p>Fit at {diagnosis['speed_rpm']:.0f} rpm (natural logs of rad or of ratios; residual in
standard deviations; chi-square {diagnosis['fit']['residual']:.2f} on {diagnosis['fit']['dof']}
degrees of freedom):</p>
<table><tr><th>feature</th><th>bag</th><th>model</th><th>bag error</th><th>model allowance</th>
<th>residual</th></tr>{features}</table>
"""


def _baseline_problems(baseline: dict[str, Any] | None) -> list[str]:
    """Return a problem when frames ran at speeds the baseline file does not cover."""
    if baseline is None:
        return []
    absolute = {r: f['absolute'] for r, f in baseline['frames'].items() if f['absolute']}
    if not absolute:
        return []
    speeds = ', '.join(f'{lo:g}-{hi:g}' for lo, hi in baseline['speeds_rpm'])
    counts = ', '.join(f'{r} {n}' for r, n in absolute.items())
    return [
        f'baseline {baseline["file"]} covers {speeds} rpm: frames at other speeds were judged '
        f'against the absolute thresholds ({counts} frames)'
    ]


def _unanalysed(measured: PipelineResult) -> list[str]:
    """Return the problem of a stream with no channel to analyse (none otherwise)."""
    if measured.channels:
        return []
    names = ', '.join(measured.info.channel_names) or 'none'
    return [
        f'no vibration or sound channel to analyse (channels: {names}): no levels, spectra, '
        'TSA or alerts in this report'
    ]


def _seconds(value: float | None) -> str:
    return '' if value is None else f'{value:.2f}'


def write_report(
    document: dict[str, Any], measured: PipelineResult, model: PipelineResult | None, out: Path
) -> Path:
    """Write report.json, the figures and report.html into ``out``; return the HTML path."""
    out.mkdir(parents=True, exist_ok=True)
    (out / 'report.json').write_text(json.dumps(document, indent=2) + '\n')
    figures = report_figures(measured, model, out)
    diagnosis = document.get('diagnosis')
    picture = diagnosis_figure(diagnosis, out) if diagnosis else None
    if picture is not None:
        figures.append(picture)
    units = {c['name']: c['unit'] for c in document['stream']['channels']}
    rows = []
    for channel, values in document['comparison'].items():
        for key, v in values.items():
            ratio = (
                f'{v["measured_over_model"]:.3g}' if v['measured_over_model'] is not None else '-'
            )
            unit = 'dBA' if key == 'dba' else units.get(channel, '')
            rows.append(
                f'<tr><td>{channel}</td><td>{key}</td><td>{unit}</td><td>{v["measured"]:.4g}</td>'
                f'<td>{v["model"]:.4g}</td><td>{ratio}</td></tr>'
            )
    alerts = ''.join(
        f'<tr><td>{html.escape(a["name"])}</td>'
        f'<td style="color:{_CSS[a["level"]]}">{a["level"]}</td><td>{a["start_s"]:.2f}</td>'
        f'<td>{_seconds(a["end_s"])}</td></tr>'
        for a in document['alerts']
    )
    legend = ', '.join(
        f'<span style="color:{_CSS[level]}">&#9632; {level}</span> = {meaning}'
        for level, (_, meaning) in ALARM_LEGEND.items()
    )
    images = ''.join(
        f'<h2>{html.escape(p.stem)}</h2><img alt="{p.stem}" src="data:image/png;base64,{base64.b64encode(p.read_bytes()).decode()}">'
        for p in figures
    )
    op = document['operating_point']
    problems = (
        ''.join(f'<li>{html.escape(p)}</li>' for p in document['problems']) or '<li>none</li>'
    )
    page = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>gerotor replay report</title>
<style>body{{font-family:sans-serif;max-width:1100px;margin:auto}}table{{border-collapse:collapse}}
td,th{{border:1px solid #ccc;padding:3px 8px}}img{{max-width:100%}}</style></head><body>
<h1>Replay of {html.escape(document['bag'])}</h1>
<p>{document['duration_s']:.1f} s, {document['stream']['sample_rate_hz']:g} Hz, channels
{', '.join(c['name'] for c in document['stream']['channels'])} (source {document['stream']['source']}).
{_operating_text(op, document['model'])}</p>
<h2>Measured and simulated</h2><table><tr><th>channel</th><th>value</th><th>unit</th>
<th>bag</th><th>model</th><th>bag / model (-)</th></tr>
{''.join(rows)}</table>
{_diagnosis_html(diagnosis)}
<h2>Alerts</h2><p>{legend}; times from the first sample of the bag.</p>
<table><tr><th>status</th><th>level</th><th>start (s)</th><th>end (s)</th></tr>{alerts}</table>
<h2>Problems met</h2><ul>{problems}</ul>
{images}
</body></html>
"""
    path = out / 'report.html'
    path.write_text(page)
    return path


def replay_and_report(
    bag: Path,
    out: Path,
    params: MonitoringParams,
    model_seconds: float = 4.0,
    jobs: int = 1,
    progress: ProgressCallback | None = None,
    window_s: float = 0.0,
    note: Callable[[str], None] | None = None,
    diagnose: bool = False,
    model_params: ModelParams | None = None,
) -> tuple[dict[str, Any], PipelineResult, Path]:
    """Replay a bag, run the model at its operating point and write the report into ``out``.

    What ``gerotor replay`` does and ``gerotor fleet`` does per bag.

    Parameters
    ----------
    bag, out : Path
        The bag, and the report directory (created).
    params : MonitoringParams
        The monitors' parameters.
    model_seconds : float
        Simulated seconds at the measured operating point (s; 0 = no model run).
    jobs : int
        Processes analysing the channels (:func:`~gerotor_ros.bag.replay.replay_bag`).
    progress : callable, optional
        Replay progress, as for :func:`~gerotor_ros.bag.replay.replay_bag`.
    window_s : float
        Also summarise the frames per window of this length (s; ``result.windows``).
    note : callable, optional
        Called with a line of text before the model runs.
    diagnose : bool
        Also fit the fluctuation factor and the margin to rattle (report.json
        ``diagnosis``; :func:`~gerotor_ros.core.diagnosis.diagnose`).
    model_params : ModelParams, optional
        The rig's model for the diagnosis (default: the bag's ``daq/info`` model, else the
        defaults); its fluctuation factor and tooth-error scale are never used.

    Returns
    -------
    document : dict
        report.json.
    measured : PipelineResult
        The replay's result.
    page : Path
        report.html.
    """
    recorder = FeatureRecorder() if diagnose else None
    measured, contents = replay_bag(
        bag, progress, jobs=jobs, params=params, window_s=window_s, recorder=recorder
    )
    op = operating_point(measured)
    model = None
    if op['input_speed_rpm'] is None:
        measured.problems.append(
            f'no shaft speed ({measured.angle.get("source", "no")} angle source): no order '
            'analysis, no model comparison; give --speed-rpm or the gear train'
        )
    elif model_seconds > 0:
        follow = followed_profile(measured, op)
        if follow is None:
            if note is not None:
                note(f'model at {op["input_speed_rpm"]:.0f} rpm for {model_seconds:g} s...')
            model = simulate(measured.info, op['input_speed_rpm'], model_seconds, params)
        else:
            # A varying speed: the model follows the measured profile over the bag, so the
            # averaged levels compare like with like (not a run at the median speed).
            profile, span_s = follow
            model_seconds = max(model_seconds, span_s)
            if note is not None:
                note(f'model along the measured speed profile for {model_seconds:.1f} s...')
            model = simulate(measured.info, op['input_speed_rpm'], model_seconds, params, profile)
        op['model_speed'] = 'measured profile' if follow is not None else 'median speed'
    document = build_report(bag, measured, contents, op, model, model_seconds)
    if recorder is not None:
        document['diagnosis'] = _clean(
            _diagnosis(recorder, measured, model_params, jobs, note, document['problems'])
        )
    page = write_report(document, measured, model, out)
    return document, measured, page


def _diagnosis(
    recorder: FeatureRecorder,
    measured: PipelineResult,
    model_params: ModelParams | None,
    jobs: int,
    note: Callable[[str], None] | None,
    problems: list[str],
) -> dict[str, Any]:
    """Diagnose the replayed stream; a recording that cannot be is said, not raised."""
    try:
        if model_params is None:
            from_bag = measured.info.extra.get('model')
            model_params = ModelParams.from_mapping(
                from_bag if isinstance(from_bag, dict) else None
            )
        return diagnose_recording(recorder, model_params, jobs, note, grid_store())
    except (DiagnosisError, ParameterError) as exc:
        problems.append(f'diagnosis: {exc}')
        return {'error': str(exc)}
