"""Vectorised fixed-layout CDR encoding for offline tools.

``process_bag`` writes a velocity, a friction and (at the wrench rate) a cutting message per joint
sample, and ``tools/make_reference_bags.py`` writes the simulator's topics; encoding them one by
one through a generic serializer would cost more than computing them. Once their strings and
sequence lengths are fixed these messages have fixed layouts, so a whole column of messages is
one ``(n, size)`` byte array filled field by field with numpy. The layout follows CDR's rules
(little endian, alignment relative to the end of the 4-byte encapsulation header); the tests
check it against the reference serializer (rosbags).

A layout is a sequence of ``(name, kind, extra)`` after the encapsulation header. Kinds:
``'i4' 'u4' 'f8' 'u1' 'b1'`` a numeric column ``name``; ``'str'`` the constant string ``extra``;
``'strseq'`` a constant sequence of strings ``extra``; ``'f8seq'`` ``extra`` doubles from columns
``name[0]`` ... ``name[extra-1]``; ``'emptyseq'`` an empty sequence.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

Layout = Sequence[tuple[str, str, Any]]
_SIZE = {'i4': 4, 'u4': 4, 'f8': 8, 'u1': 1, 'b1': 1}
_DTYPE = {'i4': '<i4', 'u4': '<u4', 'f8': '<f8', 'u1': 'u1', 'b1': 'u1'}


def header(frame_id: str) -> list[tuple[str, str, Any]]:
    """The layout of a ``std_msgs/Header`` with a constant frame id."""
    return [('stamp.sec', 'i4', None), ('stamp.nanosec', 'u4', None),
            ('frame_id', 'str', frame_id)]


def compile_layout(layout: Layout
                   ) -> tuple[int, list[tuple[str, str, int]], list[tuple[int, bytes]]]:
    """Message size, numeric field offsets and constant byte runs of a layout."""
    pos = 0
    numeric: list[tuple[str, str, int]] = []
    constant: list[tuple[int, bytes]] = [(0, b'\x00\x01\x00\x00')]  # CDR little endian

    def put_count(count: int) -> None:
        nonlocal pos
        pos += -pos % 4
        constant.append((4 + pos, count.to_bytes(4, 'little')))
        pos += 4

    def put_string(text: str) -> None:
        nonlocal pos
        raw = text.encode() + b'\x00'
        put_count(len(raw))
        constant.append((4 + pos, raw))
        pos += len(raw)

    for name, kind, extra in layout:
        if kind == 'str':
            put_string(extra)
        elif kind == 'strseq':
            put_count(len(extra))
            for text in extra:
                put_string(text)
        elif kind == 'emptyseq':
            put_count(0)
        elif kind == 'f8seq':
            put_count(extra)
            for i in range(extra):
                pos += -pos % 8
                numeric.append((f'{name}[{i}]', 'f8', 4 + pos))
                pos += 8
        else:
            size = _SIZE[kind]
            pos += -pos % size
            numeric.append((name, kind, 4 + pos))
            pos += size
    return 4 + pos, numeric, constant


def encode_columns(layout: Layout, columns: Mapping[str, npt.ArrayLike],
                   stamps_ns: npt.ArrayLike) -> np.ndarray:
    """Encode n messages of one layout into an ``(n, size)`` uint8 array (row i = message i).

    Args:
        layout: The message layout (see the module docstring).
        columns: Numeric field name -> n values; ``stamp.sec``/``stamp.nanosec`` come from
            ``stamps_ns``.
        stamps_ns: Header stamps [ns], n values.

    Raises:
        ValueError: A column has the wrong length.

    """
    size, numeric, constant = compile_layout(layout)
    stamps = np.asarray(stamps_ns, dtype=np.int64)
    n = stamps.shape[0]
    buf = np.zeros((n, size), dtype=np.uint8)
    for offset, raw in constant:
        buf[:, offset:offset + len(raw)] = np.frombuffer(raw, dtype=np.uint8)
    values = dict(columns)
    values['stamp.sec'] = stamps // 1_000_000_000
    values['stamp.nanosec'] = stamps % 1_000_000_000
    for name, kind, offset in numeric:
        column = np.ascontiguousarray(np.asarray(values[name]).astype(_DTYPE[kind]))
        if column.shape != (n,):
            raise ValueError(f'{name}: {column.shape} values for {n} messages')
        width = _SIZE[kind]
        buf[:, offset:offset + width] = column.view(np.uint8).reshape(n, width)
    return buf


def rows(buf: np.ndarray) -> list[bytes]:
    """The rows of an encoded array as one bytes object per message."""
    size = buf.shape[1]
    flat = buf.tobytes()
    return [flat[i * size:(i + 1) * size] for i in range(buf.shape[0])]


# The estimate messages after their header; 'str' entries take their value from ``strings``.
FIELDS: dict[str, tuple[tuple[str, str], ...]] = {
    'needle_msgs/msg/VelocityEstimate': (
        ('joint', 'str'), ('position', 'f8'), ('velocity_fast', 'f8'),
        ('velocity_slow', 'f8'), ('acceleration', 'f8'), ('reset', 'b1')),
    'needle_msgs/msg/FrictionEstimate': (
        ('model', 'str'), ('force', 'f8'), ('bristle_state', 'f8'), ('contact_length', 'f8'),
        ('normal_load', 'f8'), ('relative_velocity', 'f8')),
    'needle_msgs/msg/CuttingForce': (
        ('cutting_force', 'f8'), ('interaction_force', 'f8'), ('inertial_force', 'f8'),
        ('friction_force', 'f8'), ('phase', 'u1'), ('tip_depth', 'f8'), ('max_depth', 'f8'),
        ('puncture_detected', 'b1'), ('puncture_count', 'u4'), ('entry_position', 'f8'),
        ('estimate_age', 'f8'), ('estimate_stale', 'b1')),
}
LAYOUTS = FIELDS  # the estimate types this module encodes (kept for callers of `encode`)


def encode_array(typename: str, columns: Mapping[str, npt.ArrayLike],
                 stamps_ns: npt.ArrayLike, strings: Mapping[str, str]) -> np.ndarray:
    """`encode` as one ``(n, size)`` uint8 array (row i = message i)."""
    layout = [*header(strings['frame_id']),
              *((name, kind, strings[name] if kind == 'str' else None)
                for name, kind in FIELDS[typename])]
    return encode_columns(layout, columns, stamps_ns)


def encode(typename: str, columns: Mapping[str, npt.ArrayLike], stamps_ns: npt.ArrayLike,
           strings: Mapping[str, str]) -> list[bytes]:
    """Encode n estimate messages of one type whose strings are all the same.

    Args:
        typename: One of :data:`FIELDS`.
        columns: Field name -> array of n values (every numeric field of the type).
        stamps_ns: Header stamps [ns], n values.
        strings: The string fields (``frame_id`` and the type's own, e.g. ``joint``).

    Returns:
        n CDR byte strings.

    """
    return rows(encode_array(typename, columns, stamps_ns, strings))
