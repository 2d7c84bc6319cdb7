"""Vectorised CDR encoding of the suite's estimate messages for offline tools.

``process_bag`` writes a velocity, a friction and (at the wrench rate) a cutting message per joint
sample; encoding them one by one through a generic serializer would cost more than the estimation.
The messages have fixed layouts once their strings (frame id, joint, model) are fixed, so a whole
column of messages is one ``(n, size)`` byte array filled field by field with numpy. The layout is
computed from the ``.msg`` field list with CDR's alignment rules (alignment relative to the end of
the 4-byte encapsulation header, little endian) and checked against the reference serializer in
the tests.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import numpy.typing as npt

# (name, kind) after the std_msgs/Header; kinds: f8 float64, u1 uint8, b1 bool, u4 uint32, str.
LAYOUTS: dict[str, tuple[tuple[str, str], ...]] = {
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
_SIZE = {'f8': 8, 'u4': 4, 'i4': 4, 'u1': 1, 'b1': 1}
_DTYPE = {'f8': '<f8', 'u4': '<u4', 'i4': '<i4', 'u1': 'u1', 'b1': 'u1'}


def _layout(fields: Sequence[tuple[str, str]], strings: Mapping[str, str]
            ) -> tuple[int, list[tuple[str, str, int]], list[tuple[int, bytes]]]:
    """Offsets of every numeric field and the constant bytes, for fixed strings."""
    pos = 0
    numeric: list[tuple[str, str, int]] = []
    constant: list[tuple[int, bytes]] = [(0, b'\x00\x01\x00\x00')]  # CDR little endian
    for name, kind in (('stamp.sec', 'i4'), ('stamp.nanosec', 'u4'), ('frame_id', 'str'),
                       *fields):
        if kind == 'str':
            pos += -pos % 4
            raw = strings[name].encode() + b'\x00'
            constant.append((4 + pos, len(raw).to_bytes(4, 'little') + raw))
            pos += 4 + len(raw)
        else:
            size = _SIZE[kind]
            pos += -pos % size
            numeric.append((name, kind, 4 + pos))
            pos += size
    return 4 + pos, numeric, constant


def encode(typename: str, columns: Mapping[str, npt.ArrayLike], stamps_ns: npt.ArrayLike,
           strings: Mapping[str, str]) -> list[bytes]:
    """Encode ``n`` messages of one type whose strings are all the same.

    Args:
        typename: One of :data:`LAYOUTS`.
        columns: Field name -> array of n values (every numeric field of the layout).
        stamps_ns: Header stamps [ns], n values.
        strings: The string fields (``frame_id`` and the type's own, e.g. ``joint``).

    Returns:
        n CDR byte strings.

    """
    size, numeric, constant = _layout(LAYOUTS[typename], strings)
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
            raise ValueError(f'{typename}.{name}: {column.shape} values for {n} messages')
        width = _SIZE[kind]
        buf[:, offset:offset + width] = column.view(np.uint8).reshape(n, width)
    flat = buf.tobytes()
    return [flat[i * size:(i + 1) * size] for i in range(n)]
