"""Bag source of ``rerun_view``: a bag's contract topics, read column by column, into the logger.

MCAP chunks are read straight through their message indexes (`read_mcap_messages`: one buffer
per topic, no Python object per message); other bags through `needle_force_estimator.bag`.
"""

from __future__ import annotations

import struct
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from needle_force_estimator.rerun.decode import (
    LOG_ORDER,
    MISSING_VIEWS,
    SOURCES,
    TOPICS,
    LazyDecoder,
    Messages,
    decode_source,
    log_source,
    topic_name,
)
from needle_force_estimator.rerun.views import NeedleRerunLogger


def check_bag_topics(
    topics: dict[str, Any], namespace: str, *, err: TextIO | None = None
) -> tuple[dict[str, str], list[str]]:
    """Match a bag's topics to the contract's; print one line per missing topic.

    Args:
        topics: The bag's topics by name (values with a ``typename`` attribute).
        namespace: Namespace the relative topic names resolve under.
        err: Stream for the report lines; stderr by default.

    Returns:
        (present source -> topic name, missing source keys).

    """
    stream = sys.stderr if err is None else err
    present: dict[str, str] = {}
    missing: list[str] = []
    for source, (relative, typename) in TOPICS.items():
        name = topic_name(namespace, relative)
        info = topics.get(name)
        if info is None and SOURCES[source].optional:
            continue  # only a commanded run has it: nothing to report
        if info is None:
            print(f'rerun_view: missing topic {name} ({typename}): {MISSING_VIEWS[source]}',
                  file=stream)
            missing.append(source)
        elif info.typename != typename:
            print(f'rerun_view: missing topic {name} ({typename}; the bag has '
                  f'{info.typename}): {MISSING_VIEWS[source]}', file=stream)
            missing.append(source)
        else:
            present[source] = name
    return present, missing



#: The estimators' topics: a bag with none of them is a raw recording, which process_bag's
#: output turns into one with the estimates beside the inputs.
ESTIMATE_SOURCES = ('velocity', 'friction', 'cutting_force')


def estimates_hint(bag: str | Path, present: dict[str, str]) -> str | None:
    """The line that says how to see the estimates of a bag without any, else None.

    Args:
        bag: The bag as given on the command line.
        present: Source key -> topic name (as `check_bag_topics` returns).

    """
    if any(source in present for source in ESTIMATE_SOURCES):
        return None
    out = Path(bag).name.removesuffix('.mcap') + '_estimated'
    return (f'rerun_view: {bag} holds no estimates (a raw recording); to see them, view '
            f"process_bag's output: ros2 run needle_force_estimator process_bag {bag} {out} "
            f'&& ros2 run needle_force_estimator rerun_view --bag {out}')


def _mcap_files(path: Path) -> list[Path] | None:
    """The MCAP files of a bag whose chunks can be read directly, or None."""
    if path.is_file():
        return [path] if path.suffix == '.mcap' else None
    import yaml

    try:
        info = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    except (OSError, yaml.YAMLError, KeyError, TypeError):
        return None
    if info.get('storage_identifier') != 'mcap':
        return None
    if str(info.get('compression_mode') or '').lower() not in ('', 'none'):
        return None  # per-message or whole-file compression: bag.BagReader handles it
    files = [path / name for name in info.get('relative_file_paths') or []]
    if not files or any(f.suffix != '.mcap' or not f.is_file() for f in files):
        return None
    return files


