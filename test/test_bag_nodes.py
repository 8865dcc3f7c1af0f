"""recorder and replay as processes: signals finalise the bag, kill -9 + repair recovers it,
replay delivers every message with the recorded QoS, a planner node reaches the goal on a
replayed map. Each test owns one ROS_DOMAIN_ID (conftest ``ros_domains``)."""
from __future__ import annotations

from pathlib import Path
import signal
import sys
import time
from typing import Any, Callable

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, Twist
from nav_msgs.msg import OccupancyGrid
import pytest
from rcl_interfaces.msg import Log
import rclpy
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from std_msgs.msg import String

from auv_planner_ros.bag.errors import BagReadError
from auv_planner_ros.bag.reader import BagReader
from auv_planner_ros.bag.writer import BagWriter

sys.path.insert(0, str(Path(__file__).resolve().parent))
from node_harness import NodeProcess, obstacle_terrain, spin_until  # noqa: E402, I100
from test_bag_integrity import check_readable_elsewhere  # noqa: E402

BIN = Path(sys.executable).parent
SHARED_BAGS = Path(__file__).resolve().parents[2] / 'shared' / 'data' / 'rosbag2'
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
DEEP = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)
MAP_OFFER = {'history': 'keep_last', 'depth': 1, 'reliability': 'reliable',
             'durability': 'transient_local'}
T0 = 1_700_000_000_000_000_000


