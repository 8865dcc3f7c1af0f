"""What the hybrid's learned term could add at best: oracles in the model's place, by role.

Before training a model for the hybrid, the question is whether *any* learned direction can
improve it under the law. An oracle stands in for the model (the same ``bind`` / ``predict``
interface as :class:`..core.learning.weights.Predictor`) and gives a direction no model could
beat. The directions (aims):

- ``field``: the exact expert the shipped model imitates (:class:`.expert.FieldExpert`, the
  string-pulled descent of the exact cost-to-go, no cone); ``field (gaps closed)`` the same on
  the mask the hybrid's guidance plans on (:class:`FieldAim`, gaps closed as ``nav_gap_close``);
- ``route``: pure pursuit along the ``w2=0`` hybrid's own path of the episode, string-pulled
  (:class:`Pursuit`): the heading the vehicle will want ``look`` cells on, i.e. a perfect
  prediction of the law's own smoothed future; ``optimum`` the same along the exact any-angle
  shortest path (``optimal_any_angle``); ``preview`` the same along where the law alone would
  go from the vehicle's current state (:class:`Preview`: 50 steps of ``w2=0`` simulated at
  every query, aimed at least 80 cells on), the label the hybrid's model is trained on.

Each aim is tried in the roles of ``HybridConfig.learned_role``: ``blend`` (the paper's term of
d_final: the rows without a prefix), ``residual:`` (the law turns its blend onto the aim's
heading as far as w2 allows) and ``carrot:`` (the APF attraction aims along it). All oracle
rows run with ``model_every=1`` and no validity cone (``backward_cos=-1``), so nothing of the
oracle is thrown away; ``--weights`` sets w1/w2/w3 of the oracle rows (the ``w2=0`` row is the
same law whatever w2). :func:`turning_by_cause` splits the total turning of one rollout by what
each step did (a plain blended step, a carrot switch, a shield deflection, a field change,
escape, arrival), which is where a learned term would have to act; it is printed for ``w2=0``
and for the ``--model`` row.

``python -m auv_planner_ros.training.oracle --seeds 1-10 --rows all --weights 0.8/0.7/0.05``
prints every row for the held-out seabeds given (992^2, the five scenarios) with paired 95 %
bootstrap intervals against ``w2=0``; ``--model FILE --set KEY=VALUE`` adds a trained model's
row run with those options.
"""
from __future__ import annotations

import argparse
from collections import Counter
import math
from typing import Any, Sequence

import numpy as np
import yaml

from .expert import FieldExpert
from .turn_bound import parse_seeds
from ..core.ablations import paired_ratio
from ..core.geometry import resample, segment_is_free, shortcut
from ..core.learning.model import ModelConfig
from ..core.metrics import evaluate_path
from ..core.planners import make_planner
from ..core.planners.base import rollout, StepStatus
from ..core.planners.hybrid import HybridConfig, HybridStepper
from ..core.planners.hybrid_shield import unit
from ..core.planners.navigation_field import close_gaps
from ..core.scenarios import scaled_scenario, SCENARIOS
from ..core.seabed import generate_seabed
from ..core.terrain import Terrain

__all__ = ['FieldOracle', 'Pursuit', 'Preview', 'AimOracle', 'FieldAim', 'turning_by_cause',
           'main']


class FieldOracle:
    """The exact expert's direction as the learned term."""

    def __init__(self, terrain: Terrain, goal: np.ndarray, *, look: float = 64.0) -> None:
        self.cfg = ModelConfig()
        self.expert = FieldExpert(terrain, goal, lookahead=look, cone_deg=180.0)

    def bind(self, terrain: Terrain) -> None:
        """Nothing to bind: the expert holds its terrain."""

    def predict(self, window: np.ndarray, start: np.ndarray, goal: np.ndarray) -> np.ndarray:
        p = np.asarray(window[-1], dtype=np.float64)
        d = self.expert.heading(p, cone=False)
        return np.asarray(goal, dtype=np.float64) if d is None else p + 2.0 * d


