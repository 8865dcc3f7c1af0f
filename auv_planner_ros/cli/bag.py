"""`auv-planner bag`: ``info`` (like ``ros2 bag info``) and ``repair`` of rosbag2 MCAP bags.

Thin over :class:`..bag.reader.BagReader` and :func:`..bag.repair.repair_bag`. ``info`` works on
a bag directory, a bare ``.mcap`` or a split bag, and on truncated or damaged files (it says
so). ``info --check`` decodes and checks every chunk of every file and prints each file's
integrity; its exit status is 1 when any file is damaged or incomplete.
"""

from __future__ import annotations

import argparse
from datetime import datetime, timezone
import json
from pathlib import Path
import sys
from typing import Any

__all__ = ['register', 'run_info', 'run_repair', 'format_info', 'info_dict']


def _size(n: int) -> str:
    value = float(n)
    for unit in ('B', 'KiB', 'MiB', 'GiB'):
        if value < 1024 or unit == 'GiB':
            return f'{value:.1f} {unit}' if unit != 'B' else f'{n} B'
        value /= 1024
    return f'{n} B'


def _stamp(ns: int) -> str:
    t = datetime.fromtimestamp(ns / 1e9, tz=timezone.utc)
    return f'{t:%b %e %Y %H:%M:%S}.{ns % 1_000_000_000:09d} ({ns // 10**9}.{ns % 10**9:09d})'


def info_dict(reader: Any) -> dict[str, Any]:
    """The facts ``info`` prints, as a JSON-able mapping."""
    meta = reader.metadata or reader.recorded_metadata
    return {
        'path': str(reader.path),
        'files': [str(f.name) for f in reader.files],
        'bag_size': sum(f.stat().st_size for f in reader.files),
        'storage_identifier': 'mcap',
        'ros_distro': meta.ros_distro if meta is not None else '',
        'metadata_version': meta.version if meta is not None else None,
        'duration_ns': reader.duration_ns,
        'start_ns': reader.start_time_ns,
        'end_ns': reader.end_time_ns,
        'message_count': reader.message_count,
        'topics': [{'name': n, 'type': t.type, 'count': reader.counts[n],
                    'serialization_format': t.serialization_format,
                    'offered_qos_profiles': t.offered_qos_profiles}
                   for n, t in reader.topics.items()],
        'complete': reader.complete,
        'problems': list(reader.problems),
    }


def format_info(d: dict[str, Any], *, verbose: bool = False) -> str:
    """``ros2 bag info`` layout."""
    pad = 19
    lines = [f'{"Files:":<{pad}}' + ('\n' + ' ' * pad).join(d['files']),
             f'{"Bag size:":<{pad}}{_size(d["bag_size"])}',
             f'{"Storage id:":<{pad}}{d["storage_identifier"]}',
             f'{"ROS Distro:":<{pad}}{d["ros_distro"] or "unknown"}',
             f'{"Duration:":<{pad}}{d["duration_ns"] / 1e9:.9f}s']
    if d['message_count']:
        lines += [f'{"Start:":<{pad}}{_stamp(d["start_ns"])}',
                  f'{"End:":<{pad}}{_stamp(d["end_ns"])}']
    lines.append(f'{"Messages:":<{pad}}{d["message_count"]}')
    topics = [t for t in d['topics'] if '/_service_event' not in t['name']]
    services = [t for t in d['topics'] if '/_service_event' in t['name']]
    rows = []
    for t in topics:
        row = (f'Topic: {t["name"]} | Type: {t["type"]} | Count: {t["count"]} | '
               f'Serialization Format: {t["serialization_format"]}')
        if verbose:
            q = t['offered_qos_profiles']
            row += ' | QoS: ' + (', '.join(f'{p["reliability"]}/{p["durability"]}/'
                                           f'{p["history"]}({p["depth"]})' for p in q)
                                 if q else 'unknown')
        rows.append(row)
    lines.append(f'{"Topic information:":<{pad}}' + ('\n' + ' ' * pad).join(rows))
    lines.append(f'{"Services:":<{pad}}{len(services)}')
    lines.append('Service information: ' + ('\n' + ' ' * 21).join(
        f'Service: {t["name"][:-len("/_service_event")]} | Type: '
        f'{t["type"].replace("_Event", "")} | Event Count: {t["count"]} | '
        f'Serialization Format: {t["serialization_format"]}' for t in services))
    if d['problems']:
        lines.append(f'{"Problems:":<{pad}}' + ('\n' + ' ' * pad).join(d['problems']))
        if Path(d['path']).is_dir():
            lines.append(' ' * pad + f'(run `auv-planner bag repair {d["path"]}`)')

    return '\n'.join(lines)


