"""replay and damaged or QoS-less bags: a damaged bag is refused (exit 1) and played without its
damaged chunks on request; a failure during playback exits non-zero; a bare .mcap without
recorded QoS replays its map latched so a planner started afterwards plans; QoS override files
in rosbag2's format. Each test owns one ROS_DOMAIN_ID (conftest ``ros_domains``)."""
from __future__ import annotations

from pathlib import Path
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from mcap.reader import make_reader
from mcap_ros2.writer import Writer as Ros2Writer
from nav_msgs.msg import OccupancyGrid, Path as PathMsg
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import String

from auv_planner_ros.bag.msgdefs import message_definition
from auv_planner_ros.bag.writer import BagWriter

sys.path.insert(0, str(Path(__file__).resolve().parent))
from node_harness import NodeProcess, obstacle_terrain  # noqa: E402, I100
from test_bag_integrity import chunk_layout, damaged_copy, messages_of_chunk  # noqa: E402
import test_bag_nodes  # noqa: E402
from test_bag_nodes import run_replay, T0  # noqa: E402

graph_factory = test_bag_nodes.graph_factory  # the fixture: a test node per domain

LATCHED = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


def chatter_bag(path: Path, n: int = 60, step_ns: int = 1000, pad: int = 0) -> list[str]:
    sent = [f'm{i}' + '.' * pad for i in range(n)]
    with BagWriter(path, chunk_size=300) as w:
        w.add_topic('/chatter', 'std_msgs/msg/String')
        for i, text in enumerate(sent):
            w.write('/chatter', serialize_message(String(data=text)), T0 + i * step_ns)
    return sent


