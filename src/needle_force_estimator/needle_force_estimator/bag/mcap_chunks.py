"""Stream an indexed MCAP file chunk by chunk, and write one from chunks and message blocks.

`McapChunks` reads the summary (schemas, channels, chunk indexes, statistics) with mcap's public
reader, then yields each chunk's stored bytes (the Chunk record and its MessageIndex records)
and, on request, its decompressed records with the per-channel message index as numpy arrays:
nothing but one chunk is held at a time.

`McapWriter` writes an MCAP file over mcap's public record classes (no private writer state):
a stored chunk is copied as it is (its message index offsets moved), and messages of one
channel are added as blocks of fixed-size CDR rows, built into chunks with numpy. The file
layout is the one mcap's ``Writer`` writes (header, data section, summary with schema, channel,
statistics, chunk index and metadata index groups, summary offsets, footer with CRC).
"""

from __future__ import annotations

import struct
import zlib
from collections import defaultdict
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

MAGIC = b'\x89MCAP0\r\n'
_U64 = struct.Struct('<Q')
_MESSAGE_INDEX_HEAD = struct.Struct('<BQHI')  # opcode, record length, channel id, records size
# An MCAP Message record before its data: 31 bytes, packed.
MESSAGE_HEADER = np.dtype([
    ('opcode', 'u1'), ('length', '<u8'), ('channel', '<u2'), ('sequence', '<u4'),
    ('log_time', '<u8'), ('publish_time', '<u8'),
])


class ChunkError(Exception):
    """The file cannot be streamed this way (unindexed, corrupt, or an unknown compression)."""


def _decompress(data: bytes, compression: str, size: int) -> bytes:
    if compression == '':
        return data
    if compression == 'zstd':
        import zstandard

        return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    if compression == 'lz4':
        import lz4.frame

        return bytes(lz4.frame.decompress(data))
    raise ChunkError(f'unknown chunk compression {compression!r}')


class StoredChunk:
    """One chunk as stored: its index, bytes and message index.

    Attributes:
        index: The chunk's ChunkIndex from the summary.
        raw: The Chunk record followed by its MessageIndex records, as in the file.
        entries: Channel id -> ``(k, 2)`` uint64 array of (log time, record offset into the
            decompressed records), in record order.

    """

    def __init__(self, index: ChunkIndex, raw: bytes, entries: dict[int, np.ndarray]) -> None:
        self.index = index
        self.raw = raw
        self.entries = entries
        self._records: bytes | None = None

    def records(self) -> bytes:
        """The decompressed records (checked against the chunk's CRC)."""
        if self._records is None:
            index = self.index
            start = 9 + 8 + 8 + 8 + 4 + 4 + len(index.compression) + 8
            records = _decompress(self.raw[start:start + index.compressed_size],
                                  index.compression, index.uncompressed_size)
            (crc,) = struct.unpack_from('<I', self.raw, 9 + 24)
            if len(records) != index.uncompressed_size or (crc and zlib.crc32(records) != crc):
                raise ChunkError(f'chunk at {index.chunk_start_offset}: CRC or size mismatch')
            self._records = records
        return self._records


def _message_indexes(raw: bytes, start: int) -> dict[int, np.ndarray]:
    entries: dict[int, np.ndarray] = {}
    pos = start
    while pos + 15 <= len(raw):
        opcode, length, channel, size = _MESSAGE_INDEX_HEAD.unpack_from(raw, pos)
        if opcode != Opcode.MESSAGE_INDEX or size > length - 6 or size % 16:
            raise ChunkError('bad message index record')
        entries[channel] = np.frombuffer(raw, dtype='<u8', count=size // 8,
                                         offset=pos + 15).reshape(-1, 2)
        pos += 9 + length
    return entries