def integrity(reader: Any) -> list[dict[str, Any]]:
    """Per file: ``ok`` and what is wrong with it (after ``reader.verify()``)."""
    out = []
    for idx in reader.indexes:
        issues = ([idx.problem] if idx.problem else []) + [d.describe() for d in idx.damaged]
        out.append({'file': idx.path.name, 'ok': not issues and idx.complete,
                    'messages': idx.message_count, 'damaged_chunks': len(idx.damaged),
                    'issues': issues})
    return out


def format_integrity(rows: list[dict[str, Any]]) -> str:
    lines = ['Integrity:']
    for r in rows:
        state = 'ok' if r['ok'] else ('DAMAGED' if r['damaged_chunks'] else 'INCOMPLETE')
        lines.append(f'  {r["file"]}: {state} ({r["messages"]} messages readable'
                     + (f', {r["damaged_chunks"]} damaged chunks)' if r['damaged_chunks']
                        else ')'))
        lines += [f'    {issue}' for issue in r['issues']]
    return '\n'.join(lines)


def run_info(args: argparse.Namespace) -> int:
    from ..bag.reader import BagReader
    # tolerant: damage found while opening is listed under Problems rather than hiding the rest
    reader = BagReader(args.bag, warn=False, skip_damaged=True)
    rows = None
    if args.check:
        reader.verify()
        rows = integrity(reader)
    d = info_dict(reader)
    if rows is not None:
        d['integrity'] = rows
    if args.json:
        print(json.dumps(d, indent=2))
    else:
        print(format_info(d, verbose=args.verbose))
        if rows is not None:
            print(format_integrity(rows))
    return 1 if rows is not None and not all(r['ok'] for r in rows) else 0


def run_repair(args: argparse.Namespace) -> int:
    from ..bag.repair import repair_bag
    report = repair_bag(args.bag, backup=not args.no_backup)
    for problem in report.problems:
        print(f'found: {problem}', file=sys.stderr)
    if report.rewritten:
        print(f'rewrote {", ".join(report.rewritten)}'
              + ('' if args.no_backup else ' (originals kept as *.bak)'))
    else:
        print('all files were closed cleanly and are undamaged')
    if report.damaged:
        unknown = sum(1 for d in report.damaged if d.messages is None)
        print(f'dropped {len(report.damaged)} damaged chunks holding '
              f'{report.dropped_messages} messages'
              + (f' (and {unknown} chunks of unknown size)' if unknown else ''))
    print(f'wrote {Path(args.bag) / "metadata.yaml"}: {report.message_count} messages on '
          f'{len(report.metadata.topics) if report.metadata else 0} topics')
    return 0


def register(subparsers: Any) -> None:
    p = subparsers.add_parser('bag', help='inspect or repair rosbag2 MCAP bags',
                              description='Inspect (info) or repair rosbag2 MCAP bags.')
    sub = p.add_subparsers(dest='bag_command', metavar='ACTION')
    sub.required = True
    info = sub.add_parser('info', help='topics, types, counts, duration (like ros2 bag info)')
    info.add_argument('bag', type=Path, help='bag directory or .mcap file')
    info.add_argument('--json', action='store_true', help='print JSON instead of text')
    info.add_argument('-v', '--verbose', action='store_true', help='also show offered QoS')
    info.add_argument('--check', action='store_true',
                      help='decode and check every chunk (CRCs, indexes) and report each '
                           "file's integrity; exit status 1 when any file is damaged")
    info.set_defaults(func=run_info)
    rep = sub.add_parser('repair', help='rebuild summary and metadata.yaml after a crash',
                         description='Rewrite files that were not closed cleanly (kill -9, '
                                     'disk full) from their valid prefix and write '
                                     'metadata.yaml from the content.')
    rep.add_argument('bag', type=Path, help='bag directory')
    rep.add_argument('--no-backup', action='store_true',
                     help='do not keep the damaged originals as <file>.bak')
    rep.set_defaults(func=run_repair)
