"""Planner variants: a registry planner with some options set, named by one label.

A variant is written ``NAME[KEY=VALUE,KEY=VALUE]`` — ``hybrid_apf_st[w2=0]`` is the hybrid
without its learned term, ``st_transformer[untrained=true]`` the paper's untrained model.
Values are read as YAML (``0``, ``0.5``, ``true``, text). The label is canonical (keys in the
order given, values as YAML writes them back), so the same variant always has the same label
in a results file, a table and a model card. A plain registry name is a variant with no
options: its label is the name.

The ablations of issue 13 are one table here (:data:`ABLATIONS`), with the learned-against-
ablation comparisons read off them (:data:`ABLATION_PAIRS`); the benchmark
(``auv-planner bench --planners all,ablations``) and the held-out evaluation
(``auv_planner_ros.training.evaluate``) both take their rows from it.
"""
from __future__ import annotations

from dataclasses import dataclass
import json
from typing import Any, Mapping, Sequence

from .planners import DISPLAY_NAMES, PLANNERS

__all__ = ['PlannerVariant', 'parse_variant', 'variant_label', 'split_names',
           'resolve_variants', 'display_name', 'variant_order', 'ABLATIONS', 'ABLATION_PAIRS',
           'ABLATION_NOTES', 'SELECTIONS', 'params_json']


@dataclass(frozen=True)
class PlannerVariant:
    """A registry planner with options: what one row of a table runs."""
    label: str                   # canonical: 'name' or 'name[k=v,...]'
    planner: str                 # the registry name
    params: tuple[tuple[str, Any], ...] = ()

    @property
    def options(self) -> dict[str, Any]:
        return dict(self.params)

    @property
    def is_plain(self) -> bool:
        return not self.params


def _value_text(v: Any) -> str:
    import yaml
    text = yaml.safe_dump(v, default_flow_style=True).strip()
    return text[:-4].strip() if text.endswith('\n...') or text.endswith(' ...') else text


def variant_label(planner: str, params: Mapping[str, Any] | Sequence[tuple[str, Any]]) -> str:
    """The canonical label of ``planner`` with ``params``."""
    items = list(params.items()) if isinstance(params, Mapping) else list(params)
    if not items:
        return planner
    return planner + '[' + ','.join(f'{k}={_value_text(v)}' for k, v in items) + ']'


def parse_variant(spec: str) -> PlannerVariant:
    """``NAME`` or ``NAME[KEY=VALUE,...]``; the name must be a registry planner."""
    import yaml
    text = spec.strip()
    name, bracket, rest = text.partition('[')
    name = name.strip()
    if name not in PLANNERS:
        raise ValueError(f'unknown planner {name!r} in {spec!r}; known: {", ".join(PLANNERS)}')
    if not bracket:
        return PlannerVariant(name, name)
    if not rest.endswith(']'):
        raise ValueError(f'planner variant {spec!r}: expected NAME[KEY=VALUE,...]')
    items: list[tuple[str, Any]] = []
    for part in rest[:-1].split(','):
        key, eq, value = part.partition('=')
        key = key.strip()
        if not (eq and key):
            raise ValueError(f'planner variant {spec!r}: {part.strip()!r} is not KEY=VALUE')
        if key in dict(items):
            raise ValueError(f'planner variant {spec!r}: {key} given twice')
        items.append((key, yaml.safe_load(value) if value.strip() else ''))
    return PlannerVariant(variant_label(name, items), name, tuple(items))


def split_names(text: str) -> list[str]:
    """A comma list whose items may hold commas inside brackets: ``a,b[x=1,y=2]``."""
    out, depth, cur = [], 0, ''
    for ch in text:
        depth += (ch == '[') - (ch == ']')
        if ch == ',' and depth == 0:
            out.append(cur)
            cur = ''
        else:
            cur += ch
    out.append(cur)
    return [s.strip() for s in out if s.strip()]


# The ablations of the learned planners, in table order: the hybrid as shipped, without its
# model, with the untrained model; the standalone ST-Transformer trained and untrained; the
# non-learned reactive baseline.
ABLATIONS: tuple[str, ...] = (
    'hybrid_apf_st', 'hybrid_apf_st[w2=0]', 'hybrid_apf_st[untrained=true]',
    'st_transformer', 'st_transformer[untrained=true]', 'greedy_heading')

ABLATION_NOTES: dict[str, str] = {
    'hybrid_apf_st': 'the hybrid as shipped (trained model)',
    'hybrid_apf_st[w2=0]': 'the same hybrid without its learned term',
    'hybrid_apf_st[untrained=true]': 'the hybrid with the untrained model',
    'st_transformer': 'the standalone ST-Transformer, trained',
    'st_transformer[untrained=true]': "the standalone ST-Transformer untrained (the paper's "
                                      'configuration)',
    'greedy_heading': 'the non-learned reactive baseline',
}

# (learned, ablation): every claim "the learned configuration is better" is one of these.
ABLATION_PAIRS: tuple[tuple[str, str], ...] = (
    ('hybrid_apf_st', 'hybrid_apf_st[w2=0]'),
    ('hybrid_apf_st', 'hybrid_apf_st[untrained=true]'),
    ('st_transformer', 'greedy_heading'),
    ('st_transformer', 'st_transformer[untrained=true]'))

# Names that stand for several rows in a --planners list.
SELECTIONS: dict[str, tuple[str, ...]] = {'all': tuple(PLANNERS), 'ablations': ABLATIONS}


def resolve_variants(spec: str | Sequence[str] | None) -> list[PlannerVariant]:
    """``all`` / None, ``ablations``, or a comma list / sequence of names and variants,
    duplicates dropped; plain planners in the registry's order, then the variants."""
    if spec is None:
        spec = 'all'
    names = split_names(spec) if isinstance(spec, str) else [str(s) for s in spec]
    if not names:
        raise ValueError('the planner list names nothing')
    labels: list[str] = []
    for n in names:
        labels += list(SELECTIONS.get(n, (n,)))
    found: dict[str, PlannerVariant] = {}
    for label in labels:
        v = parse_variant(label)
        found.setdefault(v.label, v)
    return sorted(found.values(), key=lambda v: variant_order(v.label, list(found)))


def variant_order(label: str, given: Sequence[str] = ()) -> tuple[int, int, str]:
    """Sort key: the registry's planners in table order, then the ablations, then others
    in the order given."""
    if label in PLANNERS:
        return (0, PLANNERS.index(label), '')
    if label in ABLATIONS:
        return (1, ABLATIONS.index(label), '')
    return (2, list(given).index(label) if label in given else len(given), label)


def display_name(label: str) -> str:
    """The table name: the planner's display name, with the variant's options after it."""
    if label in DISPLAY_NAMES:
        return DISPLAY_NAMES[label]
    name, _, rest = label.partition('[')
    return f'{DISPLAY_NAMES.get(name, name)} [{rest}' if rest else label


def params_json(v: PlannerVariant, base: Mapping[str, Any] | None = None) -> str:
    """The JSON of a variant's options over ``base`` (a planner's non-default options)."""
    return json.dumps({**dict(base or {}), **v.options}, sort_keys=True)
