"""Pure-Python rosbag2 bag I/O: MCAP writer, repair, reader for MCAP and sqlite3 bags.

No rclpy import: the recorder/player nodes and the offline tools build on this module.

A bag is a rosbag2 directory holding ``metadata.yaml`` (layout version 9, as ROS 2 Jazzy writes
it) and ``<dirname>_<n>.mcap`` files (profile ``ros2``, ``ros2msg`` schemas with every nested
definition, CDR messages, zstd chunks, chunk index and summary), so ``ros2 bag info``, the
``rosbags`` library, the ``mcap`` readers and Foxglove open it. The reader also opens bags from a
stock ``ros2 bag record`` of Humble and later (metadata versions 4-9, MCAP or sqlite3).

Times on the bag API are integer nanoseconds (as rosbag2 stores them); the array helpers for the
offline processor return seconds.
"""

from __future__ import annotations

import functools
import heapq
import json
import os
import re
import shutil
import struct
import sys
import warnings
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any, NamedTuple

import numpy as np
import yaml
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Footer, Message, MessageIndex, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType, Writer
from rosbags.interfaces import MessageDefinitionFormat, Nodetype
from rosbags.rosbag2 import Reader as _RosbagsReader
from rosbags.rosbag2.metadata import dump_qos_v9
from rosbags.serde import SerdeError
from rosbags.typesys import (
    Stores,
    TypesysError,
    get_types_from_idl,
    get_types_from_msg,
    get_typestore,
)
from rosbags.typesys.store import Typestore

