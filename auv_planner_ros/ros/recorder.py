"""``recorder`` node: record topics into a rosbag2-compatible MCAP bag (``msg_docs/recorder.md``).

What ``ros2 bag record -s mcap`` does, in Python, for this package's topics: subscriptions are
raw (``raw=True``), so payloads are stored as the CDR bytes received, stamped with the node
clock at receipt. Each topic is subscribed once a publisher exists, with the QoS rosbag2 would
request from the publishers' offers (``get_publishers_info_by_topic``), and those offers are
stored as the topic's ``offered_qos_profiles`` so replay re-creates them (a latched ``map``
stays latched). With ``topics`` empty every topic discovered is recorded; discovery is polled
every ``discovery_period`` seconds, so late publishers are picked up.

No message is dropped under load: subscriptions keep ``queue_depth`` messages, the callback
only enqueues, and a dedicated thread serialises into the bag, flushing a chunk at least every
``flush_interval`` seconds so a ``kill -9`` loses at most that much. SIGINT and SIGTERM end
``rclpy.spin`` and :meth:`RecorderNode.close` finalises the bag (summary, ``metadata.yaml``).
A write error (disk full, unwritable directory) is logged once, recording stops, the part
already flushed stays readable, and ``main`` exits with status 1.

Reference: rosbag2_transport ``recorder.cpp`` (ros2/rosbag2, Jazzy) for discovery and QoS.
"""
from __future__ import annotations

import functools
import queue
import signal
import sys
import threading
from typing import Any, Sequence

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.node import Node

from .node_main import run_until
from ..bag.errors import BagWriteError, MessageDefinitionNotFound
from ..bag.metadata import BagMetadata
from ..bag.msgdefs import import_message_type
from ..bag.qos import adapt_request_to_offers, profile_to_dict
from ..bag.writer import BagWriter

__all__ = ['RecorderNode', 'DEFAULT_TOPICS', 'main']

DEFAULT_TOPICS = ('map', 'currents', 'goal_pose', 'odom', 'plan', 'cmd_vel', 'diagnostics')
_STOP = object()
_COMPRESSIONS = ('none', 'zstd', 'lz4')


