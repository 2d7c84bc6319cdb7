"""BagReader: rosbag2 bags (MCAP or sqlite3, metadata v4-v9) in log-time order."""

from __future__ import annotations

import heapq
import os
import struct
import warnings
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from rosbags.interfaces import MessageDefinitionFormat
from rosbags.rosbag2 import Reader as _RosbagsReader
from rosbags.typesys import (
    Stores,
    TypesysError,
    get_typestore,
)
from rosbags.typesys.store import Typestore

from .definitions import (
    NEEDLE_PACKAGE,
    decodes,
    new_typestore,
    older_distro_hint,
    same_fields,
    types_from_definition,
)
from .errors import BagError, ClosesOnExit, one_line
from .metadata import TopicInfo, read_metadata_yaml
from .qos import qos_from_rosbags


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


class BagReader(ClosesOnExit):
    """Read a rosbag2 bag (directory with MCAP or sqlite3 files, or one such file).

    Messages come in log-time order across all files. The reader matches the files' topics to
    the metadata by name and type only, so bags whose file QoS differs from their metadata.yaml
    still play. Types are decoded through a private copy of the Jazzy + needle_msgs typestore,
    extended with the bag's embedded definitions; a needle_msgs type recorded before fields were
    appended to it decodes with the bag's own definition (its messages lack the new fields).
    Types that cannot be decoded are reported once (`undecodable_types`, and the ``on_warning``
    callback).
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
        self._own_stores: dict[str, Typestore] = {}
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
            info = read_metadata_yaml(self.path)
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
        self._own_stores.clear()
        self._status.clear()
        self._problems.clear()
        self._decoders.clear()

    def _open_error(self, exc: BaseException) -> str:
        text = one_line(exc)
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
        def topic_info(conn: Any, count: int) -> TopicInfo:
            encoding, text = defs.get(conn.msgtype, ('', ''))
            return TopicInfo(
                name=conn.topic,
                typename=conn.msgtype,
                count=count,
                qos=qos_from_rosbags(getattr(conn.ext, 'offered_qos_profiles', [])),
                msgdef=text or None,
                msgdef_encoding=encoding,
                type_hash=conn.digest or '',
            )

        self._topics = {}
        for conn in reader.connections:
            key = (conn.topic, conn.msgtype)
            if conn.topic in self._topics:
                continue
            if self._storage_id == 'mcap' and key in file_counts:
                count = file_counts[key]
            else:
                count = meta_counts.get(key, conn.msgcount)
            self._topics[conn.topic] = topic_info(conn, count)
        for storage in self._storages:
            for conn in storage.connections:
                if conn.topic not in self._topics:
                    self._topics[conn.topic] = topic_info(
                        conn, file_counts.get((conn.topic, conn.msgtype), 0))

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
            conns = self._connections(storage, wanted)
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

    def _connections(self, storage: Any, wanted: set[str] | None) -> list[Any]:
        """The storage's connections of the wanted topics that match the bag's topic types."""
        return [c for c in storage.connections
                if (wanted is None or c.topic in wanted)
                and self._topics.get(c.topic) is not None
                and self._topics[c.topic].typename == c.msgtype]

    def _iter(
        self, wanted: set[str] | None, start_ns: int | None, stop_ns: int | None
    ) -> Iterator[BagMessage]:
        sources = []
        for storage in self._storages:
            conns = self._connections(storage, wanted)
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
            raise BagError(f'{self.path}: unreadable data ({one_line(exc)})') from None

    # -- decoding --------------------------------------------------------------------------
    def _typestore(self) -> Typestore:
        if self._store is None:
            self._store = new_typestore()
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
            if data is not None and not decodes(store, data, typename):
                reason = 'does not decode with the ROS 2 Jazzy definition' + older_distro_hint(
                    typename, data
                )
        self._status[typename] = reason
        if reason is not None:
            self._report(typename, reason)
        return reason

    def _resolve_embedded(self, store: Typestore, typename: str, info: TopicInfo) -> str | None:
        assert info.msgdef is not None
        try:
            types = types_from_definition(info.msgdef_encoding, info.msgdef, typename)
        except Exception as exc:  # noqa: BLE001 - rosbags' parser raises several types
            if typename in store.fielddefs:
                data = self._first_data(typename)
                if data is None or decodes(store, data, typename):
                    return None
            if '/srv/' in typename and '\n---' in info.msgdef:
                return (
                    "its embedded definition is a service event schema (.srv text with '---') "
                    'that cannot be parsed'
                )
            return f'its embedded definition cannot be parsed ({one_line(exc)[:100]})'
        if typename not in types:
            return 'its embedded definition does not define it'
        conflicts = sorted(
            n for n, fields in types.items() if n in store.fielddefs
            and not same_fields(store, n, fields)
        )
        missing = {n: f for n, f in types.items() if n not in store.fielddefs}
        if not conflicts:
            try:
                store.register(missing)
                store.get_msgdef(typename)
            except (TypesysError, KeyError) as exc:
                return f'its embedded definition is incomplete ({one_line(exc)})'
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
            embedded_ok = decodes(bag_store, data, typename)
        except Exception:  # noqa: BLE001 - an embedded definition that does not build
            embedded_ok = False
        jazzy_ok = decodes(store, data, typename)
        changed = ', '.join(conflicts)
        if embedded_ok and not jazzy_ok and all(
                n.startswith(f'{NEEDLE_PACKAGE}/') for n in conflicts):
            # a needle_msgs type recorded before fields were added to it (they are only ever
            # appended): decode with the bag's own definition, whose messages lack them
            self._own_stores[typename] = bag_store
            return None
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
        store = self._own_stores.get(typename) or self._typestore()
        if reason is not None:

            def undecodable(data: bytes) -> Any:
                return None

            fn = undecodable
        else:

            def decode(data: bytes) -> Any:
                try:
                    return store.deserialize_cdr(data, typename)
                except Exception as exc:  # noqa: BLE001 - reported, message dropped
                    self._report(typename, f'a message does not decode ({one_line(exc)})')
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