class Graph:
    """A test node in its own context on one domain."""

    def __init__(self, domain: int) -> None:
        self.domain = domain
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = Node('bag_test', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.got: dict[str, list[Any]] = {}

    def listen(self, topic: str, cls: type, qos: QoSProfile = DEEP) -> list[Any]:
        box = self.got.setdefault(topic, [])
        self.node.create_subscription(cls, topic, box.append, qos)
        return box

    def spin_until(self, pred: Callable[[], bool], timeout: float) -> bool:
        return spin_until(self.executor, pred, timeout)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.fixture
def start_node():
    """Start a node process; every one started is stopped at teardown, pass or fail."""
    started: list[NodeProcess] = []

    def start(exe: str, domain: int, log_dir: Path, params: dict[str, Any]) -> NodeProcess:
        started.append(NodeProcess(exe, domain, log_dir, params))
        return started[-1]
    yield start
    for proc in started:
        proc.stop()


def messages_on_disk(bag: Path) -> int:
    """Messages a recorder has flushed into ``bag`` so far (read as the valid prefix of its
    files; 0 while nothing readable is there yet)."""
    try:
        return BagReader(bag, warn=False).message_count
    except BagReadError:
        return 0


@pytest.fixture
def graph_factory(ros_domains):
    made: list[Graph] = []

    def make() -> Graph:
        made.append(Graph(ros_domains.take()))
        return made[-1]
    yield make
    for g in made:
        g.close()


def small_grid() -> OccupancyGrid:
    g = OccupancyGrid()
    g.header.frame_id = 'map'
    g.info.width, g.info.height, g.info.resolution = 20, 10, 1.0
    g.info.origin.orientation.w = 1.0
    g.data = [(i * 3) % 100 for i in range(200)]
    return g


def test_recorder_sigint_sigterm_complete_and_kill9_repairable(graph_factory, start_node,
                                                               tmp_path):
    """Three recorders on the same graph: SIGINT, SIGTERM and SIGKILL one each."""
    from auv_planner_ros.cli import main as cli_main
    graph = graph_factory()
    node = graph.node
    map_pub = node.create_publisher(OccupancyGrid, 'map', LATCHED)
    map_pub.publish(small_grid())
    pub = node.create_publisher(String, 'chatter', 10)
    sigs = {'int': signal.SIGINT, 'term': signal.SIGTERM, 'kill': signal.SIGKILL}
    recs = {}
    for name in sigs:
        log_dir = tmp_path / f'log_{name}'
        log_dir.mkdir()
        params = {'output': str(tmp_path / name), 'topics': ['chatter', 'map'],
                  'discovery_period': 0.1, 'flush_interval': 0.2}
        if name == 'kill':  # split, so repair has closed files and a crashed one
            params['max_bag_size'] = 16000
        recs[name] = start_node('recorder', graph.domain, log_dir, params)
    # generous: three interpreters start at once (a minute and more on a loaded machine)
    assert graph.spin_until(lambda: pub.get_subscription_count() == 3 and
                            map_pub.get_subscription_count() == 3, 180), \
        '\n'.join(r.output() for r in recs.values())
    for i in range(200):
        pub.publish(String(data=f'msg {i}'))
        time.sleep(0.001)
    deadline = Duration(seconds=60)
    assert map_pub.wait_for_all_acked(deadline) and pub.wait_for_all_acked(deadline)
    # each recorder has taken all 201 and flushed them (flush_interval) before any signal
    assert graph.spin_until(lambda: all(messages_on_disk(tmp_path / n) == 201 for n in sigs),
                            60), {n: messages_on_disk(tmp_path / n) for n in sigs}
    for name, sig in sigs.items():
        recs[name].proc.send_signal(sig)
    for name, rec in recs.items():
        code = rec.proc.wait(timeout=60)
        assert code == (-signal.SIGKILL if name == 'kill' else 0), rec.output()
        rec.stop()

    for name in ('int', 'term'):
        reader = BagReader(tmp_path / name)
        assert reader.complete and (tmp_path / name / 'metadata.yaml').is_file()
        assert reader.counts == {'/chatter': 200, '/map': 1}
        texts = [reader.deserialize(m).data for m in reader.messages(['/chatter'])]
        assert texts == [f'msg {i}' for i in range(200)]
        (offer,) = reader.topics['/map'].offered_qos_profiles
        assert offer['durability'] == 'transient_local' and offer['reliability'] == 'reliable'

    killed = tmp_path / 'kill'
    assert not (killed / 'metadata.yaml').exists()
    assert len(list(killed.glob('*.mcap'))) >= 2
    assert cli_main(['bag', 'repair', str(killed)]) == 0
    reader = BagReader(killed)
    assert reader.complete and reader.counts == {'/chatter': 200, '/map': 1}
    # every file holds the rosbag2 record; rosbags and mcap-ros2-support count exactly
    check_readable_elsewhere(killed, 201)


def run_replay(graph: Graph, tmp_path: Path, domain: int, params: dict[str, Any],
               until: Callable[[], bool], timeout: float = 120) -> NodeProcess:
    """Play a bag to its end with ``replay``; the process is stopped whatever happens."""
    rep = NodeProcess('replay', domain, tmp_path, params)
    try:
        end = time.monotonic() + timeout
        while rep.alive() and time.monotonic() < end:
            graph.executor.spin_once(timeout_sec=0.02)
        assert not rep.alive(), 'replay did not exit at the end of the bag: ' + rep.output()
        assert rep.proc.returncode == 0, rep.output()
        graph.spin_until(until, 5)
    finally:
        rep.stop()
    return rep


def test_replay_delivers_every_message_of_split_shared_bag(graph_factory, tmp_path):
    path = SHARED_BAGS / 'wbag'
    if not path.is_dir():
        pytest.skip('../shared/data/rosbag2 is not present')
    graph = graph_factory()
    expected = BagReader(path).counts  # 6074 strings, 8 topics, all within 411 ns
    boxes = {t: graph.listen('/' + t, String) for t in expected}
    run_replay(graph, tmp_path, graph.domain,
               {'bag': str(path), 'wait_for_subscribers': 20.0, 'delay': 0.2},
               lambda: all(len(boxes[t]) >= n for t, n in expected.items()))
    assert {t: len(b) for t, b in boxes.items()} == expected
    first = next(BagReader(path).messages(['AAA']))
    assert boxes['AAA'][0].data == BagReader(path).deserialize(first).data


def test_replay_talker_bag_with_remap(graph_factory, tmp_path):
    path = SHARED_BAGS / 'talker'
    if not path.is_dir():
        pytest.skip('../shared/data/rosbag2 is not present')
    graph = graph_factory()
    # remap so the replay node's own /rosout output is not counted as replayed
    logs = graph.listen('/replayed_rosout', Log)
    strings = graph.listen('/chat', String)
    run_replay(graph, tmp_path, graph.domain,
               {'bag': str(path), 'rate': 10.0, 'wait_for_subscribers': 20.0, 'delay': 0.2,
                # quoted: ':=' inside an unquoted YAML list item does not parse
                'remap': "['/rosout:=/replayed_rosout', '/topic:=/chat']"},
               lambda: len(logs) >= 10 and len(strings) >= 10)
    assert [s.data for s in strings] == [f'Hello, world! {i}' for i in range(10)]
    assert len(logs) == 10


def test_replayed_map_is_latched_for_a_late_subscriber(graph_factory, start_node, tmp_path):
    bag = tmp_path / 'mapbag'
    grid = small_grid()
    with BagWriter(bag) as w:
        w.add_topic('/map', 'nav_msgs/msg/OccupancyGrid', offered_qos_profiles=[MAP_OFFER])
        w.add_topic('/cmd_vel', 'geometry_msgs/msg/Twist')
        w.write('/map', serialize_message(grid), T0)
        for i in range(1, 41):
            w.write('/cmd_vel', serialize_message(Twist()), T0 + i * 100_000_000)
    graph = graph_factory()
    cmds = graph.listen('/cmd_vel', Twist)
    rep = start_node('replay', graph.domain, tmp_path, {'bag': str(bag), 'delay': 0.3})
    # cmd_vel arriving means the map (stamped before it) went out already, to nobody
    assert graph.spin_until(lambda: len(cmds) > 0, 120), rep.output()
    maps = graph.listen('/map', OccupancyGrid, LATCHED)
    assert graph.spin_until(lambda: len(maps) == 1, 60), rep.output()
    assert list(maps[0].data) == list(grid.data) and maps[0].info.width == 20
    rep.proc.wait(timeout=60)
    assert rep.proc.returncode == 0
    rep.stop()


def test_planner_reaches_goal_on_replayed_map(graph_factory, start_node, tmp_path):
    import auv_planner_ros
    from auv_planner_ros.ros.conversions import occupancy_grid_from_terrain
    weights = Path(auv_planner_ros.__file__).parent / 'data' / 'st_transformer.pt'
    # the hybrid needs trained weights; A* runs the same node machinery without them
    exe = 'hybrid_planner' if weights.is_file() else 'astar_planner'
    terrain = obstacle_terrain(40)
    bag = tmp_path / 'mission'
    goal = PoseStamped()
    goal.header.frame_id = 'map'
    goal.pose.position.x, goal.pose.position.y = 35.0, 35.0
    goal.pose.orientation.w = 1.0
    with BagWriter(bag) as w:
        w.add_topic('/map', 'nav_msgs/msg/OccupancyGrid', offered_qos_profiles=[MAP_OFFER])
        w.add_topic('/goal_pose', 'geometry_msgs/msg/PoseStamped')
        w.write('/map', serialize_message(occupancy_grid_from_terrain(terrain)), T0)
        w.write('/goal_pose', serialize_message(goal), T0 + 300_000_000)
    graph = graph_factory()
    diags = graph.listen('/diagnostics', DiagnosticArray, 10)
    planner = start_node(exe, graph.domain, tmp_path,
                         {'start': [3.0, 3.0], 'rate_hz': 40.0, 'time_scale': 8.0})
    try:
        assert graph.spin_until(lambda: graph.node.count_subscribers('/goal_pose') > 0, 120), \
            planner.output()

        def state() -> str:
            if not diags:
                return ''
            return {kv.key: kv.value for kv in diags[-1].status[0].values}.get('state', '')
        rep = start_node('replay', graph.domain, tmp_path,
                         {'bag': str(bag), 'wait_for_subscribers': 20.0, 'delay': 0.2})
        # generous: a cold numba cache compiles the planner's kernels first (minutes under load)
        assert graph.spin_until(lambda: state() == 'reached', 180), planner.output()
        rep.proc.wait(timeout=60)
        rep.stop()
    finally:
        planner.stop()


def test_recorder_in_process_with_multithreaded_executor(tmp_path, ros_domain):
    from rclpy.executors import MultiThreadedExecutor

    from auv_planner_ros.ros.recorder import RecorderNode
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain)
    executor = MultiThreadedExecutor(context=context)
    talker = Node('talker', context=context)
    pub = talker.create_publisher(String, 'chatter', 10)
    rec = RecorderNode(str(tmp_path / 'inproc'), ['chatter'], context=context)
    try:
        executor.add_node(talker)
        executor.add_node(rec)
        end = time.monotonic() + 20
        while pub.get_subscription_count() == 0 and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        for i in range(50):
            pub.publish(String(data=str(i)))
        end = time.monotonic() + 10
        while rec.received.get('/chatter', 0) < 50 and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        meta = rec.close()
        assert meta.message_count == 50 and rec.error is None
        bag = BagReader(tmp_path / 'inproc')
        assert bag.complete and [bag.deserialize(m).data for m in bag.messages()] == \
            [str(i) for i in range(50)]
    finally:
        executor.shutdown()
        rec.destroy_node()
        talker.destroy_node()
        rclpy.try_shutdown(context=context)


