"""Real-time figures of the learned planners: model inference and per-step latency, episodes.

Run ``python -m auv_planner_ros.training.latency`` (``--help`` for options). It prints,
on the default seabed (``generate_seabed(992, 0)``) and its five scenarios:

- the inference latency of the hybrid's model (features + compiled forward; all members of an
  ensemble) p50 / p99 / max, measured on the windows of a real episode;
- the hybrid's per-step latency p50 / p99 / max (everything one ``step()`` does, model
  included), from stepping each scenario by hand;
- per scenario: hybrid success, collision rate, length, length / Theta*'s, and the median
  ``plan()`` wall time over ``--repeats`` runs after a warm-up.

Timings are given as wall clock and as the thread's CPU time (``time.thread_time``): on a
shared machine the wall-clock tail is other processes' scheduling, the CPU time is this code's
cost. Report both, with the load average printed alongside.
"""
from __future__ import annotations

import argparse
import json
import os
import time
from typing import Any

import numpy as np

from ..core.metrics import evaluate_path
from ..core.planners import make_planner
from ..core.planners.hybrid import hybrid_predictor
from ..core.scenarios import SCENARIOS
from ..core.seabed import generate_seabed

__all__ = ['measure', 'main']


def _pct(xs: list[float]) -> dict[str, float]:
    a = np.asarray(xs) * 1e3
    return {'p50_ms': float(np.percentile(a, 50)), 'p99_ms': float(np.percentile(a, 99)),
            'max_ms': float(a.max()), 'n': int(len(a))}


def measure(*, size: int = 992, seed: int = 0, repeats: int = 3,
            params: dict[str, Any] | None = None) -> dict[str, Any]:
    params = params or {}
    terrain = generate_seabed(size, seed)
    hybrid = make_planner('hybrid_apf_st', **params)
    theta = make_planner('theta_star')
    pred = hybrid_predictor(hybrid.config)  # the model the hybrid's steps query
    pred.bind(terrain)
    out: dict[str, Any] = {'size': size, 'seed': seed, 'load_avg_1min': os.getloadavg()[0],
                           'scenarios': {}}
    infer: list[float] = []
    steps: list[float] = []
    infer_cpu: list[float] = []
    steps_cpu: list[float] = []
    for sc in SCENARIOS.values():
        hybrid.plan(terrain, sc.start, sc.goal)  # warm-up (compilation, caches)
        # Per-step latency, stepping by hand exactly as the node does.
        stepper = hybrid.make_stepper()
        stepper.reset(terrain, sc.start, sc.goal)
        traj = [np.asarray(sc.start, dtype=np.float64)]
        for _ in range(hybrid.config.max_steps):
            c0 = time.thread_time()
            t0 = time.perf_counter()
            o = stepper.step()
            steps.append(time.perf_counter() - t0)
            steps_cpu.append(time.thread_time() - c0)
            traj.append(o.position)
            if o.status.value != 'running':
                break
        w = pred.cfg.window
        arr = np.asarray(traj)
        for i in range(1, len(arr)):
            win = arr[max(0, i - w):i]
            c0 = time.thread_time()
            t0 = time.perf_counter()
            pred.predict(win, arr[0], np.asarray(sc.goal))
            infer.append(time.perf_counter() - t0)
            infer_cpu.append(time.thread_time() - c0)
        times = []
        cpu = []
        for _ in range(repeats):
            c0 = time.thread_time()
            res = hybrid.plan(terrain, sc.start, sc.goal)
            cpu.append(time.thread_time() - c0)
            times.append(res.time_s)
        m = evaluate_path(terrain, res.path, sc.goal, start=sc.start)
        ref = theta.plan(terrain, sc.start, sc.goal)
        ref_len = evaluate_path(terrain, ref.path, sc.goal).length if ref.success else float('nan')
        out['scenarios'][sc.name] = {
            'success': bool(res.success and m.success), 'collision_rate': m.collision_rate,
            'length': round(m.length, 2), 'theta_star_length': round(ref_len, 2),
            'length_ratio': round(m.length / ref_len, 4), 'median_time_s': float(np.median(times)),
            'median_cpu_s': float(np.median(cpu)),
            'steps': int(res.info.get('steps', 0)), 'fine_field': res.info.get('fine_field', '')}
    out['inference_wall'] = _pct(infer)
    out['inference_cpu'] = _pct(infer_cpu)
    out['hybrid_step_wall'] = _pct(steps)
    out['hybrid_step_cpu'] = _pct(steps_cpu)
    out['median_episode_s'] = float(np.median([s['median_time_s']
                                               for s in out['scenarios'].values()]))
    out['median_episode_cpu_s'] = float(np.median([s['median_cpu_s']
                                                   for s in out['scenarios'].values()]))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog='python -m auv_planner_ros.training.latency',
                                 description=__doc__.split('\n')[0])
    ap.add_argument('--size', type=int, default=992)
    ap.add_argument('--seed', type=int, default=0)
    ap.add_argument('--repeats', type=int, default=3)
    ap.add_argument('--weights', default='', help='weights file (default: the shipped one)')
    ap.add_argument('--param', action='append', default=[], metavar='KEY=VALUE',
                    help='extra hybrid_apf_st parameter (YAML value)')
    args = ap.parse_args(argv)
    import yaml

    params: dict[str, Any] = {}
    if args.weights:
        params['weights'] = args.weights
    for item in args.param:
        k, _, v = item.partition('=')
        params[k] = yaml.safe_load(v)
    print(json.dumps(measure(size=args.size, seed=args.seed, repeats=args.repeats,
                             params=params), indent=2))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
