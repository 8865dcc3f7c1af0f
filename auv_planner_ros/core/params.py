"""Declarative, validated parameters shared by planners and the nodes that wrap them.

A planner's options are a frozen dataclass whose fields are made with :func:`param`; each
carries a description and an optional closed range. The ROS nodes turn these same fields into
declared parameters with descriptors, so a constant is documented and range-checked once.

A config may nest option groups (:func:`options`: a field holding another such dataclass, e.g.
one decoder's options). A group's fields stay flat public parameters of the config -- the
names users pass to ``make_planner`` and set as ROS parameters do not change -- while the code
reads them from the group object, so each part of a planner sees only its own options.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any, Mapping, TypeVar

from .errors import ParameterError

__all__ = ['param', 'options', 'ParamSpec', 'param_specs', 'build_config', 'validate_value']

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


def options(group: type) -> Any:
    """A dataclass field holding a nested option group (a dataclass of :func:`param` fields)."""
    return dataclasses.field(default_factory=group, metadata={'group': group})


def param_specs(config_type: type) -> list[ParamSpec]:
    """The specs of every field of a config dataclass, in declaration order; the fields of a
    nested option group take the group's place, under their own (flat) names."""
    specs: list[ParamSpec] = []
    for f in dataclasses.fields(config_type):
        group = f.metadata.get('group')
        if group is not None:
            specs.extend(param_specs(group))
            continue
        if f.default is not dataclasses.MISSING:
            default = f.default
        elif f.default_factory is not dataclasses.MISSING:  # type: ignore[misc]
            default = f.default_factory()  # type: ignore[misc]
        else:
            default = None
        md = f.metadata
        specs.append(ParamSpec(f.name, default, md.get('description', ''), md.get('low'),
                               md.get('high'), md.get('choices')))
    names = [s.name for s in specs]
    if len(set(names)) != len(names):
        raise TypeError(f'{config_type.__name__}: a parameter name is declared twice')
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
    return _instantiate(config_type, values)


def _instantiate(config_type: type[T], values: Mapping[str, Any]) -> T:
    """The config with each nested group built from its own share of the flat values."""
    kwargs = {}
    for f in dataclasses.fields(config_type):
        group = f.metadata.get('group')
        if group is not None:
            kwargs[f.name] = _instantiate(group, values)
        elif f.name in values:
            kwargs[f.name] = values[f.name]
    cfg = config_type(**kwargs)
    check = getattr(cfg, 'check', None)
    if check is not None:
        check()
    return cfg
