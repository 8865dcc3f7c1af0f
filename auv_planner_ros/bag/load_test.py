"""Recorder load test: 1 kHz ``cmd_vel`` plus a 992 x 992 ``map`` every second, zero loss?

Run: ``python -m auv_planner_ros.bag.load_test --duration 60 --out /tmp/load_bag``

This process publishes (pre-serialised CDR bytes, so the publisher itself is cheap): ``cmd_vel``
(geometry_msgs/Twist, reliable, depth 1000) at ``--rate`` Hz from a paced thread with the
message number in ``linear.x``, and ``map`` (nav_msgs/OccupancyGrid, reliable +
transient_local, 992 x 992 = 0.98 MB) every second. The ``recorder`` console script runs as a
child process; its CPU time is read from ``/proc`` and ``wait4`` rusage (every thread). At the
end the bag is read back and every published message number must be in it exactly once.
Prints one JSON line (and ``--json FILE``): published/recorded counts, lost, duplicates, achieved
rate, recorder CPU in cores while recording (user+system seconds / wall seconds over the
publishing window, from ``/proc``) and over its whole life including start-up, bag size.
"""
from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import threading
import time

__all__ = ['main']


def _cpu_seconds(pid: int) -> float:
    """User + system CPU seconds of a running process, all threads (/proc/<pid>/stat)."""
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--duration', type=float, default=60.0, help='seconds of publishing')
    ap.add_argument('--rate', type=float, default=1000.0, help='cmd_vel rate (Hz)')
    ap.add_argument('--map-size', type=int, default=992, help='map width = height (cells)')
    ap.add_argument('--out', type=Path, default=Path('/tmp/auv_load_bag'), help='bag directory')
    ap.add_argument('--compression', default='none', choices=('none', 'zstd', 'lz4'))
    ap.add_argument('--domain', type=int, default=int(os.environ.get('ROS_DOMAIN_ID', '0')))
    ap.add_argument('--json', type=Path, default=None, help='also write the result here')
    return ap


def _summary(args: argparse.Namespace, published: dict, n_cmd: int, cpu_window: float,
             status: int, usage, rec_wall: float) -> dict:
    """What was published against what the bag holds, and what recording cost."""
    from geometry_msgs.msg import Twist
    from rclpy.serialization import deserialize_message

    from .reader import BagReader

    reader = BagReader(args.out)
    seen = [int(deserialize_message(m.data, Twist).linear.x)
            for m in reader.messages(['/cmd_vel'])]
    result = {
        'duration_s': args.duration, 'rate_hz': args.rate, 'map_cells': args.map_size ** 2,
        'published_cmd_vel': published['cmd_vel'], 'published_map': published['map'],
        'recorded_cmd_vel': len(seen), 'recorded_map': reader.counts.get('/map', 0),
        'lost_cmd_vel': len(set(range(n_cmd)) - set(seen)),
        'duplicates': len(seen) - len(set(seen)),
        'achieved_rate_hz': published['cmd_vel'] / published['wall_s'],
        'recorder_cpu_cores': cpu_window,
        'recorder_cpu_cores_incl_startup': (usage.ru_utime + usage.ru_stime) / rec_wall,
        'recorder_cpu_s': usage.ru_utime + usage.ru_stime, 'recorder_wall_s': rec_wall,
        'recorder_max_rss_mb': usage.ru_maxrss / 1024,
        'recorder_exit': os.waitstatus_to_exitcode(status),
        'bag_mb': sum(f.stat().st_size for f in reader.files) / 2 ** 20,
        'bag_complete': reader.complete, 'compression': args.compression,
    }
    return result


def _empty_map(size: int):
    """An all-free ``size`` x ``size`` OccupancyGrid in frame ``map``."""
    from nav_msgs.msg import OccupancyGrid

    grid = OccupancyGrid()
    grid.header.frame_id = 'map'
    grid.info.width = grid.info.height = size
    grid.info.resolution = 1.0
    grid.info.origin.orientation.w = 1.0
    grid.data = bytes(size ** 2)  # int8[] accepts a bytes buffer
    return grid


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)

    import rclpy
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import OccupancyGrid
    from rclpy.node import Node
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.serialization import serialize_message

    if args.out.exists():
        shutil.rmtree(args.out)
    env = dict(os.environ, ROS_DOMAIN_ID=str(args.domain))
    exe = Path(sys.executable).parent / 'recorder'
    rec = subprocess.Popen([str(exe), '--ros-args', '-p', f'output:={args.out}',
                            '-p', 'topics:=[cmd_vel, map]', '-p', 'discovery_period:=0.1',
                            '-p', f'compression:={args.compression}'], env=env)
    t_rec0 = time.monotonic()

    rclpy.init(domain_id=args.domain)
    node = Node('load_publisher')
    cmd_pub = node.create_publisher(Twist, 'cmd_vel', QoSProfile(
        depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    map_pub = node.create_publisher(OccupancyGrid, 'map', QoSProfile(
        depth=1, reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL))
    map_cdr = serialize_message(_empty_map(args.map_size))
    end = time.monotonic() + 30
    while (cmd_pub.get_subscription_count() == 0 or map_pub.get_subscription_count() == 0):
        if time.monotonic() > end or rec.poll() is not None:
            print('recorder did not subscribe', file=sys.stderr)
            rec.kill()
            return 2
        time.sleep(0.05)
    time.sleep(0.5)

    n_cmd = int(args.duration * args.rate)
    twist = Twist()
    published = {'cmd_vel': 0, 'map': 0}

    def pace() -> None:
        t0 = time.monotonic()
        period = 1.0 / args.rate
        next_map = t0
        for i in range(n_cmd):
            due = t0 + i * period
            now = time.monotonic()
            if due > now:
                time.sleep(due - now)
            if now >= next_map:
                map_pub.publish(map_cdr)
                published['map'] += 1
                next_map += 1.0
            twist.linear.x = float(i)
            cmd_pub.publish(serialize_message(twist))
            published['cmd_vel'] += 1
        published['wall_s'] = time.monotonic() - t0

    th = threading.Thread(target=pace)
    cpu0, w0 = _cpu_seconds(rec.pid), time.monotonic()
    th.start()
    th.join()
    cmd_pub.wait_for_all_acked()
    time.sleep(1.0)
    cpu_window = (_cpu_seconds(rec.pid) - cpu0) / (time.monotonic() - w0)
    rec.send_signal(signal.SIGINT)
    _, status, usage = os.wait4(rec.pid, 0)
    rec_wall = time.monotonic() - t_rec0
    node.destroy_node()
    rclpy.try_shutdown()

    result = _summary(args, published, n_cmd, cpu_window, status, usage, rec_wall)
    line = json.dumps(result)
    print(line)
    if args.json:
        args.json.write_text(line + '\n')
    ok = (result['lost_cmd_vel'] == 0 and result['recorded_map'] == published['map'] and
          result['bag_complete'])
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
