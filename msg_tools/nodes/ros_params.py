"""Declare a node's :class:`~msg_tools.params.ParamSchema` as ROS 2 parameters (rclpy side).

Parameters are declared up front with descriptors (description with unit, ranges for scalars)
and validated through the same schema the CLI uses, so a params file gives the same clear
``ParameterError`` in a node and on the command line. Runtime changes are rejected with the
schema's reason unless the node marks the parameter as changeable.
"""
from __future__ import annotations

from typing import Any, Dict, Iterable

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)

from msg_tools.errors import ParameterError
from msg_tools.params import ParamSchema


def _descriptor(p) -> ParameterDescriptor:
    d = ParameterDescriptor()
    d.description = p.description + (f' [{p.unit}]' if p.unit else '')
    d.additional_constraints = p.expected()
    # Arrays and numbers accept ints where doubles are expected (YAML writes 1136 for 1136.0);
    # the schema converts and range-checks, so typing is left dynamic and checked by us.
    d.dynamic_typing = True
    if not p.is_array and p.kind is float and p.min is not None and p.max is not None:
        d.floating_point_range = [FloatingPointRange(from_value=float(p.min),
                                                     to_value=float(p.max), step=0.0)]
    if not p.is_array and p.kind is int and p.min is not None and p.max is not None:
        d.integer_range = [IntegerRange(from_value=int(p.min), to_value=int(p.max), step=0)]
    return d


def _ros_default(p):
    if p.is_array:
        return list(p.default) if p.default else None
    return p.default


def declare_schema(node, schema: ParamSchema, changeable: Iterable[str] = ()) -> Dict[str, Any]:
    """Declare every parameter of ``schema`` on ``node``; return the validated values.

    Raises ParameterError (naming ``node.key``) if the overrides or params file are invalid.
    """
    values = {}
    # One declare_parameters call for the whole schema: rclpy then sets them atomically once
    # instead of once per parameter (a node declares ~20; this was most of its start-up).
    declared = node.declare_parameters(
        '', [(p.name, _ros_default(p), _descriptor(p)) for p in schema.params])
    for p, param in zip(schema.params, declared):
        value = param.value
        if value is None and p.is_array:
            value = list(p.default)
        values[p.name] = value
    validated = schema.validate(values)
    allowed = set(changeable)

    def on_set(params):
        for prm in params:
            if prm.name not in schema.names():
                continue
            if prm.name not in allowed:
                return SetParametersResult(successful=False,
                                           reason=f'{prm.name} cannot change at run time')
            try:
                schema[prm.name].check(f'{schema.node_name}.{prm.name}', prm.value)
            except ParameterError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(on_set)
    return validated
