"""A quick held-out loop for the standalone ST-Transformer: candidates and oracles against
``greedy_heading``, paired by episode.

Before a full training run (and the 50-seabed ``auv-planner evaluate``), the question is how far
the standalone planner can get at all under its method -- the 60-degree validity cone and the
paper's unchecked fallback to the goal direction -- and whether a cheap pilot model is on the
way there. Each row drives the standalone stepper (:class:`..core.planners.st_transformer.
STTransformerStepper`, the same validity test, unsafe-step test and fallback) with a different
source of predictions:

- ``greedy``: the non-learned ``greedy_heading`` rule (the baseline every ratio is against);
- ``untrained``: the untrained model (the paper's row, nearly always the fallback);
- ``model:FILE``: a trained weights file (e.g. a pilot's);
- ``oracle:cone``: the cone expert (:class:`.cone_expert.ConeExpert`, the least-collision way
  the cone allows toward the goal, its heading ``horizon`` moves ahead limited to 55 degrees) in
  the model's place: what a model that learned that expert perfectly would get;
- ``oracle:cone-pull[-N]``: the same way, string-pulled (``ConeExpert(pull=N)``, default 32
  cells): the farthest of its next N cells the vehicle sees within the cone;
- ``oracle:field``: the field expert the shipped model imitates (:class:`.expert.FieldExpert`,
  the string-pulled exact cost-to-go, limited to 55 degrees);
- ``oracle:field-local[-R]``: the field expert knowing only the unsafe cells within ``R``
  cells (default 112, the reach of the model's widest patch) of where it last looked, open
  water beyond (:class:`.expert.LocalFieldExpert`): what an expert with the model's view gets;
- ``oracle:combined``: the field expert where the cone allows its heading, else the cone
  expert's way, string-pulled (:class:`.cone_expert.CombinedExpert`);
- ``oracle:field-mM``, ``oracle:combined-mM``: the same with the field expert kept ``M`` cells
  off unsafe terrain where it can (``FieldExpert(margin=M)``, the labels of ``auv-planner train
  --margin M``).

Any row but ``greedy`` takes standalone-stepper options after ``@``, separated by ``;``:
``model:FILE@search_deg=10`` runs the model with the safe-heading search before the fallback
(:class:`..core.planners.st_transformer.STTransformerConfig`), ``untrained@search_deg=10`` is
the greedy rule itself (the untrained model's predictions are refused, and the search then
starts at the goal direction).

Episodes are the held-out protocol's (``generate_seabed(992, seed)``, the five scenarios placed
as the benchmark places them); metrics are :func:`..core.metrics.evaluate_path`'s.
``python -m auv_planner_ros.training.st_pilot --seeds 1-10 --rows greedy,oracle:cone,model:W``
prints mean collision rate, collision-free episodes and the paired ratio to ``greedy`` (95 %
bootstrap interval over episodes).
"""
from __future__ import annotations

import argparse
from dataclasses import fields
import json
from typing import Any, Mapping, Sequence

import numpy as np

from .cone_expert import CombinedExpert, ConeExpert, ExpertOracle
from .expert import FieldExpert, LocalFieldExpert
from .turn_bound import parse_seeds
from ..core.ablations import paired_ratio
from ..core.bench import place_scenarios
from ..core.metrics import evaluate_path
from ..core.planners import make_planner
from ..core.planners.base import rollout
from ..core.planners.st_transformer import STTransformerConfig, STTransformerStepper
from ..core.scenarios import SCENARIOS
from ..core.seabed import generate_seabed
from ..core.terrain import Terrain

__all__ = ['pilot_rows', 'print_rows', 'main']


def _oracle(kind: str, terrain: Terrain, goal: np.ndarray, horizon: int) -> ExpertOracle:
    kind, _, m = kind.partition('-m')
    margin = float(m) if m else 0.0
    if kind == 'cone':
        return ExpertOracle(ConeExpert(terrain, goal, horizon=horizon))
    if kind.startswith('cone-pull'):
        pull = int(kind.split('-')[2]) if kind.count('-') == 2 else 32
        return ExpertOracle(ConeExpert(terrain, goal, horizon=horizon, pull=pull))
    if kind == 'field':
        return ExpertOracle(FieldExpert(terrain, goal, margin=margin))
    if kind.startswith('field-local'):
        radius = int(kind.split('-')[2]) if kind.count('-') == 2 else 112
        return ExpertOracle(LocalFieldExpert(terrain, goal, radius=radius))
    if kind == 'combined':
        return ExpertOracle(CombinedExpert(terrain, goal, margin=margin))
    raise ValueError(f"unknown oracle {kind!r} (expected 'cone' or 'field')")


