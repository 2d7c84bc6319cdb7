"""``rerun_view``: live topics or a bag -> Rerun (viewer, gRPC URL, web viewer or .rrd file).

Usage::

    rerun_view [--bag BAG] [--topics-namespace /needle] [--duration S] [--robot-rate HZ]
               [--save FILE.rrd | --connect [URL] | --serve | --headless]
               [--bind ADDR] [--port PORT] [--web-port PORT]

Sources: without ``--bag`` an rclpy node subscribes to the contract's topics (relative names
under ``--topics-namespace``; sensor QoS for joint_states and wrench, reliable for the
estimates) until Ctrl-C or ``--duration``. With ``--bag`` the bag is read through
`needle_force_estimator.bagio` as fast as it goes, column by column.

Sinks: ``--save FILE.rrd``; ``--connect [URL]`` (a running viewer; default
``rerun+http://127.0.0.1:9876/proxy``); ``--serve`` (a ``rerun --serve-web`` child bound to
``--bind``, loopback by default, that a browser opens); default: a native viewer bound to
``--bind`` when a display exists, else ``--save <bag name or needle_<time>>.rrd``
(``--headless`` forces the file). The SDK's own ``serve_grpc``/``spawn`` always bind 0.0.0.0,
so the network sinks run the ``rerun`` CLI with ``--bind`` instead. Rerun analytics are turned
off (`rerun_views.disable_analytics`: ``CI`` set for this process and its children).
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
        out.structure.append((pos, pos + 4 + length))
        return pos + 4 + length
    code = _CODES[base]
    size = struct.calcsize(code)
    pos = (pos - 4 + size - 1) // size * size + 4  # CDR aligns from the end of the 4-byte header
    out.fields[path] = (pos, code)
    return pos + size


def decode_columns(
    store: Any, typename: str, datas: Sequence[bytes], wanted: Iterable[str],
    fallback: Callable[[bytes], Any],
) -> dict[str, np.ndarray]:
    """Numeric fields of many messages of one type as arrays, fast.

    Messages that share the first message's byte layout (same length, same string lengths,
    sequence counts and string contents, little endian) are decoded with numpy views of one
    buffer; the others through ``fallback`` (a full decoder).

    Args:
        store: rosbags typestore that knows ``typename``.
        typename: Message type.
        datas: CDR bytes, one per message.
        wanted: Field paths, e.g. ``header.stamp.sec``, ``force``, ``position[2]``.
        fallback: ``decode(data) -> message`` for messages off the common layout.

    Returns:
        ``{path: array}`` in message order (NaN where a field is absent).

    """
    wanted = list(wanted)
    n = len(datas)
    out = {w: np.full(n, np.nan) for w in wanted}
    if n == 0:
        return out
    first = datas[0]
    layout = _Layout()
    common = np.zeros(n, dtype=bool)
    if first[1] == 1:  # little-endian CDR
        try:
            end = _walk(store, typename, first, 4, '', layout, '<')
        except (struct.error, ValueError, KeyError, IndexError):
            end = -1
        size = len(first)
        if 0 < end <= size:
            lengths = np.fromiter((len(d) for d in datas), dtype=np.int64, count=n)
            same = np.flatnonzero(lengths == size)
            buf = np.frombuffer(b''.join(datas[i] for i in same), dtype=np.uint8)
            rows = buf.reshape(len(same), size)
            ok = rows[:, 1] == 1
            ref = np.frombuffer(first, dtype=np.uint8)
            for a, b in layout.structure:
                ok &= (rows[:, a:b] == ref[a:b]).all(axis=1)
            good = same[ok]
            common[good] = True
            rows = rows[ok]
            for w in wanted:
                if w in layout.fields:
                    off, code = layout.fields[w]
                    width = struct.calcsize(code)
                    dtype = np.dtype('<' + code) if code != '?' else np.dtype(bool)
                    col = np.ascontiguousarray(rows[:, off:off + width]).view(dtype).reshape(-1)
                    out[w][good] = col.astype(np.float64)
    for i in np.flatnonzero(~common):
        msg = fallback(datas[i])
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


def log_bag(
    logger: NeedleRerunLogger, reader: Any, present: dict[str, str], *, window: float = 5.0
) -> dict[str, int]:
    """Log the present topics of an open `bagio.BagReader`; return messages per source.

    One pass over the bag; every ``window`` seconds of log time the messages read so far are
    decoded and logged as column batches, so Rerun encodes one window while the next is read.
    """
    from needle_force_estimator import bagio

    store = bagio.typestore()
    datas: dict[str, list[bytes]] = {s: [] for s in present}
    log_ns: dict[str, list[int]] = {s: [] for s in present}
    counts = dict.fromkeys(present, 0)
    decoders = {s: reader.decoder(TOPICS[s][1]) for s in present}
    appends = {topic: (datas[s].append, log_ns[s].append) for s, topic in present.items()}
    window_ns = int(window * 1e9)
    window_end: int | None = None
    # The tightest loop of the offline path: bind methods, unpack the tuples.
    for topic, _typename, stamp_ns, data in reader.messages(list(appends)):
        if window_end is None:
            window_end = stamp_ns + window_ns
        elif stamp_ns >= window_end:
            _log_window(logger, store, decoders, datas, log_ns, counts)
            window_end = stamp_ns + window_ns
        add_data, add_time = appends[topic]
        add_data(data)
        add_time(stamp_ns)
    _log_window(logger, store, decoders, datas, log_ns, counts)
    return counts


def _log_window(
    logger: NeedleRerunLogger, store: Any, decoders: dict[str, Callable[[bytes], Any]],
    datas: dict[str, list[bytes]], log_ns_lists: dict[str, list[int]], counts: dict[str, int],
) -> None:
    stamp_fields = ('header.stamp.sec', 'header.stamp.nanosec')
    for source in ('wrench', 'joint_states', 'velocity', 'friction', 'cutting_force',
                   'sim/truth'):
        batch = datas.get(source)
        if not batch:
            continue
        log_ns = np.asarray(log_ns_lists[source], dtype=np.int64)
        batch = list(batch)
        datas[source].clear()  # in place: the read loop holds their bound append methods
        log_ns_lists[source].clear()
        counts[source] += len(batch)
        typename = TOPICS[source][1]
        decode = decoders[source]
        if source == 'wrench':
            wanted = stamp_fields + tuple(f'wrench.{a}.{c}' for a in ('force', 'torque')
                                          for c in 'xyz')
            cols = decode_columns(store, typename, batch, wanted, decode)
            t = _stamps(cols)
            six = np.column_stack([cols[w] for w in wanted[2:]])
            logger.log_wrench_batch(t, six[:, :3], six[:, 3:], log_times_ns=log_ns)
        elif source == 'joint_states':
            t, positions, keep = _joint_columns(store, batch, decode)
            logger.log_joint_states_batch(t[keep], positions[keep], log_times_ns=log_ns[keep])
        else:
            cols = decode_columns(store, typename, batch, stamp_fields + _FIELDS[source], decode)
            t = _stamps(cols)
            method = {'velocity': logger.log_velocity_batch,
                      'friction': logger.log_friction_batch,
                      'cutting_force': logger.log_cutting_batch,
                      'sim/truth': logger.log_truth_batch}[source]
            values: dict[str, Any] = dict(cols)
            if 'phase' in values:
                values['phase'] = np.nan_to_num(values['phase'], nan=0).astype(np.int64)
            if 'puncture_detected' in values:
                values['puncture_detected'] = np.nan_to_num(values['puncture_detected']) > 0
            method(t, log_times_ns=log_ns, **values)


def _joint_columns(
    store: Any, datas: list[bytes], decode: Callable[[bytes], Any]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Stamps [s], positions (N, 5) in contract joint order, and a mask of usable rows."""
    first = decode(datas[0])
    names = list(first.name) if first is not None else []
    index = {name: i for i, name in enumerate(names)}
    n_names = len(names)
    wanted = ('header.stamp.sec', 'header.stamp.nanosec') + tuple(
        f'position[{i}]' for i in range(n_names))
    cols = decode_columns(store, 'sensor_msgs/msg/JointState', datas, wanted,
                          _joint_fallback(decode, names))
    t = _stamps(cols)
    positions = np.zeros((len(datas), len(_JOINTS)))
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
    from rclpy.executors import ExternalShutdownException

    rclpy.init(args=None)
    node = None
    try:
        node = make_live_node(logger, namespace=namespace, flush_period=flush_period)
        deadline = None if duration is None else time.monotonic() + duration
        while rclpy.ok() and (deadline is None or time.monotonic() < deadline):
            rclpy.spin_once(node, timeout_sec=0.05)
        return dict(node.counts)
    except (KeyboardInterrupt, ExternalShutdownException):
        return {} if node is None else dict(node.counts)
    finally:
        logger.flush()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


def make_live_node(logger: NeedleRerunLogger, *, namespace: str = DEFAULT_NAMESPACE,
                   flush_period: float = 0.05, **kwargs: Any) -> Any:
    """Build the rclpy node that feeds ``logger`` from the contract topics (kwargs go to Node)."""
    from geometry_msgs.msg import WrenchStamped
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
    from sensor_msgs.msg import JointState

    def stamp_s(msg: Any) -> float:
        return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9

    class RerunViewNode(Node):
        """Subscribes to the contract topics and buffers each message into the logger."""

        def __init__(self) -> None:
            super().__init__('rerun_view', namespace=namespace, **kwargs)
            self.counts: dict[str, int] = {k: 0 for k in TOPICS}
            reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
            self.create_subscription(JointState, 'joint_states', self._joint_state,
                                     qos_profile_sensor_data)
            self.create_subscription(WrenchStamped, 'wrench', self._wrench,
                                     qos_profile_sensor_data)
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
    'RerunViewError',
    'build_parser',
    'check_bag_topics',
    'decode_columns',
    'log_bag',
    'main',
    'make_live_node',
    'run_live',
    'topic_name',
    'write_run_bag',
]

if __name__ == '__main__':
    sys.exit(main())
