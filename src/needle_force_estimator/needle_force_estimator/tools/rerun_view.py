"""``rerun_view``: live topics or a bag -> Rerun (viewer, gRPC URL, web viewer or .rrd file).

Usage::

    rerun_view [--bag BAG] [--topics-namespace /needle] [--duration S] [--robot-rate HZ]
               [--save FILE.rrd | --connect [URL] | --serve | --headless]
               [--bind ADDR] [--port PORT] [--web-port PORT]

Sources: without ``--bag`` an rclpy node subscribes to the contract's topics (relative names
under ``--topics-namespace``; best effort with a deep history for joint_states and wrench,
reliable for the estimates) until Ctrl-C or ``--duration``. With ``--bag`` the bag is read as fast
as it goes, column by column: MCAP chunks straight through their message indexes
(`read_mcap_messages`), other bags through `needle_force_estimator.bagio`.

Sinks: ``--save FILE.rrd``; ``--connect [URL]`` (a running viewer; default
``rerun+http://127.0.0.1:9876/proxy``); ``--serve`` (a ``rerun --serve-web`` child bound to
``--bind``, loopback by default, that a browser opens); default: a native viewer bound to
``--bind`` when a display exists, else ``--save <bag name or needle_<time>>.rrd``
(``--headless`` forces the file). The SDK's own ``serve_grpc``/``spawn`` always bind 0.0.0.0,
so the network sinks run the ``rerun`` CLI with ``--bind`` instead. Rerun analytics are turned
off (`rerun_views.disable_analytics`: ``CI=1`` for this process and its children, unless
``NEEDLE_RERUN_ANALYTICS=1``).
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import struct
import subprocess
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from datetime import datetime
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from needle_force_estimator.rerun_views import (
    PHASE_NAMES,
    NeedleRerunLogger,
    build_blueprint,
    disable_analytics,
)

APPLICATION_ID = 'needle_force_estimator'
DEFAULT_NAMESPACE = '/needle'
DEFAULT_CONNECT_URL = 'rerun+http://127.0.0.1:9876/proxy'

#: Contract topics: source key -> (relative topic name, message type).
TOPICS: dict[str, tuple[str, str]] = {
    'joint_states': ('joint_states', 'sensor_msgs/msg/JointState'),
    'wrench': ('wrench', 'geometry_msgs/msg/WrenchStamped'),
    'velocity': ('velocity', 'needle_msgs/msg/VelocityEstimate'),
    'friction': ('friction', 'needle_msgs/msg/FrictionEstimate'),
    'cutting_force': ('cutting_force', 'needle_msgs/msg/CuttingForce'),
    'sim/truth': ('sim/truth', 'needle_msgs/msg/InsertionTruth'),
}
#: What each missing source costs, for the one-line reports.
MISSING_VIEWS: dict[str, str] = {
    'joint_states': 'no joint series and no 3D robot',
    'wrench': 'no force.z or wrench series',
    'velocity': 'no observer velocities and no friction-velocity loops',
    'friction': 'no friction model series and no estimated loops',
    'cutting_force': 'no estimated interaction/cutting/inertial forces, phase or punctures',
    'sim/truth': 'no ground truth to compare against',
}
#: History depth of the live subscriptions (a viewer busy encoding may lag ~1 s of 1 kHz data).
QUEUE_DEPTH = 1000
_JOINTS = ('rcm_yaw', 'rcm_pitch', 'needle_insertion', 'needle_rotation', 'stylet_insertion')


class RerunViewError(Exception):
    """Bad command-line input or an unreadable bag."""


def topic_name(namespace: str, relative: str) -> str:
    """Resolve a relative topic name under a namespace (``/needle`` + ``wrench``)."""
    return '/' + '/'.join(p for p in (namespace.strip('/'), relative.strip('/')) if p)


def has_display() -> bool:
    """Whether a native viewer window can open (X11/Wayland on Linux; assumed elsewhere)."""
    if sys.platform.startswith('linux'):
        return bool(os.environ.get('DISPLAY') or os.environ.get('WAYLAND_DISPLAY'))
    return True


# ----------------------------------------------------------------------------------------------
# Columnar CDR: decode every message of a topic at once when they share one byte layout
# ----------------------------------------------------------------------------------------------

_CODES = {
    'float64': 'd', 'float32': 'f', 'int64': 'q', 'uint64': 'Q', 'int32': 'i', 'uint32': 'I',
    'int16': 'h', 'uint16': 'H', 'int8': 'b', 'uint8': 'B', 'byte': 'B', 'char': 'B',
    'bool': '?',
}


class _Layout:
    """Byte layout of one CDR message: numeric leaves and the structural bytes around them."""

    def __init__(self) -> None:
        self.fields: dict[str, tuple[int, str]] = {}  # path -> (offset, struct code)
        self.structure: list[tuple[int, int]] = []  # byte ranges of lengths, counts, strings
        self.strings: dict[str, str] = {}  # path -> string value


def _walk(store: Any, typename: str, data: bytes, pos: int, prefix: str, out: _Layout,
          endian: str) -> int:
    """Record the layout of ``typename`` at ``pos`` of ``data``; return the end offset."""
    for name, (kind, spec) in store.fielddefs[typename][1]:
        path = f'{prefix}{name}'
        if kind == 2:  # nested message
            pos = _walk(store, spec, data, pos, path + '.', out, endian)
        elif kind == 1:  # base type
            pos = _walk_base(spec[0], data, pos, path, out, endian)
        elif kind in (3, 4):  # array (fixed) / sequence
            (ekind, espec), count = spec
            if kind == 4:
                pos = (pos - 4 + 3) // 4 * 4 + 4
                (count,) = struct.unpack_from(endian + 'I', data, pos)
                out.structure.append((pos, pos + 4))
                pos += 4
            for i in range(count):
                if ekind == 2:
                    pos = _walk(store, espec, data, pos, f'{path}[{i}].', out, endian)
                else:
                    pos = _walk_base(espec[0], data, pos, f'{path}[{i}]', out, endian)
        else:
            raise ValueError(f'unsupported field kind {kind} in {typename}')
    return pos


def _walk_base(base: str, data: bytes, pos: int, path: str, out: _Layout, endian: str) -> int:
    if base in ('string', 'wstring'):
        pos = (pos - 4 + 3) // 4 * 4 + 4
        (length,) = struct.unpack_from(endian + 'I', data, pos)
        if pos + 4 + length > len(data):
            raise ValueError('string past the end of the message')
        out.structure.append((pos, pos + 4 + length))
        if base == 'string':
            out.strings[path] = bytes(data[pos + 4:pos + 4 + length]).rstrip(b'\0').decode(
                'utf-8', 'replace')
        return pos + 4 + length
    code = _CODES[base]
    size = struct.calcsize(code)
    pos = (pos - 4 + size - 1) // size * size + 4  # CDR aligns from the end of the 4-byte header
    out.fields[path] = (pos, code)
    return pos + size


def _layout(store: Any, typename: str, first: bytes) -> _Layout | None:
    """Layout of a little-endian CDR message, or None (big endian, or it does not parse)."""
    if len(first) < 4 or first[1] != 1:
        return None
    layout = _Layout()
    try:
        end = _walk(store, typename, first, 4, '', layout, '<')
    except (struct.error, ValueError, KeyError, IndexError):
        return None
    return layout if 0 < end <= len(first) else None


class Messages:
    """Serialized messages of one topic in one byte buffer (no per-message bytes objects).

    Message ``i`` is ``buf[starts[i]:starts[i] + lengths[i]]``.
    """

    def __init__(self, buf: np.ndarray, starts: np.ndarray, lengths: np.ndarray) -> None:
        """Wrap a uint8 buffer and the messages' start offsets and lengths in it."""
        self.buf = buf
        self.starts = np.asarray(starts, dtype=np.int64)
        self.lengths = np.asarray(lengths, dtype=np.int64)

    @classmethod
    def from_list(cls, datas: Sequence[bytes]) -> Messages:
        """Pack a list of messages."""
        lengths = np.fromiter((len(d) for d in datas), dtype=np.int64, count=len(datas))
        buf = np.frombuffer(b''.join(datas), dtype=np.uint8)
        return cls(buf, np.cumsum(lengths) - lengths, lengths)

    def __len__(self) -> int:
        """Number of messages."""
        return len(self.starts)

    def data(self, i: int) -> bytes:
        """Bytes of message ``i``."""
        a = int(self.starts[i])
        return self.buf[a:a + int(self.lengths[i])].tobytes()

    def rows(self, index: np.ndarray, size: int) -> np.ndarray:
        """The first ``size`` bytes of the messages ``index`` as a (len(index), size) array."""
        starts = self.starts[index]
        if len(starts) and (starts == starts[0] + size * np.arange(len(starts))).all():
            return self.buf[starts[0]:starts[0] + size * len(starts)].reshape(len(starts), size)
        return self.buf[starts[:, None] + np.arange(size)]

    def select(self, index: np.ndarray | slice) -> Messages:
        """The messages ``index`` (sharing the buffer)."""
        return Messages(self.buf, self.starts[index], self.lengths[index])