class Pursuit:
    """Pure pursuit along a reference path: the farthest visible point within ``look`` cells on
    from the vehicle's nearest point of it (searched forward only, so the index only grows)."""

    def __init__(self, terrain: Terrain, reference: np.ndarray, *, look: int = 48) -> None:
        self.ref = resample(shortcut(terrain.unsafe_u8, reference), 1.0)
        self.blocked = terrain.unsafe_u8
        self.look = int(look)
        self.i = 0

    def reset(self) -> None:
        self.i = 0

    def point(self, p: np.ndarray) -> tuple[np.ndarray, bool]:
        """(aim point, whether it is in line of sight)."""
        hi = min(len(self.ref), self.i + 60)
        self.i += int(np.argmin(np.hypot(*(self.ref[self.i:hi] - p).T)))
        for j in range(min(len(self.ref) - 1, self.i + self.look), self.i, -1):
            q = self.ref[j]
            if segment_is_free(self.blocked, p[0], p[1], q[0], q[1]):
                return q, True
        return self.ref[min(self.i + 1, len(self.ref) - 1)], False

    def heading(self, p: np.ndarray) -> np.ndarray | None:
        q, _ = self.point(p)
        return unit(q - p)


class Preview:
    """Pure pursuit along where the law alone (``w2=0``) would take the vehicle from its
    current state: the host stepper's :meth:`~..core.planners.hybrid.HybridStepper.preview`
    of ``steps`` steps, string-pulled, aimed ``look`` cells on (:class:`Pursuit`). Unlike
    :class:`Pursuit` along one rollout's path, the heading depends only on the state, not on
    where an earlier rollout went, so a vehicle off that path is not pulled back to it.
    ``host`` is set once the stepper exists (it holds this aim through its predictor)."""

    def __init__(self, terrain: Terrain, *, steps: int = 50, look: int = 80) -> None:
        self.terrain = terrain
        self.steps = int(steps)
        self.look = int(look)
        self.host: HybridStepper | None = None

    def reset(self) -> None:
        """Nothing to reset: the preview starts from the host's state at every query."""

    def heading(self, p: np.ndarray) -> np.ndarray | None:
        assert self.host is not None, 'Preview.host: the stepper whose law is previewed'
        future = self.host.preview(self.steps, w2=0.0)
        if len(future) < 2:
            return None
        return Pursuit(self.terrain, future, look=self.look).heading(p)


class FieldAim:
    """The exact expert's heading (no cone) as an aim, on the mask the hybrid's guidance
    plans on: gaps of up to ``2 * gap_width`` cells closed (:func:`close_gaps`), so that it
    passes the obstacles on the sides the hybrid does (none where that field has no heading).
    """

    def __init__(self, terrain: Terrain, goal: np.ndarray, *, gap_width: int = 2,
                 look: float = 64.0) -> None:
        t = terrain
        if gap_width > 0:
            closed = close_gaps(terrain.unsafe, gap_width)
            r, c = terrain.nearest_cell(goal)
            closed[max(0, r - 2):r + 3, max(0, c - 2):c + 3] = \
                terrain.unsafe[max(0, r - 2):r + 3, max(0, c - 2):c + 3]
            t = Terrain.from_occupancy(closed)
        self.expert = FieldExpert(t, goal, lookahead=look, cone_deg=180.0)

    def reset(self) -> None:
        """Nothing to reset: the field holds no episode state."""

    def heading(self, p: np.ndarray) -> np.ndarray | None:
        if not self.expert.clearance_ok(p):
            return None
        return self.expert.heading(p, cone=False)


class AimOracle:
    """The heading of an aim (:class:`Pursuit`, :class:`FieldAim`) as the learned term; where
    the aim has none, an invalid prediction (the law's fallback)."""

    def __init__(self, aim: Pursuit | FieldAim | Preview) -> None:
        self.cfg = ModelConfig()
        self.aim = aim

    def bind(self, terrain: Terrain) -> None:
        self.aim.reset()

    def predict(self, window: np.ndarray, start: np.ndarray, goal: np.ndarray) -> np.ndarray:
        p = np.asarray(window[-1], dtype=np.float64)
        h = self.aim.heading(p)
        return p.copy() if h is None else p + 2.0 * h


def _step_cause(law: Any, before: tuple, forces: dict, prev_carrot: np.ndarray | None) -> str:
    shield_turns, version, fine = before
    if law.nav.version != version or law.nav.using_fine != fine:
        return 'field change'
    if 'f_att' not in forces:
        return 'arrival' if set(forces) == {'d_goal'} else (
            'escape' if 'carrot' in forces else 'recovery')
    if law.shield_turns > shield_turns:
        return 'shield deflection'
    carrot = forces.get('carrot')
    if carrot is not None and prev_carrot is not None and \
            math.hypot(*(np.asarray(carrot) - prev_carrot)) > 3.0:
        return 'carrot switch'
    return 'blended step'


