"""Declaring the schema's parameters on a node, with descriptors, and reading them back."""

from __future__ import annotations

import math
from typing import Any, Iterable

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import ParameterException, ParameterUninitializedException
from rclpy.node import Node
from rclpy.parameter import Parameter

from ..core.errors import ScenarioError
from ..core.params.schema import PARAMETERS, ParamSpec, check_value

__all__ = ['declare_parameters', 'parameter_values']

_TYPES = {
    'double': Parameter.Type.DOUBLE,
    'integer': Parameter.Type.INTEGER,
    'bool': Parameter.Type.BOOL,
    'string': Parameter.Type.STRING,
    'double_array': Parameter.Type.DOUBLE_ARRAY,
    'string_array': Parameter.Type.STRING_ARRAY,
}


def descriptor(spec: ParamSpec, *, read_only: bool | None = None) -> ParameterDescriptor:
    """Return the ROS descriptor of a schema entry (description, type, range, read-only)."""
    desc = ParameterDescriptor(
        description=spec.description, type=_TYPES[spec.type].value,
        read_only=spec.read_only if read_only is None else read_only)
    if spec.choices:
        desc.additional_constraints = 'one of: ' + ', '.join(spec.choices)
    if spec.type == 'double' and (math.isfinite(spec.low) or math.isfinite(spec.high)):
        low = spec.low if math.isfinite(spec.low) else -1e308
        high = spec.high if math.isfinite(spec.high) else math.inf
        if math.isfinite(high):
            desc.floating_point_range = [FloatingPointRange(from_value=low, to_value=high)]
        else:
            desc.additional_constraints = f'>= {low:g}'
    elif spec.type == 'integer' and (math.isfinite(spec.low) or math.isfinite(spec.high)):
        desc.integer_range = [IntegerRange(
            from_value=int(spec.low) if math.isfinite(spec.low) else -(2 ** 63),
            to_value=int(spec.high) if math.isfinite(spec.high) else 2 ** 63 - 1)]
    return desc


def declare_parameters(node: Node, names: Iterable[str]) -> None:
    """Declare each named schema parameter with its type, default and descriptor.

    A parameter without a default (the profile's term arrays, wait_for_nodes) is declared
    statically typed, so that a --params-file or -p value of its type sets it; left unset,
    it then holds the empty array of its type, which means "none" (parameter_values leaves
    it out). An unset parameter would answer get_parameters with no value, and rclpy's
    parameter service then answers a request naming it with no values at all: `ros2 param
    dump`, rqt_reconfigure and Foxglove would see nothing. (rclpy cannot declare a typed
    empty array directly: [] is taken as a byte array. So the parameter is declared
    writable, given [], and only then made read-only.) An override that rclpy refuses
    (wrong type, outside the descriptor's range) raises ScenarioError naming the node and
    the parameter, in the schema's words.
    """
    for name in names:
        spec = PARAMETERS[name]
        try:
            if spec.default is not None:
                node.declare_parameter(name, spec.default, descriptor(spec))
                continue
            kind = _TYPES[spec.type]
            declared = node.declare_parameter(name, kind, descriptor(spec, read_only=False))
        except ParameterException as exc:
            where = f'node {node.get_name()}'
            override = node._parameter_overrides.get(name)
            if override is not None:
                check_value(spec, override.value, where)  # raises with the schema's reason
            reason = ' '.join(str(exc).split())
            raise ScenarioError(f'{where}: {name}: {reason}') from None
        if declared.type_ == Parameter.Type.NOT_SET:
            result = node.set_parameters([Parameter(name, kind, [])])[0]
            if not result.successful:  # pragma: no cover - no callbacks are registered yet
                raise RuntimeError(f'cannot give {name} its empty value: {result.reason}')
        if spec.read_only:
            node.set_descriptor(name, descriptor(spec))


def parameter_values(node: Node, names: Iterable[str]) -> dict[str, Any]:
    """Read the named parameters into a flat dict, checked against the schema.

    Parameters that are unset, empty arrays (see declare_parameters) or still at their
    default are left out, as in a parameter file that does not mention them (the core then
    applies the same defaults). Raises ScenarioError naming the node and the parameter for
    a bad value.
    """
    where = f'node {node.get_name()}'
    values: dict[str, Any] = {}
    for name in names:
        try:
            value = node.get_parameter(name).value
        except ParameterUninitializedException:
            continue
        if value is None:
            continue
        spec = PARAMETERS[name]
        if spec.type.endswith('_array') and spec.default is None and len(value) == 0:
            continue
        if spec.type == 'double_array':
            value = [float(item) for item in value]
        elif value == spec.default and type(value) is type(spec.default):
            continue
        values[name] = check_value(spec, value, where)
    return values