def _u64(buf: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Little-endian uint64 values at byte ``offsets`` of a uint8 buffer."""
    raw = buf[offsets[:, None] + np.arange(8)]
    return np.ascontiguousarray(raw).view('<u8').reshape(-1).astype(np.int64)


def read_mcap_messages(
    reader: Any, present: dict[str, str]
) -> dict[str, tuple[np.ndarray, Messages]] | None:
    """Messages of the present topics straight from a bag's MCAP chunks, grouped by topic.

    Uses each file's summary (chunk indexes) and the message index records after each chunk to
    find a topic's messages inside the decompressed chunk with numpy, and gathers their bytes
    into one buffer per topic: no Python object per message. Topics are matched as
    `bag.BagReader` does (name and type).

    Args:
        reader: Open `bag.BagReader`.
        present: Source key -> topic name (as `check_bag_topics` returns).

    Returns:
        ``{source: (log times [ns] sorted, messages in that order)}``, or None when the bag
        cannot be read this way (not MCAP, per-message compression, no summary or message
        indexes, an unknown chunk compression, counts that disagree with the bag's): the
        caller then reads through ``reader.messages``.

    """
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    files = _mcap_files(Path(reader.path))
    if files is None:
        return None
    by_topic = {topic: source for source, topic in present.items()}
    pieces: dict[str, list[tuple[np.ndarray, np.ndarray, np.ndarray]]] = {s: [] for s in present}
    try:
        for path in files:
            with open(path, 'rb') as f:
                summary = make_reader(f).get_summary()
                if summary is None or not summary.chunk_indexes:
                    return None
                channels: dict[int, str] = {}
                for cid, channel in summary.channels.items():
                    source = by_topic.get(channel.topic)
                    schema = summary.schemas.get(channel.schema_id)
                    if (source is not None and channel.message_encoding == 'cdr'
                            and schema is not None and schema.name == TOPICS[source][1]):
                        channels[cid] = source
                for index in summary.chunk_indexes:
                    if not channels.keys() & index.message_index_offsets.keys():
                        continue
                    f.seek(index.chunk_start_offset)
                    raw = f.read(index.chunk_length + index.message_index_length)
                    records = _chunk_records(raw, index)
                    if records is None:
                        return None
                    for cid, offset in index.message_index_offsets.items():
                        if cid in channels:
                            piece = _index_messages(raw, offset - index.chunk_start_offset,
                                                    records, cid)
                            if piece is None:
                                return None
                            pieces[channels[cid]].append(piece)
    except (OSError, McapError, ValueError, IndexError, struct.error):
        return None
    out: dict[str, tuple[np.ndarray, Messages]] = {}
    for source, parts in pieces.items():
        if sum(len(p[0]) for p in parts) != reader.topics[present[source]].count:
            return None  # a chunk without message index, or stale statistics: read it all
        if not parts:
            out[source] = (np.empty(0, dtype=np.int64),
                           Messages(np.empty(0, np.uint8), np.empty(0), np.empty(0)))
            continue
        log_ns = np.concatenate([p[0] for p in parts])
        lengths = np.concatenate([p[2] for p in parts])
        buf = np.concatenate([p[1] for p in parts])
        starts = np.cumsum(lengths) - lengths
        order = np.argsort(log_ns, kind='stable')
        out[source] = (log_ns[order], Messages(buf, starts[order], lengths[order]))
    return out


def _chunk_records(raw: bytes, index: Any) -> np.ndarray | None:
    """The decompressed records of the MCAP Chunk record at the start of ``raw``."""
    if raw[0] != 0x06:  # Chunk opcode
        return None
    pos = 1 + 8 + 8 + 8  # opcode, record length, message start and end times
    (uncompressed_size,) = struct.unpack_from('<Q', raw, pos)
    pos += 8 + 4  # uncompressed size, CRC
    (n,) = struct.unpack_from('<I', raw, pos)
    compression = raw[pos + 4:pos + 4 + n].decode()
    pos += 4 + n
    (size,) = struct.unpack_from('<Q', raw, pos)
    pos += 8
    data = raw[pos:pos + size]
    if compression == 'zstd':
        import zstandard

        data = zstandard.ZstdDecompressor().decompress(data, max_output_size=uncompressed_size)
    elif compression == 'lz4':
        import lz4.frame

        data = lz4.frame.decompress(data)
    elif compression != '':
        return None
    if len(data) != uncompressed_size:
        return None
    return np.frombuffer(data, dtype=np.uint8)


def _index_messages(raw: bytes, offset: int, records: np.ndarray, channel: int
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(log times, packed data, lengths) of one channel's messages in one chunk."""
    if raw[offset] != 0x07:  # MessageIndex opcode
        return None
    (cid, n_bytes) = struct.unpack_from('<HI', raw, offset + 9)
    if cid != channel:
        return None
    entries = np.frombuffer(raw, dtype='<u8', count=n_bytes // 8,
                            offset=offset + 15).reshape(-1, 2).astype(np.int64)
    at = np.sort(entries[:, 1])  # record order = write order within the chunk
    if len(at) == 0:
        return np.empty(0, np.int64), np.empty(0, np.uint8), np.empty(0, np.int64)
    if (records[at] != 0x05).any():  # Message opcode
        return None
    lengths = _u64(records, at + 1) - 22  # channel id, sequence, log and publish times
    log_ns = _u64(records, at + 15)
    data_at = at + 31
    if (data_at + lengths > len(records)).any() or (lengths < 4).any():
        return None
    if (lengths == lengths[0]).all():
        data = records[data_at[:, None] + np.arange(lengths[0])].reshape(-1)
    else:
        total = int(lengths.sum())
        shift = np.repeat(data_at - (np.cumsum(lengths) - lengths), lengths)
        data = records[shift + np.arange(total)]
    return log_ns, data, lengths


def log_bag(
    logger: NeedleRerunLogger, reader: Any, present: dict[str, str], *, window: float = 5.0
) -> dict[str, int]:
    """Log the present topics of an open `bag.BagReader`; return messages per source.

    MCAP bags (uncompressed or with compressed chunks, the rosbag2 default) are read straight
    from their chunks (`read_mcap_messages`): one buffer per topic, no Python object per
    message. Other bags (sqlite3, per-message or whole-file compression, MCAP files without
    message indexes) go through `bag.BagReader.messages`. Either way the messages are decoded
    column by column and logged in windows of ``window`` seconds of log time (wrench before
    joint states, velocity before friction, as the logger wants).
    """
    from needle_force_estimator.bag import typestore

    store = typestore()
    decoders: dict[str, Callable[[bytes], Any]] = {
        s: LazyDecoder(reader, TOPICS[s][1]) for s in present}
    topics = read_mcap_messages(reader, present)
    if topics is not None:
        decoded = {s: decode_source(store, s, msgs, decoders[s])
                   for s, (_, msgs) in topics.items()}
        set_plot_ranges(logger, {s: values for s, (_, values) in decoded.items()})
        log_ns = {s: t for s, (t, _) in topics.items()}
        firsts = [t[0] for t in log_ns.values() if len(t)]
        lasts = [t[-1] for t in log_ns.values() if len(t)]
        if firsts:
            window_ns = int(window * 1e9)
            start, stop = min(firsts), max(lasts)
            for edge in range(start, stop + 1, window_ns):
                for source in LOG_ORDER:
                    if source not in decoded:
                        continue
                    times = log_ns[source]
                    lo, hi = np.searchsorted(times, (edge, edge + window_ns))
                    if hi > lo:
                        t, values = decoded[source]
                        log_source(logger, source, t[lo:hi],
                                    {k: v[lo:hi] for k, v in values.items()}, times[lo:hi])
        return {s: len(t) for s, t in log_ns.items()}

    datas: dict[str, list[bytes]] = {s: [] for s in present}
    log_ns_lists: dict[str, list[int]] = {s: [] for s in present}
    counts = dict.fromkeys(present, 0)
    appends = {topic: (datas[s].append, log_ns_lists[s].append) for s, topic in present.items()}
    window_ns = int(window * 1e9)
    window_end: int | None = None
    # The tightest loop of the generic path: bind methods, unpack the tuples.
    for topic, _typename, stamp_ns, data in reader.messages(list(appends)):
        if window_end is None:
            window_end = stamp_ns + window_ns
        elif stamp_ns >= window_end:
            _log_window(logger, store, decoders, datas, log_ns_lists, counts)
            window_end = stamp_ns + window_ns
        add_data, add_time = appends[topic]
        add_data(data)
        add_time(stamp_ns)
    _log_window(logger, store, decoders, datas, log_ns_lists, counts)
    return counts


def _log_window(
    logger: NeedleRerunLogger, store: Any, decoders: dict[str, Callable[[bytes], Any]],
    datas: dict[str, list[bytes]], log_ns_lists: dict[str, list[int]], counts: dict[str, int],
) -> None:
    for source in LOG_ORDER:
        batch = datas.get(source)
        if not batch:
            continue
        log_ns = np.asarray(log_ns_lists[source], dtype=np.int64)
        msgs = Messages.from_list(batch)
        datas[source].clear()  # in place: the read loop holds their bound append methods
        log_ns_lists[source].clear()
        counts[source] += len(msgs)
        t, values = decode_source(store, source, msgs, decoders[source])
        log_source(logger, source, t, values, log_ns)


def set_plot_ranges(logger: NeedleRerunLogger, values: dict[str, dict[str, np.ndarray]]) -> None:
    """Frame the logger's x-y plots to hold all of a bag's decoded values."""
    def peak(*columns: tuple[str, str]) -> float | None:
        arrays = [np.abs(values[s][k]) for s, k in columns if s in values and k in values[s]]
        arrays = [a[np.isfinite(a)] for a in arrays]
        arrays = [a for a in arrays if len(a)]
        return float(max(a.max() for a in arrays)) if arrays else None

    found = {
        'velocity': peak(('velocity', 'velocity_fast'), ('velocity', 'velocity_slow'),
                         ('sim/truth', 'needle_velocity'), ('sim/truth', 'relative_velocity')),
        'friction': peak(('friction', 'force'), ('sim/truth', 'friction_force')),
        'depth': peak(('cutting_force', 'tip_depth'), ('sim/truth', 'tip_depth')),
        'cutting': peak(('cutting_force', 'cutting_force'), ('sim/truth', 'cutting_force')),
    }
    logger.set_plot_ranges(**{k: v for k, v in found.items() if v})