def turning_by_cause(terrain: Terrain, start: Sequence[float], goal: Sequence[float], *,
                     config: HybridConfig, predictor: Any = None,
                     max_steps: int = 20000) -> Counter:
    """Absolute heading change (rad) at each step of a shielded rollout, summed by the cause
    of the step that made it."""
    st = HybridStepper(config, predictor)
    st.reset(terrain, start, goal, seed=0)
    pts = [np.asarray(start, dtype=np.float64)]
    causes: list[str] = []
    prev_carrot = None
    for _ in range(max_steps):
        law = st.law
        before = (law.shield_turns, law.nav.version, law.nav.using_fine)
        out = st.step()
        forces = st.last_forces
        causes.append(_step_cause(law, before, forces, prev_carrot))
        if forces.get('carrot') is not None:
            prev_carrot = np.asarray(forces['carrot'], dtype=np.float64).copy()
        pts.append(out.position.copy())
        if out.status is not StepStatus.RUNNING:
            break
    d = np.diff(np.array(pts), axis=0)
    h = np.arctan2(d[:, 1], d[:, 0])
    dh = np.abs((np.diff(h) + math.pi) % (2.0 * math.pi) - math.pi)
    total: Counter = Counter()
    for j, turn in enumerate(dh):
        total[causes[j + 1]] += float(turn)
    return total


ROWS = ('shipped model', 'field oracle', 'route oracle', 'residual: route oracle',
        'residual: optimum', 'residual: field (gaps closed)', 'carrot: field oracle',
        'carrot: field (gaps closed)', 'carrot: route oracle', 'carrot: optimum',
        'residual: preview', 'model (weights option)')


def preview_stepper(config: HybridConfig, terrain: Terrain, *, steps: int = 50,
                    look: int = 80, inner: Any = None, record: Any = None) -> HybridStepper:
    """A hybrid stepper whose learned term is the :class:`Preview` oracle of its own law
    (``record``: a :class:`.hybrid_model.RecordingPredictor`-like class given the aim and
    ``inner``, to record the oracle's labels while ``inner`` drives)."""
    aim = Preview(terrain, steps=steps, look=look)
    pred = AimOracle(aim) if record is None else record(aim, inner)
    stepper = HybridStepper(config, pred)
    aim.host = stepper
    return stepper


def _episode_runs(t: Terrain, start: np.ndarray, goal: np.ndarray, seed: int, names: Sequence[str],
                  look: int, weights: tuple[float, float, float], law: dict[str, Any],
                  own: np.ndarray, model: str) -> dict[str, np.ndarray]:
    """One episode's path per oracle row in ``names`` (see :data:`ROWS`)."""
    w1, w2, w3 = weights
    oracle = {**law, 'w1': w1, 'w2': w2, 'w3': w3, 'model_every': 1, 'backward_cos': -1.0}
    cfg = {role: HybridConfig(**{**oracle, 'learned_role': role})
           for role in ('blend', 'residual', 'carrot')}
    optimum = None
    if any('optimum' in n for n in names):
        optimum = make_planner('optimal_any_angle').plan(t, start, goal, seed=seed).path

    def aims(kind: str) -> Any:
        if kind == 'route':
            return AimOracle(Pursuit(t, own, look=look))
        if kind == 'optimum':
            return AimOracle(Pursuit(t, optimum, look=look))
        if kind == 'closed':
            return AimOracle(FieldAim(t, goal))
        return FieldOracle(t, goal)

    makers = {
        'shipped model': lambda: HybridStepper(HybridConfig(**law)),
        'field oracle': lambda: HybridStepper(cfg['blend'], aims('field')),
        'route oracle': lambda: HybridStepper(cfg['blend'], aims('route')),
        'residual: route oracle': lambda: HybridStepper(cfg['residual'], aims('route')),
        'residual: optimum': lambda: HybridStepper(cfg['residual'], aims('optimum')),
        'residual: field (gaps closed)': lambda: HybridStepper(cfg['residual'], aims('closed')),
        'carrot: field oracle': lambda: HybridStepper(cfg['carrot'], aims('field')),
        'carrot: field (gaps closed)': lambda: HybridStepper(cfg['carrot'], aims('closed')),
        'carrot: route oracle': lambda: HybridStepper(cfg['carrot'], aims('route')),
        'carrot: optimum': lambda: HybridStepper(cfg['carrot'], aims('optimum')),
        'residual: preview': lambda: preview_stepper(cfg['residual'], t, look=max(look, 80)),
        'model (weights option)': lambda: HybridStepper(HybridConfig(**{**law, 'weights': model})),
    }
    return {name: rollout(makers[name](), t, start, goal, seed=seed, max_steps=20000)[0]
            for name in names}


