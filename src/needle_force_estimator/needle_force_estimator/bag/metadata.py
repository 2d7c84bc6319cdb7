"""rosbag2 ``metadata.yaml`` (layout version 9) as this package writes it."""

from __future__ import annotations

import json
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from .errors import BagError, one_line
from .qos import qos_to_yaml

METADATA_VERSION = 9
ROS_DISTRO = 'jazzy'
INT64_MAX = 2**63 - 1
_PLAIN_YAML = re.compile(r'^[A-Za-z0-9_/][A-Za-z0-9_/.\-]*$')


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
class Topic:
    """A topic: its name and its message type (``typename``, ``pkg/msg/Type``)."""

    name: str
    typename: str


@dataclass(frozen=True)
class TopicMetadata(Topic):
    """A topic entry of ``metadata.yaml`` (`Topic` with what the file says of it).

    Attributes:
        message_count: Messages on the topic.
        offered_qos_profiles: The publishers' QoS profiles (v9 dicts).
        type_description_hash: RIHS01 hash or ''.
        serialization_format: Always ``cdr`` for bags this module writes.

    """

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
        return min(starts) if starts else INT64_MAX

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


@dataclass(frozen=True)
class TopicInfo(Topic):
    """A topic of a bag being read (`Topic` with what the reader found).

    Attributes:
        count: Messages on the topic.
        qos: Offered QoS profiles as v9 dicts (empty if the bag has none).
        msgdef: Embedded definition text, or None.
        msgdef_encoding: ``ros2msg``, ``ros2idl`` or ''.
        type_hash: RIHS01 hash recorded in the bag, or ''.

    """

    count: int
    qos: list[dict[str, Any]]
    msgdef: str | None
    msgdef_encoding: str = ''
    type_hash: str = ''


def add_custom_data(directory: Path, items: Mapping[str, str]) -> None:
    """Add entries to the ``custom_data`` of a ``metadata.yaml`` :meth:`BagMetadata.to_yaml` wrote.

    The rest of the file is kept as it is; the file is replaced atomically.

    Raises:
        BagError: The file has no ``custom_data`` line of that layout.

    """
    if not items:
        return
    path = directory / 'metadata.yaml'
    lines = path.read_text().splitlines()
    added = [f'    {k if _PLAIN_YAML.match(k) else json.dumps(k)}: {json.dumps(str(v))}'
             for k, v in items.items()]
    for i, line in enumerate(lines):
        if line == '  custom_data: ~':
            lines[i:i + 1] = ['  custom_data:', *added]
            break
        if line == '  custom_data:':
            end = i + 1
            while end < len(lines) and lines[end].startswith('    '):
                end += 1
            lines[end:end] = added
            break
    else:
        raise BagError(f'{path}: no custom_data entry to add to')
    tmp = directory / 'metadata.yaml.tmp'
    tmp.write_text('\n'.join(lines) + '\n')
    os.replace(tmp, path)


def read_metadata_yaml(directory: Path) -> dict[str, Any]:
    """A bag's ``metadata.yaml``, checked first for the one-line errors rosbags gives less clearly.

    Raises:
        BagError: No or unreadable metadata, a newer version, an unsupported storage or
            serialization format.

    """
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
        raise BagError(f'{meta_path}: invalid rosbag2 metadata ({one_line(exc)})') from None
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
