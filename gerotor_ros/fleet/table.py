"""The fleet table: one row per bag and analysis window, written as Parquet and CSV.

A window's row summarises the frames that start in it, as the replay report summarises a
whole bag (:class:`~gerotor_ros.core.monitoring.pipeline.ChannelSummary`): band levels as
the root of the mean square, dBA as the energy mean, the other features as means, the
detector's indicators also as their largest value. The columns are in :data:`COLUMNS`
(docs/fleet.md); ``<channel>.<level>`` columns follow for the other analysed
channels and ``band_<lo>_<hi>`` for band_rms's extra bands.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from gerotor_ros.core.monitoring.config import RULES, MonitoringParams
from gerotor_ros.core.monitoring.pipeline import RMS_VALUES, ChannelSummary, PipelineResult
from gerotor_ros.core.monitoring.sensor_checks import sensor_channel

LEVELS = ('OK', 'WARN', 'ERROR')
"""Alarm levels of the ``<rule>_level`` columns, lowest first."""

MEAN_FEATURES = (
    'mesh_h1', 'mesh_h2', 'mesh_h3', 'kurtosis', 'crest_factor',
    'envelope_pump_line', 'envelope_pump_ratio',
)  # fmt: skip
"""Features of the monitored channel averaged over the window's frames."""

OTHER_CHANNEL_LEVELS = ('rms_overall', 'rms1', 'rms2', 'kurtosis')
"""What the table holds of each analysed channel other than the monitored one."""

COLUMNS: tuple[tuple[str, str, str], ...] = (
    ('bag', 'string', 'bag directory (absolute path)'),
    ('bag_key', 'string', "fingerprint of the bag's content (16 hex digits)"),
    ('pump_id', 'string', 'pump (--id-from, bag metadata pump_id, daq/info pump_id, bag name)'),
    ('rig_id', 'string', 'rig (the same sources; empty if none)'),
    ('window', 'int64', 'window number in the bag, from 0'),
    ('start_time', 'timestamp', 'UTC time of the window start (bag stamps)'),
    ('start_s', 'float64', "window start from the bag's first sample (s)"),
    ('duration_s', 'float64', 'stream time in the window (s; the last window may be shorter)'),
    ('missing_s', 'float64', 'samples lost in gaps in the window (s)'),
    ('channel', 'string', "the detector's channel, which the feature columns describe"),
    ('unit', 'string', "the channel's unit (of the band level columns)"),
    ('frames', 'int64', 'tsa frames of the channel starting in the window'),
    ('speed_rpm', 'float64', 'mean input shaft speed (rpm)'),
    ('rms_overall', 'float64', 'overall RMS (band_rms frames; power mean, channel unit)'),
    ('rms0', 'float64', 'RMS of the mesh harmonics and their pump sidebands (tsa frames)'),
    ('rms1', 'float64', 'RMS below band_split_hz, 3 kHz by default (band_rms frames)'),
    ('rms2', 'float64', 'RMS above band_split_hz (band_rms frames)'),
    *((f'mesh_h{k}', 'float64', f'amplitude of mesh harmonic {k}, frame mean') for k in (1, 2, 3)),
    ('kurtosis', 'float64', 'kurtosis of the frame signal, frame mean (-)'),
    ('crest_factor', 'float64', 'peak over RMS of the frame signal, frame mean (-)'),
    ('envelope_pump_line', 'float64', 'pump-chamber line of the 3-8 kHz envelope, frame mean'),
    ('envelope_pump_ratio', 'float64', 'that line over the envelope floor, frame mean (-)'),
    ('dba', 'float64', 'A-weighted level of the first microphone channel, energy mean (dBA)'),
    *(
        col
        for rule in RULES
        for col in (
            (f'{rule}_index', 'float64', f'mean of the {rule} rule indicator'),
            (f'{rule}_index_max', 'float64', f'largest {rule} indicator of a frame'),
            (f'{rule}_level', 'string', f'highest {rule} alarm level in force in the window'),
        )
    ),
    ('sensor_fault', 'bool', 'a sensor fault alarm was in force in the window'),
    ('alerts', 'int64', 'alarm changes to WARN or ERROR starting in the window'),
    ('alert_names', 'string', 'their status names, comma-separated'),
)
"""Name, Arrow type and meaning of the fixed columns, in order."""


def _rms(summary: ChannelSummary | None, key: str) -> float | None:
    acc = summary.sums.get(key) if summary else None
    return math.sqrt(acc[1] / acc[2]) if acc else None


def _mean(summary: ChannelSummary | None, key: str) -> float | None:
    acc = summary.sums.get(key) if summary else None
    return acc[0] / acc[2] if acc else None


def _largest(summary: ChannelSummary | None, key: str) -> float | None:
    acc = summary.sums.get(key) if summary else None
    return float(acc[3]) if acc else None


def _overlap(a0: float, a1: float, b0: float, b1: float) -> float:
    return max(0.0, min(a1, b1) - max(a0, b0))


