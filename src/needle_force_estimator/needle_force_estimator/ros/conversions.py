"""The only place that touches message fields: ROS messages <-> the cores' plain values.

Two forms: message objects (``velocity_msg`` ...), and the CDR bytes the live nodes take and
publish (:class:`JointStateReader`, :func:`wrench_sample`, :data:`VELOCITY` ...): rclpy's
conversion of a message object costs more than the estimators' work per sample. A sample's
*token* is its header as ``(sec, nanosec, frame_id)``: the estimates go out with it.
"""

from __future__ import annotations

import math
import struct
from typing import Any

from builtin_interfaces.msg import Time
from geometry_msgs.msg import WrenchStamped
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from needle_msgs.msg import CuttingForce, FrictionEstimate, VelocityEstimate
from needle_msgs.msg import TissueEstimate as TissueEstimateMsg

from ..codec.estimate_cdr import MessageCodec
from ..core.cutting_config import CuttingOutput
from ..core.friction_config import FrictionOutput
from ..core.observer_config import ObserverOutput
from ..core.tissue_bank import TissueEstimate

#: A sample's header: ``(sec, nanosec, frame_id)``.
Token = tuple[int, int, str]


def stamp_to_sec(stamp: Time) -> float:
    """A ``builtin_interfaces/Time`` as float seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


def stamp_to_ns(stamp: Time) -> int:
    """A ``builtin_interfaces/Time`` as integer nanoseconds."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def ns_to_stamp(ns: int) -> Time:
    """Integer nanoseconds as ``builtin_interfaces/Time``."""
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


class JointIndex:
    """Finds a named joint in ``sensor_msgs/JointState`` messages, caching the name layout."""

    def __init__(self, joint: str) -> None:
        self.joint = joint
        self._names: list[str] | None = None
        self._index = -1

    def position(self, names: list[str], positions: object) -> float | None:
        """The joint's position, or None when the message lacks the joint or is malformed.

        A message whose ``name`` and ``position`` arrays differ in length is refused as a
        whole: which name goes with which position is not known (see :meth:`problem`).
        """
        if len(names) != len(positions):  # type: ignore[arg-type]
            return None
        if names != self._names:
            self._names = list(names)
            self._index = names.index(self.joint) if self.joint in names else -1
        index = self._index
        if index < 0:
            return None
        return float(positions[index])  # type: ignore[index]

    def problem(self, names: list[str], positions: object) -> str:
        """Why :meth:`position` refused a message (the drop reason nodes count)."""
        if len(names) != len(positions):  # type: ignore[arg-type]
            return (f'joint_states name and position arrays differ in length ({len(names)} '
                    f'names, {len(positions)} positions)')  # type: ignore[arg-type]
        return f'joint {self.joint!r} missing from joint_states'


def velocity_msg(header: Header, joint: str, out: ObserverOutput) -> VelocityEstimate:
    """A ``VelocityEstimate`` with the input's header."""
    return VelocityEstimate(header=header, joint=joint, position=out.position,
                            velocity_fast=out.velocity_fast, velocity_slow=out.velocity_slow,
                            acceleration=out.acceleration, reset=bool(out.reset))


def friction_msg(header: Header, model: str, out: FrictionOutput) -> FrictionEstimate:
    """A ``FrictionEstimate`` with the velocity sample's header."""
    return FrictionEstimate(header=header, model=model, force=out.force,
                            bristle_state=out.bristle_state, contact_length=out.contact_length,
                            normal_load=out.normal_load,
                            relative_velocity=out.relative_velocity, force_std=out.force_std,
                            friction_torque=out.friction_torque,
                            spin_velocity=out.spin_velocity)


def tissue_msg(token: Token, estimate: TissueEstimate) -> TissueEstimateMsg:
    """A ``TissueEstimate`` stamped with the wrench sample's token."""
    return TissueEstimateMsg(
        header=Header(stamp=Time(sec=token[0], nanosec=token[1]), frame_id=token[2]),
        hypothesis=estimate.hypothesis, stiffness=estimate.stiffness, damping=estimate.damping,
        engagement=estimate.engagement, weight=estimate.weight,
        effective_samples=estimate.effective_samples, noise=estimate.noise,
        hypotheses=estimate.hypotheses)


def cutting_msg(header: Header, out: CuttingOutput, entry_position: float | None) -> CuttingForce:
    """A ``CuttingForce`` with the wrench sample's header (entry: NaN until detected)."""
    return CuttingForce(header=header, cutting_force=out.cutting_force,
                        interaction_force=out.interaction_force,
                        inertial_force=out.inertial_force, friction_force=out.friction_force,
                        phase=int(out.phase), tip_depth=out.tip_depth, max_depth=out.max_depth,
                        puncture_detected=bool(out.puncture_detected),
                        puncture_count=int(out.puncture_count),
                        entry_position=math.nan if entry_position is None else entry_position,
                        estimate_age=out.estimate_age, estimate_stale=bool(out.estimate_stale),
                        friction_force_std=out.friction_force_std,
                        cutting_force_std=out.cutting_force_std)


# --------------------------------------------------------------------------- CDR bytes

#: The estimate messages' numeric fields, in definition order (checked by MessageCodec).
VELOCITY = MessageCodec('needle_msgs/msg/VelocityEstimate', (
    'position', 'velocity_fast', 'velocity_slow', 'acceleration', 'reset'))
FRICTION = MessageCodec('needle_msgs/msg/FrictionEstimate', (
    'force', 'bristle_state', 'contact_length', 'normal_load', 'relative_velocity',
    'force_std', 'friction_torque', 'spin_velocity'))
