"""Declare a :class:`~gerotor_ros.core.params.ParamSet` as ROS parameters with descriptors."""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from typing import Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node
from rclpy.parameter import Parameter

from gerotor_ros.core.errors import ParameterError
from gerotor_ros.core.params import (
    ParamSet,
    ParamSpec,
    load_params_file,
    unknown_names_message,
)

_ROS_TYPES = {
    'bool': ParameterType.PARAMETER_BOOL,
    'int': ParameterType.PARAMETER_INTEGER,
    'float': ParameterType.PARAMETER_DOUBLE,
    'string': ParameterType.PARAMETER_STRING,
    'bool[]': ParameterType.PARAMETER_BOOL_ARRAY,
    'int[]': ParameterType.PARAMETER_INTEGER_ARRAY,
    'float[]': ParameterType.PARAMETER_DOUBLE_ARRAY,
    'string[]': ParameterType.PARAMETER_STRING_ARRAY,
}
_INT_LIMIT = 2**63 - 1

ROS_OWN = frozenset({'use_sim_time', 'start_type_description_service'})
"""Parameters rclpy declares on every node itself."""

HOSTED_NAMES: set[str] = set()
"""Parameter names of every node in this process (set by ``run_nodes``)."""


def check_params_files(argv: Sequence[str]) -> None:
    """Check every ``--params-file`` of the command line as the node's own reading would.

    rclpy silently skips a section whose key matches no node (``band_rms:`` instead of
    ``/**/band_rms:``); here that is an error naming the fix, as for ``gerotor params
    --check``.

    Raises
    ------
    ParameterError
        If a params file is unreadable or has a section that applies to no node.
    """
    from gerotor_ros.specs import NODE_SPECS

    files = [argv[i + 1] for i, a in enumerate(argv[:-1]) if a == '--params-file']
    for path in files:
        load_params_file(path, '', NODE_SPECS)  # the sections' keys only, for every node


def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """Return the ROS descriptor of ``spec``: type, description with unit, range, read-only."""
    unit = f' [{spec.unit}]' if spec.unit else ''
    desc = ParameterDescriptor(
        name=spec.name,
        type=_ROS_TYPES[spec.type_name],
        description=f'{spec.description}{unit}',
        read_only=spec.read_only,
    )
    if spec.choices:
        desc.additional_constraints = spec.range_text
    has_range = spec.min_value is not None or spec.max_value is not None
    if has_range and spec.element_type is float:
        lo = -sys.float_info.max if spec.min_value is None else float(spec.min_value)
        hi = sys.float_info.max if spec.max_value is None else float(spec.max_value)
        desc.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]
    elif has_range and spec.element_type is int:
        lo_i = -_INT_LIMIT if spec.min_value is None else int(spec.min_value)
        hi_i = _INT_LIMIT if spec.max_value is None else int(spec.max_value)
        desc.integer_range = [IntegerRange(from_value=lo_i, to_value=hi_i, step=1)]
    return desc


def declare_params(
    node: Node,
    specs: ParamSet,
    on_change: Callable[[dict[str, Any]], None] | None = None,
    check_values: Callable[[dict[str, Any]], None] | None = None,
) -> dict[str, Any]:
    """Declare every spec on ``node`` and return the validated values.

    Overrides (``--ros-args -p`` or ``--params-file``) are checked against the spec first,
    so a wrong value fails with a message naming the parameter, the value and the range.
    Later ``set_parameters`` calls are validated the same way, and the values they would
    leave by ``check_values`` (the checks across parameters, raising ParameterError);
    accepted changes of non-read-only parameters are passed to ``on_change`` and logged.

    Raises
    ------
    ParameterError
        If an override is of the wrong type, out of range or not a known choice.
    """
    overrides = getattr(node, '_parameter_overrides', {})
    # A typo in a -p name or a params file would otherwise start the node with defaults.
    unknown = sorted(
        name
        for name in overrides
        if name not in specs.names()
        and name not in ROS_OWN
        and name not in HOSTED_NAMES
        and not name.startswith('qos_overrides.')
    )
    if unknown:
        raise ParameterError(unknown_names_message(unknown, specs.names()))
    for spec in specs:
        if spec.name in overrides:
            value = spec.validate(overrides[spec.name].value)
            if spec.element_type is float:
                # YAML writes 2000 for 2000.0; rclpy would refuse an INTEGER for a DOUBLE.
                overrides[spec.name] = Parameter(spec.name, value=value)
        try:
            node.declare_parameter(spec.name, spec.default, descriptor(spec))
        except (InvalidParameterValueException, InvalidParameterTypeException) as exc:
            raise ParameterError(f'parameter {spec.name!r}: {exc}') from None
    values = {s.name: node.get_parameter(s.name).value for s in specs}
    values = specs.validate(values)

    current = dict(values)

    def check(parameters: list[Parameter[Any]]) -> SetParametersResult:
        changed = {}
        for parameter in parameters:
            if parameter.name not in specs.names():
                continue
            try:
                changed[parameter.name] = specs[parameter.name].validate(parameter.value)
            except ParameterError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        if not changed:
            return SetParametersResult(successful=True)
        try:
            if check_values is not None:
                check_values({**current, **changed})
        except ParameterError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        for name, value in changed.items():
            if current[name] != value:
                node.get_logger().info(f'parameter {name}: {current[name]!r} -> {value!r}')
        current.update(changed)
        if on_change is not None:
            on_change(changed)
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(check)
    return values
