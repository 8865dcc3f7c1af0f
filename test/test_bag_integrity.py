"""Damaged bags are never read silently: a byte flipped in a chunk, a chunk header or the
summary is found and located by BagReader, listed by `bag info --check` and `bag repair`, and a
repaired bag reads in rosbags and mcap-ros2-support with exact counts. Split files are the size
asked for on disk."""
from __future__ import annotations

from pathlib import Path
import shutil
import sys

from geometry_msgs.msg import Twist
from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Chunk, Message
from mcap.stream_reader import breakup_chunk
from mcap_ros2.reader import read_ros2_messages
from mcap_ros2.writer import Writer as Ros2Writer
from nav_msgs.msg import OccupancyGrid
import numpy as np
import pytest
from rclpy.serialization import serialize_message
from rosbags.rosbag2 import Reader as RosbagsReader

from auv_planner_ros.bag.errors import BagCorruptError
from auv_planner_ros.bag.metadata import BagMetadata
from auv_planner_ros.bag.msgdefs import message_definition
from auv_planner_ros.bag.reader import BagReader
from auv_planner_ros.bag.writer import BagWriter
from auv_planner_ros.cli import main as cli_main

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_bag_io import T0, write_sample_bag  # noqa: E402, I100


def chunk_layout(path: Path) -> tuple[list, int]:
    """Chunk indexes and summary start of a complete file (read with the mcap library)."""
    with open(path, 'rb') as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        fh.seek(-37, 2)
        footer = fh.read(29)
    return summary.chunk_indexes, int.from_bytes(footer[9:17], 'little')


def messages_of_chunk(path: Path, ci) -> list[tuple[int, bytes]]:
    """(log time, data) of the messages one chunk holds, decoded by the mcap library."""
    with open(path, 'rb') as fh:
        fh.seek(ci.chunk_start_offset + 9)
        chunk = Chunk.read(ReadDataStream(fh))
    return [(r.log_time, bytes(r.data)) for r in breakup_chunk(chunk) if isinstance(r, Message)]


def damaged_copy(src: Path, dst: Path, offset: int) -> Path:
    shutil.copytree(src, dst)
    f = dst / f'{src.name}_0.mcap'
    data = bytearray(f.read_bytes())
    data[offset] ^= 0xFF
    f.write_bytes(bytes(data))
    return dst


