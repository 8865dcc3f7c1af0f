"""Declare core parameter specs as ROS parameters, with descriptors and runtime validation.

Each :class:`~auv_planner_ros.core.params.ParamSpec` (a planner ``Config`` field or a node
option) becomes one declared parameter whose ``ParameterDescriptor`` carries the description
and, where the spec has bounds, a ``FloatingPointRange`` / ``IntegerRange`` — so
``ros2 param describe`` shows what a value means and which values are allowed. An on-set
callback validates every change with :func:`~auv_planner_ros.core.params.validate_value`, then
the set as a whole (:meth:`ParameterTable.add_set_check`: cross-field rules), and refuses it with
the reason (``SetParametersResult.reason``); the node never sees a bad value.

Floating-point parameters are declared with ``dynamic_typing`` so that an integer (``-p
rate_hz:=20``, what ROS users type) is accepted and converted; every other type is still
refused by the validation, with the reason.
"""
from __future__ import annotations

import math
from typing import Any, Callable, Iterable

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.exceptions import ParameterUninitializedException
from rclpy.node import Node
from rclpy.parameter import Parameter

from ..core.errors import ParameterError
from ..core.params import ParamSpec, validate_value

__all__ = ['ParameterTable', 'descriptor_for', 'ros_value']

_INT64 = (-2 ** 63, 2 ** 63 - 1)


def ros_value(value: Any) -> Any:
    """A spec default in a form rclpy can declare (tuples become lists, ints in float lists
    become floats)."""
    if isinstance(value, tuple):
        value = list(value)
    if isinstance(value, list) and value and any(isinstance(v, float) for v in value):
        value = [float(v) for v in value]
    return value


def descriptor_for(spec: ParamSpec, name: str | None = None, *,
                   read_only: bool = False) -> ParameterDescriptor:
    """The ParameterDescriptor of a spec: description, allowed range and choices."""
    desc = ParameterDescriptor(name=name or spec.name, description=spec.description,
                               read_only=read_only)
    d = spec.default
    if spec.choices is not None:
        desc.additional_constraints = 'one of: ' + ', '.join(str(c) for c in spec.choices)
    if spec.low is None and spec.high is None or isinstance(d, bool):
        return desc
    if isinstance(d, int):
        lo = int(math.ceil(spec.low)) if spec.low is not None else _INT64[0]
        hi = int(math.floor(spec.high)) if spec.high is not None else _INT64[1]
        desc.integer_range = [IntegerRange(from_value=lo, to_value=hi, step=0)]
    elif isinstance(d, float):
        lo = float(spec.low) if spec.low is not None else -math.inf
        hi = float(spec.high) if spec.high is not None else math.inf
        desc.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]
    return desc


class ParameterTable:
    """The declared parameters of a node: name -> spec, with validation and change hooks.

    ``prefix`` namespaces a group (``planner.`` for the planner's algorithm constants) so its
    field names cannot collide with the node's own options.
    """

    def __init__(self, node: Node) -> None:
        self._node = node
        self._specs: dict[str, ParamSpec] = {}
        self._checks: dict[str, Callable[[Any], str]] = {}
        self._set_checks: list[Callable[[dict[str, Any]], str]] = []
        self._listeners: list[Callable[[dict[str, Any]], None]] = []
        self._declaring = False
        node.add_on_set_parameters_callback(self._on_set)
        if hasattr(node, 'add_post_set_parameters_callback'):
            node.add_post_set_parameters_callback(self._on_post_set)

    def declare(self, specs: Iterable[ParamSpec], *, prefix: str = '',
                overrides: dict[str, Any] | None = None) -> dict[str, Any]:
        """Declare every spec (``prefix + spec.name``); returns name -> current value."""
        out = {}
        self._declaring = True
        try:
            self._declare_all(specs, prefix, overrides or {}, out)
        finally:
            self._declaring = False
        return out

    def _declare_all(self, specs: Iterable[ParamSpec], prefix: str, overrides: dict[str, Any],
                     out: dict[str, Any]) -> None:
        for spec in specs:
            name = prefix + spec.name
            default = ros_value(overrides.get(spec.name, spec.default))
            self._specs[name] = spec
            desc = descriptor_for(spec, name)
            if isinstance(spec.default, float):
                desc.dynamic_typing = True   # an int where a double is declared: converted
            if isinstance(default, list) and not default:
                # an empty list has no type of its own; the spec says it is a list of floats
                p = self._node.declare_parameter(name, Parameter.Type.DOUBLE_ARRAY, desc)
            else:
                p = self._node.declare_parameter(name, default, desc)
            out[name] = self.get(name) if p.value is not None else default

    def add_check(self, name: str, check: Callable[[Any], str]) -> None:
        """An extra validation for one parameter: returns '' or the reason to refuse."""
        self._checks[name] = check

    def add_set_check(self, check: Callable[[dict[str, Any]], str]) -> None:
        """A validation of a whole parameter set ({name: validated value} of the changed
        parameters): returns '' or the reason to refuse all of them."""
        self._set_checks.append(check)

    def on_change(self, listener: Callable[[dict[str, Any]], None]) -> None:
        """Called after a successful set with {name: validated value}."""
        self._listeners.append(listener)

    def get(self, name: str) -> Any:
        try:
            value = self._node.get_parameter(name).value
        except ParameterUninitializedException:  # a typed, unset list: its default
            value = None
        spec = self._specs.get(name)
        if spec is None:
            return value
        if value is None:
            return ros_value(spec.default)
        return self.validate(name, value)

    def values(self, prefix: str = '') -> dict[str, Any]:
        """Validated values of every parameter under ``prefix``, keyed without it."""
        return {n[len(prefix):]: self.get(n) for n in self._specs if n.startswith(prefix)}

    def validate(self, name: str, value: Any) -> Any:
        spec = self._specs[name]
        if isinstance(spec.default, (list, tuple)):
            v = list(value) if value is not None else []
            if not all(isinstance(x, (int, float)) and math.isfinite(x) for x in v):
                raise ParameterError(f'{name} must be a list of finite numbers, got {v}')
            v = [float(x) for x in v]
        else:
            v = validate_value(spec, value)
        check = self._checks.get(name)
        if check is not None:
            reason = check(v)
            if reason:
                raise ParameterError(f'{name}: {reason}')
        return v

    def _on_set(self, params: list[Parameter]) -> SetParametersResult:
        batch = {}
        for p in params:
            if p.name not in self._specs:
                continue
            try:
                batch[p.name] = self.validate(p.name, p.value)
            except (ParameterError, TypeError, ValueError) as e:
                if not self._declaring:   # at start-up the refusal itself is the one line
                    self._node.get_logger().warning(f'refused parameter {p.name}: {e}')
                return SetParametersResult(successful=False, reason=str(e))
        if batch and not self._declaring:
            for check in self._set_checks:
                reason = check(batch)
                if reason:
                    self._node.get_logger().warning(f'refused parameters '
                                                    f'{", ".join(batch)}: {reason}')
                    return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _on_post_set(self, params: list[Parameter]) -> None:
        if self._declaring:
            return
        changed = {p.name: self.get(p.name) for p in params if p.name in self._specs}
        if changed:
            for listener in self._listeners:
                listener(changed)