def test_replay_refuses_a_damaged_bag_and_skips_its_damaged_chunk_on_request(
        graph_factory, tmp_path):
    bag = tmp_path / 'run'
    sent = chatter_bag(bag)
    cis, _ = chunk_layout(bag / 'run_0.mcap')
    ci = cis[len(cis) // 2]
    lost = {deserialize_message(raw, String).data
            for _, raw in messages_of_chunk(bag / 'run_0.mcap', ci)}
    bad = damaged_copy(bag, tmp_path / 'bad', ci.chunk_start_offset + ci.chunk_length - 3)
    graph = graph_factory()
    refused = NodeProcess('replay', graph.domain, tmp_path, {'bag': str(bad), 'delay': 0.0})
    assert refused.proc.wait(timeout=60) == 1, refused.output()
    assert f'chunk at byte {ci.chunk_start_offset} ' in refused.output()
    refused.stop()

    got = graph.listen('/chatter', String)
    expected = [s for s in sent if s not in lost]
    assert 0 < len(expected) < len(sent)
    rep = run_replay(graph, tmp_path, graph.domain,
                     {'bag': str(bad), 'skip_damaged_chunks': True,
                      'wait_for_subscribers': 20.0, 'delay': 0.2},
                     lambda: len(got) >= len(expected))
    assert [m.data for m in got] == expected
    assert f'{len(sent) - len(expected)} messages dropped' in rep.output()


def test_replay_exits_nonzero_when_playback_fails(graph_factory, tmp_path):
    bag = tmp_path / 'slow'
    # 4 s of playback; 2 kB messages, so the file is far larger than a read buffer
    chatter_bag(bag, n=40, step_ns=100_000_000, pad=2000)
    graph = graph_factory()
    got = graph.listen('/chatter', String)
    rep = NodeProcess('replay', graph.domain, tmp_path, {'bag': str(bag), 'delay': 0.0})
    # playing (the bag was checked at start); now the file's content goes bad on disk
    assert graph.spin_until(lambda: len(got) > 0, 30), rep.output()
    f = bag / 'slow_0.mcap'
    size = f.stat().st_size
    with open(f, 'r+b') as fh:
        fh.seek(size // 2)
        fh.write(bytes(size // 2 - 8 - 29))
    assert rep.proc.wait(timeout=60) == 1, rep.output()
    assert 'playback failed' in rep.output()
    rep.stop()


def bare_map_mcap(path: Path, grid: OccupancyGrid, seconds: int) -> None:
    """A plain .mcap as mcap_ros2.writer writes it: no offered_qos_profiles, no metadata."""
    from rosbags.typesys import get_typestore, Stores
    store = get_typestore(Stores.ROS2_JAZZY)
    cdr = serialize_message(grid)
    as_dict = store.deserialize_cdr(cdr, 'nav_msgs/msg/OccupancyGrid')
    message = {'header': {'stamp': {'sec': 0, 'nanosec': 0}, 'frame_id': 'map'},
               'info': {'map_load_time': {'sec': 0, 'nanosec': 0},
                        'resolution': float(as_dict.info.resolution),
                        'width': int(as_dict.info.width), 'height': int(as_dict.info.height),
                        'origin': {'position': {'x': 0.0, 'y': 0.0, 'z': 0.0},
                                   'orientation': {'x': 0.0, 'y': 0.0, 'z': 0.0, 'w': 1.0}}},
               'data': [int(v) for v in as_dict.data]}
    with open(path, 'wb') as fh:
        w = Ros2Writer(fh)
        grid_schema = w.register_msgdef('nav_msgs/msg/OccupancyGrid',
                                        message_definition('nav_msgs/msg/OccupancyGrid'))
        tick = w.register_msgdef('std_msgs/msg/String', message_definition('std_msgs/msg/String'))
        w.write_message('/map', grid_schema, message, log_time=T0)
        for i in range(1, seconds * 2):
            w.write_message('/tick', tick, {'data': str(i)}, log_time=T0 + i * 500_000_000)
        w.finish()
    with open(path, 'rb') as fh:
        channels = make_reader(fh).get_summary().channels.values()
        assert all('offered_qos_profiles' not in c.metadata for c in channels)


def test_bare_mcap_map_is_latched_so_a_planner_started_later_plans(graph_factory, tmp_path):
    from auv_planner_ros.ros.conversions import occupancy_grid_from_terrain
    path = tmp_path / 'bare.mcap'
    bare_map_mcap(path, occupancy_grid_from_terrain(obstacle_terrain(40)), seconds=60)
    graph = graph_factory()
    ticks = graph.listen('/tick', String)
    plans = graph.listen('/plan', PathMsg, 10)
    diags = graph.listen('/diagnostics', DiagnosticArray, 10)
    rep = NodeProcess('replay', graph.domain, tmp_path, {'bag': str(path), 'delay': 0.3})
    planner = None
    try:
        # a tick means the map (stamped before it) has been published, to nobody
        assert graph.spin_until(lambda: len(ticks) > 0, 30), rep.output()
        planner = NodeProcess('astar_planner', graph.domain, tmp_path, {'start': [3.0, 3.0]})
        goal_pub = graph.node.create_publisher(PoseStamped, 'goal_pose', 10)
        assert graph.spin_until(lambda: goal_pub.get_subscription_count() > 0, 40), \
            planner.output()
        goal = PoseStamped()
        goal.header.frame_id = 'map'
        goal.pose.position.x = goal.pose.position.y = 35.0
        goal.pose.orientation.w = 1.0

        def state() -> str:
            return ({kv.key: kv.value for kv in diags[-1].status[0].values}.get('state', '')
                    if diags else '')
        end = time.monotonic() + 40
        # a goal sent before the map arrived is rejected: re-send until the planner takes it
        while state() in ('', 'waiting for map', 'waiting for goal') and \
                time.monotonic() < end:
            goal_pub.publish(goal)
            graph.spin_until(lambda: state() not in ('', 'waiting for map', 'waiting for goal'),
                             2.0)
        assert graph.spin_until(lambda: bool(plans), 90), planner.output()
        assert len(plans[-1].poses) > 10
        assert rep.alive(), 'replay ended before the planner planned: ' + rep.output()
        assert 'transient_local' in rep.output() and 'map_server' in rep.output()
    finally:
        if planner is not None:
            planner.stop()
        rep.stop()


def test_qos_overrides_file_is_applied(tmp_path, ros_domain):
    from auv_planner_ros.ros.replay import ReplayNode
    bag = tmp_path / 'volatile'
    sent = chatter_bag(bag, n=8)
    overrides = tmp_path / 'qos.yaml'
    # the format of ros2 bag play --qos-profile-overrides-path (ros2bag's test resource)
    overrides.write_text('chatter:\n  history: keep_last\n  depth: 5\n  reliability: reliable\n'
                         '  durability: transient_local\n  deadline:\n    sec: 2147483647\n'
                         '    nsec: 4294967295\n')
    bad = tmp_path / 'bad.yaml'
    bad.write_text('/chatter:\n  durability: sometimes\n')
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain)
    executor = SingleThreadedExecutor(context=context)
    nodes: list[Node] = []
    try:
        with pytest.raises(ValueError, match="durability 'sometimes'"):
            ReplayNode(str(bag), delay=0.0, context=context, node_name='bad',
                       parameter_overrides=[Parameter('qos_profile_overrides_path',
                                                      value=str(bad))])
        rep = ReplayNode(str(bag), delay=0.0, context=context, parameter_overrides=[
            Parameter('qos_profile_overrides_path', value=str(overrides))])
        nodes.append(rep)
        executor.add_node(rep)
        qos = rep._outputs['/chatter'].publisher.qos_profile
        assert (qos.durability, qos.reliability, qos.depth) == (
            DurabilityPolicy.TRANSIENT_LOCAL, ReliabilityPolicy.RELIABLE, 5)
        end = time.monotonic() + 20
        while not rep.done.is_set() and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.02)
        assert rep.done.is_set() and rep.failed is None
        late = Node('late', context=context)  # joins after playback: latched messages only
        nodes.append(late)
        got: list[str] = []
        late.create_subscription(String, 'chatter', lambda m: got.append(m.data), LATCHED)
        executor.add_node(late)
        end = time.monotonic() + 20
        while len(got) < 5 and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.02)
        assert got == sent[-5:]
    finally:
        for n in nodes:
            if isinstance(n, ReplayNode):
                n.close()
            n.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown(context=context)