def test_replay_plays_the_valid_prefix_of_a_truncated_file(graph_factory, tmp_path):
    src = tmp_path / 'whole'
    with BagWriter(src, chunk_size=400) as w:
        w.add_topic('/chatter', 'std_msgs/msg/String')
        for i in range(200):
            w.write('/chatter', serialize_message(String(data=f'm{i}')), T0 + i * 1000)
    data = (src / 'whole_0.mcap').read_bytes()
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(data[:len(data) // 2])
    with pytest.warns(Warning):
        prefix = BagReader(cut).message_count
    assert 0 < prefix < 200
    graph = graph_factory()
    got = graph.listen('/chatter', String)
    rep = run_replay(graph, tmp_path, graph.domain,
                     {'bag': str(cut), 'wait_for_subscribers': 20.0, 'delay': 0.2},
                     lambda: len(got) >= prefix)
    assert [m.data for m in got] == [f'm{i}' for i in range(prefix)]
    assert 'truncated' in rep.output()


def test_replay_in_process_offset_filter_rate_and_loop(tmp_path, ros_domain):
    from auv_planner_ros.ros.replay import ReplayNode
    bag = tmp_path / 'timed'
    with BagWriter(bag) as w:
        w.add_topic('/a', 'std_msgs/msg/String')
        w.add_topic('/b', 'std_msgs/msg/String')
        for i in range(10):
            w.write('/a', serialize_message(String(data=f'a{i}')), T0 + i * 10_000_000)
            w.write('/b', serialize_message(String(data=f'b{i}')), T0 + i * 10_000_000 + 1)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain)
    executor = SingleThreadedExecutor(context=context)
    listener = Node('listener', context=context)
    got: list[str] = []
    listener.create_subscription(String, 'a_out', lambda m: got.append(m.data), DEEP)
    executor.add_node(listener)
    nodes = []
    try:
        once = ReplayNode(str(bag), start_offset=0.05, topics=['a'], remap=['/a:=/a_out'],
                          rate=5.0, delay=0.0, context=context)
        nodes.append(once)
        executor.add_node(once)
        end = time.monotonic() + 20
        while not (once.done.is_set() and len(got) >= 5) and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.02)
        assert once.done.is_set() and once.counts == {'/a_out': 5}  # 50 ms in: a5..a9 only
        assert got == [f'a{i}' for i in range(5, 10)]

        looping = ReplayNode(str(bag), topics=['/b'], loop=True, rate=100.0, delay=0.0,
                             node_name='looping', context=context)
        nodes.append(looping)
        end = time.monotonic() + 20
        while looping.published < 25 and time.monotonic() < end:
            time.sleep(0.02)
        assert looping.published >= 25 and not looping.done.is_set()  # still going
        looping.close()
        assert looping.done.wait(5)
    finally:
        for n in nodes:
            n.close()
            n.destroy_node()
        executor.shutdown()
        listener.destroy_node()
        rclpy.try_shutdown(context=context)


