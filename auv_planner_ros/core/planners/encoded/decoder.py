"""What a decoder is: the map from a genome's control points to the path that is scored.

A decoder is an object with its own options (a frozen dataclass of :func:`core.params.param`
fields, nested in the planner's config). The evaluator hands it batches of control polygons
``[start, c_1 .. c_K, goal]`` and itself (for the encoding, the search mask and the margin);
the driver asks it for the memetic step, the final path, and a rescue of a best that still
collides.
"""
from __future__ import annotations

import abc
from typing import Any, ClassVar, TYPE_CHECKING

import numpy as np

from .encoding import PathEncoding
from ...terrain import Terrain

if TYPE_CHECKING:
    from .evaluator import PathEvaluator

__all__ = ['Decoder']


class Decoder(abc.ABC):
    """One genome-to-path decoding, bound to a terrain and its options."""

    name: ClassVar[str] = ''
    Options: ClassVar[type]

    def __init__(self, terrain: Terrain, options: Any = None) -> None:
        self.terrain = terrain
        self.options = options if options is not None else self.Options()

    @abc.abstractmethod
    def bounds(self, encoding: PathEncoding) -> tuple[float, int]:
        """(longest decoded path, most corners) over every genome of the encoding: what the
        collision penalty must exceed."""

    @abc.abstractmethod
    def raw_scores(self, ev: 'PathEvaluator', ctrl: np.ndarray) -> np.ndarray:
        """(P, 5) for (P, K + 2, 2) control polygons: length, unsafe samples, samples,
        clearance deficit, turning."""

    @abc.abstractmethod
    def polylines(self, ev: 'PathEvaluator', ctrl: np.ndarray) -> list[np.ndarray]:
        """The polylines :meth:`raw_scores` scores, one per control polygon."""

    def repair(self, ev: 'PathEvaluator', genomes: np.ndarray) -> np.ndarray:
        """New candidates moved out of the clearance deficit (none: the decode repairs)."""
        return genomes

    @abc.abstractmethod
    def tighten(self, ev: 'PathEvaluator', genomes: np.ndarray, shrink: float) -> np.ndarray:
        """The memetic step on the best candidates; the caller keeps what scores better."""

    @property
    def first_shrink(self) -> float:
        """The shrink of the first polishing round."""
        return 0.0

    @abc.abstractmethod
    def next_shrink(self, shrink: float) -> float | None:
        """The shrink of the next polishing round after one that brought nothing, or None
        when another round cannot help."""

    @abc.abstractmethod
    def final_path(self, ev: 'PathEvaluator', genome: np.ndarray, spacing: float) -> np.ndarray:
        """The returned path of a genome, from start to goal, every ``spacing`` cells."""

    def rescue(self, ev: 'PathEvaluator', genome: np.ndarray, fitness: float,
               rng: np.random.Generator, deadline: float) -> tuple[np.ndarray, float]:
        """A best that still collides, moved off the collision if this decoder can (by
        default it cannot: the genome comes back as it is)."""
        return genome, fitness