def _options(row: str) -> tuple[str, dict[str, float]]:
    """``ROW@key=value;key=value``: the row and its standalone-stepper options."""
    row, _, opts = row.partition('@')
    names = {f.name for f in fields(STTransformerConfig)}
    out: dict[str, float] = {}
    for kv in filter(None, opts.split(';')):
        k, _, v = (x.strip() for x in kv.partition('='))
        if k not in names or not v:
            raise ValueError(f'{row}: {kv!r} is no standalone-stepper option=value '
                             f'(options: {", ".join(sorted(names))})')
        out[k] = int(v) if v.lstrip('-').isdigit() else float(v)
    return row, out


def _planner(row: str) -> Any:
    row, opts = _options(row)
    if row == 'greedy':
        if opts:
            raise ValueError('greedy takes no stepper options (it is the baseline)')
        return make_planner('greedy_heading')
    if row == 'untrained':
        return make_planner('st_transformer', untrained=True, **opts)
    if row.startswith('model:'):
        return make_planner('st_transformer', weights=row[len('model:'):], **opts)
    if row.startswith('oracle:'):
        return None
    raise ValueError(f'unknown row {row!r} (greedy, untrained, model:FILE, oracle:cone, '
                     'oracle:field)')


def pilot_rows(seeds: Sequence[int], rows: Sequence[str], *, size: int = 992,
               horizon: int = 8, predictors: Mapping[str, Any] | None = None
               ) -> dict[str, list[tuple[float, float, float]]]:
    """Per row, per episode (seabed-major, scenario order): (collision rate, success,
    length). ``predictors`` maps further row names (``NAME[@options]``) to objects with the
    predictor's interface, each driving the standalone stepper as an oracle does."""
    predictors = dict(predictors or {})
    planners = {row: (None if _options(row)[0] in predictors else _planner(row))
                for row in rows}
    out: dict[str, list[tuple[float, float, float]]] = {row: [] for row in rows}
    for seed in seeds:
        terrain = generate_seabed(size, seed)
        for sc in place_scenarios(terrain, list(SCENARIOS))[0]:
            start = np.array(sc.start, dtype=np.float64)
            goal = np.array(sc.goal, dtype=np.float64)
            for row, planner in planners.items():
                if planner is None:
                    name, opts = _options(row)
                    source = predictors[name] if name in predictors else _oracle(
                        name.split(':', 1)[1], terrain, goal, horizon)
                    stepper = STTransformerStepper(STTransformerConfig(**opts), source)
                    path = rollout(stepper, terrain, start, goal, seed=0,
                                   max_steps=STTransformerConfig().max_steps)[0]
                else:
                    path = planner.plan(terrain, start, goal, seed=0).path
                m = evaluate_path(terrain, path, goal, start=start)
                out[row].append((m.collision_rate, float(m.success), m.length))
    return out


def print_rows(res: Mapping[str, list[tuple[float, float, float]]], where: str) -> None:
    """The Markdown table of :func:`pilot_rows`' results, every row paired with greedy's."""
    base = np.array(res['greedy'])
    print(f'{len(base)} episodes ({where} x 5 scenarios); '
          'ratios paired against greedy (mean over episodes, 95 % bootstrap interval)')
    print('| row | mean collision rate | collision rate x greedy | collision-free | '
          'success | mean length |')
    print('|---|---:|---:|---:|---:|---:|')
    for row, v in res.items():
        a = np.array(v)
        r = paired_ratio(a[:, 0], base[:, 0])
        print(f"| {row} | {a[:, 0].mean():.3f} | {r['ratio']:.3f} ({r['ci95'][0]:.3f}-"
              f"{r['ci95'][1]:.3f}) | {int((a[:, 0] == 0).sum())}/{len(a)} | "
              f'{a[:, 1].mean():.0%} | {a[:, 2].mean():.1f} |')


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--seeds', default='1-10', help='held-out seabeds: 1-10 or 1,2,3')
    ap.add_argument('--size', type=int, default=992, help='seabed size (default 992)')
    ap.add_argument('--rows', default='greedy,oracle:cone,oracle:field',
                    help='comma list: greedy, untrained, model:FILE, oracle:cone, oracle:field; '
                         'stepper options after @, e.g. model:FILE@search_deg=10')
    ap.add_argument('--horizon', type=int, default=8,
                    help="cone oracle's aim, in moves ahead (default 8)")
    ap.add_argument('--json', default='', help='also write the per-episode values here')
    args = ap.parse_args(argv)
    rows = [r.strip() for r in args.rows.split(',') if r.strip()]
    if 'greedy' not in rows:
        rows.insert(0, 'greedy')
    try:
        for row in rows:
            _planner(row)
        res = pilot_rows(parse_seeds(args.seeds), rows, size=args.size, horizon=args.horizon)
    except ValueError as e:
        ap.error(str(e))
    print_rows(res, f'seabeds {args.seeds} at {args.size}^2')
    if args.json:
        with open(args.json, 'w') as f:
            json.dump(res, f)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
