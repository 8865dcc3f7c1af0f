"""Declarative, validated parameters shared by planners and the nodes that wrap them.

A planner's options are a frozen dataclass whose fields are made with :func:`param`; each
carries a description and an optional closed range. The ROS nodes turn these same fields into
declared parameters with descriptors, so a constant is documented and range-checked once.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any, Mapping, TypeVar

from .errors import ParameterError

__all__ = ['param', 'ParamSpec', 'param_specs', 'build_config', 'validate_value']

T = TypeVar('T')


@dataclasses.dataclass(frozen=True)
class ParamSpec:
    name: str
    default: Any
    description: str
    low: float | None
    high: float | None
    choices: tuple | None


def param(default: Any, description: str, *, low: float | None = None,
          high: float | None = None, choices: tuple | None = None) -> Any:
    """A dataclass field with its documentation and its allowed range or choices."""
    meta = {'description': description, 'low': low, 'high': high, 'choices': choices}
    if isinstance(default, (list, dict)):
        return dataclasses.field(default_factory=lambda: type(default)(default), metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def param_specs(config_type: type) -> list[ParamSpec]:
    """The specs of every field of a config dataclass, in declaration order."""
    specs = []
    for f in dataclasses.fields(config_type):
        if f.default is not dataclasses.MISSING:
            default = f.default
        elif f.default_factory is not dataclasses.MISSING:  # type: ignore[misc]
            default = f.default_factory()  # type: ignore[misc]
        else:
            default = None
        md = f.metadata
        specs.append(ParamSpec(f.name, default, md.get('description', ''), md.get('low'),
                               md.get('high'), md.get('choices')))
    return specs


def validate_value(spec: ParamSpec, value: Any) -> Any:
    """The value converted to the default's type, or ParameterError saying why not."""
    d = spec.default
    try:
        if isinstance(d, bool):
            if not isinstance(value, (bool, int)) or value not in (0, 1, True, False):
                raise TypeError
            value = bool(value)
        elif isinstance(d, int):
            if isinstance(value, float) and not value.is_integer():
                raise TypeError
            value = int(value)
        elif isinstance(d, float):
            value = float(value)
            if not math.isfinite(value):
                raise ParameterError(f'{spec.name} must be finite, got {value}')
        elif isinstance(d, str):
            value = str(value)
    except (TypeError, ValueError):
        raise ParameterError(
            f'{spec.name} must be {type(d).__name__}, got {value!r}') from None
    if spec.low is not None and value < spec.low:
        raise ParameterError(f'{spec.name} = {value} is below its minimum {spec.low}')
    if spec.high is not None and value > spec.high:
        raise ParameterError(f'{spec.name} = {value} is above its maximum {spec.high}')
    if spec.choices is not None and value not in spec.choices:
        raise ParameterError(f'{spec.name} = {value!r} is not one of {spec.choices}')
    return value


def build_config(config_type: type[T], params: Mapping[str, Any], *, owner: str = '') -> T:
    """Instantiate a config dataclass from keyword parameters, validating every value."""
    specs = {s.name: s for s in param_specs(config_type)}
    unknown = sorted(set(params) - set(specs))
    if unknown:
        who = f'{owner}: ' if owner else ''
        raise ParameterError(f'{who}unknown parameter(s) {", ".join(unknown)}; '
                             f'known: {", ".join(specs)}')
    values = {k: validate_value(specs[k], v) for k, v in params.items()}
    cfg = config_type(**values)
    check = getattr(cfg, 'check', None)
    if check is not None:
        check()
    return cfg
