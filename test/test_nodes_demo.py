"""``demo``: the graph started as processes reaches the goal, and the same seed gives the same
track however the machine's timing went (the vehicle model advances a fixed simulated period
per tick); the bag is finalised and no node process outlives the demo, also when a node dies
or the demo is sent SIGTERM. On a small seabed so that it stays quick."""
from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from auv_planner_ros.bag.reader import BagReader
from auv_planner_ros.core.errors import PlannerNotAvailable
from auv_planner_ros.core.metrics import evaluate_path
from auv_planner_ros.core.planners import planner_class

try:
    planner_class('hybrid_apf_st')
    from auv_planner_ros.ros import demo
    from auv_planner_ros.ros.launch import Launch
except (PlannerNotAvailable, ImportError) as e:  # pragma: no cover - depends on what is built
    pytest.skip(f'the demo cannot run here: {e}', allow_module_level=True)


@pytest.fixture
def launched(monkeypatch):
    """Every child process the demo starts, to check none is left running."""
    children = []
    real = Launch.start

    def start(self, name, params, **kw):
        children.append(real(self, name, params, **kw))
        return children[-1]
    monkeypatch.setattr(Launch, 'start', start)
    return children


def options(out, domain: int, **kw) -> argparse.Namespace:
    base = dict(out=str(out), terrain='seabed:0:160', scenario='long', rate_hz=50.0,
                time_scale=20.0, max_surge=1.0, timeout=120.0, record=False, domain_id=domain)
    return argparse.Namespace(**{**base, **kw})


def gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


def test_the_demo_reaches_the_goal_along_the_same_track_twice(tmp_path, ros_domain, launched):
    results = []
    for run in range(2):
        r = demo.run_demo(options(tmp_path / f'run{run}', ros_domain, record=run == 0),
                          ['demo'])
        s = r.summary
        assert s['state'] == 'reached' and s['success'], s
        assert s['collision_rate'] == 0.0, s
        # the track read from `plan` is the one the planner drove
        assert abs(s['length_m'] - s['reported_length_m']) < 2e-3, s
        assert s['ticks'] > 0 and 0.0 <= s['ticks_on_time_pct'] <= 100.0, s
        m = evaluate_path(demo.load_terrain('seabed:0:160'), r.track, r.track[-1])
        assert m.collision_rate == 0.0 and m.length * 1.0 == s['length_m']
        results.append(r)
    assert np.array_equal(results[0].track, results[1].track)
    assert results[0].summary['length_m'] == results[1].summary['length_m']
    bag = BagReader(tmp_path / 'run0' / 'bag')
    assert bag.complete and bag.message_count == results[0].summary['bag_messages']
    assert bag.counts['/goal_pose'] == 1 and bag.counts['/map'] == 1
    assert bag.counts['/cmd_vel'] > 0 and bag.counts['/plan'] > 0
    assert [c.name for c in launched] == ['map_publisher', 'hybrid_planner', 'recorder',
                                          'map_publisher', 'hybrid_planner']
    assert all(r.exit_codes == dict.fromkeys(r.exit_codes, 0) for r in results), \
        [r.exit_codes for r in results]
    assert all(gone(c.pid) for c in launched)


def test_a_node_that_dies_ends_the_demo_with_the_bag_closed(tmp_path, ros_domain, launched,
                                                            monkeypatch):
    real = demo.DemoDriver.send_goal

    def send_and_kill(self, goal_w):   # the planner dies as the drive begins
        real(self, goal_w)
        os.kill(next(c.pid for c in launched if c.name == 'hybrid_planner'), signal.SIGKILL)
    monkeypatch.setattr(demo.DemoDriver, 'send_goal', send_and_kill)
    r = demo.run_demo(options(tmp_path, ros_domain, record=True), ['demo'])
    assert r.summary == {}
    assert r.exit_codes == {'recorder': 0, 'hybrid_planner': -signal.SIGKILL,
                            'map_publisher': 0}, r.exit_codes
    assert all(gone(c.pid) for c in launched)
    bag = BagReader(tmp_path / 'bag')
    assert bag.complete and bag.counts['/goal_pose'] == 1


def test_sigterm_ends_the_demo_as_ctrl_c_does(tmp_path, ros_domain):
    """``kill`` (a service manager's stop, a CI timeout) during the drive: every node stopped,
    the recorder first so the bag is complete, the run so far summarised, exit status 1."""
    cmd = [sys.executable, '-m', 'auv_planner_ros.ros.demo', '--terrain', 'seabed:0:160',
           '--out', str(tmp_path), '--domain-id', str(ros_domain), '--time-scale', '2']
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env=dict(os.environ, PYTHONUNBUFFERED='1'))
    lines = []
    for line in proc.stdout:   # bounded by the demo's own start-up timeout
        lines.append(line)
        if 'goal sent' in line:
            break
    assert lines and 'goal sent' in lines[-1], ''.join(lines)
    children = [int(p) for p in
                Path(f'/proc/{proc.pid}/task/{proc.pid}/children').read_text().split()]
    # "goal sent" is printed as the goal is published: give the recorder, another process,
    # time to hear it (a stop at that very moment may lose it, which is not what is tested)
    time.sleep(1.0)
    proc.send_signal(signal.SIGTERM)
    out = ''.join(lines) + proc.communicate(timeout=120)[0]
    assert proc.returncode == 1, out
    assert 'demo: interrupted; stopping the nodes' in out
    assert 'demo summary (long scenario): interrupted' in out, out
    summary = json.loads((tmp_path / 'summary.json').read_text())
    assert summary['state'] == 'interrupted' and not summary['success'], summary
    assert len(children) == 3 and all(gone(pid) for pid in children), children
    bag = BagReader(tmp_path / 'bag')
    assert bag.complete and bag.counts['/goal_pose'] == 1
    assert bag.message_count == summary['bag_messages']
