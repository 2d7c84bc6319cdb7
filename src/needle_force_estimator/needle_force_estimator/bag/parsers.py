"""Fast CDR parsers for the offline tools: one joint of a JointState, a WrenchStamped."""

from __future__ import annotations

import struct
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

from .definitions import typestore
from .errors import BagError, one_line
from .reader import BagReader

_LE = (struct.Struct('<iI'), struct.Struct('<I'), struct.Struct('<d'), struct.Struct('<6d'))
_BE = (struct.Struct('>iI'), struct.Struct('>I'), struct.Struct('>d'), struct.Struct('>6d'))


class LayoutError(Exception):
    """The fast parser met a layout it does not handle; fall back to rosbags."""


def _structs(data: bytes) -> tuple[struct.Struct, ...]:
    if len(data) < 16 or data[0] != 0:
        raise LayoutError
    if data[1] == 1:
        return _LE
    if data[1] == 0:
        return _BE
    raise LayoutError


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
    except (LayoutError, struct.error, IndexError):
        return _slow_joint_state(data, joint)


class JointLayout(NamedTuple):
    """Where the fields of one JointState message lie (byte offsets into its CDR data)."""

    structs: tuple[struct.Struct, ...]  # stamp, u32, f64, 6 f64 of the message's endianness
    names_at: int  # the name count (after the frame id)
    positions_at: int  # the position count (after the names)
    index: int  # the joint's index among the names, -1 if absent
    count: int  # names
    npos: int  # positions
    values_at: int  # the first position value

    @property
    def value_at(self) -> int:
        """Offset of the joint's position."""
        return self.values_at + 8 * self.index

    @property
    def end(self) -> int:
        """Offset just past the positions."""
        return self.values_at + 8 * self.npos


def joint_layout(data: bytes, target: bytes) -> JointLayout:
    """Walk a JointState's frame id and names to the positions; `target` is the NUL-ended name.

    Raises:
        LayoutError, struct.error: A layout the fast parsers do not handle.

    """
    structs = _structs(data)
    u32 = structs[1]
    # Offsets are relative to the end of the encapsulation header (CDR alignment origin).
    (length,) = u32.unpack_from(data, 12)
    names_at = (12 + length + 3) & ~3
    (count,) = u32.unpack_from(data, names_at + 4)
    pos = names_at + 4
    index = -1
    for i in range(count):
        pos = (pos + 3) & ~3
        (size,) = u32.unpack_from(data, pos + 4)
        if size == 0 or pos + 8 + size > len(data):
            raise LayoutError
        if index < 0 and size == len(target) and data.startswith(target, pos + 8):
            index = i
        pos += 4 + size
    positions_at = (pos + 3) & ~3
    (npos,) = u32.unpack_from(data, positions_at + 4)
    return JointLayout(structs, names_at, positions_at, index, count, npos,
                       ((positions_at + 4 + 7) & ~7) + 4)


def _fast_joint_state(data: bytes, target: bytes) -> tuple[int, float] | None:
    layout = joint_layout(data, target)
    if layout.npos and layout.npos != layout.count:
        raise LayoutError  # malformed: positions must match names
    if layout.index < 0 or layout.index >= layout.npos:
        return None
    if layout.end > len(data):
        raise LayoutError
    stamp, _, f64, _ = layout.structs
    sec, nanosec = stamp.unpack_from(data, 4)
    (value,) = f64.unpack_from(data, layout.value_at)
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
            layout = joint_layout(data, target)
        except (LayoutError, struct.error, IndexError):
            return
        if layout.index < 0 or layout.npos != layout.count:
            return
        names, positions = layout.names_at, layout.positions_at
        cache[0] = (data[1], data[12:names + 4], data[names + 4:positions + 8],
                    layout.structs[0], layout.structs[2], layout.value_at, layout.end)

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
        raise BagError(f'not a sensor_msgs/msg/JointState message ({one_line(exc)})') from None
    stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
    if len(msg.name) != len(msg.position):
        return None  # which name goes with which position is not known: refused (as live)
    try:
        index = msg.name.index(joint)
    except ValueError:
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
            raise LayoutError
        return sec * 1_000_000_000 + nanosec, six.unpack_from(data, pos + 4)
    except (LayoutError, struct.error):
        pass
    try:
        msg = typestore().deserialize_cdr(data, 'geometry_msgs/msg/WrenchStamped')
    except Exception as exc:  # noqa: BLE001 - report as the module's error
        raise BagError(f'not a geometry_msgs/msg/WrenchStamped ({one_line(exc)})') from None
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
        except (LayoutError, struct.error, IndexError):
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
