"""Where the hybrid's own model disagrees with the oracle it imitates, on the states it visits.

The residual hybrid (``RESIDUAL_OPTIONS``) is rolled out with a trained model; every query is
also labelled with the oracle's heading there (:class:`.oracle.Pursuit` along the ``w2=0``
hybrid's own path of the episode, string-pulled, 48 cells on: the model's training label).
Per scenario the command prints how far the model's heading is from that label, and, for the
queries where it is more than ``--big`` rad off, how far the carrot is, how far the carrot's
direction is from the label (an error the carrot alone would make too) and how far the vehicle
is from the ``w2=0`` path (an off-route state the label pulls back from).

``python -m auv_planner_ros.training.hybrid_diagnosis --weights FILE --seeds 0`` (seed 0 is the
default seabed; 992^2, the five scenarios).
"""
from __future__ import annotations

import argparse
import math
from typing import Sequence

import numpy as np
from scipy.spatial import cKDTree

from .hybrid_model import RecordingPredictor, RESIDUAL_OPTIONS
from .oracle import Pursuit
from .turn_bound import parse_seeds
from ..core.geometry import resample
from ..core.learning.weights import make_predictor
from ..core.planners.base import rollout
from ..core.planners.hybrid import HybridConfig, HybridStepper
from ..core.scenarios import scaled_scenario, SCENARIOS
from ..core.seabed import generate_seabed

__all__ = ['episode_disagreement', 'main']


def _angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Absolute angle (rad) between the rows of ``a`` and ``b``."""
    d = np.arctan2(a[:, 1], a[:, 0]) - np.arctan2(b[:, 1], b[:, 0])
    return np.abs((d + math.pi) % (2.0 * math.pi) - math.pi)


class _Recorder(RecordingPredictor):
    """Also keeps, per recorded query, the position and the model's heading."""

    def __init__(self, *args: object, **kwargs: object) -> None:
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]
        self.positions: list[np.ndarray] = []
        self.headings: list[np.ndarray] = []

    def predict(self, window: np.ndarray, first: np.ndarray, goal: np.ndarray) -> np.ndarray:
        n = len(self.labels)
        out = super().predict(window, first, goal)
        if len(self.labels) > n:
            p = np.array(window[-1], dtype=np.float64)
            self.positions.append(p)
            self.headings.append(out - p)
        return out


def episode_disagreement(seed: int, scenario: str, weights: str) -> dict[str, np.ndarray]:
    """Per query of one residual rollout: ``error`` (model vs label, rad), ``carrot_error``
    (carrot direction vs label), ``carrot_distance`` and ``off_route`` (cells from the
    ``w2=0`` path)."""
    t = generate_seabed(992, seed)
    s = scaled_scenario(SCENARIOS[scenario], t.shape)
    start, goal = np.array(s.start, float), np.array(s.goal, float)
    own = rollout(HybridStepper(HybridConfig(w2=0.0)), t, start, goal, seed=seed,
                  max_steps=20000)[0]
    model = make_predictor(weights=weights)
    rec = _Recorder(model.cfg, Pursuit(t, own, look=48), model)
    law = HybridConfig(**{**RESIDUAL_OPTIONS, 'weights': weights})
    rollout(HybridStepper(law, rec), t, start, goal, seed=seed, max_steps=20000)
    p, labels = np.array(rec.positions), np.array(rec.labels)
    carrots = np.array(rec.carrots)
    return {'error': _angle(np.array(rec.headings), labels),
            'carrot_error': _angle(carrots - p, labels),
            'carrot_distance': np.hypot(*(carrots - p).T),
            'off_route': cKDTree(resample(own, 1.0)).query(p)[0]}


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--weights', required=True, help="the hybrid's own weights file")
    ap.add_argument('--seeds', default='0', help='seabeds (992^2): 0 or 20001-20004')
    ap.add_argument('--big', type=float, default=0.3, help='a large disagreement, rad')
    args = ap.parse_args(argv)
    print('| seabed | scenario | queries | error median | share > big | carrot distance '
          '(big / all) | carrot vs label (big / all) | off the w2=0 path (big / all) |')
    print('|---:|---|---:|---:|---:|---:|---:|---:|')
    for seed in parse_seeds(args.seeds):
        for name in SCENARIOS:
            d = episode_disagreement(seed, name, args.weights)
            big = d['error'] > args.big

            def med(key: str) -> str:
                v = d[key]
                return (f'{np.median(v[big]):.2f} / ' if big.any() else '- / ') + \
                    f'{np.median(v):.2f}'
            print(f'| {seed} | {name} | {len(big)} | {np.median(d["error"]):.3f} | '
                  f'{big.mean():.2f} | {med("carrot_distance")} | {med("carrot_error")} | '
                  f'{med("off_route")} |')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
