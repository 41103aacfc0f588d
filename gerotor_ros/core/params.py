"""Parameter specifications: one record per parameter feeds ROS descriptors, YAML and checks.

A :class:`ParamSpec` names a parameter, its type, default, unit, allowed range and meaning.
The ROS layer turns specs into declared parameters with descriptors and ranges; the CLI and
the tests use the same specs to load and validate ``config/*.yaml`` without ROS.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from collections.abc import Collection, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from gerotor_ros.core.errors import ParameterError

ParamValue = bool | int | float | str | list[float] | list[int] | list[str]

_TYPES: dict[type, str] = {
    bool: 'bool',
    int: 'int',
    float: 'float',
    str: 'string',
}


@dataclass(frozen=True)
class ParamSpec:
    """Specification of one parameter.

    Parameters
    ----------
    name : str
        Parameter name; carries its unit where it has one (``block_size``, ``band_split_hz``).
    default : bool, int, float, str or list
        Default value; its Python type is the parameter type (lists: element type).
    unit : str
        Physical unit (``'Hz'``, ``'m'``, ``''`` for dimensionless or text).
    description : str
        One sentence for ``ros2 param describe`` and the tables of docs/nodes.md.
    min_value, max_value : float, optional
        Inclusive numeric range (for lists: of every element).
    choices : tuple of str, optional
        Allowed values of a string parameter.
    read_only : bool
        True when changing the value needs a restart of the node.
    """

    name: str
    default: ParamValue
    unit: str
    description: str
    min_value: float | None = None
    max_value: float | None = None
    choices: tuple[str, ...] = field(default_factory=tuple)
    read_only: bool = True

    @property
    def type_name(self) -> str:
        """Return the type as written in the docs (``float``, ``int[]``, ...)."""
        if isinstance(self.default, list):
            return f'{_TYPES[self.element_type]}[]'
        return _TYPES[type(self.default)]

    @property
    def element_type(self) -> type:
        """Return the scalar Python type of the value or of its elements."""
        if isinstance(self.default, list):
            if not self.default:
                raise ParameterError(f'{self.name}: a list default must not be empty')
            return type(self.default[0])
        return type(self.default)

    @property
    def range_text(self) -> str:
        """Return the allowed range in words, for messages and documentation."""
        if self.choices:
            return 'one of ' + ', '.join(repr(c) for c in self.choices)
        lo = '-inf' if self.min_value is None else f'{self.min_value:g}'
        hi = 'inf' if self.max_value is None else f'{self.max_value:g}'
        if self.min_value is None and self.max_value is None:
            return 'any'
        return f'[{lo}, {hi}]'

    def validate(self, value: Any) -> ParamValue:
        """Return ``value`` converted to the parameter type, or raise :class:`ParameterError`.

        Integers are accepted for float parameters (YAML writes ``3`` for ``3.0``); nothing
        else is coerced.
        """
        unit = f' {self.unit}' if self.unit else ''
        if isinstance(self.default, list):
            if not isinstance(value, (list, tuple)):
                raise ParameterError(
                    f'parameter {self.name!r}: expected a list of {_TYPES[self.element_type]}, '
                    f'got {value!r}'
                )
            return [self._scalar(v, unit) for v in value]  # type: ignore[return-value]
        return self._scalar(value, unit)

    def _scalar(self, value: Any, unit: str) -> bool | int | float | str:
        kind = self.element_type
        if kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if kind is bool and not isinstance(value, bool):
            raise ParameterError(f'parameter {self.name!r}: expected true/false, got {value!r}')
        if kind is not bool and (isinstance(value, bool) or not isinstance(value, kind)):
            raise ParameterError(
                f'parameter {self.name!r}: expected {_TYPES[kind]}, got {value!r} '
                f'({type(value).__name__})'
            )
        if kind is float and not math.isfinite(value):
            raise ParameterError(f'parameter {self.name!r}: value {value!r} is not finite')
        if self.choices and value not in self.choices:
            raise ParameterError(
                f'parameter {self.name!r}: value {value!r} is not {self.range_text}'
            )
        if kind in (int, float):
            low_bad = self.min_value is not None and value < self.min_value
            high_bad = self.max_value is not None and value > self.max_value
            if low_bad or high_bad:
                raise ParameterError(
                    f'parameter {self.name!r}: value {value!r}{unit} is outside the allowed '
                    f'range {self.range_text}{unit}'
                )
        return value  # type: ignore[no-any-return]


class ParamSet:
    """An ordered collection of :class:`ParamSpec` with validation of whole value sets.

    Parameters
    ----------
    specs : iterable of ParamSpec
        The parameters; names must be unique.
    """

    def __init__(self, specs: Iterable[ParamSpec]) -> None:
        self._specs: dict[str, ParamSpec] = {}
        for spec in specs:
            if spec.name in self._specs:
                raise ParameterError(f'parameter {spec.name!r} is specified twice')
            spec.validate(spec.default)  # a default outside its own range is a bug
            self._specs[spec.name] = spec

    def __iter__(self) -> Any:
        return iter(self._specs.values())

    def __len__(self) -> int:
        return len(self._specs)

    def __getitem__(self, name: str) -> ParamSpec:
        return self._specs[name]

    def names(self) -> list[str]:
        """Return the parameter names in declaration order."""
        return list(self._specs)

    def defaults(self) -> dict[str, ParamValue]:
        """Return ``{name: default}`` for every parameter."""
        return {name: spec.default for name, spec in self._specs.items()}

    def validate(self, values: Mapping[str, Any], *, complete: bool = False) -> dict[str, Any]:
        """Return defaults updated with validated ``values``.

        Parameters
        ----------
        values : mapping
            Parameter values by name; unknown names are an error.
        complete : bool
            If True every parameter must be present in ``values`` (used for config files).

        Raises
        ------
        ParameterError
            Naming the parameter, the value and the allowed range.
        """
        unknown = sorted(set(values) - set(self._specs))
        if unknown:
            raise ParameterError(unknown_names_message(unknown, self._specs))
        if complete:
            missing = [n for n in self._specs if n not in values]
            if missing:
                raise ParameterError(f'missing parameter(s): {", ".join(missing)}')
        result: dict[str, Any] = dict(self.defaults())
        for name, value in values.items():
            result[name] = self._specs[name].validate(value)
        return result

    def prefixed(self, prefix: str) -> list[ParamSpec]:
        """Return copies of the specs named ``prefix.name`` (nested ROS parameters)."""
        return [dataclasses.replace(s, name=f'{prefix}.{s.name}') for s in self._specs.values()]

    def section(self, values: Mapping[str, Any], prefix: str) -> dict[str, Any]:
        """Return the values named ``prefix.*`` of a flat mapping, without the prefix."""
        start = f'{prefix}.'
        return {k[len(start) :]: v for k, v in values.items() if k.startswith(start)}

    def markdown_table(self) -> str:
        """Return the docs table of the parameters (name, type, default, unit, range)."""
        rows = [
            '| parameter | type | default | unit | range | description |',
            '|---|---|---|---|---|---|',
        ]
        for s in self._specs.values():
            dynamic = '' if s.read_only else ' (settable at run time)'
            rows.append(
                f'| `{s.name}` | {s.type_name} | `{s.default!r}` | {s.unit or "-"} | '
                f'{s.range_text} | {s.description}{dynamic} |'
            )
        return '\n'.join(rows)


def unknown_names_message(unknown: Sequence[str], known: Iterable[str]) -> str:
    """Return 'unknown parameter(s) ...' with the closest known name of each."""
    known = list(known)
    parts = []
    for name in unknown:
        close = difflib.get_close_matches(name, known, n=1, cutoff=0.6)
        parts.append(f'{name} (did you mean {close[0]}?)' if close else name)
    return f'unknown parameter(s) {", ".join(parts)}; `gerotor params NODE` lists them all'


def load_params_file(
    path: str | Path, node_name: str, known_nodes: Collection[str] | None = None
) -> dict[str, Any]:
    """Read the ``ros__parameters`` of ``node_name`` from a ROS 2 parameter YAML file.

    Sections are matched as rcl matches them to a node in the ``/gerotor`` namespace: ``/**``
    (every node), ``/**/name``, ``/*/name``, ``/gerotor/name`` or ``/gerotor/**``; a key
    without a leading slash is taken from the root (``band_rms:`` means ``/band_rms``,
    which no node of the suite is).

    Parameters
    ----------
    path : str or Path
        The YAML file.
    node_name : str
        The node whose parameters are read.
    known_nodes : collection of str, optional
        The suite's nodes: a section that applies to none of them is an error (a node
        started with the file would silently ignore it).

    Raises
    ------
    ParameterError
        If the file is unreadable, not YAML of the ROS layout, or (with ``known_nodes``) has a
        section that applies to no node.
    """
    path = Path(path)
    try:
        document = yaml.safe_load(path.read_text(encoding='utf-8'))
    except UnicodeDecodeError:
        raise ParameterError(f'parameter file {path} is not UTF-8 text') from None
    except (OSError, yaml.YAMLError) as exc:
        detail = str(exc).replace('\n', ' ')
        raise ParameterError(f'cannot read parameter file {path}: {detail}') from None
    if not isinstance(document, dict):
        raise ParameterError(f'parameter file {path}: expected a mapping of node names')
    merged: dict[str, Any] = {}
    for key, section in document.items():
        if known_nodes is not None and not any(_matches_node(str(key), n) for n in known_nodes):
            last = str(key).rstrip('/').split('/')[-1]
            hint = (
                f"node names are fully qualified: write '/**/{last}' or '/gerotor/{last}'"
                if last in known_nodes
                else f'no node is named {last!r}; nodes: {", ".join(sorted(known_nodes))}'
            )
            raise ParameterError(
                f'parameter file {path}: section {key!r} applies to no node ({hint})'
            )
        if not _matches_node(str(key), node_name):
            continue
        if not isinstance(section, dict) or 'ros__parameters' not in section:
            raise ParameterError(f'parameter file {path}: {key!r} has no ros__parameters')
        parameters = section['ros__parameters'] or {}
        if not isinstance(parameters, dict):
            raise ParameterError(
                f'parameter file {path}: {key!r} ros__parameters is not a mapping'
            )
        merged.update(flatten_params(parameters))
    return merged


