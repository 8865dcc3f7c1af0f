"""The ``currents`` topic end to end: a bag holding a map, a 0.5 V crossflow and a goal is
replayed into ``hybrid_planner`` running on its own vehicle model, which drifts with the water
(ground velocity = body velocity + current). With drift compensation (the follower's crab
heading) the track stays within 2 cells of the straight line to the goal; without it the same
run drifts downstream of the line."""
from __future__ import annotations

from pathlib import Path

from geometry_msgs.msg import PoseStamped
from node_harness import NodeProcess, plan_points, Probe
import numpy as np
import pytest
from rclpy.serialization import serialize_message

from auv_planner_ros.bag.writer import BagWriter
from auv_planner_ros.core.currents import uniform
from auv_planner_ros.core.errors import PlannerNotAvailable
from auv_planner_ros.core.planners import planner_class
from auv_planner_ros.core.terrain import Terrain
from auv_planner_ros.ros.conversions import currents_image, occupancy_grid_from_terrain

try:
    planner_class('hybrid_apf_st')
except PlannerNotAvailable as e:  # pragma: no cover - depends on what is built
    pytest.skip(f'hybrid_apf_st is not built yet: {e}', allow_module_level=True)

LATCHED = {'history': 'keep_last', 'depth': 1, 'reliability': 'reliable',
           'durability': 'transient_local', 'deadline': {'sec': 0, 'nsec': 0},
           'lifespan': {'sec': 0, 'nsec': 0}, 'liveliness': 'automatic',
           'liveliness_lease_duration': {'sec': 0, 'nsec': 0},
           'avoid_ros_namespace_conventions': False}
T0 = 1_700_000_000_000_000_000
START, GOAL = (3.0, 14.0), (36.0, 14.0)
SPEED = 1.0  # max_surge, m/s: the crossflow is half of it


def mission_bag(path: Path) -> Path:
    terrain = Terrain(np.zeros((40, 40)))
    goal = PoseStamped()
    goal.header.frame_id = 'map'
    goal.pose.position.x, goal.pose.position.y = GOAL
    goal.pose.orientation.w = 1.0
    with BagWriter(path) as w:
        w.add_topic('/map', 'nav_msgs/msg/OccupancyGrid', offered_qos_profiles=[LATCHED])
        w.add_topic('/currents', 'sensor_msgs/msg/Image', offered_qos_profiles=[LATCHED])
        w.add_topic('/goal_pose', 'geometry_msgs/msg/PoseStamped')
        w.write('/map', serialize_message(occupancy_grid_from_terrain(terrain)), T0)
        w.write('/currents', serialize_message(currents_image(
            uniform(terrain.shape, 0.5 * SPEED, 90.0))), T0 + 1_000_000)
        w.write('/goal_pose', serialize_message(goal), T0 + 300_000_000)
    return path


def fly(domain: int, tmp: Path, bag: Path, compensate: bool) -> tuple[dict, np.ndarray]:
    # the law without its learned term: what is compared is the follower's compensation, and
    # a learned heading that reads the drifted trail would steer part of the drift back
    node = NodeProcess('hybrid_planner', domain, tmp,
                       {'start': list(START), 'rate_hz': 40.0, 'time_scale': 8.0,
                        'max_surge': SPEED, 'compensate_current': compensate,
                        'planner.w2': 0.0})
    probe = Probe(domain, 'hybrid_planner')
    try:
        assert probe.wait_for_target(60.0), node.output()
        rep = NodeProcess('replay', domain, tmp,
                          {'bag': str(bag), 'delay': 0.2, 'wait_for_subscribers': 20.0})
        # generous: a cold numba cache compiles the hybrid's kernels first (minutes under load)
        probe.wait_status(lambda s: s.get('state') in ('reached', 'stuck'), 180.0)
        probe.spin_for(0.6)
        rep.stop()
        status = probe.status()
        assert status.get('state') in ('reached', 'stuck'), (status, node.output()[-2000:])
        return status, plan_points(probe.plans[-1])
    finally:
        probe.close()
        node.stop()


def cross_track(track: np.ndarray) -> np.ndarray:
    """Distance (cells) of each track point from the start-goal line (y = START[1])."""
    return np.abs(track[:, 1] - START[1])


def test_crossflow_compensated_holds_the_line_and_uncompensated_drifts(ros_domains, tmp_path):
    bag = mission_bag(tmp_path / 'crossflow')
    on_status, on = fly(ros_domains.take(), tmp_path, bag, True)
    off_status, off = fly(ros_domains.take(), tmp_path, bag, False)
    assert on_status['state'] == 'reached', on_status
    assert np.hypot(*(on[-1] - GOAL)) <= 2.0
    assert cross_track(on).max() <= 2.0, cross_track(on).max()
    # uncompensated, the bow points along the line and the water carries the vehicle off it
    # (+y, downstream): pure pursuit only steers back once the offset shows
    assert cross_track(off).mean() > 2.0 * cross_track(on).mean() + 0.5, \
        (cross_track(off).mean(), cross_track(on).mean(), off_status)
    assert (off[:, 1] - START[1]).mean() > 0.0


def test_map_publisher_sends_a_time_varying_field_as_stamped_snapshots(tmp_path, ros_domain):
    """A double gyre with a 40 s period and ``currents_step`` 5: each publication is the latched
    series of 8 snapshots 5 s apart, each the field at its stamp, which a subscriber that joins
    later still receives whole."""
    from sensor_msgs.msg import Image

    from auv_planner_ros.core.currents import double_gyre
    from auv_planner_ros.ros.currents_input import CURRENTS_QOS

    proc = NodeProcess('map_publisher', ros_domain, tmp_path,
                       {'terrain': 'seabed', 'size': 48, 'currents': 'double_gyre:0.5:40',
                        'currents_step': 5.0})
    probe = Probe(ros_domain, 'map_publisher')
    got: list[Image] = []
    try:
        assert probe.wait_status(lambda s: s.get('publications') == '1', 30.0), proc.output()
        probe.node.create_subscription(Image, 'currents', got.append, CURRENTS_QOS)
        assert probe.spin_until(lambda: len(got) >= 8, 20.0), (len(got), proc.output())
    finally:
        probe.close()
        proc.stop()
    stamps = np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in got[:8]])
    np.testing.assert_allclose(np.diff(stamps), 5.0, atol=1e-6)
    gyre = double_gyre((48, 48), 0.5, 40.0)
    uv = [np.frombuffer(bytes(m.data), dtype=np.float32).reshape(48, 48, 2) for m in got[:8]]
    # The field's clock starts at the load, a moment before the first publication: find that
    # moment (within 2 s), then every snapshot is the field at it plus 5 s per step.

    def err(i, t):
        snap = gyre.at(t)
        return max(np.abs(uv[i][..., 0] - snap.u).max(), np.abs(uv[i][..., 1] - snap.v).max())
    lag = min(np.arange(0.0, 2.0, 0.005), key=lambda t: err(0, t))
    for i in range(8):
        assert err(i, lag + 5.0 * i) < 5e-4, (i, lag, err(i, lag + 5.0 * i))
    assert np.abs(uv[2] - uv[0]).max() > 0.05  # it does change over the series
