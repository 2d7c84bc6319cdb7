"""Columnar decoding of the contract's messages for ``rerun_view`` (bag and live paths).

The contract topics (`TOPICS`) and what each missing one costs (`MISSING_VIEWS`); CDR bytes of
many messages of one type -> numpy columns (`decode_columns`: messages sharing one byte layout
are read as views of one buffer, the rest through a full decoder); the per-source decoding into
the arrays the `NeedleRerunLogger` batch methods take (`decode_source`) and the call of those
methods (`log_source`, in `LOG_ORDER`).
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Iterable, Sequence
from typing import Any, NamedTuple

import numpy as np

from needle_common.robot_geometry import JOINT_NAMES
from needle_force_estimator.rerun.views import NeedleRerunLogger

DEFAULT_NAMESPACE = '/needle'


class Source(NamedTuple):
    """A contract topic rerun_view shows: relative name, message type, what its absence costs."""

    topic: str
    typename: str
    missing: str
    optional: bool = False


#: The contract topics, by source key.
SOURCES: dict[str, Source] = {
    'joint_states': Source('joint_states', 'sensor_msgs/msg/JointState',
                           'no joint series and no 3D robot'),
    'wrench': Source('wrench', 'geometry_msgs/msg/WrenchStamped',
                     'no force.z or wrench series'),
    'velocity': Source('velocity', 'needle_msgs/msg/VelocityEstimate',
                       'no observer velocities and no friction-velocity loops'),
    'friction': Source('friction', 'needle_msgs/msg/FrictionEstimate',
                       'no friction model series and no estimated loops'),
    'cutting_force': Source(
        'cutting_force', 'needle_msgs/msg/CuttingForce',
        'no estimated interaction/cutting/inertial forces, phase or punctures'),
    'sim/truth': Source('sim/truth', 'needle_msgs/msg/InsertionTruth',
                        'no ground truth to compare against'),
    # only a commanded run has these (robot_sim profile:=commanded, insertion_controller)
    'joint_commands': Source('joint_commands', 'sensor_msgs/msg/JointState',
                             'no commanded insertion', optional=True),
    'insertion/status': Source('insertion/status', 'needle_msgs/msg/InsertionStatus',
                               'no commanded velocity or controller events', optional=True),
}
#: Contract topics: source key -> (relative topic name, message type).
TOPICS: dict[str, tuple[str, str]] = {key: (s.topic, s.typename) for key, s in SOURCES.items()}
#: What each missing source costs, for the one-line reports.
MISSING_VIEWS: dict[str, str] = {key: s.missing for key, s in SOURCES.items()}


def topic_name(namespace: str, relative: str) -> str:
    """Resolve a relative topic name under a namespace (``/needle`` + ``wrench``)."""
    return '/' + '/'.join(p for p in (namespace.strip('/'), relative.strip('/')) if p)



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


_FIELDS: dict[str, tuple[str, ...]] = {
    'velocity': ('position', 'velocity_fast', 'velocity_slow', 'acceleration'),
    'friction': ('force', 'bristle_state', 'contact_length', 'normal_load', 'relative_velocity',
                 'friction_torque', 'spin_velocity'),
    'cutting_force': ('cutting_force', 'interaction_force', 'inertial_force', 'friction_force',
                      'phase', 'tip_depth', 'puncture_detected'),
    'sim/truth': ('tip_depth', 'needle_velocity', 'needle_acceleration', 'relative_velocity',
                  'contact_length', 'friction_force', 'cutting_force', 'puncture_force',
                  'interaction_force', 'inertial_force', 'phase', 'friction_torque',
                  'needle_spin_rate'),
    'insertion/status': ('commanded_velocity', 'event', 'reason'),
}



def _stamps(cols: dict[str, np.ndarray]) -> np.ndarray:
    return cols.pop('header.stamp.sec') + cols.pop('header.stamp.nanosec') * 1e-9




#: Order in which a window's sources are logged: wrench before the robot (axial arrow),
#: velocity before friction (loops).
LOG_ORDER = ('wrench', 'joint_states', 'velocity', 'friction', 'cutting_force', 'sim/truth',
             'joint_commands', 'insertion/status')


class LazyDecoder:
    """``reader.decoder(typename)``, made on first use (only messages off the common layout)."""

    def __init__(self, reader: Any, typename: str) -> None:
        self._reader = reader
        self._typename = typename
        self._decode: Callable[[bytes], Any] | None = None

    def __call__(self, data: bytes) -> Any:
        """Decode one message."""
        if self._decode is None:
            self._decode = self._reader.decoder(self._typename)
        return self._decode(data)



def decode_source(store: Any, source: str, msgs: Messages, decode: Callable[[bytes], Any]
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
    if source in ('joint_states', 'joint_commands'):
        t, positions, keep = _joint_columns(store, msgs, decode)
        t[~keep] = np.nan
        return t, {'positions': positions}
    cols = decode_columns(store, typename, msgs, stamp_fields + _FIELDS[source], decode)
    t = _stamps(cols)
    values: dict[str, np.ndarray] = dict(cols)
    for name in ('phase', 'event', 'reason'):
        if name in values:
            values[name] = np.nan_to_num(values[name], nan=0).astype(np.int64)
    if 'puncture_detected' in values:
        values['puncture_detected'] = np.nan_to_num(values['puncture_detected']) > 0
    return t, values


def log_source(logger: NeedleRerunLogger, source: str, t: np.ndarray,
                values: dict[str, np.ndarray], log_ns: np.ndarray) -> None:
    """Log what `decode_source` returned (stamps [s], columns, log times [ns])."""
    if source == 'wrench':
        logger.log_wrench_batch(t, values['force'], values['torque'], log_times_ns=log_ns)
    elif source in ('joint_states', 'joint_commands'):
        log = (logger.log_joint_states_batch if source == 'joint_states'
               else logger.log_commands_batch)
        keep = np.isfinite(t)
        if keep.all():
            log(t, values['positions'], log_times_ns=log_ns)
        elif keep.any():
            log(t[keep], values['positions'][keep], log_times_ns=log_ns[keep])
    else:
        methods: dict[str, Callable[..., None]] = {
            'velocity': logger.log_velocity_batch, 'friction': logger.log_friction_batch,
            'cutting_force': logger.log_cutting_batch, 'sim/truth': logger.log_truth_batch,
            'insertion/status': logger.log_controller_batch}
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
    positions = np.zeros((len(msgs), len(JOINT_NAMES)))
    for j, joint in enumerate(JOINT_NAMES):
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