CUTTING = MessageCodec('needle_msgs/msg/CuttingForce', (
    'cutting_force', 'interaction_force', 'inertial_force', 'friction_force', 'phase',
    'tip_depth', 'max_depth', 'puncture_detected', 'puncture_count', 'entry_position',
    'estimate_age', 'estimate_stale', 'friction_force_std', 'cutting_force_std'))

_CDR_LE = b'\x00\x01'
_HEADER = struct.Struct('<iII')  # stamp sec, nanosec, frame_id length
_U32 = struct.Struct('<I')
_F64 = struct.Struct('<d')


def token_sec(token: Token) -> float:
    """A token's stamp as float seconds (as :func:`stamp_to_sec`)."""
    return token[0] + token[1] * 1e-9


def _header(data: bytes) -> tuple[int, int, str, int]:
    """Stamp, frame id and the offset after the header of little-endian CDR ``data``."""
    sec, nanosec, length = _HEADER.unpack_from(data, 4)
    return sec, nanosec, data[16:15 + length].decode(), 16 + length


def _header_token(header: Header) -> Token:
    return header.stamp.sec, header.stamp.nanosec, header.frame_id


class JointStateReader:
    """One joint's position out of ``sensor_msgs/JointState`` CDR bytes.

    The names section is compared as bytes with the previous message's, so a stream whose
    joint layout does not change costs one comparison and one read per sample. Bytes that are
    not little-endian CDR go through rclpy's deserialisation and :class:`JointIndex`.

    Args:
        joint: The joint name.

    """

    def __init__(self, joint: str) -> None:
        """Nothing seen yet."""
        self.joint = joint
        self.index = JointIndex(joint)
        self._names_at = -1
        self._names = b''
        self._position_at = -1

    def read(self, data: bytes) -> tuple[Token, float]:
        """The sample's token and the joint's position.

        Raises:
            ValueError: The message lacks the joint or its arrays differ in length (the text
                is the drop reason).

        """
        if data[:2] != _CDR_LE:
            return self._read_message(deserialize_message(data, JointState))
        sec, nanosec, frame, pos = _header(data)
        pos += -pos % 4
        if pos == self._names_at and data.startswith(self._names, pos):
            return (sec, nanosec, frame), _F64.unpack_from(data, self._position_at)[0]
        (count,) = _U32.unpack_from(data, pos)
        names = []
        end = pos + 4
        for _ in range(count):
            end += -end % 4
            (length,) = _U32.unpack_from(data, end)
            names.append(data[end + 4:end + 3 + length].decode())
            end += 4 + length
        end += -end % 4
        (positions,) = _U32.unpack_from(data, end)
        first = end + 4 + (-(end + 4 - 4) % 8)
        if positions != count or self.joint not in names:
            msg = deserialize_message(data, JointState)
            raise ValueError(self.index.problem(msg.name, msg.position))
        self._names_at, self._names = pos, data[pos:end + 4]
        self._position_at = first + 8 * names.index(self.joint)
        return (sec, nanosec, frame), _F64.unpack_from(data, self._position_at)[0]

    def _read_message(self, msg: JointState) -> tuple[Token, float]:
        position = self.index.position(msg.name, msg.position)
        if position is None:
            raise ValueError(self.index.problem(msg.name, msg.position))
        return _header_token(msg.header), position


def joint_position_or_nan(reader: JointStateReader, data: bytes) -> float:
    """The reader's joint position in ``sensor_msgs/JointState`` CDR bytes; NaN if absent.

    (The rotation joint of a spinning needle: a message without it is no spin, not a drop.)
    """
    try:
        return reader.read(data)[1]
    except ValueError:
        return math.nan


def wrench_sample(data: bytes) -> tuple[Token, float]:
    """Token and ``force.z`` of ``geometry_msgs/WrenchStamped`` CDR bytes."""
    if data[:2] != _CDR_LE:
        msg = deserialize_message(data, WrenchStamped)
        return _header_token(msg.header), msg.wrench.force.z
    sec, nanosec, frame, pos = _header(data)
    pos += -(pos - 4) % 8
    return (sec, nanosec, frame), _F64.unpack_from(data, pos + 16)[0]


def estimate_sample(codec: MessageCodec, data: bytes,
                    msg_type: Any) -> tuple[Token, tuple[Any, ...]]:
    """Token and numeric fields (``codec.names`` order) of an estimate message's CDR bytes."""
    decoded = codec.decode(data)
    if decoded is None:
        msg = deserialize_message(data, msg_type)
        return _header_token(msg.header), tuple(getattr(msg, name) for name in codec.names)
    sec, nanosec, strings, values = decoded
    return (sec, nanosec, strings[0]), values


def velocity_cdr(token: Token, joint: str, out: ObserverOutput) -> bytes:
    """:func:`velocity_msg` as CDR bytes."""
    return VELOCITY.encode(token[0], token[1], (token[2], joint), (
        out.position, out.velocity_fast, out.velocity_slow, out.acceleration, out.reset))


def friction_cdr(token: Token, model: str, out: FrictionOutput) -> bytes:
    """:func:`friction_msg` as CDR bytes."""
    return FRICTION.encode(token[0], token[1], (token[2], model), (
        out.force, out.bristle_state, out.contact_length, out.normal_load,
        out.relative_velocity, out.force_std, out.friction_torque, out.spin_velocity))


def cutting_cdr(token: Token, out: CuttingOutput, entry_position: float | None) -> bytes:
    """:func:`cutting_msg` as CDR bytes."""
    return CUTTING.encode(token[0], token[1], (token[2],), (
        out.cutting_force, out.interaction_force, out.inertial_force, out.friction_force,
        int(out.phase), out.tip_depth, out.max_depth, out.puncture_detected,
        int(out.puncture_count), math.nan if entry_position is None else entry_position,
        out.estimate_age, out.estimate_stale, out.friction_force_std, out.cutting_force_std))
