"""rosbag2 ``metadata.yaml`` (version 9, as ``ros2 bag record`` writes it in Jazzy).

Every field ``ros2 bag info``/``play`` read is written: ``version``, ``storage_identifier``,
``duration``, ``starting_time``, ``message_count``, ``topics_with_message_count`` (name, type,
serialization_format, offered_qos_profiles, type_description_hash), ``compression_format`` and
``compression_mode``, ``relative_file_paths``, ``files`` (per-file start, duration, count),
``custom_data`` and ``ros_distro``. Reading accepts versions 1-9 (the bags in rosbag2's own test
resources go back to version 4), normalising QoS to the v9 named form.

The compression fields describe rosbag2's *file/message* compression plugins; MCAP chunk
compression (zstd/lz4 inside the file) is transparent to rosbag2 and leaves them empty, which
is what ``ros2 bag record -s mcap --storage-preset-profile zstd_fast`` writes too.

Field layout: rosbag2_storage ``yaml.hpp`` (ros2/rosbag2, Jazzy).
"""
from __future__ import annotations

from dataclasses import dataclass, field
import os
from pathlib import Path
from typing import Any, Mapping

import yaml

from .errors import BagReadError
from .qos import metadata_profiles, parse_profiles, QosDict

__all__ = ['METADATA_FILENAME', 'METADATA_VERSION', 'TIME_MAX', 'TopicMetadata', 'TopicInfo',
           'FileInfo', 'BagMetadata']

METADATA_FILENAME = 'metadata.yaml'
METADATA_VERSION = 9
TIME_MAX = 0x7FFFFFFFFFFFFFFF  # rosbag2's starting_time of a bag without messages


@dataclass
class TopicMetadata:
    """One recorded topic: what ``ros2 bag info`` lists and ``play`` re-creates."""

    name: str
    type: str
    serialization_format: str = 'cdr'
    offered_qos_profiles: list[QosDict] = field(default_factory=list)
    type_description_hash: str = ''


@dataclass
class TopicInfo:
    """A topic and how many of its messages the bag holds."""

    topic_metadata: TopicMetadata
    message_count: int = 0


@dataclass
class FileInfo:
    """One storage file of the bag (split bags have several)."""

    path: str
    starting_time_ns: int = TIME_MAX
    duration_ns: int = 0
    message_count: int = 0


