"""One fixed-layout CDR codec for the fast paths, its layouts derived from the message definitions.

Once its strings and sequence lengths are fixed a message has a fixed layout, so a whole column
of messages is one ``(n, size)`` byte array filled field by field with numpy (`encode_columns`).
The layout follows CDR's rules (little endian, alignment relative to the end of the 4-byte
encapsulation header). `derive` reads it off the type's definition (the ``ros2msg`` text
`definitions.message_definition` embeds, parsed by rosbags into the typestore's field
definitions), given the constant strings and the sequence lengths; nobody copies a layout by
hand.

A layout is a sequence of ``(name, kind, extra)`` after the encapsulation header. Kinds:
``'i1' 'u1' 'b1' 'i2' 'u2' 'i4' 'u4' 'f4' 'i8' 'u8' 'f8'`` a numeric column ``name``; ``'str'``
the constant string ``extra``; ``'strseq'`` a constant sequence of strings ``extra``;
``'f8seq'`` ``extra`` doubles from columns ``name[0]`` ... ``name[extra-1]``; ``'emptyseq'`` an
empty sequence. Names are the field paths, with ``header.`` dropped (``stamp.sec``,
``frame_id``) and the stamp field (``header.stamp``, or ``clock`` for a Clock) named ``stamp``.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt
from rosbags.interfaces import Nodetype
from rosbags.typesys import get_types_from_msg

from .definitions import full_typename, message_definition
from .errors import BagError

Layout = Sequence[tuple[str, str, Any]]
_SIZE = {'i1': 1, 'u1': 1, 'b1': 1, 'i2': 2, 'u2': 2, 'i4': 4, 'u4': 4, 'f4': 4, 'i8': 8,
         'u8': 8, 'f8': 8}
_DTYPE = {'i1': 'i1', 'u1': 'u1', 'b1': 'u1', 'i2': '<i2', 'u2': '<u2', 'i4': '<i4',
          'u4': '<u4', 'f4': '<f4', 'i8': '<i8', 'u8': '<u8', 'f8': '<f8'}
_KIND = {'int8': 'i1', 'uint8': 'u1', 'byte': 'u1', 'char': 'u1', 'bool': 'b1', 'int16': 'i2',
         'uint16': 'u2', 'int32': 'i4', 'uint32': 'u4', 'float32': 'f4', 'int64': 'i8',
         'uint64': 'u8', 'float64': 'f8'}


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



@functools.cache
def _fields(typename: str) -> dict[str, Any]:
    """The type's field definitions and its dependencies', from its ros2msg definition."""
    full = full_typename(typename)
    # without its comment lines (a whole line, so no constant's value can lose a '#'): the same
    # types, parsed in a quarter of the time (rosbags' parser takes ~3 ms for a commented type,
    # a fresh process_bag parses three)
    text = '\n'.join(line for line in message_definition(full).splitlines()
                     if line.strip() and not line.lstrip().startswith('#'))
    types = get_types_from_msg(text, full)
    return {key: value[1] for key, value in types.items()}


def derive(typename: str, *, strings: Mapping[str, Any] | None = None,
           counts: Mapping[str, int] | None = None, stamp: str = 'header.stamp'
           ) -> list[tuple[str, str, Any]]:
    """The fixed layout of a type, read off its definition.

    Args:
        typename: Message type, ``pkg/msg/Type``.
        strings: Layout name -> the constant value of each string (a tuple for a string
            sequence), e.g. ``{'frame_id': 'ft_sensor', 'joint': 'needle_insertion'}``.
        counts: Layout name -> the constant length of each float64 sequence (0: empty; other
            sequences must be empty).
        stamp: Field path of the time filled from the stamps (``clock`` for a Clock).

    Raises:
        BagError: Unknown type, a string or length not given, a field this codec has no
            fixed layout for.

    """
    strings = dict(strings or {})
    counts = dict(counts or {})
    fields = _fields(typename)
    out: list[tuple[str, str, Any]] = []

    def name_of(path: str) -> str:
        if path == stamp or path.startswith(stamp + '.'):
            path = 'stamp' + path[len(stamp):]
        return path[len('header.'):] if path.startswith('header.') else path

    def walk(type_: str, prefix: str) -> None:
        if type_ not in fields:
            raise BagError(f'no definition for {type_}')
        for field, (node, args) in fields[type_]:
            path = prefix + field
            name = name_of(path)
            if node == Nodetype.NAME:
                walk(args, path + '.')
            elif node == Nodetype.BASE:
                if args[0] == 'string':
                    if name not in strings:
                        raise BagError(f'{typename}: no constant value for string {name}')
                    out.append((name, 'str', strings[name]))
                elif args[0] in _KIND:
                    out.append((name, _KIND[args[0]], None))
                else:
                    raise BagError(f'{typename}.{name}: no fixed layout for {args[0]}')
            elif node == Nodetype.SEQUENCE:
                (sub, subargs), _ = args
                if sub == Nodetype.BASE and subargs[0] == 'string' and name in strings:
                    out.append((name, 'strseq', tuple(strings[name])))
                elif counts.get(name, 0) == 0:
                    out.append((name, 'emptyseq', None))
                elif sub == Nodetype.BASE and subargs[0] == 'float64':
                    out.append((name, 'f8seq', int(counts[name])))
                else:
                    raise BagError(f'{typename}.{name}: no fixed layout for this sequence')
            else:
                raise BagError(f'{typename}.{name}: no fixed layout for arrays')

    walk(full_typename(typename), '')
    return out
