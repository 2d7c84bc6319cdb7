"""The only place that touches message fields: ROS messages <-> the cores' plain values."""

from __future__ import annotations

import math

from builtin_interfaces.msg import Time
from std_msgs.msg import Header

from needle_msgs.msg import CuttingForce, FrictionEstimate, VelocityEstimate

from .cutting import CuttingOutput
from .friction import FrictionOutput
from .observer import ObserverOutput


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
                            relative_velocity=out.relative_velocity)


def cutting_msg(header: Header, out: CuttingOutput, entry_position: float | None) -> CuttingForce:
    """A ``CuttingForce`` with the wrench sample's header (entry: NaN until detected)."""
    return CuttingForce(header=header, cutting_force=out.cutting_force,
                        interaction_force=out.interaction_force,
                        inertial_force=out.inertial_force, friction_force=out.friction_force,
                        phase=int(out.phase), tip_depth=out.tip_depth, max_depth=out.max_depth,
                        puncture_detected=bool(out.puncture_detected),
                        puncture_count=int(out.puncture_count),
                        entry_position=math.nan if entry_position is None else entry_position,
                        estimate_age=out.estimate_age, estimate_stale=bool(out.estimate_stale))
