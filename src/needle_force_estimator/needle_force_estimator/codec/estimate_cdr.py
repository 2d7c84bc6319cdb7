"""CDR encoding of the estimate messages: vectorised for the offline tools, per sample live.

``process_bag`` writes a velocity, a friction and (at the wrench rate) a cutting message per joint
sample; encoding them one by one through a generic serializer would cost more than computing
them. Their layouts come from `bag.cdr.derive` (the message definitions), given the constant
strings; the tests check the bytes against the reference serializer (rosbags).

The live nodes publish and take these messages as CDR bytes too (:class:`MessageCodec`: one
``struct`` call per message, no message object): rclpy's conversion of a message object from and
to its C form costs tens of microseconds per message, more than the estimators' work.
"""

from __future__ import annotations

import functools
import struct
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from ..bag.cdr import Layout, compile_layout, derive, encode_columns, header, rows

__all__ = ['ESTIMATE_TYPES', 'Layout', 'MessageCodec', 'compile_layout', 'encode',
           'encode_array', 'encode_columns', 'fields', 'header', 'rows']

#: The estimate types this module encodes.
ESTIMATE_TYPES = ('needle_msgs/msg/VelocityEstimate', 'needle_msgs/msg/FrictionEstimate',
                  'needle_msgs/msg/CuttingForce')
_STRINGS = {'needle_msgs/msg/VelocityEstimate': ('frame_id', 'joint'),
            'needle_msgs/msg/FrictionEstimate': ('frame_id', 'model'),
            'needle_msgs/msg/CuttingForce': ('frame_id',)}


@functools.cache
def _layout(typename: str, strings: tuple[tuple[str, str], ...]) -> list[tuple[str, str, Any]]:
    return derive(typename, strings=dict(strings))


def fields(typename: str) -> tuple[tuple[str, str], ...]:
    """The fields after the header, as (name, kind) (``'str'`` for a string field)."""
    layout = _layout(typename, tuple((k, '') for k in _STRINGS[typename]))
    return tuple((name, kind) for name, kind, _ in layout
                 if name not in ('stamp.sec', 'stamp.nanosec', 'frame_id'))


def encode_array(typename: str, columns: Mapping[str, npt.ArrayLike],
                 stamps_ns: npt.ArrayLike, strings: Mapping[str, str]) -> np.ndarray:
    """`encode` as one ``(n, size)`` uint8 array (row i = message i)."""
    layout = _layout(typename, tuple((k, strings[k]) for k in _STRINGS[typename]))
    return encode_columns(layout, columns, stamps_ns)


def encode(typename: str, columns: Mapping[str, npt.ArrayLike], stamps_ns: npt.ArrayLike,
           strings: Mapping[str, str]) -> list[bytes]:
    """Encode n estimate messages of one type whose strings are all the same.

    Args:
        typename: One of :data:`ESTIMATE_TYPES`.
        columns: Field name -> array of n values (every numeric field of the type).
        stamps_ns: Header stamps [ns], n values.
        strings: The string fields (``frame_id`` and the type's own, e.g. ``joint``).

    Returns:
        n CDR byte strings.

    """
    return rows(encode_array(typename, columns, stamps_ns, strings))


#: struct codes of the layout kinds (little endian; ``'?'`` reads any byte but 0 as True)
_STRUCT = {'i1': 'b', 'u1': 'B', 'b1': '?', 'i2': 'h', 'u2': 'H', 'i4': 'i', 'u4': 'I',
           'f4': 'f', 'i8': 'q', 'u8': 'Q', 'f8': 'd'}
_CDR_LE = b'\x00\x01'
_COUNT = struct.Struct('<I')
_STAMP = struct.Struct('<iI')


