"""Message classes and QoS profiles between the ROS graph and bag metadata (rclpy side)."""

from __future__ import annotations

import importlib
from typing import Any

from rclpy.duration import Duration
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)


def message_class(typename: str) -> type | None:
    """The Python class of ``pkg/msg/Type`` (or ``pkg/Type``), or None if not importable."""
    parts = typename.split('/')
    if len(parts) == 2:
        parts = [parts[0], 'msg', parts[1]]
    if len(parts) != 3:
        return None
    try:
        module = importlib.import_module(f'{parts[0]}.{parts[1]}')
    except ImportError:
        return None
    return getattr(module, parts[2], None)


def _duration_dict(duration: Duration) -> dict[str, int]:
    ns = duration.nanoseconds
    return {'sec': ns // 1_000_000_000, 'nsec': ns % 1_000_000_000}


def qos_to_dict(qos: QoSProfile) -> dict[str, Any]:
    """A QoS profile as rosbag2's metadata (version 9) represents offered profiles."""
    return {
        'history': qos.history.name.lower(), 'depth': qos.depth,
        'reliability': qos.reliability.name.lower(), 'durability': qos.durability.name.lower(),
        'deadline': _duration_dict(qos.deadline), 'lifespan': _duration_dict(qos.lifespan),
        'liveliness': qos.liveliness.name.lower(),
        'liveliness_lease_duration': _duration_dict(qos.liveliness_lease_duration),
        'avoid_ros_namespace_conventions': qos.avoid_ros_namespace_conventions,
    }


def _policy(enum: Any, value: Any, default: Any) -> Any:
    if isinstance(value, int):
        try:
            return enum(value)
        except ValueError:
            return default
    name = str(value or '').upper()
    return enum[name] if name in enum.__members__ else default


def qos_from_dict(profile: dict[str, Any], *, depth: int | None = None) -> QoSProfile:
    """A publisher QoS from a recorded profile (unknown or 'system_default' -> ROS defaults)."""
    history = _policy(HistoryPolicy, profile.get('history'), HistoryPolicy.KEEP_LAST)
    if history not in (HistoryPolicy.KEEP_LAST, HistoryPolicy.KEEP_ALL):
        history = HistoryPolicy.KEEP_LAST
    reliability = _policy(ReliabilityPolicy, profile.get('reliability'),
                          ReliabilityPolicy.RELIABLE)
    if reliability not in (ReliabilityPolicy.RELIABLE, ReliabilityPolicy.BEST_EFFORT):
        reliability = ReliabilityPolicy.RELIABLE
    durability = _policy(DurabilityPolicy, profile.get('durability'), DurabilityPolicy.VOLATILE)
    if durability not in (DurabilityPolicy.VOLATILE, DurabilityPolicy.TRANSIENT_LOCAL):
        durability = DurabilityPolicy.VOLATILE
    liveliness = _policy(LivelinessPolicy, profile.get('liveliness'),
                         LivelinessPolicy.SYSTEM_DEFAULT)
    recorded_depth = int(profile.get('depth') or 0)
    return QoSProfile(history=history, depth=depth or max(recorded_depth, 10),
                      reliability=reliability, durability=durability, liveliness=liveliness)


def recording_qos(offered: list[QoSProfile], depth: int = 1000) -> QoSProfile:
    """A subscription QoS that matches every offered profile and keeps as much as it can.

    Reliable when every publisher offers reliable (else best effort, which matches both);
    transient local when every publisher offers it (late joiners get the latched samples).
    """
    reliable = bool(offered) and all(q.reliability == ReliabilityPolicy.RELIABLE
                                     for q in offered)
    latched = bool(offered) and all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL
                                    for q in offered)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)