def decode_columns(
    store: Any, typename: str, datas: Sequence[bytes] | Messages, wanted: Iterable[str],
    fallback: Callable[[bytes], Any],
) -> dict[str, np.ndarray]:
    """Numeric fields of many messages of one type as arrays, fast.

    Messages that share the first message's byte layout (same length, same string lengths,
    sequence counts and string contents, little endian) are decoded with numpy views of one
    buffer; the others through ``fallback`` (a full decoder).

    Args:
        store: rosbags typestore that knows ``typename``.
        typename: Message type.
        datas: CDR bytes, one per message (a list, or `Messages`).
        wanted: Field paths, e.g. ``header.stamp.sec``, ``force``, ``position[2]``.
        fallback: ``decode(data) -> message`` for messages off the common layout.

    Returns:
        ``{path: array}`` in message order (NaN where a field is absent).

    """
    msgs = datas if isinstance(datas, Messages) else Messages.from_list(datas)
    wanted = list(wanted)
    n = len(msgs)
    out = {w: np.full(n, np.nan) for w in wanted}
    if n == 0:
        return out
    first = msgs.data(0)
    layout = _layout(store, typename, first)
    common = np.zeros(n, dtype=bool)
    if layout is not None:
        size = len(first)
        same = np.flatnonzero(msgs.lengths == size)
        rows = msgs.rows(same, size)
        ok = rows[:, 1] == 1
        ref = np.frombuffer(first, dtype=np.uint8)
        for a, b in layout.structure:
            ok &= (rows[:, a:b] == ref[a:b]).all(axis=1)
        if not ok.all():
            same, rows = same[ok], rows[ok]
        common[same] = True
        for w in wanted:
            if w in layout.fields:
                off, code = layout.fields[w]
                width = struct.calcsize(code)
                dtype = np.dtype('<' + code) if code != '?' else np.dtype(bool)
                col = np.ascontiguousarray(rows[:, off:off + width]).view(dtype).reshape(-1)
                out[w][same] = col
    for i in np.flatnonzero(~common):
        msg = fallback(msgs.data(int(i)))
        if msg is None:
            continue
        for w in wanted:
            value = _get_path(msg, w)
            if value is not None:
                out[w][i] = float(value)
    return out


