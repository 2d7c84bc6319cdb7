"""Vectorised CDR encoding of the estimate messages for the offline tools.

``process_bag`` writes a velocity, a friction and (at the wrench rate) a cutting message per joint
sample; encoding them one by one through a generic serializer would cost more than computing
them. Their layouts come from `bag.cdr.derive` (the message definitions), given the constant
strings; the tests check the bytes against the reference serializer (rosbags).
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from typing import Any

import numpy as np
import numpy.typing as npt

from .bag.cdr import Layout, compile_layout, derive, encode_columns, header, rows

__all__ = ['ESTIMATE_TYPES', 'Layout', 'compile_layout', 'encode', 'encode_array',
           'encode_columns', 'fields', 'header', 'rows']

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
