"""Foundation: needle_msgs cross the middleware between processes, and their CDR is portable."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from msg_samples import TYPES, fields, sample
from ros_harness import ROOT, RosContext, wait_for_messages

MSG_DIR = ROOT / 'src' / 'needle_msgs' / 'msg'


def test_every_type_crosses_processes(ros: RosContext) -> None:
    """A child process publishes each type; this process receives each with its field values."""
    child = subprocess.Popen([sys.executable, str(Path(__file__).with_name('publish_samples.py')),
                              '60'], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                             start_new_session=True)
    try:
        node = ros.node('cross_process_listener')
        for typename, cls in TYPES.items():
            topic = 'samples/' + typename.rsplit('/', 1)[1]
            msgs = wait_for_messages(ros, topic, cls, 5, timeout=30.0, node=node)
            assert len(msgs) >= 5, f'{typename}: received {len(msgs)} of 5 messages'
            seqs = {m.header.stamp.sec - 1_700_000_000 for m in msgs}
            for msg in msgs:
                seq = msg.header.stamp.sec - 1_700_000_000
                assert fields(msg) == fields(sample(typename, seq)), typename
            assert len(seqs) > 1, 'the same message every time: not a live stream'
    finally:
        child.terminate()
        child.wait(timeout=10)


def _rosbags_store():
    store = get_typestore(Stores.ROS2_JAZZY)
    defs = {}
    for path in sorted(MSG_DIR.glob('*.msg')):
        defs.update(get_types_from_msg(path.read_text(), f'needle_msgs/msg/{path.stem}'))
    store.register(defs)
    return store


def _to_rosbags(store, typename: str, msg):
    cls = store.types[typename]
    kwargs = {}
    for name, value in fields(msg).items():
        if isinstance(value, dict):  # only std_msgs/Header is nested here
            stamp = store.types['builtin_interfaces/msg/Time'](**value['stamp'])
            value = store.types['std_msgs/msg/Header'](stamp=stamp, frame_id=value['frame_id'])
        kwargs[name] = value
    return cls(**kwargs)


_SIZES = {'double': 8, 'int32': 4, 'uint32': 4, 'uint8': 1, 'boolean': 1}


def _padding_offsets(msg) -> set[int]:
    """Byte offsets (in the serialized buffer) that CDR alignment padding occupies."""
    pad: set[int] = set()
    pos = 0  # relative to the end of the 4-byte encapsulation header

    def align(n: int) -> None:
        nonlocal pos
        while pos % n:
            pad.add(pos + 4)
            pos += 1

    def walk(m) -> None:
        nonlocal pos
        for name, kind in m.get_fields_and_field_types().items():
            value = getattr(m, name)
            if kind == 'string':
                align(4)
                pos += 4 + len(value.encode()) + 1
            elif kind in _SIZES:
                align(_SIZES[kind])
                pos += _SIZES[kind]
            else:
                walk(value)

    walk(msg)
    return pad


@pytest.mark.parametrize('typename', sorted(TYPES))
@pytest.mark.parametrize('seq', [0, 1, 4])
def test_cdr_bytes_match_rosbags(typename: str, seq: int) -> None:
    """rclpy CDR equals what rosbags makes from the .msg text alone (bags decode elsewhere)."""
    store = _rosbags_store()
    msg = sample(typename, seq)
    rclpy_bytes = bytes(serialize_message(msg))
    rosbags_bytes = bytes(store.serialize_cdr(_to_rosbags(store, typename, msg), typename))
    assert len(rclpy_bytes) == len(rosbags_bytes)
    # Fast CDR leaves alignment padding uninitialised; rosbags writes zeros. Every other byte of
    # the encapsulation header and the payload must be equal.
    padding = _padding_offsets(msg)
    assert all(rosbags_bytes[i] == 0 for i in padding)
    differing = [i for i, (a, b) in enumerate(zip(rclpy_bytes, rosbags_bytes, strict=True))
                 if a != b]
    assert set(differing) <= padding, f'bytes differ outside padding at {differing}'
    assert len(padding) > 0 or not differing
    back = store.deserialize_cdr(rclpy_bytes, typename)
    assert back.header.frame_id == msg.header.frame_id
    assert fields(deserialize_message(rosbags_bytes, TYPES[typename])) == fields(msg)


def test_cutting_phase_constants() -> None:
    """The phase constants are the contract's."""
    from needle_msgs.msg import CuttingForce
    assert [CuttingForce.PHASE_OUTSIDE, CuttingForce.PHASE_DEFORMING, CuttingForce.PHASE_CUTTING,
            CuttingForce.PHASE_SLIDING, CuttingForce.PHASE_RETRACTING,
            CuttingForce.PHASE_STOPPED] == [0, 1, 2, 3, 4, 5]