@pytest.mark.parametrize('name', ['cdr_test', 'test_bag_for_seek',
                                  'bag_with_topics_and_service_events'])
def test_replay_delivers_every_message_of_the_other_shared_bags(graph_factory, tmp_path, name):
    """rosbag2's own test bags of test_msgs messages and service events replay whole (topics
    with no recorded messages, e.g. rosbag2's split events, need no subscriber)."""
    from auv_planner_ros.bag.errors import MessageDefinitionNotFound
    from auv_planner_ros.bag.msgdefs import import_message_type
    path = SHARED_BAGS / name
    if not path.is_dir():
        pytest.skip('../shared/data/rosbag2 is not present')
    reader = BagReader(path)
    expected = {t: n for t, n in reader.counts.items() if n > 0}
    graph = graph_factory()
    boxes = {}
    for topic in expected:
        try:
            cls = import_message_type(reader.topics[topic].type)
        except MessageDefinitionNotFound as e:
            pytest.skip(f'interface package not installed: {e}')
        boxes[topic] = graph.listen(topic if topic.startswith('/') else '/' + topic, cls)
    run_replay(graph, tmp_path, graph.domain,
               {'bag': str(path), 'wait_for_subscribers': 20.0, 'delay': 0.2},
               lambda: all(len(boxes[t]) >= n for t, n in expected.items()))
    assert {t: len(b) for t, b in boxes.items()} == expected