class MessageCodec:
    """One estimate type as CDR bytes, one message at a time (the live nodes' path).

    The estimate types are a header, string fields and numeric fields, in that order. Encoding
    is one ``struct`` call with the strings' bytes cached per value; decoding reads the strings'
    lengths and then the numbers with a ``struct`` cached per position.

    Args:
        typename: One of :data:`ESTIMATE_TYPES`.
        names: The numeric field names in the order :meth:`encode` takes and :meth:`decode`
            returns them: must be the definition's order (checked, so a changed message
            definition fails at start, not on the wire).

    Raises:
        ValueError: ``names`` differ from the type's numeric fields.

    """

    def __init__(self, typename: str, names: Sequence[str]) -> None:
        """Derive the layout and check it has the shape described above."""
        self.typename = typename
        self.strings = _STRINGS[typename]
        layout = _layout(typename, tuple((k, '') for k in self.strings))
        kinds = [kind for _, kind, _ in layout]
        n = len(self.strings)
        if kinds[:2] != ['i4', 'u4'] or kinds[2:2 + n] != ['str'] * n or 'str' in kinds[2 + n:]:
            raise ValueError(f'{typename}: not header, strings, numbers')
        numeric = [(name, kind) for name, kind, _ in layout[2 + n:]]
        if tuple(names) != tuple(name for name, _ in numeric):
            raise ValueError(f'{typename}: fields {[name for name, _ in numeric]}, '
                             f'given {list(names)}')
        self.names = tuple(names)
        self._kinds = tuple(kind for _, kind in numeric)
        self._encoders: dict[tuple[str, ...], tuple[Any, bytes]] = {}
        self._bodies: dict[int, struct.Struct] = {}

    def _body(self, offset: int) -> struct.Struct:
        """The numeric fields' struct when they start at ``offset`` of the message."""
        body = self._bodies.get(offset)
        if body is None:
            pos = offset - 4  # CDR aligns relative to the end of the encapsulation header
            fmt = '<'
            for kind in self._kinds:
                size = struct.calcsize(_STRUCT[kind])
                pad = -pos % size
                fmt += 'x' * pad + _STRUCT[kind]
                pos += pad + size
            body = self._bodies[offset] = struct.Struct(fmt)
        return body

    def _encoder(self, strings: tuple[str, ...]) -> tuple[Any, bytes]:
        raw = b''
        pos = 12
        for text in strings:
            data = text.encode() + b'\x00'
            pad = -(pos - 4) % 4
            raw += b'\x00' * pad + _COUNT.pack(len(data)) + data
            pos += pad + 4 + len(data)
        fmt = f'<2s2xiI{len(raw)}s' + self._body(pos).format[1:]
        packed = struct.Struct(fmt).pack
        self._encoders[strings] = (packed, raw)
        return packed, raw

    def encode(self, sec: int, nanosec: int, strings: tuple[str, ...],
               values: Sequence[Any]) -> bytes:
        """The CDR bytes (with the encapsulation header) of one message.

        Args:
            sec: Header stamp, seconds.
            nanosec: Header stamp, nanoseconds.
            strings: The string fields' values: ``frame_id`` and the type's own.
            values: The numeric fields, in :attr:`names` order.

        """
        entry = self._encoders.get(strings)
        packed, raw = entry if entry is not None else self._encoder(strings)
        return packed(_CDR_LE, sec, nanosec, raw, *values)  # type: ignore[no-any-return]

    def decode(self, data: bytes) -> tuple[int, int, tuple[str, ...], tuple[Any, ...]] | None:
        """``(sec, nanosec, strings, values)`` of one message, None if not little-endian CDR.

        Raises:
            struct.error, UnicodeDecodeError: The bytes are not a message of this type.

        """
        if data[:2] != _CDR_LE:
            return None
        sec, nanosec = _STAMP.unpack_from(data, 4)
        pos = 12
        strings = []
        for _ in self.strings:
            pos += -(pos - 4) % 4
            (length,) = _COUNT.unpack_from(data, pos)
            strings.append(data[pos + 4:pos + 3 + length].decode())
            pos += 4 + length
        return sec, nanosec, tuple(strings), self._body(pos).unpack_from(data, pos)
