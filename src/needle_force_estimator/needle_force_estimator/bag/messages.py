"""Building and serializing messages offline (no rclpy)."""

from __future__ import annotations

import struct
from collections.abc import Mapping
from typing import Any

import numpy as np
from rosbags.interfaces import Nodetype
from rosbags.serde import SerdeError
from rosbags.typesys.store import Typestore

from .definitions import NEEDLE_PACKAGE, full_typename, typestore
from .errors import BagError

_DTYPES = {
    'bool': np.bool_, 'byte': np.uint8, 'char': np.uint8, 'int8': np.int8, 'uint8': np.uint8,
    'int16': np.int16, 'uint16': np.uint16, 'int32': np.int32, 'uint32': np.uint32,
    'int64': np.int64, 'uint64': np.uint64, 'float32': np.float32, 'float64': np.float64,
}


def _base_default(base: str) -> Any:
    if base in ('string', 'wstring'):
        return ''
    if base == 'bool':
        return False
    if base in ('float32', 'float64'):
        return 0.0
    return 0


def _field_value(desc: Any, value: Any, store: Typestore, where: str) -> Any:
    """Convert a plain value (or None for the default) to what rosbags serializes."""
    kind, args = desc
    if kind == Nodetype.BASE:
        base = args[0]
        if value is None:
            return _base_default(base)
        if base in ('string', 'wstring'):
            return str(value)
        if base == 'bool':
            return bool(value)
        return float(value) if base.startswith('float') else int(value)
    if kind == Nodetype.NAME:
        return _build(args, value, store, where)
    (subkind, subargs), count = args
    if subkind == Nodetype.BASE and subargs[0] in _DTYPES:
        dtype = _DTYPES[subargs[0]]
        if value is None:
            value = np.zeros(count if kind == Nodetype.ARRAY else 0, dtype=dtype)
        arr = np.asarray(value, dtype=dtype).reshape(-1)
        if kind == Nodetype.ARRAY and arr.size != count:
            raise BagError(f'{where}: expected {count} elements, got {arr.size}')
        return arr
    items = list(value) if value is not None else []
    if kind == Nodetype.ARRAY and value is None:
        items = [None] * count
    if kind == Nodetype.ARRAY and len(items) != count:
        raise BagError(f'{where}: expected {count} elements, got {len(items)}')
    return [_field_value((subkind, subargs), item, store, where) for item in items]


def _build(typename: str, value: Any, store: Typestore, where: str) -> Any:
    cls = store.types[typename]
    if value is not None and not isinstance(value, Mapping):
        if getattr(value, '__msgtype__', None) == typename:
            return value
        raise BagError(f'{where}: expected a {typename} or a dict, got {type(value).__name__}')
    values = dict(value or {})
    fields = store.fielddefs[typename][1]
    names = {name for name, _ in fields}
    if unknown := sorted(set(values) - names):
        raise BagError(f'{where}: {typename} has no field(s) {", ".join(unknown)}')
    kwargs = {
        name: _field_value(desc, values.get(name), store, f'{where}.{name}')
        for name, desc in fields
    }
    return cls(**kwargs)


def make_message(typename: str, values: Mapping[str, Any] | None = None, /, **fields: Any) -> Any:
    """Build a message object from plain values; missing fields get their zero defaults.

    Nested messages may be given as dicts, arrays as lists or numpy arrays.

    Args:
        typename: Message type, ``pkg/msg/Type``.
        values: Field values as a mapping (optional).
        **fields: More field values.

    Returns:
        A rosbags message object that `serialize` accepts.

    Raises:
        BagError: Unknown type or field, wrong array length.

    """
    store = typestore()
    full = full_typename(typename)
    if full not in store.types:
        raise BagError(f'unknown message type {full!r}')
    return _build(full, {**(values or {}), **fields}, store, full)


def make_header(stamp_ns: int, frame_id: str = '') -> Any:
    """Build a ``std_msgs/msg/Header`` from a stamp in integer nanoseconds."""
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    return make_message(
        'std_msgs/msg/Header', stamp={'sec': sec, 'nanosec': nanosec}, frame_id=frame_id
    )


def needle_message(name: str, *, stamp_ns: int, frame_id: str = '', **fields: Any) -> Any:
    """Build a needle_msgs message (e.g. ``'CuttingForce'``) with its header stamped.

    Args:
        name: Type name inside needle_msgs (``'CuttingForce'``) or full ``needle_msgs/msg/X``.
        stamp_ns: Header stamp [ns].
        frame_id: Header frame id.
        **fields: Field values in SI units.

    Returns:
        The message object.

    """
    typename = name if '/' in name else f'{NEEDLE_PACKAGE}/msg/{name}'
    return make_message(typename, header=make_header(stamp_ns, frame_id), **fields)


def serialize(message: Any, typename: str, *, little_endian: bool = True) -> bytes:
    """Serialize a message object or a dict of plain values to CDR through the typestore.

    Args:
        message: Message object, or a mapping of field values (see `make_message`).
        typename: Message type, ``pkg/msg/Type``.
        little_endian: CDR byte order.

    Returns:
        CDR bytes with the 4-byte encapsulation header.

    Raises:
        BagError: Unknown type or a value that does not fit it.

    """
    full = full_typename(typename)
    if isinstance(message, Mapping):
        message = make_message(full, message)
    try:
        return bytes(typestore().serialize_cdr(message, full, little_endian=little_endian))
    except (KeyError, SerdeError, struct.error, AttributeError, TypeError, ValueError) as exc:
        raise BagError(f'cannot serialize {full}: {exc}') from None
