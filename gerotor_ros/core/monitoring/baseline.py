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

MIN_FRAMES = 10
"""Frames a speed bin needs for its statistics to mean anything (about 3 s of tsa frames of
0.32 s): a bin with fewer is left out when learning, and refused in a file."""


@dataclass
class BaselineLearner:
    """Running statistics per indicator and speed bin (memory independent of the run)."""

    channel: str
    bin_rpm: float = 100.0
    stats: dict[str, dict[int, list[float]]] = field(default_factory=dict)
    sources: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.bin_rpm) and self.bin_rpm > 0):
            raise ParameterError(f'speed bins must be wider than 0 rpm, got {self.bin_rpm!r}')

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
        """Return the YAML document of the learned statistics.

        Speed bins with fewer than :data:`MIN_FRAMES` frames, or whose level is 0, are left
        out (too little healthy data to judge against); an indicator without a bin left is
        left out too.
        """
        indicators: dict[str, list[dict[str, float]]] = {}
        for name, bins in sorted(self.stats.items()):
            rows = []
            for key, (n, s, ss) in sorted(bins.items()):
                mean = s / n
                std = math.sqrt(max(ss / n - mean * mean, 0.0))
                if n < MIN_FRAMES or not mean + HEALTHY_SIGMAS * std > 0:
                    continue
                rows.append(
                    {
                        'rpm_low': key * self.bin_rpm,
                        'rpm_high': (key + 1) * self.bin_rpm,
                        'frames': int(n),
                        'mean': mean,
                        'std': std,
                    }
                )
            if rows:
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


def _lines(text: str) -> dict[tuple[str, int, str], int]:
    """Return the line (1-based) of each ``(indicator, row, key)`` value of a baseline file."""
    lines: dict[tuple[str, int, str], int] = {}
    try:
        root = yaml.compose(text)
    except yaml.YAMLError:
        return lines
    if not isinstance(root, yaml.MappingNode):
        return lines
    for key, value in root.value:
        if key.value == 'indicators' and isinstance(value, yaml.MappingNode):
            for name, rows in value.value:
                if not isinstance(rows, yaml.SequenceNode):
                    continue
                for i, row in enumerate(rows.value):
                    lines[(str(name.value), i, '')] = row.start_mark.line + 1
                    if isinstance(row, yaml.MappingNode):
                        for k, v in row.value:
                            lines[(str(name.value), i, str(k.value))] = v.start_mark.line + 1
        elif key.value == 'bin_rpm':
            lines[('', -1, 'bin_rpm')] = value.start_mark.line + 1
    return lines


def _number(value: Any, where: str, rule: str, test: Any) -> float:
    """Return ``value`` as a float that passes ``test``, else raise with ``where`` and ``rule``."""
    ok = isinstance(value, (int, float)) and not isinstance(value, bool)
    number = float(value) if ok else math.nan
    if not (ok and math.isfinite(number) and test(number)):
        raise ParameterError(f'{where}: {value!r} is not {rule}')
    return number


def load_baseline(path: str | Path) -> Baseline:
    """Read and check a baseline file written by :class:`BaselineLearner`.

    Every number is checked: finite, ``bin_rpm`` and ``rpm_high - rpm_low`` positive,
    ``frames`` at least :data:`MIN_FRAMES`, means and standard deviations not negative, and
    a healthy level (mean + 3 std) above zero: a baseline of zeros would make every value
    an infinite ratio, a NaN would judge nothing.

    Raises
    ------
    ParameterError
        If the file is unreadable, not a baseline file, or a value is impossible; the
        message names the file, the line, the indicator and the rule broken.
    """
    path = Path(path)
    try:
        text = path.read_text()
        document = yaml.safe_load(text)
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise ParameterError(f'cannot read baseline file {path}: {exc}') from None
    if not isinstance(document, dict) or document.get('format') != FORMAT:
        raise ParameterError(f'{path} is not a baseline file (format {FORMAT!r} expected)')
    lines = _lines(text)

    def at(name: str, i: int, key: str) -> str:
        line = lines.get((name, i, key)) or lines.get((name, i, ''))
        return f'{path}:{line}' if line else str(path)

    channel = document.get('channel')
    if not isinstance(channel, str) or not channel:
        raise ParameterError(f'{path}: channel must be the name of the detector channel')
    bin_rpm = _number(document.get('bin_rpm'), f'{at("", -1, "bin_rpm")}: bin_rpm',
                      'a speed bin width > 0 rpm', lambda x: x > 0)  # fmt: skip
    indicators = document.get('indicators')
    if not isinstance(indicators, dict) or not indicators:
        raise ParameterError(f'{path}: indicators must map each indicator to its speed bins')
    levels: dict[str, dict[int, float]] = {}
    for name, rows in indicators.items():
        name = str(name)
        if not isinstance(rows, list) or not rows:
            raise ParameterError(f'{path}: indicator {name!r} has no speed bins')
        levels[name] = {}
        for i, row in enumerate(rows):
            where = f'indicator {name!r}, bin {i + 1}'
            if not isinstance(row, dict):
                raise ParameterError(f'{at(name, i, "")}: {where} is not a mapping')
            try:
                low = _number(
                    row['rpm_low'],
                    f'{at(name, i, "rpm_low")}: {where}: rpm_low',
                    'a speed >= 0 rpm',
                    lambda x: x >= 0,
                )
                _number(
                    row['rpm_high'],
                    f'{at(name, i, "rpm_high")}: {where}: rpm_high',
                    f'a speed above rpm_low ({low:g} rpm)',
                    lambda x, low=low: x > low,
                )
                _number(
                    row['frames'],
                    f'{at(name, i, "frames")}: {where}: frames',
                    f'a count of at least {MIN_FRAMES} frames',
                    lambda x: x >= MIN_FRAMES,
                )
                mean = _number(
                    row['mean'],
                    f'{at(name, i, "mean")}: {where}: mean',
                    'a finite level >= 0',
                    lambda x: x >= 0,
                )
                std = _number(
                    row['std'],
                    f'{at(name, i, "std")}: {where}: std',
                    'a finite standard deviation >= 0',
                    lambda x: x >= 0,
                )
            except KeyError as exc:
                raise ParameterError(f'{at(name, i, "")}: {where} lacks {exc}') from None
            level = mean + HEALTHY_SIGMAS * std
            if not level > 0:
                raise ParameterError(
                    f'{at(name, i, "mean")}: {where}: mean and std are both 0; a healthy '
                    'level of 0 would make every value infinitely above it'
                )
            levels[name][int(round(low / bin_rpm))] = level
    return Baseline(channel, bin_rpm, levels)
