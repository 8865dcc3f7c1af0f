"""The batch evaluator: decodes and scores whole populations of one encoding on one terrain.

Every candidate is decoded by the planner's decoder (:mod:`.waypoints` or :mod:`.spline`) and
scored by the compiled kernels of :mod:`.scoring`::

    fitness = length + w_turn * turning + w_prox * deficit + penalty * unsafe_samples

``penalty`` exceeds the largest value the other terms can take for any candidate of the
encoding (every decoded path's length, turning and deficit are bounded by the encoding's size
and the decoder's bounds), so any colliding candidate scores worse than any collision-free one
however long, while fewer unsafe samples still rank better than more.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from .decoder import Decoder
from .encoding import PathEncoding
from .scoring import BatchScore
from .spline import SplineDecoder
from .waypoints import WaypointDecoder
from ...terrain import Terrain

__all__ = ['DECODERS', 'make_decoder', 'PathEvaluator']

DECODERS: dict[str, type[Decoder]] = {'waypoints': WaypointDecoder, 'spline': SplineDecoder}


def make_decoder(name: str, terrain: Terrain, options: Any = None) -> Decoder:
    """The decoder called ``name`` on a terrain, with its options (default ones when None)."""
    if name not in DECODERS:
        raise ValueError(f'decoder must be one of {tuple(DECODERS)}, got {name!r}')
    return DECODERS[name](terrain, options)


class PathEvaluator:
    """Scores and repairs whole populations of one encoding on one terrain.

    ``decoder`` is a :class:`~.decoder.Decoder` or a decoder name (default options).
    :meth:`polylines` returns exactly the polylines :meth:`score` scores; ``evaluations``
    counts every candidate scored.
    """

    def __init__(self, terrain: Terrain, encoding: PathEncoding, *,
                 decoder: Decoder | str = 'waypoints', margin: float = 3.0,
                 proximity_weight: float = 1.0, turning_weight: float = 2.0,
                 inflate: float = 0.0, endpoint_radius: float = 40.0) -> None:
        self.decoder = make_decoder(decoder, terrain) if isinstance(decoder, str) else decoder
        self.terrain = terrain
        self.inflate = float(inflate)
        self.endpoint_radius = float(endpoint_radius)
        self.blocked = self._search_mask(terrain, encoding)
        self.margin = float(margin)
        self.proximity_weight = float(proximity_weight)
        self.turning_weight = float(turning_weight)
        self.evaluations = 0
        self.set_encoding(encoding)

    def _search_mask(self, terrain: Terrain, encoding: PathEncoding) -> np.ndarray:
        """The mask whose samples count as collisions while searching (uint8).

        With ``inflate > 0``, cells within ``inflate`` of unsafe ground count too, except near
        the start and goal (within ``endpoint_radius``, where narrow approach channels must stay
        open): a gap too narrow then looks closed, so the search does not settle on a path that
        clips its corners. The returned path is always judged on the
        true unsafe mask.
        """
        if self.inflate <= 0:
            return terrain.unsafe_u8
        mask = terrain.unsafe | (terrain.clearance <= self.inflate)
        h, w = terrain.shape
        r = self.endpoint_radius
        for p in (encoding.start, encoding.goal):
            r0, r1 = max(int(p[1] - r), 0), min(int(p[1] + r) + 1, h)
            c0, c1 = max(int(p[0] - r), 0), min(int(p[0] + r) + 1, w)
            yy, xx = np.ogrid[r0:r1, c0:c1]
            near = (yy - p[1]) ** 2 + (xx - p[0]) ** 2 <= r * r
            mask[r0:r1, c0:c1][near] = terrain.unsafe[r0:r1, c0:c1][near]
        return np.ascontiguousarray(mask, dtype=np.uint8)

    def set_encoding(self, encoding: PathEncoding) -> None:
        self.encoding = encoding
        lmax, corners = self.decoder.bounds(encoding)
        samples = 2.0 * lmax + 2.0
        # Upper bounds of the other terms over every candidate of the encoding: length;
        # turning (at most pi per corner); deficit (at most the margin per 0.5-cell sample).
        bound = (lmax + self.turning_weight * math.pi * corners
                 + self.proximity_weight * self.margin * 0.5 * samples)
        self.penalty = float(bound + 1.0)

    def fitness_of(self, raw: np.ndarray) -> np.ndarray:
        """Fitness of (P, 5) raw scores (see the module docstring)."""
        return (raw[:, 0] + self.turning_weight * raw[:, 4] + self.proximity_weight * raw[:, 3]
                + self.penalty * raw[:, 1])

    def genomes(self, genomes: np.ndarray) -> np.ndarray:
        """A (P, 2K) float64 copy of a batch."""
        return np.array(genomes, dtype=np.float64).reshape(-1, self.encoding.dim)

    def control_polygons(self, genomes: np.ndarray) -> np.ndarray:
        """(P, K + 2, 2) contiguous control polygons of a batch."""
        g = np.asarray(genomes, dtype=np.float64).reshape(-1, self.encoding.dim)
        return np.ascontiguousarray(self.encoding.control_polygons(g))

    def raw_scores(self, genomes: np.ndarray) -> np.ndarray:
        """(P, 5): length, unsafe samples, samples, clearance deficit, turning.

        Turning is the control polygon's (spline decoder) or the decoded polyline's (waypoint
        decoder).
        """
        ctrl = self.control_polygons(genomes)
        out = self.decoder.raw_scores(self, ctrl)
        self.evaluations += ctrl.shape[0]
        return out

    def score(self, genomes: np.ndarray) -> BatchScore:
        """Decode and score a (P, 2K) batch."""
        raw = self.raw_scores(genomes)
        return BatchScore(self.fitness_of(raw), raw[:, 0], raw[:, 1], raw[:, 2], raw[:, 3],
                          raw[:, 4])

    def polylines(self, genomes: np.ndarray) -> list[np.ndarray]:
        """The polylines :meth:`score` scores for this batch, one per genome."""
        return self.decoder.polylines(self, self.control_polygons(genomes))

    def repair(self, genomes: np.ndarray) -> np.ndarray:
        """New candidates after the decoder's repair (a copy)."""
        return self.decoder.repair(self, self.genomes(genomes))

    def tighten(self, genomes: np.ndarray, shrink: float) -> np.ndarray:
        """The decoder's memetic step on a batch (a copy); keep a result only if it scores
        better."""
        return self.decoder.tighten(self, self.genomes(genomes), shrink)

    def final_path(self, genome: np.ndarray, spacing: float) -> np.ndarray:
        """The returned path of a genome: decoded, smoothed, resampled, still free."""
        return self.decoder.final_path(self, genome, spacing)
