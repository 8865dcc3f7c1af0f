"""Bag I/O: our MCAP bags read back by rosbags and the mcap library, third-party bags read by
ours, truncation and crash recovery, splitting, and write errors."""
from __future__ import annotations

import os
from pathlib import Path
import shutil
import subprocess
import sys
import textwrap
from typing import Any

from geometry_msgs.msg import PoseStamped, Twist
from mcap.reader import make_reader
from nav_msgs.msg import OccupancyGrid
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.rosbag2 import Reader as RosbagsReader
from rosbags.rosbag2 import StoragePlugin, Writer as RosbagsWriter
from rosbags.typesys import get_typestore, Stores

from auv_planner_ros.bag.errors import BagTruncatedWarning, BagWriteError
from auv_planner_ros.bag.metadata import BagMetadata
from auv_planner_ros.bag.msgdefs import DELIMITER, message_definition, type_hash
from auv_planner_ros.bag.qos import dump_profiles, parse_profiles
from auv_planner_ros.bag.reader import BagReader
from auv_planner_ros.bag.repair import repair_bag
from auv_planner_ros.bag.writer import BagWriter

SHARED_BAGS = Path(__file__).resolve().parents[2] / 'shared' / 'data' / 'rosbag2'
T0 = 1_700_000_000_000_000_000
MAP_QOS = {'history': 'keep_last', 'depth': 1, 'reliability': 'reliable',
           'durability': 'transient_local'}
CMD_QOS = {'history': 'keep_last', 'depth': 10, 'reliability': 'best_effort',
           'durability': 'volatile'}


def make_grid(w: int = 40, h: int = 30, seed: int = 0) -> OccupancyGrid:
    g = OccupancyGrid()
    g.header.frame_id = 'map'
    g.header.stamp.sec = 12 + seed
    g.info.width, g.info.height, g.info.resolution = w, h, 0.5
    g.info.origin.position.x = -1.5
    g.data = [((i * 7 + seed) % 101) if (i % 13) else -1 for i in range(w * h)]
    return g


def make_goal(x: float, y: float) -> PoseStamped:
    p = PoseStamped()
    p.header.frame_id = 'map'
    p.pose.position.x, p.pose.position.y = x, y
    p.pose.orientation.w = 1.0
    return p


def write_sample_bag(path: Path, *, compression: str = 'zstd',
                     **kw: Any) -> list[tuple[str, bytes, int]]:
    """Map + goals + cmd_vel; returns what was written (topic, cdr, t)."""
    written = []
    with BagWriter(path, compression=compression, **kw) as bag:
        bag.add_topic('/map', 'nav_msgs/msg/OccupancyGrid', offered_qos_profiles=[MAP_QOS])
        bag.add_topic('/goal_pose', 'geometry_msgs/msg/PoseStamped')
        bag.add_topic('/cmd_vel', 'geometry_msgs/msg/Twist', offered_qos_profiles=[CMD_QOS])
        for i in range(60):
            t = T0 + i * 10_000_000
            if i % 20 == 0:
                item = ('/map', serialize_message(make_grid(seed=i)), t)
            elif i % 20 == 1:
                item = ('/goal_pose', serialize_message(make_goal(i, 2.0 * i)), t)
            else:
                tw = Twist()
                tw.linear.x, tw.angular.z = 0.1 * i, -0.01 * i
                item = ('/cmd_vel', serialize_message(tw), t)
            bag.write(*item)
            written.append(item)
    return written


def test_definition_text_has_dependencies_like_rosbag2():
    text = message_definition('nav_msgs/msg/OccupancyGrid')
    assert text.startswith('# This represents a 2-D grid map')
    for dep in ('std_msgs/Header', 'builtin_interfaces/Time', 'nav_msgs/MapMetaData',
                'geometry_msgs/Pose', 'geometry_msgs/Point', 'geometry_msgs/Quaternion'):
        assert f'{DELIMITER}\nMSG: {dep}\n' in text
    assert text.count('MSG: builtin_interfaces/Time') == 1
    assert type_hash('nav_msgs/msg/OccupancyGrid').startswith('RIHS01_')


