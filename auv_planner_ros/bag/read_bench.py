"""What the integrity checks cost when reading: BagReader against the bare mcap library.

Run: ``python -m auv_planner_ros.bag.read_bench --twists 200000 --maps 100``

Writes one bag per compression (none, zstd) in a temporary directory: ``--twists``
geometry_msgs/Twist and ``--maps`` 300 x 300 OccupancyGrids, then reads every message three
ways, best of ``--repeat`` runs each: ``mcap.reader.SeekingReader.iter_messages`` without CRC
checks (what this package's reader was built on before it checked anything), ``BagReader``
(summary and data-section CRCs at open, every chunk's header and CRC as it is decoded), and
``BagReader.verify()`` (every chunk decoded and checked once more, with its message index).
Prints one JSON line per compression with seconds and ratios; the ratios are what to compare,
the machine's load changes the seconds.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path
import tempfile
import time
from typing import Callable

__all__ = ['main']


def _write(path: Path, compression: str, twists: int, maps: int) -> None:
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import OccupancyGrid
    import numpy as np
    from rclpy.serialization import serialize_message

    from .writer import BagWriter
    rng = np.random.default_rng(0)
    every = max(1, twists // max(maps, 1))
    with BagWriter(path, compression=compression) as w:
        w.add_topic('/cmd_vel', 'geometry_msgs/msg/Twist')
        w.add_topic('/map', 'nav_msgs/msg/OccupancyGrid')
        grid = OccupancyGrid()
        grid.info.width = grid.info.height = 300
        for i in range(twists):
            tw = Twist()
            tw.linear.x, tw.angular.z = float(rng.normal()), float(i)
            w.write('/cmd_vel', serialize_message(tw), 10**18 + i * 1_000_000)
            if maps and i % every == 0:
                grid.data = (rng.integers(0, 10, 90000) * 10).astype('int8').tolist()
                w.write('/map', serialize_message(grid), 10**18 + i * 1_000_000 + 1)


def _best(fn: Callable[[], int], repeat: int) -> tuple[float, int]:
    times, n = [], 0
    for _ in range(repeat):
        t0 = time.perf_counter()
        n = fn()
        times.append(time.perf_counter() - t0)
    return min(times), n


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--twists', type=int, default=200000)
    ap.add_argument('--maps', type=int, default=100)
    ap.add_argument('--repeat', type=int, default=3)
    a = ap.parse_args(argv)
    from mcap.reader import SeekingReader

    from .reader import BagReader
    for compression in ('none', 'zstd'):
        with tempfile.TemporaryDirectory() as tmp:
            bag = Path(tmp) / 'bench'
            _write(bag, compression, a.twists, a.maps)
            f = bag / 'bench_0.mcap'

            def bare() -> int:
                with open(f, 'rb') as fh:
                    return sum(1 for _ in SeekingReader(fh).iter_messages(log_time_order=True))

            def ours() -> int:
                return sum(1 for _ in BagReader(bag).messages())

            def verify() -> int:
                return len(BagReader(bag).verify())
            t_bare, n_bare = _best(bare, a.repeat)
            t_ours, n_ours = _best(ours, a.repeat)
            t_verify, _ = _best(verify, a.repeat)
            assert n_bare == n_ours
            print(json.dumps({'compression': compression, 'messages': n_ours,
                              'file_bytes': f.stat().st_size, 'mcap_s': round(t_bare, 3),
                              'bagreader_s': round(t_ours, 3), 'verify_s': round(t_verify, 3),
                              'bagreader_over_mcap': round(t_ours / t_bare, 3),
                              'verify_over_mcap': round(t_verify / t_bare, 3)}))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
