"""Deterministic, non-trivial sample messages of every needle_msgs type (rclpy classes).

Used by the cross-process test (a child process publishes them) and the CDR cross-check.
Strings of odd lengths and mixed field kinds exercise CDR alignment.
"""

from __future__ import annotations

from typing import Any

from builtin_interfaces.msg import Time
from std_msgs.msg import Header

from needle_msgs.msg import CuttingForce, FrictionEstimate, InsertionTruth, VelocityEstimate

TYPES: dict[str, type] = {
    'needle_msgs/msg/VelocityEstimate': VelocityEstimate,
    'needle_msgs/msg/FrictionEstimate': FrictionEstimate,
    'needle_msgs/msg/CuttingForce': CuttingForce,
    'needle_msgs/msg/InsertionTruth': InsertionTruth,
}


def _header(seq: int, frame: str) -> Header:
    return Header(stamp=Time(sec=1_700_000_000 + seq, nanosec=123_456_789 - seq), frame_id=frame)


def sample(typename: str, seq: int = 0) -> Any:
    """A message of ``typename`` whose every field depends on ``seq``."""
    k = float(seq)
    if typename.endswith('VelocityEstimate'):
        return VelocityEstimate(header=_header(seq, 'base'), joint='needle_insertion',
                                position=0.0123 + k, velocity_fast=-1.5e-3 * (k + 1),
                                velocity_slow=2.5e-3, acceleration=-9.81, reset=seq % 2 == 0)
    if typename.endswith('FrictionEstimate'):
        return FrictionEstimate(header=_header(seq, 'ab'), model='III-B', force=0.321 + k,
                                bristle_state=1.5e-4, contact_length=0.076,
                                normal_load=0.987, relative_velocity=-0.0125)
    if typename.endswith('CuttingForce'):
        return CuttingForce(header=_header(seq, 'ft_sensor'), cutting_force=0.91 + k,
                            interaction_force=1.2, inertial_force=-0.004,
                            friction_force=0.29, phase=CuttingForce.PHASE_CUTTING,
                            tip_depth=0.0452, max_depth=0.0453, puncture_detected=True,
                            puncture_count=2 + seq, entry_position=0.0123,
                            estimate_age=0.0005, estimate_stale=False)
    if typename.endswith('InsertionTruth'):
        return InsertionTruth(header=_header(seq, 'tissue_frame'), tip_depth=-0.001 + k,
                              needle_velocity=0.0254, needle_acceleration=0.5,
                              tissue_velocity=0.001, relative_velocity=0.0244,
                              contact_length=0.05, friction_force=0.3, cutting_force=0.9,
                              puncture_force=0.0, interaction_force=1.2, inertial_force=0.022,
                              phase=CuttingForce.PHASE_CUTTING,
                              max_depth=0.05, layer=1, saturated=seq % 3 == 0)
    raise KeyError(typename)


def fields(msg: Any) -> dict[str, Any]:
    """Plain nested dict of a message's fields, for comparisons."""
    out: dict[str, Any] = {}
    for name in msg.get_fields_and_field_types():
        value = getattr(msg, name)
        out[name] = fields(value) if hasattr(value, 'get_fields_and_field_types') else value
    return out