def test_qos_round_trip_v8_and_v9():
    stored = ('- history: 1\n  depth: 1\n  reliability: 1\n  durability: 1\n  deadline:\n'
              '    sec: 2147483647\n    nsec: 4294967295\n  lifespan:\n    sec: 0\n    nsec: 0\n'
              '  liveliness: 1\n  liveliness_lease_duration:\n    sec: 0\n    nsec: 0\n'
              '  avoid_ros_namespace_conventions: false')
    (p,) = parse_profiles(stored)
    assert (p['history'], p['reliability'], p['durability']) == ('keep_last', 'reliable',
                                                                 'transient_local')
    assert p['deadline'] == {'sec': 9223372036, 'nsec': 854775807}  # Foxy infinity mapped
    assert 'durability: transient_local' in dump_profiles([p])
    assert parse_profiles(dump_profiles([p])) == [p]
    assert parse_profiles(dump_profiles([p], version=8)) == [p]


def test_our_bag_reads_identically_with_rosbags_and_mcap(tmp_path):
    bag = tmp_path / 'run1'
    written = write_sample_bag(bag)
    assert (bag / 'run1_0.mcap').is_file() and (bag / 'metadata.yaml').is_file()

    typestore = get_typestore(Stores.ROS2_JAZZY)
    with RosbagsReader(bag) as r:  # parses metadata.yaml with rosbags' own reader
        assert r.message_count == len(written)
        assert r.duration == written[-1][2] - written[0][2] + 1
        conns = {c.topic: c for c in r.connections}
        assert conns['/map'].msgtype == 'nav_msgs/msg/OccupancyGrid'
        (qos,) = conns['/map'].ext.offered_qos_profiles
        assert qos.durability.name == 'TRANSIENT_LOCAL' and qos.depth == 1
        got = [(c.topic, bytes(raw), t) for c, t, raw in r.messages()]
        grid = typestore.deserialize_cdr(
            next(raw for c, t, raw in r.messages() if c.topic == '/map'),
            'nav_msgs/msg/OccupancyGrid')
    assert got == written
    assert list(grid.data) == list(make_grid(seed=0).data)

    with open(bag / 'run1_0.mcap', 'rb') as fh:
        reader = make_reader(fh)
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
        assert summary.statistics.message_count == len(written)
        assert {s.encoding for s in summary.schemas.values()} == {'ros2msg'}
        assert all('offered_qos_profiles' in c.metadata for c in summary.channels.values())
        assert [m.name for m in reader.iter_metadata()] == ['rosbag2']
        got = [(c.topic, bytes(m.data), m.log_time) for _, c, m in reader.iter_messages()]
    assert got == written

    ours = BagReader(bag)
    assert ours.complete and ours.message_count == len(written)
    assert [(m.topic, m.data, m.timestamp_ns) for m in ours.messages()] == written
    meta = BagMetadata.load(bag)
    assert meta.version == 9 and meta.ros_distro == 'jazzy'
    assert {t.topic_metadata.name: t.message_count for t in meta.topics} == {
        '/map': 3, '/goal_pose': 3, '/cmd_vel': 54}


@pytest.mark.parametrize('compression', ['none', 'lz4'])
def test_split_bag_by_size(tmp_path, compression):
    bag = tmp_path / 'split'
    written = write_sample_bag(bag, compression=compression, max_bag_size=2500,
                               chunk_size=1000)
    files = sorted(p.name for p in bag.glob('*.mcap'))
    assert len(files) >= 3
    meta = BagMetadata.load(bag)
    assert meta.relative_file_paths == [f'split_{i}.mcap' for i in range(len(files))]
    assert sum(f.message_count for f in meta.files) == len(written)
    with RosbagsReader(bag) as r:
        assert [(c.topic, bytes(raw), t) for c, t, raw in r.messages()] == written
    assert [(m.topic, m.data, m.timestamp_ns) for m in BagReader(bag).messages()] == written


