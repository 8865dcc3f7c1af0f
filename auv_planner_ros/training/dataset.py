"""Expert-path data for the ST-Transformer: the field expert followed on procedural seabeds.

Maps: :func:`..core.seabed.generate_seabed` with seeds ``TRAIN_SEED_BASE + i`` (10 000 and up);
every seed below ``TRAIN_SEED_BASE`` is reserved for evaluation (the default seabed is seed 0, the
held-out seabeds 1..50), so training never sees them. Sizes cycle through ``sizes``: the seabed's
features scale with the grid, so mixing sizes shows the model obstacles of several sizes in cells.

Per map: the five paper scenarios scaled to the map plus ``pairs_per_map`` random start/goal pairs
on safe cells at least a quarter of the map apart. Per pair, one exact cost-to-go (``expert``:
:class:`.expert.FieldExpert`, the exact field's string-pulled descent, by default;
:class:`.cone_expert.ConeExpert`, the least-collision way within the planners' validity cone; or
:class:`.cone_expert.CombinedExpert`, the field where the cone allows its heading, else the cone
way); the expert path is followed from the start and resampled every ``ModelConfig.step`` cells
(the combined expert's path is the expert driving the standalone stepper), and each of
its states is labelled with the expert heading there (limited to the cone). A fraction
``noise_frac`` of the states also gets a copy whose current position is displaced by Gaussian noise
(``noise_std`` cells, kept when safe and connected), labelled with the expert heading *at the
displaced position*: the way back, from the exact field rather than toward the next expert
waypoint.

Everything is drawn from ``numpy.random.default_rng((spec.seed, map seed))``: one map's data
depends on nothing but its own arguments (so maps can be built on any worker, in any order), and
the same arguments give the same arrays, bit for bit.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
import math
from typing import Sequence

import numpy as np

from .cone_expert import CombinedExpert, ConeExpert
from .expert import FieldExpert
from ..core.geometry import path_length
from ..core.learning.dataset import concat_samples, encode_states, Samples
from ..core.learning.model import ModelConfig
from ..core.scenarios import scaled_scenario, SCENARIOS
from ..core.seabed import generate_seabed
from ..core.terrain import Terrain

__all__ = ['TRAIN_SEED_BASE', 'DatasetSpec', 'map_pairs', 'expert_map_samples',
           'check_training_seed', 'make_expert', 'expert_samples']

TRAIN_SEED_BASE = 10_000


@dataclass(frozen=True)
class DatasetSpec:
    n_maps: int = 48
    sizes: tuple[int, ...] = (256, 384, 512)
    pairs_per_map: int = 8
    seed: int = 0
    noise_frac: float = 0.3
    noise_std: float = 1.5
    seed_base: int = TRAIN_SEED_BASE
    expert: str = 'field'       # 'field' (FieldExpert), 'cone' (ConeExpert), 'combined'
    #                             (CombinedExpert)
    lookahead: float = 64.0     # cells along the expert field's descent (the string pulling)
    cone_deg: float = 55.0      # labels limited to this angle from the goal direction
    margin: float = 0.0         # cells the field expert keeps off unsafe terrain where it can

    def map_seeds(self) -> list[int]:
        return [self.seed_base + i for i in range(self.n_maps)]

    def map_size(self, i: int) -> int:
        return self.sizes[i % len(self.sizes)]

    def to_dict(self) -> dict:
        return asdict(self)


def make_expert(terrain: Terrain, goal, spec: DatasetSpec
                ) -> FieldExpert | ConeExpert | CombinedExpert:
    """The spec's expert toward ``goal`` (its cost-to-go computed here)."""
    if spec.expert == 'cone':
        return ConeExpert(terrain, goal, cone_deg=spec.cone_deg)
    if spec.expert == 'combined':
        return CombinedExpert(terrain, goal, lookahead=spec.lookahead, cone_deg=spec.cone_deg,
                              margin=spec.margin)
    if spec.expert == 'field':
        return FieldExpert(terrain, goal, lookahead=spec.lookahead, cone_deg=spec.cone_deg,
                           margin=spec.margin)
    raise ValueError(f"unknown expert {spec.expert!r} (expected 'field', 'cone' or "
                     "'combined')")


