"""Numeric columns of JointState and WrenchStamped messages, decoded from a chunk with numpy.

A recording's joint states (or wrenches) share one layout: the same frame id, joint names and
array lengths, so the same byte offsets. The first message's layout is learnt with the same
rules as `parsers.joint_state_parser`; every message of the same size whose layout bytes (the
encapsulation, frame id, names and position count) equal it is read at those offsets, all at
once. Any other message goes through `parsers.joint_state_parser` / `parsers.parse_wrench`, so the
values are those of the per-message parsers in every case.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from .errors import BagError
from .parsers import LayoutError, joint_layout, joint_state_parser, parse_wrench

_LE_U32 = struct.Struct('<I')
_BE_U32 = struct.Struct('>I')


class Messages(NamedTuple):
    """Where one channel's messages lie in a chunk's records, in (log time, record) order."""

    log_ns: np.ndarray  # int64 log times
    starts: np.ndarray  # int64 offsets of the CDR data in the records
    sizes: np.ndarray  # int64 CDR data sizes


def locate(records: np.ndarray, entries: np.ndarray) -> Messages:
    """Messages of one channel from its message index entries (``(k, 2)`` log time, offset).

    Raises:
        BagError: An entry does not point at a Message record inside the chunk.

    """
    order = np.lexsort((entries[:, 1], entries[:, 0]))
    log = entries[order, 0].astype(np.int64)
    offsets = entries[order, 1].astype(np.int64)
    if offsets.size and (offsets.max() + 31 > records.size):
        raise BagError('message index points past its chunk')
    length = np.ascontiguousarray(
        records[offsets[:, None] + np.arange(1, 9)]).view('<u8').ravel().astype(np.int64)
    sizes = length - 22
    starts = offsets + 31
    if offsets.size and ((records[offsets] != 0x05).any() or (sizes < 0).any()
                         or (starts + sizes).max() > records.size):
        raise BagError('message index entry is not a message record in its chunk')
    return Messages(log, starts, sizes)


def _words(records: np.ndarray) -> np.ndarray:
    """Every 8-byte word of the records, one per byte offset (a view, unaligned)."""
    if records.size < 8:
        return np.empty(0, dtype='<u8')
    return np.ndarray(shape=(records.size - 7,), dtype='<u8', buffer=records, strides=(1,))


def _same(words: np.ndarray, starts: np.ndarray, template: bytes, spans: list[tuple[int, int]]
          ) -> np.ndarray:
    """Per message: whether its bytes equal the template's on every [begin, end) span."""
    head = np.frombuffer(template + bytes(8), dtype=np.uint8)
    tmpl = _words(head)
    same = np.ones(starts.shape[0], dtype=bool)
    for begin, end in spans:
        # words at begin, begin + 8, ..., and one ending at `end` (overlapping is fine)
        at = np.array(sorted({min(k, end - 8) for k in range(begin, end, 8)}), dtype=np.int64)
        if end - begin < 8:  # a short span: compare bytes
            for k in range(begin, end):
                same &= words[starts + k] & 0xFF == tmpl[k] & 0xFF
            continue
        same &= (words[starts[:, None] + at] == tmpl[at]).all(axis=1)
    return same


def _field(words: np.ndarray, starts: np.ndarray, at: int, dtype: str) -> np.ndarray:
    values = words[starts + at]
    if np.dtype(dtype).itemsize == 8:
        return values.view(dtype)
    return (values & 0xFFFFFFFF).astype(np.uint32).view(dtype)


def frame_id(data: bytes) -> str:
    """The header frame id of a CDR message that starts with a std_msgs/Header."""
    u32 = _LE_U32 if data[1] & 1 else _BE_U32
    (length,) = u32.unpack_from(data, 12)
    return data[16:16 + length - 1].decode(errors='replace') if length else ''


def _joint_layout(data: bytes, target: bytes) -> tuple[int, int] | None:
    """(end of the layout bytes, offset of the joint's position) of a little-endian JointState."""
    if len(data) < 16 or data[0] != 0 or data[1] != 1:
        return None
    try:
        layout = joint_layout(data, target)
    except (LayoutError, struct.error):
        return None
    if layout.index < 0 or layout.npos != layout.count or layout.end > len(data):
        return None
    return layout.positions_at + 8, layout.value_at


class JointSamples(NamedTuple):
    """One chunk's joint states decoded (:meth:`JointColumns.decode`)."""

    kept: np.ndarray  # bool per message: the joint has a position there
    stamps: np.ndarray  # int64 header stamps [ns] of the kept
    positions: np.ndarray  # float64 the joint's positions in the kept
    other: np.ndarray  # float64 the other joint's positions in the kept (NaN: absent)


