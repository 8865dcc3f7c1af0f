"""The options of a planner node, as core configs: the node's own, plus the vehicle's and the
follower's it exposes (declared once, in ``VehicleConfig`` / ``FollowerConfig``).

:func:`node_param_specs` lists them all (the ROS node declares exactly these);
:class:`DriveOptions` is the validated set the episode controller reads.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
import math
from typing import Any, Mapping

from .follower import FollowerConfig
from .params import build_config, param, param_specs, ParamSpec
from .vehicle import VehicleConfig

__all__ = ['NodeConfig', 'DriveOptions', 'node_param_specs', 'VEHICLE_OPTIONS',
           'FOLLOWER_OPTIONS']

# Node parameters taken from the core configs (same names, defaults, ranges)
VEHICLE_OPTIONS = ('max_surge', 'max_yaw_rate', 'max_surge_accel', 'max_yaw_accel')
FOLLOWER_OPTIONS = {'look_ahead': 'pure-pursuit look-ahead distance (m; at least one cell)',
                    'compensate_current': 'with a currents input: steer the crab heading whose '
                    'water velocity plus the current points along the path'}


@dataclass(frozen=True)
class NodeConfig:
    """The node's own options (metres, seconds); vehicle and follower options come from
    ``VehicleConfig`` / ``FollowerConfig`` (:func:`node_param_specs`)."""

    start: list = param([], '[x, y] or [x, y, yaw] start (metres, radians; map frame) of the '
                        'kinematic model, used when no odometry is fresh (empty: odometry '
                        'required)')
    tau: float = param(0.6, 'unsafe threshold on elevation = map cell value / 100', low=1e-3,
                       high=0.999)
    goal_tolerance: float = param(2.0, 'the goal counts as reached within this distance (m)',
                                  low=1e-3, high=1e6)
    rate_hz: float = param(20.0, 'control loop rate: one planner tick and one cmd_vel per '
                           'period (Hz)', low=0.1, high=1000.0)
    plan_rate_hz: float = param(2.0, 'rate of plan refreshes (Hz); 0 publishes only when a new '
                                'plan is made', low=0.0, high=100.0)
    odom_timeout: float = param(0.5, 'odometry older than this (s) is stale; the node then '
                                'drives its kinematic model', low=1e-3, high=60.0)
    reanchor_distance: float = param(1.5, 'with odometry: re-anchor the reactive law at the '
                                     'measured pose when it is this far off the trail (m)',
                                     low=1e-3, high=1e6)
    time_scale: float = param(1.0, 'simulated seconds per tick period for the kinematic model '
                              '(demo: run faster than real time; the law runs in steps of at '
                              'most 0.1 s simulated, which above 100x no longer fits a tick)',
                              low=1e-3, high=100.0)
    steps_per_tick: int = param(40, 'most reactive-law steps per tick (bounds the tick cost)',
                                low=1, high=100000)
    step_budget_ms: float = param(1.0, 'wall-time budget of the reactive-law steps of one tick '
                                  '(ms)', low=0.01, high=1000.0)
    predict_horizon: float = param(0.0, 'how far ahead of the vehicle the reactive law runs (m); '
                                   '0 = all the way to the goal', low=0.0, high=1e9)
    late_fraction: float = param(0.5, 'a tick starting more than this fraction of a period '
                                 'after its slot counts as late', low=0.01, high=10.0)
    seed: int = param(0, 'seed of the planner randomness', low=0, high=2 ** 31 - 1)
    frame_id: str = param('map', 'map frame, used when the map message has none')
    warm_up: bool = param(True, "compile the planner's kernels before the first plan, off "
                          'the control thread')


def node_param_specs() -> list[ParamSpec]:
    """Every node option: NodeConfig's, then the vehicle's and the follower's it exposes."""
    vehicle = [s for s in param_specs(VehicleConfig) if s.name in VEHICLE_OPTIONS]
    follower = [dataclasses.replace(s, description=FOLLOWER_OPTIONS[s.name])
                for s in param_specs(FollowerConfig) if s.name in FOLLOWER_OPTIONS]
    return param_specs(NodeConfig) + vehicle + follower


@dataclass(frozen=True)
class DriveOptions:
    """A validated node parameter set, split by owner."""

    node: NodeConfig
    vehicle: VehicleConfig
    look_ahead: float   # metres
    compensate_current: bool = True

    @classmethod
    def from_values(cls, values: Mapping[str, Any]) -> 'DriveOptions':
        own = {s.name for s in param_specs(NodeConfig)}
        node = build_config(NodeConfig, {k: v for k, v in values.items() if k in own})
        vehicle = build_config(VehicleConfig, {k: values[k] for k in VEHICLE_OPTIONS
                                               if k in values})
        return cls(node, vehicle, float(values.get('look_ahead',
                                                   FollowerConfig().look_ahead)),
                   bool(values.get('compensate_current', True)))

    @property
    def period(self) -> float:
        return 1.0 / self.node.rate_hz

    @property
    def lead(self) -> float:
        """How far ahead (m) the reactive law is rolled out."""
        h = self.node.predict_horizon
        return h if h > 0 else math.inf