def _rows(seeds: Sequence[int], look: int, weights: tuple[float, float, float],
          law: dict[str, Any], names: Sequence[str],
          model: str = '') -> tuple[dict[str, list], dict[str, Counter]]:
    rows: dict[str, list] = {}
    causes: dict[str, Counter] = {'w2=0': Counter()}
    if model and 'model (weights option)' in names:
        causes['model (weights option)'] = Counter()
    base = HybridConfig(**{**law, 'w2': 0.0})
    for seed in seeds:
        t = generate_seabed(992, seed)
        for sc in SCENARIOS.values():
            s = scaled_scenario(sc, t.shape)
            start, goal = np.array(s.start, float), np.array(s.goal, float)
            own = rollout(HybridStepper(base), t, start, goal, seed=seed, max_steps=20000)[0]
            causes['w2=0'].update(turning_by_cause(t, start, goal, config=base))
            if 'model (weights option)' in causes:
                causes['model (weights option)'].update(turning_by_cause(
                    t, start, goal, config=HybridConfig(**{**law, 'weights': model})))
            runs = {'w2=0': own, **_episode_runs(t, start, goal, seed, names, look, weights,
                                                 law, own, model)}
            for name, path in runs.items():
                m = evaluate_path(t, path, goal, start=start)
                rows.setdefault(name, []).append((m.length, m.turning, m.max_turn,
                                                  m.collision_rate, float(m.success)))
    return rows, causes


def _ratio(a: np.ndarray, b: np.ndarray) -> str:
    r = paired_ratio(a, b)
    return f'{r["ratio"]:.3f} ({r["ci95"][0]:.3f}-{r["ci95"][1]:.3f})'


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--seeds', default='1,2,3', help='held-out seabeds: 1-10 or 1,2,3')
    ap.add_argument('--look', type=int, default=48, help="route oracle's look-ahead, cells")
    ap.add_argument('--weights', default='0.8/0.15/0.05',
                    help='w1/w2/w3 of the oracle rows (default: the shipped weights)')
    ap.add_argument('--rows', default='shipped model,field oracle,route oracle',
                    help=f'comma list of rows beside w2=0, from: {", ".join(ROWS)}; or all')
    ap.add_argument('--set', action='append', default=[], metavar='KEY=VALUE',
                    help='a hybrid option for every row, e.g. nav_gap_close=0 (repeatable)')
    ap.add_argument('--model', default='',
                    help="weights file of the row 'model (weights option)', run with the "
                         '--set options (e.g. learned_role=residual, w2=0.7)')
    args = ap.parse_args(argv)
    seeds = parse_seeds(args.seeds)
    names = list(ROWS) if args.rows == 'all' else [n.strip() for n in args.rows.split(',')]
    unknown = sorted(set(names) - set(ROWS))
    if unknown:
        ap.error(f'unknown row(s) {unknown}; expected some of {list(ROWS)}')
    w1, w2, w3 = (float(w) for w in args.weights.split('/'))
    law = {k: yaml.safe_load(v) for k, v in (kv.split('=', 1) for kv in args.set)}
    rows, causes = _rows(seeds, args.look, (w1, w2, w3), law, names, args.model)
    base = np.array(rows['w2=0'])
    print(f'{len(base)} episodes (seabeds {args.seeds} at 992^2 x 5 scenarios); ratios are '
          'paired against w2=0 (mean over episodes, 95 % bootstrap interval)')
    print(f'oracle rows at w = {args.weights}' + (f', every row with {law}' if law else ''))
    print('| learned term | length x | turning (rad) | turning x | max turn | collisions | '
          'success |')
    print('|---|---:|---:|---:|---:|---:|---:|')
    for name, v in rows.items():
        a = np.array(v)
        print(f'| {name} | {_ratio(a[:, 0], base[:, 0])} | {a[:, 1].mean():.2f} | '
              f'{_ratio(a[:, 1], base[:, 1])} | {a[:, 2].max():.2f} | '
              f'{a[:, 3].max():.3f} | {a[:, 4].mean():.0%} |')
    n = len(base)
    for name, c in causes.items():
        print(f'{name} turning by cause (rad per episode): ' + ', '.join(
            f'{k} {v / n:.2f}' for k, v in c.most_common()))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
