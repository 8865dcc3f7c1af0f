"""What a planner node reports on ``diagnostics``: its level, message and key/values.

Built from the :class:`~.episode.EpisodeController` and the loop's
:class:`~.tick_stats.TickStats`; the node only wraps the result in a DiagnosticArray. The
message shows an error only while it is current: recovery (a plan adopted, the goal reached,
a planner rebuilt) clears it, the ``errors`` count keeps the history.
"""
from __future__ import annotations

import time
from typing import Any

import numpy as np

from .derived import derived_arrays
from .episode import EpisodeController
from .episode_types import State
from .geometry import path_length
from .tick_stats import TickStats

__all__ = ['diagnostic_values', 'diagnostic_level', 'diagnostic_message', 'terrain_bytes']


def terrain_bytes(terrain) -> int:
    """Bytes the map in use holds: its grid, the masks and fields cached on it and the
    arrays planners derived from it (``core.derived``)."""
    arrays = [v for v in vars(terrain).values() if isinstance(v, np.ndarray)]
    for v in vars(terrain).values():
        if isinstance(v, tuple):
            arrays += [a for a in v if isinstance(a, np.ndarray)]
    arrays += derived_arrays(terrain)
    seen: set[int] = set()
    total = 0
    for a in arrays:
        base = a if a.base is None else a.base
        if id(base) not in seen and isinstance(base, np.ndarray):
            seen.add(id(base))
            total += base.nbytes
    return total


def diagnostic_level(ctrl: EpisodeController) -> str:
    """'error', 'warn' or 'ok'."""
    if ctrl.state is State.ERROR:
        return 'error'
    if ctrl.state is State.STUCK or (ctrl.errors.last and ctrl.state in (
            State.WAITING_FOR_GOAL, State.WAITING_FOR_MAP)):
        return 'warn'
    return 'ok'


def diagnostic_message(ctrl: EpisodeController) -> str:
    return ctrl.state.value + (f': {ctrl.errors.last}' if ctrl.errors.last else '')


def _episode_values(ctrl: EpisodeController) -> dict[str, Any]:
    vals: dict[str, Any] = {}
    t, ep = ctrl.terrain, ctrl.active or ctrl.pending
    src = ctrl.pose_source
    if t is not None and src.placed:
        vals['position_m'] = f'{src.model.state.x:.3f} {src.model.state.y:.3f}'
        vals['yaw_rad'] = f'{src.model.state.yaw:.3f}'
    if t is not None:
        vals['map'] = f'{t.width}x{t.height} @ {t.resolution:g} m, tau {t.tau:g}'
        vals['map_origin_m'] = '{:.3f} {:.3f}'.format(*t.origin)
    if ep is None or t is None:
        return vals
    res = t.resolution
    vals['goal_m'] = ' '.join(f'{v:.2f}' for v in ep.goal_world)
    vals['plan_time_s'] = f'{ep.plan_time_s:.4f}'
    vals['plan_cpu_s'] = f'{ep.plan_cpu_s:.4f}'
    vals['track_length_m'] = f'{path_length(ctrl.track.points) * res:.3f}'
    if ep.reference is not None:
        vals['law_steps'] = ep.reference.steps
        vals['reanchors'] = ep.reference.reanchors
    elif ep.law_status is not None:
        vals['law_steps'] = ep.law_steps
    if ctrl.track.n:
        d = float(np.hypot(*(ctrl.track.points[-1] - ep.goal))) * res
        vals['distance_to_goal_m'] = f'{d:.3f}'
    vals['episode_time_s'] = f'{time.monotonic() - ep.t_start:.3f}'
    return vals


def diagnostic_values(ctrl: EpisodeController, stats: TickStats, *, planner: str,
                      counters: dict[str, int]) -> dict[str, str]:
    """Every key/value of the status (strings), ``counters`` being the node's input counts."""
    ep = ctrl.active
    step_p99 = 0.0 if ep is None else ep.law_step_p99_ms
    if ep is not None and ep.reference is not None and ep.reference.step_times:
        step_p99 = float(np.percentile(np.fromiter(ep.reference.step_times, float), 99)) * 1e3
    src = ctrl.pose_source
    pose = src.pose(time.monotonic(), ctrl.options.node.odom_timeout)
    vals: dict[str, Any] = {
        'state': ctrl.state.value,
        'planner': planner,
        'last_error': ctrl.errors.last,
        'errors': ctrl.errors.count,
        'rate_hz': f'{ctrl.options.node.rate_hz:g}',
        **stats.values(),
        'law_step_p99_ms': f'{step_p99:.4f}',
        **counters,
        'goals_rejected': ctrl.goals_rejected,
        'odom_rejected': src.rejected,
        'last_odom_error': src.last_rejection(),
        'pose_source': pose.source if pose is not None else 'none',
        'track_unsafe_points': ctrl.unsafe_track_points,
        'surge_limiter_stops': ctrl.limiter.stops,
        'warm_up': ctrl.warm_state,
        'replans': ctrl.replans,
        'maps_kept_plan': ctrl.maps_kept,
        'map_bytes': 0 if ctrl.terrain is None else terrain_bytes(ctrl.terrain),
        **_episode_values(ctrl),
    }
    return {k: str(v) for k, v in vals.items()}
