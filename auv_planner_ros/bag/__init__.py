"""rosbag2-compatible MCAP bags: writer, integrity-checking reader, crash and damage repair.

The layout is the one ``ros2 bag record -s mcap`` writes (see ``msg_docs/bags.md``): a
directory with ``metadata.yaml`` (version 9) and ``<name>_<i>.mcap`` files in the ``ros2``
profile. Nothing here needs a running ROS graph; rclpy is imported only for QoS objects and
message (de)serialization.
"""
from __future__ import annotations

from .errors import (BagCorruptError, BagError, BagReadError, BagTruncatedWarning,
                     BagWriteError, MessageDefinitionNotFound)
from .integrity import DamagedChunk
from .metadata import BagMetadata, FileInfo, TopicInfo, TopicMetadata
from .reader import BagMessage, BagReader
from .repair import repair_bag, RepairReport
from .writer import BagWriter

__all__ = ['BagError', 'BagReadError', 'BagCorruptError', 'BagTruncatedWarning',
           'BagWriteError', 'MessageDefinitionNotFound', 'DamagedChunk', 'BagMetadata',
           'FileInfo', 'TopicInfo', 'TopicMetadata',
           'BagMessage', 'BagReader', 'repair_bag', 'RepairReport', 'BagWriter']
