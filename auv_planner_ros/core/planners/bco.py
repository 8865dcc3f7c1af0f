"""Bee colony optimisation over path waypoints: Karaboga's Artificial Bee Colony (ABC).

Of the bee algorithms (Teodorovic's constructive Bee Colony Optimization, Pham's Bees
Algorithm, Karaboga's ABC) this is ABC (Karaboga, "An idea based on honey bee swarm for
numerical optimization", TR06, Erciyes University, 2005; Karaboga & Basturk, J. Global Optim.
39, 2007), because it works on continuous vectors like the shared waypoint genome:

- ``population // 2`` food sources, one employed bee each: a neighbour
  ``v = x_i + phi (x_i - x_k)``, ``phi ~ U[-1, 1]``, of a random partner ``k``, on the genes
  picked with the modification rate of Akay & Karaboga (Inf. Sci. 192, 2012; at least one), is
  kept if better (greedy selection), else the source's trial counter grows;
- as many onlookers choose sources with probability by fitness and search them the same way.
  The fitness has a collision penalty larger than any length, so Karaboga's ``1 / (1 + f)``
  would give infeasible sources no chance at all; onlookers choose by rank instead;
- the source whose trials exceed ``limit`` is abandoned and its scout brings a new random
  straight-line-with-bow candidate.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from .encoded import EncodedPlanner, MetaheuristicConfig, PathEvaluator, SearchState
from ..params import param

__all__ = ['BCOPlanner', 'BCOConfig', 'BCOState']


@dataclass(frozen=True)
class BCOConfig(MetaheuristicConfig):
    limit: int = param(15, 'unimproved trials after which a source is abandoned', low=1)
    modification_rate: float = param(0.2, 'per-gene probability of being perturbed in a '
                                     'neighbour (at least one gene always is)', low=0.0,
                                     high=1.0)
    scout_amplitude: float = param(0.5, 'largest lateral bow of a scout, share of the lateral '
                                   'bound', low=0.0, high=1.0)


@dataclass
class BCOState(SearchState):
    foods: np.ndarray
    fitness: np.ndarray
    trials: np.ndarray
    best_genome: np.ndarray
    best_fitness: float

    def memory(self) -> tuple[np.ndarray, np.ndarray]:
        return self.foods, self.fitness

    def inject(self, genomes: np.ndarray, fitness: np.ndarray) -> np.ndarray:
        worst = super().inject(genomes, fitness)
        self.trials[worst] = 0                     # a replaced source starts its trials anew
        return worst


class BCOPlanner(EncodedPlanner):
    """``bco``: Artificial Bee Colony (employed, onlooker and scout bees)."""

    name: ClassVar[str] = 'bco'
    Config: ClassVar[type] = BCOConfig

    def _start(self, genomes: np.ndarray, evaluator: PathEvaluator,
               rng: np.random.Generator) -> BCOState:
        n = max(2, len(genomes) // 2)
        f = evaluator.score(genomes).fitness
        order = np.argsort(f, kind='stable')[:n]
        foods = genomes[order].copy()
        fit = f[order].copy()
        return BCOState(foods, fit, np.zeros(n, dtype=np.int64), foods[0].copy(), float(fit[0]))

    def _neighbours(self, state: BCOState, idx: np.ndarray, evaluator: PathEvaluator,
                    rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        cfg = self.config
        n, dim = state.foods.shape
        partner = (idx + rng.integers(1, n, size=len(idx))) % n       # k != i
        mask = rng.random((len(idx), dim)) < cfg.modification_rate
        mask[np.arange(len(idx)), rng.integers(0, dim, size=len(idx))] = True
        phi = rng.uniform(-1.0, 1.0, (len(idx), dim))
        x = state.foods[idx]
        v = np.where(mask, x + phi * (x - state.foods[partner]), x)
        v = evaluator.repair(evaluator.encoding.clip(v))
        return v, evaluator.score(v).fitness

    def _greedy(self, state: BCOState, idx: np.ndarray, v: np.ndarray, f: np.ndarray) -> None:
        # Sequential, so that several onlookers on one source compete fairly.
        for j, i in enumerate(idx):
            if f[j] < state.fitness[i]:
                state.foods[i] = v[j]
                state.fitness[i] = f[j]
                state.trials[i] = 0
            else:
                state.trials[i] += 1

    def _iterate(self, state: BCOState, evaluator: PathEvaluator, rng: np.random.Generator,
                 progress: float) -> None:
        cfg = self.config
        enc = evaluator.encoding
        n = len(state.foods)
        employed = np.arange(n)
        v, f = self._neighbours(state, employed, evaluator, rng)
        self._greedy(state, employed, v, f)
        rank = np.empty(n)
        rank[np.argsort(state.fitness, kind='stable')] = np.arange(n)
        prob = (n - rank) / (n * (n + 1) / 2.0)
        onlookers = rng.choice(n, size=n, p=prob / prob.sum())
        v, f = self._neighbours(state, onlookers, evaluator, rng)
        self._greedy(state, onlookers, v, f)
        state.offer_best(state.foods, state.fitness)
        worst = int(np.argmax(state.trials))
        if state.trials[worst] > cfg.limit:
            t = np.arange(1, enc.k + 1) / (enc.k + 1)
            amp = rng.uniform(-1.0, 1.0) * cfg.scout_amplitude * enc.upper[1]
            g = enc.straight_line(amp * np.sin(np.pi * t))
            g = g + rng.normal(0.0, 0.03, g.shape) * enc.range
            g = evaluator.repair(enc.clip(g))
            state.foods[worst] = g[0]
            state.fitness[worst] = evaluator.score(g).fitness[0]
            state.trials[worst] = 0