class RecorderNode(Node):
    """Record ``topics`` (``None``: the parameter, default :data:`DEFAULT_TOPICS`; ``[]``: all)
    into the bag directory ``output``.

    In-process use (e.g. from a demo in a ``MultiThreadedExecutor``)::

        rec = RecorderNode('/tmp/run1', ['map', 'goal_pose', 'plan'])
        executor.add_node(rec)
        ...
        rec.close()          # finalises the bag; then destroy_node()
    """

    def __init__(self, output: str | None = None, topics: Sequence[str] | None = None, *,
                 compression: str | None = None, max_bag_size: int | None = None,
                 max_bag_duration: float | None = None, node_name: str = 'recorder',
                 **node_kwargs: Any) -> None:
        super().__init__(node_name, **node_kwargs)

        def declare(name: str, default: Any, description: str, **extra: Any) -> Any:
            desc = ParameterDescriptor(description=description, **extra)
            return self.declare_parameter(name, default, desc).value

        out = declare('output', output or '', 'Bag directory to create (must not exist).',
                      read_only=True)
        raw_topics = declare(
            'topics', list(DEFAULT_TOPICS) if topics is None else list(topics) or [''],
            'Topics to record; empty list (or [""]) records every topic discovered.',
            dynamic_typing=True, read_only=True)
        storage = declare('storage', 'mcap', 'Storage format; only mcap.', read_only=True)
        comp = declare('compression', compression or 'none',
                       'MCAP chunk compression: none, zstd or lz4.', read_only=True)
        size = declare('max_bag_size', int(max_bag_size or 0),
                       'Split into a new file before its size on disk (compressed, '
                       'indexes included) would pass this many bytes (0: never).',
                       integer_range=[IntegerRange(from_value=0, to_value=2**62, step=1)],
                       read_only=True)
        duration = declare('max_bag_duration', float(max_bag_duration or 0.0),
                           'Split into a new file after this many seconds (0: never).',
                           floating_point_range=[FloatingPointRange(from_value=0.0,
                                                                    to_value=1e9)],
                           read_only=True)
        self._depth = declare('queue_depth', 1000,
                              'Subscription history depth; large so bursts are not dropped.',
                              integer_range=[IntegerRange(from_value=1, to_value=100000,
                                                          step=1)])
        period = declare('discovery_period', 0.5, 'Seconds between topic discovery polls.',
                         floating_point_range=[FloatingPointRange(from_value=0.01,
                                                                  to_value=60.0)])
        flush = declare('flush_interval', 0.5,
                        'Seconds between forced chunk flushes (bounds loss on kill -9).',
                        floating_point_range=[FloatingPointRange(from_value=0.01,
                                                                 to_value=60.0)],
                        read_only=True)
        self.add_on_set_parameters_callback(self._validate_parameters)

        if not out:
            raise ValueError('recorder: parameter "output" (bag directory) is required')
        if storage != 'mcap':
            raise ValueError(f'recorder: storage {storage!r} is not supported (only mcap)')
        if comp not in _COMPRESSIONS:
            raise ValueError(f'recorder: compression must be one of {_COMPRESSIONS}')
        if raw_topics is None:  # `topics:=[]` on the command line arrives as "not set"
            raw_topics = []
        if isinstance(raw_topics, str):
            raw_topics = [t for t in raw_topics.replace(',', ' ').split()]
        names = [str(t) for t in raw_topics if str(t).strip()]
        self._wanted = {self.resolve_topic_name(t) for t in names} if names else None

        self.writer = BagWriter(out, compression=comp, max_bag_size=int(size),
                                max_bag_duration=float(duration), flush_interval=float(flush))
        self.writer.open()  # BagWriteError here: nothing to clean up yet
        self.output = self.writer.path
        self.error: BagWriteError | None = None
        self.received: dict[str, int] = {}
        self.written = 0
        self._flush = float(flush)
        self._queue: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self._subs: dict[str, Any] = {}
        self._closed = False
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._write_loop, name='bag-writer',
                                        daemon=True)
        self._thread.start()
        self._timer = self.create_timer(float(period), self._discover)
        self._discover()
        self.get_logger().info(
            f'recording {"all topics" if self._wanted is None else sorted(self._wanted)} '
            f'to {self.output}')

    # -- parameters ------------------------------------------------------------------------
    def _validate_parameters(self, params: list[Any]) -> SetParametersResult:
        for p in params:
            if p.name == 'queue_depth' and not (isinstance(p.value, int) and p.value >= 1):
                return SetParametersResult(successful=False, reason='queue_depth must be >= 1')
            if p.name == 'discovery_period' and not (isinstance(p.value, float) and
                                                     p.value > 0):
                return SetParametersResult(successful=False,
                                           reason='discovery_period must be > 0')
        for p in params:  # all valid: apply (depth: to topics subscribed from now on)
            if p.name == 'queue_depth':
                self._depth = int(p.value)
            elif p.name == 'discovery_period':
                self._timer.cancel()
                self.destroy_timer(self._timer)
                self._timer = self.create_timer(float(p.value), self._discover)
        return SetParametersResult(successful=True)

    # -- discovery -------------------------------------------------------------------------
    def _discover(self) -> None:
        if self._closed or self.error is not None:
            return
        for name, types in self.get_topic_names_and_types():
            if name in self._subs or not types:
                continue
            if self._wanted is not None and name not in self._wanted:
                continue
            infos = self.get_publishers_info_by_topic(name)
            if not infos:
                continue  # wait for a publisher: its QoS decides ours
            self._subscribe(name, types[0], [profile_to_dict(i.qos_profile) for i in infos])

    def _subscribe(self, name: str, msgtype: str, offers: list[dict[str, Any]]) -> None:
        try:
            cls = import_message_type(msgtype)
        except MessageDefinitionNotFound as e:
            self.get_logger().warning(f'not recording {name}: {e}')
            self._subs[name] = None
            return
        qos = adapt_request_to_offers(offers, depth=self._depth)
        self._queue.put(('topic', name, msgtype, offers))
        self.received[name] = 0
        self._subs[name] = self.create_subscription(
            cls, name, functools.partial(self._on_message, name), qos, raw=True)
        self.get_logger().info(
            f'subscribed to {name} [{msgtype}] ({qos.reliability.name.lower()}, '
            f'{qos.durability.name.lower()})')

    def _on_message(self, topic: str, data: bytes) -> None:
        self._queue.put((topic, data, self.get_clock().now().nanoseconds))
        self.received[topic] += 1

    # -- writing ---------------------------------------------------------------------------
    def _write_loop(self) -> None:
        while True:
            try:
                item = self._queue.get(timeout=self._flush)
            except queue.Empty:
                self._safe(self.writer.flush)
                continue
            if item is _STOP:
                return
            if self.error is not None:
                continue  # drain; the error was reported
            if item[0] == 'topic':
                _, name, msgtype, offers = item
                self._safe(self.writer.add_topic, name, msgtype, offered_qos_profiles=offers)
            else:
                if self._safe(self.writer.write, *item):
                    self.written += 1

    def _safe(self, fn: Any, *args: Any, **kwargs: Any) -> bool:
        if self.error is not None:
            return False
        try:
            fn(*args, **kwargs)
            return True
        except BagWriteError as e:
            self.error = e
            self.get_logger().error(f'recording stopped: {e}')
            return False

    def close(self) -> BagMetadata:
        """Stop recording and finalise the bag (idempotent); returns its metadata."""
        with self._lock:
            if self._closed:
                return self.writer.metadata
            self._closed = True
        self._timer.cancel()
        for sub in self._subs.values():
            if sub is not None:
                self.destroy_subscription(sub)
        self._queue.put(_STOP)
        self._thread.join()
        try:
            meta = self.writer.close()
        except BagWriteError as e:
            self.error = self.error or e
            meta = self.writer.metadata
        dropped = sum(self.received.values()) - self.written
        text = (f'bag {self.output} closed: {meta.message_count} messages on '
                f'{len(meta.topics)} topics' + (f', {dropped} NOT written' if dropped else ''))
        if self.context.ok():
            self.get_logger().info(text)
        else:  # after SIGINT/SIGTERM the context is gone and /rosout with it
            print(f'[recorder] {text}', file=sys.stderr)
        return meta


def main(args: list[str] | None = None) -> int:
    # a file size limit (ulimit -f) then fails the write with EFBIG, reported like a full disk,
    # instead of killing the process before the bag is finalised
    if hasattr(signal, 'SIGXFSZ'):
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    return run_until('recorder', RecorderNode, finished=lambda n: n.error is not None,
                     late_error=lambda n: None if n.error is None else str(n.error),
                     errors=(BagWriteError, ValueError), period=0.2, args=args)


if __name__ == '__main__':
    sys.exit(main())