def _get_path(msg: Any, path: str) -> Any:
    value = msg
    for part in path.split('.'):
        index = None
        if part.endswith(']'):
            part, _, rest = part.partition('[')
            index = int(rest[:-1])
        value = getattr(value, part, None)
        if value is None:
            return None
        if index is not None:
            if index >= len(value):
                return None
            value = value[index]
    return value


# ----------------------------------------------------------------------------------------------
# Bag source
# ----------------------------------------------------------------------------------------------

_FIELDS: dict[str, tuple[str, ...]] = {
    'velocity': ('position', 'velocity_fast', 'velocity_slow', 'acceleration'),
    'friction': ('force', 'bristle_state', 'contact_length', 'normal_load', 'relative_velocity'),
    'cutting_force': ('cutting_force', 'interaction_force', 'inertial_force', 'friction_force',
                      'phase', 'tip_depth', 'puncture_detected'),
    'sim/truth': ('tip_depth', 'needle_velocity', 'needle_acceleration', 'relative_velocity',
                  'contact_length', 'friction_force', 'cutting_force', 'puncture_force',
                  'interaction_force', 'inertial_force', 'phase'),
}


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


def _stamps(cols: dict[str, np.ndarray]) -> np.ndarray:
    return cols.pop('header.stamp.sec') + cols.pop('header.stamp.nanosec') * 1e-9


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
        return None  # per-message or whole-file compression: bagio handles it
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
    `bagio.BagReader` does (name and type).

    Args:
        reader: Open `bagio.BagReader`.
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
    """Log the present topics of an open `bagio.BagReader`; return messages per source.

    MCAP bags (uncompressed or with compressed chunks, the rosbag2 default) are read straight
    from their chunks (`read_mcap_messages`): one buffer per topic, no Python object per
    message. Other bags (sqlite3, per-message or whole-file compression, MCAP files without
    message indexes) go through `bagio.BagReader.messages`. Either way the messages are decoded
    column by column and logged in windows of ``window`` seconds of log time (wrench before
    joint states, velocity before friction, as the logger wants).
    """
    from needle_force_estimator import bagio

    store = bagio.typestore()
    decoders: dict[str, Callable[[bytes], Any]] = {
        s: _LazyDecoder(reader, TOPICS[s][1]) for s in present}
    topics = read_mcap_messages(reader, present)
    if topics is not None:
        decoded = {s: _decode_source(store, s, msgs, decoders[s])
                   for s, (_, msgs) in topics.items()}
        log_ns = {s: t for s, (t, _) in topics.items()}
        firsts = [t[0] for t in log_ns.values() if len(t)]
        lasts = [t[-1] for t in log_ns.values() if len(t)]
        if firsts:
            window_ns = int(window * 1e9)
            start, stop = min(firsts), max(lasts)
            for edge in range(start, stop + 1, window_ns):
                for source in _LOG_ORDER:
                    if source not in decoded:
                        continue
                    times = log_ns[source]
                    lo, hi = np.searchsorted(times, (edge, edge + window_ns))
                    if hi > lo:
                        t, values = decoded[source]
                        _log_source(logger, source, t[lo:hi],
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


#: Order in which a window's sources are logged: wrench before the robot (axial arrow),
#: velocity before friction (loops).
_LOG_ORDER = ('wrench', 'joint_states', 'velocity', 'friction', 'cutting_force', 'sim/truth')


class _LazyDecoder:
    """``reader.decoder(typename)``, made on first use (only messages off the common layout)."""

    def __init__(self, reader: Any, typename: str) -> None:
        self._reader = reader
        self._typename = typename
        self._decode: Callable[[bytes], Any] | None = None

    def __call__(self, data: bytes) -> Any:
        if self._decode is None:
            self._decode = self._reader.decoder(self._typename)
        return self._decode(data)


def _log_window(
    logger: NeedleRerunLogger, store: Any, decoders: dict[str, Callable[[bytes], Any]],
    datas: dict[str, list[bytes]], log_ns_lists: dict[str, list[int]], counts: dict[str, int],
) -> None:
    for source in _LOG_ORDER:
        batch = datas.get(source)
        if not batch:
            continue
        log_ns = np.asarray(log_ns_lists[source], dtype=np.int64)
        msgs = Messages.from_list(batch)
        datas[source].clear()  # in place: the read loop holds their bound append methods
        log_ns_lists[source].clear()
        counts[source] += len(msgs)
        t, values = _decode_source(store, source, msgs, decoders[source])
        _log_source(logger, source, t, values, log_ns)


def _decode_source(store: Any, source: str, msgs: Messages, decode: Callable[[bytes], Any]
                   ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Stamps [s] and the field columns the logger method of ``source`` takes.

    Joint states come as ``positions`` (N, 5) in contract joint order; rows the logger cannot
    use (no insertion joint, non-finite values) have a NaN stamp.
    """
    stamp_fields = ('header.stamp.sec', 'header.stamp.nanosec')
    typename = TOPICS[source][1]
    if source == 'wrench':
        wanted = stamp_fields + tuple(f'wrench.{a}.{c}' for a in ('force', 'torque')
                                      for c in 'xyz')
        cols = decode_columns(store, typename, msgs, wanted, decode)
        t = _stamps(cols)
        six = np.column_stack([cols[w] for w in wanted[2:]])
        return t, {'force': six[:, :3], 'torque': six[:, 3:]}
    if source == 'joint_states':
        t, positions, keep = _joint_columns(store, msgs, decode)
        t[~keep] = np.nan
        return t, {'positions': positions}
    cols = decode_columns(store, typename, msgs, stamp_fields + _FIELDS[source], decode)
    t = _stamps(cols)
    values: dict[str, np.ndarray] = dict(cols)
    if 'phase' in values:
        values['phase'] = np.nan_to_num(values['phase'], nan=0).astype(np.int64)
    if 'puncture_detected' in values:
        values['puncture_detected'] = np.nan_to_num(values['puncture_detected']) > 0
    return t, values


def _log_source(logger: NeedleRerunLogger, source: str, t: np.ndarray,
                values: dict[str, np.ndarray], log_ns: np.ndarray) -> None:
    if source == 'wrench':
        logger.log_wrench_batch(t, values['force'], values['torque'], log_times_ns=log_ns)
    elif source == 'joint_states':
        keep = np.isfinite(t)
        if keep.all():
            logger.log_joint_states_batch(t, values['positions'], log_times_ns=log_ns)
        elif keep.any():
            logger.log_joint_states_batch(t[keep], values['positions'][keep],
                                          log_times_ns=log_ns[keep])
    else:
        methods: dict[str, Callable[..., None]] = {
            'velocity': logger.log_velocity_batch, 'friction': logger.log_friction_batch,
            'cutting_force': logger.log_cutting_batch, 'sim/truth': logger.log_truth_batch}
        methods[source](t, log_times_ns=log_ns, **values)


def _joint_columns(
    store: Any, datas: Sequence[bytes] | Messages, decode: Callable[[bytes], Any]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Stamps [s], positions (N, 5) in contract joint order, and a mask of usable rows."""
    msgs = datas if isinstance(datas, Messages) else Messages.from_list(datas)
    typename = 'sensor_msgs/msg/JointState'
    first_data = msgs.data(0)
    layout = _layout(store, typename, first_data)
    if layout is not None:  # the names straight from the bytes, no decoder needed
        names: list[str] = []
        while (name := layout.strings.get(f'name[{len(names)}]')) is not None:
            names.append(name)
    else:
        first = decode(first_data)
        names = list(first.name) if first is not None else []
    index = {name: i for i, name in enumerate(names)}
    n_names = len(names)
    wanted = ('header.stamp.sec', 'header.stamp.nanosec') + tuple(
        f'position[{i}]' for i in range(n_names))
    cols = decode_columns(store, typename, msgs, wanted, _joint_fallback(decode, names))
    t = _stamps(cols)
    positions = np.zeros((len(msgs), len(_JOINTS)))
    for j, joint in enumerate(_JOINTS):
        if joint in index:
            positions[:, j] = cols[f'position[{index[joint]}]']
    keep = np.isfinite(t) & np.isfinite(positions).all(axis=1)
    if 'needle_insertion' not in index:
        keep[:] = False
    return t, positions, keep


def _joint_fallback(decode: Callable[[bytes], Any], names: list[str]) -> Callable[[bytes], Any]:
    """Return a decoder that puts a JointState's positions in the first message's order."""

    class _Reordered:
        def __init__(self, header: Any, position: list[float]) -> None:
            self.header = header
            self.position = position

    def fallback(data: bytes) -> Any:
        msg = decode(data)
        if msg is None:
            return None
        by_name = dict(zip(msg.name, msg.position, strict=False))
        return _Reordered(msg.header, [by_name.get(n, float('nan')) for n in names])

    return fallback


def write_run_bag(path: str | os.PathLike[str], run: dict[str, dict[str, np.ndarray]], *,
                  namespace: str = DEFAULT_NAMESPACE) -> None:
    """Write a run as `rerun_views.synthetic_run` returns it to a bag (tests, benchmarks, demos).

    Args:
        path: Bag directory to create.
        run: ``{source: {field: array}}`` (any subset of `TOPICS`' keys).
        namespace: Namespace of the topics.

    """
    from needle_force_estimator import bagio

    def header(stamp: float) -> Any:
        return bagio.make_header(int(round(stamp * 1e9)))

    rows: list[tuple[int, str, bytes]] = []
    with bagio.BagWriter(path) as writer:
        for source, arrays in run.items():
            relative, typename = TOPICS[source]
            name = topic_name(namespace, relative)
            writer.add_topic(name, typename)
            for i, stamp in enumerate(arrays['stamps']):
                if source == 'joint_states':
                    msg = bagio.make_message(typename, header=header(stamp), name=list(_JOINTS),
                                             position=[float(x) for x in arrays['positions'][i]])
                elif source == 'wrench':
                    f, tq = arrays['force'][i], arrays['torque'][i]
                    msg = bagio.make_message(typename, header=header(stamp), wrench={
                        'force': dict(zip('xyz', map(float, f), strict=True)),
                        'torque': dict(zip('xyz', map(float, tq), strict=True))})
                else:
                    values = {k: arrays[k][i].item() for k in _FIELDS[source]}
                    if source == 'velocity':
                        values['joint'] = 'needle_insertion'
                    if source == 'friction':
                        values['model'] = 'III-B'
                    msg = bagio.needle_message(typename.rsplit('/', 1)[1],
                                               stamp_ns=int(round(stamp * 1e9)), **values)
                rows.append((int(arrays['log_times_ns'][i]), name,
                             bagio.serialize(msg, typename)))
        rows.sort(key=lambda r: r[0])
        for log_ns, name, data in rows:
            writer.write(name, log_ns, data)


# ----------------------------------------------------------------------------------------------
# Live source
# ----------------------------------------------------------------------------------------------

def run_live(logger: NeedleRerunLogger, namespace: str, duration: float | None,
             flush_period: float = 0.05) -> dict[str, int]:
    """Subscribe to the contract topics until Ctrl-C or ``duration`` [s]; return counts."""
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    rclpy.init(args=None)
    node = None
    executor = SingleThreadedExecutor()
    try:
        node = make_live_node(logger, namespace=namespace, flush_period=flush_period)
        # One executor for the whole run: rclpy.spin_once(node) adds and removes the node (and
        # rebuilds its wait set) on every call, too slow for ~2.5k messages/s.
        executor.add_node(node)
        deadline = None if duration is None else time.monotonic() + duration
        while rclpy.ok() and (deadline is None or time.monotonic() < deadline):
            executor.spin_once(timeout_sec=0.05)
        return dict(node.counts)
    except (KeyboardInterrupt, ExternalShutdownException):
        return {} if node is None else dict(node.counts)
    finally:
        logger.flush()
        executor.shutdown(timeout_sec=1.0)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


def make_live_node(logger: NeedleRerunLogger, *, namespace: str = DEFAULT_NAMESPACE,
                   flush_period: float = 0.05, **kwargs: Any) -> Any:
    """Build the rclpy node that feeds ``logger`` from the contract topics (kwargs go to Node)."""
    from geometry_msgs.msg import WrenchStamped
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    def stamp_s(msg: Any) -> float:
        return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9

    class RerunViewNode(Node):
        """Subscribes to the contract topics and buffers each message into the logger."""

        def __init__(self) -> None:
            super().__init__('rerun_view', namespace=namespace, **kwargs)
            self.counts: dict[str, int] = {k: 0 for k in TOPICS}
            reliable = QoSProfile(depth=QUEUE_DEPTH, reliability=ReliabilityPolicy.RELIABLE)
            # Sensor inputs best effort as the contract's sensor-data QoS, but with a deep
            # history: a viewer busy encoding falls behind by a few hundred samples at 1 kHz,
            # and the sensor-data depth of 5 would drop them.
            sensor = QoSProfile(depth=QUEUE_DEPTH,
                                reliability=ReliabilityPolicy.BEST_EFFORT)
            self.create_subscription(JointState, 'joint_states', self._joint_state, sensor)
            self.create_subscription(WrenchStamped, 'wrench', self._wrench, sensor)
            try:
                from needle_msgs.msg import (
                    CuttingForce,
                    FrictionEstimate,
                    InsertionTruth,
                    VelocityEstimate,
                )
            except ImportError:
                self.get_logger().warning('needle_msgs is not installed: only joint states '
                                          'and wrench are shown')
            else:
                self.create_subscription(VelocityEstimate, 'velocity',
                                         self._fields('velocity', logger.add_velocity),
                                         reliable)
                self.create_subscription(FrictionEstimate, 'friction',
                                         self._fields('friction', logger.add_friction),
                                         reliable)
                self.create_subscription(CuttingForce, 'cutting_force',
                                         self._fields('cutting_force', logger.add_cutting),
                                         reliable)
                self.create_subscription(InsertionTruth, 'sim/truth',
                                         self._fields('sim/truth', logger.add_truth),
                                         reliable)
            self._names: list[str] | None = None
            self._order: list[int] = []
            self.create_timer(flush_period, logger.flush)

        def _joint_state(self, msg: JointState) -> None:
            names = list(msg.name)
            if names != self._names:
                self._names = names
                self._order = [names.index(j) if j in names else -1 for j in _JOINTS]
            if self._order[2] < 0 or len(msg.position) < len(names):
                return
            positions = [msg.position[i] if i >= 0 else 0.0 for i in self._order]
            self.counts['joint_states'] += 1
            logger.add_joint_state(stamp_s(msg), positions, log_time_ns=time.time_ns())

        def _wrench(self, msg: WrenchStamped) -> None:
            f, tq = msg.wrench.force, msg.wrench.torque
            self.counts['wrench'] += 1
            logger.add_wrench(stamp_s(msg), (f.x, f.y, f.z), (tq.x, tq.y, tq.z),
                              log_time_ns=time.time_ns())

        def _fields(self, source: str, add: Callable[..., None]) -> Callable[[Any], None]:
            names = _FIELDS[source]

            def callback(msg: Any) -> None:
                self.counts[source] += 1
                add(stamp_s(msg), log_time_ns=time.time_ns(),
                    **{n: getattr(msg, n) for n in names})

            return callback

    return RerunViewNode()


# ----------------------------------------------------------------------------------------------
# Sinks and main
# ----------------------------------------------------------------------------------------------

def add_sink_args(parser: argparse.ArgumentParser) -> None:
    """Add the standard Rerun script flags, with ``--connect [URL]`` and a bind address."""
    group = parser.add_argument_group('Rerun sink (one of; default: viewer if a display '
                                      'exists, else --save)')
    sinks = group.add_mutually_exclusive_group()
    sinks.add_argument('--save', metavar='FILE.rrd', help='write a .rrd file')
    sinks.add_argument('--connect', metavar='URL', nargs='?', const=DEFAULT_CONNECT_URL,
                       help=f'stream to a running viewer (default {DEFAULT_CONNECT_URL})')
    sinks.add_argument('--serve', action='store_true',
                       help='host a web viewer and gRPC server (bound to --bind)')
    sinks.add_argument('--headless', action='store_true',
                       help='never open a viewer: save to the default file')
    group.add_argument('--bind', default='127.0.0.1',
                       help='address the viewer/servers listen on (default loopback)')
    group.add_argument('--port', type=int, default=9876, help='gRPC port (default 9876)')
    group.add_argument('--web-port', type=int, default=9090,
                       help='web viewer port for --serve (default 9090)')


def _rerun_cli() -> str:
    here = Path(sys.executable).parent / 'rerun'
    return str(here) if here.exists() else (shutil.which('rerun') or 'rerun')


def _wait_port(host: str, port: int, timeout: float = 15.0) -> None:
    import socket

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        with socket.socket() as sock:
            sock.settimeout(0.2)
            if sock.connect_ex((host, port)) == 0:
                return
        time.sleep(0.1)
    raise RerunViewError(f'rerun did not start listening on {host}:{port}')


def open_sink(args: argparse.Namespace, blueprint: Any, default_save: str
              ) -> tuple[Any, subprocess.Popen[bytes] | None, str]:
    """Create the recording and attach the chosen sink; return (recording, child, text)."""
    import rerun as rr

    rec = rr.RecordingStream(APPLICATION_ID)
    child: subprocess.Popen[bytes] | None = None
    if args.connect:
        rec.connect_grpc(args.connect, default_blueprint=blueprint)
        return rec, None, f'streaming to {args.connect}'
    if args.serve or (not args.save and not args.headless and has_display()):
        cmd = [_rerun_cli(), '--bind', args.bind, '--port', str(args.port)]
        if args.serve:
            cmd += ['--serve-web', '--web-viewer-port', str(args.web_port)]
        child = subprocess.Popen(cmd, env=disable_analytics(dict(os.environ)),
                                 start_new_session=True)
        _wait_port(args.bind, args.port)
        url = f'rerun+http://{args.bind}:{args.port}/proxy'
        rec.connect_grpc(url, default_blueprint=blueprint)
        text = (f'web viewer at http://{args.bind}:{args.web_port}/?url={url}' if args.serve
                else f'viewer on {url}')
        return rec, child, text
    path = args.save or default_save
    rec.save(path, default_blueprint=blueprint)
    return rec, None, f'saving to {path}'


def build_parser() -> argparse.ArgumentParser:
    """Build the command-line parser."""
    parser = argparse.ArgumentParser(
        prog='rerun_view', description='Live needle topics or a bag -> Rerun views.')
    parser.add_argument('--bag', metavar='BAG', help='read this bag (directory, .mcap, .db3)')
    parser.add_argument('--topics-namespace', default=DEFAULT_NAMESPACE,
                        help=f'namespace of the contract topics (default {DEFAULT_NAMESPACE})')
    parser.add_argument('--duration', type=float, default=None, metavar='S',
                        help='live mode: stop after S seconds (default: until Ctrl-C)')
    parser.add_argument('--robot-rate', type=float, default=50.0, metavar='HZ',
                        help='rate of the 3D robot view (default 50 Hz)')
    add_sink_args(parser)
    return parser


def _raise_interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``rerun_view``; returns the exit code."""
    disable_analytics()
    if hasattr(signal, 'SIGTERM'):  # SIGTERM ends us like Ctrl-C: the servers we started stop
        signal.signal(signal.SIGTERM, _raise_interrupt)
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.duration is not None and args.duration <= 0:
        parser.error(f'--duration must be > 0, got {args.duration}')
    if args.robot_rate <= 0:
        parser.error(f'--robot-rate must be > 0, got {args.robot_rate}')
    child = None
    rec = None
    try:
        if args.bag:
            from needle_force_estimator.bagio import BagError, BagReader

            try:
                reader_cm = BagReader(args.bag)
                reader = reader_cm.__enter__()
            except BagError as exc:
                print(f'rerun_view: {exc}', file=sys.stderr)
                return 2
            try:
                present, missing = check_bag_topics(reader.topics, args.topics_namespace)
                if not present:
                    print(f'rerun_view: {args.bag}: none of the needle topics under '
                          f'{args.topics_namespace}', file=sys.stderr)
                    return 2
                default_save = Path(args.bag).resolve().name.removesuffix('.mcap') + '.rrd'
                rec, child, text = open_sink(args, build_blueprint(missing=missing),
                                             default_save)
                print(f'rerun_view: {text}')
                logger = NeedleRerunLogger(rec, robot_rate=args.robot_rate)
                if 'joint_states' in present:
                    logger.warm_up()  # numba start-up, before the timed part
                from needle_force_estimator.bagio import typestore

                typestore()  # start-up too: the Jazzy + needle_msgs type definitions
                start = time.perf_counter()
                counts = log_bag(logger, reader, present)
                rec.flush()
                elapsed = time.perf_counter() - start
                span = reader.duration * 1e-9
                speed = span / max(elapsed, 1e-9)
                print(f'rerun_view: {sum(counts.values())} messages, {span:.1f} s of bag in '
                      f'{elapsed:.2f} s ({speed:.0f}x real time after start-up)')
            except BagError as exc:
                print(f'rerun_view: {exc}', file=sys.stderr)
                return 2
            finally:
                reader_cm.__exit__(None, None, None)
        else:
            default_save = f'needle_{datetime.now():%Y%m%d-%H%M%S}.rrd'
            rec, child, text = open_sink(args, build_blueprint(), default_save)
            print(f'rerun_view: {text}; live from {args.topics_namespace} (Ctrl-C stops)')
            logger = NeedleRerunLogger(rec, robot_rate=args.robot_rate)
            counts = run_live(logger, args.topics_namespace, args.duration)
            for source, count in counts.items():
                if count == 0:
                    name = topic_name(args.topics_namespace, TOPICS[source][0])
                    print(f'rerun_view: no messages on {name} ({TOPICS[source][1]}): '
                          f'{MISSING_VIEWS[source]}', file=sys.stderr)
            rec.flush()
        if args.serve and child is not None:
            print('rerun_view: serving; Ctrl-C stops')
            try:
                child.wait()
            except KeyboardInterrupt:
                pass
        return 0
    except RerunViewError as exc:
        print(f'rerun_view: {exc}', file=sys.stderr)
        return 2
    finally:
        if rec is not None:
            rec.flush()
            rec.disconnect()
        if child is not None and args.serve and child.poll() is None:
            os.killpg(child.pid, signal.SIGTERM)


__all__ = [
    'MISSING_VIEWS',
    'PHASE_NAMES',
    'TOPICS',
    'Messages',
    'RerunViewError',
    'build_parser',
    'check_bag_topics',
    'decode_columns',
    'log_bag',
    'main',
    'make_live_node',
    'read_mcap_messages',
    'run_live',
    'topic_name',
    'write_run_bag',
]

if __name__ == '__main__':
    sys.exit(main())
