"""The stepping laws' paths, bit for bit, against a golden file recorded from an earlier version.

Every reactive planner (and the hybrid's two ablations: without the model, and the paper's law
without the shield) on the default seabed's five scenarios and on a held-out seabed (seed 7,
256 x 256), as ``plan()`` rolls them out; and each stepper once in closed loop on the
held-out seabed, fed a slightly displaced measured position and its own velocity every step
(the node's use). A change to the stepping code that moves any path by one bit shows here; a
change meant to move them regenerates the file and says so in its commit:

    .venv/bin/python test/test_stepper_golden.py --write
"""
from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path
import sys

import numpy as np
import pytest

from auv_planner_ros.core.geometry import path_length
from auv_planner_ros.core.planners import make_planner
from auv_planner_ros.core.planners.base import StepStatus
from auv_planner_ros.core.scenarios import scaled_scenario, SCENARIOS
from auv_planner_ros.core.seabed import generate_seabed

GOLDEN = Path(__file__).resolve().parent / 'data' / 'stepper_golden.json'

VARIANTS: dict[str, tuple[str, dict]] = {
    'apf': ('apf', {}),
    'apf_astar': ('apf_astar', {}),
    'theta_star_apf': ('theta_star_apf', {}),
    'st_transformer': ('st_transformer', {}),
    'hybrid_apf_st': ('hybrid_apf_st', {}),
    'hybrid_apf_st w2=0': ('hybrid_apf_st', {'w2': 0.0}),
    'hybrid_apf_st shield=False': ('hybrid_apf_st', {'shield': False}),
    'greedy_heading': ('greedy_heading', {}),
}
SEABEDS = {'seabed:0:992': (992, 0), 'seabed:7:256': (256, 7)}
CLOSED_LOOP_STEPS = 400


def _digest(path: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(path, dtype=np.float64).tobytes()).hexdigest()


def _record(path: np.ndarray, info: dict, ok: bool) -> dict:
    # The stepper's counters too (wall times, '*_s', are not the law's).
    stats = {k: round(v, 9) if isinstance(v, float) else v for k, v in info.items()
             if isinstance(v, (bool, int, float, str)) and not k.endswith('_s')}
    return {'sha256': _digest(path), 'points': int(len(path)),
            'length': round(float(path_length(path)), 9), 'success': bool(ok), 'info': stats}


def _closed_loop(planner, terrain, start, goal) -> np.ndarray:
    """Each step is handed the last position displaced by a small deterministic offset and
    the last velocity, as a node feeding back odometry does."""
    if hasattr(planner, 'plan_guide'):
        stepper = planner.make_stepper(planner.plan_guide(terrain, start, goal).path)
    else:
        stepper = planner.make_stepper()
    stepper.reset(terrain, start, goal, seed=3)
    points = [np.asarray(start, dtype=np.float64)]
    pos, vel = stepper.position, stepper.velocity
    for k in range(CLOSED_LOOP_STEPS):
        offset = 0.05 * np.array((math.sin(0.7 * k), math.cos(1.3 * k)))
        out = stepper.step(pos + offset, vel)
        points.append(out.position)
        pos, vel = out.position, out.velocity
        if out.status is not StepStatus.RUNNING:
            break
    return np.array(points)


def compute() -> dict[str, dict]:
    result: dict[str, dict] = {}
    for spec, (size, seed) in SEABEDS.items():
        terrain = generate_seabed(size, seed)
        for label, (name, params) in VARIANTS.items():
            planner = make_planner(name, **params)
            for sc in SCENARIOS.values():
                s = scaled_scenario(sc, terrain.shape)
                res = planner.plan(terrain, s.start, s.goal, seed=0)
                result[f'{spec} {label} {sc.name}'] = _record(res.path, res.info, res.success)
            if size == 256:
                s = scaled_scenario(SCENARIOS['medium'], terrain.shape)
                path = _closed_loop(planner, terrain, s.start, s.goal)
                result[f'{spec} {label} closed-loop'] = {'sha256': _digest(path),
                                                         'points': int(len(path))}
    return result


@pytest.fixture(scope='module')
def measured() -> dict[str, dict]:
    return compute()


def test_every_stepper_path_matches_the_golden_file(measured):
    golden = json.loads(GOLDEN.read_text())
    assert sorted(measured) == sorted(golden)
    changed = [k for k in golden if measured[k] != golden[k]]
    assert not changed, f'paths changed: {changed}'


if __name__ == '__main__':
    if sys.argv[1:] != ['--write']:
        sys.exit('usage: test_stepper_golden.py --write')
    GOLDEN.write_text(json.dumps(compute(), indent=1, sort_keys=True) + '\n')
    print(f'wrote {GOLDEN}')
