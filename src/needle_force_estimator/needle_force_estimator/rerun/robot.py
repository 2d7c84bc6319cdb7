"""The 5-DOF needle robot drawn in the Rerun 3D view, posed by the robot's shared geometry.

The pose (needle axis, tip, hub) comes from `needle_common.robot_geometry.needle_axis`, the
geometry the simulator reads too (the estimator does not import the simulator). The links around
it are a
schematic of the double-parallelogram RCM mechanism (001 Fig. 1), not measured dimensions:

* a fixed base on the yaw axis (world z through the RCM) and the yaw link;
* two parallelograms in the yawed plane whose cranks stay parallel to the needle: the first
  between the pivots ``P0 = rcm + 2 b v`` and ``P1 = rcm + b v`` (``v`` the fixed base link
  direction), the second between ``P1`` and the RCM, so its output link lies on the needle
  axis through the RCM for every pitch -- the remote centre of motion;
* the output link carries the insertion rail; the carriage sits on it at the needle hub.

World frame: origin at the RCM, z up; lengths in metres.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

from needle_common.robot_geometry import needle_axis

__all__ = ['RobotDrawing', 'load_forward_kinematics', 'robot_drawing']

#: Parallelogram base link length b [m] (pivot spacing on the fixed base link).
BASE_LINK = 0.09
#: Angle of the base link from the yaw axis [rad].
BASE_TILT = math.radians(35.0)
#: Crank length of the first parallelogram [m], and the output link beyond it [m].
CRANK = 0.24
OUTPUT = 0.10
#: The rail reaches this far from the RCM towards the tissue [m] (along the needle).
RAIL_END = 0.06
#: Half width of the drawn carriage [m].
CARRIAGE = 0.018


class RobotDrawing(NamedTuple):
    """Segments and joint points of N robot poses (world frame [m]).

    Attributes:
        links: the base, yaw link and parallelogram links as segments, shape (N, 9, 2, 3):
            ground-yaw joint, yaw link, base link P0-P1, cranks P0-C0 and P1-C1, coupler
            C0-C1, the second parallelogram's crank, and its two couplers to the output link.
        rail: the insertion rail on the output link, (N, 2, 3).
        carriage: the carriage across the rail at the needle hub, (N, 2, 3).
        joints: pivot points (yaw joint, P0, P1, C0, C1, output link ends), (N, 7, 3).

    """

    links: np.ndarray
    rail: np.ndarray
    carriage: np.ndarray
    joints: np.ndarray


def load_forward_kinematics() -> Callable[..., Any]:
    """The needle pose from joint positions: :func:`needle_common.robot_geometry.needle_axis`."""
    return needle_axis


def robot_drawing(yaw: np.ndarray, direction: np.ndarray, base: np.ndarray,
                  rcm: np.ndarray) -> RobotDrawing:
    """Schematic links for N needle poses.

    Args:
        yaw: ``rcm_yaw`` [rad], shape (N,) (the yawed plane holds the needle and the
            parallelograms).
        direction: unit needle axes ``u`` (base to tip), (N, 3), from the forward kinematics.
        base: needle hub positions [m], (N, 3), from the forward kinematics.
        rcm: RCM position [m], (3,).

    Returns:
        The drawing.

    """
    yaw = np.asarray(yaw, dtype=float).reshape(-1)
    k = -np.asarray(direction, dtype=float).reshape(-1, 3)  # from the tissue towards the hub
    hub = np.asarray(base, dtype=float).reshape(-1, 3)
    c = np.asarray(rcm, dtype=float).reshape(1, 3)
    cos, sin, zero = np.cos(yaw), np.sin(yaw), np.zeros_like(yaw)
    z = np.array([0.0, 0.0, 1.0])
    e = np.column_stack((cos, sin, zero))  # yawed horizontal axis
    v = math.cos(BASE_TILT) * z - math.sin(BASE_TILT) * e
    p0 = c + 2 * BASE_LINK * v
    p1 = c + BASE_LINK * v
    yaw_joint = c + (p0[:, 2:3] - c[:, 2:3] + 0.06) * z
    ground = yaw_joint + 0.06 * z
    c0, c1 = p0 + CRANK * k, p1 + CRANK * k
    top = p1 + (CRANK + OUTPUT) * k
    o0, o1 = c + CRANK * k, c + (CRANK + OUTPUT) * k
    links = np.stack([np.stack(pair, axis=1) for pair in (
        (ground, yaw_joint), (yaw_joint, p0), (p0, p1), (p0, c0), (p1, c1), (c0, c1),
        (c1, top), (c1, o0), (top, o1))], axis=1)
    side = np.cross(k, np.column_stack((-sin, cos, zero)))
    side /= np.maximum(np.linalg.norm(side, axis=1, keepdims=True), 1e-12)
    rail = np.stack((o1, c + RAIL_END * k), axis=1)
    carriage = np.stack((hub - CARRIAGE * side, hub + CARRIAGE * side), axis=1)
    joints = np.stack((yaw_joint, p0, p1, c0, c1, o0, o1), axis=1)
    return RobotDrawing(links, rail, carriage, joints)
