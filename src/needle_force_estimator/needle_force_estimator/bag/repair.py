"""Repair a bag whose recorder was killed: keep every complete record, rewrite the index."""

from __future__ import annotations

import os
import re
import shutil
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import yaml
from mcap.records import Channel, Chunk, Footer, Message, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType, Writer

from .errors import BagError
from .metadata import INT64_MAX, BagMetadata, FileInfo, TopicMetadata
from .qos import normalize_qos
from .writer import DEFAULT_CHUNK_SIZE, Sink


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
    sink = Sink(tmp)
    try:
        writer = Writer(sink, compression=CompressionType.ZSTD, chunk_size=DEFAULT_CHUNK_SIZE)
        writer.start(profile='ros2', library='needle_force_estimator.bag (repair)')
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
                starting_time_ns=min(times) if times else INT64_MAX,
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
