"""Pure-Python rosbag2 bag I/O: MCAP writer, repair, reader for MCAP and sqlite3 bags.

No rclpy import: the recorder/player nodes and the offline tools build on this module. It
re-exports the `needle_force_estimator.bag` subpackage, one module per job: `bag.definitions`
(typestore, definitions, type hashes), `bag.messages` (building and serializing messages),
`bag.qos`, `bag.metadata`, `bag.writer`, `bag.repair`, `bag.reader`, `bag.parsers` (fast CDR
parsers), plus the streaming `bag.mcap_chunks` and `bag.columns` used by process_bag.

A bag is a rosbag2 directory holding ``metadata.yaml`` (layout version 9, as ROS 2 Jazzy writes
it) and ``<dirname>_<n>.mcap`` files (profile ``ros2``, ``ros2msg`` schemas with every nested
definition, CDR messages, zstd chunks, chunk index and summary), so ``ros2 bag info``, the
``rosbags`` library, the ``mcap`` readers and Foxglove open it. The reader also opens bags from a
stock ``ros2 bag record`` of Humble and later (metadata versions 4-9, MCAP or sqlite3).

Times on the bag API are integer nanoseconds (as rosbag2 stores them); the array helpers for the
offline processor return seconds.
"""

from __future__ import annotations

from .bag.definitions import NEEDLE_PACKAGE, message_definition, type_hash, typestore
from .bag.errors import BagError
from .bag.messages import make_header, make_message, needle_message, serialize
from .bag.metadata import METADATA_VERSION, ROS_DISTRO, BagMetadata, FileInfo, TopicMetadata
from .bag.parsers import (
    joint_state_parser,
    parse_joint_state,
    parse_wrench,
    read_joint_states,
    read_wrench,
)
from .bag.qos import normalize_qos, qos_to_yaml
from .bag.reader import BagMessage, BagReader, TopicInfo, UndecodableType
from .bag.repair import repair
from .bag.writer import DEFAULT_CHUNK_SIZE, BagWriter, TopicHandle

__all__ = [
    'DEFAULT_CHUNK_SIZE',
    'METADATA_VERSION',
    'NEEDLE_PACKAGE',
    'ROS_DISTRO',
    'BagError',
    'BagMessage',
    'BagMetadata',
    'BagReader',
    'BagWriter',
    'FileInfo',
    'TopicHandle',
    'TopicInfo',
    'TopicMetadata',
    'UndecodableType',
    'make_header',
    'make_message',
    'message_definition',
    'needle_message',
    'normalize_qos',
    'joint_state_parser',
    'parse_joint_state',
    'parse_wrench',
    'qos_to_yaml',
    'read_joint_states',
    'read_wrench',
    'repair',
    'serialize',
    'type_hash',
    'typestore',
]
