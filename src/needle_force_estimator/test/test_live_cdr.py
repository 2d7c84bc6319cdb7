"""The live nodes' CDR readers give what rclpy's deserialisation gives, and refuse the same."""

from __future__ import annotations

import math

import pytest
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Vector3, Wrench, WrenchStamped
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from needle_force_estimator.ros.conversions import JointStateReader, token_sec, wrench_sample

JOINTS = ['rcm_yaw', 'rcm_pitch', 'needle_insertion', 'needle_rotation', 'stylet_insertion']


def joint_state(frame: str, names: list[str], positions: list[float], nanosec: int = 7) -> bytes:
    header = Header(stamp=Time(sec=3, nanosec=nanosec), frame_id=frame)
    return serialize_message(JointState(header=header, name=names, position=positions))


@pytest.mark.parametrize('frame', ['', 'a', 'ab', 'abc', 'base_link'])
def test_joint_state_reader(frame: str) -> None:
    reader = JointStateReader('needle_insertion')
    for i in range(3):  # the first parses the names, the next ones take the cached layout
        token, position = reader.read(joint_state(frame, JOINTS, [0.1, 0.2, 0.3 + i, 0.4, 0.5],
                                                  nanosec=i))
        assert token == (3, i, frame) and position == 0.3 + i
    assert math.isclose(token_sec(token), 3 + 2e-9)
    # another layout on the same stream: parsed again
    assert reader.read(joint_state(frame, ['needle_insertion'], [0.9]))[1] == 0.9
    assert reader.read(joint_state(frame + 'xy', JOINTS[::-1], [1, 2, 3, 4, 5]))[1] == 3.0


def test_joint_state_reader_refusals() -> None:
    reader = JointStateReader('needle_insertion')
    with pytest.raises(ValueError, match='missing from joint_states'):
        reader.read(joint_state('', ['a', 'b'], [1.0, 2.0]))
    with pytest.raises(ValueError, match=r'differ in length \(5 names, 2 positions\)'):
        reader.read(joint_state('', JOINTS, [1.0, 2.0]))
    reader.read(joint_state('', JOINTS, [0.0] * 5))
    with pytest.raises(ValueError, match='differ in length'):  # after a cached layout too
        reader.read(joint_state('', JOINTS, [0.0] * 4))


def test_big_endian_bytes_go_through_rclpy() -> None:
    """Another endianness (another DDS vendor's writer) takes rclpy's path, same answers."""
    import numpy as np
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    types = store.types
    header = types['std_msgs/msg/Header'](stamp=types['builtin_interfaces/msg/Time'](
        sec=3, nanosec=7), frame_id='f')
    msg = types['sensor_msgs/msg/JointState'](header=header, name=['a', 'needle_insertion'],
                                             position=np.array([1.0, 2.0]),
                                             velocity=np.array([]), effort=np.array([]))
    data = bytes(store.serialize_cdr(msg, 'sensor_msgs/msg/JointState', little_endian=False))
    assert data[:2] == b'\x00\x00'
    assert JointStateReader('needle_insertion').read(data) == ((3, 7, 'f'), 2.0)
    with pytest.raises(ValueError, match='missing'):
        JointStateReader('other').read(data)


@pytest.mark.parametrize('frame', ['', 'ft', 'ft_sensor'])
def test_wrench_sample(frame: str) -> None:
    msg = WrenchStamped(header=Header(stamp=Time(sec=5, nanosec=9), frame_id=frame),
                        wrench=Wrench(force=Vector3(x=1.0, y=2.0, z=-3.5),
                                      torque=Vector3(z=7.0)))
    assert wrench_sample(serialize_message(msg)) == ((5, 9, frame), -3.5)
