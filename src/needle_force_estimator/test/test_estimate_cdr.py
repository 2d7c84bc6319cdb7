"""The vectorised estimate encoder equals the reference serializer (rosbags) byte for byte."""

from __future__ import annotations

import numpy as np
import pytest

from needle_force_estimator import bagio
from needle_force_estimator.estimate_cdr import ESTIMATE_TYPES, encode, fields

STRINGS = {'frame_id': 'ft_sensor', 'joint': 'needle_insertion', 'model': 'III-B'}


@pytest.mark.parametrize('typename', ESTIMATE_TYPES)
@pytest.mark.parametrize('frame', ['', 'ab', 'ft_sensor'])
def test_encode_equals_serialize(typename: str, frame: str) -> None:
    rng = np.random.default_rng(3)
    n = 7
    columns = {}
    for name, kind in fields(typename):
        if kind == 'f8':
            columns[name] = rng.normal(size=n) * 10.0 ** rng.integers(-6, 3, size=n)
        elif kind == 'b1':
            columns[name] = rng.integers(0, 2, size=n).astype(bool)
        elif kind == 'u1':
            columns[name] = rng.integers(0, 6, size=n)
        elif kind == 'u4':
            columns[name] = rng.integers(0, 2**31, size=n)
    stamps = rng.integers(0, 2**40, size=n)
    strings = dict(STRINGS, frame_id=frame)
    encoded = encode(typename, columns, stamps, strings)
    for i in range(n):
        values = {name: (strings[name] if kind == 'str' else
                         bool(columns[name][i]) if kind == 'b1' else
                         int(columns[name][i]) if kind in ('u1', 'u4') else
                         float(columns[name][i]))
                  for name, kind in fields(typename)}
        message = bagio.make_message(typename, values,
                                     header=bagio.make_header(int(stamps[i]), frame))
        assert encoded[i] == bytes(bagio.serialize(message, typename)), (typename, i)
