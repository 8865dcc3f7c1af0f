"""Imitation-learning data for the ST-Transformer: expert paths on procedural seabeds.

Experts: the optimal 8-connected A* path (:func:`..planners.grid_search.grid_path`), string
pulled with the shared :func:`..geometry.shortcut` (an any-angle path like Theta*'s, never
crossing an unsafe cell) and resampled every ``ModelConfig.step`` cells with
:func:`..geometry.resample`, so consecutive waypoints are exactly one planner step apart.

Maps: :func:`..seabed.generate_seabed` with seeds ``TRAIN_SEED_BASE + i`` (10 000 and up).
The evaluation seabeds are seed 0 (the default map) and seeds 1..20 (held-out), so training
never sees them. Sizes cycle through ``sizes`` (default 256, 384, 512): the seabed's features
scale with the grid, so mixing sizes shows the model obstacles of several sizes in cells.

Per map: the five paper scenarios scaled to the map (``scaled_scenario``) plus
``pairs_per_map`` random start/goal pairs on safe cells at least a quarter of the map apart;
pairs with no path are skipped. Each path of n waypoints gives n - 1 samples: the window of
the last ``window`` waypoints (front-padded) -> the next waypoint. A fraction ``noise_frac``
of samples also gets a copy whose current position is displaced by Gaussian noise
(``noise_std`` cells, kept only if safe, in line of sight of the target and within the
output range), with the same target: this teaches the model to steer back onto the expert
path, which matters because at run time it is fed its own (imperfect) trajectory.

Everything is drawn from ``numpy.random.default_rng(seed)``: the same arguments give the same
arrays, bit for bit.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field
import math
from typing import Callable

import numpy as np

from .model import encode_inputs, ModelConfig, patch_offsets
from ..geometry import path_length, resample, segment_is_free, shortcut
from ..planners.grid_search import grid_path
from ..scenarios import scaled_scenario, SCENARIOS
from ..seabed import generate_seabed
from ..terrain import Terrain

__all__ = ['TRAIN_SEED_BASE', 'EVAL_SEEDS', 'DatasetSpec', 'Samples', 'expert_path',
           'path_samples', 'build_dataset']

TRAIN_SEED_BASE = 10_000
EVAL_SEEDS = tuple(range(0, 21))
"""Seeds reserved for evaluation: 0 (the default seabed) and 1..20 (held-out)."""


@dataclass(frozen=True)
class DatasetSpec:
    n_maps: int = 48
    sizes: tuple[int, ...] = (256, 384, 512)
    pairs_per_map: int = 8
    seed: int = 0
    noise_frac: float = 0.3
    noise_std: float = 1.5
    seed_base: int = TRAIN_SEED_BASE

    def map_seeds(self) -> list[int]:
        return [self.seed_base + i for i in range(self.n_maps)]

    def to_dict(self) -> dict:
        return asdict(self)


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

    def split(self, frac: float, seed: int) -> tuple['Samples', 'Samples']:
        """(train, validation), shuffled with ``seed``."""
        idx = np.random.default_rng(seed).permutation(len(self))
        k = int(round(len(self) * (1.0 - frac)))
        a, b = idx[:k], idx[k:]
        return (Samples(self.traj[a], self.ctx[a], self.patch[a], self.target[a], self.meta),
                Samples(self.traj[b], self.ctx[b], self.patch[b], self.target[b], self.meta))


def expert_path(terrain: Terrain, start, goal, step: float) -> np.ndarray | None:
    """A* + shortcut, resampled every ``step`` cells; None when the goal is unreachable."""
    res = grid_path(terrain, start, goal)
    if res.path is None:
        return None
    return resample(shortcut(terrain.unsafe_u8, res.path), step)


def path_samples(cfg: ModelConfig, terrain: Terrain, path: np.ndarray, rng: np.random.Generator,
                 *, noise_frac: float, noise_std: float, offsets: np.ndarray,
                 out: list) -> None:
    """Append (traj, ctx, patch, target) tuples of one expert path to ``out``."""
    start, goal = path[0], path[-1]
    elev = np.ascontiguousarray(terrain.elevation)
    blocked = terrain.unsafe_u8
    n = len(path)
    for t in range(n - 1):
        win = path[max(0, t - cfg.window + 1):t + 1]
        variants = [win]
        if noise_frac > 0 and rng.random() < noise_frac:
            noisy = win.copy()
            noisy[-1] = win[-1] + rng.normal(0.0, noise_std, 2)
            q, nxt = noisy[-1], path[t + 1]
            # Keep the corrective target inside the tanh range (|y| < 0.9).
            if (math.hypot(*(nxt - q)) < 0.9 * cfg.out_scale and terrain.is_safe_point(q)
                    and segment_is_free(blocked, q[0], q[1], nxt[0], nxt[1])):
                variants.append(noisy)
        for w in variants:
            traj, ctx, patch, rot = encode_inputs(cfg, w, start, goal, elev, terrain.tau,
                                                  offsets)
            y = (path[t + 1] - w[-1]) @ rot / cfg.out_scale
            out.append((traj, ctx, patch if patch is not None else np.zeros((1, 1, 1)), y))


def _random_pairs(terrain: Terrain, k: int, rng: np.random.Generator) -> list[tuple]:
    safe = np.argwhere(~terrain.unsafe)
    min_d = max(terrain.shape) / 4.0
    pairs = []
    tries = 0
    while len(pairs) < k and tries < 50 * k:
        tries += 1
        a, b = safe[rng.integers(len(safe), size=2)]
        if math.hypot(*(a - b)) >= min_d:
            pairs.append(((float(a[1]), float(a[0])), (float(b[1]), float(b[0]))))
    return pairs


def build_dataset(cfg: ModelConfig, spec: DatasetSpec,
                  progress: Callable[[int], None] | None = None) -> Samples:
    """All samples of ``spec`` (deterministic); ``progress(1)`` is called once per map."""
    rng = np.random.default_rng(spec.seed)
    offsets = patch_offsets(cfg)
    rows: list = []
    n_paths = n_skipped = 0
    path_len = 0.0
    for i, seed in enumerate(spec.map_seeds()):
        if seed in EVAL_SEEDS:
            raise ValueError(f'training seed {seed} overlaps the evaluation seeds')
        size = spec.sizes[i % len(spec.sizes)]
        terrain = generate_seabed(size, seed)
        pairs = [(sc.start, sc.goal) for sc in
                 (scaled_scenario(s, terrain.shape) for s in SCENARIOS.values())]
        pairs += _random_pairs(terrain, spec.pairs_per_map, rng)
        for s, g in pairs:
            if not (terrain.is_safe_point(s) and terrain.is_safe_point(g)):
                n_skipped += 1
                continue
            path = expert_path(terrain, s, g, cfg.step)
            if path is None or len(path) < 2:
                n_skipped += 1
                continue
            n_paths += 1
            path_len += path_length(path)
            path_samples(cfg, terrain, path, rng, noise_frac=spec.noise_frac,
                         noise_std=spec.noise_std, offsets=offsets, out=rows)
        if progress is not None:
            progress(1)
    traj = np.stack([r[0] for r in rows]).astype(np.float32)
    ctx = np.stack([r[1] for r in rows]).astype(np.float32)
    patch = np.stack([r[2] for r in rows]).astype(np.float32)
    target = np.stack([r[3] for r in rows]).astype(np.float32)
    meta = {'maps': spec.n_maps, 'map_seeds': [spec.seed_base, spec.seed_base + spec.n_maps - 1],
            'sizes': list(spec.sizes), 'paths': n_paths, 'pairs_skipped': n_skipped,
            'samples': int(len(target)), 'expert': 'A* + shortcut, resampled every '
            f'{cfg.step:g} cells', 'expert_path_cells': round(path_len, 1)}
    return Samples(traj, ctx, patch, target, meta)
