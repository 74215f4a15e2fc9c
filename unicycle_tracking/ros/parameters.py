"""Declaring the schema's parameters on a node, with descriptors, and reading them back."""

from __future__ import annotations

import math
from typing import Any, Iterable

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import ParameterException, ParameterUninitializedException
from rclpy.node import Node
from rclpy.parameter import Parameter

from ..core.errors import ScenarioError
from ..core.scenario import PARAMETERS, ParamSpec, check_value

__all__ = ['declare_parameters', 'parameter_values', 'profile_parameter_names']

_TYPES = {
    'double': Parameter.Type.DOUBLE,
    'integer': Parameter.Type.INTEGER,
    'bool': Parameter.Type.BOOL,
    'string': Parameter.Type.STRING,
    'double_array': Parameter.Type.DOUBLE_ARRAY,
    'string_array': Parameter.Type.STRING_ARRAY,
}


def profile_parameter_names() -> list[str]:
    """Return every parameter that describes the reference profile and the run's timing."""
    return ['scenario', 'dt', 'duration',
            *[name for name in PARAMETERS if name.startswith('profile.')]]


def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """Return the ROS descriptor of a schema entry (description, range, read-only)."""
    desc = ParameterDescriptor(description=spec.description, read_only=spec.read_only)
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

    Parameters without a default (term arrays) are declared statically typed and unset. An
    override that rclpy refuses (wrong type, outside the descriptor's range) raises
    ScenarioError naming the node and the parameter, in the schema's words.
    """
    for name in names:
        spec = PARAMETERS[name]
        value: Any = _TYPES[spec.type] if spec.default is None else spec.default
        try:
            node.declare_parameter(name, value, descriptor(spec))
        except ParameterException as exc:
            where = f'node {node.get_name()}'
            override = node._parameter_overrides.get(name)
            if override is not None:
                check_value(spec, override.value, where)  # raises with the schema's reason
            reason = ' '.join(str(exc).split())
            raise ScenarioError(f'{where}: {name}: {reason}') from None


def parameter_values(node: Node, names: Iterable[str]) -> dict[str, Any]:
    """Read the named parameters into a flat dict, checked against the schema.

    Parameters that are unset or still at their default are left out, as in a parameter
    file that does not mention them (the core then applies the same defaults). Raises
    ScenarioError naming the node and the parameter for a bad value.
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
        if spec.type == 'double_array':
            value = [float(item) for item in value]
        elif value == spec.default and type(value) is type(spec.default):
            continue
        values[name] = check_value(spec, value, where)
    return values
