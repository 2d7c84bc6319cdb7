"""The vectorised estimate encoder equals the reference serializer (rosbags) byte for byte."""

from __future__ import annotations

import numpy as np
import pytest

from needle_force_estimator.bag import make_header, make_message, serialize
from needle_force_estimator.codec.estimate_cdr import ESTIMATE_TYPES, encode, fields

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
        message = make_message(typename, values,
                                     header=make_header(int(stamps[i]), frame))
        assert encoded[i] == bytes(serialize(message, typename)), (typename, i)


@pytest.mark.parametrize('typename', ESTIMATE_TYPES)
@pytest.mark.parametrize('frame', ['', 'ab', 'ft_sensor'])
def test_live_codec_equals_serialize(typename: str, frame: str) -> None:
    """The live nodes' per-message codec: the reference bytes, and back."""
    from needle_force_estimator.ros.conversions import CUTTING, FRICTION, VELOCITY
    codec = {c.typename: c for c in (VELOCITY, FRICTION, CUTTING)}[typename]
    strings = dict(STRINGS, frame_id=frame)
    sample = {'f8': -0.1234e-3, 'b1': True, 'u1': 3, 'u4': 2**31 + 5}
    values = {name: strings[name] if kind == 'str' else sample[kind]
              for name, kind in fields(typename)}
    message = make_message(typename, values,
                                 header=make_header(12 * 10**9 + 345, frame))
    reference = bytes(serialize(message, typename))
    texts = tuple(strings[name] for name in codec.strings)
    numbers = tuple(values[name] for name in codec.names)
    assert codec.encode(12, 345, texts, numbers) == reference
    assert codec.decode(reference) == (12, 345, texts, numbers)
    assert codec.decode(b'\x00\x00' + reference[2:]) is None  # big endian: not this path


def test_live_codec_refuses_other_field_orders() -> None:
    from needle_force_estimator.codec.estimate_cdr import MessageCodec
    with pytest.raises(ValueError, match='fields'):
        MessageCodec('needle_msgs/msg/VelocityEstimate', ('velocity_fast', 'position'))


@pytest.mark.parametrize('typename', [*ESTIMATE_TYPES, 'sensor_msgs/msg/JointState',
                                      'needle_msgs/msg/InsertionTruth'])
def test_definitions_parse_the_same_without_their_comment_lines(typename: str) -> None:
    from rosbags.typesys.msg import get_types_from_msg

    from needle_force_estimator.bag import cdr
    from needle_force_estimator.bag.definitions import message_definition
    text = message_definition(typename)
    assert '#' in text  # the definitions are commented: the stripping has work to do
    full = {key: value[1] for key, value in get_types_from_msg(text, typename).items()}
    assert cdr._fields(typename) == full