@pytest.fixture
def sample(tmp_path):
    bag = tmp_path / 'run'
    written = write_sample_bag(bag, compression='none', chunk_size=600)
    cis, summary_start = chunk_layout(bag / 'run_0.mcap')
    assert len(cis) >= 5
    return bag, written, cis[len(cis) // 2], summary_start


@pytest.mark.parametrize('where', ['chunk', 'chunk_header', 'summary'])
def test_flipped_byte_is_found_located_and_skipped_on_request(tmp_path, sample, where):
    bag, written, ci, summary_start = sample
    offset = {'chunk': ci.chunk_start_offset + ci.chunk_length - 10,
              'chunk_header': ci.chunk_start_offset + 9 + 2,  # message_start_time
              'summary': summary_start + 40}[where]
    bad = damaged_copy(bag, tmp_path / 'bad', offset)
    with pytest.raises(BagCorruptError) as err:
        BagReader(bad)
    text = str(err.value)
    assert str(bad / 'run_0.mcap') in text
    reader = BagReader(bad, skip_damaged=True, warn=False)
    assert reader.verify() == reader.damaged
    got = [(m.topic, m.data, m.timestamp_ns) for m in reader.messages()]
    if where == 'summary':
        assert f'summary section at byte {summary_start} is damaged: summary CRC mismatch' \
            in text
        assert got == written  # the data section is intact: nothing lost
        assert not reader.damaged and 'summary section' in reader.problems[0]
        return
    assert f'chunk at byte {ci.chunk_start_offset} (' in text
    lost = messages_of_chunk(bag / 'run_0.mcap', ci)
    assert lost and '/cmd_vel' in text and 'log time' in text
    (damaged,) = reader.damaged
    assert damaged.offset == ci.chunk_start_offset and damaged.messages == len(lost)
    assert reader.dropped_messages == len(lost)
    assert got == [w for w in written if (w[2], w[1]) not in lost]  # exactly the rest
    assert reader.message_count == len(written) - len(lost)


def test_chunk_crc_checked_in_a_file_without_data_section_crc(tmp_path):
    """mcap_ros2's writer (like rosbag2's) stores chunk CRCs but no data-section CRC: the damage
    is found when the chunk is decoded."""
    path = tmp_path / 'bare.mcap'
    with open(path, 'wb') as fh:
        w = Ros2Writer(fh, chunk_size=300)
        schema = w.register_msgdef('geometry_msgs/msg/Twist',
                                   message_definition('geometry_msgs/msg/Twist'))
        for i in range(40):
            w.write_message('/cmd_vel', schema, {'linear': {'x': float(i), 'y': 0.0, 'z': 0.0},
                                                 'angular': {'x': 0.0, 'y': 0.0, 'z': 0.0}},
                            log_time=T0 + i)
        w.finish()
    cis, _ = chunk_layout(path)
    ci = cis[2]
    lost = messages_of_chunk(path, ci)
    data = bytearray(path.read_bytes())
    data[ci.chunk_start_offset + ci.chunk_length - 5] ^= 0x01
    path.write_bytes(bytes(data))
    reader = BagReader(path)  # summary and indexes are fine
    with pytest.raises(BagCorruptError, match=f'chunk at byte {ci.chunk_start_offset} '):
        list(reader.messages())
    with pytest.raises(BagCorruptError, match='CRC mismatch|decompression failed'):
        BagReader(path).verify()
    tolerant = BagReader(path, skip_damaged=True)
    assert len(list(tolerant.messages())) == 40 - len(lost)
    assert tolerant.dropped_messages == len(lost)


def test_info_check_and_repair_list_the_damaged_chunk(tmp_path, capsys):
    bag = tmp_path / 'run'
    written = write_sample_bag(bag, compression='zstd', chunk_size=600)
    cis, _ = chunk_layout(bag / 'run_0.mcap')
    ci = cis[3]
    lost = messages_of_chunk(bag / 'run_0.mcap', ci)
    bad = damaged_copy(bag, tmp_path / 'bad', ci.chunk_start_offset + ci.chunk_length - 30)
    capsys.readouterr()
    assert cli_main(['bag', 'info', '--check', str(bad)]) == 1
    out = capsys.readouterr().out
    assert 'run_0.mcap: DAMAGED' in out and f'chunk at byte {ci.chunk_start_offset} ' in out
    assert cli_main(['bag', 'repair', str(bad)]) == 0
    cap = capsys.readouterr()
    assert f'chunk at byte {ci.chunk_start_offset} ' in cap.err
    assert f'dropped 1 damaged chunks holding {len(lost)} messages' in cap.out
    reader = BagReader(bad)  # strict: clean now
    assert reader.complete and reader.verify() == []
    expected = [w for w in written if (w[2], w[1]) not in lost]
    assert [(m.topic, m.data, m.timestamp_ns) for m in reader.messages()] == expected
    assert cli_main(['bag', 'info', '--check', str(bad)]) == 0
    assert 'run_0.mcap: ok' in capsys.readouterr().out
    check_readable_elsewhere(bad, len(expected))


def check_readable_elsewhere(bag: Path, count: int) -> None:
    """rosbags and mcap-ros2-support read the bag with exact counts; every file carries the
    rosbag2 metadata record."""
    with RosbagsReader(bag) as r:
        assert r.message_count == count
        assert sum(1 for _ in r.messages()) == count
    decoded = 0
    for f in sorted(bag.glob('*.mcap')):
        with open(f, 'rb') as fh:
            assert [m.name for m in make_reader(fh).iter_metadata()] == ['rosbag2']
        decoded += sum(1 for _ in read_ros2_messages(str(f)))
    assert decoded == count == BagMetadata.load(bag).message_count


def test_zeroed_4k_is_never_reported_fine(tmp_path, capsys):
    bag = tmp_path / 'big'
    with BagWriter(bag, compression='zstd', chunk_size=4000) as w:
        w.add_topic('/cmd_vel', 'geometry_msgs/msg/Twist')
        rng = np.random.default_rng(1)
        for i in range(3000):
            tw = Twist()
            tw.linear.x, tw.angular.z = float(rng.normal()), float(i)
            w.write('/cmd_vel', serialize_message(tw), T0 + i * 1000)
    f = bag / 'big_0.mcap'
    data = bytearray(f.read_bytes())
    mid = len(data) // 2
    data[mid:mid + 4096] = bytes(4096)
    f.write_bytes(bytes(data))
    with pytest.raises(BagCorruptError):
        BagReader(bag)
    assert cli_main(['bag', 'info', '--check', str(bag)]) == 1
    assert cli_main(['bag', 'repair', str(bag)]) == 0
    assert 'dropped' in capsys.readouterr().out
    reader = BagReader(bag)
    xs = [reader.deserialize(m).angular.z for m in reader.messages()]
    assert 2000 < len(xs) < 3000 and xs == sorted(xs)
    check_readable_elsewhere(bag, len(xs))


def test_bare_mcap_info_reads_distro_from_its_rosbag2_record(tmp_path, capsys):
    path = tmp_path / 'bare.mcap'
    record = BagMetadata(ros_distro='humble').to_yaml(wrapped=False)
    with open(path, 'wb') as fh:
        w = Ros2Writer(fh)
        schema = w.register_msgdef('geometry_msgs/msg/Twist',
                                   message_definition('geometry_msgs/msg/Twist'))
        w.write_message('/cmd_vel', schema, {'linear': {'x': 1.0, 'y': 0.0, 'z': 0.0},
                                             'angular': {'x': 0.0, 'y': 0.0, 'z': 0.0}},
                        log_time=T0)
        w.add_metadata('rosbag2', {'serialized_metadata': record})
        w.finish()
    assert cli_main(['bag', 'info', str(path)]) == 0
    assert 'ROS Distro:        humble' in capsys.readouterr().out


@pytest.mark.parametrize('compression', ['zstd', 'lz4', 'none'])
def test_split_files_are_max_bag_size_on_disk(tmp_path, compression):
    limit = 300_000
    bag = tmp_path / 'split'
    rng = np.random.default_rng(0)
    n = 0
    with BagWriter(bag, compression=compression, max_bag_size=limit) as w:
        w.add_topic('/cmd_vel', 'geometry_msgs/msg/Twist')
        w.add_topic('/map', 'nav_msgs/msg/OccupancyGrid')
        for i in range(16000):
            tw = Twist()
            tw.linear.x, tw.angular.z = float(rng.normal()), float(i)
            w.write('/cmd_vel', serialize_message(tw), T0 + i * 1000)
            n += 1
            if i % 400 == 0:
                g = OccupancyGrid()
                g.info.width = g.info.height = 60
                g.data = [int(v) for v in rng.integers(0, 10, 3600) * 10]
                w.write('/map', serialize_message(g), T0 + i * 1000 + 1)
                n += 1
    meta = BagMetadata.load(bag)
    sizes = [(bag / p).stat().st_size for p in meta.relative_file_paths]
    assert len(sizes) >= 2
    for size in sizes[:-1]:  # the last file holds what is left
        assert abs(size / limit - 1) <= 0.05, (compression, sizes)
    assert sizes[-1] <= limit * 1.05
    reader = BagReader(bag)
    assert reader.complete and reader.message_count == n == meta.message_count


def test_damaged_message_index_loses_no_message(tmp_path, sample):
    bag, written, ci, _ = sample
    index_at = min(ci.message_index_offsets.values())
    bad = damaged_copy(bag, tmp_path / 'bad', index_at + 9 + 2 + 4 + 3)  # an entry's time
    with pytest.raises(BagCorruptError, match=f'message index of the chunk at byte '
                                              f'{ci.chunk_start_offset} is damaged'):
        BagReader(bad)
    reader = BagReader(bad, skip_damaged=True, warn=False)
    assert reader.verify() == [] and 'messages are intact' in reader.problems[0]
    assert [(m.topic, m.data, m.timestamp_ns) for m in reader.messages()] == written
    assert cli_main(['bag', 'repair', str(bad)]) == 0
    assert BagReader(bad).verify() == []
    check_readable_elsewhere(bad, len(written))


def test_replay_eval_refuses_a_damaged_bag_unless_told_to_skip(tmp_path, sample, capsys):
    bag, _, ci, _ = sample
    lost = messages_of_chunk(bag / 'run_0.mcap', ci)
    bad = damaged_copy(bag, tmp_path / 'bad', ci.chunk_start_offset + ci.chunk_length - 10)
    args = ['replay-eval', str(bad), '--planners', 'astar', '--start', '1', '1']
    assert cli_main(args + ['--out', str(tmp_path / 'refused')]) == 1
    assert f'chunk at byte {ci.chunk_start_offset} ' in capsys.readouterr().err
    assert not (tmp_path / 'refused' / 'metrics.csv').exists()
    assert cli_main(args + ['--out', str(tmp_path / 'eval'), '--skip-damaged-chunks']) == 0
    assert f'skipped 1 damaged chunk(s), {len(lost)} messages dropped' in capsys.readouterr().err
    assert (tmp_path / 'eval' / 'metrics.csv').is_file()