__all__ = [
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

METADATA_VERSION = 9
ROS_DISTRO = 'jazzy'
NEEDLE_PACKAGE = 'needle_msgs'
# rosbag2's default MCAP chunk size (rosbag2_storage_mcap, 768 KiB).
DEFAULT_CHUNK_SIZE = 786432
_INT64_MAX = 2**63 - 1
_DELIMITER = '=' * 80
_PRIMITIVES = frozenset(
    {
        'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
        'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring',
    }
)
# Same expression rosbag2's LocalMessageDefinitionSource uses to find a .msg's dependencies.
_MSG_FIELD_TYPE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
_PLAIN_YAML = re.compile(r'^[A-Za-z0-9_/][A-Za-z0-9_/.\-]*$')


class BagError(Exception):
    """Any failure of this module: missing, unreadable, corrupt or unsupported bags, bad input."""


# --------------------------------------------------------------------------------------------
# Types: typestore, message definitions, type hashes
# --------------------------------------------------------------------------------------------


def _share_dirs() -> list[Path]:
    """Return the ``share`` directories to search for interface files, most specific first."""
    dirs: list[Path] = []
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if prefix:
            dirs.append(Path(prefix) / 'share')
    dirs.append(Path(sys.prefix) / 'share')
    return [d for d in dict.fromkeys(dirs) if d.is_dir()]


def _needle_msg_dir() -> Path | None:
    """Locate the needle_msgs ``msg`` directory: installed share first, then the source tree."""
    try:
        from ament_index_python.packages import get_package_share_directory

        candidate = Path(get_package_share_directory(NEEDLE_PACKAGE)) / 'msg'
        if candidate.is_dir():
            return candidate
    except Exception:  # noqa: BLE001 - ament index absent or package not installed
        pass
    for share in _share_dirs():
        if (candidate := share / NEEDLE_PACKAGE / 'msg').is_dir():
            return candidate
    candidate = Path(__file__).resolve().parent.parent.parent / NEEDLE_PACKAGE / 'msg'
    return candidate if candidate.is_dir() else None


@functools.cache
def _needle_types() -> dict[str, Any]:
    """Parse the needle_msgs .msg files into a rosbags typesdict (empty if not found)."""
    msg_dir = _needle_msg_dir()
    if msg_dir is None:
        warnings.warn('needle_msgs definitions not found; needle types unavailable', stacklevel=2)
        return {}
    types: dict[str, Any] = {}
    for path in sorted(msg_dir.glob('*.msg')):
        types.update(get_types_from_msg(path.read_text(), f'{NEEDLE_PACKAGE}/msg/{path.stem}'))
    return types


def _new_typestore() -> Typestore:
    """Build a fresh Jazzy typestore with the needle_msgs types registered."""
    store = get_typestore(Stores.ROS2_JAZZY)
    if types := _needle_types():
        store.register(types)
    return store


@functools.cache
def typestore() -> Typestore:
    """Return the shared rosbags typestore: ROS 2 Jazzy plus the needle_msgs definitions.

    Returns:
        The cached typestore. Do not register bag-specific types in it (BagReader keeps its own).

    """
    return _new_typestore()


def _split_typename(typename: str) -> tuple[str, str, str]:
    """Split ``pkg/msg/Type`` or ``pkg/Type`` into (package, namespace, type)."""
    parts = typename.split('/')
    if len(parts) == 2:
        return parts[0], 'msg', parts[1]
    if len(parts) == 3:
        return parts[0], parts[1], parts[2]
    raise BagError(f'type name {typename!r} is not of the form pkg/msg/Type')


def _full_typename(typename: str) -> str:
    pkg, ns, name = _split_typename(typename)
    return f'{pkg}/{ns}/{name}'


def _interface_file(typename: str, suffix: str) -> Path | None:
    """Find the installed interface file (``.msg``/``.json``) of a type."""
    pkg, ns, name = _split_typename(typename)
    if pkg == NEEDLE_PACKAGE and ns == 'msg' and (msg_dir := _needle_msg_dir()):
        candidate = msg_dir / f'{name}{suffix}'
        if candidate.is_file():
            return candidate
    for share in _share_dirs():
        if (candidate := share / pkg / ns / f'{name}{suffix}').is_file():
            return candidate
    return None


def _single_msg_text(typename: str, store: Typestore | None) -> str:
    """Return the .msg text of one type: the installed file, else generated from the store."""
    if (path := _interface_file(typename, '.msg')) is not None:
        return path.read_text()
    store = store or typestore()  # built only when a file is missing (it takes ~0.2 s)
    full = _full_typename(typename)
    if full not in store.fielddefs:
        raise BagError(f'no definition for message type {full!r}')
    text, _ = store.gendefhash(full, {}, ros_version=2)
    return text


def message_definition(typename: str, *, store: Typestore | None = None) -> str:
    """Return the full ``ros2msg`` schema text that rosbag2's MCAP writer embeds for a type.

    The top-level .msg text, then for each dependency (depth first, each once) a line of 80
    ``=``, ``MSG: pkg/Type`` and its text, exactly as rosbag2's LocalMessageDefinitionSource
    builds it. Installed .msg files are used where found (comments included); types without a
    file fall back to text generated from the typestore.

    Args:
        typename: Message type, ``pkg/msg/Type``.
        store: Typestore for the fallback; the shared one by default.

    Returns:
        The schema text.

    Raises:
        BagError: The type is unknown.

    """
    seen: set[str] = set()

    def append(name: str, depth: int) -> str:
        if depth <= 0:
            raise BagError(f'recursion too deep resolving the definition of {typename!r}')
        text = _single_msg_text(name, store)
        pkg = _split_typename(name)[0]
        deps = set()
        for match in _MSG_FIELD_TYPE.finditer(text):
            dep = match.group(1)
            if dep in _PRIMITIVES:
                continue
            deps.add(dep if '/' in dep else f'{pkg}/{dep}')
        result = text
        for dep in sorted(deps):
            if dep not in seen:
                seen.add(dep)
                result += f'\n{_DELIMITER}\nMSG: {dep}\n' + append(dep, depth - 1)
        return result

    return append(_full_typename(typename), 50)


def type_hash(typename: str, *, store: Typestore | None = None) -> str:
    """Return the RIHS01 type description hash of a type.

    Taken from the installed ``.json`` type description where present (rosidl's own value),
    else computed by rosbags' ``hash_rihs01``.

    Args:
        typename: Message type, ``pkg/msg/Type``.
        store: Typestore for the computed hash; the shared one by default.

    Returns:
        ``RIHS01_<sha256 hex>``, or '' if the type is unknown.

    """
    full = _full_typename(typename)
    if (path := _interface_file(full, '.json')) is not None:
        try:
            for entry in json.loads(path.read_text()).get('type_hashes', []):
                if entry.get('type_name') == full:
                    return str(entry['hash_string'])
        except (OSError, ValueError, KeyError):
            pass
    store = store or typestore()
    if full not in store.fielddefs:
        return ''
    return store.hash_rihs01(full)


# --------------------------------------------------------------------------------------------
# Building and serializing messages offline
# --------------------------------------------------------------------------------------------

_DTYPES = {
    'bool': np.bool_, 'byte': np.uint8, 'char': np.uint8, 'int8': np.int8, 'uint8': np.uint8,
    'int16': np.int16, 'uint16': np.uint16, 'int32': np.int32, 'uint32': np.uint32,
    'int64': np.int64, 'uint64': np.uint64, 'float32': np.float32, 'float64': np.float64,
}


def _base_default(base: str) -> Any:
    if base in ('string', 'wstring'):
        return ''
    if base == 'bool':
        return False
    if base in ('float32', 'float64'):
        return 0.0
    return 0


def _field_value(desc: Any, value: Any, store: Typestore, where: str) -> Any:
    """Convert a plain value (or None for the default) to what rosbags serializes."""
    kind, args = desc
    if kind == Nodetype.BASE:
        base = args[0]
        if value is None:
            return _base_default(base)
        if base in ('string', 'wstring'):
            return str(value)
        if base == 'bool':
            return bool(value)
        return float(value) if base.startswith('float') else int(value)
    if kind == Nodetype.NAME:
        return _build(args, value, store, where)
    (subkind, subargs), count = args
    if subkind == Nodetype.BASE and subargs[0] in _DTYPES:
        dtype = _DTYPES[subargs[0]]
        if value is None:
            value = np.zeros(count if kind == Nodetype.ARRAY else 0, dtype=dtype)
        arr = np.asarray(value, dtype=dtype).reshape(-1)
        if kind == Nodetype.ARRAY and arr.size != count:
            raise BagError(f'{where}: expected {count} elements, got {arr.size}')
        return arr
    items = list(value) if value is not None else []
    if kind == Nodetype.ARRAY and value is None:
        items = [None] * count
    if kind == Nodetype.ARRAY and len(items) != count:
        raise BagError(f'{where}: expected {count} elements, got {len(items)}')
    return [_field_value((subkind, subargs), item, store, where) for item in items]


def _build(typename: str, value: Any, store: Typestore, where: str) -> Any:
    cls = store.types[typename]
    if value is not None and not isinstance(value, Mapping):
        if getattr(value, '__msgtype__', None) == typename:
            return value
        raise BagError(f'{where}: expected a {typename} or a dict, got {type(value).__name__}')
    values = dict(value or {})
    fields = store.fielddefs[typename][1]
    names = {name for name, _ in fields}
    if unknown := sorted(set(values) - names):
        raise BagError(f'{where}: {typename} has no field(s) {", ".join(unknown)}')
    kwargs = {
        name: _field_value(desc, values.get(name), store, f'{where}.{name}')
        for name, desc in fields
    }
    return cls(**kwargs)


def make_message(typename: str, values: Mapping[str, Any] | None = None, /, **fields: Any) -> Any:
    """Build a message object from plain values; missing fields get their zero defaults.

    Nested messages may be given as dicts, arrays as lists or numpy arrays.

    Args:
        typename: Message type, ``pkg/msg/Type``.
        values: Field values as a mapping (optional).
        **fields: More field values.

    Returns:
        A rosbags message object that `serialize` accepts.

    Raises:
        BagError: Unknown type or field, wrong array length.

    """
    store = typestore()
    full = _full_typename(typename)
    if full not in store.types:
        raise BagError(f'unknown message type {full!r}')
    return _build(full, {**(values or {}), **fields}, store, full)


def make_header(stamp_ns: int, frame_id: str = '') -> Any:
    """Build a ``std_msgs/msg/Header`` from a stamp in integer nanoseconds."""
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    return make_message(
        'std_msgs/msg/Header', stamp={'sec': sec, 'nanosec': nanosec}, frame_id=frame_id
    )


def needle_message(name: str, *, stamp_ns: int, frame_id: str = '', **fields: Any) -> Any:
    """Build a needle_msgs message (e.g. ``'CuttingForce'``) with its header stamped.

    Args:
        name: Type name inside needle_msgs (``'CuttingForce'``) or full ``needle_msgs/msg/X``.
        stamp_ns: Header stamp [ns].
        frame_id: Header frame id.
        **fields: Field values in SI units.

    Returns:
        The message object.

    """
    typename = name if '/' in name else f'{NEEDLE_PACKAGE}/msg/{name}'
    return make_message(typename, header=make_header(stamp_ns, frame_id), **fields)


def serialize(message: Any, typename: str, *, little_endian: bool = True) -> bytes:
    """Serialize a message object or a dict of plain values to CDR through the typestore.

    Args:
        message: Message object, or a mapping of field values (see `make_message`).
        typename: Message type, ``pkg/msg/Type``.
        little_endian: CDR byte order.

    Returns:
        CDR bytes with the 4-byte encapsulation header.

    Raises:
        BagError: Unknown type or a value that does not fit it.

    """
    full = _full_typename(typename)
    if isinstance(message, Mapping):
        message = make_message(full, message)
    try:
        return bytes(typestore().serialize_cdr(message, full, little_endian=little_endian))
    except (KeyError, SerdeError, struct.error, AttributeError, TypeError, ValueError) as exc:
        raise BagError(f'cannot serialize {full}: {exc}') from None


# --------------------------------------------------------------------------------------------
# QoS
# --------------------------------------------------------------------------------------------

_QOS_ENUMS = {
    'history': ['system_default', 'keep_last', 'keep_all', 'unknown'],
    'reliability': ['system_default', 'reliable', 'best_effort', 'unknown', 'best_available'],
    'durability': [
        'system_default', 'transient_local', 'volatile', 'unknown', 'best_available'
    ],
    'liveliness': [
        'system_default', 'automatic', 'manual_by_node', 'manual_by_topic', 'unknown',
        'best_available',
    ],
}
_QOS_INFINITE = {'sec': 9223372036, 'nsec': 854775807}
_QOS_DEFAULTS: dict[str, Any] = {
    'history': 'keep_last', 'depth': 10, 'reliability': 'reliable', 'durability': 'volatile',
    'deadline': _QOS_INFINITE, 'lifespan': _QOS_INFINITE, 'liveliness': 'automatic',
    'liveliness_lease_duration': _QOS_INFINITE, 'avoid_ros_namespace_conventions': False,
}


def normalize_qos(profile: Mapping[str, Any]) -> dict[str, Any]:
    """Normalize one QoS profile dict to rosbag2's v9 form (policy names as lower-case strings).

    Accepts integer enums (metadata <= v8) or names in any case; missing keys get rosbag2's
    defaults (keep_last 10, reliable, volatile, infinite durations, automatic liveliness).

    Raises:
        BagError: An unknown key or policy value.

    """
    if unknown := sorted(set(profile) - set(_QOS_DEFAULTS)):
        raise BagError(f'unknown QoS key(s) {", ".join(unknown)}')
    out: dict[str, Any] = {}
    for key, default in _QOS_DEFAULTS.items():
        value = profile.get(key, default)
        if key in _QOS_ENUMS:
            names = _QOS_ENUMS[key]
            if isinstance(value, int) and not isinstance(value, bool) and 0 <= value < len(names):
                value = names[value]
            elif isinstance(value, str) and value.lower() in names:
                value = value.lower()
            else:
                raise BagError(f'QoS {key} {value!r} is not one of {", ".join(names)}')
        elif key in ('deadline', 'lifespan', 'liveliness_lease_duration'):
            value = {'sec': int(value['sec']), 'nsec': int(value['nsec'])}
        elif key == 'depth':
            value = int(value)
        else:
            value = bool(value)
        out[key] = value
    return out


def qos_to_yaml(profiles: Sequence[Mapping[str, Any]]) -> str:
    """Serialize QoS profiles to the YAML string rosbag2 stores (empty string for none)."""
    lines: list[str] = []
    for profile in profiles:
        qos = normalize_qos(profile)
        first = True
        for key, value in qos.items():
            lead = '- ' if first else '  '
            first = False
            if isinstance(value, dict):
                lines.append(f'{lead}{key}:')
                lines.append(f'    sec: {value["sec"]}')
                lines.append(f'    nsec: {value["nsec"]}')
            elif isinstance(value, bool):
                lines.append(f'{lead}{key}: {"true" if value else "false"}')
            else:
                lines.append(f'{lead}{key}: {value}')
    return '\n'.join(lines)


def _qos_from_rosbags(qos: Sequence[Any]) -> list[dict[str, Any]]:
    out = []
    for item in dump_qos_v9(list(qos)):
        try:
            out.append(normalize_qos(dict(item)))
        except BagError:
            out.append(dict(item))
    return out


# --------------------------------------------------------------------------------------------
# Metadata
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class FileInfo:
    """One storage file of a bag.

    Attributes:
        path: File name relative to the bag directory.
        starting_time_ns: Log time of the first message [ns].
        duration_ns: Last minus first log time [ns].
        message_count: Messages in the file.

    """

    path: str
    starting_time_ns: int
    duration_ns: int
    message_count: int


@dataclass(frozen=True)
class TopicMetadata:
    """A topic entry of ``metadata.yaml``.

    Attributes:
        name: Topic name.
        typename: Message type, ``pkg/msg/Type``.
        message_count: Messages on the topic.
        offered_qos_profiles: The publishers' QoS profiles (v9 dicts).
        type_description_hash: RIHS01 hash or ''.
        serialization_format: Always ``cdr`` for bags this module writes.

    """

    name: str
    typename: str
    message_count: int
    offered_qos_profiles: tuple[Mapping[str, Any], ...] = ()
    type_description_hash: str = ''
    serialization_format: str = 'cdr'


@dataclass(frozen=True)
class BagMetadata:
    """The content of a ``metadata.yaml`` this module writes (rosbag2 layout version 9)."""

    files: tuple[FileInfo, ...]
    topics: tuple[TopicMetadata, ...]
    custom_data: Mapping[str, str] = field(default_factory=dict)
    storage_identifier: str = 'mcap'
    ros_distro: str = ROS_DISTRO
    version: int = METADATA_VERSION

    @property
    def message_count(self) -> int:
        """Messages in the bag."""
        return sum(f.message_count for f in self.files)

    @property
    def starting_time_ns(self) -> int:
        """First log time [ns]; rosbag2's INT64_MAX for an empty bag."""
        starts = [f.starting_time_ns for f in self.files if f.message_count]
        return min(starts) if starts else _INT64_MAX

    @property
    def duration_ns(self) -> int:
        """Last minus first log time [ns]; 0 for an empty bag."""
        used = [f for f in self.files if f.message_count]
        if not used:
            return 0
        return max(f.starting_time_ns + f.duration_ns for f in used) - self.starting_time_ns

    def to_yaml(self) -> str:
        """Render ``metadata.yaml`` the way rosbag2 (yaml-cpp) lays it out."""

        def scalar(value: str) -> str:
            return value if _PLAIN_YAML.match(value) else json.dumps(value)

        out = [
            'rosbag2_bagfile_information:',
            f'  version: {self.version}',
            f'  storage_identifier: {self.storage_identifier}',
            '  duration:',
            f'    nanoseconds: {self.duration_ns}',
            '  starting_time:',
            f'    nanoseconds_since_epoch: {self.starting_time_ns}',
            f'  message_count: {self.message_count}',
            '  topics_with_message_count:',
        ]
        if not self.topics:
            out.append('    []')
        for topic in self.topics:
            out += [
                '    - topic_metadata:',
                f'        name: {scalar(topic.name)}',
                f'        type: {scalar(topic.typename)}',
                f'        serialization_format: {topic.serialization_format}',
                '        offered_qos_profiles: '
                + json.dumps(qos_to_yaml(topic.offered_qos_profiles)),
                f'        type_description_hash: {json.dumps(topic.type_description_hash)}'
                if not topic.type_description_hash
                else f'        type_description_hash: {topic.type_description_hash}',
                f'      message_count: {topic.message_count}',
            ]
        out += ['  compression_format: ""', '  compression_mode: ""', '  relative_file_paths:']
        out += [f'    - {scalar(f.path)}' for f in self.files] or ['    []']
        out.append('  files:')
        for info in self.files:
            out += [
                f'    - path: {scalar(info.path)}',
                '      starting_time:',
                f'        nanoseconds_since_epoch: {info.starting_time_ns}',
                '      duration:',
                f'        nanoseconds: {info.duration_ns}',
                f'      message_count: {info.message_count}',
            ]
        if not self.files:
            out.append('    []')
        if self.custom_data:
            out.append('  custom_data:')
            out += [f'    {scalar(k)}: {json.dumps(str(v))}' for k, v in self.custom_data.items()]
        else:
            out.append('  custom_data: ~')
        out.append(f'  ros_distro: {scalar(self.ros_distro) if self.ros_distro else chr(34) * 2}')
        return '\n'.join(out) + '\n'

    def write(self, directory: Path) -> None:
        """Write ``metadata.yaml`` into a bag directory atomically."""
        tmp = directory / 'metadata.yaml.tmp'
        tmp.write_text(self.to_yaml())
        os.replace(tmp, directory / 'metadata.yaml')


# --------------------------------------------------------------------------------------------
# Writer
# --------------------------------------------------------------------------------------------


class _Sink:
    """Unbuffered output for the mcap writer: every write reaches the OS (survives SIGKILL)."""

    def __init__(self, path: Path) -> None:
        self._fh = open(path, 'xb', buffering=0)  # noqa: SIM115 - closed by close()
        self.size = 0

    def write(self, data: bytes | memoryview) -> int:
        view = memoryview(data)
        while view:
            written = self._fh.write(view)
            view = view[written:]
            self.size += written
        return len(data)

    def tell(self) -> int:
        return self.size

    def flush(self) -> None:
        pass

    def close(self) -> None:
        self._fh.close()


@dataclass(frozen=True)
class TopicHandle:
    """A topic added to a `BagWriter`.

    Attributes:
        name: Topic name.
        typename: Message type, ``pkg/msg/Type``.
        qos: Offered QoS profiles (v9 dicts).
        msgdef: Embedded ``ros2msg`` schema text.
        type_hash: RIHS01 hash or ''.

    """

    name: str
    typename: str
    qos: tuple[Mapping[str, Any], ...]
    msgdef: str
    type_hash: str


@dataclass
class _OpenFile:
    name: str
    sink: _Sink
    writer: Writer
    channels: dict[str, int]
    schemas: dict[str, int]
    count: int = 0
    start_ns: int = 0
    end_ns: int = 0


_MESSAGE_HEADER = np.dtype([
    ('opcode', 'u1'), ('length', '<u8'), ('channel', '<u2'), ('sequence', '<u4'),
    ('log_time', '<u8'), ('publish_time', '<u8'),
])  # an MCAP Message record before its data: 31 bytes, packed


class _BulkMessageIndex(MessageIndex):
    """A chunk's MessageIndex record for one channel, serialized in one go (same bytes)."""

    def write(self, stream: Any) -> None:
        stream.start_record(Opcode.MESSAGE_INDEX)
        stream.write2(self.channel_id)
        stream.write4(len(self.records) * 16)
        stream.write(np.array(self.records, dtype='<u8').reshape(-1, 2).tobytes())
        stream.finish_record()


def _ns_array(values: Any, n: int, what: str) -> np.ndarray:
    """Integer nanoseconds as int64 (Python ints beyond int64 kept as object for the checks)."""
    arr = np.asarray(values)
    if arr.shape != (n,):
        raise BagError(f'{arr.size} {what}s for {n} messages')
    if arr.dtype.kind == 'i':
        return arr.astype(np.int64)
    if arr.dtype.kind == 'u':
        if n and arr.max() > _INT64_MAX:
            return np.array([int(v) for v in arr.tolist()], dtype=object)
        return arr.astype(np.int64)
    ints = [int(v) for v in (arr.tolist() if arr.dtype != object else arr)]
    try:
        return np.array(ints, dtype=np.int64)
    except OverflowError:
        return np.array(ints, dtype=object)


def _bulk_capable(writer: Writer) -> bool:
    """Whether this mcap Writer has the internals `_bulk_add` drives (mcap-python 1.x)."""
    builder = getattr(writer, '_Writer__chunk_builder', None)
    return (
        builder is not None
        and hasattr(builder, 'record_writer')
        and isinstance(getattr(builder, 'message_indices', None), dict)
        and hasattr(writer, '_Writer__statistics')
        and hasattr(writer, '_Writer__finalize_chunk')
        and isinstance(getattr(writer, '_Writer__chunk_size', None), int)
    )


def _bulk_add(writer: Writer, records: memoryview, ends: np.ndarray, channels: np.ndarray,
              times: np.ndarray) -> None:
    """Add pre-built Message records to an mcap Writer as its add_message calls would.

    The chunk builder's buffer, message indexes, times and counts and the writer's statistics
    are updated per run of messages, and a chunk is finished after the same message as
    ``add_message`` finishes it (the first whose record takes the chunk past its size).
    """
    builder = writer._Writer__chunk_builder  # type: ignore[attr-defined]
    stats = writer._Writer__statistics  # type: ignore[attr-defined]
    finalize = writer._Writer__finalize_chunk  # type: ignore[attr-defined]
    chunk_size = writer._Writer__chunk_size  # type: ignore[attr-defined]
    n = ends.shape[0]
    pos = 0
    while pos < n:
        base = int(ends[pos - 1]) if pos else 0
        start_count = builder.count
        # add_message finishes the chunk after the first record that makes count > chunk_size.
        last = int(np.searchsorted(ends, chunk_size - start_count + base, side='right'))
        stop = min(last + 1, n)
        seg_t = times[pos:stop]
        seg_c = channels[pos:stop]
        offsets = start_count + np.concatenate(([base], ends[pos:stop - 1])) - base
        t_min, t_max = int(seg_t.min()), int(seg_t.max())
        count = stop - pos
        if builder.num_messages == 0:
            builder.message_start_time = t_min
        else:
            builder.message_start_time = min(builder.message_start_time, t_min)
        builder.message_end_time = max(builder.message_end_time, t_max)
        if stats.message_count == 0:
            stats.message_start_time = t_min
        else:
            stats.message_start_time = min(stats.message_start_time, t_min)
        stats.message_end_time = max(stats.message_end_time, t_max)
        ids, first = np.unique(seg_c, return_index=True)
        indices = builder.message_indices
        for cid in ids[np.argsort(first, kind='stable')].tolist():
            sel = seg_c == cid
            entries = list(zip(seg_t[sel].tolist(), offsets[sel].tolist(), strict=True))
            have = indices.get(cid)
            if have:
                indices[cid] = _BulkMessageIndex(channel_id=cid, records=have.records + entries)
            else:
                indices[cid] = _BulkMessageIndex(channel_id=cid, records=entries)
            stats.channel_message_counts[cid] += len(entries)
        builder.num_messages += count
        stats.message_count += count
        builder.record_writer.write(records[base:int(ends[stop - 1])])
        if last < n:
            finalize()
        pos = stop


_COMPRESSION = {
    'zstd': CompressionType.ZSTD,
    'lz4': CompressionType.LZ4,
    'none': CompressionType.NONE,
    '': CompressionType.NONE,
}


class BagWriter:
    """Write a rosbag2 directory with MCAP storage, as ``ros2 bag record`` does.

    Example::

        with BagWriter('run1') as bag:
            topic = bag.add_topic('/needle/wrench', 'geometry_msgs/msg/WrenchStamped')
            bag.write(topic, stamp_ns, cdr_bytes)

    ``metadata.yaml`` is written at open (empty counts), at every split and at close, so a
    killed recorder leaves a directory `repair` can fix.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        compression: str | None = 'zstd',
        max_bag_size: int = 0,
        max_bag_duration: float = 0.0,
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        custom_data: Mapping[str, str] | None = None,
    ) -> None:
        """Create the bag directory and its first file.

        Args:
            path: Bag directory to create; must not exist.
            compression: MCAP chunk compression, ``'zstd'``, ``'lz4'`` or ``None``/``'none'``.
            max_bag_size: Split when a file exceeds this size [bytes]; 0 disables.
            max_bag_duration: Split when a file spans more than this [s]; 0 disables.
            chunk_size: MCAP chunk size [bytes] (uncompressed); a killed writer loses at most
                the chunk in progress.
            custom_data: Key/value strings for metadata ``custom_data``.

        Raises:
            BagError: Path exists, bad option.

        """
        self.path = Path(path)
        key = (compression or 'none').lower()
        if key not in _COMPRESSION:
            raise BagError(f'compression {compression!r} is not one of zstd, lz4, none')
        if max_bag_size < 0 or max_bag_duration < 0 or chunk_size <= 0:
            raise BagError('max_bag_size, max_bag_duration must be >= 0 and chunk_size > 0')
        if self.path.exists():
            raise BagError(f'{self.path}: already exists; choose a new bag directory')
        self._compression = _COMPRESSION[key]
        self._max_size = int(max_bag_size)
        self._max_duration_ns = int(max_bag_duration * 1e9)
        self._chunk_size = int(chunk_size)
        self._custom = dict(custom_data or {})
        self._topics: dict[str, TopicHandle] = {}
        self._counts: dict[str, int] = {}
        self._closed_files: list[FileInfo] = []
        self._file: _OpenFile | None = None
        self._closed = False
        try:
            self.path.mkdir(parents=True)
        except OSError as exc:
            raise BagError(f'{self.path}: cannot create bag directory: {exc.strerror}') from None
        self._open_file()
        self._write_metadata()

    # -- context manager -------------------------------------------------------------------
    def __enter__(self) -> BagWriter:
        """Return the writer."""
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        """Close the bag, also when the block raised."""
        self.close()

    # -- public API ------------------------------------------------------------------------
    @property
    def topics(self) -> dict[str, TopicHandle]:
        """Topics added so far, by name."""
        return dict(self._topics)

    @property
    def message_counts(self) -> dict[str, int]:
        """Messages written per topic."""
        return dict(self._counts)

    @property
    def message_count(self) -> int:
        """Messages written in total."""
        return sum(self._counts.values())

    @property
    def file_paths(self) -> list[Path]:
        """Storage files written so far (the open one last)."""
        names = [f.path for f in self._closed_files]
        if self._file is not None:
            names.append(self._file.name)
        return [self.path / n for n in names]

    def add_topic(
        self,
        name: str,
        typename: str,
        *,
        qos: Sequence[Mapping[str, Any]] | Mapping[str, Any] | None = None,
        msgdef: str | None = None,
        type_hash_value: str | None = None,
    ) -> TopicHandle:
        """Add a topic (idempotent for the same name and type).

        Args:
            name: Absolute topic name.
            typename: Message type, ``pkg/msg/Type``.
            qos: Offered QoS profile(s) as dicts (see `normalize_qos`); None records one default
                profile (reliable, volatile, keep_last 10), ``[]`` records none.
            msgdef: ``ros2msg`` schema text; by default `message_definition` (pass the input
                bag's definition to copy a type this typestore lacks).
            type_hash_value: RIHS01 hash; by default `type_hash`.

        Returns:
            The handle for `write`.

        Raises:
            BagError: Bad name, type clash, unknown type without ``msgdef``, closed writer.

        """
        self._check_open()
        if not name.startswith('/'):
            raise BagError(f'topic name {name!r} must be absolute (start with "/")')
        typename = _full_typename(typename)
        if (have := self._topics.get(name)) is not None:
            if have.typename != typename:
                raise BagError(f'topic {name} already added with type {have.typename}')
            return have
        if qos is None:
            profiles: list[Mapping[str, Any]] = [{}]
        else:
            profiles = [qos] if isinstance(qos, Mapping) else list(qos)
        handle = TopicHandle(
            name=name,
            typename=typename,
            qos=tuple(normalize_qos(p) for p in profiles),
            msgdef=msgdef if msgdef is not None else message_definition(typename),
            type_hash=type_hash_value if type_hash_value is not None else type_hash(typename),
        )
        self._topics[name] = handle
        self._counts[name] = 0
        assert self._file is not None
        self._register(self._file, handle)
        return handle

    def write(
        self,
        topic: TopicHandle | str,
        timestamp_ns: int,
        data: bytes | bytearray | memoryview,
        *,
        publish_time_ns: int | None = None,
    ) -> None:
        """Write one serialized message.

        Args:
            topic: Handle from `add_topic`, or the topic name.
            timestamp_ns: Log (receive) time [ns]; MCAP log_time and the bag's timeline.
            data: CDR bytes including the encapsulation header.
            publish_time_ns: Publish time [ns]; defaults to ``timestamp_ns``.

        Raises:
            BagError: Unknown topic, bad timestamp or data, closed writer.

        """
        self._check_open()
        name = topic.name if isinstance(topic, TopicHandle) else topic
        if name not in self._topics:
            raise BagError(f'topic {name!r} was not added to the bag')
        timestamp_ns = int(timestamp_ns)
        if not 0 <= timestamp_ns <= _INT64_MAX:
            raise BagError(f'timestamp {timestamp_ns} ns is out of range')
        if len(data) < 4 or data[0] != 0 or data[1] > 0x0B:
            raise BagError(f'data for {name} is not CDR (bad encapsulation header)')
        current = self._file
        assert current is not None
        if current.count and (
            (self._max_size and current.sink.size >= self._max_size)
            or (
                self._max_duration_ns
                and timestamp_ns - current.start_ns > self._max_duration_ns
            )
        ):
            self.split()
            current = self._file
            assert current is not None
        current.writer.add_message(
            channel_id=current.channels[name],
            log_time=timestamp_ns,
            data=bytes(data),
            publish_time=timestamp_ns if publish_time_ns is None else int(publish_time_ns),
            sequence=self._counts[name] & 0xFFFFFFFF,
        )
        if current.count == 0:
            current.start_ns = current.end_ns = timestamp_ns
        else:
            current.start_ns = min(current.start_ns, timestamp_ns)
            current.end_ns = max(current.end_ns, timestamp_ns)
        current.count += 1
        self._counts[name] += 1

    def write_many(
        self,
        topics: TopicHandle | str | Sequence[TopicHandle | str],
        timestamps_ns: Sequence[int] | np.ndarray,
        datas: Sequence[bytes | bytearray | memoryview],
        *,
        publish_times_ns: Sequence[int] | np.ndarray | None = None,
        topic_index: Sequence[int] | np.ndarray | None = None,
    ) -> None:
        """Write many serialized messages at once, as `write` would one after the other.

        The file written is byte for byte the one the same `write` calls produce (same chunks,
        message indexes, sequences and statistics), without the per-message overhead.

        Args:
            topics: One topic (handle or name) for all messages, or one per message; with
                ``topic_index``, the distinct topics it indexes.
            timestamps_ns: Log times [ns], one per message (any order, as for `write`).
            datas: CDR bytes (with the encapsulation header), one per message.
            publish_times_ns: Publish times [ns]; default the log times.
            topic_index: Per message, the index into ``topics`` of its topic.

        Raises:
            BagError: Unknown topic, bad timestamp, index or data, closed writer. Everything is
                checked before the first message is written: on error nothing is written.

        """
        self._check_open()
        if not isinstance(datas, list):
            datas = list(datas)
        n = len(datas)
        single = isinstance(topics, (TopicHandle, str))
        if topic_index is not None:
            distinct = [topics] if single else list(topics)  # type: ignore[list-item]
            index = np.asarray(topic_index)
            if index.shape != (n,) or (n and index.dtype.kind not in 'iu'):
                raise BagError(f'topic_index must be {n} integers')
            index = index.astype(np.int64)
            if n and (index.min() < 0 or index.max() >= len(distinct)):
                raise BagError('topic_index out of range')
        elif single:
            distinct = [topics]  # type: ignore[list-item]
            index = np.zeros(n, dtype=np.int64)
        else:
            per_message = list(topics)  # type: ignore[arg-type]
            if len(per_message) != n:
                raise BagError(f'{len(per_message)} topics for {n} messages')
            keys = [t.name if isinstance(t, TopicHandle) else t for t in per_message]
            positions: dict[str, int] = {}
            index = np.fromiter((positions.setdefault(k, len(positions)) for k in keys),
                                dtype=np.int64, count=n)
            distinct = list(positions)
        names = [t.name if isinstance(t, TopicHandle) else t for t in distinct]
        for name in names:
            if name not in self._topics:
                raise BagError(f'topic {name!r} was not added to the bag')
        times = _ns_array(timestamps_ns, n, 'timestamp')
        if n and (times.min() < 0 or times.max() > _INT64_MAX):
            bad = times[(times < 0) | (times > _INT64_MAX)][0]
            raise BagError(f'timestamp {int(bad)} ns is out of range')
        if publish_times_ns is None:
            publish = times
        else:
            publish = _ns_array(publish_times_ns, n, 'publish time')
            if n and (publish.min() < 0 or (publish.dtype == object and publish.max() >= 2**64)):
                raise BagError('publish time out of range')
        if n == 0:
            return
        lengths = np.fromiter(map(len, datas), dtype=np.int64, count=n)
        blob = b''.join(datas)
        starts = np.zeros(n, dtype=np.int64)
        np.cumsum(lengths[:-1], out=starts[1:])
        raw = np.frombuffer(blob, dtype=np.uint8)
        bad = lengths < 4
        at = starts[~bad]
        bad[~bad] = (raw[at] != 0) | (raw[at + 1] > 0x0B)
        if bad.any():
            raise BagError(f'data for {names[int(index[np.argmax(bad)])]} is not CDR '
                           '(bad encapsulation header)')
        current = self._file
        assert current is not None
        if self._max_size or self._max_duration_ns or not _bulk_capable(current.writer):
            # Splits depend on the file size after every message: the plain path.
            pub_list = publish.tolist()
            for i, (k, t, data) in enumerate(zip(index.tolist(), times.tolist(), datas,
                                                 strict=True)):
                self.write(names[k], t, data, publish_time_ns=pub_list[i])
            return
        # Sequences: each topic's running message count, as write() assigns them.
        sequence = np.empty(n, dtype=np.int64)
        counts_here = np.bincount(index, minlength=len(names))
        for k, name in enumerate(names):
            if counts_here[k]:
                sequence[index == k] = self._counts[name] + np.arange(counts_here[k])
        channel_of = np.array([current.channels[name] for name in names], dtype=np.uint16)
        channels = channel_of[index]
        header = np.empty(n, dtype=_MESSAGE_HEADER)
        header['opcode'] = 0x05
        header['length'] = lengths + 22
        header['channel'] = channels
        header['sequence'] = (sequence & 0xFFFFFFFF).astype(np.uint32)
        header['log_time'] = times.astype(np.uint64)
        header['publish_time'] = publish.astype(np.uint64)
        hb = header.tobytes()
        parts: list[Any] = [None] * (2 * n)
        parts[0::2] = [hb[i:i + 31] for i in range(0, 31 * n, 31)]
        parts[1::2] = datas
        records = memoryview(b''.join(parts))
        ends = np.cumsum(lengths + 31)  # record i spans [ends[i-1], ends[i]) of `records`
        _bulk_add(current.writer, records, ends, channels, times)
        t_min, t_max = int(times.min()), int(times.max())
        if current.count == 0:
            current.start_ns, current.end_ns = t_min, t_max
        else:
            current.start_ns = min(current.start_ns, t_min)
            current.end_ns = max(current.end_ns, t_max)
        current.count += n
        for k, name in enumerate(names):
            self._counts[name] += int(counts_here[k])

    def split(self) -> None:
        """Close the current file and continue in the next ``<dirname>_<n>.mcap``."""
        self._check_open()
        self._finish_file()
        self._open_file()
        self._write_metadata()

    def close(self) -> None:
        """Finish the open file and write the final ``metadata.yaml`` (idempotent)."""
        if self._closed:
            return
        self._closed = True
        try:
            self._finish_file()
        finally:
            self._write_metadata()

    # -- internals -------------------------------------------------------------------------
    def _check_open(self) -> None:
        if self._closed:
            raise BagError(f'{self.path}: writer is closed')

    def _open_file(self) -> None:
        index = len(self._closed_files)
        name = f'{self.path.name}_{index}.mcap'
        try:
            sink = _Sink(self.path / name)
        except OSError as exc:
            raise BagError(f'{self.path / name}: cannot create: {exc.strerror}') from None
        writer = Writer(sink, chunk_size=self._chunk_size, compression=self._compression)
        writer.start(profile='ros2', library='needle_force_estimator.bagio (mcap-python)')
        self._file = _OpenFile(name=name, sink=sink, writer=writer, channels={}, schemas={})
        for handle in self._topics.values():
            self._register(self._file, handle)

    def _register(self, current: _OpenFile, handle: TopicHandle) -> None:
        if (schema_id := current.schemas.get(handle.typename)) is None:
            schema_id = current.writer.register_schema(
                name=handle.typename, encoding='ros2msg', data=handle.msgdef.encode()
            )
            current.schemas[handle.typename] = schema_id
        current.channels[handle.name] = current.writer.register_channel(
            topic=handle.name,
            message_encoding='cdr',
            schema_id=schema_id,
            metadata={
                'offered_qos_profiles': qos_to_yaml(handle.qos),
                'topic_type_hash': handle.type_hash,
            },
        )

    def _file_info(self, current: _OpenFile) -> FileInfo:
        return FileInfo(
            path=current.name,
            starting_time_ns=current.start_ns if current.count else _INT64_MAX,
            duration_ns=current.end_ns - current.start_ns if current.count else 0,
            message_count=current.count,
        )

    def _metadata(self) -> BagMetadata:
        files = list(self._closed_files)
        if self._file is not None:
            files.append(self._file_info(self._file))
        return BagMetadata(
            files=tuple(files),
            topics=tuple(
                TopicMetadata(
                    name=h.name,
                    typename=h.typename,
                    message_count=self._counts[h.name],
                    offered_qos_profiles=h.qos,
                    type_description_hash=h.type_hash,
                )
                for h in self._topics.values()
            ),
            custom_data=self._custom,
        )

    def _finish_file(self) -> None:
        current, self._file = self._file, None
        if current is None:
            return
        info = self._file_info(current)
        self._closed_files.append(info)
        try:
            meta = self._metadata().to_yaml()
            inner = meta.split('\n', 1)[1].replace('\n  ', '\n')[2:]
            current.writer.add_metadata('rosbag2', {'serialized_metadata': inner.rstrip()})
            current.writer.finish()
        finally:
            current.sink.close()

    def _write_metadata(self) -> None:
        self._metadata().write(self.path)


# --------------------------------------------------------------------------------------------
# Repair
# --------------------------------------------------------------------------------------------


def _file_index(path: Path) -> tuple[int, str]:
    match = re.search(r'_(\d+)\.mcap$', path.name)
    return (int(match.group(1)) if match else sys.maxsize, path.name)


def _scan_mcap(path: Path) -> tuple[list[Schema], list[Channel], list[Message], bool]:
    """Read every complete record of an MCAP file, stopping at the first damaged one.

    Returns:
        Schemas, channels, messages in file order, and whether the file was complete.

    """
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    messages: list[Message] = []
    complete = False
    with path.open('rb') as fh:
        reader = StreamReader(fh, emit_chunks=True, validate_crcs=True)
        try:
            for record in reader.records:
                if isinstance(record, Chunk):
                    try:
                        inner = breakup_chunk(record, validate_crc=True)
                    except Exception:  # noqa: BLE001 - damaged chunk: stop here
                        break
                    records: Iterable[Any] = inner
                else:
                    records = [record]
                for rec in records:
                    if isinstance(rec, Schema):
                        schemas[rec.id] = rec
                    elif isinstance(rec, Channel):
                        channels[rec.id] = rec
                    elif isinstance(rec, Message) and rec.channel_id in channels:
                        messages.append(rec)
                if isinstance(record, Footer):
                    complete = True
        except Exception:  # noqa: BLE001 - truncated tail (EOF, short record, bad magic)
            pass
    return list(schemas.values()), list(channels.values()), messages, complete


def _rewrite_mcap(
    path: Path, schemas: list[Schema], channels: list[Channel], messages: list[Message]
) -> None:
    tmp = path.with_name(path.name + '.repairing')
    tmp.unlink(missing_ok=True)
    sink = _Sink(tmp)
    try:
        writer = Writer(sink, compression=CompressionType.ZSTD, chunk_size=DEFAULT_CHUNK_SIZE)
        writer.start(profile='ros2', library='needle_force_estimator.bagio repair')
        schema_ids = {
            s.id: writer.register_schema(name=s.name, encoding=s.encoding, data=s.data)
            for s in schemas
        }
        channel_ids = {
            c.id: writer.register_channel(
                topic=c.topic,
                message_encoding=c.message_encoding,
                schema_id=schema_ids.get(c.schema_id, 0),
                metadata=dict(c.metadata),
            )
            for c in channels
        }
        for msg in messages:
            writer.add_message(
                channel_id=channel_ids[msg.channel_id],
                log_time=msg.log_time,
                data=msg.data,
                publish_time=msg.publish_time,
                sequence=msg.sequence,
            )
        writer.finish()
    finally:
        sink.close()
    os.replace(tmp, path)


def repair(path: str | os.PathLike[str], *, keep_damaged: bool = True) -> BagMetadata:
    """Rebuild ``metadata.yaml`` from the ``.mcap`` files of a bag directory.

    Complete files are summarized from their records. A file without footer or summary (its
    writer was killed) is read record by record up to the last complete chunk, then rewritten
    as a valid MCAP file holding what was readable; the damaged original is kept next to it as
    ``<name>.mcap.damaged`` unless ``keep_damaged`` is False.

    Args:
        path: Bag directory.
        keep_damaged: Keep the damaged originals.

    Returns:
        The metadata written.

    Raises:
        BagError: Not a directory, or no .mcap files in it.

    """
    directory = Path(path)
    if not directory.is_dir():
        raise BagError(f'{directory}: not a bag directory')
    files = sorted(directory.glob('*.mcap'), key=_file_index)
    if not files:
        raise BagError(f'{directory}: no .mcap files to repair from')
    custom: dict[str, str] = {}
    try:
        old = yaml.safe_load((directory / 'metadata.yaml').read_text())
        custom = dict(old['rosbag2_bagfile_information'].get('custom_data') or {})
    except Exception:  # noqa: BLE001 - missing or broken metadata is what we repair
        pass
    infos: list[FileInfo] = []
    topics: dict[str, dict[str, Any]] = {}
    for file in files:
        schemas, channels, messages, complete = _scan_mcap(file)
        if not complete:
            if keep_damaged:
                damaged = file.with_name(file.name + '.damaged')
                damaged.unlink(missing_ok=True)
                try:
                    os.link(file, damaged)
                except OSError:  # no hard links here: copy instead
                    shutil.copy2(file, damaged)
            _rewrite_mcap(file, schemas, channels, messages)
        schema_names = {s.id: s.name for s in schemas}
        counts: dict[int, int] = {}
        for msg in messages:
            counts[msg.channel_id] = counts.get(msg.channel_id, 0) + 1
        for chan in channels:
            entry = topics.setdefault(
                chan.topic,
                {
                    'typename': schema_names.get(chan.schema_id, ''),
                    'count': 0,
                    'qos': chan.metadata.get('offered_qos_profiles', ''),
                    'hash': chan.metadata.get('topic_type_hash', ''),
                },
            )
            entry['count'] += counts.get(chan.id, 0)
        times = [m.log_time for m in messages]
        infos.append(
            FileInfo(
                path=file.name,
                starting_time_ns=min(times) if times else _INT64_MAX,
                duration_ns=max(times) - min(times) if times else 0,
                message_count=len(times),
            )
        )
    topic_meta = []
    for name, entry in topics.items():
        try:
            qos = tuple(normalize_qos(q) for q in (yaml.safe_load(entry['qos']) or []))
        except Exception:  # noqa: BLE001 - unparsable QoS: record none rather than fail
            qos = ()
        topic_meta.append(
            TopicMetadata(
                name=name,
                typename=entry['typename'],
                message_count=entry['count'],
                offered_qos_profiles=qos,
                type_description_hash=entry['hash'],
            )
        )
    metadata = BagMetadata(files=tuple(infos), topics=tuple(topic_meta), custom_data=custom)
    metadata.write(directory)
    return metadata


# --------------------------------------------------------------------------------------------
# Reader
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TopicInfo:
    """A topic of a bag being read.

    Attributes:
        name: Topic name.
        typename: Message type, ``pkg/msg/Type``.
        count: Messages on the topic.
        qos: Offered QoS profiles as v9 dicts (empty if the bag has none).
        msgdef: Embedded definition text, or None.
        msgdef_encoding: ``ros2msg``, ``ros2idl`` or ''.
        type_hash: RIHS01 hash recorded in the bag, or ''.

    """

    name: str
    typename: str
    count: int
    qos: list[dict[str, Any]]
    msgdef: str | None
    msgdef_encoding: str = ''
    type_hash: str = ''


class BagMessage(NamedTuple):
    """One serialized message: topic, type, log time [ns], CDR bytes."""

    topic: str
    typename: str
    timestamp_ns: int
    data: bytes


@dataclass(frozen=True)
class UndecodableType:
    """A message type of a bag that cannot be decoded.

    Attributes:
        typename: Message type.
        topics: Topics carrying it.
        reason: One line saying why.

    """

    typename: str
    topics: tuple[str, ...]
    reason: str

    def __str__(self) -> str:
        """Return the one-line warning text."""
        return f'{", ".join(self.topics)} ({self.typename}): {self.reason}'


def _one_line(exc: BaseException) -> str:
    return ' '.join(str(exc).split()) or type(exc).__name__


def _load_metadata_yaml(directory: Path) -> dict[str, Any]:
    """Pre-validate ``metadata.yaml`` to give one-line errors rosbags would give less clearly."""
    meta_path = directory / 'metadata.yaml'
    if not meta_path.is_file():
        storage = sorted(p.name for p in directory.iterdir() if p.suffix in ('.mcap', '.db3'))
        if any(name.endswith('.mcap') for name in storage):
            raise BagError(
                f'{directory}: no metadata.yaml (found {", ".join(storage)}); '
                'rebuild it with `ros2 run needle_force_estimator bag_recorder --repair '
                f'{directory}`'
            )
        raise BagError(f'{directory}: not a rosbag2 bag (no metadata.yaml)')
    try:
        data = yaml.safe_load(meta_path.read_text())
        info = data['rosbag2_bagfile_information']
        version = int(info['version'])
        storage_id = str(info['storage_identifier'])
        topics = info.get('topics_with_message_count') or []
    except OSError as exc:
        raise BagError(f'{meta_path}: cannot read: {exc.strerror}') from None
    except (yaml.YAMLError, TypeError, KeyError, ValueError) as exc:
        raise BagError(f'{meta_path}: invalid rosbag2 metadata ({_one_line(exc)})') from None
    if version > METADATA_VERSION:
        raise BagError(f'{directory}: metadata version {version} is newer than supported (9)')
    if storage_id not in ('mcap', 'sqlite3'):
        raise BagError(f'{directory}: storage {storage_id!r} is not supported (mcap, sqlite3)')
    bad = sorted(
        {
            (t['topic_metadata'].get('serialization_format', ''), t['topic_metadata']['name'])
            for t in topics
            if t['topic_metadata'].get('serialization_format', 'cdr') != 'cdr'
        }
    )
    if bad:
        formats = sorted({fmt for fmt, _ in bad})
        names = ', '.join(name for _, name in bad)
        raise BagError(
            f'{directory}: serialization format {", ".join(map(repr, formats))} is not '
            f'supported (only cdr) on {names}'
        )
    return info


def _typesdict_from_msgdef(encoding: str, text: str, typename: str) -> dict[str, Any]:
    if encoding == 'ros2idl':
        return dict(get_types_from_idl(text))
    return dict(get_types_from_msg(text, typename))


def _same_fields(store: Typestore, name: str, fields: Any) -> bool:
    have = store.fielddefs[name][1]
    return [(n.lower(), d) for n, d in have] == [(n.lower(), d) for n, d in fields[1]]


class BagReader:
    """Read a rosbag2 bag (directory with MCAP or sqlite3 files, or one such file).

    Messages come in log-time order across all files. The reader matches the files' topics to
    the metadata by name and type only, so bags whose file QoS differs from their metadata.yaml
    still play. Types are decoded through a private copy of the Jazzy + needle_msgs typestore,
    extended with the bag's embedded definitions; types that cannot be decoded are reported once
    (`undecodable_types`, and the ``on_warning`` callback).
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        on_warning: Callable[[str], None] | None = None,
    ) -> None:
        """Set up the reader; `open` (or ``with``) opens the bag.

        Args:
            path: Bag directory, or a single ``.mcap``/``.db3`` file.
            on_warning: Called once per problem (undecodable type, dropped message) with a
                one-line text naming topic and type; default: `warnings.warn`.

        """
        self.path = Path(path)
        self._on_warning = on_warning
        self._reader: _RosbagsReader | None = None
        self._topics: dict[str, TopicInfo] = {}
        self._storages: list[Any] = []
        self._message_compressed = False
        self._store: Typestore | None = None
        self._status: dict[str, str | None] = {}
        self._problems: dict[str, UndecodableType] = {}
        self._decoders: dict[str, Callable[[bytes], Any]] = {}
        self._version = 0
        self._storage_id = ''
        self._ros_distro = ''

    # -- context manager -------------------------------------------------------------------
    def __enter__(self) -> BagReader:
        """Open the bag."""
        self.open()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        """Close the bag."""
        self.close()

    def open(self) -> None:
        """Open the bag and its files.

        Raises:
            BagError: Missing path, no metadata, unsupported storage or format, corrupt files.

        """
        if self._reader is not None:
            return
        if not self.path.exists():
            raise BagError(f'{self.path}: no such bag (path does not exist)')
        info: dict[str, Any] = {}
        if self.path.is_dir():
            info = _load_metadata_yaml(self.path)
            self._version = int(info['version'])
            self._storage_id = str(info['storage_identifier'])
            self._ros_distro = str(info.get('ros_distro') or '')
        elif self.path.suffix not in ('.mcap', '.db3'):
            raise BagError(f'{self.path}: not a bag (expected a directory, .mcap or .db3)')
        else:
            self._storage_id = 'mcap' if self.path.suffix == '.mcap' else 'sqlite3'
        try:
            reader = _RosbagsReader(self.path)
            reader.open()
        except Exception as exc:  # noqa: BLE001 - rosbags raises several types
            raise BagError(self._open_error(exc)) from None
        self._reader = reader
        storage = reader.storage
        self._storages = list(getattr(storage, 'storages', [storage]))
        self._message_compressed = reader.compression_mode == 'message'
        self._build_topics(reader, info)
        self._store = None
        self._status.clear()
        self._problems.clear()
        self._decoders.clear()

    def _open_error(self, exc: BaseException) -> str:
        text = _one_line(exc)
        if 'magic' in text.lower() or 'truncated' in text.lower() or 'footer' in text.lower():
            return (
                f'{self.path}: unreadable or corrupt MCAP file ({text}); '
                'if its recorder was killed, rebuild it with `ros2 run needle_force_estimator '
                'bag_recorder --repair BAG_DIRECTORY`'
            )
        if 'database' in text.lower() or 'sqlite' in text.lower():
            return f'{self.path}: unreadable sqlite3 file ({text})'
        return f'{self.path}: cannot open bag ({text})'

    def close(self) -> None:
        """Close the bag (idempotent)."""
        reader, self._reader = self._reader, None
        self._storages = []
        if reader is not None:
            try:
                reader.close()
            except Exception:  # noqa: BLE001 - closing must not mask the caller's error
                pass

    def _build_topics(self, reader: _RosbagsReader, info: Mapping[str, Any]) -> None:
        # Counts: MCAP files carry exact statistics (also when metadata.yaml is stale); sqlite3
        # and metadata-only connections fall back to metadata.yaml's counts.
        file_counts: dict[tuple[str, str], int] = {}
        defs: dict[str, tuple[str, str]] = {}
        for storage in self._storages:
            for conn in storage.connections:
                key = (conn.topic, conn.msgtype)
                file_counts[key] = file_counts.get(key, 0) + conn.msgcount
                if conn.msgdef.format != MessageDefinitionFormat.NONE and conn.msgdef.data:
                    is_idl = conn.msgdef.format == MessageDefinitionFormat.IDL
                    encoding = 'ros2idl' if is_idl else 'ros2msg'
                    defs.setdefault(conn.msgtype, (encoding, conn.msgdef.data))
        meta_counts = {
            (t['topic_metadata']['name'], t['topic_metadata']['type']): int(t['message_count'])
            for t in info.get('topics_with_message_count') or []
        }
        self._topics = {}
        for conn in reader.connections:
            key = (conn.topic, conn.msgtype)
            if conn.topic in self._topics:
                continue
            if self._storage_id == 'mcap' and key in file_counts:
                count = file_counts[key]
            else:
                count = meta_counts.get(key, conn.msgcount)
            encoding, text = defs.get(conn.msgtype, ('', ''))
            self._topics[conn.topic] = TopicInfo(
                name=conn.topic,
                typename=conn.msgtype,
                count=count,
                qos=_qos_from_rosbags(getattr(conn.ext, 'offered_qos_profiles', [])),
                msgdef=text or None,
                msgdef_encoding=encoding,
                type_hash=conn.digest or '',
            )
        for storage in self._storages:
            for conn in storage.connections:
                if conn.topic not in self._topics:
                    encoding, text = defs.get(conn.msgtype, ('', ''))
                    self._topics[conn.topic] = TopicInfo(
                        name=conn.topic,
                        typename=conn.msgtype,
                        count=file_counts.get((conn.topic, conn.msgtype), 0),
                        qos=_qos_from_rosbags(getattr(conn.ext, 'offered_qos_profiles', [])),
                        msgdef=text or None,
                        msgdef_encoding=encoding,
                        type_hash=conn.digest or '',
                    )

    def _check(self) -> _RosbagsReader:
        if self._reader is None:
            raise BagError(f'{self.path}: reader is not open')
        return self._reader

    # -- properties ------------------------------------------------------------------------
    @property
    def topics(self) -> dict[str, TopicInfo]:
        """Topics by name."""
        self._check()
        return dict(self._topics)

    @property
    def message_count(self) -> int:
        """Messages in the bag."""
        self._check()
        return sum(t.count for t in self._topics.values())

    @property
    def start_time(self) -> int | None:
        """Log time of the first message [ns]; None for an empty bag."""
        reader = self._check()
        return reader.start_time if reader.message_count else None

    @property
    def end_time(self) -> int | None:
        """Log time of the last message [ns] (inclusive); None for an empty bag."""
        reader = self._check()
        return reader.end_time - 1 if reader.message_count else None

    @property
    def duration(self) -> int:
        """Last minus first log time [ns] (as metadata.yaml's duration); 0 for an empty bag."""
        reader = self._check()
        return reader.duration - 1 if reader.message_count else 0

    @property
    def storage_identifier(self) -> str:
        """``mcap`` or ``sqlite3``."""
        self._check()
        return self._storage_id

    @property
    def metadata_version(self) -> int:
        """rosbag2 metadata version (0 when opened as a single file)."""
        self._check()
        return self._version

    @property
    def ros_distro(self) -> str:
        """Distro recorded in the metadata ('' when unknown)."""
        self._check()
        return self._ros_distro

    # -- messages --------------------------------------------------------------------------
    def messages(
        self,
        topics: Iterable[str] | None = None,
        start_ns: int | None = None,
        stop_ns: int | None = None,
    ) -> Iterator[BagMessage]:
        """Iterate over messages in log-time order.

        Args:
            topics: Topic names to read; all by default.
            start_ns: First log time to include [ns].
            stop_ns: Log time to stop before [ns] (exclusive).

        Yields:
            `BagMessage` tuples (topic, typename, timestamp_ns, data).

        Raises:
            BagError: Unknown topic, or a file turns out unreadable while reading.

        """
        self._check()
        wanted: set[str] | None = None
        if topics is not None:
            wanted = set([topics] if isinstance(topics, str) else topics)
            if unknown := sorted(wanted - set(self._topics)):
                raise BagError(
                    f'{self.path}: no topic {", ".join(unknown)} '
                    f'(has {", ".join(sorted(self._topics)) or "none"})'
                )
        return self._iter(wanted, start_ns, stop_ns)

    def read_all(self, topics: Iterable[str] | None = None) -> list[BagMessage]:
        """Return ``list(messages(topics))``, read in bulk where the bag allows it.

        Indexed MCAP files (chunk index in the summary, no per-message compression) are read
        chunk by chunk without the per-message iterator machinery; the messages and their
        order are those `messages` yields. Other bags (sqlite3, unindexed MCAP) and any
        irregularity take `messages` itself, so errors are reported as it reports them.

        Args:
            topics: Topic names to read; all by default.

        Raises:
            BagError: As `messages`.

        """
        self._check()
        wanted: set[str] | None = None
        if topics is not None:
            wanted = set([topics] if isinstance(topics, str) else topics)
        if wanted is None or not wanted - set(self._topics):
            try:
                fast = self._bulk(wanted)
            except Exception:  # noqa: BLE001 - anything odd: the iterator reports it its way
                fast = None
            if fast is not None:
                return fast
        return list(self.messages(topics))

    def _bulk(self, wanted: set[str] | None) -> list[BagMessage] | None:
        """Indexed-MCAP bulk read mirroring rosbags' chunk merge, or None where it cannot."""
        from rosbags.rosbag2 import storage_mcap

        if self._message_compressed:
            return None
        header = struct.Struct('<HIQQ')
        u64 = struct.Struct('<Q')
        per_storage: list[list[BagMessage]] = []
        for storage in self._storages:
            conns = [
                c
                for c in storage.connections
                if (wanted is None or c.topic in wanted)
                and self._topics.get(c.topic) is not None
                and self._topics[c.topic].typename == c.msgtype
            ]
            if not conns:
                continue
            if type(storage) is not storage_mcap.McapReader or not storage.chunks \
                    or storage.bio is None:
                return None
            channel_map = {c.id: (c.topic, c.msgtype) for c in conns}
            bio = storage.bio
            stamps: list[int] = []
            offsets: list[int] = []
            found: list[BagMessage] = []
            for chunk in storage.chunks:
                if not any(chunk.channel_count.get(cid, 0) for cid in channel_map):
                    continue
                bio.seek(chunk.chunk_start_offset + 9 + 24)
                (crc,) = struct.unpack('<I', storage_mcap.read_exact(bio, 4))
                bio.seek(chunk.chunk_start_offset + 9 + 40 + len(chunk.compression))
                raw = storage_mcap.decompress(
                    storage_mcap.read_exact(bio, chunk.compressed_size), chunk.compression,
                    chunk.uncompressed_size, crc)
                start, stop = chunk.message_start_time, chunk.message_end_time + 1
                size = chunk.uncompressed_size
                pos = 0
                offset = chunk.chunk_start_offset
                while pos < size:
                    (length,) = u64.unpack_from(raw, pos + 1)
                    end = pos + 9 + length
                    if end > size:
                        return None
                    if raw[pos] == 0x05:
                        if length < 22:
                            return None
                        channel_id, _, log_time, _ = header.unpack_from(raw, pos + 9)
                        if start <= log_time < stop and channel_id in channel_map:
                            topic, typename = channel_map[channel_id]
                            found.append(BagMessage(topic, typename, log_time,
                                                    raw[pos + 31:end]))
                            stamps.append(log_time)
                            offsets.append(offset)
                    pos = end
            # rosbags merges the chunks' time-sorted messages by (log time, chunk offset).
            order = np.lexsort((np.arange(len(found)), np.asarray(offsets, dtype=np.int64),
                                np.asarray(stamps, dtype=np.int64)))
            per_storage.append([found[i] for i in order.tolist()])
        if len(per_storage) == 1:
            return per_storage[0]
        return list(heapq.merge(*per_storage, key=lambda m: m.timestamp_ns))

    def _iter(
        self, wanted: set[str] | None, start_ns: int | None, stop_ns: int | None
    ) -> Iterator[BagMessage]:
        sources = []
        for storage in self._storages:
            conns = [
                c
                for c in storage.connections
                if (wanted is None or c.topic in wanted)
                and self._topics.get(c.topic) is not None
                and self._topics[c.topic].typename == c.msgtype
            ]
            if conns:
                sources.append(self._source(storage, conns, start_ns, stop_ns))
        if len(sources) == 1:
            yield from sources[0]
        else:
            yield from heapq.merge(*sources, key=lambda m: m.timestamp_ns)

    def _source(
        self, storage: Any, conns: list[Any], start_ns: int | None, stop_ns: int | None
    ) -> Iterator[BagMessage]:
        decompress = None
        if self._message_compressed:
            import zstandard

            decompress = zstandard.ZstdDecompressor().decompress
        try:
            for conn, timestamp, data in storage.messages(conns, start_ns, stop_ns):
                if decompress is not None:
                    data = decompress(data)
                yield BagMessage(conn.topic, conn.msgtype, timestamp, data)
        except (BagError, GeneratorExit):
            raise
        except Exception as exc:  # noqa: BLE001 - corrupt storage surfaces as one BagError
            raise BagError(f'{self.path}: unreadable data ({_one_line(exc)})') from None

    # -- decoding --------------------------------------------------------------------------
    def _typestore(self) -> Typestore:
        if self._store is None:
            self._store = _new_typestore()
        return self._store

    def _warn(self, text: str) -> None:
        if self._on_warning is not None:
            self._on_warning(text)
        else:
            warnings.warn(text, stacklevel=3)

    def _report(self, typename: str, reason: str) -> None:
        if typename in self._problems:
            return
        topics = tuple(sorted(t.name for t in self._topics.values() if t.typename == typename))
        problem = UndecodableType(typename=typename, topics=topics, reason=reason)
        self._problems[typename] = problem
        self._status[typename] = reason
        self._warn(f'{self.path.name}: cannot decode {problem}')

    def _first_data(self, typename: str) -> bytes | None:
        for topic in sorted(t.name for t in self._topics.values() if t.typename == typename):
            if self._topics[topic].count:
                for msg in self.messages([topic]):
                    return msg.data
        return None

    def _decodes(self, store: Typestore, data: bytes, typename: str) -> bool:
        try:
            store.deserialize_cdr(data, typename)
        except Exception:  # noqa: BLE001 - any failure means "does not decode"
            return False
        return True

    def _resolve(self, typename: str) -> str | None:
        """Decide once whether a type decodes; return the reason if not."""
        if typename in self._status:
            return self._status[typename]
        store = self._typestore()
        info = next((t for t in self._topics.values() if t.typename == typename), None)
        reason: str | None = None
        if info is not None and info.msgdef:
            reason = self._resolve_embedded(store, typename, info)
        elif typename not in store.fielddefs:
            reason = 'unknown type and the bag holds no definition for it'
        else:
            data = self._first_data(typename)
            if data is not None and not self._decodes(store, data, typename):
                reason = 'does not decode with the ROS 2 Jazzy definition' + self._older(
                    typename, data
                )
        self._status[typename] = reason
        if reason is not None:
            self._report(typename, reason)
        return reason

    def _older(self, typename: str, data: bytes) -> str:
        for name in ('ROS2_IRON', 'ROS2_HUMBLE', 'ROS2_FOXY'):
            older = get_typestore(getattr(Stores, name))
            if typename in older.fielddefs and self._decodes(older, data, typename):
                distro = name.split('_', 1)[1].capitalize()
                return f' (it decodes with {distro}\'s: the type changed between distros)'
        return ' (the type may have changed between distros)'

    def _resolve_embedded(self, store: Typestore, typename: str, info: TopicInfo) -> str | None:
        assert info.msgdef is not None
        try:
            types = _typesdict_from_msgdef(info.msgdef_encoding, info.msgdef, typename)
        except Exception as exc:  # noqa: BLE001 - rosbags' parser raises several types
            if typename in store.fielddefs:
                data = self._first_data(typename)
                if data is None or self._decodes(store, data, typename):
                    return None
            if '/srv/' in typename and '\n---' in info.msgdef:
                return (
                    "its embedded definition is a service event schema (.srv text with '---') "
                    'that cannot be parsed'
                )
            return f'its embedded definition cannot be parsed ({_one_line(exc)[:100]})'
        if typename not in types:
            return 'its embedded definition does not define it'
        conflicts = sorted(
            n for n, fields in types.items() if n in store.fielddefs
            and not _same_fields(store, n, fields)
        )
        missing = {n: f for n, f in types.items() if n not in store.fielddefs}
        if not conflicts:
            try:
                store.register(missing)
                store.get_msgdef(typename)
            except (TypesysError, KeyError) as exc:
                return f'its embedded definition is incomplete ({_one_line(exc)})'
            return None
        # The embedded definition disagrees with Jazzy's: let the data decide.
        data = self._first_data(typename)
        if data is None:
            return None  # nothing to decode
        bag_store = get_typestore(Stores.EMPTY)
        try:
            base = {n: (store.fielddefs[n][0], store.fielddefs[n][1]) for n in store.fielddefs}
            base.update(types)
            bag_store.register(base)
            embedded_ok = self._decodes(bag_store, data, typename)
        except Exception:  # noqa: BLE001 - an embedded definition that does not build
            embedded_ok = False
        jazzy_ok = self._decodes(store, data, typename)
        changed = ', '.join(conflicts)
        if jazzy_ok and not embedded_ok:
            self._warn(
                f'{self.path.name}: embedded definition of {changed} does not match the data; '
                f'decoding {typename} with the Jazzy definition'
            )
            return None
        return (
            f'the bag\'s definition of {changed} differs from ROS 2 Jazzy\'s '
            '(the type changed between distros)'
        )

    def decoder(self, typename: str) -> Callable[[bytes], Any]:
        """Return a function decoding CDR bytes of a type into a message object, or None.

        Types are registered from the bag's embedded definitions when the typestore lacks them.
        A type that cannot be decoded is reported once (warning callback, `undecodable_types`)
        and its decoder returns None.

        Args:
            typename: Message type, ``pkg/msg/Type``.

        Returns:
            ``decode(data) -> message | None``.

        """
        self._check()
        if (fn := self._decoders.get(typename)) is not None:
            return fn
        reason = self._resolve(typename)
        store = self._typestore()
        if reason is not None:

            def undecodable(data: bytes) -> Any:
                return None

            fn = undecodable
        else:

            def decode(data: bytes) -> Any:
                try:
                    return store.deserialize_cdr(data, typename)
                except Exception as exc:  # noqa: BLE001 - reported, message dropped
                    self._report(typename, f'a message does not decode ({_one_line(exc)})')
                    return None

            fn = decode
        self._decoders[typename] = fn
        return fn

    def decode(self, message: BagMessage) -> Any:
        """Decode one message from `messages` (None if its type cannot be decoded)."""
        return self.decoder(message.typename)(message.data)

    def undecodable_types(self, *, probe: bool = True) -> list[UndecodableType]:
        """List the bag's types that cannot be decoded, each reported once.

        Args:
            probe: Resolve every type now (decoding the first message of types whose definition
                cannot be checked otherwise); False lists only what is known already.

        Returns:
            The undecodable types with the topics carrying them and a one-line reason.

        """
        self._check()
        if probe:
            for typename in sorted({t.typename for t in self._topics.values()}):
                self._resolve(typename)
        return list(self._problems.values())


# --------------------------------------------------------------------------------------------
# Fast CDR parsers for the offline processor
# --------------------------------------------------------------------------------------------

_LE = (struct.Struct('<iI'), struct.Struct('<I'), struct.Struct('<d'), struct.Struct('<6d'))
_BE = (struct.Struct('>iI'), struct.Struct('>I'), struct.Struct('>d'), struct.Struct('>6d'))


class _LayoutError(Exception):
    """The fast parser met a layout it does not handle; fall back to rosbags."""


def _structs(data: bytes) -> tuple[struct.Struct, ...]:
    if len(data) < 16 or data[0] != 0:
        raise _LayoutError
    if data[1] == 1:
        return _LE
    if data[1] == 0:
        return _BE
    raise _LayoutError


def parse_joint_state(data: bytes, joint: str) -> tuple[int, float] | None:
    """Parse stamp and one joint's position from JointState CDR without deserializing it all.

    Args:
        data: ``sensor_msgs/msg/JointState`` CDR bytes (either endianness).
        joint: Joint name.

    Returns:
        (header stamp [ns], position) or None if the joint is absent or has no position.

    Raises:
        BagError: The bytes are not a JointState this parser or rosbags can read.

    """
    try:
        return _fast_joint_state(data, joint.encode() + b'\0')
    except (_LayoutError, struct.error, IndexError):
        return _slow_joint_state(data, joint)


def _fast_joint_state(data: bytes, target: bytes) -> tuple[int, float] | None:
    stamp, u32, f64, _ = _structs(data)
    size = len(data)
    sec, nanosec = stamp.unpack_from(data, 4)
    # Offsets below are relative to the end of the encapsulation header (CDR alignment origin).
    (length,) = u32.unpack_from(data, 12)
    pos = 12 + length
    pos = (pos + 3) & ~3
    (count,) = u32.unpack_from(data, pos + 4)
    pos += 4
    index = -1
    for i in range(count):
        pos = (pos + 3) & ~3
        (length,) = u32.unpack_from(data, pos + 4)
        if length == 0 or pos + 8 + length > size:
            raise _LayoutError
        if index < 0 and length == len(target) and data.startswith(target, pos + 8):
            index = i
        pos += 4 + length
    pos = (pos + 3) & ~3
    (npos,) = u32.unpack_from(data, pos + 4)
    pos += 4
    if npos and npos != count:
        raise _LayoutError  # malformed: positions must match names
    if index < 0 or index >= npos:
        return None
    pos = (pos + 7) & ~7
    if pos + 4 + 8 * npos > size:
        raise _LayoutError
    (value,) = f64.unpack_from(data, pos + 4 + 8 * index)
    return sec * 1_000_000_000 + nanosec, value


def joint_state_parser(joint: str) -> Callable[[bytes], tuple[int, float] | None]:
    """Return `parse_joint_state` for one joint, faster on runs of messages of one layout.

    The layout (frame id length and the names block) of the last message parsed is kept: a
    message with the same bytes there has its position at the same offset, so only the stamp,
    the position count and the value are read. Anything else takes `parse_joint_state`.
    """
    target = joint.encode() + b'\0'
    cache: list[Any] = [None]  # the last layout: bytes to match, structs, offsets

    def learn(data: bytes) -> None:
        cache[0] = None
        try:
            stamp, u32, f64, _ = _structs(data)
            (length,) = u32.unpack_from(data, 12)
            start = (12 + length + 3) & ~3
            (count,) = u32.unpack_from(data, start + 4)
            pos = start + 4
            index = -1
            for i in range(count):
                pos = (pos + 3) & ~3
                (size,) = u32.unpack_from(data, pos + 4)
                if size == 0 or pos + 8 + size > len(data):
                    return
                if index < 0 and size == len(target) and data.startswith(target, pos + 8):
                    index = i
                pos += 4 + size
            names_end = (pos + 3) & ~3
            (npos,) = u32.unpack_from(data, names_end + 4)
            if index < 0 or npos != count:
                return
            value_at = ((names_end + 4 + 7) & ~7) + 4 + 8 * index
            cache[0] = (data[1], data[12:start + 4], data[start + 4:names_end + 8],
                        stamp, f64, value_at, ((names_end + 4 + 7) & ~7) + 4 + 8 * npos)
        except (_LayoutError, struct.error, IndexError):
            cache[0] = None

    def parse(data: bytes) -> tuple[int, float] | None:
        known = cache[0]
        if known is not None:
            endian, frame, names, stamp, f64, value_at, end = known
            if (len(data) >= end and data[0] == 0 and data[1] == endian
                    and data.startswith(frame, 12) and data.startswith(names, 12 + len(frame))):
                # Same encapsulation, frame id and names (and position count): same offsets.
                sec, nanosec = stamp.unpack_from(data, 4)
                (value,) = f64.unpack_from(data, value_at)
                return sec * 1_000_000_000 + nanosec, value
        result = parse_joint_state(data, joint)
        if result is not None:
            learn(data)
        return result

    return parse


def _slow_joint_state(data: bytes, joint: str) -> tuple[int, float] | None:
    try:
        msg = typestore().deserialize_cdr(data, 'sensor_msgs/msg/JointState')
    except Exception as exc:  # noqa: BLE001 - report as the module's error
        raise BagError(f'not a sensor_msgs/msg/JointState message ({_one_line(exc)})') from None
    stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
    try:
        index = msg.name.index(joint)
    except ValueError:
        return None
    if index >= len(msg.position):
        return None
    return stamp, float(msg.position[index])


def parse_wrench(data: bytes) -> tuple[int, tuple[float, float, float, float, float, float]]:
    """Parse stamp, force and torque from WrenchStamped CDR (either endianness).

    Returns:
        (header stamp [ns], (fx, fy, fz, tx, ty, tz)) in N and N m.

    Raises:
        BagError: The bytes are not a WrenchStamped this parser or rosbags can read.

    """
    try:
        stamp, u32, _, six = _structs(data)
        sec, nanosec = stamp.unpack_from(data, 4)
        (length,) = u32.unpack_from(data, 12)
        pos = (12 + length + 7) & ~7
        if pos + 4 + 48 > len(data):
            raise _LayoutError
        return sec * 1_000_000_000 + nanosec, six.unpack_from(data, pos + 4)
    except (_LayoutError, struct.error):
        pass
    try:
        msg = typestore().deserialize_cdr(data, 'geometry_msgs/msg/WrenchStamped')
    except Exception as exc:  # noqa: BLE001 - report as the module's error
        raise BagError(f'not a geometry_msgs/msg/WrenchStamped ({_one_line(exc)})') from None
    f, t = msg.wrench.force, msg.wrench.torque
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec, (
        f.x, f.y, f.z, t.x, t.y, t.z,
    )


def _check_type(reader: BagReader, topic: str, typename: str) -> None:
    info = reader.topics.get(topic)
    if info is None:
        raise BagError(f'{reader.path}: no topic {topic} (has {", ".join(reader.topics)})')
    if info.typename != typename:
        raise BagError(f'{reader.path}: topic {topic} is {info.typename}, not {typename}')


def read_joint_states(
    reader: BagReader, topic: str, joint: str
) -> tuple[np.ndarray, np.ndarray]:
    """Read one joint's positions from a JointState topic, fast.

    Args:
        reader: Open bag.
        topic: JointState topic.
        joint: Joint name (e.g. ``needle_insertion``).

    Returns:
        (header stamps [s], positions [m or rad]) as float64 arrays, in log-time order;
        messages that lack the joint are skipped.

    Raises:
        BagError: Wrong topic or type, the joint never appears, undecodable messages.

    """
    _check_type(reader, topic, 'sensor_msgs/msg/JointState')
    stamps: list[int] = []
    values: list[float] = []
    target = joint.encode() + b'\0'
    fast = _fast_joint_state
    for msg in reader.messages([topic]):
        data = msg.data
        try:
            result = fast(data, target)
        except (_LayoutError, struct.error, IndexError):
            result = _slow_joint_state(data, joint)
        if result is not None:
            stamps.append(result[0])
            values.append(result[1])
    if not stamps and reader.topics[topic].count:
        raise BagError(f'{reader.path}: joint {joint!r} not found in {topic}')
    return _stamps_s(stamps), np.asarray(values, dtype=np.float64)


def read_wrench(reader: BagReader, topic: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Read a WrenchStamped topic, fast.

    Args:
        reader: Open bag.
        topic: WrenchStamped topic.

    Returns:
        (header stamps [s] shape (N,), force [N] shape (N, 3), torque [N m] shape (N, 3)).

    Raises:
        BagError: Wrong topic or type, undecodable messages.

    """
    _check_type(reader, topic, 'geometry_msgs/msg/WrenchStamped')
    stamps: list[int] = []
    values: list[tuple[float, ...]] = []
    for msg in reader.messages([topic]):
        stamp, six = parse_wrench(msg.data)
        stamps.append(stamp)
        values.append(six)
    arr = np.asarray(values, dtype=np.float64).reshape(-1, 6)
    return _stamps_s(stamps), arr[:, :3].copy(), arr[:, 3:].copy()


def _stamps_s(stamps_ns: list[int]) -> np.ndarray:
    # int64 first: float64 of a Unix-epoch ns count would lose the sub-microsecond digits twice.
    ns = np.asarray(stamps_ns, dtype=np.int64)
    sec, rem = np.divmod(ns, 1_000_000_000)
    return sec.astype(np.float64) + rem.astype(np.float64) * 1e-9

