"""Where a trained standalone ST-Transformer loses to a perfect imitation, and why.

Two measurements behind the model card's account of the gap between the trained models and
the oracles of :mod:`.st_pilot`:

- **Entries** (held-out seabeds, the real stepper): every step where the model's predicted step
  fails the unsafe-step test while the goal direction's step is unsafe too, so the paper's
  unchecked fallback enters the obstacle. For each: whether the combined expert's own step
  (:class:`.cone_expert.CombinedExpert`) would have been free there (if not, the state was
  already lost), and the angles of the model's and the expert's headings to the goal
  direction (does the model turn too little, or to the wrong side?).
- **Fit** (training-style samples of the field expert on chosen training maps): the slope and
  correlation of the predicted against the labelled heading angle, and the quantiles of the
  absolute error, on maps the model was trained on and on maps it never saw (seeds 10000 + i).

``python -m auv_planner_ros.training.st_diagnosis --weights FILE --seeds 1-2 --fit-maps 0,1,2
--unseen-maps 50,51,52`` prints both.
"""
from __future__ import annotations

import argparse
import math
from typing import Sequence

import numpy as np

from .cone_expert import CombinedExpert
from .dataset import DatasetSpec, expert_samples
from .turn_bound import parse_seeds
from ..core.bench import place_scenarios
from ..core.geometry import point_is_free, segment_is_free
from ..core.learning.weights import predictor_for
from ..core.planners.base import rollout
from ..core.planners.st_transformer import STTransformerConfig, STTransformerStepper
from ..core.scenarios import SCENARIOS
from ..core.seabed import generate_seabed

__all__ = ['entries', 'heading_fit', 'main']


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    """Signed angle (degrees) from ``a`` to ``b``."""
    return math.degrees(math.atan2(a[0] * b[1] - a[1] * b[0], float(a @ b)))


class _Watch:
    """The model as the stepper's predictor, noting every entry (see the module docstring)."""

    def __init__(self, inner, expert: CombinedExpert, step: float) -> None:
        self.inner, self.cfg, self.expert, self.step = inner, inner.cfg, expert, step
        self.rows: list[tuple[float, float, bool]] = []

    def bind(self, terrain) -> None:
        self.inner.bind(terrain)
        self.blocked = terrain.unsafe_u8

    def _free(self, p: np.ndarray, u: np.ndarray) -> bool:
        q = p + self.step * u
        return bool(segment_is_free(self.blocked, p[0], p[1], q[0], q[1]))

    def predict(self, window, start, goal) -> np.ndarray:
        p_hat = np.asarray(self.inner.predict(window, start, goal), dtype=np.float64)
        p = np.asarray(window[-1], dtype=np.float64)
        d, g = p_hat - p, goal - p
        if point_is_free(self.blocked, p[0], p[1]) and math.hypot(*d) > 0 and \
                math.hypot(*g) > self.step:
            d, g = d / math.hypot(*d), g / math.hypot(*g)
            if not self._free(p, d) and not self._free(p, g):
                e = self.expert.heading(p)
                if e is not None:
                    self.rows.append((_angle(g, d), _angle(g, e), self._free(p, e)))
        return p_hat


def entries(weights: str, seeds: Sequence[int], *, size: int = 992) -> np.ndarray:
    """(model angle to goal, expert angle to goal, expert step free) per entry."""
    cfg = STTransformerConfig(weights=weights)
    model = predictor_for(cfg)
    rows: list[tuple[float, float, bool]] = []
    for seed in seeds:
        terrain = generate_seabed(size, seed)
        for sc in place_scenarios(terrain, list(SCENARIOS))[0]:
            goal = np.array(sc.goal, dtype=np.float64)
            watch = _Watch(model, CombinedExpert(terrain, goal), float(cfg.eta))
            rollout(STTransformerStepper(cfg, watch), terrain,
                    np.array(sc.start, dtype=np.float64), goal, seed=0,
                    max_steps=cfg.max_steps)
            rows += watch.rows
    return np.array(rows, dtype=np.float64).reshape(-1, 3)


def heading_fit(weights: str, maps: Sequence[int]) -> dict[str, float]:
    """Predicted against labelled heading angle on the field expert's samples of ``maps``
    (``weights`` '' = the shipped model)."""
    import torch

    from ..core.learning.weights import load_model

    model = load_model(weights or None).eval()
    spec = DatasetSpec(n_maps=max(maps) + 1)
    s = expert_samples(model.cfg, spec, maps)
    with torch.no_grad():
        pred = model(*(torch.from_numpy(x) for x in (s.traj, s.ctx, s.patch))).numpy()
    a = np.degrees(np.arctan2(s.target[:, 1], s.target[:, 0]))
    b = np.degrees(np.arctan2(pred[:, 1], pred[:, 0]))
    q = np.quantile(np.abs(b - a), [0.5, 0.9])
    return {'samples': float(len(a)), 'slope': float(np.polyfit(a, b, 1)[0]),
            'corr': float(np.corrcoef(a, b)[0, 1]), 'err_median_deg': float(q[0]),
            'err_p90_deg': float(q[1])}


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--weights', default='', help='weights file (default: the shipped model)')
    ap.add_argument('--seeds', default='1-2', help='held-out seabeds for the entries')
    ap.add_argument('--fit-maps', default='0,1,2', help='training map indices the model saw')
    ap.add_argument('--unseen-maps', default='50,51,52',
                    help='training map indices the model never saw (beyond its --maps)')
    args = ap.parse_args(argv)
    try:
        seeds = parse_seeds(args.seeds)
        groups = {'seen': parse_seeds(args.fit_maps), 'unseen': parse_seeds(args.unseen_maps)}
    except ValueError as e:
        ap.error(str(e))
    r = entries(args.weights, seeds)
    episodes = 5 * len(seeds)
    print(f'entries: {len(r)} in {episodes} episodes ({len(r) / episodes:.1f} per episode)')
    if len(r):
        print(f'  the expert\'s own step free at {r[:, 2].mean():.0%} of them; |angle to goal| '
              f'median: model {np.median(np.abs(r[:, 0])):.1f} deg, expert '
              f'{np.median(np.abs(r[:, 1])):.1f} deg; same side as the expert '
              f'{(np.sign(r[:, 0]) == np.sign(r[:, 1])).mean():.0%}')
    for name, maps in groups.items():
        if maps:
            f = heading_fit(args.weights, maps)
            print(f"fit on {name} maps {list(maps)}: slope {f['slope']:.3f}, corr "
                  f"{f['corr']:.3f}, |error| median {f['err_median_deg']:.1f} deg, 90 % "
                  f"{f['err_p90_deg']:.1f} deg ({int(f['samples'])} samples)")
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