@dataclass
class BagMetadata:
    """The content of ``metadata.yaml``; times in nanoseconds since the epoch."""

    starting_time_ns: int = TIME_MAX
    duration_ns: int = 0
    message_count: int = 0
    topics: list[TopicInfo] = field(default_factory=list)
    relative_file_paths: list[str] = field(default_factory=list)
    files: list[FileInfo] = field(default_factory=list)
    storage_identifier: str = 'mcap'
    compression_format: str = ''
    compression_mode: str = ''
    custom_data: dict[str, str] | None = None
    ros_distro: str = 'jazzy'
    version: int = METADATA_VERSION

    # -- derived ---------------------------------------------------------------------------
    @property
    def end_time_ns(self) -> int:
        return self.starting_time_ns + self.duration_ns if self.message_count else 0

    def topic(self, name: str) -> TopicInfo | None:
        for t in self.topics:
            if t.topic_metadata.name == name:
                return t
        return None

    # -- serialisation ---------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """The ``rosbag2_bagfile_information`` mapping, keys in rosbag2's order."""
        v = self.version
        return {
            'version': v,
            'storage_identifier': self.storage_identifier,
            'duration': {'nanoseconds': int(self.duration_ns)},
            'starting_time': {'nanoseconds_since_epoch': int(self.starting_time_ns)},
            'message_count': int(self.message_count),
            'topics_with_message_count': [
                {'topic_metadata': {
                    'name': t.topic_metadata.name,
                    'type': t.topic_metadata.type,
                    'serialization_format': t.topic_metadata.serialization_format,
                    'offered_qos_profiles': metadata_profiles(
                        t.topic_metadata.offered_qos_profiles, v),
                    'type_description_hash': t.topic_metadata.type_description_hash,
                 },
                 'message_count': int(t.message_count)}
                for t in self.topics],
            'compression_format': self.compression_format,
            'compression_mode': self.compression_mode,
            'relative_file_paths': list(self.relative_file_paths),
            'files': [
                {'path': f.path,
                 'starting_time': {'nanoseconds_since_epoch': int(f.starting_time_ns)},
                 'duration': {'nanoseconds': int(f.duration_ns)},
                 'message_count': int(f.message_count)}
                for f in self.files],
            'custom_data': dict(self.custom_data) if self.custom_data else None,
            'ros_distro': self.ros_distro,
        }

    def to_yaml(self, *, wrapped: bool = True) -> str:
        """YAML text; ``wrapped`` adds the top-level ``rosbag2_bagfile_information`` key.

        The MCAP ``rosbag2`` metadata record holds the unwrapped form.
        """
        body = self.to_dict()
        doc = {'rosbag2_bagfile_information': body} if wrapped else body
        return yaml.safe_dump(doc, sort_keys=False, default_flow_style=False, width=1000)

    @classmethod
    def from_dict(cls, doc: Mapping[str, Any]) -> 'BagMetadata':
        """Parse a (wrapped or unwrapped) metadata mapping of any rosbag2 version."""
        info = doc.get('rosbag2_bagfile_information', doc)
        if not isinstance(info, Mapping) or 'version' not in info:
            raise BagReadError('not rosbag2 metadata (no rosbag2_bagfile_information.version)')

        def ns(node: Any, key: str) -> int:
            if isinstance(node, Mapping):
                return int(node.get(key, 0))
            return int(node or 0)

        topics = []
        for entry in info.get('topics_with_message_count') or []:
            tm = entry.get('topic_metadata', {})
            topics.append(TopicInfo(
                TopicMetadata(
                    name=str(tm.get('name', '')), type=str(tm.get('type', '')),
                    serialization_format=str(tm.get('serialization_format', 'cdr')),
                    offered_qos_profiles=parse_profiles(tm.get('offered_qos_profiles')),
                    type_description_hash=str(tm.get('type_description_hash', '') or '')),
                int(entry.get('message_count', 0))))
        files = [FileInfo(str(f.get('path', '')),
                          ns(f.get('starting_time'), 'nanoseconds_since_epoch'),
                          ns(f.get('duration'), 'nanoseconds'), int(f.get('message_count', 0)))
                 for f in info.get('files') or []]
        custom = info.get('custom_data')
        return cls(
            starting_time_ns=ns(info.get('starting_time'), 'nanoseconds_since_epoch'),
            duration_ns=ns(info.get('duration'), 'nanoseconds'),
            message_count=int(info.get('message_count', 0)),
            topics=topics,
            relative_file_paths=[str(p) for p in info.get('relative_file_paths') or []],
            files=files,
            storage_identifier=str(info.get('storage_identifier', '')),
            compression_format=str(info.get('compression_format', '') or ''),
            compression_mode=str(info.get('compression_mode', '') or ''),
            custom_data={str(k): str(v) for k, v in custom.items()} if custom else None,
            ros_distro=str(info.get('ros_distro', '') or ''),
            version=int(info['version']))

    @classmethod
    def from_yaml(cls, text: str) -> 'BagMetadata':
        try:
            doc = yaml.safe_load(text)
        except yaml.YAMLError as e:
            raise BagReadError(f'metadata is not valid YAML: {e}') from None
        if not isinstance(doc, Mapping):
            raise BagReadError('metadata is not a YAML mapping')
        return cls.from_dict(doc)

    @classmethod
    def load(cls, bag_dir: str | os.PathLike[str]) -> 'BagMetadata':
        path = Path(bag_dir) / METADATA_FILENAME
        try:
            text = path.read_text(encoding='utf-8')
        except OSError as e:
            raise BagReadError(f'cannot read {path}: {e.strerror or e}') from None
        return cls.from_yaml(text)

    def save(self, bag_dir: str | os.PathLike[str]) -> Path:
        """Write ``metadata.yaml`` atomically (a crash never leaves half a file)."""
        path = Path(bag_dir) / METADATA_FILENAME
        tmp = path.with_name(METADATA_FILENAME + '.tmp')
        with open(tmp, 'w', encoding='utf-8') as fh:
            fh.write(self.to_yaml())
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
        return path