def flatten_params(values: dict[str, Any], prefix: str = '') -> dict[str, Any]:
    """Return nested YAML parameters with dotted names (``model: {x: 1}`` -> ``model.x``).

    This is how rclpy names parameters that a ``--params-file`` nests.
    """
    flat: dict[str, Any] = {}
    for key, value in values.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            flat.update(flatten_params(value, f'{name}.'))
        else:
            flat[name] = value
    return flat


def _matches_node(key: str, node_name: str, namespace: str = 'gerotor') -> bool:
    """Return whether a params-file section ``key`` applies to ``/namespace/node_name``."""
    parts = (key if key.startswith('/') else '/' + key).rstrip('/').split('/')[1:]
    if parts in (['**'], ['*', '**']):
        return True
    if len(parts) != 2:
        return False
    return parts[0] in ('**', '*', namespace) and parts[1] in (node_name, '**', '*')


def split_list(value: Sequence[float], width: int, name: str) -> list[tuple[float, ...]]:
    """Split a flat list parameter into tuples of ``width`` (ROS has no nested lists).

    Raises
    ------
    ParameterError
        If the length is not a multiple of ``width``.
    """
    if len(value) % width:
        raise ParameterError(
            f'parameter {name!r}: needs groups of {width} values, got {len(value)} values'
        )
    return [tuple(value[i : i + width]) for i in range(0, len(value), width)]
