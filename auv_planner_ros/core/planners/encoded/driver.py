"""The metaheuristic driver: coarse-to-fine stages, memetic steps, polish and restarts.

:class:`EncodedPlanner` runs an optimiser coarse-to-fine (about ``K/2`` points, then the
population re-encoded with ``K`` by a least-squares refit), applies the decoder's memetic step
to the best few every ``local_every`` iterations (waypoint decoder: write each decoded path
back into its genome; spline decoder: the elastic band) and polishes the best at the end. When
the best path of a search still touches unsafe ground (the supercover test of
:func:`core.geometry.first_blocked_segment`, or a collision sample), the search starts again
from a fresh population (``restarts``, continuing the seed's random stream); if every search
ends that way the planner fails and says why, rather than return a path it knows collides
(``return_colliding=True`` returns it, as the paper did).

Each stage of one search is a method: :meth:`EncodedPlanner._begin` (budgets, encoding,
evaluator), :meth:`~EncodedPlanner._refine` (coarse to fine), :meth:`~EncodedPlanner._run_stage`
(the iterations), :meth:`~EncodedPlanner._conclude` (rescue, polish, the coarse best kept) and
:meth:`~EncodedPlanner._result` (the path and its info).
"""
from __future__ import annotations

import abc
from dataclasses import dataclass, field
import math
import time
from typing import Any, ClassVar

import numpy as np

from .config import MetaheuristicConfig
from .encoding import PathEncoding
from .evaluator import make_decoder, PathEvaluator
from .population import adaptive_control_points, initial_population
from .scoring import score_polylines
from ..base import BasePlanner, failure
from ...geometry import first_blocked_segment
from ...terrain import Terrain

__all__ = ['SearchState', 'SearchRun', 'EncodedPlanner']


class SearchState(abc.ABC):
    """What the driver needs from an optimiser's state.

    Each optimiser names its memory (:meth:`memory`: the genomes that carry the search and
    their fitness -- GA's population, PSO's personal bests, ABC's food sources); the driver
    re-encodes it at a stage change, takes the memetic step's candidates from its best and
    puts the improved ones back in place of its worst.
    """

    best_genome: np.ndarray
    best_fitness: float

    @abc.abstractmethod
    def memory(self) -> tuple[np.ndarray, np.ndarray]:
        """(genomes, fitness): the arrays themselves, which :meth:`inject` writes into."""

    def population(self) -> np.ndarray:
        """The genomes that carry the search (re-encoded at a stage change)."""
        return self.memory()[0]

    def elite(self, count: int) -> tuple[np.ndarray, np.ndarray]:
        """The ``count`` best genomes of the memory, and their fitness (copies)."""
        genomes, fitness = self.memory()
        order = np.argsort(fitness, kind='stable')[:count]
        return genomes[order].copy(), fitness[order].copy()

    def inject(self, genomes: np.ndarray, fitness: np.ndarray) -> np.ndarray:
        """Improved genomes from the memetic step replace the worst of the memory; returns
        the indices they took."""
        mem, mem_f = self.memory()
        worst = np.argsort(mem_f, kind='stable')[::-1][:len(fitness)]
        mem[worst] = genomes
        mem_f[worst] = fitness
        return worst

    def offer_best(self, genomes: np.ndarray, fitness: np.ndarray) -> None:
        if len(fitness):
            i = int(np.argmin(fitness))
            if fitness[i] < self.best_fitness:
                self.best_fitness = float(fitness[i])
                self.best_genome = np.array(genomes[i], dtype=np.float64)


@dataclass
class SearchRun:
    """The bookkeeping of one search from a fresh population."""
    terrain: Terrain
    start: np.ndarray
    goal: np.ndarray
    rng: np.random.Generator
    schedule: list[int]
    budgets: list[int]
    deadline: float                 # the search stops here ...
    hard: float                     # ... leaving the rest of the budget for the rescue
    ev: PathEvaluator
    history: list[float] = field(default_factory=list)
    kept: tuple[float, PathEncoding, np.ndarray] | None = None     # the coarse stage's best
    generations: int = 0
    stopped_by: str = 'iterations'


