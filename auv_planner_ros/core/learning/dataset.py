"""Training samples of the ST-Transformer: model inputs and targets, from labelled states.

A *state* is what the planner has when it asks the model: the recent trajectory (oldest first,
last = current position), the episode's start and goal, on one terrain. Its *label* is the
expert's heading there (a world unit vector); the target is the next waypoint ``step`` cells
along it, in the model's normalised goal-aligned coordinates (:func:`.model.encode_inputs`), so
training and inference see identical features. Where the states and labels come from (expert
paths, closed-loop rollouts) is the planner-facing side, :mod:`auv_planner_ros.training`; this
module imports nothing from the planners.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from .model import encode_inputs, ModelConfig, patch_offsets

__all__ = ['Samples', 'encode_states', 'concat_samples']


@dataclass
class Samples:
    """Model inputs and normalised targets, float32; ``meta`` counts what went in."""
    traj: np.ndarray
    ctx: np.ndarray
    patch: np.ndarray
    target: np.ndarray
    meta: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.target)

    @classmethod
    def empty(cls, cfg: ModelConfig) -> 'Samples':
        ch, side = (cfg.channels, cfg.patch) if cfg.use_terrain else (1, 1)
        return cls(np.zeros((0, cfg.window, 2), np.float32), np.zeros((0, 6), np.float32),
                   np.zeros((0, ch, side, side), np.float32), np.zeros((0, 2), np.float32))

    def split(self, frac: float, seed: int) -> tuple['Samples', 'Samples']:
        """(train, validation), shuffled with ``seed``."""
        idx = np.random.default_rng(seed).permutation(len(self))
        k = int(round(len(self) * (1.0 - frac)))
        return self.take(idx[:k]), self.take(idx[k:])

    def take(self, idx: np.ndarray) -> 'Samples':
        return Samples(self.traj[idx], self.ctx[idx], self.patch[idx], self.target[idx],
                       self.meta)

    def arrays(self) -> dict[str, np.ndarray]:
        return {'traj': self.traj, 'ctx': self.ctx, 'patch': self.patch, 'target': self.target}


def concat_samples(parts: Sequence[Samples], meta: dict | None = None) -> Samples:
    """One sample set from several, in the given order (deterministic aggregation)."""
    parts = [p for p in parts if len(p)]
    if not parts:
        raise ValueError('no samples to concatenate')
    cat = {k: np.concatenate([p.arrays()[k] for p in parts]) for k in parts[0].arrays()}
    return Samples(**cat, meta=dict(meta or {}))


def encode_states(cfg: ModelConfig, elevation: np.ndarray, tau: float,
                  windows: Sequence[np.ndarray], start: np.ndarray, goal: np.ndarray,
                  headings: Sequence[np.ndarray]) -> Samples:
    """Samples of one episode's states: ``windows[i]`` labelled with unit ``headings[i]``.

    ``start`` and ``goal`` are one point for every state, or one per state (``(n, 2)``: a
    hybrid's own model reads the carrot of each query as its start and may read the route
    beyond it as its goal, ``ModelConfig.context``).

    A label whose target falls outside the model's tanh range cannot occur: the target is
    ``cfg.step`` cells long and ``cfg.step < cfg.out_scale`` is required.
    """
    if not cfg.step < cfg.out_scale:
        raise ValueError(f'step {cfg.step} must be below out_scale {cfg.out_scale}')
    offsets = patch_offsets(cfg)
    elev = np.ascontiguousarray(elevation, dtype=np.float64)
    n = len(windows)
    traj = np.empty((n, cfg.window, 2), dtype=np.float32)
    ctx = np.empty((n, 6), dtype=np.float32)
    ch, side = (cfg.channels, cfg.patch) if cfg.use_terrain else (1, 1)
    patch = np.zeros((n, ch, side, side), dtype=np.float32)
    target = np.empty((n, 2), dtype=np.float32)
    starts = np.broadcast_to(np.asarray(start, dtype=np.float64), (n, 2))
    goals = np.broadcast_to(np.asarray(goal, dtype=np.float64), (n, 2))
    for i, (w, u) in enumerate(zip(windows, headings)):
        t, c, p, rot = encode_inputs(cfg, w, starts[i], goals[i], elev, tau, offsets)
        traj[i] = t
        ctx[i] = c
        if p is not None:
            patch[i] = p
        target[i] = (cfg.step * np.asarray(u, dtype=np.float64)) @ rot / cfg.out_scale
    return Samples(traj, ctx, patch, target)
