"""The encoded metaheuristics' shared machinery: GA, PSO and BCO search one space.

GA, PSO and BCO search the same space with the same fitness, so they differ only in how they
move candidates. By concern:

- :mod:`.encoding` -- the genome: ``K`` control points in the start-goal frame;
  :mod:`.bspline` -- the clamped B-spline basis both the encoding and the spline decoder use;
- :mod:`.decoder` -- what a decoder is; :mod:`.waypoints` (the default) and :mod:`.spline` --
  the two decoders, each with its own options nested in the planner's config;
- :mod:`.scoring` -- the compiled collision, clearance and turning kernels;
- :mod:`.evaluator` -- the batch evaluator and the fitness;
- :mod:`.population` -- the first population and the terrain-adaptive ``K``;
- :mod:`.config` and :mod:`.driver` -- the shared options and the driver's stages.

Polyline smoothing (shared with ACO) is :mod:`core.smoothing`.
"""
from .bspline import bspline_basis, clamped_knots, compact_basis, spline_degree
from .config import MetaheuristicConfig
from .decoder import Decoder
from .driver import EncodedPlanner, SearchRun, SearchState
from .encoding import PathEncoding
from .evaluator import DECODERS, make_decoder, PathEvaluator
from .population import adaptive_control_points, initial_population, straight_line_crossings
from .scoring import BatchScore, score_polylines
from .spline import SplineDecoder, SplineOptions
from .waypoints import snap_fields, WaypointDecoder, WaypointOptions

__all__ = ['spline_degree', 'clamped_knots', 'bspline_basis', 'compact_basis', 'PathEncoding',
           'BatchScore', 'score_polylines', 'Decoder', 'WaypointDecoder', 'WaypointOptions',
           'SplineDecoder', 'SplineOptions', 'snap_fields', 'DECODERS', 'make_decoder',
           'PathEvaluator', 'straight_line_crossings', 'adaptive_control_points',
           'initial_population', 'MetaheuristicConfig', 'SearchState', 'SearchRun',
           'EncodedPlanner']
