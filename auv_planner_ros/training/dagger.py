"""Closed-loop data aggregation (DAgger, Ross, Gordon & Bagnell, AISTATS 2011) for the
ST-Transformer.

Behaviour cloning shows the model only the expert's own states; at run time it is fed its own
trajectory, and its first mistakes take it where it has never been (next to an obstacle the
expert passed at a distance). Here the planners that consult the model are rolled out with the
current weights on the training maps, and every state they visit is labelled with the expert
heading there (:class:`.expert.FieldExpert`: one exact cost-to-go per (map, goal), then O(1)
per state; or the least-collision way within the validity cone, :class:`.cone_expert.ConeExpert`),
so the aggregated data holds the states the learner actually reaches, each with
the way an optimal planner would go on from it. States the expert has no heading for (cut
off from the goal; for the field expert also unsafe cells) are left out.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .dataset import check_training_seed, DatasetSpec, make_expert, map_pairs
from ..core.learning.dataset import concat_samples, encode_states, Samples
from ..core.learning.model import ModelConfig
from ..core.planners import make_planner
from ..core.seabed import generate_seabed

__all__ = ['DaggerSpec', 'dagger_map_samples', 'rollout_states']


@dataclass(frozen=True)
class DaggerSpec:
    rounds: int = 2
    planners: tuple[str, ...] = ('st_transformer',)
    max_steps: int = 4000
    every: int = 2   # label every this many visited states (neighbours differ little)

    def to_dict(self) -> dict:
        return {'rounds': self.rounds, 'planners': list(self.planners),
                'max_steps': self.max_steps, 'every': self.every}


def rollout_states(cfg: ModelConfig, path: np.ndarray, expert: Any,
                   every: int = 1) -> tuple[list, list]:
    """(windows, headings) of the visited states of one rollout that the expert can label."""
    windows, headings = [], []
    for t in range(0, len(path) - 1, max(1, every)):
        p = path[t]
        if not expert.clearance_ok(p):
            continue
        u = expert.heading(p)
        if u is None:
            continue
        windows.append(path[max(0, t - cfg.window + 1):t + 1])
        headings.append(u)
    return windows, headings


def dagger_map_samples(cfg: ModelConfig, spec: DatasetSpec, dagger: DaggerSpec, index: int,
                       weights: str, round_no: int) -> Samples:
    """Round ``round_no``'s samples of training map ``index``: rollouts with ``weights``."""
    seed = spec.seed_base + index
    check_training_seed(seed)
    terrain = generate_seabed(spec.map_size(index), seed)
    rng = np.random.default_rng((spec.seed, seed, round_no))
    planners = [make_planner(name, weights=weights, max_steps=dagger.max_steps)
                for name in dagger.planners]
    parts: list[Samples] = []
    episodes = 0
    for k, (s, g) in enumerate(map_pairs(terrain, spec.pairs_per_map, rng)):
        expert = make_expert(terrain, g, spec)
        if not expert.reachable(s):
            continue
        for planner in planners:
            res = planner.plan(terrain, s, g, seed=int(seed * 100 + k))
            windows, headings = rollout_states(cfg, res.path, expert, dagger.every)
            episodes += 1
            if windows:
                parts.append(encode_states(cfg, terrain.elevation, terrain.tau, windows,
                                           np.asarray(s, float), np.asarray(g, float),
                                           headings, blocked=terrain.unsafe_u8))
    out = concat_samples(parts) if parts else Samples.empty(cfg)
    out.meta = {'episodes': episodes, 'samples': len(out)}
    return out