class EncodedPlanner(BasePlanner):
    """A population metaheuristic over :class:`PathEncoding` genomes.

    Subclasses implement :meth:`_start` (build the optimiser state from an initial population)
    and :meth:`_iterate` (one generation). The driver owns the coarse-to-fine stages, the
    budgets, the memetic step (tightening the best few every ``local_every`` iterations), the
    final polish, the fitness history and the returned path.
    """

    Config: ClassVar[type] = MetaheuristicConfig

    @abc.abstractmethod
    def _start(self, genomes: np.ndarray, evaluator: PathEvaluator,
               rng: np.random.Generator) -> SearchState:
        ...

    @abc.abstractmethod
    def _iterate(self, state: Any, evaluator: PathEvaluator, rng: np.random.Generator,
                 progress: float) -> None:
        ...

    # Hook for planners that build their own first population.
    def _initial_genomes(self, terrain: Terrain, encoding: PathEncoding,
                         rng: np.random.Generator, info: dict) -> np.ndarray:
        return initial_population(encoding, self.config.population, rng)

    def _schedule(self, terrain: Terrain, start: np.ndarray, goal: np.ndarray) -> list[int]:
        cfg = self.config
        k = cfg.control_points or adaptive_control_points(
            terrain, start, goal, k_min=cfg.min_control_points, k_max=cfg.max_control_points)
        if cfg.coarse_to_fine and k >= 4 and cfg.coarse_share > 0:
            return [max(2, (k + 1) // 2), k]
        return [k]

    def _plan(self, terrain: Terrain, start: np.ndarray, goal: np.ndarray,
              seed: int) -> tuple[np.ndarray, bool, dict]:
        cfg = self.config
        rng = np.random.default_rng(seed)
        for attempt in range(1, cfg.restarts + 2):
            path, info = self._search(terrain, start, goal, rng)
            if info['collision_free']:
                break
        info['attempts'] = attempt
        if info['collision_free'] or cfg.return_colliding:
            # The path ends at the goal by construction: success is by goal tolerance; with
            # return_colliding, a collision left is reported in info and by the metrics.
            return path, True, info
        return failure(start, f'no collision-free path in {attempt} search(es): the best '
                       f'touches unsafe ground (segment {info["first_blocked_segment"]})',
                       **info)

    def _search(self, terrain: Terrain, start: np.ndarray, goal: np.ndarray,
                rng: np.random.Generator) -> tuple[np.ndarray, dict]:
        """One search from a fresh initial population: its path (start to goal) and info."""
        run = self._begin(terrain, start, goal, rng)
        info: dict[str, Any] = {'control_points': run.schedule}
        genomes = self._initial_genomes(terrain, run.ev.encoding, rng, info)
        state = self._start(run.ev.repair(genomes), run.ev, rng)
        run.history.append(float(state.best_fitness))
        done = 0
        for stage, (k, budget) in enumerate(zip(run.schedule, run.budgets)):
            if stage > 0:
                state = self._refine(state, run, k)
            done = self._run_stage(state, run, budget, done)
            if run.stopped_by == 'time':
                break
        best, best_f, polished = self._conclude(state, run)
        return self._result(best, best_f, polished, run, info)

    def _begin(self, terrain: Terrain, start: np.ndarray, goal: np.ndarray,
               rng: np.random.Generator) -> SearchRun:
        """Budgets, deadlines, the first (coarse) encoding and the evaluator of a search."""
        cfg = self.config
        t0 = time.perf_counter()
        # The search stops at 85 % of the budget, leaving the rest for the final rescue.
        hard = t0 + cfg.time_budget_s if cfg.time_budget_s > 0 else math.inf
        deadline = t0 + 0.85 * cfg.time_budget_s if cfg.time_budget_s > 0 else math.inf
        schedule = self._schedule(terrain, start, goal)
        if len(schedule) > 1:
            budgets = [max(1, int(round(cfg.coarse_share * cfg.max_iterations)))]
            budgets.append(max(1, cfg.max_iterations - budgets[0]))
        else:
            budgets = [cfg.max_iterations]
        enc = PathEncoding(start, goal, schedule[0], terrain.shape,
                           lateral_extent=cfg.lateral_extent)
        decoder = make_decoder(cfg.decoder, terrain, cfg.decoder_options)
        ev = PathEvaluator(terrain, enc, decoder=decoder, margin=cfg.clearance_margin,
                           proximity_weight=cfg.proximity_weight,
                           turning_weight=cfg.turning_weight, inflate=cfg.inflate,
                           endpoint_radius=cfg.endpoint_radius)
        return SearchRun(terrain, start, goal, rng, schedule, budgets, deadline, hard, ev)

    def _refine(self, state: SearchState, run: SearchRun, k: int) -> SearchState:
        """From the coarse stage to ``k`` control points: the population re-encoded."""
        ev = run.ev
        enc = ev.encoding
        if state.best_fitness >= ev.penalty:
            # Start the fine stage from a collision-free route if one is near.
            g, f = ev.decoder.rescue(ev, state.best_genome, float(state.best_fitness), run.rng,
                                     run.deadline)
            state.offer_best(g[None], np.array([f]))
        # Keep the coarse stage's best: re-encoding may lose a little of it.
        run.kept = (float(state.best_fitness), enc, state.best_genome.copy())
        new_enc = PathEncoding(run.start, run.goal, k, run.terrain.shape,
                               lateral_extent=self.config.lateral_extent)
        pop = enc.reencode(state.population(), new_enc)
        best = enc.reencode(state.best_genome[None], new_enc)
        ev.set_encoding(new_enc)
        pop[0] = best[0]
        return self._start(ev.repair(pop), ev, run.rng)

    def _run_stage(self, state: SearchState, run: SearchRun, budget: int, done: int) -> int:
        """The iterations of one stage, until its budget, the patience or the deadline; returns
        the iterations done over all stages."""
        cfg = self.config
        total = sum(run.budgets)
        stall = 0
        best_seen = float(state.best_fitness)
        for _ in range(budget):
            self._iterate(state, run.ev, run.rng, done / max(total - 1, 1))
            done += 1
            run.generations += 1
            if cfg.local_every and run.generations % cfg.local_every == 0:
                self._memetic(state, run.ev)
            f = float(state.best_fitness)
            run.history.append(min(f, run.kept[0]) if run.kept is not None else f)
            if f < best_seen - 1e-9 * max(1.0, abs(best_seen)):
                best_seen = f
                stall = 0
            else:
                stall += 1
            if time.perf_counter() > run.deadline:
                run.stopped_by = 'time'
                break
            if stall >= cfg.patience:
                run.stopped_by = 'converged'
                break
        return done

    def _memetic(self, state: SearchState, ev: PathEvaluator) -> None:
        genomes, fitness = state.elite(self.config.local_count)
        tight = ev.tighten(genomes, ev.decoder.first_shrink)
        f = ev.score(tight).fitness
        better = f < fitness
        if better.any():
            state.inject(tight[better], f[better])
            state.offer_best(tight[better], f[better])

    def _conclude(self, state: SearchState, run: SearchRun) -> tuple[np.ndarray, float, int]:
        """The search's best: rescued if it collides, polished, or the coarse stage's best
        when that scores better."""
        ev = run.ev
        best, best_f = state.best_genome, float(state.best_fitness)
        if best_f >= ev.penalty:
            best, best_f = ev.decoder.rescue(ev, best, best_f, run.rng, run.hard)
        best, best_f, polished = self._polish(best, best_f, ev, run.hard)
        if run.kept is not None and run.kept[0] < best_f:
            best_f, enc, best = run.kept
            ev.set_encoding(enc)
        run.history.append(min(best_f, run.history[-1]) if run.history else best_f)
        return best, best_f, polished

    def _polish(self, genome: np.ndarray, fitness: float, ev: PathEvaluator,
                deadline: float) -> tuple[np.ndarray, float, int]:
        """Memetic rounds on the best alone, each kept only if it improves the fitness."""
        rounds = 0
        shrink: float | None = ev.decoder.first_shrink
        for _ in range(self.config.polish_rounds):
            if time.perf_counter() > deadline:
                break
            g = ev.tighten(genome[None], shrink)
            f = float(ev.score(g).fitness[0])
            if f < fitness - 1e-9:
                genome, fitness = g[0], f
                rounds += 1
                continue
            shrink = ev.decoder.next_shrink(shrink)
            if shrink is None:
                break
        return genome, fitness, rounds

    def _result(self, best: np.ndarray, best_f: float, polished: int, run: SearchRun,
                info: dict[str, Any]) -> tuple[np.ndarray, dict]:
        """The returned path of the best genome, and what the search did."""
        cfg = self.config
        ev = run.ev
        path = ev.final_path(best, cfg.output_spacing)
        final = score_polylines(run.terrain, [path], cfg.clearance_margin)[0]
        blocked = int(first_blocked_segment(run.terrain.unsafe_u8, path))
        info.update({
            'generations': run.generations,
            'evaluations': ev.evaluations,
            'best_fitness': best_f,
            'history': run.history,
            'stopped_by': run.stopped_by,
            'polish_rounds': polished,
            'unsafe_samples': int(final[1]),
            'collision_free': blocked < 0 and final[1] == 0,
            'first_blocked_segment': blocked,
            'control_polygon': ev.encoding.control_polygons(best[None])[0].tolist(),
        })
        return path, info