def window_rows(
    result: PipelineResult,
    params: MonitoringParams,
    identity: dict[str, str],
) -> list[dict[str, Any]]:
    """Return the table rows of one replayed bag (``result`` made with ``window_s`` > 0).

    Parameters
    ----------
    result : PipelineResult
        The replay, with ``windows``.
    params : MonitoringParams
        The parameters it ran with (channel, rule indicators).
    identity : dict
        ``bag``, ``bag_key``, ``pump_id``, ``rig_id`` of every row.

    Returns
    -------
    list of dict
        One row per window from 0 to the end of the stream, empty windows (a gap) included.
    """
    window_s = result.window_s
    if window_s <= 0:
        raise ValueError('the replay was made without windows (window_s = 0)')
    channel = params.detector['channel']
    mics = [c.name for c in result.info.channels if c.name in result.channels and c.unit == 'Pa']
    others = [n for n in result.channels if n != channel and n not in mics]
    extra_bands = sorted(
        {k for per in result.windows.values() for s in per.values() for k in s.sums}
        - set(RMS_VALUES)
    )
    extra_bands = [k for k in extra_bands if k.startswith('band_')]
    count = max(1, math.ceil(result.duration_s / window_s - 1e-9))

    def window_of(t: float) -> int:
        return min(count - 1, max(0, math.floor(t / window_s)))

    rows = []
    for k in range(count):
        t0, t1 = k * window_s, min((k + 1) * window_s, result.duration_s)
        # An alarm changed at the very end of the stream belongs to the last window.
        until = t1 if k < count - 1 else math.inf
        per = result.windows.get(k, {})
        main = per.get(channel)
        row: dict[str, Any] = dict(identity)
        row.update(
            window=k,
            start_time=result.t0_ns + round(t0 * 1e9),
            start_s=t0,
            duration_s=max(0.0, t1 - t0),
            missing_s=sum(
                _overlap(t0, t1, g['start_s'], g['start_s'] + g['missing_s']) for g in result.gaps
            ),
            channel=channel,
            unit=result.channels[channel].unit if channel in result.channels else '',
            frames=main.frames if main else 0,
            speed_rpm=_mean(main, 'speed_rpm'),
        )
        for key in RMS_VALUES:
            row[key] = _rms(main, key)
        for key in MEAN_FEATURES:
            row[key] = _mean(main, key)
        mic = per.get(mics[0]) if mics else None
        row['dba'] = (
            10 * math.log10(mic.dba_energy / mic.dba_frames) if mic and mic.dba_frames else None
        )
        fault = False
        raised = [a for a in result.alerts if window_of(a['start_s']) == k]
        for rule in RULES:
            indicator = params.detector[f'{rule}.indicator']
            row[f'{rule}_index'] = _mean(main, indicator)
            row[f'{rule}_index_max'] = _largest(main, indicator)
            row[f'{rule}_level'] = _highest_level(result.alerts, f'gerotor/{rule}', t0, until)
        for a in result.alerts:
            if sensor_channel(a['name']) is not None and a['level'] == 'ERROR':
                fault = fault or _active(a, t0, until)
        row['sensor_fault'] = fault
        row['alerts'] = len(raised)
        row['alert_names'] = ','.join(sorted({a['name'] for a in raised}))
        for key in extra_bands:
            row[key] = _rms(main, key)
        for name in others:
            for key in OTHER_CHANNEL_LEVELS:
                summary = per.get(name)
                row[f'{name}.{key}'] = (
                    _mean(summary, key) if key == 'kurtosis' else _rms(summary, key)
                )
        rows.append(row)
    return rows


def _active(alert: dict[str, Any], t0: float, t1: float) -> bool:
    """Return True if the alarm was in force at some time of [t0, t1)."""
    stop = alert['end_s'] if alert['end_s'] is not None else math.inf
    return bool(alert['start_s'] < t1 and (stop > t0 or stop == alert['start_s'] == t0))


def _highest_level(alerts: Iterable[dict[str, Any]], name: str, t0: float, t1: float) -> str:
    level = 0
    for a in alerts:
        if a['name'] == name and _active(a, t0, t1):
            level = max(level, LEVELS.index(a['level']))
    return LEVELS[level]


def arrow_table(rows: Sequence[dict[str, Any]]) -> Any:
    """Return the rows as a pyarrow Table: the fixed columns typed, then the others sorted."""
    import pyarrow as pa

    fixed = [name for name, _, _ in COLUMNS]
    extra = sorted({k for row in rows for k in row} - set(fixed))
    types = {
        'string': pa.string(),
        'int64': pa.int64(),
        'float64': pa.float64(),
        'bool': pa.bool_(),
        'timestamp': pa.timestamp('ns', tz='UTC'),
    }
    fields = [pa.field(name, types[kind]) for name, kind, _ in COLUMNS]
    fields += [pa.field(name, pa.float64()) for name in extra]
    schema = pa.schema(fields)
    columns = {f.name: [row.get(f.name) for row in rows] for f in fields}
    return pa.Table.from_pydict(columns, schema=schema)


def write_table(rows: Sequence[dict[str, Any]], out: Path) -> tuple[Path, Path]:
    """Write ``fleet.parquet`` and ``fleet.csv`` into ``out``; return their paths."""
    import pyarrow.csv as pacsv
    import pyarrow.parquet as pq

    table = arrow_table(rows)
    parquet, csv = out / 'fleet.parquet', out / 'fleet.csv'
    # Written beside and renamed: a reader never sees half a table.
    pq.write_table(table, parquet.with_suffix('.parquet.tmp'))
    parquet.with_suffix('.parquet.tmp').replace(parquet)
    pacsv.write_csv(table, csv.with_suffix('.csv.tmp'))
    csv.with_suffix('.csv.tmp').replace(csv)
    return parquet, csv


def markdown_schema() -> str:
    """Return the table of the fixed columns documented in docs/fleet.md."""
    lines = ['| column | type | meaning |', '|---|---|---|']
    lines += [f'| `{name}` | {kind} | {text} |' for name, kind, text in COLUMNS]
    return '\n'.join(lines)
