"""Particle swarm optimisation over path waypoints.

Kennedy & Eberhart, "Particle swarm optimization", ICNN 1995, with the linearly decreasing
inertia weight of Shi & Eberhart, "A modified particle swarm optimizer", ICEC 1998
(w: 0.9 -> 0.4), per-gene velocity clamping to a share of each gene's range (Eberhart & Shi,
CEC 2000), and by default the ring (local-best) topology of Kennedy & Mendes (CEC 2002), which
keeps several routes alive longer than the global best does. Candidates, fitness and decoding
are the shared ones of :mod:`.encoded`; the memetic write-back improves personal bests,
never positions, so the swarm dynamics stay PSO's.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from .encoded import EncodedPlanner, MetaheuristicConfig, PathEvaluator, SearchState
from ..params import param

__all__ = ['PSOPlanner', 'PSOConfig', 'PSOState']


@dataclass(frozen=True)
class PSOConfig(MetaheuristicConfig):
    inertia_start: float = param(0.9, 'inertia weight at the start of the budget', low=0.0,
                                 high=1.5)
    inertia_end: float = param(0.4, 'inertia weight at the end of the budget', low=0.0,
                               high=1.5)
    cognitive: float = param(1.5, 'acceleration towards the personal best (c1)', low=0.0,
                             high=4.0)
    social: float = param(1.5, 'acceleration towards the swarm best (c2)', low=0.0, high=4.0)
    velocity_clamp: float = param(0.1, 'largest per-gene speed as a share of the gene range',
                                  low=0.0, high=1.0)
    topology: str = param('ring', 'social attractor: global (the swarm best) or ring (the '
                          'best of each particle and its two ring neighbours, a local best '
                          'that keeps the swarm exploring several routes longer)',
                          choices=('global', 'ring'))
    initial_velocity: float = param(0.02, 'initial per-gene speed spread (share of range)',
                                    low=0.0, high=1.0)


@dataclass
class PSOState(SearchState):
    x: np.ndarray
    v: np.ndarray
    pbest: np.ndarray
    pbest_f: np.ndarray
    best_genome: np.ndarray
    best_fitness: float

    def memory(self) -> tuple[np.ndarray, np.ndarray]:
        return self.pbest, self.pbest_f            # improved ones replace the worst memories


class PSOPlanner(EncodedPlanner):
    """``pso``: inertia-weight particle swarm with velocity clamping."""

    name: ClassVar[str] = 'pso'
    Config: ClassVar[type] = PSOConfig

    def _start(self, genomes: np.ndarray, evaluator: PathEvaluator,
               rng: np.random.Generator) -> PSOState:
        cfg = self.config
        enc = evaluator.encoding
        f = evaluator.score(genomes).fitness
        v = rng.uniform(-1.0, 1.0, genomes.shape) * (cfg.initial_velocity * enc.range)
        i = int(np.argmin(f))
        return PSOState(genomes.copy(), v, genomes.copy(), f.copy(), genomes[i].copy(),
                        float(f[i]))

    def _iterate(self, state: PSOState, evaluator: PathEvaluator, rng: np.random.Generator,
                 progress: float) -> None:
        cfg = self.config
        enc = evaluator.encoding
        w = cfg.inertia_start + (cfg.inertia_end - cfg.inertia_start) * progress
        r1 = rng.random(state.x.shape)
        r2 = rng.random(state.x.shape)
        vmax = cfg.velocity_clamp * enc.range
        if cfg.topology == 'ring':
            n = len(state.pbest_f)
            trio = np.stack([np.roll(np.arange(n), 1), np.arange(n), np.roll(np.arange(n), -1)])
            lead = trio[np.argmin(state.pbest_f[trio], axis=0), np.arange(n)]
            social = state.pbest[lead]
        else:
            social = state.best_genome[None]
        v = (w * state.v + cfg.cognitive * r1 * (state.pbest - state.x)
             + cfg.social * r2 * (social - state.x))
        v = np.clip(v, -vmax, vmax)
        x = enc.clip(state.x + v)
        # A particle stopped by a bound loses the speed that pushed it there.
        v = np.where(np.abs(x - (state.x + v)) > 1e-9, 0.0, v)
        x = evaluator.repair(x)
        f = evaluator.score(x).fitness
        better = f < state.pbest_f
        state.pbest[better] = x[better]
        state.pbest_f[better] = f[better]
        state.x, state.v = x, v
        state.offer_best(state.pbest, state.pbest_f)
