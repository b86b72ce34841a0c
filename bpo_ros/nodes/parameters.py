"""Declare a node's parameters from its table (bpo_ros.core.parameters), with descriptors."""

import functools
import traceback

from bpo_ros.core.parameters import ParameterTable
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rcl_interfaces.msg import ParameterType, SetParametersResult
import rclpy


def descriptor(spec, any_array_type: bool = False) -> ParameterDescriptor:
    """
    Build the ParameterDescriptor (type, description, range, read-only) of a table entry.

    :param any_array_type: number lists accept an array of any type (dynamic typing):
        ``ros2 param set ... "[]"`` sends an empty bool array and ``"[1, 2, 3, 4]"`` an
        integer one; the table's check turns both into numbers.
    """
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
        text = bool(default) and isinstance(default[0], str)
        if any_array_type and not text:
            result.dynamic_typing = True
            result.additional_constraints = 'a list of numbers'
        else:
            result.type = ParameterType.PARAMETER_STRING_ARRAY if text \
                else ParameterType.PARAMETER_DOUBLE_ARRAY
    else:
        result.type = ParameterType.PARAMETER_STRING
        if spec.choices:
            result.additional_constraints = 'one of: ' + ', '.join(spec.choices)
    return result


def declare_table(node, table: ParameterTable, any_array_type: bool = False) -> dict:
    """
    Declare every parameter of ``table`` on ``node`` (overrides from parameter files apply).

    :param any_array_type: see :func:`descriptor`; an empty number list is then declared
        with a value of an array type (an empty list alone would be a byte array), so that
        ``ros2 param dump`` lists it.
    :returns: the values, checked against the table.
    :raises ConfigurationError: a value out of its range, naming it.
    """
    values = {}
    for spec in table:
        value = node.declare_parameter(spec.name, spec.default,
                                       descriptor(spec, any_array_type)).value
        if any_array_type and isinstance(spec.default, list):
            value = [] if value is None else list(value)
            if not value:
                node.set_parameters([rclpy.Parameter(
                    spec.name, rclpy.Parameter.Type.DOUBLE_ARRAY, [])])
        elif isinstance(value, tuple) or hasattr(value, 'tolist'):
            value = list(value)
        values[spec.name] = table.check(spec.name, value, 'parameter')
    return values


def refusing_on_error(callback, logger):
    """
    Wrap an on-set-parameters callback: an exception it raises refuses the change.

    rclpy lets an exception of the callback escape into the executor, and the caller of
    ``set_parameters`` (``ros2 param set``) then waits for an answer that never comes.
    """
    @functools.wraps(callback)
    def guarded(parameters):
        try:
            return callback(parameters)
        except Exception as error:      # noqa: B902 (any failure must still answer)
            names = ', '.join(p.name for p in parameters)
            logger.error(f'checking {names} failed:\n{traceback.format_exc()}')
            return SetParametersResult(
                successful=False, reason=f'internal error checking {names} '
                f'({type(error).__name__}); nothing was changed, the node log has the details')
    return guarded