class McapChunks:
    """An indexed MCAP file read chunk by chunk (in file order).

    Raises:
        ChunkError: No summary or chunk index, or a message index does not cover its chunk.

    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._fh = open(self.path, 'rb')  # noqa: SIM115 - closed by close()
        try:
            reader = make_reader(self._fh)
            summary = reader.get_summary()
        except Exception as exc:  # noqa: BLE001 - mcap raises several types
            self._fh.close()
            raise ChunkError(f'{self.path}: no readable summary ({exc})') from None
        if summary is None or summary.statistics is None or not summary.chunk_indexes:
            self._fh.close()
            raise ChunkError(f'{self.path}: no summary, statistics or chunk index')
        self.schemas: dict[int, Schema] = dict(summary.schemas)
        self.channels: dict[int, Channel] = dict(summary.channels)
        self.statistics: Statistics = summary.statistics
        self.chunk_indexes = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
        indexed = sum(len(c.message_index_offsets) for c in self.chunk_indexes)
        if not indexed and self.statistics.message_count:
            self._fh.close()
            raise ChunkError(f'{self.path}: chunks have no message index')

    def __enter__(self) -> McapChunks:
        """Return the reader."""
        return self

    def __exit__(self, *exc: object) -> None:
        """Close the file."""
        self.close()

    def close(self) -> None:
        """Close the file."""
        self._fh.close()

    def time_ordered(self) -> bool:
        """Whether each chunk's messages are logged no earlier than the previous chunk's."""
        ends = [c.message_end_time for c in self.chunk_indexes]
        starts = [c.message_start_time for c in self.chunk_indexes]
        return all(s >= e for s, e in zip(starts[1:], ends[:-1], strict=True))

    def chunks(self) -> Iterator[StoredChunk]:
        """Yield the chunks in file order (records decompressed only when asked for).

        Raises:
            ChunkError: A chunk's message index does not count its messages.

        """
        for index in self.chunk_indexes:
            self._fh.seek(index.chunk_start_offset)
            raw = self._fh.read(index.chunk_length + index.message_index_length)
            if len(raw) != index.chunk_length + index.message_index_length:
                raise ChunkError(f'{self.path}: truncated chunk at {index.chunk_start_offset}')
            yield StoredChunk(index, raw, _message_indexes(raw, index.chunk_length))


class McapWriter:
    """Write an MCAP file from copied chunks and blocks of fixed-size messages.

    Args:
        path: File to create (must not exist).
        chunk_size: A chunk being built is finished once its records exceed this [bytes].
        profile: MCAP profile (``ros2``).
        library: Writer identification in the header.
        level: zstd compression level of the chunks this writer builds.

    """

    def __init__(self, path: str | Path, *, chunk_size: int, profile: str = 'ros2',
                 library: str = 'needle_force_estimator.bag', level: int = 3) -> None:
        import zstandard

        self._fh = open(path, 'xb')  # noqa: SIM115 - closed by finish()
        self._pos = 0
        self._chunk_size = chunk_size
        self._compress = zstandard.ZstdCompressor(level=level).compress
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._chunk_indexes: list[ChunkIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._counts: dict[int, int] = defaultdict(int)
        self._sequence: dict[int, int] = defaultdict(int)
        self._messages = 0
        self._start = 0
        self._end = 0
        self._parts: list[bytes] = []
        self._size = 0
        self._index: dict[int, list[np.ndarray]] = {}
        self._chunk_times: tuple[int, int] | None = None
        self._write(MAGIC)
        self._write_record(Header(profile=profile, library=library))

    # -- output ----------------------------------------------------------------------------
    def _write(self, data: bytes | memoryview) -> None:
        self._fh.write(data)
        self._pos += len(data)

    def _write_record(self, record: Any) -> None:
        builder = RecordBuilder()
        record.write(builder)
        self._write(builder.end())

    @property
    def message_count(self) -> int:
        """Messages written (copied and added)."""
        return self._messages

    def channel_count(self, channel_id: int) -> int:
        """Messages written on one channel."""
        return self._counts.get(channel_id, 0)

    @property
    def times(self) -> tuple[int, int]:
        """First and last log time written [ns] ((0, 0) before any message)."""
        return self._start, self._end

    def _account(self, counts: Mapping[int, int], start: int, end: int) -> None:
        total = sum(counts.values())
        if not total:
            return
        for cid, k in counts.items():
            self._counts[cid] += k
        if self._messages == 0:
            self._start, self._end = start, end
        else:
            self._start, self._end = min(self._start, start), max(self._end, end)
        self._messages += total

    # -- records ---------------------------------------------------------------------------
    def add_schema(self, schema: Schema) -> None:
        """Write a schema record (once per id)."""
        if schema.id not in self._schemas:
            self._schemas[schema.id] = schema
            self._write_record(schema)

    def add_channel(self, channel: Channel) -> None:
        """Write a channel record (once per id); its schema must be added first."""
        if channel.id not in self._channels:
            self._channels[channel.id] = channel
            self._write_record(channel)

    def copy_chunk(self, chunk: StoredChunk) -> None:
        """Write a stored chunk as it is (its channels must have been added first)."""
        index = chunk.index
        start = self._pos
        self._write(chunk.raw)
        shift = start - index.chunk_start_offset
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=index.message_start_time,
            message_end_time=index.message_end_time,
            chunk_start_offset=start,
            chunk_length=index.chunk_length,
            message_index_offsets={cid: off + shift
                                   for cid, off in index.message_index_offsets.items()},
            message_index_length=index.message_index_length,
            compression=index.compression,
            compressed_size=index.compressed_size,
            uncompressed_size=index.uncompressed_size,
        ))
        self._account({cid: len(e) for cid, e in chunk.entries.items()},
                      index.message_start_time, index.message_end_time)

    def add_block(self, channel_id: int, log_times: np.ndarray, rows: np.ndarray) -> None:
        """Add n messages of one channel whose CDR data all have one size.

        Args:
            channel_id: An added channel.
            log_times: Log (and publish) times [ns], n int64 values.
            rows: ``(n, size)`` uint8 array, row i the CDR bytes of message i.

        """
        n, size = rows.shape
        if n == 0:
            return
        times = np.asarray(log_times, dtype=np.int64)
        if times.shape != (n,):
            raise ValueError(f'{times.size} log times for {n} messages')
        header = np.empty(n, dtype=MESSAGE_HEADER)
        header['opcode'] = Opcode.MESSAGE
        header['length'] = size + 22
        header['channel'] = channel_id
        first = self._sequence[channel_id]
        header['sequence'] = (np.arange(first, first + n, dtype=np.int64)
                              & 0xFFFFFFFF).astype(np.uint32)
        self._sequence[channel_id] = first + n
        header['log_time'] = times.astype(np.uint64)
        header['publish_time'] = header['log_time']
        block = np.empty((n, 31 + size), dtype=np.uint8)
        block[:, :31] = header.view(np.uint8).reshape(n, 31)
        block[:, 31:] = rows
        offsets = self._size + (31 + size) * np.arange(n, dtype=np.uint64)
        self._index.setdefault(channel_id, []).append(
            np.stack([times.astype(np.uint64), offsets], axis=1))
        self._parts.append(block.tobytes())
        self._size += block.size
        t0, t1 = int(times.min()), int(times.max())
        self._chunk_times = (t0, t1) if self._chunk_times is None else (
            min(self._chunk_times[0], t0), max(self._chunk_times[1], t1))
        self._account({channel_id: n}, t0, t1)
        if self._size > self._chunk_size:
            self.finish_chunk()

    def add_messages(self, channels: np.ndarray, log_times: np.ndarray,
                     datas: Sequence[bytes]) -> None:
        """Add messages of any channels and sizes in the order given, in chunks of their own.

        A chunk is finished after the first message that takes it past the chunk size (as
        mcap's writer finishes them). Log times are the publish times too.

        """
        self.finish_chunk()
        n = len(datas)
        if n == 0:
            return
        cids = np.asarray(channels, dtype=np.int64)
        times = np.asarray(log_times, dtype=np.int64)
        if cids.shape != (n,) or times.shape != (n,):
            raise ValueError(f'{cids.size} channels and {times.size} log times for {n} messages')
        lengths = np.fromiter(map(len, datas), dtype=np.int64, count=n)
        sequence = np.empty(n, dtype=np.int64)
        for cid in np.unique(cids).tolist():
            sel = cids == cid
            first, k = self._sequence[cid], int(sel.sum())
            sequence[sel] = first + np.arange(k)
            self._sequence[cid] = first + k
        header = np.empty(n, dtype=MESSAGE_HEADER)
        header['opcode'] = Opcode.MESSAGE
        header['length'] = lengths + 22
        header['channel'] = cids
        header['sequence'] = (sequence & 0xFFFFFFFF).astype(np.uint32)
        header['log_time'] = times.astype(np.uint64)
        header['publish_time'] = header['log_time']
        raw = header.tobytes()
        parts: list[Any] = [None] * (2 * n)
        parts[0::2] = [raw[i:i + 31] for i in range(0, 31 * n, 31)]
        parts[1::2] = datas
        blob = b''.join(parts)
        ends = np.cumsum(lengths + 31)
        starts = ends - (lengths + 31)
        a = 0
        while a < n:
            base = int(starts[a])
            b = min(n, a + int(np.searchsorted(ends[a:] - base, self._chunk_size,
                                               side='right')) + 1)
            seg_t, seg_c, offsets = times[a:b], cids[a:b], starts[a:b] - base
            order = np.unique(seg_c, return_index=True)
            self._index = {}
            counts: dict[int, int] = {}
            for cid in order[0][np.argsort(order[1], kind='stable')].tolist():
                sel = seg_c == cid
                self._index[cid] = [np.stack([seg_t[sel].astype(np.uint64),
                                              offsets[sel].astype(np.uint64)], axis=1)]
                counts[cid] = int(sel.sum())
            self._parts = [blob[base:int(ends[b - 1])]]
            self._size = int(ends[b - 1]) - base
            self._chunk_times = (int(seg_t.min()), int(seg_t.max()))
            self._account(counts, *self._chunk_times)
            self.finish_chunk()
            a = b

    def finish_chunk(self) -> None:
        """Compress and write the chunk being built (if it holds any message)."""
        if self._chunk_times is None:
            return
        records = b''.join(self._parts)
        data = self._compress(records)
        t0, t1 = self._chunk_times
        start = self._pos
        builder = RecordBuilder()
        Chunk(compression='zstd', data=data, message_start_time=t0, message_end_time=t1,
              uncompressed_crc=zlib.crc32(records), uncompressed_size=len(records)
              ).write(builder)
        chunk_record = builder.end()
        self._write(chunk_record)
        offsets: dict[int, int] = {}
        index_start = self._pos
        for cid, parts in self._index.items():
            entries = np.concatenate(parts)
            offsets[cid] = self._pos
            self._write(_MESSAGE_INDEX_HEAD.pack(Opcode.MESSAGE_INDEX, 6 + 16 * len(entries),
                                                 cid, 16 * len(entries)))
            self._write(entries.astype('<u8').tobytes())
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=t0, message_end_time=t1, chunk_start_offset=start,
            chunk_length=len(chunk_record), message_index_offsets=offsets,
            message_index_length=self._pos - index_start, compression='zstd',
            compressed_size=len(data), uncompressed_size=len(records)))
        self._parts, self._size, self._index, self._chunk_times = [], 0, {}, None

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Write a metadata record (indexed in the summary)."""
        self.finish_chunk()
        offset = self._pos
        builder = RecordBuilder()
        Metadata(name=name, metadata=dict(data)).write(builder)
        record = builder.end()
        self._write(record)
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=len(record),
                                                    name=name))

    def finish(self) -> None:
        """Finish the chunk in progress, write the summary and footer, close the file."""
        try:
            self.finish_chunk()
            self._write_record(DataEnd(data_section_crc=0))
            summary_start = self._pos
            builder = RecordBuilder()
            offsets: list[SummaryOffset] = []

            def group(opcode: int, records: list[Any]) -> None:
                begin = builder.count
                for record in records:
                    record.write(builder)
                offsets.append(SummaryOffset(group_opcode=opcode,
                                             group_start=summary_start + begin,
                                             group_length=builder.count - begin))

            group(Opcode.SCHEMA, list(self._schemas.values()))
            group(Opcode.CHANNEL, list(self._channels.values()))
            group(Opcode.STATISTICS, [Statistics(
                message_count=self._messages, schema_count=len(self._schemas),
                channel_count=len(self._channels), attachment_count=0,
                metadata_count=len(self._metadata_indexes),
                chunk_count=len(self._chunk_indexes), message_start_time=self._start,
                message_end_time=self._end, channel_message_counts=dict(self._counts))])
            group(Opcode.CHUNK_INDEX, list(self._chunk_indexes))
            group(Opcode.ATTACHMENT_INDEX, [])
            group(Opcode.METADATA_INDEX, list(self._metadata_indexes))
            offset_start = summary_start + builder.count
            for offset in offsets:
                offset.write(builder)
            summary = builder.end()
            crc = zlib.crc32(summary)
            crc = zlib.crc32(struct.pack('<BQQQ', Opcode.FOOTER, 20, summary_start,
                                         offset_start), crc)
            self._write(summary)
            self._write_record(Footer(summary_start=summary_start,
                                      summary_offset_start=offset_start, summary_crc=crc))
            self._write(MAGIC)
        finally:
            self._fh.close()

    def close(self) -> None:
        """Close the file without finishing it (after an error)."""
        self._fh.close()