def test_split_bag_by_duration(tmp_path):
    bag = tmp_path / 'dur'
    written = write_sample_bag(bag, max_bag_duration=0.2)
    assert len(list(bag.glob('*.mcap'))) == 3
    assert len(list(BagReader(bag).messages())) == len(written)


@pytest.mark.parametrize('name', ['talker', 'cdr_test', 'bag_with_topics_and_service_events',
                                  'test_bag_for_seek', 'wbag'])
def test_shared_rosbag2_bags_read_every_message(name):
    path = SHARED_BAGS / name
    if not path.is_dir():
        pytest.skip('../shared/data/rosbag2 is not present')
    bag = BagReader(path)
    meta = BagMetadata.load(path)
    msgs = list(bag.messages())
    assert bag.complete
    assert len(msgs) == bag.message_count == meta.message_count
    for t in meta.topics:
        assert bag.counts[t.topic_metadata.name] == t.message_count
    times = [m.timestamp_ns for m in msgs]
    assert times == sorted(times)
    if name == 'wbag':
        assert len(bag.files) == 5 and len(msgs) == 6074
    if name == 'bag_with_topics_and_service_events':
        assert bag.topics['/test_service1/_service_event'].type == \
            'test_msgs/srv/BasicTypes_Event'
    if name == 'talker':
        strings = [bag.deserialize(m).data for m in msgs if m.topic == '/topic']
        assert len(strings) == 10 and all(s.startswith('Hello, world! ') for s in strings)


