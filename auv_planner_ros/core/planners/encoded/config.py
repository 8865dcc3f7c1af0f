"""The options every encoded metaheuristic shares, with each decoder's options nested."""
from __future__ import annotations

from dataclasses import dataclass

from .evaluator import DECODERS
from .spline import SplineOptions
from .waypoints import WaypointOptions
from ...errors import ParameterError
from ...params import options, param

__all__ = ['MetaheuristicConfig']


@dataclass(frozen=True)
class MetaheuristicConfig:
    """Options of the driver, the encoding and the fitness; ``waypoints`` and ``spline`` hold
    the options of the decoder of that name (flat parameter names: :func:`core.params.options`).
    """
    population: int = param(30, 'candidates per generation (swarm / colony size)', low=4,
                            high=2000)
    max_iterations: int = param(150, 'iteration budget over all coarse-to-fine stages', low=1)
    time_budget_s: float = param(0.9, 'wall-time budget of one search in seconds (a restart gets '
                                 'its own); 0 = iterations only '
                                 '(results are seed-deterministic unless this budget stops '
                                 'the search)', low=0.0)
    patience: int = param(40, 'stop a stage after this many iterations without improvement',
                          low=1)
    control_points: int = param(0, 'free control points K; 0 = adapt to the terrain', low=0,
                                high=200)
    min_control_points: int = param(4, 'smallest adaptive K', low=1, high=200)
    max_control_points: int = param(18, 'largest adaptive K', low=1, high=200)
    coarse_to_fine: bool = param(True, 'search with about K/2 control points first, then K')
    coarse_share: float = param(0.4, 'share of the iteration budget for the coarse stage',
                                low=0.0, high=1.0)
    lateral_extent: float = param(0.6, 'lateral search bound as a share of the start-goal '
                                  'distance', low=0.01, high=5.0)
    clearance_margin: float = param(3.0, 'clearance (cells) below which the path pays a '
                                    'deficit and repair pushes it out', low=0.0, high=100.0)
    decoder: str = param('waypoints', 'genome to path: waypoints (polyline through the '
                         'points, blocked legs split at snapped midpoints, string-pulled, '
                         'corners rounded) or spline (clamped cubic B-spline)',
                         choices=tuple(DECODERS))
    waypoints: WaypointOptions = options(WaypointOptions)
    spline: SplineOptions = options(SplineOptions)
    inflate: float = param(0.0, 'while searching, cells this close to unsafe ground count as '
                           'collisions (narrow pinches look closed); 0 = the true mask only',
                           low=0.0, high=50.0)
    endpoint_radius: float = param(40.0, 'within this distance of start and goal the search '
                                   'keeps narrow approach channels open (no inflation; split '
                                   'points may use any safe cell)', low=0.0)
    proximity_weight: float = param(1.0, 'fitness weight of the clearance deficit', low=0.0)
    turning_weight: float = param(2.0, 'fitness weight of turning (cells per radian): of the '
                                  'decoded polyline, or of the spline control polygon',
                                  low=0.0)
    local_every: int = param(5, 'memetic step every this many iterations (0 = never)', low=0)
    local_count: int = param(3, 'best candidates improved by each memetic step (waypoint '
                             'decoder: write-back of the taut decoded path)', low=1)
    polish_rounds: int = param(30, 'final memetic rounds on the best candidate, each kept '
                               'only if it improves the fitness', low=0)
    output_spacing: float = param(1.0, 'arc-length spacing (cells) of the returned path',
                                  low=0.05, high=10.0)
    restarts: int = param(2, 'fresh searches (a new initial population, the same seed stream, '
                          'the full budgets again) while the best path still touches unsafe '
                          'ground', low=0, high=20)
    return_colliding: bool = param(False, 'when the best path of every search still touches '
                                   'unsafe ground, return it as a success (the protocol of the '
                                   'paper, whose metaheuristic rows collide) instead of failing')

    def check(self) -> None:
        if self.min_control_points > self.max_control_points:
            raise ParameterError('min_control_points must not exceed max_control_points')
        if self.inflate >= self.clearance_margin and self.inflate > 0:
            raise ParameterError('inflate must be below clearance_margin')

    @property
    def decoder_options(self) -> WaypointOptions | SplineOptions:
        """The options of the chosen decoder (each group is named after its decoder)."""
        return getattr(self, self.decoder)
