"""BagWriter: a rosbag2 directory with MCAP storage, as ``ros2 bag record`` writes it."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from mcap.writer import CompressionType, Writer

from .definitions import full_typename, message_definition, type_hash
from .errors import BagError, ClosesOnExit
from .metadata import INT64_MAX, BagMetadata, FileInfo, TopicMetadata
from .qos import normalize_qos, qos_to_yaml

# rosbag2's default MCAP chunk size (rosbag2_storage_mcap, 768 KiB).
DEFAULT_CHUNK_SIZE = 786432


class Sink:
    """Unbuffered output for the mcap writer: every write reaches the OS (survives SIGKILL)."""

    def __init__(self, path: Path) -> None:
        self._fh = open(path, 'xb', buffering=0)  # noqa: SIM115 - closed by close()
        self.size = 0

    def write(self, data: bytes | memoryview) -> int:
        """Write all of ``data``; return its length."""
        view = memoryview(data)
        while view:
            written = self._fh.write(view)
            view = view[written:]
            self.size += written
        return len(data)

    def tell(self) -> int:
        """Bytes written."""
        return self.size

    def flush(self) -> None:
        """Nothing to flush: every write reached the OS."""
        pass

    def close(self) -> None:
        """Close the file."""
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
    sink: Sink
    writer: Writer
    channels: dict[str, int]
    schemas: dict[str, int]
    count: int = 0
    start_ns: int = 0
    end_ns: int = 0


def _ns_array(values: Any, n: int, what: str) -> np.ndarray:
    """Integer nanoseconds as int64 (Python ints beyond int64 kept as object for the checks)."""
    arr = np.asarray(values)
    if arr.shape != (n,):
        raise BagError(f'{arr.size} {what}s for {n} messages')
    if arr.dtype.kind == 'i':
        return arr.astype(np.int64)
    if arr.dtype.kind == 'u':
        if n and arr.max() > INT64_MAX:
            return np.array([int(v) for v in arr.tolist()], dtype=object)
        return arr.astype(np.int64)
    ints = [int(v) for v in (arr.tolist() if arr.dtype != object else arr)]
    try:
        return np.array(ints, dtype=np.int64)
    except OverflowError:
        return np.array(ints, dtype=object)


_COMPRESSION = {
    'zstd': CompressionType.ZSTD,
    'lz4': CompressionType.LZ4,
    'none': CompressionType.NONE,
    '': CompressionType.NONE,
}


class BagWriter(ClosesOnExit):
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
        typename = full_typename(typename)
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
        if not 0 <= timestamp_ns <= INT64_MAX:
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

        The file written is byte for byte the one the same `write` calls produce; everything is
        checked first. (process_bag's streaming path writes through `mcap_chunks.McapWriter`.)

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
        if n and (times.min() < 0 or times.max() > INT64_MAX):
            bad = times[(times < 0) | (times > INT64_MAX)][0]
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
        # Through mcap's public Writer, message after message (as `write` would).
        pub_list = publish.tolist()
        for i, (k, t, data) in enumerate(zip(index.tolist(), times.tolist(), datas,
                                             strict=True)):
            self.write(names[k], t, data, publish_time_ns=pub_list[i])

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
            sink = Sink(self.path / name)
        except OSError as exc:
            raise BagError(f'{self.path / name}: cannot create: {exc.strerror}') from None
        writer = Writer(sink, chunk_size=self._chunk_size, compression=self._compression)
        writer.start(profile='ros2', library='needle_force_estimator.bag (mcap-python)')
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
            starting_time_ns=current.start_ns if current.count else INT64_MAX,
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
