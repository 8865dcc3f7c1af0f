"""``replay`` node: play a bag with its recorded timing and QoS (``msg_docs/replay.md``).

The counterpart of ``ros2 bag play`` for this package: the stored CDR bytes are published
unchanged (``Publisher.publish(bytes)``), each topic with the QoS its recorded publishers
offered (:func:`..bag.qos.replay_offer`) — so a recorded ``map`` is republished reliable +
transient_local and a planner node started later still receives it, exactly as from Nav2's
map_server. An ``OccupancyGrid`` recorded without QoS (a bare ``.mcap`` from another writer) is
offered the same way, and ``qos_profile_overrides_path`` takes the override file ``ros2 bag
play --qos-profile-overrides-path`` reads.

The bag is checked whole before playback (:meth:`..bag.reader.BagReader.verify`): a damaged
chunk is refused (exit status 1) unless ``skip_damaged_chunks`` is set, and then the log says how
many messages were dropped. Any failure during playback also ends the process with status 1.

Any bag :class:`..bag.reader.BagReader` reads can be played: our recordings, bags from ``ros2
bag record``, bags written with ``rosbags``, split bags and the valid prefix of a truncated
file. Topics whose message type is not installed are skipped with a warning.

Timing: after ``delay`` seconds (default 1 s, so subscribers discover the new publishers before
the first message — without it the first messages of a bag go to nobody), message *i* is
published at ``t0 + (stamp_i - stamp_0) / rate``. Waiting happens on a playback thread with an
interruptible wait, not in an executor callback. Before exiting, replay waits until reliable
subscribers acknowledged everything (``wait_for_all_acked``), so a bag whose messages all share
one timestamp still arrives whole. On a loaded machine discovery can take longer than the
delay; ``wait_for_subscribers`` then holds playback until every topic has a subscriber.
It exits when done unless ``loop`` is set.
"""
from __future__ import annotations

from dataclasses import dataclass
import sys
import threading
import time
from typing import Any, Sequence

from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import ReliabilityPolicy

from .node_main import run_until
from ..bag.errors import BagError, MessageDefinitionNotFound
from ..bag.msgdefs import import_message_type
from ..bag.qos import load_qos_overrides, replay_offer
from ..bag.reader import BagReader

__all__ = ['ReplayNode', 'parse_remaps', 'main']


def _absolute(name: str) -> str:
    return name if name.startswith('/') else '/' + name


def parse_remaps(items: Sequence[str]) -> dict[str, str]:
    """``["from:=to", ...]`` -> {"/from": "/to"}; raises ValueError on a malformed entry."""
    out: dict[str, str] = {}
    for item in items:
        if not item:
            continue
        src, sep, dst = item.partition(':=')
        if not sep or not src.strip() or not dst.strip():
            raise ValueError(f'remap entry {item!r} is not "from:=to"')
        out[_absolute(src.strip())] = _absolute(dst.strip())
    return out


@dataclass
class _Output:
    name: str
    publisher: Any
    reliable: bool
    count: int = 0


