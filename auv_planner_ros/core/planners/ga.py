"""Real-coded genetic algorithm over path waypoints.

Holland, *Adaptation in Natural and Artificial Systems* (1975), in its real-coded form:
tournament selection (Goldberg & Deb, "A comparative analysis of selection schemes", FOGA 1991),
simulated binary crossover SBX (Deb & Agrawal, Complex Systems 9, 1995), Gaussian mutation with a
step that shrinks over the run, and elitism -- by default through restricted tournament
replacement (Harik, "Finding multimodal solutions using restricted tournament selection",
ICGA 1995), which never loses the best and keeps niches: here, routes through different gaps.
Candidates, decoding, fitness and repair are the shared ones of :mod:`.encoded`;
offspring pass the repair operator before they are scored (Lamarckian: the repaired genome is
what is inherited).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from .encoded import EncodedPlanner, MetaheuristicConfig, PathEvaluator, SearchState
from ..params import param

__all__ = ['GAPlanner', 'GAConfig', 'GAState']


@dataclass(frozen=True)
class GAConfig(MetaheuristicConfig):
    tournament_size: int = param(3, 'candidates per selection tournament', low=2, high=50)
    crossover_rate: float = param(0.9, 'probability that a parent pair is recombined', low=0.0,
                                  high=1.0)
    sbx_eta: float = param(10.0, 'SBX distribution index (larger: children nearer parents)',
                           low=0.0, high=500.0)
    mutation_rate: float = param(0.1, 'per-gene probability of Gaussian mutation', low=0.0,
                                 high=1.0)
    mutation_sigma: float = param(0.15, 'initial mutation step as a share of each gene range',
                                  low=0.0, high=1.0)
    mutation_sigma_final: float = param(0.004, 'mutation step at the end of the budget',
                                        low=0.0, high=1.0)
    elite: int = param(2, 'best candidates copied unchanged into the next generation '
                       '(generational replacement)', low=0, high=1000)
    replacement: str = param('crowding', 'crowding (restricted tournament replacement, Harik '
                             '1995: a child replaces the nearest of a few random members if '
                             'fitter) or generational (children replace all but the elite)',
                             choices=('crowding', 'generational'))
    crowding_window: int = param(15, 'members a child is compared with (crowding)', low=1,
                                 high=1000)


@dataclass
class GAState(SearchState):
    genomes: np.ndarray
    fitness: np.ndarray
    best_genome: np.ndarray
    best_fitness: float

    def memory(self) -> tuple[np.ndarray, np.ndarray]:
        return self.genomes, self.fitness          # improved elites replace the worst


class GAPlanner(EncodedPlanner):
    """``ga``: tournament selection, SBX crossover, Gaussian mutation, elitism."""

    name: ClassVar[str] = 'ga'
    Config: ClassVar[type] = GAConfig

    def _start(self, genomes: np.ndarray, evaluator: PathEvaluator,
               rng: np.random.Generator) -> GAState:
        fit = evaluator.score(genomes).fitness
        i = int(np.argmin(fit))
        return GAState(genomes, fit, genomes[i].copy(), float(fit[i]))

    def _iterate(self, state: GAState, evaluator: PathEvaluator, rng: np.random.Generator,
                 progress: float) -> None:
        cfg = self.config
        enc = evaluator.encoding
        pop, fit = state.genomes, state.fitness
        n, dim = pop.shape
        n_elite = min(cfg.elite, n - 1)
        n_child = n - n_elite
        n_pairs = (n_child + 1) // 2
        # Tournament selection: each parent is the fittest of tournament_size random draws.
        draws = rng.integers(0, n, size=(2 * n_pairs, cfg.tournament_size))
        parents = pop[draws[np.arange(2 * n_pairs), np.argmin(fit[draws], axis=1)]]
        p1, p2 = parents[0::2], parents[1::2]
        # SBX, gene-wise with probability 1/2, for pairs drawn at crossover_rate.
        u = rng.random((n_pairs, dim))
        eta = cfg.sbx_eta
        beta = np.where(u <= 0.5, (2.0 * u) ** (1.0 / (eta + 1.0)),
                        (1.0 / (2.0 * (1.0 - u))) ** (1.0 / (eta + 1.0)))
        mix = (rng.random((n_pairs, dim)) < 0.5) & (rng.random((n_pairs, 1)) < cfg.crossover_rate)
        beta = np.where(mix, beta, 1.0)
        c1 = 0.5 * ((1.0 + beta) * p1 + (1.0 - beta) * p2)
        c2 = 0.5 * ((1.0 - beta) * p1 + (1.0 + beta) * p2)
        children = np.concatenate([c1, c2])[:n_child]
        # Gaussian mutation, its step annealed geometrically from the initial to the final one.
        s0, s1 = cfg.mutation_sigma, max(cfg.mutation_sigma_final, 1e-12)
        sigma = s0 * (s1 / s0) ** progress if s0 > 0 else 0.0
        mutate = rng.random(children.shape) < cfg.mutation_rate
        children = children + mutate * rng.normal(0.0, 1.0, children.shape) * (sigma * enc.range)
        children = evaluator.repair(enc.clip(children))
        child_fit = evaluator.score(children).fitness
        if cfg.replacement == 'crowding':
            self._crowd(state, children, child_fit, enc.range, rng)
        else:
            order = np.argsort(fit, kind='stable')[:n_elite]
            state.genomes = np.concatenate([pop[order], children])
            state.fitness = np.concatenate([fit[order], child_fit])
        state.offer_best(state.genomes, state.fitness)

    def _crowd(self, state: GAState, children: np.ndarray, child_fit: np.ndarray,
               scale: np.ndarray, rng: np.random.Generator) -> None:
        """Restricted tournament replacement: each child meets ``crowding_window`` random
        members and replaces the one nearest to it (in range-scaled genome space) if it is
        fitter, so routes through different gaps survive side by side (niches)."""
        n = len(state.fitness)
        w = min(self.config.crowding_window, n)
        pool = rng.integers(0, n, size=(len(children), w))
        for c, members in enumerate(pool):
            d = np.abs((state.genomes[members] - children[c]) / scale).sum(axis=1)
            j = members[int(np.argmin(d))]
            if child_fit[c] < state.fitness[j]:
                state.genomes[j] = children[c]
                state.fitness[j] = child_fit[c]