def test_bag_written_by_rosbags_reads(tmp_path):
    typestore = get_typestore(Stores.ROS2_JAZZY)
    Grid = typestore.types['nav_msgs/msg/OccupancyGrid']
    Pose = typestore.types['geometry_msgs/msg/PoseStamped']
    path = tmp_path / 'byrosbags'
    grids = [make_grid(seed=s) for s in range(3)]
    with RosbagsWriter(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        cg = w.add_connection('/map', Grid.__msgtype__, typestore=typestore)
        cp = w.add_connection('/goal_pose', Pose.__msgtype__, typestore=typestore)
        for i, g in enumerate(grids):
            w.write(cg, T0 + i, serialize_message(g))
            w.write(cp, T0 + i + 100, serialize_message(make_goal(i, i + 1.0)))
    bag = BagReader(path)
    assert bag.complete and bag.message_count == 6
    msgs = list(bag.messages())
    maps = [bag.deserialize(m) for m in msgs if m.topic == '/map']
    assert [list(m.data) for m in maps] == [list(g.data) for g in grids]
    goals = [deserialize_message(m.data, PoseStamped) for m in msgs if m.topic == '/goal_pose']
    assert [g.pose.position.y for g in goals] == [1.0, 2.0, 3.0]


def test_truncated_mcap_reports_and_reads_valid_prefix(tmp_path):
    bag = tmp_path / 'full'
    written = write_sample_bag(bag, compression='none', chunk_size=600)
    src = bag / 'full_0.mcap'
    cut = tmp_path / 'cut.mcap'
    data = src.read_bytes()
    cut.write_bytes(data[:len(data) // 2])
    with pytest.warns(BagTruncatedWarning, match='truncated'):
        reader = BagReader(cut)
    assert not reader.complete and 'cut.mcap' in reader.problems[0]
    got = [(m.topic, m.data, m.timestamp_ns) for m in reader.messages()]
    assert 0 < len(got) < len(written)
    assert got == written[:len(got)]  # a prefix, nothing invented or reordered


def test_repair_after_crash_recovers_flushed_messages(tmp_path):
    bag = tmp_path / 'crashed'
    w = BagWriter(bag, compression='zstd', chunk_size=1 << 20).open()
    w.add_topic('/cmd_vel', 'geometry_msgs/msg/Twist', offered_qos_profiles=[CMD_QOS])
    written = []
    for i in range(300):
        tw = Twist()
        tw.linear.x = float(i)
        item = ('/cmd_vel', serialize_message(tw), T0 + i * 1000)
        w.write(*item)
        written.append(item)
    w.flush()  # what the recorder does at least every flush_interval
    # a kill -9 now: nothing more reaches the file; copy it as the crash left it
    crashed = tmp_path / 'copy'
    shutil.copytree(bag, crashed)
    assert not (crashed / 'metadata.yaml').exists()
    with pytest.warns(BagTruncatedWarning):
        assert BagReader(crashed).message_count == 300
    report = repair_bag(crashed)
    assert report.rewritten == ['crashed_0.mcap'] and report.message_count == 300
    assert (crashed / 'crashed_0.mcap.bak').is_file()
    with RosbagsReader(crashed) as r:
        assert [(c.topic, bytes(raw), t) for c, t, raw in r.messages()] == written
        assert r.connections[0].ext.offered_qos_profiles[0].reliability.name == 'BEST_EFFORT'
    assert BagReader(crashed).complete
    with open(crashed / 'crashed_0.mcap', 'rb') as fh:  # the record rosbag2 readers look for
        (record,) = [m for m in make_reader(fh).iter_metadata() if m.name == 'rosbag2']
    assert BagMetadata.from_yaml(record.metadata['serialized_metadata']).message_count == 300
    w.close()


def test_existing_or_unwritable_output_is_a_clear_error(tmp_path):
    write_sample_bag(tmp_path / 'b')
    with pytest.raises(BagWriteError, match='already exists'):
        BagWriter(tmp_path / 'b').open()
    blocker = tmp_path / 'file'
    blocker.write_text('x')
    with pytest.raises(BagWriteError, match='cannot create bag directory'):
        BagWriter(blocker / 'bag').open()


def test_disk_full_is_a_clear_error_and_prefix_stays_readable(tmp_path):
    # RLIMIT_FSIZE makes write() fail with EFBIG the way a full disk fails with ENOSPC
    script = textwrap.dedent(f'''
        import resource, signal, sys
        from rclpy.serialization import serialize_message
        from geometry_msgs.msg import Twist
        from auv_planner_ros.bag.writer import BagWriter
        from auv_planner_ros.bag.errors import BagWriteError
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (20000, 20000))
        w = BagWriter({str(tmp_path / "full")!r}, chunk_size=2000).open()
        w.add_topic('/cmd_vel', 'geometry_msgs/msg/Twist')
        try:
            for i in range(100000):
                t = Twist(); t.linear.x = float(i)
                w.write('/cmd_vel', serialize_message(t), {T0} + i)
        except BagWriteError as e:
            print('ERROR', e)
            w.close()
            sys.exit(3)
    ''')
    proc = subprocess.run([sys.executable, '-c', script], capture_output=True, text=True,
                          timeout=60, env=dict(os.environ))
    assert proc.returncode == 3, proc.stderr
    assert 'cannot write' in proc.stdout and 'bag repair' in proc.stdout
    with pytest.warns(BagTruncatedWarning):
        reader = BagReader(tmp_path / 'full')
    xs = [deserialize_message(m.data, Twist).linear.x for m in reader.messages()]
    assert len(xs) > 100 and xs == [float(i) for i in range(len(xs))]


def test_replay_eval_plans_on_every_recorded_map(tmp_path):
    import csv

    from nav_msgs.msg import Odometry
    import numpy as np

    from auv_planner_ros.cli import main as cli_main
    from auv_planner_ros.core.terrain import Terrain
    from auv_planner_ros.ros.conversions import occupancy_grid_from_terrain

    z = np.full((30, 30), 0.2)
    z[10:20, 0:22] = 0.9  # a wall with a gap on the right
    terrain = Terrain(z, tau=0.6)
    other = Terrain(np.full((20, 20), 0.1), tau=0.6)
    bag = tmp_path / 'mission'
    with BagWriter(bag) as w:
        w.add_topic('/map', 'nav_msgs/msg/OccupancyGrid', offered_qos_profiles=[MAP_QOS])
        w.add_topic('/goal_pose', 'geometry_msgs/msg/PoseStamped')
        w.add_topic('/odom', 'nav_msgs/msg/Odometry')
        odom = Odometry()
        odom.pose.pose.position.x = odom.pose.pose.position.y = 2.0
        odom.pose.pose.orientation.w = 1.0
        w.write('/odom', serialize_message(odom), T0)
        for k in range(3):  # map_server-style republishing: one distinct map
            w.write('/map', serialize_message(occupancy_grid_from_terrain(terrain)), T0 + k)
        w.write('/goal_pose', serialize_message(make_goal(5.0, 27.0)), T0 + 10)
        w.write('/map', serialize_message(occupancy_grid_from_terrain(other)), T0 + 20)
        w.write('/goal_pose', serialize_message(make_goal(15.0, 15.0)), T0 + 30)
    out = tmp_path / 'eval'
    assert cli_main(['replay-eval', str(bag), '--planners', 'astar', '--out', str(out)]) == 0
    rows = list(csv.DictReader(open(out / 'metrics.csv')))
    assert [(r['map'], r['goal'], r['planner'], r['success']) for r in rows] == [
        ('0', '0', 'astar', 'True'), ('1', '0', 'astar', 'True')]
    assert float(rows[0]['collision_rate']) == 0.0
    assert float(rows[0]['length_cells']) > 25.0  # around the wall, not through it
    assert abs(float(rows[1]['length_cells']) - 13.0 * 2 ** 0.5) < 1e-6
    assert (out / 'map_0.png').is_file() and (out / 'map_1.png').is_file()
    assert '| astar |' in (out / 'metrics.md').read_text()


def test_replay_eval_figure_marks_every_goal(tmp_path, monkeypatch):
    from matplotlib.figure import Figure
    import numpy as np

    from auv_planner_ros.cli import main as cli_main
    from auv_planner_ros.core import render
    from auv_planner_ros.core.terrain import Terrain
    from auv_planner_ros.ros.conversions import occupancy_grid_from_terrain

    bag = tmp_path / 'two_goals'
    with BagWriter(bag) as w:
        w.add_topic('/map', 'nav_msgs/msg/OccupancyGrid', offered_qos_profiles=[MAP_QOS])
        w.add_topic('/goal_pose', 'geometry_msgs/msg/PoseStamped')
        grid = occupancy_grid_from_terrain(Terrain(np.full((20, 20), 0.1), tau=0.6))
        w.write('/map', serialize_message(grid), T0)
        w.write('/goal_pose', serialize_message(make_goal(15.0, 15.0)), T0 + 10)
        w.write('/goal_pose', serialize_message(make_goal(4.0, 16.0)), T0 + 20)
    drawn: dict[str, Any] = {}
    real = render.render_terrain

    def spy(*args: Any, **kwargs: Any) -> Any:
        drawn.update(kwargs)
        return real(*args, **kwargs)
    monkeypatch.setattr(render, 'render_terrain', spy)
    assert cli_main(['replay-eval', str(bag), '--planners', 'astar', '--start', '2', '2',
                     '--out', str(tmp_path / 'eval')]) == 0
    assert np.asarray(drawn['goal']).tolist() == [[15.0, 15.0], [4.0, 16.0]]
    ax = Figure().add_subplot()
    render.draw_endpoints(ax, drawn['start'], drawn['goal'])
    (goals,) = [ln for ln in ax.lines if ln.get_label() == 'goal']
    assert list(goals.get_xdata()) == [15.0, 4.0]
