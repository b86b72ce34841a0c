"""Declare a node's parameters from its table (bpo_ros.core.parameters), with descriptors."""

from bpo_ros.core.parameters import ParameterTable
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rcl_interfaces.msg import ParameterType


def descriptor(spec) -> ParameterDescriptor:
    """Build the ParameterDescriptor (type, description, range, read-only) of a table entry."""
    result = ParameterDescriptor(description=spec.description, read_only=spec.read_only)
    default = spec.default
    if isinstance(default, bool):
        result.type = ParameterType.PARAMETER_BOOL
    elif isinstance(default, int):
        result.type = ParameterType.PARAMETER_INTEGER
        if spec.low is not None:
            result.integer_range = [IntegerRange(from_value=int(spec.low),
                                                 to_value=int(spec.high), step=0)]
    elif isinstance(default, float):
        result.type = ParameterType.PARAMETER_DOUBLE
        if spec.low is not None:
            result.floating_point_range = [FloatingPointRange(
                from_value=float(spec.low), to_value=float(spec.high), step=0.0)]
    elif isinstance(default, list):
        result.type = ParameterType.PARAMETER_STRING_ARRAY \
            if default and isinstance(default[0], str) else ParameterType.PARAMETER_DOUBLE_ARRAY
    else:
        result.type = ParameterType.PARAMETER_STRING
        if spec.choices:
            result.additional_constraints = 'one of: ' + ', '.join(spec.choices)
    return result


def declare_table(node, table: ParameterTable) -> dict:
    """
    Declare every parameter of ``table`` on ``node`` (overrides from parameter files apply).

    :returns: the values, checked against the table.
    :raises ConfigurationError: a value out of its range, naming it.
    """
    values = {}
    for spec in table:
        value = node.declare_parameter(spec.name, spec.default, descriptor(spec)).value
        if isinstance(value, tuple) or hasattr(value, 'tolist'):
            value = list(value)
        values[spec.name] = table.check(spec.name, value, 'parameter')
    return values