def check_training_seed(seed: int) -> None:
    if seed < TRAIN_SEED_BASE:
        raise ValueError(f'training seed {seed} is reserved for evaluation (seeds below '
                         f'{TRAIN_SEED_BASE})')


def map_pairs(terrain: Terrain, k: int, rng: np.random.Generator) -> list[tuple]:
    """The five scenarios scaled to the map, then ``k`` random safe pairs a quarter apart."""
    pairs = [(sc.start, sc.goal) for sc in
             (scaled_scenario(s, terrain.shape) for s in SCENARIOS.values())]
    safe = np.argwhere(~terrain.unsafe)
    min_d = max(terrain.shape) / 4.0
    extra = []
    tries = 0
    while len(extra) < k and tries < 50 * k:
        tries += 1
        a, b = safe[rng.integers(len(safe), size=2)]
        if math.hypot(*(a - b)) >= min_d:
            extra.append(((float(a[1]), float(a[0])), (float(b[1]), float(b[0]))))
    return [(s, g) for s, g in pairs + extra
            if terrain.is_safe_point(s) and terrain.is_safe_point(g)]


def _expert_states(cfg: ModelConfig, expert: FieldExpert | ConeExpert, path: np.ndarray,
                   rng: np.random.Generator, spec: DatasetSpec) -> tuple[list, list]:
    windows, headings = [], []
    for t in range(len(path) - 1):
        win = path[max(0, t - cfg.window + 1):t + 1]
        u = expert.heading(win[-1])
        if u is None:
            continue
        windows.append(win)
        headings.append(u)
        if spec.noise_frac > 0 and rng.random() < spec.noise_frac:
            noisy = win.copy()
            noisy[-1] = win[-1] + rng.normal(0.0, spec.noise_std, 2)
            # Displaced copies stay on safe cells (a displacement into an obstacle is not a
            # state the planner reaches this way).
            if expert.terrain.is_safe_point(noisy[-1]) and expert.clearance_ok(noisy[-1]):
                u = expert.heading(noisy[-1])
                if u is not None:
                    windows.append(noisy)
                    headings.append(u)
    return windows, headings


def expert_map_samples(cfg: ModelConfig, spec: DatasetSpec, index: int) -> Samples:
    """The samples of training map ``index`` (deterministic, independent of other maps)."""
    seed = spec.seed_base + index
    check_training_seed(seed)
    terrain = generate_seabed(spec.map_size(index), seed)
    rng = np.random.default_rng((spec.seed, seed))
    parts = []
    n_paths = n_skipped = 0
    cells = 0.0
    for s, g in map_pairs(terrain, spec.pairs_per_map, rng):
        expert = make_expert(terrain, g, spec)
        path = expert.path(s, cfg.step)
        if path is None or len(path) < 2:
            n_skipped += 1
            continue
        n_paths += 1
        cells += path_length(path)
        windows, headings = _expert_states(cfg, expert, path, rng, spec)
        if windows:
            parts.append(encode_states(cfg, terrain.elevation, terrain.tau, windows,
                                       np.asarray(s, float), np.asarray(g, float), headings,
                                       blocked=terrain.unsafe_u8))
    out = concat_samples(parts) if parts else Samples.empty(cfg)
    out.meta = {'paths': n_paths, 'pairs_skipped': n_skipped, 'expert_path_cells': cells,
                'samples': len(out)}
    return out


def expert_samples(cfg: ModelConfig, spec: DatasetSpec,
                   indices: Sequence[int] | None = None) -> Samples:
    """The samples of training maps ``indices`` (default all ``spec.n_maps``), in this
    process and in that order: :func:`expert_map_samples` of each, concatenated."""
    maps = range(spec.n_maps) if indices is None else indices
    return concat_samples([expert_map_samples(cfg, spec, i) for i in maps])