class ReplayNode(Node):
    """Play ``bag`` (directory or ``.mcap``); :attr:`done` is set when playback finished."""

    def __init__(self, bag: str | None = None, *, rate: float | None = None,
                 loop: bool | None = None, start_offset: float | None = None,
                 topics: Sequence[str] | None = None, remap: Sequence[str] | None = None,
                 delay: float | None = None, node_name: str = 'replay',
                 **node_kwargs: Any) -> None:
        super().__init__(node_name, **node_kwargs)

        def declare(name: str, default: Any, description: str, **extra: Any) -> Any:
            return self.declare_parameter(
                name, default, ParameterDescriptor(description=description, **extra)).value

        positive = [FloatingPointRange(from_value=1e-3, to_value=1e6)]
        seconds = [FloatingPointRange(from_value=0.0, to_value=1e9)]
        path = declare('bag', bag or '', 'Bag directory or .mcap file to play.', read_only=True)
        self.rate = float(declare('rate', 1.0 if rate is None else float(rate),
                                  'Playback speed factor (2.0: twice as fast).',
                                  floating_point_range=positive))
        self.loop = bool(declare('loop', bool(loop), 'Start over when the bag ends.'))
        self.start_offset = float(declare(
            'start_offset', 0.0 if start_offset is None else float(start_offset),
            'Seconds into the bag to start from.', floating_point_range=seconds,
            read_only=True))
        raw_topics = declare('topics', list(topics) if topics else [''],
                             'Topics to play; empty plays every topic.', dynamic_typing=True,
                             read_only=True)
        raw_remap = declare('remap', list(remap) if remap else [''],
                            'Renames, each "from:=to".', dynamic_typing=True, read_only=True)
        self.delay = float(declare('delay', 1.0 if delay is None else float(delay),
                                   'Seconds to wait before the first message so subscribers '
                                   'discover the publishers.', floating_point_range=seconds,
                                   read_only=True))
        self.wait_for_subscribers = float(declare(
            'wait_for_subscribers', 0.0, 'After the delay, wait up to this many seconds until '
            'every topic with messages has a subscriber (0: do not wait).',
            floating_point_range=seconds, read_only=True))
        self.ack_timeout = float(declare(
            'ack_timeout', 5.0, 'Seconds to wait at the end for reliable subscribers to '
            'acknowledge every message.', floating_point_range=seconds))
        skip = bool(declare('skip_damaged_chunks', False, 'Play a damaged bag without its '
                            'damaged chunks (default: refuse it).', read_only=True))
        overrides_path = str(declare(
            'qos_profile_overrides_path', '', 'YAML file of QoS overrides per topic, the '
            'format of ros2 bag play --qos-profile-overrides-path.', read_only=True))
        self.add_on_set_parameters_callback(self._validate_parameters)

        if not path:
            raise ValueError('replay: parameter "bag" (bag directory or .mcap file) is required')
        raw_topics = [] if raw_topics is None else raw_topics  # `:=[]` arrives as not set
        raw_remap = [] if raw_remap is None else raw_remap
        if isinstance(raw_topics, str):
            raw_topics = raw_topics.replace(',', ' ').split()
        if isinstance(raw_remap, str):
            raw_remap = raw_remap.split()
        wanted = {_absolute(str(t).strip()) for t in raw_topics if str(t).strip()}
        remaps = parse_remaps([str(r) for r in raw_remap])

        overrides = load_qos_overrides(overrides_path) if overrides_path else {}
        self.reader = self._open(path, skip)
        self._outputs = self._make_outputs(wanted, remaps, overrides)
        self.published = 0
        self.failed: Exception | None = None
        self.done = threading.Event()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._play, name='bag-playback', daemon=True)
        self._thread.start()

    def _open(self, path: str, skip: bool) -> BagReader:
        """The bag, checked whole (BagCorruptError on damage unless ``skip``)."""
        t0 = time.monotonic()
        reader = BagReader(path, warn=False, skip_damaged=skip)
        damaged = reader.verify()
        self.get_logger().info(f'{path}: every chunk checked in {time.monotonic() - t0:.2f} s')
        for problem in reader.problems:
            self.get_logger().warning(f'{path}: {problem}')
        if damaged:
            self.get_logger().warning(
                f'skipping {len(damaged)} damaged chunk(s): {reader.dropped_messages} '
                'messages dropped' + (' (and chunks of unknown size)'
                                      if any(d.messages is None for d in damaged) else ''))
        return reader

    def _make_outputs(self, wanted: set[str], remaps: dict[str, str],
                      overrides: dict[str, Any]) -> dict[str, _Output]:
        """A publisher per played topic, with the QoS :func:`replay_offer` chooses."""
        for topic in sorted(set(overrides) - {_absolute(n) for n in self.reader.topics}):
            self.get_logger().warning(f'QoS override for {topic}: no such topic in the bag')
        outputs: dict[str, _Output] = {}
        for name, meta in self.reader.topics.items():
            if wanted and _absolute(name) not in wanted:
                continue
            try:
                cls = import_message_type(meta.type)
            except MessageDefinitionNotFound as e:
                self.get_logger().warning(f'not playing {name}: {e}')
                continue
            out = remaps.get(_absolute(name), name)
            override = overrides.get(_absolute(name), overrides.get(_absolute(out)))
            qos, why = replay_offer(meta.type, meta.offered_qos_profiles, override)
            if why != 'as recorded':
                self.get_logger().info(
                    f'{out}: {qos.reliability.name.lower()}, {qos.durability.name.lower()}, '
                    f'{qos.history.name.lower()}({qos.depth}): {why}')
            outputs[name] = _Output(out, self.create_publisher(cls, out, qos),
                                    qos.reliability == ReliabilityPolicy.RELIABLE)
        if not outputs:
            self.get_logger().warning('no playable topic in the bag')
        return outputs

    def _validate_parameters(self, params: list[Any]) -> SetParametersResult:
        for p in params:
            if p.name == 'rate' and not (isinstance(p.value, float) and p.value > 0):
                return SetParametersResult(successful=False, reason='rate must be > 0')
            if p.name == 'rate':
                self.rate = float(p.value)
            if p.name == 'loop':
                self.loop = bool(p.value)
        return SetParametersResult(successful=True)

    @property
    def counts(self) -> dict[str, int]:
        """Messages published so far per (output) topic."""
        return {o.name: o.count for o in self._outputs.values()}

    def _play(self) -> None:
        try:
            if self._stop.wait(self.delay):
                return
            if self.wait_for_subscribers > 0 and not self._await_subscribers():
                return
            start_ns = None
            if self.start_offset > 0 and self.reader.message_count:
                start_ns = self.reader.start_time_ns + int(self.start_offset * 1e9)
            while not self._stop.is_set():
                self._play_once(start_ns)
                if not self.loop:
                    break
            for o in self._outputs.values():
                if o.reliable and not self._stop.is_set():
                    o.publisher.wait_for_all_acked(Duration(seconds=self.ack_timeout))
            self.get_logger().info(f'replay finished: {self.published} messages published')
        except Exception as e:  # noqa: BLE001  a playback failure must end the node, visibly
            self.failed = e
            self.get_logger().error(f'replay failed: {e}')
        finally:
            self.done.set()

    def _await_subscribers(self) -> bool:
        """Until each topic that has messages is subscribed; False when stopped."""
        pending = [o for n, o in self._outputs.items() if self.reader.counts.get(n, 0)]
        end = time.monotonic() + self.wait_for_subscribers
        while pending and time.monotonic() < end:
            pending = [o for o in pending if o.publisher.get_subscription_count() == 0]
            if self._stop.wait(0.05):
                return False
        if pending:
            self.get_logger().warning('no subscriber yet on ' +
                                      ', '.join(o.name for o in pending) + '; playing anyway')
        return True

    def _play_once(self, start_ns: int | None) -> None:
        first_stamp: int | None = None
        t0 = 0.0
        for m in self.reader.messages(list(self._outputs), start_ns=start_ns):
            if first_stamp is None:
                first_stamp, t0 = m.timestamp_ns, time.monotonic()
            due = t0 + (m.timestamp_ns - first_stamp) / 1e9 / self.rate
            wait = due - time.monotonic()
            if wait > 0 and self._stop.wait(wait):
                return
            if self._stop.is_set():
                return
            out = self._outputs[m.topic]
            out.publisher.publish(m.data)
            out.count += 1
            self.published += 1

    def close(self) -> None:
        """Stop playback (idempotent)."""
        self._stop.set()
        self._thread.join(timeout=5.0)


def main(args: list[str] | None = None) -> int:
    return run_until('replay', ReplayNode, finished=lambda n: n.done.is_set(),
                     late_error=lambda n: (None if n.failed is None
                                           else f'playback failed: {n.failed}'),
                     errors=(BagError, ValueError), period=0.1, args=args)


if __name__ == '__main__':
    sys.exit(main())
