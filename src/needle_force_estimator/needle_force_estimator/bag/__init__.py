"""The bag layer: rosbag2 bags (MCAP, sqlite3) without rclpy, one module per job.

- `errors`: the layer's `BagError`.
- `definitions`: the Jazzy + needle_msgs typestore, ros2msg definitions, RIHS01 type hashes.
- `messages`: building and serializing messages offline.
- `qos`: QoS profiles as rosbag2 stores them.
- `metadata`: ``metadata.yaml`` (layout version 9).
- `writer`: `BagWriter` (MCAP storage, as ``ros2 bag record``).
- `repair`: a bag whose recorder was killed.
- `reader`: `BagReader` (MCAP or sqlite3, metadata v4-v9).
- `parsers`: fast CDR parsers (one joint of a JointState, a WrenchStamped).
- `mcap_chunks`: an indexed MCAP file chunk by chunk, and a writer over mcap's public records.
- `columns`: JointState / WrenchStamped columns decoded from a chunk with numpy.

The package re-exports the public API (``from needle_force_estimator import bag``;
``bag.BagReader``, ``bag.BagWriter``, ...), each name imported on first use, so a process that
needs one module (a live node: the CDR codec) loads only that one.

A bag is a rosbag2 directory holding ``metadata.yaml`` (layout version 9, as ROS 2 Jazzy writes
it) and ``<dirname>_<n>.mcap`` files (profile ``ros2``, ``ros2msg`` schemas with every nested
definition, CDR messages, zstd chunks, chunk index and summary), so ``ros2 bag info``, the
``rosbags`` library, the ``mcap`` readers and Foxglove open it. The reader also opens bags from a
stock ``ros2 bag record`` of Humble and later (metadata versions 4-9, MCAP or sqlite3).

Times on the bag API are integer nanoseconds (as rosbag2 stores them); the array helpers for the
offline processor return seconds.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .definitions import NEEDLE_PACKAGE, message_definition, type_hash, typestore
    from .errors import BagError
    from .messages import make_header, make_message, needle_message, serialize
    from .metadata import (
        METADATA_VERSION,
        ROS_DISTRO,
        BagMetadata,
        FileInfo,
        TopicInfo,
        TopicMetadata,
        add_custom_data,
    )
    from .parsers import (
        joint_state_parser,
        parse_joint_state,
        parse_wrench,
        read_joint_states,
        read_wrench,
    )
    from .qos import normalize_qos, qos_to_yaml
    from .reader import BagMessage, BagReader, UndecodableType
    from .repair import repair
    from .writer import DEFAULT_CHUNK_SIZE, BagWriter, TopicHandle

#: Re-exported name -> the module that defines it.
_EXPORTS = {
    'BagError': 'errors',
    'BagMessage': 'reader',
    'BagMetadata': 'metadata',
    'BagReader': 'reader',
    'BagWriter': 'writer',
    'DEFAULT_CHUNK_SIZE': 'writer',
    'FileInfo': 'metadata',
    'METADATA_VERSION': 'metadata',
    'NEEDLE_PACKAGE': 'definitions',
    'ROS_DISTRO': 'metadata',
    'TopicHandle': 'writer',
    'TopicInfo': 'metadata',
    'TopicMetadata': 'metadata',
    'UndecodableType': 'reader',
    'add_custom_data': 'metadata',
    'joint_state_parser': 'parsers',
    'make_header': 'messages',
    'make_message': 'messages',
    'message_definition': 'definitions',
    'needle_message': 'messages',
    'normalize_qos': 'qos',
    'parse_joint_state': 'parsers',
    'parse_wrench': 'parsers',
    'qos_to_yaml': 'qos',
    'read_joint_states': 'parsers',
    'read_wrench': 'parsers',
    'repair': 'repair',
    'serialize': 'messages',
    'type_hash': 'definitions',
    'typestore': 'definitions',
}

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
    'add_custom_data',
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


def __getattr__(name: str) -> Any:
    """A re-exported name, imported from its module on first use."""
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f'module {__name__!r} has no attribute {name!r}')
    value = getattr(importlib.import_module(f'.{module}', __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_EXPORTS})
