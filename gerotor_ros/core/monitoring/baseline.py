"""Healthy levels per speed band, learned from recordings, for relative alarm thresholds.

``gerotor baseline BAG... --out baseline.yaml`` replays healthy bags and keeps, per
indicator of the detector channel and per speed bin, the count, mean and standard deviation
of the frame values. A detector given the file (``baseline_file``) judges each value as a
ratio to the healthy level of its speed bin, ``mean + 3 std``, against the rules'
``baseline_alert`` and ``baseline_danger``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from gerotor_ros.core.errors import ParameterError

FORMAT = 'gerotor_ros baseline 1'
"""The ``format`` key of a baseline file."""

HEALTHY_SIGMAS = 3.0
"""The healthy level of a bin is its mean plus this many standard deviations."""


@dataclass
class BaselineLearner:
    """Running statistics per indicator and speed bin (memory independent of the run)."""

    channel: str
    bin_rpm: float = 100.0
    stats: dict[str, dict[int, list[float]]] = field(default_factory=dict)
    sources: list[str] = field(default_factory=list)

    def add(self, speed_rpm: float, values: Mapping[str, float]) -> None:
        """Add one frame's indicator values at its speed (frames without speed are skipped)."""
        if not math.isfinite(speed_rpm) or speed_rpm <= 0:
            return
        key = int(speed_rpm // self.bin_rpm)
        for name, value in values.items():
            if name == 'speed_rpm' or not math.isfinite(value):
                continue
            acc = self.stats.setdefault(name, {}).setdefault(key, [0.0, 0.0, 0.0])
            acc[0] += 1
            acc[1] += value
            acc[2] += value * value

    def document(self) -> dict[str, Any]:
        """Return the YAML document of the learned statistics."""
        indicators: dict[str, list[dict[str, float]]] = {}
        for name, bins in sorted(self.stats.items()):
            rows = []
            for key, (n, s, ss) in sorted(bins.items()):
                mean = s / n
                std = math.sqrt(max(ss / n - mean * mean, 0.0))
                rows.append(
                    {
                        'rpm_low': key * self.bin_rpm,
                        'rpm_high': (key + 1) * self.bin_rpm,
                        'frames': int(n),
                        'mean': mean,
                        'std': std,
                    }
                )
            indicators[name] = rows
        return {
            'format': FORMAT,
            'channel': self.channel,
            'bin_rpm': self.bin_rpm,
            'sources': list(self.sources),
            'indicators': indicators,
        }

    def write(self, path: Path) -> None:
        """Write the baseline file."""
        path.write_text(yaml.safe_dump(self.document(), sort_keys=False))


@dataclass(frozen=True)
class Baseline:
    """Healthy levels per indicator: ``levels[indicator][bin] = mean + 3 std``."""

    channel: str
    bin_rpm: float
    levels: dict[str, dict[int, float]]


def load_baseline(path: str | Path) -> Baseline:
    """Read a baseline file written by :class:`BaselineLearner`.

    Raises
    ------
    ParameterError
        If the file is unreadable or not a baseline file.
    """
    path = Path(path)
    try:
        document = yaml.safe_load(path.read_text())
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise ParameterError(f'cannot read baseline file {path}: {exc}') from None
    if not isinstance(document, dict) or document.get('format') != FORMAT:
        raise ParameterError(f'{path} is not a baseline file (format {FORMAT!r} expected)')
    try:
        bin_rpm = float(document['bin_rpm'])
        levels: dict[str, dict[int, float]] = {}
        for name, rows in document['indicators'].items():
            levels[str(name)] = {
                int(round(float(r['rpm_low']) / bin_rpm)): float(r['mean'])
                + HEALTHY_SIGMAS * float(r['std'])
                for r in rows
            }
        return Baseline(str(document['channel']), bin_rpm, levels)
    except (KeyError, TypeError, ValueError, AttributeError, ZeroDivisionError) as exc:
        raise ParameterError(f'baseline file {path} is malformed: {exc!r}') from None