class JointColumns:
    """Decode one joint's (stamp, position) from JointState messages, chunk after chunk.

    Args:
        joint: Joint name (the messages without it are not kept).
        other: A second joint read from the same messages (the spinning needle's rotation
            joint), NaN where a kept message lacks it; None: none (NaN throughout).

    """

    def __init__(self, joint: str, *, other: str | None = None) -> None:
        self._target = joint.encode() + b'\0'
        self._parse: Callable[[bytes], tuple[int, float] | None] = \
            joint_state_parser(joint)
        self._other = None if other is None else (other.encode() + b'\0',
                                                  joint_state_parser(other))
        # template, layout end, value at, the other joint's value at (-1: absent)
        self._layout: tuple[bytes, int, int, int] | None = None

    def decode(self, raw: bytes, records: np.ndarray, where: Messages) -> JointSamples:
        """The kept mask, and the stamps, positions and other joint's positions of the kept.

        Raises:
            BagError: A message neither parser reads.

        """
        n = where.starts.shape[0]
        kept = np.zeros(n, dtype=bool)
        stamps = np.zeros(n, dtype=np.int64)
        values = np.zeros(n, dtype=np.float64)
        others = np.full(n, np.nan)
        done = np.zeros(n, dtype=bool)
        if n and self._layout is None:
            first = raw[int(where.starts[0]):int(where.starts[0] + where.sizes[0])]
            found = _joint_layout(first, self._target)
            if found is not None:
                self._layout = (first, *found, -1 if self._other is None
                                else _other_at(first, self._other[0]))
        if self._layout is not None:
            template, end, value_at, other_at = self._layout
            group = np.flatnonzero(where.sizes == len(template))
            if group.size:
                words = _words(records)
                starts = where.starts[group]
                same = _same(words, starts, template, [(0, 2), (12, end)])
                group, starts = group[same], starts[same]
                stamps[group] = _field(words, starts, 4, '<i4').astype(np.int64) \
                    * 1_000_000_000 + _field(words, starts, 8, '<u4').astype(np.int64)
                values[group] = _field(words, starts, value_at, '<f8')
                if other_at >= 0:  # the same names: the other joint at the same offset
                    others[group] = _field(words, starts, other_at, '<f8')
                kept[group] = done[group] = True
        for i in np.flatnonzero(~done).tolist():
            start = int(where.starts[i])
            data = raw[start:start + int(where.sizes[i])]
            result = self._parse(data)
            if result is not None:
                kept[i] = True
                stamps[i], values[i] = result
                if self._other is not None:
                    other = self._other[1](data)
                    others[i] = np.nan if other is None else other[1]
        return JointSamples(kept, stamps[kept], values[kept], others[kept])


def _other_at(template: bytes, target: bytes) -> int:
    """Offset of a second joint's position in a layout the first joint's template has (-1)."""
    try:
        layout = joint_layout(template, target)
    except (LayoutError, struct.error):
        return -1
    return layout.value_at if 0 <= layout.index < layout.npos else -1


class WrenchColumns:
    """Decode (stamp, force.z) from WrenchStamped messages, chunk after chunk."""

    def __init__(self) -> None:
        self._layout: tuple[bytes, int] | None = None  # template, offset of force.z

    def decode(self, raw: bytes, records: np.ndarray, where: Messages
               ) -> tuple[np.ndarray, np.ndarray]:
        """Return (stamps [ns], force.z [N]), one per message.

        Raises:
            BagError: A message neither parser reads.

        """
        n = where.starts.shape[0]
        stamps = np.zeros(n, dtype=np.int64)
        force = np.zeros(n, dtype=np.float64)
        done = np.zeros(n, dtype=bool)
        if n and self._layout is None:
            first = raw[int(where.starts[0]):int(where.starts[0] + where.sizes[0])]
            if len(first) >= 16 and first[0] == 0 and first[1] == 1:
                (length,) = _LE_U32.unpack_from(first, 12)
                pos = (12 + length + 7) & ~7
                if pos + 4 + 48 <= len(first):
                    self._layout = (first, pos + 4 + 16)
        if self._layout is not None:
            template, z_at = self._layout
            group = np.flatnonzero(where.sizes == len(template))
            if group.size:
                words = _words(records)
                starts = where.starts[group]
                same = _same(words, starts, template, [(0, 2), (12, 16)])
                group, starts = group[same], starts[same]
                stamps[group] = _field(words, starts, 4, '<i4').astype(np.int64) \
                    * 1_000_000_000 + _field(words, starts, 8, '<u4').astype(np.int64)
                force[group] = _field(words, starts, z_at, '<f8')
                done[group] = True
        for i in np.flatnonzero(~done).tolist():
            start = int(where.starts[i])
            stamp, six = parse_wrench(raw[start:start + int(where.sizes[i])])
            stamps[i], force[i] = stamp, six[2]
        return stamps, force
